//! PX4 flight modes as MAVLink carries them.
//!
//! PX4 packs its mode into HEARTBEAT `custom_mode` as `main_mode << 16 | sub_mode << 24` (the low
//! 16 bits are unused) and sets MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in `base_mode`. A mode change
//! is MAV_CMD_DO_SET_MODE with param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), param2 = main mode,
//! param3 = sub mode (PX4 `px4_custom_mode.h`, `Commander::handle_command`).

/// PX4 main mode MANUAL.
pub const MAIN_MANUAL: u8 = 1;
/// PX4 main mode ALTCTL (altitude control).
pub const MAIN_ALTCTL: u8 = 2;
/// PX4 main mode POSCTL (position control).
pub const MAIN_POSCTL: u8 = 3;
/// PX4 main mode AUTO (sub mode selects LOITER, LAND, ...).
pub const MAIN_AUTO: u8 = 4;
/// PX4 main mode ACRO.
pub const MAIN_ACRO: u8 = 5;
/// PX4 main mode OFFBOARD.
pub const MAIN_OFFBOARD: u8 = 6;
/// PX4 main mode STABILIZED.
pub const MAIN_STABILIZED: u8 = 7;

/// PX4 AUTO sub mode READY.
pub const AUTO_READY: u8 = 1;
/// PX4 AUTO sub mode TAKEOFF.
pub const AUTO_TAKEOFF: u8 = 2;
/// PX4 AUTO sub mode LOITER (QGroundControl's "Hold").
pub const AUTO_LOITER: u8 = 3;
/// PX4 AUTO sub mode MISSION.
pub const AUTO_MISSION: u8 = 4;
/// PX4 AUTO sub mode RTL (return to launch).
pub const AUTO_RTL: u8 = 5;
/// PX4 AUTO sub mode LAND.
pub const AUTO_LAND: u8 = 6;

/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE param1 for PX4 custom modes.
pub const CUSTOM_MODE_ENABLED: u8 = 1;

/// A PX4 flight mode: main mode and (for AUTO) sub mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Px4Mode {
    /// Main mode (`MAIN_*`).
    pub main: u8,
    /// Sub mode (`AUTO_*` under AUTO, otherwise 0).
    pub sub: u8,
}

impl Px4Mode {
    /// AUTO.LOITER, shown as "Hold": hold the current position.
    pub const HOLD: Px4Mode = Px4Mode {
        main: MAIN_AUTO,
        sub: AUTO_LOITER,
    };
    /// OFFBOARD: follow setpoints streamed by an external computer.
    pub const OFFBOARD: Px4Mode = Px4Mode {
        main: MAIN_OFFBOARD,
        sub: 0,
    };
    /// AUTO.LAND: descend and disarm on touch-down.
    pub const LAND: Px4Mode = Px4Mode {
        main: MAIN_AUTO,
        sub: AUTO_LAND,
    };

    /// HEARTBEAT `custom_mode`: `main << 16 | sub << 24`.
    pub fn custom_mode(self) -> u32 {
        (u32::from(self.main) << 16) | (u32::from(self.sub) << 24)
    }

    /// The mode in a HEARTBEAT `custom_mode`.
    pub fn from_custom_mode(custom_mode: u32) -> Px4Mode {
        Px4Mode {
            main: ((custom_mode >> 16) & 0xFF) as u8,
            sub: ((custom_mode >> 24) & 0xFF) as u8,
        }
    }

    /// DO_SET_MODE parameters (param1, param2, param3) that request this mode.
    pub fn set_mode_params(self) -> [f32; 3] {
        [
            f32::from(CUSTOM_MODE_ENABLED),
            f32::from(self.main),
            f32::from(self.sub),
        ]
    }

    /// The mode a DO_SET_MODE requests, or `None` when param1 lacks
    /// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or a value is not a byte. A non-AUTO request keeps its
    /// sub mode only where PX4 defines one; AUTO without a sub mode is MISSION, as in PX4.
    pub fn from_set_mode_params(param1: f32, param2: f32, param3: f32) -> Option<Px4Mode> {
        let byte = |v: f32| {
            let r = v.round();
            (r.is_finite() && (0.0..=255.0).contains(&r)).then_some(r as u8)
        };
        let base = byte(param1)?;
        if base & CUSTOM_MODE_ENABLED == 0 {
            return None;
        }
        let main = byte(param2)?;
        let sub = byte(param3)?;
        Some(match main {
            MAIN_AUTO if sub == 0 => Px4Mode {
                main,
                sub: AUTO_MISSION,
            },
            MAIN_AUTO | MAIN_POSCTL => Px4Mode { main, sub },
            _ => Px4Mode { main, sub: 0 },
        })
    }

    /// The name QGroundControl shows, e.g. `"HOLD"`, `"OFFBOARD"`, `"LAND"`; `"UNKNOWN"` else.
    pub fn name(self) -> &'static str {
        match (self.main, self.sub) {
            (MAIN_MANUAL, _) => "MANUAL",
            (MAIN_ALTCTL, _) => "ALTCTL",
            (MAIN_POSCTL, _) => "POSCTL",
            (MAIN_ACRO, _) => "ACRO",
            (MAIN_OFFBOARD, _) => "OFFBOARD",
            (MAIN_STABILIZED, _) => "STABILIZED",
            (MAIN_AUTO, AUTO_READY) => "READY",
            (MAIN_AUTO, AUTO_TAKEOFF) => "TAKEOFF",
            (MAIN_AUTO, AUTO_LOITER) => "HOLD",
            (MAIN_AUTO, AUTO_MISSION) => "MISSION",
            (MAIN_AUTO, AUTO_RTL) => "RTL",
            (MAIN_AUTO, AUTO_LAND) => "LAND",
            _ => "UNKNOWN",
        }
    }
}

impl std::fmt::Display for Px4Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encodings_match_px4() {
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 6 << 16);
        assert_eq!(Px4Mode::HOLD.custom_mode(), (4 << 16) | (3 << 24));
        assert_eq!(Px4Mode::LAND.custom_mode(), (4 << 16) | (6 << 24));
        for m in [Px4Mode::HOLD, Px4Mode::OFFBOARD, Px4Mode::LAND] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), m);
            let [p1, p2, p3] = m.set_mode_params();
            assert_eq!(Px4Mode::from_set_mode_params(p1, p2, p3), Some(m));
        }
        assert_eq!(Px4Mode::from_set_mode_params(0.0, 6.0, 0.0), None);
        assert_eq!(Px4Mode::from_set_mode_params(1.0, f32::NAN, 0.0), None);
        assert_eq!(Px4Mode::from_set_mode_params(1.0, 300.0, 0.0), None);
        assert_eq!(
            Px4Mode::from_set_mode_params(1.0, 4.0, 0.0).unwrap().name(),
            "MISSION"
        );
        assert_eq!(Px4Mode::HOLD.to_string(), "HOLD");
    }
}
