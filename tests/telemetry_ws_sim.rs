//! The telemetry websocket during a real mission: the simulator core in this process (on its
//! own thread, real time, UDP on loopback), the real gateway, the real API; a websocket client
//! reads the vehicles, the payload, the mission's phases and its control steps while the team
//! flies, and the mission's track and tlog are read back over HTTP afterwards.

#[path = "common/live.rs"]
mod live;
#[path = "common/lockstep.rs"]
mod lockstep;
#[path = "common/sim_process.rs"]
mod sim_process;
#[path = "support/mod.rs"]
mod support;

use axum::http::Method;
use futures_util::StreamExt;
use live::{LiveSim, LiveStation};
use lockstep::start_of;
use serde_json::{Value, json};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};
use support::TOKEN;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// POST/GET `path` with the test token; the answer must be a success and match the OpenAPI
/// document (checked by the shared support code).
async fn http(
    addr: std::net::SocketAddr,
    method: Method,
    path: &str,
    body: Option<Value>,
) -> Value {
    let answer = support::http(addr, method, path, body.as_ref(), true).await;
    assert!(
        answer.status.is_success(),
        "{path}: {} {}",
        answer.status,
        answer.text
    );
    answer.json
}

/// A frame of a following mission carries the step the dashboard plots: errors, three tensions
/// and cone coordinates, the setpoint last commanded to every vehicle, the landed state.
fn check_step(f: &Value) {
    let step = &f["step"];
    let errors = &step["errors"];
    assert_eq!(errors["robot_m"].as_array().unwrap().len(), 3, "{step}");
    for e in errors["robot_m"].as_array().unwrap() {
        let e = e.as_f64().unwrap();
        assert!((0.0..0.5).contains(&e), "robot error {e} m: {step}");
    }
    assert!(errors["payload_com_m"].as_f64().unwrap() < 0.5, "{step}");
    assert!(
        errors["payload_orientation_deg"].as_f64().unwrap() < 30.0,
        "{step}"
    );
    let cone_min: Vec<f64> = step["cone_min"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let margin = step["cone_margin"].as_f64().unwrap();
    assert_eq!(cone_min.len(), 3);
    assert!(
        (cone_min.iter().copied().fold(f64::INFINITY, f64::min) - margin).abs() < 1e-12,
        "the margin is the smallest cone coordinate: {step}"
    );
    assert_eq!(step["tensions_n"].as_array().unwrap().len(), 3, "{step}");
    for (v, s) in f["vehicles"]
        .as_array()
        .unwrap()
        .iter()
        .zip(f["setpoints"].as_array().unwrap())
    {
        assert_eq!(v["landed_state"], "in_air", "{v}");
        let thrust = s["commanded"]["thrust"].as_f64().unwrap();
        assert!((0.05..0.95).contains(&thrust), "thrust {thrust}: {s}");
        assert!(s["commanded"]["t_s"].as_f64().unwrap() <= f["time_s"].as_f64().unwrap());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_streams_while_the_team_flies() {
    let base = 40_000 + (std::process::id() % 300) as u16 * 64;
    let station = LiveStation::start(base, TOKEN).await;
    let (lab, addr) = (station.lab.clone(), station.addr);

    // Plan the 120 deg turn (two waypoints, short) through the API.
    let example = http(addr, Method::GET, "/api/v1/examples/rotate120", None).await;
    let trajectory = http(addr, Method::POST, "/api/v1/trajectories", Some(example)).await;
    let queued = http(
        addr,
        Method::POST,
        "/api/v1/plans",
        Some(json!({"trajectory_id": trajectory["id"], "metric": "distance"})),
    )
    .await;
    let id = queued["id"].as_str().unwrap();
    let planned = support::http_poll_job(addr, id, support::is_final)
        .await
        .json;
    assert_eq!(planned["status"], "done", "{planned}");
    let plan: skyhook::planning::Plan = serde_json::from_value(planned["plan"].clone()).unwrap();

    // The simulator in this process, hovering at the plan's start, over UDP in real time.
    let sim = LiveSim::hover(lab.clone(), start_of(&plan));

    let mut req = format!("ws://{addr}/api/v1/telemetry")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("authorization", format!("Bearer {TOKEN}").parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    let mut next = async || -> Value {
        loop {
            let msg = tokio::time::timeout(Duration::from_secs(10), ws.next())
                .await
                .expect("a telemetry frame within 10 s")
                .expect("open")
                .unwrap();
            if let Message::Text(t) = msg {
                return serde_json::from_str(&t).unwrap();
            }
        }
    };
    // Wait for the vehicles over the websocket itself.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let f = next().await;
        let connected = f["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v["link"] == "connected");
        if connected && !f["payload"]["measured"].is_null() {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "no vehicles in the telemetry: {f}"
        );
    }
    let mission = http(
        addr,
        Method::POST,
        "/api/v1/missions",
        Some(json!({"plan_id": planned["id"]})),
    )
    .await;
    let id = mission["id"].as_str().unwrap().to_string();

    let mut phases = BTreeSet::new();
    let mut frames = 0;
    let mut offboard_seen = false;
    let mut margins = Vec::new();
    let mut steps_following = 0;
    let mut rates_following = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    let last = loop {
        let f = next().await;
        frames += 1;
        if f["mission"]["id"] == id.as_str() {
            phases.insert(f["mission"]["phase"].as_str().unwrap().to_string());
        }
        offboard_seen |= f["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v["mode_name"] == "OFFBOARD");
        if let Some(m) = f["payload"]["cone_margin"].as_f64() {
            margins.push(m);
        }
        // What the dashboard plots comes with every frame of a flying mission.
        if f["step"]["phase"] == "following" {
            steps_following += 1;
            check_step(&f);
            rates_following.extend(
                f["setpoints"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|s| s["rate_hz"].as_f64().unwrap()),
            );
        }
        if f["mission"]["phase"] == "completed" {
            break f;
        }
        assert!(
            Instant::now() < deadline,
            "the mission did not end: {}",
            f["mission"]
        );
    };
    println!(
        "{frames} frames, phases {phases:?}, metrics {}",
        last["mission"]["metrics"]
    );
    for p in ["streaming", "following", "completed"] {
        assert!(phases.contains(p), "phase {p} never seen: {phases:?}");
    }
    assert!(offboard_seen, "never saw every vehicle in OFFBOARD");
    assert!(frames > 50, "{frames} frames");
    assert!(!margins.is_empty());
    assert_eq!(last["vehicles"].as_array().unwrap().len(), 3);
    assert!(last["payload"]["measured"]["position"].is_array());
    assert!(steps_following > 20, "{steps_following} following steps");
    // The setpoint rate of the last second, per vehicle, at control.rate_hz once streaming.
    rates_following.sort_by(f64::total_cmp);
    let median = rates_following[rates_following.len() / 2];
    assert!(
        (median - lab.control.rate_hz).abs() <= 1.0,
        "median setpoint rate {median} Hz"
    );
    // The store recorded it too.
    let stored = http(addr, Method::GET, &format!("/api/v1/missions/{id}"), None).await;
    assert_eq!(stored["status"]["phase"], "completed", "{stored}");
    assert_eq!(stored["final"], true);
    // And the station its track, one record per control step, beside the tlog.
    let track = http(
        addr,
        Method::GET,
        &format!("/api/v1/missions/{id}/track?max_points=20000"),
        None,
    )
    .await;
    let samples = track["samples"].as_array().unwrap();
    assert_eq!(track["stride"], 1);
    assert_eq!(
        samples.len() as u64,
        track["total_samples"].as_u64().unwrap()
    );
    let following = samples.iter().filter(|s| s["phase"] == "following").count();
    let duration = stored["status"]["metrics"]["duration_s"].as_f64().unwrap();
    let expected = duration * lab.control.rate_hz;
    assert!(
        (following as f64 - expected).abs() <= 0.1 * expected + 2.0,
        "{following} following steps recorded in {duration} s"
    );
    assert_eq!(
        stored["status"]["metrics"]["samples"].as_u64().unwrap() as usize,
        following,
        "the metrics average the recorded steps"
    );
    for w in samples.windows(2) {
        assert!(
            w[1]["t_s"].as_f64() > w[0]["t_s"].as_f64(),
            "time goes forward"
        );
    }
    let files = skyhook::gateway::track::MissionFiles::of(&lab, &id);
    assert!(files.track.exists() && files.tlog.exists(), "{files:?}");
    let tlog = support::http(
        addr,
        Method::GET,
        &format!("/api/v1/missions/{id}/tlog"),
        None,
        true,
    )
    .await
    .expect(200);
    // The log still grows while the team settles into HOLD: the download is the bytes
    // written when it was asked for.
    let sent: u64 = tlog.headers["content-length"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let on_disk = std::fs::metadata(&files.tlog).unwrap().len();
    assert!(
        sent > 0 && sent <= on_disk,
        "{sent} bytes sent, {on_disk} on disk"
    );

    sim.stop();
    station.stop().await;
}
