//! Closed-loop kinematic tests of the per-robot law (eq. 15) under the quasi-static model.
//!
//! Point robots are integrated with their commanded velocities (Euler, dt = 0.05 s: the paper's
//! 20 Hz); at every step the payload hangs where the direct solver (Clarabel SOCP) puts it, its
//! velocity comes from [`VelocityEstimator`] fed with the solver's poses, and each robot's law
//! sees only its own position, its goal and the payload. Every step checks the cone margin and
//! the rigidity of the solved pose (the relaxation is tight only inside the cones).
//!
//! The error measure is the corrected Lyapunov function `V_K = 1/2 sum_i q_e^T K q_e`: (12)
//! makes it non-increasing; the paper's `1/2 |q_e|^2` is the same for the default `K = I`.

use nalgebra::Rotation3;
use skyhook::config::Config;
use skyhook::control::{
    LawSettings, LawStatus, PathFollower, PayloadState, PayloadTwist, RobotCommand, RobotLaw,
    RobotState, VelocityEstimator,
};
use skyhook::mechanics::cone::cone_report;
use skyhook::mechanics::feasibility::{Limits, VehicleLimits, check_inverse, check_q_m};
use skyhook::mechanics::inverse::{InverseParams, solve_inverse};
use skyhook::mechanics::{DirectSolver, Payload, Pose, Vec3};
use skyhook::planning::{self, Metric, PlanOptions, Trajectory};

const DT: f64 = 0.05;

/// The smallest cone margin the guarded law may reach: delta (0.05) less 0.01. The look-ahead
/// guard keeps the law's own prediction at delta; the solved payload then moves a little
/// (measured minima 0.0459 to 0.0485 with the look-ahead, 0.0429 with the paper's guard, 0.0442
/// in the 180 deg stall, 0.0629 on the circle).
const GUARD_FLOOR: f64 = 0.04;

type Config9 = [Vec3; 3];

/// The robots holding `pose` with free parameters `params`; panics unless it is in Q_M.
fn configuration(cfg: &Config, pose: &Pose, params: [f64; 3]) -> Config9 {
    let payload = Payload::from_config(&cfg.payload);
    let out = solve_inverse(&payload, pose, &InverseParams::from_array(params)).unwrap();
    let limits = Limits {
        limits: &cfg.limits,
        workspace: &cfg.workspace,
    };
    let v = check_inverse(
        &out,
        limits,
        &VehicleLimits::from_config(&cfg.limits, &cfg.vehicle),
    );
    assert!(v.is_empty(), "{pose:?} {params:?}: {v:?}");
    out.solution().unwrap().robots_m
}

/// One closed-loop step's record.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// V_K before the step (m^2/s).
    v_k: f64,
    /// Cone margin of the solved pose before the step.
    margin: f64,
    rigid: bool,
    /// The pose the direct solver found.
    pose: Pose,
    commands: [RobotCommand; 3],
}

struct Team {
    solver: DirectSolver,
    laws: [RobotLaw; 3],
    estimator: VelocityEstimator,
    gain: Vec3,
    q: Config9,
    t_us: u64,
    /// Feed the laws a payload at rest instead of the estimate (the paper's (14) without the
    /// payload-motion terms), for comparison.
    ignore_payload_motion: bool,
}

impl Team {
    fn new(cfg: &Config, settings: LawSettings, start: Config9) -> Team {
        let payload = Payload::from_config(&cfg.payload);
        Team {
            solver: DirectSolver::new(&payload),
            laws: [0, 1, 2].map(|i| RobotLaw::new(i, settings).unwrap()),
            estimator: VelocityEstimator::new(cfg.control.velocity_filter_s, cfg.mocap.timeout_s)
                .unwrap(),
            gain: Vec3::from(settings.gain_k),
            q: start,
            t_us: 0,
            ignore_payload_motion: false,
        }
    }

    fn v_k(&self, goal: &Config9) -> f64 {
        (0..3)
            .map(|i| {
                let e = goal[i] - self.q[i];
                0.5 * e.dot(&self.gain.component_mul(&e))
            })
            .sum()
    }

