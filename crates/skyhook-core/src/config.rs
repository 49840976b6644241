//! Configuration of the lab: payload, cables, vehicles, limits, network, control, planning, API.
//!
//! Loaded from TOML (`config/default.toml` is the paper's lab) with [`Config::load`] or
//! [`Config::from_toml_str`]. Unknown keys are rejected by serde; the physical and logical
//! consistency checks live in [`Config::validate`], and every error names the field
//! (as a dotted path, e.g. `payload.x3p_m`) and the reason.
//!
//! Units are in the field names (`_m`, `_kg`, `_n`, `_s`, `_hz`, `_rad`) wherever they could be
//! ambiguous. Angles are radians.

use crate::check::Rule;
use crate::{check, field_path};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::Path;

/// Standard gravity (m/s^2), the `g0` of docs/DESIGN.md.
pub const GRAVITY_M_S2: f64 = 9.80665;

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// Path that was being read.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema (includes unknown keys).
    #[error("config {origin}: {message}")]
    Parse {
        /// File path or `<string>`.
        origin: String,
        /// The parser's message (names the key and the line).
        message: String,
    },
    /// A value parsed but is physically or logically invalid.
    #[error("config field `{field}`: {reason}")]
    Invalid {
        /// Dotted path of the offending field, e.g. `payload.x3p_m`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl ConfigError {
    /// Builds an [`ConfigError::Invalid`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The dotted field path, when the error is about one field.
    pub fn field(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// The whole configuration. Every section has defaults equal to the paper's lab, so an empty
/// file is a valid configuration.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The rigid payload and its cables.
    pub payload: PayloadConfig,
    /// Feasibility limits shared by planning, control and the failsafe.
    pub limits: LimitsConfig,
    /// The flight volume.
    pub workspace: WorkspaceConfig,
    /// The identified quadrotor model (paper Sect. 6.1), shared with the simulator.
    pub vehicle: VehicleConfig,
    /// MAVLink endpoints and link timing.
    pub network: NetworkConfig,
    /// Motion capture input.
    pub mocap: MocapConfig,
    /// Motion capture forwarded to the vehicles as external vision, and the lab's EKF origin.
    pub vision: VisionConfig,
    /// The vision bridge: external vision from a process of its own (`skyhook bridge`).
    pub bridge: BridgeConfig,
    /// Stock ground stations (QGroundControl, MAVProxy) attached beside the station.
    pub gcs: GcsConfig,
    /// The control loop (paper Sects. 4, 5.2, 6.1).
    pub control: ControlConfig,
    /// The sampling-based planner (paper Sect. 5.1).
    pub planner: PlannerConfig,
    /// Team failsafe thresholds.
    pub failsafe: FailsafeConfig,
    /// How missions start, finish and are logged.
    pub mission: MissionConfig,
    /// The operator HTTP API.
    pub api: ApiConfig,
}

/// The payload plate and its cables (docs/DESIGN.md Sect. 1). Attachment points are given in the payload
/// frame B: P1 = 0, P2 = (x2p, 0, 0), P3 = (x3p, y3p, 0).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PayloadConfig {
    /// x of attachment point P2 in B (m). Must exceed `x3p_m`.
    pub x2p_m: f64,
    /// x of attachment point P3 in B (m).
    pub x3p_m: f64,
    /// y of attachment point P3 in B (m). Must be positive.
    pub y3p_m: f64,
    /// Payload mass (kg).
    pub mass_kg: f64,
    /// Centre of mass (x, y) in B (m), in the plane of the attachment points and strictly inside
    /// the triangle. `None`: the centroid.
    pub centre_of_mass_m: Option<[f64; 2]>,
    /// Free length of cable i, from P_i to robot i (m).
    pub cable_lengths_m: [f64; 3],
    /// Inertia about the centre of mass in B (kg m^2), row-major 3x3. `None`: a uniform thin
    /// triangular plate with the attachment points as corners.
    pub inertia_kg_m2: Option<[[f64; 3]; 3]>,
    /// The name of the payload's rigid body in the motion-capture software (its pivot at the
    /// centre of mass, axes those of frame B). Omitted: `payload`. MAVLink sources track it as
    /// component `mocap.payload_component_id`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mocap_body: Option<String>,
}

impl Default for PayloadConfig {
    fn default() -> Self {
        PayloadConfig {
            x2p_m: 1.0,
            x3p_m: 0.5,
            y3p_m: 0.87,
            mass_kg: 0.25,
            centre_of_mass_m: None,
            cable_lengths_m: [1.0; 3],
            inertia_kg_m2: None,
            mocap_body: None,
        }
    }
}

/// Feasibility limits: the set Q_M of the paper plus what real vehicles need (docs/DESIGN.md Sect. 8).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Maximum cable tension lambda_max (N). Default: the Hummingbird's 0.2 kg payload capacity
    /// times g0.
    pub max_tension_n: f64,
    /// Cone margin delta (dimensionless cone coordinate eta): the planner keeps configurations
    /// whose every eta_ij is at least delta, and the control law activates the cone constraint of
    /// eta_ij when it falls below delta.
    pub cone_delta: f64,
    /// Minimum distance between any two robots (m): rotor disc clearance.
    pub min_separation_m: f64,
    /// Largest payload roll or pitch a trajectory may ask for (rad).
    pub max_tilt_rad: f64,
    /// Least height of every robot above the payload's highest attachment point (m): the
    /// vehicle's frame and rotors hang below its centre and must clear the plate and the cables'
    /// upper ends when the payload swings.
    pub min_payload_clearance_m: f64,
    /// Largest share of `vehicle.f_max_n` a robot may need just to hover while holding its cable
    /// (dimensionless, 0..1]; the rest is the control authority kept for disturbances.
    pub max_hover_thrust_fraction: f64,
    /// Largest tilt a robot may need just to hover while its cable pulls sideways (rad); at most
    /// the attitude command range min(`vehicle.alpha_max_rad`, `vehicle.beta_max_rad`).
    pub max_hover_tilt_rad: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        LimitsConfig {
            max_tension_n: 0.2 * GRAVITY_M_S2,
            cone_delta: 0.05,
            min_separation_m: 0.6,
            max_tilt_rad: 0.6,
            min_payload_clearance_m: 0.3,
            max_hover_thrust_fraction: 0.75,
            max_hover_tilt_rad: 0.35,
        }
    }
}

/// The flight volume, an axis-aligned box in the world frame (z up).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct WorkspaceConfig {
    /// Lower corner (x, y, z) in W (m).
    pub min_m: [f64; 3],
    /// Upper corner (x, y, z) in W (m).
    pub max_m: [f64; 3],
}

impl Default for WorkspaceConfig {
    fn default() -> Self {
        // The paper's 6.7 m x 4.4 m x 2.75 m room, centred on the origin in x and y.
        WorkspaceConfig {
            min_m: [-3.35, -2.2, 0.0],
            max_m: [3.35, 2.2, 2.75],
        }
    }
}

impl WorkspaceConfig {
    /// True when `p` (W, m) is inside the box, boundary included.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min_m[k] && p[k] <= self.max_m[k])
    }
}

/// The identified quadrotor model (paper Sect. 6.1, eq. 16) with Hummingbird-class defaults.
/// The ground station uses it to turn forces into setpoints; the simulator flies it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Number of vehicles in the team. The mechanics are for three.
    pub count: usize,
    /// Vehicle mass without payload (kg).
    pub mass_kg: f64,
    /// Body inertia diagonal (Ixx, Iyy, Izz) about the centre of mass (kg m^2).
    pub inertia_kg_m2: [f64; 3],
    /// Roll command scale alpha_max: roll_d = v1 * alpha_max (rad).
    pub alpha_max_rad: f64,
    /// Pitch command scale beta_max: pitch_d = v2 * beta_max (rad).
    pub beta_max_rad: f64,
    /// Yaw-rate command scale gamma_inc: yaw rate command = v3 * gamma_inc (rad/s).
    pub gamma_inc_rad_s: f64,
    /// Maximum collective thrust f_max: f_z = v4 * f_max (N).
    pub f_max_n: f64,
    /// Onboard attitude loop proportional gains K_p (roll, pitch, yaw) (N m / rad).
    pub attitude_kp: [f64; 3],
    /// Onboard attitude loop rate gains K_v (roll, pitch, yaw) (N m s / rad).
    pub attitude_kv: [f64; 3],
}

impl Default for VehicleConfig {
    fn default() -> Self {
        VehicleConfig {
            count: 3,
            mass_kg: 0.5,
            inertia_kg_m2: [0.0035, 0.0035, 0.006],
            alpha_max_rad: 0.5,
            beta_max_rad: 0.5,
            gamma_inc_rad_s: 1.0,
            f_max_n: 10.0,
            attitude_kp: [0.35, 0.35, 0.06],
            attitude_kv: [0.045, 0.045, 0.03],
        }
    }
}

