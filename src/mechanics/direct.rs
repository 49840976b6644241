//! The direct problem (paper Problems 3-4, DESIGN Sect. 4): given the robots, where does the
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

use super::cone::{ConeReport, cone_report};
use super::statics::equilibrium_residual;
use super::{EDGES, InputError, Payload, Pose, Vec3, check_points};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::SecondOrderConeT,
};
use serde::Serialize;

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
    /// Short machine-readable name: `solved`, `infeasible`, `numerical_trouble`.
    pub fn name(&self) -> &'static str {
        match self {
            DirectStatus::Solved => "solved",
            DirectStatus::Infeasible => "infeasible",
            DirectStatus::NumericalTrouble(_) => "numerical_trouble",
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
    /// Cone coordinates of the robots with respect to the found attachment points.
    pub cone: ConeReport,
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

/// A solve's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectReport {
    /// How the solver ended.
    pub status: DirectStatus,
    /// The equilibrium, when `status` is `Solved`.
    pub equilibrium: Option<Equilibrium>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's own solve time (s).
    pub solve_time_s: f64,
}

const N_VARS: usize = 9;
const N_ROWS: usize = 24;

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

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        // Keep the problem structure so that `b` can be updated in place.
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(100)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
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
        let l = self.payload.cable_lengths_m();
        let r = self.payload.edge_lengths_m();
        for i in 0..3 {
            let o = 4 * i;
            self.b[o] = l[i];
            self.b[o + 1] = robots[i].x;
            self.b[o + 2] = robots[i].y;
            self.b[o + 3] = robots[i].z;
        }
        for (e, _) in EDGES.iter().enumerate() {
            let o = 12 + 4 * e;
            self.b[o] = r[e];
            self.b[o + 1] = 0.0;
            self.b[o + 2] = 0.0;
            self.b[o + 3] = 0.0;
        }
    }

    /// Solves Problem 4 for robots at `robots` (W, m).
    pub fn solve(&mut self, robots: &[Vec3; 3]) -> Result<DirectReport, InputError> {
        check_points("robots", robots)?;
        self.fill_b(robots);
        self.solver
            .update_b(&self.b)
            .expect("presolve and zero dropping are off, so b can be updated");
        self.solver.solve();
        let sol = &self.solver.solution;
        let status = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => DirectStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                DirectStatus::Infeasible
            }
            other => DirectStatus::NumericalTrouble(format!("{other:?}")),
        };
        let equilibrium = (status == DirectStatus::Solved).then(|| {
            let x = &sol.x;
            let attachments_m = [0, 1, 2].map(|i| Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]));
            let weight = self.payload.weight_n();
            // Dual of the cable cone's scalar part: the tension over m g0.
            let tensions_n = [0, 1, 2].map(|i| (sol.z[4 * i] * weight).max(0.0));
            let w = self.payload.weights();
            let com = w[0] * attachments_m[0] + w[1] * attachments_m[1] + w[2] * attachments_m[2];
            let residual = equilibrium_residual(&attachments_m, robots, &com, weight, &tensions_n);
            Equilibrium {
                attachments_m,
                pose: self.payload.pose_from_attachments(&attachments_m),
                tensions_n,
                residual,
                rigidity_error_m: self.payload.rigidity_error_m(&attachments_m),
                cone: cone_report(&attachments_m, robots),
            }
        });
        Ok(DirectReport {
            status,
            equilibrium,
            iterations: sol.iterations,
            solve_time_s: sol.solve_time,
        })
    }
}

/// The constant A of `s = b - A x`: four rows per cone, the scalar row all zero.
fn constraint_matrix() -> CscMatrix<f64> {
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
    CscMatrix::new_from_triplets(N_ROWS, N_VARS, rows, cols, vals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PayloadConfig;
    use crate::mechanics::inverse::{InverseParams, solve_inverse};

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
