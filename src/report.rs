//! `skyhook report`: the paper's experiments flown in lockstep (the ground station and the
//! simulator in one process on the virtual clock, over in-memory MAVLink: no UDP, no real time)
//! and reported as JSON and as one self-contained HTML page with inline SVG plots.
//!
//! - **Table 1** (Sect. 6.2.1): the circle with the lab's realism, one trial per simulator seed
//!   (1..=N); per trial the robots' cross-track and along-track RMS errors and the payload's
//!   centre-of-mass and orientation RMS errors against its reference; mean and standard
//!   deviation beside the paper's six trials.
//! - **Fig. 5** (Sect. 6.2.2): `line` planned with each metric, the simulator's realism off; when
//!   the executor's progress reaches the middle of the line the same impulse (horizontal, +x,
//!   through the centre of mass) hits the payload. Deviation = distance of the payload's centre
//!   of mass from its reference at the same progress; peak, settling time (from the impulse until
//!   the deviation stays within [`SETTLE_BAND_M`] of its pre-impulse mean for
//!   [`SETTLE_HOLD_S`]) and whether a failsafe tripped.
//! - **Fig. 6** (Sect. 6.2.3): `rotate120` with the lab's realism; the nine cone coordinates of
//!   the measured robots' equilibrium at every control step, their minimum, the final yaw error.
//! - **Frequency check**: the robots pinned, the payload displaced 1 cm along its lowest mode and
//!   released: the measured frequency against the predicted one (see [`frequency_check`]).
//!
//! The flights run in parallel (rayon); each is deterministic for its inputs.

mod plots;

use crate::config::Config;
use crate::frames::rotation_angle_between;
use crate::gateway::executor::StepView;
use crate::gateway::mission::{MissionError, MissionPhase, MissionStatus};
use crate::gateway::outcome::HoldReason;
use crate::lockstep::{Lockstep, LockstepError, plan_example, start_of};
use crate::mechanics::stability::stability;
use crate::mechanics::{DirectSolver, Payload, Pose, Vec3};
use crate::planning::{Metric, Plan, PlanError};
use firmware_sim::SimConfig;
use nalgebra::{UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;

/// Default impulse of Fig. 5 (N s).
pub const DEFAULT_IMPULSE_N_S: f64 = 0.05;
/// The impulse is a constant force for this long (s).
pub const IMPULSE_DURATION_S: f64 = 0.01;
/// Fig. 5's settling band around the pre-impulse mean deviation (m).
pub const SETTLE_BAND_M: f64 = 0.02;
/// Fig. 5's settling: the deviation must stay in the band this long (s).
pub const SETTLE_HOLD_S: f64 = 2.0;
/// The pre-impulse mean deviation is taken over this long before the impulse (s).
pub const PRE_IMPULSE_S: f64 = 2.0;
/// The paper's Table 1 (robot error m, payload CoM error m, orientation error deg), trials 1-6.
pub const PAPER_TABLE1: [[f64; 3]; 6] = [
    [0.095, 0.075, 4.13],
    [0.102, 0.087, 3.95],
    [0.106, 0.084, 4.32],
    [0.103, 0.089, 3.74],
    [0.098, 0.086, 4.05],
    [0.087, 0.067, 2.89],
];
/// Displacement of the frequency check: the largest attachment-point displacement (m).
pub const CHECK_DISPLACEMENT_M: f64 = 0.01;
/// The frequency check measures over at least this many periods.
pub const CHECK_PERIODS: usize = 10;

/// Why the report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// An example did not plan.
    #[error("planning `{example}` ({metric}): {source}")]
    Plan {
        /// The example.
        example: &'static str,
        /// The metric's name.
        metric: &'static str,
        /// Why.
        source: PlanError,
    },
    /// A lockstep loop did not start.
    #[error("flight `{flight}`: {source}")]
    Lockstep {
        /// The flight.
        flight: String,
        /// Why (boxed: the simulator's and the station's errors are large).
        source: Box<LockstepError>,
    },
    /// A mission could not be started.
    #[error("flight `{flight}`: {source}")]
    Mission {
        /// The flight.
        flight: String,
        /// Why.
        source: MissionError,
    },
    /// The frequency check could not be set up.
    #[error("frequency check: {0}")]
    FrequencyCheck(String),
    /// Writing the report's files failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Encoding the JSON failed.
    #[error("encoding report.json: {0}")]
    Json(#[from] serde_json::Error),
}

/// What to run.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Table 1 trials (simulator seeds 1..=trials), at least 1.
    pub trials: usize,
    /// The lab's realism (Table 1, Fig. 6), e.g. `config/sim-lab.toml`; its seed is replaced
    /// per trial.
    pub lab_sim: SimConfig,
    /// Fig. 5's impulse (N s).
    pub impulse_n_s: f64,
    /// Where the flights' tlogs go (removed afterwards).
    pub scratch_dir: String,
}

/// Told how the report advances (the CLI draws a progress bar from it).
pub trait Progress: Sync {
    /// The work ahead, in simulated seconds over all flights (an estimate).
    fn planned(&self, total_s: u64);
    /// `seconds` more simulated seconds were flown.
    fn flown(&self, seconds: u64);
    /// A job finished.
    fn finished(&self, what: &str);
}

/// A [`Progress`] that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Quiet;

impl Progress for Quiet {
    fn planned(&self, _: u64) {}
    fn flown(&self, _: u64) {}
    fn finished(&self, _: &str) {}
}

/// One control step of a flight while following, as the executor computed it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSample {
    /// Time since following began (s).
    pub t_s: f64,
    /// Progress s* along the plan.
    pub progress_s: f64,
    /// Measured robot positions (m).
    pub robots_m: [Vec3; 3],
    /// The time-indexed reference configuration q(s_ref) (m).
    pub references_m: [Vec3; 3],
    /// Measured payload pose.
    pub payload: Pose,
    /// The payload's reference at s*: the equilibrium of q(s*).
    pub desired: Pose,
    /// Robot cross-track errors (m).
    pub cross_track_m: [f64; 3],
    /// Robot along-track errors (m).
    pub along_track_m: [f64; 3],
    /// The nine cone coordinates of the measured robots' equilibrium (`None` when not rigid).
    pub eta: Option<[[f64; 3]; 3]>,
    /// Estimated cable tensions (N).
    pub tensions_n: [f64; 3],
}

