//! The simulator's own knobs ([`SimConfig`]): physics rate and cable model, the autopilot's
//! stored PX4 parameters, telemetry rates, link, motion-capture and estimator realism, thrust
//! curves, wind, thrust noise, fault and disturbance schedules.
//!
//! The lab itself (payload, cables, vehicles, addresses, motion capture identity) is the shared
//! [`skyhook_core::config::Config`]; this file holds only what a real lab would not write down.
//! Loaded from TOML (`config/sim.toml` documents every default) with unknown keys rejected, then
//! [`SimConfig::validate`] checks each field and [`SimConfig::validate_against`] the combination
//! with the lab (integrator stability for the configured cable stiffness, the vehicle model,
//! per-vehicle lists). Errors are typed ([`SimConfigError`], [`Problem`]) and name the field as
//! a dotted path derived from the field access itself ([`validate`]), e.g.
//! `physics.cable_stiffness_n_m`.
//!
//! Every realism knob is off by default, so a default run is deterministic and ideal; the
//! comments in `config/sim.toml` give the values that imitate the paper's lab. The autopilot's
//! parameters default to what an indoor motion-capture lab stores on PX4 vehicles (vision
//! fusion on, no RC); PX4's own factory defaults, where they differ, are named beside each one.

mod error;
pub mod validate;

pub use error::{Axis, ModelProblem, OverrideProblem, Problem, SimConfigError};
pub(crate) use validate::{field, field_path};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use skyhook_core::config::{Config, GRAVITY_M_S2, parse_message};
use std::net::SocketAddr;
use std::path::Path;
use validate::Field;

/// Everything the simulator needs beyond the lab configuration.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed of every random process (noise, loss, gusts), so runs repeat exactly.
    pub seed: u64,
    /// Integrator, cables, drag, floor.
    pub physics: PhysicsConfig,
    /// The PX4-like autopilot of every vehicle.
    pub autopilot: AutopilotConfig,
    /// The telemetry streams each vehicle sends.
    pub telemetry: TelemetryConfig,
    /// The command links (impairments, optional GCS copy).
    pub link: LinkConfig,
    /// The motion-capture source's realism.
    pub mocap: MocapRealism,
    /// Each vehicle's onboard estimator.
    pub estimator: EstimatorConfig,
    /// The motors' thrust curves and hover thrusts.
    pub thrust: ThrustConfig,
    /// Wind and gusts.
    pub wind: WindConfig,
    /// Thrust noise of every vehicle.
    pub thrust_noise: ThrustNoiseConfig,
    /// Scheduled link faults.
    pub faults: FaultsConfig,
    /// Scheduled force pulses on the payload (the paper's Fig. 5 disturbance).
    pub disturbances: Vec<DisturbanceConfig>,
}

/// The fixed-step integrator and the mechanical model around the identified vehicles.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Physics rate (Hz): semi-implicit Euler steps per second.
    pub rate_hz: f64,
    /// Axial stiffness of each cable while stretched beyond its free length (N/m).
    pub cable_stiffness_n_m: f64,
    /// Axial damping of each cable while taut (N s/m); never pushes.
    pub cable_damping_n_s_m: f64,
    /// Linear air drag of a vehicle relative to the wind (N s/m).
    pub vehicle_drag_n_s_m: f64,
    /// Linear air drag of the payload relative to the wind (N s/m).
    pub payload_drag_n_s_m: f64,
    /// Rotational air drag of the payload (N m s/rad).
    pub payload_angular_drag_n_m_s: f64,
    /// Longest settling phase of a start before it is reported as not converged (s of
    /// simulated time).
    pub settle_timeout_s: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            rate_hz: 1000.0,
            cable_stiffness_n_m: 4000.0,
            cable_damping_n_s_m: 4.0,
            vehicle_drag_n_s_m: 0.05,
            payload_drag_n_s_m: 0.02,
            payload_angular_drag_n_m_s: 0.0005,
            settle_timeout_s: 120.0,
        }
    }
}

