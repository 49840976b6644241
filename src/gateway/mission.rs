//! What a mission looks like from outside the gateway: its phase, progress, metrics and why it
//! stopped; the telemetry snapshot the gateway publishes; and the [`MissionControl`] interface
//! the operator API drives. The executor that flies missions implements it. Reasons and events
//! are the typed outcomes of [`crate::gateway::outcome`].

use crate::gateway::commands::CommandOutcome;
use crate::gateway::operator::{OperatorCommand, OperatorError};
use crate::gateway::outcome::{self, EventKind, HoldReason};
use crate::gateway::registry::VehicleState;
use crate::gateway::team::{TeamCommand, TeamError, TerminationStatus};
use crate::gateway::track::{StepSample, VehicleSetpoint};
use crate::mechanics::EulerPose;
use crate::planning::Plan;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The phases of a mission. A hover start: pending, preflight, streaming, entering_offboard,
/// following, completed. A ground start: pending, preflight, arming, takeoff, tension, lift,
/// climb, following, descend, set_down, release, landing, disarm, completed. Outside the order:
/// holding (the team holds in the air, waiting for the operator), failsafe, aborted,
/// interrupted, failed; those but holding are final, and so is completed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MissionPhase {
    /// Accepted, not started yet.
    Pending,
    /// Checking links, arming state and the start configuration.
    Preflight,
    /// Ground start: setpoints streaming, OFFBOARD asked while disarmed, then arming.
    Arming,
    /// Ground start: up from the floor, cables slack, to the pre-tension configuration; each
    /// vehicle's hover thrust estimated there.
    Takeoff,
    /// Ground start: taking up the slack over the resting payload.
    Tension,
    /// Ground start: rising until motion capture sees the payload off the floor.
    Lift,
    /// Ground start: to the plan's first configuration.
    Climb,
    /// Streaming setpoints before asking for OFFBOARD (PX4 needs > 2 Hz for ~1 s).
    Streaming,
    /// Waiting for every vehicle to acknowledge OFFBOARD.
    EnteringOffboard,
    /// Following the plan.
    Following,
    /// Ground start: from the plan's last configuration down to just above the floor.
    Descend,
    /// Ground start: lowering until motion capture sees the payload on the floor.
    SetDown,
    /// Ground start: slackening the cables over the payload resting on the floor.
    Release,
    /// Ground start: to the landing layout around the payload, onto the floor.
    Landing,
    /// Ground start: every vehicle on the floor, disarming.
    Disarm,
    /// Ground start: the team holds in the air (a failsafe or the operator's abort while
    /// flying), waiting for the operator to resume or to set down and land. Not final.
    Holding,
    /// Reached the end of the plan; holding the final configuration.
    Completed,
    /// A team failsafe fired: every vehicle holds where it is.
    Failsafe,
    /// The operator aborted: every vehicle holds where it is.
    Aborted,
    /// The process stopped while the mission was flying (set by the store on restart).
    Interrupted,
    /// Preflight failed (a vehicle not connected or not armable, the team too far from the
    /// plan's start): nothing was flown.
    Failed,
}

impl MissionPhase {
    /// The phase's JSON name, e.g. `entering_offboard` (also its `Display`).
    pub fn name(self) -> &'static str {
        match self {
            MissionPhase::Pending => "pending",
            MissionPhase::Preflight => "preflight",
            MissionPhase::Streaming => "streaming",
            MissionPhase::EnteringOffboard => "entering_offboard",
            MissionPhase::Arming => "arming",
            MissionPhase::Takeoff => "takeoff",
            MissionPhase::Tension => "tension",
            MissionPhase::Lift => "lift",
            MissionPhase::Climb => "climb",
            MissionPhase::Following => "following",
            MissionPhase::Descend => "descend",
            MissionPhase::SetDown => "set_down",
            MissionPhase::Release => "release",
            MissionPhase::Landing => "landing",
            MissionPhase::Disarm => "disarm",
            MissionPhase::Holding => "holding",
            MissionPhase::Completed => "completed",
            MissionPhase::Failsafe => "failsafe",
            MissionPhase::Aborted => "aborted",
            MissionPhase::Interrupted => "interrupted",
            MissionPhase::Failed => "failed",
        }
    }

    /// True for phases after which nothing more happens.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            MissionPhase::Completed
                | MissionPhase::Failsafe
                | MissionPhase::Aborted
                | MissionPhase::Interrupted
                | MissionPhase::Failed
        )
    }
}

