//! Command frames: COMMAND_LONG requests both ends of a vehicle link build (the ground station
//! sends them, the simulator's tests forge them): arm, disarm, set a PX4 mode, land, flight
//! termination.

use super::common::{COMMAND_LONG_DATA, MavCmd};
use super::px4::Px4Mode;

/// What a command asks of which vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRequest {
    /// MAV_CMD.
    pub command: MavCmd,
    /// param1..param7.
    pub params: [f32; 7],
    /// Target system id (the vehicle).
    pub target_system: u8,
    /// Target component id (1 = autopilot).
    pub target_component: u8,
}

impl CommandRequest {
    fn new(command: MavCmd, params: [f32; 7], target_system: u8, target_component: u8) -> Self {
        CommandRequest {
            command,
            params,
            target_system,
            target_component,
        }
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM with param1 = 1.
    pub fn arm(target_system: u8, target_component: u8) -> CommandRequest {
        let p = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        Self::new(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            p,
            target_system,
            target_component,
        )
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM with param1 = 0.
    pub fn disarm(target_system: u8, target_component: u8) -> CommandRequest {
        let p = [0.0; 7];
        Self::new(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            p,
            target_system,
            target_component,
        )
    }

    /// MAV_CMD_DO_SET_MODE selecting a PX4 mode (param1 = custom mode enabled, param2 = main
    /// mode, param3 = sub mode).
    pub fn set_mode(mode: Px4Mode, target_system: u8, target_component: u8) -> CommandRequest {
        let [p1, p2, p3] = mode.set_mode_params();
        let p = [p1, p2, p3, 0.0, 0.0, 0.0, 0.0];
        Self::new(
            MavCmd::MAV_CMD_DO_SET_MODE,
            p,
            target_system,
            target_component,
        )
    }

    /// MAV_CMD_NAV_LAND where the vehicle is (latitude, longitude, altitude NaN: "current").
    pub fn land(target_system: u8, target_component: u8) -> CommandRequest {
        let p = [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
        Self::new(MavCmd::MAV_CMD_NAV_LAND, p, target_system, target_component)
    }

    /// MAV_CMD_DO_FLIGHTTERMINATION with param1 = 1: every motor stops for good (PX4 accepts it
    /// from an armed vehicle only: commander/Commander.cpp, `VEHICLE_CMD_DO_FLIGHTTERMINATION`).
    pub fn flight_termination(target_system: u8, target_component: u8) -> CommandRequest {
        let p = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        Self::new(
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
            p,
            target_system,
            target_component,
        )
    }

    /// True when this is a DO_SET_MODE selecting `mode`.
    pub fn selects_mode(&self, mode: Px4Mode) -> bool {
        let [_, main, sub] = mode.set_mode_params();
        self.command == MavCmd::MAV_CMD_DO_SET_MODE
            && self.params[1] == main
            && self.params[2] == sub
    }

    /// The COMMAND_LONG for attempt `attempt` (0 first; MAVLink's `confirmation` counts resends).
    pub fn to_message(&self, attempt: u32) -> COMMAND_LONG_DATA {
        let p = self.params;
        COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: self.command,
            target_system: self.target_system,
            target_component: self.target_component,
            confirmation: attempt.min(255) as u8,
        }
    }
}
