//! Coordinated path following in R^9 (paper Sect. 5.2, docs/DESIGN.md Sect. 8).
//!
//! The planned robot configurations `q^0 .. q^{n-1}` (each three robot positions, a point of R^9)
//! define the piecewise-linear path `q(s) = q^k + (s - k)(q^{k+1} - q^k)` for `s in [k, k+1]`,
//! `s in [0, n-1]`. At each step the follower
//!
//! 1. finds `s*`, the parameter of the point of the path closest (Euclidean in R^9) to the
//!    current configuration, searched forward from the previous `s*` over at most
//!    `max_advance_wp` waypoints so the progress never jumps back or across a path that returns
//!    near itself (the paper's circular trajectory starts and ends at the same place);
//! 2. looks ahead to the goal `q(s_g)`, `s_g = s* + Delta s`: the goal parameter advances by
//!    `ds = v_path dt` per step (`v_path` in waypoints per second), so the goal moves along the
//!    path at `v_path`, and the lead `Delta s` stays at least `ds` and at most `max_lead_wp`
//!    *trajectory* waypoints: where the planner densified the trajectory (each planned pose
//!    knows its parameter along the trajectory, [`PathFollower::with_trajectory_s`]), a lead
//!    of one trajectory waypoint spans all the planned poses of that segment, so densification
//!    changes neither the timing nor the lead of a mission;
//! 3. if `q(s_g)` is not in Q_M (a predicate the caller passes, so control stays independent of
//!    the planner), sweeps forward to the next feasible point, the next waypoint `q^{k+1}` at
//!    worst, and lets the per-robot law navigate around the infeasible stretch.
//!
//! Why the lead is not fixed at `ds`: the law's robots approach a goal exponentially at rate K,
//! so a goal held `ds` ahead of `s*` moves the team at `K ds` waypoints per second, not
//! `ds / dt = v_path`: with the paper's K = 1/s at 20 Hz, twenty times too slow. Advancing the goal
//! by `ds` per step makes `v_path = ds / dt` hold, with the lead settling near `v_path / K`
//! (bounded by `max_lead_wp` when the robots are held back, e.g. on a cone face).

use super::{ControlError, check_dt, check_positive};
use crate::config::ControlConfig;
use crate::mechanics::{Vec3, check_points};
use serde::Serialize;

/// A robot configuration: the three robot positions in W (m), a point of R^9.
pub type Configuration = [Vec3; 3];

/// Default bound on how far (in waypoints) the closest point may advance in one step.
pub const DEFAULT_MAX_ADVANCE_WP: f64 = 1.0;

/// Default bound on the goal's lead over the closest point (waypoints).
pub const DEFAULT_MAX_LEAD_WP: f64 = 1.0;

/// The closest point counts as the end of the path within this many waypoints (the robots
/// approach the last waypoint exponentially, so s* only tends to n - 1).
pub const FINISH_TOL_WP: f64 = 1e-6;

/// Most predicate evaluations of one forward sweep (besides the final waypoint).
pub const MAX_SWEEP_STEPS: usize = 32;

/// The follower's answer for one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathTarget {
    /// The instantaneous goal q(s_g): one desired position per robot (m).
    pub goal_m: Configuration,
    /// s*: the closest point's parameter, the progress along the path, in [0, n-1].
    pub s_closest: f64,
    /// s_g: the goal's parameter, in [s*, n-1] (beyond s* + max_lead only after a sweep).
    pub s_goal: f64,
    /// Distance in R^9 from the configuration to q(s*) (m).
    pub distance_m: f64,
    /// True when q(s* + ds) was infeasible and the goal was swept forward.
    pub swept: bool,
    /// False when not even the waypoint that ends the sweep passed the predicate (a plan that
    /// was not checked against the same Q_M); the goal is that waypoint anyway.
    pub goal_feasible: bool,
    /// True when s* reached the last waypoint (within [`FINISH_TOL_WP`]).
    pub finished: bool,
}

