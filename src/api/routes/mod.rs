//! The route table: every route's method, path, access class, handler and documentation in one
//! place. [`super::router`] mounts exactly these routes and [`super::openapi`] documents exactly
//! these, so the two cannot drift apart.

pub mod missions;
pub mod plans;
pub mod solve;
pub mod system;
pub mod trajectories;

use super::AppState;
use super::auth::Access;
use super::error::ApiError;
use crate::store::Page;
use axum::Json;
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodRouter, get, post};
use serde::{Deserialize, Serialize};

/// A list answer: `{"items": [...]}`.
#[derive(Debug, Clone, Serialize)]
pub struct Items<T> {
    /// The items.
    pub items: Vec<T>,
}

/// Most items one list answer may hold.
pub const MAX_PAGE: u32 = 1000;

/// Items one list answer holds by default.
pub const DEFAULT_PAGE: u32 = 100;

/// `?limit=&offset=` of the list endpoints.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PageQuery {
    /// Most items, 1..=[`MAX_PAGE`] (default [`DEFAULT_PAGE`]).
    pub limit: Option<u32>,
    /// Items to skip (default 0).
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

/// A 201 answer with `Location: {collection}/{id}` and the stored object.
#[derive(Debug, Clone)]
pub struct Created<T> {
    location: String,
    body: T,
}

impl<T> Created<T> {
    /// The object `body` stored as `id` in `collection` (a path such as `/api/v1/plans`).
    pub fn new(collection: &str, id: &str, body: T) -> Created<T> {
        Created {
            location: format!("{collection}/{id}"),
            body,
        }
    }
}

impl<T: Serialize> IntoResponse for Created<T> {
    fn into_response(self) -> Response {
        let mut response = (StatusCode::CREATED, Json(self.body)).into_response();
        if let Ok(v) = HeaderValue::from_str(&self.location) {
            response.headers_mut().insert(header::LOCATION, v);
        }
        response
    }
}

/// Where a parameter travels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamIn {
    /// A path segment, `{name}` in the path.
    Path,
    /// A query string parameter (optional).
    Query,
}

/// A documented parameter.
#[derive(Debug, Clone, Copy)]
pub struct Param {
    /// Its name.
    pub name: &'static str,
    /// Path or query.
    pub location: ParamIn,
    /// JSON Schema type: `string`, `integer` or `number`.
    pub kind: &'static str,
    /// What it is.
    pub description: &'static str,
}

/// What a response carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Content {
    /// Nothing.
    Empty,
    /// JSON matching the named component schema.
    Json(&'static str),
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
    /// Path and query parameters.
    pub params: &'static [Param],
    /// Component schema of the JSON request body, if it takes one.
    pub body: Option<&'static str>,
    /// The answers specific to this route (the generic error answers are added by the
    /// document: 401 for token-guarded routes, 400/413/415/422 for bodies, 404 for ids, 500).
    pub replies: &'static [Reply],
    /// Builds the handler.
    pub handler: fn() -> MethodRouter<AppState>,
}

impl Route {
    /// The path as OpenAPI writes it.
    pub fn openapi_path(&self) -> String {
        self.path.replace("{*", "{")
    }
}

const ID: Param = Param {
    name: "id",
    location: ParamIn::Path,
    kind: "string",
    description: "the object's id",
};

const PAGE: [Param; 2] = [
    Param {
        name: "limit",
        location: ParamIn::Query,
        kind: "integer",
        description: "most items to return, 1..=1000 (default 100)",
    },
    Param {
        name: "offset",
        location: ParamIn::Query,
        kind: "integer",
        description: "items to skip (default 0)",
    },
];

const fn ok(schema: &'static str) -> Reply {
    Reply {
        status: 200,
        description: "OK",
        content: Content::Json(schema),
    }
}

const fn created(schema: &'static str) -> Reply {
    Reply {
        status: 201,
        description: "Created (durably stored)",
        content: Content::Json(schema),
    }
}

const fn error(status: u16, description: &'static str) -> Reply {
    Reply {
        status,
        description,
        content: Content::Json("Error"),
    }
}

