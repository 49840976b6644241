//! The mission executor: flies a plan with the paper's loop.
//!
//! Every control step (`control.rate_hz`, 20 Hz by default):
//! motion capture -> payload pose and velocity -> the coordinated goal q(s* + ds) of Sect. 5.2 ->
//! each robot's own law (eq. 15, fed only its own position and goal and the payload's pose and
//! velocity) -> PID + gravity + cable-load feed-forward -> roll, pitch, thrust (eq. 17) ->
//! SET_ATTITUDE_TARGET to that vehicle.
//!
//! Phases: preflight (links, arming, start configuration) -> streaming setpoints -> OFFBOARD for
//! all -> following -> completed (the team holds at the end). Any vehicle lost or out of
//! OFFBOARD, stale motion capture, or a measured cone margin / tension beyond its threshold for
//! `failsafe.persistence_s` makes the whole team hold where it is (one robot flying off would
//! drag the payload), and so does an abort.
//!
//! The executor owns no I/O and no clock: the gateway calls [`MissionExecutor::tick`] with the
//! time, the registry and the motion capture, sends the [`Action`]s it returns and reports
//! command outcomes back with [`MissionExecutor::on_command`].

use crate::config::Config;
use crate::control::{
    LawSettings, MavAttitudeSetpoint, PathFollower, PayloadState, RobotLaw, RobotState,
    VehicleController, VehicleState as ControllerInput, VelocityEstimator,
    pid::cable_forces_on_robots_n,
};
use crate::frames::rotation_angle_between;
use crate::gateway::commands::{CommandOutcome, CommandRequest};
use crate::gateway::mission::{
    MissionError, MissionEvent, MissionMetrics, MissionPhase, MissionStatus,
};
use crate::gateway::mocap::MocapState;
use crate::gateway::registry::{LinkState, VehicleState};
use crate::link::px4::Px4Mode;
use crate::mechanics::cone::cone_report;
use crate::mechanics::feasibility::{Limits, VehicleLimits, check_q_m};
use crate::mechanics::statics::equilibrium_tensions;
use crate::mechanics::{DirectSolver, EulerPose, Payload, Pose, Vec3, Violation};
use crate::planning::Plan;
use mavlink::dialects::common::MavCmd;
use nalgebra::UnitQuaternion;
use std::sync::Arc;

/// Something the gateway must send.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Stream this attitude setpoint to vehicle `vehicle`.
    Setpoint {
        /// Team index.
        vehicle: usize,
        /// The setpoint.
        setpoint: MavAttitudeSetpoint,
    },
    /// Send this command (with retries and ACK matching) to vehicle `vehicle`.
    Command {
        /// Team index.
        vehicle: usize,
        /// The command.
        request: CommandRequest,
    },
}

/// What the executor shows of its last control step (for telemetry).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepView {
    /// Robot goals of the last step (m).
    pub goals_m: Option<[Vec3; 3]>,
    /// Payload pose the plan asks for at the current progress.
    pub desired_payload: Option<EulerPose>,
    /// Tensions the statics predict at the measured configuration (N).
    pub tensions_n: Option<[f64; 3]>,
    /// Measured cone margin.
    pub cone_margin: Option<f64>,
}

/// A threshold that must stay crossed for a while before it counts.
#[derive(Debug, Clone, Copy, Default)]
struct Persistence {
    since_s: Option<f64>,
}

impl Persistence {
    fn update(&mut self, violated: bool, now_s: f64, hold_s: f64) -> bool {
        if !violated {
            self.since_s = None;
            return false;
        }
        let since = *self.since_s.get_or_insert(now_s);
        now_s - since >= hold_s
    }
}

#[derive(Debug, Clone, Default)]
struct MetricSums {
    robot_sq: f64,
    com_sq: f64,
    angle_sq_deg: f64,
    samples: u64,
    min_cone_margin: Option<f64>,
    max_tension_n: f64,
    setpoints: [u64; 3],
    following_since_s: Option<f64>,
    following_until_s: Option<f64>,
}

