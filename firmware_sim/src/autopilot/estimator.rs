//! The vehicle's onboard estimator: what EKF2 makes of external vision, the IMU, the barometer
//! and the magnetometer (src/modules/ekf2/EKF/aid_sources/external_vision/ev_control.cpp,
//! ev_pos_control.cpp).
//!
//! - Attitude (roll, pitch) and body rates come from the IMU: the truth.
//! - Horizontal position exists only from fused external vision. A vision sample is fused
//!   when `EKF2_EV_CTRL` enables it; fusion starts only on a sample that arrives less than
//!   200 ms (`EV_MAX_INTERVAL`) after the previous one, and every fusion stops once no sample
//!   has arrived for 400 ms. A sample is associated with the truth `EKF2_EV_DELAY` before its
//!   arrival; between samples the estimate moves with the vehicle's own inertial motion (the
//!   truth's displacement since the associated instant), so it carries the vision's noise,
//!   latency and frame. Without vision the position dead-reckons with a growing error
//!   (`estimator.dead_reckoning_bias_m_s2`) and stays valid for `EKF2_NOAID_TOUT`, then is
//!   invalid. Never aided: no local position at all.
//! - Height: from vision when vertical fusion is on and fusing with `EKF2_HGT_REF` vision,
//!   otherwise the barometer's reference (the truth); always valid.
//! - Heading: from vision when yaw fusion is on (the vision's yaw, then held after fusion
//!   stops), otherwise the magnetometer (truth plus `estimator.mag_heading_error_rad`).
//! - The output lags by `estimator.latency_s` and carries white noise of its own.
//! - Global position: the local one projected around the EKF origin, once one is set
//!   (SET_GPS_GLOBAL_ORIGIN, or the lab's origin in a `--vision self` run).

use crate::config::EstimatorConfig;
use crate::noise::normal;
use crate::physics::{RigidBody, wrap_angle};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// PX4 EKF2 `EV_MAX_INTERVAL`: vision samples further apart than this do not start fusion (s).
pub const EV_MAX_INTERVAL_S: f64 = 0.2;
/// Fusion stops after `2 * EV_MAX_INTERVAL` without a sample (s).
pub const EV_TIMEOUT_S: f64 = 2.0 * EV_MAX_INTERVAL_S;
/// How much truth history the estimator keeps for delay association and its own latency (s).
pub const HISTORY_S: f64 = 1.0;

/// Mean Earth radius for the flat-earth projection of the lab (m).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// The `EKF2_EV_CTRL` bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EvCtrl(u8);

impl EvCtrl {
    /// From the parameter value (bits above 3 ignored, negative: none).
    pub fn from_param(v: i32) -> EvCtrl {
        EvCtrl(v.clamp(0, 15) as u8)
    }

    /// Bit 0: horizontal position.
    pub fn horizontal_position(self) -> bool {
        self.0 & 1 != 0
    }

    /// Bit 1: vertical position.
    pub fn vertical_position(self) -> bool {
        self.0 & 2 != 0
    }

    /// Bit 2: 3-D velocity.
    pub fn velocity(self) -> bool {
        self.0 & 4 != 0
    }

    /// Bit 3: yaw.
    pub fn yaw(self) -> bool {
        self.0 & 8 != 0
    }
}

/// One external-vision sample as EKF2 receives it, converted to the world frame (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionSample {
    /// Position of the vehicle in the vision frame (m).
    pub position_m: Vector3<f64>,
    /// Attitude, world from FLU body.
    pub attitude: UnitQuaternion<f64>,
    /// Velocity in the world frame (m/s), when the sample carries one.
    pub velocity_m_s: Option<Vector3<f64>>,
}

/// A geodetic origin of the local frame (EKF origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude above mean sea level of the local frame's z = 0 (m).
    pub alt_m: f64,
}

impl GeoOrigin {
    /// The geodetic position (deg, deg, m AMSL) of a local point (world frame, z up), by a
    /// flat-earth projection (north = y, east = x).
    pub fn geodetic(&self, p_w: &Vector3<f64>) -> (f64, f64, f64) {
        let lat = self.lat_deg + (p_w.y / EARTH_RADIUS_M).to_degrees();
        let lon = self.lon_deg
            + (p_w.x / (EARTH_RADIUS_M * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon, self.alt_m + p_w.z)
    }
}

/// Which vision fusions are running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fusion {
    /// Horizontal position.
    pub horizontal_position: bool,
    /// Vertical position.
    pub vertical_position: bool,
    /// Velocity.
    pub velocity: bool,
    /// Yaw.
    pub yaw: bool,
}