    fn step(&mut self, goal: &Config9) -> Step {
        let rep = self.solver.solve(&self.q).unwrap();
        let eq = rep.equilibrium.expect("the robots always hold the payload");
        let pose = eq.pose.expect("a non-degenerate triangle");
        self.estimator.push(self.t_us, &pose);
        let twist = if self.ignore_payload_motion {
            PayloadTwist::default()
        } else {
            self.estimator.twist_or_rest()
        };
        let payload = PayloadState {
            attachments_m: eq.attachments_m,
            com_m: pose.position_m,
            twist,
        };
        let v_k = self.v_k(goal);
        let commands = [0, 1, 2].map(|i| {
            self.laws[i]
                .update(
                    &RobotState {
                        position_m: self.q[i],
                        desired_m: goal[i],
                        payload,
                    },
                    DT,
                )
                .unwrap()
        });
        for (q, c) in self.q.iter_mut().zip(&commands) {
            *q += c.velocity_m_s * DT;
        }
        self.t_us += (DT * 1e6) as u64;
        Step {
            v_k,
            margin: eq.cone.margin,
            rigid: eq.rigid(),
            pose,
            commands,
        }
    }

    fn run(&mut self, goal: &Config9, steps: usize) -> Vec<Step> {
        (0..steps).map(|_| self.step(goal)).collect()
    }

    fn error_m(&self, goal: &Config9) -> f64 {
        (0..3)
            .map(|i| (goal[i] - self.q[i]).norm_squared())
            .sum::<f64>()
            .sqrt()
    }
}

/// Every step: cone margin >= [`GUARD_FLOOR`] and a rigid pose; V_K never increases.
fn assert_safe_and_monotone(log: &[Step], what: &str) {
    for (k, s) in log.iter().enumerate() {
        assert!(
            s.margin >= GUARD_FLOOR,
            "{what}: step {k} cone margin {}",
            s.margin
        );
        assert!(s.rigid, "{what}: step {k} the relaxed pose is not rigid");
        if k > 0 {
            let prev = log[k - 1].v_k;
            assert!(
                s.v_k <= prev + 1e-12 * (1.0 + prev),
                "{what}: V_K rose from {prev} to {} at step {k}",
                s.v_k
            );
        }
    }
}

/// The payload's pose equals `want` (1e-4 m, 1e-4 rad).
fn assert_payload_at(pose: &Pose, want: &Pose) {
    let d = (pose.position_m - want.position_m).norm();
    let a = skyhook::frames::rotation_angle_between(&pose.world_from_body, &want.world_from_body);
    assert!(d < 1e-4 && a < 1e-4, "payload off by {d} m and {a} rad");
}

fn min_margin(log: &[Step]) -> f64 {
    log.iter().map(|s| s.margin).fold(f64::INFINITY, f64::min)
}

fn constrained_steps(log: &[Step]) -> usize {
    log.iter()
        .filter(|s| s.commands.iter().any(|c| !c.active.is_empty()))
        .count()
}

#[test]
fn point_to_point_converges_monotonically_inside_the_cones() {
    let cfg = Config::default();
    let start_pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
    // Translate, tilt and turn by 103 deg to a configuration close to its cone boundaries
    // (cone margin 0.055 against delta = 0.05).
    let goal_pose = Pose::from_euler(Vec3::new(0.4, 0.3, 1.2), 0.15, -0.1, 1.8);
    let start = configuration(&cfg, &start_pose, [-0.4, -0.3, -0.3]);
    let goal = configuration(&cfg, &goal_pose, [-0.1, -0.1, 0.0]);
    // The default K = I and a non-uniform diagonal K (for which only V_K is monotone).
    for gain_k in [[1.0, 1.0, 1.0], [1.5, 0.5, 2.0]] {
        let mut settings = LawSettings::from_config(&cfg.control, &cfg.limits);
        settings.gain_k = gain_k;
        let mut team = Team::new(&cfg, settings, start);
        let log = team.run(&goal, 800);
        let what = format!("K = {gain_k:?}");
        assert_safe_and_monotone(&log, &what);
        assert!(
            constrained_steps(&log) > 0,
            "{what}: the cone guards never acted"
        );
        let err = team.error_m(&goal);
        assert!(err < 1e-4, "{what}: error {err} m after 40 s");
        // The payload ends where the inverse problem put it.
        assert_payload_at(&team.step(&goal).pose, &goal_pose);
        println!(
            "{what}: min cone margin {:.4}, {} constrained steps, error {err:.1e} m",
            min_margin(&log),
            constrained_steps(&log)
        );
    }
}

