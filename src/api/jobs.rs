//! Plans as jobs (issue 13 item 6): `POST /api/v1/plans` queues a job and answers at once; one
//! runner task plans the jobs on the planning pool, pose by pose, and records them in the store.
//!
//! - **Turns**: at most [`RUNNING_PLANS`] jobs run at once, taking turns one planner step
//!   ([`Planner::step`]: one pose's samples, or the final search) at a time. The next step is
//!   the running job's with the fewest samples screened (a job starts level with the least of
//!   those already running), so running jobs share the pool equally by samples, and a short
//!   plan submitted behind a long one finishes within about one of the long plan's steps
//!   instead of after all of them. The pool still plans one step at a time on its threads (one
//!   core left free for the control loop).
//! - **Queue**: at most `api.max_queued_plans` jobs wait; one more is refused with 429 and
//!   `Retry-After: `[`RETRY_AFTER_S`].
//! - **Cancellation**: [`AppState::cancel_plan`] sets the job's flag; the planner checks it
//!   between poses and between sample batches, so a running job stops within one batch.
//! - **Progress**: each step's fraction ([`crate::planning::PlanRun::progress`]) is kept in
//!   memory for `GET`; the store records each change of status (`queued` when submitted,
//!   `running`, then `done` with the plan, `failed` with its error, or `cancelled`), so a job the
//!   process left `queued` or `running` reads `failed` / `interrupted` after a restart.

use super::AppState;
use super::error::ApiError;
use crate::jobs::{JobError, JobRequest, JobState};
#[cfg(doc)]
use crate::planning::Planner;
use crate::planning::{Plan, PlanError, PlanOptions, PlanRun, Step, Trajectory};
use crate::store::JobRecord;
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, Once};
use tokio::sync::Notify;

/// Most jobs running at once (taking turns step by step); the others wait queued.
pub const RUNNING_PLANS: usize = 2;

/// `Retry-After` of a 429 for a full queue (s): about one short plan's time.
pub const RETRY_AFTER_S: u32 = 5;

/// The jobs in memory: those queued or running, with their planner state.
#[derive(Debug)]
pub struct Jobs {
    board: Mutex<Board>,
    wake: Notify,
    runner: Once,
    max_queued: usize,
}

#[derive(Debug, Default)]
struct Board {
    live: HashMap<String, Live>,
    /// Waiting jobs, oldest first.
    queued: VecDeque<String>,
    /// Running jobs, oldest first.
    running: Vec<String>,
    /// Queue places taken by submissions not yet stored.
    reserved: usize,
}

#[derive(Debug)]
struct Live {
    record: JobRecord,
    /// The planner's state; `None` while the runner has it for a step.
    run: Option<PlanRun>,
    cancel: Arc<AtomicBool>,
    /// Samples its turns screened, counted from the level it started at.
    work: u64,
}

/// A job's turn: its id, planner state and flag, taken out of the board for one step.
struct Turn {
    id: String,
    run: PlanRun,
    cancel: Arc<AtomicBool>,
}

impl Jobs {
    /// No jobs, at most `max_queued` waiting.
    pub fn new(max_queued: usize) -> Jobs {
        Jobs {
            board: Mutex::new(Board::default()),
            wake: Notify::new(),
            runner: Once::new(),
            max_queued,
        }
    }

    fn board(&self) -> MutexGuard<'_, Board> {
        // The board is consistent between statements: a panic elsewhere leaves it usable.
        self.board.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The job `id` if it is queued or running (its progress as of the last step).
    pub fn live(&self, id: &str) -> Option<JobRecord> {
        self.board().live.get(id).map(|l| l.record.clone())
    }

    /// Jobs waiting now.
    pub fn queued(&self) -> usize {
        self.board().queued.len()
    }

