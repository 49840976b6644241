//! The persistent store: trajectories, plans and missions in an embedded SQLite database
//! (`skyhook.db` in the data directory), surviving restarts.
//!
//! - Durability: WAL journal with `synchronous = FULL`, so a write that returned `Ok` (and hence
//!   an API answer with a 2xx status) is on disk.
//! - Every blocking SQLite call runs on tokio's blocking pool ([`tokio::task::spawn_blocking`]),
//!   never on the async runtime's threads; the connection is shared behind a mutex (SQLite has
//!   one writer anyway, and each call is short).
//! - Rows keep the documents as JSON text (`body` / `status` / `state` columns) next to the few columns
//!   queries need (a mission's `final` flag is [`MissionPhase::is_final`] at write time); ids are ULIDs with a kind prefix (`trj_`, `pln_`, `msn_`): unique, unguessable
//!   enough to not collide, and sorted by creation time.
//! - [`Store::open`] marks every mission that was not in a final phase as
//!   [`MissionPhase::Interrupted`]: the process died while it flew.
//! - [`Store::record_missions`] follows the gateway's telemetry and persists each mission's phase
//!   changes, progress (at most once a second of gateway time) and final state.
//! - Schema versions (`PRAGMA user_version`): 1 kept a mission's reason (`failsafe_reason`) and
//!   events (`{t_s, text}`) as text; 2 keeps them typed ([`HoldReason`], [`EventKind`]) and
//!   counts the tlog's write errors; its plans are the densified ones (a pose knows its
//!   trajectory waypoint). [`Store::open`] migrates a version-1 file in one transaction
//!   ([`migrate_v1_plan`], [`migrate_v1_status`]): the text it cannot type is kept word for
//!   word as `legacy` reasons and events. 3 adds plan jobs (`plan_jobs`: [`JobRecord`], the
//!   [`JobState`] of each `POST /api/v1/plans`; a done job's plan is the `plans` row with the
//!   job's id); [`Store::open`] migrates a version-2 file by making every stored plan a `done`
//!   job with the request its plan records. 4 lets a mission have no plan (`plan_id` NULL: a
//!   recovery, the team found airborne after a restart and landed, [`Store::insert_recovery`]);
//!   [`Store::open`] rebuilds the `missions` table of an older file with its rows unchanged.
//!   5 adds the audit trail (`audit`, [`crate::audit`]); an older file gets the empty table.
//! - [`Store::open`] also fails every job that was `queued` or `running` with the reason
//!   `interrupted` ([`JobError::interrupted`]): the process stopped before it finished.

use crate::gateway::mission::{MissionEvent, MissionPhase, MissionStatus, Telemetry};
use crate::gateway::outcome::{EventKind, HoldReason};
use crate::jobs::{JobError, JobRequest, JobState};
use crate::planning::{Metric, Plan, Selection, Trajectory};
use rusqlite::{Connection, OptionalExtension, params};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, UNIX_EPOCH};
use tokio::sync::watch;

/// File name of the database inside the data directory.
pub const DATABASE_FILE: &str = "skyhook.db";

/// Schema version written to `PRAGMA user_version` (see the module documentation).
const SCHEMA_VERSION: i64 = 5;

/// The columns of the `missions` table (schema 4: `plan_id` NULL for a recovery), for its
/// `CREATE TABLE` in [`SCHEMA`]'s file and in [`migrate_v3_missions`]'s rebuild.
const MISSIONS_COLUMNS: &str = "(
    id          TEXT PRIMARY KEY,
    plan_id     TEXT REFERENCES plans(id),
    created_ms  INTEGER NOT NULL,
    updated_ms  INTEGER NOT NULL,
    phase       TEXT NOT NULL,
    final       INTEGER NOT NULL,
    status      TEXT NOT NULL
)";

/// Gateway time between two progress writes of the same mission and phase (s).
const PROGRESS_WRITE_PERIOD_S: f64 = 1.0;

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS trajectories (
    id          TEXT PRIMARY KEY,
    name        TEXT,
    created_ms  INTEGER NOT NULL,
    waypoints   INTEGER NOT NULL,
    body        TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS plans (
    id              TEXT PRIMARY KEY,
    trajectory_id   TEXT NOT NULL REFERENCES trajectories(id),
    created_ms      INTEGER NOT NULL,
    body            TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS plan_jobs (
    id              TEXT PRIMARY KEY,
    trajectory_id   TEXT NOT NULL REFERENCES trajectories(id),
    created_ms      INTEGER NOT NULL,
    updated_ms      INTEGER NOT NULL,
    status          TEXT NOT NULL,
    final           INTEGER NOT NULL,
    request         TEXT NOT NULL,
    state           TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS audit (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    time_ms     INTEGER NOT NULL,
    actor       TEXT NOT NULL,
    client      TEXT NOT NULL,
    request     TEXT NOT NULL,
    body        TEXT,
    status      INTEGER NOT NULL,
    outcome     TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS audit_time ON audit (time_ms);
CREATE INDEX IF NOT EXISTS audit_actor ON audit (actor, time_ms);
";

/// Why a store operation failed. All of these are server-side faults, never bad input.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The data directory could not be created.
    #[error("cannot create the data directory {path}: {source}")]
    CreateDir {
        /// The directory.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// SQLite failed.
    #[error("database: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// The database was written by a newer version of skyhook.
    #[error("database schema version {found} is newer than this build's {known}")]
    Schema {
        /// `user_version` found in the file.
        found: i64,
        /// The version this build writes.
        known: i64,
    },
    /// A stored document no longer parses.
    #[error("stored {kind} `{id}` is corrupt: {source}")]
    Corrupt {
        /// `trajectory`, `plan`, `plan job` or `mission`.
        kind: &'static str,
        /// Its id.
        id: String,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A document could not be serialized (a bug, not bad input).
    #[error("cannot serialize a {kind}: {source}")]
    Serialize {
        /// `trajectory`, `plan`, `plan job` or `mission`.
        kind: &'static str,
        /// The serializer's error.
        source: serde_json::Error,
    },
    /// The operating system's random generator failed (ids need it).
    #[error("no randomness for a new id: {0}")]
    Random(String),
    /// The blocking task running the query panicked or was cancelled.
    #[error("database task failed: {0}")]
    Task(String),
}

/// The kind of a stored object, which prefixes its id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdKind {
    /// `trj_`.
    Trajectory,
    /// `pln_`.
    Plan,
    /// `msn_`.
    Mission,
}

impl IdKind {
    /// The id prefix, with its underscore.
    pub fn prefix(self) -> &'static str {
        match self {
            IdKind::Trajectory => "trj_",
            IdKind::Plan => "pln_",
            IdKind::Mission => "msn_",
        }
    }
}

/// A new id of `kind` created at `unix_ms`: the prefix and a ULID (48-bit time, 80 random bits
/// from the operating system), e.g. `trj_01JF3W6Q9K6Z9T0ZP6X5Y1V2QH`.
pub fn new_id(kind: IdKind, unix_ms: u64) -> Result<String, StoreError> {
    let mut random = [0u8; 16];
    getrandom::fill(&mut random).map_err(|e| StoreError::Random(e.to_string()))?;
    let ulid = ulid::Ulid::from_parts(unix_ms, u128::from_le_bytes(random));
    Ok(format!("{}{ulid}", kind.prefix()))
}

/// `unix_ms` as RFC 3339 UTC with milliseconds, e.g. `2026-01-02T03:04:05.678Z`.
pub fn rfc3339(unix_ms: u64) -> String {
    humantime::format_rfc3339_millis(UNIX_EPOCH + Duration::from_millis(unix_ms)).to_string()
}

/// Which page of a list to return, newest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Page {
    /// Most items to return.
    pub limit: u32,
    /// Items to skip.
    pub offset: u32,
}

/// A stored trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrajectoryRecord {
    /// Its id (`trj_...`).
    pub id: String,
    /// The operator's name for it, if given.
    pub name: Option<String>,
    /// When it was stored (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub created_at: String,
    /// The trajectory.
    pub trajectory: Trajectory,
}

/// A trajectory in a list: everything but the waypoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrajectorySummary {
    /// Its id.
    pub id: String,
    /// The operator's name for it, if given.
    pub name: Option<String>,
    /// When it was stored (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub created_at: String,
    /// Number of waypoints.
    pub waypoints: usize,
}

