//! The operator's commands to the whole team (`POST /api/v1/team/land`, `/team/resume`,
//! `/team/terminate`): what each asks, why one is refused, and which vehicles an emergency stop
//! reaches.
//!
//! Pure: the station applies a [`TeamCommand`] to its mission's executor (a team holding in the
//! air lands or resumes as one), and sends flight termination through its tracker like any
//! other command.

use crate::gateway::commands::{CommandOutcome, CommandRequest};
use crate::gateway::flight::NotAirborne;
use crate::gateway::mission::{MissionError, MissionPhase};
use crate::gateway::outcome::{FailsafeReason, PreflightFailure};
use crate::gateway::registry::{LinkState, VehicleState};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// What the operator asks of a team the mission holds in the air.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TeamCommand {
    /// Set the payload down where the team is, then land and disarm. With no mission, a
    /// recovery of the team found airborne ([`crate::gateway::station::GroundStation::recover`]).
    Land,
    /// Go back to what the hold interrupted (takeoff, lift, climb, following, descent or
    /// landing: [`crate::gateway::flight::Resume`]), from where the team is.
    Resume,
}

impl fmt::Display for TeamCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TeamCommand::Land => "land",
            TeamCommand::Resume => "resume",
        })
    }
}

/// Why a team command was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeamError {
    /// No mission drives the vehicles: nothing holds the team.
    #[error("no mission is flying the team")]
    NoMission,
    /// The mission is not holding the team in the air (only a hold of a mission from the
    /// ground can be resumed or landed; a hover start ends in PX4's HOLD).
    #[error("mission `{mission}` is {phase}, not holding the team: nothing to {command}")]
    NotHolding {
        /// The mission's id.
        mission: String,
        /// Its phase.
        phase: MissionPhase,
        /// The command refused.
        command: TeamCommand,
    },
    /// The mission holds the team, but it cannot be flown while `reason` stands (a vehicle
    /// lost, motion capture stale): the team holds on.
    #[error("mission `{mission}` cannot {command} the team while this stands: {reason}")]
    CannotFly {
        /// The mission's id.
        mission: String,
        /// The command refused.
        command: TeamCommand,
        /// The fault that stands.
        reason: FailsafeReason,
    },
    /// No mission flies and the team is not airborne carrying the payload: nothing to land
    /// (a land with no mission starts a recovery only for a team found airborne).
    #[error("no mission is flying the team and it is not airborne: nothing to land ({0})")]
    NotAirborne(NotAirborne),
    /// No mission flies; the team found airborne cannot be flown while `reason` stands (a
    /// vehicle lost, motion capture stale): no recovery starts, as a hold would refuse.
    #[error(
        "no mission is flying the team, and the team found airborne cannot be landed while \
         this stands: {reason}"
    )]
    AirborneCannotFly {
        /// The fault that stands.
        reason: FailsafeReason,
    },
    /// No mission flies; the team found airborne cannot be flown yet: a vehicle's lab
    /// parameters unread or wrong, or its estimator unhealthy (as a preflight judges them;
    /// the thrust parameters make each vehicle's thrust map).
    #[error("no mission is flying the team, and the team found airborne cannot be landed yet: {0}")]
    AirborneNotReady(PreflightFailure),
    /// No mission flies; a recovery mission could not be made (never with a validated
    /// configuration of three vehicles).
    #[error("no recovery mission: {0}")]
    NoRecovery(MissionError),
    /// The gateway is not running.
    #[error("the gateway is not running")]
    Unavailable,
}

/// What became of the emergency stop for one vehicle, short of its outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TerminationStatus {
    /// MAV_CMD_DO_FLIGHTTERMINATION was sent (its outcome beside it).
    Sent,
    /// Not sent: the vehicle's link is not up.
    NotConnected,
    /// Not sent: the vehicle is disarmed, its motors already stopped (PX4 denies termination
    /// of a disarmed vehicle).
    Disarmed,
    /// Not sent: a termination to this vehicle still waits for its acknowledgement.
    Busy,
}

