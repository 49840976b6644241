//! The direct problem (paper Problems 3-4, docs/DESIGN.md Sect. 4): given the robots, where does the
//! payload hang?
//!
//! Problem 4, the convex relaxation, is solved as a second-order cone program with Clarabel:
//! variables x = (p1, p2, p3) in R^9, minimize sum_i w_i z_i (the height of C, i.e. the potential
//! energy over m g0) subject to |q_i - p_i| <= l_i and |p_i - p_j| <= r_ij. Clarabel's form is
//! `s = b - A x` in a product of second-order cones:
//! - cable i: `b = [l_i; q_i]`, `A = [0; E_i]`;
//! - edge (i, j): `b = [r_ij; 0]`, `A = [0; -(E_i - E_j)]`;
//!
//! with E_i selecting p_i out of x. Only `b` depends on the robots, so one solver object is kept
//! and only `b` is updated between solves.
//!
//! The dual of cable cone i, times m g0, is the cable's tension; the relaxation is tight (the
//! triangle stays rigid) when the cone constraints of Proposition 1 hold. Outside them the optimum
//! may be a shrunken triangle: [`Equilibrium::rigid`] is then false and the report says so.
//!
//! Polishing: an interior-point optimum is accurate to about the square root of its duality gap
//! along directions where the potential energy is flat (a few micrometres here). When the SOCP's
//! triangle is rigid and every cable taut, the answer is refined by Newton's method on the KKT
//! system of the rigid problem (min U subject to |q_i - p_i| = l_i over the six pose
//! coordinates, docs/DESIGN.md Sect. 7's gradients and Hessians), as OSQP polishes its solutions. The
//! polished point is kept only when it lowers the KKT residual and stays within 1 mm of the SOCP's.
//!
//! Near a cone boundary (margin ~1e-3) the interior-point triangle can be non-rigid by more than
//! [`RIGIDITY_TOL_M`] although the relaxation is tight: the edge whose internal force vanishes
//! with the margin is left slack by the solver's tolerance. An SOCP answer up to 1 mm from rigid
//! is therefore polished too, and the polished point is kept only with the certificate of
//! optimality for Problem 4 that [`DirectSolver::solve_warm`] uses (KKT residual ~ 0, every cable
//! pulling, every cone coordinate positive). Without the certificate (outside the cones, where
//! the relaxed optimum really is a shrunken triangle) the SOCP's own answer is reported: not
//! rigid, [`Equilibrium::rigid`] false.
//!
//! Warm start: [`DirectSolver::solve_warm`] runs the same Newton iteration from a guess (the
//! previous control step's pose) and skips the interior-point solver when the answer carries a
//! certificate of optimality for Problem 4 (see its docs).

use super::cone::{ConeReport, cone_report};
use super::stability::{constraint_jacobian, lagrangian_hessian, perturb};
use super::statics::equilibrium_residual;
use super::{EDGES, InputError, Payload, Pose, Vec3, check_points};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::SecondOrderConeT,
};
use nalgebra::{SMatrix, SVector, Vector6};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Rigidity tolerance (m): a solved triangle whose edges deviate less than this is rigid.
pub const RIGIDITY_TOL_M: f64 = 1e-5;

/// How the solve ended. Not an error: bad input is reported as [`InputError`] instead.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "detail")]
pub enum DirectStatus {
    /// An optimal point was found (possibly to reduced accuracy).
    Solved,
    /// No placement of the payload satisfies the cable lengths: the robots are too far apart.
    Infeasible,
    /// The solver stopped without a certificate (iteration limit, numerical error).
    NumericalTrouble(String),
}

impl DirectStatus {
    /// How a Clarabel solve of the direct problem (or its floor-aware variant) ended.
    pub fn of(status: SolverStatus) -> DirectStatus {
        match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => DirectStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                DirectStatus::Infeasible
            }
            other => DirectStatus::NumericalTrouble(format!("{other:?}")),
        }
    }
}

/// The kind of a [`DirectStatus`] without its detail, as reports write it: `solved`,
/// `infeasible`, `numerical_trouble`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DirectStatusKind {
    /// [`DirectStatus::Solved`].
    Solved,
    /// [`DirectStatus::Infeasible`].
    Infeasible,
    /// [`DirectStatus::NumericalTrouble`].
    NumericalTrouble,
}

