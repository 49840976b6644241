//! `POST /api/v1/team/land`, `/team/resume` and `/team/terminate` against the double (which
//! applies the real choice of termination targets, `skyhook::gateway::team`, to the vehicles
//! it publishes): only a holding mission takes land or resume; the emergency stop needs its
//! confirmation, reaches every connected armed vehicle and ends the mission.

use crate::support::{Answer, TestApp, app, check_documented, post, test_config};
use axum::http::Method;
use serde_json::{Value, json};
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::mission::{MissionControl, MissionPhase};
use skyhook::gateway::outcome::HoldReason;
use skyhook::gateway::registry::LinkState;
use skyhook::gateway::team::TeamCommand;
use skyhook::planning::Metric;

async fn team(app: &TestApp, what: &str, body: Value) -> Answer {
    let path = format!("/api/v1/team/{what}");
    let answer = post(&app.router, &path, &body).await;
    check_documented(&Method::POST, &path, &answer);
    answer
}

/// The double flying a mission (started directly: plans are not this file's subject).
fn flying(app: &TestApp, phase: MissionPhase) -> String {
    let plan = skyhook::lockstep::plan_example(&test_config(), "line", Metric::Distance).unwrap();
    app.control.start("msn_team".into(), plan).unwrap();
    app.control.advance(phase, 1.0);
    "msn_team".into()
}

#[tokio::test]
async fn land_and_resume_need_a_mission_holding_the_team() {
    let app = app();
    for what in ["land", "resume"] {
        let a = team(&app, what, json!({}))
            .await
            .expect_error(409, "conflict", None);
        assert!(a.text.contains("no mission"), "{}", a.text);
    }
    flying(&app, MissionPhase::Following);
    let a = team(&app, "resume", json!({}))
        .await
        .expect_error(409, "conflict", None);
    assert!(
        a.text.contains("msn_team") && a.text.contains("following"),
        "{}",
        a.text
    );
    assert!(app.control.team_commands().is_empty());
}

#[tokio::test]
async fn a_holding_mission_lands_or_resumes_on_the_operators_word() {
    let app = app();
    let id = flying(&app, MissionPhase::Holding);
    let a = team(&app, "resume", json!({})).await.expect(202);
    assert_eq!(a.json, json!({"mission": id, "command": "resume"}));
    assert_eq!(
        app.control.current().unwrap().phase,
        MissionPhase::Following
    );
    app.control.advance(MissionPhase::Holding, 2.0);
    let a = team(&app, "land", json!({})).await.expect(202);
    assert_eq!(a.json["command"], "land");
    assert_eq!(app.control.current().unwrap().phase, MissionPhase::Descend);
    assert_eq!(
        app.control.team_commands(),
        vec![TeamCommand::Resume, TeamCommand::Land]
    );
    app.control.set_unavailable(true);
    team(&app, "land", json!({}))
        .await
        .expect_error(503, "unavailable", None);
}

#[tokio::test]
async fn terminate_needs_its_confirmation() {
    let app = app();
    flying(&app, MissionPhase::Following);
    for body in [
        json!({}),
        json!({"confirm": false}),
        json!({"confirm": "yes"}),
    ] {
        team(&app, "terminate", body)
            .await
            .expect_error(422, "invalid", Some("confirm"));
    }
    team(&app, "terminate", json!({"confirm": true, "really": true}))
        .await
        .expect_error(422, "invalid", Some("really"));
    assert_eq!(app.control.terminations(), 0);
    assert_eq!(
        app.control.current().unwrap().phase,
        MissionPhase::Following
    );
}

#[tokio::test]
async fn terminate_reaches_every_connected_armed_vehicle_and_ends_the_mission() {
    let app = app();
    let id = flying(&app, MissionPhase::Following);
    app.control
        .set_vehicle_outcome(Some(CommandOutcome::Accepted));
    app.control.publish_with(|t| {
        t.vehicles[1].link = LinkState::Lost;
        t.vehicles[2].armed = false;
    });
    let a = team(&app, "terminate", json!({"confirm": true}))
        .await
        .expect(200);
    assert_eq!(
        a.json,
        json!({
            "mission": id,
            "vehicles": [
                {"system_id": 1, "status": "sent", "outcome": "accepted"},
                {"system_id": 2, "status": "not_connected"},
                {"system_id": 3, "status": "disarmed"},
            ]
        })
    );
    let m = app.control.current().unwrap();
    assert_eq!(m.phase, MissionPhase::Aborted);
    assert_eq!(m.hold_reason, Some(HoldReason::Terminated));
    // Without a mission it is still sent; a vehicle that never answers reads timed out.
    app.control.set_vehicle_outcome(None);
    let a = team(&app, "terminate", json!({"confirm": true}))
        .await
        .expect(200);
    assert_eq!(a.json["mission"], Value::Null);
    assert_eq!(a.json["vehicles"][0]["outcome"], "timed_out");
    let net = &app.state.config().network;
    assert_eq!(a.json["vehicles"][0]["attempts"], net.command_retries + 1);
    assert_eq!(app.control.terminations(), 2);
}