impl Fusion {
    fn any(&self) -> bool {
        self.horizontal_position || self.vertical_position || self.velocity || self.yaw
    }
}

/// The horizontal aiding state.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Aiding {
    /// Never had a horizontal position.
    Unaided,
    /// Fusing vision.
    Fusing,
    /// Lost vision at `since_s`; the error grows along `drift` (unit, horizontal).
    DeadReckoning { since_s: f64, drift: Vector3<f64> },
}

/// What the vehicle knows about itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleEstimate {
    /// Position in the local (vision) frame, z up (m). Horizontal only meaningful while
    /// `local_position_valid`; the height always (vision or barometer).
    pub position_m: Vector3<f64>,
    /// Velocity in the world frame (m/s).
    pub velocity_m_s: Vector3<f64>,
    /// Attitude, world from FLU body, with the estimator's heading.
    pub attitude: UnitQuaternion<f64>,
    /// Body rates, FLU (rad/s).
    pub rates_body_rad_s: Vector3<f64>,
    /// Norm of the specific force the accelerometer measures (m/s^2): about g at rest, 0 in
    /// free fall.
    pub specific_force_m_s2: f64,
    /// A horizontal position exists (fusing, or dead reckoning within `EKF2_NOAID_TOUT`).
    pub local_position_valid: bool,
    /// A global position exists: a local one and an origin.
    pub global_position_valid: bool,
}

impl VehicleEstimate {
    /// Z-Y-X Euler angles (roll, pitch, yaw) (rad).
    pub fn euler(&self) -> (f64, f64, f64) {
        self.attitude.euler_angles()
    }

    /// An estimate at rest at `body` with the given validity (tests, start).
    pub fn at_rest(body: &RigidBody, local_position_valid: bool) -> VehicleEstimate {
        VehicleEstimate {
            position_m: body.position_m,
            velocity_m_s: body.velocity_m_s,
            attitude: body.attitude,
            rates_body_rad_s: body.rates_body_rad_s,
            specific_force_m_s2: skyhook_core::config::GRAVITY_M_S2,
            local_position_valid,
            global_position_valid: false,
        }
    }
}

/// Counters of the vision input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VisionStats {
    /// VISION, VIO or UNKNOWN odometry received.
    pub received: u64,
    /// MOCAP-typed odometry received (not fused by EKF2).
    pub mocap_ignored: u64,
    /// Odometry in a frame PX4 does not take (not LOCAL_NED / LOCAL_FRD).
    pub frame_rejected: u64,
}

/// The estimator's settings of the moment (the parameters in use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorParams {
    /// `EKF2_EV_CTRL`.
    pub ev_ctrl: EvCtrl,
    /// `EKF2_HGT_REF` is vision: the height follows fused vision; otherwise vision height is
    /// an aid to the barometer's reference.
    pub height_from_vision: bool,
    /// `EKF2_EV_DELAY` (s).
    pub ev_delay_s: f64,
    /// `EKF2_NOAID_TOUT` (s).
    pub noaid_timeout_s: f64,
}

/// The onboard estimator of one vehicle.
#[derive(Debug, Clone)]
pub struct Estimator {
    settings: EstimatorConfig,
    history: VecDeque<(f64, RigidBody)>,
    last_vision_s: Option<f64>,
    fusion: Fusion,
    aiding: Aiding,
    position_offset_m: Vector3<f64>,
    yaw_offset_rad: f64,
    origin: Option<GeoOrigin>,
    out: VehicleEstimate,
    stats: VisionStats,
    rng: ChaCha8Rng,
}