impl DirectStatus {
    /// The status's kind.
    pub fn kind(&self) -> DirectStatusKind {
        match self {
            DirectStatus::Solved => DirectStatusKind::Solved,
            DirectStatus::Infeasible => DirectStatusKind::Infeasible,
            DirectStatus::NumericalTrouble(_) => DirectStatusKind::NumericalTrouble,
        }
    }
}

/// The payload's equilibrium found by the SOCP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Attachment points p_i in W (m), as the relaxed problem placed them.
    pub attachments_m: [Vec3; 3],
    /// The pose spanned by the attachment points; `None` when they collapsed onto a line.
    pub pose: Option<Pose>,
    /// Cable tensions from the SOCP duals (N); 0 for a slack cable.
    pub tensions_n: [f64; 3],
    /// |W lambda + g| with these tensions at these points (N, N m).
    pub residual: f64,
    /// max_ij | |p_i - p_j| - r_ij | (m).
    pub rigidity_error_m: f64,
    /// Cone coordinates of the robots with respect to the found attachment points. When the
    /// triangle is not rigid they describe the shrunken triangle, where the relaxed optimum puts
    /// the robots on their cone boundaries (margin ~ 0, not the negative margin the rigid
    /// payload would show): judge uniqueness by [`Equilibrium::unique`], which also needs rigidity.
    pub cone: ConeReport,
    /// True when the SOCP's answer was refined by the Newton polish (see the module docs).
    pub polished: bool,
}

impl Equilibrium {
    /// True when the relaxation kept the triangle rigid (a physical pose).
    pub fn rigid(&self) -> bool {
        self.rigidity_error_m <= RIGIDITY_TOL_M
    }

    /// True when the pose is rigid and Proposition 1 guarantees it is the only one.
    pub fn unique(&self) -> bool {
        self.rigid() && self.cone.unique()
    }
}

/// Which method produced a [`DirectReport`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DirectMethod {
    /// Clarabel's interior-point solution of the SOCP (then polished when rigid).
    Socp,
    /// Newton's method on the rigid problem with a certificate of SOCP optimality.
    CertifiedNewton,
}

/// A solve's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectReport {
    /// How the solver ended.
    pub status: DirectStatus,
    /// Which method answered.
    pub method: DirectMethod,
    /// The equilibrium, when `status` is `Solved`.
    pub equilibrium: Option<Equilibrium>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's own solve time (s).
    pub solve_time_s: f64,
}

/// Variables of Problem 4: the three attachment points.
pub(super) const N_VARS: usize = 9;
/// Rows of Problem 4's cones: 6 second-order cones of dimension 4.
pub(super) const N_ROWS: usize = 24;

/// A reusable direct-problem solver for one payload. Not `Sync`: give each thread its own.
pub struct DirectSolver {
    solver: DefaultSolver<f64>,
    payload: Payload,
    b: Vec<f64>,
}

impl std::fmt::Debug for DirectSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DirectSolver").finish_non_exhaustive()
    }
}

/// The solver settings of the direct problem (shared with [`super::floor`]).
pub(super) fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        // Keep the problem structure so that `b` can be updated in place.
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        // Measured on this 9-variable problem: iterative refinement costs more than it gains
        // (the polish restores full accuracy), so it is off; default tolerances otherwise.
        .iterative_refinement_enable(false)
        .max_iter(100)
        .build()
        .expect("static solver settings are valid")
}

impl DirectSolver {
    /// A solver for `payload`; the first [`DirectSolver::solve`] sets the robots.
    pub fn new(payload: &Payload) -> DirectSolver {
        let w = payload.weights();
        let mut q = vec![0.0; N_VARS];
        for i in 0..3 {
            q[3 * i + 2] = w[i];
        }
        let p = CscMatrix::<f64>::zeros((N_VARS, N_VARS));
        let a = constraint_matrix();
        let b = vec![0.0; N_ROWS];
        let cones: Vec<_> = (0..6).map(|_| SecondOrderConeT(4)).collect();
        let mut this = DirectSolver {
            solver: DefaultSolver::new(&p, &q, &a, &b, &cones, settings())
                .expect("the direct problem's dimensions are consistent"),
            payload: payload.clone(),
            b,
        };
        this.fill_b(&[Vec3::zeros(); 3]);
        this
    }

    /// The payload this solver was built for.
    pub fn payload(&self) -> &Payload {
        &self.payload
    }

