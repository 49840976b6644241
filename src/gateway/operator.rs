//! The operator's commands to one vehicle (`POST /api/v1/vehicles/{system_id}/command`): what
//! may be sent, and the interlock that refuses what would hurt a team tied to its payload.
//!
//! Pure: the station judges a request against its vehicles' states and whether a mission holds
//! them, then submits the command through its tracker like any other (retries, ACK matching).

use crate::gateway::commands::{CommandOutcome, CommandRequest};
use crate::gateway::registry::{LandedState, LinkState, VehicleState};
use crate::link::px4::Px4Mode;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A command the operator may send to one vehicle. JSON: `"arm"`, `"disarm"`, `"land"`,
/// `"hold"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum OperatorCommand {
    /// MAV_CMD_COMPONENT_ARM_DISARM (arm): PX4's arming checks apply.
    Arm,
    /// MAV_CMD_COMPONENT_ARM_DISARM (disarm): PX4 refuses in flight unless forced on its side;
    /// this station never sends the forcing magic number.
    Disarm,
    /// MAV_CMD_NAV_LAND: land where it is.
    Land,
    /// MAV_CMD_DO_SET_MODE to HOLD (AUTO.LOITER).
    Hold,
}

impl OperatorCommand {
    /// The MAVLink command for the vehicle `system_id`, component `component_id`.
    pub fn request(self, system_id: u8, component_id: u8) -> CommandRequest {
        match self {
            OperatorCommand::Arm => CommandRequest::arm(system_id, component_id),
            OperatorCommand::Disarm => CommandRequest::disarm(system_id, component_id),
            OperatorCommand::Land => CommandRequest::land(system_id, component_id),
            OperatorCommand::Hold => {
                CommandRequest::set_mode(Px4Mode::Hold, system_id, component_id)
            }
        }
    }

    /// Whether sending this to one vehicle of an airborne team tied to its payload takes the
    /// others' load off or drags them down: disarming drops it, landing pulls the payload and
    /// the others towards the floor, HOLD stops it while the others fly on.
    fn splits_the_team(self) -> bool {
        match self {
            OperatorCommand::Arm => false,
            OperatorCommand::Disarm | OperatorCommand::Land | OperatorCommand::Hold => true,
        }
    }
}

impl fmt::Display for OperatorCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            OperatorCommand::Arm => "arm",
            OperatorCommand::Disarm => "disarm",
            OperatorCommand::Land => "land",
            OperatorCommand::Hold => "hold",
        })
    }
}

/// Why an operator's command was not sent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OperatorError {
    /// No vehicle of the team has this system id.
    #[error("no vehicle with system id {system_id} in the team")]
    UnknownVehicle {
        /// The system id asked for.
        system_id: u8,
    },
    /// The vehicle's link is not up: nothing would hear the command.
    #[error("vehicle {system_id} is not connected ({link})")]
    NotConnected {
        /// The vehicle's system id.
        system_id: u8,
        /// Its link state.
        link: LinkState,
    },
    /// The interlock: the command would split an airborne team tied to its payload; it needs
    /// `force`.
    #[error(
        "{command} on vehicle {system_id} alone would split a team that is airborne and tied \
         to its payload ({why}); send it with force to do it anyway"
    )]
    Interlock {
        /// The vehicle's system id.
        system_id: u8,
        /// The command refused.
        command: OperatorCommand,
        /// What makes the team airborne.
        why: Airborne,
    },
    /// The same command to this vehicle still waits for its acknowledgement.
    #[error("{command} to vehicle {system_id} is still waiting for its acknowledgement")]
    Busy {
        /// The vehicle's system id.
        system_id: u8,
        /// The command.
        command: OperatorCommand,
    },
    /// The gateway is not running, or stopped before the command ended.
    #[error("the gateway is not running")]
    Unavailable,
}

/// What makes the station treat the team as airborne and tied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Airborne {
    /// A mission holds the vehicles (flying it, or holding the team after it).
    MissionActive,
    /// A vehicle's land detector says it is not on the ground (its system id).
    NotLanded(u8),
}

impl fmt::Display for Airborne {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Airborne::MissionActive => write!(f, "a mission holds the team"),
            Airborne::NotLanded(id) => write!(f, "vehicle {id} is not landed"),
        }
    }
}

/// How an operator's command ended, as the API answers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct OperatorOutcome {
    /// The vehicle's system id.
    pub system_id: u8,
    /// The command sent.
    pub command: OperatorCommand,
    /// How it ended (`accepted`, `denied` with the MAV_RESULT, `timed_out` with the attempts).
    #[serde(flatten)]
    pub outcome: CommandOutcome,
}

/// Whether the team counts as airborne and tied: a mission holds it, or a vehicle whose land
/// detector reports anything but on-ground (a vehicle that never reported is judged by its
/// armed flag: armed counts as airborne, since PX4 disarms on the ground soon after landing).
pub fn airborne(vehicles: &[VehicleState], mission_active: bool) -> Option<Airborne> {
    if mission_active {
        return Some(Airborne::MissionActive);
    }
    vehicles.iter().find_map(|v| {
        let up = match v.landed_state {
            Some(LandedState::OnGround) => false,
            Some(LandedState::Undefined) | None => v.armed,
            Some(LandedState::InAir | LandedState::Takeoff | LandedState::Landing) => true,
        };
        up.then_some(Airborne::NotLanded(v.system_id))
    })
}

