//! The autopilot's parameters, served over the MAVLink parameter protocol.
//!
//! Every parameter is live: PARAM_SET changes the behaviour at once (failsafe timeout and
//! action, HOLD/LAND gains, the identified model the vehicle flies). Names follow PX4 where PX4
//! has the parameter (`COM_OF_LOSS_T`, `COM_OBL_RC_ACT`, `MPC_*`, `MC_YAW_P`, `MAV_SYS_ID`);
//! the identified model of Sect. 6.1 uses a `SIM_` prefix. Integer parameters travel with PX4's
//! byte-wise encoding (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE): the i32 bits in the f32
//! field.

use crate::config::{AutopilotConfig, OffboardLossAction};
use skyhook_core::config::VehicleConfig;

/// A parameter's wire type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// MAV_PARAM_TYPE_REAL32.
    Real,
    /// MAV_PARAM_TYPE_INT32.
    Int,
}

/// The parameters, in PARAM_VALUE index order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Param {
    /// Offboard loss timeout (s).
    ComOfLossT,
    /// Offboard loss action (4 Land, 5 Hold).
    ComOblRcAct,
    /// Disarm delay after landing (s; -1: never).
    ComDisarmLand,
    /// Descent speed in LAND (m/s).
    MpcLandSpeed,
    /// Horizontal position gain (1/s).
    MpcXyP,
    /// Vertical position gain (1/s).
    MpcZP,
    /// Horizontal velocity P gain (1/s).
    MpcXyVelPAcc,
    /// Horizontal velocity I gain (1/s^2).
    MpcXyVelIAcc,
    /// Horizontal velocity D gain.
    MpcXyVelDAcc,
    /// Vertical velocity P gain (1/s).
    MpcZVelPAcc,
    /// Vertical velocity I gain (1/s^2).
    MpcZVelIAcc,
    /// Vertical velocity D gain.
    MpcZVelDAcc,
    /// Yaw gain (1/s).
    McYawP,
    /// MAVLink system id (read-only here).
    MavSysId,
    /// MAV_TYPE (2 = quadrotor, read-only).
    MavType,
    /// alpha_max (rad).
    SimAlphaMax,
    /// beta_max (rad).
    SimBetaMax,
    /// gamma_inc (rad/s).
    SimGammaInc,
    /// f_max (N).
    SimFMax,
    /// K_p roll (N m/rad).
    SimAttKpR,
    /// K_p pitch (N m/rad).
    SimAttKpP,
    /// K_p yaw (N m/rad).
    SimAttKpY,
    /// K_v roll (N m s/rad).
    SimAttKvR,
    /// K_v pitch (N m s/rad).
    SimAttKvP,
    /// K_v yaw (N m s/rad).
    SimAttKvY,
}

/// Static description of a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDesc {
    /// The MAVLink name (at most 16 characters).
    pub name: &'static str,
    /// Wire type.
    pub kind: ParamKind,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// PARAM_SET is refused.
    pub read_only: bool,
}

impl Param {
    /// Every parameter in index order.
    pub const ALL: [Param; 25] = [
        Param::ComOfLossT,
        Param::ComOblRcAct,
        Param::ComDisarmLand,
        Param::MpcLandSpeed,
        Param::MpcXyP,
        Param::MpcZP,
        Param::MpcXyVelPAcc,
        Param::MpcXyVelIAcc,
        Param::MpcXyVelDAcc,
        Param::MpcZVelPAcc,
        Param::MpcZVelIAcc,
        Param::MpcZVelDAcc,
        Param::McYawP,
        Param::MavSysId,
        Param::MavType,
        Param::SimAlphaMax,
        Param::SimBetaMax,
        Param::SimGammaInc,
        Param::SimFMax,
        Param::SimAttKpR,
        Param::SimAttKpP,
        Param::SimAttKpY,
        Param::SimAttKvR,
        Param::SimAttKvP,
        Param::SimAttKvY,
    ];

