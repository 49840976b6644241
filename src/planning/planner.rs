//! The sampling-based planner of paper Sect. 5.1 (DESIGN Sect. 8).
//!
//! For every waypoint A^k the planner draws `samples` free parameters (x1^, y1^, y2^) uniformly
//! in `planner.param_min..param_max`, maps each through the closed-form inverse problem and keeps
//! those in Q_M: the paper's constraints (positive tensions <= lambda_max, every cone coordinate
//! eta_ij >= delta), plus minimum robot separation and the workspace box
//! ([`check_configuration`]), plus the vehicle constraints ([`check_vehicle`]: clearance above
//! the payload, hover thrust and hover tilt with the cable's pull), plus stability
//! (eig_min(H) > 0, [`check_stability`]). Among the feasible samples it chooses, waypoint by
//! waypoint:
//! - [`Metric::Distance`]: the sample nearest the previous waypoint's configuration,
//!   D = |q^k - q^{k-1}|; at the first waypoint the sample with the largest cone margin;
//! - [`Metric::Frequency`]: the sample with the largest eig_min(H), D = -eig_min(H).
//!
//! Sampling is deterministic: waypoint k draws from ChaCha8 seeded with the plan's seed on
//! stream k, so a plan depends only on (config, trajectory, metric, samples, seed), not on the
//! thread count. The samples of a waypoint are checked in parallel (rayon) in fixed chunks whose
//! results are merged in order.

use super::plan::{Metric, Plan, PlanTotals, PlannedWaypoint, Rejections, Selection};
use super::trajectory::{Trajectory, TrajectoryError};
use crate::config::{Config, PlannerConfig};
use crate::mechanics::feasibility::{Limits, VehicleLimits, check_q_m, check_stability};
use crate::mechanics::inverse::InverseAtPose;
use crate::mechanics::stability::{eig_min, stability};
use crate::mechanics::{
    InverseOutcome, InverseParams, Payload, Pose, Vec3, Violation, ViolationKind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Most samples per waypoint a plan may ask for.
pub const MAX_SAMPLES: usize = 100_000;

/// Most samples over a whole plan (waypoints x samples per waypoint): bounds the work one request
/// can ask for (about a second per 10^6 samples on one core).
pub const MAX_TOTAL_SAMPLES: usize = 20_000_000;

/// Samples checked per parallel task.
const CHUNK: usize = 256;

/// How to plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanOptions {
    /// The quality measure to minimize.
    pub metric: Metric,
    /// Samples of (x1^, y1^, y2^) per waypoint, 1..=[`MAX_SAMPLES`].
    pub samples: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl PlanOptions {
    /// The configuration's sample count and seed with `metric`.
    pub fn from_config(planner: &PlannerConfig, metric: Metric) -> PlanOptions {
        PlanOptions {
            metric,
            samples: planner.samples,
            seed: planner.seed,
        }
    }
}

/// Why no plan was made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The trajectory is malformed or outside the configured bounds (bad input).
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// A planning option is out of range (bad input).
    #[error("option `{field}`: {reason}")]
    Options {
        /// The option, e.g. `samples`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// No sample at a waypoint passed every constraint.
    #[error("{}", no_feasible_message(*.waypoint, *.samples, rejected, *.dominant))]
    NoFeasibleSample {
        /// The waypoint's index in the trajectory (0-based).
        waypoint: usize,
        /// Samples drawn there.
        samples: usize,
        /// Samples rejected per constraint.
        rejected: Rejections,
        /// The constraint that rejected the most samples.
        dominant: ViolationKind,
    },
}

fn no_feasible_message(
    waypoint: usize,
    samples: usize,
    rejected: &Rejections,
    dominant: ViolationKind,
) -> String {
    format!(
        "waypoint {waypoint}: none of {samples} samples is feasible; most were rejected by \
         `{}` ({} of {samples}); rejections per constraint: {rejected}",
        dominant.name(),
        rejected.count(dominant)
    )
}

/// A planner for one lab configuration; reusable across trajectories.
#[derive(Debug, Clone)]
pub struct Planner {
    config: Config,
    payload: Payload,
    vehicle: VehicleLimits,
}

/// A sample in Q_M (stability not yet known for the distance metric).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    params: [f64; 3],
    robots_m: [Vec3; 3],
    tensions_n: [f64; 3],
    cone_margin: f64,
    /// eig_min(H); NaN until computed.
    eig_min: f64,
}

