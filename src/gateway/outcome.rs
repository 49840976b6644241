//! Typed outcomes of a mission: why the team holds or never flew ([`HoldReason`], with the
//! team failsafe's [`FailsafeReason`] and preflight's [`PreflightFailure`]) and what happened
//! along the way ([`EventKind`]). Code decides on the variants; their `Display` is the sentence
//! people read, never something to compare.
//!
//! In JSON (API, telemetry, store) each is an object tagged by `kind` (a hold reason also by
//! `cause`), with its data in SI units and 0-based team indices (sentences count from 1), plus
//! `text`, the sentence, when it is a mission's reason or event ([`with_text`]):
//!
//! ```json
//! {"cause": "failsafe", "kind": "vehicle_lost", "vehicle": 1, "text": "vehicle 2 lost (nothing heard from it)"}
//! {"cause": "aborted", "text": "aborted by the operator"}
//! {"kind": "phase_changed", "from": "following", "to": "failsafe", "reason": {"cause": "failsafe", ...}}
//! ```
//!
//! The enums grow by variants: a new phase's reasons (take-off, tension, lift, ...) or a new
//! failsafe (cable slack) is one more variant with its data and its sentence; readers of the
//! JSON that do not know a kind still have its `text`.

use crate::gateway::commands::{CommandKind, CommandOutcome};
pub use crate::gateway::health::EstimatorFlag;
use crate::gateway::mission::MissionPhase;
use crate::gateway::mocap::Body;
pub use crate::gateway::params::{Expectation, LabParam, ParamValue, WrongParameter};
use crate::gateway::registry::LinkState;
use crate::link::px4::Px4Mode;
use schemars::{JsonSchema, Schema, SchemaGenerator};
use serde::{Deserialize, Serialize, Serializer};
use serde_json::json;
use serde_json::map::Entry;
use std::borrow::Cow;
use std::fmt;

/// How a command to one vehicle ended. JSON: `vehicle` and the fields of [`CommandKind`] and
/// [`CommandOutcome`], e.g. `{"vehicle": 0, "command": "arm", "outcome": "denied", "result": 2}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct VehicleCommand {
    /// Team index (0-based).
    pub vehicle: usize,
    /// What was asked.
    #[serde(flatten)]
    pub command: CommandKind,
    /// How it ended.
    #[serde(flatten)]
    pub outcome: CommandOutcome,
}

impl fmt::Display for VehicleCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "vehicle {}: {} {}",
            self.vehicle + 1,
            self.command,
            self.outcome
        )
    }
}

/// A vehicle's battery below `mission.min_battery_pct`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LowBattery {
    /// Team index.
    pub vehicle: usize,
    /// Its remaining charge (%).
    pub percent: f64,
    /// `mission.min_battery_pct` (%).
    pub min_pct: f64,
}

impl fmt::Display for LowBattery {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "vehicle {} battery {:.0} % below mission.min_battery_pct {}",
            self.vehicle + 1,
            self.percent,
            self.min_pct
        )
    }
}

