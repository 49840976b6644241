//! Roles against every operation of the OpenAPI document (generated from the route table, so a
//! new route is covered without touching this file): each token, with each role set, is let
//! through (the handler's own answer: not 401 nor 403) exactly where its roles reach the
//! operation's `x-skyhook-access`, and refused with 403 naming the role everywhere else.

use crate::support::*;
use axum::body::Body;
use axum::http::{Method, Request, header};
use serde_json::json;
use skyhook::api::hash_token;
use skyhook::config::{ApiToken, Config, Role};

/// A holder's name, secret and roles.
pub const HOLDERS: [(&str, &str, &[Role]); 4] = [
    ("watcher", "watcher-secret-0123456789", &[Role::Observer]),
    ("pilot", "pilot-secret-0123456789abc", &[Role::Operator]),
    ("officer", "officer-secret-0123456789", &[Role::Safety]),
    (
        "chief",
        "chief-secret-0123456789abcd",
        &[Role::Operator, Role::Safety],
    ),
];

/// [`test_config`] with the [`HOLDERS`] as `api.tokens`.
pub fn roles_config() -> Config {
    let mut c = test_config();
    c.api.tokens = HOLDERS
        .iter()
        .map(|(name, secret, roles)| ApiToken {
            name: name.to_string(),
            roles: roles.to_vec(),
            hash: hash_token(secret),
        })
        .collect();
    c.validate().unwrap();
    c
}

fn role_of(access: &str) -> Option<Role> {
    match access {
        "public" => None,
        "observer" => Some(Role::Observer),
        "operator" => Some(Role::Operator),
        "safety" => Some(Role::Safety),
        other => panic!("unknown x-skyhook-access `{other}`"),
    }
}

fn with_token(method: &Method, uri: &str, secret: &str) -> Request<Body> {
    let b = Request::builder()
        .method(method.clone())
        .uri(uri)
        .header(header::AUTHORIZATION, format!("Bearer {secret}"));
    if *method == Method::GET {
        b.body(Body::empty()).unwrap()
    } else {
        b.header(header::CONTENT_TYPE, "application/json")
            .body(Body::from("{}"))
            .unwrap()
    }
}

#[tokio::test]
async fn each_role_against_every_operation_of_the_document() {
    let app = app_with(roles_config());
    let (mut allowed, mut denied) = (0, 0);
    for (template, ops) in document()["paths"].as_object().unwrap() {
        let uri = template
            .replace("{id}", "x_0")
            .replace("{name}", "line")
            .replace("{system_id}", "1")
            .replace("{path}", "js/app.js");
        for (method, op) in ops.as_object().unwrap() {
            let method = Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            let Some(needed) = role_of(op["x-skyhook-access"].as_str().unwrap()) else {
                continue;
            };
            for (name, secret, roles) in HOLDERS {
                let may = needed == Role::Observer || roles.contains(&needed);
                let a = send(&app.router, with_token(&method, &uri, secret)).await;
                let status = a.status.as_u16();
                if may {
                    assert!(
                        status != 401 && status != 403,
                        "{name} {method} {uri} ({needed:?}): {status} {}",
                        a.text
                    );
                    allowed += 1;
                } else {
                    assert_eq!(status, 403, "{name} {method} {uri}: {}", a.text);
                    assert_eq!(a.code(), "forbidden");
                    let message = a.json["error"]["message"].as_str().unwrap();
                    assert!(
                        message.contains(&format!("`{}` role", needed.name()))
                            && message.contains(name),
                        "{message}"
                    );
                    denied += 1;
                }
            }
        }
    }
    println!("{allowed} allowed and {denied} denied role x operation requests");
    assert!(
        allowed >= 60 && denied >= 18,
        "{allowed} allowed, {denied} denied"
    );
}

#[tokio::test]
async fn a_forced_vehicle_command_needs_the_safety_role_too() {
    let app = app_with(roles_config());
    let body = json!({"command": "disarm", "force": true}).to_string();
    let forced = |secret: &str| {
        Request::post("/api/v1/vehicles/1/command")
            .header(header::AUTHORIZATION, format!("Bearer {secret}"))
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body.clone()))
            .unwrap()
    };
    let a = send(&app.router, forced(HOLDERS[1].1))
        .await
        .expect_error(403, "forbidden", None);
    assert!(a.text.contains("`safety` role"), "{}", a.text);
    assert!(app.control.sent_commands().is_empty());
    // The safety officer alone is no operator.
    send(&app.router, forced(HOLDERS[2].1))
        .await
        .expect_error(403, "forbidden", None);
    let a = send(&app.router, forced(HOLDERS[3].1)).await;
    assert!(a.status.as_u16() != 403, "{}", a.text);
    assert_eq!(app.control.sent_commands().len(), 1);
    // The legacy token keeps every right it had.
    let a = send(&app.router, forced(TOKEN)).await;
    assert!(a.status.as_u16() != 403, "{}", a.text);
}

#[tokio::test]
async fn the_config_answer_redacts_every_hash() {
    let app = app_with(roles_config());
    let a = get(&app.router, "/api/v1/config").await.expect(200);
    let tokens = a.json["api"]["tokens"].as_array().unwrap();
    assert_eq!(tokens.len(), HOLDERS.len());
    for t in tokens {
        assert_eq!(t["hash"], "<redacted>");
    }
    assert_eq!(tokens[1]["roles"], json!(["operator"]));
    assert!(!a.text.contains("sha256:"), "{}", a.text);
}

#[tokio::test]
async fn an_observer_token_opens_the_telemetry_websocket_but_a_wrong_one_does_not() {
    let app = app_with(roles_config());
    // Without an upgrade the handler answers 426: the guard let the observer through.
    let a = send(
        &app.router,
        with_token(&Method::GET, "/api/v1/telemetry", HOLDERS[0].1),
    )
    .await;
    assert_eq!(a.status.as_u16(), 426, "{}", a.text);
    let a = send(
        &app.router,
        with_token(
            &Method::GET,
            "/api/v1/telemetry",
            "watcher-secret-012345678X",
        ),
    )
    .await;
    assert_eq!(a.status.as_u16(), 401, "{}", a.text);
}

#[tokio::test]
async fn every_answer_carries_the_security_headers() {
    let app = app_with(roles_config());
    let health = get(&app.router, "/api/v1/health").await.expect(200);
    let page = get(&app.router, "/").await.expect(200);
    let missing = get(&app.router, "/api/v1/nope").await.expect(404);
    let refused = send(
        &app.router,
        with_token(&Method::POST, "/api/v1/team/terminate", HOLDERS[1].1),
    )
    .await
    .expect(403);
    for a in [&health, &page, &missing, &refused] {
        assert_eq!(a.headers[header::X_CONTENT_TYPE_OPTIONS], "nosniff");
        assert_eq!(a.headers[header::REFERRER_POLICY], "no-referrer");
        assert_eq!(a.headers[header::X_FRAME_OPTIONS], "DENY");
        let csp = a.headers[header::CONTENT_SECURITY_POLICY].to_str().unwrap();
        assert!(csp.contains("frame-ancestors 'none'"), "{csp}");
    }
    // The page keeps its own policy (its scripts from 'self'); JSON answers load nothing.
    let csp = page.headers[header::CONTENT_SECURITY_POLICY]
        .to_str()
        .unwrap();
    assert!(csp.contains("script-src 'self'"), "{csp}");
    assert_eq!(
        health.headers[header::CONTENT_SECURITY_POLICY],
        skyhook::api::API_CONTENT_SECURITY_POLICY
    );
}