/// A stored plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlanRecord {
    /// Its id (`pln_...`).
    pub id: String,
    /// The trajectory it plans.
    pub trajectory_id: String,
    /// When it was stored (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub created_at: String,
    /// The plan.
    pub plan: Plan,
}

/// A plan in a list: its request and totals, not its waypoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlanSummary {
    /// Its id.
    pub id: String,
    /// The trajectory it plans.
    pub trajectory_id: String,
    /// When it was stored (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub created_at: String,
    /// The quality measure used.
    pub metric: Metric,
    /// Samples drawn per waypoint.
    pub samples_per_waypoint: usize,
    /// The sampler's seed.
    pub seed: u64,
    /// Number of planned poses (the trajectory's waypoints and those the planner inserted).
    pub waypoints: usize,
    /// Sum of the robots' path lengths (m).
    pub total_path_length: f64,
    /// Smallest cone margin over the waypoints.
    pub min_cone_margin: f64,
}

/// A stored plan job: what it plans, with which options, and where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRecord {
    /// Its id (`pln_...`), also the id of its plan once done.
    pub id: String,
    /// The trajectory it plans.
    pub trajectory_id: String,
    /// When it was submitted (RFC 3339, UTC).
    pub created_at: String,
    /// When its state was last recorded (RFC 3339, UTC).
    pub updated_at: String,
    /// Its options.
    pub request: JobRequest,
    /// Its state.
    pub state: JobState,
}

/// A stored mission with its last recorded state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionRecord {
    /// Its id (`msn_...`).
    pub id: String,
    /// The plan it flies; `None` for a recovery (a team found airborne with no mission and
    /// landed: no plan).
    pub plan_id: Option<String>,
    /// When it was created (RFC 3339, UTC).
    pub created_at: String,
    /// When its state was last recorded (RFC 3339, UTC).
    pub updated_at: String,
    /// Its last recorded state (phase, progress, metrics, failsafe reason, tlog, events).
    pub status: MissionStatus,
}

/// The store's handle; cheap to clone (all clones share one connection).
#[derive(Clone)]
pub struct Store {
    inner: Arc<Inner>,
}

struct Inner {
    conn: Mutex<Connection>,
    path: PathBuf,
    interrupted: Vec<String>,
    interrupted_jobs: Vec<String>,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store")
            .field("path", &self.inner.path)
            .finish_non_exhaustive()
    }
}

/// The name of a [`MissionPhase`] as JSON writes it (`following`), also the `phase` column.
pub fn phase_name(phase: MissionPhase) -> String {
    phase.name().to_string()
}

fn to_json<T: Serialize>(kind: &'static str, value: &T) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|source| StoreError::Serialize { kind, source })
}

fn from_json<T: serde::de::DeserializeOwned>(
    kind: &'static str,
    id: &str,
    text: &str,
) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|source| StoreError::Corrupt {
        kind,
        id: id.to_string(),
        source,
    })
}

fn ms(v: i64) -> u64 {
    u64::try_from(v).unwrap_or(0)
}

fn sql_ms(unix_ms: u64) -> i64 {
    i64::try_from(unix_ms).unwrap_or(i64::MAX)
}