/// Why the team failsafe made every vehicle hold while flying.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FailsafeReason {
    /// A vehicle's heartbeats stopped.
    VehicleLost {
        /// Team index.
        vehicle: usize,
    },
    /// A vehicle left OFFBOARD while the team followed the plan.
    LeftOffboard {
        /// Team index.
        vehicle: usize,
        /// The mode it reports now (`None`: not reported).
        mode: Option<Px4Mode>,
    },
    /// Motion capture went stale for some bodies.
    MotionCaptureLost {
        /// The stale bodies.
        bodies: Vec<Body>,
    },
    /// Some vehicles did not enter OFFBOARD within `mission.offboard_timeout_s`.
    OffboardTimeout {
        /// Team indices of the vehicles not in OFFBOARD.
        vehicles: Vec<usize>,
    },
    /// The cone margin of the measured robots' equilibrium (the direct problem at the measured
    /// robot positions; `None` without a rigid one) stayed below `failsafe.min_cone_margin` for
    /// `failsafe.persistence_s`.
    ConeMargin {
        /// The margin measured last (`None`: no rigid equilibrium, or not a finite number).
        margin: Option<f64>,
        /// The threshold.
        min_margin: f64,
    },
    /// A cable was estimated slack (the measured robot closer to its attachment point on the
    /// measured payload than the cable's length less `failsafe.slack_tolerance_m`) for
    /// `failsafe.persistence_s`.
    CableSlack {
        /// Team index of the cable (and its robot).
        cable: usize,
        /// The measured robot-to-attachment distance (m).
        distance_m: f64,
        /// The cable's length (m).
        length_m: f64,
        /// The tolerance (m).
        tolerance_m: f64,
    },
    /// An estimated cable tension stayed above `limits.max_tension_n * failsafe.tension_factor`
    /// for `failsafe.persistence_s`.
    Tension {
        /// The largest tension estimated last (N; `None`: not a finite number).
        tension_n: Option<f64>,
        /// The limit (N).
        limit_n: f64,
    },
    /// The coordinated path follower failed.
    PathFollowing {
        /// Its error.
        error: String,
    },
    /// A robot's control law failed.
    RobotLaw {
        /// Team index.
        robot: usize,
        /// Its error.
        error: String,
    },
    /// A vehicle's setpoint controller failed.
    Setpoint {
        /// Team index.
        vehicle: usize,
        /// Its error.
        error: String,
    },
    /// A command the mission needed was denied or not acknowledged.
    Command(VehicleCommand),
    /// A move of a mission from the ground did not end in time.
    LegTimeout {
        /// The phase whose move it was.
        phase: MissionPhase,
        /// The largest distance of a robot from the move's end (m).
        largest_error_m: f64,
    },
    /// The payload did not leave the floor by the end of the lift (or did not come down by the
    /// end of the set-down).
    PayloadNotDetected {
        /// The phase (`lift` or `set_down`).
        phase: MissionPhase,
        /// The payload's centre of mass above where it rested (m).
        height_m: f64,
    },
    /// Some vehicles' hover thrust could not be estimated within
    /// `mission.ground.calibration_timeout_s` of hovering with slack cables.
    CalibrationTimeout {
        /// Team indices of the vehicles without an estimate.
        vehicles: Vec<usize>,
    },
    /// No landing layout exists around the payload where it was set down.
    NoLandingLayout {
        /// Why (the planner's status).
        reason: String,
    },
    /// A vehicle's battery fell below `mission.min_battery_pct`.
    LowBattery(LowBattery),
    /// Some vehicles did not disarm within `mission.ground.disarm_timeout_s` on the floor.
    DisarmTimeout {
        /// Team indices of the vehicles still armed.
        vehicles: Vec<usize>,
    },
}

