//! `POST/GET /api/v1/plans`, `GET/DELETE /api/v1/plans/{id}`: the planner (paper Sect. 5.1)
//! over stored trajectories, as jobs ([`crate::api::jobs`]): submitted (202), polled for their
//! status and progress, cancelled; a `done` job's id is the plan a mission flies.

use super::{ID, Items, PageQuery, Route, accepted, error, inline, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::{ApiJson, ApiQuery, PathParam};
use crate::api::routes::Created;
use crate::jobs::{JobError, JobStatus};
use crate::planning::{MAX_SAMPLES, Metric, Plan, PlanOptions};
use crate::store::{JobRecord, PlanRecord, PlanSummary};
use axum::Json;
use axum::extract::State;
use axum::http::Method;
use axum::routing::{delete, get, post};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::POST,
        path: "/api/v1/plans",
        operation_id: "createPlan",
        tag: "plans",
        summary: "Queue a plan of robot configurations for a stored trajectory (paper Sect. 5.1)",
        access: Access::Operator,
        path_params: &[],
        query: None,
        body: Some(schema::<PlanRequest>),
        replies: &[
            accepted(schema::<PlanJob>),
            error(404, "No trajectory with that trajectory_id"),
            error(422, "Invalid options or trajectory (the field named)"),
            error(
                429,
                "api.max_queued_plans plans are already waiting (Retry-After: seconds)",
            ),
        ],
        handler: || post(create),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/plans",
        operation_id: "listPlans",
        tag: "plans",
        summary: "The plan jobs, newest first, with their status (and totals once done)",
        access: Access::Observer,
        path_params: &[],
        query: Some(inline::<PageQuery>),
        body: None,
        replies: &[ok(schema::<Items<PlanJobSummary>>)],
        handler: || get(list),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/plans/{id}",
        operation_id: "getPlan",
        tag: "plans",
        summary: "One plan job: status, progress, error when failed, the plan when done",
        access: Access::Observer,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[ok(schema::<PlanJob>)],
        handler: || get(get_one),
    },
    Route {
        method: Method::DELETE,
        path: "/api/v1/plans/{id}",
        operation_id: "cancelPlan",
        tag: "plans",
        summary: "Cancel a queued or running plan job",
        access: Access::Operator,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[
            ok(schema::<PlanJob>),
            error(409, "The job is already done, failed or cancelled"),
        ],
        handler: || delete(cancel),
    },
];

/// The body of `POST /api/v1/plans`.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// The stored trajectory to plan.
    pub trajectory_id: String,
    /// `distance` or `frequency`.
    pub metric: Metric,
    /// Samples per waypoint (default `planner.samples`).
    #[serde(default, deserialize_with = "crate::api::whole::optional")]
    #[schemars(range(min = 1, max = MAX_SAMPLES))]
    pub samples: Option<usize>,
    /// Sampler seed (default `planner.seed`).
    #[serde(default, deserialize_with = "crate::api::whole::optional")]
    #[schemars(range(min = 0, max = u64::MAX))]
    pub seed: Option<u64>,
}

/// What every answer about a plan job says: what it plans, with which options, where it is.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct JobView {
    /// Its id (`pln_...`), the `plan_id` of a mission once done.
    pub id: String,
    /// The trajectory it plans.
    pub trajectory_id: String,
    /// When it was submitted (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub created_at: String,
    /// When its status last changed (RFC 3339, UTC).
    #[schemars(extend("format" = "date-time"))]
    pub updated_at: String,
    /// The quality measure.
    pub metric: Metric,
    /// Samples per planned pose.
    pub samples: usize,
    /// The sampler's seed.
    pub seed: u64,
    /// Where it is.
    pub status: JobStatus,
    /// The fraction of the planner's work done: poses screened, then the search (0..1).
    #[schemars(range(min = 0.0, max = 1.0))]
    pub progress: f64,
    /// Why it failed (`failed` only): `infeasible` naming the waypoint, or `interrupted`.
    pub error: Option<JobError>,
}

impl From<JobRecord> for JobView {
    fn from(job: JobRecord) -> JobView {
        JobView {
            status: job.state.status(),
            progress: job.state.progress(),
            error: job.state.error().cloned(),
            id: job.id,
            trajectory_id: job.trajectory_id,
            created_at: job.created_at,
            updated_at: job.updated_at,
            metric: job.request.metric,
            samples: job.request.samples,
            seed: job.request.seed,
        }
    }
}

/// A plan job with its plan when done (`GET /api/v1/plans/{id}`, and the 202 of a submission).
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct PlanJob {
    /// The job.
    #[serde(flatten)]
    pub job: JobView,
    /// The plan (`done` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<Plan>,
}

