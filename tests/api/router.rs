//! Router tests with `oneshot`: every endpoint, every error class (401, 404, 405, 409, 413, 415,
//! 400, 422 with the field path, 426, 503), and no input that makes the server answer 500.
//! Every answer is also checked against the OpenAPI document (support::send).

use crate::support::*;
use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Method, Request, header};
use proptest::prelude::*;
use serde_json::{Value, json};
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::outcome::HoldReason;
use std::net::SocketAddr;

async fn upload(app: &TestApp, name: &str) -> String {
    let a = post(&app.router, "/api/v1/trajectories", &example_upload(name))
        .await
        .expect(201);
    a.json["id"].as_str().unwrap().to_string()
}

/// Plans `trajectory_id` (300 samples, seed 1) as a job; its final answer.
async fn make_plan(app: &TestApp, trajectory_id: &str) -> Answer {
    plan_job(
        &app.router,
        &json!({"trajectory_id": trajectory_id, "metric": "distance", "samples": 300, "seed": 1}),
    )
    .await
}

#[tokio::test]
async fn health_openapi_and_dashboard_are_public() {
    let app = app();
    for uri in ["/api/v1/health", "/api/v1/openapi.json", "/"] {
        let req = Request::get(uri).body(Body::empty()).unwrap();
        send(&app.router, req).await.expect(200);
    }
    let h = get(&app.router, "/api/v1/health").await.expect(200);
    assert_eq!(h.json["status"], "ok");
    assert_eq!(h.json["token_configured"], true);
    let doc = get(&app.router, "/api/v1/openapi.json").await.expect(200);
    assert_eq!(doc.json["openapi"], "3.1.0");
    assert_eq!(&doc.json, document());
}

