//! Payload velocity from timestamped poses (motion capture), for the law's `dp/dt` terms.
//!
//! Each accepted sample `(t_k, r_k, R_k)` gives the finite differences
//!
//! ```text
//! v_raw     = (r_k - r_{k-1}) / dt                    (m/s, world)
//! omega_raw = log(R_k R_{k-1}^T) / dt                 (rad/s, world: R_k = exp([omega dt]x) R_{k-1})
//! ```
//!
//! smoothed by a first-order low-pass with time constant `tau`: `x += (1 - exp(-dt / tau)) (raw - x)`,
//! which is exact for irregular sample spacing. Stamps are integers (microseconds, as MAVLink's
//! `time_usec`), so "the same stamp" is exact: a repeated stamp and a stamp older than the last
//! accepted one are ignored (never a division by zero, never time running backwards), and a gap
//! longer than `max_gap_s` restarts the estimate rather than averaging across it.

use super::{ControlError, check_positive};
use crate::mechanics::{Pose, Vec3};
use nalgebra::{Rotation3, UnitQuaternion};
use serde::Serialize;

/// Linear velocity of the centre of mass and angular velocity of the payload, both in W.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PayloadTwist {
    /// dr/dt of the centre of mass C (m/s, world).
    pub velocity_m_s: Vec3,
    /// omega with `dR/dt = [omega]x R` (rad/s, world).
    pub angular_velocity_rad_s: Vec3,
}

/// What [`VelocityEstimator::push`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleOutcome {
    /// The first sample (or the first after a reset): no velocity yet.
    First,
    /// Used to update the velocity.
    Accepted,
    /// Same stamp as the last accepted sample: ignored.
    Repeated,
    /// Older than the last accepted sample: ignored.
    OutOfOrder,
    /// More than `max_gap_s` after the last sample: the estimate restarted from this sample.
    GapReset,
    /// The pose held a NaN or infinite number: ignored.
    NonFinite,
}

/// Filtered finite-difference estimator of the payload's twist.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityEstimator {
    time_constant_s: f64,
    max_gap_s: f64,
    last: Option<(u64, Pose)>,
    twist: Option<PayloadTwist>,
}

impl VelocityEstimator {
    /// An estimator with low-pass time constant `time_constant_s` (s; 0 = raw finite
    /// differences) that restarts after gaps longer than `max_gap_s` (s).
    pub fn new(time_constant_s: f64, max_gap_s: f64) -> Result<VelocityEstimator, ControlError> {
        if !(time_constant_s.is_finite() && time_constant_s >= 0.0) {
            return Err(ControlError::Parameter {
                field: "time_constant_s",
                reason: format!("must be finite and not negative, got {time_constant_s}"),
            });
        }
        check_positive("max_gap_s", max_gap_s)?;
        Ok(VelocityEstimator {
            time_constant_s,
            max_gap_s,
            last: None,
            twist: None,
        })
    }

    /// Feeds one pose captured at `time_us` (microseconds on the capture clock).
    pub fn push(&mut self, time_us: u64, pose: &Pose) -> SampleOutcome {
        let finite = pose.position_m.iter().all(|x| x.is_finite())
            && pose.world_from_body.matrix().iter().all(|x| x.is_finite());
        if !finite {
            return SampleOutcome::NonFinite;
        }
        let Some((t_prev, prev)) = self.last else {
            self.last = Some((time_us, *pose));
            return SampleOutcome::First;
        };
        if time_us == t_prev {
            return SampleOutcome::Repeated;
        }
        if time_us < t_prev {
            return SampleOutcome::OutOfOrder;
        }
        let dt = (time_us - t_prev) as f64 * 1e-6;
        self.last = Some((time_us, *pose));
        if dt > self.max_gap_s {
            self.twist = None;
            return SampleOutcome::GapReset;
        }
        let raw = PayloadTwist {
            velocity_m_s: (pose.position_m - prev.position_m) / dt,
            angular_velocity_rad_s: rotation_log(
                &(pose.world_from_body * prev.world_from_body.inverse()),
            ) / dt,
        };
        self.twist = Some(match self.twist {
            None => raw,
            Some(old) => {
                let a = if self.time_constant_s > 0.0 {
                    1.0 - (-dt / self.time_constant_s).exp()
                } else {
                    1.0
                };
                PayloadTwist {
                    velocity_m_s: old.velocity_m_s + a * (raw.velocity_m_s - old.velocity_m_s),
                    angular_velocity_rad_s: old.angular_velocity_rad_s
                        + a * (raw.angular_velocity_rad_s - old.angular_velocity_rad_s),
                }
            }
        });
        SampleOutcome::Accepted
    }