    /// Promotes waiting jobs while fewer than [`RUNNING_PLANS`] run (returning those started,
    /// to be recorded), and takes the turn of the running job with the least work, if any.
    fn next_turn(&self) -> (Vec<JobRecord>, Option<Turn>) {
        let mut guard = self.board();
        let board = &mut *guard;
        let mut started = Vec::new();
        while board.running.len() < RUNNING_PLANS {
            let Some(id) = board.queued.pop_front() else {
                break;
            };
            let level = board
                .running
                .iter()
                .filter_map(|r| board.live.get(r).map(|l| l.work))
                .min()
                .unwrap_or(0);
            if let Some(live) = board.live.get_mut(&id)
                && live.record.state.start().is_ok()
            {
                live.work = level;
                started.push(live.record.clone());
                board.running.push(id);
            }
        }
        let next = board
            .running
            .iter()
            .filter_map(|id| board.live.get(id).map(|l| (l.work, id)))
            .min_by_key(|(work, _)| *work)
            .map(|(_, id)| id.clone());
        let turn = next.and_then(|id| {
            let live = board.live.get_mut(&id)?;
            Some(Turn {
                run: live.run.take()?,
                cancel: live.cancel.clone(),
                id,
            })
        });
        (started, turn)
    }

    /// Takes back `turn`'s planner state after a step that made `progress`, counting its
    /// samples as the job's work; false if the job left the board meanwhile (cancelled).
    fn resume(&self, turn: Turn, progress: f64) -> bool {
        let mut board = self.board();
        match board.live.get_mut(&turn.id) {
            Some(live) if !turn.cancel.load(Ordering::Relaxed) => {
                let _ = live.record.state.advance(progress);
                live.work += turn.run.samples() as u64;
                live.run = Some(turn.run);
                true
            }
            _ => false,
        }
    }

    /// The record of job `id` in the final `state` (its event applied to the record in memory,
    /// so `GET` answers it at once); `None` if the job is not live or its state refuses it.
    fn conclude(
        &self,
        id: &str,
        unix_ms: u64,
        event: impl FnOnce(&mut JobState) -> bool,
    ) -> Option<JobRecord> {
        let mut board = self.board();
        let live = board.live.get_mut(id)?;
        live.cancel.store(true, Ordering::Relaxed);
        if !event(&mut live.record.state) {
            return None;
        }
        // The time the store will record: a client reading the final state from memory
        // before it is stored reads what the store will answer after.
        live.record.updated_at = crate::store::rfc3339(unix_ms);
        Some(live.record.clone())
    }

    /// Forgets job `id` (recorded final in the store).
    fn remove(&self, id: &str) {
        let mut board = self.board();
        board.live.remove(id);
        board.queued.retain(|j| j != id);
        board.running.retain(|j| j != id);
    }
}

impl AppState {
    /// Queues a plan of `trajectory` (stored as `trajectory_id`) with `options`: checks the
    /// input (422 with the field), refuses a full queue (429), stores the `queued` job and
    /// wakes the runner.
    pub async fn submit_plan(
        &self,
        trajectory_id: String,
        trajectory: &Trajectory,
        options: PlanOptions,
    ) -> Result<JobRecord, ApiError> {
        let run = self.inner.planner.start(trajectory, &options)?;
        let jobs = &self.inner.jobs;
        {
            let mut board = jobs.board();
            if board.queued.len() + board.reserved >= jobs.max_queued {
                return Err(ApiError::too_many_requests(
                    format!(
                        "{} plans are waiting (api.max_queued_plans); try again later",
                        jobs.max_queued
                    ),
                    RETRY_AFTER_S,
                ));
            }
            board.reserved += 1;
        }
        let stored = self
            .store()
            .insert_job(trajectory_id, JobRequest::from(options), self.now_unix_ms())
            .await;
        let mut board = jobs.board();
        board.reserved -= 1;
        let record = stored?;
        board.queued.push_back(record.id.clone());
        board.live.insert(
            record.id.clone(),
            Live {
                record: record.clone(),
                run: Some(run),
                cancel: Arc::new(AtomicBool::new(false)),
                work: 0,
            },
        );
        drop(board);
        jobs.runner.call_once(|| {
            tokio::spawn(self.clone().run_jobs());
        });
        jobs.wake.notify_one();
        Ok(record)
    }