/// One vehicle's MAVLink endpoint pair, as the ground station sees it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleLinkConfig {
    /// MAVLink system id of the vehicle (1..=254).
    pub system_id: u8,
    /// MAVLink component id of the vehicle's autopilot (1 = MAV_COMP_ID_AUTOPILOT1).
    #[serde(default = "default_autopilot_component")]
    pub component_id: u8,
    /// Local address the ground station binds for this vehicle (PX4 offboard port 14540+i).
    pub listen: SocketAddr,
    /// The vehicle's address the ground station sends to (PX4 SITL: 14580+i).
    pub remote: SocketAddr,
    /// The vehicle's MAVLink port for the vision bridge (`bridge.enabled`), which sends it its
    /// external vision from a process of its own: on PX4 a second MAVLink instance (e.g.
    /// `mavlink start -u 14590 -m minimal`), so that the bridge's frames never become the
    /// address PX4 answers the ground station's link on. Omitted: `remote`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vision_remote: Option<SocketAddr>,
    /// The name of this robot's rigid body in the motion-capture software (Motive's asset name,
    /// the VRPN tracker's name before `@`). Omitted: `robot<i+1>`. MAVLink sources track it by
    /// component id instead (`system_id`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mocap_body: Option<String>,
}

impl VehicleLinkConfig {
    /// Where the vision bridge sends this vehicle's external vision.
    pub fn vision_address(&self) -> SocketAddr {
        self.vision_remote.unwrap_or(self.remote)
    }
}

fn default_autopilot_component() -> u8 {
    1
}

/// MAVLink endpoints and link timing (docs/DESIGN.md Sect. 10).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// The ground station's MAVLink system id. The default, [`DEFAULT_STATION_SYSTEM_ID`]
    /// (246), is not a stock ground station's: QGroundControl, MAVProxy and Mission Planner
    /// use 255 and MAVSDK 245, so a QGC attached through `[gcs]` (or beside the station on the
    /// vehicles' own links) is never taken for this station, nor this station for it.
    pub gcs_system_id: u8,
    /// The ground station's component id (190 = MAV_COMP_ID_MISSIONPLANNER).
    pub gcs_component_id: u8,
    /// Heartbeat period in both directions (s).
    pub heartbeat_period_s: f64,
    /// A vehicle is lost after this long without any valid frame from it, heartbeat or other
    /// (s); a lost link comes back with the vehicle's next heartbeat.
    pub heartbeat_timeout_s: f64,
    /// Time to wait for a COMMAND_ACK before retrying (s).
    pub command_timeout_s: f64,
    /// Retries after the first attempt before a command is reported as timed out.
    pub command_retries: u32,
    /// Copies of each attitude setpoint sent after the original, evenly spaced within the
    /// control period (0..=3): on a lossy command link a lost setpoint is replaced by its copy
    /// before the vehicle's next sample instead of the vehicle flying the previous one for a
    /// whole period (independent losses p leave p^(1 + repeats)).
    #[schemars(range(max = MAX_SETPOINT_REPEATS))]
    pub setpoint_repeats: u32,
    /// MAVLink 2 signing: path to a file holding the 32-byte secret key as 64 hex digits.
    /// `None`: signing off.
    pub signing_key_file: Option<String>,
    /// One entry per vehicle, in vehicle order.
    pub vehicles: Vec<VehicleLinkConfig>,
}

/// The station's default MAVLink system id (`network.gcs_system_id`): 246, clear of the stock
/// ground stations' 255 (QGroundControl, MAVProxy, Mission Planner) and 245 (MAVSDK), of the
/// vehicles' 1.. and of motion capture's 250.
pub const DEFAULT_STATION_SYSTEM_ID: u8 = 246;

/// The vision bridge's component id within the station's system (`skyhook bridge`:
/// MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY), which `network.gcs_component_id` must not take.
pub const VISION_BRIDGE_COMPONENT_ID: u8 = 197;

/// Most copies `network.setpoint_repeats` may ask for of each attitude setpoint.
const MAX_SETPOINT_REPEATS: u32 = 3;

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            gcs_system_id: DEFAULT_STATION_SYSTEM_ID,
            gcs_component_id: 190,
            heartbeat_period_s: 1.0,
            heartbeat_timeout_s: 3.0,
            command_timeout_s: 0.5,
            command_retries: 3,
            setpoint_repeats: 1,
            signing_key_file: None,
            vehicles: (0..3u16)
                .map(|i| VehicleLinkConfig {
                    system_id: (i + 1) as u8,
                    component_id: 1,
                    listen: SocketAddr::from(([127, 0, 0, 1], 14540 + i)),
                    remote: SocketAddr::from(([127, 0, 0, 1], 14580 + i)),
                    vision_remote: Some(SocketAddr::from(([127, 0, 0, 1], 14590 + i))),
                    mocap_body: None,
                })
                .collect(),
        }
    }
}

/// Motion capture input: a MAVLink source (the simulator plays the paper's Vicon).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MocapConfig {
    /// Address the ground station binds to receive motion capture.
    pub listen: SocketAddr,
    /// MAVLink system id of the motion capture source.
    pub system_id: u8,
    /// Component id of the payload body. Robot i is tracked as the component equal to its
    /// vehicle's system id.
    pub payload_component_id: u8,
    /// Nominal motion capture rate (Hz).
    pub rate_hz: f64,
    /// Motion capture is stale after this long without a sample (s).
    pub timeout_s: f64,
    /// For sources that send no velocity (NatNet, VRPN, ATT_POS_MOCAP, ODOMETRY with NaN
    /// velocities): each body's velocity is the least-squares slope of its positions over this
    /// long on the capture clock (s, 0.005 to 1). Longer is smoother and lags more (by half
    /// the window): 1 mm of noise at 100 Hz gives 0.024 m/s over 0.05 s.
    pub velocity_window_s: f64,
    /// The protocol motion capture arrives in (docs/MOCAP.md): MAVLink ODOMETRY or
    /// ATT_POS_MOCAP on `listen` (the default), OptiTrack NatNet (`[mocap.natnet]`), or VRPN
    /// (`[mocap.vrpn]`). With `bridge.enabled` only the bridge reads this source; it relays the
    /// poses to the station as MAVLink.
    pub source: MocapSourceKind,
    /// The up axis of the motion-capture system's frame, for NatNet and VRPN: `"z"` (Vicon;
    /// Motive with Up Axis Z) or `"y"` (Motive's default). MAVLink sources send NED.
    pub up_axis: crate::mocap::UpAxis,
    /// OptiTrack Motive's NatNet stream (`source = "natnet"`).
    pub natnet: NatNetConfig,
    /// A VRPN server: Motive or Vicon Tracker (`source = "vrpn"`).
    pub vrpn: VrpnConfig,
}

impl Default for MocapConfig {
    fn default() -> Self {
        MocapConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 14600)),
            system_id: 250,
            payload_component_id: 100,
            rate_hz: 100.0,
            timeout_s: 0.25,
            velocity_window_s: 0.05,
            source: MocapSourceKind::Mavlink,
            up_axis: crate::mocap::UpAxis::Z,
            natnet: NatNetConfig::default(),
            vrpn: VrpnConfig::default(),
        }
    }
}

/// The motion-capture names of the tracked bodies ([`Config::mocap_body_names`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MocapBodyNames {
    /// Robot i's body, in vehicle order.
    pub robots: Vec<String>,
    /// The payload's body.
    pub payload: String,
}

/// The protocol of the motion-capture source (`mocap.source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MocapSourceKind {
    /// MAVLink ODOMETRY (or ATT_POS_MOCAP) from system `mocap.system_id` on `mocap.listen`.
    #[default]
    Mavlink,
    /// OptiTrack NatNet from Motive (`[mocap.natnet]`).
    Natnet,
    /// VRPN trackers (`[mocap.vrpn]`).
    Vrpn,
}

impl std::fmt::Display for MocapSourceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            MocapSourceKind::Mavlink => "mavlink",
            MocapSourceKind::Natnet => "natnet",
            MocapSourceKind::Vrpn => "vrpn",
        })
    }
}

/// How a NatNet client receives frames (`mocap.natnet.transport`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum NatNetTransport {
    /// Motive's default: frames to the multicast group, joined on `local_interface`.
    #[default]
    Multicast,
    /// Frames sent to the client alone, after its NAT_CONNECT on the command port; kept alive
    /// with keep-alives every `keepalive_s`.
    Unicast,
}

/// OptiTrack Motive's NatNet stream (Motive: View > Data Streaming; docs/MOCAP.md).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct NatNetConfig {
    /// Motive's address (its "Local Interface" in the streaming pane).
    pub server: std::net::IpAddr,
    /// Motive's command port (NAT_CONNECT, MODELDEF requests, keep-alives): 1510.
    pub command_port: u16,
    /// The data port frames are sent to: 1511.
    pub data_port: u16,
    /// Multicast or unicast.
    pub transport: NatNetTransport,
    /// The multicast group (Motive's default 239.255.42.99).
    pub multicast_group: std::net::Ipv4Addr,
    /// The local interface address to bind and join the group on (0.0.0.0: the interface
    /// that routes to `server`).
    pub local_interface: std::net::Ipv4Addr,
    /// Period of the client's keep-alives in unicast, and of its NAT_CONNECT until the server
    /// answers with SERVERINFO (s).
    pub keepalive_s: f64,
    /// Period of MODELDEF requests while a streamed body's id has no name yet (s).
    pub modeldef_retry_s: f64,
}

