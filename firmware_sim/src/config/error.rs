//! Typed errors of the simulator's configuration: what is wrong ([`Problem`]) with which field
//! (a dotted path such as `physics.rate_hz`, built by the compiler-checked `field!` macro of
//! [`super::validate`]), and the vehicle-model rule shared with PARAM_SET ([`ModelProblem`]).

use std::fmt;

/// Why a simulator configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum SimConfigError {
    /// The file could not be read.
    #[error("cannot read simulator config file {path}: {source}")]
    Io {
        /// Path that was being read.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema (includes unknown keys).
    #[error("simulator config {origin}: {message}")]
    Parse {
        /// File path or `<string>`.
        origin: String,
        /// The TOML parser's own message (names the key and the line).
        message: String,
    },
    /// A `--set key=value` override is malformed.
    #[error("--set {text}: {problem}")]
    Override {
        /// The override as given.
        text: String,
        /// What is wrong with it.
        problem: OverrideProblem,
    },
    /// A value parsed but is physically or logically invalid.
    #[error("config field `{field}`: {problem}")]
    Invalid {
        /// Dotted path of the offending field, e.g. `physics.rate_hz` or `faults.link_cuts[0].at_s`.
        field: String,
        /// What is wrong with it.
        problem: Problem,
    },
}

impl SimConfigError {
    /// An [`SimConfigError::Invalid`] for `field`.
    pub fn invalid(field: impl Into<String>, problem: Problem) -> SimConfigError {
        SimConfigError::Invalid {
            field: field.into(),
            problem,
        }
    }

    /// The dotted field path, when the error is about one field.
    pub fn field(&self) -> Option<&str> {
        match self {
            SimConfigError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }

    /// The problem, when the error is about one field.
    pub fn problem(&self) -> Option<&Problem> {
        match self {
            SimConfigError::Invalid { problem, .. } => Some(problem),
            _ => None,
        }
    }
}

/// What is wrong with a `--set` override.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OverrideProblem {
    /// No `=` between key and value.
    MissingEquals,
    /// The key has an empty segment (e.g. `physics..rate_hz`).
    NotADottedKey(String),
    /// A segment of the key names a value, not a section.
    NotASection(String),
}

impl fmt::Display for OverrideProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OverrideProblem::MissingEquals => write!(f, "expected key=value"),
            OverrideProblem::NotADottedKey(k) => write!(f, "`{k}` is not a dotted key"),
            OverrideProblem::NotASection(k) => write!(f, "`{k}` is not a section"),
        }
    }
}

/// What is wrong with one configuration value.
#[derive(Debug, Clone, PartialEq)]
pub enum Problem {
    /// Not a finite number.
    NotFinite(f64),
    /// Must be > 0.
    NotPositive(f64),
    /// Must be >= 0.
    Negative(f64),
    /// Must be within [0, 1].
    NotProbability(f64),
    /// Must be within [min, max].
    OutOfRange {
        /// The value given.
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// Must not exceed another field's value.
    Exceeds {
        /// The value given.
        value: f64,
        /// The field that bounds it.
        limit_field: &'static str,
        /// Its value.
        limit: f64,
    },
    /// Must come after another field's value (a time).
    NotAfter {
        /// The value given.
        value: f64,
        /// The field it must come after.
        after_field: &'static str,
        /// Its value.
        after: f64,
    },
    /// The cables are too stiff for the integrator at this physics rate.
    TooStiff {
        /// Cable stiffness (N/m).
        stiffness_n_m: f64,
        /// Cable damping (N s/m).
        damping_n_s_m: f64,
        /// Physics rate (Hz).
        rate_hz: f64,
        /// The stability figure `omega_max^2 dt (dt + 2c/k)`.
        figure: f64,
        /// The bound on the highest natural frequency (rad/s).
        omega_max_rad_s: f64,
    },
    /// The identified vehicle model cannot be flown (the rule PARAM_SET applies too).
    VehicleModel(ModelProblem),
    /// Refers to a vehicle that does not exist.
    NoSuchVehicle {
        /// The index given.
        index: usize,
        /// Vehicles simulated.
        vehicles: usize,
    },
    /// A per-vehicle list is longer than the number of vehicles.
    TooManyEntries {
        /// Entries given.
        entries: usize,
        /// Vehicles simulated.
        vehicles: usize,
    },
}

/// Largest value of the stability figure accepted (see [`super::STABILITY_MARGIN_LIMIT`]).
const FIGURE_LIMIT: f64 = super::STABILITY_MARGIN_LIMIT;

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::NotFinite(v) => write!(f, "must be a finite number, got {v}"),
            Problem::NotPositive(v) => write!(f, "must be positive, got {v}"),
            Problem::Negative(v) => write!(f, "must not be negative, got {v}"),
            Problem::NotProbability(v) => write!(f, "is a probability (0..1), got {v}"),
            Problem::OutOfRange { value, min, max } => {
                write!(f, "must be within [{min}, {max}], got {value}")
            }
            Problem::Exceeds {
                value,
                limit_field,
                limit,
            } => write!(f, "cannot exceed {limit_field} = {limit}, got {value}"),
            Problem::NotAfter {
                value,
                after_field,
                after,
            } => write!(f, "must be after {after_field} = {after}, got {value}"),
            Problem::TooStiff {
                stiffness_n_m,
                damping_n_s_m,
                rate_hz,
                figure,
                omega_max_rad_s,
            } => write!(
                f,
                "{stiffness_n_m} N/m with {damping_n_s_m} N s/m at {rate_hz} Hz is too stiff for \
                 the integrator: omega_max^2 dt (dt + 2c/k) = {figure:.2} > {FIGURE_LIMIT} \
                 (omega_max <= {omega_max_rad_s:.0} rad/s); lower the stiffness or damping, or \
                 raise physics.rate_hz"
            ),
            Problem::VehicleModel(p) => write!(f, "{p}"),
            Problem::NoSuchVehicle { index, vehicles } => {
                write!(f, "no vehicle {index} among {vehicles}")
            }
            Problem::TooManyEntries { entries, vehicles } => {
                write!(f, "{entries} entries for {vehicles} vehicles")
            }
        }
    }
}