impl fmt::Display for FailsafeReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FailsafeReason::VehicleLost { vehicle } => {
                write!(f, "vehicle {} lost (nothing heard from it)", vehicle + 1)
            }
            FailsafeReason::LeftOffboard { vehicle, mode } => write!(
                f,
                "vehicle {} left OFFBOARD (now {})",
                vehicle + 1,
                mode.map_or("UNKNOWN".to_string(), Px4Mode::name)
            ),
            FailsafeReason::MotionCaptureLost { bodies } => {
                write!(f, "motion capture lost for {}", Bodies(bodies))
            }
            FailsafeReason::OffboardTimeout { vehicles } => write!(
                f,
                "vehicles {} did not enter OFFBOARD in time",
                Counted(vehicles)
            ),
            FailsafeReason::ConeMargin { margin, min_margin } => write!(
                f,
                "cone margin {} of the measured robots' equilibrium below \
                 failsafe.min_cone_margin {min_margin}",
                Measured(*margin, 3)
            ),
            FailsafeReason::CableSlack {
                cable,
                distance_m,
                length_m,
                tolerance_m,
            } => write!(
                f,
                "cable {} slack: robot {distance_m:.3} m from its attachment point, cable \
                 {length_m} m (failsafe.slack_tolerance_m {tolerance_m})",
                cable + 1
            ),
            FailsafeReason::Tension { tension_n, limit_n } => write!(
                f,
                "estimated tension {} N above {limit_n:.2} N",
                Measured(*tension_n, 2)
            ),
            FailsafeReason::PathFollowing { error } => write!(f, "path following failed: {error}"),
            FailsafeReason::RobotLaw { robot, error } => {
                write!(f, "robot {} law: {error}", robot + 1)
            }
            FailsafeReason::Setpoint { vehicle, error } => {
                write!(f, "vehicle {} setpoint: {error}", vehicle + 1)
            }
            FailsafeReason::Command(c) => c.fmt(f),
            FailsafeReason::LegTimeout {
                phase,
                largest_error_m,
            } => write!(
                f,
                "{phase} did not end in time (a robot {largest_error_m:.3} m from its end)"
            ),
            FailsafeReason::PayloadNotDetected { phase, height_m } => write!(
                f,
                "{phase}: the payload measures {height_m:.3} m above where it rested"
            ),
            FailsafeReason::CalibrationTimeout { vehicles } => write!(
                f,
                "no hover thrust estimate for vehicles {} within \
                 mission.ground.calibration_timeout_s",
                Counted(vehicles)
            ),
            FailsafeReason::NoLandingLayout { reason } => {
                write!(f, "no landing layout around the payload: {reason}")
            }
            FailsafeReason::LowBattery(b) => b.fmt(f),
            FailsafeReason::DisarmTimeout { vehicles } => write!(
                f,
                "vehicles {} did not disarm on the floor in time",
                Counted(vehicles)
            ),
        }
    }
}

/// Why preflight failed (nothing was flown).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PreflightFailure {
    /// A vehicle's link did not come up in time.
    NotConnected {
        /// Team index.
        vehicle: usize,
        /// Its link state.
        link: LinkState,
    },
    /// Motion capture did not see every body in time.
    NoMotionCapture {
        /// The bodies not seen.
        bodies: Vec<Body>,
        /// The motion-capture names of the bodies never seen at all since the station started
        /// (`network.vehicles[i].mocap_body`, `payload.mocap_body`): a name that the
        /// motion-capture software does not stream, or a body it never tracked.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        never_seen: Vec<String>,
    },
    /// A robot is too far from the plan's first configuration.
    AwayFromStart {
        /// Team index.
        robot: usize,
        /// Its distance from its start position (m).
        distance_m: f64,
        /// `mission.start_tolerance_m` (m).
        tolerance_m: f64,
    },
    /// Some vehicles did not arm in time.
    NotArmed {
        /// Team indices of the vehicles not armed.
        vehicles: Vec<usize>,
    },
    /// A command preflight needed was denied or not acknowledged.
    Command(VehicleCommand),
    /// Ground start: a body is not resting on the floor (`robot` `None`: the payload).
    NotOnTheFloor {
        /// Team index of the robot; `None` for the payload.
        robot: Option<usize>,
        /// Its height above the floor (m).
        height_m: f64,
        /// `mission.start_tolerance_m` (m).
        tolerance_m: f64,
    },
    /// Ground start: a vehicle is already armed.
    AlreadyArmed {
        /// Team index.
        vehicle: usize,
    },
    /// Ground start: a vehicle's battery is below `mission.min_battery_pct`.
    LowBattery(LowBattery),
    /// Ground start: some vehicles did not enter OFFBOARD while disarmed in time.
    NotInOffboard {
        /// Team indices of the vehicles not in OFFBOARD.
        vehicles: Vec<usize>,
    },
    /// Ground start: a PX4 parameter the lab checks has a value it must not fly with.
    ParameterWrong(WrongParameter),
    /// Ground start: a vehicle did not answer for some of the parameters the lab checks
    /// within preflight's timeout.
    ParameterUnread {
        /// Team index.
        vehicle: usize,
        /// The parameters not answered.
        params: Vec<LabParam>,
    },
    /// Ground start: a vehicle sent no ESTIMATOR_STATUS recently enough (within
    /// `network.heartbeat_timeout_s`) by preflight's timeout.
    NoEstimatorStatus {
        /// Team index.
        vehicle: usize,
    },
    /// Ground start: a vehicle's estimator lacked a solution preflight needs, or reported a
    /// fault, at preflight's timeout.
    EstimatorUnhealthy {
        /// Team index.
        vehicle: usize,
        /// Required flags not set.
        missing: Vec<EstimatorFlag>,
        /// Fault flags set.
        faults: Vec<EstimatorFlag>,
    },
}

