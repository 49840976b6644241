//! The route table, declared per resource next to the handlers: each module (and
//! [`super::assets`], [`super::ws`]) has a `ROUTES` list of [`Route`]s (method, path, access
//! class, query, body, replies, handler). [`table`] collects them; [`super::router`] mounts
//! exactly these routes and [`super::openapi`] documents exactly these, with the JSON Schemas of
//! the bodies generated from the Rust types the handlers take and answer, so the two cannot
//! drift apart.

pub mod audit;
pub mod missions;
pub mod plans;
pub mod solve;
pub mod system;
pub mod team;
pub mod trajectories;
pub mod vehicles;

use super::AppState;
use super::auth::Access;
use super::error::{ApiError, ErrorEnvelope};
use crate::store::Page;
use axum::Json;
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::MethodRouter;
use schemars::{JsonSchema, Schema, SchemaGenerator};
use serde::{Deserialize, Serialize};

/// A list answer: `{"items": [...]}`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
#[schemars(rename = "{T}List")]
pub struct Items<T> {
    /// The items.
    pub items: Vec<T>,
}

/// Most items one list answer may hold.
pub const MAX_PAGE: u32 = 1000;

/// Items one list answer holds by default.
pub const DEFAULT_PAGE: u32 = 100;

/// `?limit=&offset=` of the list endpoints.
#[derive(Debug, Clone, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PageQuery {
    /// Most items to return.
    #[schemars(range(min = 1, max = MAX_PAGE), extend("default" = DEFAULT_PAGE))]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub limit: Option<u32>,
    /// Items to skip (beyond the last item: an empty page).
    #[schemars(range(min = 0, max = u32::MAX), extend("default" = 0))]
    #[serde(default, deserialize_with = "crate::api::whole::query")]
    pub offset: Option<u32>,
}

impl PageQuery {
    /// The page, with the limit range-checked.
    pub fn page(&self) -> Result<Page, ApiError> {
        let limit = self.limit.unwrap_or(DEFAULT_PAGE);
        if !(1..=MAX_PAGE).contains(&limit) {
            return Err(ApiError::invalid(
                "limit",
                format!("must be in 1..={MAX_PAGE}, got {limit}"),
            ));
        }
        Ok(Page {
            limit,
            offset: self.offset.unwrap_or(0),
        })
    }
}

/// A 201 (or 202) answer with `Location: {collection}/{id}` and the stored object.
#[derive(Debug, Clone)]
pub struct Created<T> {
    status: StatusCode,
    location: String,
    body: T,
}

impl<T> Created<T> {
    /// 201: the object `body` stored as `id` in `collection` (a path such as `/api/v1/plans`).
    pub fn new(collection: &str, id: &str, body: T) -> Created<T> {
        Created {
            status: StatusCode::CREATED,
            location: format!("{collection}/{id}"),
            body,
        }
    }

    /// 202: the job `body` stored as `id` in `collection`, its work still to do (poll the
    /// `Location`).
    pub fn accepted(collection: &str, id: &str, body: T) -> Created<T> {
        Created {
            status: StatusCode::ACCEPTED,
            ..Created::new(collection, id, body)
        }
    }
}

impl<T: Serialize> IntoResponse for Created<T> {
    fn into_response(self) -> Response {
        let mut response = (self.status, Json(self.body)).into_response();
        if let Ok(v) = HeaderValue::from_str(&self.location) {
            response.headers_mut().insert(header::LOCATION, v);
        }
        response
    }
}

/// Builds the JSON Schema of a query string or body into a generator (a `$ref` to a component
/// for named types; see [`schema`] and [`inline`]).
pub type SchemaFn = fn(&mut SchemaGenerator) -> Schema;

/// The schema of `T` as a body: a `$ref` to its component schema.
pub fn schema<T: JsonSchema>(generator: &mut SchemaGenerator) -> Schema {
    generator.subschema_for::<T>()
}

/// The schema of `T` itself (for query strings: each property is a parameter).
pub fn inline<T: JsonSchema>(generator: &mut SchemaGenerator) -> Schema {
    T::json_schema(generator)
}

/// A documented path parameter (`{name}` in the path).
#[derive(Debug, Clone, Copy)]
pub struct Param {
    /// Its name, as in the path.
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    /// What the server accepts in it.
    pub kind: ParamKind,
}

/// What a path parameter holds, as its schema says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// Any non-empty text (an id or a name).
    Text,
    /// A whole number within the bounds (inclusive).
    Integer {
        /// Smallest value.
        min: u64,
        /// Largest value.
        max: u64,
    },
}

