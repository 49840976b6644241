//! The OpenAPI 3.1 document of the server, generated from the route table
//! ([`super::routes::table`]) that the router is built from, with hand-written JSON Schemas of
//! the bodies. Objects are closed (`additionalProperties: false`), so the tests that validate
//! every answer against this document notice any field the document does not describe.

use super::auth::{Access, WS_BEARER_PREFIX, WS_PROTOCOL};
use super::error::code;
use super::routes::{Content, MAX_PAGE, ParamIn, Route, table};
use crate::config::Config;
use crate::gateway::mission::MissionPhase;
use crate::gateway::outcome::{EventKind, HoldReason};
use crate::gateway::registry::{LandedState, LinkState};
use crate::link::px4::Px4Mode;
use crate::mechanics::{DirectMethod, ViolationKind};
use crate::planning::{MAX_SAMPLES, Metric, Selection};
use serde::de::DeserializeOwned;
use serde_json::{Map, Value, json};

/// The OpenAPI version written.
pub const OPENAPI_VERSION: &str = "3.1.0";

fn r(name: &str) -> Value {
    json!({ "$ref": format!("#/components/schemas/{name}") })
}

fn or_null(schema: Value) -> Value {
    json!({ "anyOf": [{ "type": "null" }, schema] })
}

fn number() -> Value {
    json!({ "type": "number" })
}

fn number_or_null() -> Value {
    json!({ "type": ["number", "null"] })
}

fn count() -> Value {
    json!({ "type": "integer", "minimum": 0 })
}

fn string() -> Value {
    json!({ "type": "string" })
}

fn string_or_null() -> Value {
    json!({ "type": ["string", "null"] })
}

