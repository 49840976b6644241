//! The PX4-like autopilot each simulated vehicle runs, as strict as PX4 (read against
//! PX4-Autopilot's commander, mavlink_receiver, ekf2, land_detector and mc_pos_control; each
//! module cites its files).
//!
//! Sans-IO: frames in ([`Autopilot::handle_frame`]), vision samples of the simulator's own
//! motion capture in ([`Autopilot::vision_sample`]), the true state in for the sensors, inputs
//! of the identified model out ([`Autopilot::update`]), encoded MAVLink datagrams queued for
//! the vehicle's link ([`Autopilot::drain_outbox`]), every call stamped with the simulator's
//! clock. One module per concern:
//!
//! | module | what it holds |
//! |---|---|
//! | [`params`] | the parameter table (PX4 names, types, defaults) and PARAM_SET's rules |
//! | [`modes`] | navigation states, mode requirements, mode changes, arming checks; [`modes::failsafe`] the failsafe state machine |
//! | `offboard` | the offboard signal and the setpoint the command link delivers |
//! | [`estimator`] | EKF2 with external vision: fusion gates, dead reckoning, heading, EKF origin |
//! | `land` | the multicopter land detector |
//! | `control` | the position controller and the flight task of each mode |
//! | `streams` | the onboard link's streams and every message's contents |
//! | `protocol` | incoming MAVLink: commands, setpoints, odometry, origin, parameters |
//!
//! The vehicle flies on its estimate, never the truth: the position modes' controller, the
//! heading of attitude setpoints and the land detector all read the estimator's output.

mod control;
pub mod estimator;
mod land;
pub mod modes;
mod offboard;
pub mod params;
mod protocol;
mod streams;

pub use control::{
    AttitudeCommand, Horizontal, PositionController, PositionGains, PositionSetpoint, ReturnPhase,
    Task, Vertical, accel_of_thrust, attitude_from_force, attitude_from_vector,
};
pub use estimator::{Fusion, GeoOrigin, VehicleEstimate, VisionSample, VisionStats};
pub use land::LandState;
pub use modes::NavState;
pub use modes::failsafe::Action;
pub use offboard::{OffboardSetpoint, parse_attitude_target};
pub use params::{Param, ParamKind, Params};
pub use streams::Message;

use crate::config::{HeightReference, LinkLossAction, OffboardLossAction, RcInMode, SimConfig};
use crate::physics::{Inputs, QuadModel, RigidBody, wrap_angle};
use crate::scenario::VisionSource;
use estimator::{Estimator, EstimatorParams, EvCtrl};
use land::{DESCENT_SPEED_M_S, LandDetector, LandInputs, LandParams};
use modes::failsafe::{Failsafe, FailsafeInputs, FailsafeParams};
use modes::{Conditions, ModeState};
use nalgebra::Vector3;
use offboard::OffboardMonitor;
use skyhook_core::config::Config;
use skyhook_core::link::common::MavSeverity;
use skyhook_core::link::px4::Px4Mode;
use skyhook_core::link::{DecodeError, Encoder, Frame};
use streams::Streams;

/// A snapshot of what the autopilot is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotStatus {
    /// Motors armed.
    pub armed: bool,
    /// The mode flown, as a ground station decodes it from HEARTBEAT.
    pub mode: Px4Mode,
    /// The navigation state flown.
    pub nav_state: NavState,
    /// The mode the user asked for.
    pub intention: NavState,
    /// The land detector says landed.
    pub landed: bool,
    /// The land detector's three states.
    pub land: LandState,
    /// A failsafe is active (HEARTBEAT system status CRITICAL).
    pub failsafe: bool,
    /// The failsafe's selected action.
    pub failsafe_action: Action,
    /// When the newest valid offboard setpoint arrived (s), if any.
    pub last_setpoint_s: Option<f64>,
    /// The estimator has a local position.
    pub local_position_valid: bool,
    /// The estimator has a global position.
    pub global_position_valid: bool,
}

/// How an autopilot starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotStart {
    /// Armed.
    pub armed: bool,
    /// The mode.
    pub mode: NavState,
    /// The vehicle's true state.
    pub truth: RigidBody,
    /// The land detector starts landed.
    pub landed: bool,
    /// The EKF origin, if already set.
    pub origin: Option<GeoOrigin>,
    /// Where its vision comes from.
    pub vision: VisionSource,
    /// Home (m, local frame), if already set.
    pub home_m: Option<Vector3<f64>>,
}