    fn fill_b(&mut self, robots: &[Vec3; 3]) {
        fill_cone_b(&self.payload, robots, &mut self.b);
    }

    /// Solves the direct problem for robots at `robots` (W, m): first Newton's method from the
    /// payload hanging straight below the robots, accepted only with its certificate of
    /// optimality (see [`DirectSolver::solve_warm`]), else the SOCP with Clarabel.
    pub fn solve(&mut self, robots: &[Vec3; 3]) -> Result<DirectReport, InputError> {
        check_points("robots", robots)?;
        if let Some(guess) = self.payload.hanging_below(robots)
            && let Some(rep) = self.try_certified(robots, &guess)
        {
            return Ok(rep);
        }
        self.solve_socp_unchecked(robots)
    }

    /// Solves Problem 4 with Clarabel, always (the reference path; polished when rigid).
    pub fn solve_socp(&mut self, robots: &[Vec3; 3]) -> Result<DirectReport, InputError> {
        check_points("robots", robots)?;
        self.solve_socp_unchecked(robots)
    }

    fn solve_socp_unchecked(&mut self, robots: &[Vec3; 3]) -> Result<DirectReport, InputError> {
        self.fill_b(robots);
        self.solver
            .update_b(&self.b)
            .expect("presolve and zero dropping are off, so b can be updated");
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = DirectStatus::of(sol.status);
        let equilibrium = (status == DirectStatus::Solved).then(|| {
            let x = &sol.x;
            let attachments_m = [0, 1, 2].map(|i| Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]));
            // Dual of the cable cone's scalar part: the tension over m g0.
            let weight = self.payload.weight_n();
            let tensions_n = [0, 1, 2].map(|i| (sol.z[4 * i] * weight).max(0.0));
            let pose = self.payload.pose_from_attachments(&attachments_m);
            let rigidity_m = self.payload.rigidity_error_m(&attachments_m);
            let polished = match pose {
                Some(p) if rigidity_m <= POLISH_REACH_M => {
                    let mu = mu_from_tensions(&self.payload, &tensions_n);
                    newton_rigid(&self.payload, &p, robots, mu, POLISH_ITERATIONS)
                        .filter(|n| n.improves_on(&self.payload, &p, robots, mu, POLISH_MAX_STEP))
                        .map(|n| {
                            let eq = self.equilibrium_of_pose(&n.pose, robots, n.tensions_n, true);
                            (n, eq)
                        })
                        .filter(|(n, eq)| {
                            rigidity_m <= POLISH_RIGIDITY_M || certified(n.kkt_residual, eq)
                        })
                        .map(|(_, eq)| eq)
                }
                _ => None,
            };
            polished
                .unwrap_or_else(|| self.equilibrium(attachments_m, pose, robots, tensions_n, false))
        });
        Ok(DirectReport {
            status,
            method: DirectMethod::Socp,
            equilibrium,
            iterations: sol.iterations,
            solve_time_s: sol.solve_time,
        })
    }

    /// Solves the direct problem starting from a guess of the pose (for example the previous
    /// control step's), without the interior-point solver when it can prove it is not needed.
    ///
    /// Newton's method on the rigid problem runs from `guess`. Its answer is accepted only with a
    /// certificate that it is the SOCP's optimum: the KKT residual vanishes, every cable pulls,
    /// and every cone coordinate is positive. Then the internal forces of the triangle, which are
    /// the cone coordinates times the cable multipliers (paper eq. 8), are positive too, so the
    /// point satisfies the KKT conditions of the convex Problem 4 and is its unique optimum
    /// (Proposition 1). Otherwise this falls back to the SOCP. `iterations` and `solve_time_s`
    /// are those of the SOCP, 0 when the certificate held.
    pub fn solve_warm(
        &mut self,
        robots: &[Vec3; 3],
        guess: &Pose,
    ) -> Result<DirectReport, InputError> {
        check_points("robots", robots)?;
        if let Some(rep) = self.try_certified(robots, guess) {
            return Ok(rep);
        }
        self.solve_socp_unchecked(robots)
    }

    fn try_certified(&self, robots: &[Vec3; 3], guess: &Pose) -> Option<DirectReport> {
        if !guess.position_m.iter().all(|x| x.is_finite()) {
            return None;
        }
        let p = self.payload.attachments_world(guess);
        let t = super::statics::equilibrium_tensions(
            &p,
            robots,
            &guess.position_m,
            self.payload.weight_n(),
        );
        // A guess whose cables would push is too far off to start from.
        let mu = mu_from_tensions(&self.payload, &t.tensions_n.map(|x| x.max(1e-3)));
        let n = newton_rigid(&self.payload, guess, robots, mu, WARM_ITERATIONS)?;
        let eq = self.equilibrium_of_pose(&n.pose, robots, n.tensions_n, true);
        certified(n.kkt_residual, &eq).then_some(DirectReport {
            status: DirectStatus::Solved,
            method: DirectMethod::CertifiedNewton,
            equilibrium: Some(eq),
            iterations: 0,
            solve_time_s: 0.0,
        })
    }

    fn equilibrium_of_pose(
        &self,
        pose: &Pose,
        robots: &[Vec3; 3],
        tensions_n: [f64; 3],
        polished: bool,
    ) -> Equilibrium {
        let attachments_m = self.payload.attachments_world(pose);
        self.equilibrium(attachments_m, Some(*pose), robots, tensions_n, polished)
    }

    /// The report of attachment points and tensions; gravity acts at C = sum w_i p_i (the centre
    /// of mass for a rigid triangle, the weighted centre for a shrunken one).
    fn equilibrium(
        &self,
        attachments_m: [Vec3; 3],
        pose: Option<Pose>,
        robots: &[Vec3; 3],
        tensions_n: [f64; 3],
        polished: bool,
    ) -> Equilibrium {
        let w = self.payload.weights();
        let com = w[0] * attachments_m[0] + w[1] * attachments_m[1] + w[2] * attachments_m[2];
        Equilibrium {
            attachments_m,
            pose,
            tensions_n,
            residual: equilibrium_residual(
                &attachments_m,
                robots,
                &com,
                self.payload.weight_n(),
                &tensions_n,
            ),
            rigidity_error_m: self.payload.rigidity_error_m(&attachments_m),
            cone: cone_report(&attachments_m, robots),
            polished,
        }
    }
}

