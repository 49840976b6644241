//! Densification (issue 12): the poses the planner plans for. Between two trajectory waypoints
//! it inserts equally spaced poses so that, from one planned pose to the next, the payload's
//! centre of mass moves at most `planner.max_pose_step_m` and the payload turns at most
//! `planner.max_pose_step_rad` (the angle of the relative rotation). A segment k -> k+1 with a
//! move of d (m) and a turn of theta (rad) becomes
//! `n = max(1, ceil(d / max_pose_step_m), ceil(theta / max_pose_step_rad))` steps (the ratios
//! are rounded up only beyond a relative 1e-9, so a 0.2 m segment with 0.1 m steps is two steps,
//! not three). Pose j of the segment (t = j / n) has the centre of mass on the straight line,
//! r_k + t (r_{k+1} - r_k), and the rotation on the shortest arc, R_k exp(t log(R_k^T R_{k+1}))
//! (slerp). The waypoints themselves are kept as given.
//!
//! Each pose records where it came from: `trajectory_s = k + t`, the parameter along the input
//! trajectory, so progress along the plan maps back to the trajectory. Timing follows: a pose
//! between two timed waypoints gets the interpolated time, a pose on a segment whose end has a
//! payload speed gets that speed. Every inserted pose is checked like a waypoint (tilt limit,
//! workspace), since a slerp between two admissible attitudes may tilt more than either.

use super::trajectory::{Trajectory, TrajectoryError, check_pose};
use crate::config::{Config, PlannerConfig};
use crate::mechanics::{EulerPose, Payload, Pose, Vec3};
use nalgebra::{Unit, UnitQuaternion};

/// Most poses a densified trajectory may have (bounds the planner's work and memory on
/// external input).
pub const MAX_POSES: usize = 100_000;

/// Ratios up to this much above an integer round down to it (float noise in waypoint spacing).
const ROUNDING_SLACK: f64 = 1e-9;

/// One pose the planner plans for: a trajectory waypoint or a pose inserted between two.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DensePose {
    /// The payload pose.
    pub pose: EulerPose,
    /// When to reach it (s): the waypoint's time, or the time interpolated between two timed
    /// waypoints; `None` otherwise.
    pub time_s: Option<f64>,
    /// Payload speed on the way to it (m/s): that of the waypoint ending its segment, if any.
    pub speed_m_s: Option<f64>,
    /// The trajectory waypoint it came from: the waypoint itself, or for an inserted pose the
    /// waypoint that starts its segment.
    pub trajectory_waypoint: usize,
    /// Its parameter along the trajectory: `trajectory_waypoint + t`, t in [0, 1) the fraction
    /// of the segment (0 for a waypoint).
    pub trajectory_s: f64,
}

impl DensePose {
    /// True for a trajectory waypoint, false for a pose inserted between two.
    pub fn is_waypoint(&self) -> bool {
        self.trajectory_s == self.trajectory_waypoint as f64
    }
}

/// The densified poses of a validated `trajectory` under `config.planner`'s step bounds.
///
/// Errors: more than [`MAX_POSES`] poses (bad input, field `waypoints`), or an inserted pose
/// outside the tilt limit or the workspace (infeasible, [`TrajectoryError::is_infeasible`]:
/// field of the waypoint ending its segment).
pub fn densify(
    trajectory: &Trajectory,
    config: &Config,
) -> Result<Vec<DensePose>, TrajectoryError> {
    let w = &trajectory.waypoints;
    let steps: Vec<usize> = w
        .windows(2)
        .map(|pair| segment_steps(&pair[0].pose, &pair[1].pose, &config.planner))
        .collect::<Result<_, _>>()?;
    let total = steps.iter().try_fold(1usize, |acc, &n| acc.checked_add(n));
    match total {
        Some(n) if n <= MAX_POSES => {}
        _ => {
            return Err(TrajectoryError::new(
                "waypoints",
                format!(
                    "densified with planner.max_pose_step_m = {} m and planner.max_pose_step_rad \
                     = {} rad, the trajectory has more than {MAX_POSES} poses",
                    config.planner.max_pose_step_m, config.planner.max_pose_step_rad
                ),
            ));
        }
    }
    let payload = Payload::from_config(&config.payload);
    let mut out = Vec::with_capacity(total.unwrap_or(0));
    for (k, &n) in steps.iter().enumerate() {
        let (a, b) = (&w[k], &w[k + 1]);
        out.push(DensePose {
            pose: a.pose,
            time_s: a.time_s,
            speed_m_s: a.speed_m_s,
            trajectory_waypoint: k,
            trajectory_s: k as f64,
        });
        let arc = Arc::new(&a.pose.to_pose(), &b.pose.to_pose());
        for j in 1..n {
            let t = j as f64 / n as f64;
            let pose = arc.at(t).to_euler_pose();
            check_pose(
                &pose,
                config,
                &payload,
                &format!("waypoints[{}].pose", k + 1),
            )
            // The waypoints passed these checks: a pose between them that fails one is a path
            // no payload can follow within the limits, not a value out of range.
            .map_err(|e| {
                TrajectoryError::infeasible(
                    e.field(),
                    format!(
                        "the pose the planner inserts {:.0} % of the way from \
                             waypoints[{k}]: {}",
                        100.0 * t,
                        e.reason()
                    ),
                )
            })?;
            out.push(DensePose {
                pose,
                time_s: a.time_s.zip(b.time_s).map(|(t0, t1)| t0 + t * (t1 - t0)),
                speed_m_s: b.speed_m_s,
                trajectory_waypoint: k,
                trajectory_s: k as f64 + t,
            });
        }
    }
    let last = w.len() - 1;
    out.push(DensePose {
        pose: w[last].pose,
        time_s: w[last].time_s,
        speed_m_s: w[last].speed_m_s,
        trajectory_waypoint: last,
        trajectory_s: last as f64,
    });
    Ok(out)
}

