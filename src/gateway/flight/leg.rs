//! A straight move of the whole team: every robot from its start to its end along a line, all
//! on one schedule (the slowest robot's distance at the leg's speed sets the duration), so the
//! configuration moves as one. Each robot's velocity command is the schedule's velocity plus a
//! pull onto its moving point. Pure: the time is passed in.

use crate::mechanics::Vec3;

/// One team move. See the module documentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Where each robot starts (W, m).
    pub from_m: [Vec3; 3],
    /// Where each robot ends (W, m).
    pub to_m: [Vec3; 3],
    /// When the leg started (s, gateway clock).
    pub start_s: f64,
    /// The planned duration (s): the longest robot move at the leg's speed.
    pub duration_s: f64,
    /// Since when every robot has been within the arrival tolerance of its end (s).
    pub arrived_since_s: Option<f64>,
}

/// How a leg stands at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegState {
    /// On its way.
    Moving,
    /// Every robot at its end for the settling time.
    Done,
    /// Not done `timeout_s` after its planned duration.
    TimedOut,
}

impl Leg {
    /// A leg from `from_m` to `to_m` at `speed_m_s` (m/s, positive) starting at `start_s`.
    pub fn new(from_m: [Vec3; 3], to_m: [Vec3; 3], speed_m_s: f64, start_s: f64) -> Leg {
        let longest = (0..3)
            .map(|i| (to_m[i] - from_m[i]).norm())
            .fold(0.0, f64::max);
        Leg {
            from_m,
            to_m,
            start_s,
            duration_s: longest / speed_m_s,
            arrived_since_s: None,
        }
    }

    /// The schedule's share done at `now_s`, in [0, 1].
    pub fn fraction(&self, now_s: f64) -> f64 {
        if self.duration_s <= 0.0 {
            return 1.0;
        }
        ((now_s - self.start_s) / self.duration_s).clamp(0.0, 1.0)
    }

    /// Each robot's scheduled point at `now_s` (W, m).
    pub fn point_at(&self, now_s: f64) -> [Vec3; 3] {
        let f = self.fraction(now_s);
        [0, 1, 2].map(|i| self.from_m[i] + (self.to_m[i] - self.from_m[i]) * f)
    }

    /// Each robot's velocity command (m/s) at `now_s` for measured positions `q`: the
    /// schedule's velocity plus `gain_per_s` times the distance to its scheduled point.
    pub fn velocity(&self, now_s: f64, q: &[Vec3; 3], gain_per_s: f64) -> [Vec3; 3] {
        let moving = self.fraction(now_s) < 1.0 && self.duration_s > 0.0;
        let p = self.point_at(now_s);
        [0, 1, 2].map(|i| {
            let feed = if moving {
                (self.to_m[i] - self.from_m[i]) / self.duration_s
            } else {
                Vec3::zeros()
            };
            feed + (p[i] - q[i]) * gain_per_s
        })
    }

    /// [`Leg::velocity`] with every scheduled point moved by `offset_m` (m): the whole team
    /// translated, e.g. to bring the payload over its set-down position.
    pub fn velocity_offset(
        &self,
        now_s: f64,
        q: &[Vec3; 3],
        gain_per_s: f64,
        offset_m: Vec3,
    ) -> [Vec3; 3] {
        let moved = shifted(q, -offset_m);
        self.velocity(now_s, &moved, gain_per_s)
    }

    /// The largest distance of a robot from its end (m).
    pub fn largest_error_m(&self, q: &[Vec3; 3]) -> f64 {
        (0..3)
            .map(|i| (q[i] - self.to_m[i]).norm())
            .fold(0.0, f64::max)
    }

    /// Updates the arrival with the measured positions `q` at `now_s`: done once the schedule
    /// ran out and every robot stayed within `tolerance_m` of its end for `settle_s`; timed
    /// out `timeout_s` after the planned duration.
    pub fn update(
        &mut self,
        now_s: f64,
        q: &[Vec3; 3],
        tolerance_m: f64,
        settle_s: f64,
        timeout_s: f64,
    ) -> LegState {
        let scheduled = self.fraction(now_s) >= 1.0;
        if scheduled && self.largest_error_m(q) <= tolerance_m {
            let since = *self.arrived_since_s.get_or_insert(now_s);
            if now_s - since >= settle_s {
                return LegState::Done;
            }
        } else {
            self.arrived_since_s = None;
        }
        if now_s - self.start_s > self.duration_s + timeout_s {
            LegState::TimedOut
        } else {
            LegState::Moving
        }
    }
}