/// An SOCP triangle this close to rigid (m) is polished unconditionally (the polish only
/// removes the interior-point solver's last digits).
const POLISH_RIGIDITY_M: f64 = 1e-6;
/// An SOCP triangle up to this far from rigid (m) is polished when the polished point carries
/// the certificate of [`certified`]: near a cone boundary an edge's internal force (eta times
/// the cable multiplier, paper eq. 8) is nearly zero, so the interior-point solver leaves that
/// edge slack by about the square root of its duality gap (1.2e-5 m measured at margin 0.001,
/// above [`RIGIDITY_TOL_M`]); the certified polished point is the SOCP's exact optimum.
const POLISH_REACH_M: f64 = 1e-3;
/// Every cable must pull at least this much (N) for the polish (all constraints active).
const POLISH_MIN_TENSION_N: f64 = 1e-6;
/// The polish may move the payload by at most this much (m, rad).
const POLISH_MAX_STEP: f64 = 1e-3;
/// Newton iterations of the polish (it starts within micrometres: 2 are usually enough).
const POLISH_ITERATIONS: usize = 4;
/// Newton iterations of the warm start.
const WARM_ITERATIONS: usize = 12;
/// KKT residual (N, N m, m^2) below which the warm start has converged.
const WARM_KKT_TOL: f64 = 1e-11;
/// Smallest cone coordinate the warm start's certificate accepts.
const WARM_MIN_MARGIN: f64 = 1e-9;
/// Largest Newton step of the warm start (m and rad): a trust region.
const WARM_MAX_STEP: f64 = 0.2;

/// The certificate that a rigid Newton point is the optimum of Problem 4: the KKT residual of
/// the rigid problem vanishes, every cable pulls and every cone coordinate is positive. Then the
/// triangle's internal forces (the cone coordinates times the cable multipliers, paper eq. 8)
/// are positive too, so the point satisfies the KKT conditions of the convex Problem 4 and is its
/// unique optimum (Proposition 1).
fn certified(kkt_residual: f64, eq: &Equilibrium) -> bool {
    kkt_residual < WARM_KKT_TOL
        && eq.tensions_n.iter().all(|&t| t > POLISH_MIN_TENSION_N)
        && eq.cone.margin > WARM_MIN_MARGIN
}

