//! Statics (paper eq. 3, docs/DESIGN.md Sect. 2): cable wrenches, gravity wrench, tensions by
//! Moore-Penrose pseudo-inverse and the equilibrium residual.

use super::Vec3;
use nalgebra::{Matrix3, Matrix6x3, Vector3, Vector6};

/// Cable tensions that best balance gravity, and how well they do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tensions {
    /// lambda = -W^+ g, one per cable (N). Negative means the pose needs a cable to push.
    pub tensions_n: [f64; 3],
    /// |W lambda + g| (N and N m combined): ~0 only at an equilibrium.
    pub residual: f64,
}

/// Unit wrench of cable i on the payload: `[u_i ; p_i x u_i]` with `u_i` the unit vector from
/// the attachment point `p` toward the robot `q`. (The paper divides by the free length l_i;
/// for a taut cable that is the same vector, and for a slack one this stays a unit line.)
pub fn cable_wrench(attachment: &Vec3, robot: &Vec3) -> Vector6<f64> {
    let d = robot - attachment;
    let n = d.norm();
    let u = if n > 0.0 { d / n } else { Vec3::z() };
    let m = attachment.cross(&u);
    Vector6::new(u.x, u.y, u.z, m.x, m.y, m.z)
}

/// The 6x3 wrench matrix W = [w_1 w_2 w_3].
pub fn wrench_matrix(attachments: &[Vec3; 3], robots: &[Vec3; 3]) -> Matrix6x3<f64> {
    Matrix6x3::from_columns(&[
        cable_wrench(&attachments[0], &robots[0]),
        cable_wrench(&attachments[1], &robots[1]),
        cable_wrench(&attachments[2], &robots[2]),
    ])
}

/// Gravity wrench `g = -m g0 [e3 ; r x e3]` for weight `weight_n` (N) acting at `com` (m).
pub fn gravity_wrench(weight_n: f64, com: &Vec3) -> Vector6<f64> {
    let e3 = Vector3::z();
    let m = com.cross(&e3);
    -weight_n * Vector6::new(e3.x, e3.y, e3.z, m.x, m.y, m.z)
}

/// Tensions `lambda = -W^+ g` and the residual `|W lambda + g|`.
///
/// Uses the normal equations (W^T W) lambda = -W^T g, which is the Moore-Penrose solution when
/// W has full column rank; falls back to the SVD pseudo-inverse otherwise.
pub fn equilibrium_tensions(
    attachments: &[Vec3; 3],
    robots: &[Vec3; 3],
    com: &Vec3,
    weight_n: f64,
) -> Tensions {
    let w = wrench_matrix(attachments, robots);
    let g = gravity_wrench(weight_n, com);
    tensions_from_wrenches(&w, &g)
}

/// [`equilibrium_tensions`] for an already assembled W and g.
pub fn tensions_from_wrenches(w: &Matrix6x3<f64>, g: &Vector6<f64>) -> Tensions {
    let wt = w.transpose();
    let n: Matrix3<f64> = wt * w;
    let rhs = -(wt * g);
    // Cholesky is the fast path; its pivots tell when W^T W is too close to singular for it.
    let well_conditioned = |l: &Matrix3<f64>| {
        let d = l.diagonal();
        d.min() * d.min() > 1e-12 * n.trace()
    };
    let lambda = match n.cholesky() {
        Some(ch) if well_conditioned(ch.l_dirty()) => ch.solve(&rhs),
        _ => {
            let svd = w.svd(true, true);
            match svd.pseudo_inverse(1e-12) {
                Ok(pinv) => -(pinv * g),
                Err(_) => Vector3::zeros(),
            }
        }
    };
    let residual = (w * lambda + g).norm();
    Tensions {
        tensions_n: [lambda.x, lambda.y, lambda.z],
        residual,
    }
}