/// The checked samples of one waypoint.
#[derive(Debug, Default)]
struct Screened {
    candidates: Vec<Candidate>,
    rejected: Rejections,
}

impl Planner {
    /// A planner for a validated configuration.
    pub fn new(config: &Config) -> Planner {
        Planner {
            config: config.clone(),
            payload: Payload::from_config(&config.payload),
            vehicle: VehicleLimits::from_config(&config.limits, &config.vehicle),
        }
    }

    /// The configuration planned for.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Plans robot configurations for every waypoint of `trajectory`.
    ///
    /// Bad input (an invalid trajectory, out-of-range options) and a waypoint without any
    /// feasible sample are errors; the plan is deterministic for given inputs.
    pub fn plan(&self, trajectory: &Trajectory, options: &PlanOptions) -> Result<Plan, PlanError> {
        trajectory.validate(&self.config)?;
        check_options(options, trajectory.waypoints.len())?;
        check_sampling_box(&self.config.planner)?;
        let mut waypoints: Vec<PlannedWaypoint> = Vec::with_capacity(trajectory.waypoints.len());
        let mut rejected_all = Rejections::default();
        for (k, wp) in trajectory.waypoints.iter().enumerate() {
            let pose = wp.pose.to_pose();
            let params = sample_params(&self.config.planner, options.seed, k, options.samples);
            let need_eig = options.metric == Metric::Frequency;
            let mut screened = self.screen(&pose, &params, need_eig);
            let previous = waypoints.last().map(|w| w.robots.map(Vec3::from));
            let chosen = self.choose(&pose, &mut screened, options.metric, previous.as_ref());
            rejected_all.merge(&screened.rejected);
            let Some((cand, selection, metric_value)) = chosen else {
                let dominant = screened
                    .rejected
                    .dominant()
                    .expect("samples >= 1 and none accepted, so some were rejected");
                return Err(PlanError::NoFeasibleSample {
                    waypoint: k,
                    samples: options.samples,
                    rejected: screened.rejected,
                    dominant,
                });
            };
            let accepted = screened.candidates.len();
            waypoints.push(self.report(
                k,
                wp,
                &pose,
                &cand,
                selection,
                metric_value,
                previous.as_ref(),
                options.samples,
                accepted,
                screened.rejected,
            ));
        }
        Ok(Plan {
            metric: options.metric,
            seed: options.seed,
            samples_per_waypoint: options.samples,
            totals: totals(&waypoints, rejected_all),
            waypoints,
        })
    }

    /// Maps every sample through the inverse problem and keeps those in Q_M (and stable, when
    /// `need_eig`), counting the rejections.
    fn screen(&self, pose: &Pose, params: &[[f64; 3]], need_eig: bool) -> Screened {
        let inverse = InverseAtPose::new(&self.payload, pose);
        let parts: Vec<Screened> = params
            .par_chunks(CHUNK)
            .map(|chunk| self.screen_chunk(&inverse, pose, chunk, need_eig))
            .collect();
        let mut out = Screened {
            candidates: Vec::with_capacity(parts.iter().map(|p| p.candidates.len()).sum()),
            rejected: Rejections::default(),
        };
        for p in parts {
            out.candidates.extend(p.candidates);
            out.rejected.merge(&p.rejected);
        }
        out
    }

    fn screen_chunk(
        &self,
        inverse: &InverseAtPose<'_>,
        pose: &Pose,
        params: &[[f64; 3]],
        need_eig: bool,
    ) -> Screened {
        let limits = Limits {
            limits: &self.config.limits,
            workspace: &self.config.workspace,
        };
        let mut out = Screened::default();
        let mut violations: Vec<Violation> = Vec::with_capacity(8);
        for &p in params {
            let sol = match inverse.solve(&InverseParams::from_array(p)) {
                InverseOutcome::Solved(s) => s,
                InverseOutcome::UpsideDown { .. } => {
                    out.rejected.add_sample([ViolationKind::UpsideDown]);
                    continue;
                }
            };
            check_q_m(
                &sol.robots_m,
                &sol.attachments_m,
                &sol.tensions_n,
                &sol.cone,
                limits,
                &self.vehicle,
                &mut violations,
            );
            let mut eig = f64::NAN;
            if violations.is_empty() && need_eig {
                eig = stability_measure(&self.payload, pose, &sol.robots_m, &sol.tensions_n);
                check_stability(eig, &mut violations);
            }
            if violations.is_empty() {
                out.candidates.push(Candidate {
                    params: p,
                    robots_m: sol.robots_m,
                    tensions_n: sol.tensions_n,
                    cone_margin: sol.cone.margin,
                    eig_min: eig,
                });
            } else {
                out.rejected
                    .add_sample(violations.iter().map(Violation::kind));
            }
        }
        out
    }

