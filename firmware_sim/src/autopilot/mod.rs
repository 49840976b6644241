//! The PX4-like autopilot each simulated vehicle runs.
//!
//! Sans-IO: frames in ([`Autopilot::handle_frame`]), inputs of the identified model out
//! ([`Autopilot::update`]), encoded MAVLink datagrams queued for the vehicle's link
//! ([`Autopilot::drain_outbox`]), every call stamped with the simulator's clock.
//!
//! Behaviour (PX4 semantics, `Commander::handle_command` and `mavlink_receiver.cpp`):
//! - Modes: HOLD (AUTO.LOITER, the onboard position controller holds where the vehicle was on
//!   entry), OFFBOARD (SET_ATTITUDE_TARGET through the identified model), LAND (descend at
//!   `MPC_LAND_SPEED`, disarm `COM_DISARM_LAND` after touch-down). Other PX4 modes are answered
//!   MAV_RESULT_DENIED: the simulator does not fly them.
//! - OFFBOARD is accepted only while a setpoint stream is established: setpoints arriving with no
//!   gap longer than 1 / `offboard_min_rate_hz` (PX4: 2 Hz) for at least
//!   `offboard_stream_window_s` (about 1 s), the newest within `COM_OF_LOSS_T`. Otherwise the
//!   answer is MAV_RESULT_TEMPORARILY_REJECTED, which is what PX4 answers a refused mode change.
//! - Offboard loss: no setpoint for `COM_OF_LOSS_T` in OFFBOARD switches to HOLD or LAND
//!   (`COM_OBL_RC_ACT` 5 or 4) at the next autopilot tick, announced by a STATUSTEXT and an
//!   immediate HEARTBEAT (system status CRITICAL until the next commanded mode change).
//! - Arming: accepted in HOLD, and in OFFBOARD while the setpoint stream is established (as PX4
//!   requires for arming in offboard); refused (TEMPORARILY_REJECTED) in LAND. Arming when armed
//!   is ACCEPTED. Disarming is refused in the air unless forced (param2 = 21196, PX4's magic
//!   number), which stops the motors wherever the vehicle is.
//! - HOLD and LAND take over bumplessly: the velocity integrator is preset to the acceleration
//!   the vehicle was producing, so the cable load is carried from the first tick.
//! - Every COMMAND_LONG and COMMAND_INT addressed to this vehicle (target system = its system
//!   id, component = its component id or 0) is acknowledged, unknown ones (even ids outside
//!   the dialect) with MAV_RESULT_UNSUPPORTED; commands for other systems are ignored, as on
//!   PX4.

mod control;
pub mod params;
mod protocol;
mod telemetry;

pub use control::{
    AttitudeCommand, PositionController, PositionGains, PositionSetpoint, VehicleEstimate,
    Vertical, attitude_from_force,
};
pub use params::{Param, ParamKind, Params};

use crate::config::{OffboardLossAction, SimConfig};
use crate::physics::{Inputs, QuadModel, wrap_angle};
use nalgebra::Vector3;
use skyhook_core::config::Config;
use skyhook_core::link::common::MavSeverity;
use skyhook_core::link::px4::Px4Mode;
use skyhook_core::link::{DecodeError, Encoder, Frame};
use telemetry::Streams;

/// Landed after resting on the floor this long (s).
const LAND_DETECT_S: f64 = 0.3;
/// Speed under which a vehicle on the floor counts as landed (m/s).
const LAND_DETECT_SPEED_M_S: f64 = 0.3;

/// The yaw part of an offboard attitude setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YawSetpoint {
    /// Hold this yaw (rad, world frame): yaw-rate command `MC_YAW_P * error`.
    Angle(f64),
    /// Turn at this rate about world up (rad/s).
    Rate(f64),
}

/// An offboard attitude setpoint as the autopilot uses it (world frame, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSetpoint {
    /// Desired roll (rad).
    pub roll_rad: f64,
    /// Desired pitch (rad).
    pub pitch_rad: f64,
    /// Yaw or yaw rate.
    pub yaw: YawSetpoint,
    /// Normalized thrust in [0, 1] (f_z / f_max).
    pub thrust: f64,
}

/// A snapshot of what the autopilot is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotStatus {
    /// Motors armed.
    pub armed: bool,
    /// Current flight mode.
    pub mode: Px4Mode,
    /// The land detector says landed.
    pub landed: bool,
    /// A failsafe switched the mode and no mode was commanded since.
    pub failsafe: bool,
    /// When the newest valid setpoint arrived (s), if any.
    pub last_setpoint_s: Option<f64>,
}

