//! The executor's side of a mission from the ground (`mission.start = "ground"`): preflight
//! on the floor, then each control step the state machine of [`crate::gateway::flight`] on
//! the measured team, its guidance turned into setpoints (idle, team moves with the cable
//! loads of the stage, or the path following of the hover start), its requests into
//! commands, each vehicle's own `MPC_THR_HOVER` and `THR_MDL_FAC` (read in preflight) into
//! its thrust map and estimator prior, the hover-thrust estimates of the takeoff into each
//! vehicle's thrust map, and the failsafes judged per stage (a payload on the floor is not a violation; slack cables are
//! expected in takeoff, release and landing). A recovery ([`MissionExecutor::adopt`]) skips
//! the preflight: the team found airborne is adopted as measured, with no plan, and the same
//! state machine lands it.

use super::{Action, MissionExecutor, slack_cable};
use crate::config::Config;
use crate::control::PathFollower;
use crate::control::{
    AttitudeThrust, ClampFlags, HoverCalibration, HoverThrustEstimator, MavAttitudeSetpoint,
    ThrustMap, VehicleState as ControllerInput, pid::cable_forces_on_robots_n, seen_curve_factor,
};
use crate::frames::euler_from_rotation;
use crate::gateway::commands::CommandRequest;
use crate::gateway::flight::{
    AdoptRefusal, Cables, GroundFlight, Guidance, HoldRefusal, Motion, Observation, Readiness,
    Request, Stage, airborne_geometry, ground_preflight, vehicles_ready,
};
use crate::gateway::mission::{MissionError, MissionPhase};
use crate::gateway::mocap::{Body, MocapState};
use crate::gateway::outcome::{EventKind, FailsafeReason, PreflightFailure};
use crate::gateway::params::{Expectation, LabParam, ParamValue, ThrustParams, WrongParameter};
use crate::gateway::registry::VehicleState;
use crate::gateway::team::TeamError;
use crate::link::px4::Px4Mode;
use crate::mechanics::floor::FloorSolver;
use crate::mechanics::statics::equilibrium_tensions;
use crate::mechanics::{Payload, Pose, Vec3};
use std::sync::Arc;

/// The measured team at the last ground step: what faults, aborts and the operator's
/// choices react from.
#[derive(Debug, Clone)]
pub(super) struct LastMeasured {
    pub payload: Pose,
    pub robots_m: [Vec3; 3],
    /// The vehicles as the registry knew them.
    pub vehicles: Vec<VehicleState>,
    /// The motion-capture bodies that were stale.
    pub stale_bodies: Vec<Body>,
}

/// The executor's state of a mission from the ground.
#[derive(Debug)]
pub(super) struct GroundState {
    /// The state machine, once preflight passed.
    pub flight: Option<GroundFlight>,
    /// One hover-thrust estimator per vehicle.
    pub hover: Vec<HoverThrustEstimator>,
    /// Which vehicles' thrust maps are calibrated.
    pub calibrated: [bool; 3],
    /// The direct problem above the floor the payload rested on.
    pub floor: Option<FloorSolver>,
    /// The measured team at the last step.
    pub last: Option<LastMeasured>,
}

/// The hover calibration's settings of a validated `config` for a curve prior
/// `prior_factor`.
fn calibration(config: &crate::config::Config, prior_factor: f64) -> HoverCalibration {
    let g = &config.mission.ground;
    HoverCalibration {
        window_s: g.calibration_window_s,
        agreement: g.calibration_agreement,
        ..HoverCalibration::new(config.vehicle.mass_kg, prior_factor)
    }
}

impl GroundState {
    /// The state of a validated `config`. Its estimators start with the configured motors'
    /// curve; preflight replaces them with each vehicle's own ([`MissionExecutor`]'s
    /// `prime_thrust`).
    pub fn new(config: &crate::config::Config) -> Result<GroundState, MissionError> {
        let settings = calibration(config, config.mission.ground.thrust_curve_prior);
        let hover = (0..3)
            .map(|_| HoverThrustEstimator::new(settings))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| MissionError::BadPlan(e.to_string()))?;
        Ok(GroundState {
            flight: None,
            hover,
            calibrated: [false; 3],
            floor: None,
            last: None,
        })
    }
}