impl Store {
    /// Opens (creating if needed) the database in `data_dir`, applies the schema, and marks the
    /// missions that were still flying as interrupted at `now_unix_ms`. Blocking: call it before
    /// serving, or from a blocking task.
    pub fn open(data_dir: impl AsRef<Path>, now_unix_ms: u64) -> Result<Store, StoreError> {
        let dir = data_dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|source| StoreError::CreateDir {
            path: dir.display().to_string(),
            source,
        })?;
        let path = dir.join(DATABASE_FILE);
        let mut conn = Connection::open(&path)?;
        conn.busy_timeout(Duration::from_secs(5))?;
        let mode: String = conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))?;
        if !mode.eq_ignore_ascii_case("wal") {
            tracing::warn!(%mode, "SQLite refused WAL mode; writes stay durable with FULL sync");
        }
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.pragma_update(None, "foreign_keys", true)?;
        migrate(&mut conn)?;
        let interrupted = mark_interrupted(&mut conn, now_unix_ms)?;
        if !interrupted.is_empty() {
            tracing::warn!(missions = ?interrupted, "marked missions interrupted by the last stop");
        }
        let interrupted_jobs = fail_interrupted_jobs(&mut conn, now_unix_ms)?;
        if !interrupted_jobs.is_empty() {
            tracing::warn!(jobs = ?interrupted_jobs, "failed plan jobs interrupted by the last stop");
        }
        Ok(Store {
            inner: Arc::new(Inner {
                conn: Mutex::new(conn),
                path,
                interrupted,
                interrupted_jobs,
            }),
        })
    }

    /// Path of the database file.
    pub fn path(&self) -> &Path {
        &self.inner.path
    }

    /// The missions [`Store::open`] found flying and marked interrupted.
    pub fn interrupted_at_open(&self) -> &[String] {
        &self.inner.interrupted
    }

    /// The plan jobs [`Store::open`] found queued or running and failed as `interrupted`.
    pub fn jobs_interrupted_at_open(&self) -> &[String] {
        &self.inner.interrupted_jobs
    }

    /// Runs `f` with the connection on the blocking pool.
    async fn call<T, F>(&self, f: F) -> Result<T, StoreError>
    where
        T: Send + 'static,
        F: FnOnce(&mut Connection) -> Result<T, StoreError> + Send + 'static,
    {
        let inner = self.inner.clone();
        tokio::task::spawn_blocking(move || {
            // A panic while holding the lock leaves the connection usable: SQLite rolls back
            // an unfinished transaction when it is dropped.
            let mut conn = inner.conn.lock().unwrap_or_else(|p| p.into_inner());
            f(&mut conn)
        })
        .await
        .map_err(|e| StoreError::Task(e.to_string()))?
    }

    /// Appends one record to the audit trail (see [`crate::audit::record`]).
    pub async fn insert_audit(&self, e: crate::audit::AuditEntry) -> Result<(), StoreError> {
        self.call(move |c| {
            c.execute(
                "INSERT INTO audit (time_ms, actor, client, request, body, status, outcome) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                params![
                    sql_ms(e.time_ms),
                    e.actor,
                    e.client,
                    e.request,
                    e.body,
                    e.status,
                    e.outcome
                ],
            )?;
            Ok(())
        })
        .await
    }

    /// The audit records `q` selects, newest first.
    pub async fn audit(
        &self,
        q: crate::audit::AuditQuery,
    ) -> Result<Vec<crate::audit::AuditRecord>, StoreError> {
        self.call(move |c| {
            let mut stmt = c.prepare(
                "SELECT seq, time_ms, actor, client, request, body, status, outcome FROM audit \
                 WHERE time_ms >= ?1 AND time_ms < ?2 AND (?3 IS NULL OR actor = ?3) \
                 ORDER BY seq DESC LIMIT ?4 OFFSET ?5",
            )?;
            let since = q.since_ms.map_or(i64::MIN, sql_ms);
            let until = q.until_ms.map_or(i64::MAX, sql_ms);
            let rows = stmt.query_map(
                params![since, until, q.actor, q.page.limit, q.page.offset],
                |r| {
                    let time_ms = ms(r.get(1)?);
                    Ok(crate::audit::AuditRecord {
                        seq: r.get(0)?,
                        time_ms,
                        time: rfc3339(time_ms),
                        actor: r.get(2)?,
                        client: r.get(3)?,
                        request: r.get(4)?,
                        body: r.get(5)?,
                        status: r.get(6)?,
                        outcome: r.get(7)?,
                    })
                },
            )?;
            Ok(rows.collect::<Result<Vec<_>, _>>()?)
        })
        .await
    }

    /// Stores a (validated) trajectory under a new id.
    pub async fn insert_trajectory(
        &self,
        name: Option<String>,
        trajectory: Trajectory,
        unix_ms: u64,
    ) -> Result<TrajectoryRecord, StoreError> {
        self.call(move |c| {
            let id = new_id(IdKind::Trajectory, unix_ms)?;
            let body = to_json("trajectory", &trajectory)?;
            c.execute(
                "INSERT INTO trajectories (id, name, created_ms, waypoints, body) \
                 VALUES (?1, ?2, ?3, ?4, ?5)",
                params![
                    id,
                    name,
                    sql_ms(unix_ms),
                    trajectory.waypoints.len() as i64,
                    body
                ],
            )?;
            Ok(TrajectoryRecord {
                id,
                name,
                created_at: rfc3339(unix_ms),
                trajectory,
            })
        })
        .await
    }

    /// The trajectory `id`, if stored.
    pub async fn trajectory(&self, id: &str) -> Result<Option<TrajectoryRecord>, StoreError> {
        let id = id.to_string();
        self.call(move |c| {
            let row = row_by_id::<Option<String>>(
                c,
                "SELECT name, created_ms, body FROM trajectories WHERE id = ?1",
                &id,
            )?;
            row.map(|(name, created, body)| {
                Ok(TrajectoryRecord {
                    trajectory: from_json("trajectory", &id, &body)?,
                    id,
                    name,
                    created_at: rfc3339(ms(created)),
                })
            })
            .transpose()
        })
        .await
    }

    /// The stored trajectories, newest first.
    pub async fn trajectories(&self, page: Page) -> Result<Vec<TrajectorySummary>, StoreError> {
        self.call(move |c| {
            let mut stmt = c.prepare(
                "SELECT id, name, created_ms, waypoints FROM trajectories \
                 ORDER BY created_ms DESC, id DESC LIMIT ?1 OFFSET ?2",
            )?;
            let rows = stmt.query_map(params![page.limit, page.offset], |r| {
                Ok(TrajectorySummary {
                    id: r.get(0)?,
                    name: r.get(1)?,
                    created_at: rfc3339(ms(r.get(2)?)),
                    waypoints: usize::try_from(r.get::<_, i64>(3)?).unwrap_or(0),
                })
            })?;
            Ok(rows.collect::<Result<Vec<_>, _>>()?)
        })
        .await
    }

    /// The plan `id`, if stored.
    pub async fn plan(&self, id: &str) -> Result<Option<PlanRecord>, StoreError> {
        let id = id.to_string();
        self.call(move |c| {
            let row = row_by_id::<String>(
                c,
                "SELECT trajectory_id, created_ms, body FROM plans WHERE id = ?1",
                &id,
            )?;
            row.map(|(trajectory_id, created, body)| {
                Ok(PlanRecord {
                    plan: from_json("plan", &id, &body)?,
                    id,
                    trajectory_id,
                    created_at: rfc3339(ms(created)),
                })
            })
            .transpose()
        })
        .await
    }

    /// The stored plans, newest first (their totals, without waypoints).
    pub async fn plans(&self, page: Page) -> Result<Vec<PlanSummary>, StoreError> {
        self.call(move |c| {
            let mut stmt = c.prepare(
                "SELECT id, trajectory_id, created_ms, body FROM plans \
                 ORDER BY created_ms DESC, id DESC LIMIT ?1 OFFSET ?2",
            )?;
            let rows = stmt.query_map(params![page.limit, page.offset], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, i64>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })?;
            let mut out = Vec::new();
            for row in rows {
                let (id, trajectory_id, created, body) = row?;
                let plan: Plan = from_json("plan", &id, &body)?;
                out.push(plan_summary(id, trajectory_id, created, &plan));
            }
            Ok(out)
        })
        .await
    }

    /// Stores a new `queued` plan job of trajectory `trajectory_id` under a new id.
    pub async fn insert_job(
        &self,
        trajectory_id: String,
        request: JobRequest,
        unix_ms: u64,
    ) -> Result<JobRecord, StoreError> {
        self.call(move |c| {
            let id = new_id(IdKind::Plan, unix_ms)?;
            let state = JobState::Queued;
            insert_job(c, &id, &trajectory_id, sql_ms(unix_ms), &request, &state)?;
            Ok(JobRecord {
                id,
                trajectory_id,
                created_at: rfc3339(unix_ms),
                updated_at: rfc3339(unix_ms),
                request,
                state,
            })
        })
        .await
    }

    /// Records `state` for job `id`, with its `plan` (stored under the job's id) when `done`, in
    /// one transaction. A job already in a final state takes no update (a late step cannot undo
    /// `cancelled`). Returns whether the job was changed (false for unknown ids and final jobs).
    pub async fn update_job(
        &self,
        id: &str,
        state: JobState,
        plan: Option<Plan>,
        unix_ms: u64,
    ) -> Result<bool, StoreError> {
        let id = id.to_string();
        self.call(move |c| {
            let tx = c.transaction()?;
            if !update_job(&tx, &id, &state, unix_ms)? {
                return Ok(false);
            }
            if let Some(plan) = plan {
                tx.execute(
                    "INSERT INTO plans (id, trajectory_id, created_ms, body) \
                     SELECT id, trajectory_id, ?2, ?3 FROM plan_jobs WHERE id = ?1",
                    params![id, sql_ms(unix_ms), to_json("plan", &plan)?],
                )?;
            }
            tx.commit()?;
            Ok(true)
        })
        .await
    }

    /// The plan job `id`, if stored.
    pub async fn job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        let id = id.to_string();
        self.call(move |c| {
            let mut stmt = c.prepare(&format!("{JOB_SELECT} WHERE j.id = ?1"))?;
            let mut rows = stmt.query_map([&id], job_row)?;
            rows.next()
                .transpose()?
                .map(|row| parse_job(row).map(|(job, _)| job))
                .transpose()
        })
        .await
    }

    /// The stored plan jobs, newest first, each with the summary of its plan once done.
    pub async fn jobs(
        &self,
        page: Page,
    ) -> Result<Vec<(JobRecord, Option<PlanSummary>)>, StoreError> {
        self.call(move |c| {
            let mut stmt = c.prepare(&format!(
                "{JOB_SELECT} ORDER BY j.created_ms DESC, j.id DESC LIMIT ?1 OFFSET ?2"
            ))?;
            let rows = stmt.query_map(params![page.limit, page.offset], job_row)?;
            let mut out = Vec::new();
            for row in rows {
                out.push(parse_job(row?)?);
            }
            Ok(out)
        })
        .await
    }

    /// Creates a mission of plan `plan_id` under a new id, in phase `pending` with `waypoints`
    /// waypoints.
    pub async fn insert_mission(
        &self,
        plan_id: String,
        waypoints: usize,
        unix_ms: u64,
    ) -> Result<MissionRecord, StoreError> {
        self.call(move |c| insert_mission(c, Some(plan_id), waypoints, unix_ms))
            .await
    }

    /// Creates a recovery mission (no plan: the team found airborne with no mission, landed
    /// on the operator's word) under a new id, in phase `pending`.
    pub async fn insert_recovery(&self, unix_ms: u64) -> Result<MissionRecord, StoreError> {
        self.call(move |c| insert_mission(c, None, 0, unix_ms))
            .await
    }

    /// Deletes mission `id` (one the gateway refused to start). Returns whether it existed.
    pub async fn delete_mission(&self, id: &str) -> Result<bool, StoreError> {
        let id = id.to_string();
        self.call(move |c| Ok(c.execute("DELETE FROM missions WHERE id = ?1", [&id])? > 0))
            .await
    }

    /// Records the state of mission `status.id`. A mission already in a final phase only takes
    /// updates in that same phase (a late snapshot cannot undo `completed`). Returns whether a
    /// row was changed (false for unknown ids).
    pub async fn update_mission(
        &self,
        status: MissionStatus,
        unix_ms: u64,
    ) -> Result<bool, StoreError> {
        self.call(move |c| update_mission(c, &status, unix_ms))
            .await
    }

    /// The mission `id`, if stored.
    pub async fn mission(&self, id: &str) -> Result<Option<MissionRecord>, StoreError> {
        let id = id.to_string();
        self.call(move |c| {
            let mut stmt = c.prepare(
                "SELECT id, plan_id, created_ms, updated_ms, status FROM missions WHERE id = ?1",
            )?;
            let mut rows = stmt.query_map([&id], mission_row)?;
            rows.next().transpose()?.map(parse_mission).transpose()
        })
        .await
    }

    /// The stored missions, newest first.
    pub async fn missions(&self, page: Page) -> Result<Vec<MissionRecord>, StoreError> {
        self.call(move |c| {
            let mut stmt = c.prepare(
                "SELECT id, plan_id, created_ms, updated_ms, status FROM missions \
                 ORDER BY created_ms DESC, id DESC LIMIT ?1 OFFSET ?2",
            )?;
            let rows = stmt.query_map(params![page.limit, page.offset], mission_row)?;
            let mut out = Vec::new();
            for row in rows {
                out.push(parse_mission(row?)?);
            }
            Ok(out)
        })
        .await
    }

    /// Follows the gateway's telemetry until the sender is dropped or `stop` turns true, and
    /// records every mission it shows: on each phase change, at most once per second of gateway
    /// time while the phase stays, and its final state. The control loop never waits for it:
    /// `telemetry` is a watch channel, so a slow disk only makes it skip snapshots.
    pub async fn record_missions(
        self,
        mut telemetry: watch::Receiver<Arc<Telemetry>>,
        mut stop: watch::Receiver<bool>,
        unix_ms: impl Fn() -> u64 + Send + 'static,
    ) {
        let mut recorder = Recorder::default();
        telemetry.mark_changed();
        loop {
            tokio::select! {
                changed = telemetry.changed() => if changed.is_err() { break },
                _ = stop.wait_for(|s| *s) => break,
            }
            let snapshot = telemetry.borrow_and_update().clone();
            if let Some(status) = recorder.due(&snapshot) {
                let id = status.id.clone();
                match self.update_mission(status, unix_ms()).await {
                    Ok(_) => {}
                    Err(e) => tracing::error!(mission = %id, error = %e, "cannot record mission"),
                }
            }
        }
    }
}