/// The vehicle's model and the simulation constants the autopilot works with.
#[derive(Debug, Clone)]
struct Vehicle {
    model: QuadModel,
    model_dirty: bool,
    physics_dt_s: f64,
    rate_hz: f64,
    payload_mass_kg: f64,
    cables: usize,
    gravity_m_s2: f64,
    integrator_limit_m_s2: f64,
    max_speed: (f64, f64, f64),
}

/// The flight control state.
#[derive(Debug, Clone)]
struct Flight {
    task: Task,
    controller: PositionController,
    last_command: AttitudeCommand,
    home_m: Option<Vector3<f64>>,
    takeoff_target_z_m: Option<f64>,
    /// Where the next Hold holds (the end of a takeoff: its target), instead of here.
    next_hold: Option<PositionSetpoint>,
    landed_since_s: Option<f64>,
}

/// The link's bookkeeping.
#[derive(Debug, Clone, Default)]
struct LinkState {
    last_gcs_heartbeat_s: Option<f64>,
    gcs_was_connected: bool,
    errors_comm: u64,
    heartbeat_now: bool,
    outbox: Vec<Vec<u8>>,
    last_reject_print_s: Option<f64>,
    intention_updated: bool,
    statustext_id: u16,
}

/// One vehicle's autopilot.
pub struct Autopilot {
    index: usize,
    system_id: u8,
    component_id: u8,
    encoder: Encoder,
    params: Params,
    vehicle: Vehicle,
    modes: ModeState,
    failsafe: Failsafe,
    nav_state: NavState,
    offboard: OffboardMonitor,
    estimator: Estimator,
    land: LandDetector,
    flight: Flight,
    streams: Streams,
    link: LinkState,
}

impl std::fmt::Debug for Autopilot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Autopilot")
            .field("system_id", &self.system_id)
            .field("nav_state", &self.nav_state)
            .field("armed", &self.modes.armed())
            .finish_non_exhaustive()
    }
}

impl Autopilot {
    /// The autopilot of vehicle `index` flying `model`, sending through `encoder` (its MAVLink
    /// system and component id, and the link's signing if any), one of `cables` vehicles
    /// sharing the payload (0: no payload), starting at time 0 as `start` says.
    pub fn new(
        index: usize,
        encoder: Encoder,
        lab: &Config,
        cfg: &SimConfig,
        model: QuadModel,
        cables: usize,
        start: &AutopilotStart,
    ) -> Autopilot {
        let system_id = encoder.system_id();
        let component_id = encoder.component_id();
        let a = &cfg.autopilot;
        let params = Params::new(system_id, cfg, &model);
        let vision_from_start = start.vision == VisionSource::Mocap;
        let estimator = Estimator::new(
            &cfg.estimator,
            &start.truth,
            start.origin,
            vision_from_start,
            cfg.seed.wrapping_add(0x5eed).wrapping_add(index as u64),
        );
        let mut ap = Autopilot {
            index,
            system_id,
            component_id,
            encoder,
            vehicle: Vehicle {
                model,
                model_dirty: false,
                physics_dt_s: cfg.dt_s(),
                rate_hz: a.rate_hz,
                payload_mass_kg: lab.payload.mass_kg,
                cables,
                gravity_m_s2: skyhook_core::config::GRAVITY_M_S2,
                integrator_limit_m_s2: a.integrator_limit_m_s2,
                max_speed: (a.max_speed_xy_m_s, a.max_speed_up_m_s, a.max_speed_down_m_s),
            },
            modes: ModeState::new(start.mode, start.armed),
            failsafe: Failsafe::new(start.armed, start.mode, params.get(Param::ComFailActT)),
            nav_state: start.mode,
            offboard: OffboardMonitor::new(cfg.link.command_rate_hz),
            estimator,
            land: LandDetector::new(start.landed),
            flight: Flight {
                task: Task::Idle,
                controller: PositionController::new(),
                last_command: AttitudeCommand::IDLE,
                home_m: start.home_m,
                takeoff_target_z_m: None,
                next_hold: None,
                landed_since_s: None,
            },
            streams: Streams::new(&cfg.telemetry),
            link: LinkState {
                heartbeat_now: true,
                ..LinkState::default()
            },
            params,
        };
        ap.flight.task = ap.task_for(start.mode);
        ap
    }