/// One vehicle's autopilot.
pub struct Autopilot {
    index: usize,
    system_id: u8,
    component_id: u8,
    encoder: Encoder,
    params: Params,
    model: QuadModel,
    model_dirty: bool,
    physics_dt_s: f64,
    rate_hz: f64,
    payload_mass_kg: f64,
    cables: usize,
    gravity_m_s2: f64,
    floor_z_m: f64,
    integrator_limit_m_s2: f64,
    max_speed: (f64, f64, f64),
    offboard_min_rate_hz: f64,
    offboard_window_s: f64,
    command_rate_hz: f64,
    origin: (f64, f64, f64),
    mode: Px4Mode,
    armed: bool,
    failsafe: bool,
    resting_since_s: Option<f64>,
    last_tick_s: f64,
    target: PositionSetpoint,
    controller: PositionController,
    last_inputs: Inputs,
    pending: Option<AttitudeSetpoint>,
    applied: Option<AttitudeSetpoint>,
    last_setpoint_s: Option<f64>,
    stream_start_s: Option<f64>,
    next_link_sample_s: f64,
    home_m: Vector3<f64>,
    streams: Streams,
    heartbeat_now: bool,
    outbox: Vec<Vec<u8>>,
    errors_comm: u64,
    ignored_setpoints: u64,
}

impl std::fmt::Debug for Autopilot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Autopilot")
            .field("system_id", &self.system_id)
            .field("mode", &self.mode)
            .field("armed", &self.armed)
            .finish_non_exhaustive()
    }
}

