//! The API's one error type: every failure becomes `{"error": {"code", "message", "field"}}`
//! with the right HTTP status, and never shows internals (the detail of a 500 goes to the log
//! with an incident number that the answer repeats).

use crate::gateway::mission::MissionError;
pub use crate::jobs::InfeasibleDetails;
use crate::planning::{PlanError, TrajectoryError};
use crate::solve::SolveError;
use crate::store::StoreError;
use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use schemars::JsonSchema;
use serde::Serialize;

/// The machine-readable error codes the API answers, one per kind of failure, each with its one
/// HTTP status ([`ErrorCode::status`]). The serde names are the `code` strings of the answers,
/// and the OpenAPI document lists them from this enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// 400: the body is not JSON, or the request is malformed in another way.
    BadRequest,
    /// 401: the token is missing or wrong, or none is configured.
    Unauthorized,
    /// 403: the token is valid but lacks the role the operation needs (the message names it).
    Forbidden,
    /// 404: no such route, or no object with this id.
    NotFound,
    /// 405: the route exists but not with this method.
    MethodNotAllowed,
    /// 409: the request conflicts with what is flying.
    Conflict,
    /// 413: the body is larger than `api.max_body_bytes`.
    PayloadTooLarge,
    /// 415: the body is not declared as JSON.
    UnsupportedMediaType,
    /// 422: a value has the wrong type, is unknown, missing or out of range.
    Invalid,
    /// 422: the planner found no feasible configuration at a waypoint.
    Infeasible,
    /// 426: the telemetry endpoint was called without a websocket upgrade.
    UpgradeRequired,
    /// 429: `api.max_queued_plans` plans are already waiting; `Retry-After` says when to try
    /// again (s).
    TooManyRequests,
    /// 500: a fault on the server (details in its log).
    Internal,
    /// 503: the gateway is not running, or too many telemetry clients.
    Unavailable,
}

impl ErrorCode {
    /// Every code, in the order of their statuses.
    pub const ALL: [ErrorCode; 14] = [
        ErrorCode::BadRequest,
        ErrorCode::Unauthorized,
        ErrorCode::Forbidden,
        ErrorCode::NotFound,
        ErrorCode::MethodNotAllowed,
        ErrorCode::Conflict,
        ErrorCode::PayloadTooLarge,
        ErrorCode::UnsupportedMediaType,
        ErrorCode::Invalid,
        ErrorCode::Infeasible,
        ErrorCode::UpgradeRequired,
        ErrorCode::TooManyRequests,
        ErrorCode::Internal,
        ErrorCode::Unavailable,
    ];

    /// The HTTP status an answer with this code has.
    pub fn status(self) -> StatusCode {
        match self {
            ErrorCode::BadRequest => StatusCode::BAD_REQUEST,
            ErrorCode::Unauthorized => StatusCode::UNAUTHORIZED,
            ErrorCode::Forbidden => StatusCode::FORBIDDEN,
            ErrorCode::NotFound => StatusCode::NOT_FOUND,
            ErrorCode::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ErrorCode::Conflict => StatusCode::CONFLICT,
            ErrorCode::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            ErrorCode::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ErrorCode::Invalid | ErrorCode::Infeasible => StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::UpgradeRequired => StatusCode::UPGRADE_REQUIRED,
            ErrorCode::TooManyRequests => StatusCode::TOO_MANY_REQUESTS,
            ErrorCode::Internal => StatusCode::INTERNAL_SERVER_ERROR,
            ErrorCode::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
        }
    }
}

impl std::fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.serialize(f)
    }
}

/// An API failure: HTTP status (from its code), code, message, and the offending field when
/// there is one.
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    code: ErrorCode,
    message: String,
    field: Option<String>,
    details: Option<Box<InfeasibleDetails>>,
    www_authenticate: Option<&'static str>,
    retry_after_s: Option<u32>,
}

/// The body of every error answer: `{"error": {...}}`.
#[derive(Debug, Serialize, JsonSchema)]
#[schemars(rename = "Error")]
pub struct ErrorEnvelope<'a> {
    /// The error.
    pub error: ErrorBody<'a>,
}

/// What went wrong.
#[derive(Debug, Serialize, JsonSchema)]
pub struct ErrorBody<'a> {
    /// What kind of failure.
    pub code: ErrorCode,
    /// For people: what is wrong and, where it helps, how to fix it.
    pub message: &'a str,
    /// The offending value: a JSON path into the body (`waypoints[3].pose.roll`), or a path or
    /// query parameter.
    pub field: Option<&'a str>,
    /// Machine-readable details (code `infeasible`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub details: Option<&'a InfeasibleDetails>,
}