impl MetricSums {
    /// The metrics so far; `now_s` ends the following time while it lasts.
    fn metrics(&self, now_s: Option<f64>) -> MissionMetrics {
        let n = self.samples.max(1) as f64;
        let duration_s = match (self.following_since_s, self.following_until_s.or(now_s)) {
            (Some(a), Some(b)) => (b - a).max(0.0),
            _ => 0.0,
        };
        MissionMetrics {
            robot_rms_m: (self.robot_sq / n).sqrt(),
            payload_com_rms_m: (self.com_sq / n).sqrt(),
            payload_orientation_rms_deg: (self.angle_sq_deg / n).sqrt(),
            min_cone_margin: self.min_cone_margin,
            max_tension_n: self.max_tension_n,
            setpoint_hz: self
                .setpoints
                .iter()
                .map(|&c| {
                    if duration_s > 0.0 {
                        c as f64 / duration_s
                    } else {
                        0.0
                    }
                })
                .collect(),
            duration_s,
            samples: self.samples,
        }
    }
}

/// Flies one plan. See the module documentation.
#[derive(Debug)]
pub struct MissionExecutor {
    id: String,
    config: Arc<Config>,
    plan: Arc<Plan>,
    payload: Payload,
    phase: MissionPhase,
    phase_since_s: f64,
    reason: Option<String>,
    events: Vec<MissionEvent>,
    tlog: Option<String>,
    follower: PathFollower,
    laws: Vec<RobotLaw>,
    controllers: Vec<VehicleController>,
    estimator: VelocityEstimator,
    direct: DirectSolver,
    goal_pose_guess: Option<Pose>,
    vehicle_limits: VehicleLimits,
    violations: Vec<Violation>,
    arm_requested: [bool; 3],
    offboard_requested: bool,
    offboard_resend: [bool; 3],
    hold_requested: [bool; 3],
    hold_sent: [bool; 3],
    end_reached_s: Option<f64>,
    last_tick_s: Option<f64>,
    cone_alarm: Persistence,
    tension_alarm: Persistence,
    sums: MetricSums,
    view: StepView,
}

impl MissionExecutor {
    /// An executor for mission `id` flying `plan` with `config` (validated). The mission starts
    /// in preflight at the first [`MissionExecutor::tick`].
    pub fn new(
        id: String,
        plan: Arc<Plan>,
        config: Arc<Config>,
    ) -> Result<MissionExecutor, MissionError> {
        if config.network.vehicles.len() != 3 {
            return Err(MissionError::BadPlan(
                "the team must have three vehicles".into(),
            ));
        }
        if plan.waypoints.is_empty() {
            return Err(MissionError::BadPlan("the plan has no waypoints".into()));
        }
        let waypoints: Vec<[Vec3; 3]> = plan
            .waypoints
            .iter()
            .map(|w| w.robots.map(Vec3::from))
            .collect();
        if waypoints
            .iter()
            .flatten()
            .any(|p| !p.iter().all(|x| x.is_finite()))
        {
            return Err(MissionError::BadPlan(
                "a planned robot position is not finite".into(),
            ));
        }
        let bad = |e: crate::control::ControlError| MissionError::BadPlan(e.to_string());
        let mut follower = PathFollower::from_config(waypoints, &config.control).map_err(bad)?;
        // The trajectory's own timing, where it has one.
        if let Some(speeds) = plan.segment_speeds_wp_s(config.control.path_speed_wp_s) {
            follower = follower.with_segment_speeds(speeds).map_err(bad)?;
        }
        let settings = LawSettings::from_config(&config.control, &config.limits);
        let laws = (0..3)
            .map(|i| RobotLaw::new(i, settings))
            .collect::<Result<Vec<_>, _>>()
            .map_err(bad)?;
        let controllers = (0..3)
            .map(|_| VehicleController::from_config(&config.control, &config.vehicle))
            .collect::<Result<Vec<_>, _>>()
            .map_err(bad)?;
        let estimator = VelocityEstimator::new(
            config.control.velocity_filter_s,
            4.0 * config.mocap.timeout_s,
        )
        .map_err(bad)?;
        let payload = Payload::from_config(&config.payload);
        let vehicle_limits = VehicleLimits::from_config(&config.limits, &config.vehicle);
        Ok(MissionExecutor {
            id,
            direct: DirectSolver::new(&payload),
            payload,
            config,
            plan,
            phase: MissionPhase::Pending,
            phase_since_s: 0.0,
            reason: None,
            events: Vec::new(),
            tlog: None,
            follower,
            laws,
            controllers,
            estimator,
            goal_pose_guess: None,
            vehicle_limits,
            violations: Vec::new(),
            arm_requested: [false; 3],
            offboard_requested: false,
            offboard_resend: [false; 3],
            hold_requested: [false; 3],
            hold_sent: [false; 3],
            end_reached_s: None,
            last_tick_s: None,
            cone_alarm: Persistence::default(),
            tension_alarm: Persistence::default(),
            sums: MetricSums::default(),
            view: StepView::default(),
        })
    }