impl fmt::Display for PreflightFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PreflightFailure::NotConnected { vehicle, link } => {
                write!(f, "vehicle {} is not connected ({link})", vehicle + 1)
            }
            PreflightFailure::NoMotionCapture { bodies, never_seen } => {
                write!(f, "no motion capture of {}", Bodies(bodies))?;
                if !never_seen.is_empty() {
                    let names: Vec<String> = never_seen.iter().map(|n| format!("`{n}`")).collect();
                    write!(
                        f,
                        " (never seen: {}; check the body names the motion-capture system \
                         streams against network.vehicles[i].mocap_body and payload.mocap_body)",
                        names.join(", ")
                    )?;
                }
                Ok(())
            }
            PreflightFailure::AwayFromStart {
                robot,
                distance_m,
                tolerance_m,
            } => write!(
                f,
                "robot {} is {distance_m:.2} m from the plan's first configuration \
                 (mission.start_tolerance_m = {tolerance_m})",
                robot + 1
            ),
            PreflightFailure::NotArmed { vehicles } => {
                write!(f, "vehicles {} did not arm", Counted(vehicles))
            }
            PreflightFailure::Command(c) => c.fmt(f),
            PreflightFailure::NotOnTheFloor {
                robot,
                height_m,
                tolerance_m,
            } => {
                match robot {
                    Some(r) => write!(f, "robot {}", r + 1)?,
                    None => write!(f, "the payload")?,
                }
                write!(
                    f,
                    " is {height_m:.2} m above the floor (mission.start_tolerance_m = \
                     {tolerance_m})"
                )
            }
            PreflightFailure::AlreadyArmed { vehicle } => {
                write!(f, "vehicle {} is armed before the start", vehicle + 1)
            }
            PreflightFailure::LowBattery(b) => b.fmt(f),
            PreflightFailure::NotInOffboard { vehicles } => write!(
                f,
                "vehicles {} did not enter OFFBOARD while disarmed",
                Counted(vehicles)
            ),
            PreflightFailure::ParameterWrong(w) => w.fmt(f),
            PreflightFailure::ParameterUnread { vehicle, params } => {
                let names: Vec<&str> = params.iter().map(|p| p.name()).collect();
                write!(
                    f,
                    "vehicle {} did not answer for {}",
                    vehicle + 1,
                    names.join(", ")
                )
            }
            PreflightFailure::NoEstimatorStatus { vehicle } => {
                write!(f, "vehicle {} sent no ESTIMATOR_STATUS", vehicle + 1)
            }
            PreflightFailure::EstimatorUnhealthy {
                vehicle,
                missing,
                faults,
            } => {
                write!(f, "vehicle {} estimator unhealthy:", vehicle + 1)?;
                if !missing.is_empty() {
                    let names: Vec<&str> = missing.iter().map(|m| m.mavlink_name()).collect();
                    write!(f, " missing {}", names.join(", "))?;
                }
                if !faults.is_empty() {
                    let names: Vec<&str> = faults.iter().map(|m| m.mavlink_name()).collect();
                    let sep = if missing.is_empty() { "" } else { ";" };
                    write!(f, "{sep} reporting {}", names.join(", "))?;
                }
                Ok(())
            }
        }
    }
}

