//! Plans as jobs (issue 13 item 6): the state machine of one planning job and its typed error,
//! shared by the store (which persists them) and the API (which runs them and answers them).
//!
//! Pure: no I/O, no clock, no async. A job is [`JobState`], one enum whose variants carry their
//! data:
//!
//! ```text
//! queued --start--> running --advance--> running --finish--> done
//!    |                 |---fail--> failed
//!    |---cancel-->  cancelled <--cancel--|
//!    '---fail (interrupted) --> failed
//! ```
//!
//! `done`, `failed` and `cancelled` are final: no event leaves them ([`Transition`] says which
//! event was refused in which state).

use crate::mechanics::ViolationKind;
use crate::planning::{Metric, PlanError, PlanOptions, PoseRef, Rejections};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Where a job is, as the API answers it (`status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Waiting for its turn (at most `api.max_queued_plans` wait).
    Queued,
    /// Being planned.
    Running,
    /// Planned: the plan can be read and flown.
    Done,
    /// Ended without a plan (`error` says why).
    Failed,
    /// Cancelled by the operator before it finished.
    Cancelled,
}

impl JobStatus {
    /// The JSON name (`running`), also the store's `status` column.
    pub fn name(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Done => "done",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    /// True for `done`, `failed` and `cancelled`: the job will not change any more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobStatus::Done | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

impl std::fmt::Display for JobStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a job failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobErrorCode {
    /// The planner found no feasible configuration at a pose (`field` and `details` name it).
    Infeasible,
    /// The process stopped while the job was queued or running (found at the next start).
    Interrupted,
    /// A fault on the server (details in its log).
    Internal,
}

/// A failed job's error: code, message, the trajectory waypoint to change and the planner's
/// details, as a synchronous answer would have given them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JobError {
    /// What kind of failure.
    pub code: JobErrorCode,
    /// For people: what went wrong.
    pub message: String,
    /// The offending value (`waypoints[k]` for `infeasible`).
    pub field: Option<String>,
    /// The planner's details (code `infeasible`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub details: Option<InfeasibleDetails>,
}

impl JobError {
    /// The error of a job that was `status` when the process stopped.
    pub fn interrupted(status: JobStatus) -> JobError {
        JobError {
            code: JobErrorCode::Interrupted,
            message: format!("the server stopped while the plan was {status}; plan it again"),
            field: None,
            details: None,
        }
    }

    /// A fault on the server (`message` names an incident, not internals).
    pub fn internal(message: impl Into<String>) -> JobError {
        JobError {
            code: JobErrorCode::Internal,
            message: message.into(),
            field: None,
            details: None,
        }
    }

    /// The error of a plan that ended with `e`: `infeasible` naming the waypoint for the
    /// planner's answers, `internal` otherwise (bad input is refused before a job is queued,
    /// and a cancelled job is `cancelled`, not failed).
    pub fn of_plan(e: &PlanError) -> JobError {
        match InfeasibleDetails::of(e) {
            Some(details) => JobError {
                code: JobErrorCode::Infeasible,
                message: e.to_string(),
                field: Some(details.field()),
                details: Some(details),
            },
            None => JobError::internal(e.to_string()),
        }
    }
}

/// The details of an `infeasible` answer: where the planner gave up and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct InfeasibleDetails {
    /// The trajectory waypoint to change: the pose's own, or the one ending the segment of a
    /// pose inserted between two (0-based).
    pub waypoint: usize,
    /// The pose's index in the densified trajectory (0-based).
    pub pose: usize,
    /// The pose's parameter along the trajectory (waypoint index + fraction of the segment).
    pub trajectory_s: f64,
    /// Samples drawn there.
    pub samples: usize,
    /// Samples feasible at the pose itself, when none was within `planner.max_robot_step_m`
    /// of the previous pose's configurations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feasible: Option<usize>,
    /// The robot step bound that no feasible sample met (m), with `feasible`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_robot_step_m: Option<f64>,
    /// The constraint that rejected the most samples (`robot_step` with `feasible`).
    pub dominant: ViolationKind,
    /// Samples rejected per violated constraint.
    pub rejected: Rejections,
}

impl InfeasibleDetails {
    /// The details of no feasible sample at `pose` out of `samples`.
    pub fn at(
        pose: &PoseRef,
        samples: usize,
        dominant: ViolationKind,
        rejected: Rejections,
    ) -> InfeasibleDetails {
        InfeasibleDetails {
            waypoint: pose.waypoint(),
            pose: pose.index,
            trajectory_s: pose.trajectory_s,
            samples,
            feasible: None,
            max_robot_step_m: None,
            dominant,
            rejected,
        }
    }

    /// The details of the planner's infeasible answers; `None` for the other errors.
    pub fn of(e: &PlanError) -> Option<InfeasibleDetails> {
        match e {
            PlanError::NoFeasibleSample {
                pose,
                samples,
                rejected,
                dominant,
            } => Some(InfeasibleDetails::at(pose, *samples, *dominant, **rejected)),
            PlanError::NoCandidateWithinStep {
                pose,
                samples,
                feasible,
                max_robot_step_m,
                rejected,
            } => Some(InfeasibleDetails {
                feasible: Some(*feasible),
                max_robot_step_m: Some(*max_robot_step_m),
                ..InfeasibleDetails::at(pose, *samples, ViolationKind::RobotStep, **rejected)
            }),
            PlanError::Trajectory(_) | PlanError::Options { .. } | PlanError::Cancelled { .. } => {
                None
            }
        }
    }

    /// The field to change: `waypoints[k]` of the trajectory.
    pub fn field(&self) -> String {
        format!("waypoints[{}]", self.waypoint)
    }
}

/// What a job was asked to plan (the options of [`PlanOptions`], as stored and answered).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JobRequest {
    /// The quality measure.
    pub metric: Metric,
    /// Samples per planned pose.
    pub samples: usize,
    /// The sampler's seed.
    pub seed: u64,
}

impl From<PlanOptions> for JobRequest {
    fn from(o: PlanOptions) -> JobRequest {
        JobRequest {
            metric: o.metric,
            samples: o.samples,
            seed: o.seed,
        }
    }
}

/// One job's state: the state machine of the module documentation. `progress` is the fraction
/// of the planner's work done (0..=1; see [`crate::planning::PlanRun::progress`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case", deny_unknown_fields)]
pub enum JobState {
    /// Waiting for its turn.
    Queued,
    /// Being planned, `progress` done.
    Running {
        /// Fraction done (0..1).
        progress: f64,
    },
    /// Planned (the plan is stored under the job's id).
    Done,
    /// Ended without a plan, at `progress`.
    Failed {
        /// Fraction done when it failed.
        progress: f64,
        /// Why (boxed: the state stays small).
        error: Box<JobError>,
    },
    /// Cancelled at `progress`.
    Cancelled {
        /// Fraction done when it was cancelled.
        progress: f64,
    },
}

/// An event a job's state does not take (e.g. `cancel` of a `done` job).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("a {from} plan cannot {event}")]
pub struct Transition {
    /// The job's status.
    pub from: JobStatus,
    /// The refused event (`start`, `advance`, `finish`, `fail`, `cancel`).
    pub event: &'static str,
}

impl JobState {
    /// Its status.
    pub fn status(&self) -> JobStatus {
        match self {
            JobState::Queued => JobStatus::Queued,
            JobState::Running { .. } => JobStatus::Running,
            JobState::Done => JobStatus::Done,
            JobState::Failed { .. } => JobStatus::Failed,
            JobState::Cancelled { .. } => JobStatus::Cancelled,
        }
    }

    /// The fraction of the work done (0..=1): 0 while queued, 1 once done.
    pub fn progress(&self) -> f64 {
        match self {
            JobState::Queued => 0.0,
            JobState::Done => 1.0,
            JobState::Running { progress }
            | JobState::Failed { progress, .. }
            | JobState::Cancelled { progress } => *progress,
        }
    }

    /// The error of a failed job.
    pub fn error(&self) -> Option<&JobError> {
        match self {
            JobState::Failed { error, .. } => Some(error.as_ref()),
            _ => None,
        }
    }

    fn refuse(&self, event: &'static str) -> Transition {
        Transition {
            from: self.status(),
            event,
        }
    }

    /// queued -> running at 0.
    pub fn start(&mut self) -> Result<(), Transition> {
        match self {
            JobState::Queued => {
                *self = JobState::Running { progress: 0.0 };
                Ok(())
            }
            _ => Err(self.refuse("start")),
        }
    }

    /// running -> running at `progress` (clamped to 0..=1, never backwards; NaN is ignored).
    pub fn advance(&mut self, progress: f64) -> Result<(), Transition> {
        match self {
            JobState::Running { progress: p } => {
                if progress.is_finite() {
                    *p = p.max(progress.clamp(0.0, 1.0));
                }
                Ok(())
            }
            _ => Err(self.refuse("advance")),
        }
    }

    /// running -> done.
    pub fn finish(&mut self) -> Result<(), Transition> {
        match self {
            JobState::Running { .. } => {
                *self = JobState::Done;
                Ok(())
            }
            _ => Err(self.refuse("finish")),
        }
    }

    /// queued or running -> failed with `error`.
    pub fn fail(&mut self, error: JobError) -> Result<(), Transition> {
        match self {
            JobState::Queued | JobState::Running { .. } => {
                *self = JobState::Failed {
                    progress: self.progress(),
                    error: Box::new(error),
                };
                Ok(())
            }
            _ => Err(self.refuse("fail")),
        }
    }

    /// queued or running -> cancelled.
    pub fn cancel(&mut self) -> Result<(), Transition> {
        match self {
            JobState::Queued | JobState::Running { .. } => {
                *self = JobState::Cancelled {
                    progress: self.progress(),
                };
                Ok(())
            }
            _ => Err(self.refuse("cancel")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_runs_to_done_with_monotone_progress() {
        let mut s = JobState::Queued;
        assert_eq!((s.status(), s.progress()), (JobStatus::Queued, 0.0));
        assert_eq!(s.advance(0.5), Err(s.refuse("advance")));
        assert_eq!(s.finish().unwrap_err().event, "finish");
        s.start().unwrap();
        s.advance(0.4).unwrap();
        s.advance(0.2).unwrap();
        assert_eq!(s.progress(), 0.4, "progress never goes backwards");
        s.advance(f64::NAN).unwrap();
        s.advance(7.0).unwrap();
        assert_eq!(s.progress(), 1.0, "clamped");
        assert_eq!(s.start().unwrap_err().from, JobStatus::Running);
        s.finish().unwrap();
        assert_eq!((s.status(), s.progress()), (JobStatus::Done, 1.0));
        assert!(s.status().is_final());
    }

    #[test]
    fn final_states_refuse_every_event() {
        let error = JobError::internal("x");
        let finals = [
            JobState::Done,
            JobState::Failed {
                progress: 0.3,
                error: Box::new(error.clone()),
            },
            JobState::Cancelled { progress: 0.6 },
        ];
        for state in finals {
            let mut s = state.clone();
            assert!(s.status().is_final());
            for (event, result) in [
                ("start", s.clone().start()),
                ("advance", s.clone().advance(0.9)),
                ("finish", s.clone().finish()),
                ("fail", s.clone().fail(error.clone())),
                ("cancel", s.cancel()),
            ] {
                let refused = result.unwrap_err();
                assert_eq!((refused.from, refused.event), (state.status(), event));
            }
            assert_eq!(s, state, "a refused event changes nothing");
        }
        let refused = Transition {
            from: JobStatus::Done,
            event: "cancel",
        };
        assert_eq!(refused.to_string(), "a done plan cannot cancel");
    }

    #[test]
    fn cancel_and_fail_keep_the_progress() {
        let mut queued = JobState::Queued;
        queued.cancel().unwrap();
        assert_eq!(queued, JobState::Cancelled { progress: 0.0 });
        let mut running = JobState::Running { progress: 0.45 };
        running.cancel().unwrap();
        assert_eq!(running, JobState::Cancelled { progress: 0.45 });
        let mut interrupted = JobState::Running { progress: 0.2 };
        interrupted
            .fail(JobError::interrupted(JobStatus::Running))
            .unwrap();
        assert_eq!(interrupted.progress(), 0.2);
        assert_eq!(
            interrupted.error().map(|e| e.code),
            Some(JobErrorCode::Interrupted)
        );
        assert!(
            JobError::interrupted(JobStatus::Queued)
                .message
                .contains("while the plan was queued")
        );
    }

    #[test]
    fn states_round_trip_through_json_with_their_status() {
        let states = [
            JobState::Queued,
            JobState::Running { progress: 0.25 },
            JobState::Done,
            JobState::Failed {
                progress: 0.5,
                error: Box::new(JobError::interrupted(JobStatus::Running)),
            },
            JobState::Cancelled { progress: 0.75 },
        ];
        for s in states {
            let v = serde_json::to_value(&s).unwrap();
            assert_eq!(v["status"], s.status().name());
            assert_eq!(serde_json::to_value(s.status()).unwrap(), s.status().name());
            assert_eq!(serde_json::from_value::<JobState>(v).unwrap(), s);
        }
    }

    #[test]
    fn infeasible_plan_errors_name_the_waypoint() {
        let pose = PoseRef {
            index: 5,
            trajectory_waypoint: 2,
            trajectory_s: 2.5,
        };
        let e = PlanError::NoFeasibleSample {
            pose,
            samples: 300,
            rejected: Box::default(),
            dominant: ViolationKind::ConeMargin,
        };
        let job = JobError::of_plan(&e);
        assert_eq!(job.code, JobErrorCode::Infeasible);
        assert_eq!(job.field.as_deref(), Some("waypoints[3]"));
        assert_eq!(job.details.as_ref().map(|d| d.pose), Some(5));
        assert_eq!(job.message, e.to_string());
        let cancelled = JobError::of_plan(&PlanError::Cancelled { pose: 1 });
        assert_eq!(cancelled.code, JobErrorCode::Internal);
    }
}