impl Default for NatNetConfig {
    fn default() -> Self {
        NatNetConfig {
            server: std::net::IpAddr::from([127, 0, 0, 1]),
            command_port: 1510,
            data_port: 1511,
            transport: NatNetTransport::Multicast,
            multicast_group: std::net::Ipv4Addr::new(239, 255, 42, 99),
            local_interface: std::net::Ipv4Addr::UNSPECIFIED,
            keepalive_s: 1.0,
            modeldef_retry_s: 1.0,
        }
    }
}

/// A VRPN server (Motive: Data Streaming > VRPN; Vicon Tracker: VRPN is always on), one tracker
/// per body named `<mocap_body>@<server>` with the pose in sensor 0.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VrpnConfig {
    /// The server's TCP address (VRPN's port is 3883).
    pub server: SocketAddr,
    /// Accept the server's UDP data channel where it offers one (VRPN's `lossy` channel): the
    /// poses then arrive over UDP, the session stays on TCP.
    pub udp: bool,
    /// Wait this long before connecting again after the server closed or refused (s).
    pub reconnect_s: f64,
}

impl Default for VrpnConfig {
    fn default() -> Self {
        VrpnConfig {
            server: SocketAddr::from(([127, 0, 0, 1], 3883)),
            udp: true,
            reconnect_s: 1.0,
        }
    }
}

/// Motion capture forwarded to each vehicle as its external vision (PX4 indoors has a position
/// only from it), and the lab's geographic origin sent once per connection as the vehicle's EKF
/// origin (PX4's HOLD needs a global position). DESIGN Sect. 10.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// ODOMETRY rate per vehicle (Hz), 20..=200 and at most `mocap.rate_hz` (only new motion
    /// capture samples are forwarded). PX4's EKF2 starts fusing external vision only with
    /// samples less than 200 ms apart, so 20 Hz leaves room for three lost frames in a row.
    pub rate_hz: f64,
    /// Standard deviation of each position axis (m), sent as the ODOMETRY pose covariance.
    pub position_std_m: f64,
    /// Standard deviation of each attitude angle (rad), sent as the ODOMETRY pose covariance.
    pub attitude_std_rad: f64,
    /// Standard deviation of each velocity axis (m/s), sent as the ODOMETRY velocity covariance.
    pub velocity_std_m_s: f64,
    /// Latitude of the lab's origin, the world frame's (0, 0, 0) (degrees, WGS84, -90..=90).
    pub origin_lat_deg: f64,
    /// Longitude of the lab's origin (degrees, WGS84, -180..=180).
    pub origin_lon_deg: f64,
    /// Altitude of the lab's origin above mean sea level (m, -500..=10000).
    pub origin_alt_m: f64,
    /// SET_GPS_GLOBAL_ORIGIN is re-sent this often until the vehicle confirms it (s).
    pub origin_resend_s: f64,
    /// ... and at most this many times per connection.
    pub origin_max_sends: u32,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            rate_hz: 30.0,
            position_std_m: 0.01,
            attitude_std_rad: 0.02,
            velocity_std_m_s: 0.05,
            // The GRASP Lab, University of Pennsylvania (the paper's lab).
            origin_lat_deg: 39.9522,
            origin_lon_deg: -75.1927,
            origin_alt_m: 22.0,
            origin_resend_s: 1.0,
            origin_max_sends: 10,
        }
    }
}

/// The vision bridge (`skyhook bridge`): the vehicles' external vision sent by a process of its
/// own, so that a ground station that stops (or dies) in flight does not blind them: each vehicle
/// keeps fusing motion capture and its offboard-loss failsafe holds position on it. The bridge
/// receives motion capture on `mocap.listen`, relays every datagram to `station_mocap` (the
/// ground station's motion-capture input while the bridge is on) and sends each vehicle its
/// own pose as ODOMETRY at `vision.rate_hz` to its `network.vehicles[i].vision_remote`. The
/// ground station then sends only the EKF origin (it hears the vehicles' answers); `skyhook
/// serve` starts the bridge, or re-attaches to the one already running.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Run the bridge (`false`: the ground station forwards vision on each vehicle's link).
    pub enabled: bool,
    /// Where the bridge relays motion capture: the ground station binds it instead of
    /// `mocap.listen` while the bridge is on.
    pub station_mocap: SocketAddr,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            enabled: false,
            station_mocap: SocketAddr::from(([127, 0, 0, 1], 14601)),
        }
    }
}

/// What an attached ground station may do (`gcs.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GcsMode {
    /// Reads pass; disarm, land, hold and termination go through the operator's interlock;
    /// mode changes, arming, parameter writes, setpoints and manual control pass only while no
    /// mission flies.
    Gate,
    /// Only reads (and heartbeats, TIMESYNC) pass: a ground station that must only watch.
    Observe,
}

/// Stock ground stations attached beside the station (docs/GCS.md): every vehicle's frames
/// forwarded to each of them unchanged, and what they send routed to the vehicle it addresses
/// after the station's gate (`mode`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GcsConfig {
    /// The ground stations' UDP addresses (QGroundControl listens on 14550). Empty: off. The
    /// station sends to each from a socket of its own on an ephemeral port and takes frames
    /// only from that address.
    pub forward: Vec<SocketAddr>,
    /// What they may send.
    pub mode: GcsMode,
    /// Frames per second each ground station may send (frames/s, a token bucket holding one
    /// second's worth): beyond it frames are dropped and counted.
    pub rate_limit_hz: f64,
    /// Frames queued towards each ground station between two sends (frames): beyond it they
    /// are dropped and counted, so a slow ground station never delays the control loop.
    pub queue_frames: usize,
}

/// Most frames `gcs.queue_frames` may hold per ground station.
const MAX_GCS_QUEUE_FRAMES: usize = 65_536;

impl Default for GcsConfig {
    fn default() -> Self {
        GcsConfig {
            forward: Vec::new(),
            mode: GcsMode::Gate,
            rate_limit_hz: 200.0,
            queue_frames: 4096,
        }
    }
}

impl Config {
    /// The motion-capture names of the bodies (`network.vehicles[i].mocap_body`,
    /// `payload.mocap_body`), with their defaults `robot<i+1>` and `payload`.
    pub fn mocap_body_names(&self) -> MocapBodyNames {
        self.mocap_body_names_for(self.network.vehicles.len())
    }

    /// [`Config::mocap_body_names`] for `n` robots (the simulator may fly more vehicles than
    /// `network.vehicles` lists): `robot<i+1>` beyond the list.
    pub fn mocap_body_names_for(&self, n: usize) -> MocapBodyNames {
        MocapBodyNames {
            robots: (0..n)
                .map(|i| {
                    self.network
                        .vehicles
                        .get(i)
                        .and_then(|v| v.mocap_body.clone())
                        .unwrap_or_else(|| format!("robot{}", i + 1))
                })
                .collect(),
            payload: self
                .payload
                .mocap_body
                .clone()
                .unwrap_or_else(|| "payload".to_string()),
        }
    }

    /// Where the ground station receives motion capture: from the bridge while it is on,
    /// else from the motion-capture system itself.
    pub fn station_mocap_address(&self) -> SocketAddr {
        if self.bridge.enabled {
            self.bridge.station_mocap
        } else {
            self.mocap.listen
        }
    }
}

/// The control loop: per-robot law (eq. 15), path following (Sect. 5.2), PID (Sect. 6.1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Control loop rate (Hz); the paper's link ran at 20 Hz. At most 200.
    pub rate_hz: f64,
    /// Diagonal of the velocity gain K of eq. (11) (1/s).
    pub gain_k: [f64; 3],
    /// Robot speed limit applied to the law's output (m/s).
    pub max_speed_m_s: f64,
    /// Path speed v_path in trajectory waypoints per second, for segments without a time or
    /// speed of their own: a segment the planner densified into n planned steps goes at
    /// n * v_path planned waypoints per second, so densification does not change the timing.
    pub path_speed_wp_s: f64,
    /// Position PID proportional gain (N/m).
    pub pid_kp: f64,
    /// Position PID integral gain (N/(m s)).
    pub pid_ki: f64,
    /// Velocity-error (derivative) gain (N s/m).
    pub pid_kd: f64,
    /// Bound on the integral term's force (N).
    pub pid_integral_limit_n: f64,
    /// Guard every cone coordinate with the one-step look-ahead bound
    /// d(eta)/dt >= min(0, (delta - eta) / dt), so that a control step cannot jump through the
    /// band eta < delta; `false`: the paper's guard, d(eta)/dt >= 0 only once eta < delta.
    pub cone_lookahead: bool,
    /// Time constant of the low-pass filter on the payload's finite-difference velocity (s);
    /// 0 = raw differences.
    pub velocity_filter_s: f64,
    /// Largest distance between a vehicle's integrated reference position and its measured
    /// position (m): the PID's position error is bounded by it.
    pub reference_leash_m: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            rate_hz: 20.0,
            gain_k: [1.0; 3],
            max_speed_m_s: 0.3,
            path_speed_wp_s: 0.25,
            pid_kp: 1.2,
            pid_ki: 0.3,
            pid_kd: 1.2,
            pid_integral_limit_n: 1.5,
            cone_lookahead: true,
            velocity_filter_s: 0.05,
            reference_leash_m: 0.25,
        }
    }
}

