//! The direct problem with a floor (DESIGN Sect. 4 plus the ground): given the robots, where
//! does the payload settle when it cannot go below the floor, which loads do the cables and the
//! floor carry, and has it lifted off?
//!
//! Problem 4 gains three linear rows, `z_i >= h` for every attachment point: the plate is flat,
//! so its lowest point is one of its corners and these rows keep all of it above the floor
//! height `h` (give `h` = floor + the plate's thickness below its attachment plane). In
//! Clarabel's form `s = b - A x` each row is `s = z_i - h` in the non-negative cone
//! (`b = -h`, `A = -e_{z_i}`).
//!
//! The duals: the objective is the height of C (the potential energy over `m g0`), so the dual
//! of cable cone i times `m g0` is the cable's tension (as in [`super::direct`]) and the dual of
//! floor row i times `m g0` is the floor's reaction on attachment point i (N, vertical). All
//! reactions zero means airborne; a positive one means that corner rests on the floor and the
//! robots' vertical pull is short of the weight by the reactions' sum. For a payload resting
//! with slack cables the reactions are the weight split by the barycentric weights,
//! `R_i = w_i m g0`.
//!
//! The floor is frictionless in this model (its reactions are vertical): the payload slides to
//! its lowest-energy placement. When it rests, that placement is not unique (any horizontal
//! shift, and in the relaxation any shrunken triangle, has the same energy), so the objective
//! gains a tiny term `-eps sum_e d_e . (p_i - p_j)` that stretches every edge along its
//! direction `d_e` in a reference pose (the measured pose when given, else the payload hanging
//! below the robots): the answer is then a rigid plate oriented like the reference. The term
//! is internal to the plate (equal and opposite on the two ends of an edge), so it moves no
//! tension or reaction beyond `eps m g0` (2.5e-4 N here); its weight is the smallest the
//! interior-point tolerances resolve into a rigid plate (1e-6 left shrunken triangles of
//! 4e-4 m). Measured in the tests: plates rigid to 4e-6 m, the statics with the reactions
//! balanced to 4e-5 N and N m (weight 2.45 N).
//!
//! Fast path: when the airborne solution ([`DirectSolver::solve`], with its certified Newton
//! path) keeps every attachment point above the floor, it is the answer, unchanged.

use super::direct::{
    DirectMethod, DirectSolver, DirectStatus, Equilibrium, N_ROWS, N_VARS, cone_triplets,
    fill_cone_b, settings,
};
use super::statics::{cable_wrench, gravity_wrench};
use super::{EDGES, InputError, Payload, Pose, Vec3, check_points, check_scalar};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSolver, IPSolver,
    SupportedConeT::{NonnegativeConeT, SecondOrderConeT},
};
use nalgebra::Vector6;

/// Weight of the edge-stretching term in the objective (m per m of edge, dimensionless):
/// resolves the resting payload's flat directions without moving loads by more than this times
/// `m g0`.
pub const STRETCH_WEIGHT: f64 = 1e-4;

/// A reaction above this share of the weight means that corner rests on the floor
/// (dimensionless; interior-point duals of inactive rows are ~1e-9 of it).
pub const CONTACT_SHARE: f64 = 1e-6;

/// An airborne answer is accepted when every attachment point is at least this far below the
/// floor height at worst (m): numerical noise, not contact.
pub const FLOOR_TOL_M: f64 = 1e-9;

/// Rows: the direct problem's cones, then one floor row per attachment point.
const N_FLOOR_ROWS: usize = N_ROWS + 3;

/// Which path answered a floor solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FloorMethod {
    /// The airborne direct problem, above the floor everywhere: today's solve, unchanged.
    Airborne(DirectMethod),
    /// Clarabel with the floor rows.
    FloorSocp,
}

/// The payload's equilibrium with the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorEquilibrium {
    /// Attachment points p_i in W (m).
    pub attachments_m: [Vec3; 3],
    /// The pose they span; `None` when they collapsed onto a line.
    pub pose: Option<Pose>,
    /// Cable tensions (N); 0 for a slack cable.
    pub tensions_n: [f64; 3],
    /// The floor's vertical reaction on each attachment point (N); all 0 when airborne.
    pub floor_reactions_n: [f64; 3],
    /// True when the floor carries any of the weight.
    pub on_floor: bool,
    /// The cables' total vertical pull on the payload, `sum T_i u_i . e3` (N).
    pub vertical_pull_n: f64,
    /// The payload's weight `m g0` (N): `vertical_pull_n` + the reactions' sum at equilibrium.
    pub weight_n: f64,
    /// |W lambda + g + sum_i R_i [e3; p_i x e3]| (N, N m): the statics with the reactions.
    pub residual: f64,
    /// max_ij | |p_i - p_j| - r_ij | (m).
    pub rigidity_error_m: f64,
}