impl std::fmt::Display for MissionPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The paper's Table 1 columns and the other figures recorded while flying.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MissionMetrics {
    /// RMS cross-track robot error (m): each robot's distance from its position on the planned
    /// path at the closest point q(s*) of the path to the measured configuration.
    pub robot_rms_m: f64,
    /// RMS along-track robot error (m): each robot's distance along the plan between where the
    /// closest point puts it, q_i(s*), and where the time-indexed reference puts it,
    /// q_i(s_ref(t)), s_ref advancing at the path speed from the start of following (the lag).
    #[serde(default)]
    pub robot_along_track_rms_m: f64,
    /// RMS distance of the payload's centre of mass from its reference (m): the equilibrium of
    /// the planned configuration q(s*) (the direct problem), at the same progress s*.
    pub payload_com_rms_m: f64,
    /// RMS angle between the payload's attitude and its reference (deg).
    pub payload_orientation_rms_deg: f64,
    /// Smallest cone margin of the measured robots' equilibrium while following.
    pub min_cone_margin: Option<f64>,
    /// Largest cable tension estimated while following (N).
    pub max_tension_n: f64,
    /// Setpoint rate achieved per vehicle while following (Hz).
    pub setpoint_hz: Vec<f64>,
    /// Time spent following (s).
    pub duration_s: f64,
    /// Control steps the metrics were averaged over.
    pub samples: u64,
}

/// One line of a mission's log. JSON: `{"t_s": 5.05, "event": {"kind": "phase_changed", ...,
/// "text": "following -> failsafe: vehicle 2 lost (nothing heard from it)"}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MissionEvent {
    /// When (s on the gateway clock).
    pub t_s: f64,
    /// What happened; serialized with its sentence as `text`.
    #[serde(serialize_with = "outcome::with_text")]
    #[schemars(with = "outcome::Texted<EventKind>")]
    pub event: EventKind,
}

/// A mission's state as the API and the dashboard see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MissionStatus {
    /// Mission id (given by whoever started it).
    pub id: String,
    /// Current phase.
    pub phase: MissionPhase,
    /// Progress s along the plan, in [0, waypoints - 1].
    pub progress_s: f64,
    /// Number of planned poses in the plan (see `PlannedWaypoint::trajectory_s` to map the
    /// progress back to the trajectory's waypoints); 0 for a recovery, which has no plan.
    pub waypoints: usize,
    /// Metrics so far.
    pub metrics: MissionMetrics,
    /// Why the team holds (`failsafe`, `aborted`), why preflight failed (`failed`) or why the
    /// mission stopped (`interrupted`); `recovery` throughout a recovery mission (a team found
    /// airborne and landed, also once `completed`); `null` otherwise. Serialized with its sentence as `text`.
    #[serde(serialize_with = "outcome::option_with_text")]
    #[schemars(with = "Option<outcome::Texted<HoldReason>>")]
    pub hold_reason: Option<HoldReason>,
    /// Path of the mission's tlog.
    pub tlog: Option<String>,
    /// Frames the mission's tlog could not write (a full disk, ...): the tlog misses that many.
    #[serde(default)]
    pub tlog_write_errors: u64,
    /// Phase transitions and other notable events, oldest first.
    pub events: Vec<MissionEvent>,
}

/// Payload telemetry: measured and desired pose and what the mechanics say about them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PayloadTelemetry {
    /// Pose from motion capture (instantaneous: it swings).
    pub measured: Option<EulerPose>,
    /// The reference at the current progress s*: the equilibrium of the planned configuration
    /// q(s*).
    pub desired: Option<EulerPose>,
    /// Cable tensions the statics predict at the measured configuration (N).
    pub tensions_n: Option<[f64; 3]>,
    /// Cone margin of the measured robots about the measured (instantaneous) payload pose.
    pub cone_margin: Option<f64>,
    /// Cone margin of the measured robots' equilibrium (the direct problem at the measured
    /// robot positions): what the team failsafe tests. `None` without a rigid equilibrium.
    #[serde(default)]
    pub equilibrium_cone_margin: Option<f64>,
}

/// What the gateway publishes at the telemetry rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Telemetry {
    /// Gateway clock (s).
    pub time_s: f64,
    /// Every vehicle's state.
    pub vehicles: Vec<VehicleState>,
    /// Robot positions from motion capture (m, world), per vehicle.
    pub robots_m: Vec<Option<[f64; 3]>>,
    /// Robot goals the control law is driving to (m, world), per vehicle.
    pub robot_goals_m: Vec<Option<[f64; 3]>>,
    /// The time-indexed reference q_i(s_ref(t)) of each robot (m, world), per vehicle.
    #[serde(default)]
    pub robot_references_m: Vec<Option<[f64; 3]>>,
    /// The payload.
    pub payload: PayloadTelemetry,
    /// The current (or last) mission.
    pub mission: Option<MissionStatus>,
    /// The flying mission's last control step (errors, tensions, cone coordinates...); null
    /// without a mission driving the vehicles.
    #[serde(default)]
    pub step: Option<StepSample>,
    /// Per vehicle: the attitude setpoint last sent and the setpoint rate now.
    #[serde(default)]
    pub setpoints: Vec<VehicleSetpoint>,
    /// Each stock ground station attached through `gcs.forward`: frames forwarded to it, what
    /// it sent, taken and refused per kind (empty without any).
    #[serde(default)]
    pub gcs: Vec<crate::gateway::gcs::GcsStatus>,
}

