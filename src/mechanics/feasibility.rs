//! The constraints of the manipulation workspace Q_M (paper Sect. 5, docs/DESIGN.md Sect. 8), each as a
//! named [`Violation`]: tension limits, the cone constraints with their margin, an upright
//! payload, robot separation and the workspace box ([`check_configuration`]); what a real
//! vehicle needs on top of them: clearance above the payload and the thrust and tilt to hover
//! while holding the cable ([`check_vehicle`]); and stability of the equilibrium
//! ([`check_stability`]).

use super::cone::ConeReport;
use super::{InverseOutcome, Vec3};
use crate::config::{GRAVITY_M_S2, LimitsConfig, VehicleConfig, WorkspaceConfig};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The kind of a violated constraint, for counting rejections.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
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
    /// A robot too low above the payload's highest attachment point.
    PayloadClearance,
    /// A robot would need more thrust than allowed to hover while holding its cable.
    HoverThrust,
    /// A robot would need to tilt more than allowed to hover against its cable's pull.
    HoverTilt,
    /// The equilibrium is not a strict minimum of the potential energy (eig_min <= 0).
    Unstable,
    /// Planning only, between poses rather than of one configuration: some robot would move
    /// more than `planner.max_robot_step_m` from every configuration the plan can reach at the
    /// previous pose.
    RobotStep,
}

impl ViolationKind {
    /// Number of kinds.
    pub const COUNT: usize = 12;

    /// Every kind, in check order.
    pub const ALL: [ViolationKind; ViolationKind::COUNT] = [
        ViolationKind::UpsideDown,
        ViolationKind::TensionNegative,
        ViolationKind::TensionLimit,
        ViolationKind::Cone,
        ViolationKind::ConeMargin,
        ViolationKind::Separation,
        ViolationKind::Workspace,
        ViolationKind::PayloadClearance,
        ViolationKind::HoverThrust,
        ViolationKind::HoverTilt,
        ViolationKind::Unstable,
        ViolationKind::RobotStep,
    ];

