//! Normalized thrust <-> force, per vehicle (DESIGN Sect. 9): PX4 passes SET_ATTITUDE_TARGET's
//! normalized thrust through unscaled to its motors, so the force it produces is the vehicle's
//! own curve, and its hover thrust (PX4's `MPC_THR_HOVER`) differs from vehicle to vehicle.
//!
//! # The curve
//! PX4 models a motor's relative thrust as `rel = fac x^2 + (1 - fac) x` in the motor command x
//! (`THR_MDL_FAC`, src/lib/mixer_module/functions/FunctionMotors.hpp, `updateValues`, which
//! inverts it). When `THR_MDL_FAC` matches the motors the normalized thrust is linear in force;
//! when it does not (the default 0 on quadratic propellers) the force is the same family in the
//! normalized thrust t: [`ThrustCurve`] is `F(t) = F_full (fac t^2 + (1 - fac) t)` with
//! `fac` in [0, 1]. `fac = 0`, `F_full = vehicle.f_max_n` is the paper's linear input map
//! (eq. 16), the special case the ground station assumed before.
//!
//! # Calibration in hover
//! [`HoverThrustEstimator`] learns the curve from the slack-cable hover, where the position
//! loop's integrator settles on whatever thrust holds the vehicle up: over a window of samples
//! the vertical impulse balances exactly,
//!
//! ```text
//! m (v_z(end) - v_z(start)) = sum_k (F(t_k) b3z_k + Fc_z,k - m g0) dt_k
//! ```
//!
//! (b3z: the vertical component of the body thrust axis, Fc_z: the cable's vertical force, 0
//! when slack). `F(t) = a t^2 + b t` is linear in (a, b), so each settled window is one linear
//! equation `a S2 + b S1 = J`. With windows at one operating point only the scale is
//! observable and `fac` stays the prior; with windows at two force levels (say the slack hover
//! and the hover holding part of the payload, with the statics' cable force) both are fitted.
//! No differentiation: measurement noise in v_z enters only through the window's two ends.
//!
//! [`ThrustMap`] is what the setpoint uses: `Uncalibrated` (the nominal curve, explicitly not
//! measured) or `Calibrated` (from hover). Pure math: the caller passes times and states.

use super::{ControlError, check_positive};
use crate::config::{GRAVITY_M_S2, VehicleConfig};
use serde::Serialize;

/// The force of normalized thrust: `F(t) = full_thrust_n (factor t^2 + (1 - factor) t)` for
/// `t` in [0, 1] (PX4's `THR_MDL_FAC` shape, see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThrustCurve {
    /// Curvature in [0, 1]: 0 linear, 1 quadratic (dimensionless).
    pub factor: f64,
    /// Force at normalized thrust 1 (N).
    pub full_thrust_n: f64,
}

impl ThrustCurve {
    /// A curve; `factor` in [0, 1], `full_thrust_n` positive.
    pub fn new(factor: f64, full_thrust_n: f64) -> Result<ThrustCurve, ControlError> {
        if !(factor.is_finite() && (0.0..=1.0).contains(&factor)) {
            return Err(ControlError::Parameter {
                field: "thrust_curve.factor",
                reason: format!("must be within [0, 1], got {factor}"),
            });
        }
        check_positive("thrust_curve.full_thrust_n", full_thrust_n)?;
        Ok(ThrustCurve {
            factor,
            full_thrust_n,
        })
    }

    /// The linear map `F = t f_max` (the paper's eq. 16).
    pub fn linear(f_max_n: f64) -> Result<ThrustCurve, ControlError> {
        ThrustCurve::new(0.0, f_max_n)
    }

    /// The curve of shape `factor` that produces `force_n` (N) at normalized thrust
    /// `thrust_normalized` in (0, 1]: e.g. the weight at PX4's `MPC_THR_HOVER`.
    pub fn through(
        factor: f64,
        thrust_normalized: f64,
        force_n: f64,
    ) -> Result<ThrustCurve, ControlError> {
        if !(thrust_normalized.is_finite() && thrust_normalized > 0.0 && thrust_normalized <= 1.0) {
            return Err(ControlError::Parameter {
                field: "thrust_normalized",
                reason: format!("must be within (0, 1], got {thrust_normalized}"),
            });
        }
        check_positive("force_n", force_n)?;
        let shape =
            factor * thrust_normalized * thrust_normalized + (1.0 - factor) * thrust_normalized;
        ThrustCurve::new(factor, force_n / shape)
    }

    /// The force (N) of normalized thrust `t` (clamped to [0, 1]).
    pub fn force_n(&self, thrust_normalized: f64) -> f64 {
        let t = thrust_normalized.clamp(0.0, 1.0);
        self.full_thrust_n * (self.factor * t * t + (1.0 - self.factor) * t)
    }

    /// The normalized thrust in [0, 1] that produces `force_n` (N): the inverse of
    /// [`ThrustCurve::force_n`], clamped (0 for NaN).
    pub fn normalized(&self, force_n: f64) -> f64 {
        if force_n.is_nan() {
            return 0.0;
        }
        let rel = (force_n / self.full_thrust_n).clamp(0.0, 1.0);
        let (a, b) = (self.factor, 1.0 - self.factor);
        if a <= 1e-12 {
            return rel;
        }
        // a t^2 + b t - rel = 0, the positive root, written without cancellation.
        let t = 2.0 * rel / (b + (b * b + 4.0 * a * rel).sqrt());
        t.clamp(0.0, 1.0)
    }
}