/// The sampling-based planner (paper Sect. 5.1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Samples of (x1^, y1^, y2^) drawn per waypoint.
    pub samples: usize,
    /// Seed of the sampler's random generator.
    pub seed: u64,
    /// Lower bounds of (x1^, y1^, y2^), the normalized cable directions (dimensionless).
    /// The default box holds every feasible sample of the paper's lab up to
    /// `limits.max_tilt_rad` (found on a 0.1 grid over [-3, 3]^3: x1^ in [-2.5, 0.6],
    /// y1^, y2^ in [-1.8, 0.6]).
    pub param_min: [f64; 3],
    /// Upper bounds of (x1^, y1^, y2^) (dimensionless).
    pub param_max: [f64; 3],
    /// Densification: the planner inserts poses between trajectory waypoints so that the
    /// payload's centre of mass moves at most this far from one planned pose to the next (m).
    pub max_pose_step_m: f64,
    /// ... and the payload turns at most this much from one planned pose to the next (rad, the
    /// angle of the relative rotation).
    pub max_pose_step_rad: f64,
    /// The largest move of any one robot between consecutive planned configurations (m), for
    /// both metrics.
    pub max_robot_step_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            samples: 2000,
            seed: 1,
            param_min: [-2.5, -2.0, -2.0],
            param_max: [0.75; 3],
            max_pose_step_m: 0.1,
            max_pose_step_rad: 0.1,
            max_robot_step_m: 0.3,
        }
    }
}

/// How the mission executor starts, finishes and logs a mission.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MissionConfig {
    /// Preflight: every robot must be within this distance of the plan's first configuration (m).
    pub start_tolerance_m: f64,
    /// Setpoints stream this long before OFFBOARD is requested (s); PX4 wants > 2 Hz for ~1 s.
    pub stream_before_offboard_s: f64,
    /// Every vehicle must be in OFFBOARD this long after the request, else the team holds (s).
    pub offboard_timeout_s: f64,
    /// At the end of the plan the mission completes once every robot is this close to its final
    /// position (m) ...
    pub finish_tolerance_m: f64,
    /// ... or this long after the progress reached the end (s).
    pub finish_timeout_s: f64,
    /// Directory of the per-mission telemetry logs (`<mission>.tlog`) and tracks
    /// (`<mission>.track.jsonl`), relative to `api.data_dir` (an absolute path is used as it is).
    pub tlog_dir: String,
    /// How a mission starts: `hover` (the team armed and hovering at the plan's first
    /// configuration, straight to following; the team holds at the end) or `ground` (disarmed
    /// on the floor around the resting payload, from the floor to the floor).
    pub start: MissionStart,
    /// A battery below this share (%) on any vehicle sets the payload down and lands the team
    /// (ground start; 0: never).
    pub min_battery_pct: f64,
    /// The timings and tolerances of a mission from the ground.
    pub ground: GroundMissionConfig,
}

/// How a mission starts (`mission.start`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum MissionStart {
    /// Armed and hovering at the plan's first configuration.
    #[default]
    Hover,
    /// Disarmed on the floor, the payload resting, cables slack.
    Ground,
}

/// The phases of a mission from the ground (`[mission.ground]`): each move is a straight leg
/// of the whole team at a speed, finished when every robot is within `arrive_tolerance_m` of
/// its end and has stayed there `settle_s`, and given up (the phase's abort) `leg_timeout_s`
/// after its planned duration.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GroundMissionConfig {
    /// Arming: setpoints stream this long before OFFBOARD is asked while disarmed (s).
    pub stream_before_offboard_s: f64,
    /// Arming: every vehicle in OFFBOARD, then armed, within this (s), else the mission fails.
    pub arming_timeout_s: f64,
    /// Takeoff speed from the floor to the pre-tension configuration (m/s).
    pub takeoff_speed_m_s: f64,
    /// The pre-tension configuration: the taut configuration over the resting payload lowered
    /// by this, so every cable is slack by about as much (m).
    pub pretension_drop_m: f64,
    /// Speed of the tension, lift, descend, set-down and release legs (m/s).
    pub pickup_speed_m_s: f64,
    /// Lift: the team rises this far above the taut configuration (m) ...
    pub lift_height_m: f64,
    /// ... and the payload is off the floor once its centre of mass measures this far above
    /// where it rested (m).
    pub lift_detect_m: f64,
    /// Set-down: the payload is on the floor once its centre of mass measures within this of
    /// where it rested (m).
    pub set_down_detect_m: f64,
    /// Climb speed to the plan's first configuration (and back down from its last) (m/s).
    pub climb_speed_m_s: f64,
    /// Landing speed to the landing layout (m/s).
    pub landing_speed_m_s: f64,
    /// Landing: each vehicle aims this far below the height it took off from, so it presses
    /// onto the floor and its thrust falls (m).
    pub landing_sink_m: f64,
    /// A vehicle is on the floor within this height above where it took off (m).
    pub landed_tolerance_m: f64,
    /// Gain pulling each robot onto its leg's moving point (1/s).
    pub leg_gain_per_s: f64,
    /// A leg ends when every robot is within this of its end (m) ...
    pub arrive_tolerance_m: f64,
    /// ... and stayed there this long (s).
    pub settle_s: f64,
    /// A leg not finished this long after its planned duration aborts the phase (s).
    pub leg_timeout_s: f64,
    /// Takeoff: the hover thrust of every vehicle must be estimated (slack cables) within this
    /// after reaching the pre-tension configuration, else the team lands (s).
    pub calibration_timeout_s: f64,
    /// Disarm: every vehicle disarmed within this, else the mission fails (s).
    pub disarm_timeout_s: f64,
    /// The motors' own thrust curve factor k (`F ~ k u^2 + (1 - k) u` in the motor command u,
    /// PX4's `THR_MDL_FAC` model; dimensionless, [0, 1]), as a thrust stand measures it. The
    /// vehicles report no such thing: each one's own `THR_MDL_FAC` (read in preflight) says how
    /// much of it PX4 compensates, so the curve the station sees per vehicle is these motors
    /// behind that compensation (`thrust::seen_curve_factor`: k when `THR_MDL_FAC` = 0, linear
    /// when it is k), through that vehicle's own `MPC_THR_HOVER`. That is the hover-thrust
    /// estimate's shape while it knows one operating point.
    pub thrust_curve_prior: f64,
    /// Preflight: every vehicle's `COM_OF_LOSS_T` (its offboard signal loss timeout) must be
    /// positive and at most this (s): a vehicle waiting longer on a dead setpoint stream flies
    /// its last setpoint, tied to the others.
    pub max_offboard_loss_s: f64,
    /// Length of one settled window of the hover-thrust estimate (s).
    pub calibration_window_s: f64,
    /// The last three one-window hover thrusts must agree within this relative spread.
    pub calibration_agreement: f64,
}

impl Default for GroundMissionConfig {
    fn default() -> Self {
        GroundMissionConfig {
            stream_before_offboard_s: 1.2,
            arming_timeout_s: 6.0,
            takeoff_speed_m_s: 0.3,
            pretension_drop_m: 0.15,
            pickup_speed_m_s: 0.1,
            lift_height_m: 0.25,
            lift_detect_m: 0.05,
            set_down_detect_m: 0.02,
            climb_speed_m_s: 0.25,
            landing_speed_m_s: 0.25,
            landing_sink_m: 0.15,
            landed_tolerance_m: 0.05,
            leg_gain_per_s: 1.0,
            arrive_tolerance_m: 0.08,
            settle_s: 1.0,
            leg_timeout_s: 20.0,
            calibration_timeout_s: 30.0,
            disarm_timeout_s: 10.0,
            thrust_curve_prior: 0.3,
            max_offboard_loss_s: 1.0,
            calibration_window_s: 1.0,
            calibration_agreement: 0.02,
        }
    }
}

impl Default for MissionConfig {
    fn default() -> Self {
        MissionConfig {
            start_tolerance_m: 0.3,
            stream_before_offboard_s: 1.2,
            offboard_timeout_s: 3.0,
            finish_tolerance_m: 0.05,
            finish_timeout_s: 15.0,
            tlog_dir: "logs".to_string(),
            start: MissionStart::Hover,
            min_battery_pct: 0.0,
            ground: GroundMissionConfig::default(),
        }
    }
}

/// Team failsafe thresholds: crossing any of them makes every vehicle hold.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Hold the team when the cone margin of the measured robots' equilibrium (the direct
    /// problem at the measured robot positions: Proposition 1 is about equilibria) falls below
    /// this (dimensionless, may be negative to tolerate measurement noise).
    pub min_cone_margin: f64,
    /// Hold the team when a cable is estimated slack: the measured distance between a robot and
    /// its attachment point on the measured payload is shorter than the cable by more than this
    /// (m; motion-capture noise and latency stay well below it).
    pub slack_tolerance_m: f64,
    /// Hold the team when an estimated cable tension exceeds `limits.max_tension_n` times this.
    pub tension_factor: f64,
    /// A threshold must be crossed for this long before the failsafe fires (s).
    pub persistence_s: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        FailsafeConfig {
            min_cone_margin: -0.05,
            slack_tolerance_m: 0.02,
            tension_factor: 1.5,
            persistence_s: 0.25,
        }
    }
}