/// Residual |W lambda + g| of given tensions (N) at given attachment points and robots.
pub fn equilibrium_residual(
    attachments: &[Vec3; 3],
    robots: &[Vec3; 3],
    com: &Vec3,
    weight_n: f64,
    tensions_n: &[f64; 3],
) -> f64 {
    let w = wrench_matrix(attachments, robots);
    let g = gravity_wrench(weight_n, com);
    (w * Vector3::from(*tensions_n) + g).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_vertical_cables_share_the_weight() {
        // Three vertical cables on an equilateral triangle around the centroid.
        let s = 3f64.sqrt();
        let p = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.5, s / 2.0, 1.0),
        ];
        let q = p.map(|pi| pi + Vec3::z());
        let c = (p[0] + p[1] + p[2]) / 3.0;
        let t = equilibrium_tensions(&p, &q, &c, 3.0);
        for ti in t.tensions_n {
            assert!((ti - 1.0).abs() < 1e-12, "{t:?}");
        }
        assert!(t.residual < 1e-12);
    }

    /// 3 N hanging at (0.5, 0, 1) m on vertical cables from (0, 0, 1), (1, 0, 1) and
    /// (2, `y3_m`, 1) m; the tensions found, checked to be `want_n` within `tol_n` with a
    /// balanced wrench.
    fn three_vertical_cables(y3_m: f64, want_n: [f64; 3], tol_n: f64) {
        let p = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(2.0, y3_m, 1.0),
        ];
        let q = p.map(|pi| pi + Vec3::z());
        let t = equilibrium_tensions(&p, &q, &Vec3::new(0.5, 0.0, 1.0), 3.0);
        for (ti, want) in t.tensions_n.iter().zip(want_n) {
            assert!((ti - want).abs() < tol_n, "{t:?}");
        }
        assert!(t.residual < 1e-9, "{t:?}");
    }

    #[test]
    fn collinear_vertical_cables_get_the_least_norm_tensions_of_the_pseudo_inverse() {
        // Attachment points on a line, cables vertical: W has rank 2 (W^T W = [1 + x_i x_j] is
        // singular, Cholesky's last pivot is 0), so the tensions come from the SVD. With the
        // centre of mass on the line the weight is balanced by many tensions; the
        // pseudo-inverse gives the least-norm ones, lambda_i = a + b x_i with
        // sum lambda_i = 3 N and sum lambda_i x_i = 3 N * 0.5 m: (1.75, 1, 0.25) N.
        three_vertical_cables(0.0, [1.75, 1.0, 0.25], 1e-9);
    }

    #[test]
    fn nearly_collinear_cables_are_solved_as_accurately_as_the_svd_allows() {
        // The third attachment point 1e-7 m off the line of the other two: W has full rank,
        // barely. The centre of mass on the line of the first two: no moment about that line,
        // so the third cable carries nothing and the first two 1.5 N each (not the least-norm
        // tensions of the collinear case above: the answer jumps at the degenerate pose).
        three_vertical_cables(1e-7, [1.5, 1.5, 0.0], 1e-6);
    }

    #[test]
    fn a_cable_of_zero_length_pulls_straight_up() {
        let p = Vec3::new(1.0, 2.0, 0.5);
        let w = cable_wrench(&p, &p);
        let m = p.cross(&Vec3::z());
        assert_eq!(w, Vector6::new(0.0, 0.0, 1.0, m.x, m.y, m.z));
    }

    #[test]
    fn an_unbalanced_pose_has_a_residual() {
        // All cables vertical but the centre of mass outside the triangle: no equilibrium.
        let p = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.5, 0.8, 1.0),
        ];
        let q = p.map(|pi| pi + Vec3::z());
        let c = Vec3::new(3.0, 3.0, 1.0);
        let t = equilibrium_tensions(&p, &q, &c, 3.0);
        // Vertical cables balance any moment about a point in their plane, so add a sideways
        // tilt to make it impossible.
        let q2 = [q[0] + Vec3::x(), q[1], q[2]];
        let t2 = equilibrium_tensions(&p, &q2, &c, 3.0);
        assert!(t.tensions_n.iter().any(|&x| x < 0.0));
        assert!(t2.residual > 1e-3, "{t2:?}");
    }
}