/// Why a mission could not be started or aborted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    /// Another mission is flying.
    #[error("mission `{0}` is already flying")]
    Busy(String),
    /// No mission with this id is flying.
    #[error("mission `{0}` is not flying")]
    NotActive(String),
    /// The plan cannot be flown with this team (wrong number of robots, empty plan...).
    #[error("plan cannot be flown: {0}")]
    BadPlan(String),
    /// The gateway is not running.
    #[error("the gateway is not running")]
    Unavailable,
}

/// An emergency stop on its way: the mission it ended and, per vehicle (system id), where its
/// command's outcome arrives, or why it was not sent.
#[derive(Debug)]
pub struct PendingTermination {
    /// The mission the stop ended, if one was flying.
    pub mission: Option<String>,
    /// Per vehicle, in the config's order.
    pub vehicles: Vec<(
        u8,
        Result<tokio::sync::oneshot::Receiver<CommandOutcome>, TerminationStatus>,
    )>,
}

/// The interface the operator API uses to fly missions. Implemented by the gateway's handle
/// ([`crate::gateway::runtime::GatewayHandle`]); the flying happens on the gateway's own thread.
/// `telemetry` and `subscribe` return at once; the other calls wait for the gateway thread's
/// answer (a millisecond normally, at most 2 s), so async callers should run them on a blocking
/// pool.
pub trait MissionControl: Send + Sync {
    /// Starts flying `plan` as mission `id`. Only one mission flies at a time.
    fn start(&self, id: String, plan: Arc<Plan>) -> Result<(), MissionError>;
    /// Aborts mission `id`: the team holds where it is.
    fn abort(&self, id: &str) -> Result<(), MissionError>;
    /// Sends the operator's `command` to the vehicle `system_id` after the interlock of
    /// [`crate::gateway::operator::check`] (`force` overrides it). The receiver yields the
    /// vehicle's outcome once it acknowledged or the retries ran out (at most
    /// `network.command_timeout_s` x (`network.command_retries` + 1) later); it closes if the
    /// gateway stops first.
    fn vehicle_command(
        &self,
        system_id: u8,
        command: OperatorCommand,
        force: bool,
    ) -> Result<tokio::sync::oneshot::Receiver<CommandOutcome>, OperatorError>;
    /// The operator's `command` to a team the mission holds in the air (land: set the payload
    /// down and land; resume): the mission's id when it was taken.
    fn team_command(&self, command: TeamCommand) -> Result<String, TeamError>;
    /// The operator's land with no mission flying ([`TeamError::NoMission`] from
    /// [`MissionControl::team_command`]): the team found airborne (every vehicle connected
    /// and armed, motion capture fresh, the payload off the floor) is adopted as the recovery
    /// mission `id` (no plan) and landed (see
    /// [`crate::gateway::station::GroundStation::recover`]). Refused with the reason: not
    /// airborne ([`TeamError::NotAirborne`]: nothing to land), a vehicle lost or motion
    /// capture stale, parameters not read yet.
    fn recover(&self, id: String) -> Result<(), TeamError>;
    /// The operator's emergency stop: flight termination to every connected, armed vehicle;
    /// the flying mission ends `aborted` (reason `terminated`) and nothing is streamed after
    /// it. Each sent command's outcome arrives on its receiver like
    /// [`MissionControl::vehicle_command`]'s.
    fn terminate(&self) -> Result<PendingTermination, TeamError>;
    /// The latest telemetry snapshot.
    fn telemetry(&self) -> Arc<Telemetry>;
    /// A receiver that sees every new snapshot (slow readers skip to the newest).
    fn subscribe(&self) -> tokio::sync::watch::Receiver<Arc<Telemetry>>;
}

#[cfg(test)]
mod tests {
    use super::MissionPhase;

    #[test]
    fn phase_names_are_the_json_names() {
        use MissionPhase::*;
        for phase in [
            Pending,
            Preflight,
            Streaming,
            EnteringOffboard,
            Following,
            Completed,
            Failsafe,
            Aborted,
            Interrupted,
            Failed,
        ] {
            let json = serde_json::to_value(phase).unwrap();
            assert_eq!(json.as_str(), Some(phase.name()));
            assert_eq!(phase.to_string(), phase.name());
        }
    }
}