/// Steps of the segment from `a` to `b`: at least one, enough for both bounds.
fn segment_steps(
    a: &EulerPose,
    b: &EulerPose,
    cfg: &PlannerConfig,
) -> Result<usize, TrajectoryError> {
    let arc = Arc::new(&a.to_pose(), &b.to_pose());
    let ratio = (arc.distance_m / cfg.max_pose_step_m).max(arc.angle_rad / cfg.max_pose_step_rad);
    let n = (ratio - ROUNDING_SLACK).ceil().max(1.0);
    if n.is_finite() && n <= MAX_POSES as f64 {
        Ok(n as usize)
    } else {
        Err(TrajectoryError::new(
            "waypoints",
            format!(
                "a segment needs {ratio:.3e} steps of planner.max_pose_step_m = {} m / \
                 planner.max_pose_step_rad = {} rad, more than {MAX_POSES}",
                cfg.max_pose_step_m, cfg.max_pose_step_rad
            ),
        ))
    }
}

/// The straight line and shortest rotation between two poses.
struct Arc {
    from: Vec3,
    by: Vec3,
    start: UnitQuaternion<f64>,
    axis: Option<Unit<Vec3>>,
    distance_m: f64,
    angle_rad: f64,
}

impl Arc {
    fn new(a: &Pose, b: &Pose) -> Arc {
        let start = UnitQuaternion::from_rotation_matrix(&a.world_from_body);
        let end = UnitQuaternion::from_rotation_matrix(&b.world_from_body);
        // The relative rotation, on the hemisphere w >= 0: angle in [0, pi], the short way.
        let mut rel = (start.inverse() * end).into_inner();
        if rel.w < 0.0 {
            rel = -rel;
        }
        let rel = UnitQuaternion::new_normalize(rel);
        let (axis, angle_rad) = rel
            .axis_angle()
            .map_or((None, 0.0), |(axis, angle)| (Some(axis), angle));
        let by = b.position_m - a.position_m;
        Arc {
            from: a.position_m,
            by,
            start,
            axis,
            distance_m: by.norm(),
            angle_rad,
        }
    }

