//! The exact 3-variable QP of eq. (15) against Clarabel on random instances.
//!
//! Clarabel solves `min 1/2 x^T P x + q^T x s.t. A x + s = b, s >= 0`. With `P = 2I`,
//! `q = -2u*`, `A = -G`, `b = -h` that is `min |u - u*|^2 s.t. G u >= h`; we hand it the same QP
//! translated to `d = u - u*` (`q = 0`, `b = -(h - G u*)`), which it solves about 1000 times more
//! accurately (see [`clarabel`]). Both must give the same feasibility verdict and, when feasible,
//! minimizers within 1e-6; ours must never have the larger objective. Our certificate is also
//! checked on its own (KKT: feasibility, stationarity, sign, complementarity), and a warm-start
//! hint must not change the answer.
//!
//! The instances cover: random rows; feasible instances built with a chosen active set of every
//! size 0..3; infeasible ones (anti-parallel rows with a gap, three coplanar rows whose normals
//! sum to zero); constraint sets that admit only u = 0; and degenerate rows (exact scaled
//! duplicates, parallel rows with different bounds, zero normals).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use skyhook::control::{ActiveSet, Qp3, QpOutcome};

#[path = "common/qp_instances.rs"]
mod qp_instances;
use qp_instances::{
    Instance, Kind, V, active_set_instance, degenerate_instance, infeasible_instance,
    only_zero_instance, random_instance,
};

/// Clarabel's gap tolerance: with the shifted formulation below, |u - u*| errors stay ~1e-9.
const GAP_TOL: f64 = 1e-12;
/// Clarabel's feasibility tolerance (tighter stalls it on exactly duplicated rows).
const FEAS_TOL: f64 = 1e-10;

enum Reference {
    Solved(V),
    Infeasible,
}

fn clarabel(inst: &Instance) -> Reference {
    if inst.rows.is_empty() {
        return Reference::Solved(inst.target);
    }
    // Solved in the shifted variable d = u - u* (P = 2I, q = 0, rows g^T d >= h - g^T u*): the
    // same QP, but its optimal value |d*|^2 carries no constant -|u*|^2, so Clarabel's absolute
    // gap tolerance bounds |d - d*|^2 directly (strong convexity) instead of being lost against
    // |u*|^2 in rounding.
    let m = inst.rows.len();
    let p = CscMatrix::new(3, 3, vec![0, 1, 2, 3], vec![0, 1, 2], vec![2.0; 3]);
    let q = vec![0.0; 3];
    let mut dense = vec![[0.0; 3]; m];
    let mut b = vec![0.0; m];
    for (k, (g, h)) in inst.rows.iter().enumerate() {
        dense[k] = [-g.x, -g.y, -g.z];
        b[k] = -(h - g.dot(&inst.target));
    }
    let a = CscMatrix::from(&dense);
    let cones = [SupportedConeT::NonnegativeConeT(m)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .tol_gap_abs(GAP_TOL)
        .tol_gap_rel(GAP_TOL)
        .tol_feas(FEAS_TOL)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    let sol = &solver.solution;
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Reference::Solved(inst.target + V::new(sol.x[0], sol.x[1], sol.x[2]))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Reference::Infeasible
        }
        other => panic!("Clarabel stopped with {other:?} on {inst:?}"),
    }
}

/// Our certificate on its own: feasibility, stationarity 2(u - u*) = sum mu_k g_k, mu >= 0,
/// complementarity.
fn check_kkt(inst: &Instance, qp: &Qp3, sol: &skyhook::control::QpSolution) {
    let mut grad = 2.0 * (sol.u - inst.target);
    for (k, (g, h)) in inst.rows.iter().enumerate() {
        let slack = g.dot(&sol.u) - h;
        let tol = 1e-9 * g.norm().max(1.0) * (1.0 + inst.target.norm() + h.abs());
        assert!(slack >= -tol, "row {k} violated by {slack} in {inst:?}");
        let mu = sol.multipliers[k];
        assert!(mu >= 0.0);
        if sol.active.contains(k) {
            assert!(
                slack.abs() <= tol,
                "active row {k} has slack {slack} in {inst:?}"
            );
        } else {
            assert_eq!(mu, 0.0);
        }
        grad -= mu * g;
    }
    assert!(
        grad.norm() < 1e-8 * (1.0 + inst.target.norm()),
        "stationarity {grad} in {inst:?}"
    );
    assert_eq!(qp.len(), inst.rows.len());
}