impl ApiError {
    /// An error with `code` (which gives the status) and `message`, about no particular field.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> ApiError {
        ApiError {
            code,
            message: message.into(),
            field: None,
            details: None,
            www_authenticate: None,
            retry_after_s: None,
        }
    }

    /// The same error about `field` (a JSON path such as `waypoints[3].pose.roll`, a path or
    /// query parameter name).
    pub fn with_field(mut self, field: impl Into<String>) -> ApiError {
        self.field = Some(field.into());
        self
    }

    /// The same error with the details of an infeasible plan.
    pub fn with_details(mut self, details: InfeasibleDetails) -> ApiError {
        self.details = Some(Box::new(details));
        self
    }

    /// 400 `bad_request`.
    pub fn bad_request(message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::BadRequest, message)
    }

    /// 401 `unauthorized`, with `WWW-Authenticate: Bearer`.
    pub fn unauthorized(message: impl Into<String>) -> ApiError {
        let mut e = ApiError::new(ErrorCode::Unauthorized, message);
        e.www_authenticate = Some("Bearer realm=\"skyhook\"");
        e
    }

    /// 403 `forbidden`: the caller's token lacks a role (the message names the role needed).
    pub fn forbidden(message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Forbidden, message)
    }

    /// 404 `not_found` about `field` (the path parameter or body field holding the id).
    pub fn not_found(field: &str, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::NotFound, message).with_field(field)
    }

    /// 409 `conflict`.
    pub fn conflict(message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Conflict, message)
    }

    /// 422 `invalid` about `field`.
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Invalid, message).with_field(field)
    }

    /// 429 `too_many_requests`, with `Retry-After: retry_after_s`.
    pub fn too_many_requests(message: impl Into<String>, retry_after_s: u32) -> ApiError {
        let mut e = ApiError::new(ErrorCode::TooManyRequests, message);
        e.retry_after_s = Some(retry_after_s);
        e
    }

    /// 503 `unavailable`.
    pub fn unavailable(message: impl Into<String>) -> ApiError {
        ApiError::new(ErrorCode::Unavailable, message)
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
            ErrorCode::Internal,
            format!("internal error (incident {incident}); the server log has the details"),
        )
    }

    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        self.code.status()
    }

    /// The error code.
    pub fn code(&self) -> ErrorCode {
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
            self.status().as_u16(),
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
        let body = ErrorEnvelope {
            error: ErrorBody {
                code: self.code,
                message: &self.message,
                field: self.field.as_deref(),
                details: self.details.as_deref(),
            },
        };
        let mut response = (self.status(), Json(body)).into_response();
        if let Some(challenge) = self.www_authenticate {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static(challenge),
            );
        }
        if let Some(s) = self.retry_after_s {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        response.extensions_mut().insert(ErrorNote(self.message));
        response
    }
}

/// The message of an error answer, kept in the response's extensions for the audit trail (so it
/// need not parse the body again).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ErrorNote(pub String);

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> ApiError {
        ApiError::internal(e)
    }
}

impl From<TrajectoryError> for ApiError {
    fn from(e: TrajectoryError) -> ApiError {
        match e.is_infeasible() {
            true => ApiError::new(ErrorCode::Infeasible, e.reason()).with_field(e.field()),
            false => ApiError::invalid(e.field(), e.reason()),
        }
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
        if let Some(details) = InfeasibleDetails::of(&e) {
            return ApiError::new(ErrorCode::Infeasible, message)
                .with_field(details.field())
                .with_details(details);
        }
        match e {
            PlanError::Trajectory(t) => t.into(),
            PlanError::Options { field, reason } => ApiError::invalid(field, reason),
            PlanError::Cancelled { .. } => ApiError::conflict(message),
            PlanError::NoFeasibleSample { .. } | PlanError::NoCandidateWithinStep { .. } => {
                ApiError::internal(message)
            }
        }
    }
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
    fn codes_keep_their_names_and_statuses() {
        let expected = [
            ("bad_request", 400),
            ("unauthorized", 401),
            ("forbidden", 403),
            ("not_found", 404),
            ("method_not_allowed", 405),
            ("conflict", 409),
            ("payload_too_large", 413),
            ("unsupported_media_type", 415),
            ("invalid", 422),
            ("infeasible", 422),
            ("upgrade_required", 426),
            ("too_many_requests", 429),
            ("internal", 500),
            ("unavailable", 503),
        ];
        assert_eq!(ErrorCode::ALL.len(), expected.len());
        for (code, (name, status)) in ErrorCode::ALL.into_iter().zip(expected) {
            assert_eq!(serde_json::to_value(code).unwrap(), name);
            assert_eq!(code.to_string(), name);
            assert_eq!(code.status().as_u16(), status, "{name}");
        }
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