    /// 0-based vehicle index.
    pub fn index(&self) -> usize {
        self.index
    }

    /// What the autopilot is doing.
    pub fn status(&self) -> AutopilotStatus {
        let est = self.estimator.estimate();
        let land = self.land.state();
        AutopilotStatus {
            armed: self.modes.armed(),
            mode: self.nav_state.px4_mode(),
            nav_state: self.nav_state,
            intention: self.modes.intention(),
            landed: land.landed,
            land,
            failsafe: self.failsafe.active(),
            failsafe_action: self.failsafe.selected(),
            last_setpoint_s: self.offboard.last_signal_s(),
            local_position_valid: est.local_position_valid,
            global_position_valid: est.global_position_valid,
        }
    }

    /// Motors armed.
    pub fn armed(&self) -> bool {
        self.modes.armed()
    }

    /// Motors spin: armed and not terminated.
    pub fn motors_on(&self) -> bool {
        self.modes.armed() && self.nav_state != NavState::Termination
    }

    /// The estimator's newest output.
    pub fn estimate(&self) -> &VehicleEstimate {
        self.estimator.estimate()
    }

    /// The vision fusions running.
    pub fn fusion(&self) -> Fusion {
        self.estimator.fusion()
    }

    /// Vision input counters.
    pub fn vision_stats(&self) -> VisionStats {
        self.estimator.vision_stats()
    }

    /// The parameter values.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The home position (m, local frame), once set.
    pub fn home_m(&self) -> Option<Vector3<f64>> {
        self.flight.home_m
    }

    /// The flight task of the mode flown.
    pub fn task(&self) -> Task {
        self.flight.task
    }

    /// SET_ATTITUDE_TARGETs PX4 would not use (neither attitude nor rates, or non-finite).
    pub fn ignored_setpoints(&self) -> u64 {
        self.offboard.ignored()
    }

    /// The model after a PARAM_SET of an identified-model parameter, once: the simulator hands
    /// it to the physics.
    pub fn take_model_change(&mut self) -> Option<QuadModel> {
        if self.vehicle.model_dirty {
            self.vehicle.model_dirty = false;
            Some(self.vehicle.model.clone())
        } else {
            None
        }
    }

    /// Presets the position controller's integrator with a known steady acceleration demand
    /// beyond gravity (m/s^2), e.g. the cable load of a hover start.
    pub fn preset_integrator(&mut self, accel_m_s2: Vector3<f64>) {
        self.flight
            .controller
            .preset_integrator(accel_m_s2, self.vehicle.integrator_limit_m_s2);
    }

    /// Records the collective thrust the vehicle is already flying with (a hover start), so
    /// the land detector and the next mode see it.
    pub fn set_current_thrust(&mut self, thrust: f64) {
        self.flight.last_command.thrust = thrust;
    }

    /// Moves every encoded datagram queued for the link to `sink`.
    pub fn drain_outbox(&mut self, mut sink: impl FnMut(Vec<u8>)) {
        for d in self.link.outbox.drain(..) {
            sink(d);
        }
    }

    /// Handles one decoded frame received on the vehicle's link at `now_s`.
    pub fn handle_frame(&mut self, now_s: f64, frame: &Frame) {
        protocol::handle_frame(self, now_s, frame);
    }

    /// Handles a frame that passed its checksum but did not decode (e.g. a COMMAND_LONG whose
    /// command id the dialect lacks, which still gets its ack); other decode errors only count
    /// (SYS_STATUS errors_comm).
    pub fn handle_decode_error(&mut self, error: &DecodeError) {
        self.link.errors_comm += 1;
        protocol::handle_undecodable(self, error);
    }

    /// A vision sample of the simulator's own motion capture arrives at `now_s` (`--vision
    /// self`: as if a bridge forwarded it as VISION ODOMETRY).
    pub fn vision_sample(&mut self, now_s: f64, sample: &VisionSample) {
        self.on_vision(now_s, sample);
    }

    fn on_vision(&mut self, now_s: f64, sample: &VisionSample) {
        let p = self.estimator_params();
        self.estimator.on_vision(now_s, sample, &p);
    }

    fn send(&mut self, msg: &skyhook_core::link::MavMessage) {
        let bytes = self.encoder.encode(msg);
        self.link.outbox.push(bytes);
    }