#[tokio::test]
async fn dashboard_files_with_etag_and_csp() {
    let app = app();
    let page = get(&app.router, "/").await.expect(200);
    assert!(
        page.headers[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/html")
    );
    assert!(page.headers.contains_key(header::CONTENT_SECURITY_POLICY));
    assert!(page.text.contains("/static/js/app.js"), "{}", page.text);
    let js = get(&app.router, "/static/js/app.js").await.expect(200);
    assert!(
        js.headers[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .contains("javascript")
    );
    let etag = js.headers[header::ETAG].clone();
    let again = request(Method::GET, "/static/js/app.js")
        .header(header::IF_NONE_MATCH, etag)
        .body(Body::empty())
        .unwrap();
    send(&app.router, again).await.expect(304);
    get(&app.router, "/static/nope.js")
        .await
        .expect_error(404, "not_found", Some("path"));
    // Every file the page links (stylesheets, scripts, icon) is served: a browser asks for each.
    let linked: Vec<&str> = page
        .text
        .split(['"', '\''])
        .filter(|s| s.starts_with("/static/"))
        .collect();
    assert!(linked.len() >= 4, "{linked:?}");
    assert!(linked.contains(&"/static/favicon.svg"), "{linked:?}");
    for path in linked {
        get(&app.router, path).await.expect(200);
    }
    // Every embedded file is served.
    for f in skyhook::api::assets::files() {
        get(&app.router, &format!("/static/{f}")).await.expect(200);
    }
}

#[tokio::test]
async fn config_is_redacted_and_needs_the_token() {
    let app = app();
    let a = get(&app.router, "/api/v1/config").await.expect(200);
    assert_eq!(a.json["api"]["token"], "<redacted>");
    assert!(!a.text.contains(TOKEN));
    assert_eq!(a.json["payload"]["x2p_m"], 1.0);
    let anon = Request::get("/api/v1/config").body(Body::empty()).unwrap();
    let a = send(&app.router, anon)
        .await
        .expect_error(401, "unauthorized", None);
    assert!(
        a.headers[header::WWW_AUTHENTICATE]
            .to_str()
            .unwrap()
            .starts_with("Bearer")
    );
    let wrong = Request::get("/api/v1/config")
        .header(header::AUTHORIZATION, "Bearer wrong-token-wrong-token")
        .body(Body::empty())
        .unwrap();
    send(&app.router, wrong)
        .await
        .expect_error(401, "unauthorized", None);
}

#[tokio::test]
async fn vehicles_come_from_the_gateway_registry() {
    let app = app();
    let a = get(&app.router, "/api/v1/vehicles").await.expect(200);
    let items = a.json["items"].as_array().unwrap();
    assert_eq!(items.len(), 3);
    assert_eq!(items[1]["system_id"], 2);
    assert_eq!(items[1]["link"], "connected");
    assert_eq!(items[1]["mode_name"], "OFFBOARD");
    assert_eq!(items[1]["armed"], true);
    assert!(items[2]["loss_percent"].as_f64().unwrap() > 0.0);
}

#[tokio::test]
async fn examples_list_and_fetch() {
    let app = app();
    let a = get(&app.router, "/api/v1/examples").await.expect(200);
    let names: Vec<&str> = a.json["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["circle", "line", "rotate120"]);
    let c = get(&app.router, "/api/v1/examples/circle")
        .await
        .expect(200);
    assert_eq!(c.json["waypoints"].as_array().unwrap().len(), 33);
    get(&app.router, "/api/v1/examples/square")
        .await
        .expect_error(404, "not_found", Some("name"));
    // An example is a valid upload as it is.
    post(&app.router, "/api/v1/trajectories", &c.json)
        .await
        .expect(201);
}

#[tokio::test]
async fn trajectories_store_list_and_get() {
    let app = app();
    let a = post(
        &app.router,
        "/api/v1/trajectories",
        &example_upload("rotate120"),
    )
    .await
    .expect(201);
    let id = a.json["id"].as_str().unwrap();
    assert!(id.starts_with("trj_"));
    assert_eq!(
        a.headers[header::LOCATION],
        format!("/api/v1/trajectories/{id}")
    );
    let one = get(&app.router, &format!("/api/v1/trajectories/{id}"))
        .await
        .expect(200);
    assert_eq!(one.json, a.json);
    upload(&app, "line").await;
    let list = get(&app.router, "/api/v1/trajectories?limit=1")
        .await
        .expect(200);
    assert_eq!(list.json["items"].as_array().unwrap().len(), 1);
    let all = get(&app.router, "/api/v1/trajectories").await.expect(200);
    assert_eq!(all.json["items"].as_array().unwrap().len(), 2);
    let rest = get(&app.router, "/api/v1/trajectories?offset=1")
        .await
        .expect(200);
    assert_eq!(rest.json["items"][0]["id"], id.to_string());
    get(&app.router, "/api/v1/trajectories/trj_nope")
        .await
        .expect_error(404, "not_found", Some("id"));
}

#[tokio::test]
async fn bad_bodies_get_the_right_status_and_field() {
    let app = app();
    let uri = "/api/v1/trajectories";
    let good = example_upload("line");

    // 415: no or wrong content type.
    for ct in [
        None,
        Some("text/plain"),
        Some("application/x-www-form-urlencoded"),
    ] {
        let mut b = request(Method::POST, uri);
        if let Some(ct) = ct {
            b = b.header(header::CONTENT_TYPE, ct);
        }
        let req = b.body(Body::from(good.to_string())).unwrap();
        send(&app.router, req)
            .await
            .expect_error(415, "unsupported_media_type", None);
    }
    // 400: not JSON, NaN literal, trailing garbage, empty.
    for text in [
        "{\"waypoints\": [",
        "{\"waypoints\": NaN}",
        "{\"waypoints\": []} x",
        "",
    ] {
        let req = request(Method::POST, uri)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(text))
            .unwrap();
        send(&app.router, req)
            .await
            .expect_error(400, "bad_request", None);
    }
    // 413: larger than api.max_body_bytes (64 KiB here), declared or not.
    let big = json!({"name": "x".repeat(100_000), "waypoints": []});
    post(&app.router, uri, &big)
        .await
        .expect_error(413, "payload_too_large", None);
    let stream =
        futures_util::stream::iter((0..100).map(|_| Ok::<_, std::io::Error>(vec![b' '; 1024])));
    let req = request(Method::POST, uri)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from_stream(stream))
        .unwrap();
    send(&app.router, req)
        .await
        .expect_error(413, "payload_too_large", None);

    // 422 with the path of the value.
    let mut cases: Vec<(Value, &str)> = Vec::new();
    let mut v = good.clone();
    v["waypoints"][1]["pose"]["roll"] = json!("steep");
    cases.push((v, "waypoints[1].pose.roll"));
    let mut v = good.clone();
    v["waypoints"][0]["pose"]["wobble"] = json!(1.0);
    cases.push((v, "waypoints[0].pose.wobble"));
    let mut v = good.clone();
    v["colour"] = json!("red");
    cases.push((v, "colour"));
    let mut v = good.clone();
    v["waypoints"][2]["pose"]
        .as_object_mut()
        .unwrap()
        .remove("yaw");
    cases.push((v, "waypoints[2].pose.yaw"));
    let mut v = good.clone();
    v["waypoints"][2]["pose"]["position"] = json!([1.0, 2.0]);
    cases.push((v, "waypoints[2].pose.position"));
    let mut v = good.clone();
    v["waypoints"][4]["pose"]["pitch"] = json!("__HUGE__");
    cases.push((v, "waypoints[4].pose.pitch"));
    // Out of range: beyond limits.max_tilt_rad (0.6), outside the workspace, too few
    // waypoints, times going backwards, a bad name.
    let mut v = good.clone();
    v["waypoints"][3]["pose"]["roll"] = json!(0.9);
    cases.push((v, "waypoints[3].pose.roll"));
    let mut v = good.clone();
    v["waypoints"][5]["pose"]["position"] = json!([9.0, 0.0, 1.0]);
    cases.push((v, "waypoints[5].pose.position"));
    let mut v = good.clone();
    v["waypoints"] = json!([good["waypoints"][0]]);
    cases.push((v, "waypoints"));
    let mut v = good.clone();
    v["waypoints"][0]["time_s"] = json!(2.0);
    v["waypoints"][1]["time_s"] = json!(1.0);
    cases.push((v, "waypoints[1].time_s"));
    let mut v = good.clone();
    v["name"] = json!("a\u{0007}bell");
    cases.push((v, "name"));
    let mut v = good.clone();
    v["name"] = json!(5);
    cases.push((v, "name"));
    for (body, field) in cases {
        // 1e999 is valid JSON but beyond f64: write it into the text.
        let text = body.to_string().replace("\"__HUGE__\"", "1e999");
        let req = request(Method::POST, uri)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(text))
            .unwrap();
        send(&app.router, req)
            .await
            .expect_error(422, "invalid", Some(field));
    }
    // Nothing was stored.
    let list = get(&app.router, uri).await.expect(200);
    assert!(list.json["items"].as_array().unwrap().is_empty());
}