/// The operator HTTP + websocket API.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ApiConfig {
    /// Address to serve on.
    pub bind: SocketAddr,
    /// Directory of the persistent store.
    pub data_dir: String,
    /// Bearer token of the API: mutating endpoints, the telemetry websocket and (unless
    /// `open_reads_on_loopback` lets a loopback client in) the reads. At least 16 printable ASCII
    /// characters. `None`: read from the environment variable named by `token_env`; with neither,
    /// the API refuses every request that needs the token.
    pub token: Option<String>,
    /// Environment variable holding the bearer token when `token` is not set.
    pub token_env: String,
    /// Telemetry websocket rate (Hz): the most frames per second one client is sent; a client
    /// may ask for less. At most 100.
    pub telemetry_hz: f64,
    /// A telemetry client that has not taken a frame within this time is disconnected (s), so a
    /// stalled client never holds memory or the gateway up.
    pub telemetry_send_timeout_s: f64,
    /// Largest accepted request body (bytes).
    pub max_body_bytes: usize,
    /// A connection that has not sent a request's complete headers within this time (from its
    /// opening, or from the first byte of its next request) is closed (s).
    #[schemars(extend("exclusiveMinimum" = 0.0), range(max = MAX_API_TIMEOUT_S))]
    pub header_timeout_s: f64,
    /// A kept-alive connection without a request for this long is closed, as is one whose
    /// response makes no progress for this long (its client stopped reading) (s).
    #[schemars(extend("exclusiveMinimum" = 0.0), range(max = MAX_API_TIMEOUT_S))]
    pub idle_timeout_s: f64,
    /// A request body that has not fully arrived within this time of its headers fails (s).
    #[schemars(extend("exclusiveMinimum" = 0.0), range(max = MAX_API_TIMEOUT_S))]
    pub body_timeout_s: f64,
    /// Most HTTP connections open at once, websockets included; more wait in the listen
    /// backlog. Keep it below the process's open-file limit (`ulimit -n`).
    #[schemars(range(min = 1, max = MAX_API_CONNECTIONS))]
    pub max_connections: usize,
    /// Most plan jobs waiting for their turn (`POST /api/v1/plans` beyond it answers 429 with
    /// `Retry-After`); the running ones (at most two, taking turns pose by pose) do not count.
    #[schemars(range(min = 1, max = MAX_QUEUED_PLANS))]
    pub max_queued_plans: usize,
    /// Serve the read-only GET endpoints without a token to clients on loopback addresses
    /// (peer and `Host` both loopback): they act as the `observer` role (the telemetry
    /// websocket included). Mutating endpoints always need a token. `skyhook demo` turns this on.
    pub open_reads_on_loopback: bool,
    /// Named tokens (`[[api.tokens]]`), each with its roles and the SHA-256 of its secret (the
    /// secret itself is never stored; `skyhook token new` prints one and its hash).
    pub tokens: Vec<ApiToken>,
    /// A TOML file of more named tokens (`[[tokens]]` tables of the same fields), read at start;
    /// a relative path is taken from the working directory. Names must be unique across it and
    /// `tokens`.
    pub tokens_file: Option<String>,
}

/// What a token may do. Every valid token may do what an [`Role::Observer`] may.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Every GET, `POST /api/v1/solve/*` (it only computes) and the telemetry websocket.
    Observer,
    /// Plus trajectories, plans, missions, aborts, the team's resume and land, one vehicle's
    /// commands.
    Operator,
    /// The emergency stop (`/team/terminate`) and, with `operator`, forced vehicle commands.
    Safety,
}

impl Role {
    /// Every role, least first.
    pub const ALL: [Role; 3] = [Role::Observer, Role::Operator, Role::Safety];

    /// The name the configuration and the API write.
    pub fn name(self) -> &'static str {
        match self {
            Role::Observer => "observer",
            Role::Operator => "operator",
            Role::Safety => "safety",
        }
    }
}

/// One named token of `api.tokens` or `api.tokens_file`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ApiToken {
    /// Who holds it: letters, digits, `-` and `_` (1 to 64), unique; the audit trail's actor.
    pub name: String,
    /// Its roles (at least one; `observer` is implied by any).
    pub roles: Vec<Role>,
    /// `sha256:` and the 64 lower-case hex digits of the SHA-256 of the token's UTF-8 bytes.
    pub hash: String,
}

/// The prefix of [`ApiToken::hash`].
pub const TOKEN_HASH_PREFIX: &str = "sha256:";

/// The `[[tokens]]` tables of `api.tokens_file`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct TokensFile {
    #[serde(default)]
    tokens: Vec<ApiToken>,
}

/// Reads and checks `api.tokens_file` at `path` (each error names the file and the field).
pub fn load_tokens_file(path: &str) -> Result<Vec<ApiToken>, ConfigError> {
    let field = format!("api.tokens_file ({path})");
    let text = std::fs::read_to_string(path)
        .map_err(|e| ConfigError::invalid(&field, format!("cannot read: {e}")))?;
    let file: TokensFile = toml::from_str(&text)
        .map_err(|e| ConfigError::invalid(&field, parse_message(&text, &e)))?;
    check_tokens(&file.tokens, &format!("{field}: tokens"))?;
    Ok(file.tokens)
}

/// Checks named tokens: each name well formed and unique, at least one role, no role twice,
/// and a well-formed hash; errors name `{prefix}[i].field`.
pub fn check_tokens(tokens: &[ApiToken], prefix: &str) -> Result<(), ConfigError> {
    let mut names = std::collections::BTreeSet::new();
    for (i, t) in tokens.iter().enumerate() {
        let at = |f: &str| format!("{prefix}[{i}].{f}");
        let name_ok = (1..=64).contains(&t.name.len())
            && t.name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if !name_ok {
            return Err(ConfigError::invalid(
                at("name"),
                format!("`{}` must be 1 to 64 letters, digits, `-` or `_`", t.name),
            ));
        }
        if !names.insert(t.name.as_str()) {
            return Err(ConfigError::invalid(
                at("name"),
                format!("`{}` is used twice", t.name),
            ));
        }
        if t.roles.is_empty() {
            return Err(ConfigError::invalid(at("roles"), "needs at least one role"));
        }
        let distinct: std::collections::BTreeSet<_> = t.roles.iter().collect();
        if distinct.len() != t.roles.len() {
            return Err(ConfigError::invalid(at("roles"), "names a role twice"));
        }
        if let Err(reason) = check_token_hash(&t.hash) {
            return Err(ConfigError::invalid(at("hash"), reason));
        }
    }
    Ok(())
}

/// `Ok` when `hash` is `sha256:` and 64 lower-case hex digits, else why not.
fn check_token_hash(hash: &str) -> Result<(), String> {
    let digits = hash.strip_prefix(TOKEN_HASH_PREFIX).ok_or_else(|| {
        format!("must start with `{TOKEN_HASH_PREFIX}` (what `skyhook token new` prints)")
    })?;
    let hex = digits.len() == 64
        && digits
            .bytes()
            .all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'));
    if hex {
        Ok(())
    } else {
        Err(format!(
            "`{TOKEN_HASH_PREFIX}` must be followed by 64 lower-case hex digits, got {} characters",
            digits.len()
        ))
    }
}

/// Longest of the API's connection timeouts (s): a day.
const MAX_API_TIMEOUT_S: f64 = 86_400.0;

/// Most HTTP connections `api.max_connections` may allow at once.
const MAX_API_CONNECTIONS: usize = 1_000_000;

/// Largest `api.max_queued_plans` (each waiting plan holds its densified poses in memory).
const MAX_QUEUED_PLANS: usize = 1000;

impl Default for ApiConfig {
    fn default() -> Self {
        ApiConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: "data".to_string(),
            token: None,
            token_env: "SKYHOOK_TOKEN".to_string(),
            telemetry_hz: 20.0,
            telemetry_send_timeout_s: 2.0,
            max_body_bytes: 1 << 20,
            header_timeout_s: 10.0,
            idle_timeout_s: 60.0,
            body_timeout_s: 30.0,
            max_connections: 512,
            max_queued_plans: 8,
            open_reads_on_loopback: false,
            tokens: Vec::new(),
            tokens_file: None,
        }
    }
}

impl Config {
    /// Reads, parses and validates a TOML file.
    pub fn load(path: impl AsRef<Path>) -> Result<Config, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text.
    pub fn from_toml_str(text: &str) -> Result<Config, ConfigError> {
        Self::parse(text, "<string>")
    }

    fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: parse_message(text, &e),
        })?;
        config.validate()?;
        Ok(config)
    }
}

/// One line for a TOML error: where it is, the offending line's text, and what is wrong
/// (toml's own Display spans several lines with a source excerpt). Shared with the simulator's
/// configuration.
pub fn parse_message(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let start = span.start.min(text.len());
            let line_no = text[..start].matches('\n').count() + 1;
            let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
            let line = text[line_start..].lines().next().unwrap_or("").trim();
            format!("line {line_no} (`{line}`): {message}")
        }
        None => message,
    }
}

