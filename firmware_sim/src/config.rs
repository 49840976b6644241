//! The simulator's own knobs ([`SimConfig`]): physics rate and cable model, autopilot
//! parameters, telemetry rates, link and motion-capture realism, wind, thrust noise, fault and
//! disturbance schedules.
//!
//! The lab itself (payload, cables, vehicles, addresses, motion capture identity) is the shared
//! [`skyhook_core::config::Config`]; this file holds only what a real lab would not write down.
//! Loaded from TOML (`config/sim.toml` documents every default) with unknown keys rejected, then
//! [`SimConfig::validate`] checks each field and [`SimConfig::validate_against`] the combination
//! with the lab (integrator stability for the configured cable stiffness, yaw-gain stability).
//! Errors name the field as a dotted path, e.g. `physics.cable_stiffness_n_m`.
//!
//! Every realism knob is off by default, so a default run is deterministic and ideal; the
//! comments in `config/sim.toml` give the values that imitate the paper's lab.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use skyhook_core::config::{
    Config, ConfigError, GRAVITY_M_S2, finite, non_negative, parse_message, positive,
};
use std::net::SocketAddr;
use std::path::Path;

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
    /// Longest settling phase of a hover start before it is reported as not converged (s of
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

/// What a vehicle does when the offboard setpoint stream is lost (PX4 `COM_OBL_RC_ACT`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum OffboardLossAction {
    /// Hold position (PX4 value 5).
    Hold,
    /// Land and disarm (PX4 value 4).
    Land,
}

impl OffboardLossAction {
    /// The PX4 `COM_OBL_RC_ACT` value.
    pub fn px4_value(self) -> i32 {
        match self {
            OffboardLossAction::Hold => 5,
            OffboardLossAction::Land => 4,
        }
    }

    /// The action of a PX4 `COM_OBL_RC_ACT` value, if the simulator flies it.
    pub fn from_px4_value(v: i32) -> Option<OffboardLossAction> {
        match v {
            5 => Some(OffboardLossAction::Hold),
            4 => Some(OffboardLossAction::Land),
            _ => None,
        }
    }
}

/// The autopilot: failsafe, offboard entry rule, HOLD/LAND controller (PX4 `MPC_*` defaults
/// scaled to a lab), home position.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AutopilotConfig {
    /// Autopilot loop rate (Hz): mode logic, failsafe checks, HOLD/LAND controller.
    pub rate_hz: f64,
    /// PX4 `COM_OF_LOSS_T`: offboard is lost after this long without a setpoint (s).
    pub com_of_loss_t_s: f64,
    /// PX4 `COM_OBL_RC_ACT`: what to do on offboard loss.
    pub offboard_loss_action: OffboardLossAction,
    /// A setpoint stream counts as established when setpoints keep coming at more than this
    /// rate (Hz, PX4: 2 Hz) ...
    pub offboard_min_rate_hz: f64,
    /// ... for at least this long (s, PX4: about 1 s).
    pub offboard_stream_window_s: f64,
    /// PX4 `MPC_LAND_SPEED`: descent speed in LAND (m/s).
    pub land_speed_m_s: f64,
    /// PX4 `COM_DISARM_LAND`: disarm this long after touch-down in LAND (s).
    pub disarm_land_delay_s: f64,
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
    /// Horizontal speed limit of HOLD and LAND (m/s).
    pub max_speed_xy_m_s: f64,
    /// Climb speed limit (m/s).
    pub max_speed_up_m_s: f64,
    /// Descent speed limit (m/s).
    pub max_speed_down_m_s: f64,
    /// Bound on the velocity integrators (m/s^2 of acceleration).
    pub integrator_limit_m_s2: f64,
    /// Yaw gain of HOLD and of attitude setpoints (1/s): yaw-rate command = yaw_p * yaw error.
    /// Must stay below K_v,z / I_zz (the identified yaw loop's stability bound).
    pub yaw_p: f64,
    /// Latitude of the lab origin for HOME_POSITION (deg).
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
            offboard_min_rate_hz: 2.0,
            offboard_stream_window_s: 1.0,
            land_speed_m_s: 0.3,
            disarm_land_delay_s: 2.0,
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