    /// The current estimate; `None` until two samples (after the start or a reset).
    pub fn twist(&self) -> Option<PayloadTwist> {
        self.twist
    }

    /// The estimate, or the payload at rest when there is none yet (the quasi-static default).
    pub fn twist_or_rest(&self) -> PayloadTwist {
        self.twist.unwrap_or_default()
    }

    /// The last accepted sample: its stamp (us) and pose.
    pub fn last_sample(&self) -> Option<(u64, &Pose)> {
        self.last.as_ref().map(|(t, p)| (*t, p))
    }

    /// Forgets every sample.
    pub fn reset(&mut self) {
        self.last = None;
        self.twist = None;
    }
}

/// The rotation vector (axis times angle, rad) of `r`, through the quaternion: exact for the
/// slightly non-orthonormal matrices that come out of measurements, where
/// `Rotation3::scaled_axis` takes `acos` of a trace a rounding error above 3 and returns NaN.
fn rotation_log(r: &Rotation3<f64>) -> Vec3 {
    UnitQuaternion::from_rotation_matrix(r).scaled_axis()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PayloadConfig;
    use crate::mechanics::Payload;

    fn pose_at(t_s: f64) -> Pose {
        // Constant twist: v = (0.2, -0.1, 0.05) m/s, omega = 0.3 rad/s about a tilted axis.
        let axis = Vec3::new(0.1, 0.2, 1.0).normalize();
        Pose {
            position_m: Vec3::new(0.2, -0.1, 0.05) * t_s + Vec3::new(1.0, 0.0, 1.0),
            world_from_body: Rotation3::new(axis * 0.3 * t_s)
                * Rotation3::from_euler_angles(0.1, 0.2, 0.3),
        }
    }

    #[test]
    fn recovers_a_constant_twist() {
        let mut est = VelocityEstimator::new(0.05, 0.25).unwrap();
        assert!(est.twist().is_none());
        for k in 0..50u64 {
            let t_us = k * 10_000;
            let out = est.push(t_us, &pose_at(t_us as f64 * 1e-6));
            assert_eq!(
                out,
                if k == 0 {
                    SampleOutcome::First
                } else {
                    SampleOutcome::Accepted
                }
            );
        }
        let tw = est.twist().unwrap();
        assert!(
            (tw.velocity_m_s - Vec3::new(0.2, -0.1, 0.05)).norm() < 1e-9,
            "{tw:?}"
        );
        let axis = Vec3::new(0.1, 0.2, 1.0).normalize();
        assert!(
            (tw.angular_velocity_rad_s - 0.3 * axis).norm() < 1e-9,
            "{tw:?}"
        );
    }

    #[test]
    fn measured_poses_give_a_finite_twist() {
        // Poses rebuilt from three points have rotation matrices a rounding error away from
        // orthonormal. Between two such poses 1e-13 m apart, `Rotation3::scaled_axis` returns NaN
        // (acos of a number just above 1); the quaternion log stays finite and tiny.
        let payload = Payload::from_config(&PayloadConfig::default());
        let p = [
            Vec3::new(0.1, 0.2, 1.0),
            Vec3::new(1.1, 0.23, 1.05),
            Vec3::new(0.62, 1.07, 0.97),
        ];
        let p2 = [p[0], p[1], p[2] + Vec3::new(0.0, 0.0, 1e-13)];
        let (a, b) = (
            payload.pose_from_attachments(&p).unwrap(),
            payload.pose_from_attachments(&p2).unwrap(),
        );
        let delta = b.world_from_body * a.world_from_body.inverse();
        assert!(
            delta.scaled_axis().x.is_nan(),
            "nalgebra's log no longer fails here"
        );
        let mut est = VelocityEstimator::new(0.05, 0.25).unwrap();
        est.push(0, &a);
        est.push(50_000, &b);
        let tw = est.twist().unwrap();
        assert!(tw.angular_velocity_rad_s.norm() < 1e-10, "{tw:?}");
        assert!(tw.velocity_m_s.norm() < 1e-10, "{tw:?}");
        // A rotation by pi is well defined too.
        let half = Rotation3::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI);
        assert!((rotation_log(&half).norm() - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn repeated_out_of_order_and_bad_samples_are_ignored() {
        let mut est = VelocityEstimator::new(0.0, 0.25).unwrap();
        est.push(0, &pose_at(0.0));
        est.push(10_000, &pose_at(0.01));
        let before = est.twist().unwrap();
        // Same stamp with a wildly different pose: ignored, no division by zero.
        let far = Pose {
            position_m: Vec3::new(100.0, 0.0, 0.0),
            ..pose_at(0.01)
        };
        assert_eq!(est.push(10_000, &far), SampleOutcome::Repeated);
        assert_eq!(est.push(5_000, &far), SampleOutcome::OutOfOrder);
        let nan = Pose {
            position_m: Vec3::new(f64::NAN, 0.0, 0.0),
            ..pose_at(0.02)
        };
        assert_eq!(est.push(20_000, &nan), SampleOutcome::NonFinite);
        assert_eq!(est.twist().unwrap(), before);
        assert_eq!(est.last_sample().unwrap().0, 10_000);
        // Irregular spacing is fine.
        assert_eq!(
            est.push(10_001, &pose_at(0.010001)),
            SampleOutcome::Accepted
        );
        let tw = est.twist().unwrap();
        assert!(
            (tw.velocity_m_s - Vec3::new(0.2, -0.1, 0.05)).norm() < 1e-6,
            "{tw:?}"
        );
    }

    #[test]
    fn a_long_gap_restarts() {
        let mut est = VelocityEstimator::new(0.05, 0.25).unwrap();
        est.push(0, &pose_at(0.0));
        est.push(10_000, &pose_at(0.01));
        assert_eq!(est.push(1_000_000, &pose_at(1.0)), SampleOutcome::GapReset);
        assert!(est.twist().is_none());
        assert_eq!(est.twist_or_rest(), PayloadTwist::default());
        assert_eq!(est.push(1_010_000, &pose_at(1.01)), SampleOutcome::Accepted);
        assert!(est.twist().is_some());
        assert!(VelocityEstimator::new(-1.0, 0.25).is_err());
        assert!(VelocityEstimator::new(0.1, 0.0).is_err());
    }

    #[test]
    fn a_gap_of_exactly_max_gap_s_is_still_differenced() {
        // 500 ms in microseconds is exactly 0.5 s as the estimator computes it.
        let gap_us: u64 = 500_000;
        assert_eq!(gap_us as f64 * 1e-6, 0.5);
        let mut est = VelocityEstimator::new(0.0, 0.5).unwrap();
        est.push(0, &pose_at(0.0));
        assert_eq!(est.push(500_000, &pose_at(0.5)), SampleOutcome::Accepted);
        let v = est.twist().unwrap().velocity_m_s;
        assert!((v - Vec3::new(0.2, -0.1, 0.05)).norm() < 1e-9, "{v:?}");
        // One microsecond more is a gap.
        assert_eq!(
            est.push(1_000_001, &pose_at(1.000001)),
            SampleOutcome::GapReset
        );
    }

    #[test]
    fn reset_forgets_every_sample() {
        let mut est = VelocityEstimator::new(0.05, 0.25).unwrap();
        est.push(0, &pose_at(0.0));
        est.push(10_000, &pose_at(0.01));
        assert!(est.twist().is_some());
        est.reset();
        assert!(est.twist().is_none());
        assert!(est.last_sample().is_none());
        // An earlier time is no longer out of order: the next sample starts afresh.
        assert_eq!(est.push(5_000, &pose_at(0.005)), SampleOutcome::First);
    }

    #[test]
    fn the_filter_smooths_noise() {
        // Alternating +-1 mm noise on a still payload at 100 Hz: raw differences are 0.2 m/s.
        let mut raw = VelocityEstimator::new(0.0, 0.25).unwrap();
        let mut filt = VelocityEstimator::new(0.1, 0.25).unwrap();
        let mut worst = (0.0f64, 0.0f64);
        for k in 0..200u64 {
            let noise = if k % 2 == 0 { 1e-3 } else { -1e-3 };
            let p = Pose {
                position_m: Vec3::new(noise, 0.0, 1.0),
                ..pose_at(0.0)
            };
            raw.push(k * 10_000, &p);
            filt.push(k * 10_000, &p);
            if k > 100 {
                worst.0 = worst.0.max(raw.twist().unwrap().velocity_m_s.norm());
                worst.1 = worst.1.max(filt.twist().unwrap().velocity_m_s.norm());
            }
        }
        assert!(worst.0 > 0.19, "{worst:?}");
        assert!(worst.1 < 0.02, "{worst:?}");
    }
}
