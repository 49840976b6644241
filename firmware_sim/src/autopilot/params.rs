//! The autopilot's parameters, served over the MAVLink parameter protocol as PX4 serves them
//! (src/modules/mavlink/mavlink_parameters.cpp).
//!
//! Names, types and defaults follow PX4 where PX4 has the parameter; the identified model of
//! Sect. 6.1 uses a `SIM_` prefix. Integers travel with PX4's byte-wise encoding
//! (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): the i32 bits in the f32 field. As on PX4,
//! PARAM_SET has no range check, a value of the wrong type is dropped, an unknown name gets a
//! PARAM_ERROR, and the new value is echoed in a PARAM_VALUE. Parameters PX4 reads only at boot
//! (`EKF2_HGT_REF`, `EKF2_EV_DELAY`, `MAV_SYS_ID`, `MAV_TYPE`) store the new value and keep
//! acting on the boot value: the simulator never reboots. The simulator refuses only what would
//! break its own physics: non-finite values, and identified-model values the integrator cannot
//! fly (`check_vehicle_model`, which also bounds `MC_YAW_P`).

use crate::config::{AutopilotConfig, SimConfig};
use crate::physics::QuadModel;
use skyhook_core::config::GRAVITY_M_S2;

/// A parameter's wire type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// MAV_PARAM_TYPE_REAL32.
    Real,
    /// MAV_PARAM_TYPE_INT32.
    Int,
}

/// When a new value takes effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effect {
    /// At once.
    Live,
    /// At the next boot (PX4 `reboot_required`): stored and echoed, the boot value stays in use.
    AtReboot,
}