/// The start of Sect. 6.2.3 and its goal rotated by `deg` about the vertical through C.
fn rotated_case(cfg: &Config, deg: f64) -> (Pose, Config9, Pose, Config9) {
    let start_pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
    let start = configuration(cfg, &start_pose, [-0.4, -0.3, -0.3]);
    let rot = Rotation3::from_axis_angle(&Vec3::z_axis(), deg.to_radians());
    let c = start_pose.position_m;
    let goal = start.map(|q| c + rot * (q - c));
    let goal_pose = Pose {
        position_m: c,
        world_from_body: rot * start_pose.world_from_body,
    };
    (start_pose, start, goal_pose, goal)
}

#[test]
fn rotation_by_120_deg_about_the_vertical() {
    let cfg = Config::default();
    let payload = Payload::from_config(&cfg.payload);
    let (start_pose, start, goal_pose, goal) = rotated_case(&cfg, 120.0);
    assert_eq!(check_inverse_of(&cfg, &goal, &goal_pose), 0);

    // The straight line in R^9 leaves the cones: measured against the payload turned by the same
    // fraction of 120 deg, and by the direct solver, whose relaxation stops being rigid.
    let mut solver = DirectSolver::new(&payload);
    let (mut min_eta_line, mut non_rigid) = (f64::INFINITY, 0);
    for k in 0..=100 {
        let l = k as f64 / 100.0;
        let q = [0, 1, 2].map(|i| start[i] * (1.0 - l) + goal[i] * l);
        let turned = Pose {
            position_m: start_pose.position_m,
            world_from_body: Rotation3::from_axis_angle(&Vec3::z_axis(), l * 120f64.to_radians()),
        };
        let cone = cone_report(&payload.attachments_world(&turned), &q);
        min_eta_line = min_eta_line.min(cone.margin);
        let eq = solver.solve(&q).unwrap().equilibrium.unwrap();
        if !eq.rigid() {
            non_rigid += 1;
        }
    }
    println!(
        "straight line: min eta {min_eta_line:.3} against the turned payload, \
         {non_rigid}/101 samples without a rigid equilibrium"
    );
    assert!(min_eta_line < -0.1, "{min_eta_line}");
    assert!(non_rigid > 10, "{non_rigid}");

    // The law keeps every eta > 0 and reaches the goal, with the look-ahead guard (default) and
    // with the paper's guard.
    for lookahead in [true, false] {
        let mut settings = LawSettings::from_config(&cfg.control, &cfg.limits);
        settings.cone_lookahead = lookahead;
        let mut team = Team::new(&cfg, settings, start);
        let log = team.run(&goal, 600);
        let what = format!("120 deg, look-ahead {lookahead}");
        assert_safe_and_monotone(&log, &what);
        assert!(constrained_steps(&log) > 10, "{what}");
        let err = team.error_m(&goal);
        assert!(err < 1e-4, "{what}: error {err} m after 30 s");
        let reached = log.iter().position(|s| s.v_k < 0.5 * 1e-4).unwrap();
        assert_payload_at(&team.step(&goal).pose, &goal_pose);
        println!(
            "{what}: min cone margin {:.4}, {} constrained steps, error < 1 cm after {:.2} s, \
             final error {err:.1e} m",
            min_margin(&log),
            constrained_steps(&log),
            reached as f64 * DT
        );
    }

    // Without the payload-motion terms of (14) (dp_i/dt, dA_i/dt taken as zero) the same team
    // stalls part way: the robots on their cone faces must ride along with the turning payload.
    let settings = LawSettings::from_config(&cfg.control, &cfg.limits);
    let mut team = Team::new(&cfg, settings, start);
    team.ignore_payload_motion = true;
    let log = team.run(&goal, 600);
    assert_safe_and_monotone(&log, "120 deg, payload motion ignored");
    let err = team.error_m(&goal);
    let yaw = team.step(&goal).pose.euler().2.to_degrees();
    println!(
        "120 deg, payload motion ignored: stops with error {err:.2} m at payload yaw {yaw:.1} deg"
    );
    assert!(err > 0.5, "{err}");
}

