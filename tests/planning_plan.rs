//! The planner (paper Sect. 5.1, issue 12): every planned pose re-checked from scratch (Q_M,
//! stability, the densified poses, the robot-step bound), the two metrics against each other
//! on the circle and the line, determinism, and the infeasible-pose errors.

use skyhook::config::{Config, GRAVITY_M_S2};
use skyhook::mechanics::cone::cone_report;
use skyhook::mechanics::stability::stability;
use skyhook::mechanics::statics::equilibrium_tensions;
use skyhook::mechanics::{DirectSolver, DirectStatus, Payload, Vec3, ViolationKind};
use skyhook::planning::{
    Metric, Plan, PlanError, PlanOptions, Selection, Trajectory, Waypoint, densify, plan,
};

fn options(metric: Metric, samples: usize, seed: u64) -> PlanOptions {
    PlanOptions {
        metric,
        samples,
        seed,
    }
}

fn v(a: [f64; 3]) -> Vec3 {
    Vec3::from(a)
}

/// Re-derives every planned pose's feasibility from the robots and the pose alone: cable
/// lengths, statics by pseudo-inverse, tension limits, cones, separation, workspace, the vehicle
/// constraints, stability, the direct SOCP finding the planned pose again, and the robot-step
/// bound from the previous pose.
fn recheck(cfg: &Config, trajectory: &Trajectory, plan: &Plan) {
    let payload = Payload::from_config(&cfg.payload);
    let lim = &cfg.limits;
    let mut direct = DirectSolver::new(&payload);
    let poses = densify(trajectory, cfg).unwrap();
    assert_eq!(plan.waypoints.len(), poses.len());
    assert_eq!(plan.trajectory_waypoints, trajectory.waypoints.len());
    let mut path = [0.0; 3];
    for (k, (dense, planned)) in poses.iter().zip(&plan.waypoints).enumerate() {
        let ctx = format!("{} plan, pose {k}", plan.metric.name());
        assert_eq!(planned.index, k);
        assert_eq!(planned.pose, dense.pose, "{ctx}");
        assert_eq!(
            planned.trajectory_waypoint, dense.trajectory_waypoint,
            "{ctx}"
        );
        assert_eq!(planned.trajectory_s, dense.trajectory_s, "{ctx}");
        assert_eq!(
            (planned.time_s, planned.speed_m_s),
            (dense.time_s, dense.speed_m_s)
        );
        if dense.is_waypoint() {
            assert_eq!(
                planned.pose,
                trajectory.waypoints[dense.trajectory_waypoint].pose
            );
        }
        let pose = dense.pose.to_pose();
        let q = planned.robots.map(v);
        let p = payload.attachments_world(&pose);
        // Cables taut at their free length.
        for i in 0..3 {
            let len = (q[i] - p[i]).norm();
            assert!(
                (len - payload.cable_lengths_m()[i]).abs() < 1e-9,
                "{ctx}: cable {i} {len}"
            );
            assert!((v(planned.attachments[i]) - p[i]).norm() < 1e-12, "{ctx}");
        }
        // Statics: the pseudo-inverse tensions balance gravity and match the plan.
        let t = equilibrium_tensions(&p, &q, &pose.position_m, payload.weight_n());
        assert!(t.residual < 1e-9, "{ctx}: residual {}", t.residual);
        for i in 0..3 {
            assert!(
                (t.tensions_n[i] - planned.tensions[i]).abs() < 1e-9,
                "{ctx}: {t:?}"
            );
            assert!(
                t.tensions_n[i] > 0.0 && t.tensions_n[i] <= lim.max_tension_n,
                "{ctx}"
            );
        }
        // Cone constraints with margin.
        let cone = cone_report(&p, &q);
        assert!(
            cone.margin >= lim.cone_delta,
            "{ctx}: cone margin {}",
            cone.margin
        );
        assert!((cone.margin - planned.cone_margin).abs() < 1e-12, "{ctx}");
        // Separation and workspace.
        for a in 0..3 {
            assert!(
                cfg.workspace.contains(planned.robots[a]),
                "{ctx}: robot {a} outside"
            );
            for b in a + 1..3 {
                assert!(
                    (q[a] - q[b]).norm() >= lim.min_separation_m,
                    "{ctx}: {a}-{b}"
                );
            }
        }
        // Vehicle constraints, from their definitions.
        let top = p.iter().map(|x| x.z).fold(f64::NEG_INFINITY, f64::max);
        for i in 0..3 {
            assert!(
                q[i].z - top >= lim.min_payload_clearance_m,
                "{ctx}: clearance {i}"
            );
            let u = (q[i] - p[i]).normalize();
            let f = Vec3::z() * cfg.vehicle.mass_kg * GRAVITY_M_S2 + u * t.tensions_n[i];
            assert!(
                f.norm() <= lim.max_hover_thrust_fraction * cfg.vehicle.f_max_n,
                "{ctx}"
            );
            let tilt = (f.x.hypot(f.y) / f.z).atan();
            assert!(
                f.z > 0.0 && tilt <= lim.max_hover_tilt_rad,
                "{ctx}: tilt {i} {tilt}"
            );
        }
        // Stable, and the reported measures are those of this configuration.
        let st = stability(&payload, &pose, &q, &t.tensions_n);
        assert!(st.eig_min() > 0.0, "{ctx}: eig_min {}", st.eig_min());
        assert!((st.eig_min() - planned.eig_min).abs() < 1e-9, "{ctx}");
        for (a, b) in st
            .natural_frequencies_hz
            .iter()
            .zip(planned.natural_frequencies_hz)
        {
            assert!(a.is_finite() && (a - b).abs() < 1e-9, "{ctx}");
        }
        // A second solver: the SOCP of Problem 4 puts the payload back at the planned pose.
        let rep = direct.solve(&q).unwrap();
        assert_eq!(rep.status, DirectStatus::Solved, "{ctx}");
        let eq = rep.equilibrium.unwrap();
        assert!(eq.rigid() && eq.unique(), "{ctx}: {eq:?}");
        for ((found, planned_p), (tf, t0)) in eq
            .attachments_m
            .iter()
            .zip(&p)
            .zip(eq.tensions_n.iter().zip(&t.tensions_n))
        {
            assert!((found - planned_p).norm() < 1e-5, "{ctx}: direct {eq:?}");
            assert!((tf - t0).abs() < 1e-4, "{ctx}: direct {eq:?}");
        }
        // The metric value is D of the chosen configuration.
        let prev = k.checked_sub(1).map(|j| plan.waypoints[j].robots.map(v));
        match (plan.metric, prev) {
            (Metric::Distance, None) => {
                assert_eq!(planned.selection, Selection::MaxConeMargin);
                assert_eq!(planned.metric_value, None);
            }
            (Metric::Distance, Some(prev)) => {
                let d = (0..3)
                    .map(|i| (q[i] - prev[i]).norm_squared())
                    .sum::<f64>()
                    .sqrt();
                assert_eq!(planned.selection, Selection::MinDistance);
                assert!((planned.metric_value.unwrap() - d).abs() < 1e-12, "{ctx}");
            }
            (Metric::Frequency, _) => {
                assert_eq!(planned.selection, Selection::MaxFrequency);
                assert!(
                    (planned.metric_value.unwrap() + st.natural_frequencies_hz[0]).abs() < 1e-9,
                    "{ctx}"
                );
            }
        }
        // Every robot within the step bound of its previous position.
        if let Some(prev) = prev {
            for i in 0..3 {
                let step = (q[i] - prev[i]).norm();
                assert!(
                    step <= cfg.planner.max_robot_step_m,
                    "{ctx}: robot {i} {step} m"
                );
                assert!((planned.step_m[i] - step).abs() < 1e-12, "{ctx}");
                path[i] += step;
            }
        } else {
            assert_eq!(planned.step_m, [0.0; 3]);
        }
        assert!(planned.samples_accepted >= 1 && planned.samples_accepted <= planned.samples_tried);
        // Every rejected sample is counted under at least one constraint, at most once under each.
        let n_rejected = planned.samples_tried - planned.samples_accepted;
        let counts: Vec<usize> = planned.rejected.iter().map(|(_, c)| c).collect();
        assert!(
            counts.iter().all(|&c| c <= n_rejected),
            "{ctx}: {:?}",
            planned.rejected
        );
        assert!(
            counts.iter().sum::<usize>() >= n_rejected,
            "{ctx}: {:?}",
            planned.rejected
        );
    }
    let totals = &plan.totals;
    for i in 0..3 {
        assert!(
            (totals.path_length[i] - path[i]).abs() < 1e-9,
            "{:?} vs {path:?}",
            totals
        );
    }
    let min_margin = plan
        .waypoints
        .iter()
        .map(|w| w.cone_margin)
        .fold(f64::INFINITY, f64::min);
    let min_eig = plan
        .waypoints
        .iter()
        .map(|w| w.eig_min)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(totals.min_cone_margin, min_margin);
    assert_eq!(totals.min_eig_min, min_eig);
    let lowest: Vec<f64> = plan
        .waypoints
        .iter()
        .map(|w| w.natural_frequencies_hz[0])
        .collect();
    assert_eq!(
        totals.min_natural_frequency_hz,
        lowest.iter().copied().fold(f64::INFINITY, f64::min)
    );
    let mean = lowest.iter().sum::<f64>() / lowest.len() as f64;
    assert!((totals.mean_natural_frequency_hz - mean).abs() < 1e-12);
    let max_step = plan
        .waypoints
        .iter()
        .flat_map(|w| w.step_m)
        .fold(0.0, f64::max);
    assert_eq!(totals.max_robot_step_m, max_step);
    assert!(max_step <= cfg.planner.max_robot_step_m);
    assert_eq!(
        totals.samples_tried,
        plan.samples_per_waypoint * plan.waypoints.len()
    );
    let accepted: usize = plan.waypoints.iter().map(|w| w.samples_accepted).sum();
    assert_eq!(totals.samples_accepted, accepted);
}

