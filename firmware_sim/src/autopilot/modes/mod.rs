//! Flight modes as PX4's commander has them: navigation states, what each needs to run
//! (commander/ModeUtil/mode_requirements.cpp), the user's intended mode and its changes
//! (UserModeIntention.cpp), arming checks (Commander.cpp `arm()`,
//! HealthAndArmingChecks/checks/modeCheck.cpp) and, in [`failsafe`], the failsafe state
//! machine that picks the mode actually flown.
//!
//! - A mode change is accepted whatever the conditions while disarmed; armed, only into a mode
//!   that can run now. Nothing leaves TERMINATION.
//! - Arming (MAVLink arming always runs the checks, even forced) needs the current mode's
//!   requirements met and the mode not one that prevents arming (RTL, LAND, DESCEND,
//!   TERMINATION, ...). HOLD needs attitude, a local and a global position and an altitude;
//!   OFFBOARD needs attitude, angular velocity and the offboard signal only.
//! - On disarm the intended mode returns to the last one chosen that does not prevent arming.

pub mod failsafe;

use skyhook_core::link::px4::{Px4Mode, auto_sub_mode, main_mode};

/// PX4's navigation states, the modes the vehicle can be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NavState {
    /// MANUAL (on a multicopter: stabilized attitude, throttle from the sticks).
    Manual,
    /// ALTCTL: altitude held, attitude from the sticks.
    Altitude,
    /// POSCTL: position held, moved by the sticks.
    Position,
    /// AUTO.MISSION.
    Mission,
    /// AUTO.LOITER, shown as Hold.
    Hold,
    /// AUTO.RTL.
    Return,
    /// ACRO: body rates from the sticks.
    Acro,
    /// DESCEND: level, descending, no position needed.
    Descend,
    /// TERMINATION: motors off, for good.
    Termination,
    /// OFFBOARD.
    Offboard,
    /// STABILIZED.
    Stabilized,
    /// AUTO.TAKEOFF.
    Takeoff,
    /// AUTO.LAND.
    Land,
    /// AUTO.FOLLOW_TARGET.
    FollowTarget,
    /// AUTO.PRECLAND.
    Precland,
}

/// What a MAV_CMD_DO_SET_MODE (or SET_MODE) asks for, as Commander decodes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeRequest {
    /// A navigation state.
    Mode(NavState),
    /// Nothing PX4 maps to a mode (unknown main mode, no custom flag and no known base flag):
    /// accepted without a change.
    Nothing,
    /// AUTO with a sub mode PX4 does not support: refused ("Unsupported auto mode").
    UnsupportedAuto,
}

/// `base_mode` flags of DO_SET_MODE param1.
mod base_flags {
    pub const CUSTOM_MODE_ENABLED: u8 = 1;
    pub const AUTO_ENABLED: u8 = 4;
    pub const GUIDED_ENABLED: u8 = 8;
    pub const STABILIZE_ENABLED: u8 = 16;
    pub const MANUAL_INPUT_ENABLED: u8 = 64;
}

/// AUTO sub modes beyond those `skyhook_core` names.
mod more_sub_modes {
    pub const FOLLOW_TARGET: u8 = 8;
    pub const PRECLAND: u8 = 9;
}

impl NavState {
    /// The mode DO_SET_MODE (base mode, custom main mode, custom sub mode) asks for
    /// (Commander.cpp `handle_command`, VEHICLE_CMD_DO_SET_MODE).
    pub fn from_set_mode(base: u8, main: u8, sub: u8) -> ModeRequest {
        use base_flags::*;
        if base & CUSTOM_MODE_ENABLED != 0 {
            return match main {
                main_mode::MANUAL => ModeRequest::Mode(NavState::Manual),
                main_mode::ALTCTL => ModeRequest::Mode(NavState::Altitude),
                main_mode::POSCTL => ModeRequest::Mode(NavState::Position),
                main_mode::AUTO => Self::auto_sub(sub),
                main_mode::ACRO => ModeRequest::Mode(NavState::Acro),
                main_mode::STABILIZED => ModeRequest::Mode(NavState::Stabilized),
                main_mode::OFFBOARD => ModeRequest::Mode(NavState::Offboard),
                _ => ModeRequest::Nothing,
            };
        }
        if base & AUTO_ENABLED != 0 {
            ModeRequest::Mode(NavState::Mission)
        } else if base & MANUAL_INPUT_ENABLED != 0 {
            ModeRequest::Mode(if base & GUIDED_ENABLED != 0 {
                NavState::Position
            } else if base & STABILIZE_ENABLED != 0 {
                NavState::Stabilized
            } else {
                NavState::Manual
            })
        } else {
            ModeRequest::Nothing
        }
    }