/// Declares the parameter table: variant, MAVLink name, wire type, effect, documentation.
macro_rules! params {
    ($( $(#[$doc:meta])* $variant:ident = $name:literal, $kind:ident, $effect:ident; )+) => {
        /// The parameters, in PARAM_VALUE index order.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum Param {
            $( $(#[$doc])* $variant ),+
        }

        impl Param {
            /// Every parameter in index order.
            pub const ALL: &'static [Param] = &[$(Param::$variant),+];

            /// The MAVLink name (at most 16 characters).
            pub fn name(self) -> &'static str {
                match self {
                    $(Param::$variant => $name),+
                }
            }

            /// The wire type.
            pub fn kind(self) -> ParamKind {
                match self {
                    $(Param::$variant => ParamKind::$kind),+
                }
            }

            /// When a new value takes effect.
            pub fn effect(self) -> Effect {
                match self {
                    $(Param::$variant => Effect::$effect),+
                }
            }
        }
    };
}

params! {
    /// Offboard loss timeout (s).
    ComOfLossT = "COM_OF_LOSS_T", Real, Live;
    /// Offboard loss action (0 Position .. 7 Disarm).
    ComOblRcAct = "COM_OBL_RC_ACT", Int, Live;
    /// Disarm delay after landing (s; 0: never).
    ComDisarmLand = "COM_DISARM_LAND", Real, Live;
    /// Disarm delay after arming without takeoff (s; 0: never).
    ComDisarmPrflt = "COM_DISARM_PRFLT", Real, Live;
    /// Hold delay of failsafes that allow takeover (s).
    ComFailActT = "COM_FAIL_ACT_T", Real, Live;
    /// Ground-station link loss timeout (s).
    ComDlLossT = "COM_DL_LOSS_T", Int, Live;
    /// Ground-station link loss action.
    NavDllAct = "NAV_DLL_ACT", Int, Live;
    /// Manual control loss action.
    NavRclAct = "NAV_RCL_ACT", Int, Live;
    /// Manual control sources (4: none).
    ComRcInMode = "COM_RC_IN_MODE", Int, Live;
    /// External vision aiding bits (1 hpos, 2 vpos, 4 velocity, 8 yaw).
    Ekf2EvCtrl = "EKF2_EV_CTRL", Int, Live;
    /// Height reference (0 baro, 1 GNSS, 2 range, 3 vision).
    Ekf2HgtRef = "EKF2_HGT_REF", Int, AtReboot;
    /// Vision delay (ms).
    Ekf2EvDelay = "EKF2_EV_DELAY", Real, AtReboot;
    /// Dead-reckoning time limit without aiding (us).
    Ekf2NoaidTout = "EKF2_NOAID_TOUT", Int, Live;
    /// Hover thrust (normalized).
    MpcThrHover = "MPC_THR_HOVER", Real, Live;
    /// Minimum collective thrust in the position modes (normalized).
    MpcThrMin = "MPC_THR_MIN", Real, Live;
    /// Minimum throttle in the manual modes (normalized).
    MpcManthrMin = "MPC_MANTHR_MIN", Real, Live;
    /// Thrust model factor of the motors (PX4's compensation of k u^2 + (1-k) u).
    ThrMdlFac = "THR_MDL_FAC", Real, Live;
    /// Descent speed in LAND (m/s).
    MpcLandSpeed = "MPC_LAND_SPEED", Real, Live;
    /// Climb speed in TAKEOFF (m/s).
    MpcTkoSpeed = "MPC_TKO_SPEED", Real, Live;
    /// Takeoff altitude above home (m).
    MisTakeoffAlt = "MIS_TAKEOFF_ALT", Real, Live;
    /// Return altitude above home (m).
    RtlReturnAlt = "RTL_RETURN_ALT", Real, Live;
    /// Land detector trigger time (s).
    LndmcTrigTime = "LNDMC_TRIG_TIME", Real, Live;
    /// Land detector vertical speed limit (m/s).
    LndmcZVelMax = "LNDMC_Z_VEL_MAX", Real, Live;
    /// Land detector horizontal speed limit (m/s).
    LndmcXyVelMax = "LNDMC_XY_VEL_MAX", Real, Live;
    /// Land detector rotation rate limit (deg/s).
    LndmcRotMax = "LNDMC_ROT_MAX", Real, Live;
    /// Horizontal position gain (1/s).
    MpcXyP = "MPC_XY_P", Real, Live;
    /// Vertical position gain (1/s).
    MpcZP = "MPC_Z_P", Real, Live;
    /// Horizontal velocity P gain (1/s).
    MpcXyVelPAcc = "MPC_XY_VEL_P_ACC", Real, Live;
    /// Horizontal velocity I gain (1/s^2).
    MpcXyVelIAcc = "MPC_XY_VEL_I_ACC", Real, Live;
    /// Horizontal velocity D gain.
    MpcXyVelDAcc = "MPC_XY_VEL_D_ACC", Real, Live;
    /// Vertical velocity P gain (1/s).
    MpcZVelPAcc = "MPC_Z_VEL_P_ACC", Real, Live;
    /// Vertical velocity I gain (1/s^2).
    MpcZVelIAcc = "MPC_Z_VEL_I_ACC", Real, Live;
    /// Vertical velocity D gain.
    MpcZVelDAcc = "MPC_Z_VEL_D_ACC", Real, Live;
    /// Yaw gain (1/s).
    McYawP = "MC_YAW_P", Real, Live;
    /// MAVLink system id.
    MavSysId = "MAV_SYS_ID", Int, AtReboot;
    /// MAV_TYPE (2 = quadrotor).
    MavType = "MAV_TYPE", Int, AtReboot;
    /// alpha_max (rad).
    SimAlphaMax = "SIM_ALPHA_MAX", Real, Live;
    /// beta_max (rad).
    SimBetaMax = "SIM_BETA_MAX", Real, Live;
    /// gamma_inc (rad/s).
    SimGammaInc = "SIM_GAMMA_INC", Real, Live;
    /// f_max (N).
    SimFMax = "SIM_F_MAX", Real, Live;
    /// K_p roll (N m/rad).
    SimAttKpR = "SIM_ATT_KP_R", Real, Live;
    /// K_p pitch (N m/rad).
    SimAttKpP = "SIM_ATT_KP_P", Real, Live;
    /// K_p yaw (N m/rad).
    SimAttKpY = "SIM_ATT_KP_Y", Real, Live;
    /// K_v roll (N m s/rad).
    SimAttKvR = "SIM_ATT_KV_R", Real, Live;
    /// K_v pitch (N m s/rad).
    SimAttKvP = "SIM_ATT_KV_P", Real, Live;
    /// K_v yaw (N m s/rad).
    SimAttKvY = "SIM_ATT_KV_Y", Real, Live;
}

/// PX4's factory defaults of the parameters the simulator takes from PX4 unchanged (commander,
/// mc_pos_control, land_detector, navigator, ekf2 parameter definitions).
pub mod px4_defaults {
    /// `COM_FAIL_ACT_T` (s).
    pub const COM_FAIL_ACT_T: f64 = 5.0;
    /// `EKF2_EV_CTRL`.
    pub const EKF2_EV_CTRL: i32 = 0;
    /// `EKF2_HGT_REF`.
    pub const EKF2_HGT_REF: i32 = 1;
    /// `COM_OBL_RC_ACT`.
    pub const COM_OBL_RC_ACT: i32 = 0;
    /// `COM_RC_IN_MODE`.
    pub const COM_RC_IN_MODE: i32 = 3;
    /// `COM_OF_LOSS_T` (s).
    pub const COM_OF_LOSS_T: f64 = 1.0;
    /// `MPC_THR_HOVER`.
    pub const MPC_THR_HOVER: f64 = 0.5;
    /// `MPC_THR_MIN`.
    pub const MPC_THR_MIN: f64 = 0.08;
    /// `MPC_MANTHR_MIN`.
    pub const MPC_MANTHR_MIN: f64 = 0.08;
    /// `THR_MDL_FAC`.
    pub const THR_MDL_FAC: f64 = 0.0;
    /// `MPC_TKO_SPEED` (m/s).
    pub const MPC_TKO_SPEED: f64 = 1.5;
    /// `MIS_TAKEOFF_ALT` (m).
    pub const MIS_TAKEOFF_ALT: f64 = 2.5;
    /// `RTL_RETURN_ALT` (m).
    pub const RTL_RETURN_ALT: f64 = 60.0;
    /// `LNDMC_TRIG_TIME` (s).
    pub const LNDMC_TRIG_TIME: f64 = 1.0;
    /// `LNDMC_Z_VEL_MAX` (m/s).
    pub const LNDMC_Z_VEL_MAX: f64 = 0.5;
    /// `LNDMC_XY_VEL_MAX` (m/s).
    pub const LNDMC_XY_VEL_MAX: f64 = 1.5;
    /// `LNDMC_ROT_MAX` (deg/s).
    pub const LNDMC_ROT_MAX: f64 = 20.0;
    /// `COM_DISARM_PRFLT` (s).
    pub const COM_DISARM_PRFLT: f64 = 10.0;
    /// `COM_DL_LOSS_T` (s).
    pub const COM_DL_LOSS_T: i32 = 10;
    /// `NAV_DLL_ACT`.
    pub const NAV_DLL_ACT: i32 = 0;
    /// `NAV_RCL_ACT`.
    pub const NAV_RCL_ACT: i32 = 2;
}

impl Param {
    /// Position in [`Param::ALL`] (the PARAM_VALUE index).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The parameter named `name` (exact match, as MAVLink names are).
    pub fn by_name(name: &str) -> Option<Param> {
        Param::ALL.iter().copied().find(|p| p.name() == name)
    }

    /// True for the identified-model parameters the physics must follow.
    pub fn is_model(self) -> bool {
        self.index() >= Param::SimAlphaMax.index()
    }
}

/// Why a PARAM_SET was not applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetRefusal {
    /// NaN or infinite.
    NotFinite,
    /// The identified model would not fly (the configuration's rule).
    Model(crate::config::ModelProblem),
}

/// Current values of every parameter, and the boot values of those that act only at boot.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    values: Vec<f64>,
    boot: Vec<f64>,
}