    /// The pose a fraction `t` of the way.
    fn at(&self, t: f64) -> Pose {
        let rot = match self.axis {
            Some(axis) => self.start * UnitQuaternion::from_axis_angle(&axis, self.angle_rad * t),
            None => self.start,
        };
        Pose {
            position_m: self.from + self.by * t,
            world_from_body: rot.to_rotation_matrix(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::trajectory::Waypoint;

    fn rotation_angle(a: &Pose, b: &Pose) -> f64 {
        (a.world_from_body.inverse() * b.world_from_body).angle()
    }

    #[test]
    fn steps_respect_both_bounds_and_keep_the_waypoints() {
        let cfg = Config::default();
        for name in crate::planning::EXAMPLES {
            let t = Trajectory::example(name).unwrap();
            let d = densify(&t, &cfg).unwrap();
            for pair in d.windows(2) {
                let (a, b) = (pair[0].pose.to_pose(), pair[1].pose.to_pose());
                let dist = (b.position_m - a.position_m).norm();
                assert!(
                    dist <= cfg.planner.max_pose_step_m * (1.0 + 1e-9),
                    "{name}: {dist}"
                );
                let angle = rotation_angle(&a, &b);
                assert!(
                    angle <= cfg.planner.max_pose_step_rad * (1.0 + 1e-9),
                    "{name}: {angle}"
                );
                assert!(pair[1].trajectory_s > pair[0].trajectory_s);
            }
            let kept: Vec<EulerPose> = d
                .iter()
                .filter(|p| p.is_waypoint())
                .map(|p| p.pose)
                .collect();
            let given: Vec<EulerPose> = t.waypoints.iter().map(|w| w.pose).collect();
            assert_eq!(kept, given, "{name}");
        }
        // The circle's waypoints are already close enough; the line's 0.2 m steps are halved;
        // rotate120's 2.09 rad turn becomes 21 steps of 0.0997 rad.
        let count = |name| {
            densify(&Trajectory::example(name).unwrap(), &cfg)
                .unwrap()
                .len()
        };
        assert_eq!(count("circle"), 33);
        assert_eq!(count("line"), 21);
        assert_eq!(count("rotate120"), 22);
    }

    #[test]
    fn inserted_poses_follow_the_line_the_arc_and_the_timing() {
        let cfg = Config::default();
        let mut a = Waypoint::at([0.0, 0.0, 1.0], 0.0, 0.0, 3.0);
        a.time_s = Some(2.0);
        let mut b = Waypoint::at([0.35, 0.0, 1.0], 0.0, 0.0, -3.0);
        b.time_s = Some(6.0);
        let mut c = Waypoint::at([0.35, 0.15, 1.0], 0.0, 0.0, -3.0);
        c.speed_m_s = Some(0.05);
        let t = Trajectory {
            waypoints: vec![a, b, c],
        };
        let d = densify(&t, &cfg).unwrap();
        // 0.35 m -> 4 steps; the yaw goes the short way across +-pi (0.28 rad, 3 steps); 0.15 m
        // -> 2 steps.
        assert_eq!(d.len(), 4 + 2 + 1);
        let mid = &d[2];
        assert_eq!((mid.trajectory_waypoint, mid.trajectory_s), (0, 0.5));
        assert!(!mid.is_waypoint() && d[4].is_waypoint());
        assert!((mid.pose.position[0] - 0.175).abs() < 1e-12);
        assert!(
            (mid.pose.yaw.abs() - std::f64::consts::PI).abs() < 1e-9,
            "{:?}",
            mid.pose
        );
        assert_eq!(mid.time_s, Some(4.0));
        assert_eq!(mid.speed_m_s, None);
        assert_eq!(d[5].time_s, None);
        assert_eq!(d[5].speed_m_s, Some(0.05));
        assert_eq!(d[5].trajectory_s, 1.5);
    }

    #[test]
    fn too_many_poses_is_an_input_error_and_inserted_poses_out_of_bounds_infeasible() {
        let mut cfg = Config::default();
        cfg.planner.max_pose_step_m = 1e-6;
        let t = Trajectory::example("line").unwrap();
        let e = densify(&t, &cfg).unwrap_err();
        assert_eq!(e.field(), "waypoints");
        assert!(e.reason().contains("planner.max_pose_step_m"), "{e}");
        // The first segment alone needs 200 000 steps: that is the error, not the total.
        assert!(e.reason().contains("a segment needs 2.000e5 steps"), "{e}");
        assert!(!e.is_infeasible());
        // 1e-5 m steps: each 0.2 m segment is 20 000 steps, within the bound, but the ten of
        // them make 200 001 poses.
        cfg.planner.max_pose_step_m = 1e-5;
        let e = densify(&t, &cfg).unwrap_err();
        assert_eq!(e.field(), "waypoints");
        assert!(
            e.reason()
                .contains("the trajectory has more than 100000 poses"),
            "{e}"
        );
        assert!(!e.is_infeasible());
        cfg.planner.max_pose_step_m = 4e-5;
        assert_eq!(densify(&t, &cfg).unwrap().len(), 50_001);
        // Two admissible attitudes whose shortest arc tilts the payload beyond the limit on
        // the way (|roll| or |pitch| up to 0.87 rad): the error names the segment's end.
        let cfg = Config::default();
        let a = Waypoint::at([0.45, 0.0, 1.0], -0.5, 0.5, 0.0);
        let b = Waypoint::at([0.45, 0.0, 1.0], 0.5, 0.5, 3.0);
        let t = Trajectory {
            waypoints: vec![a, b],
        };
        t.validate(&cfg).unwrap();
        let e = densify(&t, &cfg).unwrap_err();
        assert!(e.field().starts_with("waypoints[1].pose."), "{e}");
        assert!(
            e.reason().contains("of the way from waypoints[0]: |"),
            "{e}"
        );
        assert!(e.reason().contains("exceeds limits.max_tilt_rad"), "{e}");
        // Each waypoint is within its bounds: the path between them is what no payload can
        // follow.
        assert!(e.is_infeasible());
    }
}