impl MissionExecutor {
    /// A recovery mission `id` at `now_s`: no mission flies, and the team found airborne
    /// (every vehicle connected and armed, motion capture fresh, the payload off the floor:
    /// [`airborne_geometry`]) is adopted as measured and landed with the machinery of a
    /// mission from the ground ([`GroundFlight::adopted`]: back to OFFBOARD, descend,
    /// set_down, release, landing, disarm), whatever `mission.start` says. It has no plan
    /// (its status shows 0 waypoints); each vehicle's thrust map comes from its own
    /// `MPC_THR_HOVER` and `THR_MDL_FAC`, read since it connected, as a preflight's. Refused
    /// with the reason: not airborne (nothing to land), a vehicle lost or motion capture stale,
    /// a vehicle's parameters or estimator not fit yet.
    pub fn adopt(
        id: String,
        config: Arc<Config>,
        now_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
    ) -> Result<MissionExecutor, TeamError> {
        let payload = Payload::from_config(&config.payload);
        let stale_bodies = mocap.stale_bodies(now_s, config.mocap.timeout_s);
        let (pose, q) = match measured_team(mocap) {
            Some(m) => m,
            None => {
                let reason = FailsafeReason::MotionCaptureLost {
                    bodies: stale_bodies,
                };
                return Err(TeamError::AirborneCannotFly { reason });
            }
        };
        let obs = Observation {
            now_s,
            vehicles,
            robots_m: q,
            payload: pose,
            calibrated: [false; 3],
            stale_bodies: &stale_bodies,
        };
        let geometry = airborne_geometry(&config, &payload, &obs).map_err(|e| match e {
            AdoptRefusal::NotAirborne(why) => TeamError::NotAirborne(why),
            AdoptRefusal::FaultStands(reason) => TeamError::AirborneCannotFly { reason },
        })?;
        let thrust = match vehicles_ready(&config, vehicles, now_s) {
            Readiness::Ready(thrust) => thrust,
            Readiness::Waiting(f) | Readiness::Failed(f) => {
                return Err(TeamError::AirborneNotReady(f));
            }
        };
        let follower = PathFollower::from_config(vec![q], &config.control)
            .map_err(|e| TeamError::NoRecovery(MissionError::BadPlan(e.to_string())))?;
        let route = super::Route::Adopted { payload: pose };
        let mut exec = MissionExecutor::build(id, route, follower, config.clone())
            .map_err(TeamError::NoRecovery)?;
        if exec.ground.is_none() {
            exec.ground = Some(GroundState::new(&config).map_err(TeamError::NoRecovery)?);
        }
        exec.prime_thrust(&thrust, now_s)
            .map_err(TeamError::AirborneNotReady)?;
        exec.headings_rad = [0, 1, 2].map(|i| {
            mocap
                .robot(i)
                .map_or(0.0, |s| euler_from_rotation(&s.world_from_body).2)
        });
        let floor_m = geometry.rest.position_m.z;
        let flight = GroundFlight::adopted(&config, &payload, geometry, &obs);
        if let Some(g) = exec.ground.as_mut() {
            g.floor = FloorSolver::new(&payload, floor_m).ok();
            g.flight = Some(flight);
            g.last = Some(LastMeasured {
                payload: pose,
                robots_m: q,
                vehicles: vehicles.to_vec(),
                stale_bodies,
            });
        }
        exec.sync_ground(now_s);
        Ok(exec)
    }

    /// True for a recovery mission ([`MissionExecutor::adopt`]).
    pub fn is_recovery(&self) -> bool {
        matches!(self.route, super::Route::Adopted { .. })
    }

