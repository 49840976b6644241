//! The dashboard's static files (`frontend/`), embedded into the binary at build time and served
//! at `/` (the page) and `/static/{path}` (its scripts and style sheet), with ETags and a strict
//! content security policy (same-origin scripts, styles and connections only).

use super::auth::Access;
use super::error::ApiError;
use super::extract::PathParam;
use super::routes::{Content, Param, ParamKind, Reply, Route, error};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use rust_embed::RustEmbed;
use std::fmt::Write;

#[derive(RustEmbed)]
#[folder = "frontend/"]
struct Frontend;

/// The routes of the dashboard.
pub const ROUTES: &[Route] = &[
    Route {
        method: Method::GET,
        path: "/",
        operation_id: "dashboard",
        tag: "dashboard",
        summary: "The operator dashboard (HTML)",
        access: Access::Public,
        path_params: &[],
        query: None,
        body: None,
        replies: &[Reply {
            status: 200,
            description: "The dashboard page",
            content: Content::File,
        }],
        handler: || get(index),
    },
    Route {
        method: Method::GET,
        path: "/static/{*path}",
        operation_id: "dashboardAsset",
        tag: "dashboard",
        summary: "A file of the dashboard (JavaScript, CSS)",
        access: Access::Public,
        path_params: &[Param {
            name: "path",
            description: "file path below frontend/, may contain slashes",
            kind: ParamKind::Text,
        }],
        query: None,
        body: None,
        replies: &[
            Reply {
                status: 200,
                description: "The file",
                content: Content::File,
            },
            Reply {
                status: 304,
                description: "Not modified (If-None-Match matched the ETag)",
                content: Content::Empty,
            },
            error(404, "No such file"),
        ],
        handler: || get(file),
    },
];

/// The content security policy of the dashboard's page.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; \
     style-src 'self'; img-src 'self' data:; connect-src 'self'; base-uri 'none'; \
     form-action 'none'; frame-ancestors 'none'";

/// `GET /`: the dashboard page.
pub async fn index(headers: HeaderMap) -> Response {
    serve("index.html", &headers)
}

/// `GET /static/{*path}`: a file of the dashboard.
pub async fn file(PathParam(path): PathParam, headers: HeaderMap) -> Response {
    serve(&path, &headers)
}

/// The names of the embedded files (for tests and diagnostics).
pub fn files() -> Vec<String> {
    Frontend::iter().map(|f| f.to_string()).collect()
}

fn serve(path: &str, request: &HeaderMap) -> Response {
    let Some(file) = Frontend::get(path) else {
        return ApiError::not_found("path", format!("no dashboard file `{path}`")).into_response();
    };
    let mut etag = String::with_capacity(34);
    etag.push('"');
    for b in &file.metadata.sha256_hash()[..16] {
        let _ = write!(etag, "{b:02x}");
    }
    etag.push('"');
    let fresh = request
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag));
    let mut response = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        (StatusCode::OK, file.data.into_owned()).into_response()
    };
    let h = response.headers_mut();
    if let Ok(v) = HeaderValue::from_str(file.metadata.mimetype()) {
        h.insert(header::CONTENT_TYPE, v);
    }
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    // nosniff, Referrer-Policy and framing: the router's security-headers layer, for every
    // answer alike; the page's own policy is set here.
    if path.ends_with(".html") {
        h.insert(
            header::CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(CONTENT_SECURITY_POLICY),
        );
    }
    response
}