/// Declares an enum of a PX4 integer parameter: its variants, their PX4 values, serde names.
macro_rules! px4_enum {
    (
        $(#[$meta:meta])*
        $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $value:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
        #[serde(rename_all = "snake_case")]
        pub enum $name {
            $( $(#[$vmeta])* $variant ),+
        }

        impl $name {
            /// Every variant.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The PX4 parameter value.
            pub fn px4_value(self) -> i32 {
                match self {
                    $($name::$variant => $value),+
                }
            }

            /// The variant of a PX4 parameter value, if PX4 defines it.
            pub fn from_px4_value(v: i32) -> Option<$name> {
                match v {
                    $($value => Some($name::$variant),)+
                    _ => None,
                }
            }
        }
    };
}

px4_enum! {
    /// What a vehicle does when the offboard setpoints stop (PX4 `COM_OBL_RC_ACT`); the chosen
    /// mode falls back along PX4's chain when it cannot run (commander/failsafe/failsafe.cpp).
    OffboardLossAction {
        /// Position mode (PX4's default, 0).
        Position = 0,
        /// Altitude mode.
        Altitude = 1,
        /// Stabilized mode.
        Stabilized = 2,
        /// Return mode.
        Return = 3,
        /// Land mode.
        Land = 4,
        /// Hold mode.
        Hold = 5,
        /// Flight termination.
        Terminate = 6,
        /// Disarm (lockdown).
        Disarm = 7,
    }
}

px4_enum! {
    /// The action of a link-loss failsafe (PX4 `NAV_DLL_ACT` for the ground-station link,
    /// `NAV_RCL_ACT` for manual control; failsafe.h `gcs_connection_loss_failsafe_mode`).
    LinkLossAction {
        /// No failsafe.
        Disabled = 0,
        /// Hold mode.
        Hold = 1,
        /// Return mode.
        Return = 2,
        /// Land mode.
        Land = 3,
        /// Flight termination.
        Terminate = 5,
        /// Disarm (lockdown).
        Disarm = 6,
        /// Hold as a plain mode change, no failsafe (NAV_RCL_ACT only).
        HoldNoFailsafe = 7,
    }
}

px4_enum! {
    /// The height reference of EKF2 (PX4 `EKF2_HGT_REF`).
    HeightReference {
        /// Barometer.
        Baro = 0,
        /// GNSS (PX4's default, 1; indoors there is none and EKF2 falls back to the barometer).
        Gnss = 1,
        /// Range finder.
        Range = 2,
        /// External vision.
        Vision = 3,
    }
}

px4_enum! {
    /// Where manual control comes from (PX4 `COM_RC_IN_MODE`, failsafe.h `RcInMode`).
    RcInMode {
        /// RC only.
        RcOnly = 0,
        /// MAVLink joystick only.
        MavlinkOnly = 1,
        /// RC or joystick, with fallback.
        RcOrMavlinkWithFallback = 2,
        /// RC or joystick, keep the first (PX4's default, 3).
        RcOrMavlinkKeepFirst = 3,
        /// No manual control at all (a lab that flies from a ground station).
        Disabled = 4,
        /// RC first, then joysticks by ascending system id.
        PriorityRcThenMavlinkAscending = 5,
        /// Joysticks by ascending system id, then RC.
        PriorityMavlinkAscendingThenRc = 6,
        /// RC first, then joysticks by descending system id.
        PriorityRcThenMavlinkDescending = 7,
        /// Joysticks by descending system id, then RC.
        PriorityMavlinkDescendingThenRc = 8,
    }
}

/// The autopilot: the PX4 parameters stored on every vehicle (PX4 names in the docs; the
/// parameter protocol serves them under those names) and the simulator's own loop settings.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// Autopilot loop rate (Hz): estimator, mode logic, failsafe checks, position controller,
    /// telemetry.
    pub rate_hz: f64,
    /// PX4 `COM_OF_LOSS_T`: the offboard signal is lost this long after the newest setpoint (s).
    pub com_of_loss_t_s: f64,
    /// PX4 `COM_OBL_RC_ACT`: what to do on offboard loss (PX4's default: position).
    pub offboard_loss_action: OffboardLossAction,
    /// PX4 `MPC_LAND_SPEED`: descent speed in LAND (m/s).
    pub land_speed_m_s: f64,
    /// PX4 `COM_DISARM_LAND`: disarm this long after landing, in any mode (s; 0: never).
    pub disarm_land_delay_s: f64,
    /// PX4 `COM_DISARM_PRFLT`: disarm this long after arming without taking off (s; 0: never).
    pub com_disarm_prflt_s: f64,
    /// PX4 `COM_FAIL_ACT_T`: a failsafe that allows user takeover holds this long before its
    /// action (s).
    pub com_fail_act_t_s: f64,
    /// PX4 `COM_DL_LOSS_T`: the ground-station link is lost this long after its last heartbeat
    /// (whole s, an INT32 on PX4).
    pub com_dl_loss_t_s: u32,
    /// PX4 `NAV_DLL_ACT`: the ground-station link-loss failsafe (PX4's default: disabled).
    pub nav_dll_act: LinkLossAction,
    /// PX4 `NAV_RCL_ACT`: the manual-control-loss action, also what a manual-mode fallback
    /// becomes without manual control (PX4's default: return).
    pub nav_rcl_act: LinkLossAction,
    /// PX4 `COM_RC_IN_MODE`: manual control sources. The simulator has no RC; `disabled` is
    /// what a lab without one sets (PX4's default: rc_or_mavlink_keep_first).
    pub com_rc_in_mode: RcInMode,
    /// PX4 `EKF2_EV_CTRL`: external-vision fusion bits, 1 horizontal position, 2 vertical
    /// position, 4 velocity, 8 yaw (PX4's default: 0, none; a motion-capture lab sets 15).
    pub ekf2_ev_ctrl: u8,
    /// PX4 `EKF2_HGT_REF`: the height reference (PX4's default: gnss; a lab sets vision).
    pub ekf2_hgt_ref: HeightReference,
    /// PX4 `EKF2_EV_DELAY`: vision delay relative to the IMU the estimator compensates (ms).
    pub ekf2_ev_delay_ms: f64,
    /// PX4 `EKF2_NOAID_TOUT`: without aiding, the local position stays valid this long by dead
    /// reckoning (s; the parameter is in microseconds).
    pub ekf2_noaid_tout_s: f64,
    /// PX4 `MPC_XY_P`: horizontal position gain (1/s).
    pub xy_p: f64,
    /// PX4 `MPC_Z_P`: vertical position gain (1/s).
    pub z_p: f64,
    /// PX4 `MPC_XY_VEL_P_ACC`: horizontal velocity gain (1/s).
    pub xy_vel_p: f64,
    /// PX4 `MPC_XY_VEL_I_ACC`: horizontal velocity integral gain (1/s^2).
    pub xy_vel_i: f64,
    /// PX4 `MPC_XY_VEL_D_ACC`: horizontal velocity derivative gain (dimensionless).
    pub xy_vel_d: f64,
    /// PX4 `MPC_Z_VEL_P_ACC`: vertical velocity gain (1/s).
    pub z_vel_p: f64,
    /// PX4 `MPC_Z_VEL_I_ACC`: vertical velocity integral gain (1/s^2).
    pub z_vel_i: f64,
    /// PX4 `MPC_Z_VEL_D_ACC`: vertical velocity derivative gain (dimensionless).
    pub z_vel_d: f64,
    /// Horizontal speed limit of the position modes (m/s).
    pub max_speed_xy_m_s: f64,
    /// Climb speed limit (m/s).
    pub max_speed_up_m_s: f64,
    /// Descent speed limit (m/s).
    pub max_speed_down_m_s: f64,
    /// Bound on the velocity integrators (m/s^2 of acceleration).
    pub integrator_limit_m_s2: f64,
    /// Yaw gain of the position modes and of attitude setpoints (1/s): yaw-rate command =
    /// yaw_p * yaw error. Must stay below K_v,z / I_zz (the identified yaw loop's stability
    /// bound).
    pub yaw_p: f64,
    /// Latitude of the lab origin (deg): the EKF origin a `--vision self` run starts with.
    pub origin_lat_deg: f64,
    /// Longitude of the lab origin (deg).
    pub origin_lon_deg: f64,
    /// Altitude of the lab floor above mean sea level (m).
    pub origin_alt_m: f64,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        AutopilotConfig {
            rate_hz: 250.0,
            com_of_loss_t_s: 1.0,
            offboard_loss_action: OffboardLossAction::Hold,
            land_speed_m_s: 0.3,
            disarm_land_delay_s: 2.0,
            com_disarm_prflt_s: 10.0,
            com_fail_act_t_s: 5.0,
            com_dl_loss_t_s: 10,
            nav_dll_act: LinkLossAction::Disabled,
            nav_rcl_act: LinkLossAction::Return,
            com_rc_in_mode: RcInMode::Disabled,
            ekf2_ev_ctrl: 15,
            ekf2_hgt_ref: HeightReference::Vision,
            ekf2_ev_delay_ms: 0.0,
            ekf2_noaid_tout_s: 5.0,
            xy_p: 0.95,
            z_p: 1.0,
            xy_vel_p: 1.8,
            xy_vel_i: 0.4,
            xy_vel_d: 0.2,
            z_vel_p: 4.0,
            z_vel_i: 2.0,
            z_vel_d: 0.0,
            max_speed_xy_m_s: 1.0,
            max_speed_up_m_s: 1.0,
            max_speed_down_m_s: 0.5,
            integrator_limit_m_s2: 5.0,
            yaw_p: 0.8,
            // The GRASP laboratory, University of Pennsylvania.
            origin_lat_deg: 39.9522,
            origin_lon_deg: -75.1915,
            origin_alt_m: 20.0,
        }
    }
}

/// Telemetry stream rates of each vehicle (Hz; 0 turns a stream off), PX4's onboard-link
/// defaults (mavlink_main.cpp `configure_streams_to_default`, MAVLINK_MODE_ONBOARD). MAVLink
/// SET_MESSAGE_INTERVAL changes them at run time, as on PX4.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetryConfig {
    /// HEARTBEAT (Hz). An extra one is sent at once on every mode or arming change.
    pub heartbeat_hz: f64,
    /// ATTITUDE (Hz).
    pub attitude_hz: f64,
    /// ATTITUDE_QUATERNION (Hz).
    pub attitude_quaternion_hz: f64,
    /// LOCAL_POSITION_NED (Hz), sent while the local position is valid.
    pub local_position_ned_hz: f64,
    /// GLOBAL_POSITION_INT (Hz), sent while the global position is valid (an EKF origin set).
    pub global_position_int_hz: f64,
    /// ODOMETRY of the vehicle's own estimate (Hz), sent while the local position is valid.
    pub odometry_hz: f64,
    /// SYS_STATUS (Hz).
    pub sys_status_hz: f64,
    /// EXTENDED_SYS_STATE (Hz).
    pub extended_sys_state_hz: f64,
    /// BATTERY_STATUS (Hz).
    pub battery_status_hz: f64,
    /// HOME_POSITION (Hz), sent once a home is set.
    pub home_position_hz: f64,
    /// ESTIMATOR_STATUS (Hz).
    pub estimator_status_hz: f64,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        TelemetryConfig {
            heartbeat_hz: 1.0,
            attitude_hz: 100.0,
            attitude_quaternion_hz: 50.0,
            local_position_ned_hz: 30.0,
            global_position_int_hz: 50.0,
            odometry_hz: 30.0,
            sys_status_hz: 5.0,
            extended_sys_state_hz: 5.0,
            battery_status_hz: 0.5,
            home_position_hz: 0.5,
            estimator_status_hz: 1.0,
        }
    }
}

