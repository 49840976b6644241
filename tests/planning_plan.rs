//! The planner (paper Sect. 5.1): every planned waypoint re-checked from scratch, the two
//! metrics against each other on the paper's circle, determinism, and the infeasible-waypoint
//! error.

use skyhook::config::{Config, GRAVITY_M_S2};
use skyhook::mechanics::cone::cone_report;
use skyhook::mechanics::stability::stability;
use skyhook::mechanics::statics::equilibrium_tensions;
use skyhook::mechanics::{DirectSolver, DirectStatus, Payload, Vec3, ViolationKind};
use skyhook::planning::{
    Metric, Plan, PlanError, PlanOptions, Selection, Trajectory, Waypoint, plan,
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

/// Re-derives every waypoint's feasibility from the robots and the pose alone: cable lengths,
/// statics by pseudo-inverse, tension limits, cones, separation, workspace, the vehicle
/// constraints, stability, and the direct SOCP finding the planned pose again.
fn recheck(cfg: &Config, trajectory: &Trajectory, plan: &Plan) {
    let payload = Payload::from_config(&cfg.payload);
    let lim = &cfg.limits;
    let mut direct = DirectSolver::new(&payload);
    assert_eq!(plan.waypoints.len(), trajectory.waypoints.len());
    let mut path = [0.0; 3];
    for (k, (wp, planned)) in trajectory.waypoints.iter().zip(&plan.waypoints).enumerate() {
        let ctx = format!("{} plan, waypoint {k}", plan.metric.name());
        assert_eq!(planned.index, k);
        assert_eq!(planned.pose, wp.pose, "{ctx}");
        let pose = wp.pose.to_pose();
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
                assert_eq!(planned.selection, Selection::MaxEigMin);
                assert!(
                    (planned.metric_value.unwrap() + st.eig_min()).abs() < 1e-9,
                    "{ctx}"
                );
            }
        }
        if let Some(prev) = prev {
            for i in 0..3 {
                path[i] += (q[i] - prev[i]).norm();
            }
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

#[test]
fn on_the_circle_frequency_is_stiffer_and_distance_is_shorter() {
    let cfg = Config::default();
    let t = Trajectory::example("circle").unwrap();
    let dist = plan(&cfg, &t, &options(Metric::Distance, 2000, 1)).unwrap();
    let freq = plan(&cfg, &t, &options(Metric::Frequency, 2000, 1)).unwrap();
    assert!(
        freq.totals.min_eig_min > dist.totals.min_eig_min,
        "min eig_min: frequency {} vs distance {}",
        freq.totals.min_eig_min,
        dist.totals.min_eig_min
    );
    assert!(
        dist.totals.total_path_length < freq.totals.total_path_length,
        "robot paths: distance {} m vs frequency {} m",
        dist.totals.total_path_length,
        freq.totals.total_path_length
    );
    // Both plans see the same samples (same seed, same streams), so the frequency plan's pick
    // is at least as stiff as the distance plan's at every waypoint.
    for (d, f) in dist.waypoints.iter().zip(&freq.waypoints) {
        assert!(
            f.eig_min >= d.eig_min,
            "waypoint {}: {} < {}",
            d.index,
            f.eig_min,
            d.eig_min
        );
        assert_eq!(d.samples_accepted, f.samples_accepted);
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

fn no_feasible(result: Result<Plan, PlanError>) -> (usize, usize, ViolationKind, String) {
    match result {
        Err(e @ PlanError::NoFeasibleSample { .. }) => {
            let msg = e.to_string();
            let PlanError::NoFeasibleSample {
                waypoint,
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
            (waypoint, samples, dominant, msg)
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
    let (waypoint, samples, dominant, msg) =
        no_feasible(plan(&cfg, &t, &options(Metric::Distance, 2000, 1)));
    assert_eq!((waypoint, samples), (4, 2000));
    assert!(
        msg.starts_with("waypoint 4: none of 2000 samples is feasible"),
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
        let (waypoint, samples, dominant, msg) =
            no_feasible(plan(&cfg, &t, &options(metric, 500, 9)));
        assert_eq!((waypoint, samples), (0, 500));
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
    // 33 waypoints x 100000 samples is within limits per waypoint but the total is bounded too.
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
/// ([`skyhook::planning::sample_params`]): every sample through the closed-form inverse, the
/// shared Q_M check and the stability filter, then, among all that pass, the start
/// configuration by the largest cone margin and every later waypoint by the smallest
/// D_distance ([`skyhook::planning::configuration_distance`]), or every waypoint by the
/// largest stability measure ([`skyhook::planning::stability_measure`]) for the frequency
/// metric. Ties go to the earlier sample. Returns the chosen free parameters per waypoint.
fn brute_force_choice(cfg: &Config, trajectory: &Trajectory, opts: &PlanOptions) -> Vec<[f64; 3]> {
    use skyhook::mechanics::feasibility::{Limits, VehicleLimits, check_q_m};
    use skyhook::mechanics::inverse::{InverseOutcome, InverseParams, solve_inverse};
    use skyhook::planning::{configuration_distance, sample_params, stability_measure};
    let payload = Payload::from_config(&cfg.payload);
    let limits = Limits {
        limits: &cfg.limits,
        workspace: &cfg.workspace,
    };
    let vehicle = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
    let mut violations = Vec::new();
    let mut previous: Option<[Vec3; 3]> = None;
    let mut chosen = Vec::new();
    for (k, wp) in trajectory.waypoints.iter().enumerate() {
        let pose = wp.pose.to_pose();
        // (key: smaller is better, params, robots)
        let mut best: Option<(f64, [f64; 3], [Vec3; 3])> = None;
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
            let stability = stability_measure(&payload, &pose, &sol.robots_m, &sol.tensions_n);
            if !violations.is_empty() || stability.is_nan() || stability <= 0.0 {
                continue;
            }
            let key = match (opts.metric, &previous) {
                (Metric::Frequency, _) => -stability,
                (Metric::Distance, None) => -sol.cone.margin,
                (Metric::Distance, Some(prev)) => configuration_distance(&sol.robots_m, prev),
            };
            if best.as_ref().is_none_or(|b| key < b.0) {
                best = Some((key, params, sol.robots_m));
            }
        }
        let (_, params, robots) = best.unwrap_or_else(|| panic!("waypoint {k}: no sample passes"));
        chosen.push(params);
        previous = Some(robots);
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
    ] {
        let trajectory = Trajectory::example(name).unwrap();
        let opts = options(metric, samples, seed);
        let planned = plan(&cfg, &trajectory, &opts).unwrap();
        let brute = brute_force_choice(&cfg, &trajectory, &opts);
        for (k, (w, want)) in planned.waypoints.iter().zip(&brute).enumerate() {
            assert_eq!(
                w.params,
                *want,
                "{name}, {} metric, waypoint {k}: the planner chose {:?}, the brute force {want:?}",
                metric.name(),
                w.params
            );
        }
        let first = &planned.waypoints[0];
        let expected = match metric {
            Metric::Distance => Selection::MaxConeMargin,
            Metric::Frequency => Selection::MaxEigMin,
        };
        assert_eq!(first.selection, expected, "{name}");
    }
}
