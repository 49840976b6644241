//! The audit trail: one record per mutating request, for every mutating operation of the
//! OpenAPI document (so a new one is covered), refusals included (401, 403, the interlock's
//! 409); `GET /api/v1/audit` filtered by actor and time and paginated; the records kept when
//! the store is opened again.

use crate::roles::roles_config;
use crate::support::*;
use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Method, Request, header};
use serde_json::Value;
use skyhook::gateway::commands::CommandOutcome;
use skyhook::store::Store;
use std::net::SocketAddr;

const PILOT: &str = "pilot-secret-0123456789abc";
const WATCHER: &str = "watcher-secret-0123456789";

fn from(method: &Method, uri: &str, secret: Option<&str>, body: &str) -> Request<Body> {
    let mut b = Request::builder()
        .method(method.clone())
        .uri(uri)
        .header(header::CONTENT_TYPE, "application/json")
        .header(header::CONTENT_LENGTH, body.len());
    if let Some(s) = secret {
        b = b.header(header::AUTHORIZATION, format!("Bearer {s}"));
    }
    let mut req = b.body(Body::from(body.to_string())).unwrap();
    let peer: SocketAddr = "192.0.2.7:41000".parse().unwrap();
    req.extensions_mut().insert(ConnectInfo(peer));
    req
}

async fn trail(app: &TestApp, query: &str) -> Vec<Value> {
    let a = get(&app.router, &format!("/api/v1/audit{query}"))
        .await
        .expect(200);
    a.json["items"].as_array().unwrap().clone()
}

#[tokio::test]
async fn every_mutating_operation_leaves_one_record_refusals_included() {
    let app = app_with(roles_config());
    let mut sent = 0;
    for (template, ops) in document()["paths"].as_object().unwrap() {
        let uri = template.replace("{id}", "x_0").replace("{system_id}", "1");
        for (method, op) in ops.as_object().unwrap() {
            if method == "get" {
                continue;
            }
            let method = Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            let access = op["x-skyhook-access"].as_str().unwrap();
            // Anonymous (401), the observer (403 unless observer may), the pilot.
            for (secret, actor) in [
                (None, "anonymous"),
                (Some(WATCHER), "watcher"),
                (Some(PILOT), "pilot"),
            ] {
                let a = send(&app.router, from(&method, &uri, secret, "{}")).await;
                sent += 1;
                let newest = &trail(&app, "?limit=1").await[0];
                assert_eq!(newest["actor"], actor, "{method} {uri}");
                assert_eq!(newest["request"], format!("{method} {uri}"));
                assert_eq!(newest["client"], "192.0.2.7:41000");
                assert_eq!(
                    newest["status"],
                    a.status.as_u16(),
                    "{method} {uri} {access}"
                );
                assert_eq!(newest["body"], "{}");
                let outcome = newest["outcome"].as_str().unwrap();
                match a.json["error"]["message"].as_str() {
                    Some(message) => assert_eq!(outcome, message),
                    None => assert_eq!(outcome, "ok"),
                }
            }
        }
    }
    let all = trail(&app, "?limit=1000").await;
    assert_eq!(
        all.len(),
        sent,
        "one record per mutating request, GETs none"
    );
    assert!(sent >= 27, "{sent}");
    let statuses: Vec<u64> = all.iter().map(|r| r["status"].as_u64().unwrap()).collect();
    assert!(statuses.contains(&401) && statuses.contains(&403));
    // Filter by actor, paginate.
    let pilot = trail(&app, "?actor=pilot&limit=1000").await;
    assert_eq!(pilot.len(), sent / 3);
    assert!(pilot.iter().all(|r| r["actor"] == "pilot"));
    let page = trail(&app, "?actor=pilot&limit=2&offset=1").await;
    assert_eq!(page, pilot[1..3].to_vec());
    assert!(
        pilot[0]["seq"].as_i64() > pilot[1]["seq"].as_i64(),
        "newest first"
    );
}

#[tokio::test]
async fn an_interlock_refusal_and_the_forced_command_are_recorded() {
    let app = app();
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::Accepted));
    let uri = "/api/v1/vehicles/2/command";
    let refused = send(
        &app.router,
        from(&Method::POST, uri, Some(TOKEN), r#"{"command":"disarm"}"#),
    )
    .await
    .expect_error(409, "conflict", None);
    send(
        &app.router,
        from(
            &Method::POST,
            uri,
            Some(TOKEN),
            r#"{"command":"hold","force":true}"#,
        ),
    )
    .await
    .expect(200);
    let t = trail(&app, "").await;
    assert_eq!(t.len(), 2);
    assert_eq!(t[0]["body"], r#"{"command":"hold","force":true}"#);
    assert_eq!(
        (t[0]["status"].as_u64(), t[0]["outcome"].as_str()),
        (Some(200), Some("ok"))
    );
    assert_eq!(t[1]["status"], 409);
    assert_eq!(t[1]["outcome"], refused.json["error"]["message"]);
    assert_eq!(t[1]["actor"], "api.token");
    // By time: [since, until) around the two records' times.
    let (first, last) = (
        t[1]["time_ms"].as_u64().unwrap(),
        t[0]["time_ms"].as_u64().unwrap(),
    );
    assert_eq!(trail(&app, &format!("?since_ms={first}")).await.len(), 2);
    assert!(
        trail(&app, &format!("?since_ms={}", last + 1))
            .await
            .is_empty()
    );
    assert!(trail(&app, &format!("?until_ms={first}")).await.is_empty());
    assert_eq!(
        trail(&app, &format!("?until_ms={}", last + 1)).await.len(),
        2
    );
    get(&app.router, "/api/v1/audit?limit=0")
        .await
        .expect_error(422, "invalid", Some("limit"));
}

#[tokio::test]
async fn the_trail_survives_reopening_the_store() {
    let dir = tempfile::tempdir().unwrap();
    let entry = |n: u64| skyhook::audit::AuditEntry {
        time_ms: 1_700_000_000_000 + n,
        actor: skyhook::audit::gcs_actor("10.0.0.9:14550".parse().unwrap()),
        client: "10.0.0.9:14550".into(),
        request: format!("COMMAND_LONG {n}"),
        body: None,
        status: 200,
        outcome: "ok".into(),
    };
    {
        let store = Store::open(dir.path(), 1_700_000_000_000).unwrap();
        for n in 0..3 {
            skyhook::audit::record(&store, entry(n)).await;
        }
    }
    let store = Store::open(dir.path(), 1_700_000_001_000).unwrap();
    let q = skyhook::audit::AuditQuery {
        since_ms: None,
        until_ms: None,
        actor: Some("gcs:10.0.0.9:14550".into()),
        page: skyhook::store::Page {
            limit: 10,
            offset: 0,
        },
    };
    let back = store.audit(q).await.unwrap();
    let requests: Vec<&str> = back.iter().map(|r| r.request.as_str()).collect();
    assert_eq!(
        requests,
        ["COMMAND_LONG 2", "COMMAND_LONG 1", "COMMAND_LONG 0"]
    );
    assert_eq!(back[0].time, skyhook::store::rfc3339(1_700_000_000_002));
}
