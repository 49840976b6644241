//! The exact solver of the per-robot quadratic program of eq. (15).
//!
//! ```text
//! minimize   |u - u*|^2            u in R^3
//! subject to g_k^T u >= h_k        k = 0 .. m-1,  m <= 4
//! ```
//!
//! With `u* = K q_e` this is eq. (15): `|K q_e - u|^2` is the discrepancy from the exponentially
//! convergent velocity (11); the rows are the monotone-decrease inequality (12) and the cone
//! guards (13/14) of [`super::law`].
//!
//! # Method: active-set enumeration
//! The objective is strictly convex, so the minimizer is unique and is the only point satisfying
//! the KKT conditions
//!
//! ```text
//! u - u* = sum_{k in S} lambda_k n_k,  lambda_k >= 0,  n_k^T u = b_k (k in S),  n_k^T u >= b_k (all k)
//! ```
//!
//! where `n_k = g_k / |g_k|`, `b_k = h_k / |g_k|` are the rows scaled to unit normals and the
//! multipliers of the original rows are `mu_k = 2 lambda_k / |g_k|`. By Caratheodory's theorem for
//! cones the multipliers can always be chosen on a set S of *linearly independent* normals, so it
//! suffices to try the at most `1 + 4 + 6 + 4 = 15` subsets S of size 0..3 with a non-singular Gram
//! matrix, smallest first. For each S the multipliers solve `G_SS lambda = r_S` with the Gram
//! matrix `G_kl = n_k^T n_l` and the violations `r_k = b_k - n_k^T u*`, and the slack of every
//! other row is `sum_{k in S} lambda_k G_kl - r_l`: the whole search runs on a 4x4 Gram matrix
//! and four numbers, with no allocation. When no subset passes, the constraints have no common
//! point and the answer is [`QpOutcome::Infeasible`] (a status, not an error).
//!
//! Parallel or anti-parallel normals make their pairs' Gram matrices singular; those subsets are
//! skipped, which is exact by the argument above. A row whose normal is (numerically) zero reads
//! `0 >= h_k`: it is dropped when `h_k <= 0` and makes the problem infeasible otherwise.
//!
//! [`Qp3::admits_only_zero`] tells when the feasible set is the single point `u = 0`: the
//! situation of the paper's invariant set (Sect. 4, "Convergence properties of (15)").

use nalgebra::Vector3;

/// Most constraints a [`Qp3`] holds: (12) and the three cone guards of one robot.
pub const MAX_CONSTRAINTS: usize = 4;

/// Normals shorter than this are treated as zero (the row then reads `0 >= h`).
pub const ZERO_NORMAL: f64 = 1e-12;

/// Relative tolerance of the KKT checks (primal feasibility, multiplier sign). Row k's absolute
/// tolerance is this times `1 + |u*| + |b_k|`, the scale of the rounding in its slack.
pub const KKT_RTOL: f64 = 1e-9;

/// Smallest `1 - (n_a . n_b)^2` (the squared sine of the angle between two unit normals) for
/// which a pair is treated as linearly independent.
const PAIR_DET_MIN: f64 = 1e-12;

/// Smallest |n_a . (n_b x n_c)| (the volume three unit normals span) for which a triple is
/// treated as linearly independent. Computed from the normals, not from the Gram determinant,
/// whose cancellation error (~1e-16) would pass exactly coplanar triples.
const TRIPLE_VOLUME_MIN: f64 = 1e-9;

/// The 15 subsets of {0, 1, 2, 3} of size 0..3, smallest first (bit k = constraint k).
const SUBSETS: [u8; 15] = [
    0b0000, 0b0001, 0b0010, 0b0100, 0b1000, 0b0011, 0b0101, 0b0110, 0b1001, 0b1010, 0b1100, 0b0111,
    0b1011, 0b1101, 0b1110,
];

/// A set of constraint indices (bit k = constraint k), e.g. the rows active at the optimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ActiveSet(u8);

impl ActiveSet {
    /// No constraint.
    pub const EMPTY: ActiveSet = ActiveSet(0);

    /// The set with the given bits (bit k = constraint k); bits above [`MAX_CONSTRAINTS`] are
    /// dropped.
    pub const fn from_bits(bits: u8) -> ActiveSet {
        ActiveSet(bits & ((1 << MAX_CONSTRAINTS) - 1))
    }