impl Params {
    /// Initial values from the configuration, the vehicle `model` (with its hover command as
    /// MPC_THR_HOVER) and PX4's defaults.
    pub fn new(system_id: u8, cfg: &SimConfig, model: &QuadModel) -> Params {
        let a: &AutopilotConfig = &cfg.autopilot;
        let mut values = vec![0.0; Param::ALL.len()];
        for &p in Param::ALL {
            values[p.index()] = initial_value(p, system_id, a, model);
        }
        Params {
            boot: values.clone(),
            values,
        }
    }

    /// The value of `p` in use (the boot value for [`Effect::AtReboot`] parameters).
    pub fn get(&self, p: Param) -> f64 {
        match p.effect() {
            Effect::Live => self.values[p.index()],
            Effect::AtReboot => self.boot[p.index()],
        }
    }

    /// The value of `p` as stored (what PARAM_VALUE reports).
    pub fn stored(&self, p: Param) -> f64 {
        self.values[p.index()]
    }

    /// The value of an integer parameter in use.
    pub fn int(&self, p: Param) -> i32 {
        self.get(p) as i32
    }

    /// Stores `value` for `p` (the caller checked it).
    pub(crate) fn set(&mut self, p: Param, value: f64) {
        self.values[p.index()] = value;
    }

    /// The value as it travels in PARAM_VALUE.param_value (byte-wise encoding for integers).
    pub fn wire_value(&self, p: Param) -> f32 {
        let v = self.stored(p);
        match p.kind() {
            ParamKind::Real => v as f32,
            ParamKind::Int => f32::from_bits((v as i32) as u32),
        }
    }
}