/// The command links between ground station and vehicles.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Also send every vehicle's output to this address, e.g. `127.0.0.1:14550` where
    /// QGroundControl listens (replies from it are handled like the ground station's). `None`:
    /// off.
    pub gcs_address: Option<SocketAddr>,
    /// Delay of every datagram from the ground station to a vehicle (s).
    pub command_latency_s: f64,
    /// Probability that a datagram to a vehicle is lost (0..1).
    pub command_loss: f64,
    /// Rate of the command link (Hz): the autopilot takes the newest setpoint only at this rate,
    /// holding it in between (the paper's Zigbee link: 20 Hz). 0: setpoints apply on arrival.
    pub command_rate_hz: f64,
}

/// Motion-capture realism (identity and address are the lab's `mocap` section).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MocapRealism {
    /// Standard deviation of the position noise on each axis (m). The paper's Vicon: ~0.001.
    pub noise_position_m: f64,
    /// Standard deviation of the attitude noise about each axis (rad).
    pub noise_attitude_rad: f64,
    /// Delay between capture and sending (s).
    pub latency_s: f64,
    /// Mean rate at which each body goes untracked (1/s, a Poisson process per body; 0: never),
    /// as markers are occluded by a cable or another vehicle: no ODOMETRY (MAVLink), the
    /// tracking-valid flag cleared (NatNet), no report (VRPN).
    pub dropout_rate_hz: f64,
    /// How long each dropout lasts (s).
    pub dropout_s: f64,
    /// Local address the motion-capture source sends from (port 0: any).
    pub bind: SocketAddr,
    /// The NatNet version `firmware-sim --mocap natnet` streams and announces in SERVERINFO:
    /// `"3.0"`, `"3.1"`, `"4.0"` or `"4.1"` (Motive 3's default, the default here).
    pub natnet_version: skyhook_core::mocap::natnet::NatNetVersion,
}

impl Default for MocapRealism {
    fn default() -> Self {
        MocapRealism {
            noise_position_m: 0.0,
            noise_attitude_rad: 0.0,
            latency_s: 0.0,
            dropout_rate_hz: 0.0,
            dropout_s: 0.0,
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            natnet_version: skyhook_core::mocap::natnet::NatNetVersion::V4_1,
        }
    }
}

/// The onboard estimator's own errors, on top of those of the vision it fuses.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// The estimate lags the vehicle by this much (s).
    pub latency_s: f64,
    /// Standard deviation of the white noise on each position axis of the estimate (m).
    pub noise_position_m: f64,
    /// Standard deviation of the white noise on each velocity axis (m/s).
    pub noise_velocity_m_s: f64,
    /// Standard deviation of the white noise on the heading (rad).
    pub noise_yaw_rad: f64,
    /// Error of the magnetometer heading used while vision yaw is not fused (rad).
    pub mag_heading_error_rad: f64,
    /// Accelerometer bias that grows the position error while dead reckoning without vision
    /// (m/s^2; the error is `b t^2 / 2` in a random horizontal direction).
    pub dead_reckoning_bias_m_s2: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        EstimatorConfig {
            latency_s: 0.0,
            noise_position_m: 0.0,
            noise_velocity_m_s: 0.0,
            noise_yaw_rad: 0.0,
            mag_heading_error_rad: 0.0,
            dead_reckoning_bias_m_s2: 0.05,
        }
    }
}