    /// The bit mask.
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// True when constraint `k` is in the set.
    pub const fn contains(self, k: usize) -> bool {
        k < MAX_CONSTRAINTS && self.0 & (1 << k) != 0
    }

    /// Number of constraints in the set.
    pub const fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// True when the set is empty.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The indices in the set, ascending.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        (0..MAX_CONSTRAINTS).filter(move |&k| self.contains(k))
    }
}

/// Bad input to [`Qp3`] (as opposed to an infeasible problem, which is a [`QpOutcome`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum QpError {
    /// More than [`MAX_CONSTRAINTS`] rows.
    #[error("the 3-variable QP holds at most {MAX_CONSTRAINTS} constraints")]
    TooManyConstraints,
    /// A NaN or infinite number in the target or a row.
    #[error("QP input `{field}` must be finite")]
    NonFinite {
        /// `target`, `normal` or `bound`.
        field: &'static str,
    },
}

/// The minimizer and its certificate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSolution {
    /// The minimizer u (units of the target, m/s for the control law).
    pub u: Vector3<f64>,
    /// The rows whose KKT multiplier certifies the optimum (active with independent normals).
    pub active: ActiveSet,
    /// KKT multipliers mu_k of the rows as given (`2 (u - u*) = sum_k mu_k g_k`), zero off the
    /// active set.
    pub multipliers: [f64; MAX_CONSTRAINTS],
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum QpOutcome {
    /// The unique minimizer.
    Solved(QpSolution),
    /// The constraints have no common point.
    Infeasible,
}

impl QpOutcome {
    /// The solution, when solved.
    pub fn solution(&self) -> Option<&QpSolution> {
        match self {
            QpOutcome::Solved(s) => Some(s),
            QpOutcome::Infeasible => None,
        }
    }
}

/// The QP `min |u - u*|^2 s.t. g_k^T u >= h_k` in three variables with at most four rows.
/// Lives on the stack (no heap allocation); build it with [`Qp3::new`] and [`Qp3::push`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Qp3 {
    target: Vector3<f64>,
    /// Unit normals n_k (zero for a dropped row).
    normals: [Vector3<f64>; MAX_CONSTRAINTS],
    /// Scaled bounds b_k = h_k / |g_k|.
    bounds: [f64; MAX_CONSTRAINTS],
    /// |g_k| (0 for a dropped row).
    scales: [f64; MAX_CONSTRAINTS],
    len: usize,
    /// Rows that take part in the search (not dropped zero rows).
    live: u8,
    /// A zero row with a positive bound was pushed.
    contradiction: bool,
}

impl Qp3 {
    /// The problem with target `u*` and no constraints yet.
    pub fn new(target: Vector3<f64>) -> Result<Qp3, QpError> {
        if !target.iter().all(|x| x.is_finite()) {
            return Err(QpError::NonFinite { field: "target" });
        }
        Ok(Qp3 {
            target,
            normals: [Vector3::zeros(); MAX_CONSTRAINTS],
            bounds: [0.0; MAX_CONSTRAINTS],
            scales: [0.0; MAX_CONSTRAINTS],
            len: 0,
            live: 0,
            contradiction: false,
        })
    }

    /// Adds the row `normal^T u >= bound`; returns its index (the bit of [`ActiveSet`]).
    pub fn push(&mut self, normal: Vector3<f64>, bound: f64) -> Result<usize, QpError> {
        if self.len == MAX_CONSTRAINTS {
            return Err(QpError::TooManyConstraints);
        }
        if !normal.iter().all(|x| x.is_finite()) {
            return Err(QpError::NonFinite { field: "normal" });
        }
        if !bound.is_finite() {
            return Err(QpError::NonFinite { field: "bound" });
        }
        let k = self.len;
        let scale = normal.norm();
        if scale < ZERO_NORMAL {
            // 0 >= bound: either always true (dropped) or never.
            if bound > 0.0 {
                self.contradiction = true;
            }
        } else {
            self.normals[k] = normal / scale;
            self.bounds[k] = bound / scale;
            self.scales[k] = scale;
            self.live |= 1 << k;
        }
        self.len += 1;
        Ok(k)
    }

    /// The target u*.
    pub fn target(&self) -> &Vector3<f64> {
        &self.target
    }

    /// Number of rows pushed.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no row was pushed.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Absolute KKT tolerance of each row.
    fn tolerances(&self) -> [f64; MAX_CONSTRAINTS] {
        let base = 1.0 + self.target.norm();
        let mut tol = [0.0; MAX_CONSTRAINTS];
        for (t, b) in tol.iter_mut().zip(&self.bounds[..self.len]) {
            *t = KKT_RTOL * (base + b.abs());
        }
        tol
    }