/// The curve factor the station sees (force against the normalized thrust it sends) for
/// motors of curve factor `motor_factor` behind PX4's compensation `THR_MDL_FAC` =
/// `model_factor` (both dimensionless, [0, 1]; clamped).
///
/// PX4 turns the normalized thrust t into the motor command u with
/// `model_factor u^2 + (1 - model_factor) u = t` and the motors give
/// `F ~ motor_factor u^2 + (1 - motor_factor) u`: exactly [`ThrustCurve`]'s family when
/// `model_factor` is 0 (factor `motor_factor`) or equals `motor_factor` (linear, 0). Between,
/// the composition is not in the family; the factor returned is the one that agrees with it at
/// t = 1/2 (both curves already agree at 0 and 1), clamped to [0, 1] (an over-compensation,
/// `model_factor > motor_factor`, makes the curve concave, outside PX4's family: linear is
/// the nearest member).
pub fn seen_curve_factor(motor_factor: f64, model_factor: f64) -> f64 {
    let k = if motor_factor.is_finite() {
        motor_factor.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let c = if model_factor.is_finite() {
        model_factor.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let half = 0.5;
    let u = ThrustCurve {
        factor: c,
        full_thrust_n: 1.0,
    }
    .normalized(half);
    let g = k * u * u + (1.0 - k) * u;
    // The family's r t^2 + (1 - r) t = g at t = 1/2: r = (g - t) / (t^2 - t).
    ((g - half) / (half * half - half)).clamp(0.0, 1.0)
}

/// The normalized thrust <-> force map a setpoint uses. See the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "state")]
pub enum ThrustMap {
    /// Not measured on this vehicle: the nominal curve (the configured model, or PX4's
    /// `MPC_THR_HOVER`), good enough to take off and hover with the integrator's help, not to
    /// carry a payload on.
    Uncalibrated {
        /// The assumed curve.
        nominal: ThrustCurve,
    },
    /// Learned in hover by [`HoverThrustEstimator`].
    Calibrated {
        /// The fitted curve.
        curve: ThrustCurve,
        /// Normalized thrust that holds the vehicle's own weight (PX4's `MPC_THR_HOVER`).
        hover_thrust: f64,
        /// Settled windows the fit used.
        windows: usize,
    },
}

impl ThrustMap {
    /// The uncalibrated map of the configured vehicle model: linear, `f_max_n` at full thrust,
    /// so the hover thrust is `m g0 / f_max`.
    pub fn nominal(vehicle: &VehicleConfig) -> ThrustMap {
        ThrustMap::Uncalibrated {
            nominal: ThrustCurve {
                factor: 0.0,
                full_thrust_n: vehicle.f_max_n,
            },
        }
    }

    /// The uncalibrated map of a vehicle reporting `MPC_THR_HOVER` = `hover_thrust`, for a
    /// curve shape `factor` and vehicle mass `mass_kg` (kg).
    pub fn from_hover_parameter(
        hover_thrust: f64,
        factor: f64,
        mass_kg: f64,
    ) -> Result<ThrustMap, ControlError> {
        check_positive("mass_kg", mass_kg)?;
        Ok(ThrustMap::Uncalibrated {
            nominal: ThrustCurve::through(factor, hover_thrust, mass_kg * GRAVITY_M_S2)?,
        })
    }

    /// The curve in use.
    pub fn curve(&self) -> &ThrustCurve {
        match self {
            ThrustMap::Uncalibrated { nominal } => nominal,
            ThrustMap::Calibrated { curve, .. } => curve,
        }
    }

    /// True when measured on this vehicle.
    pub fn is_calibrated(&self) -> bool {
        matches!(self, ThrustMap::Calibrated { .. })
    }

    /// The normalized thrust in [0, 1] for `force_n` (N).
    pub fn normalized(&self, force_n: f64) -> f64 {
        self.curve().normalized(force_n)
    }

    /// The force (N) of normalized thrust `t`.
    pub fn force_n(&self, thrust_normalized: f64) -> f64 {
        self.curve().force_n(thrust_normalized)
    }
}

/// Settings of the hover calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoverCalibration {
    /// Vehicle mass (kg).
    pub mass_kg: f64,
    /// The curve shape assumed while only one operating point is known (dimensionless, [0, 1]).
    pub prior_factor: f64,
    /// Length of one window (s).
    pub window_s: f64,
    /// A window counts only if the vertical speed stayed below this throughout (m/s).
    pub settled_speed_m_s: f64,
    /// Settled windows needed before the estimate is offered ...
    pub min_windows: usize,
    /// ... and the last `min_windows` one-window estimates of the hover thrust must agree
    /// within this relative spread (dimensionless).
    pub agreement: f64,
    /// Two windows are different operating points when their mean forces differ by more than
    /// this share (dimensionless); only then is the curve's shape fitted.
    pub distinct_force: f64,
}

impl HoverCalibration {
    /// Defaults for a vehicle of `mass_kg` (kg) and curve prior `prior_factor`: 1 s windows,
    /// 0.1 m/s settled, 3 windows agreeing within 0.5 %, operating points 10 % apart.
    pub fn new(mass_kg: f64, prior_factor: f64) -> HoverCalibration {
        HoverCalibration {
            mass_kg,
            prior_factor,
            window_s: 1.0,
            settled_speed_m_s: 0.1,
            min_windows: 3,
            agreement: 0.005,
            distinct_force: 0.1,
        }
    }

    fn check(&self) -> Result<(), ControlError> {
        check_positive("mass_kg", self.mass_kg)?;
        ThrustCurve::new(self.prior_factor, 1.0)?;
        check_positive("window_s", self.window_s)?;
        check_positive("settled_speed_m_s", self.settled_speed_m_s)?;
        check_positive("agreement", self.agreement)?;
        check_positive("distinct_force", self.distinct_force)?;
        if self.min_windows == 0 {
            return Err(ControlError::Parameter {
                field: "min_windows",
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// One sample of the vehicle in hover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverSample {
    /// Time (s, caller's clock).
    pub t_s: f64,
    /// Normalized thrust commanded from this sample to the next (0..1).
    pub thrust_normalized: f64,
    /// Vertical component of the commanded body thrust axis, `b3 . e3` (dimensionless).
    pub thrust_axis_z: f64,
    /// Measured vertical velocity (m/s, W, z up).
    pub velocity_z_m_s: f64,
    /// The cable's vertical force on the vehicle (N, W; 0 when slack, negative when it pulls
    /// down).
    pub cable_force_z_n: f64,
}

/// One window's impulse balance `a S2 + b S1 = J`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Window {
    s1: f64,
    s2: f64,
    j: f64,
    duration_s: f64,
}

impl Window {
    /// The mean force the window's thrust produced (N).
    fn mean_force_n(&self) -> f64 {
        self.j / self.duration_s
    }
}

/// Learns a vehicle's [`ThrustMap`] in hover. See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct HoverThrustEstimator {
    settings: HoverCalibration,
    start: Option<HoverSample>,
    last: Option<HoverSample>,
    open: Window,
    settled: bool,
    windows: Vec<Window>,
}

/// Windows kept (the newest): older ones describe a vehicle whose battery was fuller.
pub const MAX_WINDOWS: usize = 32;

impl HoverThrustEstimator {
    /// An estimator with no windows.
    pub fn new(settings: HoverCalibration) -> Result<HoverThrustEstimator, ControlError> {
        settings.check()?;
        Ok(HoverThrustEstimator {
            settings,
            start: None,
            last: None,
            open: Window {
                s1: 0.0,
                s2: 0.0,
                j: 0.0,
                duration_s: 0.0,
            },
            settled: true,
            windows: Vec::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &HoverCalibration {
        &self.settings
    }

    /// Settled windows collected.
    pub fn windows(&self) -> usize {
        self.windows.len()
    }

    /// Forgets the open window (e.g. the vehicle touched the floor or the cable tightened
    /// unexpectedly); closed windows are kept.
    pub fn interrupt(&mut self) {
        self.start = None;
        self.last = None;
        self.settled = true;
        self.open = Window {
            s1: 0.0,
            s2: 0.0,
            j: 0.0,
            duration_s: 0.0,
        };
    }

    /// Takes in a sample (times must increase; a non-finite or out-of-order sample interrupts
    /// the open window). Feed it only while the vehicle is airborne and its cable's force is
    /// known (slack, or from the statics).
    pub fn add(&mut self, sample: HoverSample) {
        let finite = [
            sample.t_s,
            sample.thrust_normalized,
            sample.thrust_axis_z,
            sample.velocity_z_m_s,
            sample.cable_force_z_n,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !finite || self.last.is_some_and(|l| sample.t_s <= l.t_s) {
            self.interrupt();
            return;
        }
        let Some(prev) = self.last.replace(sample) else {
            self.start = Some(sample);
            self.settled = sample.velocity_z_m_s.abs() <= self.settings.settled_speed_m_s;
            return;
        };
        let dt = sample.t_s - prev.t_s;
        let t = prev.thrust_normalized.clamp(0.0, 1.0);
        let m = self.settings.mass_kg;
        self.open.s1 += t * prev.thrust_axis_z * dt;
        self.open.s2 += t * t * prev.thrust_axis_z * dt;
        self.open.j += (m * GRAVITY_M_S2 - prev.cable_force_z_n) * dt;
        self.open.duration_s += dt;
        self.settled &= sample.velocity_z_m_s.abs() <= self.settings.settled_speed_m_s;
        if self.open.duration_s >= self.settings.window_s {
            self.close_window(sample);
        }
    }

    fn close_window(&mut self, end: HoverSample) {
        let start = self.start.expect("a window has a start");
        let mut w = self.open;
        w.j += self.settings.mass_kg * (end.velocity_z_m_s - start.velocity_z_m_s);
        if self.settled && w.s1 > 0.0 {
            if self.windows.len() == MAX_WINDOWS {
                self.windows.remove(0);
            }
            self.windows.push(w);
        }
        self.start = Some(end);
        self.settled = end.velocity_z_m_s.abs() <= self.settings.settled_speed_m_s;
        self.open = Window {
            s1: 0.0,
            s2: 0.0,
            j: 0.0,
            duration_s: 0.0,
        };
    }

    /// The curve through the windows with the prior shape: least squares of the scale F in
    /// `F (fac S2 + (1 - fac) S1) = J`.
    fn scale_fit(&self, windows: &[Window]) -> Option<ThrustCurve> {
        let fac = self.settings.prior_factor;
        let (mut num, mut den) = (0.0, 0.0);
        for w in windows {
            let u = fac * w.s2 + (1.0 - fac) * w.s1;
            num += u * w.j;
            den += u * u;
        }
        (den > 0.0)
            .then(|| ThrustCurve::new(fac, num / den).ok())
            .flatten()
    }

    /// The curve's scale and shape, when the windows span two operating points: least squares
    /// of (a, b) in `a S2 + b S1 = J`, `fac = a / (a + b)`.
    fn shape_fit(&self) -> Option<ThrustCurve> {
        let forces: Vec<f64> = self.windows.iter().map(Window::mean_force_n).collect();
        let lo = forces.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = forces.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !(lo > 0.0 && (hi - lo) / lo > self.settings.distinct_force) {
            return None;
        }
        let (mut s22, mut s21, mut s11, mut r2, mut r1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for w in &self.windows {
            s22 += w.s2 * w.s2;
            s21 += w.s2 * w.s1;
            s11 += w.s1 * w.s1;
            r2 += w.s2 * w.j;
            r1 += w.s1 * w.j;
        }
        let det = s22 * s11 - s21 * s21;
        if det.abs() <= 1e-12 * s22 * s11 {
            return None;
        }
        let a = (r2 * s11 - r1 * s21) / det;
        let b = (s22 * r1 - s21 * r2) / det;
        let full = a + b;
        // Outside [0, 1] the data disagree with PX4's curve family: keep the prior shape.
        ThrustCurve::new(a / full, full).ok()
    }

    /// The calibrated map once the last `min_windows` settled windows agree; `None` before.
    /// The vehicle's hover thrust is where the curve gives `m g0`.
    pub fn estimate(&self) -> Option<ThrustMap> {
        let n = self.settings.min_windows;
        if self.windows.len() < n {
            return None;
        }
        let recent = &self.windows[self.windows.len() - n..];
        let weight = self.settings.mass_kg * GRAVITY_M_S2;
        // One-window hover thrusts with the prior shape; they must agree (a settled integrator).
        let hovers: Vec<f64> = recent
            .iter()
            .filter_map(|w| self.scale_fit(std::slice::from_ref(w)))
            .map(|c| c.normalized(weight))
            .collect();
        let lo = hovers.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = hovers.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if hovers.len() < n || lo.is_nan() || lo <= 0.0 || (hi - lo) / lo > self.settings.agreement
        {
            return None;
        }
        let curve = self.shape_fit().or_else(|| self.scale_fit(&self.windows))?;
        Some(ThrustMap::Calibrated {
            curve,
            hover_thrust: curve.normalized(weight),
            windows: self.windows.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn the_curve_inverts_and_the_linear_case_is_f_over_f_max() {
        let c = ThrustCurve::new(0.6, 14.0).unwrap();
        for k in 0..=100 {
            let t = k as f64 / 100.0;
            assert!((c.normalized(c.force_n(t)) - t).abs() < 1e-12, "{t}");
        }
        assert_eq!(c.normalized(-1.0), 0.0);
        assert_eq!(c.normalized(100.0), 1.0);
        assert_eq!(c.normalized(f64::NAN), 0.0);
        let lin = ThrustMap::nominal(&Config::default().vehicle);
        assert!(!lin.is_calibrated());
        assert!((lin.normalized(4.9) - 0.49).abs() < 1e-15);
        let hover = ThrustCurve::through(0.3, 0.42, 4.9).unwrap();
        assert!((hover.force_n(0.42) - 4.9).abs() < 1e-12);
        assert!(ThrustCurve::new(1.2, 10.0).is_err());
        assert!(ThrustCurve::new(0.5, 0.0).is_err());
        // The operating point must be in (0, 1]; the error names it (not the curve it would
        // give: 0 and -0.5 would also make a non-positive full thrust).
        for t in [0.0, -0.5, 1.5, f64::NAN, f64::INFINITY] {
            match ThrustCurve::through(0.5, t, 4.9) {
                Err(ControlError::Parameter { field, .. }) => {
                    assert_eq!(field, "thrust_normalized", "t = {t}")
                }
                other => panic!("t = {t}: {other:?}"),
            }
        }
        let full = ThrustCurve::through(0.5, 1.0, 4.9).unwrap();
        assert_eq!(full.full_thrust_n, 4.9);
        assert!(ThrustMap::from_hover_parameter(0.5, 0.0, -1.0).is_err());
    }

    #[test]
    fn a_map_is_its_curve_both_ways_and_knows_whether_it_was_measured() {
        // MPC_THR_HOVER = 0.4 on a 0.5 kg vehicle: the nominal curve gives m g0 at 0.4.
        let weight = WEIGHT_N;
        let map = ThrustMap::from_hover_parameter(0.4, 0.3, MASS_KG).unwrap();
        assert!(!map.is_calibrated());
        assert!((map.force_n(0.4) - weight).abs() < 1e-12, "{map:?}");
        assert!((map.normalized(weight) - 0.4).abs() < 1e-12);
        assert_eq!(map.curve().factor, 0.3);
        let curve = ThrustCurve::new(0.6, 9.0).unwrap();
        let measured = ThrustMap::Calibrated {
            curve,
            hover_thrust: curve.normalized(weight),
            windows: 3,
        };
        assert!(measured.is_calibrated());
        assert_eq!(measured.curve(), &curve);
        for t in [0.0, 0.25, 0.7, 1.0] {
            assert_eq!(measured.force_n(t), curve.force_n(t), "{t}");
            assert_eq!(map.force_n(t), map.curve().force_n(t), "{t}");
        }
    }

    #[test]
    fn the_seen_curve_is_the_motors_behind_px4s_compensation() {
        // No compensation: the motors' own curve; full compensation: linear.
        for k in [0.0, 0.3, 0.7, 1.0] {
            assert!((seen_curve_factor(k, 0.0) - k).abs() < 1e-12, "{k}");
            assert!(seen_curve_factor(k, k).abs() < 1e-12, "{k}");
        }
        // Part compensation: in between, and the composition agrees at t = 1/2.
        let (k, c) = (0.6, 0.3);
        let r = seen_curve_factor(k, c);
        assert!(r > 0.0 && r < k, "{r}");
        let u = ThrustCurve::new(c, 1.0).unwrap().normalized(0.5);
        let composed = k * u * u + (1.0 - k) * u;
        assert!((ThrustCurve::new(r, 1.0).unwrap().force_n(0.5) - composed).abs() < 1e-12);
        // Over-compensation is concave: the nearest of the family is linear.
        assert_eq!(seen_curve_factor(0.2, 0.6), 0.0);
        // Out of range or not finite: clamped.
        assert!((seen_curve_factor(1.5, -1.0) - 1.0).abs() < 1e-12);
        assert_eq!(seen_curve_factor(f64::NAN, f64::NAN), 0.0);
    }

    /// A vehicle with its own (true) curve, hovering on a PI loop on vertical velocity and
    /// position that commands thrust through the map it believes: the integrator settles where
    /// the true curve holds the weight plus the cable's pull.
    struct Hover {
        truth: ThrustCurve,
        mass_kg: f64,
        z: f64,
        v: f64,
        integral: f64,
        t_s: f64,
    }

    impl Hover {
        fn new(truth: ThrustCurve, mass_kg: f64) -> Hover {
            Hover {
                truth,
                mass_kg,
                z: 1.0,
                v: 0.0,
                integral: 0.0,
                t_s: 0.0,
            }
        }

        /// Flies `seconds` at 50 Hz with the cable pulling down `cable_n` (N), feeding `est`.
        fn fly(
            &mut self,
            believed: &ThrustMap,
            cable_n: f64,
            seconds: f64,
            est: &mut HoverThrustEstimator,
            noise: &mut impl FnMut() -> f64,
        ) {
            let dt = 0.02;
            let tilt_z = (0.05f64).cos();
            for _ in 0..(seconds / dt) as usize {
                let e = 1.0 - self.z;
                self.integral += 2.0 * e * dt;
                let force = (self.mass_kg * GRAVITY_M_S2 + cable_n) / tilt_z + 3.0 * e
                    - 2.5 * self.v
                    + self.integral;
                let t = believed.normalized(force);
                est.add(HoverSample {
                    t_s: self.t_s,
                    thrust_normalized: t,
                    thrust_axis_z: tilt_z,
                    velocity_z_m_s: self.v + noise(),
                    cable_force_z_n: -cable_n,
                });
                // The truth at 1 kHz over the step.
                for _ in 0..20 {
                    let a =
                        (self.truth.force_n(t) * tilt_z - cable_n) / self.mass_kg - GRAVITY_M_S2;
                    self.v += a * 0.001;
                    self.z += self.v * 0.001;
                }
                self.t_s += dt;
            }
        }
    }

    /// Velocity measurement noise: uniform, 1 cm/s standard deviation.
    fn noise() -> impl FnMut() -> f64 {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let half_width = 0.01 * 3f64.sqrt();
        move || rng.random_range(-half_width..half_width)
    }

    #[test]
    fn the_hover_estimate_converges_on_a_non_linear_curve_and_commands_the_right_force() {
        let vehicle = Config::default().vehicle;
        // The vehicle's own curve: quadratic-ish, hover thrust far from m g / f_max = 0.49.
        let truth = ThrustCurve::new(0.45, 8.2).unwrap();
        let mut est =
            HoverThrustEstimator::new(HoverCalibration::new(vehicle.mass_kg, 0.45)).unwrap();
        let believed = ThrustMap::nominal(&vehicle);
        let mut hover = Hover::new(truth, vehicle.mass_kg);
        let mut n = noise();
        hover.fly(&believed, 0.0, 4.0, &mut est, &mut n);
        // The first windows include the climb to the settled hover: not yet agreeing, or
        // already right; after 10 s the estimate must be offered.
        hover.fly(&believed, 0.0, 6.0, &mut est, &mut n);
        let map = est.estimate().expect("converged");
        let ThrustMap::Calibrated { hover_thrust, .. } = map else {
            panic!("{map:?}")
        };
        let true_hover = truth.normalized(vehicle.mass_kg * GRAVITY_M_S2);
        assert!(
            (hover_thrust - true_hover).abs() < 0.002,
            "{hover_thrust} vs {true_hover}"
        );
        // Through the learned map, commanded forces come out right within 1 % over the range
        // a carrying vehicle uses.
        for f in [3.0, 4.9, 6.0, 7.0] {
            let got = truth.force_n(map.normalized(f));
            assert!(
                (got - f).abs() < 0.01 * f,
                "{f} N commanded, {got} N produced"
            );
        }
        // The nominal linear map is off by far more on this vehicle.
        let wrong = truth.force_n(believed.normalized(4.9));
        assert!((wrong - 4.9).abs() > 0.1 * 4.9, "{wrong}");
    }

    #[test]
    fn two_operating_points_fit_the_shape_when_the_prior_is_wrong() {
        let vehicle = Config::default().vehicle;
        let truth = ThrustCurve::new(0.7, 9.0).unwrap();
        // The prior says linear: one operating point would get only the scale right.
        let mut est =
            HoverThrustEstimator::new(HoverCalibration::new(vehicle.mass_kg, 0.0)).unwrap();
        let mut hover = Hover::new(truth, vehicle.mass_kg);
        let mut n = noise();
        let believed = ThrustMap::nominal(&vehicle);
        hover.fly(&believed, 0.0, 12.0, &mut est, &mut n);
        let one_point = est.estimate().expect("converged at one point");
        assert_eq!(one_point.curve().factor, 0.0);
        let err_one = (truth.force_n(one_point.normalized(7.0)) - 7.0).abs() / 7.0;
        // Holding part of the payload (1.2 N down through the cable): a second force level.
        est.interrupt();
        hover.fly(&one_point, 1.2, 12.0, &mut est, &mut n);
        let map = est.estimate().expect("converged at two points");
        assert!((map.curve().factor - 0.7).abs() < 0.03, "{:?}", map.curve());
        for f in [4.0, 4.9, 6.1, 7.0] {
            let got = truth.force_n(map.normalized(f));
            assert!(
                (got - f).abs() < 0.01 * f,
                "{f} N commanded, {got} N produced"
            );
        }
        assert!(
            err_one > 0.02,
            "the one-point fit should have been off: {err_one}"
        );
    }

    /// Feeds `est` a vehicle holding still every 0.25 s (exact in binary, so windows close
    /// on a known sample) from `from_s` (inclusive) to `to_s` (exclusive), at normalized thrust
    /// `thrust` and vertical speed `v_m_s`.
    fn hold(est: &mut HoverThrustEstimator, from_s: f64, to_s: f64, thrust: f64, v_m_s: f64) {
        hold_pulled(est, from_s, to_s, thrust, v_m_s, 0.0);
    }

    /// [`hold`] with the cable's vertical force `cable_z_n` (N, W; up when positive).
    fn hold_pulled(
        est: &mut HoverThrustEstimator,
        from_s: f64,
        to_s: f64,
        thrust: f64,
        v_m_s: f64,
        cable_z_n: f64,
    ) {
        let mut t_s = from_s;
        while t_s < to_s {
            est.add(HoverSample {
                t_s,
                thrust_normalized: thrust,
                thrust_axis_z: 1.0,
                velocity_z_m_s: v_m_s,
                cable_force_z_n: cable_z_n,
            });
            t_s += 0.25;
        }
    }

    /// The mass (kg) of the vehicle of [`estimator`].
    const MASS_KG: f64 = 0.5;

    /// Its weight m g0 (N).
    const WEIGHT_N: f64 = MASS_KG * GRAVITY_M_S2;

    /// An estimator for a vehicle of [`MASS_KG`] with a linear prior.
    fn estimator() -> HoverThrustEstimator {
        HoverThrustEstimator::new(HoverCalibration::new(MASS_KG, 0.0)).unwrap()
    }

    #[test]
    fn a_window_closes_after_window_s_of_samples_and_counts_only_if_settled_throughout() {
        // Samples at 0, 0.25, 0.5, 0.75 span 0.75 s; the one at 1.0 closes the window.
        let mut est = estimator();
        hold(&mut est, 0.0, 1.0, 0.5, 0.0);
        assert_eq!(est.windows(), 0);
        hold(&mut est, 1.0, 1.25, 0.5, 0.0);
        assert_eq!(est.windows(), 1);
        hold(&mut est, 1.25, 3.25, 0.5, 0.05);
        assert_eq!(est.windows(), 3);
        // The first sample's speed counts: climbing at 0.5 m/s there spoils the first window.
        let mut est = estimator();
        hold(&mut est, 0.0, 0.25, 0.5, 0.5);
        hold(&mut est, 0.25, 1.25, 0.5, 0.0);
        assert_eq!(est.windows(), 0);
        hold(&mut est, 1.25, 2.25, 0.5, 0.0);
        assert_eq!(est.windows(), 1);
        // So does the closing one (which also opens the next window).
        let mut est = estimator();
        hold(&mut est, 0.0, 1.0, 0.5, 0.0);
        hold(&mut est, 1.0, 1.25, 0.5, 0.2);
        assert_eq!(est.windows(), 0);
        hold(&mut est, 1.25, 2.25, 0.5, 0.0);
        assert_eq!(est.windows(), 0);
        hold(&mut est, 2.25, 3.25, 0.5, 0.0);
        assert_eq!(est.windows(), 1);
        // No thrust, no operating point: the window is dropped.
        let mut est = estimator();
        hold(&mut est, 0.0, 2.25, 0.0, 0.0);
        assert_eq!(est.windows(), 0);
        // Only the newest MAX_WINDOWS are kept.
        let mut est = estimator();
        hold(&mut est, 0.0, 40.25, 0.5, 0.0);
        assert_eq!(est.windows(), MAX_WINDOWS);
    }

    #[test]
    fn an_interruption_restarts_the_window_at_the_next_sample() {
        // interrupt(): the window opened at 0 would close at 1.0; it restarts at 0.75.
        let mut est = estimator();
        hold(&mut est, 0.0, 0.75, 0.5, 0.0);
        est.interrupt();
        hold(&mut est, 0.75, 1.75, 0.5, 0.0);
        assert_eq!(est.windows(), 0);
        hold(&mut est, 1.75, 2.0, 0.5, 0.0);
        assert_eq!(est.windows(), 1);
        // It also forgets that the open window was unsettled.
        let mut est = estimator();
        hold(&mut est, 0.0, 0.5, 0.5, 0.5);
        est.interrupt();
        hold(&mut est, 0.5, 1.75, 0.5, 0.0);
        assert_eq!(est.windows(), 1);
        // A repeated time interrupts: the window restarts at 0.75 (not kept from 0).
        let mut est = estimator();
        hold(&mut est, 0.0, 0.75, 0.5, 0.0);
        hold(&mut est, 0.5, 0.75, 0.5, 0.0);
        hold(&mut est, 0.75, 1.75, 0.5, 0.0);
        assert_eq!(est.windows(), 0);
        hold(&mut est, 1.75, 2.0, 0.5, 0.0);
        assert_eq!(est.windows(), 1);
        // So does a NaN in any field, even with its time in order: the window restarts at
        // 0.75, after the NaN at 0.5.
        for field in 0..5 {
            let mut est = estimator();
            hold(&mut est, 0.0, 0.5, 0.5, 0.0);
            let mut bad = HoverSample {
                t_s: 0.5,
                thrust_normalized: 0.5,
                thrust_axis_z: 1.0,
                velocity_z_m_s: 0.0,
                cable_force_z_n: 0.0,
            };
            *[
                &mut bad.t_s,
                &mut bad.thrust_normalized,
                &mut bad.thrust_axis_z,
                &mut bad.velocity_z_m_s,
                &mut bad.cable_force_z_n,
            ][field] = f64::NAN;
            est.add(bad);
            hold(&mut est, 0.75, 1.75, 0.5, 0.0);
            assert_eq!(est.windows(), 0, "field {field}");
            hold(&mut est, 1.75, 2.0, 0.5, 0.0);
            assert_eq!(est.windows(), 1, "field {field}");
        }
    }

    #[test]
    fn a_window_sums_the_impulse_balance_over_its_samples() {
        // Four steps of 0.25 s, each sample's thrust, tilt and cable force held until the
        // next (left end), then the closing sample: S1 = sum t b3z dt, S2 = sum t^2 b3z dt,
        // J = sum (m g0 - f_cable,z) dt + m (v_end - v_start).
        let m = MASS_KG;
        let thrust = [0.4, 0.5, 0.6, 0.5, 0.3];
        let axis_z = [0.9, 0.8, 1.0, 0.95, 0.7];
        let cable_z = [0.0, -1.0, -0.5, 0.2, 3.0];
        let v = [0.03, 0.05, -0.05, 0.02, 0.04];
        let mut est = estimator();
        for k in 0..5 {
            est.add(HoverSample {
                t_s: 0.25 * k as f64,
                thrust_normalized: thrust[k],
                thrust_axis_z: axis_z[k],
                velocity_z_m_s: v[k],
                cable_force_z_n: cable_z[k],
            });
        }
        assert_eq!(est.windows(), 1);
        let w = est.windows[0];
        let s1 = 0.25 * (0.4 * 0.9 + 0.5 * 0.8 + 0.6 * 1.0 + 0.5 * 0.95);
        let s2 = 0.25 * (0.16 * 0.9 + 0.25 * 0.8 + 0.36 * 1.0 + 0.25 * 0.95);
        let j = 0.25 * (4.0 * m * GRAVITY_M_S2 - (0.0 - 1.0 - 0.5 + 0.2)) + m * (0.04 - 0.03);
        assert!((w.s1 - s1).abs() < 1e-15, "{w:?}");
        assert!((w.s2 - s2).abs() < 1e-15, "{w:?}");
        assert!((w.j - j).abs() < 1e-14, "{w:?} vs {j}");
        assert_eq!(w.duration_s, 1.0);
    }

    #[test]
    fn the_estimate_waits_for_min_windows_that_agree_and_fits_all_it_kept() {
        // Linear prior, level, no cable, no climb: a window at thrust t has S1 = t, S2 = t^2
        // and J = m g0 over its 1 s, so its own hover thrust is t. The thrust held from a
        // window's closing sample belongs to the next window.
        let mut est = estimator();
        hold(&mut est, 0.0, 3.0, 0.5, 0.0);
        assert_eq!(est.windows(), 2);
        assert_eq!(est.estimate(), None, "two windows of three");
        hold(&mut est, 3.0, 4.0, 0.502, 0.0);
        let hover = |est: &HoverThrustEstimator| match est.estimate() {
            Some(ThrustMap::Calibrated {
                curve,
                hover_thrust,
                windows,
            }) => {
                assert_eq!(curve.factor, 0.0);
                assert!((curve.force_n(hover_thrust) - WEIGHT_N).abs() < 1e-12);
                Some((hover_thrust, windows))
            }
            None => None,
            other => panic!("{other:?}"),
        };
        let (h, n) = hover(&est).expect("three windows at 0.5");
        assert!((h - 0.5).abs() < 1e-12 && n == 3, "{h} {n}");
        // A window 0.4 % higher still agrees (0.5 % allowed) ...
        hold(&mut est, 4.0, 5.0, 0.504, 0.0);
        assert_eq!(hover(&est).map(|(_, n)| n), Some(4));
        // ... one 0.8 % higher does not (though only 0.004 above: the spread is relative),
        // until the last three agree again.
        hold(&mut est, 5.0, 6.0, 0.504, 0.0);
        assert_eq!(est.windows(), 5);
        assert_eq!(hover(&est), None, "0.500, 0.502, 0.504 spread 0.8 %");
        // A tolerance of exactly that spread accepts it: "within".
        let one = |w: &Window| est.scale_fit(std::slice::from_ref(w)).unwrap();
        let hovers: Vec<f64> = est.windows[2..]
            .iter()
            .map(|w| one(w).normalized(WEIGHT_N))
            .collect();
        assert!(hovers[0] < hovers[1] && hovers[1] < hovers[2], "{hovers:?}");
        est.settings.agreement = (hovers[2] - hovers[0]) / hovers[0];
        assert_eq!(hover(&est).map(|(_, n)| n), Some(5));
        est.settings.agreement = 0.005;
        hold(&mut est, 6.0, 8.0, 0.504, 0.0);
        // One force level: the prior's shape, its scale fitted over all seven windows (least
        // squares of F t = m g0: hover = sum t^2 / sum t).
        let ts = [0.5, 0.5, 0.5, 0.502, 0.504, 0.504, 0.504];
        let want = ts.iter().map(|t| t * t).sum::<f64>() / ts.iter().sum::<f64>();
        let (h, n) = hover(&est).expect("the last three at 0.504");
        assert_eq!(n, 7);
        assert!((h - want).abs() < 1e-12, "{h} vs {want}");
    }

    /// An estimator (linear prior) fed one 1 s window per thrust in `thrusts`, each at rest
    /// with the cable taking what `truth` does not lift, so that the window's mean force is
    /// `truth.force_n(t)`; the window `lifted_nothing` (if any) has a force of 0 instead.
    fn windows_on(
        truth: ThrustCurve,
        thrusts: &[f64],
        lifted_nothing: Option<usize>,
    ) -> HoverThrustEstimator {
        let mut est = estimator();
        for (k, &t) in thrusts.iter().enumerate() {
            let lifted = if lifted_nothing == Some(k) {
                0.0
            } else {
                truth.force_n(t)
            };
            hold_pulled(
                &mut est,
                k as f64,
                k as f64 + 1.0,
                t,
                0.0,
                WEIGHT_N - lifted,
            );
        }
        hold(
            &mut est,
            thrusts.len() as f64,
            thrusts.len() as f64 + 0.25,
            0.5,
            0.0,
        );
        assert_eq!(est.windows(), thrusts.len());
        est
    }

    #[test]
    fn the_shape_is_fitted_only_through_forces_more_than_distinct_force_apart() {
        let truth = ThrustCurve::new(0.5, 10.0).unwrap();
        let factor = |est: &HoverThrustEstimator| est.estimate().expect("agreeing").curve().factor;
        // Thrusts 0.5 and 0.52: forces 3.75 and 3.95 N, 5.4 % apart (10 % needed): the prior
        // (linear) stays, its scale fitted.
        let points = [0.5, 0.5, 0.52, 0.52, 0.52];
        let mut est = windows_on(truth, &points, None);
        assert_eq!(factor(&est), 0.0);
        // A threshold exactly at their spread: still one point. Just under it: the shape.
        let forces: Vec<f64> = est.windows.iter().map(Window::mean_force_n).collect();
        let (lo, hi) = (forces[0], forces[4]);
        assert!((lo - 3.75).abs() < 1e-12 && (hi - truth.force_n(0.52)).abs() < 1e-12);
        est.settings.distinct_force = (hi - lo) / lo;
        assert_eq!(factor(&est), 0.0);
        est.settings.distinct_force = 0.999 * (hi - lo) / lo;
        assert!((factor(&est) - 0.5).abs() < 1e-6, "{}", factor(&est));
        // A window whose thrust lifted nothing (the cable took the whole weight) is not an
        // operating point: with it, forces 0, 3.75 and 5.95 N keep the prior, although a fit
        // through them would give a shape (0.54).
        let est = windows_on(truth, &[0.05, 0.5, 0.5, 0.7, 0.7, 0.7], Some(0));
        assert_eq!(est.windows[0].mean_force_n(), 0.0);
        assert_eq!(factor(&est), 0.0);
        // Among the last three, such a window has no hover thrust of its own (no scale makes
        // F(t) = 0): the other two agreeing is not enough.
        let est = windows_on(truth, &[0.5, 0.5, 0.5, 0.5], Some(3));
        assert_eq!(est.estimate(), None);
        assert!(
            windows_on(truth, &[0.5, 0.5, 0.5, 0.5], Some(0))
                .estimate()
                .is_some()
        );
    }

    #[test]
    fn the_shapes_degeneracy_test_is_relative_to_the_windows_scale() {
        // Level windows of length T at thrusts 0.5 and 0.7 on the truth (factor 0.5, 10 N):
        // S1 = t T, S2 = t^2 T, J = F(t) T. The fit is the same for T = 1 ms or 1000 s (the
        // determinant scales as T^4, and so must its threshold).
        let truth = ThrustCurve::new(0.5, 10.0).unwrap();
        let window = |t: f64, force_n: f64, duration_s: f64| Window {
            s1: t * duration_s,
            s2: t * t * duration_s,
            j: force_n * duration_s,
            duration_s,
        };
        for duration_s in [1e-3, 1.0, 1e3] {
            let mut est = estimator();
            est.windows = [0.5, 0.7]
                .map(|t| window(t, truth.force_n(t), duration_s))
                .to_vec();
            let fit = est.shape_fit().expect("two operating points");
            assert!((fit.factor - 0.5).abs() < 1e-9, "T = {duration_s}: {fit:?}");
            assert!(
                (fit.full_thrust_n - 10.0).abs() < 1e-8,
                "T = {duration_s}: {fit:?}"
            );
            // One thrust, forces 20 % apart: no curve through both, no shape.
            est.windows = vec![window(0.5, 3.75, duration_s), window(0.5, 4.5, duration_s)];
            assert_eq!(est.shape_fit(), None, "T = {duration_s}");
        }
    }

    #[test]
    fn a_windows_mean_force_is_its_impulse_over_its_duration() {
        let w = Window {
            s1: 0.4,
            s2: 0.2,
            j: 6.0,
            duration_s: 1.5,
        };
        assert_eq!(w.mean_force_n(), 4.0);
    }

    #[test]
    fn unsettled_or_bad_samples_give_no_estimate() {
        let mut est = estimator();
        // Climbing at 0.5 m/s: never settled.
        for k in 0..500 {
            est.add(HoverSample {
                t_s: k as f64 * 0.02,
                thrust_normalized: 0.55,
                thrust_axis_z: 1.0,
                velocity_z_m_s: 0.5,
                cable_force_z_n: 0.0,
            });
        }
        assert_eq!(est.windows(), 0);
        assert!(est.estimate().is_none());
        // A NaN interrupts instead of poisoning the sums.
        est.add(HoverSample {
            t_s: 11.0,
            thrust_normalized: f64::NAN,
            thrust_axis_z: 1.0,
            velocity_z_m_s: 0.0,
            cable_force_z_n: 0.0,
        });
        assert!(est.estimate().is_none());
        let mut bad = HoverCalibration::new(0.5, 0.0);
        bad.min_windows = 0;
        assert!(HoverThrustEstimator::new(bad).is_err());
        assert!(HoverThrustEstimator::new(HoverCalibration::new(0.5, 2.0)).is_err());
    }
}
