//! `POST /api/v1/solve/direct|inverse`: the mechanics as stateless calls, with the fields of
//! `skyhook solve`.

use crate::api::AppState;
use crate::api::error::ApiError;
use crate::api::extract::ApiJson;
use crate::mechanics::DirectSolver;
use crate::solve::{self, DirectOutput, DirectRequest, InverseOutput, InverseRequest};
use axum::Json;
use axum::extract::State;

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