    /// True when this mission starts from the ground.
    pub(super) fn starts_on_ground(&self) -> bool {
        self.ground.is_some()
    }

    /// One control step of a mission from the ground.
    pub(super) fn ground_tick(
        &mut self,
        now_s: f64,
        dt_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        out: &mut Vec<Action>,
    ) {
        match self.phase {
            MissionPhase::Preflight => self.ground_preflight(now_s, vehicles, mocap),
            p if p.is_final() => self.stream_hold(dt_s, mocap, vehicles, out),
            // The state machine reacts to a vehicle lost or out of OFFBOARD and to stale motion
            // capture itself, per stage (flight::ground's table).
            _ => self.ground_step(now_s, dt_s, vehicles, mocap, out),
        }
    }

    /// Preflight on the floor: links and motion capture (as the hover start), the PX4
    /// parameters a lab checks (a wrong one fails at once), every body resting on the floor,
    /// nobody armed, batteries, then (waiting for them until the timeout) every parameter read
    /// and every estimator healthy; then each vehicle's thrust map from its parameters, and
    /// arming.
    fn ground_preflight(&mut self, now_s: f64, vehicles: &[VehicleState], mocap: &MocapState) {
        let timeout_s = self.config.network.heartbeat_timeout_s + 2.0;
        let timed_out = now_s - self.phase_since_s > timeout_s;
        match self.team_connected(vehicles, mocap, now_s, timed_out) {
            Ok(()) => {}
            Err(Some(failure)) => return self.fail_preflight(failure, now_s),
            Err(None) => return,
        }
        let readiness = vehicles_ready(&self.config, vehicles, now_s);
        if let Readiness::Failed(failure) = readiness {
            return self.fail_preflight(failure, now_s);
        }
        let Some((pose, q, _)) = self.measured(mocap) else {
            return;
        };
        let start = self.follower.at(0.0);
        let start_pose = self.route.pose_at(0.0);
        let geometry = match ground_preflight(
            &self.config,
            &self.payload,
            vehicles,
            q,
            pose,
            start,
            &start_pose,
        ) {
            Ok(g) => g,
            Err(failure) => return self.fail_preflight(failure, now_s),
        };
        let thrust = match readiness {
            Readiness::Ready(thrust) => thrust,
            Readiness::Waiting(failure) | Readiness::Failed(failure) => {
                if timed_out {
                    self.fail_preflight(failure, now_s);
                }
                return;
            }
        };
        if let Err(e) = self.prime_thrust(&thrust, now_s) {
            return self.fail_preflight(e, now_s);
        }
        let floor_m = self
            .payload
            .attachments_world(&pose)
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        self.headings_rad = [0, 1, 2].map(|i| {
            mocap
                .robot(i)
                .map_or(0.0, |s| euler_from_rotation(&s.world_from_body).2)
        });
        let flight = GroundFlight::new(&self.config, &self.payload, geometry, now_s);
        if let Some(g) = self.ground.as_mut() {
            g.floor = FloorSolver::new(&self.payload, floor_m).ok();
            g.flight = Some(flight);
            g.last = Some(LastMeasured {
                payload: pose,
                robots_m: q,
                vehicles: vehicles.to_vec(),
                stale_bodies: Vec::new(),
            });
        }
        self.sync_ground(now_s);
    }