/// The motors: normalized thrust command to force. A motor's static thrust against its command
/// `u` follows PX4's `THR_MDL_FAC` model, `f = f_max (k u^2 + (1 - k) u)`; PX4 passes the
/// normalized thrust of SET_ATTITUDE_TARGET to the motors unscaled, so force is linear in it
/// only for `k = 0` (or with `THR_MDL_FAC = k` compensating).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ThrustConfig {
    /// The curve's factor `k` (0..1) for every vehicle. Omitted: the scenario's (hover: 0, the
    /// identified linear model; ground: 0.3).
    pub curve_factor: Option<f64>,
    /// Normalized command at which each vehicle alone hovers (its true `MPC_THR_HOVER`), in
    /// vehicle order; the vehicle's `f_max` follows from it. Omitted: the scenario's (hover:
    /// from the lab's `vehicle.f_max_n`; ground: 0.42, 0.46, 0.50 repeating).
    pub hover_thrust: Option<Vec<f64>>,
}

/// Wind: a mean plus first-order Gauss-Markov gusts on each horizontal axis, acting through the
/// drag coefficients of [`PhysicsConfig`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Mean wind velocity (x, y, z) in the world frame (m/s).
    pub mean_m_s: [f64; 3],
    /// Standard deviation of the horizontal gust velocity (m/s).
    pub gust_sigma_m_s: f64,
    /// Correlation time of the gusts (s).
    pub gust_time_constant_s: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig {
            mean_m_s: [0.0; 3],
            gust_sigma_m_s: 0.0,
            gust_time_constant_s: 2.0,
        }
    }
}

/// Thrust noise: first-order Gauss-Markov noise added to each vehicle's thrust.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ThrustNoiseConfig {
    /// Standard deviation (N).
    pub sigma_n: f64,
    /// Correlation time (s).
    pub time_constant_s: f64,
}

impl Default for ThrustNoiseConfig {
    fn default() -> Self {
        ThrustNoiseConfig {
            sigma_n: 0.0,
            time_constant_s: 0.05,
        }
    }
}

/// Scheduled faults.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsConfig {
    /// Link cuts: the vehicle stops sending and receiving on its link.
    pub link_cuts: Vec<LinkCutConfig>,
    /// Packet loss probability of each vehicle's link in both directions (0..1), in vehicle
    /// order; missing entries are 0.
    pub packet_loss: Vec<f64>,
}

/// One scheduled link cut.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinkCutConfig {
    /// 0-based vehicle index (vehicle i's system id is `network.vehicles[i].system_id`).
    pub vehicle: usize,
    /// Start of the cut (s of simulated time).
    pub at_s: f64,
    /// End of the cut (s); `None`: never restored.
    #[serde(default)]
    pub until_s: Option<f64>,
}

/// One force pulse on the payload.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceConfig {
    /// Start (s of simulated time).
    pub at_s: f64,
    /// Duration (s); the impulse is `force_n * duration_s` (N s).
    pub duration_s: f64,
    /// Force in the world frame (N).
    pub force_n: [f64; 3],
    /// Point of application (x, y) in the payload frame B (m); `None`: the centre of mass.
    #[serde(default)]
    pub point_m: Option<[f64; 2]>,
}

/// Largest value of `omega_max^2 dt (dt + 2 c/k)` accepted (the semi-implicit Euler limit is 4).
pub const STABILITY_MARGIN_LIMIT: f64 = 2.0;

/// Stability figure of a spring-damper of stiffness `k`, damping `c`, with the highest natural
/// frequency squared `omega2` (rad^2/s^2), under semi-implicit Euler with step `dt_s`:
/// `omega^2 dt (dt + 2 c / k)`. A mode is stable when it is below 4 (from the step's
/// characteristic polynomial `z^2 - (2 - a - h^2) z + (1 - a)` with `h = omega dt`,
/// `a = 2 zeta h`, `zeta = c omega / (2 k)` for damping proportional to stiffness).
pub fn stability_figure(omega2: f64, k: f64, c: f64, dt_s: f64) -> f64 {
    omega2 * dt_s * (dt_s + 2.0 * c / k)
}

/// Upper bound of the highest natural frequency squared (rad^2/s^2) of the cable network:
/// `k * sum_i (1/m_vehicle + 1/m_payload + max_u (r_i x u)^T J^-1 (r_i x u))`, the trace of the
/// mass-normalized stiffness matrix (which bounds its largest eigenvalue), for cables attached at
/// `r_i` from the payload's centre of mass, payload inertia `j` about it (kg m^2).
///
/// # Panics
/// If `j` is singular (never for the inertia of a validated payload).
pub fn cable_omega2_bound(
    k: f64,
    vehicle_mass_kg: f64,
    payload_mass_kg: f64,
    j: &Matrix3<f64>,
    attachments_from_com_m: &[Vector3<f64>],
) -> f64 {
    // The payload inertia of a validated configuration is positive definite (a configured one
    // is checked, the default thin plate of a non-collinear triangle is), so it inverts.
    let j_inv = j.try_inverse().expect("validated positive definite");
    attachments_from_com_m
        .iter()
        .map(|r| {
            let rx = r.cross_matrix();
            let rot = (rx.transpose() * j_inv * rx).symmetric_eigenvalues().max();
            1.0 / vehicle_mass_kg + 1.0 / payload_mass_kg + rot.max(0.0)
        })
        .sum::<f64>()
        * k
}

/// Checks that the identified vehicle model `model` can be flown at the physics step `dt_s`
/// with the yaw gain `yaw_p` (1/s) while carrying its share of a `payload_mass_kg` payload (kg)
/// hung on `cables` cables (0: no payload). The one rule for the configuration
/// ([`SimConfig::validate_against`]) and for PARAM_SET of a model parameter:
/// - each attitude axis: `stability_figure(K_p / I, K_p, K_v, dt) <= STABILITY_MARGIN_LIMIT`
///   (the identified PD loop under the integrator);
/// - `yaw_p < K_v,z / I_zz` (the yaw-angle loop around the identified yaw loop stays stable);
/// - `f_max > (m + m_payload / cables) g` (hovering with its share of the payload).
pub fn check_vehicle_model(
    model: &crate::physics::QuadModel,
    yaw_p: f64,
    payload_mass_kg: f64,
    cables: usize,
    dt_s: f64,
) -> Result<(), ModelProblem> {
    for axis in Axis::ALL {
        let k = axis.index();
        let (kp, kv, j) = (model.kp[k], model.kv[k], model.inertia[(k, k)]);
        if stability_figure(kp / j, kp, kv, dt_s) > STABILITY_MARGIN_LIMIT {
            return Err(ModelProblem::AttitudeLoopUnstable(axis));
        }
    }
    let bound = model.kv.z / model.inertia[(2, 2)];
    if yaw_p >= bound {
        return Err(ModelProblem::YawGainTooHigh { bound });
    }
    let share_kg = if cables > 0 {
        payload_mass_kg / cables as f64
    } else {
        0.0
    };
    let needed_n = (model.mass_kg + share_kg) * GRAVITY_M_S2;
    if model.f_max_n <= needed_n {
        return Err(ModelProblem::CannotHover { needed_n });
    }
    Ok(())
}

