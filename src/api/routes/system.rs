//! `GET /api/v1/health`, `/config`, `/vehicles`, `/openapi.json`.

use crate::api::AppState;
use crate::api::error::ApiError;
use crate::gateway::registry::VehicleState;
use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// What `GET /api/v1/health` answers.
#[derive(Debug, Clone, Serialize)]
pub struct Health {
    /// Always `ok` when the server answers.
    pub status: &'static str,
    /// The server's version.
    pub version: &'static str,
    /// Whether a token is configured (without one, every guarded endpoint answers 401).
    pub token_configured: bool,
    /// Whether loopback clients may read without a token.
    pub open_reads_on_loopback: bool,
    /// Telemetry websocket clients connected now.
    pub telemetry_clients: usize,
}

/// `GET /api/v1/health`.
pub async fn health(State(state): State<AppState>) -> Json<Health> {
    let auth = state.auth();
    Json(Health {
        status: "ok",
        version: env!("CARGO_PKG_VERSION"),
        token_configured: auth.token_configured(),
        open_reads_on_loopback: auth.open_reads_on_loopback(),
        telemetry_clients: state.telemetry_clients(),
    })
}

/// Placeholder of a secret in `GET /api/v1/config`.
pub const REDACTED: &str = "<redacted>";

/// `GET /api/v1/config`: the effective configuration; `api.token` reads [`REDACTED`] when set.
pub async fn config(State(state): State<AppState>) -> Result<Json<serde_json::Value>, ApiError> {
    let mut value = serde_json::to_value(state.config()).map_err(ApiError::internal)?;
    if let Some(token) = value.pointer_mut("/api/token")
        && !token.is_null()
    {
        *token = serde_json::Value::String(REDACTED.to_string());
    }
    Ok(Json(value))
}

/// What `GET /api/v1/vehicles` answers.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleList {
    /// Gateway clock of the snapshot (s).
    pub time_s: f64,
    /// Every vehicle, in team order.
    pub items: Vec<VehicleState>,
}

/// `GET /api/v1/vehicles`: the registry from the latest telemetry snapshot.
pub async fn vehicles(State(state): State<AppState>) -> Json<VehicleList> {
    let t = state.control().telemetry();
    Json(VehicleList {
        time_s: t.time_s,
        items: t.vehicles.clone(),
    })
}

/// `GET /api/v1/openapi.json`.
pub async fn openapi(State(state): State<AppState>) -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        state.openapi_json(),
    )
        .into_response()
}