    /// Each vehicle's thrust map and hover-calibration prior from its own parameters: the
    /// curve through its `MPC_THR_HOVER` with the shape the configured motors
    /// (`mission.ground.thrust_curve_prior`) take behind its `THR_MDL_FAC`. A vehicle whose
    /// values make no curve (judged in (0, 1) and [0, 1] before, so only a configuration
    /// without mass could) fails preflight naming the parameter.
    fn prime_thrust(
        &mut self,
        thrust: &[ThrustParams; 3],
        now_s: f64,
    ) -> Result<(), PreflightFailure> {
        let motors = self.config.mission.ground.thrust_curve_prior;
        let mass_kg = self.config.vehicle.mass_kg;
        for (i, t) in thrust.iter().enumerate() {
            let curve_factor = seen_curve_factor(motors, t.model_factor);
            let unusable = |_| {
                PreflightFailure::ParameterWrong(WrongParameter {
                    vehicle: i,
                    param: LabParam::MpcThrHover,
                    value: ParamValue::Real(t.hover_thrust as f32),
                    expected: Expectation::Interval {
                        min: 0.0,
                        max: 1.0,
                        min_open: true,
                        max_open: true,
                    },
                })
            };
            let map = ThrustMap::from_hover_parameter(t.hover_thrust, curve_factor, mass_kg)
                .map_err(unusable)?;
            let estimator = HoverThrustEstimator::new(calibration(&self.config, curve_factor))
                .map_err(unusable)?;
            self.controllers[i].set_thrust_map(map);
            if let Some(g) = self.ground.as_mut() {
                g.hover[i] = estimator;
            }
            self.event(
                now_s,
                EventKind::ThrustPrior {
                    vehicle: i,
                    hover_thrust: t.hover_thrust,
                    curve_factor,
                },
            );
        }
        Ok(())
    }

    /// The state machine's step on the measured team, and what it asks flown.
    fn ground_step(
        &mut self,
        now_s: f64,
        dt_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        out: &mut Vec<Action>,
    ) {
        let Some((pose, q, v)) = self.measured(mocap) else {
            return;
        };
        let Some(g) = self.ground.as_mut() else {
            return;
        };
        let stale_bodies = mocap.stale_bodies(now_s, self.config.mocap.timeout_s);
        let obs = Observation {
            now_s,
            vehicles,
            robots_m: q,
            payload: pose,
            calibrated: g.calibrated,
            stale_bodies: &stale_bodies,
        };
        let Some(guidance) = g.flight.as_mut().map(|f| f.step(&obs)) else {
            return;
        };
        g.last = Some(LastMeasured {
            payload: pose,
            robots_m: q,
            vehicles: vehicles.to_vec(),
            stale_bodies,
        });
        self.sync_ground(now_s);
        self.send_requests(&guidance, vehicles, out);
        match guidance.motion {
            Motion::Idle => self.idle(out),
            Motion::Follow => self.fly(now_s, dt_s, vehicles, mocap, out),
            Motion::Move(u) => self.team_move(now_s, dt_s, &guidance, &pose, &q, &v, &u, out),
        }
    }

    fn send_requests(&self, guidance: &Guidance, vehicles: &[VehicleState], out: &mut Vec<Action>) {
        for r in &guidance.requests {
            let (vehicle, make): (usize, fn(u8, u8) -> CommandRequest) = match *r {
                Request::Offboard(i) => {
                    (i, |s, c| CommandRequest::set_mode(Px4Mode::Offboard, s, c))
                }
                Request::Arm(i) => (i, CommandRequest::arm),
                Request::Disarm(i) => (i, CommandRequest::disarm),
                Request::Hold(i) => (i, |s, c| CommandRequest::set_mode(Px4Mode::Hold, s, c)),
                Request::Land(i) => (i, CommandRequest::land),
            };
            let Some(v) = vehicles.get(vehicle) else {
                continue;
            };
            let component = self.config.network.vehicles[vehicle].component_id;
            out.push(Action::Command {
                vehicle,
                request: make(v.system_id, component),
            });
        }
    }

    /// Level, zero thrust at each vehicle's heading; the controllers start afresh after.
    fn idle(&mut self, out: &mut Vec<Action>) {
        for (vehicle, c) in self.controllers.iter_mut().enumerate() {
            c.reset();
            let attitude = AttitudeThrust {
                roll_rad: 0.0,
                pitch_rad: 0.0,
                yaw_rad: self.headings_rad[vehicle],
                thrust_n: 0.0,
                clamped: ClampFlags::default(),
            };
            let setpoint = MavAttitudeSetpoint::from_attitude(&attitude, c.thrust_map());
            out.push(Action::Setpoint { vehicle, setpoint });
        }
    }