impl StepSample {
    /// Distance of the payload's centre of mass from its reference (m).
    pub fn com_error_m(&self) -> f64 {
        (self.payload.position_m - self.desired.position_m).norm()
    }

    /// Angle between the payload's attitude and its reference (deg).
    pub fn orientation_error_deg(&self) -> f64 {
        rotation_angle_between(&self.payload.world_from_body, &self.desired.world_from_body)
            .to_degrees()
    }

    /// The smallest of the nine cone coordinates (NaN when the equilibrium was not rigid).
    pub fn min_eta(&self) -> f64 {
        self.eta.map_or(f64::NAN, |e| {
            e.iter().flatten().copied().fold(f64::INFINITY, f64::min)
        })
    }
}

/// A flown mission: its final status and every control step while following.
#[derive(Debug, Clone)]
pub struct Flight {
    /// The mission's final status (phase, metrics, events).
    pub status: MissionStatus,
    /// One sample per control step while following.
    pub samples: Vec<StepSample>,
    /// When the impulse was applied (s since following began), if one was.
    pub impulse_at_s: Option<f64>,
    /// The plan flown.
    pub plan: Arc<Plan>,
}

impl Flight {
    /// True when a team failsafe ended the mission.
    pub fn failsafe(&self) -> bool {
        self.status.phase == MissionPhase::Failsafe
    }
}

/// An impulse on the payload, applied once the executor's progress reaches `at_progress_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impulse {
    /// Progress s at which it fires.
    pub at_progress_s: f64,
    /// The impulse (N s, W), through the centre of mass.
    pub impulse_n_s: Vector3<f64>,
}

/// What to fly.
#[derive(Debug, Clone)]
pub struct FlightSpec<'a> {
    /// The mission's name (also its tlog directory under `scratch_dir`).
    pub name: String,
    /// The lab.
    pub config: &'a Config,
    /// The simulator's settings.
    pub sim: SimConfig,
    /// The plan.
    pub plan: Arc<Plan>,
    /// An impulse on the payload, if any.
    pub impulse: Option<Impulse>,
    /// Where the tlog goes (removed afterwards).
    pub scratch_dir: &'a str,
    /// Most simulated seconds to fly.
    pub max_s: f64,
}

impl<'a> FlightSpec<'a> {
    /// A flight of `plan` given twice the time its mission should take.
    pub fn new(
        name: String,
        config: &'a Config,
        sim: SimConfig,
        plan: Arc<Plan>,
        impulse: Option<Impulse>,
        scratch_dir: &'a str,
    ) -> FlightSpec<'a> {
        FlightSpec {
            name,
            config,
            sim,
            max_s: 2.0 * expected_s(&plan, config),
            plan,
            impulse,
            scratch_dir,
        }
    }
}

/// Flies `spec.plan` in lockstep until the mission ends (at most `spec.max_s` simulated
/// seconds), recording every control step while following.
pub fn fly(spec: FlightSpec<'_>, progress: &dyn Progress) -> Result<Flight, ReportError> {
    let FlightSpec {
        name,
        config,
        sim,
        plan,
        impulse,
        scratch_dir,
        max_s,
    } = spec;
    let name = name.as_str();
    let lockstep_err = |source| ReportError::Lockstep {
        flight: name.to_string(),
        source: Box::new(source),
    };
    let tlog_dir = Path::new(scratch_dir).join(name).display().to_string();
    let mut ls =
        Lockstep::new(config.clone(), sim, start_of(&plan), &tlog_dir).map_err(lockstep_err)?;
    ls.connect(5.0).map_err(lockstep_err)?;
    let mission_err = |source| ReportError::Mission {
        flight: name.to_string(),
        source,
    };
    ls.station
        .start_mission(name.to_string(), plan.clone())
        .map_err(mission_err)?;
    let mut rec = Recorder::new(impulse);
    let mut last_whole_s = 0u64;
    ls.run(max_s, |l| {
        rec.observe(l);
        let whole = l.sim.time_s() as u64;
        if whole > last_whole_s {
            progress.flown(whole - last_whole_s);
            last_whole_s = whole;
        }
        l.station.mission_active()
    });
    let status = ls
        .station
        .mission()
        .ok_or_else(|| mission_err(MissionError::NotActive(name.to_string())))?;
    std::fs::remove_dir_all(&tlog_dir).ok();
    progress.finished(name);
    Ok(Flight {
        status,
        samples: rec.samples,
        impulse_at_s: rec.impulse_at_s,
        plan,
    })
}

/// Samples the executor's view once per control step and fires the impulse.
struct Recorder {
    impulse: Option<Impulse>,
    impulse_at_s: Option<f64>,
    following_since_s: Option<f64>,
    last_step_s: f64,
    samples: Vec<StepSample>,
}

impl Recorder {
    fn new(impulse: Option<Impulse>) -> Recorder {
        Recorder {
            impulse,
            impulse_at_s: None,
            following_since_s: None,
            last_step_s: f64::NEG_INFINITY,
            samples: Vec::new(),
        }
    }

    fn observe(&mut self, l: &mut Lockstep) {
        if l.station.mission_phase() != Some(MissionPhase::Following) {
            return;
        }
        let Some(view) = l.station.step_view() else {
            return;
        };
        let Some(t) = view.time_s.filter(|&t| t > self.last_step_s) else {
            return;
        };
        self.last_step_s = t;
        let since = *self.following_since_s.get_or_insert(t);
        let Some(sample) = sample_of(view, l, t - since) else {
            return;
        };
        if let Some(imp) = self.impulse
            && self.impulse_at_s.is_none()
            && sample.progress_s >= imp.at_progress_s
        {
            let force = imp.impulse_n_s / IMPULSE_DURATION_S;
            l.sim
                .apply_payload_pulse(force, Vector3::zeros(), IMPULSE_DURATION_S);
            self.impulse_at_s = Some(sample.t_s);
        }
        self.samples.push(sample);
    }
}

