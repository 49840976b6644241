//! Field checks with compiler-derived paths.
//!
//! [`field!`](crate::config::field) turns a field access into the field's dotted path and value:
//! `field!(self.physics.rate_hz)` is the path `"physics.rate_hz"` with the value
//! `self.physics.rate_hz`. The path is `stringify!` of the very tokens the compiler resolved, so
//! a renamed field cannot leave a stale path behind. [`field_path!`](crate::config::field_path)
//! gives the path alone from a type (`field_path!(SimConfig.faults.link_cuts)`), for list items
//! and for messages naming another field. Each check returns the value or a
//! [`SimConfigError::Invalid`] with a typed [`Problem`].

use super::error::{Problem, SimConfigError};
use std::borrow::Cow;

/// One configuration value and its dotted path.
#[derive(Debug, Clone)]
pub struct Field<T> {
    path: Cow<'static, str>,
    value: T,
}

/// `field_path!(Type.a.b)`: the string `"a.b"`, checked against the type (the path of a field
/// without its value).
macro_rules! field_path {
    ($ty:ident . $first:ident $(. $seg:ident)*) => {{
        #[allow(dead_code, clippy::no_effect_underscore_binding)]
        fn _the_field_exists(c: &$ty) {
            let _ = &c.$first $(.$seg)*;
        }
        concat!(stringify!($first) $(, ".", stringify!($seg))*)
    }};
}

/// `field!(root.a.b)`: the [`Field`] with path `"a.b"` and value `root.a.b`.
macro_rules! field {
    ($root:ident . $first:ident $(. $seg:ident)*) => {
        $crate::config::validate::Field::new(
            concat!(stringify!($first) $(, ".", stringify!($seg))*),
            $root.$first $(.$seg)*,
        )
    };
}

pub(crate) use {field, field_path};

impl<T: Copy> Field<T> {
    /// A field at a static path.
    pub fn new(path: &'static str, value: T) -> Field<T> {
        Field {
            path: Cow::Borrowed(path),
            value,
        }
    }

    /// Item `index` of the list at `list_path`, e.g. `faults.packet_loss[2]`.
    pub fn item(list_path: &str, index: usize, value: T) -> Field<T> {
        Field {
            path: Cow::Owned(format!("{list_path}[{index}]")),
            value,
        }
    }

    /// Field `name` of item `index` of the list at `list_path`, e.g. `faults.link_cuts[0].at_s`.
    pub fn item_field(list_path: &str, index: usize, name: &str, value: T) -> Field<T> {
        Field {
            path: Cow::Owned(format!("{list_path}[{index}].{name}")),
            value,
        }
    }

    /// The dotted path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The value.
    pub fn value(&self) -> T {
        self.value
    }

    /// The error for this field.
    pub fn error(&self, problem: Problem) -> SimConfigError {
        SimConfigError::invalid(self.path.clone().into_owned(), problem)
    }
}

impl Field<f64> {
    /// Finite.
    pub fn finite(&self) -> Result<f64, SimConfigError> {
        if self.value.is_finite() {
            Ok(self.value)
        } else {
            Err(self.error(Problem::NotFinite(self.value)))
        }
    }

    /// Finite and > 0.
    pub fn positive(&self) -> Result<f64, SimConfigError> {
        let v = self.finite()?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.error(Problem::NotPositive(v)))
        }
    }

    /// Finite and >= 0.
    pub fn non_negative(&self) -> Result<f64, SimConfigError> {
        let v = self.finite()?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.error(Problem::Negative(v)))
        }
    }

    /// Within [0, 1].
    pub fn probability(&self) -> Result<f64, SimConfigError> {
        let v = self.non_negative()?;
        if v <= 1.0 {
            Ok(v)
        } else {
            Err(self.error(Problem::NotProbability(v)))
        }
    }

    /// Finite and within [min, max].
    pub fn within(&self, min: f64, max: f64) -> Result<f64, SimConfigError> {
        let v = self.finite()?;
        if (min..=max).contains(&v) {
            Ok(v)
        } else {
            Err(self.error(Problem::OutOfRange { value: v, min, max }))
        }
    }

    /// Not above `limit`, the value of the field at `limit_field`.
    pub fn at_most(&self, limit_field: &'static str, limit: f64) -> Result<f64, SimConfigError> {
        if self.value <= limit {
            Ok(self.value)
        } else {
            Err(self.error(Problem::Exceeds {
                value: self.value,
                limit_field,
                limit,
            }))
        }
    }

    /// Strictly after `after`, the value of the field at `after_field`.
    pub fn after(&self, after_field: &'static str, after: f64) -> Result<f64, SimConfigError> {
        if self.value > after {
            Ok(self.value)
        } else {
            Err(self.error(Problem::NotAfter {
                value: self.value,
                after_field,
                after,
            }))
        }
    }
}

impl Field<u8> {
    /// Within [min, max].
    pub fn within(&self, min: u8, max: u8) -> Result<u8, SimConfigError> {
        if (min..=max).contains(&self.value) {
            Ok(self.value)
        } else {
            Err(self.error(Problem::OutOfRange {
                value: f64::from(self.value),
                min: f64::from(min),
                max: f64::from(max),
            }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{FaultsConfig, SimConfig};

    #[test]
    fn paths_come_from_the_field_access() {
        let c = SimConfig::default();
        let f = field!(c.physics.cable_stiffness_n_m);
        assert_eq!(f.path(), "physics.cable_stiffness_n_m");
        assert_eq!(f.value(), c.physics.cable_stiffness_n_m);
        assert_eq!(field_path!(SimConfig.faults.link_cuts), "faults.link_cuts");
        assert_eq!(field_path!(FaultsConfig.packet_loss), "packet_loss");
        let item = Field::item_field(field_path!(SimConfig.faults.link_cuts), 2, "at_s", 1.0);
        assert_eq!(item.path(), "faults.link_cuts[2].at_s");
    }

    #[test]
    fn checks_name_the_problem() {
        let f = Field::new("a.b", -1.0);
        let e = f.positive().unwrap_err();
        assert_eq!(e.field(), Some("a.b"));
        assert_eq!(e.problem(), Some(&Problem::NotPositive(-1.0)));
        assert!(Field::new("a", f64::NAN).non_negative().is_err());
        assert_eq!(Field::new("p", 0.5).probability().unwrap(), 0.5);
        assert!(matches!(
            Field::new("p", 1.5).probability().unwrap_err().problem(),
            Some(Problem::NotProbability(_))
        ));
        assert!(Field::new("t", 2.0).after("at_s", 2.0).is_err());
        assert!(
            Field::new("r", 300.0)
                .at_most("physics.rate_hz", 250.0)
                .is_err()
        );
        assert!(Field::new("bits", 16u8).within(0, 15).is_err());
    }
}
