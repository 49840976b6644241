//! Mechanics of three robots carrying a rigid payload on cables (paper Sects. 2-3, docs/DESIGN.md Sects. 1-5).
//!
//! Pure library code: no I/O, no clock, no async. Every function takes SI units in the world
//! frame W (z up).
//!
//! - [`payload`]: the payload model, poses and the attachment points in world.
//! - [`statics`]: cable wrenches, tensions by pseudo-inverse, the equilibrium residual.
//! - [`inverse`]: the closed-form inverse problem (pose + free parameters -> robots).
//! - [`direct`]: the direct problem as the SOCP of Problem 4, solved with Clarabel.
//! - [`floor`]: the direct problem above a floor: floor reactions from the duals, lift-off.
//! - [`cone`]: the cone coordinates eta of Proposition 1 and the uniqueness margin.
//! - [`feasibility`]: the constraints of the manipulation workspace Q_M, as named violations.
//! - [`stability`]: the reduced Hessian of the potential energy and natural frequencies.

pub mod cone;
pub mod direct;
pub mod feasibility;
pub mod floor;
pub mod inverse;
pub mod payload;
pub mod stability;
pub mod statics;

pub use cone::ConeReport;
pub use direct::{
    DirectMethod, DirectReport, DirectSolver, DirectStatus, DirectStatusKind, Equilibrium,
};
pub use feasibility::{Violation, ViolationKind};
pub use floor::{FloorEquilibrium, FloorMethod, FloorReport, FloorSolver};
pub use inverse::{InverseOutcome, InverseParams, InverseSolution};
pub use payload::{EulerPose, Payload, Pose};
pub use statics::Tensions;

use nalgebra::Vector3;

/// A point or vector in the world frame (m).
pub type Vec3 = Vector3<f64>;

/// Bad input to a mechanics function (as opposed to "no solution", which is a status).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// A coordinate or angle is NaN or infinite.
    #[error("`{field}` must be finite, got {value}")]
    NonFinite {
        /// Which input, e.g. `robots[1].z`.
        field: String,
        /// The offending value.
        value: f64,
    },
}

/// Checks that every component of every point is finite; names the first bad one as
/// `{name}[i].x|y|z`.
pub fn check_points(name: &str, points: &[Vec3]) -> Result<(), InputError> {
    for (i, p) in points.iter().enumerate() {
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            if !p[k].is_finite() {
                return Err(InputError::NonFinite {
                    field: format!("{name}[{i}].{axis}"),
                    value: p[k],
                });
            }
        }
    }
    Ok(())
}

/// Checks that a scalar is finite.
pub fn check_scalar(field: &str, value: f64) -> Result<(), InputError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(InputError::NonFinite {
            field: field.to_string(),
            value,
        })
    }
}

/// The pairs (i, j) of attachment points in edge order: r_12, r_23, r_31.
pub const EDGES: [(usize, usize); 3] = [(0, 1), (1, 2), (2, 0)];

/// Shared fixtures of the mechanics' unit tests.
#[cfg(test)]
pub(crate) mod test_fixtures {
    use super::{InverseParams, InverseSolution, Payload, Pose, inverse::solve_inverse};

    /// The inverse problem's configuration for `params` at `pose` (panics if upside down).
    pub(crate) fn solved(payload: &Payload, pose: &Pose, params: [f64; 3]) -> InverseSolution {
        *solve_inverse(payload, pose, &InverseParams::from_array(params))
            .unwrap()
            .solution()
            .unwrap()
    }
}