impl Estimator {
    /// The estimator of a vehicle at `truth`, with its own noise seeded by `seed`, the EKF
    /// origin `origin` (if already set) and a horizontal position from the start when
    /// `aided_from_start` (a hover start whose vision is already flowing).
    pub fn new(
        settings: &EstimatorConfig,
        truth: &RigidBody,
        origin: Option<GeoOrigin>,
        aided_from_start: bool,
        seed: u64,
    ) -> Estimator {
        let mut est = Estimator {
            settings: settings.clone(),
            history: VecDeque::new(),
            last_vision_s: None,
            fusion: Fusion::default(),
            aiding: if aided_from_start {
                Aiding::Fusing
            } else {
                Aiding::Unaided
            },
            position_offset_m: Vector3::zeros(),
            yaw_offset_rad: settings.mag_heading_error_rad,
            origin,
            out: VehicleEstimate::at_rest(truth, aided_from_start),
            stats: VisionStats::default(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        };
        est.history.push_back((0.0, *truth));
        if aided_from_start {
            // The vision of a hover start has been flowing: every fusion it enables runs.
            est.fusion = Fusion {
                horizontal_position: true,
                vertical_position: true,
                velocity: true,
                yaw: true,
            };
            est.last_vision_s = Some(0.0);
        }
        est
    }

    /// The newest estimate.
    pub fn estimate(&self) -> &VehicleEstimate {
        &self.out
    }

    /// The fusions running.
    pub fn fusion(&self) -> Fusion {
        self.fusion
    }

    /// The EKF origin, if set.
    pub fn origin(&self) -> Option<GeoOrigin> {
        self.origin
    }

    /// Sets (or resets) the EKF origin.
    pub fn set_origin(&mut self, origin: GeoOrigin) {
        self.origin = Some(origin);
        self.out.global_position_valid = self.out.local_position_valid;
    }

    /// Vision input counters.
    pub fn vision_stats(&self) -> VisionStats {
        self.stats
    }

    /// Counts a MOCAP-typed odometry (published by PX4 as vehicle_mocap_odometry, which EKF2
    /// does not fuse).
    pub fn count_mocap(&mut self) {
        self.stats.mocap_ignored += 1;
    }

    /// Counts an odometry in a frame PX4 does not take.
    pub fn count_bad_frame(&mut self) {
        self.stats.frame_rejected += 1;
    }

    /// The truth at `t_s` (the newest sample not after it, else the oldest kept).
    fn truth_at(&self, t_s: f64) -> RigidBody {
        self.history
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_s + 1e-9)
            .or(self.history.front())
            .map(|(_, b)| *b)
            .unwrap_or_else(|| RigidBody::at_rest(Vector3::zeros(), UnitQuaternion::identity()))
    }

    /// A vision sample arrived at `now_s`.
    pub fn on_vision(&mut self, now_s: f64, sample: &VisionSample, params: &EstimatorParams) {
        self.stats.received += 1;
        let starting = self
            .last_vision_s
            .is_some_and(|t| now_s - t < EV_MAX_INTERVAL_S);
        self.last_vision_s = Some(now_s);
        let finite = sample.position_m.iter().all(|v| v.is_finite())
            && sample.attitude.coords.iter().all(|v| v.is_finite());
        let ctrl = params.ev_ctrl;
        let runs = |active: bool, enabled: bool| enabled && finite && (active || starting);
        let f = Fusion {
            horizontal_position: runs(self.fusion.horizontal_position, ctrl.horizontal_position()),
            vertical_position: runs(self.fusion.vertical_position, ctrl.vertical_position()),
            velocity: runs(self.fusion.velocity, ctrl.velocity()) && sample.velocity_m_s.is_some(),
            yaw: runs(self.fusion.yaw, ctrl.yaw()),
        };
        self.stop_lost_fusions(now_s, &f);
        self.fusion = f;
        if !f.any() {
            return;
        }
        let assoc = self.truth_at(now_s - params.ev_delay_s);
        if f.horizontal_position {
            self.aiding = Aiding::Fusing;
            let d = sample.position_m - assoc.position_m;
            self.position_offset_m.x = d.x;
            self.position_offset_m.y = d.y;
        }
        self.position_offset_m.z = if f.vertical_position && params.height_from_vision {
            sample.position_m.z - assoc.position_m.z
        } else {
            0.0
        };
        if f.yaw {
            let (_, _, yaw_meas) = sample.attitude.euler_angles();
            let (_, _, yaw_true) = assoc.attitude.euler_angles();
            self.yaw_offset_rad = wrap_angle(yaw_meas - yaw_true);
        }
    }