/// Why a mission holds the team or never flew: what [`MissionStatus::hold_reason`] carries for
/// the phases `failsafe`, `aborted`, `failed` and `interrupted` (and [`HoldReason::Recovery`]
/// for a recovery mission, also once `completed`).
///
/// [`MissionStatus::hold_reason`]: crate::gateway::mission::MissionStatus::hold_reason
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "cause", rename_all = "snake_case")]
pub enum HoldReason {
    /// The team failsafe fired (phase `failsafe`).
    Failsafe(FailsafeReason),
    /// Preflight failed (phase `failed`).
    Preflight(PreflightFailure),
    /// The operator aborted (phase `aborted`).
    Aborted,
    /// The operator's emergency stop: flight termination sent to every armed vehicle, nothing
    /// streamed or commanded after it (phase `aborted`).
    Terminated,
    /// The ground station stopped while the mission was in `phase` (phase `interrupted`, set by
    /// the store when it opens).
    Interrupted {
        /// The phase the mission was in.
        phase: MissionPhase,
    },
    /// A recovery: the team was found airborne with no mission (the station restarted while
    /// it flew) and the operator had it landed (`POST /api/v1/team/land`). The reason of the
    /// recovery mission's first hold and of its end (`completed` once landed and disarmed).
    Recovery,
    /// A reason recorded as text by store schema 1, before reasons were typed (only the
    /// store's migration makes these).
    Legacy {
        /// The text as it was recorded.
        message: String,
    },
}

impl fmt::Display for HoldReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HoldReason::Failsafe(r) => r.fmt(f),
            HoldReason::Preflight(r) => r.fmt(f),
            HoldReason::Aborted => write!(f, "aborted by the operator"),
            HoldReason::Terminated => write!(f, "flight terminated by the operator"),
            HoldReason::Interrupted { phase } => write!(
                f,
                "the ground station stopped while the mission was {phase}"
            ),
            HoldReason::Recovery => write!(
                f,
                "recovery: the team was found airborne with no mission and landed on the \
                 operator's word"
            ),
            HoldReason::Legacy { message } => f.write_str(message),
        }
    }
}