#[tokio::test]
async fn bad_queries_and_paths() {
    let app = app();
    for (q, field) in [
        ("limit=0", "limit"),
        ("limit=1001", "limit"),
        ("limit=ten", "limit"),
        ("offset=-1", "offset"),
        ("colour=red", "colour"),
    ] {
        get(&app.router, &format!("/api/v1/plans?{q}"))
            .await
            .expect_error(422, "invalid", Some(field));
    }
    get(&app.router, "/api/v1/plans/%FF%FE")
        .await
        .expect_error(400, "bad_request", None);
    get(&app.router, "/api/v1/nothing-here")
        .await
        .expect_error(404, "not_found", None);
    send(
        &app.router,
        request(Method::DELETE, "/api/v1/trajectories")
            .body(Body::empty())
            .unwrap(),
    )
    .await
    .expect_error(405, "method_not_allowed", None);
}

#[tokio::test]
async fn plans_are_jobs_polled_to_done_and_listed() {
    let app = app();
    let tid = upload(&app, "rotate120").await;
    let a = make_plan(&app, &tid).await.expect(200);
    let pid = a.json["id"].as_str().unwrap().to_string();
    assert!(pid.starts_with("pln_"));
    assert_eq!(a.json["trajectory_id"], tid);
    assert_eq!(a.json["status"], "done", "{}", a.text);
    assert_eq!(a.json["progress"], 1.0);
    assert_eq!(a.json["error"], Value::Null);
    assert_eq!(
        (a.json["samples"].clone(), a.json["seed"].clone()),
        (json!(300), json!(1))
    );
    let plan = &a.json["plan"];
    // Two waypoints 120 deg apart, densified into 21 turns of at most 0.1 rad.
    assert_eq!(plan["trajectory_waypoints"], 2);
    assert_eq!(plan["waypoints"].as_array().unwrap().len(), 22);
    assert_eq!(plan["samples_per_waypoint"], 300);
    assert!(plan["totals"]["min_cone_margin"].as_f64().unwrap() >= 0.05);
    // The same plan as the planner makes directly (the job's turns change nothing).
    let direct = skyhook::planning::plan(
        &test_config(),
        &skyhook::planning::Trajectory::example("rotate120").unwrap(),
        &skyhook::planning::PlanOptions {
            metric: skyhook::planning::Metric::Distance,
            samples: 300,
            seed: 1,
        },
    )
    .unwrap();
    assert_eq!(plan, &serde_json::to_value(&direct).unwrap());
    let list = get(&app.router, "/api/v1/plans").await.expect(200);
    let item = &list.json["items"][0];
    assert_eq!(item["id"], pid);
    assert_eq!(item["metric"], "distance");
    assert_eq!(item["status"], "done");
    assert_eq!(item["totals"]["waypoints"], 22);
    // Defaults from the config (planner.samples = 300 in the test config).
    let d = plan_job(
        &app.router,
        &json!({"trajectory_id": tid, "metric": "frequency"}),
    )
    .await;
    assert_eq!(d.json["plan"]["samples_per_waypoint"], 300);
    assert_eq!(d.json["plan"]["metric"], "frequency");
    assert_eq!(d.json["samples"], 300);

    let base = json!({"trajectory_id": tid, "metric": "distance"});
    for (patch, field) in [
        (json!({"samples": 0}), "samples"),
        (json!({"samples": 100_001}), "samples"),
        (json!({"samples": -3}), "samples"),
        (json!({"seed": -1}), "seed"),
        (json!({"metric": "speed"}), "metric"),
        (json!({"metric": null}), "metric"),
        (json!({"trajectory_id": 7}), "trajectory_id"),
        (json!({"extra": true}), "extra"),
    ] {
        let mut body = base.clone();
        for (k, v) in patch.as_object().unwrap() {
            body[k] = v.clone();
        }
        post(&app.router, "/api/v1/plans", &body)
            .await
            .expect_error(422, "invalid", Some(field));
    }
    post(&app.router, "/api/v1/plans", &json!({"metric": "distance"}))
        .await
        .expect_error(422, "invalid", Some("trajectory_id"));
    post(
        &app.router,
        "/api/v1/plans",
        &json!({"trajectory_id": "trj_nope", "metric": "distance"}),
    )
    .await
    .expect_error(404, "not_found", Some("trajectory_id"));
    get(&app.router, "/api/v1/plans/pln_nope")
        .await
        .expect_error(404, "not_found", Some("id"));
    delete(&app.router, "/api/v1/plans/pln_nope")
        .await
        .expect_error(404, "not_found", Some("id"));
}