/// Every route of the server.
pub fn table() -> Vec<Route> {
    vec![
        Route {
            method: Method::GET,
            path: "/",
            operation_id: "dashboard",
            tag: "dashboard",
            summary: "The operator dashboard (HTML)",
            access: Access::Public,
            params: &[],
            body: None,
            replies: const {
                &[Reply {
                    status: 200,
                    description: "The dashboard page",
                    content: Content::File,
                }]
            },
            handler: || get(super::assets::index),
        },
        Route {
            method: Method::GET,
            path: "/static/{*path}",
            operation_id: "dashboardAsset",
            tag: "dashboard",
            summary: "A file of the dashboard (JavaScript, CSS)",
            access: Access::Public,
            params: &[Param {
                name: "path",
                location: ParamIn::Path,
                kind: "string",
                description: "file path below frontend/, may contain slashes",
            }],
            body: None,
            replies: const {
                &[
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
                ]
            },
            handler: || get(super::assets::file),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/health",
            operation_id: "health",
            tag: "system",
            summary: "Liveness, version and the authentication policy",
            access: Access::Public,
            params: &[],
            body: None,
            replies: const { &[ok("Health")] },
            handler: || get(system::health),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/openapi.json",
            operation_id: "openapi",
            tag: "system",
            summary: "This document",
            access: Access::Public,
            params: &[],
            body: None,
            replies: const { &[ok("OpenApiDocument")] },
            handler: || get(system::openapi),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/config",
            operation_id: "getConfig",
            tag: "system",
            summary: "The effective configuration, with the token redacted",
            access: Access::Read,
            params: &[],
            body: None,
            replies: const { &[ok("Config")] },
            handler: || get(system::config),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/vehicles",
            operation_id: "listVehicles",
            tag: "vehicles",
            summary: "The vehicle registry: link, armed, mode, battery, pose, packet loss",
            access: Access::Read,
            params: &[],
            body: None,
            replies: const { &[ok("VehicleList")] },
            handler: || get(system::vehicles),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/examples",
            operation_id: "listExamples",
            tag: "trajectories",
            summary: "The built-in example trajectories (paper Sect. 6.2)",
            access: Access::Read,
            params: &[],
            body: None,
            replies: const { &[ok("ExampleList")] },
            handler: || get(trajectories::examples),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/examples/{name}",
            operation_id: "getExample",
            tag: "trajectories",
            summary: "One example trajectory, ready to POST to /api/v1/trajectories",
            access: Access::Read,
            params: &[Param {
                name: "name",
                location: ParamIn::Path,
                kind: "string",
                description: "circle, line or rotate120",
            }],
            body: None,
            replies: const { &[ok("Trajectory"), error(404, "No example of that name")] },
            handler: || get(trajectories::example),
        },
        Route {
            method: Method::POST,
            path: "/api/v1/trajectories",
            operation_id: "createTrajectory",
            tag: "trajectories",
            summary: "Store a payload trajectory (validated against the configuration)",
            access: Access::Operate,
            params: &[],
            body: Some("TrajectoryUpload"),
            replies: const { &[created("TrajectoryRecord")] },
            handler: || post(trajectories::create),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/trajectories",
            operation_id: "listTrajectories",
            tag: "trajectories",
            summary: "The stored trajectories, newest first",
            access: Access::Read,
            params: &PAGE,
            body: None,
            replies: const { &[ok("TrajectoryList")] },
            handler: || get(trajectories::list),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/trajectories/{id}",
            operation_id: "getTrajectory",
            tag: "trajectories",
            summary: "One stored trajectory",
            access: Access::Read,
            params: &[ID],
            body: None,
            replies: const { &[ok("TrajectoryRecord")] },
            handler: || get(trajectories::get_one),
        },
        Route {
            method: Method::POST,
            path: "/api/v1/plans",
            operation_id: "createPlan",
            tag: "plans",
            summary: "Plan robot configurations for a stored trajectory (paper Sect. 5.1)",
            access: Access::Operate,
            params: &[],
            body: Some("PlanRequest"),
            replies: const {
                &[
                    created("PlanRecord"),
                    error(404, "No trajectory with that trajectory_id"),
                    error(
                        422,
                        "Invalid options, or no feasible configuration at a waypoint (code \
                     `infeasible`, field `waypoints[k]`, details with the rejection counts)",
                    ),
                ]
            },
            handler: || post(plans::create),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/plans",
            operation_id: "listPlans",
            tag: "plans",
            summary: "The stored plans, newest first (totals, without waypoints)",
            access: Access::Read,
            params: &PAGE,
            body: None,
            replies: const { &[ok("PlanList")] },
            handler: || get(plans::list),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/plans/{id}",
            operation_id: "getPlan",
            tag: "plans",
            summary: "One stored plan",
            access: Access::Read,
            params: &[ID],
            body: None,
            replies: const { &[ok("PlanRecord")] },
            handler: || get(plans::get_one),
        },
        Route {
            method: Method::POST,
            path: "/api/v1/missions",
            operation_id: "createMission",
            tag: "missions",
            summary: "Fly a stored plan (one mission at a time)",
            access: Access::Operate,
            params: &[],
            body: Some("MissionRequest"),
            replies: const {
                &[
                    created("Mission"),
                    error(404, "No plan with that plan_id"),
                    error(409, "Another mission is flying"),
                    error(422, "The plan cannot be flown with this team"),
                    error(503, "The gateway is not running"),
                ]
            },
            handler: || post(missions::create),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/missions",
            operation_id: "listMissions",
            tag: "missions",
            summary: "The missions, newest first (the flying one live)",
            access: Access::Read,
            params: &PAGE,
            body: None,
            replies: const { &[ok("MissionList")] },
            handler: || get(missions::list),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/missions/{id}",
            operation_id: "getMission",
            tag: "missions",
            summary: "One mission: live while it flies, else its recorded final state",
            access: Access::Read,
            params: &[ID],
            body: None,
            replies: const { &[ok("Mission")] },
            handler: || get(missions::get_one),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/missions/{id}/track",
            operation_id: "getMissionTrack",
            tag: "missions",
            summary: "The mission's recorded control steps (desired pose, goals, cone \
                      coordinates, tensions, progress, errors, setpoints), decimated, for replays",
            access: Access::Read,
            params: &[
                ID,
                Param {
                    name: "max_points",
                    location: ParamIn::Query,
                    kind: "integer",
                    description: "most samples to return, 2..=20000 (default 2000); evenly \
                                  spaced, the last one always included",
                },
            ],
            body: None,
            replies: const {
                &[
                    ok("MissionTrack"),
                    error(404, "No mission with that id, or it recorded no track"),
                ]
            },
            handler: || get(missions::track),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/missions/{id}/tlog",
            operation_id: "getMissionTlog",
            tag: "missions",
            summary: "The mission's tlog (every MAVLink frame sent and received, QGroundControl's \
                      format) as a download",
            access: Access::Read,
            params: &[ID],
            body: None,
            replies: const {
                &[
                    Reply {
                        status: 200,
                        description: "The tlog (Content-Disposition: attachment with its file name)",
                        content: Content::Binary,
                    },
                    error(404, "No mission with that id, or it has no tlog"),
                ]
            },
            handler: || get(missions::tlog),
        },
        Route {
            method: Method::POST,
            path: "/api/v1/missions/{id}/abort",
            operation_id: "abortMission",
            tag: "missions",
            summary: "Abort a flying mission: the whole team holds where it is",
            access: Access::Operate,
            params: &[ID],
            body: None,
            replies: const {
                &[
                    Reply {
                        status: 202,
                        description: "Abort sent to the gateway; the phase turns `aborted`",
                        content: Content::Json("Mission"),
                    },
                    error(409, "The mission is not flying"),
                    error(503, "The gateway is not running"),
                ]
            },
            handler: || post(missions::abort),
        },
        Route {
            method: Method::POST,
            path: "/api/v1/solve/direct",
            operation_id: "solveDirect",
            tag: "solve",
            summary: "Direct problem: the payload's equilibrium for given robot positions",
            access: Access::Read,
            params: &[],
            body: Some("DirectRequest"),
            replies: const { &[ok("DirectOutput")] },
            handler: || post(solve::direct),
        },
        Route {
            method: Method::POST,
            path: "/api/v1/solve/inverse",
            operation_id: "solveInverse",
            tag: "solve",
            summary: "Inverse problem: robot positions holding a payload pose",
            access: Access::Read,
            params: &[],
            body: Some("InverseRequest"),
            replies: const { &[ok("InverseOutput")] },
            handler: || post(solve::inverse),
        },
        Route {
            method: Method::GET,
            path: "/api/v1/telemetry",
            operation_id: "telemetry",
            tag: "telemetry",
            summary: "Websocket: telemetry frames (TelemetryFrame JSON text messages) at up to \
                      api.telemetry_hz; slow clients skip to the newest frame or are dropped",
            access: Access::Operate,
            params: &[Param {
                name: "hz",
                location: ParamIn::Query,
                kind: "number",
                description: "frames per second, in (0, api.telemetry_hz] (default api.telemetry_hz)",
            }],
            body: None,
            replies: const {
                &[
                    Reply {
                        status: 101,
                        description: "Switching to the websocket protocol; messages are \
                                  TelemetryFrame JSON",
                        content: Content::Json("TelemetryFrame"),
                    },
                    error(426, "Not a websocket upgrade request"),
                    error(503, "Too many telemetry clients"),
                ]
            },
            handler: || get(super::ws::telemetry),
        },
    ]
}