    fn auto_sub(sub: u8) -> ModeRequest {
        match sub {
            0 | auto_sub_mode::MISSION => ModeRequest::Mode(NavState::Mission),
            auto_sub_mode::LOITER => ModeRequest::Mode(NavState::Hold),
            auto_sub_mode::RTL => ModeRequest::Mode(NavState::Return),
            auto_sub_mode::TAKEOFF => ModeRequest::Mode(NavState::Takeoff),
            auto_sub_mode::LAND => ModeRequest::Mode(NavState::Land),
            more_sub_modes::FOLLOW_TARGET => ModeRequest::Mode(NavState::FollowTarget),
            more_sub_modes::PRECLAND => ModeRequest::Mode(NavState::Precland),
            _ => ModeRequest::UnsupportedAuto,
        }
    }

    /// (main, sub) custom mode of HEARTBEAT (px4_custom_mode.h `get_px4_custom_mode`).
    pub fn main_sub(self) -> (u8, u8) {
        match self {
            NavState::Manual | NavState::Termination => (main_mode::MANUAL, 0),
            NavState::Altitude => (main_mode::ALTCTL, 0),
            NavState::Position => (main_mode::POSCTL, 0),
            NavState::Mission => (main_mode::AUTO, auto_sub_mode::MISSION),
            NavState::Hold => (main_mode::AUTO, auto_sub_mode::LOITER),
            NavState::Return => (main_mode::AUTO, auto_sub_mode::RTL),
            NavState::Acro => (main_mode::ACRO, 0),
            NavState::Descend | NavState::Land => (main_mode::AUTO, auto_sub_mode::LAND),
            NavState::Offboard => (main_mode::OFFBOARD, 0),
            NavState::Stabilized => (main_mode::STABILIZED, 0),
            NavState::Takeoff => (main_mode::AUTO, auto_sub_mode::TAKEOFF),
            NavState::FollowTarget => (main_mode::AUTO, more_sub_modes::FOLLOW_TARGET),
            NavState::Precland => (main_mode::AUTO, more_sub_modes::PRECLAND),
        }
    }

    /// The mode as a ground station decodes HEARTBEAT.custom_mode.
    pub fn px4_mode(self) -> Px4Mode {
        let (main, sub) = self.main_sub();
        Px4Mode::from_main_sub(main, sub)
    }

    /// HEARTBEAT.custom_mode.
    pub fn custom_mode(self) -> u32 {
        self.px4_mode().custom_mode()
    }

    /// The name PX4's messages use.
    pub fn name(self) -> &'static str {
        match self {
            NavState::Manual => "Manual",
            NavState::Altitude => "Altitude",
            NavState::Position => "Position",
            NavState::Mission => "Mission",
            NavState::Hold => "Hold",
            NavState::Return => "Return",
            NavState::Acro => "Acro",
            NavState::Descend => "Descend",
            NavState::Termination => "Termination",
            NavState::Offboard => "Offboard",
            NavState::Stabilized => "Stabilized",
            NavState::Takeoff => "Takeoff",
            NavState::Land => "Land",
            NavState::FollowTarget => "Follow Target",
            NavState::Precland => "Precision Landing",
        }
    }

    /// An autopilot mode (HEARTBEAT base_mode AUTO | GUIDED).
    pub fn is_auto(self) -> bool {
        matches!(
            self,
            NavState::Mission
                | NavState::Hold
                | NavState::Return
                | NavState::Takeoff
                | NavState::Land
                | NavState::Descend
                | NavState::FollowTarget
                | NavState::Precland
                | NavState::Offboard
        )
    }

    /// The mode controls the vertical speed (PX4 `flag_control_climb_rate_enabled`).
    pub fn controls_climb_rate(self) -> bool {
        matches!(
            self,
            NavState::Altitude
                | NavState::Position
                | NavState::Mission
                | NavState::Hold
                | NavState::Return
                | NavState::Takeoff
                | NavState::Land
                | NavState::Descend
                | NavState::FollowTarget
                | NavState::Precland
        )
    }

    /// What the mode needs (mode_requirements.cpp, rotary wing).
    pub fn requirements(self) -> Requirements {
        use Requirement::*;
        let r: &[Requirement] = match self {
            NavState::Manual => &[ManualControl],
            NavState::Altitude => &[AngularVelocity, Attitude, LocalAltitude, ManualControl],
            NavState::Position => &[
                AngularVelocity,
                Attitude,
                LocalAltitude,
                LocalPosition,
                ManualControl,
            ],
            NavState::Mission => &[
                AngularVelocity,
                Attitude,
                GlobalPosition,
                LocalPosition,
                LocalAltitude,
                Mission,
            ],
            NavState::Hold => &[
                AngularVelocity,
                Attitude,
                GlobalPosition,
                LocalPosition,
                LocalAltitude,
            ],
            NavState::Return => &[
                AngularVelocity,
                Attitude,
                GlobalPosition,
                LocalPosition,
                LocalAltitude,
                HomePosition,
                PreventsArming,
            ],
            NavState::Acro => &[AngularVelocity, ManualControl],
            NavState::Descend => &[AngularVelocity, Attitude, PreventsArming],
            NavState::Termination => &[PreventsArming],
            NavState::Offboard => &[AngularVelocity, Attitude, OffboardSignal],
            NavState::Stabilized => &[AngularVelocity, Attitude, ManualControl],
            NavState::Takeoff => &[AngularVelocity, Attitude, LocalAltitude, LocalPosition],
            NavState::Land => &[
                AngularVelocity,
                Attitude,
                LocalAltitude,
                LocalPosition,
                PreventsArming,
            ],
            // PX4 runs these from a target the simulator never has (a follow target, a
            // landing target sensor): they never can run here.
            NavState::FollowTarget | NavState::Precland => &[
                AngularVelocity,
                Attitude,
                LocalPosition,
                LocalAltitude,
                PreventsArming,
                Unavailable,
            ],
        };
        Requirements(r.iter().fold(0, |m, q| m | q.bit()))
    }
}

