//! `POST /api/v1/solve/direct|inverse`: the mechanics as stateless calls, with the fields of
//! `skyhook solve`.

use super::{Route, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::extract::ApiJson;
use crate::mechanics::DirectSolver;
use crate::solve::{self, DirectOutput, DirectRequest, InverseOutput, InverseRequest};
use axum::Json;
use axum::extract::State;
use axum::http::Method;
use axum::routing::post;

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::POST,
        path: "/api/v1/solve/direct",
        operation_id: "solveDirect",
        tag: "solve",
        summary: "Direct problem: the payload's equilibrium for given robot positions",
        access: Access::Observer,
        path_params: &[],
        query: None,
        body: Some(schema::<DirectRequest>),
        replies: &[ok(schema::<DirectOutput>)],
        handler: || post(direct),
    },
    Route {
        method: Method::POST,
        path: "/api/v1/solve/inverse",
        operation_id: "solveInverse",
        tag: "solve",
        summary: "Inverse problem: robot positions holding a payload pose",
        access: Access::Observer,
        path_params: &[],
        query: None,
        body: Some(schema::<InverseRequest>),
        replies: &[ok(schema::<InverseOutput>)],
        handler: || post(inverse),
    },
];

/// `POST /api/v1/solve/direct` (an SOCP: solved on the blocking pool).
pub async fn direct(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<DirectRequest>,
) -> Result<Json<DirectOutput>, ApiError> {
    let payload = state.payload().clone();
    let out = tokio::task::spawn_blocking(move || {
        let mut solver = DirectSolver::new(&payload);
        solve::direct(&mut solver, &req)
    })
    .await
    .map_err(ApiError::internal)??;
    Ok(Json(out))
}

/// `POST /api/v1/solve/inverse` (closed form: answered in place).
pub async fn inverse(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<InverseRequest>,
) -> Result<Json<InverseOutput>, ApiError> {
    Ok(Json(solve::inverse(state.config(), &req)?))
}