/// Decides which telemetry snapshots are worth a write.
#[derive(Debug, Default)]
struct Recorder {
    /// (mission id, phase, gateway time) of the last write.
    last: Option<(String, MissionPhase, f64)>,
}

impl Recorder {
    fn due(&mut self, t: &Telemetry) -> Option<MissionStatus> {
        let m = t.mission.as_ref()?;
        let due = match &self.last {
            Some((id, phase, at)) if *id == m.id && *phase == m.phase => {
                !m.phase.is_final() && t.time_s - at >= PROGRESS_WRITE_PERIOD_S
            }
            _ => true,
        };
        if due {
            self.last = Some((m.id.clone(), m.phase, t.time_s));
            Some(m.clone())
        } else {
            None
        }
    }
}

/// The row of `sql` (selecting one column of type `A`, `created_ms` and `body`) for `id`.
fn row_by_id<A: rusqlite::types::FromSql>(
    c: &Connection,
    sql: &str,
    id: &str,
) -> Result<Option<(A, i64, String)>, StoreError> {
    Ok(
        c.query_row(sql, [id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .optional()?,
    )
}

type MissionRow = (String, Option<String>, i64, i64, String);

fn mission_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<MissionRow> {
    Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
}

fn parse_mission(
    (id, plan_id, created, updated, status): MissionRow,
) -> Result<MissionRecord, StoreError> {
    Ok(MissionRecord {
        status: from_json("mission", &id, &status)?,
        id,
        plan_id,
        created_at: rfc3339(ms(created)),
        updated_at: rfc3339(ms(updated)),
    })
}

/// Inserts a new mission (of plan `plan_id`, none for a recovery) in phase `pending`.
fn insert_mission(
    c: &Connection,
    plan_id: Option<String>,
    waypoints: usize,
    unix_ms: u64,
) -> Result<MissionRecord, StoreError> {
    let id = new_id(IdKind::Mission, unix_ms)?;
    let status = MissionStatus {
        id: id.clone(),
        phase: MissionPhase::Pending,
        progress_s: 0.0,
        waypoints,
        metrics: Default::default(),
        hold_reason: None,
        tlog: None,
        tlog_write_errors: 0,
        events: Vec::new(),
    };
    c.execute(
        "INSERT INTO missions (id, plan_id, created_ms, updated_ms, phase, final, status) \
         VALUES (?1, ?2, ?3, ?3, ?4, ?5, ?6)",
        params![
            id,
            plan_id,
            sql_ms(unix_ms),
            phase_name(status.phase),
            status.phase.is_final(),
            to_json("mission", &status)?
        ],
    )?;
    Ok(MissionRecord {
        id,
        plan_id,
        created_at: rfc3339(unix_ms),
        updated_at: rfc3339(unix_ms),
        status,
    })
}

fn update_mission(
    c: &Connection,
    status: &MissionStatus,
    unix_ms: u64,
) -> Result<bool, StoreError> {
    let changed = c.execute(
        "UPDATE missions SET phase = ?2, final = ?3, status = ?4, updated_ms = ?5 \
         WHERE id = ?1 AND (final = 0 OR phase = ?2)",
        params![
            status.id,
            phase_name(status.phase),
            status.phase.is_final(),
            to_json("mission", status)?,
            sql_ms(unix_ms)
        ],
    )?;
    Ok(changed > 0)
}

/// The columns [`job_row`] reads: the job's and its plan's body (NULL unless done).
const JOB_SELECT: &str = "SELECT j.id, j.trajectory_id, j.created_ms, j.updated_ms, j.request, \
     j.state, p.body FROM plan_jobs j LEFT JOIN plans p ON p.id = j.id";

type JobRow = (String, String, i64, i64, String, String, Option<String>);

fn job_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<JobRow> {
    Ok((
        r.get(0)?,
        r.get(1)?,
        r.get(2)?,
        r.get(3)?,
        r.get(4)?,
        r.get(5)?,
        r.get(6)?,
    ))
}

fn parse_job(
    (id, trajectory_id, created, updated, request, state, plan): JobRow,
) -> Result<(JobRecord, Option<PlanSummary>), StoreError> {
    let summary = match plan {
        Some(body) => {
            let plan: Plan = from_json("plan", &id, &body)?;
            Some(plan_summary(
                id.clone(),
                trajectory_id.clone(),
                created,
                &plan,
            ))
        }
        None => None,
    };
    let job = JobRecord {
        request: from_json("plan job", &id, &request)?,
        state: from_json("plan job", &id, &state)?,
        id,
        trajectory_id,
        created_at: rfc3339(ms(created)),
        updated_at: rfc3339(ms(updated)),
    };
    Ok((job, summary))
}

/// The list entry of `plan`, stored as `id` at `created_ms`.
fn plan_summary(id: String, trajectory_id: String, created_ms: i64, plan: &Plan) -> PlanSummary {
    PlanSummary {
        id,
        trajectory_id,
        created_at: rfc3339(ms(created_ms)),
        metric: plan.metric,
        samples_per_waypoint: plan.samples_per_waypoint,
        seed: plan.seed,
        waypoints: plan.waypoints.len(),
        total_path_length: plan.totals.total_path_length,
        min_cone_margin: plan.totals.min_cone_margin,
    }
}

/// Writes `state` of job `id` unless the stored job is final; returns whether it did.
fn update_job(
    c: &Connection,
    id: &str,
    state: &JobState,
    unix_ms: u64,
) -> Result<bool, StoreError> {
    let status = state.status();
    let changed = c.execute(
        "UPDATE plan_jobs SET status = ?2, final = ?3, state = ?4, updated_ms = ?5 \
         WHERE id = ?1 AND final = 0",
        params![
            id,
            status.name(),
            status.is_final(),
            to_json("plan job", state)?,
            sql_ms(unix_ms)
        ],
    )?;
    Ok(changed > 0)
}

/// Schema 2 -> 3: every stored plan becomes a `done` job of its trajectory, created when the
/// plan was, with the request its plan records (metric, samples per pose, seed).
fn migrate_v2_jobs(tx: &Connection) -> Result<(), StoreError> {
    let rows: Vec<(String, String, i64, String)> = {
        let mut stmt = tx.prepare(
            "SELECT id, trajectory_id, created_ms, body FROM plans \
             WHERE id NOT IN (SELECT id FROM plan_jobs)",
        )?;
        stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))?
            .collect::<Result<_, _>>()?
    };
    for (id, trajectory_id, created, body) in rows {
        let plan: Plan = from_json("plan", &id, &body)?;
        let request = JobRequest {
            metric: plan.metric,
            samples: plan.samples_per_waypoint,
            seed: plan.seed,
        };
        insert_job(tx, &id, &trajectory_id, created, &request, &JobState::Done)?;
    }
    Ok(())
}

