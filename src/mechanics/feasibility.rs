//! The constraints of the manipulation workspace Q_M (paper Sect. 5, DESIGN Sect. 8), each as a
//! named [`Violation`]: tension limits, the cone constraints with their margin, an upright
//! payload, robot separation and the workspace box.

use super::cone::ConeReport;
use super::{InverseOutcome, Vec3};
use crate::config::{LimitsConfig, WorkspaceConfig};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The kind of a violated constraint, for counting rejections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViolationKind {
    /// The payload would be upside down or on its side.
    UpsideDown,
    /// A cable would have to push.
    TensionNegative,
    /// A cable tension above lambda_max.
    TensionLimit,
    /// A robot outside its cone (some eta_ij <= 0): the pose is not guaranteed unique.
    Cone,
    /// Every eta_ij positive but the smallest below the margin delta.
    ConeMargin,
    /// Two robots closer than the minimum separation.
    Separation,
    /// A robot outside the workspace box.
    Workspace,
}

impl ViolationKind {
    /// Every kind, in check order.
    pub const ALL: [ViolationKind; 7] = [
        ViolationKind::UpsideDown,
        ViolationKind::TensionNegative,
        ViolationKind::TensionLimit,
        ViolationKind::Cone,
        ViolationKind::ConeMargin,
        ViolationKind::Separation,
        ViolationKind::Workspace,
    ];

    /// The snake_case name used in JSON.
    pub fn name(self) -> &'static str {
        match self {
            ViolationKind::UpsideDown => "upside_down",
            ViolationKind::TensionNegative => "tension_negative",
            ViolationKind::TensionLimit => "tension_limit",
            ViolationKind::Cone => "cone",
            ViolationKind::ConeMargin => "cone_margin",
            ViolationKind::Separation => "separation",
            ViolationKind::Workspace => "workspace",
        }
    }
}

/// One violated constraint with the numbers that show it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Violation {
    /// (R^T e3)_z <= 0.
    UpsideDown {
        /// The up vector's z component in B.
        up_z: f64,
    },
    /// A negative tension.
    TensionNegative {
        /// Robot index (0-based).
        robot: usize,
        /// The tension (N).
        tension_n: f64,
    },
    /// A tension above the limit.
    TensionLimit {
        /// Robot index (0-based).
        robot: usize,
        /// The tension (N).
        tension_n: f64,
        /// lambda_max (N).
        limit_n: f64,
    },
    /// A robot outside its cone.
    Cone {
        /// Robot index (0-based).
        robot: usize,
        /// The robot's smallest eta (NaN when A_i is singular).
        eta: f64,
    },
    /// The cone margin is positive but below delta.
    ConeMargin {
        /// min eta.
        margin: f64,
        /// delta.
        delta: f64,
    },
    /// Two robots too close.
    Separation {
        /// First robot (0-based).
        a: usize,
        /// Second robot (0-based).
        b: usize,
        /// Their distance (m).
        distance_m: f64,
        /// The minimum (m).
        min_m: f64,
    },
    /// A robot outside the workspace.
    Workspace {
        /// Robot index (0-based).
        robot: usize,
        /// Its position (m).
        position_m: [f64; 3],
    },
}

impl Violation {
    /// The kind, for counting.
    pub fn kind(&self) -> ViolationKind {
        match self {
            Violation::UpsideDown { .. } => ViolationKind::UpsideDown,
            Violation::TensionNegative { .. } => ViolationKind::TensionNegative,
            Violation::TensionLimit { .. } => ViolationKind::TensionLimit,
            Violation::Cone { .. } => ViolationKind::Cone,
            Violation::ConeMargin { .. } => ViolationKind::ConeMargin,
            Violation::Separation { .. } => ViolationKind::Separation,
            Violation::Workspace { .. } => ViolationKind::Workspace,
        }
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Violation::UpsideDown { up_z } => write!(
                f,
                "upside_down: the payload's up vector has z = {up_z:.4} <= 0 in its own frame"
            ),
            Violation::TensionNegative { robot, tension_n } => {
                write!(
                    f,
                    "tension_negative: cable {} tension {tension_n:.4} N < 0",
                    robot + 1
                )
            }
            Violation::TensionLimit {
                robot,
                tension_n,
                limit_n,
            } => write!(
                f,
                "tension_limit: cable {} tension {tension_n:.4} N exceeds max_tension_n {limit_n:.4} N",
                robot + 1
            ),
            Violation::Cone { robot, eta } => write!(
                f,
                "cone: robot {} is outside its cone (min eta {eta:.4} <= 0), the pose is not unique",
                robot + 1
            ),
            Violation::ConeMargin { margin, delta } => write!(
                f,
                "cone_margin: min eta {margin:.4} is below cone_delta {delta:.4}"
            ),
            Violation::Separation {
                a,
                b,
                distance_m,
                min_m,
            } => write!(
                f,
                "separation: robots {} and {} are {distance_m:.3} m apart, below min_separation_m {min_m:.3} m",
                a + 1,
                b + 1
            ),
            Violation::Workspace { robot, position_m } => write!(
                f,
                "workspace: robot {} at ({:.3}, {:.3}, {:.3}) m is outside the workspace",
                robot + 1,
                position_m[0],
                position_m[1],
                position_m[2]
            ),
        }
    }
}