    /// The mission id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The current phase.
    pub fn phase(&self) -> MissionPhase {
        self.phase
    }

    /// Records where the mission's tlog is written.
    pub fn set_tlog(&mut self, path: String) {
        self.tlog = Some(path);
    }

    /// What the last control step computed.
    pub fn view(&self) -> &StepView {
        &self.view
    }

    /// True while the executor still needs its vehicles: not in a final phase yet, or some
    /// vehicle not yet confirmed in HOLD after one.
    pub fn active(&self) -> bool {
        !self.phase.is_final() || self.hold_requested.iter().any(|&h| h)
    }

    /// The mission as the API shows it.
    pub fn status(&self) -> MissionStatus {
        MissionStatus {
            id: self.id.clone(),
            phase: self.phase,
            progress_s: self.follower.progress(),
            waypoints: self.plan.waypoints.len(),
            metrics: self.sums.metrics(self.last_tick_s),
            failsafe_reason: self.reason.clone(),
            tlog: self.tlog.clone(),
            events: self.events.clone(),
        }
    }

    fn event(&mut self, now_s: f64, text: impl Into<String>) {
        self.events.push(MissionEvent {
            t_s: now_s,
            text: text.into(),
        });
    }

    fn enter(&mut self, phase: MissionPhase, now_s: f64, why: &str) {
        if self.phase == phase {
            return;
        }
        let text = if why.is_empty() {
            format!("{:?} -> {:?}", self.phase, phase)
        } else {
            format!("{:?} -> {:?}: {why}", self.phase, phase)
        };
        self.event(now_s, text);
        if phase == MissionPhase::Following {
            self.sums.following_since_s = Some(now_s);
        }
        if self.phase == MissionPhase::Following {
            self.sums.following_until_s = Some(now_s);
        }
        self.phase = phase;
        self.phase_since_s = now_s;
    }

    /// The operator's abort: the team holds where it is.
    pub fn abort(&mut self, now_s: f64) {
        if self.phase.is_final() {
            return;
        }
        self.hold_team(
            MissionPhase::Aborted,
            "aborted by the operator".into(),
            now_s,
        );
    }

    /// Ends the mission in `phase` (completed, failsafe or aborted): every vehicle holds.
    fn hold_team(&mut self, phase: MissionPhase, reason: String, now_s: f64) {
        if phase != MissionPhase::Completed {
            self.reason = Some(reason.clone());
        }
        // Streamed setpoints freeze at the current positions (u = 0) until HOLD is confirmed.
        for c in &mut self.controllers {
            c.reset();
        }
        self.hold_requested = [true; 3];
        self.enter(phase, now_s, &reason);
    }

