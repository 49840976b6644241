//! `GET /api/v1/health`, `/config`, `/vehicles`, `/openapi.json`.

use super::{Route, ok, schema};
use crate::api::AppState;
use crate::api::auth::Access;
use crate::api::error::ApiError;
use crate::api::openapi::OpenApiDocument;
use crate::config::Config;
use crate::gateway::registry::VehicleState;
use axum::Json;
use axum::extract::State;
use axum::http::{Method, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use schemars::JsonSchema;
use serde::Serialize;

/// The routes of this module.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::GET,
        path: "/api/v1/health",
        operation_id: "health",
        tag: "system",
        summary: "Liveness, version and the authentication policy",
        access: Access::Public,
        path_params: &[],
        query: None,
        body: None,
        replies: &[ok(schema::<Health>)],
        handler: || get(health),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/openapi.json",
        operation_id: "openapi",
        tag: "system",
        summary: "This document",
        access: Access::Public,
        path_params: &[],
        query: None,
        body: None,
        replies: &[ok(schema::<OpenApiDocument>)],
        handler: || get(openapi),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/config",
        operation_id: "getConfig",
        tag: "system",
        summary: "The effective configuration, with the token redacted",
        access: Access::Observer,
        path_params: &[],
        query: None,
        body: None,
        replies: &[ok(schema::<Config>)],
        handler: || get(config),
    },
    Route {
        method: Method::GET,
        path: "/api/v1/vehicles",
        operation_id: "listVehicles",
        tag: "vehicles",
        summary: "The vehicle registry: link, armed, mode, battery, pose, packet loss",
        access: Access::Observer,
        path_params: &[],
        query: None,
        body: None,
        replies: &[ok(schema::<VehicleList>)],
        handler: || get(vehicles),
    },
];

/// The state `GET /api/v1/health` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum HealthStatus {
    /// The server answers.
    Ok,
}

/// What `GET /api/v1/health` answers.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct Health {
    /// Always `ok` when the server answers.
    pub status: HealthStatus,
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
        status: HealthStatus::Ok,
        version: env!("CARGO_PKG_VERSION"),
        token_configured: auth.token_configured(),
        open_reads_on_loopback: auth.open_reads_on_loopback(),
        telemetry_clients: state.telemetry_clients(),
    })
}

/// Placeholder of a secret in `GET /api/v1/config`.
pub const REDACTED: &str = "<redacted>";

/// `GET /api/v1/config`: the effective configuration; `api.token`, `api.tokens_file` and each
/// `api.tokens[].hash` read [`REDACTED`] when set.
pub async fn config(State(state): State<AppState>) -> Result<Json<serde_json::Value>, ApiError> {
    let mut value = serde_json::to_value(state.config()).map_err(ApiError::internal)?;
    for secret in ["/api/token", "/api/tokens_file"] {
        if let Some(v) = value.pointer_mut(secret)
            && !v.is_null()
        {
            *v = serde_json::Value::String(REDACTED.to_string());
        }
    }
    if let Some(serde_json::Value::Array(tokens)) = value.pointer_mut("/api/tokens") {
        for t in tokens {
            t["hash"] = serde_json::Value::String(REDACTED.to_string());
        }
    }
    Ok(Json(value))
}

/// What `GET /api/v1/vehicles` answers.
#[derive(Debug, Clone, Serialize, JsonSchema)]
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
