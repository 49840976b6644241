//! The API's one error type: every failure becomes `{"error": {"code", "message", "field"}}`
//! with the right HTTP status, and never shows internals (the detail of a 500 goes to the log
//! with an incident number that the answer repeats).

use crate::gateway::mission::MissionError;
use crate::mechanics::ViolationKind;
use crate::planning::{PlanError, TrajectoryError};
use crate::solve::SolveError;
use crate::store::StoreError;
use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde_json::Value;

/// The machine-readable error codes, one per kind of failure.
pub mod code {
    /// 400: the body is not JSON, or the request is malformed in another way.
    pub const BAD_REQUEST: &str = "bad_request";
    /// 401: the token is missing or wrong, or none is configured.
    pub const UNAUTHORIZED: &str = "unauthorized";
    /// 404: no such route, or no object with this id.
    pub const NOT_FOUND: &str = "not_found";
    /// 405: the route exists but not with this method.
    pub const METHOD_NOT_ALLOWED: &str = "method_not_allowed";
    /// 409: the request conflicts with what is flying.
    pub const CONFLICT: &str = "conflict";
    /// 413: the body is larger than `api.max_body_bytes`.
    pub const PAYLOAD_TOO_LARGE: &str = "payload_too_large";
    /// 415: the body is not declared as JSON.
    pub const UNSUPPORTED_MEDIA_TYPE: &str = "unsupported_media_type";
    /// 422: a value has the wrong type, is unknown, missing or out of range.
    pub const INVALID: &str = "invalid";
    /// 422: the planner found no feasible configuration at a waypoint.
    pub const INFEASIBLE: &str = "infeasible";
    /// 426: the telemetry endpoint was called without a websocket upgrade.
    pub const UPGRADE_REQUIRED: &str = "upgrade_required";
    /// 500: a fault on the server (details in its log).
    pub const INTERNAL: &str = "internal";
    /// 503: the gateway is not running, or too many telemetry clients.
    pub const UNAVAILABLE: &str = "unavailable";
}

/// An API failure: HTTP status, code, message, and the offending field when there is one.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    status: StatusCode,
    code: &'static str,
    message: String,
    field: Option<String>,
    details: Option<Value>,
    www_authenticate: Option<&'static str>,
}

#[derive(Serialize)]
struct Envelope<'a> {
    error: Body<'a>,
}

#[derive(Serialize)]
struct Body<'a> {
    code: &'a str,
    message: &'a str,
    field: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    details: Option<&'a Value>,
}

impl ApiError {
    /// An error with `status`, `code` and `message`, about no particular field.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            code,
            message: message.into(),
            field: None,
            details: None,
            www_authenticate: None,
        }
    }

    /// The same error about `field` (a JSON path such as `waypoints[3].pose.roll`, a path or
    /// query parameter name).
    pub fn with_field(mut self, field: impl Into<String>) -> ApiError {
        self.field = Some(field.into());
        self
    }

    /// The same error with machine-readable details (e.g. rejection counts).
    pub fn with_details(mut self, details: Value) -> ApiError {
        self.details = Some(details);
        self
    }

    /// 400 `bad_request`.
    pub fn bad_request(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, code::BAD_REQUEST, message)
    }

    /// 401 `unauthorized`, with `WWW-Authenticate: Bearer`.
    pub fn unauthorized(message: impl Into<String>) -> ApiError {
        let mut e = ApiError::new(StatusCode::UNAUTHORIZED, code::UNAUTHORIZED, message);
        e.www_authenticate = Some("Bearer realm=\"skyhook\"");
        e
    }

    /// 404 `not_found` about `field` (the path parameter or body field holding the id).
    pub fn not_found(field: &str, message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, code::NOT_FOUND, message).with_field(field)
    }

    /// 409 `conflict`.
    pub fn conflict(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::CONFLICT, code::CONFLICT, message)
    }

    /// 422 `invalid` about `field`.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, code::INVALID, message).with_field(field)
    }

    /// 503 `unavailable`.
    pub fn unavailable(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::SERVICE_UNAVAILABLE, code::UNAVAILABLE, message)
    }

    /// 500 `internal`: logs `detail` with an incident number and answers only the number.
    pub fn internal(detail: impl std::fmt::Display) -> ApiError {
        let mut n = [0u8; 4];
        let incident = match getrandom::fill(&mut n) {
            Ok(()) => format!("{:08x}", u32::from_le_bytes(n)),
            Err(_) => "unnumbered".to_string(),
        };
        tracing::error!(incident = %incident, "internal error: {detail}");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            code::INTERNAL,
            format!("internal error (incident {incident}); the server log has the details"),
        )
    }

    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        self.status
    }

    /// The error code (one of [`code`]).
    pub fn code(&self) -> &'static str {
        self.code
    }

    /// The human-readable message.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The offending field, if any.
    pub fn field(&self) -> Option<&str> {
        self.field.as_deref()
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}: {}",
            self.status.as_u16(),
            self.code,
            self.message
        )?;
        if let Some(field) = &self.field {
            write!(f, " (field `{field}`)")?;
        }
        Ok(())
    }
}