/// The same offset added to every point.
pub fn shifted(points: &[Vec3; 3], by: Vec3) -> [Vec3; 3] {
    points.map(|p| p + by)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn team(z: f64) -> [Vec3; 3] {
        [
            Vec3::new(0.0, 0.0, z),
            Vec3::new(1.0, 0.0, z),
            Vec3::new(0.0, 1.0, z),
        ]
    }

    #[test]
    fn the_longest_move_sets_the_schedule_and_all_robots_share_it() {
        let from = team(0.0);
        let mut to = team(1.0);
        to[2].z = 2.0;
        let leg = Leg::new(from, to, 0.5, 10.0);
        assert!((leg.duration_s - 4.0).abs() < 1e-12);
        let p = leg.point_at(12.0);
        assert!((p[0].z - 0.5).abs() < 1e-12 && (p[2].z - 1.0).abs() < 1e-12);
        assert_eq!(leg.point_at(100.0), to);
        assert_eq!(leg.point_at(0.0), from);
        // On schedule: the schedule's velocity; behind it: pulled on.
        let v = leg.velocity(12.0, &p, 2.0);
        assert!((v[2].z - 0.5).abs() < 1e-12);
        let mut behind = p;
        behind[0].z -= 0.1;
        let v = leg.velocity(12.0, &behind, 2.0);
        assert!((v[0].z - (0.25 + 0.2)).abs() < 1e-12);
        // Past the end: only the pull.
        assert!(leg.velocity(20.0, &to, 2.0)[1].norm() < 1e-12);
        // Every point moved: pulled towards the moved points.
        let v = leg.velocity_offset(20.0, &to, 2.0, Vec3::new(0.1, 0.0, 0.0));
        assert!(
            v.iter()
                .all(|v| (v - Vec3::new(0.2, 0.0, 0.0)).norm() < 1e-12)
        );
    }

    #[test]
    fn a_leg_is_done_after_settling_at_its_end_and_times_out_otherwise() {
        let mut leg = Leg::new(team(0.0), team(1.0), 1.0, 0.0);
        let at_end = team(1.0);
        // Within the tolerance before the schedule ran out: not yet.
        assert_eq!(leg.update(0.5, &at_end, 0.05, 1.0, 5.0), LegState::Moving);
        assert_eq!(leg.update(1.0, &at_end, 0.05, 1.0, 5.0), LegState::Moving);
        assert_eq!(leg.update(1.9, &at_end, 0.05, 1.0, 5.0), LegState::Moving);
        assert_eq!(leg.update(2.0, &at_end, 0.05, 1.0, 5.0), LegState::Done);
        // Leaving the tolerance restarts the settling.
        let mut leg = Leg::new(team(0.0), team(1.0), 1.0, 0.0);
        assert_eq!(leg.update(1.0, &at_end, 0.05, 1.0, 5.0), LegState::Moving);
        assert_eq!(
            leg.update(1.5, &team(0.9), 0.05, 1.0, 5.0),
            LegState::Moving
        );
        assert_eq!(leg.update(2.0, &at_end, 0.05, 1.0, 5.0), LegState::Moving);
        assert_eq!(leg.update(3.0, &at_end, 0.05, 1.0, 5.0), LegState::Done);
        // Never there: timed out after duration + timeout.
        let mut leg = Leg::new(team(0.0), team(1.0), 1.0, 0.0);
        assert_eq!(
            leg.update(6.0, &team(0.5), 0.05, 1.0, 5.0),
            LegState::Moving
        );
        assert_eq!(
            leg.update(6.01, &team(0.5), 0.05, 1.0, 5.0),
            LegState::TimedOut
        );
    }

    #[test]
    fn a_leg_of_no_length_is_scheduled_at_once() {
        let leg = Leg::new(team(1.0), team(1.0), 1.0, 3.0);
        assert_eq!(leg.fraction(3.0), 1.0);
        assert_eq!(leg.velocity(3.0, &team(1.0), 1.0), [Vec3::zeros(); 3]);
        assert_eq!(shifted(&team(0.0), Vec3::new(0.0, 0.0, 1.0)), team(1.0));
    }
}
