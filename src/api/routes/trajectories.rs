//! `POST/GET /api/v1/trajectories`, `GET /api/v1/examples`.

use super::{
    Created, ID, Items, PageQuery, Param, ParamKind, Route, created, error, inline, ok, schema,
};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::{ApiJson, ApiQuery, PathParam};
use crate::planning::{EXAMPLES, MAX_WAYPOINTS, MIN_WAYPOINTS, Trajectory, Waypoint};
use crate::store::{TrajectoryRecord, TrajectorySummary};
use axum::Json;
use axum::extract::State;
use axum::http::Method;
use axum::routing::{get, post};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::GET,
        path: "/api/v1/examples",
        operation_id: "listExamples",
        tag: "trajectories",
        summary: "The built-in example trajectories (paper Sect. 6.2)",
        access: Access::Observer,
        path_params: &[],
        query: None,
        body: None,
        replies: &[ok(schema::<Items<ExampleSummary>>)],
        handler: || get(examples),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/examples/{name}",
        operation_id: "getExample",
        tag: "trajectories",
        summary: "One example trajectory, ready to POST to /api/v1/trajectories",
        access: Access::Observer,
        path_params: &[Param {
            name: "name",
            description: "circle, line or rotate120",
            kind: ParamKind::Text,
        }],
        query: None,
        body: None,
        replies: &[
            ok(schema::<Trajectory>),
            error(404, "No example of that name"),
        ],
        handler: || get(example),
    },
    Route {
        method: Method::POST,
        path: "/api/v1/trajectories",
        operation_id: "createTrajectory",
        tag: "trajectories",
        summary: "Store a payload trajectory (validated against the configuration)",
        access: Access::Operator,
        path_params: &[],
        query: None,
        body: Some(schema::<TrajectoryUpload>),
        replies: &[created(schema::<TrajectoryRecord>)],
        handler: || post(create),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/trajectories",
        operation_id: "listTrajectories",
        tag: "trajectories",
        summary: "The stored trajectories, newest first",
        access: Access::Observer,
        path_params: &[],
        query: Some(inline::<PageQuery>),
        body: None,
        replies: &[ok(schema::<Items<TrajectorySummary>>)],
        handler: || get(list),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/trajectories/{id}",
        operation_id: "getTrajectory",
        tag: "trajectories",
        summary: "One stored trajectory",
        access: Access::Observer,
        path_params: &[ID],
        query: None,
        body: None,
        replies: &[ok(schema::<TrajectoryRecord>)],
        handler: || get(get_one),
    },
];

/// Longest trajectory name (characters).
pub const MAX_NAME_CHARS: usize = 200;

/// A name as a JSON Schema pattern: no control character (Unicode category Cc, what
/// `char::is_control` refuses: U+0000..U+001F and U+007F..U+009F).
pub const NAME_PATTERN: &str = r"^[^\u0000-\u001F\u007F-\u009F]*$";

/// The body of `POST /api/v1/trajectories`: a trajectory (paper Sect. 5.1 waypoints) with an
/// optional name.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryUpload {
    /// The operator's name for it: no control characters.
    #[serde(default)]
    #[schemars(length(max = MAX_NAME_CHARS), regex(pattern = NAME_PATTERN))]
    pub name: Option<String>,
    /// The waypoints (see [`Trajectory`]).
    #[schemars(length(min = MIN_WAYPOINTS, max = MAX_WAYPOINTS))]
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
#[derive(Debug, Clone, Serialize, JsonSchema)]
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