    /// A team move: each robot's velocity command `u` through its setpoint controller with the
    /// stage's cable loads; the stage's failsafes; the hover samples while calibrating.
    #[allow(clippy::too_many_arguments)]
    fn team_move(
        &mut self,
        now_s: f64,
        dt_s: f64,
        guidance: &Guidance,
        pose: &Pose,
        q: &[Vec3; 3],
        v: &[Vec3; 3],
        u: &[Vec3; 3],
        out: &mut Vec<Action>,
    ) {
        let (cable_forces, tensions) = self.stage_loads(guidance.cables, pose, q);
        for i in 0..3 {
            let state = ControllerInput {
                position_m: q[i],
                velocity_m_s: v[i],
                commanded_velocity_m_s: u[i],
                cable_force_n: cable_forces[i],
                yaw_rad: self.headings_rad[i],
            };
            let sp = match self.controllers[i].update(&state, dt_s) {
                Ok(sp) => sp,
                Err(e) => {
                    let why = FailsafeReason::Setpoint {
                        vehicle: i,
                        error: e.to_string(),
                    };
                    return self.failsafe(why, now_s);
                }
            };
            if guidance.calibrate {
                self.calibrate(i, sp.hover_sample(now_s, v[i].z, 0.0), now_s);
            }
            if guidance.streams[i] {
                out.push(Action::Setpoint {
                    vehicle: i,
                    setpoint: sp.mav,
                });
            }
        }
        self.view.time_s = Some(now_s);
        self.view.tensions_n = Some(tensions);
        self.view.goals_m = None;
        self.judge(now_s, guidance.cables, pose, q, &tensions);
        self.view.step = Some(self.step_sample(now_s, self.phase, pose, q, None));
    }

    /// The cables' forces on the robots and their tensions for a stage: none when slack, the
    /// floor problem's with the payload on or near the floor, the airborne equilibrium's (as
    /// the following) when hanging.
    fn stage_loads(&mut self, cables: Cables, pose: &Pose, q: &[Vec3; 3]) -> ([Vec3; 3], [f64; 3]) {
        match cables {
            Cables::Slack => ([Vec3::zeros(); 3], [0.0; 3]),
            Cables::Floor => {
                let eq = self
                    .ground
                    .as_mut()
                    .and_then(|g| g.floor.as_mut())
                    .and_then(|f| f.solve(q, Some(pose)).ok())
                    .and_then(|r| r.equilibrium);
                let Some(eq) = eq else {
                    return ([Vec3::zeros(); 3], [0.0; 3]);
                };
                // The floor problem lets the plate tilt up to taut cables; a cable measured slack
                // (robot closer to its attachment on the measured plate than its length by
                // more than the failsafe's tolerance) carries nothing whatever it says.
                let measured = self.payload.attachments_world(pose);
                let lengths = self.payload.cable_lengths_m();
                let tol = self.config.failsafe.slack_tolerance_m;
                let tensions = [0, 1, 2].map(|i| {
                    let slack = (q[i] - measured[i]).norm() < lengths[i] - tol;
                    if slack { 0.0 } else { eq.tensions_n[i] }
                });
                (
                    cable_forces_on_robots_n(&eq.attachments_m, q, &tensions),
                    tensions,
                )
            }
            Cables::Hanging => {
                let attachments = self.payload.attachments_world(pose);
                let statics = equilibrium_tensions(
                    &attachments,
                    q,
                    &pose.position_m,
                    self.payload.weight_n(),
                );
                let eq = self.measured_equilibrium(q, pose);
                let forces = self.cable_feed_forward(q, pose, eq.as_ref(), &statics);
                self.view.equilibrium = eq.map(|e| super::EquilibriumView::of(&e));
                (forces, statics.tensions_n)
            }
        }
    }

