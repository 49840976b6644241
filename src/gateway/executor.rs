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
//! OFFBOARD, stale motion capture, or for `failsafe.persistence_s`: the cone margin of the
//! measured robots' equilibrium (the direct problem at the measured robot positions:
//! Proposition 1 is about equilibria, not about the swinging payload) below its threshold, a
//! cable estimated slack (geometrically, from the measured robots and payload), or an estimated
//! tension above its threshold, makes the whole team hold where it is (one robot flying off
//! would drag the payload), and so does an abort.
//!
//! References (what the metrics compare with): the payload's reference at progress s* is the
//! equilibrium of the planned configuration q(s*) (the direct problem, not a slerp between
//! waypoints); the robots' error is cross-track (from q(s*), the closest point) and
//! along-track (the lag of q(s*) behind the time-indexed reference q(s_ref(t)), s_ref advancing
//! at the path speed from the start of following). The instantaneous pose stays in telemetry.
//!
//! The executor owns no I/O and no clock: the gateway calls [`MissionExecutor::tick`] with the
//! time, the registry and the motion capture, sends the [`Action`]s it returns and reports
//! command outcomes back with [`MissionExecutor::on_command`].

use crate::config::{Config, MissionStart};
use crate::control::{
    LawSettings, MavAttitudeSetpoint, PathFollower, PathTarget, PayloadState, RobotLaw, RobotState,
    VehicleController, VehicleState as ControllerInput, VelocityEstimator,
    pid::cable_forces_on_robots_n,
};
use crate::frames::euler_from_rotation;
use crate::gateway::commands::{CommandKind, CommandOutcome, CommandRequest};
use crate::gateway::mission::{
    MissionError, MissionEvent, MissionMetrics, MissionPhase, MissionStatus,
};
use crate::gateway::mocap::MocapState;
use crate::gateway::outcome::{
    EventKind, FailsafeReason, HoldReason, PreflightFailure, VehicleCommand, finite,
};
use crate::gateway::registry::{LinkState, VehicleState};
use crate::gateway::track::{StepSample, TrackErrors};
use crate::link::px4::Px4Mode;
use crate::mechanics::cone::cone_report;
use crate::mechanics::feasibility::{Limits, VehicleLimits, check_q_m};
use crate::mechanics::statics::equilibrium_tensions;
use crate::mechanics::{
    DirectSolver, Equilibrium, EulerPose, Payload, Pose, Tensions, Vec3, Violation,
};
use crate::planning::Plan;
use nalgebra::UnitQuaternion;
use serde::Serialize;
use std::sync::Arc;

mod ground;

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

/// What the executor shows of its last control step (for telemetry and the report).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepView {
    /// When the last control step ran (s on the gateway clock).
    pub time_s: Option<f64>,
    /// Robot goals of the last step (m).
    pub goals_m: Option<[Vec3; 3]>,
    /// Progress s*: the closest point of the planned path to the measured configuration.
    pub progress_s: Option<f64>,
    /// The time-indexed reference's parameter s_ref (advances at the path speed).
    pub reference_s: Option<f64>,
    /// The time-indexed reference configuration q(s_ref) (m).
    pub robot_references_m: Option<[Vec3; 3]>,
    /// Each robot's cross-track error |q_i - q_i(s*)| (m), while following.
    pub robot_cross_track_m: Option<[f64; 3]>,
    /// Each robot's along-track lag |q_i(s_ref) - q_i(s*)| (m), while following.
    pub robot_along_track_m: Option<[f64; 3]>,
    /// The payload's reference at s*: the equilibrium of q(s*).
    pub desired_payload: Option<EulerPose>,
    /// How the reference was obtained.
    pub reference_kind: Option<ReferenceKind>,
    /// Tensions the statics predict at the measured configuration (N).
    pub tensions_n: Option<[f64; 3]>,
    /// Cone margin of the measured robots about the measured (instantaneous, swinging) pose.
    pub cone_margin: Option<f64>,
    /// The equilibrium of the measured robot positions (the direct problem).
    pub equilibrium: Option<EquilibriumView>,
    /// The whole step, as telemetry and the mission's track show it.
    pub step: Option<StepSample>,
}

/// How the payload's reference at the current progress was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceKind {
    /// The unique equilibrium of the planned configuration q(s) (the direct problem).
    Equilibrium,
    /// q(s) has no unique equilibrium: the neighbouring waypoints' poses, interpolated.
    Interpolated,
}

/// The equilibrium of the measured robot positions, as the failsafe judges it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquilibriumView {
    /// The payload pose at the equilibrium; `None` when the relaxation was not rigid.
    pub pose: Option<Pose>,
    /// The nine cone coordinates eta_ij of the robots about it.
    pub eta: [[f64; 3]; 3],
    /// min_ij eta_ij when the equilibrium is rigid; NaN otherwise.
    pub margin: f64,
    /// Cable tensions at the equilibrium (N).
    pub tensions_n: [f64; 3],
}

impl EquilibriumView {
    fn of(eq: &Equilibrium) -> EquilibriumView {
        EquilibriumView {
            pose: eq.pose.filter(|_| eq.rigid()),
            eta: eq.cone.eta,
            margin: rigid_margin(Some(eq)),
            tensions_n: eq.tensions_n,
        }
    }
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

/// Where one vehicle's HOLD stands once the team was told to hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum HoldState {
    /// Nothing to do: no hold asked yet, or done (confirmed, unreachable or refused).
    #[default]
    Idle,
    /// The team holds; the command is not sent yet.
    Wanted,
    /// The command is out; the command tracker retries it until its ACK (confirmed by a
    /// heartbeat in HOLD alone, it is sent again: see `on_command`).
    Sent,
    /// The vehicle accepted it; a heartbeat in HOLD confirms it.
    Accepted,
    /// The vehicle refused HOLD (or never answered): the gateway holds it itself, streaming
    /// hold setpoints in OFFBOARD for as long as it is reachable, and the mission stays with
    /// its vehicles (PX4 >= 1.14 refuses HOLD without a global position, indoors without an
    /// EKF origin; a refused vehicle left alone would fall into its own offboard-loss action
    /// while tied to the payload).
    Refused,
}

impl HoldState {
    /// Still needs the executor: hold setpoints streamed, the command followed up.
    fn pending(self) -> bool {
        self != HoldState::Idle
    }

    /// The next state once vehicle `v` is seen: unreachable or confirmed ends it. A heartbeat
    /// in HOLD counts only after the vehicle accepted the command: a vehicle in HOLD by its own
    /// offboard-loss fallback goes back to OFFBOARD when the signal returns (PX4's mode fallback
    /// clears with its condition), so only the commanded HOLD holds it.
    fn seen(self, v: &VehicleState) -> HoldState {
        match self {
            HoldState::Idle => HoldState::Idle,
            _ if v.link != LinkState::Connected => HoldState::Idle,
            HoldState::Accepted if v.mode == Some(Px4Mode::Hold) => HoldState::Idle,
            s => s,
        }
    }

    /// The next state once the HOLD command ended with `outcome`.
    fn answered(self, outcome: &CommandOutcome) -> HoldState {
        match (outcome, self) {
            (CommandOutcome::Accepted, HoldState::Sent) => HoldState::Accepted,
            // A heartbeat in HOLD without the ACK cannot tell the commanded HOLD from PX4's
            // own offboard-loss fallback (which clears with the signal): ask again.
            (CommandOutcome::ConfirmedByHeartbeat, HoldState::Sent) => HoldState::Wanted,
            (CommandOutcome::Accepted | CommandOutcome::ConfirmedByHeartbeat, other) => other,
            // The vehicle will not (or cannot) hold on command: the gateway holds it.
            (_, HoldState::Idle) => HoldState::Idle,
            _ => HoldState::Refused,
        }
    }
}

#[derive(Debug, Clone, Default)]
struct MetricSums {
    robot_sq: f64,
    along_sq: f64,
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
            robot_along_track_rms_m: (self.along_sq / n).sqrt(),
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

/// What a mission flies: a plan, or (a recovery) the team as it was found.
#[derive(Debug, Clone)]
enum Route {
    /// The plan of `POST /api/v1/missions`.
    Plan(Arc<Plan>),
    /// A recovery ([`MissionExecutor::adopt`]): no plan; the team as found, its payload's pose
    /// then.
    Adopted {
        /// The payload's pose when the team was adopted.
        payload: Pose,
    },
}

impl Route {
    /// The plan, if the mission has one.
    fn plan(&self) -> Option<&Plan> {
        match self {
            Route::Plan(p) => Some(p),
            Route::Adopted { .. } => None,
        }
    }

    /// Planned poses (0 without a plan).
    fn waypoints(&self) -> usize {
        self.plan().map_or(0, |p| p.waypoints.len())
    }

    /// The payload's planned pose at progress `s` (see [`planned_pose_at`]); the pose as found
    /// without a plan.
    fn pose_at(&self, s: f64) -> Pose {
        match self {
            Route::Plan(p) => planned_pose_at(p, s),
            Route::Adopted { payload } => *payload,
        }
    }
}

/// Flies one plan, or lands a team found airborne (a recovery). See the module
/// documentation.
#[derive(Debug)]
pub struct MissionExecutor {
    id: String,
    config: Arc<Config>,
    route: Route,
    payload: Payload,
    phase: MissionPhase,
    phase_since_s: f64,
    reason: Option<HoldReason>,
    events: Vec<MissionEvent>,
    tlog: Option<String>,
    follower: PathFollower,
    laws: Vec<RobotLaw>,
    controllers: Vec<VehicleController>,
    headings_rad: [f64; 3],
    estimator: VelocityEstimator,
    direct: DirectSolver,
    goal_pose_guess: Option<Pose>,
    reference_guess: Option<Pose>,
    equilibrium_guess: Option<Pose>,
    s_ref: f64,
    vehicle_limits: VehicleLimits,
    violations: Vec<Violation>,
    arm_requested: [bool; 3],
    offboard_requested: bool,
    offboard_resend: [bool; 3],
    holds: [HoldState; 3],
    /// The operator's emergency stop was sent: nothing is streamed or commanded any more.
    terminated: bool,
    end_reached_s: Option<f64>,
    last_tick_s: Option<f64>,
    cone_alarm: Persistence,
    slack_alarm: Persistence,
    tension_alarm: Persistence,
    sums: MetricSums,
    view: StepView,
    /// A mission from the ground (`mission.start = "ground"`); `None`: the hover start.
    ground: Option<ground::GroundState>,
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
        let mut follower = PathFollower::from_config(waypoints, &config.control)
            .and_then(|f| {
                f.with_trajectory_s(plan.waypoints.iter().map(|w| w.trajectory_s).collect())
            })
            .map_err(bad)?;
        // The trajectory's own timing, where it has one.
        if let Some(speeds) = plan.segment_speeds_wp_s(config.control.path_speed_wp_s) {
            follower = follower.with_segment_speeds(speeds).map_err(bad)?;
        }
        MissionExecutor::build(id, Route::Plan(plan), follower, config)
    }