/// Something that happened in a mission (one line of its log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// The mission changed phase.
    PhaseChanged {
        /// The phase it left.
        from: MissionPhase,
        /// The phase it entered.
        to: MissionPhase,
        /// Why, for a phase that holds the team or ends preflight.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reason: Option<HoldReason>,
    },
    /// The progress reached the end of the plan and the mission completes.
    EndReached {
        /// The largest distance of a robot from its final position (m).
        largest_error_m: f64,
        /// True when `mission.finish_timeout_s` ran out before every robot was within
        /// `mission.finish_tolerance_m`.
        timed_out: bool,
    },
    /// The executor asked a vehicle to arm.
    Arming {
        /// Team index.
        vehicle: usize,
    },
    /// A command the executor sent ended.
    Command(VehicleCommand),
    /// A vehicle's hover thrust was estimated (slack cables, hovering in takeoff) and its
    /// thrust map replaced by the estimate.
    ThrustCalibrated {
        /// Team index.
        vehicle: usize,
        /// Normalized thrust that holds the vehicle's own weight.
        hover_thrust: f64,
        /// Settled windows the estimate used.
        windows: usize,
    },
    /// A vehicle's thrust map before its hover calibration, from its own parameters as read
    /// in preflight: the curve through `MPC_THR_HOVER` with the shape its `THR_MDL_FAC` leaves.
    ThrustPrior {
        /// Team index.
        vehicle: usize,
        /// `MPC_THR_HOVER` (normalized).
        hover_thrust: f64,
        /// The curve factor assumed (dimensionless, [0, 1]).
        curve_factor: f64,
    },
    /// An event recorded as text by store schema 1, before events were typed (only the
    /// store's migration makes these).
    Legacy {
        /// The text as it was recorded.
        message: String,
    },
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EventKind::PhaseChanged { from, to, reason } => {
                write!(f, "{from} -> {to}")?;
                match (reason, to) {
                    (Some(r), _) => write!(f, ": {r}"),
                    (None, MissionPhase::Streaming) => {
                        write!(f, ": all vehicles connected, armed and at the start")
                    }
                    (None, MissionPhase::EnteringOffboard) => {
                        write!(f, ": setpoints streaming, requesting OFFBOARD")
                    }
                    (None, MissionPhase::Following) if *from == MissionPhase::EnteringOffboard => {
                        write!(f, ": every vehicle in OFFBOARD")
                    }
                    (None, _) => Ok(()),
                }
            }
            EventKind::EndReached {
                largest_error_m,
                timed_out,
            } => {
                write!(
                    f,
                    "end of the plan reached (largest robot error {largest_error_m:.3} m"
                )?;
                if *timed_out {
                    write!(f, " when mission.finish_timeout_s ran out")?;
                }
                write!(f, ")")
            }
            EventKind::Arming { vehicle } => write!(f, "vehicle {}: arming", vehicle + 1),
            EventKind::Command(c) => c.fmt(f),
            EventKind::ThrustCalibrated {
                vehicle,
                hover_thrust,
                windows,
            } => write!(
                f,
                "vehicle {}: hover thrust {hover_thrust:.3} estimated over {windows} windows",
                vehicle + 1
            ),
            EventKind::ThrustPrior {
                vehicle,
                hover_thrust,
                curve_factor,
            } => write!(
                f,
                "vehicle {}: thrust curve from its parameters, hover thrust {hover_thrust:.3} \
                 (MPC_THR_HOVER), curve factor {curve_factor:.2}",
                vehicle + 1
            ),
            EventKind::Legacy { message } => f.write_str(message),
        }
    }
}

/// Serializes `value` as its own JSON object plus `text`, its `Display`: for
/// `#[serde(serialize_with)]` on a reason or event field (deserializing reads the value and
/// ignores `text`).
pub fn with_text<T, S>(value: &T, serializer: S) -> Result<S::Ok, S::Error>
where
    T: Serialize + fmt::Display,
    S: Serializer,
{
    WithText::of(value).serialize(serializer)
}

/// [`with_text`] for an optional value (`null` when absent).
pub fn option_with_text<T, S>(value: &Option<T>, serializer: S) -> Result<S::Ok, S::Error>
where
    T: Serialize + fmt::Display,
    S: Serializer,
{
    value.as_ref().map(WithText::of).serialize(serializer)
}

/// The JSON Schema of what [`with_text`] writes for a `T`: `T`'s own schema with `text`, the
/// sentence, beside its fields (for `#[schemars(with = "Texted<T>")]` on such a field).
#[derive(Debug, Clone, Copy)]
pub struct Texted<T>(std::marker::PhantomData<T>);

impl<T: JsonSchema> JsonSchema for Texted<T> {
    fn schema_name() -> Cow<'static, str> {
        format!("{}WithText", T::schema_name()).into()
    }

    fn schema_id() -> Cow<'static, str> {
        format!("Texted<{}>", T::schema_id()).into()
    }

    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let mut schema = T::json_schema(generator);
        let text = json!({ "type": "string", "description": "The sentence people read." });
        match schema.ensure_object().entry("properties") {
            Entry::Occupied(mut p) => {
                if let Some(p) = p.get_mut().as_object_mut() {
                    p.insert("text".into(), text);
                }
            }
            Entry::Vacant(v) => {
                v.insert(json!({ "text": text }));
            }
        }
        let required = schema
            .ensure_object()
            .entry("required")
            .or_insert_with(|| json!([]));
        if let Some(r) = required.as_array_mut() {
            r.push(json!("text"));
        }
        schema
    }
}