    /// The failsafes of a stage: none with slack cables, the tension with the payload on the
    /// floor, all three hanging.
    fn judge(&mut self, now_s: f64, cables: Cables, pose: &Pose, q: &[Vec3; 3], t: &[f64; 3]) {
        match cables {
            Cables::Slack => {}
            Cables::Floor => self.check_limits(now_s, f64::MAX, None, t),
            Cables::Hanging => {
                let margin = self.view.equilibrium.map_or(f64::NAN, |e| e.margin);
                let attachments = self.payload.attachments_world(pose);
                let slack = slack_cable(
                    &attachments,
                    q,
                    self.payload.cable_lengths_m(),
                    self.config.failsafe.slack_tolerance_m,
                );
                self.check_limits(now_s, margin, slack, t);
            }
        }
    }

    /// Feeds vehicle `i`'s hover sample; the first estimate becomes its thrust map.
    fn calibrate(&mut self, i: usize, sample: crate::control::HoverSample, now_s: f64) {
        let Some(g) = self.ground.as_mut() else {
            return;
        };
        g.hover[i].add(sample);
        if g.calibrated[i] {
            return;
        }
        let Some(map) = g.hover[i].estimate() else {
            return;
        };
        g.calibrated[i] = true;
        let windows = g.hover[i].windows();
        if let crate::control::ThrustMap::Calibrated { hover_thrust, .. } = map {
            self.event(
                now_s,
                EventKind::ThrustCalibrated {
                    vehicle: i,
                    hover_thrust,
                    windows,
                },
            );
        }
        self.controllers[i].set_thrust_map(map);
    }

    /// Runs `f` on the state machine with the last measured team, then follows its phase.
    pub(super) fn with_ground(
        &mut self,
        now_s: f64,
        f: impl FnOnce(&mut GroundFlight, &Observation),
    ) {
        let Some(g) = self.ground.as_mut() else {
            return;
        };
        let (Some(last), Some(flight)) = (g.last.as_ref(), g.flight.as_mut()) else {
            return;
        };
        let obs = Observation {
            now_s,
            vehicles: &last.vehicles,
            robots_m: last.robots_m,
            payload: last.payload,
            calibrated: g.calibrated,
            stale_bodies: &last.stale_bodies,
        };
        f(flight, &obs);
        self.sync_ground(now_s);
    }

    /// True when the state machine flies (preflight passed, not over).
    pub(super) fn ground_flying(&self) -> bool {
        self.ground
            .as_ref()
            .and_then(|g| g.flight.as_ref())
            .is_some_and(|f| !f.phase().is_final())
    }

    /// Enters the state machine's phase, with the reason of the fault or abort that caused it.
    fn sync_ground(&mut self, now_s: f64) {
        let Some(flight) = self.ground.as_mut().and_then(|g| g.flight.as_mut()) else {
            return;
        };
        let phase = flight.phase();
        let reason = flight.take_reason();
        let ending = match flight.stage() {
            Stage::Done(e) => e.reason.clone(),
            _ => flight.ending_reason().cloned(),
        };
        if phase == self.phase {
            return;
        }
        if let Some(r) = &reason {
            self.reason = Some(r.clone());
        }
        if phase.is_final() {
            self.reason = ending;
        }
        // Into the following: from the climb its progress is 0; resumed from a hold it goes on
        // where the hold stopped it (the closest point is searched forward of the progress
        // only, so a restart at 0 would fly the team back to the path's start). The goal
        // restarts at the closest point either way.
        if phase == MissionPhase::Following {
            self.follower.reset(self.follower.progress());
        }
        self.enter(phase, now_s, reason);
    }

    /// The operator's resume of a hold (ground start), on the team as last measured: refused
    /// while a vehicle is lost or motion capture is stale, or when not holding.
    pub fn resume(&mut self, now_s: f64) -> Result<(), HoldRefusal> {
        let mut answer = Err(HoldRefusal::NotHolding);
        self.with_ground(now_s, |f, obs| answer = f.resume(obs));
        if answer.is_ok() {
            self.reason = None;
        }
        answer
    }

