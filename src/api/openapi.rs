//! The OpenAPI 3.1 document of the server, built at startup from the loaded configuration:
//! the operations from the route table ([`super::routes::table`]) that the router is built from,
//! and the JSON Schemas of the bodies generated from the Rust types the handlers take and answer.
//!
//! # Why `schemars`
//!
//! The schemas are derived with `schemars` 1.x rather than `utoipa` 5.x:
//! - it reads serde's own attributes (`rename_all`, `tag`, `flatten`, `default`,
//!   `skip_serializing_if`, `deny_unknown_fields`, `into`/`from`), so the schema follows what
//!   serde reads and writes instead of a second set of annotations that can drift from it;
//! - it generates either the deserialize or the serialize contract of a type: request bodies are
//!   described as serde reads them (a `default` field is optional), answers as serde writes them
//!   (an `Option` is always present, maybe `null`);
//! - it targets JSON Schema 2020-12, the dialect of OpenAPI 3.1, with the definitions placed at
//!   `#/components/schemas`, and validation attributes (`range`, `length`, `extend`) for the
//!   bounds the server enforces;
//! - utoipa's `ToSchema` gives a type one schema for both directions, so it cannot tell a
//!   request's optional `default` field from an answer's always-present one; and its strength,
//!   operations declared by a macro on each handler, would duplicate the route table, which
//!   stays ours (the router is built from it, and it carries the access class).
//!
//! # Closed objects
//!
//! Request types `deny_unknown_fields`, which `schemars` writes as `additionalProperties: false`.
//! Answers are generated in the serialize contract, where serde writes exactly the declared
//! fields, so every object value there is closed too (`unevaluatedProperties: false`, see
//! `close_answers`): the tests that validate every answer against this document notice any
//! field the document does not describe.
//!
//! # Bounds
//!
//! Static bounds are validation attributes on the types (`#[schemars(range(min = 1, max =
//! MAX_SAMPLES))]`). A bound that comes from the loaded configuration is marked on the field
//! with [`MINIMUM_FROM_CONFIG`] / [`MAXIMUM_FROM_CONFIG`] naming the configuration field
//! (`#[schemars(extend("x-maximum-from-config" = "api.telemetry_hz"))]`), and
//! [`document`] resolves each mark into `minimum` / `maximum` from the `&Config` it is given.

use super::auth::{WS_BEARER_PREFIX, WS_PROTOCOL};
use super::routes::{Content, ERROR, MAX_PAGE, Route, SchemaFn, table};
use crate::config::Config;
use schemars::generate::{Contract, SchemaSettings};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde_json::map::Entry;
use serde_json::{Map, Value, json};
use std::borrow::Cow;

/// The OpenAPI version written.
pub const OPENAPI_VERSION: &str = "3.1.0";

/// Where the component schemas are, as a JSON pointer (and so the prefix of every `$ref`).
pub const COMPONENTS_PATH: &str = "/components/schemas/";

/// Schema keyword naming the configuration field (dotted, e.g. `limits.max_tilt_rad`; a leading
/// `-` negates it) whose loaded value [`document`] writes as the schema's `minimum`.
pub const MINIMUM_FROM_CONFIG: &str = "x-minimum-from-config";

/// Schema keyword naming the configuration field whose loaded value [`document`] writes as the
/// schema's `maximum` (see [`MINIMUM_FROM_CONFIG`]).
pub const MAXIMUM_FROM_CONFIG: &str = "x-maximum-from-config";

/// Why the document could not be built: a mistake in the types or the route table, which the
/// tests of this module and of `tests/api/` find before a server does.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OpenApiError {
    /// Two different schemas under one component name (a type whose deserialize and serialize
    /// contracts differ, used both in a request and in an answer, or two types of one name).
    #[error("two different schemas are named `{name}` (rename one with #[schemars(rename)])")]
    NameConflict {
        /// The component name.
        name: String,
    },
    /// A route's query type does not describe an object with properties.
    #[error("the query of {route} is not an object with properties (build it with routes::inline)")]
    QueryNotObject {
        /// `METHOD path` of the route.
        route: String,
    },
    /// The configuration does not serialize to JSON.
    #[error("the configuration does not serialize: {0}")]
    Config(String),
    /// A bound names a configuration field that does not exist or is not a number.
    #[error("`{keyword}: {field}`: the configuration has no number `{field}`")]
    ConfigBound {
        /// [`MINIMUM_FROM_CONFIG`] or [`MAXIMUM_FROM_CONFIG`].
        keyword: &'static str,
        /// The field as the mark names it.
        field: String,
    },
}