fn sample_of(view: &StepView, l: &Lockstep, t_s: f64) -> Option<StepSample> {
    let mocap = l.station.mocap();
    let payload = mocap.payload()?.pose();
    let mut robots_m = [Vec3::zeros(); 3];
    for (i, r) in robots_m.iter_mut().enumerate() {
        *r = mocap.robot(i)?.position_m;
    }
    let desired = view.desired_payload?.to_pose();
    Some(StepSample {
        t_s,
        progress_s: view.progress_s?,
        robots_m,
        references_m: view.robot_references_m?,
        payload,
        desired,
        cross_track_m: view.robot_cross_track_m.unwrap_or([0.0; 3]),
        along_track_m: view.robot_along_track_m.unwrap_or([0.0; 3]),
        eta: view
            .equilibrium
            .filter(|e| e.margin.is_finite())
            .map(|e| e.eta),
        tensions_n: view.tensions_n?,
    })
}

/// The four columns of Table 1 (the along-track error is ours: the paper has none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Columns {
    /// RMS cross-track robot error (m).
    pub robot_rms_m: f64,
    /// RMS along-track robot error (m).
    pub robot_along_track_rms_m: f64,
    /// RMS payload centre-of-mass error (m).
    pub payload_com_rms_m: f64,
    /// RMS payload orientation error (deg).
    pub payload_orientation_rms_deg: f64,
}

impl Columns {
    fn to_array(self) -> [f64; 4] {
        [
            self.robot_rms_m,
            self.robot_along_track_rms_m,
            self.payload_com_rms_m,
            self.payload_orientation_rms_deg,
        ]
    }

    fn from_array(a: [f64; 4]) -> Columns {
        Columns {
            robot_rms_m: a[0],
            robot_along_track_rms_m: a[1],
            payload_com_rms_m: a[2],
            payload_orientation_rms_deg: a[3],
        }
    }
}

/// The paper's columns (it reports no along-track error).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperColumns {
    /// Robot error (m).
    pub robot_rms_m: f64,
    /// Payload centre-of-mass error (m).
    pub payload_com_rms_m: f64,
    /// Payload orientation error (deg).
    pub payload_orientation_rms_deg: f64,
}

/// One circle trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trial {
    /// The simulator's seed.
    pub seed: u64,
    /// Its errors.
    #[serde(flatten)]
    pub columns: Columns,
    /// The mission completed (no failsafe, no timeout).
    pub completed: bool,
    /// Why the team held, if it did.
    pub failsafe_reason: Option<HoldReason>,
    /// Time following the plan (s).
    pub duration_s: f64,
    /// Smallest cone margin of the measured robots' equilibrium.
    pub min_cone_margin: Option<f64>,
    /// Largest estimated tension (N).
    pub max_tension_n: f64,
}

/// Table 1: the trials, their mean and standard deviation, the paper's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table1 {
    /// One per seed.
    pub trials: Vec<Trial>,
    /// Mean per column.
    pub mean: Columns,
    /// Sample standard deviation per column (0 for one trial).
    pub std: Columns,
    /// The paper's six trials: mean per column.
    pub paper_mean: PaperColumns,
    /// The paper's six trials: sample standard deviation per column.
    pub paper_std: PaperColumns,
}

/// Mean and sample standard deviation of each column of `rows`.
fn mean_std<const N: usize>(rows: &[[f64; N]]) -> ([f64; N], [f64; N]) {
    let n = rows.len().max(1) as f64;
    let mean: [f64; N] = std::array::from_fn(|k| rows.iter().map(|r| r[k]).sum::<f64>() / n);
    let std: [f64; N] = std::array::from_fn(|k| {
        if rows.len() < 2 {
            return 0.0;
        }
        let ss: f64 = rows.iter().map(|r| (r[k] - mean[k]).powi(2)).sum();
        (ss / (n - 1.0)).sqrt()
    });
    (mean, std)
}

impl Table1 {
    fn new(trials: Vec<Trial>) -> Table1 {
        let rows: Vec<[f64; 4]> = trials.iter().map(|t| t.columns.to_array()).collect();
        let (mean, std) = mean_std(&rows);
        let (pm, ps) = mean_std(&PAPER_TABLE1);
        let paper = |a: [f64; 3]| PaperColumns {
            robot_rms_m: a[0],
            payload_com_rms_m: a[1],
            payload_orientation_rms_deg: a[2],
        };
        Table1 {
            trials,
            mean: Columns::from_array(mean),
            std: Columns::from_array(std),
            paper_mean: paper(pm),
            paper_std: paper(ps),
        }
    }
}

fn trial_of(seed: u64, f: &Flight) -> Trial {
    let m = &f.status.metrics;
    Trial {
        seed,
        columns: Columns {
            robot_rms_m: m.robot_rms_m,
            robot_along_track_rms_m: m.robot_along_track_rms_m,
            payload_com_rms_m: m.payload_com_rms_m,
            payload_orientation_rms_deg: m.payload_orientation_rms_deg,
        },
        completed: f.status.phase == MissionPhase::Completed,
        failsafe_reason: f.status.hold_reason.clone(),
        duration_s: m.duration_s,
        min_cone_margin: m.min_cone_margin,
        max_tension_n: m.max_tension_n,
    }
}

/// Fig. 5 for one plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fig5Plan {
    /// The plan's lowest natural frequency over its waypoints (Hz).
    pub min_natural_frequency_hz: f64,
    /// The plan's natural frequencies at the waypoint nearest the impulse (Hz, ascending).
    pub natural_frequencies_at_impulse_hz: [f64; 3],
    /// Largest deviation after the impulse (m).
    pub peak_deviation_m: f64,
    /// From the impulse until the deviation stays within [`SETTLE_BAND_M`] of its pre-impulse
    /// mean for [`SETTLE_HOLD_S`] (s); `None` if it never did before the flight ended.
    pub settling_time_s: Option<f64>,
    /// Mean deviation over [`PRE_IMPULSE_S`] before the impulse (m).
    pub pre_impulse_mean_m: f64,
    /// The largest robot cross-track error after the impulse (m).
    pub robot_peak_deviation_m: f64,
    /// Settling time of the robots' largest cross-track error by the same rule (s).
    pub robot_settling_time_s: Option<f64>,
    /// The same impulse on the passive payload, the robots pinned at their measured positions
    /// at the impulse: peak deviation (m).
    pub pinned_peak_deviation_m: f64,
    /// ... and its settling time by the same rule (s).
    pub pinned_settling_time_s: Option<f64>,
    /// When the impulse hit, since following began (s); `None` if the progress never reached it.
    pub impulse_at_s: Option<f64>,
    /// A team failsafe tripped.
    pub failsafe: bool,
    /// Why, if it did.
    pub failsafe_reason: Option<HoldReason>,
}