/// `v` if finite, else [`ConfigError::Invalid`] naming `field` (for paths built at run time;
/// prefer [`crate::check!`], which writes the path from the expression).
pub fn finite(field: &str, v: f64) -> Result<f64, ConfigError> {
    by_rule(Rule::Finite, field, v)
}

/// `v` if finite and positive, else [`ConfigError::Invalid`] naming `field`.
pub fn positive(field: &str, v: f64) -> Result<f64, ConfigError> {
    by_rule(Rule::Positive, field, v)
}

/// `v` if finite and not negative, else [`ConfigError::Invalid`] naming `field`.
pub fn non_negative(field: &str, v: f64) -> Result<f64, ConfigError> {
    by_rule(Rule::NonNegative, field, v)
}

fn by_rule(rule: Rule, field: &str, v: f64) -> Result<f64, ConfigError> {
    rule.check(v)
        .map(|()| v)
        .map_err(|reason| ConfigError::invalid(field, reason))
}

impl PayloadConfig {
    /// Centre of mass (x, y) in B (m): the configured one or the centroid.
    pub fn centre_of_mass(&self) -> [f64; 2] {
        self.centre_of_mass_m
            .unwrap_or([(self.x2p_m + self.x3p_m) / 3.0, self.y3p_m / 3.0])
    }

    /// Barycentric weights (w1, w2, w3) of the centre of mass (docs/DESIGN.md Sect. 1).
    pub fn barycentric_weights(&self) -> [f64; 3] {
        let [xc, yc] = self.centre_of_mass();
        let w3 = yc / self.y3p_m;
        let w2 = (xc - self.x3p_m * w3) / self.x2p_m;
        [1.0 - w2 - w3, w2, w3]
    }
}

