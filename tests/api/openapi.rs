//! The OpenAPI document against the real router: every documented operation is mounted, every
//! documented path refuses the methods it does not document, undocumented paths are 404, every
//! schema compiles and every `$ref` resolves, and request schemas agree with what the server
//! accepts. (Every answer of every router test is also validated against the document.)

use crate::support::*;
use axum::body::Body;
use axum::http::{Method, Request, header};
use serde_json::{Value, json};

fn operations() -> Vec<(String, Method, Value)> {
    let mut out = Vec::new();
    for (path, item) in document()["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let m = Method::from_bytes(method.to_ascii_uppercase().as_bytes()).unwrap();
            out.push((path.clone(), m, op.clone()));
        }
    }
    out
}

fn concrete(path: &str) -> String {
    path.replace("{id}", "x_unknown")
        .replace("{name}", "circle")
        .replace("{path}", "js/app.js")
}

#[tokio::test]
async fn every_documented_operation_is_routed() {
    let app = app();
    let ops = operations();
    assert!(ops.len() >= 21, "{}", ops.len());
    for (path, method, op) in ops {
        let uri = concrete(&path);
        let mut b = request(method.clone(), &uri);
        let body = if op.get("requestBody").is_some() {
            b = b.header(header::CONTENT_TYPE, "application/json");
            Body::from("{}")
        } else {
            Body::empty()
        };
        let a = send(&app.router, b.body(body).unwrap()).await;
        let fallback = a.status.as_u16() == 405
            || (a.status.as_u16() == 404
                && a.json["error"]["message"]
                    .as_str()
                    .is_some_and(|m| m.starts_with("no route")));
        assert!(
            !fallback,
            "{method} {path} is documented but not routed: {}",
            a.text
        );
        // The access class in the document is the one enforced.
        let access = op["x-skyhook-access"].as_str().unwrap();
        let anon = Request::builder()
            .method(method.clone())
            .uri(&uri)
            .body(Body::empty())
            .unwrap();
        let a = send(&app.router, anon).await;
        assert_eq!(
            a.status.as_u16() == 401,
            access != "public",
            "{method} {path} ({access}): {}",
            a.status
        );
        assert_eq!(
            op["security"].as_array().unwrap().is_empty(),
            access == "public"
        );
    }
}

#[tokio::test]
async fn undocumented_methods_and_paths_are_not_routed() {
    let app = app();
    let all = [
        Method::GET,
        Method::POST,
        Method::PUT,
        Method::PATCH,
        Method::DELETE,
    ];
    for (path, item) in document()["paths"].as_object().unwrap() {
        for m in &all {
            if item.get(m.as_str().to_ascii_lowercase()).is_some() {
                continue;
            }
            let req = request(m.clone(), &concrete(path))
                .body(Body::empty())
                .unwrap();
            send(&app.router, req)
                .await
                .expect_error(405, "method_not_allowed", None);
        }
    }
    for uri in [
        "/api",
        "/api/v1",
        "/api/v1/",
        "/api/v2/health",
        "/api/v1/plans/x/y",
        "/api/v1/missions/x/resume",
        "/index.html",
        "/static",
    ] {
        get(&app.router, uri)
            .await
            .expect_error(404, "not_found", None);
    }
}

fn refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            if let Some(Value::String(r)) = m.get("$ref") {
                out.push(r.clone());
            }
            m.values().for_each(|x| refs(x, out));
        }
        Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
        _ => {}
    }
}