fn initial_value(p: Param, system_id: u8, a: &AutopilotConfig, model: &QuadModel) -> f64 {
    use px4_defaults as d;
    match p {
        Param::ComOfLossT => a.com_of_loss_t_s,
        Param::ComOblRcAct => f64::from(a.offboard_loss_action.px4_value()),
        Param::ComDisarmLand => a.disarm_land_delay_s,
        Param::ComDisarmPrflt => a.com_disarm_prflt_s,
        Param::ComFailActT => a.com_fail_act_t_s,
        Param::ComDlLossT => f64::from(a.com_dl_loss_t_s),
        Param::NavDllAct => f64::from(a.nav_dll_act.px4_value()),
        Param::NavRclAct => f64::from(a.nav_rcl_act.px4_value()),
        Param::ComRcInMode => f64::from(a.com_rc_in_mode.px4_value()),
        Param::Ekf2EvCtrl => f64::from(a.ekf2_ev_ctrl),
        Param::Ekf2HgtRef => f64::from(a.ekf2_hgt_ref.px4_value()),
        Param::Ekf2EvDelay => a.ekf2_ev_delay_ms,
        Param::Ekf2NoaidTout => (a.ekf2_noaid_tout_s * 1e6).round(),
        Param::MpcThrHover => model.hover_command(GRAVITY_M_S2),
        Param::MpcThrMin => d::MPC_THR_MIN,
        Param::MpcManthrMin => d::MPC_MANTHR_MIN,
        Param::ThrMdlFac => d::THR_MDL_FAC,
        Param::MpcLandSpeed => a.land_speed_m_s,
        Param::MpcTkoSpeed => d::MPC_TKO_SPEED,
        Param::MisTakeoffAlt => d::MIS_TAKEOFF_ALT,
        Param::RtlReturnAlt => d::RTL_RETURN_ALT,
        Param::LndmcTrigTime => d::LNDMC_TRIG_TIME,
        Param::LndmcZVelMax => d::LNDMC_Z_VEL_MAX,
        Param::LndmcXyVelMax => d::LNDMC_XY_VEL_MAX,
        Param::LndmcRotMax => d::LNDMC_ROT_MAX,
        Param::MpcXyP => a.xy_p,
        Param::MpcZP => a.z_p,
        Param::MpcXyVelPAcc => a.xy_vel_p,
        Param::MpcXyVelIAcc => a.xy_vel_i,
        Param::MpcXyVelDAcc => a.xy_vel_d,
        Param::MpcZVelPAcc => a.z_vel_p,
        Param::MpcZVelIAcc => a.z_vel_i,
        Param::MpcZVelDAcc => a.z_vel_d,
        Param::McYawP => a.yaw_p,
        Param::MavSysId => f64::from(system_id),
        Param::MavType => 2.0,
        Param::SimAlphaMax => model.alpha_max_rad,
        Param::SimBetaMax => model.beta_max_rad,
        Param::SimGammaInc => model.gamma_inc_rad_s,
        Param::SimFMax => model.f_max_n,
        Param::SimAttKpR => model.kp.x,
        Param::SimAttKpP => model.kp.y,
        Param::SimAttKpY => model.kp.z,
        Param::SimAttKvR => model.kv.x,
        Param::SimAttKvP => model.kv.y,
        Param::SimAttKvY => model.kv.z,
    }
}