impl FloorEquilibrium {
    /// The share of the weight the robots carry, `vertical_pull / weight` (1 airborne, 0
    /// resting with slack cables).
    pub fn lift_fraction(&self) -> f64 {
        self.vertical_pull_n / self.weight_n
    }

    /// True when the plate is rigid (a physical pose).
    pub fn rigid(&self) -> bool {
        self.rigidity_error_m <= super::direct::RIGIDITY_TOL_M
    }
}

/// A floor solve's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorReport {
    /// How the solve ended (infeasible: the robots are too far apart, floor or not).
    pub status: DirectStatus,
    /// Which path answered.
    pub method: FloorMethod,
    /// The equilibrium, when solved.
    pub equilibrium: Option<FloorEquilibrium>,
    /// The airborne solve's equilibrium as [`super::direct`] reports it (cone coordinates,
    /// polish), when the fast path answered.
    pub airborne: Option<Equilibrium>,
    /// Interior-point iterations of the floor SOCP (0 on the fast path).
    pub iterations: u32,
}

/// A reusable direct-problem solver with a floor. Not `Sync`: give each thread its own.
pub struct FloorSolver {
    airborne: DirectSolver,
    solver: DefaultSolver<f64>,
    payload: Payload,
    floor_height_m: f64,
    b: Vec<f64>,
    q: Vec<f64>,
}

impl std::fmt::Debug for FloorSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FloorSolver")
            .field("floor_height_m", &self.floor_height_m)
            .finish_non_exhaustive()
    }
}

impl FloorSolver {
    /// A solver for `payload` above a floor at `floor_height_m` (W z, m): the lowest height of
    /// the attachment points.
    pub fn new(payload: &Payload, floor_height_m: f64) -> Result<FloorSolver, InputError> {
        check_scalar("floor_height_m", floor_height_m)?;
        let (mut rows, mut cols, mut vals) = cone_triplets();
        for i in 0..3 {
            rows.push(N_ROWS + i);
            cols.push(3 * i + 2);
            vals.push(-1.0);
        }
        let a = CscMatrix::new_from_triplets(N_FLOOR_ROWS, N_VARS, rows, cols, vals);
        let p = CscMatrix::<f64>::zeros((N_VARS, N_VARS));
        let q = objective(payload, None);
        let b = vec![0.0; N_FLOOR_ROWS];
        let mut cones: Vec<_> = (0..6).map(|_| SecondOrderConeT(4)).collect();
        cones.push(NonnegativeConeT(3));
        Ok(FloorSolver {
            airborne: DirectSolver::new(payload),
            solver: DefaultSolver::new(&p, &q, &a, &b, &cones, settings())
                .expect("the floor problem's dimensions are consistent"),
            payload: payload.clone(),
            floor_height_m,
            b,
            q,
        })
    }

    /// The floor height (m).
    pub fn floor_height_m(&self) -> f64 {
        self.floor_height_m
    }

    /// Where the payload settles for robots at `robots` (W, m). `reference`: a pose whose
    /// orientation the resting plate keeps (e.g. the measured one); `None`: the payload hanging
    /// straight below the robots.
    pub fn solve(
        &mut self,
        robots: &[Vec3; 3],
        reference: Option<&Pose>,
    ) -> Result<FloorReport, InputError> {
        check_points("robots", robots)?;
        if let Some(r) = reference {
            check_points("reference.position_m", &[r.position_m])?;
        }
        let rep = self.airborne.solve(robots)?;
        match (&rep.status, rep.equilibrium) {
            (DirectStatus::Solved, Some(eq))
                if eq
                    .attachments_m
                    .iter()
                    .all(|p| p.z >= self.floor_height_m - FLOOR_TOL_M) =>
            {
                return Ok(FloorReport {
                    status: DirectStatus::Solved,
                    method: FloorMethod::Airborne(rep.method),
                    equilibrium: Some(self.report(
                        eq.attachments_m,
                        eq.tensions_n,
                        [0.0; 3],
                        robots,
                    )),
                    airborne: Some(eq),
                    iterations: 0,
                });
            }
            // More constraints cannot make an infeasible problem feasible.
            (DirectStatus::Infeasible, _) => {
                return Ok(FloorReport {
                    status: DirectStatus::Infeasible,
                    method: FloorMethod::Airborne(rep.method),
                    equilibrium: None,
                    airborne: None,
                    iterations: rep.iterations,
                });
            }
            _ => {}
        }
        Ok(self.solve_floor(robots, reference))
    }