    /// Tells the executor how a command it asked for ended.
    pub fn on_command(
        &mut self,
        vehicle: usize,
        request: &CommandRequest,
        outcome: &CommandOutcome,
        now_s: f64,
    ) {
        let what = match request.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => "arm",
            MavCmd::MAV_CMD_DO_SET_MODE => "set mode",
            _ => "command",
        };
        self.event(
            now_s,
            format!("vehicle {}: {what} -> {outcome:?}", vehicle + 1),
        );
        if outcome.succeeded() {
            return;
        }
        if request.selects_mode(Px4Mode::Offboard)
            && matches!(outcome, CommandOutcome::TimedOut { .. })
            && self.phase == MissionPhase::EnteringOffboard
        {
            // Unacknowledged is not refused: on a lossy link the request may have arrived and
            // only the ACKs and heartbeats got lost. The heartbeat's mode decides, within
            // mission.offboard_timeout_s (team_fault); until then the request is sent again.
            self.offboard_resend[vehicle] = true;
            return;
        }
        if request.selects_mode(Px4Mode::Hold) {
            // The vehicle will not (or cannot) hold on command; it keeps getting hold setpoints
            // and its own offboard-loss failsafe covers a dead link.
            self.hold_requested[vehicle] = false;
            return;
        }
        let reason = format!(
            "vehicle {}: {what} was {}",
            vehicle + 1,
            outcome_text(outcome)
        );
        match self.phase {
            MissionPhase::Preflight => {
                self.reason = Some(reason.clone());
                self.enter(MissionPhase::Failed, now_s, &reason);
            }
            p if !p.is_final() => self.hold_team(MissionPhase::Failsafe, reason, now_s),
            _ => {}
        }
    }

    /// One control step at `now_s`.
    pub fn tick(
        &mut self,
        now_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        out: &mut Vec<Action>,
    ) {
        let nominal = 1.0 / self.config.control.rate_hz;
        let dt_s = match self.last_tick_s {
            Some(t) => (now_s - t).clamp(0.25 * nominal, 4.0 * nominal),
            None => nominal,
        };
        self.last_tick_s = Some(now_s);
        if self.phase == MissionPhase::Pending {
            self.enter(MissionPhase::Preflight, now_s, "");
        }
        self.feed_estimator(mocap);
        match self.phase {
            MissionPhase::Preflight => self.preflight(now_s, vehicles, mocap, out),
            MissionPhase::Streaming | MissionPhase::EnteringOffboard | MissionPhase::Following => {
                if let Some(why) = self.team_fault(now_s, vehicles, mocap) {
                    self.hold_team(MissionPhase::Failsafe, why, now_s);
                    self.stream_hold(dt_s, mocap, vehicles, out);
                } else {
                    self.fly(now_s, dt_s, vehicles, mocap, out);
                }
            }
            _ => self.stream_hold(dt_s, mocap, vehicles, out),
        }
        if matches!(
            self.phase,
            MissionPhase::Completed | MissionPhase::Failsafe | MissionPhase::Aborted
        ) {
            self.request_holds(vehicles, out);
        }
    }

    fn feed_estimator(&mut self, mocap: &MocapState) {
        if let Some(s) = mocap.payload() {
            self.estimator.push(s.time_us, &s.pose());
        }
    }

    fn measured(&self, mocap: &MocapState) -> Option<(Pose, [Vec3; 3], [Vec3; 3])> {
        let pose = mocap.payload()?.pose();
        let mut q = [Vec3::zeros(); 3];
        let mut v = [Vec3::zeros(); 3];
        for i in 0..3 {
            let s = mocap.robot(i)?;
            q[i] = s.position_m;
            v[i] = s.velocity_m_s;
        }
        Some((pose, q, v))
    }

    fn preflight(
        &mut self,
        now_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        out: &mut Vec<Action>,
    ) {
        let timeout = self.config.network.heartbeat_timeout_s + 2.0;
        let waited = now_s - self.phase_since_s;
        let fail = |this: &mut Self, why: String| {
            this.reason = Some(why.clone());
            this.enter(MissionPhase::Failed, now_s, &why);
        };
        for (i, v) in vehicles.iter().enumerate().take(3) {
            if v.link != LinkState::Connected {
                if waited > timeout {
                    fail(
                        self,
                        format!("vehicle {} is not connected ({:?})", i + 1, v.link),
                    );
                }
                return;
            }
        }
        if !mocap.fresh(now_s, self.config.mocap.timeout_s) {
            if waited > timeout {
                let stale = mocap.stale_bodies(now_s, self.config.mocap.timeout_s);
                fail(self, format!("no motion capture of {stale:?}"));
            }
            return;
        }
        let Some((_, q, _)) = self.measured(mocap) else {
            return;
        };
        let start = self.follower.at(0.0);
        for i in 0..3 {
            let d = (q[i] - start[i]).norm();
            if d > self.config.mission.start_tolerance_m {
                fail(
                    self,
                    format!(
                        "robot {} is {d:.2} m from the plan's first configuration \
                         (mission.start_tolerance_m = {})",
                        i + 1,
                        self.config.mission.start_tolerance_m
                    ),
                );
                return;
            }
        }
        let mut all_armed = true;
        for (i, v) in vehicles.iter().enumerate().take(3) {
            if !v.armed {
                all_armed = false;
                if !self.arm_requested[i] {
                    self.arm_requested[i] = true;
                    self.event(now_s, format!("vehicle {}: arming", i + 1));
                    out.push(Action::Command {
                        vehicle: i,
                        request: CommandRequest::arm(
                            v.system_id,
                            self.config.network.vehicles[i].component_id,
                        ),
                    });
                }
            }
        }
        if !all_armed {
            if waited > timeout + 5.0 {
                fail(self, "vehicles did not arm".into());
            }
            return;
        }
        self.follower.reset(0.0);
        self.enter(
            MissionPhase::Streaming,
            now_s,
            "all vehicles connected, armed and at the start",
        );
    }

    /// A reason for the team to hold, if any.
    fn team_fault(
        &mut self,
        now_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
    ) -> Option<String> {
        for (i, v) in vehicles.iter().enumerate().take(3) {
            if v.link != LinkState::Connected {
                return Some(format!(
                    "vehicle {} lost (nothing heard for network.heartbeat_timeout_s)",
                    i + 1
                ));
            }
            let offboard_settled = matches!(self.phase, MissionPhase::Following);
            if offboard_settled && v.mode != Some(Px4Mode::Offboard) {
                return Some(format!(
                    "vehicle {} left OFFBOARD (now {})",
                    i + 1,
                    v.mode_name
                ));
            }
        }
        if !mocap.fresh(now_s, self.config.mocap.timeout_s) {
            let stale = mocap.stale_bodies(now_s, self.config.mocap.timeout_s);
            return Some(format!("motion capture lost for {stale:?}"));
        }
        if self.phase == MissionPhase::EnteringOffboard
            && now_s - self.phase_since_s > self.config.mission.offboard_timeout_s
        {
            let missing: Vec<usize> = vehicles
                .iter()
                .enumerate()
                .take(3)
                .filter(|(_, v)| v.mode != Some(Px4Mode::Offboard))
                .map(|(i, _)| i + 1)
                .collect();
            return Some(format!(
                "vehicles {missing:?} did not enter OFFBOARD in time"
            ));
        }
        None
    }

    fn fly(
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
        let attachments = self.payload.attachments_world(&pose);
        let weight = self.payload.weight_n();
        let cone = cone_report(&attachments, &q);
        let tensions = equilibrium_tensions(&attachments, &q, &pose.position_m, weight);
        self.view.cone_margin = cone.margin.is_finite().then_some(cone.margin);
        self.view.tensions_n = Some(tensions.tensions_n);

        // The coordinated goal (Sect. 5.2). While streaming and entering OFFBOARD the goal is
        // the start configuration; progress begins once every vehicle follows.
        let following = self.phase == MissionPhase::Following;
        let target = if following {
            // q(s) is in Q_M when the payload hangs uniquely below it (direct problem) and the
            // configuration passes the planner's own checks.
            let limits = Limits {
                limits: &self.config.limits,
                workspace: &self.config.workspace,
            };
            let vehicle = &self.vehicle_limits;
            let direct = &mut self.direct;
            let guess = &mut self.goal_pose_guess;
            let violations = &mut self.violations;
            let feasible = |g: &[Vec3; 3]| {
                let rep = match guess {
                    Some(p) => direct.solve_warm(g, p),
                    None => direct.solve(g),
                };
                match rep.ok().and_then(|r| r.equilibrium) {
                    Some(eq) if eq.unique() => {
                        *guess = eq.pose;
                        check_q_m(
                            g,
                            &eq.attachments_m,
                            &eq.tensions_n,
                            &eq.cone,
                            limits,
                            vehicle,
                            violations,
                        );
                        violations.is_empty()
                    }
                    _ => false,
                }
            };
            match self.follower.update(&q, dt_s, feasible) {
                Ok(t) => Some(t),
                Err(e) => {
                    self.hold_team(
                        MissionPhase::Failsafe,
                        format!("path following failed: {e}"),
                        now_s,
                    );
                    return self.stream_hold(dt_s, mocap, vehicles, out);
                }
            }
        } else {
            None
        };
        let goals = target.map_or(self.follower.at(0.0), |t| t.goal_m);
        self.view.goals_m = Some(goals);
        let s_now = target.map_or(0.0, |t| t.s_closest);
        let desired_pose = planned_pose_at(&self.plan, s_now);
        self.view.desired_payload = Some(desired_pose.to_euler_pose());

        // Each robot's own law, then its own setpoint controller.
        let payload_state = PayloadState::new(&self.payload, &pose, self.estimator.twist_or_rest());
        let cable_forces = self.cable_feed_forward(&q, &pose, &tensions.tensions_n);
        let mut setpoints = Vec::with_capacity(3);
        for i in 0..3 {
            let input = RobotState {
                position_m: q[i],
                desired_m: goals[i],
                payload: payload_state,
            };
            let step = self.laws[i]
                .update(&input, dt_s)
                .map_err(|e| format!("robot {} law: {e}", i + 1))
                .and_then(|cmd| {
                    let state = ControllerInput {
                        position_m: q[i],
                        velocity_m_s: v[i],
                        commanded_velocity_m_s: cmd.velocity_m_s,
                        cable_force_n: cable_forces[i],
                        yaw_rad: 0.0,
                    };
                    self.controllers[i]
                        .update(&state, dt_s)
                        .map_err(|e| format!("vehicle {} setpoint: {e}", i + 1))
                });
            match step {
                Ok(sp) => setpoints.push(sp.mav),
                Err(why) => {
                    self.hold_team(MissionPhase::Failsafe, why, now_s);
                    return self.stream_hold(dt_s, mocap, vehicles, out);
                }
            }
        }
        for (vehicle, setpoint) in setpoints.into_iter().enumerate() {
            if following {
                self.sums.setpoints[vehicle] += 1;
            }
            out.push(Action::Setpoint { vehicle, setpoint });
        }

        match self.phase {
            MissionPhase::Streaming
                if now_s - self.phase_since_s >= self.config.mission.stream_before_offboard_s =>
            {
                self.request_offboard(now_s, vehicles, out);
            }
            MissionPhase::EnteringOffboard
                if vehicles
                    .iter()
                    .take(3)
                    .all(|v| v.mode == Some(Px4Mode::Offboard)) =>
            {
                self.enter(MissionPhase::Following, now_s, "every vehicle in OFFBOARD");
            }
            MissionPhase::EnteringOffboard => self.resend_offboard(vehicles, out),
            MissionPhase::Following => {
                self.record(
                    &pose,
                    &q,
                    &tensions.tensions_n,
                    cone.margin,
                    &desired_pose,
                    s_now,
                );
                self.check_limits(now_s, cone.margin, &tensions.tensions_n);
                if let Some(t) = target
                    && t.finished
                    && self.phase == MissionPhase::Following
                {
                    let end = self.follower.at(self.follower.end_s());
                    let err = (0..3).map(|i| (q[i] - end[i]).norm()).fold(0.0, f64::max);
                    let since = *self.end_reached_s.get_or_insert(now_s);
                    if err <= self.config.mission.finish_tolerance_m
                        || now_s - since >= self.config.mission.finish_timeout_s
                    {
                        self.sums.following_until_s = Some(now_s);
                        self.hold_team(
                            MissionPhase::Completed,
                            format!("end of the plan reached (largest robot error {err:.3} m)"),
                            now_s,
                        );
                    }
                }
            }
            _ => {}
        }
    }

    fn request_offboard(&mut self, now_s: f64, vehicles: &[VehicleState], out: &mut Vec<Action>) {
        if self.offboard_requested {
            return;
        }
        self.offboard_requested = true;
        for (i, v) in vehicles.iter().enumerate().take(3) {
            out.push(self.set_mode(i, v, Px4Mode::Offboard));
        }
        self.enter(
            MissionPhase::EnteringOffboard,
            now_s,
            "setpoints streaming, requesting OFFBOARD",
        );
    }

    /// Sends OFFBOARD again to the vehicles whose request went unacknowledged and that do not
    /// report OFFBOARD yet.
    fn resend_offboard(&mut self, vehicles: &[VehicleState], out: &mut Vec<Action>) {
        for (i, v) in vehicles.iter().enumerate().take(3) {
            if !std::mem::take(&mut self.offboard_resend[i]) || v.mode == Some(Px4Mode::Offboard) {
                continue;
            }
            out.push(self.set_mode(i, v, Px4Mode::Offboard));
        }
    }

    /// The command selecting `mode` on vehicle `i`.
    fn set_mode(&self, i: usize, v: &VehicleState, mode: Px4Mode) -> Action {
        Action::Command {
            vehicle: i,
            request: CommandRequest::set_mode(
                mode,
                v.system_id,
                self.config.network.vehicles[i].component_id,
            ),
        }
    }

    fn request_holds(&mut self, vehicles: &[VehicleState], out: &mut Vec<Action>) {
        for (i, v) in vehicles.iter().enumerate().take(3) {
            if !self.hold_requested[i] {
                continue;
            }
            if v.link != LinkState::Connected || v.mode == Some(Px4Mode::Hold) {
                // Holding already, or unreachable (its own offboard-loss failsafe holds it).
                self.hold_requested[i] = false;
                continue;
            }
            if !self.hold_sent[i] {
                // Sent once: the command tracker retries it.
                self.hold_sent[i] = true;
                out.push(self.set_mode(i, v, Px4Mode::Hold));
            }
        }
    }

    /// Setpoints that keep every reachable vehicle where it is (u = 0), streamed until its HOLD
    /// is confirmed.
    fn stream_hold(
        &mut self,
        dt_s: f64,
        mocap: &MocapState,
        vehicles: &[VehicleState],
        out: &mut Vec<Action>,
    ) {
        let Some((pose, q, v)) = self.measured(mocap) else {
            return;
        };
        if !self.hold_requested.iter().any(|&h| h) {
            return;
        }
        let attachments = self.payload.attachments_world(&pose);
        let statics =
            equilibrium_tensions(&attachments, &q, &pose.position_m, self.payload.weight_n());
        let cable_forces = self.cable_feed_forward(&q, &pose, &statics.tensions_n);
        for i in 0..3 {
            let reachable = vehicles
                .get(i)
                .is_some_and(|s| s.link == LinkState::Connected);
            if !self.hold_requested[i] || !reachable {
                continue;
            }
            let state = ControllerInput {
                position_m: q[i],
                velocity_m_s: v[i],
                commanded_velocity_m_s: Vec3::zeros(),
                cable_force_n: cable_forces[i],
                yaw_rad: 0.0,
            };
            if let Ok(sp) = self.controllers[i].update(&state, dt_s) {
                out.push(Action::Setpoint {
                    vehicle: i,
                    setpoint: sp.mav,
                });
            }
        }
    }

    /// The cable loads the statics predict for the robots where they are: the equilibrium of
    /// the direct problem at the measured robot configuration q (warm-started from the measured
    /// pose). It depends on q only, not on how the payload happens to swing, so it does not feed
    /// the swing back into the vehicles. Falls back to `measured_tensions_n` (the statics at the
    /// measured payload pose) when the direct problem has no unique answer.
    fn cable_feed_forward(
        &mut self,
        q: &[Vec3; 3],
        measured: &Pose,
        measured_tensions_n: &[f64; 3],
    ) -> [Vec3; 3] {
        if let Ok(rep) = self.direct.solve_warm(q, measured)
            && let Some(eq) = rep.equilibrium
            && eq.unique()
        {
            return cable_forces_on_robots_n(&eq.attachments_m, q, &eq.tensions_n);
        }
        let attachments = self.payload.attachments_world(measured);
        cable_forces_on_robots_n(&attachments, q, measured_tensions_n)
    }

    fn check_limits(&mut self, now_s: f64, margin: f64, tensions_n: &[f64; 3]) {
        let fs = &self.config.failsafe;
        let limit = self.config.limits.max_tension_n * fs.tension_factor;
        let cone_bad = !margin.is_finite() || margin < fs.min_cone_margin;
        let max_t = tensions_n.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let tension_bad = !max_t.is_finite() || max_t > limit;
        let (persist, min_margin) = (fs.persistence_s, fs.min_cone_margin);
        if self.cone_alarm.update(cone_bad, now_s, persist) {
            self.hold_team(
                MissionPhase::Failsafe,
                format!(
                    "measured cone margin {margin:.3} below failsafe.min_cone_margin {min_margin}"
                ),
                now_s,
            );
        } else if self.tension_alarm.update(tension_bad, now_s, persist) {
            self.hold_team(
                MissionPhase::Failsafe,
                format!("estimated tension {max_t:.2} N above {limit:.2} N"),
                now_s,
            );
        }
    }

    fn record(
        &mut self,
        pose: &Pose,
        q: &[Vec3; 3],
        tensions_n: &[f64; 3],
        margin: f64,
        desired: &Pose,
        s: f64,
    ) {
        let want = self.follower.at(s);
        let robot_sq = (0..3).map(|i| (q[i] - want[i]).norm_squared()).sum::<f64>() / 3.0;
        let sums = &mut self.sums;
        sums.robot_sq += robot_sq;
        sums.com_sq += (pose.position_m - desired.position_m).norm_squared();
        let angle_deg =
            rotation_angle_between(&pose.world_from_body, &desired.world_from_body).to_degrees();
        sums.angle_sq_deg += angle_deg * angle_deg;
        sums.samples += 1;
        if margin.is_finite() {
            sums.min_cone_margin = Some(sums.min_cone_margin.map_or(margin, |m| m.min(margin)));
        }
        for &t in tensions_n {
            if t.is_finite() {
                sums.max_tension_n = sums.max_tension_n.max(t);
            }
        }
    }
}