    /// Cancels job `id` if it is queued or running (recorded `cancelled` at once; a running
    /// step stops at its next sample batch). `None` if it is not live (finished or unknown).
    pub async fn cancel_plan(&self, id: &str) -> Result<Option<JobRecord>, ApiError> {
        let now = self.now_unix_ms();
        match self.inner.jobs.conclude(id, now, |s| s.cancel().is_ok()) {
            Some(record) => {
                self.record_final(&record, None, now).await?;
                Ok(Some(record))
            }
            None => Ok(None),
        }
    }

    /// Records the final `record` (with its `plan` when done) as of `unix_ms`, the time
    /// [`Jobs::conclude`] gave it, then forgets it.
    async fn record_final(
        &self,
        record: &JobRecord,
        plan: Option<Plan>,
        unix_ms: u64,
    ) -> Result<(), ApiError> {
        let stored = self
            .store()
            .update_job(&record.id, record.state.clone(), plan, unix_ms)
            .await;
        self.inner.jobs.remove(&record.id);
        stored?;
        Ok(())
    }

    /// The runner: takes turns until the state is stopped (leaving the store as it is, so an
    /// unfinished job reads `interrupted` at the next start).
    async fn run_jobs(self) {
        let jobs = &self.inner.jobs;
        let mut stop = self.hub().stop_signal();
        loop {
            if *stop.borrow() {
                return;
            }
            let (started, turn) = jobs.next_turn();
            for record in started {
                let written = self
                    .store()
                    .update_job(&record.id, record.state, None, self.now_unix_ms())
                    .await;
                if let Err(e) = written {
                    tracing::error!(job = %record.id, error = %e, "cannot record a started plan");
                }
            }
            let Some(turn) = turn else {
                tokio::select! {
                    () = jobs.wake.notified() => continue,
                    _ = stop.wait_for(|s| *s) => return,
                }
            };
            let Some((turn, result)) = self.step(turn).await else {
                continue;
            };
            if *stop.borrow() {
                return;
            }
            let now = self.now_unix_ms();
            let finished = match result {
                Ok(Step::Screened { progress }) => {
                    if jobs.resume(turn, progress) {
                        continue;
                    }
                    None
                }
                Ok(Step::Done(plan)) => jobs
                    .conclude(&turn.id, now, |s| s.finish().is_ok())
                    .map(|r| (r, Some(*plan))),
                Err(PlanError::Cancelled { .. }) => jobs
                    .conclude(&turn.id, now, |s| s.cancel().is_ok())
                    .map(|r| (r, None)),
                Err(e) => jobs
                    .conclude(&turn.id, now, |s| s.fail(JobError::of_plan(&e)).is_ok())
                    .map(|r| (r, None)),
            };
            if let Some((record, plan)) = finished
                && let Err(e) = self.record_final(&record, plan, now).await
            {
                tracing::error!(job = %record.id, error = %e, "cannot record a finished plan");
            }
        }
    }

    /// One planner step of `turn` on the planning pool, off the async threads. `None` if the
    /// planner panicked: its state is lost and the job is recorded failed (`internal`, the
    /// panic logged with an incident number).
    async fn step(&self, turn: Turn) -> Option<(Turn, Result<Step, PlanError>)> {
        let state = self.clone();
        let Turn { id, run, cancel } = turn;
        let flag = cancel.clone();
        let stepped = tokio::task::spawn_blocking(move || {
            let mut run = run;
            let shared = &state.inner;
            let result = shared
                .planning_pool
                .install(|| shared.planner.step(&mut run, &flag));
            (run, result)
        })
        .await;
        match stepped {
            Ok((run, result)) => Some((Turn { id, run, cancel }, result)),
            Err(e) => {
                let error = ApiError::internal(format!("planning step panicked: {e}"));
                let now = self.now_unix_ms();
                let failed = self.inner.jobs.conclude(&id, now, |s| {
                    s.fail(JobError::internal(error.message())).is_ok()
                });
                if let Some(record) = failed
                    && let Err(e) = self.record_final(&record, None, now).await
                {
                    tracing::error!(job = %id, error = %e, "cannot record a failed plan");
                }
                None
            }
        }
    }
}