/// Judges `command` to the vehicle `system_id`: its [`CommandRequest`] when it may be sent,
/// else why not. `force` overrides the interlock, never a missing vehicle or link.
pub fn check(
    vehicles: &[VehicleState],
    component_ids: &[u8],
    mission_active: bool,
    system_id: u8,
    command: OperatorCommand,
    force: bool,
) -> Result<(usize, CommandRequest), OperatorError> {
    let i = vehicles
        .iter()
        .position(|v| v.system_id == system_id)
        .ok_or(OperatorError::UnknownVehicle { system_id })?;
    let v = &vehicles[i];
    if v.link != LinkState::Connected {
        return Err(OperatorError::NotConnected {
            system_id,
            link: v.link,
        });
    }
    if command.splits_the_team()
        && !force
        && let Some(why) = airborne(vehicles, mission_active)
    {
        return Err(OperatorError::Interlock {
            system_id,
            command,
            why,
        });
    }
    let component = component_ids.get(i).copied().unwrap_or(1);
    Ok((i, command.request(system_id, component)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn team(landed: Option<LandedState>, armed: bool) -> Vec<VehicleState> {
        (0..3)
            .map(|i| {
                let mut v = VehicleState::new(i, i as u8 + 1);
                v.link = LinkState::Connected;
                v.armed = armed;
                v.landed_state = landed;
                v
            })
            .collect()
    }

    const COMPONENTS: [u8; 3] = [1, 1, 1];

    #[test]
    fn on_the_ground_every_command_goes_to_its_vehicle() {
        let t = team(Some(LandedState::OnGround), false);
        for c in [
            OperatorCommand::Arm,
            OperatorCommand::Disarm,
            OperatorCommand::Land,
            OperatorCommand::Hold,
        ] {
            let (i, req) = check(&t, &COMPONENTS, false, 2, c, false).unwrap();
            assert_eq!(i, 1);
            // (Unused params are NaN, so compare what identifies the command.)
            assert_eq!(req.command, c.request(2, 1).command);
            assert_eq!((req.target_system, req.target_component), (2, 1));
        }
    }

    #[test]
    fn an_airborne_team_needs_force_to_split() {
        let t = team(Some(LandedState::InAir), true);
        let e = check(&t, &COMPONENTS, false, 3, OperatorCommand::Disarm, false).unwrap_err();
        assert_eq!(
            e,
            OperatorError::Interlock {
                system_id: 3,
                command: OperatorCommand::Disarm,
                why: Airborne::NotLanded(1),
            }
        );
        assert!(e.to_string().contains("force"), "{e}");
        for c in [OperatorCommand::Land, OperatorCommand::Hold] {
            assert!(matches!(
                check(&t, &COMPONENTS, false, 3, c, false),
                Err(OperatorError::Interlock { .. })
            ));
            assert!(check(&t, &COMPONENTS, false, 3, c, true).is_ok());
        }
        // Arming splits nothing.
        assert!(check(&t, &COMPONENTS, false, 3, OperatorCommand::Arm, false).is_ok());
    }

    #[test]
    fn a_mission_holding_the_team_counts_as_airborne() {
        let t = team(Some(LandedState::OnGround), false);
        assert_eq!(airborne(&t, true), Some(Airborne::MissionActive));
        assert!(matches!(
            check(&t, &COMPONENTS, true, 1, OperatorCommand::Hold, false),
            Err(OperatorError::Interlock {
                why: Airborne::MissionActive,
                ..
            })
        ));
    }

    #[test]
    fn without_a_land_detector_armed_counts_as_airborne() {
        assert_eq!(airborne(&team(None, false), false), None);
        assert_eq!(
            airborne(&team(None, true), false),
            Some(Airborne::NotLanded(1))
        );
        assert_eq!(
            airborne(&team(Some(LandedState::Undefined), true), false),
            Some(Airborne::NotLanded(1))
        );
        assert_eq!(
            airborne(&team(Some(LandedState::Takeoff), false), false),
            Some(Airborne::NotLanded(1))
        );
    }

    #[test]
    fn unknown_vehicles_and_dead_links_are_refused_even_forced() {
        let mut t = team(Some(LandedState::OnGround), false);
        assert_eq!(
            check(&t, &COMPONENTS, false, 9, OperatorCommand::Arm, true),
            Err(OperatorError::UnknownVehicle { system_id: 9 })
        );
        t[0].link = LinkState::Lost;
        assert_eq!(
            check(&t, &COMPONENTS, false, 1, OperatorCommand::Arm, true),
            Err(OperatorError::NotConnected {
                system_id: 1,
                link: LinkState::Lost
            })
        );
    }

    #[test]
    fn outcomes_serialize_flat() {
        let o = OperatorOutcome {
            system_id: 2,
            command: OperatorCommand::Arm,
            outcome: CommandOutcome::Denied { result: 1 },
        };
        assert_eq!(
            serde_json::to_value(o).unwrap(),
            serde_json::json!({"system_id": 2, "command": "arm", "outcome": "denied", "result": 1})
        );
        assert_eq!(OperatorCommand::Hold.to_string(), "hold");
    }
}