/// The plan's payload pose at progress `s` in [0, n-1]: positions interpolated linearly,
/// attitudes by slerp between neighbouring waypoints.
pub fn planned_pose_at(plan: &Plan, s: f64) -> Pose {
    let n = plan.waypoints.len();
    let s = if s.is_finite() {
        s.clamp(0.0, (n - 1) as f64)
    } else {
        0.0
    };
    let k = (s.floor() as usize).min(n - 1);
    let a = plan.waypoints[k].pose.to_pose();
    if k + 1 >= n {
        return a;
    }
    let b = plan.waypoints[k + 1].pose.to_pose();
    let t = s - k as f64;
    let qa = UnitQuaternion::from_rotation_matrix(&a.world_from_body);
    let qb = UnitQuaternion::from_rotation_matrix(&b.world_from_body);
    let q = qa.try_slerp(&qb, t, 1e-9).unwrap_or(qa);
    Pose {
        position_m: a.position_m + (b.position_m - a.position_m) * t,
        world_from_body: q.to_rotation_matrix(),
    }
}

fn outcome_text(o: &CommandOutcome) -> String {
    match o {
        CommandOutcome::Accepted => "accepted".into(),
        CommandOutcome::ConfirmedByHeartbeat => "confirmed by the heartbeat".into(),
        CommandOutcome::Denied { name, .. } => format!("denied ({name})"),
        CommandOutcome::TimedOut { attempts } => {
            format!("not acknowledged after {attempts} attempts")
        }
    }
}