    /// Position in [`Param::ALL`] (the PARAM_VALUE index).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The description.
    pub fn desc(self) -> ParamDesc {
        use ParamKind::{Int, Real};
        let d = |name, kind, min, max| ParamDesc {
            name,
            kind,
            min,
            max,
            read_only: false,
        };
        let half_pi = std::f64::consts::FRAC_PI_2 - 1e-3;
        match self {
            Param::ComOfLossT => d("COM_OF_LOSS_T", Real, 0.01, 60.0),
            Param::ComOblRcAct => d("COM_OBL_RC_ACT", Int, 4.0, 5.0),
            Param::ComDisarmLand => d("COM_DISARM_LAND", Real, -1.0, 20.0),
            Param::MpcLandSpeed => d("MPC_LAND_SPEED", Real, 0.05, 3.0),
            Param::MpcXyP => d("MPC_XY_P", Real, 0.0, 10.0),
            Param::MpcZP => d("MPC_Z_P", Real, 0.0, 10.0),
            Param::MpcXyVelPAcc => d("MPC_XY_VEL_P_ACC", Real, 0.0, 20.0),
            Param::MpcXyVelIAcc => d("MPC_XY_VEL_I_ACC", Real, 0.0, 20.0),
            Param::MpcXyVelDAcc => d("MPC_XY_VEL_D_ACC", Real, 0.0, 5.0),
            Param::MpcZVelPAcc => d("MPC_Z_VEL_P_ACC", Real, 0.0, 20.0),
            Param::MpcZVelIAcc => d("MPC_Z_VEL_I_ACC", Real, 0.0, 20.0),
            Param::MpcZVelDAcc => d("MPC_Z_VEL_D_ACC", Real, 0.0, 5.0),
            Param::McYawP => d("MC_YAW_P", Real, 0.0, 20.0),
            Param::MavSysId => ParamDesc {
                read_only: true,
                ..d("MAV_SYS_ID", Int, 1.0, 254.0)
            },
            Param::MavType => ParamDesc {
                read_only: true,
                ..d("MAV_TYPE", Int, 2.0, 2.0)
            },
            Param::SimAlphaMax => d("SIM_ALPHA_MAX", Real, 1e-3, half_pi),
            Param::SimBetaMax => d("SIM_BETA_MAX", Real, 1e-3, half_pi),
            Param::SimGammaInc => d("SIM_GAMMA_INC", Real, 1e-3, 20.0),
            Param::SimFMax => d("SIM_F_MAX", Real, 0.1, 200.0),
            Param::SimAttKpR => d("SIM_ATT_KP_R", Real, 1e-4, 100.0),
            Param::SimAttKpP => d("SIM_ATT_KP_P", Real, 1e-4, 100.0),
            Param::SimAttKpY => d("SIM_ATT_KP_Y", Real, 1e-4, 100.0),
            Param::SimAttKvR => d("SIM_ATT_KV_R", Real, 1e-5, 100.0),
            Param::SimAttKvP => d("SIM_ATT_KV_P", Real, 1e-5, 100.0),
            Param::SimAttKvY => d("SIM_ATT_KV_Y", Real, 1e-5, 100.0),
        }
    }

    /// The parameter named `name` (exact match, as MAVLink names are).
    pub fn by_name(name: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.desc().name == name)
    }

    /// True for the identified-model parameters the physics must follow.
    pub fn is_model(self) -> bool {
        self.index() >= Param::SimAlphaMax.index()
    }
}

/// Current values of every parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    values: [f64; Param::ALL.len()],
}

