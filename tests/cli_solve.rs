//! `skyhook solve ...` end to end: JSON on stdout, one-line errors naming the argument.

use serde_json::Value;
use std::process::Command;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/default.toml");

fn skyhook(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_skyhook"))
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn json(stdout: &str) -> Value {
    serde_json::from_str(stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {stdout}"))
}

#[test]
fn inverse_then_direct_through_the_cli() {
    let (code, out, err) = skyhook(&[
        "solve",
        "inverse",
        "--config",
        CONFIG,
        "--pose",
        "0.45,0.5,1.0,0.1,-0.1,0.4",
        "--params",
        "-0.4,-0.3,-0.3",
    ]);
    assert_eq!(code, 0, "{err}");
    let inv = json(&out);
    assert_eq!(inv["feasible"], true, "{inv}");
    assert!(inv["violations"].as_array().unwrap().is_empty());
    assert_eq!(inv["tensions"].as_array().unwrap().len(), 3);
    assert!(inv["cone_margin"].as_f64().unwrap() > 0.0);
    let robots: Vec<String> = inv["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            p.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap().to_string())
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    let (code, out, err) = skyhook(&[
        "solve",
        "direct",
        "--config",
        CONFIG,
        "--robots",
        &robots.join(";"),
    ]);
    assert_eq!(code, 0, "{err}");
    let dir = json(&out);
    for key in [
        "status",
        "pose",
        "attachments",
        "tensions",
        "residual",
        "rigidity_error",
        "cone_margin",
        "unique",
        "solve_time_us",
    ] {
        assert!(dir.get(key).is_some(), "missing {key}: {dir}");
    }
    assert_eq!(dir["status"], "solved");
    assert_eq!(dir["unique"], true);
    let pose = &dir["pose"];
    let pos = pose["position"].as_array().unwrap();
    for (k, want) in [0.45, 0.5, 1.0].iter().enumerate() {
        assert!((pos[k].as_f64().unwrap() - want).abs() < 1e-6, "{pose}");
    }
    assert!((pose["roll"].as_f64().unwrap() - 0.1).abs() < 1e-6);
    assert!((pose["pitch"].as_f64().unwrap() + 0.1).abs() < 1e-6);
    assert!((pose["yaw"].as_f64().unwrap() - 0.4).abs() < 1e-6);
}

#[test]
fn an_infeasible_pose_is_an_answer() {
    // Flat cables: the tensions exceed lambda_max.
    let (code, out, err) = skyhook(&[
        "solve",
        "inverse",
        "--config",
        CONFIG,
        "--pose",
        "0,0,1,0,0,0",
        "--params",
        "-3,-3,-3",
    ]);
    assert_eq!(code, 0, "{err}");
    let v = json(&out);
    assert_eq!(v["feasible"], false);
    let violations = v["violations"].as_array().unwrap();
    assert!(
        violations
            .iter()
            .any(|s| s.as_str().unwrap().starts_with("tension_limit")),
        "{v}"
    );
    // Robots too far apart for the cables: the direct problem is infeasible, still exit 0.
    let (code, out, _) = skyhook(&[
        "solve",
        "direct",
        "--config",
        CONFIG,
        "--robots",
        "0,0,2;9,0,2;4,7,2",
    ]);
    assert_eq!(code, 0);
    assert_eq!(json(&out)["status"], "infeasible");
}

#[test]
fn bad_input_exits_non_zero_with_a_one_line_error_naming_the_argument() {
    let cases: [(&[&str], &str); 6] = [
        (
            &[
                "solve",
                "direct",
                "--config",
                CONFIG,
                "--robots",
                "0,0,2;1,0,2",
            ],
            "--robots",
        ),
        (
            &[
                "solve",
                "direct",
                "--config",
                CONFIG,
                "--robots",
                "0,0,2;1,0,2;0,nan,2",
            ],
            "--robots",
        ),
        (
            &[
                "solve", "inverse", "--config", CONFIG, "--pose", "0,0,1", "--params", "0,0,0",
            ],
            "--pose",
        ),
        (
            &[
                "solve",
                "inverse",
                "--config",
                CONFIG,
                "--pose",
                "0,0,1,0,0,0",
                "--params",
                "0,x,0",
            ],
            "--params",
        ),
        (
            &[
                "solve",
                "direct",
                "--config",
                "/nonexistent.toml",
                "--robots",
                "0,0,2;1,0,2;0,1,2",
            ],
            "--config",
        ),
        (
            &[
                "solve",
                "direct",
                "--config",
                file!(),
                "--robots",
                "0,0,2;1,0,2;0,1,2",
            ],
            "--config",
        ),
    ];
    for (args, name) in cases {
        let (code, out, err) = skyhook(args);
        assert_ne!(code, 0, "{args:?}");
        assert!(out.is_empty(), "{args:?}: {out}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(name), "{args:?}: {err}");
    }
}