    fn statustext(&mut self, severity: MavSeverity, text: &str) {
        self.link.statustext_id = self.link.statustext_id.wrapping_add(1).max(1);
        for msg in streams::statustexts(severity, text, self.link.statustext_id) {
            self.send(&msg);
        }
    }

    fn estimator_params(&self) -> EstimatorParams {
        let p = &self.params;
        EstimatorParams {
            ev_ctrl: EvCtrl::from_param(p.int(Param::Ekf2EvCtrl)),
            height_from_vision: HeightReference::from_px4_value(p.int(Param::Ekf2HgtRef))
                == Some(HeightReference::Vision),
            ev_delay_s: p.get(Param::Ekf2EvDelay).max(0.0) * 1e-3,
            noaid_timeout_s: p.get(Param::Ekf2NoaidTout) * 1e-6,
        }
    }

    fn land_params(&self) -> LandParams {
        let p = &self.params;
        LandParams {
            trigger_time_s: p.get(Param::LndmcTrigTime),
            max_vertical_speed_m_s: p.get(Param::LndmcZVelMax),
            max_horizontal_speed_m_s: p.get(Param::LndmcXyVelMax),
            max_rotation_rad_s: p.get(Param::LndmcRotMax).to_radians(),
            hover_thrust: p.get(Param::MpcThrHover),
            min_thrust: p.get(Param::MpcThrMin),
            min_manual_thrust: p.get(Param::MpcManthrMin),
        }
    }

    fn failsafe_params(&self) -> FailsafeParams {
        let p = &self.params;
        FailsafeParams {
            offboard_loss: OffboardLossAction::from_px4_value(p.int(Param::ComOblRcAct)),
            manual_loss: LinkLossAction::from_px4_value(p.int(Param::NavRclAct)),
            datalink_loss: LinkLossAction::from_px4_value(p.int(Param::NavDllAct)),
            action_delay_s: p.get(Param::ComFailActT),
        }
    }

    fn gains(&self) -> PositionGains {
        let p = &self.params;
        let v = &self.vehicle;
        PositionGains {
            xy_p: p.get(Param::MpcXyP),
            z_p: p.get(Param::MpcZP),
            vel_p: (p.get(Param::MpcXyVelPAcc), p.get(Param::MpcZVelPAcc)),
            vel_i: (p.get(Param::MpcXyVelIAcc), p.get(Param::MpcZVelIAcc)),
            vel_d: (p.get(Param::MpcXyVelDAcc), p.get(Param::MpcZVelDAcc)),
            max_xy_m_s: v.max_speed.0,
            max_up_m_s: v.max_speed.1,
            max_down_m_s: v.max_speed.2,
            integrator_limit_m_s2: v.integrator_limit_m_s2,
            yaw_p: p.get(Param::McYawP),
            hover_thrust: p.get(Param::MpcThrHover).clamp(0.05, 1.0),
            min_thrust: p.get(Param::MpcThrMin).clamp(0.0, 1.0),
        }
    }

    /// The conditions the mode requirements are judged on at `now_s`.
    fn conditions(&self, now_s: f64) -> Conditions {
        let est = self.estimator.estimate();
        let p = &self.params;
        let dl_loss_s = f64::from(p.int(Param::ComDlLossT));
        Conditions {
            attitude: true,
            angular_velocity: true,
            local_position: est.local_position_valid,
            global_position: est.global_position_valid,
            local_altitude: true,
            home_position: self.flight.home_m.is_some(),
            offboard_signal: self.offboard.signal(now_s, p.get(Param::ComOfLossT)),
            manual_control: RcInMode::from_px4_value(p.int(Param::ComRcInMode))
                == Some(RcInMode::Disabled),
            gcs_connected: self
                .link
                .last_gcs_heartbeat_s
                .is_some_and(|t| now_s - t <= dl_loss_s),
        }
    }

    /// Arms (the checks passed) at `now_s`; home is set where the vehicle is (COM_HOME_EN).
    fn arm(&mut self, now_s: f64) {
        self.modes.arm(now_s);
        let est = *self.estimator.estimate();
        if est.local_position_valid {
            self.flight.home_m = Some(est.position_m);
        }
        self.flight.controller.reset();
        self.flight.landed_since_s = None;
        self.link.heartbeat_now = true;
        self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Armed by external command");
    }

