//! Request extractors that reject bad input as [`ApiError`]s naming the field:
//! - [`ApiJson`]: content type not JSON -> 415, body over `api.max_body_bytes` -> 413, not
//!   JSON -> 400, JSON of the wrong shape (wrong type, unknown or missing field, number out of
//!   range) -> 422 with the serde path of the value (`waypoints[3].pose.roll`);
//! - [`ApiQuery`]: query string of the wrong shape -> 422 naming the parameter;
//! - [`PathParam`]: a path parameter that does not decode -> 400 naming it.
//!
//! They replace axum's `Json`, `Query` and `Path`, whose rejections carry the path only inside
//! a message text.

use super::error::{ApiError, ErrorCode};
use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Path, Request};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode, header};
use serde::de::DeserializeOwned;

/// A JSON request body of type `T` (which should `deny_unknown_fields`).
#[derive(Debug, Clone)]
pub struct ApiJson<T>(pub T);

/// True for `application/json` and `application/*+json`, parameters allowed.
fn is_json(headers: &HeaderMap) -> bool {
    let Some(value) = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
    else {
        return false;
    };
    let essence = value
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || essence
            .strip_prefix("application/")
            .is_some_and(|sub| sub.ends_with("+json"))
}

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        if !is_json(req.headers()) {
            return Err(ApiError::new(
                ErrorCode::UnsupportedMediaType,
                "the body must be JSON, sent with `Content-Type: application/json`",
            ));
        }
        let bytes = Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::new(
                    ErrorCode::PayloadTooLarge,
                    "the body is larger than the server accepts (api.max_body_bytes)",
                )
            } else if timed_out(&e) {
                ApiError::bad_request(
                    "the body did not arrive within the server's api.body_timeout_s",
                )
            } else {
                ApiError::bad_request(format!("cannot read the body: {}", e.body_text()))
            }
        })?;
        parse_json(&bytes).map(ApiJson)
    }
}

/// The answer to a body that could not be read whole: 400 naming `api.body_timeout_s` when the
/// deadline passed, else 400 with the reason.
pub(crate) fn unreadable_body(e: &axum::Error) -> ApiError {
    if timed_out(e) {
        ApiError::bad_request("the body did not arrive within the server's api.body_timeout_s")
    } else {
        ApiError::bad_request(format!("cannot read the body: {e}"))
    }
}

/// True when reading the body failed on the server's body deadline (tower-http's
/// `TimeoutError`, somewhere in the error's source chain).
fn timed_out(e: &(dyn std::error::Error + 'static)) -> bool {
    let mut cause = Some(e);
    while let Some(c) = cause {
        if c.is::<tower_http::timeout::TimeoutError>() {
            return true;
        }
        cause = c.source();
    }
    false
}

/// Parses `bytes` as one JSON document of type `T`, with errors as the [`ApiError`]s described above.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        json_error(&path, &inner, bytes)
    })?;
    de.end()
        .map_err(|e| ApiError::bad_request(format!("malformed JSON: {e}")))?;
    Ok(value)
}

/// Malformed JSON is 400; errors of shape and range are 422 naming the path.
fn json_error(path: &str, e: &serde_json::Error, bytes: &[u8]) -> ApiError {
    use serde_json::error::Category;
    let message = e.to_string();
    let shape = match e.classify() {
        Category::Data => true,
        // serde_json reports some shape errors as syntax (`null` where an enum goes, a number
        // beyond f64 such as 1e999): the document is well-formed JSON, so it is the shape.
        Category::Syntax => {
            message.starts_with("number out of range")
                || serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_ok()
        }
        Category::Eof | Category::Io => false,
    };
    if shape {
        ApiError::invalid(field_path(path, &message), message)
    } else {
        ApiError::bad_request(format!("malformed JSON: {message}"))
    }
}

/// The field an error is about: serde's path, extended by the missing field's name.
fn field_path(path: &str, message: &str) -> String {
    let missing = message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next());
    match (path, missing) {
        (".", Some(name)) => name.to_string(),
        (_, Some(name)) => format!("{path}.{name}"),
        _ => path.to_string(),
    }
}

/// A query string of type `T` (which should `deny_unknown_fields`); absent means empty.
#[derive(Debug, Clone)]
pub struct ApiQuery<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiQuery<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, ApiError> {
        let query = parts.uri.query().unwrap_or("");
        let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
        serde_path_to_error::deserialize(de)
            .map(ApiQuery)
            .map_err(|e| {
                let path = e.path().to_string();
                let message = e.into_inner().to_string();
                let field = if path == "." {
                    // serde names an unknown parameter only in the message.
                    message
                        .strip_prefix("unknown field `")
                        .and_then(|rest| rest.split('`').next())
                        .map_or_else(|| field_path(&path, &message), str::to_string)
                } else {
                    path
                };
                ApiError::invalid(field, format!("query string: {message}"))
            })
    }
}

/// The single path parameter of a route (an id or a name).
#[derive(Debug, Clone)]
pub struct PathParam(pub String);

impl<S: Send + Sync> FromRequestParts<S> for PathParam {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        Path::<String>::from_request_parts(parts, state)
            .await
            .map(|Path(p)| PathParam(p))
            .map_err(|e| ApiError::bad_request(format!("path parameter: {}", e.body_text())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        roll: f64,
    }

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Outer {
        items: Vec<Inner>,
    }

    #[test]
    fn errors_name_the_path_and_the_class() {
        let cases: [(&str, StatusCode, Option<&str>); 8] = [
            (
                r#"{"items": [{"roll": 1}, {"roll": "x"}]}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                Some("items[1].roll"),
            ),
            (
                r#"{"items": [{"roll": 1, "yaw": 2}]}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                Some("items[0].yaw"),
            ),
            (
                r#"{"items": [{}]}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                Some("items[0].roll"),
            ),
            (r#"{}"#, StatusCode::UNPROCESSABLE_ENTITY, Some("items")),
            (
                r#"{"items": [{"roll": 1e999}]}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                Some("items[0].roll"),
            ),
            (
                r#"{"items": [{"roll": NaN}]}"#,
                StatusCode::BAD_REQUEST,
                None,
            ),
            (r#"{"items": []} trailing"#, StatusCode::BAD_REQUEST, None),
            (
                r#"{"items": null}"#,
                StatusCode::UNPROCESSABLE_ENTITY,
                Some("items"),
            ),
        ];
        for (text, status, field) in cases {
            let e = parse_json::<Outer>(text.as_bytes()).unwrap_err();
            assert_eq!(e.status(), status, "{text}: {e}");
            assert_eq!(e.field(), field, "{text}: {e}");
        }
    }

    #[test]
    fn json_content_types() {
        let mut h = HeaderMap::new();
        assert!(!is_json(&h));
        for (v, ok) in [
            ("application/json", true),
            ("Application/JSON; charset=utf-8", true),
            ("application/merge-patch+json", true),
            ("text/json", false),
            ("text/plain", false),
        ] {
            h.insert(header::CONTENT_TYPE, v.parse().unwrap());
            assert_eq!(is_json(&h), ok, "{v}");
        }
    }
}