/// Follows a piecewise-linear path of planned configurations.
#[derive(Debug, Clone, PartialEq)]
pub struct PathFollower {
    waypoints: Vec<Configuration>,
    speed_wp_s: f64,
    /// Per-segment path speeds (waypoints/s), segment k from waypoint k to k+1; empty: all
    /// segments at `speed_wp_s`.
    segment_speeds_wp_s: Vec<f64>,
    max_advance_wp: f64,
    max_lead_wp: f64,
    /// Each waypoint's parameter along the trajectory it was planned from, strictly
    /// increasing; empty: the waypoints are the trajectory's (the identity).
    trajectory_s: Vec<f64>,
    s: f64,
    s_goal: f64,
}

impl PathFollower {
    /// A follower at s = 0 along `waypoints` at `speed_wp_s` waypoints per second.
    pub fn new(
        waypoints: Vec<Configuration>,
        speed_wp_s: f64,
    ) -> Result<PathFollower, ControlError> {
        if waypoints.is_empty() {
            return Err(ControlError::EmptyPath);
        }
        for (k, w) in waypoints.iter().enumerate() {
            check_points(&format!("waypoints[{k}]"), w)?;
        }
        check_positive("path_speed_wp_s", speed_wp_s)?;
        Ok(PathFollower {
            waypoints,
            speed_wp_s,
            segment_speeds_wp_s: Vec::new(),
            max_advance_wp: DEFAULT_MAX_ADVANCE_WP,
            max_lead_wp: DEFAULT_MAX_LEAD_WP,
            trajectory_s: Vec::new(),
            s: 0.0,
            s_goal: 0.0,
        })
    }

    /// A follower with the path speed of a validated configuration.
    pub fn from_config(
        waypoints: Vec<Configuration>,
        control: &ControlConfig,
    ) -> Result<PathFollower, ControlError> {
        PathFollower::new(waypoints, control.path_speed_wp_s)
    }

    /// Gives every segment its own path speed (waypoints/s): `speeds[k]` from waypoint k to
    /// k+1, one per segment, each positive and finite (e.g. from the trajectory's times).
    pub fn with_segment_speeds(
        mut self,
        speeds_wp_s: Vec<f64>,
    ) -> Result<PathFollower, ControlError> {
        if speeds_wp_s.len() + 1 != self.waypoints.len() {
            return Err(ControlError::Parameter {
                field: "segment_speeds_wp_s",
                reason: format!(
                    "{} speeds for {} segments",
                    speeds_wp_s.len(),
                    self.waypoints.len() - 1
                ),
            });
        }
        for &v in &speeds_wp_s {
            check_positive("segment_speeds_wp_s", v)?;
        }
        self.segment_speeds_wp_s = speeds_wp_s;
        Ok(self)
    }