    /// Disarms, saying why (PX4 `arm_disarm_reason_str`).
    fn disarm(&mut self, reason: &str) {
        self.modes.disarm();
        self.flight.controller.reset();
        self.flight.last_command = AttitudeCommand::IDLE;
        self.link.heartbeat_now = true;
        self.statustext(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("Disarmed by {reason}"),
        );
    }

    /// The flight task of `mode` entered now, from the estimate.
    fn task_for(&mut self, mode: NavState) -> Task {
        let est = *self.estimator.estimate();
        let est = &est;
        let here = PositionSetpoint::here(est);
        let hold = self.flight.next_hold.take().unwrap_or(here);
        let (x, y) = (est.position_m.x, est.position_m.y);
        let yaw = est.euler().2;
        let land_speed = self.params.get(Param::MpcLandSpeed);
        match mode {
            NavState::Hold
            | NavState::Position
            | NavState::Mission
            | NavState::FollowTarget
            | NavState::Precland => Task::Hold(hold),
            NavState::Altitude => Task::Altitude(PositionSetpoint {
                horizontal: Horizontal::Free,
                ..here
            }),
            NavState::Manual | NavState::Stabilized | NavState::Acro => {
                Task::Level { yaw_rad: yaw }
            }
            NavState::Takeoff => {
                let base = self.flight.home_m.map_or(est.position_m.z, |h| h.z);
                let z = self
                    .flight
                    .takeoff_target_z_m
                    .unwrap_or(base + self.params.get(Param::MisTakeoffAlt));
                Task::Takeoff(PositionSetpoint {
                    vertical: Vertical::Position(z),
                    ..here
                })
            }
            NavState::Land => Task::Land(PositionSetpoint {
                horizontal: Horizontal::Position(x, y),
                vertical: Vertical::Velocity(-land_speed),
                yaw_rad: yaw,
            }),
            NavState::Descend => Task::Descend(PositionSetpoint {
                horizontal: Horizontal::Free,
                vertical: Vertical::Velocity(-land_speed),
                yaw_rad: yaw,
            }),
            NavState::Return => {
                let home = self.flight.home_m.unwrap_or(est.position_m);
                let z = est
                    .position_m
                    .z
                    .max(home.z + self.params.get(Param::RtlReturnAlt));
                Task::Return {
                    phase: ReturnPhase::Climb,
                    home_m: home,
                    z_m: z,
                    yaw_rad: yaw,
                }
            }
            NavState::Offboard => Task::Offboard { rate_target: None },
            NavState::Termination => Task::Off,
        }
    }

    /// Switches the flown mode, entering its task bumplessly.
    fn enter_mode(&mut self, mode: NavState) {
        let was_position = position_task(&self.flight.task);
        self.nav_state = mode;
        self.flight.task = self.task_for(mode);
        if position_task(&self.flight.task) && !was_position {
            let est = self.estimator.estimate();
            let accel = if self.modes.armed() {
                accel_of_thrust(
                    &est.attitude,
                    self.flight.last_command.thrust,
                    self.gains().hover_thrust,
                    self.vehicle.gravity_m_s2,
                )
            } else {
                Vector3::zeros()
            };
            self.preset_integrator(accel);
        }
        self.link.heartbeat_now = true;
    }

    /// One autopilot tick at `now_s` of `dt_s` with the vehicle's true state `truth` (what the
    /// sensors measure): estimator, failsafe and mode, land detector, auto-disarm, flight task.
    /// Returns the inputs for the identified model (zero when disarmed).
    pub fn update(&mut self, now_s: f64, dt_s: f64, truth: &RigidBody) -> Inputs {
        let ep = self.estimator_params();
        self.estimator.update(now_s, truth, &ep);
        self.auto_home();
        let cond = self.conditions(now_s);
        self.report_datalink(cond.gcs_connected);
        self.update_mode(dt_s, &cond);
        let land = self.update_land_detector(now_s);
        self.auto_disarm(now_s, land);
        let setpoint = self.offboard.sample(now_s);
        let cmd = self.fly(dt_s, land, setpoint);
        self.flight.last_command = cmd;
        if self.motors_on() {
            cmd.inputs(&self.vehicle.model, self.params.get(Param::ThrMdlFac))
        } else {
            self.flight.last_command = AttitudeCommand::IDLE;
            Inputs::default()
        }
    }

