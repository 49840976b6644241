//! `POST/GET /api/v1/plans`: the planner (paper Sect. 5.1) over stored trajectories.

use super::{Created, ID, Items, PageQuery, Route, created, error, inline, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::{ApiJson, ApiQuery, PathParam};
use crate::planning::{MAX_SAMPLES, Metric, PlanOptions};
use crate::store::{PlanRecord, PlanSummary};
use axum::Json;
use axum::extract::State;
use axum::http::Method;
use axum::routing::{get, post};
use schemars::JsonSchema;
use serde::Deserialize;

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::POST,
        path: "/api/v1/plans",
        operation_id: "createPlan",
        tag: "plans",
        summary: "Plan robot configurations for a stored trajectory (paper Sect. 5.1)",
        access: Access::Operate,
        path_params: &[],
        query: None,
        body: Some(schema::<PlanRequest>),
        replies: &[
            created(schema::<PlanRecord>),
            error(404, "No trajectory with that trajectory_id"),
            error(
                422,
                "Invalid options, or no feasible configuration at a waypoint (code \
                 `infeasible`, field `waypoints[k]`, details with the rejection counts)",
            ),
        ],
        handler: || post(create),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/plans",
        operation_id: "listPlans",
        tag: "plans",
        summary: "The stored plans, newest first (totals, without waypoints)",
        access: Access::Read,
        path_params: &[],
        query: Some(inline::<PageQuery>),
        body: None,
        replies: &[ok(schema::<Items<PlanSummary>>)],
        handler: || get(list),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/plans/{id}",
        operation_id: "getPlan",
        tag: "plans",
        summary: "One stored plan",
        access: Access::Read,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[ok(schema::<PlanRecord>)],
        handler: || get(get_one),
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
    #[serde(default)]
    #[schemars(range(min = 1, max = MAX_SAMPLES))]
    pub samples: Option<usize>,
    /// Sampler seed (default `planner.seed`).
    #[serde(default)]
    pub seed: Option<u64>,
}

/// `POST /api/v1/plans`: plans off the async threads, stores the plan, answers 201; a waypoint
/// without a feasible configuration is a 422 `infeasible` naming it.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<PlanRequest>,
) -> Result<Created<PlanRecord>, ApiError> {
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
    let plan = state.plan(record.trajectory, options).await?;
    let stored = state
        .store()
        .insert_plan(record.id, plan, state.now_unix_ms())
        .await?;
    Ok(Created::new("/api/v1/plans", &stored.id.clone(), stored))
}

/// `GET /api/v1/plans`.
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<PageQuery>,
) -> Result<Json<Items<PlanSummary>>, ApiError> {
    let items = state.store().plans(q.page()?).await?;
    Ok(Json(Items { items }))
}

/// `GET /api/v1/plans/{id}`.
pub async fn get_one(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Json<PlanRecord>, ApiError> {
    state
        .store()
        .plan(&id)
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found("id", format!("no plan `{id}`")))
}