    /// Picks the configuration for one waypoint: the best candidate by the metric's order that
    /// is also stable. Unstable candidates met on the way are moved from the candidates to the
    /// rejections. Returns the choice, the rule and D.
    fn choose(
        &self,
        pose: &Pose,
        screened: &mut Screened,
        metric: Metric,
        previous: Option<&[Vec3; 3]>,
    ) -> Option<(Candidate, Selection, Option<f64>)> {
        let selection = match (metric, previous) {
            (Metric::Frequency, _) => Selection::MaxEigMin,
            (Metric::Distance, None) => Selection::MaxConeMargin,
            (Metric::Distance, Some(_)) => Selection::MinDistance,
        };
        // The sort key: smaller is better.
        let key = |c: &Candidate| match (selection, previous) {
            (Selection::MinDistance, Some(prev)) => configuration_distance(&c.robots_m, prev),
            (Selection::MaxConeMargin, _) => -c.cone_margin,
            _ => -c.eig_min,
        };
        let mut keyed: Vec<(f64, usize)> = screened
            .candidates
            .iter()
            .enumerate()
            .map(|(i, c)| (key(c), i))
            .collect();
        // Stable and deterministic: ties go to the earlier sample.
        keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut unstable = Vec::new();
        let mut chosen = None;
        for &(d, i) in &keyed {
            let mut c = screened.candidates[i];
            if c.eig_min.is_nan() {
                c.eig_min = stability_measure(&self.payload, pose, &c.robots_m, &c.tensions_n);
            }
            if c.eig_min > 0.0 {
                let metric_value = match selection {
                    Selection::MaxConeMargin => None,
                    Selection::MinDistance | Selection::MaxEigMin => Some(d),
                };
                chosen = Some((c, selection, metric_value));
                break;
            }
            unstable.push(i);
        }
        if !unstable.is_empty() {
            for _ in &unstable {
                screened.rejected.add_sample([ViolationKind::Unstable]);
            }
            unstable.sort_unstable();
            for i in unstable.into_iter().rev() {
                screened.candidates.swap_remove(i);
            }
        }
        chosen
    }

    #[allow(clippy::too_many_arguments)]
    fn report(
        &self,
        index: usize,
        wp: &super::trajectory::Waypoint,
        pose: &Pose,
        cand: &Candidate,
        selection: Selection,
        metric_value: Option<f64>,
        previous: Option<&[Vec3; 3]>,
        samples_tried: usize,
        samples_accepted: usize,
        rejected: Rejections,
    ) -> PlannedWaypoint {
        let sol = *InverseAtPose::new(&self.payload, pose)
            .solve(&InverseParams::from_array(cand.params))
            .solution()
            .expect("the candidate was solved from the same input");
        let st = stability(&self.payload, pose, &sol.robots_m, &sol.tensions_n);
        let step_m = match previous {
            Some(prev) => [0, 1, 2].map(|i| (sol.robots_m[i] - prev[i]).norm()),
            None => [0.0; 3],
        };
        PlannedWaypoint {
            index,
            pose: wp.pose,
            time_s: wp.time_s,
            speed_m_s: wp.speed_m_s,
            params: cand.params,
            robots: sol.robots_m.map(|q| [q.x, q.y, q.z]),
            attachments: sol.attachments_m.map(|p| [p.x, p.y, p.z]),
            tensions: sol.tensions_n,
            residual: sol.residual(&self.payload, pose),
            cone_margin: sol.cone.margin,
            eta: sol.cone.eta,
            eig_min: st.eig_min(),
            hessian_eigenvalues: st.eigenvalues,
            natural_frequencies_hz: st.natural_frequencies_hz,
            metric_value,
            selection,
            step_m,
            samples_tried,
            samples_accepted,
            rejected,
        }
    }
}