/// Inserts the row of job `id` in `state`, created (and updated) at `created_ms`.
fn insert_job(
    c: &Connection,
    id: &str,
    trajectory_id: &str,
    created_ms: i64,
    request: &JobRequest,
    state: &JobState,
) -> Result<(), StoreError> {
    let status = state.status();
    c.execute(
        "INSERT INTO plan_jobs (id, trajectory_id, created_ms, updated_ms, status, final, \
         request, state) VALUES (?1, ?2, ?3, ?3, ?4, ?5, ?6, ?7)",
        params![
            id,
            trajectory_id,
            created_ms,
            status.name(),
            status.is_final(),
            to_json("plan job", request)?,
            to_json("plan job", state)?
        ],
    )?;
    Ok(())
}

/// Fails every job not in a final state as `interrupted`; returns their ids.
fn fail_interrupted_jobs(c: &mut Connection, unix_ms: u64) -> Result<Vec<String>, StoreError> {
    interrupt_rows(
        c,
        "SELECT id, state FROM plan_jobs WHERE final = 0",
        "plan job",
        |tx, id, mut state: JobState| {
            let status = state.status();
            Ok(state.fail(JobError::interrupted(status)).is_ok()
                && update_job(tx, id, &state, unix_ms)?)
        },
    )
}

/// In one transaction, parses the JSON document (of `kind`) of every `(id, document)` row that
/// `select` returns and hands it to `interrupt`, which records it interrupted and says whether
/// it did; returns the ids it did.
fn interrupt_rows<T: serde::de::DeserializeOwned>(
    c: &mut Connection,
    select: &str,
    kind: &'static str,
    mut interrupt: impl FnMut(&Connection, &str, T) -> Result<bool, StoreError>,
) -> Result<Vec<String>, StoreError> {
    let tx = c.transaction()?;
    let rows: Vec<(String, String)> = {
        let mut stmt = tx.prepare(select)?;
        stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<Result<_, _>>()?
    };
    let mut ids = Vec::with_capacity(rows.len());
    for (id, text) in rows {
        let document: T = from_json(kind, &id, &text)?;
        if interrupt(&tx, &id, document)? {
            ids.push(id);
        }
    }
    tx.commit()?;
    Ok(ids)
}

