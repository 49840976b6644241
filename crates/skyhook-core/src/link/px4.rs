//! PX4's flight modes as they travel in HEARTBEAT.custom_mode and MAV_CMD_DO_SET_MODE:
//! main mode in bits 16-23, sub mode (for AUTO) in bits 24-31.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// PX4 main mode numbers (px4_custom_mode.h).
pub mod main_mode {
    /// Manual.
    pub const MANUAL: u8 = 1;
    /// Altitude control.
    pub const ALTCTL: u8 = 2;
    /// Position control.
    pub const POSCTL: u8 = 3;
    /// Auto (sub modes below).
    pub const AUTO: u8 = 4;
    /// Acro.
    pub const ACRO: u8 = 5;
    /// Offboard.
    pub const OFFBOARD: u8 = 6;
    /// Stabilized.
    pub const STABILIZED: u8 = 7;
}

/// PX4 AUTO sub mode numbers.
pub mod auto_sub_mode {
    /// Ready.
    pub const READY: u8 = 1;
    /// Take-off.
    pub const TAKEOFF: u8 = 2;
    /// Loiter, shown as "Hold".
    pub const LOITER: u8 = 3;
    /// Mission.
    pub const MISSION: u8 = 4;
    /// Return to launch.
    pub const RTL: u8 = 5;
    /// Land.
    pub const LAND: u8 = 6;
}

/// The modes this system uses, plus whatever else a vehicle reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum Px4Mode {
    /// AUTO.LOITER: hold position.
    Hold,
    /// OFFBOARD: follow the ground station's setpoints.
    Offboard,
    /// AUTO.LAND.
    Land,
    /// AUTO.TAKEOFF.
    Takeoff,
    /// POSCTL.
    Position,
    /// MANUAL.
    Manual,
    /// Any other combination.
    Other {
        /// Main mode.
        main: u8,
        /// Sub mode.
        sub: u8,
    },
}

impl Px4Mode {
    /// Decodes HEARTBEAT.custom_mode.
    pub fn from_custom_mode(custom_mode: u32) -> Px4Mode {
        let main = ((custom_mode >> 16) & 0xff) as u8;
        let sub = ((custom_mode >> 24) & 0xff) as u8;
        Px4Mode::from_main_sub(main, sub)
    }

    /// From main and sub mode numbers.
    pub fn from_main_sub(main: u8, sub: u8) -> Px4Mode {
        match (main, sub) {
            (main_mode::OFFBOARD, _) => Px4Mode::Offboard,
            (main_mode::AUTO, auto_sub_mode::LOITER) => Px4Mode::Hold,
            (main_mode::AUTO, auto_sub_mode::LAND) => Px4Mode::Land,
            (main_mode::AUTO, auto_sub_mode::TAKEOFF) => Px4Mode::Takeoff,
            (main_mode::POSCTL, _) => Px4Mode::Position,
            (main_mode::MANUAL, _) => Px4Mode::Manual,
            (main, sub) => Px4Mode::Other { main, sub },
        }
    }

    /// (main, sub) mode numbers.
    pub fn main_sub(self) -> (u8, u8) {
        match self {
            Px4Mode::Hold => (main_mode::AUTO, auto_sub_mode::LOITER),
            Px4Mode::Offboard => (main_mode::OFFBOARD, 0),
            Px4Mode::Land => (main_mode::AUTO, auto_sub_mode::LAND),
            Px4Mode::Takeoff => (main_mode::AUTO, auto_sub_mode::TAKEOFF),
            Px4Mode::Position => (main_mode::POSCTL, 0),
            Px4Mode::Manual => (main_mode::MANUAL, 0),
            Px4Mode::Other { main, sub } => (main, sub),
        }
    }

    /// HEARTBEAT.custom_mode of this mode.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        ((main as u32) << 16) | ((sub as u32) << 24)
    }

    /// param1..3 of MAV_CMD_DO_SET_MODE selecting this mode: (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    /// main, sub).
    pub fn set_mode_params(self) -> [f32; 3] {
        let (main, sub) = self.main_sub();
        [1.0, main as f32, sub as f32]
    }

    /// The mode a MAV_CMD_DO_SET_MODE asks for (the vehicle side of
    /// [`Px4Mode::set_mode_params`]): param1 must carry MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    /// param2 is the main mode, param3 the sub mode. `None` when the flag is missing or a value
    /// is not a byte.
    pub fn from_set_mode_params(param1: f32, param2: f32, param3: f32) -> Option<Px4Mode> {
        let byte = |v: f32| {
            let r = v.round();
            (r.is_finite() && (0.0..=255.0).contains(&r)).then_some(r as u8)
        };
        if byte(param1)? & 1 == 0 {
            return None;
        }
        Some(Px4Mode::from_main_sub(byte(param2)?, byte(param3)?))
    }

    /// The name PX4's ground stations show.
    pub fn name(self) -> String {
        match self {
            Px4Mode::Hold => "HOLD".into(),
            Px4Mode::Offboard => "OFFBOARD".into(),
            Px4Mode::Land => "LAND".into(),
            Px4Mode::Takeoff => "TAKEOFF".into(),
            Px4Mode::Position => "POSCTL".into(),
            Px4Mode::Manual => "MANUAL".into(),
            Px4Mode::Other { main, sub } => format!("MODE({main}.{sub})"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_round_trips() {
        for m in [
            Px4Mode::Hold,
            Px4Mode::Offboard,
            Px4Mode::Land,
            Px4Mode::Takeoff,
            Px4Mode::Position,
            Px4Mode::Manual,
            Px4Mode::Other { main: 4, sub: 4 },
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), m);
        }
        // PX4 OFFBOARD is main mode 6 in bits 16-23.
        assert_eq!(Px4Mode::Offboard.custom_mode(), 6 << 16);
        assert_eq!(Px4Mode::Hold.custom_mode(), (4 << 16) | (3 << 24));
        assert_eq!(Px4Mode::Offboard.set_mode_params(), [1.0, 6.0, 0.0]);
        for m in [Px4Mode::Hold, Px4Mode::Offboard, Px4Mode::Land] {
            let [a, b, c] = m.set_mode_params();
            assert_eq!(Px4Mode::from_set_mode_params(a, b, c), Some(m));
        }
        assert_eq!(Px4Mode::from_set_mode_params(0.0, 6.0, 0.0), None);
        assert_eq!(Px4Mode::from_set_mode_params(1.0, f32::NAN, 0.0), None);
        assert_eq!(Px4Mode::from_set_mode_params(1.0, 300.0, 0.0), None);
    }
}