/// The robots' position loop (PID on each vehicle's mass), as a second-order system.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PositionLoop {
    /// Undamped natural frequency sqrt(kp / m) (Hz).
    pub natural_frequency_hz: f64,
    /// Damping ratio kd / (2 sqrt(kp m)).
    pub damping_ratio: f64,
    /// Its 2% settling time 4 / (zeta omega) (s).
    pub settling_time_s: f64,
}

/// Fig. 5: the same impulse on the distance and on the frequency plan of `line`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fig5 {
    /// The impulse (N s, horizontal along +x, through the centre of mass).
    pub impulse_n_s: f64,
    /// The distance plan.
    pub distance: Fig5Plan,
    /// The frequency plan.
    pub frequency: Fig5Plan,
    /// Which plan settles faster (`None` on a tie or when either never settled).
    pub faster: Option<Metric>,
    /// The slower settling time over the faster one (`None` when the faster one never left the
    /// band: settling time 0).
    pub settling_ratio: Option<f64>,
    /// The robots' own position loop.
    pub position_loop: PositionLoop,
    /// The finding in words (which settles faster, by what ratio, why).
    pub finding: String,
}

/// Settling of `series` (time, value) after `t0`: the first time from which every sample for
/// `hold_s` lies within `band` of `centre`, minus `t0`. `None` if none did before the series
/// ended.
pub fn settling_time(
    series: &[(f64, f64)],
    t0: f64,
    centre: f64,
    band: f64,
    hold_s: f64,
) -> Option<f64> {
    let after: Vec<&(f64, f64)> = series.iter().filter(|(t, _)| *t >= t0).collect();
    let end = after.last()?.0;
    let mut start: Option<f64> = None;
    for &&(t, v) in &after {
        if (v - centre).abs() > band {
            start = None;
            continue;
        }
        let s = *start.get_or_insert(t);
        if t - s >= hold_s {
            return Some(s - t0);
        }
    }
    let _ = end;
    None
}

impl Fig5Plan {
    /// Fig. 5's figures of one flight (see [`Fig5Plan`]), with the passive counterfactual: the
    /// same impulse with the robots pinned where they were at the impulse.
    pub fn of(f: &Flight, config: &Config, impulse_n_s: f64) -> Result<Fig5Plan, ReportError> {
        let mut out = fig5_plan(f);
        let Some(at) = f.samples.iter().find(|s| Some(s.t_s) == f.impulse_at_s) else {
            return Ok(out);
        };
        let hold = f.samples.last().map_or(0.0, |s| s.t_s) - at.t_s;
        let series = pinned_impulse_response(
            config,
            &at.robots_m,
            Vector3::new(impulse_n_s, 0.0, 0.0),
            hold.max(SETTLE_HOLD_S + 1.0),
        )?;
        out.pinned_peak_deviation_m = series.iter().map(|p| p.1).fold(0.0, f64::max);
        out.pinned_settling_time_s = settling_time(&series, 0.0, 0.0, SETTLE_BAND_M, SETTLE_HOLD_S);
        Ok(out)
    }
}

fn fig5_plan(f: &Flight) -> Fig5Plan {
    let dev: Vec<(f64, f64)> = f.samples.iter().map(|s| (s.t_s, s.com_error_m())).collect();
    let robot: Vec<(f64, f64)> = f
        .samples
        .iter()
        .map(|s| (s.t_s, s.cross_track_m.iter().copied().fold(0.0, f64::max)))
        .collect();
    let waypoint = f
        .samples
        .iter()
        .find(|s| Some(s.t_s) == f.impulse_at_s)
        .map_or(0, |s| s.progress_s.round() as usize)
        .min(f.plan.waypoints.len() - 1);
    let mut out = Fig5Plan {
        min_natural_frequency_hz: f.plan.totals.min_natural_frequency_hz,
        natural_frequencies_at_impulse_hz: f.plan.waypoints[waypoint].natural_frequencies_hz,
        peak_deviation_m: f64::NAN,
        settling_time_s: None,
        pre_impulse_mean_m: f64::NAN,
        robot_peak_deviation_m: f64::NAN,
        robot_settling_time_s: None,
        pinned_peak_deviation_m: f64::NAN,
        pinned_settling_time_s: None,
        impulse_at_s: f.impulse_at_s,
        failsafe: f.failsafe(),
        failsafe_reason: f.status.hold_reason.clone().filter(|_| f.failsafe()),
    };
    let Some(t0) = f.impulse_at_s else {
        return out;
    };
    let settle = |series: &[(f64, f64)]| {
        let before: Vec<f64> = series
            .iter()
            .filter(|(t, _)| *t < t0 && *t >= t0 - PRE_IMPULSE_S)
            .map(|(_, v)| *v)
            .collect();
        let mean = before.iter().sum::<f64>() / before.len().max(1) as f64;
        let peak = series
            .iter()
            .filter(|(t, _)| *t >= t0)
            .map(|(_, v)| *v)
            .fold(0.0, f64::max);
        (
            mean,
            peak,
            settling_time(series, t0, mean, SETTLE_BAND_M, SETTLE_HOLD_S),
        )
    };
    let (mean, peak, settling) = settle(&dev);
    out.pre_impulse_mean_m = mean;
    out.peak_deviation_m = peak;
    out.settling_time_s = settling;
    let (_, rpeak, rsettling) = settle(&robot);
    out.robot_peak_deviation_m = rpeak;
    out.robot_settling_time_s = rsettling;
    out
}

impl PositionLoop {
    fn from_config(config: &Config) -> PositionLoop {
        let m = config.vehicle.mass_kg;
        let (kp, kd) = (config.control.pid_kp, config.control.pid_kd);
        let omega = (kp / m).sqrt();
        let zeta = kd / (2.0 * (kp * m).sqrt());
        PositionLoop {
            natural_frequency_hz: omega / (2.0 * std::f64::consts::PI),
            damping_ratio: zeta,
            settling_time_s: 4.0 / (zeta * omega),
        }
    }
}