/// Telemetry stream rates of each vehicle (Hz; 0 turns a stream off). MAVLink
/// SET_MESSAGE_INTERVAL changes them at run time, as on PX4.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetryConfig {
    /// HEARTBEAT (Hz). An extra one is sent at once on every mode or arming change.
    pub heartbeat_hz: f64,
    /// SYS_STATUS (Hz).
    pub sys_status_hz: f64,
    /// ATTITUDE_QUATERNION (Hz).
    pub attitude_quaternion_hz: f64,
    /// LOCAL_POSITION_NED (Hz).
    pub local_position_ned_hz: f64,
    /// EXTENDED_SYS_STATE (Hz).
    pub extended_sys_state_hz: f64,
    /// HOME_POSITION (Hz).
    pub home_position_hz: f64,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        TelemetryConfig {
            heartbeat_hz: 1.0,
            sys_status_hz: 1.0,
            attitude_quaternion_hz: 50.0,
            local_position_ned_hz: 30.0,
            extended_sys_state_hz: 1.0,
            home_position_hz: 0.5,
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
    /// Local address the motion-capture source sends from (port 0: any).
    pub bind: SocketAddr,
}

impl Default for MocapRealism {
    fn default() -> Self {
        MocapRealism {
            noise_position_m: 0.0,
            noise_attitude_rad: 0.0,
            latency_s: 0.0,
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        }
    }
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

fn probability(field: &str, v: f64) -> Result<f64, ConfigError> {
    non_negative(field, v)?;
    if v <= 1.0 {
        Ok(v)
    } else {
        Err(ConfigError::invalid(
            field,
            format!("is a probability (0..1), got {v}"),
        ))
    }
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
///
/// On failure: the configuration field at fault and a reason short enough that a STATUSTEXT
/// (50 characters) holds it after the name of the parameter that broke the rule, e.g.
/// `SIM_F_MAX: f_max must be > 5.72 N to hover`.
pub fn check_vehicle_model(
    model: &crate::physics::QuadModel,
    yaw_p: f64,
    payload_mass_kg: f64,
    cables: usize,
    dt_s: f64,
) -> Result<(), (String, String)> {
    for (k, axis) in ["roll", "pitch", "yaw"].into_iter().enumerate() {
        let (kp, kv, j) = (model.kp[k], model.kv[k], model.inertia[(k, k)]);
        if stability_figure(kp / j, kp, kv, dt_s) > STABILITY_MARGIN_LIMIT {
            return Err((
                format!("vehicle.attitude_kp[{k}]"),
                format!("{axis} loop unstable at this rate"),
            ));
        }
    }
    let yaw_bound = model.kv.z / model.inertia[(2, 2)];
    if yaw_p >= yaw_bound {
        return Err((
            "autopilot.yaw_p".into(),
            format!("yaw_p must be < Kv,z/Izz = {yaw_bound:.2}"),
        ));
    }
    let share_kg = if cables > 0 {
        payload_mass_kg / cables as f64
    } else {
        0.0
    };
    let hover_n = (model.mass_kg + share_kg) * GRAVITY_M_S2;
    if model.f_max_n <= hover_n {
        return Err((
            "vehicle.f_max_n".into(),
            format!("f_max must be > {hover_n:.2} N to hover"),
        ));
    }
    Ok(())
}

impl SimConfig {
    /// Reads, parses and validates a TOML file.
    pub fn load(path: impl AsRef<Path>) -> Result<SimConfig, ConfigError> {
        Self::load_with_overrides(path, &[])
    }

    /// Reads a TOML file, applies `key=value` overrides (see
    /// [`SimConfig::from_toml_with_overrides`]) and validates.
    pub fn load_with_overrides(
        path: impl AsRef<Path>,
        overrides: &[String],
    ) -> Result<SimConfig, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string(), overrides)
    }

    /// Parses and validates TOML text.
    pub fn from_toml_str(text: &str) -> Result<SimConfig, ConfigError> {
        Self::parse(text, "<string>", &[])
    }

    /// Parses TOML text, applies overrides of the form `section.key=value` (the value in TOML
    /// syntax; a bare word is taken as a string), e.g. `autopilot.com_of_loss_t_s=0.5` or
    /// `link.gcs_address="127.0.0.1:14550"`, then validates.
    pub fn from_toml_with_overrides(
        text: &str,
        overrides: &[String],
    ) -> Result<SimConfig, ConfigError> {
        Self::parse(text, "<string>", overrides)
    }