impl std::error::Error for ApiError {}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = Envelope {
            error: Body {
                code: self.code,
                message: &self.message,
                field: self.field.as_deref(),
                details: self.details.as_ref(),
            },
        };
        let mut response = (self.status, Json(body)).into_response();
        if let Some(challenge) = self.www_authenticate {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static(challenge),
            );
        }
        response
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        ApiError::internal(e)
    }
}

impl From<TrajectoryError> for ApiError {
    fn from(e: TrajectoryError) -> ApiError {
        ApiError::invalid(e.field(), e.reason())
    }
}

impl From<SolveError> for ApiError {
    fn from(e: SolveError) -> ApiError {
        ApiError::invalid(e.field(), e.to_string())
    }
}

impl From<PlanError> for ApiError {
    fn from(e: PlanError) -> ApiError {
        let message = e.to_string();
        match e {
            PlanError::Trajectory(t) => t.into(),
            PlanError::Options { field, reason } => ApiError::invalid(field, reason),
            PlanError::NoFeasibleSample {
                pose,
                samples,
                rejected,
                dominant,
            } => {
                let details = serde_json::json!({
                    "waypoint": pose.waypoint(),
                    "pose": pose.index,
                    "trajectory_s": pose.trajectory_s,
                    "samples": samples,
                    "dominant": dominant,
                    "rejected": rejected,
                });
                infeasible(message, pose.waypoint(), details)
            }
            PlanError::NoCandidateWithinStep {
                pose,
                samples,
                feasible,
                max_robot_step_m,
                rejected,
            } => {
                let details = serde_json::json!({
                    "waypoint": pose.waypoint(),
                    "pose": pose.index,
                    "trajectory_s": pose.trajectory_s,
                    "samples": samples,
                    "feasible": feasible,
                    "max_robot_step_m": max_robot_step_m,
                    "dominant": ViolationKind::RobotStep,
                    "rejected": rejected,
                });
                infeasible(message, pose.waypoint(), details)
            }
        }
    }
}

/// 422 `infeasible` about trajectory waypoint `waypoint`.
fn infeasible(message: String, waypoint: usize, details: serde_json::Value) -> ApiError {
    ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, code::INFEASIBLE, message)
        .with_field(format!("waypoints[{waypoint}]"))
        .with_details(details)
}

impl From<MissionError> for ApiError {
    fn from(e: MissionError) -> ApiError {
        let message = e.to_string();
        match e {
            MissionError::Busy(_) | MissionError::NotActive(_) => ApiError::conflict(message),
            MissionError::BadPlan(_) => ApiError::invalid("plan_id", message),
            MissionError::Unavailable => ApiError::unavailable(message),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn internal_errors_do_not_leak_the_detail() {
        let e = ApiError::internal("SQLITE_CORRUPT at /secret/path/skyhook.db");
        assert_eq!(e.status(), StatusCode::INTERNAL_SERVER_ERROR);
        assert!(!e.message().contains("secret"), "{e}");
        let body = axum::body::to_bytes(e.into_response().into_body(), 4096)
            .await
            .unwrap();
        let text = String::from_utf8(body.to_vec()).unwrap();
        assert!(!text.contains("secret"), "{text}");
        assert!(text.contains("\"code\":\"internal\""), "{text}");
    }

    #[test]
    fn mission_errors_map_to_statuses() {
        let cases = [
            (MissionError::Busy("m".into()), StatusCode::CONFLICT),
            (MissionError::NotActive("m".into()), StatusCode::CONFLICT),
            (
                MissionError::BadPlan("x".into()),
                StatusCode::UNPROCESSABLE_ENTITY,
            ),
            (MissionError::Unavailable, StatusCode::SERVICE_UNAVAILABLE),
        ];
        for (e, status) in cases {
            assert_eq!(ApiError::from(e).status(), status);
        }
    }
}