fn mu_from_tensions(payload: &Payload, tensions_n: &[f64; 3]) -> Vec3 {
    let l = payload.cable_lengths_m();
    Vec3::new(
        tensions_n[0] / l[0],
        tensions_n[1] / l[1],
        tensions_n[2] / l[2],
    )
}

/// The result of Newton's method on the rigid problem.
struct RigidNewton {
    pose: Pose,
    tensions_n: [f64; 3],
    kkt_residual: f64,
}

impl RigidNewton {
    /// True when this answer lowers the KKT residual of `start` and stays within `max_step`.
    fn improves_on(
        &self,
        payload: &Payload,
        start: &Pose,
        robots: &[Vec3; 3],
        mu: Vec3,
        max_step: f64,
    ) -> bool {
        let moved = (self.pose.position_m - start.position_m).norm();
        let turned = crate::frames::rotation_angle_between(
            &self.pose.world_from_body,
            &start.world_from_body,
        );
        self.kkt_residual < kkt_residual(payload, start, robots, &mu).norm()
            && moved < max_step
            && turned < max_step
            && self.tensions_n.iter().all(|&t| t > 0.0)
    }
}

/// KKT residual of the rigid problem min U s.t. |q_i - p_i| = l_i at (pose, mu):
/// `[grad U + G^T mu; h]`.
fn kkt_residual(payload: &Payload, pose: &Pose, robots: &[Vec3; 3], mu: &Vec3) -> SVector<f64, 9> {
    let lengths = payload.cable_lengths_m();
    let grad_u = Vector6::new(0.0, 0.0, payload.weight_n(), 0.0, 0.0, 0.0);
    let g = constraint_jacobian(payload, pose, robots);
    let stat = grad_u + g.transpose() * mu;
    let p = payload.attachments_world(pose);
    let mut r = SVector::<f64, 9>::zeros();
    r.fixed_rows_mut::<6>(0).copy_from(&stat);
    for i in 0..3 {
        r[6 + i] = 0.5 * ((robots[i] - p[i]).norm_squared() - lengths[i] * lengths[i]);
    }
    r
}

/// Newton's method on the KKT system of the rigid problem:
/// `[H_L G^T; G 0] [dx; dmu] = -[grad U + G^T mu; h]` with x = (dr, phi) and mu_i = T_i / l_i,
/// steps limited to [`WARM_MAX_STEP`]. `None` when the KKT matrix is singular or the iteration
/// diverges.
fn newton_rigid(
    payload: &Payload,
    start: &Pose,
    robots: &[Vec3; 3],
    mu0: Vec3,
    iterations: usize,
) -> Option<RigidNewton> {
    let lengths = payload.cable_lengths_m();
    let mut pose = *start;
    let mut mu = mu0;
    let mut r = kkt_residual(payload, &pose, robots, &mu);
    for _ in 0..iterations {
        if r.norm() < 1e-14 {
            break;
        }
        let g = constraint_jacobian(payload, &pose, robots);
        let t = [0, 1, 2].map(|i| mu[i] * lengths[i]);
        let hl = lagrangian_hessian(payload, &pose, robots, &t);
        let mut k = SMatrix::<f64, 9, 9>::zeros();
        k.fixed_view_mut::<6, 6>(0, 0).copy_from(&hl);
        k.fixed_view_mut::<6, 3>(0, 6).copy_from(&g.transpose());
        k.fixed_view_mut::<3, 6>(6, 0).copy_from(&g);
        let mut step = k.lu().solve(&(-r))?;
        let size = step.fixed_rows::<6>(0).amax();
        if !size.is_finite() {
            return None;
        }
        if size > WARM_MAX_STEP {
            step *= WARM_MAX_STEP / size;
        }
        pose = perturb(&pose, &Vector6::from_iterator(step.iter().take(6).copied()));
        mu += Vec3::new(step[6], step[7], step[8]);
        r = kkt_residual(payload, &pose, robots, &mu);
    }
    let kkt = r.norm();
    kkt.is_finite().then(|| RigidNewton {
        pose,
        tensions_n: [0, 1, 2].map(|i| mu[i] * lengths[i]),
        kkt_residual: kkt,
    })
}