/// The answer of `GET /api/v1/openapi.json`: an OpenAPI 3.1 document. Its own schema is
/// OpenAPI's meta-schema, which is not repeated here.
#[derive(Debug, Clone, Copy)]
pub struct OpenApiDocument;

impl JsonSchema for OpenApiDocument {
    fn schema_name() -> Cow<'static, str> {
        "OpenApiDocument".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "type": "object",
            "description": "An OpenAPI 3.1 document (https://spec.openapis.org/oas/v3.1.0)",
            "required": ["openapi", "info", "paths", "components"],
        })
    }
}

/// Closes the objects of the answers' component schemas, generated in the serialize contract,
/// where serde writes exactly the declared fields. First every `$ref` that sits beside
/// properties of its own (how `schemars` writes a tagged enum's newtype variant: the tag beside
/// the wrapped type) is inlined as an `allOf`, so that the referenced component, closed on its
/// own, is not combined into a larger object. Then every schema that stands for a value of its
/// own (a component, a property, an item, a map's value) and names properties, itself or through
/// the `allOf` / `oneOf` / `anyOf` it combines, gets `unevaluatedProperties: false`, unless it
/// already says what other properties may be (a map, or a type that denies unknown fields).
/// Unlike `additionalProperties`, `unevaluatedProperties` sees the properties the combined
/// subschemas name (a variant and the enum inside it, a flattened field, the `text` beside a
/// typed outcome), so those stay open and the whole value is closed once.
fn close_answers(components: &mut Map<String, Value>) {
    let raw = components.clone();
    for schema in components.values_mut().filter_map(Value::as_object_mut) {
        inline_combined_refs(schema, &raw);
        close_value(schema);
    }
}

/// Replaces, below `schema`, each `$ref` beside `properties` by an `allOf` of the (likewise
/// inlined) component it names from `components`.
fn inline_combined_refs(schema: &mut Map<String, Value>, components: &Map<String, Value>) {
    if schema.contains_key("properties")
        && let Some(Value::String(reference)) = schema.get("$ref")
        && let Some(Value::Object(target)) = reference
            .strip_prefix("#")
            .and_then(|p| p.strip_prefix(COMPONENTS_PATH))
            .and_then(|name| components.get(name))
    {
        let target = Value::Object(target.clone());
        schema.remove("$ref");
        match schema.entry("allOf") {
            Entry::Occupied(mut all) => {
                if let Some(all) = all.get_mut().as_array_mut() {
                    all.push(target);
                }
            }
            Entry::Vacant(v) => {
                v.insert(Value::Array(vec![target]));
            }
        }
    }
    for value in schema.values_mut() {
        match value {
            Value::Object(sub) => inline_combined_refs(sub, components),
            Value::Array(subs) => subs
                .iter_mut()
                .filter_map(Value::as_object_mut)
                .for_each(|sub| inline_combined_refs(sub, components)),
            _ => {}
        }
    }
}

/// The in-place combinators: their subschemas describe the same value as their parent.
const COMBINATORS: [&str; 3] = ["allOf", "oneOf", "anyOf"];

/// True when `schema` names properties, itself or through its combinators.
fn names_properties(schema: &Map<String, Value>) -> bool {
    schema.contains_key("properties")
        || COMBINATORS.iter().any(|k| {
            schema
                .get(*k)
                .and_then(Value::as_array)
                .is_some_and(|subs| {
                    subs.iter()
                        .filter_map(Value::as_object)
                        .any(names_properties)
                })
        })
}

/// Closes the value `schema` describes (see [`close_answers`]) and the values inside it.
fn close_value(schema: &mut Map<String, Value>) {
    let open = !schema.contains_key("additionalProperties")
        && !schema.contains_key("unevaluatedProperties");
    if open && names_properties(schema) {
        schema.insert("unevaluatedProperties".into(), Value::Bool(false));
    }
    close_inner_values(schema);
}