    /// Horizontal fusion that was running and is not any more: dead reckoning from `now_s`.
    fn stop_lost_fusions(&mut self, now_s: f64, next: &Fusion) {
        if self.fusion.horizontal_position && !next.horizontal_position {
            let a = self.rng_angle();
            self.aiding = Aiding::DeadReckoning {
                since_s: now_s,
                drift: Vector3::new(a.cos(), a.sin(), 0.0),
            };
        }
        if !next.vertical_position {
            self.position_offset_m.z = 0.0;
        }
    }

    fn rng_angle(&mut self) -> f64 {
        use rand::RngExt;
        self.rng.random::<f64>() * std::f64::consts::TAU
    }

    /// One estimator step at `now_s` with the vehicle's true state `truth`.
    pub fn update(&mut self, now_s: f64, truth: &RigidBody, params: &EstimatorParams) {
        self.history.push_back((now_s, *truth));
        while self
            .history
            .front()
            .is_some_and(|(t, _)| now_s - t > HISTORY_S)
        {
            self.history.pop_front();
        }
        let timed_out = self.last_vision_s.is_none_or(|t| now_s - t > EV_TIMEOUT_S);
        let mut next = self.fusion;
        if timed_out {
            next = Fusion::default();
        }
        let ctrl = params.ev_ctrl;
        next.horizontal_position &= ctrl.horizontal_position();
        next.vertical_position &= ctrl.vertical_position();
        next.velocity &= ctrl.velocity();
        next.yaw &= ctrl.yaw();
        self.stop_lost_fusions(now_s, &next);
        self.fusion = next;
        self.out = self.output(now_s, params);
    }