impl Fig5 {
    /// Fig. 5 from the two flights (distance plan, frequency plan).
    pub fn new(
        impulse_n_s: f64,
        distance: &Flight,
        frequency: &Flight,
        config: &Config,
    ) -> Result<Fig5, ReportError> {
        let d = Fig5Plan::of(distance, config, impulse_n_s)?;
        let f = Fig5Plan::of(frequency, config, impulse_n_s)?;
        let position_loop = PositionLoop::from_config(config);
        let (faster, ratio) = match (d.settling_time_s, f.settling_time_s) {
            (Some(a), Some(b)) if b < a => (Some(Metric::Frequency), (b > 0.0).then(|| a / b)),
            (Some(a), Some(b)) if a < b => (Some(Metric::Distance), (a > 0.0).then(|| b / a)),
            _ => (None, None),
        };
        let finding = fig5_finding(&d, &f, faster, ratio, &position_loop);
        Ok(Fig5 {
            impulse_n_s,
            distance: d,
            frequency: f,
            faster,
            settling_ratio: ratio,
            position_loop,
            finding,
        })
    }
}

fn fig5_finding(
    d: &Fig5Plan,
    f: &Fig5Plan,
    faster: Option<Metric>,
    ratio: Option<f64>,
    pl: &PositionLoop,
) -> String {
    let secs = |s: Option<f64>| {
        s.map_or("never (within the flight)".to_string(), |s| {
            format!("{s:.2} s")
        })
    };
    let head = match (faster, ratio) {
        (Some(m), Some(r)) => format!(
            "The {} plan settles faster, by a factor of {r:.2}.",
            m.name()
        ),
        (Some(m), None) => format!(
            "The {} plan settles faster: its deviation never left the {SETTLE_BAND_M} m band \
             (settling time 0), so there is no finite ratio.",
            m.name()
        ),
        (None, _) if d.settling_time_s.is_some() && f.settling_time_s.is_some() => {
            "Both plans settle equally fast.".to_string()
        }
        (None, _) => "At least one plan did not settle within the flight: no ratio.".to_string(),
    };
    let plan = |name: &str, p: &Fig5Plan| {
        format!(
            "{name} plan: lowest natural frequency {:.3} Hz over the plan, {:.3} Hz at the impulse; \
             peak deviation {:.3} m, settling {}; the robots' largest cross-track error peaks at \
             {:.3} m and settles in {}; the passive payload (robots pinned where they were) peaks \
             at {:.3} m and settles in {}.",
            p.min_natural_frequency_hz,
            p.natural_frequencies_at_impulse_hz[0],
            p.peak_deviation_m,
            secs(p.settling_time_s),
            p.robot_peak_deviation_m,
            secs(p.robot_settling_time_s),
            p.pinned_peak_deviation_m,
            secs(p.pinned_settling_time_s),
        )
    };
    let share = |name: &str, p: &Fig5Plan| match (p.settling_time_s, p.pinned_settling_time_s) {
        (Some(fly), Some(pin)) if fly > pin + 0.05 => format!(
            "{name}: flying settles {:.2} s later than the passive payload: that much the soft \
             loop sets.",
            fly - pin
        ),
        (Some(fly), Some(pin)) if pin > fly + 0.05 => format!(
            "{name}: flying settles {:.2} s sooner than the passive payload: the robots' motion \
             damps the swing, the loop does not slow it.",
            pin - fly
        ),
        (Some(_), None) => format!(
            "{name}: the passive payload never settles within the flight, the flying one does: \
             the robots' motion damps the swing."
        ),
        (Some(_), Some(_)) => format!("{name}: flying and passive settle alike."),
        (None, _) => format!("{name}: the flying payload did not settle within the flight."),
    };
    format!(
        "{head} {} {} The robots' position loop (PID on the vehicle's mass) is a {:.2} Hz \
         second-order system with damping ratio {:.2}, settling in about {:.1} s: softer than the \
         payload's lowest mode. {} {}",
        plan("Distance", d),
        plan("Frequency", f),
        pl.natural_frequency_hz,
        pl.damping_ratio,
        pl.settling_time_s,
        share("Distance plan", d),
        share("Frequency plan", f),
    )
}

/// Fig. 6: the 120 deg turn.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fig6 {
    /// The smallest of the nine cone coordinates of the measured robots' equilibrium over every
    /// control step while following (NaN if some step had no rigid equilibrium).
    pub min_eta: f64,
    /// When that minimum occurred (s since following began).
    pub min_eta_at_s: f64,
    /// Control steps recorded.
    pub control_steps: usize,
    /// Control steps whose measured robots had no rigid equilibrium.
    pub steps_without_equilibrium: usize,
    /// The payload's measured yaw at the end (deg).
    pub final_yaw_deg: f64,
    /// |final yaw - 120 deg| (deg).
    pub final_yaw_error_deg: f64,
    /// RMS payload centre-of-mass error (m).
    pub payload_com_rms_m: f64,
    /// RMS payload orientation error (deg).
    pub payload_orientation_rms_deg: f64,
    /// A team failsafe tripped.
    pub failsafe: bool,
    /// Why the team held, if it did.
    pub failsafe_reason: Option<HoldReason>,
    /// The mission completed.
    pub completed: bool,
    /// Waypoints of the plan (after densification, when the planner densifies).
    pub waypoints: usize,
}

impl Fig6 {
    /// Fig. 6's figures of the rotate120 flight.
    pub fn of(f: &Flight) -> Fig6 {
        fig6_of(f)
    }
}