    /// Position in [`ViolationKind::ALL`], for counting in arrays.
    pub fn index(self) -> usize {
        self as usize
    }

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
            ViolationKind::PayloadClearance => "payload_clearance",
            ViolationKind::HoverThrust => "hover_thrust",
            ViolationKind::HoverTilt => "hover_tilt",
            ViolationKind::Unstable => "unstable",
            ViolationKind::RobotStep => "robot_step",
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
    /// A robot too low above the payload.
    PayloadClearance {
        /// Robot index (0-based).
        robot: usize,
        /// Its height above the highest attachment point (m); negative when below it.
        clearance_m: f64,
        /// The minimum (m).
        min_m: f64,
    },
    /// Hovering while holding the cable needs too much thrust.
    HoverThrust {
        /// Robot index (0-based).
        robot: usize,
        /// The thrust needed, |m_r g0 e3 + T_i u_i| (N).
        thrust_n: f64,
        /// The allowed share of f_max (N).
        limit_n: f64,
    },
    /// Hovering against the cable's sideways pull needs too much tilt.
    HoverTilt {
        /// Robot index (0-based).
        robot: usize,
        /// The tilt of the needed thrust vector from vertical (rad).
        tilt_rad: f64,
        /// The allowed tilt (rad).
        limit_rad: f64,
    },
    /// Not a strict minimum of the potential energy.
    Unstable {
        /// Smallest eigenvalue of the reduced Hessian (J per unit of the (m, rad) coordinates).
        eig_min: f64,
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
            Violation::PayloadClearance { .. } => ViolationKind::PayloadClearance,
            Violation::HoverThrust { .. } => ViolationKind::HoverThrust,
            Violation::HoverTilt { .. } => ViolationKind::HoverTilt,
            Violation::Unstable { .. } => ViolationKind::Unstable,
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
            Violation::PayloadClearance {
                robot,
                clearance_m,
                min_m,
            } => write!(
                f,
                "payload_clearance: robot {} is {clearance_m:.3} m above the payload's highest \
                 attachment point, below min_payload_clearance_m {min_m:.3} m",
                robot + 1
            ),
            Violation::HoverThrust {
                robot,
                thrust_n,
                limit_n,
            } => write!(
                f,
                "hover_thrust: robot {} needs {thrust_n:.3} N to hover holding its cable, above \
                 max_hover_thrust_fraction * f_max = {limit_n:.3} N",
                robot + 1
            ),
            Violation::HoverTilt {
                robot,
                tilt_rad,
                limit_rad,
            } => write!(
                f,
                "hover_tilt: robot {} must tilt {tilt_rad:.3} rad to hover against its cable, \
                 above max_hover_tilt_rad {limit_rad:.3} rad",
                robot + 1
            ),
            Violation::Unstable { eig_min } => write!(
                f,
                "unstable: the reduced Hessian's smallest eigenvalue {eig_min:.4e} is not positive"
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

/// The vehicle limits a configuration is checked against (docs/DESIGN.md Sect. 8, "what real vehicles
/// need"), in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleLimits {
    /// Least height of a robot above the payload's highest attachment point (m).
    pub min_payload_clearance_m: f64,
    /// The robot's own weight m_r g0 (N).
    pub robot_weight_n: f64,
    /// Largest thrust allowed for hovering with the cable attached (N).
    pub max_hover_thrust_n: f64,
    /// Largest tilt of the thrust vector from vertical allowed for hovering (rad).
    pub max_hover_tilt_rad: f64,
}

impl VehicleLimits {
    /// From the configuration's limits and vehicle model.
    pub fn from_config(limits: &LimitsConfig, vehicle: &VehicleConfig) -> VehicleLimits {
        VehicleLimits {
            min_payload_clearance_m: limits.min_payload_clearance_m,
            robot_weight_n: vehicle.mass_kg * GRAVITY_M_S2,
            max_hover_thrust_n: limits.max_hover_thrust_fraction * vehicle.f_max_n,
            max_hover_tilt_rad: limits.max_hover_tilt_rad,
        }
    }
}

/// The thrust vector robot `q` needs to hover while its cable, attached at `p` and pulling with
/// tension `tension_n`, hangs from it: `F = m_r g0 e3 + T u` with `u = (q - p) / |q - p|` (N).
pub fn hover_thrust(robot_weight_n: f64, attachment: &Vec3, robot: &Vec3, tension_n: f64) -> Vec3 {
    let d = robot - attachment;
    let n = d.norm();
    let u = if n > 0.0 { d / n } else { Vec3::z() };
    Vec3::z() * robot_weight_n + u * tension_n
}

/// Appends (does not clear) every violated vehicle constraint: robots clear above the payload,
/// hover thrust and hover tilt with the cable's pull.
pub fn check_vehicle(
    robots_m: &[Vec3; 3],
    attachments_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
    limits: &VehicleLimits,
    out: &mut Vec<Violation>,
) {
    let top = attachments_m
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let tan_max_tilt = limits.max_hover_tilt_rad.tan();
    for robot in 0..3 {
        let clearance_m = robots_m[robot].z - top;
        if clearance_m.is_nan() || clearance_m < limits.min_payload_clearance_m {
            out.push(Violation::PayloadClearance {
                robot,
                clearance_m,
                min_m: limits.min_payload_clearance_m,
            });
        }
        let f = hover_thrust(
            limits.robot_weight_n,
            &attachments_m[robot],
            &robots_m[robot],
            tensions_n[robot],
        );
        let thrust_n = f.norm();
        if thrust_n.is_nan() || thrust_n > limits.max_hover_thrust_n {
            out.push(Violation::HoverThrust {
                robot,
                thrust_n,
                limit_n: limits.max_hover_thrust_n,
            });
        }
        // tilt <= max  <=>  F_z > 0 and |F_xy| <= tan(max) F_z; the angle only for the report.
        let horizontal = f.xy().norm();
        let within = f.z > 0.0 && horizontal <= tan_max_tilt * f.z;
        if !within {
            out.push(Violation::HoverTilt {
                robot,
                tilt_rad: horizontal.atan2(f.z),
                limit_rad: limits.max_hover_tilt_rad,
            });
        }
    }
}

/// Appends a [`Violation::Unstable`] unless `eig_min` (the reduced Hessian's smallest
/// eigenvalue) is positive.
pub fn check_stability(eig_min: f64, out: &mut Vec<Violation>) {
    if eig_min.is_nan() || eig_min <= 0.0 {
        out.push(Violation::Unstable { eig_min });
    }
}

/// Every constraint of Q_M on a configuration (docs/DESIGN.md Sect. 8), into `out` (cleared first):
/// [`check_configuration`] (tensions, cones and their margin, separation, workspace), then
/// [`check_vehicle`] (clearance, hover thrust and tilt). The one definition of Q_M the planner,
/// the solve calls and the path follower's sweep all use; stability is checked apart
/// ([`check_stability`]) because it needs the reduced Hessian.
pub fn check_q_m(
    robots_m: &[Vec3; 3],
    attachments_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
    cone: &ConeReport,
    limits: Limits<'_>,
    vehicle: &VehicleLimits,
    out: &mut Vec<Violation>,
) {
    check_configuration(robots_m, tensions_n, cone, limits, out);
    check_vehicle(robots_m, attachments_m, tensions_n, vehicle, out);
}

/// Every violated constraint of Q_M of an inverse-problem answer.
pub fn check_inverse(
    outcome: &InverseOutcome,
    limits: Limits<'_>,
    vehicle: &VehicleLimits,
) -> Vec<Violation> {
    let mut out = Vec::new();
    match outcome {
        InverseOutcome::UpsideDown { up_z } => out.push(Violation::UpsideDown { up_z: *up_z }),
        InverseOutcome::Solved(s) => check_q_m(
            &s.robots_m,
            &s.attachments_m,
            &s.tensions_n,
            &s.cone,
            limits,
            vehicle,
            &mut out,
        ),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::mechanics::test_fixtures::solved;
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
        let vehicle = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
        let v = check_inverse(&outcome, limits, &vehicle);
        assert!(v.iter().any(|v| v.kind() == ViolationKind::Cone), "{v:?}");
        // A good configuration passes.
        let ok = solve_inverse(
            &payload,
            &pose,
            &InverseParams::from_array([-0.4, -0.3, -0.3]),
        )
        .unwrap();
        assert!(check_inverse(&ok, limits, &vehicle).is_empty());
        // Very flat cables pull too hard.
        let hard = solve_inverse(
            &payload,
            &pose,
            &InverseParams::from_array([-3.0, -3.0, -3.0]),
        )
        .unwrap();
        let v = check_inverse(&hard, limits, &vehicle);
        assert!(
            v.iter().any(|v| v.kind() == ViolationKind::TensionLimit),
            "{v:?}"
        );
        for x in &v {
            assert!(x.to_string().starts_with(x.kind().name()));
        }
    }

    /// Kinds of the violations, in order.
    fn kinds(out: &[Violation]) -> Vec<ViolationKind> {
        out.iter().map(Violation::kind).collect()
    }

    /// A cone report of the cone coordinates `eta`: the margin is their least, NaN when one
    /// is NaN (as [`super::super::cone::ConeFrame::report`] makes it).
    fn cone_with(eta: [[f64; 3]; 3]) -> ConeReport {
        let all = eta.iter().flatten();
        let margin = if all.clone().any(|x| x.is_nan()) {
            f64::NAN
        } else {
            all.copied().fold(f64::INFINITY, f64::min)
        };
        ConeReport { eta, margin }
    }

    #[test]
    fn each_configuration_limit_holds_at_its_boundary_and_trips_past_it() {
        // Limits and positions exact in binary, so that "at the limit" is exactly at it.
        let lc = LimitsConfig {
            max_tension_n: 2.0,
            cone_delta: 0.125,
            min_separation_m: 1.0,
            ..LimitsConfig::default()
        };
        let ws = WorkspaceConfig {
            min_m: [0.0, 0.0, 0.0],
            max_m: [1.0, 1.0, 1.0],
        };
        let limits = Limits {
            limits: &lc,
            workspace: &ws,
        };
        // Robots on the workspace's corners, 1 m (the least separation) apart.
        let robots = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
        ];
        let at_delta = cone_with([[0.125, 0.5, 0.5], [0.5, 0.25, 0.5], [0.5, 0.5, 0.25]]);
        let mut out = Vec::new();
        // Zero tension, the limit's tension, the cone margin at delta, separation at its least,
        // robots on the workspace's faces: all allowed.
        check_configuration(&robots, &[0.0, 2.0, 1.0], &at_delta, limits, &mut out);
        assert!(out.is_empty(), "{out:?}");
        // Negative, NaN and just-above-the-limit tensions, each named for its robot.
        let above = f64::from_bits(2.0f64.to_bits() + 1);
        check_configuration(
            &robots,
            &[-1.0, f64::NAN, above],
            &at_delta,
            limits,
            &mut out,
        );
        assert_eq!(
            kinds(&out),
            [
                ViolationKind::TensionNegative,
                ViolationKind::TensionNegative,
                ViolationKind::TensionLimit
            ],
            "{out:?}"
        );
        assert!(matches!(
            out[1],
            Violation::TensionNegative { robot: 1, .. }
        ));
        assert!(matches!(out[2], Violation::TensionLimit { robot: 2, .. }));
        // A cone margin just under delta is a margin violation; a zero or NaN coordinate is a
        // cone violation of its robot (and then the margin is not reported again).
        let tensions = [1.0; 3];
        let under = cone_with([[0.0625, 0.5, 0.5], [0.5; 3], [0.5; 3]]);
        check_configuration(&robots, &tensions, &under, limits, &mut out);
        assert_eq!(kinds(&out), [ViolationKind::ConeMargin], "{out:?}");
        let on_face = cone_with([[0.5; 3], [0.5, 0.0, 0.5], [0.5; 3]]);
        check_configuration(&robots, &tensions, &on_face, limits, &mut out);
        assert_eq!(kinds(&out), [ViolationKind::Cone], "{out:?}");
        assert!(matches!(out[0], Violation::Cone { robot: 1, .. }));
        let singular = cone_with([[0.5; 3], [0.5; 3], [f64::NAN, 0.5, 0.5]]);
        check_configuration(&robots, &tensions, &singular, limits, &mut out);
        assert_eq!(kinds(&out), [ViolationKind::Cone], "{out:?}");
        assert!(matches!(out[0], Violation::Cone { robot: 2, .. }));
        // Robots a hair closer than the least separation, and one a hair out of the box.
        let closer = [
            robots[0],
            Vec3::new(f64::from_bits(1.0f64.to_bits() - 1), 0.0, 1.0),
            Vec3::new(0.0, 1.0, f64::from_bits(1.0f64.to_bits() + 1)),
        ];
        check_configuration(&closer, &tensions, &at_delta, limits, &mut out);
        assert_eq!(
            kinds(&out),
            [ViolationKind::Separation, ViolationKind::Workspace],
            "{out:?}"
        );
        assert!(matches!(out[0], Violation::Separation { a: 0, b: 1, .. }));
        assert!(matches!(out[1], Violation::Workspace { robot: 2, .. }));
    }

    /// The robots named by the vehicle violations of one kind, in order.
    fn vehicle_robots(out: &[Violation], kind: ViolationKind) -> Vec<usize> {
        out.iter()
            .filter(|v| v.kind() == kind)
            .filter_map(|v| match v {
                Violation::PayloadClearance { robot, .. }
                | Violation::HoverThrust { robot, .. }
                | Violation::HoverTilt { robot, .. } => Some(*robot),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn each_vehicle_limit_holds_at_its_boundary_and_trips_past_it() {
        // Robots 1 m straight above their attachment points: the cable pulls straight down,
        // so the hover thrust is weight + tension, with no tilt.
        let attachments = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let robots = attachments.map(|p| p + Vec3::z());
        let vl = VehicleLimits {
            min_payload_clearance_m: 1.0,
            robot_weight_n: 1.0,
            max_hover_thrust_n: 2.0,
            max_hover_tilt_rad: 0.25,
        };
        let mut out = Vec::new();
        // Clearance exactly the least one, thrust exactly the largest one: allowed.
        check_vehicle(&robots, &attachments, &[1.0; 3], &vl, &mut out);
        assert!(out.is_empty(), "{out:?}");
        // A hair more tension (the least step that still shows in weight + tension): too
        // much thrust; a NaN tension: a NaN thrust is refused too.
        let above = 1.0 + 2.0 * f64::EPSILON;
        check_vehicle(
            &robots,
            &attachments,
            &[above, f64::NAN, 1.0],
            &vl,
            &mut out,
        );
        assert_eq!(
            vehicle_robots(&out, ViolationKind::HoverThrust),
            [0, 1],
            "{out:?}"
        );
        // A robot a hair low, and one whose height is unknown, are not clear of the payload.
        out.clear();
        let mut low = robots;
        low[0].z = f64::from_bits(1.0f64.to_bits() - 1);
        low[2].z = f64::NAN;
        check_vehicle(&low, &attachments, &[1.0; 3], &vl, &mut out);
        assert_eq!(
            vehicle_robots(&out, ViolationKind::PayloadClearance),
            [0, 2],
            "{out:?}"
        );
        // No thrust at all (a weightless robot on a slack cable) points nowhere: not a hover.
        out.clear();
        let weightless = VehicleLimits {
            robot_weight_n: 0.0,
            ..vl
        };
        check_vehicle(&robots, &attachments, &[0.0; 3], &weightless, &mut out);
        assert_eq!(kinds(&out), [ViolationKind::HoverTilt; 3], "{out:?}");
    }

    #[test]
    fn vehicle_limits_are_the_configs_in_newtons() {
        let mut cfg = Config::default();
        cfg.limits.max_hover_thrust_fraction = 0.5;
        cfg.vehicle.f_max_n = 8.0;
        cfg.vehicle.mass_kg = 0.5;
        let vl = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
        assert_eq!(vl.max_hover_thrust_n, 4.0);
        assert_eq!(vl.robot_weight_n, 0.5 * GRAVITY_M_S2);
        assert_eq!(
            vl.min_payload_clearance_m,
            cfg.limits.min_payload_clearance_m
        );
        assert_eq!(vl.max_hover_tilt_rad, cfg.limits.max_hover_tilt_rad);
    }

    #[test]
    fn hover_thrust_adds_the_pull_along_the_unit_cable_and_straight_up_on_a_zero_length_one() {
        let p = Vec3::new(1.0, 2.0, 0.5);
        // A 2 m cable leaving P along (0.6, 0, 0.8): the pull is T along that unit direction.
        let q = p + Vec3::new(1.2, 0.0, 1.6);
        let f = hover_thrust(3.0, &p, &q, 2.0);
        assert!((f - Vec3::new(1.2, 0.0, 3.0 + 1.6)).norm() < 1e-12, "{f}");
        // A robot on its attachment point has no cable direction: its pull is taken as down.
        assert_eq!(hover_thrust(3.0, &p, &p, 2.0), Vec3::new(0.0, 0.0, 5.0));
    }

    #[test]
    fn names_each_vehicle_violation() {
        let cfg = Config::default();
        let payload = Payload::from_config(&cfg.payload);
        let pose = Pose::from_euler(Vec3::new(0.45, 0.0, 1.0), 0.0, 0.0, 0.0);
        let ok = solved(&payload, &pose, [-0.4, -0.3, -0.3]);
        let vl = VehicleLimits::from_config(&cfg.limits, &cfg.vehicle);
        let mut out = Vec::new();
        check_vehicle(
            &ok.robots_m,
            &ok.attachments_m,
            &ok.tensions_n,
            &vl,
            &mut out,
        );
        assert!(out.is_empty(), "{out:?}");
        // Hover thrust balances the robot's weight and the cable's pull: F - T u - m g e3 = 0.
        let f = hover_thrust(
            vl.robot_weight_n,
            &ok.attachments_m[0],
            &ok.robots_m[0],
            1.0,
        );
        let u = (ok.robots_m[0] - ok.attachments_m[0]).normalize();
        assert!((f - u - Vec3::z() * vl.robot_weight_n).norm() < 1e-12);
        // Tighter limits: each one trips on its own.
        let tight = [
            (
                VehicleLimits {
                    min_payload_clearance_m: 2.0,
                    ..vl
                },
                ViolationKind::PayloadClearance,
            ),
            (
                VehicleLimits {
                    max_hover_thrust_n: vl.robot_weight_n,
                    ..vl
                },
                ViolationKind::HoverThrust,
            ),
            (
                VehicleLimits {
                    max_hover_tilt_rad: 1e-3,
                    ..vl
                },
                ViolationKind::HoverTilt,
            ),
        ];
        for (lim, kind) in tight {
            out.clear();
            check_vehicle(
                &ok.robots_m,
                &ok.attachments_m,
                &ok.tensions_n,
                &lim,
                &mut out,
            );
            assert!(
                !out.is_empty() && out.iter().all(|v| v.kind() == kind),
                "{out:?}"
            );
            assert!(out.iter().all(|v| v.to_string().starts_with(kind.name())));
        }
        out.clear();
        check_stability(0.0, &mut out);
        check_stability(f64::NAN, &mut out);
        check_stability(1e-9, &mut out);
        assert_eq!(out.len(), 2);
        assert!(out[0].to_string().starts_with("unstable"));
        for (i, k) in ViolationKind::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
    }
}
