//! Field checks that name their field without typing its path by hand.
//!
//! A configuration error names the offending field as a dotted path from the root of its file
//! (`payload.cable_lengths_m[1]`, `network.vehicles[2].system_id`). [`field_path!`] writes that
//! path from the very expression that reads the field, and [`check!`] checks the value and
//! builds a [`ConfigError::Invalid`] naming it, so a renamed field renames its errors and a
//! path cannot drift from the code that reads it:
//!
//! ```
//! use skyhook_core::config::{Config, ConfigError};
//! use skyhook_core::{check, field_path};
//!
//! fn check_mass(c: &Config) -> Result<(), ConfigError> {
//!     // A rule on a number: the value must be finite and above zero.
//!     check!(c.payload.mass_kg, Positive)?;
//!     // A condition and the reason to give when it does not hold.
//!     for i in 0..3 {
//!         check!(
//!             c.payload.cable_lengths_m[i],
//!             c.payload.cable_lengths_m[i] < 10.0,
//!             "at most 10 m, got {}",
//!             c.payload.cable_lengths_m[i]
//!         )?;
//!     }
//!     Ok(())
//! }
//!
//! let mut c = Config::default();
//! c.payload.cable_lengths_m[2] = 12.0;
//! let e = check_mass(&c).unwrap_err();
//! assert_eq!(e.field(), Some("payload.cable_lengths_m[2]"));
//! assert_eq!(field_path!(c.network.vehicles[1].system_id), "network.vehicles[1].system_id");
//! ```
//!
//! The first identifier of the expression is the root value (`c`, `self`, ...) and is left out
//! of the path; each `.field` adds a segment and each `[index]` the index's value.
//!
//! [`ConfigError::Invalid`]: crate::config::ConfigError::Invalid

/// What a number must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Not NaN or infinite.
    Finite,
    /// Finite and greater than zero.
    Positive,
    /// Finite and not below zero.
    NonNegative,
    /// An angle limit (rad): above zero and below pi/2.
    AcuteAngle,
}

impl Rule {
    /// `Ok` when `v` follows the rule, else the reason, e.g. `must be positive, got -1`.
    pub fn check(self, v: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("must be a finite number, got {v}"));
        }
        match self {
            Rule::Finite => Ok(()),
            Rule::Positive if v > 0.0 => Ok(()),
            Rule::Positive => Err(format!("must be positive, got {v}")),
            Rule::NonNegative if v >= 0.0 => Ok(()),
            Rule::NonNegative => Err(format!("must not be negative, got {v}")),
            Rule::AcuteAngle if v > 0.0 && v < std::f64::consts::FRAC_PI_2 => Ok(()),
            Rule::AcuteAngle => Err(format!("must be in (0, pi/2) rad, got {v}")),
        }
    }
}

/// The dotted path of the field an expression reads, as a `String`, without its root:
/// `field_path!(c.network.vehicles[i].listen)` is `"network.vehicles[2].listen"` when `i` is
/// 2. Indices are evaluated (any expression that implements `Display`); the field access is
/// type-checked but not evaluated, so a misspelt field does not compile. See the
/// [module documentation](crate::check).
#[macro_export]
macro_rules! field_path {
    ($root:ident $(. $field:ident $([$index:expr])*)+) => {{
        // Type-checks the access (the closure is never called).
        let _ = || {
            let _ = &$root $(. $field $([$index])*)+;
        };
        $crate::__field_path_text!($root $(. $field $([$index])*)+)
    }};
}

/// [`field_path!`] without the type check, for fields the expression cannot read directly
/// (an element of an array behind an `Option`).
#[doc(hidden)]
#[macro_export]
macro_rules! __field_path_text {
    ($root:ident $(. $field:ident $([$index:expr])*)+) => {{
        let mut path = ::std::string::String::new();
        $(
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(::std::stringify!($field));
            $(
                path.push('[');
                path.push_str(&::std::string::ToString::to_string(&$index));
                path.push(']');
            )*
        )+
        path
    }};
}