    /// The operator's choice, while holding, to set the payload down and land (ground
    /// start): refused while a vehicle is lost or motion capture is stale, or when not
    /// holding.
    pub fn land(&mut self, now_s: f64) -> Result<(), HoldRefusal> {
        let mut answer = Err(HoldRefusal::NotHolding);
        self.with_ground(now_s, |f, obs| answer = f.land(obs));
        answer
    }

    /// A fault of a mission from the ground (a failsafe threshold, a failed step, a refused
    /// command): the stage's own reaction. `None` back, unless the state machine is not
    /// flying: then the team holds as the hover start does.
    pub(super) fn ground_failsafe(
        &mut self,
        reason: FailsafeReason,
        now_s: f64,
    ) -> Option<FailsafeReason> {
        if !self.ground_flying() {
            return Some(reason);
        }
        self.with_ground(now_s, |f, obs| f.fault(obs, reason));
        None
    }

    /// The operator's abort of a mission from the ground: the stage's reaction. False when
    /// the state machine is not flying.
    pub(super) fn ground_abort(&mut self, now_s: f64) -> bool {
        if !self.ground_flying() {
            return false;
        }
        self.with_ground(now_s, |f, obs| f.abort(obs));
        true
    }

    /// The end of the following: the descent.
    pub(super) fn ground_finish_following(&mut self, now_s: f64) {
        let last = self.route.pose_at(self.follower.end_s());
        self.with_ground(now_s, |f, obs| f.finish_following(obs, last.position_m));
    }
}