/// One mode requirement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requirement {
    /// Valid angular velocity.
    AngularVelocity,
    /// Valid attitude.
    Attitude,
    /// Valid local position.
    LocalPosition,
    /// Valid global position.
    GlobalPosition,
    /// Valid local altitude.
    LocalAltitude,
    /// A mission.
    Mission,
    /// The offboard signal.
    OffboardSignal,
    /// A home position.
    HomePosition,
    /// Manual control.
    ManualControl,
    /// Something the simulator never provides.
    Unavailable,
    /// The mode prevents arming.
    PreventsArming,
}

impl Requirement {
    const ALL: [Requirement; 11] = [
        Requirement::AngularVelocity,
        Requirement::Attitude,
        Requirement::LocalPosition,
        Requirement::GlobalPosition,
        Requirement::LocalAltitude,
        Requirement::Mission,
        Requirement::OffboardSignal,
        Requirement::HomePosition,
        Requirement::ManualControl,
        Requirement::Unavailable,
        Requirement::PreventsArming,
    ];

    fn bit(self) -> u16 {
        1 << self as u16
    }

    /// PX4's message when the requirement is not met (modeCheck.cpp events).
    pub fn message(self) -> &'static str {
        match self {
            Requirement::AngularVelocity => "Angular velocity not valid",
            Requirement::Attitude => "No valid attitude estimate",
            Requirement::LocalPosition => "No valid local position estimate",
            Requirement::GlobalPosition => "No valid global position estimate",
            Requirement::LocalAltitude => "No valid altitude estimate",
            Requirement::Mission => "No mission available",
            Requirement::OffboardSignal => "No offboard signal",
            Requirement::HomePosition => "Home position not set",
            Requirement::ManualControl => "No manual control input",
            Requirement::Unavailable => "Mode not available",
            Requirement::PreventsArming => "Mode not suitable for arming",
        }
    }
}

/// A set of [`Requirement`]s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Requirements(u16);

impl Requirements {
    /// The set contains `r`.
    pub fn contains(self, r: Requirement) -> bool {
        self.0 & r.bit() != 0
    }
}

/// The conditions the requirements are judged on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conditions {
    /// Attitude estimate valid.
    pub attitude: bool,
    /// Angular velocity valid.
    pub angular_velocity: bool,
    /// Local position valid.
    pub local_position: bool,
    /// Global position valid.
    pub global_position: bool,
    /// Local altitude valid.
    pub local_altitude: bool,
    /// Home position set.
    pub home_position: bool,
    /// A fresh offboard setpoint (newer than COM_OF_LOSS_T).
    pub offboard_signal: bool,
    /// Manual control available (COM_RC_IN_MODE = 4: not needed, counts as available).
    pub manual_control: bool,
    /// The ground-station link is up (a GCS heartbeat within COM_DL_LOSS_T).
    pub gcs_connected: bool,
}