/// Plans `trajectory` for `config` (a one-shot [`Planner`]).
pub fn plan(
    config: &Config,
    trajectory: &Trajectory,
    options: &PlanOptions,
) -> Result<Plan, PlanError> {
    Planner::new(config).plan(trajectory, options)
}

fn check_options(options: &PlanOptions, waypoints: usize) -> Result<(), PlanError> {
    if options.samples == 0 || options.samples > MAX_SAMPLES {
        return Err(PlanError::Options {
            field: "samples",
            reason: format!("must be in 1..={MAX_SAMPLES}, got {}", options.samples),
        });
    }
    let total = options.samples.saturating_mul(waypoints);
    if total > MAX_TOTAL_SAMPLES {
        return Err(PlanError::Options {
            field: "samples",
            reason: format!(
                "{} samples x {waypoints} waypoints = {total} exceeds {MAX_TOTAL_SAMPLES} in all",
                options.samples
            ),
        });
    }
    Ok(())
}

/// The sampling box must be non-empty and finite (a validated config guarantees it; a config
/// built in code might not, and sampling an empty range would panic).
fn check_sampling_box(cfg: &PlannerConfig) -> Result<(), PlanError> {
    for k in 0..3 {
        let (lo, hi) = (cfg.param_min[k], cfg.param_max[k]);
        if !(lo < hi && (hi - lo).is_finite()) {
            return Err(PlanError::Options {
                field: "planner.param_max",
                reason: format!(
                    "the sampling box of parameter {k} is [{lo}, {hi}]: it must be finite with \
                     param_min < param_max"
                ),
            });
        }
    }
    Ok(())
}

/// The `n` samples of waypoint `k`: uniform in `param_min..param_max`, from ChaCha8 seeded with
/// `seed` on stream `k` (the free parameters (x1^, y1^, y2^), m/m). The planner's own stream,
/// public so that a check can replay it.
pub fn sample_params(cfg: &PlannerConfig, seed: u64, k: usize, n: usize) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k as u64);
    (0..n)
        .map(|_| [0, 1, 2].map(|j| rng.random_range(cfg.param_min[j]..cfg.param_max[j])))
        .collect()
}

/// The planner's stability measure of robots `robots_m` holding `pose` with `tensions_n`:
/// eig_min of the reduced Hessian (N/m, DESIGN Sect. 7). A configuration is stable when it is
/// positive; [`Metric::Frequency`] minimizes D_frequency = -this.
pub fn stability_measure(
    payload: &Payload,
    pose: &Pose,
    robots_m: &[Vec3; 3],
    tensions_n: &[f64; 3],
) -> f64 {
    eig_min(payload, pose, robots_m, tensions_n)
}

/// D_distance: the Euclidean norm of the stacked 9-vector q - q_prev (m).
pub fn configuration_distance(q: &[Vec3; 3], prev: &[Vec3; 3]) -> f64 {
    (0..3)
        .map(|i| (q[i] - prev[i]).norm_squared())
        .sum::<f64>()
        .sqrt()
}

fn totals(waypoints: &[PlannedWaypoint], rejected: Rejections) -> PlanTotals {
    let mut path_length = [0.0; 3];
    for w in waypoints {
        for (total, step) in path_length.iter_mut().zip(w.step_m) {
            *total += step;
        }
    }
    let min =
        |f: fn(&PlannedWaypoint) -> f64| waypoints.iter().map(f).fold(f64::INFINITY, f64::min);
    PlanTotals {
        path_length,
        total_path_length: path_length.iter().sum(),
        min_cone_margin: min(|w| w.cone_margin),
        min_eig_min: min(|w| w.eig_min),
        min_natural_frequency_hz: min(|w| w.natural_frequencies_hz[0]),
        max_tension: waypoints
            .iter()
            .flat_map(|w| w.tensions)
            .fold(0.0, f64::max),
        samples_tried: waypoints.iter().map(|w| w.samples_tried).sum(),
        samples_accepted: waypoints.iter().map(|w| w.samples_accepted).sum(),
        rejected,
    }
}