    /// Solves the QP exactly by active-set enumeration.
    pub fn solve(&self) -> QpOutcome {
        self.solve_with_hint(ActiveSet::EMPTY)
    }

    /// Solves the QP, trying the active set `hint` first (e.g. the previous step's): when it is
    /// still optimal the search ends after one KKT check. The answer does not depend on the hint.
    pub fn solve_with_hint(&self, hint: ActiveSet) -> QpOutcome {
        if self.contradiction {
            return QpOutcome::Infeasible;
        }
        let pre = Precomputed::new(self);
        let hint = hint.bits();
        let hint_tried = hint != 0 && hint & !self.live == 0 && hint.count_ones() <= 3;
        if hint_tried && let Some(lambda) = pre.try_subset(hint) {
            return QpOutcome::Solved(self.solution(hint, &lambda));
        }
        for &mask in &SUBSETS {
            if mask & !self.live != 0 || (hint_tried && mask == hint) {
                continue;
            }
            if let Some(lambda) = pre.try_subset(mask) {
                return QpOutcome::Solved(self.solution(mask, &lambda));
            }
        }
        QpOutcome::Infeasible
    }

    fn solution(&self, mask: u8, lambda: &[f64; MAX_CONSTRAINTS]) -> QpSolution {
        let mut u = self.target;
        let mut multipliers = [0.0; MAX_CONSTRAINTS];
        for k in 0..self.len {
            if mask & (1 << k) != 0 {
                u += lambda[k] * self.normals[k];
                multipliers[k] = 2.0 * lambda[k].max(0.0) / self.scales[k];
            }
        }
        QpSolution {
            u,
            active: ActiveSet(mask),
            multipliers,
        }
    }

    /// True when the constraints admit only `u = 0`: `u = 0` is feasible and the rows tight at 0
    /// (|h_k| within tolerance) cut every direction away. Such a cone needs at least four rows
    /// whose normals positively span R^3; with fewer, or with rows slack at 0, some motion is
    /// always admissible.
    pub fn admits_only_zero(&self) -> bool {
        if self.contradiction {
            return false;
        }
        let tols = self.tolerances();
        let mut tight = [Vector3::zeros(); MAX_CONSTRAINTS];
        let mut n = 0;
        for (k, (&b, &tol_k)) in self.bounds.iter().zip(&tols).enumerate().take(self.len) {
            if self.live & (1 << k) == 0 {
                continue;
            }
            if b > tol_k {
                return false; // u = 0 itself violates row k
            }
            if b >= -tol_k {
                tight[n] = self.normals[k];
                n += 1;
            }
        }
        let tol = KKT_RTOL * (1.0 + self.target.norm());
        if n < 4 {
            return false;
        }
        // The cone {u : n_k^T u >= 0} is {0} iff it has no extreme ray. With rank 3 every extreme
        // ray lies on the intersection of two independent tight planes, +-(n_a x n_b). With
        // rank 2 (coplanar normals) that cross product is the plane's normal, which is feasible;
        // with rank 1 every pair is skipped and any perpendicular direction is feasible.
        let mut independent = false;
        for a in 0..n {
            for b in a + 1..n {
                let d = tight[a].cross(&tight[b]);
                let len = d.norm();
                if len * len < PAIR_DET_MIN {
                    continue;
                }
                independent = true;
                let d = d / len;
                for dir in [d, -d] {
                    if tight[..n].iter().all(|nk| nk.dot(&dir) >= -tol) {
                        return false;
                    }
                }
            }
        }
        independent
    }
}

/// Gram matrix and violations of one instance: everything the subset search needs.
struct Precomputed<'a> {
    qp: &'a Qp3,
    gram: [[f64; MAX_CONSTRAINTS]; MAX_CONSTRAINTS],
    /// r_k = b_k - n_k^T u*: how much u* violates row k (scaled).
    r: [f64; MAX_CONSTRAINTS],
    live: u8,
    tol: [f64; MAX_CONSTRAINTS],
}