#[tokio::test]
async fn an_infeasible_waypoint_fails_the_job_naming_it_and_the_constraint() {
    let app = app();
    // Level at 2.6 m under the 2.75 m ceiling: the payload fits, robots on 1 m cables do not.
    let mut body = example_upload("line");
    body["waypoints"][3]["pose"]["position"] = json!([0.05, 0.0, 2.6]);
    let a = post(&app.router, "/api/v1/trajectories", &body)
        .await
        .expect(201);
    let tid = a.json["id"].as_str().unwrap();
    // The job fails with the planner's typed answer (the error a synchronous 422 gave).
    let e = make_plan(&app, tid).await.expect(200);
    assert_eq!(e.json["status"], "failed", "{}", e.text);
    assert!(e.json.get("plan").is_none(), "{}", e.text);
    let error = &e.json["error"];
    assert_eq!(error["code"], "infeasible", "{}", e.text);
    assert_eq!(error["field"], "waypoints[3]");
    let progress = e.json["progress"].as_f64().unwrap();
    assert!(
        progress > 0.0 && progress < 0.9,
        "failed while screening: {progress}"
    );
    let d = &error["details"];
    // The first pose the ceiling excludes lies on the way up from waypoint 2 (densified), and
    // the error names waypoint 3, the end of that segment.
    assert_eq!(d["waypoint"], 3);
    let s = d["trajectory_s"].as_f64().unwrap();
    assert!(s > 2.0 && s < 3.0, "{d}");
    // Waypoint 2 is planned pose 4 (the 0.2 m segments before it are split in two).
    assert!(d["pose"].as_u64().unwrap() > 4, "{d}");
    assert_eq!(d["samples"], 300);
    assert_eq!(d["dominant"], "workspace");
    let by_workspace = d["rejected"]["workspace"].as_u64().unwrap();
    assert!(by_workspace > 150 && by_workspace <= 300, "{d}");
    assert!(error["message"].as_str().unwrap().contains("workspace"));
    // A failed plan cannot be flown: 409 naming its status.
    let m = post(
        &app.router,
        "/api/v1/missions",
        &json!({"plan_id": e.json["id"]}),
    )
    .await
    .expect_error(409, "conflict", Some("plan_id"));
    assert!(m.text.contains("is failed"), "{}", m.text);
}