    /// Commander's automatic home: on the ground, disarmed, where the vehicle first has a
    /// position.
    fn auto_home(&mut self) {
        let est = self.estimator.estimate();
        if !self.modes.armed() && self.flight.home_m.is_none() && est.local_position_valid {
            self.flight.home_m = Some(est.position_m);
        }
    }

    /// "Data link lost / regained" as the commander says it.
    fn report_datalink(&mut self, connected: bool) {
        if connected != self.link.gcs_was_connected {
            self.link.gcs_was_connected = connected;
            if connected {
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Data link regained");
            } else if self.link.last_gcs_heartbeat_s.is_some() {
                self.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "Data link lost");
            }
        }
    }

    /// The failsafe picks the mode flown from the user's intention and the conditions.
    fn update_mode(&mut self, dt_s: f64, cond: &Conditions) {
        let inputs = FailsafeInputs {
            armed: self.modes.armed(),
            intention: self.modes.intention(),
            intention_updated: std::mem::take(&mut self.link.intention_updated),
            conditions: *cond,
            params: self.failsafe_params(),
        };
        let was_failsafe = self.failsafe.active();
        let out = self.failsafe.update(dt_s, !cond.gcs_connected, &inputs);
        if let Some(notice) = out.notice {
            self.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &notice.to_string());
        }
        if out.action == Action::Disarm && self.modes.armed() {
            self.disarm("failsafe");
            return;
        }
        if was_failsafe != self.failsafe.active() {
            self.link.heartbeat_now = true;
        }
        if out.mode != self.nav_state {
            self.enter_mode(out.mode);
        }
    }

    /// The land detector, with "Takeoff detected" / "Landing detected" as the commander says.
    fn update_land_detector(&mut self, now_s: f64) -> LandState {
        let est = *self.estimator.estimate();
        let z_p = self.params.get(Param::MpcZP);
        let descent = self
            .flight
            .task
            .commanded_vertical_speed(&est, z_p)
            .is_some_and(|vz| vz < -DESCENT_SPEED_M_S);
        let inputs = LandInputs {
            armed: self.modes.armed(),
            thrust: self.flight.last_command.thrust,
            climb_rate_mode: self.nav_state.controls_climb_rate(),
            commanded_descent: descent,
        };
        let before = self.land.state();
        let lp = self.land_params();
        let state = self.land.update(now_s, &est, &inputs, &lp);
        if self.modes.armed() && before.landed != state.landed {
            if state.landed {
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Landing detected");
            } else {
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Takeoff detected");
            }
        }
        if self.modes.armed() && !state.landed {
            self.modes.set_taken_off();
        }
        state
    }

    /// Commander's auto-disarm: COM_DISARM_LAND after landing once taken off, COM_DISARM_PRFLT
    /// after arming without a takeoff (in any mode).
    fn auto_disarm(&mut self, now_s: f64, land: LandState) {
        if !self.modes.armed() {
            self.flight.landed_since_s = None;
            return;
        }
        let p = &self.params;
        if self.modes.taken_off() {
            let delay = p.get(Param::ComDisarmLand);
            if delay > 0.0 && land.landed {
                let since = *self.flight.landed_since_s.get_or_insert(now_s);
                if now_s - since >= delay - 1e-9 {
                    self.disarm("landing");
                }
            } else {
                self.flight.landed_since_s = None;
            }
        } else {
            let delay = p.get(Param::ComDisarmPrflt);
            let armed_at = self.modes.armed_at_s().unwrap_or(now_s);
            if delay > 0.0 && now_s - armed_at >= delay - 1e-9 {
                self.disarm("auto preflight disarming");
            }
        }
    }

    /// The attitude and thrust the current task flies.
    fn fly(
        &mut self,
        dt_s: f64,
        land: LandState,
        setpoint: Option<OffboardSetpoint>,
    ) -> AttitudeCommand {
        let est = *self.estimator.estimate();
        let gains = self.gains();
        let (_, _, yaw) = est.euler();
        match self.flight.task {
            Task::Idle | Task::Off => AttitudeCommand::IDLE,
            Task::Level { yaw_rad } => AttitudeCommand {
                roll_rad: 0.0,
                pitch_rad: 0.0,
                thrust: gains.hover_thrust,
                yaw_rate_rad_s: gains.yaw_p * wrap_angle(yaw_rad - yaw),
            },
            Task::Offboard { rate_target } => self.fly_offboard(dt_s, setpoint, rate_target),
            _ => self.fly_position(dt_s, land, &est, &gains),
        }
    }

    fn fly_offboard(
        &mut self,
        dt_s: f64,
        setpoint: Option<OffboardSetpoint>,
        rate_target: Option<(f64, f64)>,
    ) -> AttitudeCommand {
        let est = *self.estimator.estimate();
        let (roll, pitch, yaw) = est.euler();
        let yaw_p = self.params.get(Param::McYawP);
        match setpoint {
            Some(OffboardSetpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad,
                yaw_rate_ff_rad_s,
                thrust,
            }) => AttitudeCommand {
                roll_rad,
                pitch_rad,
                thrust,
                yaw_rate_rad_s: yaw_p * wrap_angle(yaw_rad - yaw) + yaw_rate_ff_rad_s,
            },
            Some(OffboardSetpoint::Rates {
                roll_rate_rad_s,
                pitch_rate_rad_s,
                yaw_rate_rad_s,
                thrust,
            }) => {
                let m = &self.vehicle.model;
                let (r0, p0) = rate_target.unwrap_or((roll, pitch));
                let target = (
                    (r0 + roll_rate_rad_s * dt_s).clamp(-m.alpha_max_rad, m.alpha_max_rad),
                    (p0 + pitch_rate_rad_s * dt_s).clamp(-m.beta_max_rad, m.beta_max_rad),
                );
                self.flight.task = Task::Offboard {
                    rate_target: Some(target),
                };
                AttitudeCommand {
                    roll_rad: target.0,
                    pitch_rad: target.1,
                    thrust,
                    yaw_rate_rad_s,
                }
            }
            // The signal is required to be in OFFBOARD: without a setpoint yet, hold the
            // previous command.
            None => self.flight.last_command,
        }
    }

    /// The position modes: idle on the ground until a takeoff, zero thrust on touchdown
    /// (mc_pos_control `limit_thrust_during_landing`), otherwise the position controller.
    fn fly_position(
        &mut self,
        dt_s: f64,
        land: LandState,
        est: &VehicleEstimate,
        gains: &PositionGains,
    ) -> AttitudeCommand {
        self.advance_task(est);
        let Some(sp) = task_setpoint(&self.flight.task) else {
            return AttitudeCommand::IDLE;
        };
        let wants_takeoff = self.flight.task.wants_takeoff(est, gains.z_p);
        let on_ground = land.landed && !wants_takeoff;
        let touching_down = (land.ground_contact || land.maybe_landed) && !wants_takeoff;
        if on_ground || touching_down {
            self.flight.controller.reset();
            return AttitudeCommand::IDLE;
        }
        let g = self.vehicle.gravity_m_s2;
        self.flight
            .controller
            .update(&sp, est, gains, &self.vehicle.model, g, dt_s)
    }

    /// Progress of the tasks that move on by themselves: a finished takeoff holds (the
    /// navigator switches to Loiter), a Return climbs, cruises, then lands.
    fn advance_task(&mut self, est: &VehicleEstimate) {
        match &mut self.flight.task {
            Task::Takeoff(sp) => {
                if let Vertical::Position(z) = sp.vertical
                    && est.position_m.z >= z - 0.2
                {
                    self.flight.takeoff_target_z_m = None;
                    self.flight.next_hold = Some(*sp);
                    self.modes.set_intention(NavState::Hold);
                    self.link.intention_updated = true;
                }
            }
            Task::Return {
                phase, home_m, z_m, ..
            } => {
                let horizontal = (est.position_m.xy() - home_m.xy()).norm();
                match phase {
                    ReturnPhase::Climb if est.position_m.z >= *z_m - 0.2 => {
                        *phase = ReturnPhase::Cruise;
                    }
                    ReturnPhase::Cruise if horizontal < 0.5 => *phase = ReturnPhase::Land,
                    _ => {}
                }
            }
            _ => {}
        }
    }

    /// Sends every telemetry stream that is due at `now_s` (and a heartbeat at once after a
    /// mode or arming change).
    pub fn poll_telemetry(&mut self, now_s: f64) {
        if std::mem::take(&mut self.link.heartbeat_now) {
            let hb = self.heartbeat();
            self.send(&hb);
        }
        for m in self.streams.due(now_s) {
            if let Some(msg) = self.message(m, now_s) {
                self.send(&msg);
            }
        }
    }
}