impl<'a> Precomputed<'a> {
    fn new(qp: &'a Qp3) -> Precomputed<'a> {
        let mut gram = [[0.0; MAX_CONSTRAINTS]; MAX_CONSTRAINTS];
        let mut r = [0.0; MAX_CONSTRAINTS];
        for k in 0..qp.len {
            if qp.live & (1 << k) == 0 {
                continue;
            }
            r[k] = qp.bounds[k] - qp.normals[k].dot(&qp.target);
            gram[k][k] = 1.0;
            for (l, n_l) in qp.normals.iter().enumerate().take(k) {
                if qp.live & (1 << l) != 0 {
                    let g = qp.normals[k].dot(n_l);
                    gram[k][l] = g;
                    gram[l][k] = g;
                }
            }
        }
        Precomputed {
            qp,
            gram,
            r,
            live: qp.live,
            tol: qp.tolerances(),
        }
    }

    /// The multipliers of the equality-constrained problem on `mask` when they and the slacks of
    /// the other live rows pass the KKT checks.
    fn try_subset(&self, mask: u8) -> Option<[f64; MAX_CONSTRAINTS]> {
        let mut idx = [0usize; 3];
        let mut n = 0;
        for k in 0..MAX_CONSTRAINTS {
            if mask & (1 << k) != 0 {
                idx[n] = k;
                n += 1;
            }
        }
        let g = &self.gram;
        let r = &self.r;
        let mut lambda = [0.0; MAX_CONSTRAINTS];
        match n {
            0 => {}
            1 => lambda[idx[0]] = r[idx[0]],
            2 => {
                let (a, b) = (idx[0], idx[1]);
                let x = g[a][b];
                let det = 1.0 - x * x;
                if det < PAIR_DET_MIN {
                    return None;
                }
                lambda[a] = (r[a] - x * r[b]) / det;
                lambda[b] = (r[b] - x * r[a]) / det;
            }
            _ => {
                let (a, b, c) = (idx[0], idx[1], idx[2]);
                let n = &self.qp.normals;
                let volume = n[a].dot(&n[b].cross(&n[c]));
                if volume.abs() < TRIPLE_VOLUME_MIN {
                    return None;
                }
                // det of the Gram matrix [[1, x, y], [x, 1, z], [y, z, 1]] = volume^2.
                let det = volume * volume;
                let (x, y, z) = (g[a][b], g[a][c], g[b][c]);
                // Adjugate of [[1, x, y], [x, 1, z], [y, z, 1]].
                let (i00, i01, i02) = (1.0 - z * z, y * z - x, x * z - y);
                let (i11, i12, i22) = (1.0 - y * y, x * y - z, 1.0 - x * x);
                lambda[a] = (i00 * r[a] + i01 * r[b] + i02 * r[c]) / det;
                lambda[b] = (i01 * r[a] + i11 * r[b] + i12 * r[c]) / det;
                lambda[c] = (i02 * r[a] + i12 * r[b] + i22 * r[c]) / det;
            }
        }
        for &k in &idx[..n] {
            if lambda[k] < -self.tol[k] {
                return None;
            }
        }
        for l in 0..MAX_CONSTRAINTS {
            if self.live & (1 << l) == 0 || mask & (1 << l) != 0 {
                continue;
            }
            let mut slack = -r[l];
            for &k in &idx[..n] {
                slack += lambda[k] * g[k][l];
            }
            if slack < -self.tol[l] {
                return None;
            }
        }
        Some(lambda)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// The normals of a tetrahedron's four faces around the origin (not unit length).
    fn tetrahedron() -> [Vector3<f64>; 4] {
        [
            v(1.0, 1.0, 1.0),
            v(1.0, -1.0, -1.0),
            v(-1.0, 1.0, -1.0),
            v(-1.0, -1.0, 1.0),
        ]
    }

    fn solved(qp: &Qp3) -> QpSolution {
        *qp.solve().solution().expect("feasible")
    }

    #[test]
    fn an_active_set_keeps_only_the_bits_of_its_constraints() {
        let set = ActiveSet::from_bits(0xFF);
        assert_eq!(set.bits(), 0x0F);
        assert_eq!(set.len(), MAX_CONSTRAINTS);
        assert!(!set.contains(MAX_CONSTRAINTS));
        assert_eq!(ActiveSet::from_bits(0b1_0101).bits(), 0b0101);
        assert_eq!(ActiveSet::from_bits(0).bits(), 0);
        assert_eq!(set.iter().collect::<Vec<_>>(), [0, 1, 2, 3]);
        assert!(!set.is_empty() && !ActiveSet::from_bits(0b0100).is_empty());
        assert!(ActiveSet::EMPTY.is_empty() && ActiveSet::from_bits(0xF0).is_empty());
    }

    #[test]
    fn unconstrained_returns_the_target() {
        let mut qp = Qp3::new(v(1.0, 2.0, 3.0)).unwrap();
        qp.push(v(1.0, 0.0, 0.0), 0.0).unwrap();
        let s = solved(&qp);
        assert_eq!(s.u, v(1.0, 2.0, 3.0));
        assert!(s.active.is_empty());
    }

    #[test]
    fn one_halfspace_projects() {
        let mut qp = Qp3::new(v(0.0, 0.0, 0.0)).unwrap();
        qp.push(v(0.0, 0.0, 2.0), 2.0).unwrap(); // z >= 1
        let s = solved(&qp);
        assert!((s.u - v(0.0, 0.0, 1.0)).norm() < 1e-15);
        assert_eq!(s.active.bits(), 1);
        // 2 (u - u*) = mu g  ->  (0, 0, 2) = mu (0, 0, 2)
        assert!((s.multipliers[0] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn a_corner_with_three_active_rows() {
        let mut qp = Qp3::new(v(-1.0, -1.0, -1.0)).unwrap();
        qp.push(v(1.0, 0.0, 0.0), 0.5).unwrap();
        qp.push(v(0.0, 1.0, 0.0), 0.5).unwrap();
        qp.push(v(0.0, 0.0, 1.0), 0.5).unwrap();
        qp.push(v(1.0, 1.0, 1.0), 0.0).unwrap();
        let s = solved(&qp);
        assert!((s.u - v(0.5, 0.5, 0.5)).norm() < 1e-14);
        assert_eq!(s.active.bits(), 0b0111);
    }

    #[test]
    fn parallel_rows_and_contradictions() {
        // x >= 1 twice (one scaled): the pair is singular, a single row certifies.
        let mut qp = Qp3::new(v(0.0, 0.0, 0.0)).unwrap();
        qp.push(v(1.0, 0.0, 0.0), 1.0).unwrap();
        qp.push(v(3.0, 0.0, 0.0), 3.0).unwrap();
        let s = solved(&qp);
        assert!((s.u - v(1.0, 0.0, 0.0)).norm() < 1e-15);
        // x >= 1 and x <= 0.5: infeasible.
        qp.push(v(-1.0, 0.0, 0.0), -0.5).unwrap();
        assert_eq!(qp.solve(), QpOutcome::Infeasible);
        // A zero row: 0 >= -1 is dropped, 0 >= 1 is infeasible.
        let mut qp = Qp3::new(v(1.0, 0.0, 0.0)).unwrap();
        qp.push(Vector3::zeros(), -1.0).unwrap();
        assert_eq!(solved(&qp).u, v(1.0, 0.0, 0.0));
        qp.push(Vector3::zeros(), 1.0).unwrap();
        assert_eq!(qp.solve(), QpOutcome::Infeasible);
        // At the bounds: 0 >= 0 holds (dropped), and a normal of exactly ZERO_NORMAL is a row.
        let mut qp = Qp3::new(v(1.0, 0.0, 0.0)).unwrap();
        qp.push(Vector3::zeros(), 0.0).unwrap();
        assert_eq!(solved(&qp).u, v(1.0, 0.0, 0.0));
        qp.push(v(ZERO_NORMAL, 0.0, 0.0), 2.0 * ZERO_NORMAL)
            .unwrap();
        let s = solved(&qp);
        assert!((s.u - v(2.0, 0.0, 0.0)).norm() < 1e-12, "{s:?}");
        assert_eq!(s.active, ActiveSet::from_bits(0b10));
    }

    #[test]
    fn bad_input_is_an_error() {
        assert_eq!(
            Qp3::new(v(f64::NAN, 0.0, 0.0)).unwrap_err(),
            QpError::NonFinite { field: "target" }
        );
        let mut qp = Qp3::new(Vector3::zeros()).unwrap();
        assert!(qp.is_empty());
        assert_eq!(qp.len(), 0);
        assert!(qp.push(v(f64::INFINITY, 0.0, 0.0), 0.0).is_err());
        assert!(qp.push(v(1.0, 0.0, 0.0), f64::NAN).is_err());
        for k in 0..4 {
            assert_eq!(qp.push(v(1.0, 0.0, 0.0), 0.0).unwrap(), k);
            assert!(!qp.is_empty() && qp.len() == k + 1);
        }
        assert_eq!(
            qp.push(v(1.0, 0.0, 0.0), 0.0).unwrap_err(),
            QpError::TooManyConstraints
        );
    }

    #[test]
    fn only_zero_when_four_normals_span_positively() {
        let normals = tetrahedron();
        let mut qp = Qp3::new(v(0.3, -0.7, 2.0)).unwrap();
        for n in normals {
            qp.push(n, 0.0).unwrap();
        }
        assert!(qp.admits_only_zero());
        let s = solved(&qp);
        assert!(s.u.norm() < 1e-12, "{s:?}");
        // Three of them leave a simplicial cone: motion is possible.
        let mut qp3 = Qp3::new(v(0.3, -0.7, 2.0)).unwrap();
        for n in &normals[..3] {
            qp3.push(*n, 0.0).unwrap();
        }
        assert!(!qp3.admits_only_zero());
        // Four coplanar normals leave the plane's normal free.
        let mut flat = Qp3::new(Vector3::zeros()).unwrap();
        for n in [
            v(1.0, 0.0, 0.0),
            v(-1.0, 0.0, 0.0),
            v(0.0, 1.0, 0.0),
            v(0.0, -1.0, 0.0),
        ] {
            flat.push(n, 0.0).unwrap();
        }
        assert!(!flat.admits_only_zero());
        // A slack row (h < 0) does not count.
        let mut slack = Qp3::new(Vector3::zeros()).unwrap();
        for (k, n) in normals.iter().enumerate() {
            slack.push(*n, if k == 0 { -0.1 } else { 0.0 }).unwrap();
        }
        assert!(!slack.admits_only_zero());
    }

    #[test]
    fn only_zero_agrees_with_a_positive_combination_of_the_normals() {
        // Independent criterion: four normals (all rows tight) positively span R^3 iff the
        // null vector c of [n_0 .. n_3] (c_k = (-1)^k det of the other three) has all entries
        // of one strict sign. Random normals, seeded; near-degenerate sets are skipped.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut only_zero, mut free) = (0, 0);
        while only_zero + free < 400 {
            let normals: [Vector3<f64>; 4] = std::array::from_fn(|_| {
                Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize()
            });
            let c: [f64; 4] = std::array::from_fn(|k| {
                let o: Vec<_> = (0..4).filter(|&j| j != k).map(|j| normals[j]).collect();
                let det = o[0].dot(&o[1].cross(&o[2]));
                if k % 2 == 0 { det } else { -det }
            });
            if c.iter().any(|ck| ck.abs() < 1e-3) {
                continue;
            }
            let spans = c.iter().all(|ck| *ck > 0.0) || c.iter().all(|ck| *ck < 0.0);
            let mut qp = Qp3::new(v(0.5, -2.0, 1.0)).unwrap();
            for n in normals {
                qp.push(n, 0.0).unwrap();
            }
            assert_eq!(qp.admits_only_zero(), spans, "{normals:?}, c = {c:?}");
            if spans { only_zero += 1 } else { free += 1 }
        }
        assert!(only_zero >= 20 && free >= 200, "{only_zero} / {free}");
    }

    #[test]
    fn only_zero_at_the_bounds_of_its_tolerances() {
        // A row may exclude u = 0 by up to its KKT tolerance and still count as tight. With
        // u* = 0 that tolerance is KKT_RTOL (1 + b), whose fixed point b is exactly on it.
        let b = KKT_RTOL * (1.0 + KKT_RTOL);
        assert_eq!(KKT_RTOL * (1.0 + b), b);
        let normals = tetrahedron();
        for (b0, only_zero) in [(b, true), (2.0 * b, false)] {
            let mut qp = Qp3::new(Vector3::zeros()).unwrap();
            for (k, n) in normals.iter().enumerate() {
                qp.push(*n / n.norm(), if k == 0 { b0 } else { 0.0 })
                    .unwrap();
            }
            assert_eq!(qp.admits_only_zero(), only_zero, "b0 = {b0:e}");
        }
        // A direction blocked by less than KKT_RTOL (1 + |u*|) stays admissible. Rows x >= 0,
        // (cos 30, sin 30, 0) u >= 0, z >= 0 and a fourth opposite the first two in the xy
        // plane, leaning below it by s, so that it alone blocks +z, by `block` (every other
        // ray is blocked by 1.9 block or more). +z is the intersection of the first two planes,
        // whose normals' cross product has length 1/2: the check must be on the unit ray.
        let target = v(0.0, 0.0, 9.0);
        let tol = KKT_RTOL * (1.0 + target.norm());
        let (c, sn) = (0.75_f64.sqrt(), 0.5);
        for (block, only_zero) in [(0.95 * tol, false), (2.0 * tol, true), (1e-6, true)] {
            let lean = v(-1.0 - c, -sn, 0.0).norm();
            let s = block * lean;
            let mut qp = Qp3::new(target).unwrap();
            for n in [
                v(1.0, 0.0, 0.0),
                v(c, sn, 0.0),
                v(0.0, 0.0, 1.0),
                v(-1.0 - c, -sn, -s),
            ] {
                qp.push(n, 0.0).unwrap();
            }
            assert_eq!(qp.admits_only_zero(), only_zero, "blocked by {block:e}");
        }
    }

    #[test]
    fn only_zero_treats_normals_closer_than_the_pair_threshold_as_parallel() {
        // Rank 1: four rows along +-x leave the whole yz plane free.
        let mut line = Qp3::new(Vector3::zeros()).unwrap();
        for x in [1.0, -1.0, 1.0, -1.0] {
            line.push(v(x, 0.0, 0.0), 0.0).unwrap();
        }
        assert!(!line.admits_only_zero());
        // A tetrahedron squashed towards the x axis positively spans R^3 however thin; but
        // pairs closer than sqrt(PAIR_DET_MIN) = 1e-6 rad count as parallel, so at 1e-7 rad the
        // set is taken as rank 1 (motion admissible), and at 1e-5 rad it is {0}.
        for (eps, only_zero) in [(1e-7, false), (1e-5, true)] {
            let mut qp = Qp3::new(Vector3::zeros()).unwrap();
            for n in [
                v(1.0, eps, eps),
                v(1.0, -eps, -eps),
                v(-1.0, eps, -eps),
                v(-1.0, -eps, eps),
            ] {
                qp.push(n, 0.0).unwrap();
            }
            assert_eq!(qp.admits_only_zero(), only_zero, "eps {eps:e}");
        }
    }

    #[test]
    fn the_hint_does_not_change_the_answer() {
        let mut qp = Qp3::new(v(-1.0, 0.2, -1.0)).unwrap();
        qp.push(v(1.0, 0.0, 0.0), 0.5).unwrap();
        qp.push(v(0.0, 0.0, 1.0), 0.5).unwrap();
        let reference = qp.solve();
        for bits in 0..16 {
            assert_eq!(qp.solve_with_hint(ActiveSet::from_bits(bits)), reference);
        }
        // A dropped zero row (index 2) in the hint: the hint is not tried, whether the answer
        // needs both live rows or none (the target feasible).
        for target in [v(-1.0, 0.2, -1.0), v(1.0, 0.2, 1.0)] {
            let mut qp = Qp3::new(target).unwrap();
            qp.push(v(1.0, 0.0, 0.0), 0.5).unwrap();
            qp.push(v(0.0, 0.0, 1.0), 0.5).unwrap();
            qp.push(Vector3::zeros(), -1.0).unwrap();
            let reference = qp.solve();
            assert!(!reference.solution().unwrap().active.contains(2));
            for bits in 0..16 {
                assert_eq!(qp.solve_with_hint(ActiveSet::from_bits(bits)), reference);
            }
        }
    }

    #[test]
    fn a_row_violated_within_its_kkt_tolerance_counts_as_satisfied() {
        // Row k's tolerance is KKT_RTOL (1 + |u*| + |b_k|): 3e-9 for u* = (1, 0, 0) and
        // x >= 1 + eps. Within it the target is the answer with no active row; beyond it the row
        // is active and the answer moves onto it.
        let target = v(1.0, 0.0, 0.0);
        let tol = KKT_RTOL * 3.0;
        for (eps, active) in [(0.9 * tol, false), (1.1 * tol, true)] {
            let mut qp = Qp3::new(target).unwrap();
            qp.push(v(1.0, 0.0, 0.0), 1.0 + eps).unwrap();
            let s = solved(&qp);
            assert_eq!(s.active.contains(0), active, "eps {eps:e}: {s:?}");
            let expected = if active { 1.0 + eps } else { 1.0 };
            assert_eq!(s.u, v(expected, 0.0, 0.0), "eps {eps:e}");
        }
    }
}
