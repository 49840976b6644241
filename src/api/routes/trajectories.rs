//! `POST/GET /api/v1/trajectories`, `GET /api/v1/examples`.

use super::{Created, Items, PageQuery};
use crate::api::AppState;
use crate::api::error::ApiError;
use crate::api::extract::{ApiJson, ApiQuery, PathParam};
use crate::planning::{EXAMPLES, Trajectory, Waypoint};
use crate::store::{TrajectoryRecord, TrajectorySummary};
use axum::Json;
use axum::extract::State;
use serde::{Deserialize, Serialize};

/// Longest trajectory name (characters).
pub const MAX_NAME_CHARS: usize = 200;

/// The body of `POST /api/v1/trajectories`: a trajectory (paper Sect. 5.1 waypoints) with an
/// optional name.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryUpload {
    /// The operator's name for it.
    #[serde(default)]
    pub name: Option<String>,
    /// The waypoints (see [`Trajectory`]).
    pub waypoints: Vec<Waypoint>,
}

/// Checks a name: at most [`MAX_NAME_CHARS`] characters, no control characters.
fn check_name(name: &str) -> Result<(), ApiError> {
    if name.chars().count() > MAX_NAME_CHARS {
        return Err(ApiError::invalid(
            "name",
            format!("at most {MAX_NAME_CHARS} characters"),
        ));
    }
    if name.chars().any(char::is_control) {
        return Err(ApiError::invalid(
            "name",
            "must not contain control characters",
        ));
    }
    Ok(())
}

/// `POST /api/v1/trajectories`: validates against the configuration, stores, answers 201.
pub async fn create(
    State(state): State<AppState>,
    ApiJson(upload): ApiJson<TrajectoryUpload>,
) -> Result<Created<TrajectoryRecord>, ApiError> {
    if let Some(name) = &upload.name {
        check_name(name)?;
    }
    let trajectory = Trajectory {
        waypoints: upload.waypoints,
    };
    trajectory.validate(state.config())?;
    let record = state
        .store()
        .insert_trajectory(upload.name, trajectory, state.now_unix_ms())
        .await?;
    Ok(Created::new(
        "/api/v1/trajectories",
        &record.id.clone(),
        record,
    ))
}

/// `GET /api/v1/trajectories`.
pub async fn list(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<PageQuery>,
) -> Result<Json<Items<TrajectorySummary>>, ApiError> {
    let items = state.store().trajectories(q.page()?).await?;
    Ok(Json(Items { items }))
}

/// `GET /api/v1/trajectories/{id}`.
pub async fn get_one(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Json<TrajectoryRecord>, ApiError> {
    state
        .store()
        .trajectory(&id)
        .await?
        .map(Json)
        .ok_or_else(|| ApiError::not_found("id", format!("no trajectory `{id}`")))
}

/// An entry of `GET /api/v1/examples`.
#[derive(Debug, Clone, Serialize)]
pub struct ExampleSummary {
    /// Its name, for `GET /api/v1/examples/{name}`.
    pub name: &'static str,
    /// Number of waypoints.
    pub waypoints: usize,
}

/// `GET /api/v1/examples`.
pub async fn examples() -> Result<Json<Items<ExampleSummary>>, ApiError> {
    let items = EXAMPLES
        .iter()
        .map(|&name| {
            Trajectory::example(name)
                .map(|t| ExampleSummary {
                    name,
                    waypoints: t.waypoints.len(),
                })
                .map_err(ApiError::internal)
        })
        .collect::<Result<_, _>>()?;
    Ok(Json(Items { items }))
}

/// `GET /api/v1/examples/{name}`.
pub async fn example(PathParam(name): PathParam) -> Result<Json<Trajectory>, ApiError> {
    Trajectory::example(&name)
        .map(Json)
        .map_err(|e| ApiError::not_found("name", e.reason()))
}