#[tokio::test]
async fn missions_start_one_at_a_time_abort_and_record() {
    let app = app();
    let tid = upload(&app, "rotate120").await;
    let pid = make_plan(&app, &tid).await.expect(200).json["id"]
        .as_str()
        .unwrap()
        .to_string();
    let a = post(&app.router, "/api/v1/missions", &json!({"plan_id": pid}))
        .await
        .expect(201);
    let mid = a.json["id"].as_str().unwrap().to_string();
    assert!(mid.starts_with("msn_"));
    assert_eq!(a.json["live"], true);
    assert_eq!(a.json["status"]["phase"], "pending");
    assert_eq!(a.json["status"]["waypoints"], 22);
    assert_eq!(app.control.started(), std::slice::from_ref(&mid));

    // Only one flies: 409, and the refused mission is not kept.
    app.control.advance(MissionPhase::Following, 0.5);
    let busy = post(&app.router, "/api/v1/missions", &json!({"plan_id": pid}))
        .await
        .expect_error(409, "conflict", None);
    assert!(busy.text.contains(&mid), "{}", busy.text);
    let list = get(&app.router, "/api/v1/missions").await.expect(200);
    assert_eq!(list.json["items"].as_array().unwrap().len(), 1);
    assert_eq!(list.json["items"][0]["status"]["phase"], "following");

    let live = get(&app.router, &format!("/api/v1/missions/{mid}"))
        .await
        .expect(200);
    assert_eq!(live.json["live"], true);
    assert_eq!(live.json["status"]["progress_s"], 0.5);
    assert_eq!(live.json["status"]["tlog"], "/tmp/skyhook-double.tlog");

    let ab = post(
        &app.router,
        &format!("/api/v1/missions/{mid}/abort"),
        &json!({}),
    )
    .await
    .expect(202);
    assert_eq!(ab.json["status"]["phase"], "aborted");
    let reason: Option<HoldReason> =
        serde_json::from_value(ab.json["status"]["hold_reason"].clone()).unwrap();
    assert_eq!(reason, Some(HoldReason::Aborted));
    assert_eq!(
        ab.json["status"]["hold_reason"]["text"],
        HoldReason::Aborted.to_string()
    );
    post(
        &app.router,
        &format!("/api/v1/missions/{mid}/abort"),
        &json!({}),
    )
    .await
    .expect_error(409, "conflict", None);
    post(&app.router, "/api/v1/missions/msn_nope/abort", &json!({}))
        .await
        .expect_error(404, "not_found", Some("id"));

    // A second mission may fly now; the first one's final state is in the store.
    let b = post(&app.router, "/api/v1/missions", &json!({"plan_id": pid}))
        .await
        .expect(201);
    let old = get(&app.router, &format!("/api/v1/missions/{mid}"))
        .await
        .expect(200);
    assert_eq!(old.json["live"], false);
    assert_eq!(old.json["status"]["phase"], "aborted");
    assert_eq!(old.json["status"]["metrics"]["robot_rms_m"], 0.095);
    let list = get(&app.router, "/api/v1/missions").await.expect(200);
    assert_eq!(list.json["items"][0]["id"], b.json["id"]);
    get(&app.router, "/api/v1/missions/msn_nope")
        .await
        .expect_error(404, "not_found", Some("id"));
}