/// The first [`N_ROWS`] entries of `b` for robots at `robots`: `[l_i; q_i]` per cable cone,
/// `[r_ij; 0]` per edge cone (shared with [`super::floor`]).
pub(super) fn fill_cone_b(payload: &Payload, robots: &[Vec3; 3], b: &mut [f64]) {
    let l = payload.cable_lengths_m();
    let r = payload.edge_lengths_m();
    for i in 0..3 {
        let o = 4 * i;
        b[o] = l[i];
        b[o + 1] = robots[i].x;
        b[o + 2] = robots[i].y;
        b[o + 3] = robots[i].z;
    }
    for (e, _) in EDGES.iter().enumerate() {
        let o = 12 + 4 * e;
        b[o] = r[e];
        b[o + 1] = 0.0;
        b[o + 2] = 0.0;
        b[o + 3] = 0.0;
    }
}

/// The constant A of `s = b - A x`: four rows per cone, the scalar row all zero.
fn constraint_matrix() -> CscMatrix<f64> {
    let (rows, cols, vals) = cone_triplets();
    CscMatrix::new_from_triplets(N_ROWS, N_VARS, rows, cols, vals)
}

/// The triplets (row, column, value) of [`constraint_matrix`] (shared with [`super::floor`],
/// which appends its own rows).
pub(super) fn cone_triplets() -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let mut rows = Vec::new();
    let mut cols = Vec::new();
    let mut vals = Vec::new();
    // Cable cones: s = [l_i; q_i - p_i] = b - A x with A = [0; E_i].
    for i in 0..3 {
        for k in 0..3 {
            rows.push(4 * i + 1 + k);
            cols.push(3 * i + k);
            vals.push(1.0);
        }
    }
    // Edge cones: s = [r_ij; p_i - p_j] with A = [0; -(E_i - E_j)].
    for (e, &(i, j)) in EDGES.iter().enumerate() {
        for k in 0..3 {
            let row = 12 + 4 * e + 1 + k;
            rows.push(row);
            cols.push(3 * i + k);
            vals.push(-1.0);
            rows.push(row);
            cols.push(3 * j + k);
            vals.push(1.0);
        }
    }
    (rows, cols, vals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PayloadConfig;
    use crate::mechanics::InverseSolution;
    use crate::mechanics::inverse::{InverseParams, solve_inverse};
    use crate::mechanics::test_fixtures::solved;

    /// The payload with cables of `cable_lengths_m`, held by the inverse problem's robots at a
    /// tilted pose well inside the cones: (payload, pose, configuration).
    fn held(cable_lengths_m: [f64; 3]) -> (Payload, Pose, InverseSolution) {
        let payload = Payload::from_config(&PayloadConfig {
            cable_lengths_m,
            ..PayloadConfig::default()
        });
        let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.1, -0.05, 0.3);
        let inv = solved(&payload, &pose, [-0.4, -0.3, -0.3]);
        (payload, pose, inv)
    }

    #[test]
    fn recovers_an_inverse_solution() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let pose = Pose::from_euler(Vec3::new(0.45, 0.5, 1.0), 0.1, -0.05, 0.3);
        let params = InverseParams::from_array([-0.4, -0.3, -0.3]);
        let inv = *solve_inverse(&payload, &pose, &params)
            .unwrap()
            .solution()
            .unwrap();
        assert!(inv.cone.unique(), "{:?}", inv.cone);
        let mut solver = DirectSolver::new(&payload);
        let rep = solver.solve(&inv.robots_m).unwrap();
        assert_eq!(rep.status, DirectStatus::Solved);
        let eq = rep.equilibrium.unwrap();
        for i in 0..3 {
            assert!((eq.attachments_m[i] - inv.attachments_m[i]).norm() < 1e-5);
            assert!(
                (eq.tensions_n[i] - inv.tensions_n[i]).abs() < 1e-4,
                "{eq:?}"
            );
        }
        assert!(eq.rigid() && eq.unique());
        assert!(eq.residual < 1e-4);
    }

    #[test]
    fn unique_needs_both_a_rigid_triangle_and_every_robot_inside_its_cone() {
        let (payload, _, inv) = held([1.0; 3]);
        let mut solver = DirectSolver::new(&payload);
        assert!(format!("{solver:?}").starts_with("DirectSolver"));
        let eq = solver.solve(&inv.robots_m).unwrap().equilibrium.unwrap();
        assert!(eq.rigid() && eq.cone.unique() && eq.unique());
        let stretched = Equilibrium {
            rigidity_error_m: 1e-3,
            ..eq
        };
        assert!(stretched.cone.unique() && !stretched.unique());
        let outside = Equilibrium {
            cone: ConeReport {
                margin: -0.1,
                ..eq.cone
            },
            ..eq
        };
        assert!(outside.rigid() && !outside.unique());
    }

    #[test]
    fn the_certificate_needs_each_of_its_inequalities_strictly() {
        // At equality a cable or a cone coordinate may be inactive, so the rigid Newton point
        // need not be the SOCP's optimum; and a KKT residual at the tolerance has not converged.
        let (payload, _, inv) = held([1.0; 3]);
        let eq = DirectSolver::new(&payload)
            .solve(&inv.robots_m)
            .unwrap()
            .equilibrium
            .unwrap();
        assert!(certified(0.0, &eq));
        assert!(!certified(WARM_KKT_TOL, &eq));
        assert!(!certified(f64::NAN, &eq));
        let slack = Equilibrium {
            tensions_n: [eq.tensions_n[0], POLISH_MIN_TENSION_N, eq.tensions_n[2]],
            ..eq
        };
        assert!(!certified(0.0, &slack));
        let on_the_boundary = Equilibrium {
            cone: ConeReport {
                margin: WARM_MIN_MARGIN,
                ..eq.cone
            },
            ..eq
        };
        assert!(!certified(0.0, &on_the_boundary));
    }

    #[test]
    fn a_polish_must_lower_the_residual_stay_within_its_step_and_keep_every_cable_pulling() {
        let (payload, exact, inv) = held([1.0; 3]);
        let mu = mu_from_tensions(&payload, &inv.tensions_n);
        // The start: 0.5 mm off the exact pose, so its KKT residual is about 1e-3.
        let start = Pose {
            position_m: exact.position_m + Vec3::new(5e-4, 0.0, 0.0),
            ..exact
        };
        let start_kkt = kkt_residual(&payload, &start, &inv.robots_m, &mu).norm();
        assert!(start_kkt > 1e-5, "{start_kkt}");
        let good = RigidNewton {
            pose: exact,
            tensions_n: inv.tensions_n,
            kkt_residual: 0.0,
        };
        let improves = |n: &RigidNewton, max_step: f64| {
            n.improves_on(&payload, &start, &inv.robots_m, mu, max_step)
        };
        assert!(improves(&good, 1e-3));
        // Each condition at its boundary: no better than the start, a step of exactly the
        // bound in position and in angle, a cable that does not pull.
        let no_better = RigidNewton {
            kkt_residual: start_kkt,
            ..good
        };
        assert!(!improves(&no_better, 1e-3));
        let far = RigidNewton {
            pose: Pose {
                position_m: start.position_m + Vec3::new(0.0, 2e-3, 0.0),
                ..start
            },
            ..good
        };
        let moved = (far.pose.position_m - start.position_m).norm();
        assert!(!improves(&far, moved) && improves(&far, 1.01 * moved));
        let turned = RigidNewton {
            pose: perturb(&start, &Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 2e-3)),
            ..good
        };
        let angle = crate::frames::rotation_angle_between(
            &turned.pose.world_from_body,
            &start.world_from_body,
        );
        assert!(!improves(&turned, angle) && improves(&turned, 1.01 * angle));
        let slack = RigidNewton {
            tensions_n: [inv.tensions_n[0], 0.0, inv.tensions_n[2]],
            ..good
        };
        assert!(!improves(&slack, 1e-3));
    }

    #[test]
    fn the_multipliers_of_an_exact_equilibrium_are_its_tensions_over_the_cable_lengths() {
        // The rigid problem's constraint is (|q - p|^2 - l^2) / 2 = 0, whose gradient has the
        // cable's length: T = mu l. Three cables shorter than their tensions in newtons, so that
        // T / l, T * l and T % l all differ.
        let (payload, pose, inv) = held([0.6, 0.7, 0.5]);
        for (t, l) in inv.tensions_n.iter().zip(payload.cable_lengths_m()) {
            assert!(t > l, "{:?}", inv.tensions_n);
        }
        let mu = mu_from_tensions(&payload, &inv.tensions_n);
        let r = kkt_residual(&payload, &pose, &inv.robots_m, &mu).norm();
        assert!(r < 1e-9, "{r}");
        let wrong = Vec3::from(inv.tensions_n);
        assert!(kkt_residual(&payload, &pose, &inv.robots_m, &wrong).norm() > 1e-2);
    }

    #[test]
    fn cables_of_other_lengths_start_newton_from_the_payload_hanging_below_them() {
        let (payload, _, inv) = held([0.8, 1.0, 1.3]);
        let rep = DirectSolver::new(&payload).solve(&inv.robots_m).unwrap();
        assert_eq!(rep.method, DirectMethod::CertifiedNewton, "{rep:?}");
        let eq = rep.equilibrium.unwrap();
        for i in 0..3 {
            assert!((eq.attachments_m[i] - inv.attachments_m[i]).norm() < 1e-9);
            assert!(
                (eq.tensions_n[i] - inv.tensions_n[i]).abs() < 1e-9,
                "{eq:?}"
            );
        }
    }

    #[test]
    fn warm_start_agrees_with_the_cold_solve_and_falls_back_outside_the_cones() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let mut solver = DirectSolver::new(&payload);
        let pose = Pose::from_euler(Vec3::new(0.2, -0.3, 1.2), 0.2, -0.25, 1.0);
        let inv = *solve_inverse(
            &payload,
            &pose,
            &InverseParams::from_array([-0.3, -0.4, -0.35]),
        )
        .unwrap()
        .solution()
        .unwrap();
        // A guess 5 cm and ~0.1 rad away.
        let guess = Pose::from_euler(Vec3::new(0.25, -0.25, 1.15), 0.25, -0.2, 1.1);
        let warm = solver.solve_warm(&inv.robots_m, &guess).unwrap();
        assert_eq!(
            warm.method,
            DirectMethod::CertifiedNewton,
            "the certificate should hold"
        );
        let eq = warm.equilibrium.unwrap();
        for i in 0..3 {
            assert!((eq.attachments_m[i] - inv.attachments_m[i]).norm() < 1e-10);
            assert!((eq.tensions_n[i] - inv.tensions_n[i]).abs() < 1e-10);
        }
        // Outside the cones the certificate fails and the SOCP answers (non-rigid here).
        let c = Vec3::new(0.5, 0.29, 2.0);
        let rep = solver.solve_warm(&[c, c, c], &guess).unwrap();
        assert_eq!(rep.method, DirectMethod::Socp);
        assert!(!rep.equilibrium.unwrap().rigid());
    }

    #[test]
    fn a_triangle_slack_just_outside_the_cones_is_not_polished_to_the_rigid_pose() {
        // The round trip's boundary case moved just outside a cone (margin -0.00023): the rigid
        // equilibrium of these robots exists (the inverse problem built it) but pushes one edge,
        // so the SOCP's triangle folds by 0.17 mm. Newton would converge to the rigid pose; the
        // polish must refuse it, as it carries no certificate (a cone coordinate is negative).
        let payload = Payload::from_config(&PayloadConfig::default());
        let pose = Pose::from_euler(
            Vec3::new(0.0, 0.0, 0.5),
            -0.20215130430887734,
            -0.17100481781800922,
            0.0,
        );
        let inv = solved(
            &payload,
            &pose,
            [-1.0503645021258459, -0.2047349090048195, -0.806158057679567],
        );
        assert!((-3e-4..-2e-4).contains(&inv.cone.margin), "{:?}", inv.cone);
        let rep = DirectSolver::new(&payload)
            .solve_socp(&inv.robots_m)
            .unwrap();
        assert_eq!(rep.status, DirectStatus::Solved);
        let eq = rep.equilibrium.unwrap();
        assert!(!eq.polished, "{eq:?}");
        assert!(
            (1e-4..POLISH_REACH_M).contains(&eq.rigidity_error_m),
            "{}",
            eq.rigidity_error_m
        );
        assert!(!eq.rigid() && !eq.unique());
        assert!((eq.attachments_m[0] - inv.attachments_m[0]).norm() > 1e-5);
    }

    #[test]
    fn robots_too_far_apart_are_infeasible() {
        let payload = Payload::from_config(&PayloadConfig::default());
        let mut solver = DirectSolver::new(&payload);
        let robots = [
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(10.0, 0.0, 2.0),
            Vec3::new(5.0, 8.0, 2.0),
        ];
        let rep = solver.solve(&robots).unwrap();
        assert_eq!(rep.status, DirectStatus::Infeasible);
        assert!(rep.equilibrium.is_none());
        let err = solver
            .solve(&[robots[0], robots[1], Vec3::new(0.0, f64::NAN, 0.0)])
            .unwrap_err();
        assert!(err.to_string().contains("robots[2].y"));
    }
}