    /// Tells the follower each waypoint's parameter along the trajectory it was planned from
    /// (a planned pose's `trajectory_s`: k for trajectory waypoint k, fractions for poses the
    /// planner inserted), one per waypoint, finite and strictly increasing. The goal's lead is
    /// then bounded in trajectory waypoints.
    pub fn with_trajectory_s(
        mut self,
        trajectory_s: Vec<f64>,
    ) -> Result<PathFollower, ControlError> {
        let bad = |reason: String| ControlError::Parameter {
            field: "trajectory_s",
            reason,
        };
        if trajectory_s.len() != self.waypoints.len() {
            return Err(bad(format!(
                "{} values for {} waypoints",
                trajectory_s.len(),
                self.waypoints.len()
            )));
        }
        if let Some(k) = trajectory_s.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("value {k} is {}", trajectory_s[k])));
        }
        if let Some(k) = trajectory_s.windows(2).position(|p| p[1] <= p[0]) {
            return Err(bad(format!(
                "must increase strictly: value {} ({}) is not above value {k} ({})",
                k + 1,
                trajectory_s[k + 1],
                trajectory_s[k]
            )));
        }
        self.trajectory_s = trajectory_s;
        Ok(self)
    }

    /// The parameter along the trajectory at path parameter `s` (clamped to [0, n-1]).
    fn trajectory_at(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, self.end_s());
        if self.trajectory_s.is_empty() {
            return s;
        }
        let k = (s.floor() as usize).min(self.waypoints.len() - 1);
        match self.trajectory_s.get(k + 1) {
            Some(next) => {
                let u = self.trajectory_s[k];
                u + (s - k as f64) * (next - u)
            }
            None => self.trajectory_s[k],
        }
    }

    /// The path parameter at trajectory parameter `u` (the inverse of `trajectory_at`,
    /// clamped to the path).
    fn path_at(&self, u: f64) -> f64 {
        let ts = &self.trajectory_s;
        if ts.is_empty() {
            return u.clamp(0.0, self.end_s());
        }
        if u <= ts[0] {
            return 0.0;
        }
        // The first waypoint beyond u ends the segment u lies on.
        let k = ts.partition_point(|&v| v <= u);
        if k >= ts.len() {
            return self.end_s();
        }
        (k - 1) as f64 + (u - ts[k - 1]) / (ts[k] - ts[k - 1])
    }

    /// The path speed (waypoints/s) at parameter `s`.
    pub fn speed_at(&self, s: f64) -> f64 {
        if self.segment_speeds_wp_s.is_empty() {
            return self.speed_wp_s;
        }
        let k = (s.max(0.0).floor() as usize).min(self.segment_speeds_wp_s.len() - 1);
        self.segment_speeds_wp_s[k]
    }

    /// Changes how far (waypoints) the closest point may advance per step.
    pub fn with_max_advance(mut self, max_advance_wp: f64) -> Result<PathFollower, ControlError> {
        check_positive("max_advance_wp", max_advance_wp)?;
        self.max_advance_wp = max_advance_wp;
        Ok(self)
    }

    /// Changes the bound on the goal's lead over the closest point (trajectory waypoints, see
    /// [`PathFollower::with_trajectory_s`]; planned waypoints without it).
    pub fn with_max_lead(mut self, max_lead_wp: f64) -> Result<PathFollower, ControlError> {
        check_positive("max_lead_wp", max_lead_wp)?;
        self.max_lead_wp = max_lead_wp;
        Ok(self)
    }

    /// The planned configurations.
    pub fn waypoints(&self) -> &[Configuration] {
        &self.waypoints
    }

    /// The last parameter, n - 1.
    pub fn end_s(&self) -> f64 {
        (self.waypoints.len() - 1) as f64
    }

    /// The progress s* of the last update, in [0, n-1].
    pub fn progress(&self) -> f64 {
        self.s
    }

    /// Restarts the progress (and the goal) at `s` (clamped to [0, n-1]; NaN restarts at 0).
    pub fn reset(&mut self, s: f64) {
        self.s = if s.is_nan() {
            0.0
        } else {
            s.clamp(0.0, self.end_s())
        };
        self.s_goal = self.s;
    }

    /// q(s), s clamped to [0, n-1].
    pub fn at(&self, s: f64) -> Configuration {
        let s = if s.is_nan() {
            0.0
        } else {
            s.clamp(0.0, self.end_s())
        };
        let k = (s.floor() as usize).min(self.waypoints.len() - 1);
        if k + 1 >= self.waypoints.len() {
            return self.waypoints[k];
        }
        let t = s - k as f64;
        let (a, b) = (&self.waypoints[k], &self.waypoints[k + 1]);
        [0, 1, 2].map(|i| a[i] + t * (b[i] - a[i]))
    }

    /// The closest point of the path to `q` with parameter in `[lo, hi]` (within [0, n-1]):
    /// `(s, squared distance in m^2)`. Ties go to the larger s, so progress passes over repeated
    /// waypoints.
    pub fn closest(&self, q: &Configuration, lo: f64, hi: f64) -> (f64, f64) {
        let end = self.end_s();
        let lo = lo.clamp(0.0, end);
        let hi = hi.clamp(lo, end);
        let mut best = (lo, dist2(&self.at(lo), q));
        let mut k = lo.floor() as usize;
        while (k as f64) < hi && k + 1 < self.waypoints.len() {
            let (a, b) = (&self.waypoints[k], &self.waypoints[k + 1]);
            let t_lo = (lo - k as f64).max(0.0);
            let t_hi = (hi - k as f64).min(1.0);
            let mut num = 0.0;
            let mut den = 0.0;
            for i in 0..3 {
                let d = b[i] - a[i];
                num += (q[i] - a[i]).dot(&d);
                den += d.norm_squared();
            }
            let t = if den > 1e-300 {
                (num / den).clamp(t_lo, t_hi)
            } else {
                t_hi
            };
            let s = k as f64 + t;
            let d2 = dist2(&self.at(s), q);
            if d2 <= best.1 {
                best = (s, d2);
            }
            k += 1;
        }
        best
    }

    /// One step: the closest point from the current configuration `q`, the look-ahead goal and,
    /// if `feasible` rejects it, the forward sweep. `feasible(q)` answers "is q in Q_M?".
    pub fn update(
        &mut self,
        q: &Configuration,
        dt_s: f64,
        mut feasible: impl FnMut(&Configuration) -> bool,
    ) -> Result<PathTarget, ControlError> {
        check_dt(dt_s)?;
        check_points("robots", q)?;
        let end = self.end_s();
        let (s_closest, d2) = self.closest(q, self.s, self.s + self.max_advance_wp);
        self.s = s_closest;
        let ds = self.speed_at(self.s_goal) * dt_s;
        let lead_end = self.path_at(self.trajectory_at(s_closest) + self.max_lead_wp);
        // The goal advances by ds, at most to the lead bound and at least ds past s*.
        let s0 = (self.s_goal + ds)
            .min(lead_end)
            .max(s_closest + ds)
            .min(end);
        self.s_goal = s0;
        let mut target = PathTarget {
            goal_m: self.at(s0),
            s_closest,
            s_goal: s0,
            distance_m: d2.sqrt(),
            swept: false,
            goal_feasible: true,
            finished: s_closest >= end - FINISH_TOL_WP,
        };
        if feasible(&target.goal_m) {
            return Ok(target);
        }
        target.swept = true;
        // The waypoint that ends the sweep: the next one after s0 (s0 itself when s0 is the end).
        let stop = (s0.floor() + 1.0).min(end);
        let step = ds.max((stop - s0) / MAX_SWEEP_STEPS as f64);
        let mut s = s0 + step;
        while s < stop {
            let g = self.at(s);
            if feasible(&g) {
                target.goal_m = g;
                target.s_goal = s;
                return Ok(target);
            }
            s += step;
        }
        target.goal_m = self.at(stop);
        target.s_goal = stop;
        target.goal_feasible = feasible(&target.goal_m);
        Ok(target)
    }
}