fn fig6_of(f: &Flight) -> Fig6 {
    let mut min_eta = f64::INFINITY;
    let mut min_at = 0.0;
    let mut missing = 0;
    for s in &f.samples {
        let e = s.min_eta();
        if e.is_nan() {
            missing += 1;
        } else if e < min_eta {
            min_eta = e;
            min_at = s.t_s;
        }
    }
    if missing > 0 || f.samples.is_empty() {
        min_eta = f64::NAN;
    }
    let target = f
        .plan
        .waypoints
        .last()
        .map_or(0.0, |w| w.pose.yaw.to_degrees());
    let final_yaw = f
        .samples
        .last()
        .map_or(f64::NAN, |s| s.payload.euler().2.to_degrees());
    let m = &f.status.metrics;
    Fig6 {
        min_eta,
        min_eta_at_s: min_at,
        control_steps: f.samples.len(),
        steps_without_equilibrium: missing,
        final_yaw_deg: final_yaw,
        final_yaw_error_deg: wrap_deg(final_yaw - target).abs(),
        payload_com_rms_m: m.payload_com_rms_m,
        payload_orientation_rms_deg: m.payload_orientation_rms_deg,
        failsafe: f.failsafe(),
        failsafe_reason: f.status.hold_reason.clone(),
        completed: f.status.phase == MissionPhase::Completed,
        waypoints: f.plan.waypoints.len(),
    }
}

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// The frequency check: predicted and measured lowest natural frequency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrequencyCheck {
    /// The robots, pinned (W, m).
    pub robots_m: [[f64; 3]; 3],
    /// The lowest natural frequency the reduced Hessian predicts (Hz).
    pub predicted_hz: f64,
    /// All three predicted (Hz, ascending).
    pub predicted_all_hz: [f64; 3],
    /// The frequency the simulator's physics shows after the release (Hz).
    pub measured_hz: f64,
    /// |measured - predicted| / predicted.
    pub relative_error: f64,
    /// Whole periods measured.
    pub periods: usize,
}

/// Pins the robots at `robots` in the simulator (no realism), lets the payload settle, moves it
/// along its lowest mode so that no attachment point moves more than
/// [`CHECK_DISPLACEMENT_M`] (then back onto the cables' lengths), releases it and measures the
/// frequency of the mode's coordinate over at least [`CHECK_PERIODS`] periods (upward zero
/// crossings, linearly interpolated). The prediction is the station's mechanics (the direct
/// problem and the reduced Hessian); the measurement is the simulator's own physics.
pub fn frequency_check(config: &Config, robots: [Vec3; 3]) -> Result<FrequencyCheck, ReportError> {
    let fail = |why: &str| ReportError::FrequencyCheck(why.to_string());
    let payload = Payload::from_config(&config.payload);
    let eq = DirectSolver::new(&payload)
        .solve(&robots)
        .ok()
        .and_then(|r| r.equilibrium)
        .filter(|e| e.unique())
        .ok_or_else(|| fail("the robots have no unique equilibrium"))?;
    let pose = eq.pose.ok_or_else(|| fail("the equilibrium has no pose"))?;
    let st = stability(&payload, &pose, &robots, &eq.tensions_n);
    let predicted_all_hz = st.natural_frequencies_hz;
    let predicted_hz = predicted_all_hz[0];
    let mode = st.mode_shape(0);
    if !(st.stable() && predicted_hz.is_finite() && mode.iter().all(|x| x.is_finite())) {
        return Err(fail("the equilibrium is not stable"));
    }

    let (mut sim, rest) = pinned_sim(config, &robots)?;
    let world = sim.world_mut();
    let lengths: [f64; 3] = {
        let p = payload.attachments_world(&rest);
        [0, 1, 2].map(|i| (robots[i] - p[i]).norm())
    };
    let reach = {
        let p0 = payload.attachments_world(&rest);
        let p1 = payload.attachments_world(&crate::mechanics::stability::perturb(&rest, &mode));
        (0..3).map(|i| (p1[i] - p0[i]).norm()).fold(0.0, f64::max)
    };
    let x = mode * (CHECK_DISPLACEMENT_M / reach.max(1e-12));
    let start = onto_cables(
        &payload,
        &crate::mechanics::stability::perturb(&rest, &x),
        &robots,
        &lengths,
    );
    let pb = world
        .payload
        .as_mut()
        .ok_or_else(|| fail("no payload in the simulator"))?;
    pb.body.position_m = start.position_m;
    pb.body.attitude = UnitQuaternion::from_rotation_matrix(&start.world_from_body);
    pb.body.velocity_m_s = Vector3::zeros();
    pb.body.rates_body_rad_s = Vector3::zeros();

    // The mode's coordinate: the M-weighted projection x^T M x_mode of the displacement on the
    // mode shape (the modes are M-orthogonal, so the other two drop out), M = diag(m I, J).
    let j = payload.inertia_world(&rest);
    let weight = {
        let (dr, phi) = (mode.fixed_rows::<3>(0), mode.fixed_rows::<3>(3));
        let (a, b) = (dr * payload.mass_kg(), j * phi);
        Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
    };
    let dt = world.dt_s();
    let steps = ((CHECK_PERIODS as f64 + 3.0) / predicted_hz / dt).ceil() as usize;
    let mut crossings = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    for _ in 0..steps {
        world.step();
        let Some(pb) = world.payload.as_ref() else {
            break;
        };
        let r = pb.body.attitude.to_rotation_matrix() * rest.world_from_body.transpose();
        let phi = r.scaled_axis();
        let d = pb.body.position_m - rest.position_m;
        let xt = Vector6::new(d.x, d.y, d.z, phi.x, phi.y, phi.z);
        let c = xt.dot(&weight);
        let t = world.time_s();
        if let Some((tp, cp)) = prev
            && cp < 0.0
            && c >= 0.0
        {
            crossings.push(tp + (t - tp) * (-cp) / (c - cp));
        }
        prev = Some((t, c));
    }
    if crossings.len() < CHECK_PERIODS + 1 {
        return Err(fail(&format!(
            "only {} upward zero crossings in {:.1} s",
            crossings.len(),
            steps as f64 * dt
        )));
    }
    let periods = crossings.len() - 1;
    let measured_hz = periods as f64 / (crossings[periods] - crossings[0]);
    Ok(FrequencyCheck {
        robots_m: robots.map(|q| [q.x, q.y, q.z]),
        predicted_hz,
        predicted_all_hz,
        measured_hz,
        relative_error: (measured_hz - predicted_hz).abs() / predicted_hz,
        periods,
    })
}