impl Autopilot {
    /// The autopilot of vehicle `index`, sending through `encoder` (its MAVLink system and
    /// component id, and the link's signing if any), one of `cables` vehicles sharing the
    /// payload (0: no payload), starting at time 0 in `mode`, armed or not, at the state `est`.
    /// Home is set below the start position; a vehicle resting on the floor at the start counts
    /// as landed from time 0.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        index: usize,
        encoder: Encoder,
        lab: &Config,
        cfg: &SimConfig,
        cables: usize,
        est: &VehicleEstimate,
        armed: bool,
        mode: Px4Mode,
    ) -> Autopilot {
        let system_id = encoder.system_id();
        let component_id = encoder.component_id();
        let a = &cfg.autopilot;
        let floor_z_m = lab.workspace.min_m[2];
        let mut ap = Autopilot {
            index,
            system_id,
            component_id,
            encoder,
            params: Params::new(system_id, a, &lab.vehicle),
            model: QuadModel::from_config(&lab.vehicle),
            model_dirty: false,
            physics_dt_s: cfg.dt_s(),
            rate_hz: a.rate_hz,
            payload_mass_kg: lab.payload.mass_kg,
            cables,
            gravity_m_s2: skyhook_core::config::GRAVITY_M_S2,
            floor_z_m,
            integrator_limit_m_s2: a.integrator_limit_m_s2,
            max_speed: (a.max_speed_xy_m_s, a.max_speed_up_m_s, a.max_speed_down_m_s),
            offboard_min_rate_hz: a.offboard_min_rate_hz,
            offboard_window_s: a.offboard_stream_window_s,
            command_rate_hz: cfg.link.command_rate_hz,
            origin: (a.origin_lat_deg, a.origin_lon_deg, a.origin_alt_m),
            mode,
            armed,
            failsafe: false,
            resting_since_s: resting(est).then_some(-LAND_DETECT_S),
            last_tick_s: 0.0,
            target: hold_target(est),
            controller: PositionController::new(),
            last_inputs: Inputs::default(),
            pending: None,
            applied: None,
            last_setpoint_s: None,
            stream_start_s: None,
            next_link_sample_s: 0.0,
            home_m: Vector3::new(est.position_m.x, est.position_m.y, floor_z_m),
            streams: Streams::new(&cfg.telemetry),
            heartbeat_now: true,
            outbox: Vec::new(),
            errors_comm: 0,
            ignored_setpoints: 0,
        };
        if mode == Px4Mode::Land {
            ap.target.vertical = Vertical::Velocity(-ap.params.get(Param::MpcLandSpeed));
        }
        ap
    }

    /// 0-based vehicle index.
    pub fn index(&self) -> usize {
        self.index
    }

    /// What the autopilot is doing.
    pub fn status(&self) -> AutopilotStatus {
        AutopilotStatus {
            armed: self.armed,
            mode: self.mode,
            landed: self.landed(self.last_tick_s),
            failsafe: self.failsafe,
            last_setpoint_s: self.last_setpoint_s,
        }
    }

    /// Motors should spin.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Setpoints ignored because the identified model cannot follow them (rates only) or they
    /// were malformed.
    pub fn ignored_setpoints(&self) -> u64 {
        self.ignored_setpoints
    }

    /// Counts a datagram-level decode error on this link (SYS_STATUS errors_comm).
    fn count_decode_error(&mut self) {
        self.errors_comm += 1;
    }

    /// The model after a PARAM_SET of an identified-model parameter, once: the simulator hands
    /// it to the physics.
    pub fn take_model_change(&mut self) -> Option<QuadModel> {
        if self.model_dirty {
            self.model_dirty = false;
            Some(self.model.clone())
        } else {
            None
        }
    }

    /// Presets the HOLD/LAND integrator with a known steady acceleration demand beyond gravity
    /// (m/s^2), e.g. the cable load of a hover start.
    pub fn preset_integrator(&mut self, accel_m_s2: Vector3<f64>) {
        self.controller
            .preset_integrator(accel_m_s2, self.integrator_limit_m_s2);
    }

    /// Moves every encoded datagram queued for the link to `sink`.
    pub fn drain_outbox(&mut self, mut sink: impl FnMut(Vec<u8>)) {
        for d in self.outbox.drain(..) {
            sink(d);
        }
    }

    fn gains(&self) -> PositionGains {
        let p = &self.params;
        PositionGains {
            xy_p: p.get(Param::MpcXyP),
            z_p: p.get(Param::MpcZP),
            vel_p: (p.get(Param::MpcXyVelPAcc), p.get(Param::MpcZVelPAcc)),
            vel_i: (p.get(Param::MpcXyVelIAcc), p.get(Param::MpcZVelIAcc)),
            vel_d: (p.get(Param::MpcXyVelDAcc), p.get(Param::MpcZVelDAcc)),
            max_xy_m_s: self.max_speed.0,
            max_up_m_s: self.max_speed.1,
            max_down_m_s: self.max_speed.2,
            integrator_limit_m_s2: self.integrator_limit_m_s2,
            yaw_p: p.get(Param::McYawP),
        }
    }

    /// Largest gap between setpoints of an established stream (s).
    fn max_setpoint_gap_s(&self) -> f64 {
        (1.0 / self.offboard_min_rate_hz).min(self.params.get(Param::ComOfLossT))
    }

    /// The setpoint stream qualifies for OFFBOARD (see the module documentation).
    pub fn offboard_stream_established(&self, now_s: f64) -> bool {
        match (self.stream_start_s, self.last_setpoint_s) {
            (Some(start), Some(last)) => {
                now_s - last <= self.max_setpoint_gap_s()
                    && last - start >= self.offboard_window_s - 1e-9
            }
            _ => false,
        }
    }

    /// Records a valid offboard setpoint received at `now_s`.
    fn accept_setpoint(&mut self, now_s: f64, sp: AttitudeSetpoint) {
        let gap_ok = self
            .last_setpoint_s
            .is_some_and(|last| now_s - last <= 1.0 / self.offboard_min_rate_hz);
        if !gap_ok || self.stream_start_s.is_none() {
            self.stream_start_s = Some(now_s);
        }
        self.last_setpoint_s = Some(now_s);
        self.pending = Some(sp);
    }

    fn statustext(&mut self, severity: MavSeverity, text: &str) {
        let msg = telemetry::statustext(severity, text);
        self.send(&msg);
    }

    fn send(&mut self, msg: &skyhook_core::link::MavMessage) {
        let bytes = self.encoder.encode(msg);
        self.outbox.push(bytes);
    }

    /// Switches mode (no checks), preparing the controller for HOLD and LAND.
    fn enter_mode(&mut self, mode: Px4Mode, est: &VehicleEstimate) {
        let was_position_mode = matches!(self.mode, Px4Mode::Hold | Px4Mode::Land);
        match mode {
            Px4Mode::Hold | Px4Mode::Land => {
                if mode == Px4Mode::Hold || !was_position_mode {
                    self.target = hold_target(est);
                }
                if mode == Px4Mode::Land {
                    self.target.vertical =
                        Vertical::Velocity(-self.params.get(Param::MpcLandSpeed));
                }
                if !was_position_mode {
                    // Bumpless: the acceleration the current thrust makes beyond gravity.
                    let thrust = self.model.thrust_n(&self.last_inputs);
                    let accel = est.attitude * Vector3::new(0.0, 0.0, thrust) / self.model.mass_kg
                        - Vector3::new(0.0, 0.0, self.gravity_m_s2);
                    let accel = if self.armed && thrust > 0.0 {
                        accel
                    } else {
                        Vector3::zeros()
                    };
                    self.controller
                        .preset_integrator(accel, self.integrator_limit_m_s2);
                }
            }
            _ => {}
        }
        if mode != self.mode {
            self.heartbeat_now = true;
        }
        self.mode = mode;
    }

    fn set_armed(&mut self, armed: bool, est: &VehicleEstimate) {
        if armed && !self.armed {
            self.home_m = est.position_m;
            self.target = hold_target(est);
            self.controller
                .preset_integrator(Vector3::zeros(), self.integrator_limit_m_s2);
        }
        if armed != self.armed {
            self.heartbeat_now = true;
        }
        self.armed = armed;
        if !armed {
            self.last_inputs = Inputs::default();
        }
    }

    /// The land detector's sample at `now_s`: resting on the floor since when, if resting.
    fn update_land_detector(&mut self, now_s: f64, est: &VehicleEstimate) {
        if resting(est) {
            self.resting_since_s.get_or_insert(now_s);
        } else {
            self.resting_since_s = None;
        }
    }

    /// How long the land detector has said landed at `now_s` (s): it does after resting on the
    /// floor for `LAND_DETECT_S`. `None`: not landed.
    fn landed_for_s(&self, now_s: f64) -> Option<f64> {
        self.resting_since_s
            .map(|t| now_s - t - LAND_DETECT_S)
            .filter(|d| *d >= 0.0)
    }

    /// The land detector says landed at `now_s`.
    fn landed(&self, now_s: f64) -> bool {
        self.landed_for_s(now_s).is_some()
    }

    /// One autopilot tick at `now_s` of `dt_s`: land detector, offboard-loss failsafe, mode
    /// logic, controller. Returns the inputs for the identified model (zero when disarmed).
    pub fn update(&mut self, now_s: f64, dt_s: f64, est: &VehicleEstimate) -> Inputs {
        self.last_tick_s = now_s;
        self.update_land_detector(now_s, est);

        if self.mode == Px4Mode::Offboard {
            let lost = self
                .last_setpoint_s
                .is_none_or(|t| now_s - t > self.params.get(Param::ComOfLossT));
            if lost {
                let action = self.params.offboard_loss_action();
                let (mode, name) = match action {
                    OffboardLossAction::Hold => (Px4Mode::Hold, "HOLD"),
                    OffboardLossAction::Land => (Px4Mode::Land, "LAND"),
                };
                self.enter_mode(mode, est);
                self.failsafe = true;
                self.pending = None;
                self.applied = None;
                self.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Failsafe: no offboard setpoints, {name}"),
                );
            }
        }

        // The command link delivers the newest setpoint at its rate (or at once).
        if self.command_rate_hz > 0.0 {
            if now_s + 1e-12 >= self.next_link_sample_s {
                self.applied = self.pending;
                let period = 1.0 / self.command_rate_hz;
                self.next_link_sample_s += period;
                if self.next_link_sample_s <= now_s {
                    self.next_link_sample_s = now_s + period;
                }
            }
        } else {
            self.applied = self.pending;
        }

        if !self.armed {
            self.last_inputs = Inputs::default();
            return self.last_inputs;
        }

        let (_, _, yaw) = est.euler();
        let gains = self.gains();
        let inputs = if self.mode == Px4Mode::Offboard {
            match self.applied {
                Some(sp) => {
                    let yaw_rate = match sp.yaw {
                        YawSetpoint::Angle(y) => gains.yaw_p * wrap_angle(y - yaw),
                        YawSetpoint::Rate(r) => r,
                    };
                    AttitudeCommand {
                        roll_rad: sp.roll_rad,
                        pitch_rad: sp.pitch_rad,
                        thrust_n: sp.thrust * self.model.f_max_n,
                        yaw_rate_rad_s: yaw_rate,
                    }
                    .inputs(&self.model)
                }
                // Not reachable while armed in OFFBOARD (the failsafe leaves first); stay safe.
                None => self.last_inputs,
            }
        } else if let Some(landed_for) = self.landed_for_s(now_s) {
            // On the floor in HOLD or LAND: motors at idle, level.
            if self.mode == Px4Mode::Land {
                let delay = self.params.get(Param::ComDisarmLand);
                if delay >= 0.0 && landed_for >= delay {
                    self.set_armed(false, est);
                    self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Landing detected, disarmed");
                    return self.last_inputs;
                }
            }
            Inputs::default()
        } else {
            let cmd = self.controller.update(
                &self.target,
                est,
                &gains,
                &self.model,
                self.gravity_m_s2,
                dt_s,
            );
            cmd.inputs(&self.model)
        };
        self.last_inputs = inputs;
        inputs
    }

    /// Sends every telemetry stream that is due at `now_s` (and a heartbeat at once after a
    /// mode or arming change).
    pub fn poll_telemetry(&mut self, now_s: f64, est: &VehicleEstimate) {
        if self.heartbeat_now {
            self.heartbeat_now = false;
            let hb = self.heartbeat();
            self.send(&hb);
        }
        for id in self.streams.due(now_s) {
            if let Some(msg) = self.stream_message(id, now_s, est) {
                self.send(&msg);
            }
        }
    }

    /// Handles one decoded frame received on the vehicle's link at `now_s`.
    pub fn handle_frame(&mut self, now_s: f64, frame: &Frame, est: &VehicleEstimate) {
        protocol::handle_frame(self, now_s, frame, est);
    }

    /// Handles a frame that passed its checksum but did not decode (e.g. a COMMAND_LONG whose
    /// command id the dialect lacks, which still gets its UNSUPPORTED ack); other decode errors
    /// only count.
    pub fn handle_decode_error(&mut self, error: &DecodeError) {
        self.count_decode_error();
        protocol::handle_undecodable(self, error);
    }
}