#[test]
fn every_planned_waypoint_passes_the_checks_again() {
    let cfg = Config::default();
    for name in skyhook::planning::EXAMPLES {
        let t = Trajectory::example(name).unwrap();
        for metric in Metric::ALL {
            let p = plan(&cfg, &t, &options(metric, 1000, 3)).unwrap();
            recheck(&cfg, &t, &p);
        }
    }
}

/// The table: `skyhook plan --example E --metric M --samples 2000 --seed 1`.
fn both_plans(cfg: &Config, example: &str) -> (Plan, Plan) {
    let t = Trajectory::example(example).unwrap();
    let dist = plan(cfg, &t, &options(Metric::Distance, 2000, 1)).unwrap();
    let freq = plan(cfg, &t, &options(Metric::Frequency, 2000, 1)).unwrap();
    (dist, freq)
}

#[test]
fn the_frequency_plan_is_stiffer_and_every_robot_step_is_within_the_bound() {
    // Measured (2000 samples, seed 1): lowest natural frequency over the poses, distance vs
    // frequency plan: circle 0.671 vs 0.767 Hz, line 1.000 vs 1.301 Hz (before issue 12, by
    // eig_min(H) and without the bound: 0.626 vs 0.602 Hz and 0.845 vs 0.700 Hz).
    let cfg = Config::default();
    let bound = cfg.planner.max_robot_step_m;
    for example in ["circle", "line"] {
        let (dist, freq) = both_plans(&cfg, example);
        println!(
            "{example}: lowest {:.3} / {:.3} Hz, mean {:.3} / {:.3} Hz, robot path {:.2} / {:.2} m, \
             largest step {:.3} / {:.3} m (distance / frequency)",
            dist.totals.min_natural_frequency_hz,
            freq.totals.min_natural_frequency_hz,
            dist.totals.mean_natural_frequency_hz,
            freq.totals.mean_natural_frequency_hz,
            dist.totals.total_path_length,
            freq.totals.total_path_length,
            dist.totals.max_robot_step_m,
            freq.totals.max_robot_step_m,
        );
        assert!(
            freq.totals.min_natural_frequency_hz > dist.totals.min_natural_frequency_hz,
            "{example}: lowest natural frequency, frequency plan {} Hz vs distance plan {} Hz",
            freq.totals.min_natural_frequency_hz,
            dist.totals.min_natural_frequency_hz
        );
        // Both plans choose among the same candidates (same seed, same streams) and the
        // distance plan's path is one of the paths the frequency plan maximizes over, so the
        // frequency plan's sum of lowest frequencies is at least the distance plan's.
        assert!(
            freq.totals.mean_natural_frequency_hz >= dist.totals.mean_natural_frequency_hz,
            "{example}"
        );
        assert!(
            dist.totals.total_path_length < freq.totals.total_path_length,
            "{example}: robot paths, distance {} m vs frequency {} m",
            dist.totals.total_path_length,
            freq.totals.total_path_length
        );
        for p in [&dist, &freq] {
            assert!(
                p.totals.max_robot_step_m <= bound,
                "{example}: {:?}",
                p.totals
            );
            for w in &p.waypoints {
                assert!(
                    w.step_m.iter().all(|&s| s <= bound),
                    "{example}: pose {}",
                    w.index
                );
            }
        }
    }
}