/// Closes the values inside `schema`: its properties, items and map values, also those of its
/// combined subschemas (which themselves stay open).
fn close_inner_values(schema: &mut Map<String, Value>) {
    for (key, value) in schema.iter_mut() {
        match (key.as_str(), value) {
            ("properties" | "patternProperties", Value::Object(props)) => props
                .values_mut()
                .filter_map(Value::as_object_mut)
                .for_each(close_value),
            ("items" | "additionalProperties", Value::Object(sub)) => close_value(sub),
            ("prefixItems", Value::Array(subs)) => subs
                .iter_mut()
                .filter_map(Value::as_object_mut)
                .for_each(close_value),
            (k, Value::Array(subs)) if COMBINATORS.contains(&k) => subs
                .iter_mut()
                .filter_map(Value::as_object_mut)
                .for_each(close_inner_values),
            _ => {}
        }
    }
}

/// The generator settings of one contract: JSON Schema 2020-12 with the definitions at
/// [`COMPONENTS_PATH`].
fn settings(contract: Contract) -> SchemaSettings {
    SchemaSettings::draft2020_12().with(|s| {
        s.definitions_path = COMPONENTS_PATH.into();
        s.meta_schema = None;
        s.contract = contract;
    })
}

/// The two schema generators of a document: request bodies and queries as serde reads them,
/// answers as serde writes them.
struct Generators {
    requests: SchemaGenerator,
    answers: SchemaGenerator,
}

impl Generators {
    fn new() -> Generators {
        Generators {
            requests: settings(Contract::Deserialize).into_generator(),
            answers: settings(Contract::Serialize).into_generator(),
        }
    }

    fn request(&mut self, f: SchemaFn) -> Value {
        f(&mut self.requests).to_value()
    }

    fn answer(&mut self, f: SchemaFn) -> Value {
        let mut schema = f(&mut self.answers).to_value();
        if let Some(map) = schema.as_object_mut() {
            close_value(map);
        }
        schema
    }

    /// The component schemas of both contracts, the answers' closed ([`close_answers`]); a name
    /// may be shared only by equal schemas.
    fn into_components(mut self) -> Result<Map<String, Value>, OpenApiError> {
        let mut answers = self.answers.take_definitions(false);
        close_answers(&mut answers);
        merge_components(answers, self.requests.take_definitions(false))
    }
}

/// `answers` with `requests` added; an equal schema under the same name is kept once.
fn merge_components(
    mut answers: Map<String, Value>,
    requests: Map<String, Value>,
) -> Result<Map<String, Value>, OpenApiError> {
    for (name, schema) in requests {
        match answers.get(&name) {
            Some(existing) if *existing != schema => {
                return Err(OpenApiError::NameConflict { name });
            }
            Some(_) => {}
            None => {
                answers.insert(name, schema);
            }
        }
    }
    Ok(answers)
}

fn json_content(schema: Value) -> Value {
    json!({ "application/json": { "schema": schema } })
}

/// The parameters of `route`: its path segments, then one optional query parameter per property
/// of its query type (described by the property's doc comment).
fn parameters(route: &Route, generators: &mut Generators) -> Result<Vec<Value>, OpenApiError> {
    let mut params: Vec<Value> = route
        .path_params
        .iter()
        .map(|p| {
            json!({ "name": p.name, "in": "path", "required": true,
                    "description": p.description, "schema": p.kind.schema() })
        })
        .collect();
    let Some(query) = route.query else {
        return Ok(params);
    };
    let schema = generators.request(query);
    let not_object = || OpenApiError::QueryNotObject {
        route: format!("{} {}", route.method, route.path),
    };
    let properties = schema
        .get("properties")
        .and_then(Value::as_object)
        .ok_or_else(not_object)?;
    let required = schema.get("required").and_then(Value::as_array);
    for (name, property) in properties {
        let mut property = property.clone();
        let description = query_schema(&mut property);
        params.push(json!({
            "name": name,
            "in": "query",
            "required": required.is_some_and(|r| r.iter().any(|n| n == name)),
            "description": description,
            "schema": property,
        }));
    }
    Ok(params)
}