fn timestamp() -> Value {
    json!({ "type": "string", "format": "date-time", "description": "RFC 3339, UTC" })
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn vec3(description: &str) -> Value {
    json!({ "type": "array", "items": number(), "minItems": 3, "maxItems": 3,
            "description": description })
}

fn mat3(description: &str) -> Value {
    json!({ "type": "array", "items": vec3(""), "minItems": 3, "maxItems": 3,
            "description": description })
}

fn enumeration(values: &[&str]) -> Value {
    json!({ "type": "string", "enum": values })
}

/// A closed object: `required` fields and `optional` ones, nothing else.
fn object(required: &[(&str, Value)], optional: &[(&str, Value)]) -> Value {
    let mut props = Map::new();
    for (k, v) in required.iter().chain(optional) {
        props.insert((*k).to_string(), v.clone());
    }
    let names: Vec<&str> = required.iter().map(|(k, _)| *k).collect();
    json!({ "type": "object", "properties": props, "required": names,
            "additionalProperties": false })
}

fn items_of(name: &str) -> Value {
    object(&[("items", array(r(name)))], &[])
}

/// The JSON names of the variants of a serde enum, read from serde's own answer to an unknown
/// variant (`document` is the JSON to parse, with `\u0000` where the variant name goes), so
/// the document lists exactly the names the code reads and writes.
pub fn variant_names<T: DeserializeOwned>(document: &str) -> Vec<String> {
    let Err(e) = serde_json::from_str::<T>(document) else {
        return Vec::new();
    };
    let message = e.to_string();
    let Some((_, expected)) = message.split_once("expected ") else {
        return Vec::new();
    };
    let expected = expected.split(" at line ").next().unwrap_or("");
    expected
        .trim_start_matches("one of ")
        .replace(" or ", ", ")
        .split(", ")
        .filter_map(|v| v.strip_prefix('`')?.strip_suffix('`'))
        .map(str::to_string)
        .collect()
}

/// A string enum of the unit variants of `T`.
fn variants_of<T: DeserializeOwned>() -> Value {
    json!({ "type": "string", "enum": variant_names::<T>("\"\\u0000\"") })
}

const ERROR_CODES: [&str; 12] = [
    code::BAD_REQUEST,
    code::UNAUTHORIZED,
    code::NOT_FOUND,
    code::METHOD_NOT_ALLOWED,
    code::CONFLICT,
    code::PAYLOAD_TOO_LARGE,
    code::UNSUPPORTED_MEDIA_TYPE,
    code::INVALID,
    code::INFEASIBLE,
    code::UPGRADE_REQUIRED,
    code::INTERNAL,
    code::UNAVAILABLE,
];

fn schemas() -> Map<String, Value> {
    let mut s = Map::new();
    let mut add = |name: &str, schema: Value| {
        s.insert(name.to_string(), schema);
    };
    add(
        "Error",
        object(
            &[(
                "error",
                object(
                    &[
                        ("code", enumeration(&ERROR_CODES)),
                        ("message", string()),
                        (
                            "field",
                            json!({ "type": ["string", "null"], "description":
                                "the offending value: a JSON path into the body \
                                 (waypoints[3].pose.roll), or a path or query parameter" }),
                        ),
                    ],
                    &[("details", json!({ "type": "object" }))],
                ),
            )],
            &[],
        ),
    );
    add(
        "Health",
        object(
            &[
                ("status", enumeration(&["ok"])),
                ("version", string()),
                ("token_configured", json!({ "type": "boolean" })),
                ("open_reads_on_loopback", json!({ "type": "boolean" })),
                ("telemetry_clients", count()),
            ],
            &[],
        ),
    );
    add(
        "OpenApiDocument",
        json!({ "type": "object", "required": ["openapi", "info", "paths"] }),
    );
    // The sections of the configuration, as the code serializes them.
    let sections: Vec<String> = match serde_json::to_value(Config::default()) {
        Ok(Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    };
    let config_fields: Vec<(&str, Value)> = sections
        .iter()
        .map(|k| {
            let schema = if k == "api" {
                json!({ "type": "object", "properties": { "token": { "type": ["string", "null"],
                    "description": "\"<redacted>\" when set" } } })
            } else {
                json!({ "type": "object", "description": "see config/default.toml" })
            };
            (k.as_str(), schema)
        })
        .collect();
    add("Config", object(&config_fields, &[]));
    add(
        "EulerPose",
        object(
            &[
                ("position", vec3("centre of mass in W (m)")),
                ("roll", number()),
                ("pitch", number()),
                ("yaw", number()),
            ],
            &[],
        ),
    );
    add(
        "Waypoint",
        object(
            &[("pose", r("EulerPose"))],
            &[
                ("time_s", number_or_null()),
                ("speed_m_s", number_or_null()),
            ],
        ),
    );
    add(
        "Trajectory",
        object(&[("waypoints", array(r("Waypoint")))], &[]),
    );
    add(
        "TrajectoryUpload",
        object(
            &[("waypoints", array(r("Waypoint")))],
            &[(
                "name",
                json!({ "type": ["string", "null"], "maxLength": super::routes::trajectories::MAX_NAME_CHARS }),
            )],
        ),
    );
    add(
        "TrajectoryRecord",
        object(
            &[
                ("id", string()),
                ("name", string_or_null()),
                ("created_at", timestamp()),
                ("trajectory", r("Trajectory")),
            ],
            &[],
        ),
    );
    add(
        "TrajectorySummary",
        object(
            &[
                ("id", string()),
                ("name", string_or_null()),
                ("created_at", timestamp()),
                ("waypoints", count()),
            ],
            &[],
        ),
    );
    add("TrajectoryList", items_of("TrajectorySummary"));
    add(
        "ExampleSummary",
        object(&[("name", string()), ("waypoints", count())], &[]),
    );
    add("ExampleList", items_of("ExampleSummary"));
    add("Metric", variants_of::<Metric>());
    add("ViolationKind", variants_of::<ViolationKind>());
    add(
        "Rejections",
        json!({ "type": "object", "propertyNames": r("ViolationKind"),
                "additionalProperties": count(),
                "description": "samples rejected per violated constraint" }),
    );
    add(
        "PlannedWaypoint",
        object(
            &[
                ("index", count()),
                (
                    "trajectory_waypoint",
                    json!({ "type": "integer", "minimum": 0,
                            "description": "the trajectory waypoint the pose came from" }),
                ),
                (
                    "trajectory_s",
                    json!({ "type": "number", "minimum": 0,
                            "description": "parameter along the trajectory (waypoint + fraction)" }),
                ),
                ("pose", r("EulerPose")),
                ("params", vec3("free parameters (x1^, y1^, y2^)")),
                ("robots", mat3("robot positions q_i in W (m)")),
                ("attachments", mat3("attachment points p_i in W (m)")),
                ("tensions", vec3("cable tensions (N)")),
                ("residual", number()),
                ("cone_margin", number()),
                ("eta", mat3("cone coordinates eta_ij")),
                ("eig_min", number()),
                ("hessian_eigenvalues", vec3("")),
                ("natural_frequencies_hz", vec3("")),
                ("metric_value", number_or_null()),
                ("selection", variants_of::<Selection>()),
                (
                    "step_m",
                    vec3("each robot's move from the previous waypoint (m)"),
                ),
                ("samples_tried", count()),
                ("samples_accepted", count()),
                ("rejected", r("Rejections")),
            ],
            &[("time_s", number()), ("speed_m_s", number())],
        ),
    );
    add(
        "PlanTotals",
        object(
            &[
                ("path_length", vec3("each robot's path length (m)")),
                ("total_path_length", number()),
                ("max_robot_step_m", number()),
                ("min_cone_margin", number()),
                ("min_eig_min", number()),
                ("min_natural_frequency_hz", number()),
                ("mean_natural_frequency_hz", number()),
                ("max_tension", number()),
                ("samples_tried", count()),
                ("samples_accepted", count()),
                ("rejected", r("Rejections")),
            ],
            &[],
        ),
    );
    add(
        "Plan",
        object(
            &[
                ("metric", r("Metric")),
                ("seed", count()),
                ("samples_per_waypoint", count()),
                ("trajectory_waypoints", count()),
                ("waypoints", array(r("PlannedWaypoint"))),
                ("totals", r("PlanTotals")),
            ],
            &[],
        ),
    );
    add(
        "PlanRequest",
        object(
            &[("trajectory_id", string()), ("metric", r("Metric"))],
            &[
                (
                    "samples",
                    json!({ "type": ["integer", "null"], "minimum": 1, "maximum": MAX_SAMPLES,
                            "description": "per waypoint; default planner.samples" }),
                ),
                (
                    "seed",
                    json!({ "type": ["integer", "null"], "minimum": 0,
                            "description": "default planner.seed" }),
                ),
            ],
        ),
    );
    add(
        "PlanRecord",
        object(
            &[
                ("id", string()),
                ("trajectory_id", string()),
                ("created_at", timestamp()),
                ("plan", r("Plan")),
            ],
            &[],
        ),
    );
    add(
        "PlanSummary",
        object(
            &[
                ("id", string()),
                ("trajectory_id", string()),
                ("created_at", timestamp()),
                ("metric", r("Metric")),
                ("samples_per_waypoint", count()),
                ("seed", count()),
                ("waypoints", count()),
                ("total_path_length", number()),
                ("min_cone_margin", number()),
            ],
            &[],
        ),
    );
    add("PlanList", items_of("PlanSummary"));
    add("MissionPhase", variants_of::<MissionPhase>());
    add(
        "MissionMetrics",
        object(
            &[
                ("robot_rms_m", number()),
                ("robot_along_track_rms_m", number()),
                ("payload_com_rms_m", number()),
                ("payload_orientation_rms_deg", number()),
                ("min_cone_margin", number_or_null()),
                ("max_tension_n", number()),
                ("setpoint_hz", array(number())),
                ("duration_s", number()),
                ("samples", count()),
            ],
            &[],
        ),
    );
    // Typed outcomes: a tag and `text` in every variant, the variant's own fields beside them
    // (see `gateway::outcome`), so these objects are open.
    let tagged = |tag: &str, names: Vec<String>, about: &str| {
        json!({ "type": "object", "required": [tag, "text"], "description": about,
                "properties": { tag: { "type": "string", "enum": names },
                                "text": { "type": "string" } } })
    };
    add(
        "HoldReason",
        tagged(
            "cause",
            variant_names::<HoldReason>(r#"{"cause": "\u0000"}"#),
            "why the team holds or never flew; `failsafe` and `preflight` also carry `kind`",
        ),
    );
    add(
        "MissionEventKind",
        tagged(
            "kind",
            variant_names::<EventKind>(r#"{"kind": "\u0000"}"#),
            "what happened, with the kind's own fields",
        ),
    );
    add(
        "MissionEvent",
        object(&[("t_s", number()), ("event", r("MissionEventKind"))], &[]),
    );
    add(
        "MissionStatus",
        object(
            &[
                ("id", string()),
                ("phase", r("MissionPhase")),
                ("progress_s", number()),
                ("waypoints", count()),
                ("metrics", r("MissionMetrics")),
                ("hold_reason", or_null(r("HoldReason"))),
                ("tlog", string_or_null()),
                ("tlog_write_errors", count()),
                ("events", array(r("MissionEvent"))),
            ],
            &[],
        ),
    );
    add("MissionRequest", object(&[("plan_id", string())], &[]));
    add(
        "Mission",
        object(
            &[
                ("id", string()),
                ("plan_id", string()),
                ("created_at", timestamp()),
                ("updated_at", timestamp()),
                ("live", json!({ "type": "boolean" })),
                ("final", json!({ "type": "boolean" })),
                ("status", r("MissionStatus")),
            ],
            &[],
        ),
    );
    add("MissionList", items_of("Mission"));
    add(
        "Px4Mode",
        object(
            &[(
                "mode",
                json!({ "type": "string",
                        "enum": variant_names::<Px4Mode>(r#"{"mode": "\u0000"}"#) }),
            )],
            &[("main", count()), ("sub", count())],
        ),
    );
    add(
        "VehicleState",
        object(
            &[
                ("index", count()),
                ("system_id", count()),
                ("link", variants_of::<LinkState>()),
                ("last_heartbeat_s", number_or_null()),
                ("last_heard_s", number_or_null()),
                ("armed", json!({ "type": "boolean" })),
                ("mode", or_null(r("Px4Mode"))),
                ("mode_name", string()),
                ("battery_v", number_or_null()),
                ("battery_percent", number_or_null()),
                ("attitude_rad", or_null(vec3("roll, pitch, yaw in W"))),
                ("position_m", or_null(vec3("W"))),
                ("velocity_m_s", or_null(vec3("W"))),
                ("status_text", string_or_null()),
                ("landed_state", or_null(variants_of::<LandedState>())),
                (
                    "loss",
                    object(&[("received", count()), ("lost", count())], &[]),
                ),
                ("loss_percent", number()),
            ],
            &[],
        ),
    );
    add(
        "VehicleList",
        object(
            &[("time_s", number()), ("items", array(r("VehicleState")))],
            &[],
        ),
    );
    add(
        "PayloadTelemetry",
        object(
            &[
                ("measured", or_null(r("EulerPose"))),
                ("desired", or_null(r("EulerPose"))),
                ("tensions_n", or_null(vec3("N"))),
                ("cone_margin", number_or_null()),
                ("equilibrium_cone_margin", number_or_null()),
            ],
            &[],
        ),
    );
    add(
        "TelemetryFrame",
        object(
            &[
                ("time_s", number()),
                ("vehicles", array(r("VehicleState"))),
                ("robots_m", array(or_null(vec3("W (m)")))),
                ("robot_goals_m", array(or_null(vec3("W (m)")))),
                ("robot_references_m", array(or_null(vec3("W (m)")))),
                ("payload", r("PayloadTelemetry")),
                ("mission", or_null(r("MissionStatus"))),
                ("payload_attachments_m", r("FrameAttachments")),
                ("mission_final", json!({ "type": ["boolean", "null"] })),
                ("step", or_null(r("StepSample"))),
                ("setpoints", array(r("VehicleSetpoint"))),
            ],
            &[],
        ),
    );
    track_schemas(&mut add);
    add(
        "DirectRequest",
        object(&[("robots", mat3("robot positions q_i in W (m)"))], &[]),
    );
    add(
        "DirectOutput",
        object(
            &[
                (
                    "status",
                    enumeration(&["solved", "infeasible", "numerical_trouble"]),
                ),
                ("method", variants_of::<DirectMethod>()),
                ("detail", string_or_null()),
                ("pose", or_null(r("EulerPose"))),
                ("attachments", or_null(mat3("W (m)"))),
                ("tensions", or_null(vec3("N"))),
                ("residual", number_or_null()),
                ("rigidity_error", number_or_null()),
                ("rigid", json!({ "type": "boolean" })),
                ("cone_margin", number_or_null()),
                ("eta", or_null(mat3(""))),
                ("unique", json!({ "type": "boolean" })),
                ("iterations", count()),
                ("solve_time_us", number()),
            ],
            &[],
        ),
    );
    add(
        "InverseRequest",
        object(
            &[
                ("pose", r("EulerPose")),
                ("params", vec3("free parameters (x1^, y1^, y2^)")),
            ],
            &[],
        ),
    );
    add(
        "InverseOutput",
        object(
            &[
                ("pose", r("EulerPose")),
                ("robots", or_null(mat3("W (m)"))),
                ("attachments", or_null(mat3("W (m)"))),
                ("tensions", or_null(vec3("N"))),
                ("residual", number_or_null()),
                ("cone_margin", number_or_null()),
                ("eta", or_null(mat3(""))),
                ("feasible", json!({ "type": "boolean" })),
                ("violations", array(string())),
                ("violation_kinds", array(r("ViolationKind"))),
            ],
            &[],
        ),
    );
    s
}

/// The schemas of a mission's control steps: in telemetry frames and in recorded tracks.
fn track_schemas(add: &mut impl FnMut(&str, Value)) {
    add(
        "FrameAttachments",
        object(
            &[
                ("measured", or_null(mat3("W (m)"))),
                ("desired", or_null(mat3("W (m)"))),
            ],
            &[],
        ),
    );
    add(
        "TrackErrors",
        object(
            &[
                (
                    "robot_m",
                    vec3("each robot's cross-track error, from q_i(s*) (m)"),
                ),
                (
                    "robot_along_track_m",
                    vec3("each robot's along-track lag, q_i(s*) behind q_i(s_ref) (m)"),
                ),
                ("payload_com_m", number()),
                ("payload_orientation_deg", number()),
            ],
            &[],
        ),
    );
    let step = [
        ("t_s", number()),
        ("phase", r("MissionPhase")),
        ("progress_s", number()),
        ("reference_s", number_or_null()),
        ("robots_m", mat3("W (m)")),
        ("goals_m", or_null(mat3("W (m)"))),
        ("payload", r("EulerPose")),
        ("desired", or_null(r("EulerPose"))),
        ("tensions_n", or_null(vec3("N"))),
        (
            "eta",
            or_null(mat3(
                "cone coordinates eta_ij of the measured robots' equilibrium, row i: cable i",
            )),
        ),
        ("cone_min", or_null(vec3("min_j eta_ij per cable"))),
        ("cone_margin", number_or_null()),
        ("errors", or_null(r("TrackErrors"))),
    ];
    add("StepSample", object(&step, &[]));
    add(
        "CommandedSetpoint",
        object(
            &[
                ("t_s", number()),
                ("attitude_rad", vec3("roll, pitch, yaw of the body in W")),
                (
                    "thrust",
                    json!({ "type": "number", "description": "normalized, 0..1" }),
                ),
            ],
            &[],
        ),
    );
    add(
        "VehicleSetpoint",
        object(
            &[
                ("commanded", or_null(r("CommandedSetpoint"))),
                ("rate_hz", number()),
            ],
            &[],
        ),
    );
    let mut point = step.to_vec();
    point.extend([
        (
            "attitudes_rad",
            array(or_null(vec3("roll, pitch, yaw in W"))),
        ),
        ("setpoints", array(r("VehicleSetpoint"))),
        ("payload_attachments_m", r("FrameAttachments")),
    ]);
    add("TrackPoint", object(&point, &[]));
    add(
        "MissionTrack",
        object(
            &[
                ("mission_id", string()),
                ("total_samples", count()),
                ("stride", json!({ "type": "integer", "minimum": 1 })),
                ("skipped", count()),
                ("samples", array(r("TrackPoint"))),
            ],
            &[],
        ),
    );
}

fn error_reply(description: &str) -> Value {
    json!({ "description": description,
            "content": { "application/json": { "schema": r("Error") } } })
}

fn operation(route: &Route) -> Value {
    let mut op = Map::new();
    op.insert("operationId".into(), json!(route.operation_id));
    op.insert("tags".into(), json!([route.tag]));
    op.insert("summary".into(), json!(route.summary));
    let access = match route.access {
        Access::Public => "public",
        Access::Read => "read",
        Access::Operate => "operate",
    };
    op.insert("x-skyhook-access".into(), json!(access));
    op.insert(
        "security".into(),
        if route.access.needs_token() {
            json!([{ "bearer": [] }])
        } else {
            json!([])
        },
    );
    let params: Vec<Value> = route
        .params
        .iter()
        .map(|p| {
            json!({
                "name": p.name,
                "in": if p.location == ParamIn::Path { "path" } else { "query" },
                "required": p.location == ParamIn::Path,
                "description": p.description,
                "schema": { "type": p.kind },
            })
        })
        .collect();
    if !params.is_empty() {
        op.insert("parameters".into(), Value::Array(params));
    }
    if let Some(schema) = route.body {
        op.insert(
            "requestBody".into(),
            json!({ "required": true,
                    "content": { "application/json": { "schema": r(schema) } } }),
        );
    }
    let mut replies = Map::new();
    for reply in route.replies {
        let content = match reply.content {
            Content::Empty => None,
            Content::Json(schema) => Some(json!({ "application/json": { "schema": r(schema) } })),
            Content::File => Some(json!({
                "text/html": { "schema": string() },
                "text/javascript": { "schema": string() },
                "text/css": { "schema": string() },
            })),
            Content::Binary => Some(json!({
                "application/octet-stream": { "schema": { "type": "string", "format": "binary" } },
            })),
        };
        let mut v = json!({ "description": reply.description });
        if let Some(c) = content {
            v["content"] = c;
        }
        replies.insert(reply.status.to_string(), v);
    }
    let mut generic = |status: u16, description: &str| {
        replies
            .entry(status.to_string())
            .or_insert_with(|| error_reply(description));
    };
    if route.body.is_some() {
        generic(400, "The body is not well-formed JSON");
        generic(413, "The body is larger than api.max_body_bytes");
        generic(415, "The body is not declared as application/json");
        generic(
            422,
            "A value has the wrong type, is unknown, missing or out of range (field names it)",
        );
    }
    if route.params.iter().any(|p| p.location == ParamIn::Query) {
        generic(422, "A query parameter is unknown or out of range");
    }
    if route.access.needs_token() {
        generic(
            401,
            "Token missing or wrong, or none configured (WWW-Authenticate: Bearer)",
        );
    }
    if route.params.iter().any(|p| p.location == ParamIn::Path) {
        generic(400, "A path parameter is not valid percent-encoded UTF-8");
        generic(404, "No object with that id");
    }
    generic(
        500,
        "A fault on the server; the message has the incident number",
    );
    op.insert("responses".into(), Value::Object(replies));
    Value::Object(op)
}

/// The OpenAPI document of every route in [`table`].
pub fn document() -> Value {
    let mut paths = Map::new();
    for route in table() {
        let entry = paths
            .entry(route.openapi_path())
            .or_insert_with(|| Value::Object(Map::new()));
        entry[route.method.as_str().to_ascii_lowercase()] = operation(&route);
    }
    json!({
        "openapi": OPENAPI_VERSION,
        "info": {
            "title": "skyhook operator API",
            "version": env!("CARGO_PKG_VERSION"),
            "description": format!(
                "Ground station for quadrotor teams carrying a payload on cables (Fink et al., \
                 ISRR 2009). JSON in SI units, radians, world frame with z up. Errors are \
                 {{\"error\": {{\"code\", \"message\", \"field\"}}}}. Lists take ?limit=1..{MAX_PAGE} \
                 and ?offset=. The telemetry websocket takes the token in the Authorization \
                 header or, from browsers, as the subprotocol `{WS_BEARER_PREFIX}<base64url \
                 token>` offered next to `{WS_PROTOCOL}`."
            ),
        },
        "paths": paths,
        "components": {
            "schemas": schemas(),
            "securitySchemes": {
                "bearer": {
                    "type": "http",
                    "scheme": "bearer",
                    "description": "api.token or the variable named by api.token_env; routes \
                                    marked x-skyhook-access: read are open to loopback clients \
                                    when api.open_reads_on_loopback is set",
                }
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_are_read_from_the_code() {
        assert_eq!(
            variant_names::<Metric>("\"\\u0000\""),
            ["distance", "frequency"]
        );
        let phases = variant_names::<MissionPhase>("\"\\u0000\"");
        assert_eq!(phases.first().map(String::as_str), Some("pending"));
        assert!(phases.iter().any(|p| p == "entering_offboard"));
        assert!(phases.iter().any(|p| p == "interrupted"));
        let kinds: Vec<&str> = ViolationKind::ALL.iter().map(|k| k.name()).collect();
        assert_eq!(variant_names::<ViolationKind>("\"\\u0000\""), kinds);
        let modes = variant_names::<Px4Mode>(r#"{"mode": "\u0000"}"#);
        assert!(modes.iter().any(|m| m == "offboard") && modes.iter().any(|m| m == "other"));
        // Every name parses back.
        for p in phases {
            serde_json::from_value::<MissionPhase>(Value::String(p)).unwrap();
        }
    }
}