/// The emergency stop as one vehicle saw it, as the API answers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct VehicleTermination {
    /// The vehicle's system id.
    pub system_id: u8,
    /// Sent, or why not.
    pub status: TerminationStatus,
    /// How the command ended when it was sent (`accepted`, `denied` with the MAV_RESULT,
    /// `timed_out` with the attempts); absent when it was not sent.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<CommandOutcome>,
}

/// `POST /api/v1/team/terminate`'s answer: every vehicle of the team, in the config's order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct TerminationReport {
    /// The mission the stop ended, if one was flying.
    pub mission: Option<String>,
    /// Each vehicle's part.
    pub vehicles: Vec<VehicleTermination>,
}

/// Which vehicles an emergency stop is sent to: every connected, armed one (its index and
/// request); the others with why not.
pub fn termination_targets(
    vehicles: &[VehicleState],
    component_ids: &[u8],
) -> Vec<(usize, Result<CommandRequest, TerminationStatus>)> {
    vehicles
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let target = if v.link != LinkState::Connected {
                Err(TerminationStatus::NotConnected)
            } else if !v.armed {
                Err(TerminationStatus::Disarmed)
            } else {
                let component = component_ids.get(i).copied().unwrap_or(1);
                Ok(CommandRequest::flight_termination(v.system_id, component))
            };
            (i, target)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gateway::commands::CommandKind;

    fn vehicle(i: usize, link: LinkState, armed: bool) -> VehicleState {
        let mut v = VehicleState::new(i, i as u8 + 1);
        v.link = link;
        v.armed = armed;
        v
    }

    #[test]
    fn termination_goes_to_every_connected_armed_vehicle_only() {
        let team = [
            vehicle(0, LinkState::Connected, true),
            vehicle(1, LinkState::Lost, true),
            vehicle(2, LinkState::Connected, false),
        ];
        let targets = termination_targets(&team, &[1, 1, 7]);
        assert_eq!(targets.len(), 3);
        let (i, first) = &targets[0];
        let request = first.as_ref().expect("connected and armed");
        assert_eq!(*i, 0);
        assert_eq!(request.target_system, 1);
        assert_eq!(CommandKind::of(request), CommandKind::FlightTermination);
        assert_eq!(targets[1].1, Err(TerminationStatus::NotConnected));
        assert_eq!(targets[2].1, Err(TerminationStatus::Disarmed));
        // The component comes from the vehicle's own config.
        let armed = [vehicle(0, LinkState::Connected, true)];
        let t = termination_targets(&armed, &[7]);
        assert_eq!(t[0].1.as_ref().unwrap().target_component, 7);
    }

    #[test]
    fn a_vehicle_termination_is_flat_json_and_reads_back() {
        let sent = VehicleTermination {
            system_id: 2,
            status: TerminationStatus::Sent,
            outcome: Some(CommandOutcome::Denied { result: 4 }),
        };
        let v = serde_json::to_value(sent).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"system_id": 2, "status": "sent", "outcome": "denied", "result": 4})
        );
        assert_eq!(
            serde_json::from_value::<VehicleTermination>(v).unwrap(),
            sent
        );
        let skipped = VehicleTermination {
            system_id: 3,
            status: TerminationStatus::Disarmed,
            outcome: None,
        };
        let v = serde_json::to_value(skipped).unwrap();
        assert_eq!(v, serde_json::json!({"system_id": 3, "status": "disarmed"}));
        assert_eq!(
            serde_json::from_value::<VehicleTermination>(v).unwrap(),
            skipped
        );
    }

    #[test]
    fn refusals_name_the_mission_its_phase_and_the_command() {
        let e = TeamError::NotHolding {
            mission: "msn_1".into(),
            phase: MissionPhase::Following,
            command: TeamCommand::Resume,
        };
        assert_eq!(
            e.to_string(),
            "mission `msn_1` is following, not holding the team: nothing to resume"
        );
    }
}
