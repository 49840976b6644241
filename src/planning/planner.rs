//! The sampling-based planner of paper Sect. 5.1 (docs/DESIGN.md Sect. 8, issue 12).
//!
//! 1. **Densification** ([`densify`](mod@super::densify)): poses are inserted between the
//!    trajectory's waypoints so that consecutive poses differ by at most
//!    `planner.max_pose_step_m` and `planner.max_pose_step_rad`.
//! 2. **Sampling and screening**: for every pose the planner draws `samples` free parameters
//!    (x1^, y1^, y2^) uniformly in `planner.param_min..param_max`, maps each through the
//!    closed-form inverse problem and keeps those in Q_M: the paper's constraints (positive
//!    tensions <= lambda_max, every cone coordinate eta_ij >= delta), plus minimum robot
//!    separation and the workspace box ([`check_configuration`]), plus the vehicle constraints
//!    ([`check_vehicle`]: clearance above the payload, hover thrust and hover tilt with the
//!    cable's pull), plus stability, the reduced Hessian H positive definite
//!    ([`check_stability`]). Every kept candidate carries its lowest natural frequency f_min,
//!    from the generalized eigenproblem of (H, Z^T M Z).
//! 3. **The choice** (module `search`): one candidate per pose minimizing
//!    sum_k D(q^{k+1}, q^k) subject to every robot moving at most `planner.max_robot_step_m`
//!    between consecutive poses, by dynamic programming over the poses' candidate sets (exact
//!    for the samples drawn):
//!    - [`Metric::Distance`]: D = |q^{k+1} - q^k|. The first configuration takes the largest
//!      cone margin among the candidates from which the rest can be planned within the bound,
//!      then the shortest path from it.
//!    - [`Metric::Frequency`]: D = -f_min(q^{k+1}), summed over every pose including the first
//!      (where the team hovers before the mission starts): the plan that keeps the payload's
//!      lowest natural frequency highest on average. Continuity is the step bound alone: among
//!      the configurations within the bound of the previous one the choice is free to take the
//!      stiffest, so the robots move more than in a distance plan, never more than the bound
//!      per pose.
//!
//!    A pose whose feasible candidates are all beyond the bound from every configuration the
//!    plan can reach at the previous pose is an error naming it, with `robot_step` among its
//!    rejection counts. Why not greedy: a pose-by-pose choice can dead-end. Measured with 2000
//!    samples over seeds 1-20, it does on the circle's distance plan for 2 seeds, and where it
//!    does not, its sum of D_distance is 5-10 % above the search's (circle 7.26 vs 6.60 m, line
//!    3.87 vs 3.57 m, rotate120 5.41 vs 5.08 m on average); for D_frequency the two mostly
//!    agree (the search better on 15 of 20 circle plans, by 0.2 % of the sum).
//!
//! Sampling is deterministic: pose k draws from ChaCha8 seeded with the plan's seed on stream
//! k, so a plan depends only on (config, trajectory, metric, samples, seed), not on the thread
//! count. The samples of a pose are checked in parallel (rayon) in fixed chunks whose results
//! are merged in order, and the search breaks ties by sample order.

use super::densify::{DensePose, densify};
use super::plan::{Metric, Plan, PlanTotals, PlannedWaypoint, Rejections, Selection};
pub use super::search::configuration_distance;
use super::search::{EdgeCost, Node, Paths};
use super::trajectory::{Trajectory, TrajectoryError};
use crate::config::{Config, PlannerConfig};
use crate::mechanics::feasibility::{Limits, VehicleLimits, check_q_m, check_stability};
use crate::mechanics::inverse::InverseAtPose;
use crate::mechanics::stability::{lowest_mode, stability};
use crate::mechanics::{
    InverseOutcome, InverseParams, Payload, Pose, Vec3, Violation, ViolationKind,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};

#[cfg(doc)]
use crate::mechanics::feasibility::{check_configuration, check_vehicle};