/// Turns the schema of a query type's property into a parameter's schema and returns its
/// description: a query string has no `null` (an absent parameter is the `Option`'s `None`).
fn query_schema(property: &mut Value) -> Value {
    let Some(p) = property.as_object_mut() else {
        return Value::Null;
    };
    if p.get("default").is_some_and(Value::is_null) {
        p.remove("default");
    }
    if let Some(Value::Array(types)) = p.get_mut("type") {
        types.retain(|t| t != "null");
        if let [only] = types.as_slice() {
            let only = only.clone();
            p.insert("type".into(), only);
        }
    }
    p.remove("description").unwrap_or(Value::Null)
}

/// The answers of `route`: its own, then the generic error answers its shape implies.
fn responses(route: &Route, generators: &mut Generators) -> Map<String, Value> {
    let mut replies = Map::new();
    for reply in route.replies {
        let mut v = json!({ "description": reply.description });
        match reply.content {
            Content::Empty => {}
            Content::Json(f) => v["content"] = json_content(generators.answer(f)),
            Content::File => {
                v["content"] = json!({
                    "text/html": { "schema": { "type": "string" } },
                    "text/javascript": { "schema": { "type": "string" } },
                    "text/css": { "schema": { "type": "string" } },
                });
            }
            Content::Binary => {
                v["content"] = json!({ "application/octet-stream":
                    { "schema": { "type": "string", "format": "binary" } } });
            }
        }
        replies.insert(reply.status.to_string(), v);
    }
    let error = generators.answer(ERROR);
    let mut generic = |status: u16, description: &str| {
        replies.entry(status.to_string()).or_insert_with(
            || json!({ "description": description, "content": json_content(error.clone()) }),
        );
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
    if route.query.is_some() {
        generic(422, "A query parameter is unknown or out of range");
    }
    if route.access.needs_token() {
        generic(
            401,
            "Token missing or wrong, or none configured (WWW-Authenticate: Bearer)",
        );
    }
    if let Some(role) = route.access.role()
        && role != crate::config::Role::Observer
    {
        generic(
            403,
            match role {
                crate::config::Role::Safety => {
                    "The token lacks the safety role (the message names it)"
                }
                _ => "The token lacks the operator role (the message names it)",
            },
        );
    }
    if !route.path_params.is_empty() {
        generic(400, "A path parameter is not valid percent-encoded UTF-8");
        generic(404, "No object with that id");
    }
    generic(
        500,
        "A fault on the server; the message has the incident number",
    );
    replies
}

/// The OpenAPI operation of `route`.
fn operation(route: &Route, generators: &mut Generators) -> Result<Value, OpenApiError> {
    let mut op = Map::new();
    op.insert("operationId".into(), json!(route.operation_id));
    op.insert("tags".into(), json!([route.tag]));
    op.insert("summary".into(), json!(route.summary));
    op.insert("x-skyhook-access".into(), json!(route.access));
    if let Some(role) = route.access.role() {
        op.insert(
            "description".into(),
            json!(format!("Needs a token with the `{}` role.", role.name())),
        );
    }
    let security = if route.access.needs_token() {
        json!([{ "bearer": [] }])
    } else {
        json!([])
    };
    op.insert("security".into(), security);
    let params = parameters(route, generators)?;
    if !params.is_empty() {
        op.insert("parameters".into(), Value::Array(params));
    }
    if let Some(body) = route.body {
        op.insert(
            "requestBody".into(),
            json!({ "required": true, "content": json_content(generators.request(body)) }),
        );
    }
    op.insert(
        "responses".into(),
        Value::Object(responses(route, generators)),
    );
    Ok(Value::Object(op))
}

/// The number at the dotted `field` of the serialized configuration, negated for a leading `-`.
fn config_number(config: &Value, field: &str) -> Option<f64> {
    let (sign, path) = match field.strip_prefix('-') {
        Some(rest) => (-1.0, rest),
        None => (1.0, field),
    };
    // A segment indexes an object by name, an array by position (`workspace.min_m.0`).
    let value = path.split('.').try_fold(config, |v, key| match v {
        Value::Array(items) => items.get(key.parse::<usize>().ok()?),
        _ => v.get(key),
    })?;
    Some(sign * value.as_f64()?)
}

/// Replaces every [`MINIMUM_FROM_CONFIG`] / [`MAXIMUM_FROM_CONFIG`] mark below `value` by the
/// bound it names, read from `config` (the serialized configuration); the mark stays, to say
/// where the bound comes from.
pub fn resolve_config_bounds(value: &mut Value, config: &Value) -> Result<(), OpenApiError> {
    match value {
        Value::Object(map) => {
            for (keyword, bound) in [
                (MINIMUM_FROM_CONFIG, "minimum"),
                (MAXIMUM_FROM_CONFIG, "maximum"),
            ] {
                let Some(mark) = map.get(keyword) else {
                    continue;
                };
                let field = mark.as_str().unwrap_or_default().to_string();
                let number = config_number(config, &field)
                    .ok_or(OpenApiError::ConfigBound { keyword, field })?;
                map.insert(bound.into(), json!(number));
            }
            map.values_mut()
                .try_for_each(|v| resolve_config_bounds(v, config))
        }
        Value::Array(items) => items
            .iter_mut()
            .try_for_each(|v| resolve_config_bounds(v, config)),
        _ => Ok(()),
    }
}

/// The document's `info`.
fn info() -> Value {
    json!({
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
    })
}

/// The OpenAPI document of every route in [`table`], with the bounds that come from `config`.
pub fn document(config: &Config) -> Result<Value, OpenApiError> {
    let mut generators = Generators::new();
    let mut paths = Map::new();
    for route in table() {
        let entry = paths
            .entry(route.openapi_path())
            .or_insert_with(|| Value::Object(Map::new()));
        entry[route.method.as_str().to_ascii_lowercase()] = operation(route, &mut generators)?;
    }
    let mut doc = json!({
        "openapi": OPENAPI_VERSION,
        "info": info(),
        "paths": paths,
        "components": {
            "schemas": generators.into_components()?,
            "securitySchemes": {
                "bearer": {
                    "type": "http",
                    "scheme": "bearer",
                    "description": "A named token of api.tokens / api.tokens_file (its roles: \
                                    observer, operator, safety), or the legacy api.token or the \
                                    variable named by api.token_env (operator and safety). Each \
                                    operation's x-skyhook-access names the role it needs; \
                                    `observer` operations are open to loopback clients when \
                                    api.open_reads_on_loopback is set",
                }
            }
        }
    });
    let config = serde_json::to_value(config).map_err(|e| OpenApiError::Config(e.to_string()))?;
    resolve_config_bounds(&mut doc, &config)?;
    Ok(doc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::error::ErrorCode;
    use crate::gateway::mission::MissionPhase;
    use crate::gateway::registry::LinkState;
    use crate::mechanics::ViolationKind;
    use crate::planning::{MAX_SAMPLES, MIN_WAYPOINTS, Metric};
    use serde::Serialize;

    fn doc() -> Value {
        document(&Config::default()).unwrap()
    }

    /// The values a string enum schema allows (`enum`, or `oneOf` of `const`s).
    fn values(schema: &Value) -> Vec<String> {
        if let Some(e) = schema["enum"].as_array() {
            return e
                .iter()
                .filter_map(|v| v.as_str().map(String::from))
                .collect();
        }
        schema["oneOf"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|v| v["const"].as_str().map(String::from))
            .collect()
    }

    fn names<T: Serialize>(all: impl IntoIterator<Item = T>) -> Vec<String> {
        all.into_iter()
            .map(|v| {
                serde_json::to_value(v)
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect()
    }

    #[test]
    fn enums_are_the_ones_serde_writes() {
        let doc = doc();
        let s = &doc["components"]["schemas"];
        assert_eq!(values(&s["ErrorCode"]), names(ErrorCode::ALL));
        assert_eq!(values(&s["Metric"]), names(Metric::ALL));
        assert_eq!(values(&s["ViolationKind"]), names(ViolationKind::ALL));
        assert_eq!(
            values(&s["LinkState"]),
            names([LinkState::Waiting, LinkState::Connected, LinkState::Lost])
        );
        let phases = values(&s["MissionPhase"]);
        assert_eq!(phases.len(), 21, "{phases:?}");
        for p in phases {
            serde_json::from_value::<MissionPhase>(Value::String(p)).unwrap();
        }
    }

    /// The validator of component `name` of `doc`.
    fn validator(doc: &Value, name: &str) -> jsonschema::Validator {
        let root = json!({ "$ref": format!("#{COMPONENTS_PATH}{name}"),
                           "components": doc["components"].clone() });
        jsonschema::validator_for(&root).unwrap()
    }

    /// The JSON pointers of the objects inside `v` (itself included).
    fn object_paths(v: &Value, at: String, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                out.push(at.clone());
                for (k, x) in m {
                    object_paths(x, format!("{at}/{k}"), out);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    object_paths(x, format!("{at}/{i}"), out);
                }
            }
            _ => {}
        }
    }

    use crate::gateway::mission::MissionStatus;
    use crate::gateway::registry::VehicleState;
    use crate::link::px4::Px4Mode;
    use crate::mechanics::EulerPose;

    /// A mission held by the failsafe, with events that nest tagged enums (a hold reason in a
    /// phase change, a PX4 mode in a command).
    fn failsafe_mission() -> MissionStatus {
        use crate::gateway::commands::{CommandKind, CommandOutcome};
        use crate::gateway::mission::{MissionEvent, MissionMetrics};
        use crate::gateway::outcome::{EventKind, FailsafeReason, HoldReason, VehicleCommand};
        let reason = HoldReason::Failsafe(FailsafeReason::VehicleLost { vehicle: 1 });
        let command = VehicleCommand {
            vehicle: 2,
            command: CommandKind::SetMode(Px4Mode::Offboard),
            outcome: CommandOutcome::Denied { result: 2 },
        };
        let events = [
            EventKind::PhaseChanged {
                from: MissionPhase::Following,
                to: MissionPhase::Failsafe,
                reason: Some(reason.clone()),
            },
            EventKind::Command(command),
            EventKind::EndReached {
                largest_error_m: 0.01,
                timed_out: false,
            },
        ];
        MissionStatus {
            id: "msn_1".into(),
            phase: MissionPhase::Failsafe,
            progress_s: 1.5,
            waypoints: 4,
            metrics: MissionMetrics::default(),
            hold_reason: Some(reason),
            tlog: Some("logs/msn_1.tlog".into()),
            tlog_write_errors: 0,
            events: events
                .into_iter()
                .map(|event| MissionEvent { t_s: 2.0, event })
                .collect(),
        }
    }

    /// A telemetry frame (flattened snapshot) of `vehicle` flying `mission`.
    fn frame(vehicle: &VehicleState, mission: &MissionStatus, pose: EulerPose) -> Value {
        use crate::gateway::mission::{PayloadTelemetry, Telemetry};
        use crate::gateway::track::{CommandedSetpoint, StepSample, TrackErrors, VehicleSetpoint};
        let step = StepSample {
            t_s: 3.0,
            phase: MissionPhase::Following,
            progress_s: 1.5,
            reference_s: Some(1.6),
            robots_m: [[0.0, 0.0, 2.0]; 3],
            goals_m: None,
            payload: pose,
            desired: Some(pose),
            tensions_n: None,
            eta: None,
            cone_min: None,
            cone_margin: Some(0.1),
            errors: Some(TrackErrors::default()),
        };
        let setpoint = VehicleSetpoint {
            commanded: Some(CommandedSetpoint {
                t_s: 3.0,
                attitude_rad: [0.0; 3],
                thrust: 0.5,
            }),
            rate_hz: 20.0,
        };
        let telemetry = Telemetry {
            time_s: 3.0,
            vehicles: vec![vehicle.clone()],
            robots_m: vec![Some([0.0, 0.0, 2.0])],
            robot_goals_m: vec![None],
            robot_references_m: vec![None],
            payload: PayloadTelemetry {
                measured: Some(pose),
                desired: None,
                tensions_n: Some([1.0; 3]),
                cone_margin: Some(0.2),
                equilibrium_cone_margin: None,
            },
            mission: Some(mission.clone()),
            step: Some(step),
            setpoints: vec![setpoint],
            gcs: Vec::new(),
        };
        let payload = crate::mechanics::Payload::from_config(&Config::default().payload);
        let text = crate::api::ws::frame_json(&payload, &telemetry).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    /// The error answer of a pose with feasible samples but none within the step bound.
    fn infeasible_error() -> Value {
        use crate::api::error::{ErrorBody, ErrorEnvelope, InfeasibleDetails};
        let details = InfeasibleDetails {
            waypoint: 3,
            pose: 5,
            trajectory_s: 2.5,
            samples: 300,
            feasible: Some(2),
            max_robot_step_m: Some(0.2),
            dominant: ViolationKind::RobotStep,
            rejected: crate::planning::Rejections::default(),
        };
        let error = ErrorEnvelope {
            error: ErrorBody {
                code: ErrorCode::Infeasible,
                message: "no feasible configuration",
                field: Some("waypoints[3]"),
                details: Some(&details),
            },
        };
        serde_json::to_value(&error).unwrap()
    }

    /// Answers with typed outcomes, tagged enums nested in tagged enums, flattened fields.
    fn answers() -> Vec<(&'static str, Value)> {
        let mission = failsafe_mission();
        let mut vehicle = VehicleState::new(0, 1);
        vehicle.mode = Some(Px4Mode::Other { main: 4, sub: 9 });
        let pose = EulerPose {
            position: [0.4, 0.3, 1.0],
            roll: 0.0,
            pitch: 0.1,
            yaw: 0.0,
        };
        let value = |v: serde_json::Result<Value>| v.unwrap();
        vec![
            ("MissionStatus", value(serde_json::to_value(&mission))),
            ("VehicleState", value(serde_json::to_value(&vehicle))),
            ("TelemetryFrame", frame(&vehicle, &mission, pose)),
            ("Config", value(serde_json::to_value(Config::default()))),
            ("Error", infeasible_error()),
        ]
    }

    #[test]
    fn answers_match_and_every_object_in_them_is_closed() {
        let doc = doc();
        for (name, answer) in answers() {
            let validator = validator(&doc, name);
            let e: Vec<String> = validator
                .iter_errors(&answer)
                .map(|e| format!("{e} at {}", e.instance_path))
                .collect();
            assert!(e.is_empty(), "{name}: {e:?}\n{answer}");
            let mut paths = Vec::new();
            object_paths(&answer, String::new(), &mut paths);
            assert!(paths.len() >= 3, "{name}: {paths:?}");
            for path in paths {
                let mut extended = answer.clone();
                extended.pointer_mut(&path).unwrap()["zz_unknown"] = json!(1);
                assert!(
                    !validator.is_valid(&extended),
                    "{name}: an unknown field at `{path}` passes"
                );
            }
        }
        // Maps name their keys: a rejection count is under a violation kind.
        let rejections = &doc["components"]["schemas"]["Rejections"];
        assert_eq!(
            rejections["propertyNames"]["$ref"],
            "#/components/schemas/ViolationKind"
        );
    }

    fn operation<'a>(doc: &'a Value, path: &str, method: &str) -> &'a Value {
        &doc["paths"][path][method]
    }

    fn query_param<'a>(doc: &'a Value, path: &str, name: &str) -> &'a Value {
        operation(doc, path, "get")["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name)
            .unwrap_or_else(|| panic!("{path}: no parameter {name}"))
    }

    #[test]
    fn static_bounds_are_stated() {
        let doc = doc();
        let s = &doc["components"]["schemas"];
        let samples = &s["PlanRequest"]["properties"]["samples"];
        assert_eq!(samples["minimum"], 1);
        assert_eq!(samples["maximum"], MAX_SAMPLES);
        assert_eq!(
            s["TrajectoryUpload"]["properties"]["waypoints"]["minItems"],
            MIN_WAYPOINTS
        );
        assert_eq!(
            s["Trajectory"]["properties"]["waypoints"]["minItems"],
            MIN_WAYPOINTS
        );
        let limit = query_param(&doc, "/api/v1/plans", "limit");
        assert_eq!(limit["required"], false);
        assert_eq!(limit["schema"]["type"], "integer", "{limit}");
        assert_eq!(limit["schema"]["minimum"], 1);
        assert_eq!(limit["schema"]["maximum"], MAX_PAGE);
        let robot = &s["DirectRequest"]["properties"]["robots"]["items"]["items"];
        assert_eq!(robot["maximum"], crate::solve::MAX_ABS_INPUT, "{robot}");
    }

    #[test]
    fn bounds_come_from_the_loaded_config() {
        let mut config = Config::default();
        config.api.telemetry_hz = 7.5;
        let doc = document(&config).unwrap();
        let hz = query_param(&doc, "/api/v1/telemetry", "hz");
        assert_eq!(hz["schema"]["maximum"], 7.5, "{hz}");
        assert_eq!(hz["schema"]["exclusiveMinimum"], 0.0);
        assert_eq!(hz["schema"][MAXIMUM_FROM_CONFIG], "api.telemetry_hz");
    }

    #[test]
    fn config_bounds_resolve_or_name_the_field() {
        let config = serde_json::to_value(Config::default()).unwrap();
        let mut schema = json!({ "properties": { "roll": {
            "type": "number",
            MINIMUM_FROM_CONFIG: "-limits.max_tilt_rad",
            MAXIMUM_FROM_CONFIG: "limits.max_tilt_rad",
        } } });
        resolve_config_bounds(&mut schema, &config).unwrap();
        let roll = &schema["properties"]["roll"];
        assert_eq!(roll["minimum"], -0.6);
        assert_eq!(roll["maximum"], 0.6);
        for field in ["limits.max_tilt", "api.token_env", "limits"] {
            let mut bad = json!([{ MAXIMUM_FROM_CONFIG: field }]);
            assert_eq!(
                resolve_config_bounds(&mut bad, &config),
                Err(OpenApiError::ConfigBound {
                    keyword: MAXIMUM_FROM_CONFIG,
                    field: field.to_string(),
                })
            );
        }
    }

    #[test]
    fn one_name_holds_one_schema() {
        let a = |required: &[&str]| {
            let mut m = Map::new();
            m.insert(
                "A".into(),
                json!({ "type": "object", "required": required }),
            );
            m
        };
        assert_eq!(merge_components(a(&["x"]), a(&["x"])), Ok(a(&["x"])));
        assert_eq!(
            merge_components(a(&["x"]), a(&[])),
            Err(OpenApiError::NameConflict { name: "A".into() })
        );
        let mut b = a(&[]);
        b.insert("B".into(), json!({ "type": "string" }));
        assert_eq!(merge_components(a(&[]), b.clone()), Ok(b));
    }

    #[test]
    fn a_query_must_be_an_inline_object() {
        use crate::api::auth::Access;
        use crate::api::routes::{PageQuery, inline, schema};
        let route = |query: SchemaFn| Route {
            method: axum::http::Method::GET,
            path: "/x",
            operation_id: "x",
            tag: "x",
            summary: "x",
            access: Access::Public,
            path_params: &[],
            query: Some(query),
            body: None,
            replies: &[],
            handler: || axum::routing::get(|| async {}),
        };
        let mut generators = Generators::new();
        let params = parameters(&route(inline::<PageQuery>), &mut generators).unwrap();
        assert_eq!(params.len(), 2);
        assert_eq!(
            parameters(&route(schema::<PageQuery>), &mut generators),
            Err(OpenApiError::QueryNotObject {
                route: "GET /x".into()
            })
        );
    }

    #[test]
    fn operations_carry_access_and_generic_errors() {
        let doc = doc();
        let create = operation(&doc, "/api/v1/plans", "post");
        assert_eq!(create["x-skyhook-access"], "operator");
        assert_eq!(
            operation(&doc, "/api/v1/team/terminate", "post")["x-skyhook-access"],
            "safety"
        );
        assert_eq!(
            operation(&doc, "/api/v1/telemetry", "get")["x-skyhook-access"],
            "observer"
        );
        assert!(
            create["description"]
                .as_str()
                .unwrap()
                .contains("`operator`")
        );
        assert_eq!(
            create["requestBody"]["content"]["application/json"]["schema"]["$ref"],
            "#/components/schemas/PlanRequest"
        );
        for status in [
            "202", "400", "401", "403", "404", "413", "415", "422", "429", "500",
        ] {
            assert!(create["responses"].get(status).is_some(), "{status}");
        }
        let health = operation(&doc, "/api/v1/health", "get");
        assert_eq!(health["x-skyhook-access"], "public");
        assert!(health["responses"].get("401").is_none());
    }
}