/// A plan job in a list, with its plan's totals once done.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct PlanJobSummary {
    /// The job.
    #[serde(flatten)]
    pub job: JobView,
    /// The plan's totals (`done` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub totals: Option<PlanListTotals>,
}

/// The totals of a done plan in a list.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
pub struct PlanListTotals {
    /// Number of planned poses (the trajectory's waypoints and those the planner inserted).
    pub waypoints: usize,
    /// Sum of the robots' path lengths (m).
    pub total_path_length: f64,
    /// Smallest cone margin over the poses.
    pub min_cone_margin: f64,
}

impl PlanJob {
    /// The answer for `job` with its `plan` (when done).
    pub fn new(job: JobRecord, plan: Option<Plan>) -> PlanJob {
        PlanJob {
            job: job.into(),
            plan,
        }
    }
}

impl PlanJobSummary {
    fn new(job: JobRecord, plan: Option<PlanSummary>) -> PlanJobSummary {
        PlanJobSummary {
            job: job.into(),
            totals: plan.map(|p| PlanListTotals {
                waypoints: p.waypoints,
                total_path_length: p.total_path_length,
                min_cone_margin: p.min_cone_margin,
            }),
        }
    }
}

/// `POST /api/v1/plans`: checks the request (404 for an unknown trajectory, 422 for bad
/// options), queues the job (429 when `api.max_queued_plans` wait) and answers 202 with it.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<PlanRequest>,
) -> Result<Created<PlanJob>, ApiError> {
    let record = state
        .store()
        .trajectory(&req.trajectory_id)
        .await?
        .ok_or_else(|| {
            ApiError::not_found(
                "trajectory_id",
                format!("no trajectory `{}`", req.trajectory_id),
            )
        })?;
    let mut options = PlanOptions::from_config(&state.config().planner, req.metric);
    options.samples = req.samples.unwrap_or(options.samples);
    options.seed = req.seed.unwrap_or(options.seed);
    let job = state
        .submit_plan(record.id, &record.trajectory, options)
        .await?;
    let id = job.id.clone();
    Ok(Created::accepted(
        "/api/v1/plans",
        &id,
        PlanJob::new(job, None),
    ))
}

/// `GET /api/v1/plans`: the jobs, the live ones with their current progress.
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<PageQuery>,
) -> Result<Json<Items<PlanJobSummary>>, ApiError> {
    let items = state
        .store()
        .jobs(q.page()?)
        .await?
        .into_iter()
        .map(|(stored, plan)| {
            let job = state.jobs().live(&stored.id).unwrap_or(stored);
            PlanJobSummary::new(job, plan)
        })
        .collect();
    Ok(Json(Items { items }))
}

/// The job `id` (live from memory, else from the store), 404 `field` if there is none.
pub async fn find_job(state: &AppState, id: &str, field: &str) -> Result<JobRecord, ApiError> {
    if let Some(job) = state.jobs().live(id) {
        return Ok(job);
    }
    state
        .store()
        .job(id)
        .await?
        .ok_or_else(|| ApiError::not_found(field, format!("no plan `{id}`")))
}

/// The plan of the done job `id`: 404 `field` for no such job, 409 naming the status of a job
/// that is not done.
pub async fn done_plan(state: &AppState, id: &str, field: &str) -> Result<PlanRecord, ApiError> {
    let job = find_job(state, id, field).await?;
    let status = job.state.status();
    if status != JobStatus::Done {
        return Err(ApiError::conflict(format!(
            "plan `{id}` is {status}, not done{}",
            match status {
                JobStatus::Queued | JobStatus::Running => ": wait for it (GET /api/v1/plans/{id})",
                _ => ": plan the trajectory again",
            }
        ))
        .with_field(field));
    }
    state
        .store()
        .plan(id)
        .await?
        .ok_or_else(|| ApiError::internal(format!("done plan job `{id}` has no stored plan")))
}

/// `GET /api/v1/plans/{id}`.
pub async fn get_one(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Json<PlanJob>, ApiError> {
    let job = find_job(&state, &id, "id").await?;
    let plan = match job.state.status() {
        JobStatus::Done => Some(done_plan(&state, &id, "id").await?.plan),
        _ => None,
    };
    Ok(Json(PlanJob::new(job, plan)))
}

/// `DELETE /api/v1/plans/{id}`: cancels a queued or running job (answered `cancelled`); 409
/// for a finished one, naming its status.
pub async fn cancel(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Json<PlanJob>, ApiError> {
    if let Some(job) = state.cancel_plan(&id).await? {
        return Ok(Json(PlanJob::new(job, None)));
    }
    let job = find_job(&state, &id, "id").await?;
    Err(ApiError::conflict(format!(
        "plan `{id}` is already {}: only a queued or running plan can be cancelled",
        job.state.status()
    ))
    .with_field("id"))
}