impl SimConfig {
    /// Reads, parses and validates a TOML file.
    pub fn load(path: impl AsRef<Path>) -> Result<SimConfig, SimConfigError> {
        Self::load_with_overrides(path, &[])
    }

    /// Reads a TOML file, applies `key=value` overrides (see
    /// [`SimConfig::from_toml_with_overrides`]) and validates.
    pub fn load_with_overrides(
        path: impl AsRef<Path>,
        overrides: &[String],
    ) -> Result<SimConfig, SimConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SimConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string(), overrides)
    }

    /// Parses and validates TOML text.
    pub fn from_toml_str(text: &str) -> Result<SimConfig, SimConfigError> {
        Self::parse(text, "<string>", &[])
    }

    /// Parses TOML text, applies overrides of the form `section.key=value` (the value in TOML
    /// syntax; a bare word is taken as a string), e.g. `autopilot.com_of_loss_t_s=0.5` or
    /// `link.gcs_address="127.0.0.1:14550"`, then validates.
    pub fn from_toml_with_overrides(
        text: &str,
        overrides: &[String],
    ) -> Result<SimConfig, SimConfigError> {
        Self::parse(text, "<string>", overrides)
    }

    fn parse(text: &str, origin: &str, overrides: &[String]) -> Result<SimConfig, SimConfigError> {
        let parse_err = |message: String| SimConfigError::Parse {
            origin: origin.to_string(),
            message,
        };
        let config: SimConfig = if overrides.is_empty() {
            toml::from_str(text).map_err(|e| parse_err(parse_message(text, &e)))?
        } else {
            let mut value: toml::Table =
                toml::from_str(text).map_err(|e| parse_err(parse_message(text, &e)))?;
            for o in overrides {
                apply_override(&mut value, o)?;
            }
            // Spans no longer point into `text` once overrides are applied: the message alone.
            toml::Value::Table(value)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    parse_err(format!(
                        "{} (after --set overrides)",
                        e.message().trim().replace('\n', " ")
                    ))
                })?
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks every field on its own; the first problem is returned, naming its field.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        self.validate_physics()?;
        self.validate_autopilot()?;
        self.validate_telemetry()?;
        self.validate_link_and_mocap()?;
        self.validate_estimator()?;
        self.validate_thrust()?;
        self.validate_wind_and_noise()?;
        self.validate_faults()?;
        self.validate_disturbances()
    }

    fn validate_physics(&self) -> Result<(), SimConfigError> {
        field!(self.physics.rate_hz).within(f64::MIN_POSITIVE, 100_000.0)?;
        field!(self.physics.cable_stiffness_n_m).positive()?;
        for f in [
            field!(self.physics.cable_damping_n_s_m),
            field!(self.physics.vehicle_drag_n_s_m),
            field!(self.physics.payload_drag_n_s_m),
            field!(self.physics.payload_angular_drag_n_m_s),
        ] {
            f.non_negative()?;
        }
        field!(self.physics.settle_timeout_s).positive()?;
        Ok(())
    }

    fn validate_autopilot(&self) -> Result<(), SimConfigError> {
        field!(self.autopilot.rate_hz).positive()?;
        field!(self.autopilot.rate_hz)
            .at_most(field_path!(SimConfig.physics.rate_hz), self.physics.rate_hz)?;
        for f in [
            field!(self.autopilot.com_of_loss_t_s),
            field!(self.autopilot.land_speed_m_s),
            field!(self.autopilot.xy_p),
            field!(self.autopilot.z_p),
            field!(self.autopilot.xy_vel_p),
            field!(self.autopilot.z_vel_p),
            field!(self.autopilot.max_speed_xy_m_s),
            field!(self.autopilot.max_speed_up_m_s),
            field!(self.autopilot.max_speed_down_m_s),
            field!(self.autopilot.yaw_p),
        ] {
            f.positive()?;
        }
        for f in [
            field!(self.autopilot.disarm_land_delay_s),
            field!(self.autopilot.com_disarm_prflt_s),
            field!(self.autopilot.com_fail_act_t_s),
            field!(self.autopilot.ekf2_noaid_tout_s),
            field!(self.autopilot.xy_vel_i),
            field!(self.autopilot.xy_vel_d),
            field!(self.autopilot.z_vel_i),
            field!(self.autopilot.z_vel_d),
            field!(self.autopilot.integrator_limit_m_s2),
        ] {
            f.non_negative()?;
        }
        field!(self.autopilot.ekf2_ev_ctrl).within(0, 15)?;
        field!(self.autopilot.ekf2_ev_delay_ms).within(0.0, 300.0)?;
        field!(self.autopilot.origin_lat_deg).within(-89.0, 89.0)?;
        field!(self.autopilot.origin_lon_deg).within(-180.0, 180.0)?;
        field!(self.autopilot.origin_alt_m).finite()?;
        Ok(())
    }

    fn validate_telemetry(&self) -> Result<(), SimConfigError> {
        let limit = (
            field_path!(SimConfig.autopilot.rate_hz),
            self.autopilot.rate_hz,
        );
        for f in [
            field!(self.telemetry.heartbeat_hz),
            field!(self.telemetry.attitude_hz),
            field!(self.telemetry.attitude_quaternion_hz),
            field!(self.telemetry.local_position_ned_hz),
            field!(self.telemetry.global_position_int_hz),
            field!(self.telemetry.odometry_hz),
            field!(self.telemetry.sys_status_hz),
            field!(self.telemetry.extended_sys_state_hz),
            field!(self.telemetry.battery_status_hz),
            field!(self.telemetry.home_position_hz),
            field!(self.telemetry.estimator_status_hz),
        ] {
            f.non_negative()?;
            f.at_most(limit.0, limit.1)?;
        }
        Ok(())
    }

    fn validate_link_and_mocap(&self) -> Result<(), SimConfigError> {
        field!(self.link.command_latency_s).non_negative()?;
        field!(self.link.command_loss).probability()?;
        field!(self.link.command_rate_hz).non_negative()?;
        for f in [
            field!(self.mocap.noise_position_m),
            field!(self.mocap.noise_attitude_rad),
            field!(self.mocap.latency_s),
            field!(self.mocap.dropout_rate_hz),
            field!(self.mocap.dropout_s),
        ] {
            f.non_negative()?;
        }
        Ok(())
    }

    fn validate_estimator(&self) -> Result<(), SimConfigError> {
        for f in [
            field!(self.estimator.latency_s),
            field!(self.estimator.noise_position_m),
            field!(self.estimator.noise_velocity_m_s),
            field!(self.estimator.noise_yaw_rad),
            field!(self.estimator.dead_reckoning_bias_m_s2),
        ] {
            f.non_negative()?;
        }
        field!(self.estimator.latency_s).at_most(
            "the estimator's truth history",
            crate::autopilot::estimator::HISTORY_S,
        )?;
        field!(self.estimator.mag_heading_error_rad)
            .within(-std::f64::consts::PI, std::f64::consts::PI)?;
        Ok(())
    }

    fn validate_thrust(&self) -> Result<(), SimConfigError> {
        if let Some(k) = self.thrust.curve_factor {
            Field::new(field_path!(SimConfig.thrust.curve_factor), k).within(0.0, 1.0)?;
        }
        if let Some(list) = &self.thrust.hover_thrust {
            let path = field_path!(SimConfig.thrust.hover_thrust);
            for (i, &h) in list.iter().enumerate() {
                Field::item(path, i, h).within(0.05, 0.95)?;
            }
        }
        Ok(())
    }

    fn validate_wind_and_noise(&self) -> Result<(), SimConfigError> {
        let mean = field_path!(SimConfig.wind.mean_m_s);
        for (k, &v) in self.wind.mean_m_s.iter().enumerate() {
            Field::item(mean, k, v).finite()?;
        }
        field!(self.wind.gust_sigma_m_s).non_negative()?;
        field!(self.wind.gust_time_constant_s).positive()?;
        field!(self.thrust_noise.sigma_n).non_negative()?;
        field!(self.thrust_noise.time_constant_s).positive()?;
        Ok(())
    }

    fn validate_faults(&self) -> Result<(), SimConfigError> {
        let cuts = field_path!(SimConfig.faults.link_cuts);
        for (i, c) in self.faults.link_cuts.iter().enumerate() {
            let at = Field::item_field(cuts, i, field_path!(LinkCutConfig.at_s), c.at_s);
            at.non_negative()?;
            if let Some(u) = c.until_s {
                let until = Field::item_field(cuts, i, field_path!(LinkCutConfig.until_s), u);
                until.finite()?;
                until.after(field_path!(LinkCutConfig.at_s), c.at_s)?;
            }
        }
        let loss = field_path!(SimConfig.faults.packet_loss);
        for (i, &p) in self.faults.packet_loss.iter().enumerate() {
            Field::item(loss, i, p).probability()?;
        }
        Ok(())
    }

    fn validate_disturbances(&self) -> Result<(), SimConfigError> {
        let list = field_path!(SimConfig.disturbances);
        for (i, d) in self.disturbances.iter().enumerate() {
            let at = field_path!(DisturbanceConfig.at_s);
            Field::item_field(list, i, at, d.at_s).non_negative()?;
            let duration = field_path!(DisturbanceConfig.duration_s);
            Field::item_field(list, i, duration, d.duration_s).positive()?;
            let force = field_path!(DisturbanceConfig.force_n);
            for (k, &f) in d.force_n.iter().enumerate() {
                Field::item_field(list, i, &format!("{force}[{k}]"), f).finite()?;
            }
            if let Some(pt) = d.point_m {
                let point = field_path!(DisturbanceConfig.point_m);
                for (k, &p) in pt.iter().enumerate() {
                    Field::item_field(list, i, &format!("{point}[{k}]"), p).finite()?;
                }
            }
        }
        Ok(())
    }

    /// The physics step (s).
    pub fn dt_s(&self) -> f64 {
        1.0 / self.physics.rate_hz
    }

    /// Checks the combination with the lab for `vehicles` vehicles: integrator stability of the
    /// cables and of the identified attitude loop at the physics rate, the yaw gain against the
    /// yaw loop, the vehicle model, fault indices and per-vehicle lists.
    pub fn validate_against(&self, lab: &Config, vehicles: usize) -> Result<(), SimConfigError> {
        self.validate_cable_stability(lab, vehicles)?;
        let cables = vehicles.min(3);
        check_vehicle_model(
            &crate::physics::QuadModel::from_config(&lab.vehicle),
            self.autopilot.yaw_p,
            lab.payload.mass_kg,
            cables,
            self.dt_s(),
        )
        .map_err(|p| SimConfigError::invalid(p.field(), Problem::VehicleModel(p)))?;
        self.validate_vehicle_indices(vehicles)
    }

    fn validate_cable_stability(
        &self,
        lab: &Config,
        vehicles: usize,
    ) -> Result<(), SimConfigError> {
        let payload = crate::physics::PayloadModel::from_config(&lab.payload);
        let p = &self.physics;
        let omega2 = cable_omega2_bound(
            p.cable_stiffness_n_m,
            lab.vehicle.mass_kg,
            payload.mass_kg,
            &payload.inertia_body,
            &payload.attachments_from_com_m[..vehicles.min(3)],
        );
        let figure = stability_figure(
            omega2,
            p.cable_stiffness_n_m,
            p.cable_damping_n_s_m,
            self.dt_s(),
        );
        if figure > STABILITY_MARGIN_LIMIT {
            return Err(
                field!(self.physics.cable_stiffness_n_m).error(Problem::TooStiff {
                    stiffness_n_m: p.cable_stiffness_n_m,
                    damping_n_s_m: p.cable_damping_n_s_m,
                    rate_hz: p.rate_hz,
                    figure,
                    omega_max_rad_s: omega2.sqrt(),
                }),
            );
        }
        Ok(())
    }

    fn validate_vehicle_indices(&self, vehicles: usize) -> Result<(), SimConfigError> {
        let cuts = field_path!(SimConfig.faults.link_cuts);
        for (i, c) in self.faults.link_cuts.iter().enumerate() {
            if c.vehicle >= vehicles {
                let f = Field::item_field(cuts, i, field_path!(LinkCutConfig.vehicle), c.vehicle);
                return Err(f.error(Problem::NoSuchVehicle {
                    index: c.vehicle,
                    vehicles,
                }));
            }
        }
        let lists = [
            (
                field_path!(SimConfig.faults.packet_loss),
                self.faults.packet_loss.len(),
            ),
            (
                field_path!(SimConfig.thrust.hover_thrust),
                self.thrust.hover_thrust.as_ref().map_or(0, Vec::len),
            ),
        ];
        for (path, entries) in lists {
            if entries > vehicles {
                return Err(SimConfigError::invalid(
                    path,
                    Problem::TooManyEntries { entries, vehicles },
                ));
            }
        }
        Ok(())
    }
}