/// Most samples per pose a plan may ask for.
pub const MAX_SAMPLES: usize = 100_000;

/// Most samples over a whole plan (planned poses x samples per pose): bounds the work one
/// request can ask for (about a second per 10^6 samples on one core).
pub const MAX_TOTAL_SAMPLES: usize = 20_000_000;

/// Samples checked per parallel task (a cancelled plan stops between these batches).
const CHUNK: usize = 256;

/// The share of a plan's progress that screening the poses takes (the rest is the search).
const SCREENING_SHARE: f64 = 0.9;

/// How to plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanOptions {
    /// The quality measure to minimize.
    pub metric: Metric,
    /// Samples of (x1^, y1^, y2^) per planned pose, 1..=[`MAX_SAMPLES`].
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

/// Which planned pose an error is about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRef {
    /// The pose's index in the densified trajectory (0-based).
    pub index: usize,
    /// The trajectory waypoint it came from: the waypoint itself, or the one starting its
    /// segment.
    pub trajectory_waypoint: usize,
    /// Its parameter along the trajectory (`trajectory_waypoint` + fraction of the segment).
    pub trajectory_s: f64,
}

impl PoseRef {
    fn of(index: usize, pose: &DensePose) -> PoseRef {
        PoseRef {
            index,
            trajectory_waypoint: pose.trajectory_waypoint,
            trajectory_s: pose.trajectory_s,
        }
    }

    /// True for a trajectory waypoint, false for a pose inserted between two.
    pub fn is_waypoint(&self) -> bool {
        self.trajectory_s == self.trajectory_waypoint as f64
    }

    /// The trajectory waypoint to change: the waypoint itself, or the one ending the segment
    /// of an inserted pose.
    pub fn waypoint(&self) -> usize {
        if self.is_waypoint() {
            self.trajectory_waypoint
        } else {
            self.trajectory_waypoint + 1
        }
    }
}

impl fmt::Display for PoseRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_waypoint() {
            write!(
                f,
                "waypoint {} (planned pose {})",
                self.trajectory_waypoint, self.index
            )
        } else {
            let k = self.trajectory_waypoint;
            write!(
                f,
                "planned pose {}, {:.0} % of the way from waypoint {k} to waypoint {}",
                self.index,
                100.0 * (self.trajectory_s - k as f64),
                k + 1
            )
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
    /// No sample at a pose passed every constraint.
    #[error("{}", no_feasible_message(pose, *.samples, rejected, *.dominant))]
    NoFeasibleSample {
        /// The pose.
        pose: PoseRef,
        /// Samples drawn there.
        samples: usize,
        /// Samples rejected per constraint (boxed: the error stays small).
        rejected: Box<Rejections>,
        /// The constraint that rejected the most samples.
        dominant: ViolationKind,
    },
    /// A pose has feasible samples, but none within `planner.max_robot_step_m` of a
    /// configuration the plan can reach at the previous pose.
    #[error(
        "{pose}: {feasible} of {samples} samples are feasible, but none is within \
         planner.max_robot_step_m = {max_robot_step_m} m of a configuration the plan can reach \
         at the pose before; rejections per constraint: {rejected}"
    )]
    NoCandidateWithinStep {
        /// The pose.
        pose: PoseRef,
        /// Samples drawn there.
        samples: usize,
        /// Samples that passed every constraint of the pose itself.
        feasible: usize,
        /// The bound (m).
        max_robot_step_m: f64,
        /// Samples rejected per constraint; `robot_step` counts the `feasible` ones (boxed: the
        /// error stays small).
        rejected: Box<Rejections>,
    },
    /// The plan was cancelled (its `cancel` flag set) before it finished.
    #[error("cancelled before planned pose {pose} was screened")]
    Cancelled {
        /// The pose being screened, or the number of poses once all were (the search).
        pose: usize,
    },
}