    fn solve_floor(&mut self, robots: &[Vec3; 3], reference: Option<&Pose>) -> FloorReport {
        fill_cone_b(&self.payload, robots, &mut self.b);
        for i in 0..3 {
            self.b[N_ROWS + i] = -self.floor_height_m;
        }
        let hanging;
        let reference = match reference {
            Some(r) => Some(r),
            None => {
                hanging = self.payload.hanging_below(robots);
                hanging.as_ref()
            }
        };
        self.q = objective(&self.payload, reference);
        self.solver
            .update_b(&self.b)
            .expect("presolve and zero dropping are off, so b can be updated");
        self.solver
            .update_q(&self.q)
            .expect("presolve is off, so q can be updated");
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = DirectStatus::of(sol.status);
        let iterations = sol.iterations;
        let equilibrium = (status == DirectStatus::Solved).then(|| {
            let x = &sol.x;
            let weight = self.payload.weight_n();
            let attachments = [0, 1, 2].map(|i| Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]));
            let tensions = [0, 1, 2].map(|i| (sol.z[4 * i] * weight).max(0.0));
            let reactions = [0, 1, 2].map(|i| (sol.z[N_ROWS + i] * weight).max(0.0));
            (attachments, tensions, reactions)
        });
        FloorReport {
            status,
            method: FloorMethod::FloorSocp,
            equilibrium: equilibrium.map(|(p, t, r)| self.report(p, t, r, robots)),
            airborne: None,
            iterations,
        }
    }

    fn report(
        &self,
        attachments_m: [Vec3; 3],
        tensions_n: [f64; 3],
        floor_reactions_n: [f64; 3],
        robots: &[Vec3; 3],
    ) -> FloorEquilibrium {
        let weight_n = self.payload.weight_n();
        let vertical_pull_n = (0..3)
            .map(|i| tensions_n[i] * cable_wrench(&attachments_m[i], &robots[i])[2])
            .sum();
        FloorEquilibrium {
            attachments_m,
            pose: self.payload.pose_from_attachments(&attachments_m),
            tensions_n,
            floor_reactions_n,
            on_floor: floor_reactions_n
                .iter()
                .any(|&r| r > CONTACT_SHARE * weight_n),
            vertical_pull_n,
            weight_n,
            residual: statics_residual(
                &self.payload,
                &attachments_m,
                robots,
                &tensions_n,
                &floor_reactions_n,
            ),
            rigidity_error_m: self.payload.rigidity_error_m(&attachments_m),
        }
    }
}

/// The objective: the height of C, `sum w_i z_i`, plus the edge-stretching term along the
/// reference pose's edges (see the module documentation).
fn objective(payload: &Payload, reference: Option<&Pose>) -> Vec<f64> {
    let w = payload.weights();
    let mut q = vec![0.0; N_VARS];
    for i in 0..3 {
        q[3 * i + 2] = w[i];
    }
    let Some(pose) = reference else {
        return q;
    };
    let p = payload.attachments_world(pose);
    for &(i, j) in &EDGES {
        let d = (p[i] - p[j]).normalize();
        for k in 0..3 {
            q[3 * i + k] -= STRETCH_WEIGHT * d[k];
            q[3 * j + k] += STRETCH_WEIGHT * d[k];
        }
    }
    q
}

/// The wrench balance on the payload with the floor: `|W lambda + g + sum_i R_i [e3; p_i x e3]|`
/// (N, N m) with gravity at C = sum w_i p_i. ~0 at an equilibrium.
pub fn statics_residual(
    payload: &Payload,
    attachments_m: &[Vec3; 3],
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
    floor_reactions_n: &[f64; 3],
) -> f64 {
    let w = payload.weights();
    let com = w[0] * attachments_m[0] + w[1] * attachments_m[1] + w[2] * attachments_m[2];
    let mut total: Vector6<f64> = gravity_wrench(payload.weight_n(), &com);
    for i in 0..3 {
        total += tensions_n[i] * cable_wrench(&attachments_m[i], &robots_m[i]);
        let m = attachments_m[i].cross(&Vec3::z());
        total += floor_reactions_n[i] * Vector6::new(0.0, 0.0, 1.0, m.x, m.y, m.z);
    }
    total.norm()
}