/// The payload's pose and the robots' positions from motion capture, if every body was seen.
fn measured_team(mocap: &MocapState) -> Option<(Pose, [Vec3; 3])> {
    let pose = mocap.payload()?.pose();
    let mut q = [Vec3::zeros(); 3];
    for (i, qi) in q.iter_mut().enumerate() {
        *qi = mocap.robot(i)?.position_m;
    }
    Some((pose, q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MissionStart;
    use crate::gateway::executor::tests::line_executor_with;
    use crate::gateway::outcome::HoldReason;
    use nalgebra::Rotation3;

    /// The executor of the line example from the ground, with `config`'s changes.
    fn ground_executor(change: impl FnOnce(&mut Config)) -> MissionExecutor {
        let mut config = Config::default();
        config.mission.start = MissionStart::Ground;
        change(&mut config);
        let exec = line_executor_with(config);
        assert!(exec.starts_on_ground());
        exec
    }

    /// The payload level with its centre of mass at `(0, 0, z_m)`.
    fn level_at(z_m: f64) -> Pose {
        Pose {
            position_m: Vec3::new(0.0, 0.0, z_m),
            world_from_body: Rotation3::identity(),
        }
    }

    #[test]
    fn on_the_floor_a_cable_measured_slack_beyond_the_tolerance_carries_nothing() {
        // Robots 1.125 m straight above the attachments of the plate resting at z = 0: the
        // floor problem hangs it 0.125 m up with every cable taut (1 m). The measured plate
        // decides which cables carry: measured at 0.125 m the cables are exactly taut, at
        // 0.375 m exactly the tolerance (0.25 m) short, which is not slack yet, at 0.5 m
        // slack. All of it is exact in binary.
        let mut exec = ground_executor(|c| c.failsafe.slack_tolerance_m = 0.25);
        assert_eq!(exec.payload.cable_lengths_m(), &[1.0; 3]);
        exec.ground.as_mut().unwrap().floor = Some(FloorSolver::new(&exec.payload, 0.0).unwrap());
        let q = exec
            .payload
            .attachments_world(&level_at(0.0))
            .map(|p| p + Vec3::new(0.0, 0.0, 1.125));
        let hanging = exec.payload.weight_n() / 3.0;
        for z_m in [0.125, 0.375] {
            let (forces, tensions) = exec.stage_loads(Cables::Floor, &level_at(z_m), &q);
            for i in 0..3 {
                assert!(
                    (tensions[i] - hanging).abs() < 1e-3 * hanging,
                    "{z_m}: {tensions:?}"
                );
                // Each robot is pulled straight down by its cable (to the solver's accuracy:
                // its attachments are an interior-point answer).
                let want = Vec3::new(0.0, 0.0, -tensions[i]);
                assert!((forces[i] - want).norm() < 1e-4, "{z_m}: {forces:?}");
            }
        }
        let (forces, tensions) = exec.stage_loads(Cables::Floor, &level_at(0.5), &q);
        assert_eq!(tensions, [0.0; 3]);
        assert_eq!(forces, [Vec3::zeros(); 3]);
        // Slack cables carry nothing whatever the robots do.
        assert_eq!(
            exec.stage_loads(Cables::Slack, &level_at(0.125), &q),
            ([Vec3::zeros(); 3], [0.0; 3])
        );
    }

    #[test]
    fn a_stage_is_judged_by_its_cables_the_tension_on_the_floor_and_everything_hanging() {
        let defaults = Config::default();
        let limit_n = defaults.limits.max_tension_n * defaults.failsafe.tension_factor;
        let persistence_s = defaults.failsafe.persistence_s;
        let pose = level_at(0.0);
        let too_much = [0.0, 2.0 * limit_n, 0.0];
        // Slack cables: nothing is judged, whatever the tensions.
        let mut exec = ground_executor(|_| {});
        let q = exec.follower.at(0.0);
        for t_s in [1.0, 1.0 + persistence_s, 1.0 + 4.0 * persistence_s] {
            exec.judge(t_s, Cables::Slack, &pose, &q, &too_much);
        }
        assert_eq!(exec.phase(), MissionPhase::Pending);
        assert_eq!(exec.reason, None);
        // On the floor: the tension only (no cone margin, no slack cable).
        let mut exec = ground_executor(|_| {});
        exec.judge(1.0, Cables::Floor, &pose, &q, &too_much);
        assert_eq!(exec.phase(), MissionPhase::Pending);
        exec.judge(1.0 + persistence_s, Cables::Floor, &pose, &q, &too_much);
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        assert_eq!(
            exec.reason,
            Some(HoldReason::Failsafe(FailsafeReason::Tension {
                tension_n: Some(2.0 * limit_n),
                limit_n,
            }))
        );
        let mut exec = ground_executor(|_| {});
        for t_s in [1.0, 1.0 + 4.0 * persistence_s] {
            exec.judge(t_s, Cables::Floor, &pose, &q, &[0.5 * limit_n; 3]);
        }
        assert_eq!(exec.phase(), MissionPhase::Pending);
        // Hanging: the cone margin too, here unknown (no equilibrium in view), which holds.
        let mut exec = ground_executor(|_| {});
        assert!(exec.view.equilibrium.is_none());
        for t_s in [1.0, 1.0 + persistence_s] {
            exec.judge(t_s, Cables::Hanging, &pose, &q, &[0.5 * limit_n; 3]);
        }
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        assert!(
            matches!(
                exec.reason,
                Some(HoldReason::Failsafe(FailsafeReason::ConeMargin {
                    margin: None,
                    ..
                }))
            ),
            "{:?}",
            exec.reason
        );
    }

    #[test]
    fn the_hover_calibration_takes_its_window_and_agreement_from_the_config() {
        let mut config = Config::default();
        config.mission.ground.calibration_window_s = 2.5;
        config.mission.ground.calibration_agreement = 0.07;
        let c = calibration(&config, 0.4);
        assert_eq!(c.window_s, 2.5);
        assert_eq!(c.agreement, 0.07);
        // The rest is the vehicle's own.
        let own = HoverCalibration::new(config.vehicle.mass_kg, 0.4);
        assert_eq!(
            HoverCalibration {
                window_s: own.window_s,
                agreement: own.agreement,
                ..c
            },
            own
        );
    }
}