impl Conditions {
    /// Every condition met (for tests that take some away).
    #[cfg(test)]
    pub(crate) fn all_met() -> Conditions {
        Conditions {
            attitude: true,
            angular_velocity: true,
            local_position: true,
            global_position: true,
            local_altitude: true,
            home_position: true,
            offboard_signal: true,
            manual_control: true,
            gcs_connected: true,
        }
    }

    fn meets(&self, r: Requirement) -> bool {
        match r {
            Requirement::AngularVelocity => self.angular_velocity,
            Requirement::Attitude => self.attitude,
            Requirement::LocalPosition => self.local_position,
            Requirement::GlobalPosition => self.global_position,
            Requirement::LocalAltitude => self.local_altitude,
            Requirement::Mission => false,
            Requirement::OffboardSignal => self.offboard_signal,
            Requirement::HomePosition => self.home_position,
            Requirement::ManualControl => self.manual_control,
            Requirement::Unavailable => false,
            Requirement::PreventsArming => true,
        }
    }

    /// The first requirement of `mode` not met (manual control excluded: the failsafe's
    /// `modeCanRun`), if any.
    pub fn failsafe_can_run(&self, mode: NavState) -> Result<(), Requirement> {
        self.first_unmet(mode, false)
    }

    /// The first requirement of `mode` not met, manual control included (the health checks'
    /// `canRun`, for mode changes).
    pub fn can_run(&self, mode: NavState) -> Result<(), Requirement> {
        self.first_unmet(mode, true)
    }

    fn first_unmet(&self, mode: NavState, with_manual: bool) -> Result<(), Requirement> {
        let req = mode.requirements();
        for r in Requirement::ALL {
            let skip = r == Requirement::ManualControl && !with_manual;
            if req.contains(r) && !skip && !self.meets(r) {
                return Err(r);
            }
        }
        Ok(())
    }
}

/// Why arming is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmRefusal {
    /// The current mode's requirement is not met (or it prevents arming).
    Mode(Requirement),
    /// Neither manual control nor a ground-station link (rcAndDataLinkCheck.cpp).
    NoDataLink,
}

impl ArmRefusal {
    /// PX4's preflight message.
    pub fn message(self) -> &'static str {
        match self {
            ArmRefusal::Mode(r) => r.message(),
            ArmRefusal::NoDataLink => "No connection to the ground control station",
        }
    }
}

/// The commander's mode and arming state.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeState {
    intention: NavState,
    after_disarm: NavState,
    armed: bool,
    armed_at_s: Option<f64>,
    taken_off: bool,
}

impl ModeState {
    /// In `mode`, armed or not.
    pub fn new(mode: NavState, armed: bool) -> ModeState {
        ModeState {
            intention: mode,
            after_disarm: if mode.requirements().contains(Requirement::PreventsArming) {
                NavState::Hold
            } else {
                mode
            },
            armed,
            armed_at_s: armed.then_some(0.0),
            taken_off: armed,
        }
    }

    /// The mode the user asked for last.
    pub fn intention(&self) -> NavState {
        self.intention
    }

    /// Motors armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// When the vehicle was armed (s), if armed.
    pub fn armed_at_s(&self) -> Option<f64> {
        self.armed_at_s
    }

    /// The land detector has said "not landed" since arming.
    pub fn taken_off(&self) -> bool {
        self.taken_off
    }

    /// Records that the vehicle has left the ground since arming.
    pub fn set_taken_off(&mut self) {
        self.taken_off = true;
    }

    /// A user mode change to `mode` in the flown mode `current` (UserModeIntention::change):
    /// accepted while disarmed, armed only into a mode that can run; never out of TERMINATION.
    pub fn request(
        &mut self,
        mode: NavState,
        current: NavState,
        cond: &Conditions,
    ) -> Result<(), Option<Requirement>> {
        if current == NavState::Termination {
            return Err(None);
        }
        if self.armed {
            cond.can_run(mode).map_err(Some)?;
        }
        self.intention = mode;
        let prevents = mode.requirements().contains(Requirement::PreventsArming);
        if (!prevents && mode != NavState::Takeoff) || mode == NavState::Termination {
            self.after_disarm = mode;
        }
        Ok(())
    }

    /// Forces the intended mode (a takeoff that finished switches to Hold, as the navigator
    /// does).
    pub fn set_intention(&mut self, mode: NavState) {
        self.intention = mode;
    }