#[derive(Serialize)]
struct WithText<'a, T> {
    #[serde(flatten)]
    value: &'a T,
    text: String,
}

impl<'a, T: fmt::Display> WithText<'a, T> {
    fn of(value: &'a T) -> WithText<'a, T> {
        WithText {
            value,
            text: value.to_string(),
        }
    }
}

/// 0-based team indices shown 1-based: `[1, 3]`.
struct Counted<'a>(&'a [usize]);

impl fmt::Display for Counted<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ones: Vec<usize> = self.0.iter().map(|i| i + 1).collect();
        write!(f, "{ones:?}")
    }
}

/// Bodies as a list: `robot 1, payload`.
struct Bodies<'a>(&'a [Body]);

impl fmt::Display for Bodies<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, b) in self.0.iter().enumerate() {
            if k > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{b}")?;
        }
        Ok(())
    }
}

/// A measured number with `digits` decimals, or `NaN` when it was not finite.
struct Measured(Option<f64>, usize);

impl fmt::Display for Measured {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(v) => write!(f, "{v:.*}", self.1),
            None => write!(f, "NaN"),
        }
    }
}

/// `v` when finite: measured values are stored as JSON numbers, which have no NaN.
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{Value, json};

    fn command() -> VehicleCommand {
        VehicleCommand {
            vehicle: 1,
            command: CommandKind::SetMode(Px4Mode::Offboard),
            outcome: CommandOutcome::TimedOut { attempts: 4 },
        }
    }

    fn every_reason() -> Vec<HoldReason> {
        let failsafes = [
            FailsafeReason::VehicleLost { vehicle: 1 },
            FailsafeReason::LeftOffboard {
                vehicle: 0,
                mode: Some(Px4Mode::Hold),
            },
            FailsafeReason::LeftOffboard {
                vehicle: 0,
                mode: Some(Px4Mode::Other { main: 4, sub: 9 }),
            },
            FailsafeReason::MotionCaptureLost {
                bodies: vec![Body::Robot(2), Body::Payload],
            },
            FailsafeReason::OffboardTimeout {
                vehicles: vec![0, 2],
            },
            FailsafeReason::ConeMargin {
                margin: Some(-0.081),
                min_margin: -0.05,
            },
            FailsafeReason::ConeMargin {
                margin: None,
                min_margin: -0.05,
            },
            FailsafeReason::CableSlack {
                cable: 1,
                distance_m: 0.95,
                length_m: 1.0,
                tolerance_m: 0.02,
            },
            FailsafeReason::Tension {
                tension_n: Some(3.1),
                limit_n: 2.94,
            },
            FailsafeReason::PathFollowing {
                error: "bad".into(),
            },
            FailsafeReason::RobotLaw {
                robot: 2,
                error: "bad".into(),
            },
            FailsafeReason::Setpoint {
                vehicle: 0,
                error: "bad".into(),
            },
            FailsafeReason::Command(command()),
        ];
        let preflight = [
            PreflightFailure::NotConnected {
                vehicle: 0,
                link: LinkState::Waiting,
            },
            PreflightFailure::NoMotionCapture {
                bodies: vec![Body::Payload],
                never_seen: vec!["payload".into()],
            },
            PreflightFailure::AwayFromStart {
                robot: 1,
                distance_m: 0.5,
                tolerance_m: 0.3,
            },
            PreflightFailure::NotArmed { vehicles: vec![1] },
            PreflightFailure::Command(VehicleCommand {
                vehicle: 2,
                command: CommandKind::Arm,
                outcome: CommandOutcome::Denied { result: 2 },
            }),
            PreflightFailure::ParameterWrong(WrongParameter {
                vehicle: 1,
                param: LabParam::Ekf2HgtRef,
                value: ParamValue::Int(1),
                expected: Expectation::OneOf { values: vec![3] },
            }),
            PreflightFailure::ParameterWrong(WrongParameter {
                vehicle: 0,
                param: LabParam::ComOfLossT,
                value: ParamValue::NotFinite,
                expected: Expectation::Interval {
                    min: 0.0,
                    max: 1.0,
                    min_open: true,
                    max_open: false,
                },
            }),
            PreflightFailure::ParameterUnread {
                vehicle: 2,
                params: vec![LabParam::MpcThrHover, LabParam::ThrMdlFac],
            },
            PreflightFailure::NoEstimatorStatus { vehicle: 1 },
            PreflightFailure::EstimatorUnhealthy {
                vehicle: 0,
                missing: vec![EstimatorFlag::PosHorizRel],
                faults: vec![EstimatorFlag::AccelError],
            },
        ];
        failsafes
            .into_iter()
            .map(HoldReason::Failsafe)
            .chain(preflight.into_iter().map(HoldReason::Preflight))
            .chain([
                HoldReason::Aborted,
                HoldReason::Terminated,
                HoldReason::Interrupted {
                    phase: MissionPhase::Following,
                },
                HoldReason::Legacy {
                    message: "vehicle 2 lost (no heartbeat)".into(),
                },
            ])
            .collect()
    }

    /// `value` through [`with_text`] and back; returns the JSON.
    fn round_trip<T>(value: &T) -> Value
    where
        T: Serialize + fmt::Display + serde::de::DeserializeOwned + PartialEq + fmt::Debug,
    {
        let json = with_text(value, serde_json::value::Serializer).unwrap();
        assert_eq!(json["text"], value.to_string(), "{json}");
        let back: T = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(&back, value, "{json}");
        json
    }

    #[test]
    fn every_reason_round_trips_through_json_with_its_text() {
        for reason in every_reason() {
            let json = round_trip(&reason);
            assert!(json["cause"].is_string(), "{json}");
        }
    }

    #[test]
    fn every_event_round_trips_through_json_with_its_text() {
        let mut events = vec![
            EventKind::EndReached {
                largest_error_m: 0.031,
                timed_out: true,
            },
            EventKind::Arming { vehicle: 2 },
            EventKind::ThrustPrior {
                vehicle: 1,
                hover_thrust: 0.46,
                curve_factor: 0.3,
            },
            EventKind::Command(command()),
            EventKind::Legacy {
                message: "Pending -> Preflight".into(),
            },
            EventKind::PhaseChanged {
                from: MissionPhase::Streaming,
                to: MissionPhase::EnteringOffboard,
                reason: None,
            },
        ];
        events.extend(every_reason().into_iter().map(|r| EventKind::PhaseChanged {
            from: MissionPhase::Following,
            to: MissionPhase::Failsafe,
            reason: Some(r),
        }));
        for e in &events {
            round_trip(e);
        }
    }

    #[test]
    fn the_json_is_flat_and_tagged() {
        let reason = HoldReason::Failsafe(FailsafeReason::Command(command()));
        let json = with_text(&reason, serde_json::value::Serializer).unwrap();
        assert_eq!(
            json,
            json!({
                "cause": "failsafe", "kind": "command", "vehicle": 1,
                "command": "set_mode", "mode": "offboard",
                "outcome": "timed_out", "attempts": 4,
                "text": "vehicle 2: set mode OFFBOARD not acknowledged after 4 attempts",
            })
        );
        let lost = HoldReason::Failsafe(FailsafeReason::VehicleLost { vehicle: 1 });
        assert_eq!(
            serde_json::to_value(&lost).unwrap(),
            json!({"cause": "failsafe", "kind": "vehicle_lost", "vehicle": 1})
        );
        // The sentences keep the wording of the text reasons they replace (a lost vehicle's
        // says what loses it since liveness counts every frame, not only heartbeats).
        assert_eq!(lost.to_string(), "vehicle 2 lost (nothing heard from it)");
        assert_eq!(
            serde_json::to_value(HoldReason::Aborted).unwrap(),
            json!({"cause": "aborted"})
        );
    }
}