/// The task runs the position controller.
fn position_task(t: &Task) -> bool {
    matches!(
        t,
        Task::Hold(_)
            | Task::Altitude(_)
            | Task::Takeoff(_)
            | Task::Land(_)
            | Task::Descend(_)
            | Task::Return { .. }
    )
}

/// The position setpoint of a position task.
fn task_setpoint(t: &Task) -> Option<PositionSetpoint> {
    match *t {
        Task::Hold(sp)
        | Task::Altitude(sp)
        | Task::Takeoff(sp)
        | Task::Land(sp)
        | Task::Descend(sp) => Some(sp),
        Task::Return {
            phase,
            home_m,
            z_m,
            yaw_rad,
        } => Some(match phase {
            ReturnPhase::Climb => PositionSetpoint {
                horizontal: Horizontal::Free,
                vertical: Vertical::Position(z_m),
                yaw_rad,
            },
            ReturnPhase::Cruise => PositionSetpoint {
                horizontal: Horizontal::Position(home_m.x, home_m.y),
                vertical: Vertical::Position(z_m),
                yaw_rad,
            },
            ReturnPhase::Land => PositionSetpoint {
                horizontal: Horizontal::Position(home_m.x, home_m.y),
                vertical: Vertical::Velocity(-0.5),
                yaw_rad,
            },
        }),
        Task::Idle | Task::Off | Task::Level { .. } | Task::Offboard { .. } => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn autopilot(start: AutopilotStart) -> (Autopilot, SimConfig) {
        let cfg = SimConfig::default();
        let lab = Config::default();
        let model = QuadModel::from_config(&lab.vehicle);
        let ap = Autopilot::new(0, Encoder::new(1, 1), &lab, &cfg, model, 3, &start);
        (ap, cfg)
    }

    fn on_floor() -> RigidBody {
        RigidBody::at_rest(Vector3::new(0.0, 0.0, 0.0), UnitQuaternion::identity())
    }

    #[test]
    fn a_vehicle_armed_on_the_floor_without_takeoff_disarms_after_com_disarm_prflt() {
        let (mut ap, cfg) = autopilot(AutopilotStart {
            armed: true,
            mode: NavState::Hold,
            truth: on_floor(),
            landed: true,
            origin: Some(GeoOrigin {
                lat_deg: 40.0,
                lon_deg: -75.0,
                alt_m: 20.0,
            }),
            vision: VisionSource::Mocap,
            home_m: None,
        });
        // A ground start armed at time 0 (it has not taken off), its vision flowing.
        ap.modes = ModeState::new(NavState::Hold, false);
        ap.modes.arm(0.0);
        let dt = 1.0 / cfg.autopilot.rate_hz;
        let b = on_floor();
        let sample = VisionSample {
            position_m: b.position_m,
            attitude: b.attitude,
            velocity_m_s: Some(b.velocity_m_s),
        };
        let mut disarmed_at = None;
        for k in 0..(12.0 / dt) as usize {
            let t = k as f64 * dt;
            if k % 5 == 0 {
                ap.vision_sample(t, &sample);
            }
            assert_eq!(ap.update(t, dt, &b).v4, 0.0, "idle in HOLD on the floor");
            assert_eq!(ap.status().nav_state, NavState::Hold);
            if !ap.armed() && disarmed_at.is_none() {
                disarmed_at = Some(t);
            }
        }
        let t = disarmed_at.expect("COM_DISARM_PRFLT disarms it");
        assert!(
            (t - cfg.autopilot.com_disarm_prflt_s).abs() <= dt + 1e-9,
            "{t} s"
        );
    }

    #[test]
    fn home_and_heading_come_from_the_estimate() {
        let (ap, _) = autopilot(AutopilotStart {
            armed: false,
            mode: NavState::Hold,
            truth: on_floor(),
            landed: true,
            origin: None,
            vision: VisionSource::Link,
            home_m: None,
        });
        assert!(!ap.estimate().local_position_valid);
        assert_eq!(ap.home_m(), None);
        assert_eq!(ap.task(), Task::Hold(PositionSetpoint::here(ap.estimate())));
    }
}