    fn parse(text: &str, origin: &str, overrides: &[String]) -> Result<SimConfig, ConfigError> {
        let parse_err = |message: String| ConfigError::Parse {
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
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.physics;
        positive("physics.rate_hz", p.rate_hz)?;
        if p.rate_hz > 100_000.0 {
            return Err(ConfigError::invalid(
                "physics.rate_hz",
                format!("at most 100000 Hz, got {}", p.rate_hz),
            ));
        }
        positive("physics.cable_stiffness_n_m", p.cable_stiffness_n_m)?;
        non_negative("physics.cable_damping_n_s_m", p.cable_damping_n_s_m)?;
        non_negative("physics.vehicle_drag_n_s_m", p.vehicle_drag_n_s_m)?;
        non_negative("physics.payload_drag_n_s_m", p.payload_drag_n_s_m)?;
        non_negative(
            "physics.payload_angular_drag_n_m_s",
            p.payload_angular_drag_n_m_s,
        )?;
        positive("physics.settle_timeout_s", p.settle_timeout_s)?;

        let a = &self.autopilot;
        positive("autopilot.rate_hz", a.rate_hz)?;
        if a.rate_hz > p.rate_hz {
            return Err(ConfigError::invalid(
                "autopilot.rate_hz",
                format!(
                    "cannot exceed physics.rate_hz = {}, got {}",
                    p.rate_hz, a.rate_hz
                ),
            ));
        }
        positive("autopilot.com_of_loss_t_s", a.com_of_loss_t_s)?;
        positive("autopilot.offboard_min_rate_hz", a.offboard_min_rate_hz)?;
        non_negative(
            "autopilot.offboard_stream_window_s",
            a.offboard_stream_window_s,
        )?;
        positive("autopilot.land_speed_m_s", a.land_speed_m_s)?;
        non_negative("autopilot.disarm_land_delay_s", a.disarm_land_delay_s)?;
        for (name, v) in [
            ("autopilot.xy_p", a.xy_p),
            ("autopilot.z_p", a.z_p),
            ("autopilot.xy_vel_p", a.xy_vel_p),
            ("autopilot.z_vel_p", a.z_vel_p),
            ("autopilot.max_speed_xy_m_s", a.max_speed_xy_m_s),
            ("autopilot.max_speed_up_m_s", a.max_speed_up_m_s),
            ("autopilot.max_speed_down_m_s", a.max_speed_down_m_s),
            ("autopilot.yaw_p", a.yaw_p),
        ] {
            positive(name, v)?;
        }
        for (name, v) in [
            ("autopilot.xy_vel_i", a.xy_vel_i),
            ("autopilot.xy_vel_d", a.xy_vel_d),
            ("autopilot.z_vel_i", a.z_vel_i),
            ("autopilot.z_vel_d", a.z_vel_d),
            ("autopilot.integrator_limit_m_s2", a.integrator_limit_m_s2),
        ] {
            non_negative(name, v)?;
        }
        finite("autopilot.origin_lat_deg", a.origin_lat_deg)?;
        finite("autopilot.origin_lon_deg", a.origin_lon_deg)?;
        finite("autopilot.origin_alt_m", a.origin_alt_m)?;
        if a.origin_lat_deg.abs() > 89.0 {
            return Err(ConfigError::invalid(
                "autopilot.origin_lat_deg",
                format!("must be within +-89 deg, got {}", a.origin_lat_deg),
            ));
        }
        if a.origin_lon_deg.abs() > 180.0 {
            return Err(ConfigError::invalid(
                "autopilot.origin_lon_deg",
                format!("must be within +-180 deg, got {}", a.origin_lon_deg),
            ));
        }

        let t = &self.telemetry;
        for (name, v) in [
            ("telemetry.heartbeat_hz", t.heartbeat_hz),
            ("telemetry.sys_status_hz", t.sys_status_hz),
            ("telemetry.attitude_quaternion_hz", t.attitude_quaternion_hz),
            ("telemetry.local_position_ned_hz", t.local_position_ned_hz),
            ("telemetry.extended_sys_state_hz", t.extended_sys_state_hz),
            ("telemetry.home_position_hz", t.home_position_hz),
        ] {
            non_negative(name, v)?;
            if v > a.rate_hz {
                return Err(ConfigError::invalid(
                    name,
                    format!("cannot exceed autopilot.rate_hz = {}, got {v}", a.rate_hz),
                ));
            }
        }

        let l = &self.link;
        non_negative("link.command_latency_s", l.command_latency_s)?;
        probability("link.command_loss", l.command_loss)?;
        non_negative("link.command_rate_hz", l.command_rate_hz)?;

        let m = &self.mocap;
        non_negative("mocap.noise_position_m", m.noise_position_m)?;
        non_negative("mocap.noise_attitude_rad", m.noise_attitude_rad)?;
        non_negative("mocap.latency_s", m.latency_s)?;

        let w = &self.wind;
        for k in 0..3 {
            finite(&format!("wind.mean_m_s[{k}]"), w.mean_m_s[k])?;
        }
        non_negative("wind.gust_sigma_m_s", w.gust_sigma_m_s)?;
        positive("wind.gust_time_constant_s", w.gust_time_constant_s)?;
        non_negative("thrust_noise.sigma_n", self.thrust_noise.sigma_n)?;
        positive(
            "thrust_noise.time_constant_s",
            self.thrust_noise.time_constant_s,
        )?;

        for (i, c) in self.faults.link_cuts.iter().enumerate() {
            non_negative(&format!("faults.link_cuts[{i}].at_s"), c.at_s)?;
            if let Some(u) = c.until_s {
                finite(&format!("faults.link_cuts[{i}].until_s"), u)?;
                if u <= c.at_s {
                    return Err(ConfigError::invalid(
                        format!("faults.link_cuts[{i}].until_s"),
                        format!("must be after at_s = {}, got {u}", c.at_s),
                    ));
                }
            }
        }
        for (i, &p) in self.faults.packet_loss.iter().enumerate() {
            probability(&format!("faults.packet_loss[{i}]"), p)?;
        }
        for (i, d) in self.disturbances.iter().enumerate() {
            non_negative(&format!("disturbances[{i}].at_s"), d.at_s)?;
            positive(&format!("disturbances[{i}].duration_s"), d.duration_s)?;
            for k in 0..3 {
                finite(&format!("disturbances[{i}].force_n[{k}]"), d.force_n[k])?;
            }
            if let Some(pt) = d.point_m {
                finite(&format!("disturbances[{i}].point_m[0]"), pt[0])?;
                finite(&format!("disturbances[{i}].point_m[1]"), pt[1])?;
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
    /// yaw loop, fault indices.
    pub fn validate_against(&self, lab: &Config, vehicles: usize) -> Result<(), ConfigError> {
        let dt = self.dt_s();
        let v = &lab.vehicle;
        let payload = crate::physics::PayloadModel::from_config(&lab.payload);
        let cables = vehicles.min(3);
        let omega2 = cable_omega2_bound(
            self.physics.cable_stiffness_n_m,
            v.mass_kg,
            payload.mass_kg,
            &payload.inertia_body,
            &payload.attachments_from_com_m[..cables],
        );
        let fig = stability_figure(
            omega2,
            self.physics.cable_stiffness_n_m,
            self.physics.cable_damping_n_s_m,
            dt,
        );
        if fig > STABILITY_MARGIN_LIMIT {
            return Err(ConfigError::invalid(
                "physics.cable_stiffness_n_m",
                format!(
                    "{} N/m with {} N s/m at {} Hz is too stiff for the integrator: \
                     omega_max^2 dt (dt + 2c/k) = {fig:.2} > {STABILITY_MARGIN_LIMIT} \
                     (omega_max <= {:.0} rad/s); lower the stiffness or damping, or raise \
                     physics.rate_hz",
                    self.physics.cable_stiffness_n_m,
                    self.physics.cable_damping_n_s_m,
                    self.physics.rate_hz,
                    omega2.sqrt()
                ),
            ));
        }
        check_vehicle_model(
            &crate::physics::QuadModel::from_config(v),
            self.autopilot.yaw_p,
            lab.payload.mass_kg,
            cables,
            dt,
        )
        .map_err(|(field, reason)| ConfigError::invalid(field, reason))?;
        for (i, c) in self.faults.link_cuts.iter().enumerate() {
            if c.vehicle >= vehicles {
                return Err(ConfigError::invalid(
                    format!("faults.link_cuts[{i}].vehicle"),
                    format!("no vehicle {} among {vehicles}", c.vehicle),
                ));
            }
        }
        if self.faults.packet_loss.len() > vehicles {
            return Err(ConfigError::invalid(
                "faults.packet_loss",
                format!(
                    "{} entries for {vehicles} vehicles",
                    self.faults.packet_loss.len()
                ),
            ));
        }
        Ok(())
    }
}

/// Applies one `dotted.key=value` override to a TOML table.
fn apply_override(root: &mut toml::Table, text: &str) -> Result<(), ConfigError> {
    let bad = |reason: String| ConfigError::invalid(format!("--set {text}"), reason);
    let (key, raw) = text
        .split_once('=')
        .ok_or_else(|| bad("expected key=value".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad(format!("`{key}` is not a dotted key")));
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
            .ok_or_else(|| bad(format!("`{p}` is not a section")))?;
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
        let text = include_str!("../../config/sim.toml");
        let file = SimConfig::from_toml_str(text).unwrap();
        assert_eq!(file, d);
    }

    #[test]
    fn errors_name_the_field() {
        let e = SimConfig::from_toml_str("[physics]\nrate_hz = -1\n").unwrap_err();
        assert_eq!(e.field(), Some("physics.rate_hz"), "{e}");
        let e = SimConfig::from_toml_str("[physics]\nbogus = 1\n").unwrap_err();
        assert!(
            e.to_string().contains("bogus") && e.to_string().contains("line 2"),
            "{e}"
        );
        let e = SimConfig::from_toml_with_overrides("", &["physics.bogus=1".into()]).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = SimConfig::from_toml_str("[link]\ncommand_loss = 1.5\n").unwrap_err();
        assert_eq!(e.field(), Some("link.command_loss"));
        let e = SimConfig::from_toml_str(
            "[[faults.link_cuts]]\nvehicle = 0\nat_s = 5.0\nuntil_s = 4.0\n",
        )
        .unwrap_err();
        assert_eq!(e.field(), Some("faults.link_cuts[0].until_s"));
    }

    #[test]
    fn too_stiff_cables_are_rejected_with_the_reason() {
        let c = SimConfig::from_toml_str("[physics]\ncable_stiffness_n_m = 200000.0\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("physics.cable_stiffness_n_m"));
        assert!(e.to_string().contains("too stiff"), "{e}");
        // The same stiffness is fine at a higher physics rate.
        let c = SimConfig::from_toml_str(
            "[physics]\ncable_stiffness_n_m = 200000.0\nrate_hz = 20000.0\n",
        )
        .unwrap();
        c.validate_against(&Config::default(), 3).unwrap();
    }

    #[test]
    fn yaw_gain_bound_and_fault_indices() {
        let c = SimConfig::from_toml_str("[autopilot]\nyaw_p = 6.0\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("autopilot.yaw_p"));
        let c =
            SimConfig::from_toml_str("[[faults.link_cuts]]\nvehicle = 3\nat_s = 1.0\n").unwrap();
        let e = c.validate_against(&Config::default(), 3).unwrap_err();
        assert_eq!(e.field(), Some("faults.link_cuts[0].vehicle"));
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
        let (field, reason) = check(&v, 2).unwrap_err();
        assert_eq!(field, "vehicle.f_max_n");
        assert_eq!(reason, "f_max must be > 6.13 N to hover");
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
        let (field, reason) = check(&v, 3).unwrap_err();
        assert_eq!(field, "vehicle.attitude_kp[1]");
        assert_eq!(reason, "pitch loop unstable at this rate");
        let mut v = lab.vehicle.clone();
        v.attitude_kv[2] = 0.003;
        let (field, reason) = check(&v, 3).unwrap_err();
        assert_eq!(field, "autopilot.yaw_p");
        assert_eq!(reason, "yaw_p must be < Kv,z/Izz = 0.50");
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
            let (_, reason) = check_vehicle_model(&model, yaw_p, 20.0, 1, dt).unwrap_err();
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
        assert!(e.to_string().contains("key=value"), "{e}");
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