#[test]
fn rotate120_is_densified_and_plans_under_the_bound() {
    // Two waypoints today; 21 turns of 0.0997 rad once densified.
    let cfg = Config::default();
    let (dist, freq) = both_plans(&cfg, "rotate120");
    for p in [&dist, &freq] {
        assert_eq!((p.trajectory_waypoints, p.waypoints.len()), (2, 22));
        assert!(p.totals.max_robot_step_m <= cfg.planner.max_robot_step_m);
        assert!(p.totals.min_cone_margin >= cfg.limits.cone_delta);
        let last = p.waypoints.last().unwrap();
        assert_eq!((last.trajectory_waypoint, last.trajectory_s), (1, 1.0));
        assert!((last.pose.yaw - 2.0 * std::f64::consts::PI / 3.0).abs() < 1e-12);
    }
    // Without densification the 120 deg turn is out of reach within 0.3 m.
    let mut coarse = cfg.clone();
    coarse.planner.max_pose_step_rad = 3.0;
    let t = Trajectory::example("rotate120").unwrap();
    match plan(&coarse, &t, &options(Metric::Distance, 2000, 1)) {
        Err(e @ PlanError::NoCandidateWithinStep { .. }) => {
            let PlanError::NoCandidateWithinStep {
                pose,
                feasible,
                rejected,
                ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!((pose.index, pose.waypoint()), (1, 1));
            assert_eq!(rejected.count(ViolationKind::RobotStep), *feasible);
            let msg = e.to_string();
            assert!(msg.starts_with("waypoint 1 (planned pose 1): "), "{msg}");
            assert!(msg.contains("planner.max_robot_step_m = 0.3 m"), "{msg}");
            assert!(msg.contains(&format!("robot_step {feasible}")), "{msg}");
        }
        other => panic!("expected NoCandidateWithinStep, got {other:?}"),
    }
}

#[test]
fn a_step_bound_no_robot_can_keep_names_the_inserted_pose() {
    // The line moves the payload 0.1 m per planned pose; robots cannot follow in 2 cm steps.
    let mut cfg = Config::default();
    cfg.planner.max_robot_step_m = 0.02;
    cfg.validate().unwrap();
    let t = Trajectory::example("line").unwrap();
    for metric in Metric::ALL {
        match plan(&cfg, &t, &options(metric, 500, 2)) {
            Err(e @ PlanError::NoCandidateWithinStep { .. }) => {
                let msg = e.to_string();
                let PlanError::NoCandidateWithinStep {
                    pose,
                    samples,
                    feasible,
                    max_robot_step_m,
                    rejected,
                } = e
                else {
                    unreachable!()
                };
                assert_eq!(
                    (pose.index, pose.trajectory_waypoint, pose.waypoint()),
                    (1, 0, 1)
                );
                assert_eq!(pose.trajectory_s, 0.5);
                assert!(!pose.is_waypoint());
                assert_eq!((samples, max_robot_step_m), (500, 0.02));
                assert!(feasible > 0 && feasible < samples);
                assert_eq!(rejected.count(ViolationKind::RobotStep), feasible);
                assert!(
                    msg.starts_with(
                        "planned pose 1, 50 % of the way from waypoint 0 to waypoint 1: "
                    ),
                    "{msg}"
                );
            }
            other => panic!("expected NoCandidateWithinStep, got {other:?}"),
        }
    }
}

#[test]
fn same_seed_same_plan_whatever_the_thread_count() {
    let cfg = Config::default();
    let t = Trajectory::example("circle").unwrap();
    for metric in Metric::ALL {
        let o = options(metric, 700, 42);
        let a = plan(&cfg, &t, &o).unwrap();
        let b = plan(&cfg, &t, &o).unwrap();
        assert_eq!(a, b);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let c = one.install(|| plan(&cfg, &t, &o).unwrap());
        assert_eq!(a, c);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&c).unwrap()
        );
        let other = plan(&cfg, &t, &options(metric, 700, 43)).unwrap();
        assert_ne!(a.waypoints[0].params, other.waypoints[0].params);
    }
}