/// Applies one `dotted.key=value` override to a TOML table.
fn apply_override(root: &mut toml::Table, text: &str) -> Result<(), SimConfigError> {
    let bad = |problem: OverrideProblem| SimConfigError::Override {
        text: text.to_string(),
        problem,
    };
    let (key, raw) = text
        .split_once('=')
        .ok_or_else(|| bad(OverrideProblem::MissingEquals))?;
    let key = key.trim();
    let raw = raw.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad(OverrideProblem::NotADottedKey(key.to_string())));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let mut table = root;
    for p in &parts[..parts.len() - 1] {
        let entry = table
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(OverrideProblem::NotASection(p.to_string())))?;
    }
    table.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_the_committed_file_matches_them() {
        let d = SimConfig::default();
        d.validate().unwrap();
        d.validate_against(&Config::default(), 3).unwrap();
        let text = include_str!("../../../config/sim.toml");
        let file = SimConfig::from_toml_str(text).unwrap();
        assert_eq!(file, d);
    }

    #[test]
    fn a_natnet_version_not_decoded_is_refused_naming_the_field() {
        let e = SimConfig::from_toml_str("[mocap]\nnatnet_version = \"2.9\"\n").unwrap_err();
        assert!(e.to_string().contains("natnet_version"), "{e}");
        let c = SimConfig::from_toml_str("[mocap]\nnatnet_version = \"3.1\"\n").unwrap();
        assert_eq!(c.mocap.natnet_version.0, [3, 1, 0, 0]);
    }

    #[test]
    fn errors_name_the_field_and_type_the_problem() {
        let e = SimConfig::from_toml_str("[physics]\nrate_hz = -1\n").unwrap_err();
        assert_eq!(e.field(), Some("physics.rate_hz"), "{e}");
        assert!(matches!(e.problem(), Some(Problem::OutOfRange { .. })));
        let e = SimConfig::from_toml_str("[physics]\nbogus = 1\n").unwrap_err();
        assert!(matches!(e, SimConfigError::Parse { .. }));
        assert!(
            e.to_string().contains("bogus") && e.to_string().contains("line 2"),
            "{e}"
        );
        let e = SimConfig::from_toml_with_overrides("", &["physics.bogus=1".into()]).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = SimConfig::from_toml_str("[link]\ncommand_loss = 1.5\n").unwrap_err();
        assert_eq!(e.field(), Some("link.command_loss"));
        assert_eq!(e.problem(), Some(&Problem::NotProbability(1.5)));
        let e = SimConfig::from_toml_str(
            "[[faults.link_cuts]]\nvehicle = 0\nat_s = 5.0\nuntil_s = 4.0\n",
        )
        .unwrap_err();
        assert_eq!(e.field(), Some("faults.link_cuts[0].until_s"));
        assert!(matches!(
            e.problem(),
            Some(Problem::NotAfter {
                after_field: "at_s",
                ..
            })
        ));
        let e = SimConfig::from_toml_str("[autopilot]\nekf2_ev_ctrl = 16\n").unwrap_err();
        assert_eq!(e.field(), Some("autopilot.ekf2_ev_ctrl"));
        let e = SimConfig::from_toml_str("[telemetry]\nattitude_hz = 300.0\n").unwrap_err();
        assert_eq!(e.field(), Some("telemetry.attitude_hz"));
        assert!(e.to_string().contains("autopilot.rate_hz"), "{e}");
        let e = SimConfig::from_toml_str("[thrust]\nhover_thrust = [0.4, 1.2]\n").unwrap_err();
        assert_eq!(e.field(), Some("thrust.hover_thrust[1]"));
        let e = SimConfig::from_toml_str(
            "[[disturbances]]\nat_s = 1.0\nduration_s = 0.1\nforce_n = [1.0, nan, 0.0]\n",
        )
        .unwrap_err();
        assert_eq!(e.field(), Some("disturbances[0].force_n[1]"));
    }

    #[test]
    fn px4_enums_round_trip_their_parameter_values() {
        for a in OffboardLossAction::ALL {
            assert_eq!(OffboardLossAction::from_px4_value(a.px4_value()), Some(*a));
        }
        assert_eq!(OffboardLossAction::Position.px4_value(), 0);
        assert_eq!(OffboardLossAction::Disarm.px4_value(), 7);
        assert_eq!(LinkLossAction::from_px4_value(4), None);
        assert_eq!(RcInMode::Disabled.px4_value(), 4);
        assert_eq!(HeightReference::Vision.px4_value(), 3);
        let c = SimConfig::from_toml_str(
            "[autopilot]\noffboard_loss_action = \"position\"\ncom_rc_in_mode = \"rc_or_mavlink_keep_first\"\n",
        )
        .unwrap();
        assert_eq!(
            c.autopilot.offboard_loss_action,
            OffboardLossAction::Position
        );
        assert_eq!(c.autopilot.com_rc_in_mode, RcInMode::RcOrMavlinkKeepFirst);
    }

    #[test]
    fn too_stiff_cables_are_rejected_with_the_reason() {
        let c = SimConfig::from_toml_str("[physics]\ncable_stiffness_n_m = 200000.0\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("physics.cable_stiffness_n_m"));
        assert!(matches!(e.problem(), Some(Problem::TooStiff { .. })));
        assert!(e.to_string().contains("too stiff"), "{e}");
        // The same stiffness is fine at a higher physics rate.
        let c = SimConfig::from_toml_str(
            "[physics]\ncable_stiffness_n_m = 200000.0\nrate_hz = 20000.0\n",
        )
        .unwrap();
        c.validate_against(&Config::default(), 3).unwrap();
    }

    #[test]
    fn yaw_gain_bound_fault_indices_and_per_vehicle_lists() {
        let c = SimConfig::from_toml_str("[autopilot]\nyaw_p = 6.0\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("autopilot.yaw_p"));
        let c =
            SimConfig::from_toml_str("[[faults.link_cuts]]\nvehicle = 3\nat_s = 1.0\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("faults.link_cuts[0].vehicle"));
        assert_eq!(
            e.problem(),
            Some(&Problem::NoSuchVehicle {
                index: 3,
                vehicles: 3
            })
        );
        let c =
            SimConfig::from_toml_str("[thrust]\nhover_thrust = [0.4, 0.4, 0.4, 0.4]\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("thrust.hover_thrust"));
    }

    #[test]
    fn the_vehicle_model_rule_names_the_field_and_counts_the_cables() {
        let lab = Config::default();
        let c = SimConfig::default();
        let model =
            |v: &skyhook_core::config::VehicleConfig| crate::physics::QuadModel::from_config(v);
        let check = |v: &skyhook_core::config::VehicleConfig, cables: usize| {
            check_vehicle_model(&model(v), c.autopilot.yaw_p, 0.25, cables, c.dt_s())
        };
        // 5.9 N carries the vehicle (0.5 kg) and a third of the payload (0.25 kg): 5.72 N,
        // not half of it (6.13 N), nor all of it (7.35 N).
        let mut v = lab.vehicle.clone();
        v.f_max_n = 5.9;
        check(&v, 3).unwrap();
        let p = check(&v, 2).unwrap_err();
        assert_eq!(p.field(), "vehicle.f_max_n");
        assert_eq!(p.to_string(), "f_max must be > 6.13 N to hover");
        assert!(check(&v, 1).is_err());
        check(&v, 0).unwrap();
        // The configuration refuses through the same rule, with the same reason.
        let mut weak = lab.clone();
        weak.vehicle.f_max_n = 5.0;
        let e = c.validate_against(&weak, 3).unwrap_err();
        assert_eq!(e.field(), Some("vehicle.f_max_n"));
        assert!(e.to_string().contains("f_max must be > 5.72 N"), "{e}");
        let mut one = lab.clone();
        one.vehicle.f_max_n = 5.9;
        c.validate_against(&one, 3).unwrap();
        assert_eq!(
            c.validate_against(&one, 1).unwrap_err().field(),
            Some("vehicle.f_max_n")
        );
        // Attitude loops and yaw gain.
        let mut v = lab.vehicle.clone();
        v.attitude_kv[1] = 100.0;
        let p = check(&v, 3).unwrap_err();
        assert_eq!(p, ModelProblem::AttitudeLoopUnstable(Axis::Pitch));
        assert_eq!(p.field(), "vehicle.attitude_kp[1]");
        assert_eq!(p.to_string(), "pitch loop unstable at this rate");
        let mut v = lab.vehicle.clone();
        v.attitude_kv[2] = 0.003;
        let p = check(&v, 3).unwrap_err();
        assert_eq!(p.field(), "autopilot.yaw_p");
        assert_eq!(p.to_string(), "yaw_p must be < Kv,z/Izz = 0.50");
    }

    #[test]
    fn vehicle_model_reasons_fit_a_statustext_after_the_parameter_name() {
        // Each rule broken by the parameter that can break it, at the extremes of its range:
        // `NAME: reason` must fit the 50 characters of a STATUSTEXT.
        let lab = Config::default();
        let dt = SimConfig::default().dt_s();
        let with = |f: &dyn Fn(&mut skyhook_core::config::VehicleConfig)| {
            let mut v = lab.vehicle.clone();
            f(&mut v);
            crate::physics::QuadModel::from_config(&v)
        };
        let cases = [
            ("SIM_ATT_KV_R", with(&|v| v.attitude_kv[0] = 100.0), 0.8),
            ("SIM_ATT_KV_P", with(&|v| v.attitude_kv[1] = 100.0), 0.8),
            ("SIM_ATT_KV_Y", with(&|v| v.attitude_kv[2] = 100.0), 0.8),
            ("SIM_ATT_KV_Y", with(&|v| v.attitude_kv[2] = 1e-5), 0.8),
            // The largest bound MC_YAW_P (at most 20) can break.
            ("MC_YAW_P", with(&|v| v.attitude_kv[2] = 0.1199), 20.0),
            ("SIM_F_MAX", with(&|v| v.f_max_n = 0.1), 0.8),
        ];
        for (name, model, yaw_p) in cases {
            let reason = check_vehicle_model(&model, yaw_p, 20.0, 1, dt).unwrap_err();
            let text = format!("{name}: {reason}");
            assert!(text.len() <= 50, "{text} ({} characters)", text.len());
        }
    }

    #[test]
    fn overrides_apply_and_are_validated() {
        let c = SimConfig::from_toml_with_overrides(
            "",
            &[
                "autopilot.com_of_loss_t_s=0.5".into(),
                "autopilot.offboard_loss_action=land".into(),
                "link.gcs_address=\"127.0.0.1:14550\"".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.autopilot.com_of_loss_t_s, 0.5);
        assert_eq!(c.autopilot.offboard_loss_action, OffboardLossAction::Land);
        assert_eq!(c.link.gcs_address, Some("127.0.0.1:14550".parse().unwrap()));
        let e = SimConfig::from_toml_with_overrides("", &["physics.rate_hz".into()]).unwrap_err();
        assert!(matches!(
            e,
            SimConfigError::Override {
                problem: OverrideProblem::MissingEquals,
                ..
            }
        ));
        assert!(e.to_string().contains("key=value"), "{e}");
        let e = SimConfig::from_toml_with_overrides("seed = 1", &["seed.x=1".into()]).unwrap_err();
        assert!(matches!(
            e,
            SimConfigError::Override {
                problem: OverrideProblem::NotASection(_),
                ..
            }
        ));
        let e = SimConfig::from_toml_with_overrides("", &["physics.rate_hz=0".into()]).unwrap_err();
        assert_eq!(e.field(), Some("physics.rate_hz"));
    }

    #[test]
    fn stability_figure_matches_a_direct_simulation() {
        // A unit-mass oscillator integrated with semi-implicit Euler: stable just below the
        // figure 4, unstable just above it.
        let run = |k: f64, c: f64, dt: f64| {
            let (mut x, mut v) = (1.0f64, 0.0f64);
            for _ in 0..20_000 {
                v += dt * (-k * x - c * v);
                x += dt * v;
            }
            x.abs() + v.abs() * dt
        };
        let dt = 1e-3;
        let c_over_k = 1e-3;
        for (fig, stable) in [(3.9, true), (4.1, false)] {
            let k = fig / (dt * (dt + 2.0 * c_over_k));
            assert!((stability_figure(k, k, c_over_k * k, dt) - fig).abs() < 1e-9);
            let amp = run(k, c_over_k * k, dt);
            assert_eq!(amp < 10.0, stable, "figure {fig}: amplitude {amp}");
        }
    }
}