/// The checks of [`Config::validate`], one named step per concern. Every error names its field
/// by the path of the expression that reads it ([`crate::check!`]), from the root of the file.
impl Config {
    /// Checks every field; the first problem found is returned, naming its field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check_payload_geometry()?;
        self.check_payload_mass()?;
        self.check_payload_inertia()?;
        self.check_limits()?;
        self.check_workspace()?;
        self.check_vehicle_model()?;
        self.check_attitude_range()?;
        self.check_network_timing()?;
        self.check_vehicle_links()?;
        self.check_mocap()?;
        self.check_vision()?;
        self.check_bridge()?;
        self.check_identities()?;
        self.check_gcs()?;
        self.check_control()?;
        self.check_planner()?;
        self.check_failsafe()?;
        self.check_mission()?;
        self.check_api()?;
        Ok(())
    }

    /// The attachment points P2, P3 and the cables: a proper triangle in the paper's frame.
    fn check_payload_geometry(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.payload.x2p_m, Positive)?;
        check!(c.payload.x3p_m, Finite)?;
        check!(c.payload.y3p_m, Finite)?;
        check!(
            c.payload.y3p_m,
            c.payload.y3p_m.abs() >= 1e-6,
            "attachment points are collinear (y3p = 0): P3 must lie off the P1-P2 axis"
        )?;
        check!(
            c.payload.y3p_m,
            c.payload.y3p_m > 0.0,
            "must be positive (frame B has P3 at y > 0), got {}",
            c.payload.y3p_m
        )?;
        check!(
            c.payload.x3p_m,
            c.payload.x2p_m > c.payload.x3p_m,
            "the paper's frame needs x2p > x3p, got x2p = {} and x3p = {}",
            c.payload.x2p_m,
            c.payload.x3p_m
        )?;
        for i in 0..c.payload.cable_lengths_m.len() {
            check!(c.payload.cable_lengths_m[i], Positive)?;
        }
        Ok(())
    }

    /// The mass, and a configured centre of mass strictly inside the attachment triangle.
    fn check_payload_mass(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.payload.mass_kg, Positive)?;
        let Some(com) = c.payload.centre_of_mass_m else {
            return Ok(());
        };
        for (k, &v) in com.iter().enumerate() {
            check!(c.payload.centre_of_mass_m[k], v, Finite)?;
        }
        let w = c.payload.barycentric_weights();
        check!(
            c.payload.centre_of_mass_m,
            w.iter().all(|&wi| wi > 1e-6),
            "({}, {}) is not strictly inside the attachment triangle \
             (barycentric weights {:.3}, {:.3}, {:.3})",
            com[0],
            com[1],
            w[0],
            w[1],
            w[2]
        )
    }

    /// A configured inertia: finite, symmetric, positive definite.
    fn check_payload_inertia(&self) -> Result<(), ConfigError> {
        let c = self;
        let Some(j) = c.payload.inertia_kg_m2 else {
            return Ok(());
        };
        for (r, row) in j.iter().enumerate() {
            for (k, &v) in row.iter().enumerate() {
                check!(c.payload.inertia_kg_m2[r][k], v, Finite)?;
            }
        }
        let m = nalgebra::Matrix3::from_fn(|r, k| j[r][k]);
        check!(
            c.payload.inertia_kg_m2,
            (m - m.transpose()).abs().max() <= 1e-9,
            "must be symmetric"
        )?;
        check!(
            c.payload.inertia_kg_m2,
            m.symmetric_eigenvalues().min() > 0.0,
            "must be positive definite"
        )
    }

    /// The feasibility limits of Q_M and of the vehicles.
    fn check_limits(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.limits.max_tension_n, Positive)?;
        check!(c.limits.cone_delta, NonNegative)?;
        check!(c.limits.min_separation_m, NonNegative)?;
        check!(c.limits.max_tilt_rad, AcuteAngle)?;
        check!(c.limits.min_payload_clearance_m, Finite)?;
        check!(c.limits.max_hover_thrust_fraction, Positive)?;
        check!(
            c.limits.max_hover_thrust_fraction,
            c.limits.max_hover_thrust_fraction <= 1.0,
            "a share of f_max, at most 1, got {}",
            c.limits.max_hover_thrust_fraction
        )?;
        check!(c.limits.max_hover_tilt_rad, Positive)
    }

    /// The flight volume: a box with its upper corner above its lower one.
    fn check_workspace(&self) -> Result<(), ConfigError> {
        let c = self;
        for k in 0..3 {
            check!(c.workspace.min_m[k], Finite)?;
            check!(c.workspace.max_m[k], Finite)?;
            check!(
                c.workspace.max_m[k],
                c.workspace.max_m[k] > c.workspace.min_m[k],
                "must exceed {} = {}, got {}",
                field_path!(c.workspace.min_m[k]),
                c.workspace.min_m[k],
                c.workspace.max_m[k]
            )?;
        }
        Ok(())
    }

    /// The identified quadrotor model: three of them, positive gains, a thrust that lifts one.
    fn check_vehicle_model(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.vehicle.count,
            c.vehicle.count == 3,
            "the mechanics are those of three robots, got {}",
            c.vehicle.count
        )?;
        check!(c.vehicle.mass_kg, Positive)?;
        for k in 0..3 {
            check!(c.vehicle.inertia_kg_m2[k], Positive)?;
            check!(c.vehicle.attitude_kp[k], Positive)?;
            check!(c.vehicle.attitude_kv[k], Positive)?;
        }
        check!(c.vehicle.alpha_max_rad, AcuteAngle)?;
        check!(c.vehicle.beta_max_rad, AcuteAngle)?;
        check!(c.vehicle.gamma_inc_rad_s, Positive)?;
        check!(c.vehicle.f_max_n, Positive)?;
        let weight_n = c.vehicle.mass_kg * GRAVITY_M_S2;
        check!(
            c.vehicle.f_max_n,
            c.vehicle.f_max_n > weight_n,
            "{} N cannot lift the vehicle's own weight {weight_n:.3} N",
            c.vehicle.f_max_n
        )
    }

    /// The hover tilt limit within the attitude command range of the vehicle model.
    fn check_attitude_range(&self) -> Result<(), ConfigError> {
        let c = self;
        let range = c.vehicle.alpha_max_rad.min(c.vehicle.beta_max_rad);
        check!(
            c.limits.max_hover_tilt_rad,
            c.limits.max_hover_tilt_rad <= range,
            "{} rad exceeds the attitude command range min({}, {}) = {range} rad",
            c.limits.max_hover_tilt_rad,
            field_path!(c.vehicle.alpha_max_rad),
            field_path!(c.vehicle.beta_max_rad)
        )
    }

    /// The ground station's identity, heartbeats and command timing.
    fn check_network_timing(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.network.gcs_system_id,
            c.network.gcs_system_id != 0,
            "0 is the broadcast id"
        )?;
        check!(c.network.heartbeat_period_s, Positive)?;
        check!(c.network.heartbeat_timeout_s, Positive)?;
        check!(
            c.network.heartbeat_timeout_s,
            c.network.heartbeat_timeout_s > c.network.heartbeat_period_s,
            "must exceed {}",
            field_path!(c.network.heartbeat_period_s)
        )?;
        check!(c.network.command_timeout_s, Positive)?;
        check!(
            c.network.setpoint_repeats,
            c.network.setpoint_repeats <= MAX_SETPOINT_REPEATS,
            "at most {MAX_SETPOINT_REPEATS}, got {}",
            c.network.setpoint_repeats
        )
    }

    /// One link per vehicle, each with its own system id and listen address.
    fn check_vehicle_links(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.network.vehicles,
            c.network.vehicles.len() == c.vehicle.count,
            "{} entries for {} = {}",
            c.network.vehicles.len(),
            field_path!(c.vehicle.count),
            c.vehicle.count
        )?;
        let links = &c.network.vehicles;
        for i in 0..links.len() {
            let id = links[i].system_id;
            check!(
                c.network.vehicles[i].system_id,
                (1..=254).contains(&id),
                "must be in 1..=254, got {id}"
            )?;
            check!(
                c.network.vehicles[i].system_id,
                id != c.network.gcs_system_id,
                "equals {}",
                field_path!(c.network.gcs_system_id)
            )?;
            for j in 0..i {
                check!(
                    c.network.vehicles[i].system_id,
                    links[j].system_id != id,
                    "{id} is already used by {}",
                    field_path!(c.network.vehicles[j])
                )?;
                check!(
                    c.network.vehicles[i].listen,
                    links[j].listen != links[i].listen,
                    "{} is already used by {}",
                    links[i].listen,
                    field_path!(c.network.vehicles[j])
                )?;
            }
        }
        Ok(())
    }

    /// Motion capture: its rate, and ids and an address no vehicle link uses.
    fn check_mocap(&self) -> Result<(), ConfigError> {
        let c = self;
        let links = &c.network.vehicles;
        check!(c.mocap.rate_hz, Positive)?;
        check!(c.mocap.timeout_s, Positive)?;
        check!(
            c.mocap.velocity_window_s,
            (0.005..=1.0).contains(&c.mocap.velocity_window_s),
            "must be 0.005 to 1 s"
        )?;
        check!(
            c.mocap.system_id,
            c.mocap.system_id != 0,
            "0 is the broadcast id"
        )?;
        check!(
            c.mocap.system_id,
            links.iter().all(|v| v.system_id != c.mocap.system_id),
            "equals a vehicle's system id"
        )?;
        check!(
            c.mocap.payload_component_id,
            links
                .iter()
                .all(|v| v.system_id != c.mocap.payload_component_id),
            "equals a vehicle's system id, which tracks that robot"
        )?;
        check!(
            c.mocap.listen,
            links.iter().all(|v| v.listen != c.mocap.listen),
            "equals a vehicle link's listen address"
        )?;
        self.check_mocap_bodies()?;
        self.check_natnet()?;
        self.check_vrpn()
    }

    /// The bodies' names: each non-empty, printable, without `@` (VRPN writes `name@host`), and
    /// no two the same.
    fn check_mocap_bodies(&self) -> Result<(), ConfigError> {
        let c = self;
        let names = c.mocap_body_names();
        let valid = |n: &str| {
            !n.is_empty() && n.len() <= 255 && !n.contains('@') && !n.chars().any(char::is_control)
        };
        check!(
            c.payload.mocap_body,
            valid(&names.payload),
            "must be 1 to 255 printable characters without '@', got {:?}",
            names.payload
        )?;
        for i in 0..names.robots.len() {
            check!(
                c.network.vehicles[i].mocap_body,
                valid(&names.robots[i]),
                "must be 1 to 255 printable characters without '@', got {:?}",
                names.robots[i]
            )?;
            check!(
                c.network.vehicles[i].mocap_body,
                names.robots[i] != names.payload
                    && names.robots[..i].iter().all(|n| *n != names.robots[i]),
                "{:?} names another body too",
                names.robots[i]
            )?;
        }
        Ok(())
    }

    /// NatNet's ports and periods.
    fn check_natnet(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.mocap.natnet.command_port,
            c.mocap.natnet.command_port != 0,
            "must be a port, not 0"
        )?;
        check!(
            c.mocap.natnet.data_port,
            c.mocap.natnet.data_port != 0
                && c.mocap.natnet.data_port != c.mocap.natnet.command_port,
            "must be a port other than 0 and {}",
            field_path!(c.mocap.natnet.command_port)
        )?;
        check!(
            c.mocap.natnet.multicast_group,
            c.mocap.natnet.multicast_group.is_multicast(),
            "{} is not a multicast address (224.0.0.0/4)",
            c.mocap.natnet.multicast_group
        )?;
        check!(c.mocap.natnet.keepalive_s, Positive)?;
        check!(c.mocap.natnet.modeldef_retry_s, Positive)
    }

    /// VRPN's address and period.
    fn check_vrpn(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.mocap.vrpn.server,
            c.mocap.vrpn.server.port() != 0,
            "needs a port (VRPN's is 3883)"
        )?;
        check!(c.mocap.vrpn.reconnect_s, Positive)
    }

    /// The vision bridge's addresses: the relay is neither the motion-capture port nor a vehicle
    /// link's, and no vehicle's vision port is a ground-station address.
    fn check_bridge(&self) -> Result<(), ConfigError> {
        let c = self;
        let links = &c.network.vehicles;
        check!(
            c.bridge.station_mocap,
            c.bridge.station_mocap != c.mocap.listen,
            "equals {}: the bridge would relay motion capture to itself",
            field_path!(c.mocap.listen)
        )?;
        check!(
            c.bridge.station_mocap,
            links.iter().all(|v| v.listen != c.bridge.station_mocap),
            "equals a vehicle link's listen address"
        )?;
        for i in 0..links.len() {
            let to = links[i].vision_address();
            check!(
                c.network.vehicles[i].vision_remote,
                to != c.mocap.listen
                    && to != c.bridge.station_mocap
                    && links.iter().all(|v| v.listen != to),
                "{to} is a ground-station or motion-capture address"
            )?;
        }
        Ok(())
    }

    /// No two parties share a (system, component) id: the station
    /// (`network.gcs_system_id`/`gcs_component_id`), its vision bridge (the station's system,
    /// component 197), motion capture (`mocap.system_id`, every component) and the vehicles
    /// (checked with their links).
    fn check_identities(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.network.gcs_component_id,
            c.network.gcs_component_id != 0
                && c.network.gcs_component_id != VISION_BRIDGE_COMPONENT_ID,
            "must not be 0 (broadcast) or {VISION_BRIDGE_COMPONENT_ID} (the vision bridge's component \
             of the station's system)"
        )?;
        check!(
            c.network.gcs_system_id,
            c.network.gcs_system_id != c.mocap.system_id,
            "equals {}: the station and motion capture would share (system, component) ids",
            field_path!(c.mocap.system_id)
        )
    }

    /// The attached ground stations: addresses no station socket uses, a rate and a queue.
    fn check_gcs(&self) -> Result<(), ConfigError> {
        let c = self;
        let links = &c.network.vehicles;
        for i in 0..c.gcs.forward.len() {
            let to = c.gcs.forward[i];
            check!(
                c.gcs.forward[i],
                to.port() != 0,
                "{to} needs a port (QGroundControl's is 14550)"
            )?;
            check!(
                c.gcs.forward[i],
                to != c.mocap.listen
                    && to != c.bridge.station_mocap
                    && links
                        .iter()
                        .all(|v| v.listen != to && v.vision_address() != to && v.remote != to),
                "{to} is a ground-station, vehicle or motion-capture address"
            )?;
            check!(
                c.gcs.forward[i],
                !c.gcs.forward[..i].contains(&to),
                "{to} is listed twice"
            )?;
        }
        check!(c.gcs.rate_limit_hz, Positive)?;
        check!(
            c.gcs.queue_frames,
            (1..=MAX_GCS_QUEUE_FRAMES).contains(&c.gcs.queue_frames),
            "must be 1..={MAX_GCS_QUEUE_FRAMES}, got {}",
            c.gcs.queue_frames
        )
    }

    /// Motion capture to the vehicles: a rate PX4 fuses, covariances, an origin on the Earth.
    fn check_vision(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.vision.rate_hz, Positive)?;
        check!(
            c.vision.rate_hz,
            (20.0..=200.0).contains(&c.vision.rate_hz),
            "must be within 20..=200 Hz (PX4 fuses external vision only with samples less than \
             200 ms apart), got {}",
            c.vision.rate_hz
        )?;
        check!(
            c.vision.rate_hz,
            c.vision.rate_hz <= c.mocap.rate_hz,
            "{} Hz exceeds {} = {} Hz: only new motion capture samples are forwarded",
            c.vision.rate_hz,
            field_path!(c.mocap.rate_hz),
            c.mocap.rate_hz
        )?;
        check!(c.vision.position_std_m, Positive)?;
        check!(c.vision.attitude_std_rad, Positive)?;
        check!(c.vision.velocity_std_m_s, Positive)?;
        check!(c.vision.origin_lat_deg, Finite)?;
        check!(
            c.vision.origin_lat_deg,
            c.vision.origin_lat_deg.abs() <= 90.0,
            "must be within -90..=90 degrees, got {}",
            c.vision.origin_lat_deg
        )?;
        check!(c.vision.origin_lon_deg, Finite)?;
        check!(
            c.vision.origin_lon_deg,
            c.vision.origin_lon_deg.abs() <= 180.0,
            "must be within -180..=180 degrees, got {}",
            c.vision.origin_lon_deg
        )?;
        check!(c.vision.origin_alt_m, Finite)?;
        check!(
            c.vision.origin_alt_m,
            (-500.0..=10_000.0).contains(&c.vision.origin_alt_m),
            "must be within -500..=10000 m above mean sea level, got {}",
            c.vision.origin_alt_m
        )?;
        check!(c.vision.origin_resend_s, Positive)?;
        check!(
            c.vision.origin_max_sends,
            c.vision.origin_max_sends >= 1,
            "must be at least 1"
        )
    }

    /// The control loop's rate and gains.
    fn check_control(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.control.rate_hz, Positive)?;
        check!(
            c.control.rate_hz,
            c.control.rate_hz <= 200.0,
            "at most 200 Hz, got {}",
            c.control.rate_hz
        )?;
        for k in 0..3 {
            check!(c.control.gain_k[k], Positive)?;
        }
        check!(c.control.max_speed_m_s, Positive)?;
        check!(c.control.path_speed_wp_s, Positive)?;
        check!(c.control.pid_kp, NonNegative)?;
        check!(c.control.pid_ki, NonNegative)?;
        check!(c.control.pid_kd, NonNegative)?;
        check!(c.control.pid_integral_limit_n, NonNegative)?;
        check!(c.control.velocity_filter_s, NonNegative)?;
        check!(c.control.reference_leash_m, Positive)
    }

    /// The sampler: at least one sample, a box of parameters with some volume.
    fn check_planner(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.planner.samples,
            c.planner.samples > 0,
            "must be at least 1"
        )?;
        for k in 0..3 {
            check!(c.planner.param_min[k], Finite)?;
            check!(c.planner.param_max[k], Finite)?;
            check!(
                c.planner.param_max[k],
                c.planner.param_max[k] > c.planner.param_min[k],
                "must exceed {} = {}",
                field_path!(c.planner.param_min[k]),
                c.planner.param_min[k]
            )?;
        }
        check!(c.planner.max_pose_step_m, Positive)?;
        check!(c.planner.max_pose_step_rad, Positive)?;
        check!(c.planner.max_robot_step_m, Positive)
    }

    /// The team failsafe's thresholds.
    fn check_failsafe(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.failsafe.min_cone_margin, Finite)?;
        check!(c.failsafe.tension_factor, Positive)?;
        check!(c.failsafe.slack_tolerance_m, Positive)?;
        check!(c.failsafe.persistence_s, NonNegative)
    }

    /// How missions start and finish, and where their tlogs go.
    fn check_mission(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.mission.start_tolerance_m, Positive)?;
        check!(c.mission.stream_before_offboard_s, Positive)?;
        check!(c.mission.offboard_timeout_s, Positive)?;
        check!(c.mission.finish_tolerance_m, Positive)?;
        check!(c.mission.finish_timeout_s, NonNegative)?;
        check!(c.mission.min_battery_pct, NonNegative)?;
        check!(
            c.mission.min_battery_pct,
            c.mission.min_battery_pct < 100.0,
            "must be below 100"
        )?;
        self.check_ground_mission()?;
        check!(
            c.mission.tlog_dir,
            !c.mission.tlog_dir.trim().is_empty(),
            "must not be empty"
        )
    }

    /// The legs, detections and timeouts of a mission from the ground.
    fn check_ground_mission(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(c.mission.ground.stream_before_offboard_s, Positive)?;
        check!(c.mission.ground.arming_timeout_s, Positive)?;
        check!(c.mission.ground.takeoff_speed_m_s, Positive)?;
        check!(c.mission.ground.pretension_drop_m, Positive)?;
        check!(c.mission.ground.pickup_speed_m_s, Positive)?;
        check!(c.mission.ground.lift_height_m, Positive)?;
        check!(c.mission.ground.lift_detect_m, Positive)?;
        check!(
            c.mission.ground.lift_detect_m,
            c.mission.ground.lift_detect_m < c.mission.ground.lift_height_m,
            "must be below mission.ground.lift_height_m (the lift would never be detected)"
        )?;
        check!(c.mission.ground.set_down_detect_m, Positive)?;
        check!(c.mission.ground.climb_speed_m_s, Positive)?;
        check!(c.mission.ground.landing_speed_m_s, Positive)?;
        check!(c.mission.ground.landing_sink_m, NonNegative)?;
        check!(c.mission.ground.landed_tolerance_m, Positive)?;
        check!(c.mission.ground.leg_gain_per_s, Positive)?;
        check!(c.mission.ground.arrive_tolerance_m, Positive)?;
        check!(c.mission.ground.settle_s, NonNegative)?;
        check!(c.mission.ground.leg_timeout_s, Positive)?;
        check!(c.mission.ground.calibration_timeout_s, Positive)?;
        check!(c.mission.ground.disarm_timeout_s, Positive)?;
        check!(
            c.mission.ground.thrust_curve_prior,
            (0.0..=1.0).contains(&c.mission.ground.thrust_curve_prior),
            "must be within [0, 1] (PX4's THR_MDL_FAC model)"
        )?;
        check!(c.mission.ground.max_offboard_loss_s, Positive)?;
        check!(c.mission.ground.calibration_window_s, Positive)?;
        check!(c.mission.ground.calibration_agreement, Positive)
    }

    /// The operator API: its store, token and telemetry limits.
    fn check_api(&self) -> Result<(), ConfigError> {
        let c = self;
        check!(
            c.api.data_dir,
            !c.api.data_dir.trim().is_empty(),
            "must not be empty"
        )?;
        if let Some(token) = &c.api.token {
            check!(
                c.api.token,
                token.len() >= 16,
                "must be at least 16 characters"
            )?;
            check!(
                c.api.token,
                token.bytes().all(|b| b.is_ascii_graphic()),
                "must be printable ASCII without spaces (it travels in an HTTP header)"
            )?;
        }
        check_tokens(&c.api.tokens, &field_path!(c.api.tokens))?;
        if let Some(path) = &c.api.tokens_file {
            check!(
                c.api.tokens_file,
                !path.trim().is_empty(),
                "must not be empty"
            )?;
        }
        check!(c.api.telemetry_hz, Positive)?;
        check!(
            c.api.telemetry_hz,
            c.api.telemetry_hz <= 100.0,
            "at most 100 Hz, got {}",
            c.api.telemetry_hz
        )?;
        check!(c.api.telemetry_send_timeout_s, Positive)?;
        check!(
            c.api.max_body_bytes,
            c.api.max_body_bytes >= 1024,
            "at least 1024 bytes, got {}",
            c.api.max_body_bytes
        )?;
        check!(c.api.header_timeout_s, Positive)?;
        check!(c.api.idle_timeout_s, Positive)?;
        check!(c.api.body_timeout_s, Positive)?;
        for (timeout_s, field) in [
            (c.api.header_timeout_s, field_path!(c.api.header_timeout_s)),
            (c.api.idle_timeout_s, field_path!(c.api.idle_timeout_s)),
            (c.api.body_timeout_s, field_path!(c.api.body_timeout_s)),
        ] {
            if timeout_s > MAX_API_TIMEOUT_S {
                return Err(ConfigError::invalid(
                    field,
                    format!("at most {MAX_API_TIMEOUT_S} s (a day), got {timeout_s}"),
                ));
            }
        }
        check!(
            c.api.max_connections,
            (1..=MAX_API_CONNECTIONS).contains(&c.api.max_connections),
            "must be in 1..={MAX_API_CONNECTIONS}, got {}",
            c.api.max_connections
        )?;
        check!(
            c.api.max_queued_plans,
            (1..=MAX_QUEUED_PLANS).contains(&c.api.max_queued_plans),
            "must be in 1..={MAX_QUEUED_PLANS}, got {}",
            c.api.max_queued_plans
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_matches_the_paper() {
        let c = Config::default();
        c.validate().unwrap();
        assert_eq!(c.payload.x2p_m, 1.0);
        let w = c.payload.barycentric_weights();
        for wi in w {
            assert!((wi - 1.0 / 3.0).abs() < 1e-12);
        }
    }

    #[test]
    fn one_line_flattens_toml_messages() {
        let err = Config::from_toml_str("[payload]\nmass_kg = \"heavy\"\n").unwrap_err();
        let s = err.to_string();
        assert!(!s.contains('\n'), "{s}");
        assert!(s.contains("mass_kg"), "{s}");
    }

    #[test]
    fn vehicle_limits_are_checked() {
        for (toml, field) in [
            (
                "[limits]\nmax_hover_thrust_fraction = 1.5\n",
                "limits.max_hover_thrust_fraction",
            ),
            (
                "[limits]\nmax_hover_tilt_rad = 0.6\n",
                "limits.max_hover_tilt_rad",
            ),
            (
                "[limits]\nmin_payload_clearance_m = nan\n",
                "limits.min_payload_clearance_m",
            ),
        ] {
            let err = Config::from_toml_str(toml).unwrap_err();
            assert_eq!(err.field(), Some(field), "{err}");
        }
    }
}