fn no_feasible(
    result: Result<Plan, PlanError>,
) -> (skyhook::planning::PoseRef, usize, ViolationKind, String) {
    match result {
        Err(e @ PlanError::NoFeasibleSample { .. }) => {
            let msg = e.to_string();
            let PlanError::NoFeasibleSample {
                pose,
                samples,
                rejected,
                dominant,
            } = e
            else {
                unreachable!()
            };
            // The dominant kind rejected the most samples, and every sample was rejected by
            // something.
            for (kind, count) in rejected.iter() {
                assert!(
                    rejected.count(dominant) >= count,
                    "{kind:?} {count} > dominant"
                );
                assert!(msg.contains(&format!("{} {count}", kind.name())), "{msg}");
            }
            assert!(rejected.count(dominant) <= samples);
            (pose, samples, dominant, msg)
        }
        other => panic!("expected NoFeasibleSample, got {other:?}"),
    }
}

#[test]
fn a_tilt_no_sample_can_hold_names_the_waypoint_and_the_constraint() {
    // Allow the trajectory to ask for a steep roll, which the cables cannot hold with margin.
    let mut cfg = Config::default();
    cfg.limits.max_tilt_rad = 1.4;
    cfg.validate().unwrap();
    let mut t = Trajectory::example("line").unwrap();
    t.waypoints[4].pose.roll = 1.3;
    // The roll rises 1.3 rad from waypoint 3 to 4: densified in 0.1 rad steps, the first pose
    // too steep to hold lies on that segment, and the error names it and waypoint 4.
    let (pose, samples, dominant, msg) =
        no_feasible(plan(&cfg, &t, &options(Metric::Distance, 2000, 1)));
    assert_eq!(samples, 2000);
    assert_eq!((pose.trajectory_waypoint, pose.waypoint()), (3, 4), "{msg}");
    assert!(!pose.is_waypoint());
    assert!(
        msg.starts_with(&format!(
            "planned pose {}, {:.0} % of the way from waypoint 3 to waypoint 4: none of 2000 \
             samples is feasible",
            pose.index,
            100.0 * (pose.trajectory_s - 3.0)
        )),
        "{msg}"
    );
    assert!(
        msg.contains(&format!("most were rejected by `{}`", dominant.name())),
        "{msg}"
    );
}