/// Number of violated Q_M constraints of a configuration held at `pose`.
fn check_inverse_of(cfg: &Config, q: &Config9, pose: &Pose) -> usize {
    let payload = Payload::from_config(&cfg.payload);
    let p = payload.attachments_world(pose);
    let tensions = skyhook::mechanics::statics::equilibrium_tensions(
        &p,
        q,
        &pose.position_m,
        payload.weight_n(),
    );
    let mut v = Vec::new();
    let limits = Limits {
        limits: &cfg.limits,
        workspace: &cfg.workspace,
    };
    let vehicle = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
    let cone = cone_report(&p, q);
    check_q_m(q, &p, &tensions.tensions_n, &cone, limits, &vehicle, &mut v);
    v.len()
}

#[test]
fn rotation_by_180_deg_stops_in_the_invariant_set() {
    // Turning by 180 deg sends every robot straight through the payload's middle: by symmetry
    // each one meets two cone faces with -u* inside the cone of their normals, where the only
    // admissible velocity that does not increase its error is zero. The team converges to that
    // invariant set (paper Sect. 4) instead of the goal, keeping every eta > 0.
    let cfg = Config::default();
    let (_, start, _, goal) = rotated_case(&cfg, 180.0);
    let settings = LawSettings::from_config(&cfg.control, &cfg.limits);
    let mut team = Team::new(&cfg, settings, start);
    let log = team.run(&goal, 2400);
    for (k, s) in log.iter().enumerate() {
        assert!(s.margin >= GUARD_FLOOR && s.rigid, "step {k}: {}", s.margin);
        // (12) holds: V_K rises at most by the Euler step's second-order term
        // dt^2/2 sum |u|^2, plus the QP's KKT tolerance (1e-9 relative) times dt |K q_e|.
        if k > 0 {
            let prev = &log[k - 1];
            let u2: f64 = prev
                .commands
                .iter()
                .map(|c| c.velocity_m_s.norm_squared())
                .sum();
            let bound = 0.5 * DT * DT * u2 + 1e-9 * DT * (1.0 + prev.v_k);
            assert!(
                s.v_k <= prev.v_k + bound,
                "step {k}: V_K {} -> {}",
                prev.v_k,
                s.v_k
            );
        }
    }
    let last = team.step(&goal);
    for (i, c) in last.commands.iter().enumerate() {
        assert_eq!(c.status, LawStatus::Stalled, "robot {i}: {c:?}");
        assert!(c.active.cone[0] && c.active.cone[1], "robot {i}: {c:?}");
        assert!(c.eta.min() > 0.0);
    }
    let err = team.error_m(&goal);
    assert!(err > 2.0, "{err}");
    let (_, _, yaw) = last.pose.euler();
    println!(
        "180 deg: stalled with error {err:.3} m, cone margin {:.4}, payload at {:.3?} yaw {:.1} deg, \
         robots at {:.3?}, eta {:.3?}",
        last.margin,
        last.pose.position_m.as_slice(),
        yaw.to_degrees(),
        team.q.map(|q| [q.x, q.y, q.z]),
        last.commands.map(|c| [c.eta.x, c.eta.y, c.eta.z]),
    );
}

#[test]
fn follows_the_papers_circle_in_r9() {
    // Sect. 6.2.1, planned by the real planner with the distance metric (one loop; the path
    // returns to its start).
    let cfg = Config::default();
    let trajectory = Trajectory::example("circle").unwrap();
    let options = PlanOptions::from_config(&cfg.planner, Metric::Distance);
    let plan = planning::plan(&cfg, &trajectory, &options).unwrap();
    let poses: Vec<Pose> = plan.waypoints.iter().map(|w| w.pose.to_pose()).collect();
    let waypoints: Vec<Config9> = plan
        .waypoints
        .iter()
        .map(|w| w.robots.map(Vec3::from))
        .collect();
    let mut follower = PathFollower::from_config(waypoints.clone(), &cfg.control).unwrap();
    let settings = LawSettings::from_config(&cfg.control, &cfg.limits);
    let mut team = Team::new(&cfg, settings, waypoints[0]);
    let mut feasible = in_q_m(&cfg);
    let run = follow(&mut team, &mut follower, &mut feasible, 4000, Some(&poses));
    println!(
        "circle: {} steps ({:.1} s), {} sweeps, min cone margin {:.4}, RMS robot distance to \
         q(s*) {:.4} m, RMS payload error at waypoints {:.4} m",
        run.steps,
        run.steps as f64 * DT,
        run.swept,
        run.min_margin,
        run.rms_robot_m,
        run.rms_payload_m
    );
    assert!(
        run.finished,
        "did not finish: progress {}",
        follower.progress()
    );
    assert!(run.rms_robot_m < 0.05, "{}", run.rms_robot_m);
    assert!(run.rms_payload_m < 0.05, "{}", run.rms_payload_m);
}