fn dist2(a: &Configuration, b: &Configuration) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).norm_squared()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(x: f64) -> Configuration {
        [
            Vec3::new(x, 0.0, 2.0),
            Vec3::new(x + 1.0, 0.0, 2.0),
            Vec3::new(x + 0.5, 0.9, 2.0),
        ]
    }

    fn shifted(c: &Configuration, d: Vec3) -> Configuration {
        c.map(|p| p + d)
    }

    #[test]
    fn interpolates_and_projects() {
        let f = PathFollower::new(
            vec![config(0.0), config(1.0), config(1.0), config(3.0)],
            0.5,
        )
        .unwrap();
        assert_eq!(f.end_s(), 3.0);
        assert!((f.at(0.25)[0].x - 0.25).abs() < 1e-15);
        assert!((f.at(2.5)[1].x - 3.0).abs() < 1e-15);
        assert_eq!(f.at(-1.0), config(0.0));
        assert_eq!(f.at(9.0), config(3.0));
        // A configuration beside the path at x = 0.4 projects to s = 0.4.
        let q = shifted(&config(0.4), Vec3::new(0.0, 0.3, 0.0));
        let (s, d2) = f.closest(&q, 0.0, 3.0);
        assert!((s - 0.4).abs() < 1e-12, "{s}");
        assert!((d2 - 3.0 * 0.09).abs() < 1e-12);
        // On the repeated waypoint the tie goes forward over the zero-length segment.
        let (s, _) = f.closest(&config(1.0), 0.0, 3.0);
        assert!((s - 2.0).abs() < 1e-12, "{s}");
    }

    #[test]
    fn looks_ahead_and_never_goes_back() {
        let mut f = PathFollower::new(vec![config(0.0), config(1.0), config(2.0)], 0.5).unwrap();
        let t = f.update(&config(0.5), 0.1, |_| true).unwrap();
        assert!((t.s_closest - 0.5).abs() < 1e-12);
        assert!((t.s_goal - 0.55).abs() < 1e-12);
        assert!(!t.swept && t.goal_feasible && !t.finished);
        // Pushed back to the start: progress stays at 0.5.
        let t = f.update(&config(0.0), 0.1, |_| true).unwrap();
        assert!((t.s_closest - 0.5).abs() < 1e-12);
        // At the end.
        f.reset(1.5);
        let t = f.update(&config(2.0), 0.1, |_| true).unwrap();
        assert!(t.finished);
        assert_eq!(t.s_goal, 2.0);
        assert!((f.progress() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn segment_speeds_set_the_look_ahead_per_segment() {
        let f = PathFollower::new(vec![config(0.0), config(1.0), config(2.0)], 0.5).unwrap();
        assert!(
            f.clone().with_segment_speeds(vec![1.0]).is_err(),
            "one speed per segment"
        );
        assert!(f.clone().with_segment_speeds(vec![1.0, 0.0]).is_err());
        let mut f = f.with_segment_speeds(vec![2.0, 0.1]).unwrap();
        assert_eq!(f.speed_at(0.3), 2.0);
        assert_eq!(f.speed_at(1.5), 0.1);
        assert_eq!(f.speed_at(9.0), 0.1);
        // On the first segment the goal leads by 2.0 wp/s * 0.1 s; on the second by 0.1 * 0.1.
        let t = f.update(&config(0.5), 0.1, |_| true).unwrap();
        assert!((t.s_goal - 0.7).abs() < 1e-12, "{}", t.s_goal);
        f.reset(1.5);
        let t = f.update(&config(1.5), 0.1, |_| true).unwrap();
        assert!((t.s_goal - 1.51).abs() < 1e-12, "{}", t.s_goal);
    }

    #[test]
    fn the_goal_moves_at_the_path_speed() {
        // Ten unit segments; robots that follow u = K (q_goal - q) with K = 1/s, at 20 Hz.
        let wps: Vec<_> = (0..=10).map(|k| config(k as f64)).collect();
        let mut f = PathFollower::new(wps, 0.5).unwrap();
        let mut q = config(0.0);
        for _ in 0..200 {
            let t = f.update(&q, 0.05, |_| true).unwrap();
            for (qi, gi) in q.iter_mut().zip(&t.goal_m) {
                *qi += (gi - *qi) * 0.05;
            }
        }
        // 10 s at 0.5 wp/s is 5 waypoints, minus the steady lag v_path / K = 0.5 wp.
        assert!((f.progress() - 4.5).abs() < 0.1, "{}", f.progress());
        // Held still, the goal stops max_lead ahead.
        let held = q;
        let mut t = f.update(&held, 0.05, |_| true).unwrap();
        for _ in 0..100 {
            t = f.update(&held, 0.05, |_| true).unwrap();
        }
        assert!(
            (t.s_goal - t.s_closest - DEFAULT_MAX_LEAD_WP).abs() < 1e-9,
            "{t:?}"
        );
    }

    #[test]
    fn a_step_longer_than_the_lead_bound_puts_the_goal_one_step_ahead() {
        // Twenty unit segments at 1 wp/s, the default lead bound of one waypoint. Held at
        // s = 3, the goal stops at the bound, s = 4.
        let wps: Vec<_> = (0..=20).map(|k| config(k as f64)).collect();
        let mut f = PathFollower::new(wps, 1.0).unwrap();
        f.reset(3.0);
        let mut t = f.update(&config(3.0), 0.05, |_| true).unwrap();
        for _ in 0..40 {
            t = f.update(&config(3.0), 0.05, |_| true).unwrap();
        }
        assert_eq!((t.s_closest, t.s_goal), (3.0, 4.0), "{t:?}");
        // One step of 3 s advances by ds = 3 wp, more than the bound: the lead is that one
        // step from the robots (s = 6), not the held goal advanced by it (s = 7).
        let t = f.update(&config(3.0), 3.0, |_| true).unwrap();
        assert_eq!((t.s_closest, t.s_goal), (3.0, 6.0), "{t:?}");
    }

    #[test]
    fn the_lead_is_bounded_in_trajectory_waypoints() {
        // Trajectory waypoints at x = 0, 1, 2; the planner split the second segment in four.
        let xs = [0.0, 1.0, 1.25, 1.5, 1.75, 2.0];
        let ts = vec![0.0, 1.0, 1.25, 1.5, 1.75, 2.0];
        let wps: Vec<_> = xs.iter().map(|&x| config(x)).collect();
        let f = PathFollower::new(wps, 10.0).unwrap();
        assert!(f.clone().with_trajectory_s(vec![0.0, 1.0]).is_err());
        assert!(
            f.clone()
                .with_trajectory_s(vec![0.0, 1.0, 1.0, 1.5, 1.75, 2.0])
                .is_err()
        );
        assert!(
            f.clone()
                .with_trajectory_s(vec![0.0, 1.0, f64::NAN, 1.5, 1.75, 2.0])
                .is_err()
        );
        let mut f = f.with_trajectory_s(ts).unwrap();
        assert_eq!(f.trajectory_at(3.5), 1.625);
        assert_eq!(f.path_at(1.625), 3.5);
        assert_eq!(f.path_at(0.5), 0.5);
        assert_eq!((f.path_at(-1.0), f.path_at(9.0)), (0.0, 5.0));
        // Held at x = 1 (s = 1), the fast goal stops one trajectory waypoint ahead: x = 2,
        // four planned waypoints on.
        let mut t = f.update(&config(1.0), 0.05, |_| true).unwrap();
        for _ in 0..100 {
            t = f.update(&config(1.0), 0.05, |_| true).unwrap();
        }
        assert!((t.s_closest - 1.0).abs() < 1e-12, "{t:?}");
        assert!((t.s_goal - 5.0).abs() < 1e-9, "{t:?}");
        // Held at x = 0.5, one trajectory waypoint ahead is x = 1.5: s = 3.
        f.reset(0.5);
        for _ in 0..100 {
            t = f.update(&config(0.5), 0.05, |_| true).unwrap();
        }
        assert!((t.s_goal - 3.0).abs() < 1e-9, "{t:?}");
    }

    #[test]
    fn a_loop_does_not_short_cut() {
        // A closed loop: the last waypoint equals the first.
        let c = |a: f64| shifted(&config(0.0), Vec3::new(a.cos(), a.sin(), 0.0));
        let wps: Vec<_> = (0..=8)
            .map(|k| c(k as f64 * std::f64::consts::FRAC_PI_4))
            .collect();
        let mut f = PathFollower::new(wps, 1.0).unwrap();
        let t = f.update(&c(0.0), 0.05, |_| true).unwrap();
        assert!(t.s_closest < 0.01, "{t:?}");
    }

    #[test]
    fn sweeps_past_infeasible_goals() {
        let mut f = PathFollower::new(vec![config(0.0), config(1.0), config(2.0)], 0.5).unwrap();
        // Q_M excludes 0.1 < x < 0.7 of robot 1.
        let feasible = |q: &Configuration| !(q[0].x > 0.1 && q[0].x < 0.7);
        let t = f.update(&config(0.1), 0.1, feasible).unwrap();
        assert!(t.swept && t.goal_feasible);
        assert!(t.s_goal >= 0.7 - 1e-9 && t.s_goal <= 0.75 + 1e-9, "{t:?}");
        // Nothing feasible before the waypoint: the waypoint.
        let t = f.update(&config(0.1), 0.1, |q| q[0].x >= 1.0).unwrap();
        assert_eq!(t.s_goal, 1.0);
        assert!(t.goal_feasible);
        let t = f.update(&config(0.1), 0.1, |_| false).unwrap();
        assert_eq!(t.s_goal, 1.0);
        assert!(!t.goal_feasible);
    }

    #[test]
    fn the_closest_point_stays_within_its_window() {
        let f = PathFollower::new(vec![config(0.0), config(1.0), config(2.0)], 0.5).unwrap();
        // The robots at x = 1.9 (s = 1.9), searched over [1.0, 1.5] only: the window's end.
        let (s, d2) = f.closest(&config(1.9), 1.0, 1.5);
        assert!((s - 1.5).abs() < 1e-12, "{s}");
        assert!((d2 - 3.0 * 0.16).abs() < 1e-12, "{d2}");
    }

    #[test]
    fn the_sweep_samples_forward_from_the_goal_in_at_most_max_sweep_steps() {
        // A slow path (ds = 0.001 wp per step): the sweep's step is (stop - s0) / 32.
        let mut f = PathFollower::new(vec![config(0.0), config(1.0), config(2.0)], 0.01).unwrap();
        let mut seen = Vec::new();
        let t = f
            .update(&config(0.1), 0.1, |q| {
                seen.push(q[0].x);
                false
            })
            .unwrap();
        let s0 = seen[0];
        assert!((s0 - 0.101).abs() < 1e-9, "the goal first: {s0}");
        assert!(
            seen.iter().all(|&x| x >= s0 - 1e-12),
            "never behind: {seen:?}"
        );
        let step = (1.0 - s0) / MAX_SWEEP_STEPS as f64;
        assert!((seen[1] - s0 - step).abs() < 1e-9, "{seen:?}");
        // The goal, up to 32 samples before the next waypoint, and the waypoint itself.
        assert!(
            (MAX_SWEEP_STEPS + 1..=MAX_SWEEP_STEPS + 2).contains(&seen.len()),
            "{} samples",
            seen.len()
        );
        assert_eq!(t.s_goal, 1.0);
        assert!(t.swept && !t.goal_feasible);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert_eq!(
            PathFollower::new(vec![], 1.0).unwrap_err(),
            ControlError::EmptyPath
        );
        assert!(PathFollower::new(vec![config(0.0)], 0.0).is_err());
        let mut nan = config(0.0);
        nan[2].z = f64::NAN;
        let err = PathFollower::new(vec![config(0.0), nan], 1.0).unwrap_err();
        assert!(err.to_string().contains("waypoints[1][2].z"), "{err}");
        let mut f = PathFollower::new(vec![config(0.0)], 1.0).unwrap();
        assert!(f.update(&config(0.0), f64::NAN, |_| true).is_err());
        assert!(f.update(&nan, 0.1, |_| true).is_err());
        let t = f.update(&config(0.0), 0.1, |_| true).unwrap();
        assert!(t.finished && t.s_goal == 0.0);
    }
}