fn no_feasible_message(
    pose: &PoseRef,
    samples: usize,
    rejected: &Rejections,
    dominant: ViolationKind,
) -> String {
    format!(
        "{pose}: none of {samples} samples is feasible; most were rejected by `{}` ({} of \
         {samples}); rejections per constraint: {rejected}",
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

/// A sample in Q_M and stable.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    params: [f64; 3],
    robots_m: [Vec3; 3],
    cone_margin: f64,
    /// The lowest natural frequency (Hz).
    frequency_hz: f64,
}

/// The checked samples of one pose.
#[derive(Debug, Default)]
struct Screened {
    candidates: Vec<Candidate>,
    rejected: Rejections,
}

/// A plan in progress ([`Planner::start`], then [`Planner::step`] until [`Step::Done`]): the
/// densified poses and the candidates of those screened so far.
#[derive(Debug)]
pub struct PlanRun {
    options: PlanOptions,
    trajectory_waypoints: usize,
    poses: Vec<DensePose>,
    layers: Vec<Screened>,
}

impl PlanRun {
    /// The poses to plan (the trajectory's waypoints and those inserted between them).
    pub fn poses(&self) -> usize {
        self.poses.len()
    }

    /// Samples drawn per pose (the work of one screening step).
    pub fn samples(&self) -> usize {
        self.options.samples
    }

    /// The poses screened so far.
    pub fn screened(&self) -> usize {
        self.layers.len()
    }

    /// The fraction of the work done (0..1): the share of screening times the fraction of
    /// poses screened; the search that follows is the rest, up to 1 when the plan is made.
    pub fn progress(&self) -> f64 {
        SCREENING_SHARE * self.layers.len() as f64 / self.poses.len().max(1) as f64
    }
}

/// What one [`Planner::step`] did.
#[derive(Debug)]
pub enum Step {
    /// A pose was screened; the run's progress is now `progress` (0..1).
    Screened {
        /// The fraction of the work done.
        progress: f64,
    },
    /// Every pose was screened and the plan is made (boxed: the step stays small).
    Done(Box<Plan>),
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

    /// Plans robot configurations for every pose of `trajectory` densified.
    ///
    /// Bad input (an invalid trajectory, out-of-range options) and a pose without any feasible
    /// sample, or without one within the step bound, are errors; the plan is deterministic
    /// for given inputs.
    pub fn plan(&self, trajectory: &Trajectory, options: &PlanOptions) -> Result<Plan, PlanError> {
        self.plan_with(trajectory, options, &mut |_| {}, &AtomicBool::new(false))
    }

    /// [`Planner::plan`] reporting its progress to `progress` (the fraction done, 0..=1, after
    /// every screened pose and after the search; see [`PlanRun::progress`]) and stopping with
    /// [`PlanError::Cancelled`] once `cancel` is set (checked between poses and between sample
    /// batches). The same plan as [`Planner::plan`] when not cancelled.
    pub fn plan_with(
        &self,
        trajectory: &Trajectory,
        options: &PlanOptions,
        progress: &mut dyn FnMut(f64),
        cancel: &AtomicBool,
    ) -> Result<Plan, PlanError> {
        let mut run = self.start(trajectory, options)?;
        loop {
            match self.step(&mut run, cancel)? {
                Step::Screened { progress: p } => progress(p),
                Step::Done(plan) => {
                    progress(1.0);
                    return Ok(*plan);
                }
            }
        }
    }

    /// Checks the input and densifies the trajectory: a plan ready to be run step by step
    /// with [`Planner::step`] (fast: no sample is drawn yet). Bad input is an error here.
    pub fn start(
        &self,
        trajectory: &Trajectory,
        options: &PlanOptions,
    ) -> Result<PlanRun, PlanError> {
        trajectory.validate(&self.config)?;
        check_sampling_box(&self.config.planner)?;
        let poses = densify(trajectory, &self.config)?;
        check_options(options, poses.len())?;
        Ok(PlanRun {
            options: *options,
            trajectory_waypoints: trajectory.waypoints.len(),
            layers: Vec::with_capacity(poses.len()),
            poses,
        })
    }

    /// One step of `run`: screens its next pose, or, once every pose is screened, chooses the
    /// configurations and reports the plan. A pose without a feasible sample, or a choice
    /// without a path within the step bound, is an error; so is `cancel` set before or during
    /// the step ([`PlanError::Cancelled`]). Steps of different runs may interleave (a plan's
    /// result does not depend on it).
    pub fn step(&self, run: &mut PlanRun, cancel: &AtomicBool) -> Result<Step, PlanError> {
        let k = run.layers.len();
        let cancelled = || PlanError::Cancelled { pose: k };
        if cancel.load(Ordering::Relaxed) {
            return Err(cancelled());
        }
        if k == run.poses.len() {
            let layers = std::mem::take(&mut run.layers);
            return self.finish(run, layers).map(|p| Step::Done(Box::new(p)));
        }
        let dense = &run.poses[k];
        let samples = run.options.samples;
        let params = sample_params(&self.config.planner, run.options.seed, k, samples);
        let screened = self.screen(&dense.pose.to_pose(), &params, cancel);
        if cancel.load(Ordering::Relaxed) {
            return Err(cancelled());
        }
        if screened.candidates.is_empty() {
            let dominant = screened
                .rejected
                .dominant()
                .expect("samples >= 1 and none accepted, so some were rejected");
            return Err(PlanError::NoFeasibleSample {
                pose: PoseRef::of(k, dense),
                samples,
                rejected: Box::new(screened.rejected),
                dominant,
            });
        }
        run.layers.push(screened);
        Ok(Step::Screened {
            progress: run.progress(),
        })
    }

    /// The choice over the screened `layers` of `run` and the plan's report.
    fn finish(&self, run: &PlanRun, mut layers: Vec<Screened>) -> Result<Plan, PlanError> {
        let (poses, options) = (&run.poses, &run.options);
        let path = self.choose(poses, &mut layers, options)?;
        let mut waypoints: Vec<PlannedWaypoint> = Vec::with_capacity(poses.len());
        let mut rejected_all = Rejections::default();
        for (k, (dense, layer)) in poses.iter().zip(&layers).enumerate() {
            rejected_all.merge(&layer.rejected);
            let previous = waypoints.last().map(|w| w.robots.map(Vec3::from));
            let chosen = &layer.candidates[path[k]];
            waypoints.push(self.report(
                k,
                dense,
                chosen,
                options.metric,
                previous.as_ref(),
                options.samples,
                layer,
            ));
        }
        Ok(Plan {
            metric: options.metric,
            seed: options.seed,
            samples_per_waypoint: options.samples,
            trajectory_waypoints: run.trajectory_waypoints,
            totals: totals(&waypoints, rejected_all),
            waypoints,
        })
    }

    /// Maps every sample through the inverse problem and keeps those in Q_M and stable,
    /// counting the rejections.
    /// Once `cancel` is set, the batches not yet started are skipped (the result is then
    /// incomplete and must be discarded).
    fn screen(&self, pose: &Pose, params: &[[f64; 3]], cancel: &AtomicBool) -> Screened {
        let inverse = InverseAtPose::new(&self.payload, pose);
        let parts: Vec<Screened> = params
            .par_chunks(CHUNK)
            .map(|chunk| {
                if cancel.load(Ordering::Relaxed) {
                    Screened::default()
                } else {
                    self.screen_chunk(&inverse, pose, chunk)
                }
            })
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
            let mut frequency_hz = f64::NAN;
            if violations.is_empty() {
                let mode = lowest_mode(&self.payload, pose, &sol.robots_m, &sol.tensions_n);
                check_stability(mode.eig_min, &mut violations);
                frequency_hz = mode.frequency_hz;
            }
            // A stable equilibrium has a finite lowest frequency (Z^T M Z is positive
            // definite for a validated payload); anything else is not a candidate.
            if violations.is_empty() && !frequency_hz.is_finite() {
                violations.push(Violation::Unstable { eig_min: f64::NAN });
            }
            if violations.is_empty() {
                out.candidates.push(Candidate {
                    params: p,
                    robots_m: sol.robots_m,
                    cone_margin: sol.cone.margin,
                    frequency_hz,
                });
            } else {
                out.rejected
                    .add_sample(violations.iter().map(Violation::kind));
            }
        }
        out
    }

    /// The candidate per pose on the best path within the step bound (see the module
    /// documentation); counts each pose's candidates out of reach as `robot_step` rejections.
    fn choose(
        &self,
        poses: &[DensePose],
        layers: &mut [Screened],
        options: &PlanOptions,
    ) -> Result<Vec<usize>, PlanError> {
        let metric = options.metric;
        let bound = self.config.planner.max_robot_step_m;
        let nodes: Vec<Vec<Node>> = layers
            .iter()
            .map(|l| {
                l.candidates
                    .iter()
                    .map(|c| Node {
                        robots_m: c.robots_m,
                        cost: match metric {
                            Metric::Distance => 0.0,
                            Metric::Frequency => -c.frequency_hz,
                        },
                    })
                    .collect()
            })
            .collect();
        let edge = match metric {
            Metric::Distance => EdgeCost::Distance,
            Metric::Frequency => EdgeCost::Zero,
        };
        let paths = match Paths::search(&nodes, bound, edge) {
            Ok(p) => p,
            Err(dead) => {
                let k = dead.layer;
                let layer = &mut layers[k];
                let feasible = layer.candidates.len();
                layer.rejected.add_count(ViolationKind::RobotStep, feasible);
                return Err(PlanError::NoCandidateWithinStep {
                    pose: PoseRef::of(k, &poses[k]),
                    samples: options.samples,
                    feasible,
                    max_robot_step_m: bound,
                    rejected: Box::new(layer.rejected),
                });
            }
        };
        for (k, layer) in layers.iter_mut().enumerate() {
            let out_of_reach = paths.reachable(k).iter().filter(|&&r| !r).count();
            layer
                .rejected
                .add_count(ViolationKind::RobotStep, out_of_reach);
        }
        let first = &layers[0].candidates;
        // Candidates of the first pose with a path to the end, in order of preference.
        let better = |a: usize, b: usize| -> bool {
            let (ca, cb) = (paths.cost_from(a), paths.cost_from(b));
            let (ma, mb) = (first[a].cone_margin, first[b].cone_margin);
            let by_margin = ma.total_cmp(&mb).reverse().then(ca.total_cmp(&cb));
            let by_cost = ca.total_cmp(&cb).then(ma.total_cmp(&mb).reverse());
            let order = match metric {
                Metric::Distance => by_margin,
                Metric::Frequency => by_cost,
            };
            order.then(a.cmp(&b)).is_lt()
        };
        let start = (0..first.len())
            .filter(|&i| paths.cost_from(i).is_finite())
            .reduce(|best, i| if better(i, best) { i } else { best })
            .expect("the last pose is reachable, so some start has a path to it");
        Ok(paths.path_from(start))
    }

    #[allow(clippy::too_many_arguments)]
    fn report(
        &self,
        index: usize,
        dense: &DensePose,
        cand: &Candidate,
        metric: Metric,
        previous: Option<&[Vec3; 3]>,
        samples_tried: usize,
        layer: &Screened,
    ) -> PlannedWaypoint {
        let pose = dense.pose.to_pose();
        let sol = *InverseAtPose::new(&self.payload, &pose)
            .solve(&InverseParams::from_array(cand.params))
            .solution()
            .expect("the candidate was solved from the same input");
        let st = stability(&self.payload, &pose, &sol.robots_m, &sol.tensions_n);
        let step_m = match previous {
            Some(prev) => [0, 1, 2].map(|i| (sol.robots_m[i] - prev[i]).norm()),
            None => [0.0; 3],
        };
        let (selection, metric_value) = match (metric, previous) {
            (Metric::Distance, None) => (Selection::MaxConeMargin, None),
            (Metric::Distance, Some(prev)) => (
                Selection::MinDistance,
                Some(configuration_distance(&sol.robots_m, prev)),
            ),
            (Metric::Frequency, _) => (Selection::MaxFrequency, Some(-cand.frequency_hz)),
        };
        let out_of_reach = layer.rejected.count(ViolationKind::RobotStep);
        PlannedWaypoint {
            index,
            trajectory_waypoint: dense.trajectory_waypoint,
            trajectory_s: dense.trajectory_s,
            pose: dense.pose,
            time_s: dense.time_s,
            speed_m_s: dense.speed_m_s,
            params: cand.params,
            robots: sol.robots_m.map(|q| [q.x, q.y, q.z]),
            attachments: sol.attachments_m.map(|p| [p.x, p.y, p.z]),
            tensions: sol.tensions_n,
            residual: sol.residual(&self.payload, &pose),
            cone_margin: sol.cone.margin,
            eta: sol.cone.eta,
            eig_min: st.eig_min(),
            hessian_eigenvalues: st.eigenvalues,
            natural_frequencies_hz: st.natural_frequencies_hz,
            metric_value,
            selection,
            step_m,
            samples_tried,
            samples_accepted: layer.candidates.len() - out_of_reach,
            rejected: layer.rejected,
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

fn check_options(options: &PlanOptions, poses: usize) -> Result<(), PlanError> {
    if options.samples == 0 || options.samples > MAX_SAMPLES {
        return Err(PlanError::Options {
            field: "samples",
            reason: format!("must be in 1..={MAX_SAMPLES}, got {}", options.samples),
        });
    }
    let total = options.samples.saturating_mul(poses);
    if total > MAX_TOTAL_SAMPLES {
        return Err(PlanError::Options {
            field: "samples",
            reason: format!(
                "{} samples x {poses} planned poses = {total} exceeds {MAX_TOTAL_SAMPLES} in all",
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

/// The `n` samples of pose `k`: uniform in `param_min..param_max`, from ChaCha8 seeded with
/// `seed` on stream `k` (the free parameters (x1^, y1^, y2^), dimensionless). The planner's own
/// stream, public so that a check can replay it.
pub fn sample_params(cfg: &PlannerConfig, seed: u64, k: usize, n: usize) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k as u64);
    (0..n)
        .map(|_| [0, 1, 2].map(|j| rng.random_range(cfg.param_min[j]..cfg.param_max[j])))
        .collect()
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
    let lowest = |w: &PlannedWaypoint| w.natural_frequencies_hz[0];
    PlanTotals {
        path_length,
        total_path_length: path_length.iter().sum(),
        max_robot_step_m: waypoints.iter().flat_map(|w| w.step_m).fold(0.0, f64::max),
        min_cone_margin: min(|w| w.cone_margin),
        min_eig_min: min(|w| w.eig_min),
        min_natural_frequency_hz: min(lowest),
        mean_natural_frequency_hz: waypoints.iter().map(lowest).sum::<f64>()
            / waypoints.len() as f64,
        max_tension: waypoints
            .iter()
            .flat_map(|w| w.tensions)
            .fold(0.0, f64::max),
        samples_tried: waypoints.iter().map(|w| w.samples_tried).sum(),
        samples_accepted: waypoints.iter().map(|w| w.samples_accepted).sum(),
        rejected,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::search::within_step;

    /// D of `c` after `prev` under `metric`.
    fn d(metric: Metric, c: &Candidate, prev: Option<&Candidate>) -> f64 {
        match metric {
            Metric::Distance => {
                prev.map_or(0.0, |p| configuration_distance(&c.robots_m, &p.robots_m))
            }
            Metric::Frequency => -c.frequency_hz,
        }
    }

    /// The pose-by-pose choice: the first pose by the metric's start rule, then at each pose
    /// the best D within the bound of the previous choice; `None` when it dead-ends.
    fn greedy(metric: Metric, layers: &[Screened], bound: f64) -> Option<f64> {
        let first = &layers[0].candidates;
        let start = first.iter().max_by(|a, b| match metric {
            Metric::Distance => a.cone_margin.total_cmp(&b.cone_margin),
            Metric::Frequency => a.frequency_hz.total_cmp(&b.frequency_hz),
        })?;
        let (mut prev, mut total) = (*start, d(metric, start, None));
        for l in &layers[1..] {
            let next = l
                .candidates
                .iter()
                .filter(|c| within_step(&prev.robots_m, &c.robots_m, bound))
                .min_by(|a, b| d(metric, a, Some(&prev)).total_cmp(&d(metric, b, Some(&prev))))?;
            total += d(metric, next, Some(&prev));
            prev = *next;
        }
        Some(total)
    }

    /// The default lab's planner, the `rotate120` example and 300 samples a pose for the
    /// distance metric, drawn with `seed`.
    fn rotate120(seed: u64) -> (Config, Planner, Trajectory, PlanOptions) {
        let config = Config::default();
        let planner = Planner::new(&config);
        let t = Trajectory::example("rotate120").unwrap();
        let options = PlanOptions {
            metric: Metric::Distance,
            samples: 300,
            seed,
        };
        (config, planner, t, options)
    }

    #[test]
    fn progress_rises_to_one_and_a_cancelled_plan_stops() {
        let (config, planner, t, options) = rotate120(1);
        let never = AtomicBool::new(false);
        let mut seen = Vec::new();
        let plan = planner
            .plan_with(&t, &options, &mut |p| seen.push(p), &never)
            .unwrap();
        assert_eq!(plan, planner.plan(&t, &options).unwrap());
        // One report per screened pose, then 1 once the search made the plan.
        assert_eq!(seen.len(), plan.waypoints.len() + 1);
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "{seen:?}");
        assert!((seen[seen.len() - 2] - SCREENING_SHARE).abs() < 1e-12);
        assert_eq!(seen.last(), Some(&1.0));

        let cancel = AtomicBool::new(false);
        let mut reports = 0;
        let stop_after_three = &mut |_| {
            reports += 1;
            if reports == 3 {
                cancel.store(true, Ordering::Relaxed);
            }
        };
        let e = planner
            .plan_with(&t, &options, stop_after_three, &cancel)
            .unwrap_err();
        assert_eq!(e, PlanError::Cancelled { pose: 3 });
        assert_eq!(reports, 3);

        // Set during a pose's screening, the flag skips the batches not yet started.
        let pose = densify(&t, &config).unwrap()[0].pose.to_pose();
        let params = sample_params(&config.planner, 1, 0, 2000);
        let skipped = planner.screen(&pose, &params, &AtomicBool::new(true));
        assert!(skipped.candidates.is_empty());
        assert_eq!(skipped.rejected, Rejections::default());
        assert!(!planner.screen(&pose, &params, &never).candidates.is_empty());
    }

    #[test]
    fn a_run_counts_its_poses_samples_and_screened_poses() {
        let (config, planner, t, options) = rotate120(1);
        let mut run = planner.start(&t, &options).unwrap();
        let poses = densify(&t, &config).unwrap().len();
        assert!(poses > 1, "{poses}");
        assert_eq!(run.poses(), poses);
        assert_eq!(run.samples(), 300);
        let never = AtomicBool::new(false);
        for k in 0..poses {
            assert_eq!(run.screened(), k);
            planner.step(&mut run, &never).unwrap();
        }
        assert_eq!(run.screened(), poses);
        assert!(matches!(planner.step(&mut run, &never), Ok(Step::Done(_))));
        // The planner keeps the configuration it was made for.
        let mut other = Config::default();
        other.planner.samples = 123;
        assert_eq!(Planner::new(&other).config(), &other);
    }

    #[test]
    fn the_total_sample_bound_is_inclusive_and_the_sampling_box_must_have_a_finite_width() {
        let options = |samples| PlanOptions {
            metric: Metric::Distance,
            samples,
            seed: 1,
        };
        // MAX_SAMPLES x 200 poses is exactly MAX_TOTAL_SAMPLES: allowed; one pose more is not.
        assert_eq!(MAX_SAMPLES * 200, MAX_TOTAL_SAMPLES);
        assert_eq!(check_options(&options(MAX_SAMPLES), 200), Ok(()));
        assert!(check_options(&options(MAX_SAMPLES), 201).is_err());
        // Both bounds finite but the width overflows to infinity: refused.
        let mut cfg = Config::default().planner;
        assert_eq!(check_sampling_box(&cfg), Ok(()));
        (cfg.param_min[2], cfg.param_max[2]) = (-1e308, 1e308);
        let e = check_sampling_box(&cfg).unwrap_err();
        assert!(e.to_string().contains("parameter 2"), "{e}");
    }

    #[test]
    fn a_waypoints_accepted_samples_are_its_feasible_ones_within_the_step_bound() {
        // rotate120 with 300 samples: some feasible samples of most poses are out of reach
        // of every path (robot_step).
        let (config, planner, t, options) = rotate120(7);
        let plan = planner.plan(&t, &options).unwrap();
        let never = AtomicBool::new(false);
        let mut out_of_reach = 0;
        for (k, w) in plan.waypoints.iter().enumerate() {
            let params = sample_params(&config.planner, options.seed, k, options.samples);
            let feasible = planner
                .screen(&w.pose.to_pose(), &params, &never)
                .candidates
                .len();
            let step = w.rejected.count(ViolationKind::RobotStep);
            assert_eq!(w.samples_accepted + step, feasible, "waypoint {k}");
            out_of_reach += step;
        }
        assert!(out_of_reach > 0);
    }

    #[test]
    fn the_search_is_never_worse_than_greedy_which_can_dead_end() {
        // Measured with 2000 samples, seeds 1-20: greedy dead-ends on the circle's distance
        // plan for 2 seeds, and where it does not, its sum of D is larger for every seed and
        // example of the distance metric (circle 7.26 vs 6.60 m, line 3.87 vs 3.57 m,
        // rotate120 5.41 vs 5.08 m on average) and for 15 of 20 circle frequency plans.
        let config = Config::default();
        let planner = Planner::new(&config);
        let bound = config.planner.max_robot_step_m;
        let mut dead_ends = Vec::new();
        for (name, metric, seeds) in [
            ("circle", Metric::Distance, 1..=20u64),
            ("circle", Metric::Frequency, 1..=3),
            ("line", Metric::Distance, 1..=3),
            ("rotate120", Metric::Frequency, 1..=3),
        ] {
            let t = Trajectory::example(name).unwrap();
            let poses = densify(&t, &config).unwrap();
            for seed in seeds {
                let mut layers: Vec<Screened> = poses
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        planner.screen(
                            &p.pose.to_pose(),
                            &sample_params(&config.planner, seed, k, 2000),
                            &AtomicBool::new(false),
                        )
                    })
                    .collect();
                let by_greedy = greedy(metric, &layers, bound);
                let options = PlanOptions {
                    metric,
                    samples: 2000,
                    seed,
                };
                let path = planner.choose(&poses, &mut layers, &options).unwrap();
                let by_search: f64 = path
                    .iter()
                    .enumerate()
                    .map(|(k, &i)| {
                        let prev = k.checked_sub(1).map(|j| &layers[j].candidates[path[j]]);
                        d(metric, &layers[k].candidates[i], prev)
                    })
                    .sum();
                match by_greedy {
                    Some(g) => assert!(
                        by_search <= g + 1e-9,
                        "{name} seed {seed}: {by_search} > {g}"
                    ),
                    None => dead_ends.push((name, metric, seed)),
                }
            }
        }
        assert!(!dead_ends.is_empty(), "greedy never dead-ended");
        println!("greedy dead-ends: {dead_ends:?}");
    }
}