/// The simulator (no realism) with the payload settled below `robots` and the robots pinned
/// there (kinematically: they do not move whatever the cables pull), and the payload's rest pose.
fn pinned_sim(
    config: &Config,
    robots: &[Vec3; 3],
) -> Result<(firmware_sim::Sim, Pose), ReportError> {
    let fail = |why: String| ReportError::FrequencyCheck(why);
    let mut sim = firmware_sim::Sim::new(
        config,
        &SimConfig::default(),
        &firmware_sim::Scenario::hover(robots.to_vec()),
    )
    .map_err(|e| fail(e.to_string()))?;
    let world = sim.world_mut();
    for v in &mut world.vehicles {
        v.pinned = true;
    }
    let body = world
        .payload
        .as_ref()
        .ok_or_else(|| fail("no payload in the simulator".into()))?
        .body;
    let rest = Pose {
        position_m: body.position_m,
        world_from_body: body.attitude.to_rotation_matrix(),
    };
    Ok((sim, rest))
}

/// The passive payload: robots pinned at `robots`, the payload at rest below them, then the
/// impulse `impulse_n_s` (N s, W, through the centre of mass) as in Fig. 5. Returns the series
/// (time since the impulse, distance of the centre of mass from rest) for `seconds`.
pub fn pinned_impulse_response(
    config: &Config,
    robots: &[Vec3; 3],
    impulse_n_s: Vector3<f64>,
    seconds: f64,
) -> Result<Vec<(f64, f64)>, ReportError> {
    let (mut sim, rest) = pinned_sim(config, robots)?;
    let world = sim.world_mut();
    let t0 = world.time_s();
    world.add_pulse(firmware_sim::physics::Pulse {
        start_s: t0,
        end_s: t0 + IMPULSE_DURATION_S,
        force_n: impulse_n_s / IMPULSE_DURATION_S,
        offset_body_m: Vector3::zeros(),
    });
    let steps = (seconds / world.dt_s()).ceil() as usize;
    let mut out = Vec::with_capacity(steps / 10 + 1);
    for k in 0..steps {
        world.step();
        if k % 10 == 0
            && let Some(p) = world.payload.as_ref()
        {
            out.push((
                world.time_s() - t0,
                (p.body.position_m - rest.position_m).norm(),
            ));
        }
    }
    Ok(out)
}

/// `pose` moved (least squares, Gauss-Newton) until every cable spans `lengths` again.
fn onto_cables(payload: &Payload, pose: &Pose, robots: &[Vec3; 3], lengths: &[f64; 3]) -> Pose {
    let mut p = *pose;
    for _ in 0..5 {
        let att = payload.attachments_world(&p);
        let r =
            Vec3::from_fn(|i, _| ((robots[i] - att[i]).norm_squared() - lengths[i].powi(2)) / 2.0);
        let g = crate::mechanics::stability::constraint_jacobian(payload, &p, robots);
        let Some(inv) = (g * g.transpose()).try_inverse() else {
            break;
        };
        let dx = -(g.transpose() * (inv * r));
        p = crate::mechanics::stability::perturb(&p, &dx);
    }
    p
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Table 1 over the circle trials.
    pub table1: Table1,
    /// Fig. 5.
    pub fig5: Fig5,
    /// Fig. 6.
    pub fig6: Fig6,
    /// The frequency check.
    pub frequency_check: FrequencyCheck,
    /// The flights the plots are drawn from (not in the JSON).
    #[serde(skip)]
    pub flights: Flights,
}

/// The flights behind the figures.
#[derive(Debug, Clone)]
pub struct Flights {
    /// The first circle trial.
    pub circle: Flight,
    /// Fig. 5, distance plan.
    pub line_distance: Flight,
    /// Fig. 5, frequency plan.
    pub line_frequency: Flight,
    /// Fig. 6.
    pub rotate120: Flight,
}

enum Job {
    Circle(u64),
    Line(Metric),
    Rotate120,
    FrequencyCheck,
}

enum Done {
    Circle(u64, Box<Flight>),
    Line(Metric, Box<Flight>),
    Rotate120(Box<Flight>),
    FrequencyCheck(FrequencyCheck),
}

/// Simulated seconds a mission of `plan` should take (the path at its speed plus the approach
/// and the OFFBOARD handshake), and the most it is given.
fn expected_s(plan: &Plan, config: &Config) -> f64 {
    let path = plan
        .segment_speeds_wp_s(config.control.path_speed_wp_s)
        .map_or(
            (plan.waypoints.len() - 1) as f64 / config.control.path_speed_wp_s,
            |v| v.iter().map(|s| 1.0 / s).sum(),
        );
    path + 15.0
}

/// One Table 1 trial: `plan` (the circle) with the lab's realism `lab_sim`, its seed replaced
/// by `seed`.
pub fn fly_trial(
    config: &Config,
    lab_sim: &SimConfig,
    plan: Arc<Plan>,
    seed: u64,
    scratch: &str,
    progress: &dyn Progress,
) -> Result<Flight, ReportError> {
    let sim = SimConfig {
        seed,
        ..lab_sim.clone()
    };
    fly(
        FlightSpec::new(
            format!("circle-seed{seed}"),
            config,
            sim,
            plan,
            None,
            scratch,
        ),
        progress,
    )
}

/// One plan of Fig. 5: `plan` (the line) with the simulator's realism off and `impulse_n_s`
/// (N s, +x, through the centre of mass) once the progress reaches the middle of the plan.
pub fn fly_fig5(
    config: &Config,
    plan: Arc<Plan>,
    impulse_n_s: f64,
    scratch: &str,
    progress: &dyn Progress,
) -> Result<Flight, ReportError> {
    let impulse = Impulse {
        at_progress_s: (plan.waypoints.len() - 1) as f64 / 2.0,
        impulse_n_s: Vector3::new(impulse_n_s, 0.0, 0.0),
    };
    fly(
        FlightSpec::new(
            format!("line-{}", plan.metric.name()),
            config,
            SimConfig::default(),
            plan,
            Some(impulse),
            scratch,
        ),
        progress,
    )
}

/// Fig. 6: `plan` (rotate120) with the lab's realism `lab_sim`.
pub fn fly_fig6(
    config: &Config,
    lab_sim: &SimConfig,
    plan: Arc<Plan>,
    scratch: &str,
    progress: &dyn Progress,
) -> Result<Flight, ReportError> {
    fly(
        FlightSpec::new(
            "rotate120".into(),
            config,
            lab_sim.clone(),
            plan,
            None,
            scratch,
        ),
        progress,
    )
}