impl ParamKind {
    /// The parameter's JSON Schema.
    pub fn schema(self) -> serde_json::Value {
        match self {
            ParamKind::Text => serde_json::json!({ "type": "string" }),
            ParamKind::Integer { min, max } => {
                serde_json::json!({ "type": "integer", "minimum": min, "maximum": max })
            }
        }
    }
}

/// What a response carries.
#[derive(Debug, Clone, Copy)]
pub enum Content {
    /// Nothing.
    Empty,
    /// JSON of the type whose schema this builds.
    Json(SchemaFn),
    /// A file of the dashboard (HTML, JavaScript, CSS).
    File,
    /// A binary download (`application/octet-stream`).
    Binary,
}

/// A documented response.
#[derive(Debug, Clone, Copy)]
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// When it is given.
    pub description: &'static str,
    /// Its body.
    pub content: Content,
}

/// One route: method, path, who may call it, what it takes and answers, and its handler.
#[derive(Clone)]
pub struct Route {
    /// HTTP method.
    pub method: Method,
    /// Path in axum's syntax (`/api/v1/plans/{id}`, `{*path}` for a tail); the OpenAPI path is
    /// the same with `{*path}` written `{path}`.
    pub path: &'static str,
    /// OpenAPI operationId.
    pub operation_id: &'static str,
    /// OpenAPI tag.
    pub tag: &'static str,
    /// One line.
    pub summary: &'static str,
    /// Who may call it.
    pub access: Access,
    /// The parameters in the path, in order.
    pub path_params: &'static [Param],
    /// The query string's type (every property an optional parameter), if it takes one.
    pub query: Option<SchemaFn>,
    /// The JSON request body's type, if it takes one.
    pub body: Option<SchemaFn>,
    /// The answers specific to this route (the generic error answers are added by the
    /// document: 401 for token-guarded routes, 400/413/415/422 for bodies, 422 for queries, 404
    /// for ids, 500).
    pub replies: &'static [Reply],
    /// Builds the handler.
    pub handler: fn() -> MethodRouter<AppState>,
}

impl Route {
    /// The path as OpenAPI writes it.
    pub fn openapi_path(&self) -> String {
        self.path.replace("{*", "{")
    }

    /// The names of the `{...}` segments of the path, in order.
    pub fn path_segments(&self) -> Vec<&'static str> {
        self.path
            .split('/')
            .filter_map(|s| s.strip_prefix('{')?.strip_suffix('}'))
            .map(|s| s.trim_start_matches('*'))
            .collect()
    }
}

/// The `{id}` of a stored object.
pub const ID: Param = Param {
    name: "id",
    description: "the object's id",
    kind: ParamKind::Text,
};

/// 200 with JSON built by `schema`.
pub const fn ok(schema: SchemaFn) -> Reply {
    Reply {
        status: 200,
        description: "OK",
        content: Content::Json(schema),
    }
}

/// 201 with the stored object, JSON built by `schema`.
pub const fn created(schema: SchemaFn) -> Reply {
    Reply {
        status: 201,
        description: "Created (durably stored)",
        content: Content::Json(schema),
    }
}

/// 202 with the queued job, JSON built by `schema`.
pub const fn accepted(schema: SchemaFn) -> Reply {
    Reply {
        status: 202,
        description: "Accepted (the job is stored and queued; poll its Location)",
        content: Content::Json(schema),
    }
}

/// The schema of every error answer (`{"error": {...}}`).
pub const ERROR: SchemaFn = schema::<ErrorEnvelope<'static>>;

/// An error answer with `status`, given when `description` says.
pub const fn error(status: u16, description: &'static str) -> Reply {
    Reply {
        status,
        description,
        content: Content::Json(ERROR),
    }
}

/// Every route of the server, resource by resource.
pub fn table() -> impl Iterator<Item = &'static Route> {
    [
        super::assets::ROUTES,
        system::ROUTES,
        trajectories::ROUTES,
        plans::ROUTES,
        missions::ROUTES,
        vehicles::ROUTES,
        team::ROUTES,
        solve::ROUTES,
        audit::ROUTES,
        super::ws::ROUTES,
    ]
    .into_iter()
    .flatten()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_parameters_are_the_paths_segments() {
        for route in table() {
            let documented: Vec<&str> = route.path_params.iter().map(|p| p.name).collect();
            assert_eq!(documented, route.path_segments(), "{}", route.path);
        }
    }

    #[test]
    fn every_operation_is_declared_once() {
        let mut seen = std::collections::BTreeSet::new();
        for route in table() {
            assert!(
                seen.insert((route.path, route.method.as_str())),
                "{} {} twice",
                route.method,
                route.path
            );
        }
        let ids: std::collections::BTreeSet<_> = table().map(|r| r.operation_id).collect();
        assert_eq!(ids.len(), seen.len());
    }
}