#[test]
fn schemas_compile_and_refs_resolve() {
    let doc = document();
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    for (name, schema) in schemas {
        validate(schema, &Value::Null)
            .map(|_| ())
            .or_else(|e| {
                if e.starts_with("bad schema") {
                    Err(e)
                } else {
                    Ok(())
                }
            })
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    let mut all = Vec::new();
    refs(doc, &mut all);
    assert!(!all.is_empty());
    for r in all {
        let name = r.strip_prefix("#/components/schemas/").unwrap();
        assert!(schemas.contains_key(name), "{r}");
    }
    // Every operation documents a success and a 500, and token-guarded ones a 401.
    for (path, method, op) in operations() {
        let responses = op["responses"].as_object().unwrap();
        assert!(
            responses.keys().any(|s| s.starts_with('2') || s == "101"),
            "{method} {path}"
        );
        assert!(responses.contains_key("500"), "{method} {path}");
        if op["x-skyhook-access"] != "public" {
            assert!(responses.contains_key("401"), "{method} {path}");
        }
    }
}

#[tokio::test]
async fn request_schemas_agree_with_the_server() {
    let app = app();
    let schema = |name: &str| json!({ "$ref": format!("#/components/schemas/{name}") });
    let upload = example_upload("rotate120");
    validate(&schema("TrajectoryUpload"), &upload).unwrap();
    let a = post(&app.router, "/api/v1/trajectories", &upload)
        .await
        .expect(201);
    let plan =
        json!({"trajectory_id": a.json["id"], "metric": "frequency", "samples": 200, "seed": 3});
    validate(&schema("PlanRequest"), &plan).unwrap();
    post(&app.router, "/api/v1/plans", &plan).await.expect(202);
    // What the server refuses for its shape, the schema refuses too.
    for (name, bad) in [
        ("TrajectoryUpload", json!({"waypoints": [], "colour": 1})),
        (
            "PlanRequest",
            json!({"trajectory_id": "t", "metric": "speed"}),
        ),
        (
            "PlanRequest",
            json!({"trajectory_id": "t", "metric": "distance", "samples": 0}),
        ),
        ("MissionRequest", json!({})),
        ("DirectRequest", json!({"robots": [[0.0, 0.0, 1.0]]})),
        (
            "InverseRequest",
            json!({"pose": {"position": [0, 0, 1], "roll": 0, "pitch": 0, "yaw": 0}}),
        ),
    ] {
        assert!(validate(&schema(name), &bad).is_err(), "{name}: {bad}");
    }
}

/// The query parameter `name` of `GET path` in the document.
fn query_param(path: &str, name: &str) -> Value {
    document()["paths"][path]["get"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .cloned()
        .unwrap_or_else(|| panic!("{path}: no parameter {name}"))
}

#[tokio::test]
async fn the_documents_bounds_are_the_servers() {
    let app = app();
    let schema = |name: &str| json!({ "$ref": format!("#/components/schemas/{name}") });
    // Query parameters: the values the document refuses, the server refuses, and the
    // boundary values both accept.
    let limit = query_param("/api/v1/trajectories", "limit");
    let max_page = limit["schema"]["maximum"].as_u64().unwrap();
    for (value, ok) in [
        (0, false),
        (1, true),
        (max_page, true),
        (max_page + 1, false),
    ] {
        assert_eq!(
            validate(&limit["schema"], &json!(value)).is_ok(),
            ok,
            "{value}"
        );
        let a = get(&app.router, &format!("/api/v1/trajectories?limit={value}")).await;
        assert_eq!(a.status.is_success(), ok, "limit={value}: {}", a.text);
    }
    // The telemetry rate's bound comes from the loaded configuration.
    let hz = query_param("/api/v1/telemetry", "hz");
    let max_hz = app.state.config().api.telemetry_hz;
    assert_eq!(hz["schema"]["maximum"], max_hz);
    for value in [0.0, -1.0, max_hz * 1.5] {
        assert!(validate(&hz["schema"], &json!(value)).is_err(), "{value}");
        get(&app.router, &format!("/api/v1/telemetry?hz={value}"))
            .await
            .expect_error(422, "invalid", Some("hz"));
    }
    assert!(validate(&hz["schema"], &json!(max_hz)).is_ok());
    // Bodies: out-of-range values the schema refuses are 422 naming the field.
    let mut one_waypoint = example_upload("line");
    one_waypoint["waypoints"] = json!([one_waypoint["waypoints"][0].clone()]);
    let mut long_name = example_upload("line");
    long_name["name"] = json!("n".repeat(201));
    let mut negative_time = example_upload("line");
    negative_time["waypoints"][0]["time_s"] = json!(-1.0);
    for (body, field) in [
        (one_waypoint, "waypoints"),
        (long_name, "name"),
        (negative_time, "waypoints[0].time_s"),
    ] {
        assert!(
            validate(&schema("TrajectoryUpload"), &body).is_err(),
            "{body}"
        );
        post(&app.router, "/api/v1/trajectories", &body)
            .await
            .expect_error(422, "invalid", Some(field));
    }
    let id = post(&app.router, "/api/v1/trajectories", &example_upload("line"))
        .await
        .expect(201)
        .json["id"]
        .clone();
    let max_samples =
        document()["components"]["schemas"]["PlanRequest"]["properties"]["samples"]["maximum"]
            .as_u64()
            .unwrap();
    for samples in [0, max_samples + 1] {
        let body = json!({"trajectory_id": id, "metric": "distance", "samples": samples});
        assert!(validate(&schema("PlanRequest"), &body).is_err(), "{body}");
        post(&app.router, "/api/v1/plans", &body)
            .await
            .expect_error(422, "invalid", Some("samples"));
    }
    let far = json!({"robots": [[2e6, 0.0, 1.0], [1.0, 0.0, 1.0], [0.5, 0.8, 1.0]]});
    assert!(validate(&schema("DirectRequest"), &far).is_err());
    post(&app.router, "/api/v1/solve/direct", &far)
        .await
        .expect_error(422, "invalid", Some("robots[0][0]"));
}

/// The bounds of the link and connection settings in the `Config` schema are the ones
/// `Config::validate` enforces: a value the schema refuses fails validation naming the field,
/// and the boundary values both accept.
#[test]
fn the_config_schemas_bounds_are_its_validations() {
    let schema = json!({ "$ref": "#/components/schemas/Config" });
    let day = 86_400.0;
    let timeouts = ["header_timeout_s", "idle_timeout_s", "body_timeout_s"];
    let mut cases: Vec<(&str, &str, Value, bool)> = vec![
        ("network", "setpoint_repeats", json!(0), true),
        ("network", "setpoint_repeats", json!(3), true),
        ("network", "setpoint_repeats", json!(4), false),
        ("api", "max_connections", json!(1), true),
        ("api", "max_connections", json!(1_000_000), true),
        ("api", "max_connections", json!(0), false),
        ("api", "max_connections", json!(1_000_001), false),
        ("api", "max_queued_plans", json!(1), true),
        ("api", "max_queued_plans", json!(1000), true),
        ("api", "max_queued_plans", json!(0), false),
        ("api", "max_queued_plans", json!(1001), false),
    ];
    for field in timeouts {
        cases.extend([
            ("api", field, json!(0.001), true),
            ("api", field, json!(day), true),
            ("api", field, json!(0.0), false),
            ("api", field, json!(-1.0), false),
            ("api", field, json!(day * 1.01), false),
        ]);
    }
    for (section, field, value, ok) in cases {
        let mut config = serde_json::to_value(skyhook::config::Config::default()).unwrap();
        config[section][field] = value.clone();
        let path = format!("{section}.{field}");
        assert_eq!(
            validate(&schema, &config).is_ok(),
            ok,
            "schema, {path} = {value}"
        );
        let parsed: skyhook::config::Config = serde_json::from_value(config).unwrap();
        match parsed.validate() {
            Ok(()) => assert!(ok, "validate accepts {path} = {value}"),
            Err(e) => {
                assert!(!ok, "validate refuses {path} = {value}: {e}");
                assert_eq!(e.field(), Some(path.as_str()), "{e}");
            }
        }
    }
}

/// The trajectory's bounds (workspace and tilt from the loaded config, yaw, time, speed), the
/// name's pattern, whole numbers written as floats and the terminate confirmation: what the
/// document refuses the server refuses naming the field, what it allows the server takes (or,
/// for a pose whose attachment points leave the room, answers `infeasible`).
#[tokio::test]
async fn every_bound_the_server_enforces_is_in_the_document() {
    let app = app();
    let schema = |name: &str| json!({ "$ref": format!("#/components/schemas/{name}") });
    let config = app.state.config().clone();
    let upload = |edit: &dyn Fn(&mut Value)| {
        let mut body = example_upload("line");
        edit(&mut body);
        body
    };
    let tilt = config.limits.max_tilt_rad;
    let ws = config.workspace.clone();
    let max_speed = config.control.max_speed_m_s;
    let refused: Vec<(Value, &str)> = vec![
        (upload(&|b| b["name"] = json!("bell\u{7}")), "name"),
        (upload(&|b| b["name"] = json!("c1\u{9b}")), "name"),
        (
            upload(&|b| b["waypoints"][0]["pose"]["roll"] = json!(tilt + 0.01)),
            "waypoints[0].pose.roll",
        ),
        (
            upload(&|b| b["waypoints"][1]["pose"]["yaw"] = json!(13.0)),
            "waypoints[1].pose.yaw",
        ),
        (
            upload(&|b| b["waypoints"][2]["pose"]["position"][1] = json!(ws.max_m[1] + 0.1)),
            "waypoints[2].pose.position",
        ),
        (
            upload(&|b| b["waypoints"][1]["speed_m_s"] = json!(max_speed + 0.01)),
            "waypoints[1].speed_m_s",
        ),
        (
            upload(&|b| b["waypoints"][1]["speed_m_s"] = json!(1e-4)),
            "waypoints[1].speed_m_s",
        ),
        (
            upload(&|b| b["waypoints"][1]["time_s"] = json!(1e5)),
            "waypoints[1].time_s",
        ),
        (
            upload(&|b| {
                b["waypoints"][1]["time_s"] = json!(2.0);
                b["waypoints"][1]["speed_m_s"] = json!(0.1);
            }),
            "waypoints[1].speed_m_s",
        ),
    ];
    for (body, field) in refused {
        assert!(
            validate(&schema("TrajectoryUpload"), &body).is_err(),
            "{field}: {body}"
        );
        post(&app.router, "/api/v1/trajectories", &body)
            .await
            .expect_error(422, "invalid", Some(field));
    }
    let accepted = [
        upload(&|b| b["name"] = json!("Ünïcødé ✓ line")),
        upload(&|b| b["waypoints"][0]["pose"]["roll"] = json!(tilt)),
        upload(&|b| b["waypoints"][1]["pose"]["yaw"] = json!(12.5)),
        upload(&|b| b["waypoints"][1]["speed_m_s"] = json!(max_speed)),
        upload(&|b| b["waypoints"][1]["time_s"] = json!(86_400.0)),
    ];
    for body in accepted {
        validate(&schema("TrajectoryUpload"), &body).unwrap();
        post(&app.router, "/api/v1/trajectories", &body)
            .await
            .expect(201);
    }
    // Within every stated bound, but the plate reaches out of the room: an answer, not a
    // refusal of the values.
    let edge = upload(&|b| b["waypoints"][0]["pose"]["position"][0] = json!(ws.max_m[0] - 0.05));
    validate(&schema("TrajectoryUpload"), &edge).unwrap();
    post(&app.router, "/api/v1/trajectories", &edge)
        .await
        .expect_error(422, "infeasible", Some("waypoints[0].pose"));

    // Whole numbers: 10.0 is the integer 10 (JSON Schema counts it so), 10.5 is not.
    let limit = query_param("/api/v1/trajectories", "limit");
    assert!(validate(&limit["schema"], &json!(10.0)).is_ok());
    get(&app.router, "/api/v1/trajectories?limit=10.0")
        .await
        .expect(200);
    assert!(validate(&limit["schema"], &json!(10.5)).is_err());
    get(&app.router, "/api/v1/trajectories?limit=10.5")
        .await
        .expect_error(422, "invalid", Some("limit"));
    let offset = query_param("/api/v1/trajectories", "offset");
    for (value, ok) in [
        (u64::from(u32::MAX), true),
        (u64::from(u32::MAX) + 1, false),
    ] {
        assert_eq!(validate(&offset["schema"], &json!(value)).is_ok(), ok);
        let a = get(&app.router, &format!("/api/v1/trajectories?offset={value}")).await;
        assert_eq!(a.status.is_success(), ok, "offset={value}: {}", a.text);
    }

    // The inverse problem's pose: every number within the solver's input range.
    let far = json!({"pose": {"position": [0.0, 0.0, 1.0], "roll": 0.0, "pitch": 0.0, "yaw": 2e6},
                     "params": [0.0, 0.0, 0.0]});
    assert!(validate(&schema("InverseRequest"), &far).is_err());
    post(&app.router, "/api/v1/solve/inverse", &far)
        .await
        .expect_error(422, "invalid", Some("pose.yaw"));
    // A plan's whole numbers may be written as floats; a fraction is refused by both.
    let id = post(&app.router, "/api/v1/trajectories", &example_upload("line"))
        .await
        .expect(201)
        .json["id"]
        .clone();
    // (JSON Schema counts 200.0 an integer; the `jsonschema` crate does for `"type": "integer"`
    // but not for `["integer", "null"]`, so the document is judged on the integers here.)
    let plan = json!({"trajectory_id": id, "metric": "distance", "samples": 200, "seed": 7});
    validate(&schema("PlanRequest"), &plan).unwrap();
    let plan = json!({"trajectory_id": id, "metric": "distance", "samples": 200.0, "seed": 7.0});
    post(&app.router, "/api/v1/plans", &plan).await.expect(202);
    let half = json!({"trajectory_id": id, "metric": "distance", "seed": 7.5});
    assert!(validate(&schema("PlanRequest"), &half).is_err());
    post(&app.router, "/api/v1/plans", &half)
        .await
        .expect_error(422, "invalid", Some("seed"));
    // Two admissible waypoints whose shortest arc tilts the payload beyond the limit on the
    // way: the upload is taken, the plan answers that no payload can follow the path.
    let tilted = json!({"waypoints": [
        {"pose": {"position": [0.45, 0.0, 1.0], "roll": -0.5, "pitch": 0.5, "yaw": 0.0}},
        {"pose": {"position": [0.45, 0.0, 1.0], "roll": 0.5, "pitch": 0.5, "yaw": 3.0}},
    ]});
    validate(&schema("TrajectoryUpload"), &tilted).unwrap();
    let id = post(&app.router, "/api/v1/trajectories", &tilted)
        .await
        .expect(201)
        .json["id"]
        .clone();
    let a = post(
        &app.router,
        "/api/v1/plans",
        &json!({"trajectory_id": id, "metric": "distance"}),
    )
    .await
    .expect(422);
    assert_eq!(a.code(), "infeasible", "{}", a.text);
    assert!(
        a.field()
            .is_some_and(|f| f.starts_with("waypoints[1].pose.")),
        "{}",
        a.text
    );
    // The emergency stop's confirmation is part of the contract.
    assert!(validate(&schema("TerminateRequest"), &json!({"confirm": false})).is_err());
    validate(&schema("TerminateRequest"), &json!({"confirm": true})).unwrap();
}