#[test]
fn a_workspace_that_excludes_the_robots_is_the_dominant_rejection() {
    // A ceiling at 1.25 m: the payload (z = 1 m) fits, robots on 1 m cables do not.
    let mut cfg = Config::default();
    cfg.workspace.max_m[2] = 1.25;
    cfg.limits.min_payload_clearance_m = 0.0;
    cfg.validate().unwrap();
    let t = Trajectory::example("rotate120").unwrap();
    for metric in Metric::ALL {
        let (pose, samples, dominant, msg) = no_feasible(plan(&cfg, &t, &options(metric, 500, 9)));
        assert_eq!((pose.index, pose.waypoint(), samples), (0, 0, 500));
        assert!(
            msg.starts_with("waypoint 0 (planned pose 0): none of 500"),
            "{msg}"
        );
        assert_eq!(dominant, ViolationKind::Workspace, "{msg}");
        assert!(msg.contains("`workspace`"), "{msg}");
    }
}

#[test]
fn bad_options_and_trajectories_are_input_errors() {
    let cfg = Config::default();
    let t = Trajectory::example("circle").unwrap();
    let e = plan(&cfg, &t, &options(Metric::Distance, 0, 1)).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::Options {
                field: "samples",
                ..
            }
        ),
        "{e}"
    );
    let e = plan(&cfg, &t, &options(Metric::Distance, 1_000_000, 1)).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::Options {
                field: "samples",
                ..
            }
        ),
        "{e}"
    );
    // 100000 samples is within limits per pose but the total over 1000 poses is bounded too.
    let long = Trajectory {
        waypoints: vec![t.waypoints[0]; 1000],
    };
    let e = plan(&cfg, &long, &options(Metric::Distance, 100_000, 1)).unwrap_err();
    assert!(e.to_string().contains("in all"), "{e}");
    // A config built in code with an empty sampling box is an error, not a panic.
    let mut empty_box = cfg.clone();
    empty_box.planner.param_max[1] = empty_box.planner.param_min[1];
    let e = plan(&empty_box, &t, &options(Metric::Distance, 10, 1)).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::Options {
                field: "planner.param_max",
                ..
            }
        ),
        "{e}"
    );
    let short = Trajectory {
        waypoints: vec![Waypoint { ..t.waypoints[0] }],
    };
    match plan(&cfg, &short, &options(Metric::Distance, 10, 1)).unwrap_err() {
        PlanError::Trajectory(e) => assert_eq!(e.field(), "waypoints"),
        other => panic!("{other:?}"),
    }
}