    /// The executor of mission `id` flying `route` with `follower` (its path), before its
    /// first tick.
    fn build(
        id: String,
        route: Route,
        follower: PathFollower,
        config: Arc<Config>,
    ) -> Result<MissionExecutor, MissionError> {
        let bad = |e: crate::control::ControlError| MissionError::BadPlan(e.to_string());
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
        let ground = match config.mission.start {
            MissionStart::Ground => Some(ground::GroundState::new(&config)?),
            MissionStart::Hover => None,
        };
        Ok(MissionExecutor {
            ground,
            id,
            direct: DirectSolver::new(&payload),
            payload,
            config,
            route,
            phase: MissionPhase::Pending,
            phase_since_s: 0.0,
            reason: None,
            events: Vec::new(),
            tlog: None,
            follower,
            laws,
            controllers,
            headings_rad: [0.0; 3],
            estimator,
            goal_pose_guess: None,
            reference_guess: None,
            equilibrium_guess: None,
            s_ref: 0.0,
            vehicle_limits,
            violations: Vec::new(),
            arm_requested: [false; 3],
            offboard_requested: false,
            offboard_resend: [false; 3],
            holds: [HoldState::Idle; 3],
            terminated: false,
            end_reached_s: None,
            last_tick_s: None,
            cone_alarm: Persistence::default(),
            slack_alarm: Persistence::default(),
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
        !self.phase.is_final() || self.holds.iter().any(|h| h.pending())
    }

    /// The mission as the API shows it (`tlog_write_errors` is the station's to fill in: the
    /// station writes the tlog).
    pub fn status(&self) -> MissionStatus {
        MissionStatus {
            id: self.id.clone(),
            phase: self.phase,
            progress_s: self.follower.progress(),
            waypoints: self.route.waypoints(),
            metrics: self.sums.metrics(self.last_tick_s),
            hold_reason: self.reason.clone(),
            tlog: self.tlog.clone(),
            tlog_write_errors: 0,
            events: self.events.clone(),
        }
    }

    fn event(&mut self, now_s: f64, event: EventKind) {
        self.events.push(MissionEvent { t_s: now_s, event });
    }

    /// Enters `phase` (once), logging the change and its reason.
    fn enter(&mut self, phase: MissionPhase, now_s: f64, reason: Option<HoldReason>) {
        if self.phase == phase {
            return;
        }
        self.event(
            now_s,
            EventKind::PhaseChanged {
                from: self.phase,
                to: phase,
                reason,
            },
        );
        if phase == MissionPhase::Following {
            self.sums.following_since_s = Some(now_s);
            self.s_ref = 0.0;
        }
        if self.phase == MissionPhase::Following {
            self.sums.following_until_s = Some(now_s);
        }
        self.phase = phase;
        self.phase_since_s = now_s;
    }

    /// The operator's abort: the team holds where it is.
    pub fn abort(&mut self, now_s: f64) {
        if self.phase.is_final() || (self.starts_on_ground() && self.ground_abort(now_s)) {
            return;
        }
        self.hold_team(MissionPhase::Aborted, Some(HoldReason::Aborted), now_s);
    }

    /// The operator's emergency stop (flight termination, which the station sends): the
    /// mission ends `aborted` for [`HoldReason::Terminated`] unless it had ended already, and
    /// from now on the executor streams and commands nothing (a HOLD or a setpoint after
    /// termination would only contradict it).
    pub fn terminate(&mut self, now_s: f64) {
        self.terminated = true;
        self.holds = [HoldState::Idle; 3];
        if !self.phase.is_final() {
            self.reason = Some(HoldReason::Terminated);
            self.enter(MissionPhase::Aborted, now_s, Some(HoldReason::Terminated));
        }
    }

    /// The team failsafe: every vehicle holds, for `reason`.
    fn failsafe(&mut self, reason: FailsafeReason, now_s: f64) {
        let reason = match self.starts_on_ground() {
            true => match self.ground_failsafe(reason, now_s) {
                Some(r) => r,
                None => return,
            },
            false => reason,
        };
        self.hold_team(
            MissionPhase::Failsafe,
            Some(HoldReason::Failsafe(reason)),
            now_s,
        );
    }

    /// Preflight failed for `reason`: nothing was flown.
    fn fail_preflight(&mut self, reason: PreflightFailure, now_s: f64) {
        let reason = HoldReason::Preflight(reason);
        self.reason = Some(reason.clone());
        self.enter(MissionPhase::Failed, now_s, Some(reason));
    }

    /// Ends the mission in `phase` (completed, failsafe or aborted): every vehicle holds.
    fn hold_team(&mut self, phase: MissionPhase, reason: Option<HoldReason>, now_s: f64) {
        self.reason.clone_from(&reason);
        // Streamed setpoints freeze at the current positions (u = 0) until HOLD is confirmed.
        for c in &mut self.controllers {
            c.reset();
        }
        self.holds = [HoldState::Wanted; 3];
        self.enter(phase, now_s, reason);
    }

    /// Tells the executor how a command it asked for ended.
    pub fn on_command(
        &mut self,
        vehicle: usize,
        request: &CommandRequest,
        outcome: &CommandOutcome,
        now_s: f64,
    ) {
        let report = VehicleCommand {
            vehicle,
            command: CommandKind::of(request),
            outcome: *outcome,
        };
        self.event(now_s, EventKind::Command(report));
        let holding = request.selects_mode(Px4Mode::Hold);
        if holding && let Some(h) = self.holds.get_mut(vehicle) {
            *h = h.answered(outcome);
        }
        // A disarm refused on the floor is asked again by the disarm stage.
        let disarming = report.command == CommandKind::Disarm;
        if outcome.succeeded() || holding || disarming {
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
        match self.phase {
            MissionPhase::Preflight => {
                self.fail_preflight(PreflightFailure::Command(report), now_s)
            }
            p if !p.is_final() => self.failsafe(FailsafeReason::Command(report), now_s),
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
        let dt_s = tick_dt_s(self.last_tick_s, now_s, 1.0 / self.config.control.rate_hz);
        self.last_tick_s = Some(now_s);
        if self.terminated {
            return;
        }
        if self.phase == MissionPhase::Pending {
            self.enter(MissionPhase::Preflight, now_s, None);
        }
        self.feed_estimator(mocap);
        if self.starts_on_ground() {
            self.ground_tick(now_s, dt_s, vehicles, mocap, out);
        } else {
            self.hover_tick(now_s, dt_s, vehicles, mocap, out);
        }
        if matches!(
            self.phase,
            MissionPhase::Completed | MissionPhase::Failsafe | MissionPhase::Aborted
        ) {
            self.request_holds(vehicles, out);
        }
    }

    /// One control step of the hover start.
    fn hover_tick(
        &mut self,
        now_s: f64,
        dt_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        out: &mut Vec<Action>,
    ) {
        match self.phase {
            MissionPhase::Preflight => self.preflight(now_s, vehicles, mocap, out),
            MissionPhase::Streaming | MissionPhase::EnteringOffboard | MissionPhase::Following => {
                if let Some(why) = self.team_fault(now_s, vehicles, mocap) {
                    self.failsafe(why, now_s);
                    self.stream_hold(dt_s, mocap, vehicles, out);
                } else {
                    self.fly(now_s, dt_s, vehicles, mocap, out);
                }
            }
            _ => self.stream_hold(dt_s, mocap, vehicles, out),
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

    /// Preflight, one step: links, motion capture, the start configuration, arming; then
    /// streaming.
    fn preflight(
        &mut self,
        now_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        out: &mut Vec<Action>,
    ) {
        let timeout_s = self.config.network.heartbeat_timeout_s + 2.0;
        let timed_out = now_s - self.phase_since_s > timeout_s;
        let ready = self
            .team_connected(vehicles, mocap, now_s, timed_out)
            .and_then(|()| self.team_at_start(mocap))
            .and_then(|()| self.team_armed(vehicles, now_s, timeout_s + 5.0, out));
        match ready {
            Ok(true) => {
                self.follower.reset(0.0);
                // Each vehicle keeps the heading it has now: a world yaw, which the vehicle
                // knows as NED heading pi/2 - yaw from the ODOMETRY it is sent (README,
                // "Frames and heading"), so no vehicle turns when the setpoints start.
                self.headings_rad = [0, 1, 2].map(|i| {
                    mocap
                        .robot(i)
                        .map_or(0.0, |s| euler_from_rotation(&s.world_from_body).2)
                });
                self.enter(MissionPhase::Streaming, now_s, None);
            }
            Ok(false) => {}
            Err(Some(failure)) => self.fail_preflight(failure, now_s),
            // Not ready yet, and not given up on.
            Err(None) => {}
        }
    }

    /// Every vehicle connected and every body seen by motion capture. `Err(None)`: not yet;
    /// `Err(Some)`: not within the preflight timeout.
    fn team_connected(
        &self,
        vehicles: &[VehicleState],
        mocap: &MocapState,
        now_s: f64,
        timed_out: bool,
    ) -> Result<(), Option<PreflightFailure>> {
        let give_up = |failure| Err(timed_out.then_some(failure));
        if let Some((vehicle, v)) = vehicles
            .iter()
            .enumerate()
            .take(3)
            .find(|(_, v)| v.link != LinkState::Connected)
        {
            return give_up(PreflightFailure::NotConnected {
                vehicle,
                link: v.link,
            });
        }
        let timeout = self.config.mocap.timeout_s;
        if !mocap.fresh(now_s, timeout) {
            return give_up(PreflightFailure::NoMotionCapture {
                bodies: mocap.stale_bodies(now_s, timeout),
                never_seen: mocap
                    .never_seen()
                    .into_iter()
                    .map(|b| mocap.name_of(b).to_string())
                    .collect(),
            });
        }
        Ok(())
    }

    /// Every robot within `mission.start_tolerance_m` of the plan's first configuration.
    fn team_at_start(&self, mocap: &MocapState) -> Result<(), Option<PreflightFailure>> {
        let Some((_, q, _)) = self.measured(mocap) else {
            return Err(None);
        };
        let start = self.follower.at(0.0);
        let tolerance_m = self.config.mission.start_tolerance_m;
        for (robot, (at, want)) in q.iter().zip(&start).enumerate() {
            let distance_m = (at - want).norm();
            if distance_m > tolerance_m {
                return Err(Some(PreflightFailure::AwayFromStart {
                    robot,
                    distance_m,
                    tolerance_m,
                }));
            }
        }
        Ok(())
    }

    /// Asks every vehicle not armed to arm (once); `Ok(true)` when all are armed, an error when
    /// some are not after `give_up_s` of preflight.
    fn team_armed(
        &mut self,
        vehicles: &[VehicleState],
        now_s: f64,
        give_up_s: f64,
        out: &mut Vec<Action>,
    ) -> Result<bool, Option<PreflightFailure>> {
        let unarmed: Vec<usize> = vehicles
            .iter()
            .enumerate()
            .take(3)
            .filter(|(_, v)| !v.armed)
            .map(|(i, _)| i)
            .collect();
        for &i in &unarmed {
            if !self.arm_requested[i] {
                self.arm_requested[i] = true;
                self.event(now_s, EventKind::Arming { vehicle: i });
                out.push(Action::Command {
                    vehicle: i,
                    request: CommandRequest::arm(
                        vehicles[i].system_id,
                        self.config.network.vehicles[i].component_id,
                    ),
                });
            }
        }
        if unarmed.is_empty() {
            Ok(true)
        } else if now_s - self.phase_since_s > give_up_s {
            Err(Some(PreflightFailure::NotArmed { vehicles: unarmed }))
        } else {
            Ok(false)
        }
    }

    /// A reason for the team to hold, if any.
    fn team_fault(
        &mut self,
        now_s: f64,
        vehicles: &[VehicleState],
        mocap: &MocapState,
    ) -> Option<FailsafeReason> {
        for (vehicle, v) in vehicles.iter().enumerate().take(3) {
            if v.link != LinkState::Connected {
                return Some(FailsafeReason::VehicleLost { vehicle });
            }
            let offboard_settled = matches!(self.phase, MissionPhase::Following);
            if offboard_settled && v.mode != Some(Px4Mode::Offboard) {
                return Some(FailsafeReason::LeftOffboard {
                    vehicle,
                    mode: v.mode,
                });
            }
        }
        if !mocap.fresh(now_s, self.config.mocap.timeout_s) {
            let bodies = mocap.stale_bodies(now_s, self.config.mocap.timeout_s);
            return Some(FailsafeReason::MotionCaptureLost { bodies });
        }
        if self.phase == MissionPhase::EnteringOffboard
            && now_s - self.phase_since_s > self.config.mission.offboard_timeout_s
        {
            let vehicles: Vec<usize> = vehicles
                .iter()
                .enumerate()
                .take(3)
                .filter(|(_, v)| v.mode != Some(Px4Mode::Offboard))
                .map(|(i, _)| i)
                .collect();
            return Some(FailsafeReason::OffboardTimeout { vehicles });
        }
        None
    }

    /// One control step while streaming, entering OFFBOARD or following: the measured
    /// configuration, the coordinated goal, each robot's law and setpoint, then the phase's
    /// next step. A step that fails holds the team.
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
        let phase = self.phase;
        let attachments = self.payload.attachments_world(&pose);
        let cone = cone_report(&attachments, &q);
        let tensions =
            equilibrium_tensions(&attachments, &q, &pose.position_m, self.payload.weight_n());
        let equilibrium = self.measured_equilibrium(&q, &pose);
        self.view.time_s = Some(now_s);
        self.view.cone_margin = cone.margin.is_finite().then_some(cone.margin);
        self.view.tensions_n = Some(tensions.tensions_n);
        self.view.equilibrium = equilibrium.map(|eq| EquilibriumView::of(&eq));

        // The coordinated goal (Sect. 5.2). While streaming and entering OFFBOARD the goal is
        // the start configuration; progress begins once every vehicle follows.
        let following = self.phase == MissionPhase::Following;
        let target = match self.phase {
            MissionPhase::Following => match self.follow(&q, dt_s) {
                Ok(t) => Some(t),
                Err(why) => return self.fail_step(why, now_s, dt_s, mocap, vehicles, out),
            },
            _ => None,
        };
        let goals = target.map_or(self.follower.at(0.0), |t| t.goal_m);
        self.view.goals_m = Some(goals);
        let s_now = target.map_or(0.0, |t| t.s_closest);
        self.view.progress_s = Some(s_now);
        let (desired, kind) = self.reference_at(s_now);
        self.view.desired_payload = Some(desired.to_euler_pose());
        self.view.reference_kind = Some(kind);
        if following {
            self.s_ref =
                (self.s_ref + self.follower.speed_at(self.s_ref) * dt_s).min(self.follower.end_s());
        }
        let reference = self.follower.at(self.s_ref);
        self.view.reference_s = Some(self.s_ref);
        self.view.robot_references_m = Some(reference);

        let feed_forward = self.cable_feed_forward(&q, &pose, equilibrium.as_ref(), &tensions);
        let setpoints = match self.team_setpoints(&pose, &q, &v, &goals, &feed_forward, dt_s) {
            Ok(sp) => sp,
            Err(why) => return self.fail_step(why, now_s, dt_s, mocap, vehicles, out),
        };
        for (vehicle, setpoint) in setpoints.into_iter().enumerate() {
            if following {
                self.sums.setpoints[vehicle] += 1;
            }
            out.push(Action::Setpoint { vehicle, setpoint });
        }

        let mut errors = None;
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
                self.enter(MissionPhase::Following, now_s, None);
            }
            MissionPhase::EnteringOffboard => self.resend_offboard(vehicles, out),
            MissionPhase::Following => {
                let margin = rigid_margin(equilibrium.as_ref());
                let e = self.track_errors(&pose, &q, &desired, s_now);
                self.record(&e, &tensions.tensions_n, margin);
                errors = Some(e);
                let slack = self.slack_cable(&attachments, &q);
                self.check_limits(now_s, margin, slack, &tensions.tensions_n);
                if let Some(t) = target
                    && t.finished
                {
                    self.finish_at_end(now_s, &q);
                }
            }
            _ => {}
        }
        self.view.step = Some(self.step_sample(now_s, phase, &pose, &q, errors));
    }

    /// A control step failed for `why`: the team failsafe, and hold setpoints right away.
    fn fail_step(
        &mut self,
        why: FailsafeReason,
        now_s: f64,
        dt_s: f64,
        mocap: &MocapState,
        vehicles: &[VehicleState],
        out: &mut Vec<Action>,
    ) {
        self.failsafe(why, now_s);
        self.stream_hold(dt_s, mocap, vehicles, out);
    }

    /// The path follower's step from the measured configuration `q`: the goal q(s* + ds), swept
    /// past goals outside Q_M (the direct problem must have a unique answer there and the
    /// configuration pass the planner's own checks).
    fn follow(&mut self, q: &[Vec3; 3], dt_s: f64) -> Result<PathTarget, FailsafeReason> {
        let limits = Limits {
            limits: &self.config.limits,
            workspace: &self.config.workspace,
        };
        let vehicle = &self.vehicle_limits;
        let direct = &mut self.direct;
        let guess = &mut self.goal_pose_guess;
        let violations = &mut self.violations;
        let feasible = |g: &[Vec3; 3]| match unique_equilibrium(direct, g, guess.as_ref()) {
            Some(eq) => {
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
            None => false,
        };
        self.follower
            .update(q, dt_s, feasible)
            .map_err(|e| FailsafeReason::PathFollowing {
                error: e.to_string(),
            })
    }

    /// The payload's reference at progress `s`: the equilibrium of the planned configuration
    /// q(s) (the direct problem, warm-started from the previous step's reference). Where q(s)
    /// has no unique equilibrium (a stretch of the straight-line path outside Q_M), the poses
    /// of the neighbouring waypoints interpolated instead, and the kind says so.
    fn reference_at(&mut self, s: f64) -> (Pose, ReferenceKind) {
        let q_s = self.follower.at(s);
        let guess = self
            .reference_guess
            .unwrap_or_else(|| self.route.pose_at(s));
        match unique_equilibrium(&mut self.direct, &q_s, Some(&guess)).and_then(|eq| eq.pose) {
            Some(pose) => {
                self.reference_guess = Some(pose);
                (pose, ReferenceKind::Equilibrium)
            }
            None => (self.route.pose_at(s), ReferenceKind::Interpolated),
        }
    }

    /// The equilibrium of the measured robot positions (the direct problem, warm-started from
    /// the previous step's, else from the measured pose): what the payload would settle to if
    /// the robots stopped here. `None` when the solver found no equilibrium at all.
    fn measured_equilibrium(&mut self, q: &[Vec3; 3], measured: &Pose) -> Option<Equilibrium> {
        let guess = self.equilibrium_guess.unwrap_or(*measured);
        let eq = self
            .direct
            .solve_warm(q, &guess)
            .ok()
            .and_then(|r| r.equilibrium)?;
        if eq.rigid() {
            self.equilibrium_guess = eq.pose;
        }
        Some(eq)
    }

    /// Each robot's own law (eq. 15, fed only its own position and goal and the payload's pose
    /// and velocity), then its own setpoint controller with the cable-load feed-forward
    /// `cable_forces`. An error names the robot.
    fn team_setpoints(
        &mut self,
        pose: &Pose,
        q: &[Vec3; 3],
        v: &[Vec3; 3],
        goals: &[Vec3; 3],
        cable_forces: &[Vec3; 3],
        dt_s: f64,
    ) -> Result<Vec<MavAttitudeSetpoint>, FailsafeReason> {
        let payload = PayloadState::new(&self.payload, pose, self.estimator.twist_or_rest());
        (0..3)
            .map(|i| {
                let input = RobotState {
                    position_m: q[i],
                    desired_m: goals[i],
                    payload,
                };
                let cmd =
                    self.laws[i]
                        .update(&input, dt_s)
                        .map_err(|e| FailsafeReason::RobotLaw {
                            robot: i,
                            error: e.to_string(),
                        })?;
                let state = ControllerInput {
                    position_m: q[i],
                    velocity_m_s: v[i],
                    commanded_velocity_m_s: cmd.velocity_m_s,
                    cable_force_n: cable_forces[i],
                    yaw_rad: self.headings_rad[i],
                };
                let sp = self.controllers[i].update(&state, dt_s).map_err(|e| {
                    FailsafeReason::Setpoint {
                        vehicle: i,
                        error: e.to_string(),
                    }
                })?;
                Ok(sp.mav)
            })
            .collect()
    }

    /// At the end of the plan: completes once every robot is within
    /// `mission.finish_tolerance_m` of its final position or `mission.finish_timeout_s` after
    /// the end was first reached.
    fn finish_at_end(&mut self, now_s: f64, q: &[Vec3; 3]) {
        if self.phase != MissionPhase::Following {
            return;
        }
        let end = self.follower.at(self.follower.end_s());
        let err = (0..3).map(|i| (q[i] - end[i]).norm()).fold(0.0, f64::max);
        let since = *self.end_reached_s.get_or_insert(now_s);
        let within = err <= self.config.mission.finish_tolerance_m;
        if within || now_s - since >= self.config.mission.finish_timeout_s {
            self.sums.following_until_s = Some(now_s);
            self.event(
                now_s,
                EventKind::EndReached {
                    largest_error_m: err,
                    timed_out: !within,
                },
            );
            if self.starts_on_ground() {
                self.ground_finish_following(now_s);
            } else {
                self.hold_team(MissionPhase::Completed, None, now_s);
            }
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
        self.enter(MissionPhase::EnteringOffboard, now_s, None);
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
            // Unreachable (its own offboard-loss failsafe holds it) or confirmed: done. A
            // vehicle already in HOLD still gets the command, so that HOLD is what it intends.
            self.holds[i] = self.holds[i].seen(v);
            if self.holds[i] == HoldState::Wanted {
                // Sent once: the command tracker retries it.
                self.holds[i] = HoldState::Sent;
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
        if !self.holds.iter().any(|h| h.pending()) {
            return;
        }
        let attachments = self.payload.attachments_world(&pose);
        let statics =
            equilibrium_tensions(&attachments, &q, &pose.position_m, self.payload.weight_n());
        let equilibrium = self.measured_equilibrium(&q, &pose);
        let cable_forces = self.cable_feed_forward(&q, &pose, equilibrium.as_ref(), &statics);
        for i in 0..3 {
            // Only a vehicle heard in OFFBOARD gets hold setpoints: one that fell back to HOLD on
            // its own would return to OFFBOARD with the signal.
            let flying_offboard = vehicles.get(i).is_some_and(|s| {
                s.link == LinkState::Connected && s.mode == Some(Px4Mode::Offboard)
            });
            if !self.holds[i].pending() || !flying_offboard {
                continue;
            }
            let state = ControllerInput {
                position_m: q[i],
                velocity_m_s: v[i],
                commanded_velocity_m_s: Vec3::zeros(),
                cable_force_n: cable_forces[i],
                yaw_rad: self.headings_rad[i],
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
    /// the direct problem at the measured robot configuration q (`equilibrium`). It depends on
    /// q only, not on how the payload happens to swing, so it does not feed the swing back into
    /// the vehicles. Falls back to the statics at the measured payload pose when the direct
    /// problem has no unique answer.
    fn cable_feed_forward(
        &self,
        q: &[Vec3; 3],
        measured: &Pose,
        equilibrium: Option<&Equilibrium>,
        measured_tensions: &Tensions,
    ) -> [Vec3; 3] {
        if let Some(eq) = equilibrium.filter(|eq| eq.unique()) {
            return cable_forces_on_robots_n(&eq.attachments_m, q, &eq.tensions_n);
        }
        let attachments = self.payload.attachments_world(measured);
        cable_forces_on_robots_n(&attachments, q, &measured_tensions.tensions_n)
    }

    /// The first cable estimated slack (see [`slack_cable`]).
    fn slack_cable(&self, attachments: &[Vec3; 3], q: &[Vec3; 3]) -> Option<(usize, f64)> {
        slack_cable(
            attachments,
            q,
            self.payload.cable_lengths_m(),
            self.config.failsafe.slack_tolerance_m,
        )
    }

    /// The team failsafe's thresholds, each with its own persistence: the cone margin of the
    /// measured robots' equilibrium (NaN without a rigid one), a geometrically slack cable, and
    /// the estimated tension.
    fn check_limits(
        &mut self,
        now_s: f64,
        margin: f64,
        slack: Option<(usize, f64)>,
        tensions_n: &[f64; 3],
    ) {
        let fs = &self.config.failsafe;
        let limit = self.config.limits.max_tension_n * fs.tension_factor;
        let cone_bad = !margin.is_finite() || margin < fs.min_cone_margin;
        let max_t = tensions_n.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let tension_bad = !max_t.is_finite() || max_t > limit;
        let (persist, min_margin, tol) =
            (fs.persistence_s, fs.min_cone_margin, fs.slack_tolerance_m);
        if self.cone_alarm.update(cone_bad, now_s, persist) {
            self.failsafe(
                FailsafeReason::ConeMargin {
                    margin: finite(margin),
                    min_margin,
                },
                now_s,
            );
        } else if self.slack_alarm.update(slack.is_some(), now_s, persist)
            && let Some((cable, distance_m)) = slack
        {
            self.failsafe(
                FailsafeReason::CableSlack {
                    cable,
                    distance_m,
                    length_m: self.payload.cable_lengths_m()[cable],
                    tolerance_m: tol,
                },
                now_s,
            );
        } else if self.tension_alarm.update(tension_bad, now_s, persist) {
            self.failsafe(
                FailsafeReason::Tension {
                    tension_n: finite(max_t),
                    limit_n: limit,
                },
                now_s,
            );
        }
    }

    /// The errors of one following step (the one mapping the telemetry, the track and the
    /// metrics share): each robot cross-track at q(s) and along-track (the lag of q(s) behind
    /// the time-indexed reference q(s_ref)), the payload against its reference `desired`.
    fn track_errors(&mut self, pose: &Pose, q: &[Vec3; 3], desired: &Pose, s: f64) -> TrackErrors {
        let closest = self.follower.at(s);
        let reference = self.follower.at(self.s_ref);
        let errors = TrackErrors::between(q, &closest, &reference, pose, desired);
        self.view.robot_cross_track_m = Some(errors.robot_m);
        self.view.robot_along_track_m = Some(errors.robot_along_track_m);
        errors
    }

    /// Adds one control step to the metrics: its errors, the margin and the tensions.
    fn record(&mut self, errors: &TrackErrors, tensions_n: &[f64; 3], margin: f64) {
        let mean_sq = |e: &[f64; 3]| e.iter().map(|x| x * x).sum::<f64>() / 3.0;
        let sums = &mut self.sums;
        sums.robot_sq += mean_sq(&errors.robot_m);
        sums.along_sq += mean_sq(&errors.robot_along_track_m);
        sums.com_sq += errors.payload_com_m * errors.payload_com_m;
        sums.angle_sq_deg += errors.payload_orientation_deg * errors.payload_orientation_deg;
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

    /// This step (flown in `phase`) as telemetry and the mission's track show it, from the
    /// view the step filled and its `errors` (while following). The cone coordinates are those
    /// of the measured robots' equilibrium, what the failsafe judges.
    fn step_sample(
        &self,
        now_s: f64,
        phase: MissionPhase,
        pose: &Pose,
        q: &[Vec3; 3],
        errors: Option<TrackErrors>,
    ) -> StepSample {
        let v = &self.view;
        let point = |p: &Vec3| [p.x, p.y, p.z];
        let eq = v
            .equilibrium
            .filter(|e| e.margin.is_finite() && e.eta.iter().flatten().all(|x| x.is_finite()));
        StepSample {
            t_s: now_s,
            phase,
            progress_s: v.progress_s.unwrap_or(0.0),
            reference_s: v.reference_s,
            robots_m: q.each_ref().map(point),
            goals_m: v.goals_m.map(|g| g.each_ref().map(point)),
            payload: pose.to_euler_pose(),
            desired: v.desired_payload,
            tensions_n: v.tensions_n.filter(|t| t.iter().all(|x| x.is_finite())),
            eta: eq.map(|e| e.eta),
            cone_min: eq.map(|e| e.eta.map(|row| row[0].min(row[1]).min(row[2]))),
            cone_margin: eq.map(|e| e.margin),
            errors,
        }
    }
}

/// The first cable estimated slack, geometrically: (index, measured robot-to-attachment
/// distance in m) when the distance is shorter than the cable's `lengths_m[i]` by more than
/// `tolerance_m`.
pub fn slack_cable(
    attachments: &[Vec3; 3],
    robots: &[Vec3; 3],
    lengths_m: &[f64; 3],
    tolerance_m: f64,
) -> Option<(usize, f64)> {
    (0..3)
        .map(|i| (i, (robots[i] - attachments[i]).norm()))
        .find(|&(i, d)| d < lengths_m[i] - tolerance_m)
}

/// The direct problem at `robots` (warm-started from `guess` when there is one) when its
/// answer is the unique rigid equilibrium of Proposition 1.
fn unique_equilibrium(
    direct: &mut DirectSolver,
    robots: &[Vec3; 3],
    guess: Option<&Pose>,
) -> Option<Equilibrium> {
    let rep = match guess {
        Some(p) => direct.solve_warm(robots, p),
        None => direct.solve(robots),
    };
    rep.ok()
        .and_then(|r| r.equilibrium)
        .filter(Equilibrium::unique)
}

/// The cone margin of an equilibrium whose triangle stayed rigid; NaN otherwise (no physical
/// pose to measure the cones against: the failsafe counts it as a violation).
fn rigid_margin(eq: Option<&Equilibrium>) -> f64 {
    eq.filter(|e| e.rigid()).map_or(f64::NAN, |e| e.cone.margin)
}

/// The plan's payload poses interpolated at progress `s` in [0, n-1]: positions linearly,
/// attitudes by slerp between neighbouring waypoints. Not the reference (that is the
/// equilibrium of q(s)): the fallback where q(s) has none, and the warm start of the first.
pub fn planned_pose_at(plan: &Plan, s: f64) -> Pose {
    let n = plan.waypoints.len();
    let s = if s.is_finite() {
        s.clamp(0.0, (n - 1) as f64)
    } else {
        0.0
    };
    let k = s.floor() as usize;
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

/// The control step of a tick at `now_s` (s) after one at `last_tick_s`: the time between them,
/// kept within a quarter and four times the nominal period `nominal_s` (s), so that a late tick
/// does not jump the reference ahead and a doubled one does not stall it; the nominal period at
/// the first tick.
fn tick_dt_s(last_tick_s: Option<f64>, now_s: f64, nominal_s: f64) -> f64 {
    match last_tick_s {
        Some(t) => (now_s - t).clamp(0.25 * nominal_s, 4.0 * nominal_s),
        None => nominal_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::rotation_angle_between;
    use crate::gateway::track::TrackErrors;

    fn heard(link: LinkState, mode: Px4Mode) -> VehicleState {
        let mut v = VehicleState::new(0, 1);
        v.link = link;
        v.mode = Some(mode);
        v
    }

    #[test]
    fn a_hold_is_confirmed_only_by_a_heartbeat_after_its_accept() {
        let in_hold = heard(LinkState::Connected, Px4Mode::Hold);
        // In HOLD by its own fallback before the command went out: still to be sent.
        assert_eq!(HoldState::Wanted.seen(&in_hold), HoldState::Wanted);
        assert_eq!(HoldState::Sent.seen(&in_hold), HoldState::Sent);
        assert_eq!(HoldState::Accepted.seen(&in_hold), HoldState::Idle);
        // Accepted, but the heartbeat is older than the change: keep waiting.
        let offboard = heard(LinkState::Connected, Px4Mode::Offboard);
        assert_eq!(HoldState::Accepted.seen(&offboard), HoldState::Accepted);
        assert_eq!(HoldState::Idle.seen(&offboard), HoldState::Idle);
    }

    #[test]
    fn a_hold_confirmed_by_a_heartbeat_alone_is_sent_again() {
        let sent = HoldState::Sent;
        assert_eq!(
            sent.answered(&CommandOutcome::Accepted),
            HoldState::Accepted
        );
        assert_eq!(
            sent.answered(&CommandOutcome::ConfirmedByHeartbeat),
            HoldState::Wanted
        );
        let refused = [
            CommandOutcome::Denied { result: 4 },
            CommandOutcome::TimedOut { attempts: 4 },
        ];
        for outcome in refused {
            // Refused: the gateway holds the vehicle itself, until it is out of reach.
            assert_eq!(sent.answered(&outcome), HoldState::Refused, "{outcome:?}");
            assert!(HoldState::Refused.pending());
            let lost = heard(LinkState::Lost, Px4Mode::Offboard);
            assert_eq!(HoldState::Refused.seen(&lost), HoldState::Idle);
            let offboard = heard(LinkState::Connected, Px4Mode::Offboard);
            assert_eq!(HoldState::Refused.seen(&offboard), HoldState::Refused);
            assert_eq!(HoldState::Idle.answered(&outcome), HoldState::Idle);
        }
        // An answer to an older command changes nothing in flight.
        for state in [HoldState::Wanted, HoldState::Accepted, HoldState::Idle] {
            assert_eq!(state.answered(&CommandOutcome::ConfirmedByHeartbeat), state);
            assert_eq!(state.answered(&CommandOutcome::Accepted), state);
        }
    }

    #[test]
    fn a_hold_ends_when_its_vehicle_is_unreachable() {
        let lost = heard(LinkState::Lost, Px4Mode::Offboard);
        for s in [HoldState::Wanted, HoldState::Sent, HoldState::Accepted] {
            assert_eq!(s.seen(&lost), HoldState::Idle, "{s:?}");
        }
    }

    #[test]
    fn a_cable_is_slack_only_beyond_the_tolerance() {
        let p = [
            Vec3::zeros(),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.5, 0.87, 0.0),
        ];
        let up = Vec3::new(0.0, 0.0, 1.0);
        let taut = p.map(|a| a + up);
        let l = [1.0; 3];
        assert_eq!(slack_cable(&p, &taut, &l, 0.02), None);
        // Stretched (a taut elastic cable) or within the tolerance: not slack.
        let mut q = taut;
        q[0].z = 1.003;
        q[2].z = 0.985;
        assert_eq!(slack_cable(&p, &q, &l, 0.02), None);
        // Robot 2 dropped 5 cm towards its attachment point: cable 2 slack, at 0.95 m.
        q[1].z = 0.95;
        let (i, d) = slack_cable(&p, &q, &l, 0.02).unwrap();
        assert_eq!(i, 1);
        assert!((d - 0.95).abs() < 1e-12);
        // Exactly the tolerance short (0.75 m of 1 m with 0.25 m, all exact in binary): not
        // slack yet.
        let mut q = taut;
        q[1].z = 0.75;
        assert_eq!(slack_cable(&p, &q, &l, 0.25), None);
    }

    fn line_executor() -> MissionExecutor {
        line_executor_with(Config::default())
    }

    /// The executor of the `line` example planned and flown with `config`.
    pub(super) fn line_executor_with(config: Config) -> MissionExecutor {
        let config = Arc::new(config);
        let traj = crate::planning::Trajectory::example("line").unwrap();
        let options = crate::planning::PlanOptions {
            samples: 400,
            ..crate::planning::PlanOptions::from_config(
                &config.planner,
                crate::planning::Metric::Distance,
            )
        };
        let plan = Arc::new(crate::planning::plan(&config, &traj, &options).unwrap());
        MissionExecutor::new("t".into(), plan, config).unwrap()
    }

    #[test]
    fn an_emergency_stop_ends_the_mission_and_silences_the_executor() {
        let mut exec = line_executor();
        let vehicles: Vec<VehicleState> = (0..3)
            .map(|i| {
                let mut v = heard(LinkState::Connected, Px4Mode::Offboard);
                v.index = i;
                v
            })
            .collect();
        let config = Config::default();
        let mocap = MocapState::new(&config);
        let mut out = Vec::new();
        exec.tick(0.0, &vehicles, &mocap, &mut out);
        assert_eq!(exec.phase(), MissionPhase::Preflight);
        exec.terminate(0.5);
        assert_eq!(exec.phase(), MissionPhase::Aborted);
        assert_eq!(exec.status().hold_reason, Some(HoldReason::Terminated));
        assert!(
            !exec.active(),
            "nothing left to hold: the station retires it"
        );
        // No HOLD and no setpoint after the stop, whatever the vehicles say.
        out.clear();
        exec.tick(0.52, &vehicles, &mocap, &mut out);
        assert!(out.is_empty(), "{out:?}");
        // A later abort or stop keeps the reason.
        exec.abort(0.6);
        exec.terminate(0.7);
        assert_eq!(exec.status().hold_reason, Some(HoldReason::Terminated));
        // Stopped after it ended: the ending stays, the holds are dropped.
        let mut ended = line_executor();
        ended.hold_team(MissionPhase::Aborted, Some(HoldReason::Aborted), 1.0);
        assert!(ended.active(), "HOLD still to be confirmed");
        out.clear();
        ended.tick(1.0, &vehicles, &mocap, &mut out);
        assert!(!out.is_empty(), "an ended mission asks for HOLD");
        ended.terminate(1.5);
        assert!(!ended.active());
        out.clear();
        ended.tick(1.52, &vehicles, &mocap, &mut out);
        assert!(out.is_empty(), "{out:?}");
        assert_eq!(ended.status().hold_reason, Some(HoldReason::Aborted));
    }

    #[test]
    fn the_metrics_are_rms_over_samples_and_rates_over_the_following_time() {
        let sums = MetricSums {
            robot_sq: 8.0,
            along_sq: 2.0,
            com_sq: 0.5,
            angle_sq_deg: 18.0,
            samples: 2,
            setpoints: [100, 50, 0],
            following_since_s: Some(10.0),
            following_until_s: Some(12.0),
            ..MetricSums::default()
        };
        let m = sums.metrics(Some(30.0));
        assert_eq!(m.robot_rms_m, 2.0);
        assert_eq!(m.robot_along_track_rms_m, 1.0);
        assert_eq!(m.payload_com_rms_m, 0.5);
        assert_eq!(m.payload_orientation_rms_deg, 3.0);
        // Following ended at 12 s: the later tick does not count.
        assert_eq!(m.duration_s, 2.0);
        assert_eq!(m.setpoint_hz, [50.0, 25.0, 0.0]);
        // Still following: up to now.
        let live = MetricSums {
            following_until_s: None,
            ..sums.clone()
        };
        assert_eq!(live.metrics(Some(14.0)).duration_s, 4.0);
        assert_eq!(live.metrics(Some(14.0)).setpoint_hz, [25.0, 12.5, 0.0]);
        // Not following yet, or no time passed: no rate (not an infinite one).
        let never = MetricSums {
            following_since_s: None,
            following_until_s: None,
            ..sums.clone()
        };
        assert_eq!(never.metrics(Some(14.0)).duration_s, 0.0);
        assert_eq!(never.metrics(Some(14.0)).setpoint_hz, [0.0; 3]);
        let instant = MetricSums {
            following_until_s: Some(10.0),
            ..sums
        };
        assert_eq!(instant.metrics(None).setpoint_hz, [0.0; 3]);
        // No sample: zeros, not NaN.
        assert_eq!(MetricSums::default().metrics(None).robot_rms_m, 0.0);
    }

    #[test]
    fn the_following_time_runs_from_entering_following_to_leaving_it() {
        let mut exec = line_executor();
        exec.enter(MissionPhase::Preflight, 0.5, None);
        assert_eq!(exec.sums.metrics(Some(0.8)).duration_s, 0.0);
        exec.enter(MissionPhase::Following, 1.0, None);
        assert_eq!(exec.sums.metrics(Some(3.0)).duration_s, 2.0);
        exec.enter(MissionPhase::Completed, 5.0, None);
        assert_eq!(exec.sums.metrics(Some(9.0)).duration_s, 4.0);
        assert_eq!(exec.events.len(), 3, "{:?}", exec.events);
        // Entering the phase it is in changes nothing.
        exec.enter(MissionPhase::Completed, 6.0, None);
        assert_eq!(exec.events.len(), 3);
        assert_eq!(exec.phase_since_s, 5.0);
    }

    /// The line mission's executor, put in `phase` at 1 s.
    fn in_phase(phase: MissionPhase) -> MissionExecutor {
        let mut exec = line_executor();
        exec.enter(phase, 1.0, None);
        exec
    }

    #[test]
    fn a_command_that_took_effect_changes_nothing() {
        let arm = CommandRequest::arm(1, 1);
        for outcome in [
            CommandOutcome::Accepted,
            CommandOutcome::ConfirmedByHeartbeat,
        ] {
            let mut exec = in_phase(MissionPhase::Preflight);
            exec.on_command(0, &arm, &outcome, 2.0);
            assert_eq!(exec.phase(), MissionPhase::Preflight, "{outcome:?}");
            assert_eq!(exec.reason, None);
            // Recorded all the same.
            assert!(matches!(
                exec.events.last().unwrap().event,
                EventKind::Command(VehicleCommand { vehicle: 0, .. })
            ));
        }
    }

    #[test]
    fn a_refused_arm_fails_the_preflight_and_a_refused_command_in_flight_holds_the_team() {
        let arm = CommandRequest::arm(1, 1);
        let denied = CommandOutcome::Denied { result: 1 };
        let report = VehicleCommand {
            vehicle: 2,
            command: CommandKind::of(&arm),
            outcome: denied,
        };
        let mut exec = in_phase(MissionPhase::Preflight);
        exec.on_command(2, &arm, &denied, 2.0);
        assert_eq!(exec.phase(), MissionPhase::Failed);
        assert_eq!(
            exec.reason,
            Some(HoldReason::Preflight(PreflightFailure::Command(report)))
        );
        for phase in [MissionPhase::EnteringOffboard, MissionPhase::Following] {
            let mut exec = in_phase(phase);
            exec.on_command(2, &arm, &denied, 2.0);
            assert_eq!(exec.phase(), MissionPhase::Failsafe, "{phase:?}");
            assert_eq!(
                exec.reason,
                Some(HoldReason::Failsafe(FailsafeReason::Command(report)))
            );
        }
        // After the end, a late refusal changes nothing.
        let mut exec = in_phase(MissionPhase::Completed);
        exec.on_command(2, &arm, &denied, 2.0);
        assert_eq!(exec.phase(), MissionPhase::Completed);
        assert_eq!(exec.reason, None);
    }

    #[test]
    fn a_refused_disarm_is_left_to_the_disarm_stage() {
        let disarm = CommandRequest::disarm(1, 1);
        let mut exec = in_phase(MissionPhase::Following);
        exec.on_command(0, &disarm, &CommandOutcome::Denied { result: 1 }, 2.0);
        assert_eq!(exec.phase(), MissionPhase::Following);
        assert_eq!(exec.reason, None);
    }

    #[test]
    fn an_unanswered_offboard_request_is_sent_again_only_while_entering_offboard() {
        let offboard = CommandRequest::set_mode(Px4Mode::Offboard, 1, 1);
        let timed_out = CommandOutcome::TimedOut { attempts: 4 };
        let mut exec = in_phase(MissionPhase::EnteringOffboard);
        exec.on_command(1, &offboard, &timed_out, 2.0);
        assert_eq!(exec.phase(), MissionPhase::EnteringOffboard);
        assert_eq!(exec.offboard_resend, [false, true, false]);
        // Refused is not unanswered: the team holds.
        let mut exec = in_phase(MissionPhase::EnteringOffboard);
        exec.on_command(1, &offboard, &CommandOutcome::Denied { result: 4 }, 2.0);
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        assert_eq!(exec.offboard_resend, [false; 3]);
        // Another command unanswered while entering OFFBOARD: the team holds.
        let mut exec = in_phase(MissionPhase::EnteringOffboard);
        exec.on_command(1, &CommandRequest::arm(1, 1), &timed_out, 2.0);
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        assert_eq!(exec.offboard_resend, [false; 3]);
        // OFFBOARD unanswered once following (e.g. asked again after a fallback): it holds.
        let mut exec = in_phase(MissionPhase::Following);
        exec.on_command(1, &offboard, &timed_out, 2.0);
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        assert_eq!(exec.offboard_resend, [false; 3]);
    }

    #[test]
    fn a_tick_steps_by_the_time_since_the_last_within_a_quarter_and_four_periods() {
        let nominal = 0.02;
        assert_eq!(tick_dt_s(None, 5.0, nominal), nominal);
        assert!((tick_dt_s(Some(1.0), 1.03, nominal) - 0.03).abs() < 1e-12);
        assert_eq!(tick_dt_s(Some(1.0), 2.0, nominal), 4.0 * nominal);
        assert_eq!(tick_dt_s(Some(1.0), 1.0, nominal), 0.25 * nominal);
    }

    /// Motion capture of the payload at `payload` and the robots at `robots`, captured and
    /// received at `t_s`.
    /// Motion capture that saw, at `t_s`, the payload at the plan's start and the robots at
    /// the path's start.
    fn seen_at_start(exec: &MissionExecutor, config: &Config, t_s: f64) -> MocapState {
        let mut mocap = MocapState::new(config);
        capture(
            &mut mocap,
            t_s,
            &exec.route.pose_at(0.0),
            &exec.follower.at(0.0),
        );
        mocap
    }

    fn capture(mocap: &mut MocapState, t_s: f64, payload: &Pose, robots: &[Vec3; 3]) {
        use crate::gateway::mocap::{Body, BodySample};
        let sample = |pose: &Pose| BodySample {
            time_us: (t_s * 1e6).round() as u64,
            received_s: t_s,
            captured_s: t_s,
            position_m: pose.position_m,
            velocity_m_s: Vec3::zeros(),
            world_from_body: pose.world_from_body,
        };
        mocap.observe(Body::Payload, &sample(payload)).unwrap();
        for (i, &p) in robots.iter().enumerate() {
            let pose = Pose {
                position_m: p,
                world_from_body: nalgebra::Rotation3::identity(),
            };
            mocap.observe(Body::Robot(i), &sample(&pose)).unwrap();
        }
    }

    #[test]
    fn every_tick_feeds_the_payloads_motion_capture_to_its_velocity_estimate() {
        let config = Config::default();
        let mut mocap = MocapState::new(&config);
        let mut exec = line_executor();
        let robots = exec.follower.at(0.0);
        let mut out = Vec::new();
        // The payload moving at 0.2 m/s along x, sampled at 100 Hz.
        for k in 0..50u32 {
            let t_s = 0.01 * f64::from(k);
            let payload = Pose {
                position_m: Vec3::new(0.2 * t_s, 0.0, 1.0),
                world_from_body: nalgebra::Rotation3::identity(),
            };
            capture(&mut mocap, t_s, &payload, &robots);
            exec.tick(t_s, &[], &mocap, &mut out);
        }
        let twist = exec.estimator.twist().expect("an estimate");
        assert!(
            (twist.velocity_m_s - Vec3::new(0.2, 0.0, 0.0)).norm() < 0.02,
            "{twist:?}"
        );
    }

    /// The three vehicles, connected, in `mode`, `armed` or not.
    fn team(mode: Px4Mode, armed: bool) -> Vec<VehicleState> {
        (0..3)
            .map(|i| {
                let mut v = heard(LinkState::Connected, mode);
                v.index = i;
                v.system_id = (i + 1) as u8;
                v.armed = armed;
                v
            })
            .collect()
    }

    /// The vehicles `out` sends a `kind` command to, in order.
    fn commanded(out: &[Action], kind: CommandKind) -> Vec<usize> {
        out.iter()
            .filter_map(|a| match a {
                Action::Command { vehicle, request } if CommandKind::of(request) == kind => {
                    Some(*vehicle)
                }
                _ => None,
            })
            .collect()
    }

    /// The vehicles `out` sends a setpoint to, in order.
    fn setpointed(out: &[Action]) -> Vec<usize> {
        out.iter()
            .filter_map(|a| match a {
                Action::Setpoint { vehicle, .. } => Some(*vehicle),
                _ => None,
            })
            .collect()
    }

    /// The line executor ticked at `t_s` with the team seen at `robots` (the payload at the
    /// plan's start); the actions it asked for.
    fn preflight_tick(
        exec: &mut MissionExecutor,
        t_s: f64,
        vehicles: &[VehicleState],
        robots: &[Vec3; 3],
    ) -> Vec<Action> {
        let config = Config::default();
        let mut mocap = MocapState::new(&config);
        let start = exec.route.pose_at(0.0);
        capture(&mut mocap, t_s, &start, robots);
        let mut out = Vec::new();
        exec.tick(t_s, vehicles, &mocap, &mut out);
        out
    }

    #[test]
    fn preflight_arms_a_team_at_its_start_then_streams() {
        let mut exec = line_executor();
        let start = exec.follower.at(0.0);
        let out = preflight_tick(&mut exec, 10.0, &team(Px4Mode::Position, false), &start);
        assert_eq!(exec.phase(), MissionPhase::Preflight);
        assert_eq!(commanded(&out, CommandKind::Arm), [0, 1, 2], "{out:?}");
        // Asked once: not again on the next tick.
        let again = preflight_tick(&mut exec, 10.1, &team(Px4Mode::Position, false), &start);
        assert!(
            !again.iter().any(|a| matches!(a, Action::Command { .. })),
            "{again:?}"
        );
        preflight_tick(&mut exec, 10.2, &team(Px4Mode::Position, true), &start);
        assert_eq!(exec.phase(), MissionPhase::Streaming);
    }

    #[test]
    fn preflight_fails_a_robot_away_from_its_start() {
        let mut exec = line_executor();
        let mut robots = exec.follower.at(0.0);
        robots[1].x += 0.5;
        preflight_tick(&mut exec, 10.0, &team(Px4Mode::Position, true), &robots);
        assert_eq!(exec.phase(), MissionPhase::Failed);
        let Some(HoldReason::Preflight(PreflightFailure::AwayFromStart {
            robot,
            distance_m,
            tolerance_m,
        })) = exec.reason.clone()
        else {
            panic!("{:?}", exec.reason);
        };
        assert_eq!(robot, 1);
        assert!((distance_m - 0.5).abs() < 1e-6, "{distance_m}");
        assert_eq!(tolerance_m, Config::default().mission.start_tolerance_m);
        // Within the tolerance: it goes on.
        let mut exec = line_executor();
        let mut robots = exec.follower.at(0.0);
        robots[1].x += 0.2;
        preflight_tick(&mut exec, 10.0, &team(Px4Mode::Position, true), &robots);
        assert_eq!(exec.phase(), MissionPhase::Streaming);
    }

    #[test]
    fn preflight_names_the_motion_capture_bodies_never_seen() {
        use crate::gateway::mocap::{Body, BodySample};
        let mut config = Config::default();
        config.payload.mocap_body = Some("plate".into());
        let mut exec = line_executor_with(config.clone());
        let robots = exec.follower.at(0.0);
        let vehicles = team(Px4Mode::Position, true);
        // The robots are seen, the payload never: its name in the motion-capture software is
        // not what the config says.
        for t_s in [10.0, 13.0, 15.01] {
            let mut mocap = MocapState::new(&config);
            for (i, &p) in robots.iter().enumerate() {
                let sample = BodySample {
                    time_us: (t_s * 1e6) as u64,
                    received_s: t_s,
                    captured_s: t_s,
                    position_m: p,
                    velocity_m_s: Vec3::zeros(),
                    world_from_body: nalgebra::Rotation3::identity(),
                };
                mocap.observe(Body::Robot(i), &sample).unwrap();
            }
            exec.tick(t_s, &vehicles, &mocap, &mut Vec::new());
        }
        assert_eq!(exec.phase(), MissionPhase::Failed);
        let Some(HoldReason::Preflight(failure)) = exec.reason.clone() else {
            panic!("{:?}", exec.reason);
        };
        assert_eq!(
            failure,
            PreflightFailure::NoMotionCapture {
                bodies: vec![Body::Payload],
                never_seen: vec!["plate".into()],
            }
        );
        assert!(
            failure.to_string().contains("never seen: `plate`"),
            "{failure}"
        );
    }

    #[test]
    fn preflight_gives_up_on_links_after_its_timeout_and_on_arming_five_seconds_later() {
        // heartbeat_timeout_s + 2 s: 5 s, from the hover start and from the ground alike.
        let links_s = Config::default().network.heartbeat_timeout_s + 2.0;
        assert_eq!(links_s, 5.0);
        let mut waiting = team(Px4Mode::Position, false);
        waiting[2].link = LinkState::Waiting;
        for start_kind in [MissionStart::Hover, MissionStart::Ground] {
            let mut config = Config::default();
            config.mission.start = start_kind;
            let mut exec = line_executor_with(config);
            assert_eq!(exec.starts_on_ground(), start_kind == MissionStart::Ground);
            let start = exec.follower.at(0.0);
            // Preflight starts at the first tick, 10 s; exactly at the timeout it still waits.
            for t_s in [10.0, 14.0, 10.0 + links_s] {
                preflight_tick(&mut exec, t_s, &waiting, &start);
                assert_eq!(
                    exec.phase(),
                    MissionPhase::Preflight,
                    "{start_kind:?} at {t_s} s"
                );
            }
            preflight_tick(&mut exec, 15.01, &waiting, &start);
            assert_eq!(exec.phase(), MissionPhase::Failed, "{start_kind:?}");
            assert!(
                matches!(
                    exec.reason,
                    Some(HoldReason::Preflight(PreflightFailure::NotConnected {
                        vehicle: 2,
                        ..
                    }))
                ),
                "{start_kind:?}: {:?}",
                exec.reason
            );
        }
        // Connected but never armed: it gives up 5 s after the link timeout, after 10 s (at
        // exactly 10 s it still waits).
        let mut exec = line_executor();
        let start = exec.follower.at(0.0);
        let unarmed = team(Px4Mode::Position, false);
        for t_s in [10.0, 15.5, 19.9, 20.0] {
            preflight_tick(&mut exec, t_s, &unarmed, &start);
            assert_eq!(exec.phase(), MissionPhase::Preflight, "at {t_s} s");
        }
        preflight_tick(&mut exec, 20.1, &unarmed, &start);
        assert_eq!(
            exec.reason,
            Some(HoldReason::Preflight(PreflightFailure::NotArmed {
                vehicles: vec![0, 1, 2]
            }))
        );
    }

    #[test]
    fn following_advances_the_reference_at_the_planned_speed_and_resends_an_unanswered_offboard() {
        let mut exec = line_executor();
        let start = exec.follower.at(0.0);
        let dt_s = 1.0 / Config::default().control.rate_hz;
        let armed = team(Px4Mode::Position, true);
        let mut t_s = 10.0;
        preflight_tick(&mut exec, t_s, &armed, &start);
        assert_eq!(exec.phase(), MissionPhase::Streaming);
        while exec.phase() == MissionPhase::Streaming && t_s < 20.0 {
            t_s += dt_s;
            preflight_tick(&mut exec, t_s, &armed, &start);
        }
        assert_eq!(exec.phase(), MissionPhase::EnteringOffboard);
        // OFFBOARD is asked once setpoints have streamed for mission.stream_before_offboard_s.
        let streamed_s = t_s - 10.0;
        let before_s = Config::default().mission.stream_before_offboard_s;
        assert!(
            streamed_s >= before_s && streamed_s < before_s + 1.5 * dt_s,
            "{streamed_s} s"
        );
        // Vehicle 1's request went unanswered: it is sent again at the next tick, to it alone.
        let offboard = CommandRequest::set_mode(Px4Mode::Offboard, 2, 1);
        let timed_out = CommandOutcome::TimedOut { attempts: 4 };
        exec.on_command(1, &offboard, &timed_out, t_s);
        t_s += dt_s;
        let out = preflight_tick(&mut exec, t_s, &armed, &start);
        let resent = commanded(&out, CommandKind::SetMode(Px4Mode::Offboard));
        assert_eq!(resent, [1], "{out:?}");
        // Every vehicle in OFFBOARD: following, the reference moving at the planned speed.
        let offboard_team = team(Px4Mode::Offboard, true);
        t_s += dt_s;
        preflight_tick(&mut exec, t_s, &offboard_team, &start);
        assert_eq!(exec.phase(), MissionPhase::Following);
        let mut s_ref = 0.0;
        for _ in 0..10 {
            t_s += dt_s;
            preflight_tick(&mut exec, t_s, &offboard_team, &start);
            s_ref = (s_ref + exec.follower.speed_at(s_ref) * dt_s).min(exec.follower.end_s());
        }
        assert_eq!(exec.phase(), MissionPhase::Following, "{:?}", exec.reason);
        assert!(s_ref > 0.0);
        let reference_s = exec.view.reference_s.unwrap();
        assert!(
            (reference_s - s_ref).abs() < 1e-12,
            "{reference_s} vs {s_ref}"
        );
        let references = exec.view.robot_references_m.unwrap();
        for (at, want) in references.iter().zip(exec.follower.at(s_ref)) {
            assert!((at - want).norm() < 1e-9, "{at} vs {want}");
        }
    }

    /// The largest error and the time-out of the last `EndReached` event.
    fn end_reached(exec: &MissionExecutor) -> (f64, bool) {
        exec.events
            .iter()
            .rev()
            .find_map(|e| match e.event {
                EventKind::EndReached {
                    largest_error_m,
                    timed_out,
                } => Some((largest_error_m, timed_out)),
                _ => None,
            })
            .expect("an EndReached event")
    }

    #[test]
    fn following_ends_with_the_robots_at_the_end_or_once_the_finish_timeout_ran_out() {
        let mission = Config::default().mission;
        let (tolerance_m, timeout_s) = (mission.finish_tolerance_m, mission.finish_timeout_s);
        // Every robot within the tolerance: completed at once, in time.
        let mut exec = in_phase(MissionPhase::Following);
        let mut q = exec.follower.at(exec.follower.end_s());
        q[2].x += 0.5 * tolerance_m;
        exec.finish_at_end(100.0, &q);
        assert_eq!(exec.phase(), MissionPhase::Completed);
        assert_eq!(exec.sums.following_until_s, Some(100.0));
        let (largest_error_m, timed_out) = end_reached(&exec);
        assert!((largest_error_m - 0.5 * tolerance_m).abs() < 1e-12);
        assert!(!timed_out);
        // A robot twice the tolerance away: it waits finish_timeout_s from the first step at
        // the end, then completes, timed out.
        let mut exec = in_phase(MissionPhase::Following);
        q[1].y += 2.0 * tolerance_m;
        for t_s in [100.0, 100.0 + timeout_s - 0.01] {
            exec.finish_at_end(t_s, &q);
            assert_eq!(exec.phase(), MissionPhase::Following, "at {t_s} s");
        }
        exec.finish_at_end(100.0 + timeout_s, &q);
        assert_eq!(exec.phase(), MissionPhase::Completed);
        let (largest_error_m, timed_out) = end_reached(&exec);
        assert!((largest_error_m - 2.0 * tolerance_m).abs() < 1e-12);
        assert!(timed_out);
        // Outside following (held, say), the end is not judged.
        let mut exec = in_phase(MissionPhase::Holding);
        exec.finish_at_end(100.0, &exec.follower.at(exec.follower.end_s()));
        assert_eq!(exec.phase(), MissionPhase::Holding);
    }

    #[test]
    fn hold_setpoints_go_to_the_vehicles_heard_in_offboard_whose_hold_is_pending() {
        let config = Config::default();
        let dt_s = 1.0 / config.control.rate_hz;
        let mut exec = in_phase(MissionPhase::Following);
        exec.hold_team(MissionPhase::Holding, None, 2.0);
        let mocap = seen_at_start(&exec, &config, 2.0);
        // Vehicle 0 in OFFBOARD; 1 fell back to HOLD on its own; 2 is lost.
        let mut vehicles = team(Px4Mode::Offboard, true);
        vehicles[1].mode = Some(Px4Mode::Hold);
        vehicles[2].link = LinkState::Lost;
        let streamed = |exec: &mut MissionExecutor, vehicles: &[VehicleState]| {
            let mut out = Vec::new();
            exec.stream_hold(dt_s, &mocap, vehicles, &mut out);
            let to = setpointed(&out);
            assert_eq!(to.len(), out.len(), "only setpoints: {out:?}");
            to
        };
        assert_eq!(streamed(&mut exec, &vehicles), [0]);
        // Every vehicle in OFFBOARD, vehicle 0's hold done: the other two.
        let offboard = team(Px4Mode::Offboard, true);
        exec.holds[0] = HoldState::Idle;
        assert_eq!(streamed(&mut exec, &offboard), [1, 2]);
        // No hold pending: nothing.
        exec.holds = [HoldState::Idle; 3];
        assert_eq!(streamed(&mut exec, &offboard), Vec::<usize>::new());
    }

    #[test]
    fn each_following_step_adds_its_errors_margin_and_tensions_to_the_metrics() {
        let mut exec = line_executor();
        let a = TrackErrors {
            robot_m: [1.0, 2.0, 3.0],
            robot_along_track_m: [0.0, 0.0, 3.0],
            payload_com_m: 0.5,
            payload_orientation_deg: 2.0,
        };
        let b = TrackErrors {
            robot_m: [3.0, 0.0, 0.0],
            robot_along_track_m: [3.0, 0.0, 0.0],
            payload_com_m: 1.5,
            payload_orientation_deg: 4.0,
        };
        exec.record(&a, &[1.0, 2.0, f64::NAN], 0.3);
        exec.record(&b, &[0.5, 4.0, 1.0], f64::NAN);
        let sums = &exec.sums;
        assert_eq!(sums.samples, 2);
        // Per step the mean over the robots of the squared errors: 14/3, then 9/3.
        assert!(
            (sums.robot_sq - 23.0 / 3.0).abs() < 1e-12,
            "{}",
            sums.robot_sq
        );
        assert!((sums.along_sq - 6.0).abs() < 1e-12, "{}", sums.along_sq);
        assert_eq!(sums.com_sq, 0.25 + 2.25);
        assert_eq!(sums.angle_sq_deg, 4.0 + 16.0);
        // A NaN margin (no rigid equilibrium) or tension is not a value.
        assert_eq!(sums.min_cone_margin, Some(0.3));
        assert_eq!(sums.max_tension_n, 4.0);
        exec.record(&a, &[0.0; 3], 0.1);
        exec.record(&a, &[0.0; 3], 0.5);
        assert_eq!(exec.sums.min_cone_margin, Some(0.1));
        assert_eq!(exec.sums.max_tension_n, 4.0);
    }

    #[test]
    fn the_track_errors_are_cross_track_at_the_closest_point_and_along_track_to_the_reference() {
        let mut exec = line_executor();
        let (s_closest, s_ref) = (0.5, 0.8);
        exec.s_ref = s_ref;
        let closest = exec.follower.at(s_closest);
        let reference = exec.follower.at(s_ref);
        let mut q = closest;
        q[0].z += 0.1;
        let pose = exec.route.pose_at(s_closest);
        let mut desired = pose;
        desired.position_m.x += 0.2;
        let e = exec.track_errors(&pose, &q, &desired, s_closest);
        assert!((e.robot_m[0] - 0.1).abs() < 1e-12, "{:?}", e.robot_m);
        assert_eq!(&e.robot_m[1..], &[0.0, 0.0]);
        for i in 0..3 {
            let lag = (reference[i] - closest[i]).norm();
            assert!(lag > 0.0);
            assert!((e.robot_along_track_m[i] - lag).abs() < 1e-12);
        }
        assert!((e.payload_com_m - 0.2).abs() < 1e-12);
        assert_eq!(e.payload_orientation_deg, 0.0);
        // The telemetry shows the same step.
        assert_eq!(exec.view.robot_cross_track_m, Some(e.robot_m));
        assert_eq!(exec.view.robot_along_track_m, Some(e.robot_along_track_m));
    }

    /// The line executor flown from 10 s through preflight, streaming and OFFBOARD to
    /// following, the team held at its start; the time of the last tick.
    fn fly_to_following(exec: &mut MissionExecutor) -> f64 {
        let start = exec.follower.at(0.0);
        let dt_s = 1.0 / Config::default().control.rate_hz;
        let mut t_s = 10.0;
        let armed = team(Px4Mode::Position, true);
        let offboard = team(Px4Mode::Offboard, true);
        while exec.phase() != MissionPhase::Following && t_s < 20.0 {
            let vehicles = match exec.phase() {
                MissionPhase::EnteringOffboard => &offboard,
                _ => &armed,
            };
            preflight_tick(exec, t_s, vehicles, &start);
            t_s += dt_s;
        }
        assert_eq!(exec.phase(), MissionPhase::Following, "{:?}", exec.reason);
        t_s - dt_s
    }

    #[test]
    fn a_cable_measured_slack_for_the_persistence_holds_the_team() {
        let config = Config::default();
        let dt_s = 1.0 / config.control.rate_hz;
        let persistence_s = config.failsafe.persistence_s;
        let mut exec = line_executor();
        let mut t_s = fly_to_following(&mut exec);
        // The payload measured 0.1 m above its start, the robots where they were: every cable
        // is shorter than its length, the first one named.
        let robots = exec.follower.at(0.0);
        let mut raised = exec.route.pose_at(0.0);
        raised.position_m.z += 0.1;
        let offboard = team(Px4Mode::Offboard, true);
        let tick = |exec: &mut MissionExecutor, t_s: f64| {
            let mut mocap = MocapState::new(&config);
            capture(&mut mocap, t_s, &raised, &robots);
            exec.tick(t_s, &offboard, &mocap, &mut Vec::new());
        };
        t_s += dt_s;
        let first_s = t_s;
        while t_s < first_s + persistence_s - 0.5 * dt_s {
            tick(&mut exec, t_s);
            assert_eq!(exec.phase(), MissionPhase::Following, "at {t_s} s");
            t_s += dt_s;
        }
        tick(&mut exec, first_s + persistence_s);
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        let Some(HoldReason::Failsafe(FailsafeReason::CableSlack {
            cable,
            distance_m,
            length_m,
            tolerance_m,
        })) = exec.reason.clone()
        else {
            panic!("{:?}", exec.reason);
        };
        assert_eq!(cable, 0);
        let attachment = exec.payload.attachments_world(&raised)[0];
        assert!((distance_m - (robots[0] - attachment).norm()).abs() < 1e-6);
        assert!(distance_m < length_m - tolerance_m);
        assert_eq!(length_m, exec.payload.cable_lengths_m()[0]);
        assert_eq!(tolerance_m, config.failsafe.slack_tolerance_m);
    }

    #[test]
    fn a_step_shows_the_cones_only_of_an_equilibrium_with_a_margin_and_finite_coordinates() {
        let mut exec = line_executor();
        let pose = exec.route.pose_at(0.0);
        let q = exec.follower.at(0.0);
        let finite = EquilibriumView {
            pose: Some(pose),
            eta: [[0.3, 0.4, 0.5]; 3],
            margin: 0.3,
            tensions_n: [1.0; 3],
        };
        let shown = |exec: &mut MissionExecutor, eq: EquilibriumView| {
            exec.view.equilibrium = Some(eq);
            let sample = exec.step_sample(1.0, MissionPhase::Following, &pose, &q, None);
            (sample.cone_margin, sample.cone_min)
        };
        assert_eq!(shown(&mut exec, finite), (Some(0.3), Some([0.3; 3])));
        // Not rigid (NaN margin), or a coordinate not finite: no cones shown (JSON has no NaN).
        let no_margin = EquilibriumView {
            margin: f64::NAN,
            ..finite
        };
        assert_eq!(shown(&mut exec, no_margin), (None, None));
        let mut no_eta = finite;
        no_eta.eta[1][2] = f64::INFINITY;
        assert_eq!(shown(&mut exec, no_eta), (None, None));
    }

    #[test]
    fn the_planned_pose_interpolates_between_waypoints_and_holds_at_the_ends() {
        let exec = line_executor();
        let plan = exec.route.plan().unwrap();
        let n = plan.waypoints.len();
        let pose = |k: usize| plan.waypoints[k].pose.to_pose();
        let close = |a: &Pose, b: &Pose| {
            (a.position_m - b.position_m).norm() < 1e-12
                && rotation_angle_between(&a.world_from_body, &b.world_from_body) < 1e-9
        };
        // Halfway between waypoints 1 and 2: the mean position, the attitude halfway.
        let mid = planned_pose_at(plan, 1.5);
        let want = (pose(1).position_m + pose(2).position_m) * 0.5;
        assert!((mid.position_m - want).norm() < 1e-12);
        let (ra, rb) = (pose(1).world_from_body, pose(2).world_from_body);
        let half = rotation_angle_between(&ra, &rb) / 2.0;
        assert!((rotation_angle_between(&ra, &mid.world_from_body) - half).abs() < 1e-9);
        // At and past the ends (and for a progress that is not a number): the end waypoints.
        assert!(close(&planned_pose_at(plan, (n - 1) as f64), &pose(n - 1)));
        assert!(close(&planned_pose_at(plan, 1e9), &pose(n - 1)));
        assert!(close(&planned_pose_at(plan, -3.0), &pose(0)));
        assert!(close(&planned_pose_at(plan, f64::NAN), &pose(0)));
    }

    #[test]
    fn a_ground_mission_held_before_its_flight_streams_hold_setpoints_to_vehicles_in_offboard() {
        // The executor's own failsafe holds a ground mission whose state machine is not flying
        // yet (still in preflight here) as the hover start does: the mission is final with
        // its holds pending, and each tick streams hold setpoints to the vehicles heard in
        // OFFBOARD instead of stepping the state machine.
        let mut config = Config::default();
        config.mission.start = crate::config::MissionStart::Ground;
        let mut exec = line_executor_with(config.clone());
        assert!(exec.starts_on_ground());
        let reason = FailsafeReason::MotionCaptureLost { bodies: vec![] };
        exec.failsafe(reason, 1.0);
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
        let mocap = seen_at_start(&exec, &config, 2.0);
        let mut out = Vec::new();
        exec.tick(2.0, &team(Px4Mode::Offboard, true), &mocap, &mut out);
        assert_eq!(setpointed(&out), [0, 1, 2], "{out:?}");
        assert_eq!(exec.phase(), MissionPhase::Failsafe);
    }

    #[test]
    fn the_status_counts_the_plans_waypoints() {
        let exec = line_executor();
        let n = exec.route.plan().unwrap().waypoints.len();
        assert!(n > 1, "{n}");
        assert_eq!(exec.status().waypoints, n);
        let adopted = Route::Adopted {
            payload: exec.route.pose_at(0.0),
        };
        assert_eq!(adopted.waypoints(), 0);
        // A planned mission is no recovery; one flying an adopted team is.
        let mut exec = exec;
        assert!(!exec.is_recovery());
        exec.route = adopted;
        assert!(exec.is_recovery());
    }

    #[test]
    fn the_reference_is_the_equilibrium_of_the_planned_configuration() {
        // Between two waypoints the robots are on the straight line in R^9; the payload's
        // reference is where that configuration hangs it, which is the plan's pose at the
        // waypoints and the direct problem's answer in between.
        let mut exec = line_executor();
        let plan = exec.route.plan().unwrap().clone();
        for k in [0usize, 3] {
            let (pose, kind) = exec.reference_at(k as f64);
            assert_eq!(kind, ReferenceKind::Equilibrium);
            let want = plan.waypoints[k].pose.to_pose();
            assert!(
                (pose.position_m - want.position_m).norm() < 1e-6,
                "waypoint {k}"
            );
        }
        let s = 2.5;
        let (pose, kind) = exec.reference_at(s);
        assert_eq!(kind, ReferenceKind::Equilibrium);
        let q = exec.follower.at(s);
        let eq = DirectSolver::new(&exec.payload)
            .solve_socp(&q)
            .unwrap()
            .equilibrium
            .unwrap();
        let socp = eq.pose.unwrap();
        assert!((pose.position_m - socp.position_m).norm() < 1e-6);
        assert!(rotation_angle_between(&pose.world_from_body, &socp.world_from_body) < 1e-6);
    }
}
