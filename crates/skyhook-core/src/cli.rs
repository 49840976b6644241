//! Parsing of the command line's number lists, with errors that name the argument, and the
//! environment variable through which `skyhook` asks the `firmware-sim` it starts to die with it.

/// Environment variable holding the process id of the process that started `firmware-sim`:
/// when set, the simulator asks the kernel to stop it (SIGTERM, its clean stop) when that
/// process dies, even by SIGKILL (Linux `PR_SET_PDEATHSIG`), and exits at once if it is already
/// gone. `skyhook demo` and the tests' simulator processes set it.
pub const DIE_WITH_PARENT_ENV: &str = "FIRMWARE_SIM_DIE_WITH_PARENT";

/// Why a command-line list did not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("argument `{arg}`: {reason}")]
pub struct ArgError {
    /// The argument's name, e.g. `--robots`.
    pub arg: String,
    /// What is wrong.
    pub reason: String,
}

fn arg_err(arg: &str, reason: impl Into<String>) -> ArgError {
    ArgError {
        arg: arg.to_string(),
        reason: reason.into(),
    }
}

/// Parses exactly `n` comma-separated finite numbers, e.g. `"0.1, -2, 3e-1"`.
pub fn parse_numbers(arg: &str, text: &str, n: usize) -> Result<Vec<f64>, ArgError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != n {
        return Err(arg_err(
            arg,
            format!(
                "expected {n} comma-separated numbers, got {} in {text:?}",
                parts.len()
            ),
        ));
    }
    parts
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let v: f64 = p
                .parse()
                .map_err(|_| arg_err(arg, format!("value {} ({p:?}) is not a number", k + 1)))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(arg_err(
                    arg,
                    format!("value {} ({p:?}) is not finite", k + 1),
                ))
            }
        })
        .collect()
}

/// Parses `n` semicolon-separated points `"x,y,z;x,y,z;..."`.
pub fn parse_points(arg: &str, text: &str, n: usize) -> Result<Vec<[f64; 3]>, ArgError> {
    let groups: Vec<&str> = text.split(';').map(str::trim).collect();
    if groups.len() != n {
        return Err(arg_err(
            arg,
            format!("expected {n} points separated by ';', got {}", groups.len()),
        ));
    }
    groups
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let v = parse_numbers(arg, g, 3).map_err(|e| ArgError {
                arg: e.arg,
                reason: format!("point {}: {}", i + 1, e.reason),
            })?;
            Ok([v[0], v[1], v[2]])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        assert_eq!(
            parse_numbers("--p", "1, 2,3", 3).unwrap(),
            vec![1.0, 2.0, 3.0]
        );
        let e = parse_numbers("--p", "1,2", 3).unwrap_err();
        assert!(e.to_string().contains("--p") && e.to_string().contains("expected 3"));
        let e = parse_numbers("--p", "1,NaN,3", 3).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let e = parse_numbers("--p", "1,x,3", 3).unwrap_err();
        assert!(e.to_string().contains("not a number"), "{e}");
        let pts = parse_points("--robots", "0,0,1; 1,0,1;0.5,0.8,1", 3).unwrap();
        assert_eq!(pts[2], [0.5, 0.8, 1.0]);
        let e = parse_points("--robots", "0,0,1;1,0,1", 3).unwrap_err();
        assert!(e.to_string().contains("expected 3 points"));
        let e = parse_points("--robots", "0,0,1;1,0;0,0,0", 3).unwrap_err();
        assert!(e.to_string().contains("point 2"), "{e}");
    }
}