/// Checks one field and returns `Result<(), ConfigError>`, the error naming the field by its
/// [`field_path!`] (built only when the check fails):
///
/// - `check!(c.payload.mass_kg, Positive)`: the field's value (an `f64`) must follow the
///   [`Rule`](crate::check::Rule) named;
/// - `check!(c.payload.centre_of_mass_m[k], com[k], Finite)`: `com[k]`, the value of a field
///   the expression cannot read directly (behind an `Option`), must follow the rule;
/// - `check!(c.payload.y3p_m, c.payload.y3p_m > 0.0, "must be positive, got {}", c.payload.y3p_m)`:
///   the condition must hold, else the error's reason is the formatted message.
///
/// See the [module documentation](crate::check).
#[macro_export]
macro_rules! check {
    ($root:ident $(. $field:ident $([$index:expr])*)+, $rule:ident) => {
        $crate::check::Rule::$rule
            .check($root $(. $field $([$index])*)+)
            .map_err(|reason| {
                $crate::config::ConfigError::invalid(
                    $crate::field_path!($root $(. $field $([$index])*)+),
                    reason,
                )
            })
    };
    ($root:ident $(. $field:ident $([$index:expr])*)+, $value:expr, $rule:ident) => {
        $crate::check::Rule::$rule.check($value).map_err(|reason| {
            $crate::config::ConfigError::invalid(
                $crate::__field_path_text!($root $(. $field $([$index])*)+),
                reason,
            )
        })
    };
    ($root:ident $(. $field:ident $([$index:expr])*)+, $holds:expr, $($reason:tt)+) => {
        if $holds {
            ::std::result::Result::<(), $crate::config::ConfigError>::Ok(())
        } else {
            ::std::result::Result::Err($crate::config::ConfigError::invalid(
                $crate::field_path!($root $(. $field $([$index])*)+),
                ::std::format!($($reason)+),
            ))
        }
    };
}

#[cfg(test)]
mod tests {
    use super::Rule;
    use crate::config::{Config, ConfigError};

    #[test]
    fn rules_give_their_reason() {
        assert_eq!(Rule::Positive.check(1.0), Ok(()));
        assert_eq!(
            Rule::Positive.check(0.0),
            Err("must be positive, got 0".into())
        );
        assert_eq!(Rule::NonNegative.check(0.0), Ok(()));
        assert_eq!(
            Rule::NonNegative.check(-2.0),
            Err("must not be negative, got -2".into())
        );
        assert_eq!(
            Rule::Finite.check(f64::NAN),
            Err("must be a finite number, got NaN".into())
        );
        assert!(Rule::Positive.check(f64::INFINITY).is_err());
        assert_eq!(Rule::AcuteAngle.check(0.5), Ok(()));
        for bad in [0.0, std::f64::consts::FRAC_PI_2, -0.1] {
            assert!(Rule::AcuteAngle.check(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn paths_leave_the_root_out_and_evaluate_indices() {
        let c = Config::default();
        let (r, k) = (1, 2);
        assert_eq!(field_path!(c.payload.x2p_m), "payload.x2p_m");
        assert_eq!(
            field_path!(c.vehicle.inertia_kg_m2[k]),
            "vehicle.inertia_kg_m2[2]"
        );
        struct Plate {
            inertia: [[f64; 3]; 3],
        }
        let plate = Plate {
            inertia: [[0.0; 3]; 3],
        };
        assert_eq!(field_path!(plate.inertia[r][k - 1]), "inertia[1][1]");
        assert_eq!(
            field_path!(c.network.vehicles[r].system_id),
            "network.vehicles[1].system_id"
        );
    }

    #[test]
    fn checks_name_the_field_only_when_they_fail() {
        let mut c = Config::default();
        assert!(check!(c.vehicle.mass_kg, Positive).is_ok());
        c.vehicle.mass_kg = -1.0;
        let e: ConfigError = check!(c.vehicle.mass_kg, Positive).unwrap_err();
        assert_eq!(e.field(), Some("vehicle.mass_kg"));
        assert_eq!(
            e.to_string(),
            "config field `vehicle.mass_kg`: must be positive, got -1"
        );
        let i = 2;
        let e = check!(
            c.network.vehicles[i].system_id,
            c.network.vehicles[i].system_id > 200,
            "{} is too small",
            c.network.vehicles[i].system_id
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "config field `network.vehicles[2].system_id`: 3 is too small"
        );
    }
}