/// Runs every experiment (in parallel) and returns the report.
pub fn run(
    config: &Config,
    options: &ReportOptions,
    progress: &dyn Progress,
) -> Result<Report, ReportError> {
    let plan = |example: &'static str, metric: Metric| {
        plan_example(config, example, metric).map_err(|source| ReportError::Plan {
            example,
            metric: metric.name(),
            source,
        })
    };
    let circle = plan("circle", Metric::Distance)?;
    let line_d = plan("line", Metric::Distance)?;
    let line_f = plan("line", Metric::Frequency)?;
    let rotate = plan("rotate120", Metric::Distance)?;
    let trials = options.trials.max(1);
    let total = expected_s(&circle, config) * trials as f64
        + expected_s(&line_d, config)
        + expected_s(&line_f, config)
        + expected_s(&rotate, config);
    progress.planned(total as u64);

    let mut jobs: Vec<Job> = (1..=trials as u64).map(Job::Circle).collect();
    jobs.extend([
        Job::Line(Metric::Distance),
        Job::Line(Metric::Frequency),
        Job::Rotate120,
        Job::FrequencyCheck,
    ]);
    let scratch = &options.scratch_dir;
    let done: Vec<Result<Done, ReportError>> = jobs
        .into_par_iter()
        .map(|job| match job {
            Job::Circle(seed) => fly_trial(
                config,
                &options.lab_sim,
                circle.clone(),
                seed,
                scratch,
                progress,
            )
            .map(|f| Done::Circle(seed, Box::new(f))),
            Job::Line(metric) => {
                let p = if metric == Metric::Distance {
                    &line_d
                } else {
                    &line_f
                };
                fly_fig5(config, p.clone(), options.impulse_n_s, scratch, progress)
                    .map(|f| Done::Line(metric, Box::new(f)))
            }
            Job::Rotate120 => fly_fig6(config, &options.lab_sim, rotate.clone(), scratch, progress)
                .map(|f| Done::Rotate120(Box::new(f))),
            Job::FrequencyCheck => {
                let w = &line_d.waypoints[line_d.waypoints.len() / 2];
                let r = frequency_check(config, w.robots.map(Vec3::from));
                progress.finished("frequency check");
                r.map(Done::FrequencyCheck)
            }
        })
        .collect();
    assemble(done, config, options)
}

fn assemble(
    done: Vec<Result<Done, ReportError>>,
    config: &Config,
    options: &ReportOptions,
) -> Result<Report, ReportError> {
    let mut trials = Vec::new();
    let mut first_circle = None;
    let (mut line_d, mut line_f, mut rotate, mut check) = (None, None, None, None);
    for d in done {
        match d? {
            Done::Circle(seed, f) => {
                trials.push(trial_of(seed, &f));
                if seed == 1 {
                    first_circle = Some(*f);
                }
            }
            Done::Line(Metric::Distance, f) => line_d = Some(*f),
            Done::Line(Metric::Frequency, f) => line_f = Some(*f),
            Done::Rotate120(f) => rotate = Some(*f),
            Done::FrequencyCheck(c) => check = Some(c),
        }
    }
    trials.sort_by_key(|t| t.seed);
    let missing = |what: &str| ReportError::FrequencyCheck(format!("internal: no {what} result"));
    let (circle, line_d, line_f, rotate, check) = (
        first_circle.ok_or_else(|| missing("circle"))?,
        line_d.ok_or_else(|| missing("line distance"))?,
        line_f.ok_or_else(|| missing("line frequency"))?,
        rotate.ok_or_else(|| missing("rotate120"))?,
        check.ok_or_else(|| missing("frequency check"))?,
    );
    Ok(Report {
        table1: Table1::new(trials),
        fig5: Fig5::new(options.impulse_n_s, &line_d, &line_f, config)?,
        fig6: fig6_of(&rotate),
        frequency_check: check,
        flights: Flights {
            circle,
            line_distance: line_d,
            line_frequency: line_f,
            rotate120: rotate,
        },
    })
}

/// Writes `dir/report.json`, `dir/report.html` and every figure as `dir/<name>.svg` (creating
/// `dir`); returns the JSON.
pub fn write(dir: &Path, report: &Report, config: &Config) -> Result<String, ReportError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| ReportError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let json = serde_json::to_string_pretty(report)?;
    let json_path = dir.join("report.json");
    std::fs::write(&json_path, &json).map_err(io(&json_path))?;
    let html_path = dir.join("report.html");
    std::fs::write(&html_path, plots::html(report, config)).map_err(io(&html_path))?;
    for (name, svg) in figures(report, config) {
        let path = dir.join(name);
        std::fs::write(&path, svg).map_err(io(&path))?;
    }
    Ok(json)
}

/// The report's figures as separate SVG files (for the documentation): `name -> SVG text`.
pub fn figures(report: &Report, config: &Config) -> Vec<(&'static str, String)> {
    plots::figures(report, config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settling_needs_the_whole_hold_inside_the_band() {
        // 0..1 s out of the band, back inside from 1 s on, sampled at 20 Hz for 4 s.
        let s: Vec<(f64, f64)> = (0..80)
            .map(|k| {
                let t = k as f64 * 0.05;
                (t, if t < 1.0 { 0.1 } else { 0.005 })
            })
            .collect();
        let t = settling_time(&s, 0.0, 0.0, 0.02, 2.0).unwrap();
        assert!((t - 1.0).abs() < 1e-9, "{t}");
        // A late excursion restarts the hold; too short a tail is no settling at all.
        let mut late = s.clone();
        late[60].1 = 0.5;
        assert_eq!(settling_time(&late, 0.0, 0.0, 0.02, 2.0), None);
        assert_eq!(settling_time(&s, 0.0, 0.0, 0.02, 5.0), None);
    }

    #[test]
    fn mean_and_sample_standard_deviation() {
        let (m, s) = mean_std(&[[1.0, 2.0], [3.0, 2.0]]);
        assert_eq!(m, [2.0, 2.0]);
        assert!((s[0] - 2f64.sqrt()).abs() < 1e-12 && s[1] == 0.0);
        let (_, one) = mean_std(&[[5.0]]);
        assert_eq!(one, [0.0]);
        assert!((wrap_deg(350.0) + 10.0).abs() < 1e-12);
    }
}