/// The choice a brute-force pass makes over the planner's own seeded samples
/// ([`skyhook::planning::sample_params`]) of every densified pose: every sample through the
/// closed-form inverse, the shared Q_M check and the stability filter (with its lowest natural
/// frequency, [`lowest_mode`]), then the optimum over all sequences of candidates with every
/// robot step within `planner.max_robot_step_m`, by a plain backward recursion over every pair
/// of candidates: the sum of D_distance ([`skyhook::planning::configuration_distance`]) from
/// the start with the largest cone margin among those that reach the end, or the largest sum of
/// lowest frequencies for the frequency metric. Ties go to the earlier sample. Returns the
/// chosen free parameters per pose.
fn brute_force_choice(cfg: &Config, trajectory: &Trajectory, opts: &PlanOptions) -> Vec<[f64; 3]> {
    use skyhook::mechanics::feasibility::{Limits, VehicleLimits, check_q_m};
    use skyhook::mechanics::inverse::{InverseOutcome, InverseParams, solve_inverse};
    use skyhook::mechanics::stability::lowest_mode;
    use skyhook::planning::{configuration_distance, sample_params};
    struct Cand {
        params: [f64; 3],
        robots: [Vec3; 3],
        margin: f64,
        hz: f64,
    }
    let payload = Payload::from_config(&cfg.payload);
    let limits = Limits {
        limits: &cfg.limits,
        workspace: &cfg.workspace,
    };
    let vehicle = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
    let bound = cfg.planner.max_robot_step_m;
    let mut violations = Vec::new();
    let mut layers: Vec<Vec<Cand>> = Vec::new();
    for (k, dense) in densify(trajectory, cfg).unwrap().iter().enumerate() {
        let pose = dense.pose.to_pose();
        let mut layer = Vec::new();
        for params in sample_params(&cfg.planner, opts.seed, k, opts.samples) {
            let InverseOutcome::Solved(sol) =
                solve_inverse(&payload, &pose, &InverseParams::from_array(params)).unwrap()
            else {
                continue;
            };
            check_q_m(
                &sol.robots_m,
                &sol.attachments_m,
                &sol.tensions_n,
                &sol.cone,
                limits,
                &vehicle,
                &mut violations,
            );
            let mode = lowest_mode(&payload, &pose, &sol.robots_m, &sol.tensions_n);
            let unstable = mode.eig_min.is_nan() || mode.eig_min <= 0.0;
            if !violations.is_empty() || unstable || !mode.frequency_hz.is_finite() {
                continue;
            }
            layer.push(Cand {
                params,
                robots: sol.robots_m,
                margin: sol.cone.margin,
                hz: mode.frequency_hz,
            });
        }
        assert!(!layer.is_empty(), "pose {k}: no sample passes");
        layers.push(layer);
    }
    let node = |c: &Cand| match opts.metric {
        Metric::Distance => 0.0,
        Metric::Frequency => -c.hz,
    };
    let edge = |a: &Cand, b: &Cand| match opts.metric {
        Metric::Distance => configuration_distance(&b.robots, &a.robots),
        Metric::Frequency => 0.0,
    };
    let within = |a: &Cand, b: &Cand| (0..3).all(|i| (a.robots[i] - b.robots[i]).norm() <= bound);
    // cost[k][i]: the best sum from candidate i of pose k to the end; next[k][i] its successor.
    let n = layers.len();
    let mut cost: Vec<Vec<f64>> = vec![layers[n - 1].iter().map(node).collect()];
    let mut next: Vec<Vec<usize>> = vec![vec![0; layers[n - 1].len()]];
    for k in (0..n - 1).rev() {
        let (later, succ) = (&cost[0], &layers[k + 1]);
        let mut c_k = Vec::new();
        let mut n_k = Vec::new();
        for a in &layers[k] {
            let mut best = (f64::INFINITY, 0);
            for (j, b) in succ.iter().enumerate() {
                if within(a, b) && edge(a, b) + later[j] < best.0 {
                    best = (edge(a, b) + later[j], j);
                }
            }
            c_k.push(node(a) + best.0);
            n_k.push(best.1);
        }
        cost.insert(0, c_k);
        next.insert(0, n_k);
    }
    let first = &layers[0];
    let mut start: Option<usize> = None;
    for i in 0..first.len() {
        if !cost[0][i].is_finite() {
            continue;
        }
        let better = match start {
            None => true,
            Some(s) => {
                let (by_margin, by_cost) =
                    (first[i].margin - first[s].margin, cost[0][s] - cost[0][i]);
                match opts.metric {
                    Metric::Distance => by_margin > 0.0 || (by_margin == 0.0 && by_cost > 0.0),
                    Metric::Frequency => by_cost > 0.0 || (by_cost == 0.0 && by_margin > 0.0),
                }
            }
        };
        if better {
            start = Some(i);
        }
    }
    let mut i = start.expect("a start that reaches the end");
    let mut chosen = vec![first[i].params];
    for k in 0..n - 1 {
        i = next[k][i];
        chosen.push(layers[k + 1][i].params);
    }
    chosen
}

#[test]
fn the_planners_choice_is_the_brute_force_optimum_over_its_samples() {
    let cfg = Config::default();
    for (name, metric, samples, seed) in [
        ("circle", Metric::Distance, 600, 7),
        ("rotate120", Metric::Distance, 2000, 1),
        ("line", Metric::Frequency, 600, 3),
        ("circle", Metric::Frequency, 600, 5),
    ] {
        let trajectory = Trajectory::example(name).unwrap();
        let opts = options(metric, samples, seed);
        let planned = plan(&cfg, &trajectory, &opts).unwrap();
        let brute = brute_force_choice(&cfg, &trajectory, &opts);
        assert_eq!(planned.waypoints.len(), brute.len());
        for (k, (w, want)) in planned.waypoints.iter().zip(&brute).enumerate() {
            assert_eq!(
                w.params,
                *want,
                "{name}, {} metric, pose {k}: the planner chose {:?}, the brute force {want:?}",
                metric.name(),
                w.params
            );
        }
        let first = &planned.waypoints[0];
        let expected = match metric {
            Metric::Distance => Selection::MaxConeMargin,
            Metric::Frequency => Selection::MaxFrequency,
        };
        assert_eq!(first.selection, expected, "{name}");
    }
}