#[tokio::test]
async fn mission_errors_from_the_gateway() {
    let app = app();
    let tid = upload(&app, "rotate120").await;
    let pid = make_plan(&app, &tid).await.expect(200).json["id"]
        .as_str()
        .unwrap()
        .to_string();
    post(
        &app.router,
        "/api/v1/missions",
        &json!({"plan_id": "pln_nope"}),
    )
    .await
    .expect_error(404, "not_found", Some("plan_id"));
    post(&app.router, "/api/v1/missions", &json!({"plan": pid}))
        .await
        .expect_error(422, "invalid", Some("plan"));
    app.control.refuse_plans(Some("needs 3 robots"));
    post(&app.router, "/api/v1/missions", &json!({"plan_id": pid}))
        .await
        .expect_error(422, "invalid", Some("plan_id"));
    app.control.refuse_plans(None);
    app.control.set_unavailable(true);
    post(&app.router, "/api/v1/missions", &json!({"plan_id": pid}))
        .await
        .expect_error(503, "unavailable", None);
    // Refused missions leave no record.
    let list = get(&app.router, "/api/v1/missions").await.expect(200);
    assert!(list.json["items"].as_array().unwrap().is_empty());
    app.control.set_unavailable(false);
    let m = post(&app.router, "/api/v1/missions", &json!({"plan_id": pid}))
        .await
        .expect(201);
    app.control.set_unavailable(true);
    let id = m.json["id"].as_str().unwrap();
    post(
        &app.router,
        &format!("/api/v1/missions/{id}/abort"),
        &json!({}),
    )
    .await
    .expect_error(503, "unavailable", None);
}

#[tokio::test]
async fn solve_direct_and_inverse() {
    let app = app();
    let d = post(
        &app.router,
        "/api/v1/solve/direct",
        &json!({"robots": [[-0.41, -0.14, 1.83], [1.31, -0.14, 1.83], [0.45, 1.67, 1.86]]}),
    )
    .await
    .expect(200);
    assert_eq!(d.json["status"], "solved");
    assert!(d.json["residual"].as_f64().unwrap() < 1e-6);
    post(
        &app.router,
        "/api/v1/solve/direct",
        &json!({"robots": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]}),
    )
    .await
    .expect_error(422, "invalid", Some("robots"));
    let inverse = |roll: Value| {
        json!({"pose": {"position": [0.45, 0.5, 1.0], "roll": roll, "pitch": 0.0, "yaw": 0.0},
               "params": [-0.4, -0.3, -0.3]})
    };
    let i = post(&app.router, "/api/v1/solve/inverse", &inverse(json!(0.1)))
        .await
        .expect(200);
    assert!(i.json["robots"].is_array());
    assert!(i.json["feasible"].is_boolean());
    post(&app.router, "/api/v1/solve/inverse", &inverse(json!("x")))
        .await
        .expect_error(422, "invalid", Some("pose.roll"));
    // Finite but absurd: 422 before any arithmetic can overflow.
    let mut far = inverse(json!(0.1));
    far["params"][0] = json!(2.5e303);
    post(&app.router, "/api/v1/solve/inverse", &far)
        .await
        .expect_error(422, "invalid", Some("params[0]"));
    post(
        &app.router,
        "/api/v1/solve/direct",
        &json!({"robots": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.5, 1e300, 1.0]]}),
    )
    .await
    .expect_error(422, "invalid", Some("robots[2][1]"));
    // Upside down is an answer, not an error.
    let u = post(&app.router, "/api/v1/solve/inverse", &inverse(json!(3.1)))
        .await
        .expect(200);
    assert_eq!(u.json["feasible"], false);
}