/// On the floor and (nearly) still: what the land detector looks for.
fn resting(est: &VehicleEstimate) -> bool {
    est.on_floor && est.velocity_m_s.norm() < LAND_DETECT_SPEED_M_S
}

/// The HOLD target at the current state: here, at this yaw.
fn hold_target(est: &VehicleEstimate) -> PositionSetpoint {
    PositionSetpoint {
        xy_m: (est.position_m.x, est.position_m.y),
        vertical: Vertical::Position(est.position_m.z),
        yaw_rad: est.euler().2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn at_rest(on_floor: bool) -> VehicleEstimate {
        VehicleEstimate {
            position_m: Vector3::new(0.0, 0.0, if on_floor { 0.0 } else { 1.0 }),
            velocity_m_s: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            rates_body_rad_s: Vector3::zeros(),
            on_floor,
        }
    }

    fn autopilot(est: &VehicleEstimate, mode: Px4Mode) -> (Autopilot, SimConfig) {
        let cfg = SimConfig::default();
        let ap = Autopilot::new(
            0,
            Encoder::new(1, 1),
            &Config::default(),
            &cfg,
            3,
            est,
            true,
            mode,
        );
        (ap, cfg)
    }

    #[test]
    fn a_vehicle_starting_on_the_floor_in_land_is_landed_and_disarms_after_the_delay() {
        let est = at_rest(true);
        let (mut ap, cfg) = autopilot(&est, Px4Mode::Land);
        assert!(ap.status().landed);
        let dt = 1.0 / cfg.autopilot.rate_hz;
        let delay = cfg.autopilot.disarm_land_delay_s;
        let mut disarmed_at = None;
        for k in 0..((delay + 1.0) / dt) as usize {
            let t = k as f64 * dt;
            assert_eq!(
                ap.update(t, dt, &est),
                Inputs::default(),
                "idle on the floor"
            );
            assert!(ap.status().landed);
            if !ap.armed() && disarmed_at.is_none() {
                disarmed_at = Some(t);
            }
        }
        let t = disarmed_at.expect("COM_DISARM_LAND disarms it");
        assert!((t - delay).abs() <= dt + 1e-9, "disarmed at {t} s");
    }

    #[test]
    fn the_land_detector_waits_for_rest_on_the_floor() {
        let (mut ap, cfg) = autopilot(&at_rest(false), Px4Mode::Hold);
        assert!(!ap.status().landed);
        let dt = 1.0 / cfg.autopilot.rate_hz;
        let mut t = 0.0;
        let mut tick = |ap: &mut Autopilot, est: &VehicleEstimate| {
            ap.update(t, dt, est);
            t += dt;
            ap.status().landed
        };
        assert!(!tick(&mut ap, &at_rest(false)));
        // On the floor but still moving: not landed.
        let mut sliding = at_rest(true);
        sliding.velocity_m_s.x = 2.0 * LAND_DETECT_SPEED_M_S;
        for _ in 0..200 {
            assert!(!tick(&mut ap, &sliding));
        }
        // At rest: landed after LAND_DETECT_S (within a tick), not before.
        let ticks = (LAND_DETECT_S / dt).round() as usize;
        for _ in 0..ticks {
            assert!(!tick(&mut ap, &at_rest(true)));
        }
        tick(&mut ap, &at_rest(true));
        assert!(tick(&mut ap, &at_rest(true)));
        // Lifted off: not landed at once.
        assert!(!tick(&mut ap, &at_rest(false)));
    }
}