/// Brings the database to [`SCHEMA_VERSION`] in one transaction: creates the tables of a new
/// file, migrates the mission rows of a version-1 file and the plans of a version-1 or -2 file
/// (to done jobs), refuses a newer one.
fn migrate(c: &mut Connection) -> Result<(), StoreError> {
    let tx = c.transaction()?;
    let version: i64 = tx.query_row("PRAGMA user_version", [], |r| r.get(0))?;
    if version > SCHEMA_VERSION {
        return Err(StoreError::Schema {
            found: version,
            known: SCHEMA_VERSION,
        });
    }
    tx.execute_batch(SCHEMA)?;
    tx.execute_batch(&format!(
        "CREATE TABLE IF NOT EXISTS missions {MISSIONS_COLUMNS};"
    ))?;
    if version == 1 {
        migrate_rows(&tx, "plans", "body", "plan", migrate_v1_plan)?;
        migrate_rows(&tx, "missions", "status", "mission", migrate_v1_status)?;
    }
    if version < 3 {
        migrate_v2_jobs(&tx)?;
    }
    if (1..4).contains(&version) {
        migrate_v3_missions(&tx)?;
    }
    tx.pragma_update(None, "user_version", SCHEMA_VERSION)?;
    tx.commit()?;
    Ok(())
}

/// Schema 4's `missions` table (a NULL `plan_id` for a recovery) in place of an older one,
/// its rows unchanged: SQLite cannot drop a column's NOT NULL, so the table is rebuilt.
fn migrate_v3_missions(tx: &Connection) -> Result<(), StoreError> {
    tx.execute_batch(&format!(
        "CREATE TABLE missions_v4 {MISSIONS_COLUMNS};
        INSERT INTO missions_v4 (id, plan_id, created_ms, updated_ms, phase, final, status)
            SELECT id, plan_id, created_ms, updated_ms, phase, final, status FROM missions;
        DROP TABLE missions;
        ALTER TABLE missions_v4 RENAME TO missions;"
    ))?;
    Ok(())
}

/// Rewrites the JSON column `column` of every row of `table` (documents of `kind`) with
/// `convert`; a row that does not convert is corrupt and fails the migration.
fn migrate_rows<T: Serialize>(
    tx: &Connection,
    table: &str,
    column: &str,
    kind: &'static str,
    convert: fn(serde_json::Value) -> Result<T, serde_json::Error>,
) -> Result<(), StoreError> {
    let rows: Vec<(String, String)> = {
        let mut stmt = tx.prepare(&format!("SELECT id, {column} FROM {table}"))?;
        stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<Result<_, _>>()?
    };
    for (id, text) in rows {
        let old: serde_json::Value = from_json(kind, &id, &text)?;
        let new = convert(old).map_err(|source| StoreError::Corrupt {
            kind,
            id: id.clone(),
            source,
        })?;
        tx.execute(
            &format!("UPDATE {table} SET {column} = ?2 WHERE id = ?1"),
            params![id, to_json(kind, &new)?],
        )?;
    }
    Ok(())
}

/// A plan as schema 1 stored it, in schema 2's shape. Schema 1 planned one pose per trajectory
/// waypoint, so pose k is trajectory waypoint k (`trajectory_waypoint` k, `trajectory_s` k) and
/// `trajectory_waypoints` is the number of poses; the totals gain the largest robot step and the
/// mean of the poses' lowest natural frequencies (both from the poses' own figures). A frequency
/// plan's `max_eig_min` choice (the stiffest equilibrium, which schema 2's frequency metric
/// measures by its lowest natural frequency) reads `max_frequency`, and its `metric_value`
/// becomes schema 2's -f_min (Hz) from the pose's recorded frequencies.
pub fn migrate_v1_plan(mut v1: serde_json::Value) -> Result<Plan, serde_json::Error> {
    use serde::de::Error;
    use serde_json::{Value, json};
    let Value::Object(plan) = &mut v1 else {
        return Err(serde_json::Error::custom("a plan is a JSON object"));
    };
    let Some(Value::Array(poses)) = plan.get_mut("waypoints") else {
        return Err(serde_json::Error::missing_field("waypoints"));
    };
    let n = poses.len();
    let (mut max_step, mut lowest_sum) = (0.0_f64, 0.0_f64);
    for (k, pose) in poses.iter_mut().enumerate() {
        let Value::Object(pose) = pose else {
            return Err(serde_json::Error::custom(
                "a planned waypoint is a JSON object",
            ));
        };
        pose.insert("trajectory_waypoint".into(), json!(k));
        pose.insert("trajectory_s".into(), json!(k as f64));
        let step: [f64; 3] =
            serde_json::from_value(pose.get("step_m").cloned().unwrap_or_default())?;
        max_step = step.iter().copied().fold(max_step, f64::max);
        let freqs: [f64; 3] = serde_json::from_value(
            pose.get("natural_frequencies_hz")
                .cloned()
                .unwrap_or_default(),
        )?;
        lowest_sum += freqs[0];
        let selection: V1Selection =
            serde_json::from_value(pose.get("selection").cloned().unwrap_or_default())?;
        pose.insert("selection".into(), serde_json::to_value(selection.v2())?);
        if selection == V1Selection::MaxEigMin {
            pose.insert("metric_value".into(), json!(-freqs[0]));
        }
    }
    plan.insert("trajectory_waypoints".into(), json!(n));
    let Some(Value::Object(totals)) = plan.get_mut("totals") else {
        return Err(serde_json::Error::missing_field("totals"));
    };
    totals.insert("max_robot_step_m".into(), json!(max_step));
    let mean = if n > 0 { lowest_sum / n as f64 } else { 0.0 };
    totals.insert("mean_natural_frequency_hz".into(), json!(mean));
    serde_json::from_value(v1)
}

/// A mission status as schema 1 stored it, in schema 2's types: `failsafe_reason` (text)
/// becomes `hold_reason` (an operator's abort is [`HoldReason::Aborted`], the only reason
/// version 1 gave that phase; any other text is kept as [`HoldReason::Legacy`]), each event's
/// `text` becomes an [`EventKind::Legacy`] event, and `tlog_write_errors` (not counted then)
/// is 0.
pub fn migrate_v1_status(mut v1: serde_json::Value) -> Result<MissionStatus, serde_json::Error> {
    use serde::de::Error;
    use serde_json::{Value, json};
    let Value::Object(row) = &mut v1 else {
        return Err(serde_json::Error::custom(
            "a mission status is a JSON object",
        ));
    };
    let phase: MissionPhase =
        serde_json::from_value(row.get("phase").cloned().unwrap_or(Value::Null))?;
    let reason = match row.remove("failsafe_reason") {
        None | Some(Value::Null) => None,
        Some(text) => {
            let message: String = serde_json::from_value(text)?;
            Some(match phase {
                MissionPhase::Aborted => HoldReason::Aborted,
                _ => HoldReason::Legacy { message },
            })
        }
    };
    row.insert("hold_reason".into(), serde_json::to_value(reason)?);
    let events: Vec<V1Event> =
        serde_json::from_value(row.remove("events").unwrap_or_else(|| json!([])))?;
    let events: Vec<MissionEvent> = events
        .into_iter()
        .map(|e| MissionEvent {
            t_s: e.t_s,
            event: EventKind::Legacy { message: e.text },
        })
        .collect();
    row.insert("events".into(), serde_json::to_value(events)?);
    row.insert("tlog_write_errors".into(), json!(0));
    serde_json::from_value(v1)
}