/// Q_M as the follower's sweep sees it: where the payload would hang for `q` (direct solver), it
/// is rigid and in Q_M (tensions, cones by delta, separation, workspace, vehicle limits).
fn in_q_m(cfg: &Config) -> impl FnMut(&Config9) -> bool + '_ {
    let mut solver = DirectSolver::new(&Payload::from_config(&cfg.payload));
    let mut violations = Vec::new();
    let vehicle = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
    move |q: &Config9| match solver.solve(q).ok().and_then(|r| r.equilibrium) {
        Some(eq) if eq.rigid() => {
            let limits = Limits {
                limits: &cfg.limits,
                workspace: &cfg.workspace,
            };
            check_q_m(
                q,
                &eq.attachments_m,
                &eq.tensions_n,
                &eq.cone,
                limits,
                &vehicle,
                &mut violations,
            );
            violations.is_empty()
        }
        _ => false,
    }
}

struct FollowRun {
    steps: usize,
    swept: usize,
    finished: bool,
    min_margin: f64,
    rms_robot_m: f64,
    rms_payload_m: f64,
}

/// Path following closed loop: follower goal -> per-robot laws -> Euler, until the follower has
/// finished and the team is within 1 mm of the last waypoint. Checks at every step that the
/// progress never goes back, the goal is feasible, and the cone margin stays positive.
fn follow(
    team: &mut Team,
    follower: &mut PathFollower,
    feasible: &mut impl FnMut(&Config9) -> bool,
    max_steps: usize,
    poses: Option<&[Pose]>,
) -> FollowRun {
    let last = *follower.waypoints().last().unwrap();
    let mut run = FollowRun {
        steps: 0,
        swept: 0,
        finished: false,
        min_margin: f64::INFINITY,
        rms_robot_m: 0.0,
        rms_payload_m: 0.0,
    };
    let (mut last_s, mut sq_payload, mut n_payload) = (0.0, 0.0, 0);
    while run.steps < max_steps {
        let target = follower.update(&team.q, DT, &mut *feasible).unwrap();
        assert!(target.s_closest >= last_s, "progress went back");
        assert!(target.goal_feasible);
        last_s = target.s_closest;
        run.swept += target.swept as usize;
        let s = team.step(&target.goal_m);
        assert!(
            s.margin >= GUARD_FLOOR && s.rigid,
            "step {}: margin {}",
            run.steps,
            s.margin
        );
        run.min_margin = run.min_margin.min(s.margin);
        // Tracking: the robots against the path point they are at, the payload against the
        // planned pose when the team passes a waypoint.
        let on_path = follower.at(target.s_closest);
        run.rms_robot_m += (0..3)
            .map(|i| (team.q[i] - on_path[i]).norm_squared())
            .sum::<f64>()
            / 3.0;
        let k = target.s_closest.round() as usize;
        if let Some(poses) = poses
            && (target.s_closest - k as f64).abs() < 0.05
        {
            sq_payload += (s.pose.position_m - poses[k].position_m).norm_squared();
            n_payload += 1;
        }
        run.steps += 1;
        if target.finished && team.error_m(&last) < 1e-3 {
            run.finished = true;
            break;
        }
    }
    run.rms_robot_m = (run.rms_robot_m / run.steps as f64).sqrt();
    run.rms_payload_m = (sq_payload / n_payload.max(1) as f64).sqrt();
    run
}