#[cfg(test)]
// The checks index the three cables, their robots and reactions together.
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::config::PayloadConfig;
    use crate::mechanics::test_fixtures::solved;

    fn payload() -> Payload {
        Payload::from_config(&PayloadConfig::default())
    }

    /// The statics from scratch: forces and moments on the plate from the cables (unit vectors
    /// toward the robots), the reactions (vertical) and gravity at the centre of mass.
    fn independent_residual(p: &Payload, eq: &FloorEquilibrium, robots: &[Vec3; 3]) -> (f64, f64) {
        let com = eq.pose.unwrap().position_m;
        let mut f = Vec3::new(0.0, 0.0, -p.weight_n());
        let mut m = com.cross(&f);
        for i in 0..3 {
            let u = (robots[i] - eq.attachments_m[i]).normalize();
            let fi = eq.tensions_n[i] * u + Vec3::z() * eq.floor_reactions_n[i];
            f += fi;
            m += eq.attachments_m[i].cross(&fi);
        }
        (f.norm(), m.norm())
    }

    /// The payload flat on the floor at z = 0, centred at (0.3, 0.2), yawed 0.4 rad.
    fn resting() -> Pose {
        Pose::from_euler(Vec3::new(0.3, 0.2, 0.0), 0.0, 0.0, 0.4)
    }

    #[test]
    fn resting_with_slack_cables_splits_the_weight_by_the_barycentric_weights() {
        let p = payload();
        let rest = resting();
        let att = p.attachments_world(&rest);
        // Robots 0.6 m above their attachment points, off to the side: every cable slack.
        let robots = [0, 1, 2].map(|i| att[i] + Vec3::new(0.1, -0.05, 0.6));
        let mut s = FloorSolver::new(&p, 0.0).unwrap();
        let rep = s.solve(&robots, Some(&rest)).unwrap();
        assert_eq!(rep.status, DirectStatus::Solved);
        assert_eq!(rep.method, FloorMethod::FloorSocp);
        let eq = rep.equilibrium.unwrap();
        assert!(eq.on_floor);
        let w = p.weights();
        for i in 0..3 {
            assert!(
                (eq.floor_reactions_n[i] - w[i] * p.weight_n()).abs() < 1e-5 * p.weight_n(),
                "{eq:?}"
            );
            assert!(eq.tensions_n[i] < 1e-6, "slack cable {i}: {eq:?}");
            assert!(eq.attachments_m[i].z.abs() < 1e-6);
        }
        assert!(eq.vertical_pull_n.abs() < 1e-5);
        assert!(eq.lift_fraction().abs() < 1e-5);
        // A rigid plate oriented like the reference.
        assert!(eq.rigid(), "rigidity {}", eq.rigidity_error_m);
        let yaw = eq.pose.unwrap().euler().2;
        assert!((yaw - 0.4).abs() < 1e-3, "yaw {yaw}");
        let (f, m) = independent_residual(&p, &eq, &robots);
        assert!(f < 1e-5 && m < 1e-5, "{f} {m}");
        assert!(eq.residual < 1e-5);
    }

    #[test]
    fn one_corner_lifted_by_a_vertical_cable() {
        let p = payload();
        let rest = resting();
        let att = p.attachments_world(&rest);
        let l = p.cable_lengths_m();
        // Robot 0 straight above its corner, 5 cm beyond its cable's length; the others low.
        let robots = [
            att[0] + Vec3::z() * (l[0] + 0.05),
            att[1] + Vec3::new(0.2, 0.0, 0.5),
            att[2] + Vec3::new(0.0, 0.2, 0.5),
        ];
        let mut s = FloorSolver::new(&p, 0.0).unwrap();
        let eq = s.solve(&robots, Some(&rest)).unwrap().equilibrium.unwrap();
        let w = p.weights();
        let g = p.weight_n();
        // Tilting about edge 2-3 with a vertical cable: T1 = w1 m g, R2 = w2 m g, R3 = w3 m g.
        assert!((eq.tensions_n[0] - w[0] * g).abs() < 1e-4 * g, "{eq:?}");
        assert!(eq.floor_reactions_n[0] < 1e-6 * g);
        for i in 1..3 {
            assert!(
                (eq.floor_reactions_n[i] - w[i] * g).abs() < 1e-4 * g,
                "{eq:?}"
            );
            assert!(eq.tensions_n[i] < 1e-6);
        }
        assert!(eq.on_floor);
        assert!(
            (eq.attachments_m[0].z - 0.05).abs() < 1e-4,
            "{:?}",
            eq.attachments_m
        );
        assert!(eq.rigid(), "rigidity {}", eq.rigidity_error_m);
        assert!((eq.lift_fraction() - w[0]).abs() < 1e-4);
        let (f, m) = independent_residual(&p, &eq, &robots);
        assert!(f < 1e-4 && m < 1e-4, "{f} {m}");
        // The reported residual weighs the pulling cable too, and grows with a wrong reaction.
        assert!(eq.residual < 1e-4, "{eq:?}");
        let mut wrong = eq.floor_reactions_n;
        wrong[1] += 0.1;
        let r = statics_residual(&p, &eq.attachments_m, &robots, &eq.tensions_n, &wrong);
        assert!(r > 0.09, "{r}");
        // Contact: a reaction above CONTACT_SHARE of the weight, not at it or below.
        let share = CONTACT_SHARE * eq.weight_n;
        for (reaction, touching) in [
            (0.0, false),
            (0.5 * share, false),
            (share, false),
            (2.0 * share, true),
        ] {
            let rep = s.report(
                eq.attachments_m,
                eq.tensions_n,
                [0.0, reaction, 0.0],
                &robots,
            );
            assert_eq!(rep.on_floor, touching, "{reaction}");
        }
    }

    #[test]
    fn partly_lifted_by_slanted_cables_balances_with_the_reactions() {
        let p = payload();
        // The robots that would hold the plate rolled 0.3 rad with its centre 5 cm up: its low
        // corner would be below the floor, which takes part of the weight instead.
        let pose = Pose::from_euler(Vec3::new(0.0, 0.0, 0.05), 0.3, 0.0, 0.0);
        let held = solved(&p, &pose, [-0.4, -0.3, -0.3]);
        assert!(held.attachments_m.iter().any(|a| a.z < 0.0));
        let robots = held.robots_m;
        let mut s = FloorSolver::new(&p, 0.0).unwrap();
        let rep = s.solve(&robots, None).unwrap();
        let eq = rep.equilibrium.unwrap();
        assert!(eq.on_floor, "{eq:?}");
        let carried: f64 = eq.floor_reactions_n.iter().sum();
        assert!(carried > 0.01 * eq.weight_n && eq.vertical_pull_n > 0.01 * eq.weight_n);
        assert!((carried + eq.vertical_pull_n - eq.weight_n).abs() < 1e-5 * eq.weight_n);
        assert!(eq.rigid(), "rigidity {}", eq.rigidity_error_m);
        assert!(eq.attachments_m.iter().all(|a| a.z >= -1e-7));
        let (f, m) = independent_residual(&p, &eq, &robots);
        assert!(f < 1e-4 && m < 1e-4, "{f} {m}");
    }

    #[test]
    fn fully_lifted_is_todays_solve() {
        let p = payload();
        let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.1, -0.05, 0.3);
        let held = solved(&p, &pose, [-0.4, -0.3, -0.3]);
        let mut s = FloorSolver::new(&p, 0.0).unwrap();
        let rep = s.solve(&held.robots_m, None).unwrap();
        let today = DirectSolver::new(&p).solve(&held.robots_m).unwrap();
        assert!(matches!(rep.method, FloorMethod::Airborne(_)));
        let eq = rep.equilibrium.unwrap();
        let t = today.equilibrium.unwrap();
        assert_eq!(eq.attachments_m, t.attachments_m);
        assert_eq!(eq.tensions_n, t.tensions_n);
        assert_eq!(eq.floor_reactions_n, [0.0; 3]);
        assert!(!eq.on_floor);
        assert!((eq.lift_fraction() - 1.0).abs() < 1e-6);
        // With the floor just below the hanging payload's lowest corner the answer is the same;
        // with it above, the floor SOCP answers and the floor carries part of the weight.
        let lowest = t
            .attachments_m
            .iter()
            .map(|a| a.z)
            .fold(f64::INFINITY, f64::min);
        for floor_m in [lowest - 1e-3, lowest] {
            // A floor touched by the lowest corner carries nothing: still the airborne answer.
            let mut below = FloorSolver::new(&p, floor_m).unwrap();
            let rep = below.solve(&held.robots_m, None).unwrap();
            assert!(matches!(rep.method, FloorMethod::Airborne(_)), "{rep:?}");
            assert!(!rep.equilibrium.unwrap().on_floor);
        }
        let mut above = FloorSolver::new(&p, lowest + 0.05).unwrap();
        let up = above.solve(&held.robots_m, None).unwrap();
        assert_eq!(up.method, FloorMethod::FloorSocp);
        assert!(up.equilibrium.unwrap().on_floor);
    }

    #[test]
    fn bad_input_and_impossible_robots() {
        let p = payload();
        assert!(FloorSolver::new(&p, f64::NAN).is_err());
        let mut s = FloorSolver::new(&p, 0.0).unwrap();
        let far = [
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(10.0, 0.0, 2.0),
            Vec3::new(5.0, 8.0, 2.0),
        ];
        // Infeasible in the air is infeasible with a floor: the airborne solve answers alone.
        let rep = s.solve(&far, None).unwrap();
        assert_eq!(rep.status, DirectStatus::Infeasible);
        assert_eq!(rep.method, FloorMethod::Airborne(DirectMethod::Socp));
        assert!(rep.equilibrium.is_none() && rep.airborne.is_none());
        let err = s
            .solve(&[far[0], far[1], Vec3::new(f64::INFINITY, 0.0, 0.0)], None)
            .unwrap_err();
        assert!(err.to_string().contains("robots[2].x"), "{err}");
        // Robots sunk below the floor further than the cables reach: no placement above it.
        let sunk = [0, 1, 2].map(|i| p.attachments_world(&resting())[i] - Vec3::z() * 1.5);
        let rep = s.solve(&sunk, None).unwrap();
        assert_eq!(rep.status, DirectStatus::Infeasible);
        assert_eq!(rep.method, FloorMethod::FloorSocp);
    }

    #[test]
    fn on_a_raised_floor_the_plate_rests_at_its_height_oriented_like_the_hanging_payload() {
        // Cables of three lengths, a floor 0.3 m up, no reference: the resting plate takes the
        // orientation of the payload hanging straight below the robots (the documented default).
        let p = Payload::from_config(&PayloadConfig {
            cable_lengths_m: [0.8, 1.0, 1.3],
            ..PayloadConfig::default()
        });
        let floor_m = 0.3;
        let rest = Pose::from_euler(Vec3::new(0.3, 0.2, floor_m), 0.0, 0.0, 0.4);
        let att = p.attachments_world(&rest);
        let robots = [0, 1, 2].map(|i| att[i] + Vec3::new(0.1, -0.05, 0.5));
        let mut s = FloorSolver::new(&p, floor_m).unwrap();
        assert_eq!(s.floor_height_m(), floor_m);
        let rep = s.solve(&robots, None).unwrap();
        assert_eq!(rep.method, FloorMethod::FloorSocp);
        let eq = rep.equilibrium.unwrap();
        let w = p.weights();
        for i in 0..3 {
            assert!((eq.attachments_m[i].z - floor_m).abs() < 1e-6, "{eq:?}");
            assert!(eq.tensions_n[i] < 1e-6, "slack cable {i}: {eq:?}");
            assert!(
                (eq.floor_reactions_n[i] - w[i] * p.weight_n()).abs() < 1e-4 * p.weight_n(),
                "{eq:?} {w:?}"
            );
        }
        assert!(eq.rigid(), "rigidity {}", eq.rigidity_error_m);
        let hanging = p.hanging_below(&robots).unwrap();
        let explicit = s
            .solve(&robots, Some(&hanging))
            .unwrap()
            .equilibrium
            .unwrap();
        for i in 0..3 {
            assert!((eq.attachments_m[i] - explicit.attachments_m[i]).norm() < 1e-9);
        }
        // The interior point's accuracy here: reactions within 1.8e-4 N of w_i m g, a residual
        // of 1.7e-4 (measured).
        let (f, m) = independent_residual(&p, &eq, &robots);
        assert!(f < 5e-4 && m < 5e-4, "{f} {m}");
        // A stretched plate is not rigid.
        let stretched = FloorEquilibrium {
            rigidity_error_m: 1e-3,
            ..eq
        };
        assert!(!stretched.rigid());
        let text = format!("{s:?}");
        assert!(
            text.starts_with("FloorSolver") && text.contains("0.3"),
            "{text}"
        );
    }
}