/// The limits a configuration is checked against.
#[derive(Debug, Clone, Copy)]
pub struct Limits<'a> {
    /// Tension, cone margin, separation.
    pub limits: &'a LimitsConfig,
    /// The workspace box.
    pub workspace: &'a WorkspaceConfig,
}

/// Appends every violated constraint of a robot configuration to `out` (cleared first).
pub fn check_configuration(
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
    cone: &ConeReport,
    limits: Limits<'_>,
    out: &mut Vec<Violation>,
) {
    out.clear();
    let l = limits.limits;
    for (robot, &t) in tensions_n.iter().enumerate() {
        if t.is_nan() || t < 0.0 {
            out.push(Violation::TensionNegative {
                robot,
                tension_n: t,
            });
        } else if t > l.max_tension_n {
            out.push(Violation::TensionLimit {
                robot,
                tension_n: t,
                limit_n: l.max_tension_n,
            });
        }
    }
    let mut any_cone = false;
    for robot in 0..3 {
        let eta = cone.robot_margin(robot);
        if eta.is_nan() || eta <= 0.0 {
            any_cone = true;
            out.push(Violation::Cone { robot, eta });
        }
    }
    if !any_cone && cone.margin < l.cone_delta {
        out.push(Violation::ConeMargin {
            margin: cone.margin,
            delta: l.cone_delta,
        });
    }
    for a in 0..3 {
        for b in a + 1..3 {
            let d = (robots_m[a] - robots_m[b]).norm();
            if d < l.min_separation_m {
                out.push(Violation::Separation {
                    a,
                    b,
                    distance_m: d,
                    min_m: l.min_separation_m,
                });
            }
        }
    }
    for (robot, q) in robots_m.iter().enumerate() {
        let p = [q.x, q.y, q.z];
        if !limits.workspace.contains(p) {
            out.push(Violation::Workspace {
                robot,
                position_m: p,
            });
        }
    }
}

/// Every violated constraint of an inverse-problem answer.
pub fn check_inverse(outcome: &InverseOutcome, limits: Limits<'_>) -> Vec<Violation> {
    let mut out = Vec::new();
    match outcome {
        InverseOutcome::UpsideDown { up_z } => out.push(Violation::UpsideDown { up_z: *up_z }),
        InverseOutcome::Solved(s) => {
            check_configuration(&s.robots_m, &s.tensions_n, &s.cone, limits, &mut out)
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::mechanics::{InverseParams, Payload, Pose, inverse::solve_inverse};

    #[test]
    fn names_each_violation() {
        let cfg = Config::default();
        let payload = Payload::from_config(&cfg.payload);
        let limits = Limits {
            limits: &cfg.limits,
            workspace: &cfg.workspace,
        };
        let pose = Pose::from_euler(Vec3::new(0.45, 0.0, 1.0), 0.0, 0.0, 0.0);
        // Robots straight above the attachment points: on the cone boundary.
        let outcome =
            solve_inverse(&payload, &pose, &InverseParams::from_array([0.0, 0.0, 0.0])).unwrap();
        let v = check_inverse(&outcome, limits);
        assert!(v.iter().any(|v| v.kind() == ViolationKind::Cone), "{v:?}");
        // A good configuration passes.
        let ok = solve_inverse(
            &payload,
            &pose,
            &InverseParams::from_array([-0.4, -0.3, -0.3]),
        )
        .unwrap();
        assert!(check_inverse(&ok, limits).is_empty());
        // Very flat cables pull too hard.
        let hard = solve_inverse(
            &payload,
            &pose,
            &InverseParams::from_array([-3.0, -3.0, -3.0]),
        )
        .unwrap();
        let v = check_inverse(&hard, limits);
        assert!(
            v.iter().any(|v| v.kind() == ViolationKind::TensionLimit),
            "{v:?}"
        );
        for x in &v {
            assert!(x.to_string().starts_with(x.kind().name()));
        }
    }
}
