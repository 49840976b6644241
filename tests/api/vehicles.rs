//! `POST /api/v1/vehicles/{system_id}/command` against the double (which applies the real
//! interlock, `skyhook::gateway::operator::check`, to the vehicles it publishes): the vehicle's
//! outcome as the answer, the interlock's 409 and its `force`, and every input error naming its
//! field.

use crate::support::{Answer, TOKEN, TestApp, app, post, send};
use axum::body::Body;
use axum::http::{Method, Request, header};
use serde_json::{Value, json};
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::operator::OperatorCommand;
use skyhook::gateway::registry::{LandedState, LinkState};

/// `POST /api/v1/vehicles/{system_id}/command` with `body` and the token.
async fn command(app: &TestApp, system_id: &str, body: Value) -> Answer {
    post(
        &app.router,
        &format!("/api/v1/vehicles/{system_id}/command"),
        &body,
    )
    .await
}

#[tokio::test]
async fn an_airborne_team_refuses_to_split_unless_forced() {
    let app = app();
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::Accepted));
    // The double's vehicles are armed in OFFBOARD with no land detector: airborne.
    for c in ["hold", "disarm", "land"] {
        let a = command(&app, "2", json!({ "command": c }))
            .await
            .expect_error(409, "conflict", None);
        assert!(a.text.contains("force"), "{}", a.text);
    }
    assert!(app.control.sent_commands().is_empty());
    let a = command(&app, "2", json!({ "command": "hold", "force": true }))
        .await
        .expect(200);
    assert_eq!(
        a.json,
        json!({ "system_id": 2, "command": "hold", "outcome": "accepted" })
    );
    // Arming splits nothing: no force needed.
    command(&app, "2", json!({ "command": "arm" }))
        .await
        .expect(200);
    assert_eq!(
        app.control.sent_commands(),
        vec![
            (2, OperatorCommand::Hold, true),
            (2, OperatorCommand::Arm, false)
        ]
    );
}

#[tokio::test]
async fn a_landed_team_takes_commands_and_a_denial_is_an_answer() {
    let app = app();
    app.control.publish_with(|t| {
        for v in &mut t.vehicles {
            v.armed = false;
            v.landed_state = Some(LandedState::OnGround);
        }
    });
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::Denied { result: 1 }));
    let a = command(&app, "3", json!({ "command": "arm" }))
        .await
        .expect(200);
    assert_eq!(
        a.json,
        json!({ "system_id": 3, "command": "arm", "outcome": "denied", "result": 1 })
    );
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::TimedOut { attempts: 4 }));
    let a = command(&app, "1", json!({ "command": "disarm" }))
        .await
        .expect(200);
    assert_eq!(a.json["outcome"], "timed_out");
    assert_eq!(a.json["attempts"], 4);
}

#[tokio::test]
async fn unknown_vehicles_bad_ids_and_bad_bodies_name_their_field() {
    let app = app();
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::Accepted));
    command(&app, "9", json!({ "command": "arm" }))
        .await
        .expect_error(404, "not_found", Some("system_id"));
    for bad in ["0", "256", "one", "1.0"] {
        command(&app, bad, json!({ "command": "arm" }))
            .await
            .expect_error(422, "invalid", Some("system_id"));
    }
    command(&app, "2", json!({ "command": "fly" }))
        .await
        .expect_error(422, "invalid", Some("command"));
    command(&app, "2", json!({ "command": "arm", "force": "yes" }))
        .await
        .expect_error(422, "invalid", Some("force"));
    command(&app, "2", json!({ "command": "arm", "extra": 1 }))
        .await
        .expect_error(422, "invalid", Some("extra"));
    assert!(app.control.sent_commands().is_empty());
}

#[tokio::test]
async fn a_dead_link_or_a_stopped_gateway_is_said_so() {
    let app = app();
    app.control
        .publish_with(|t| t.vehicles[1].link = LinkState::Lost);
    let a = command(&app, "2", json!({ "command": "arm", "force": true }))
        .await
        .expect_error(409, "conflict", None);
    assert!(a.text.contains("not connected"), "{}", a.text);
    // Sent, but the gateway stops before the vehicle answers.
    app.control.set_vehicle_outcome(None);
    command(&app, "1", json!({ "command": "arm" }))
        .await
        .expect_error(503, "unavailable", None);
    app.control.set_unavailable(true);
    command(&app, "1", json!({ "command": "arm" }))
        .await
        .expect_error(503, "unavailable", None);
}

#[tokio::test]
async fn commanding_a_vehicle_needs_the_operator_token() {
    let app = app();
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::Accepted));
    let anonymous = Request::builder()
        .method(Method::POST)
        .uri("/api/v1/vehicles/2/command")
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(json!({ "command": "arm" }).to_string()))
        .unwrap();
    send(&app.router, anonymous)
        .await
        .expect_error(401, "unauthorized", None);
    let forged = Request::builder()
        .method(Method::POST)
        .uri("/api/v1/vehicles/2/command")
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}x"))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(json!({ "command": "arm" }).to_string()))
        .unwrap();
    send(&app.router, forged)
        .await
        .expect_error(401, "unauthorized", None);
    assert!(app.control.sent_commands().is_empty());
}