    /// The arming checks of the current mode `current` (always run for MAVLink arming).
    pub fn arm_check(&self, current: NavState, cond: &Conditions) -> Result<(), ArmRefusal> {
        cond.can_run(current).map_err(ArmRefusal::Mode)?;
        if current.requirements().contains(Requirement::PreventsArming) {
            return Err(ArmRefusal::Mode(Requirement::PreventsArming));
        }
        // RC is optional; without manual control a ground-station link is required.
        if !cond.manual_control && !cond.gcs_connected {
            return Err(ArmRefusal::NoDataLink);
        }
        Ok(())
    }

    /// Arms at `now_s`.
    pub fn arm(&mut self, now_s: f64) {
        self.armed = true;
        self.armed_at_s = Some(now_s);
        self.taken_off = false;
    }

    /// Disarms; the intended mode returns to the last one that does not prevent arming.
    pub fn disarm(&mut self) {
        self.armed = false;
        self.armed_at_s = None;
        self.taken_off = false;
        self.intention = self.after_disarm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_mode_decodes_like_commander() {
        use ModeRequest::*;
        assert_eq!(NavState::from_set_mode(1, 6, 0), Mode(NavState::Offboard));
        assert_eq!(NavState::from_set_mode(1, 4, 3), Mode(NavState::Hold));
        assert_eq!(NavState::from_set_mode(1, 4, 0), Mode(NavState::Mission));
        assert_eq!(NavState::from_set_mode(1, 4, 1), UnsupportedAuto);
        assert_eq!(NavState::from_set_mode(1, 42, 0), Nothing);
        assert_eq!(NavState::from_set_mode(0, 6, 0), Nothing);
        assert_eq!(
            NavState::from_set_mode(64 | 8, 0, 0),
            Mode(NavState::Position)
        );
        for n in [
            NavState::Hold,
            NavState::Offboard,
            NavState::Land,
            NavState::Takeoff,
            NavState::Return,
            NavState::Position,
        ] {
            let (main, sub) = n.main_sub();
            assert_eq!(NavState::from_set_mode(1, main, sub), Mode(n));
        }
        assert_eq!(NavState::Descend.px4_mode(), Px4Mode::Land);
        assert_eq!(NavState::Hold.px4_mode(), Px4Mode::Hold);
    }

    #[test]
    fn requirements_are_px4s() {
        let mut c = Conditions::all_met();
        c.global_position = false;
        assert_eq!(c.can_run(NavState::Hold), Err(Requirement::GlobalPosition));
        assert_eq!(c.can_run(NavState::Offboard), Ok(()));
        c.local_position = false;
        c.offboard_signal = false;
        assert_eq!(
            c.can_run(NavState::Offboard),
            Err(Requirement::OffboardSignal)
        );
        assert_eq!(c.can_run(NavState::Descend), Ok(()));
        assert_eq!(c.can_run(NavState::Land), Err(Requirement::LocalPosition));
        c.manual_control = false;
        assert_eq!(
            c.can_run(NavState::Stabilized),
            Err(Requirement::ManualControl)
        );
        assert_eq!(c.failsafe_can_run(NavState::Stabilized), Ok(()));
    }

    #[test]
    fn mode_changes_while_disarmed_are_free_and_disarm_returns_to_an_armable_mode() {
        let mut c = Conditions::all_met();
        c.local_position = false;
        c.global_position = false;
        let mut m = ModeState::new(NavState::Hold, false);
        assert_eq!(m.request(NavState::Offboard, NavState::Hold, &c), Ok(()));
        assert_eq!(m.request(NavState::Land, NavState::Offboard, &c), Ok(()));
        assert_eq!(m.intention(), NavState::Land);
        assert_eq!(
            m.arm_check(NavState::Land, &c),
            Err(ArmRefusal::Mode(Requirement::LocalPosition))
        );
        m.request(NavState::Offboard, NavState::Land, &c).unwrap();
        m.arm(1.0);
        assert_eq!(
            m.request(NavState::Hold, NavState::Offboard, &c),
            Err(Some(Requirement::LocalPosition))
        );
        m.request(NavState::Land, NavState::Offboard, &Conditions::all_met())
            .unwrap();
        m.disarm();
        assert_eq!(m.intention(), NavState::Offboard);
        m.request(NavState::Termination, NavState::Offboard, &c)
            .unwrap();
        assert_eq!(
            m.request(NavState::Hold, NavState::Termination, &c),
            Err(None)
        );
    }
}