#[tokio::test]
async fn telemetry_without_an_upgrade_is_426_and_needs_the_token() {
    let app = app();
    let a = get(&app.router, "/api/v1/telemetry")
        .await
        .expect_error(426, "upgrade_required", None);
    assert_eq!(a.headers[header::UPGRADE], "websocket");
    get(&app.router, "/api/v1/telemetry?hz=0")
        .await
        .expect_error(422, "invalid", Some("hz"));
    let anon = Request::get("/api/v1/telemetry")
        .body(Body::empty())
        .unwrap();
    send(&app.router, anon)
        .await
        .expect_error(401, "unauthorized", None);
}

fn anonymous(method: Method, uri: &str, peer: &str, host: &str) -> Request<Body> {
    let mut req = Request::builder()
        .method(method)
        .uri(uri)
        .header(header::HOST, host)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(example_upload("line").to_string()))
        .unwrap();
    req.extensions_mut()
        .insert(ConnectInfo(peer.parse::<SocketAddr>().unwrap()));
    req
}

#[tokio::test]
async fn loopback_reads_when_enabled_and_never_writes() {
    let mut config = test_config();
    config.api.open_reads_on_loopback = true;
    let app = app_with(config);
    let local = ("127.0.0.1:40000", "127.0.0.1:8080");
    for uri in ["/api/v1/vehicles", "/api/v1/config", "/api/v1/examples"] {
        send(&app.router, anonymous(Method::GET, uri, local.0, local.1))
            .await
            .expect(200);
    }
    send(
        &app.router,
        anonymous(Method::POST, "/api/v1/trajectories", local.0, local.1),
    )
    .await
    .expect_error(401, "unauthorized", None);
    // Remote peer, or a foreign Host (DNS rebinding): the token again.
    for (peer, host) in [
        ("10.1.2.3:40000", "127.0.0.1:8080"),
        ("127.0.0.1:40000", "attacker.example"),
    ] {
        send(
            &app.router,
            anonymous(Method::GET, "/api/v1/vehicles", peer, host),
        )
        .await
        .expect_error(401, "unauthorized", None);
    }
    // Off by default.
    let closed = app_with(test_config());
    send(
        &closed.router,
        anonymous(Method::GET, "/api/v1/vehicles", local.0, local.1),
    )
    .await
    .expect_error(401, "unauthorized", None);
}