/// The value a PARAM_SET carries, decoded by its declared type: integer types (`is_int`)
/// byte-wise as an i32, REAL32 as is.
pub fn decode_wire_value(value: f32, is_int: bool) -> f64 {
    if is_int {
        f64::from(value.to_bits() as i32)
    } else {
        f64::from(value)
    }
}

/// `model` with the identified-model parameter `p` set to `value` (other parameters: `model`).
pub fn model_with(model: &QuadModel, p: Param, value: f64) -> QuadModel {
    let mut m = model.clone();
    match p {
        Param::SimAlphaMax => m.alpha_max_rad = value,
        Param::SimBetaMax => m.beta_max_rad = value,
        Param::SimGammaInc => m.gamma_inc_rad_s = value,
        Param::SimFMax => m.f_max_n = value,
        Param::SimAttKpR => m.kp.x = value,
        Param::SimAttKpP => m.kp.y = value,
        Param::SimAttKpY => m.kp.z = value,
        Param::SimAttKvR => m.kv.x = value,
        Param::SimAttKvP => m.kv.y = value,
        Param::SimAttKvY => m.kv.z = value,
        _ => {}
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyhook_core::config::Config;

    fn params() -> Params {
        let lab = Config::default();
        Params::new(
            3,
            &SimConfig::default(),
            &QuadModel::from_config(&lab.vehicle),
        )
    }

    #[test]
    fn names_fit_mavlink_and_are_unique_and_indices_match() {
        for (i, p) in Param::ALL.iter().enumerate() {
            assert_eq!(p.index(), i);
            let n = p.name();
            assert!(n.len() <= 16, "{n}");
            assert_eq!(Param::by_name(n), Some(*p));
        }
        assert_eq!(Param::by_name("NOPE"), None);
    }

    #[test]
    fn the_lab_checked_parameters_have_px4_types_and_ints_are_bytewise() {
        use ParamKind::{Int, Real};
        for (name, kind) in [
            ("EKF2_EV_CTRL", Int),
            ("EKF2_HGT_REF", Int),
            ("COM_OF_LOSS_T", Real),
            ("COM_OBL_RC_ACT", Int),
            ("COM_RC_IN_MODE", Int),
            ("MPC_THR_HOVER", Real),
        ] {
            assert_eq!(Param::by_name(name).unwrap().kind(), kind, "{name}");
        }
        let p = params();
        assert_eq!(p.wire_value(Param::MavSysId).to_bits(), 3);
        assert_eq!(
            decode_wire_value(p.wire_value(Param::ComOblRcAct), true),
            5.0
        );
        // The linear identified model hovers at m g / f_max.
        assert!((p.get(Param::MpcThrHover) - 0.5 * GRAVITY_M_S2 / 10.0).abs() < 1e-9);
    }

    #[test]
    fn boot_parameters_store_but_keep_their_boot_value() {
        let mut p = params();
        assert_eq!(Param::Ekf2HgtRef.effect(), Effect::AtReboot);
        p.set(Param::Ekf2HgtRef, 0.0);
        assert_eq!(p.stored(Param::Ekf2HgtRef), 0.0);
        assert_eq!(p.get(Param::Ekf2HgtRef), 3.0);
        p.set(Param::Ekf2EvCtrl, 0.0);
        assert_eq!(p.get(Param::Ekf2EvCtrl), 0.0, "live");
    }
}