#[test]
fn follows_a_path_across_an_infeasible_stretch() {
    // Sect. 5.2 with 6.2.3: a two-waypoint plan whose straight segment leaves Q_M. The follower
    // sweeps its goal past the infeasible stretch (to the far waypoint) and the law finds the
    // way around.
    let cfg = Config::default();
    let (_, start, _, goal) = rotated_case(&cfg, 120.0);
    let mut follower = PathFollower::from_config(vec![start, goal], &cfg.control).unwrap();
    let settings = LawSettings::from_config(&cfg.control, &cfg.limits);
    let mut team = Team::new(&cfg, settings, start);
    let mut feasible = in_q_m(&cfg);
    let run = follow(&mut team, &mut follower, &mut feasible, 2000, None);
    println!(
        "across an infeasible stretch: {} steps ({:.1} s), {} swept goals, min cone margin {:.4}",
        run.steps,
        run.steps as f64 * DT,
        run.swept,
        run.min_margin
    );
    assert!(run.swept > 0);
    assert!(run.finished, "progress {}", follower.progress());
}

#[test]
fn a_goal_below_the_attachment_point_stops_the_robot_on_its_eta_3_guard() {
    // Robot 0's goal is pushed 2 cable lengths straight down, below its attachment point: the
    // way there crosses the payload plane (eta_03 < 0). Only the eta_03 row of (13) stands in
    // the way (going straight down leaves eta_01 and eta_02 unchanged). The payload is held
    // still, so the law alone decides where the robot stops.
    let cfg = Config::default();
    let payload = Payload::from_config(&cfg.payload);
    let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 1.0), 0.05, -0.05, 0.3);
    let start = configuration(&cfg, &pose, [-0.4, -0.3, -0.3]);
    let p = payload.attachments_world(&pose);
    let state = PayloadState::new(&payload, &pose, PayloadTwist::default());
    let delta = cfg.limits.cone_delta;
    for lookahead in [true, false] {
        let mut settings = LawSettings::from_config(&cfg.control, &cfg.limits);
        settings.cone_lookahead = lookahead;
        let mut law = RobotLaw::new(0, settings).unwrap();
        let goal = start[0] - Vec3::z() * 2.0 * payload.cable_lengths_m()[0];
        assert!(goal.z < p[0].z);
        // The paper's guard acts once eta_03 < delta: it may overshoot delta by one step.
        let a_inv = skyhook::mechanics::cone::cone_matrix(&p, 0)
            .try_inverse()
            .unwrap();
        let overshoot = if lookahead {
            1e-9
        } else {
            a_inv.row(2).norm() * settings.max_speed_m_s * DT
        };
        let mut q = start[0];
        let mut last = None;
        for k in 0..400 {
            let cmd = law
                .update(
                    &RobotState {
                        position_m: q,
                        desired_m: goal,
                        payload: state,
                    },
                    DT,
                )
                .unwrap();
            q += cmd.velocity_m_s * DT;
            let robots = [q, start[1], start[2]];
            let eta_3 = cone_report(&p, &robots).eta[0][2];
            assert!(
                eta_3 >= delta - overshoot,
                "look-ahead {lookahead}, step {k}: eta_03 {eta_3} below delta {delta}"
            );
            last = Some((cmd, eta_3));
        }
        let (cmd, eta_3) = last.unwrap();
        // On the eta_03 face: that row active and the robot at eta_03 = delta, sliding along
        // the (tilted) payload plane at most, never through it.
        assert!(cmd.active.cone[2], "look-ahead {lookahead}: {cmd:?}");
        assert!(
            matches!(cmd.status, LawStatus::Constrained | LawStatus::Stalled),
            "look-ahead {lookahead}: {cmd:?}"
        );
        assert!(cmd.eta_rate[2] >= -1e-12, "look-ahead {lookahead}: {cmd:?}");
        assert!(
            (eta_3 - delta).abs() <= overshoot.max(1e-9),
            "look-ahead {lookahead}: stopped at eta_03 {eta_3}"
        );
        assert!(
            q.z > p[0].z,
            "look-ahead {lookahead}: crossed the payload plane"
        );
        println!("look-ahead {lookahead}: stopped at eta_03 = {eta_3:.6} (delta {delta})");
    }
}