#[tokio::test]
async fn without_a_token_the_guarded_endpoints_say_how_to_set_one() {
    let mut config = test_config();
    config.api.token = None;
    config.api.token_env = "SKYHOOK_TEST_TOKEN_NOBODY_SETS".into();
    let app = app_with(config);
    let a = post(&app.router, "/api/v1/trajectories", &example_upload("line"))
        .await
        .expect_error(401, "unauthorized", None);
    let msg = a.json["error"]["message"].as_str().unwrap();
    assert!(
        msg.contains("api.token") && msg.contains("SKYHOOK_TEST_TOKEN_NOBODY_SETS"),
        "{msg}"
    );
    get(&app.router, "/api/v1/vehicles")
        .await
        .expect_error(401, "unauthorized", None);
    let h = get(&app.router, "/api/v1/health").await.expect(200);
    assert_eq!(h.json["token_configured"], false);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Arbitrary bytes and arbitrary JSON documents never make any body endpoint answer 500.
    #[test]
    fn no_body_makes_the_server_fail(
        bytes in proptest::collection::vec(any::<u8>(), 0..512),
        endpoint in 0usize..5,
        numbers in proptest::collection::vec(prop_oneof![-1e6f64..1e6, proptest::num::f64::NORMAL | proptest::num::f64::ZERO | proptest::num::f64::SUBNORMAL], 0..12),
        mutate in 0usize..6,
    ) {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async {
            let app = app();
            let uri = ["/api/v1/trajectories", "/api/v1/plans", "/api/v1/missions",
                       "/api/v1/solve/direct", "/api/v1/solve/inverse"][endpoint];
            let req = request(Method::POST, uri)
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(bytes.clone()))
                .unwrap();
            let a = send(&app.router, req).await;
            prop_assert!(a.status.is_client_error(), "{} {}", a.status, a.text);
            // Well-formed JSON with arbitrary numbers in the shapes the endpoints expect.
            let n = |i: usize| numbers.get(i).copied().unwrap_or(0.0);
            let pose = json!({"position": [n(0), n(1), n(2)], "roll": n(3), "pitch": n(4), "yaw": n(5)});
            let body = match mutate {
                0 => json!({"waypoints": [{"pose": pose}, {"pose": pose, "time_s": n(6)}]}),
                1 => json!({"robots": [[n(0), n(1), n(2)], [n(3), n(4), n(5)], [n(6), n(7), n(8)]]}),
                2 => json!({"pose": pose, "params": [n(6), n(7), n(8)]}),
                3 => json!({"trajectory_id": "trj_x", "metric": "distance", "samples": n(0) as i64}),
                4 => json!({"plan_id": n(0)}),
                _ => json!([n(0), {"waypoints": n(1)}]),
            };
            let a = post(&app.router, uri, &body).await;
            prop_assert!(a.status.as_u16() < 500, "{} {}", a.status, a.text);
            Ok(())
        })?;
    }
}

#[tokio::test]
async fn a_hundred_thousand_nesting_levels_are_refused_without_a_crash() {
    // A body limit that lets the 200 kB document through to the JSON parser.
    let mut config = test_config();
    config.api.max_body_bytes = 1 << 20;
    let app = app_with(config);
    let depth = 100_000;
    let body = format!("{}{}", "[".repeat(depth), "]".repeat(depth));
    for uri in [
        "/api/v1/trajectories",
        "/api/v1/plans",
        "/api/v1/solve/direct",
    ] {
        let req = request(Method::POST, uri)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body.clone()))
            .unwrap();
        let a = send(&app.router, req).await.expect(422);
        assert_eq!(a.code(), "invalid", "{uri}: {}", a.text);
    }
    // The server still answers.
    get(&app.router, "/api/v1/health").await.expect(200);
}

#[tokio::test]
async fn a_forged_token_is_refused_by_every_guarded_operation() {
    let app = app();
    let doc = document();
    let mut refused = 0;
    for (template, ops) in doc["paths"].as_object().unwrap() {
        for (method, op) in ops.as_object().unwrap() {
            let guarded = op["security"]
                .as_array()
                .is_some_and(|s| s.iter().any(|r| r.get("bearer").is_some()));
            if !guarded {
                continue;
            }
            let path = template
                .replace("{id}", "x_0")
                .replace("{name}", "line")
                .replace("{system_id}", "1");
            let method = Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            for token in [format!("{TOKEN}x"), "x".repeat(TOKEN.len()), String::new()] {
                let req = Request::builder()
                    .method(method.clone())
                    .uri(&path)
                    .header(header::AUTHORIZATION, format!("Bearer {token}"))
                    .header(header::CONTENT_TYPE, "application/json")
                    .body(Body::from("{}"))
                    .unwrap();
                send(&app.router, req)
                    .await
                    .expect_error(401, "unauthorized", None);
                refused += 1;
            }
        }
    }
    println!("{refused} forged-token requests, all 401");
    assert!(refused >= 30, "only {refused} guarded operations x tokens");
}