#[test]
fn agrees_with_clarabel_on_random_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(20090000);
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut active_sizes = [0usize; 4];
    let mut worst = std::collections::BTreeMap::<String, f64>::new();
    let n = 12_000;
    for it in 0..n {
        let inst = match it % 8 {
            0 | 1 => random_instance(&mut rng),
            2..=5 => active_set_instance(&mut rng, it % 4),
            6 => match rng.random_range(0..3) {
                0 => only_zero_instance(&mut rng),
                _ => infeasible_instance(&mut rng),
            },
            _ => degenerate_instance(&mut rng),
        };
        let qp = inst.to_qp();
        let ours = qp.solve();
        // A warm-start hint never changes the answer (at most which certificate is found).
        let hinted = qp.solve_with_hint(ActiveSet::from_bits(rng.random_range(0..16)));
        match (&ours, &hinted) {
            (QpOutcome::Solved(a), QpOutcome::Solved(b)) => {
                assert!(
                    (a.u - b.u).amax() < 1e-9,
                    "hint changed {a:?} to {b:?}: {inst:?}"
                )
            }
            (QpOutcome::Infeasible, QpOutcome::Infeasible) => {}
            _ => panic!("hint changed the verdict: {ours:?} vs {hinted:?} on {inst:?}"),
        }
        let reference = clarabel(&inst);
        let verdict = match (&ours, &reference) {
            (QpOutcome::Solved(sol), Reference::Solved(u)) => {
                let err = (sol.u - u).amax();
                let w = worst.entry(format!("{:?}", inst.kind)).or_default();
                *w = w.max(err);
                assert!(
                    err < 1e-6,
                    "differs by {err}: ours {sol:?} Clarabel {u} on {inst:?}"
                );
                check_kkt(&inst, &qp, sol);
                // Where they differ most, Clarabel's interior point stops just short of a sharp
                // corner: ours is never the worse of the two.
                let obj = |x: &V| (x - inst.target).norm_squared();
                assert!(
                    obj(&sol.u) <= obj(u) + 1e-9,
                    "objective worse than Clarabel's: {inst:?}"
                );
                active_sizes[sol.active.len()] += 1;
                "solved"
            }
            (QpOutcome::Infeasible, Reference::Infeasible) => "infeasible",
            (QpOutcome::Solved(sol), Reference::Infeasible) => {
                panic!("ours solved {sol:?}, Clarabel infeasible, on {inst:?}")
            }
            (QpOutcome::Infeasible, Reference::Solved(u)) => {
                panic!("ours infeasible, Clarabel solved {u}, on {inst:?}")
            }
        };
        match inst.kind {
            Kind::ActiveSet(size) => {
                let sol = ours.solution().expect("built feasible");
                assert_eq!(
                    sol.active.len(),
                    size,
                    "built with {size} active rows: {inst:?}"
                );
            }
            Kind::Infeasible => assert_eq!(verdict, "infeasible", "{inst:?}"),
            Kind::OnlyZero => {
                assert!(qp.admits_only_zero(), "{inst:?}");
                assert!(ours.solution().unwrap().u.norm() < 1e-9);
            }
            Kind::Random | Kind::Degenerate => {}
        }
        // Only four rows through the origin can pin u to 0.
        if qp.admits_only_zero() {
            assert!(ours.solution().unwrap().u.norm() < 1e-9, "{inst:?}");
        }
        *counts
            .entry(format!("{:?}/{verdict}", inst.kind))
            .or_default() += 1;
    }
    println!("instances: {counts:?}");
    println!(
        "active set sizes of the solved: {active_sizes:?}; worst difference per kind {worst:?}"
    );
    assert!(counts.values().sum::<usize>() >= 10_000);
    let infeasible: usize = counts
        .iter()
        .filter(|(k, _)| k.ends_with("/infeasible"))
        .map(|(_, v)| v)
        .sum();
    assert!(infeasible >= 500, "{counts:?}");
    assert!(
        counts.get("OnlyZero/solved").copied().unwrap_or(0) >= 200,
        "{counts:?}"
    );
    assert!(
        counts.get("Degenerate/solved").copied().unwrap_or(0) >= 1000,
        "{counts:?}"
    );
    for (size, &c) in active_sizes.iter().enumerate() {
        assert!(c >= 1000, "active sets of size {size}: {c}");
    }
}