    fn output(&mut self, now_s: f64, params: &EstimatorParams) -> VehicleEstimate {
        let lagged = self.truth_at(now_s - self.settings.latency_s);
        let before = self.truth_at(now_s - self.settings.latency_s - 0.01);
        let (valid, drift_m, drift_m_s) = match self.aiding {
            Aiding::Unaided => (false, Vector3::zeros(), Vector3::zeros()),
            Aiding::Fusing => (true, Vector3::zeros(), Vector3::zeros()),
            Aiding::DeadReckoning { since_s, drift } => {
                let t = now_s - since_s;
                let b = self.settings.dead_reckoning_bias_m_s2;
                (
                    t < params.noaid_timeout_s,
                    drift * (0.5 * b * t * t),
                    drift * (b * t),
                )
            }
        };
        let s = &self.settings;
        let (sp, sv, sy) = (s.noise_position_m, s.noise_velocity_m_s, s.noise_yaw_rad);
        let noise3 = |rng: &mut ChaCha8Rng, sigma: f64| {
            if sigma > 0.0 {
                Vector3::new(normal(rng), normal(rng), normal(rng)) * sigma
            } else {
                Vector3::zeros()
            }
        };
        let pn = noise3(&mut self.rng, sp);
        let vn = noise3(&mut self.rng, sv);
        let yn = if sy > 0.0 {
            normal(&mut self.rng) * sy
        } else {
            0.0
        };
        let mut position = lagged.position_m + self.position_offset_m + drift_m + pn;
        if !valid {
            // No horizontal position: keep the last one reported; the height is the barometer.
            position.x = self.out.position_m.x;
            position.y = self.out.position_m.y;
        }
        let (roll, pitch, yaw) = lagged.attitude.euler_angles();
        let yaw_est = wrap_angle(yaw + self.yaw_offset_rad + yn);
        let dv = (lagged.velocity_m_s - before.velocity_m_s) / 0.01;
        let specific_force =
            (dv + Vector3::new(0.0, 0.0, skyhook_core::config::GRAVITY_M_S2)).norm();
        VehicleEstimate {
            position_m: position,
            velocity_m_s: lagged.velocity_m_s + drift_m_s + vn,
            attitude: UnitQuaternion::from_euler_angles(roll, pitch, yaw_est),
            rates_body_rad_s: lagged.rates_body_rad_s,
            specific_force_m_s2: specific_force,
            local_position_valid: valid,
            global_position_valid: valid && self.origin.is_some(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body_at(x: f64, yaw: f64) -> RigidBody {
        RigidBody::at_rest(
            Vector3::new(x, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        )
    }

    fn params(ctrl: i32) -> EstimatorParams {
        EstimatorParams {
            ev_ctrl: EvCtrl::from_param(ctrl),
            height_from_vision: true,
            ev_delay_s: 0.0,
            noaid_timeout_s: 5.0,
        }
    }

    fn sample(b: &RigidBody) -> VisionSample {
        VisionSample {
            position_m: b.position_m,
            attitude: b.attitude,
            velocity_m_s: Some(b.velocity_m_s),
        }
    }

    #[test]
    fn fusion_needs_two_samples_within_200_ms_and_stops_after_400_ms() {
        let b = body_at(1.0, 0.3);
        let mut e = Estimator::new(&EstimatorConfig::default(), &b, None, false, 1);
        let p = params(15);
        e.update(0.0, &b, &p);
        assert!(!e.estimate().local_position_valid);
        // One sample, then one 250 ms later: no start.
        e.on_vision(0.0, &sample(&b), &p);
        e.on_vision(0.25, &sample(&b), &p);
        e.update(0.25, &b, &p);
        assert!(!e.estimate().local_position_valid);
        // 150 ms later: fusing.
        e.on_vision(0.4, &sample(&b), &p);
        e.update(0.4, &b, &p);
        assert!(e.estimate().local_position_valid);
        assert!(e.fusion().horizontal_position && e.fusion().yaw);
        // 399 ms of silence: still fusing; 401 ms: dead reckoning (still valid), no fusion.
        e.update(0.799, &b, &p);
        assert!(e.fusion().horizontal_position);
        e.update(0.801, &b, &p);
        assert!(!e.fusion().any());
        assert!(e.estimate().local_position_valid, "dead reckoning");
        e.update(0.801 + 5.01, &b, &p);
        assert!(!e.estimate().local_position_valid, "EKF2_NOAID_TOUT");
    }

    #[test]
    fn ev_ctrl_gates_each_fusion_and_the_estimate_takes_the_vision_frame() {
        let b = body_at(2.0, 0.0);
        let mut e = Estimator::new(&EstimatorConfig::default(), &b, None, false, 1);
        // Vision 0.5 m off in x, 0.1 rad off in yaw: the estimate is in the vision's frame.
        let mut shifted = sample(&b);
        shifted.position_m.x += 0.5;
        shifted.attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1);
        let none = params(0);
        e.on_vision(0.0, &shifted, &none);
        e.on_vision(0.02, &shifted, &none);
        e.update(0.02, &b, &none);
        assert!(
            !e.estimate().local_position_valid,
            "EKF2_EV_CTRL = 0 fuses nothing"
        );
        let hpos = params(1);
        e.on_vision(0.04, &shifted, &hpos);
        e.update(0.04, &b, &hpos);
        let est = *e.estimate();
        assert!(est.local_position_valid);
        assert!((est.position_m.x - 2.5).abs() < 1e-9);
        assert!(
            (est.euler().2).abs() < 1e-9,
            "no yaw fusion: magnetometer heading"
        );
        let all = params(15);
        e.on_vision(0.06, &shifted, &all);
        e.update(0.06, &b, &all);
        assert!((e.estimate().euler().2 - 0.1).abs() < 1e-9);
        // The vehicle moves 0.3 m: the estimate follows by inertial propagation.
        let moved = body_at(2.3, 0.0);
        e.update(0.07, &moved, &all);
        assert!((e.estimate().position_m.x - 2.8).abs() < 1e-9);
    }

    #[test]
    fn the_global_position_needs_an_origin() {
        let b = body_at(0.0, 0.0);
        let mut e = Estimator::new(&EstimatorConfig::default(), &b, None, true, 1);
        let p = params(15);
        e.update(0.01, &b, &p);
        assert!(e.estimate().local_position_valid && !e.estimate().global_position_valid);
        let o = GeoOrigin {
            lat_deg: 40.0,
            lon_deg: -75.0,
            alt_m: 20.0,
        };
        e.set_origin(o);
        e.update(0.02, &b, &p);
        assert!(e.estimate().global_position_valid);
        let (lat, lon, alt) = o.geodetic(&Vector3::new(0.0, 111.2, 1.0));
        assert!((lat - 40.001).abs() < 1e-5 && lon == -75.0 && alt == 21.0);
    }
}