/// An attitude axis of the identified model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Roll (body x).
    Roll,
    /// Pitch (body y).
    Pitch,
    /// Yaw (body z).
    Yaw,
}

impl Axis {
    /// The three axes in body order.
    pub const ALL: [Axis; 3] = [Axis::Roll, Axis::Pitch, Axis::Yaw];

    /// Index 0, 1, 2.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Axis::Roll => "roll",
            Axis::Pitch => "pitch",
            Axis::Yaw => "yaw",
        }
    }
}

/// Why an identified vehicle model cannot be flown ([`super::check_vehicle_model`]). Its
/// [`fmt::Display`] is short enough that a STATUSTEXT (50 characters) holds it after the name of
/// the parameter that broke the rule, e.g. `SIM_F_MAX: f_max must be > 5.72 N to hover`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelProblem {
    /// The identified PD loop of this axis is unstable at the physics step.
    AttitudeLoopUnstable(Axis),
    /// `yaw_p` must stay below `K_v,z / I_zz` (1/s).
    YawGainTooHigh {
        /// The bound (1/s).
        bound: f64,
    },
    /// `f_max` cannot carry the vehicle and its share of the payload (N needed).
    CannotHover {
        /// Thrust needed (N).
        needed_n: f64,
    },
}

impl ModelProblem {
    /// The lab or simulator configuration field at fault.
    pub fn field(&self) -> String {
        match self {
            ModelProblem::AttitudeLoopUnstable(axis) => {
                format!("{}[{}]", lab_fields::ATTITUDE_KP, axis.index())
            }
            ModelProblem::YawGainTooHigh { .. } => lab_fields::YAW_P.to_string(),
            ModelProblem::CannotHover { .. } => lab_fields::F_MAX.to_string(),
        }
    }
}

impl fmt::Display for ModelProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelProblem::AttitudeLoopUnstable(axis) => {
                write!(f, "{} loop unstable at this rate", axis.name())
            }
            ModelProblem::YawGainTooHigh { bound } => {
                write!(f, "yaw_p must be < Kv,z/Izz = {bound:.2}")
            }
            ModelProblem::CannotHover { needed_n } => {
                write!(f, "f_max must be > {needed_n:.2} N to hover")
            }
        }
    }
}

/// Paths of the fields the vehicle-model rule names, derived from the configuration types by
/// the compiler (a renamed field breaks the build, not the message).
mod lab_fields {
    use crate::config::{SimConfig, field_path};
    use skyhook_core::config::Config;

    /// `vehicle.attitude_kp`.
    pub const ATTITUDE_KP: &str = field_path!(Config.vehicle.attitude_kp);
    /// `vehicle.f_max_n`.
    pub const F_MAX: &str = field_path!(Config.vehicle.f_max_n);
    /// `autopilot.yaw_p`.
    pub const YAW_P: &str = field_path!(SimConfig.autopilot.yaw_p);
}