/// How schema 1 chose a plan's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum V1Selection {
    MaxConeMargin,
    MinDistance,
    MaxEigMin,
}

impl V1Selection {
    /// The schema-2 rule it reads as.
    fn v2(self) -> Selection {
        match self {
            V1Selection::MaxConeMargin => Selection::MaxConeMargin,
            V1Selection::MinDistance => Selection::MinDistance,
            V1Selection::MaxEigMin => Selection::MaxFrequency,
        }
    }
}

/// An event as schema 1 stored it.
#[derive(Deserialize)]
struct V1Event {
    t_s: f64,
    text: String,
}

/// Marks every mission not in a final phase as interrupted; returns their ids.
fn mark_interrupted(c: &mut Connection, unix_ms: u64) -> Result<Vec<String>, StoreError> {
    interrupt_rows(
        c,
        "SELECT id, status FROM missions WHERE final = 0",
        "mission",
        |tx, _, mut status: MissionStatus| {
            let reason = HoldReason::Interrupted {
                phase: status.phase,
            };
            let t_s = status.events.last().map_or(0.0, |e| e.t_s);
            status.events.push(MissionEvent {
                t_s,
                event: EventKind::PhaseChanged {
                    from: status.phase,
                    to: MissionPhase::Interrupted,
                    reason: Some(reason.clone()),
                },
            });
            status.phase = MissionPhase::Interrupted;
            status.hold_reason.get_or_insert(reason);
            update_mission(tx, &status, unix_ms)?;
            Ok(true)
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phase_names_are_the_json_names() {
        assert_eq!(
            phase_name(MissionPhase::EnteringOffboard),
            "entering_offboard"
        );
    }

    #[test]
    fn ids_are_prefixed_sorted_and_distinct() {
        let a = new_id(IdKind::Plan, 1_000).unwrap();
        let b = new_id(IdKind::Plan, 2_000).unwrap();
        assert!(a.starts_with("pln_") && a.len() == 4 + 26, "{a}");
        assert!(a < b);
        assert_ne!(new_id(IdKind::Plan, 1_000).unwrap(), a);
        assert_eq!(rfc3339(1_700_000_000_123), "2023-11-14T22:13:20.123Z");
    }

    fn status(id: &str, phase: MissionPhase, progress_s: f64) -> MissionStatus {
        MissionStatus {
            id: id.to_string(),
            phase,
            progress_s,
            waypoints: 2,
            metrics: Default::default(),
            hold_reason: None,
            tlog: None,
            tlog_write_errors: 0,
            events: Vec::new(),
        }
    }

    #[tokio::test]
    async fn round_trip_final_guard_and_interruption() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path(), 1_000).unwrap();
        let t = Trajectory::example("rotate120").unwrap();
        let tr = store
            .insert_trajectory(Some("turn".into()), t.clone(), 1_000)
            .await
            .unwrap();
        assert_eq!(store.trajectory(&tr.id).await.unwrap().unwrap(), tr);
        assert!(store.trajectory("trj_nope").await.unwrap().is_none());
        let page = Page {
            limit: 10,
            offset: 0,
        };
        assert_eq!(store.trajectories(page).await.unwrap()[0].waypoints, 2);

        let flying = store
            .insert_mission("pln_x".into(), 2, 2_000)
            .await
            .unwrap_err();
        // Foreign keys are on: a mission needs a stored plan.
        assert!(matches!(flying, StoreError::Sqlite(_)), "{flying}");

        let planner = crate::planning::Planner::new(&crate::config::Config::default());
        let opts = crate::planning::PlanOptions {
            metric: Metric::Distance,
            samples: 300,
            seed: 1,
        };
        let plan = planner.plan(&t, &opts).unwrap();
        let pr = store
            .insert_job(tr.id.clone(), opts.into(), 2_000)
            .await
            .unwrap();
        let mut state = pr.state.clone();
        state.start().unwrap();
        state.finish().unwrap();
        let stored = store.update_job(&pr.id, state, Some(plan.clone()), 2_000);
        assert!(stored.await.unwrap());
        assert_eq!(store.plan(&pr.id).await.unwrap().unwrap().plan, plan);
        assert_eq!(
            store.plans(page).await.unwrap()[0].waypoints,
            plan.waypoints.len()
        );

        let done = store.insert_mission(pr.id.clone(), 2, 3_000).await.unwrap();
        let live = store.insert_mission(pr.id.clone(), 2, 4_000).await.unwrap();
        assert!(
            store
                .update_mission(status(&done.id, MissionPhase::Completed, 1.0), 5_000)
                .await
                .unwrap()
        );
        // A late snapshot cannot undo a final phase.
        assert!(
            !store
                .update_mission(status(&done.id, MissionPhase::Following, 0.5), 6_000)
                .await
                .unwrap()
        );
        store
            .update_mission(status(&live.id, MissionPhase::Following, 0.4), 6_000)
            .await
            .unwrap();
        assert!(
            !store
                .update_mission(status("msn_unknown", MissionPhase::Following, 0.0), 6_000)
                .await
                .unwrap()
        );
        let listed = store.missions(page).await.unwrap();
        assert_eq!(listed[0].id, live.id, "newest first");
        drop(store);

        let reopened = Store::open(dir.path(), 9_000).unwrap();
        assert_eq!(
            reopened.interrupted_at_open(),
            std::slice::from_ref(&live.id)
        );
        let m = reopened.mission(&live.id).await.unwrap().unwrap();
        assert_eq!(m.status.phase, MissionPhase::Interrupted);
        assert_eq!(m.status.progress_s, 0.4);
        assert_eq!(
            m.status.hold_reason,
            Some(HoldReason::Interrupted {
                phase: MissionPhase::Following
            })
        );
        assert!(matches!(
            m.status.events.last().map(|e| &e.event),
            Some(EventKind::PhaseChanged {
                from: MissionPhase::Following,
                to: MissionPhase::Interrupted,
                ..
            })
        ));
        assert_eq!(m.updated_at, rfc3339(9_000));
        let d = reopened.mission(&done.id).await.unwrap().unwrap();
        assert_eq!(d.status.phase, MissionPhase::Completed);
    }

    /// A schema-3 file: every mission had a plan (`plan_id` NOT NULL); one plan stored.
    fn schema_3_file(path: &Path) -> Connection {
        let conn = Connection::open(path).unwrap();
        let v3 = MISSIONS_COLUMNS.replace(
            "plan_id     TEXT REFERENCES plans(id)",
            "plan_id     TEXT NOT NULL REFERENCES plans(id)",
        );
        assert_ne!(v3, MISSIONS_COLUMNS);
        conn.execute_batch(&format!("{SCHEMA} CREATE TABLE missions {v3};"))
            .unwrap();
        conn.execute_batch(
            "INSERT INTO trajectories VALUES ('trj_old', NULL, 1, 2, '{}');
             INSERT INTO plans VALUES ('pln_old', 'trj_old', 1, '{}');
             PRAGMA user_version = 3;",
        )
        .unwrap();
        conn
    }

    #[tokio::test]
    async fn a_recovery_is_a_mission_without_a_plan_also_in_a_schema_3_file() {
        let dir = tempfile::tempdir().unwrap();
        let conn = schema_3_file(&dir.path().join(DATABASE_FILE));
        let old = status("msn_old", MissionPhase::Following, 0.4);
        conn.execute(
            "INSERT INTO missions VALUES ('msn_old', 'pln_old', 1, 1, 'following', 0, ?1)",
            [serde_json::to_string(&old).unwrap()],
        )
        .unwrap();
        drop(conn);
        // Opened after the station died: the old mission interrupted, its row kept.
        let store = Store::open(dir.path(), 2_000).unwrap();
        assert_eq!(store.interrupted_at_open(), ["msn_old".to_string()]);
        let kept = store.mission("msn_old").await.unwrap().unwrap();
        assert_eq!(kept.plan_id.as_deref(), Some("pln_old"));
        assert_eq!(kept.status.phase, MissionPhase::Interrupted);
        // The recovery that lands the team found airborne: no plan.
        let recovery = store.insert_recovery(3_000).await.unwrap();
        assert_eq!(recovery.plan_id, None);
        assert_eq!(recovery.status.waypoints, 0);
        let mut holding = status(&recovery.id, MissionPhase::Holding, 0.0);
        holding.hold_reason = Some(HoldReason::Recovery);
        assert!(store.update_mission(holding, 3_500).await.unwrap());
        let page = Page {
            limit: 10,
            offset: 0,
        };
        let listed = store.missions(page).await.unwrap();
        assert_eq!(listed[0].id, recovery.id, "newest first");
        assert_eq!(listed[0].plan_id, None);
        assert_eq!(listed[0].status.hold_reason, Some(HoldReason::Recovery));
        assert!(store.delete_mission(&recovery.id).await.unwrap());
        drop(store);
        let conn = Connection::open(dir.path().join(DATABASE_FILE)).unwrap();
        let version: i64 = conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .unwrap();
        assert_eq!(version, SCHEMA_VERSION);
    }

    #[tokio::test]
    async fn jobs_record_their_states_and_an_unfinished_one_is_interrupted_on_open() {
        use crate::jobs::{JobErrorCode, JobStatus};
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path(), 1_000).unwrap();
        let t = Trajectory::example("rotate120").unwrap();
        let tr = store
            .insert_trajectory(None, t.clone(), 1_000)
            .await
            .unwrap();
        let request = JobRequest {
            metric: Metric::Distance,
            samples: 300,
            seed: 1,
        };
        let done = store
            .insert_job(tr.id.clone(), request, 2_000)
            .await
            .unwrap();
        let running = store
            .insert_job(tr.id.clone(), request, 3_000)
            .await
            .unwrap();
        let queued = store
            .insert_job(tr.id.clone(), request, 4_000)
            .await
            .unwrap();
        assert!(
            store
                .insert_job("trj_nope".into(), request, 1)
                .await
                .is_err()
        );
        assert_eq!(store.job(&queued.id).await.unwrap().unwrap(), queued);
        assert!(store.job("pln_nope").await.unwrap().is_none());

        let planner = crate::planning::Planner::new(&crate::config::Config::default());
        let opts = crate::planning::PlanOptions {
            metric: Metric::Distance,
            samples: 300,
            seed: 1,
        };
        let plan = planner.plan(&t, &opts).unwrap();
        let mut state = JobState::Queued;
        state.start().unwrap();
        assert!(
            store
                .update_job(&done.id, state.clone(), None, 5_000)
                .await
                .unwrap()
        );
        assert!(
            store
                .update_job(&running.id, state.clone(), None, 5_000)
                .await
                .unwrap()
        );
        state.finish().unwrap();
        assert!(
            store
                .update_job(&done.id, state.clone(), Some(plan.clone()), 6_000)
                .await
                .unwrap()
        );
        // Final: a late update is refused and stores no plan.
        let late = JobState::Cancelled { progress: 0.5 };
        assert!(!store.update_job(&done.id, late, None, 7_000).await.unwrap());
        assert!(
            !store
                .update_job("pln_nope", JobState::Done, Some(plan.clone()), 1)
                .await
                .unwrap()
        );
        assert!(store.plan("pln_nope").await.unwrap().is_none());
        assert_eq!(store.plan(&done.id).await.unwrap().unwrap().plan, plan);
        let page = Page {
            limit: 10,
            offset: 0,
        };
        let listed = store.jobs(page).await.unwrap();
        let ids: Vec<&str> = listed.iter().map(|(j, _)| j.id.as_str()).collect();
        assert_eq!(ids, [&queued.id, &running.id, &done.id], "newest first");
        assert!(listed[2].1.is_some() && listed[0].1.is_none());
        drop(store);

        let reopened = Store::open(dir.path(), 9_000).unwrap();
        let mut failed = reopened.jobs_interrupted_at_open().to_vec();
        failed.sort();
        assert_eq!(failed, [running.id.clone(), queued.id.clone()]);
        for (id, was) in [
            (&running.id, JobStatus::Running),
            (&queued.id, JobStatus::Queued),
        ] {
            let j = reopened.job(id).await.unwrap().unwrap();
            assert_eq!(j.state.status(), JobStatus::Failed);
            let error = j.state.error().unwrap();
            assert_eq!(error.code, JobErrorCode::Interrupted);
            assert_eq!(error, &JobError::interrupted(was));
            assert_eq!(j.updated_at, rfc3339(9_000));
        }
        assert_eq!(
            reopened.job(&done.id).await.unwrap().unwrap().state,
            JobState::Done
        );
    }

    #[test]
    fn recorder_writes_phase_changes_and_throttles_progress() {
        let mut r = Recorder::default();
        let snap = |id: &str, phase, t: f64| Telemetry {
            time_s: t,
            vehicles: Vec::new(),
            robots_m: Vec::new(),
            robot_goals_m: Vec::new(),
            robot_references_m: Vec::new(),
            payload: crate::gateway::mission::PayloadTelemetry {
                measured: None,
                desired: None,
                tensions_n: None,
                cone_margin: None,
                equilibrium_cone_margin: None,
            },
            mission: Some(status(id, phase, t)),
            step: None,
            setpoints: Vec::new(),
            gcs: Vec::new(),
        };
        assert!(r.due(&snap("a", MissionPhase::Following, 0.0)).is_some());
        assert!(r.due(&snap("a", MissionPhase::Following, 0.5)).is_none());
        assert!(r.due(&snap("a", MissionPhase::Following, 1.0)).is_some());
        assert!(r.due(&snap("a", MissionPhase::Completed, 1.1)).is_some());
        assert!(r.due(&snap("a", MissionPhase::Completed, 9.0)).is_none());
        assert!(r.due(&snap("b", MissionPhase::Pending, 9.1)).is_some());
    }
}