impl Params {
    /// Initial values from the configurations.
    pub fn new(system_id: u8, ap: &AutopilotConfig, v: &VehicleConfig) -> Params {
        let mut values = [0.0; Param::ALL.len()];
        let mut set = |p: Param, x: f64| values[p.index()] = x;
        set(Param::ComOfLossT, ap.com_of_loss_t_s);
        set(
            Param::ComOblRcAct,
            f64::from(ap.offboard_loss_action.px4_value()),
        );
        set(Param::ComDisarmLand, ap.disarm_land_delay_s);
        set(Param::MpcLandSpeed, ap.land_speed_m_s);
        set(Param::MpcXyP, ap.xy_p);
        set(Param::MpcZP, ap.z_p);
        set(Param::MpcXyVelPAcc, ap.xy_vel_p);
        set(Param::MpcXyVelIAcc, ap.xy_vel_i);
        set(Param::MpcXyVelDAcc, ap.xy_vel_d);
        set(Param::MpcZVelPAcc, ap.z_vel_p);
        set(Param::MpcZVelIAcc, ap.z_vel_i);
        set(Param::MpcZVelDAcc, ap.z_vel_d);
        set(Param::McYawP, ap.yaw_p);
        set(Param::MavSysId, f64::from(system_id));
        set(Param::MavType, 2.0);
        set(Param::SimAlphaMax, v.alpha_max_rad);
        set(Param::SimBetaMax, v.beta_max_rad);
        set(Param::SimGammaInc, v.gamma_inc_rad_s);
        set(Param::SimFMax, v.f_max_n);
        set(Param::SimAttKpR, v.attitude_kp[0]);
        set(Param::SimAttKpP, v.attitude_kp[1]);
        set(Param::SimAttKpY, v.attitude_kp[2]);
        set(Param::SimAttKvR, v.attitude_kv[0]);
        set(Param::SimAttKvP, v.attitude_kv[1]);
        set(Param::SimAttKvY, v.attitude_kv[2]);
        Params { values }
    }

    /// The value of `p`.
    pub fn get(&self, p: Param) -> f64 {
        self.values[p.index()]
    }

    /// The offboard loss action.
    pub fn offboard_loss_action(&self) -> OffboardLossAction {
        OffboardLossAction::from_px4_value(self.get(Param::ComOblRcAct) as i32)
            .unwrap_or(OffboardLossAction::Hold)
    }

    /// Sets `p` without checks (the caller checked with [`Params::check`]).
    pub(crate) fn set_unchecked(&mut self, p: Param, value: f64) {
        self.values[p.index()] = value;
    }

    /// Why `value` is not acceptable for `p` on its own (range, integer, read-only), if it is
    /// not.
    pub fn check(&self, p: Param, value: f64) -> Result<(), String> {
        let d = p.desc();
        if d.read_only {
            return Err(format!("{} is read-only", d.name));
        }
        if !value.is_finite() {
            return Err(format!("{}: {value} is not finite", d.name));
        }
        if d.kind == ParamKind::Int && value.fract() != 0.0 {
            return Err(format!("{}: {value} is not an integer", d.name));
        }
        if p == Param::ComOblRcAct && OffboardLossAction::from_px4_value(value as i32).is_none() {
            return Err(format!(
                "COM_OBL_RC_ACT: {value} is not 4 (Land) or 5 (Hold)"
            ));
        }
        if value < d.min || value > d.max {
            return Err(format!(
                "{}: {value} is outside [{}, {}]",
                d.name, d.min, d.max
            ));
        }
        Ok(())
    }

    /// The value as it travels in PARAM_VALUE.param_value (byte-wise encoding for integers).
    pub fn wire_value(&self, p: Param) -> f32 {
        let v = self.get(p);
        match p.desc().kind {
            ParamKind::Real => v as f32,
            ParamKind::Int => f32::from_bits((v as i32) as u32),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_mavlink_and_are_unique_and_indices_match() {
        for (i, p) in Param::ALL.iter().enumerate() {
            assert_eq!(p.index(), i);
            let n = p.desc().name;
            assert!(n.len() <= 16, "{n}");
            assert_eq!(Param::by_name(n), Some(*p));
        }
        assert_eq!(Param::by_name("NOPE"), None);
    }

    #[test]
    fn defaults_pass_their_own_checks_and_ints_are_bytewise() {
        let p = Params::new(3, &AutopilotConfig::default(), &VehicleConfig::default());
        for q in Param::ALL {
            if !q.desc().read_only {
                p.check(q, p.get(q)).unwrap();
            }
        }
        assert_eq!(p.wire_value(Param::MavSysId).to_bits(), 3);
        assert_eq!(
            decode_wire_value(p.wire_value(Param::ComOblRcAct), true),
            5.0
        );
        assert!(p.check(Param::ComOblRcAct, 3.0).is_err());
        assert!(p.check(Param::MavSysId, 4.0).is_err());
        assert!(p.check(Param::ComOfLossT, f64::NAN).is_err());
        assert!(p.check(Param::ComOfLossT, 100.0).is_err());
    }
}
