//! `POST /api/v1/team/land`, `/team/resume` and `/team/terminate` against the double (which
//! applies the real choice of termination targets, `skyhook::gateway::team`, to the vehicles
//! it publishes, and the real judgement of a team found airborne,
//! `skyhook::gateway::flight::airborne_geometry`): only a holding mission takes land or resume;
//! with no mission, land starts a recovery of a team found airborne (409 for a team on the
//! floor, a vehicle disarmed, the payload unseen); the emergency stop needs its confirmation,
//! reaches every connected armed vehicle and ends the mission.

use crate::support::{Answer, TestApp, app, check_documented, get, post, test_config};
use axum::http::Method;
use serde_json::{Value, json};
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::mission::{MissionControl, MissionPhase};
use skyhook::gateway::outcome::HoldReason;
use skyhook::gateway::registry::LinkState;
use skyhook::gateway::team::TeamCommand;
use skyhook::link::px4::Px4Mode;
use skyhook::planning::Metric;

async fn team(app: &TestApp, what: &str, body: Value) -> Answer {
    let path = format!("/api/v1/team/{what}");
    let answer = post(&app.router, &path, &body).await;
    check_documented(&Method::POST, &path, &answer);
    answer
}

/// `POST /api/v1/team/{what}` with no body, refused: 409 `conflict`.
async fn refused(app: &TestApp, what: &str) -> Answer {
    team(app, what, json!({}))
        .await
        .expect_error(409, "conflict", None)
}

/// The double flying a mission (started directly: plans are not this file's subject).
fn flying(app: &TestApp, phase: MissionPhase) -> String {
    let plan = skyhook::lockstep::plan_example(&test_config(), "line", Metric::Distance).unwrap();
    app.control.start("msn_team".into(), plan).unwrap();
    app.control.advance(phase, 1.0);
    "msn_team".into()
}

/// The team as the double publishes it, disarmed on the floor around the payload resting.
fn on_the_floor(app: &TestApp) {
    app.control.publish_with(|t| {
        for (i, v) in t.vehicles.iter_mut().enumerate() {
            v.armed = false;
            v.mode = Some(Px4Mode::Hold);
            t.robots_m[i] = t.robots_m[i].map(|[x, y, _]| [x, y, 0.0]);
        }
        if let Some(p) = &mut t.payload.measured {
            p.position[2] = 0.0;
        }
    });
}

#[tokio::test]
async fn land_and_resume_need_a_mission_holding_the_team() {
    let app = app();
    on_the_floor(&app);
    for what in ["land", "resume"] {
        let a = refused(&app, what).await;
        assert!(a.text.contains("no mission"), "{}", a.text);
    }
    // Land with no mission: a team on the floor is nothing to land, and no mission is
    // recorded for it.
    let a = refused(&app, "land").await;
    assert!(
        a.text.contains("not airborne") && a.text.contains("disarmed"),
        "{}",
        a.text
    );
    assert!(
        get(&app.router, "/api/v1/missions").await.expect(200).json["items"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    flying(&app, MissionPhase::Following);
    let a = refused(&app, "resume").await;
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

#[tokio::test]
async fn land_with_no_mission_starts_a_recovery_of_the_team_found_airborne() {
    let app = app();
    // Armed, hovering with the payload hanging (the double's start), but motion capture has
    // not seen the payload: refused, nothing recorded.
    let hanging = app.control.telemetry().payload.measured;
    app.control.publish_with(|t| t.payload.measured = None);
    let a = refused(&app, "land").await;
    assert!(a.text.contains("motion capture"), "{}", a.text);
    // One vehicle disarmed: not a team carrying the payload.
    app.control.publish_with(|t| {
        t.payload.measured = hanging;
        t.vehicles[2].armed = false;
    });
    let a = refused(&app, "land").await;
    assert!(a.text.contains("vehicles [3] are disarmed"), "{}", a.text);
    let missions = get(&app.router, "/api/v1/missions").await.expect(200);
    assert_eq!(missions.json["items"], json!([]));
    // Airborne: a recovery mission, recorded with no plan, holds the team until it lands.
    app.control.publish_with(|t| t.vehicles[2].armed = true);
    let a = team(&app, "land", json!({})).await.expect(202);
    let id = a.json["mission"].as_str().unwrap().to_string();
    assert!(id.starts_with("msn_"), "{id}");
    assert_eq!(a.json["command"], "land");
    let m = app.control.current().unwrap();
    assert_eq!(
        (m.id.as_str(), m.phase),
        (id.as_str(), MissionPhase::Holding)
    );
    assert_eq!(m.hold_reason, Some(HoldReason::Recovery));
    assert_eq!(app.control.team_commands(), vec![TeamCommand::Land]);
    let path = format!("/api/v1/missions/{id}");
    let got = get(&app.router, &path).await.expect(200);
    check_documented(&Method::GET, "/api/v1/missions/{id}", &got);
    assert_eq!(got.json["plan_id"], Value::Null);
    assert_eq!(got.json["status"]["waypoints"], 0);
    assert_eq!(got.json["status"]["hold_reason"]["cause"], "recovery");
    // While the recovery holds, the operator's land goes to it like any hold's.
    let a = team(&app, "land", json!({})).await.expect(202);
    assert_eq!(a.json["mission"], id.as_str());
    assert_eq!(app.control.current().unwrap().phase, MissionPhase::Descend);
}
