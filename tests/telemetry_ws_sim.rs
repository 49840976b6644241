//! The telemetry websocket during a real mission: the simulator core in this process (on its
//! own thread, real time, UDP on loopback), the real gateway, the real API; a websocket client
//! reads the vehicles, the payload and the mission's phases while the team flies.

#[path = "common/lockstep.rs"]
mod lockstep;
#[path = "common/sim_process.rs"]
mod sim_process;
#[path = "support/mod.rs"]
mod support;

use axum::http::Method;
use firmware_sim::runner::{Endpoints, RunOptions, run_realtime};
use firmware_sim::{Scenario, Sim};
use futures_util::StreamExt;
use lockstep::{lab_sim, start_of};
use serde_json::{Value, json};
use sim_process::lab_on_ports;
use skyhook::gateway::mission::MissionControl;
use skyhook::gateway::runtime::start_udp;
use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn telemetry_streams_while_the_team_flies() {
    let base = 40_000 + (std::process::id() % 300) as u16 * 64;
    let mut lab = lab_on_ports(base);
    let dir = tempfile::tempdir().unwrap();
    lab.api.data_dir = dir.path().join("data").display().to_string();
    lab.mission.tlog_dir = dir.path().join("logs").display().to_string();
    lab.api.bind = "127.0.0.1:0".parse().unwrap();
    lab.api.token = Some(TOKEN.into());
    let lab = Arc::new(lab);

    let (gateway, gateway_thread) = start_udp(lab.clone()).unwrap();
    let server = skyhook::api::start(lab.clone(), Arc::new(gateway.clone()))
        .await
        .unwrap();
    let addr = server.local_addr();

    // Plan the 120 deg turn (two waypoints, short) through the API.
    let example = http(addr, Method::GET, "/api/v1/examples/rotate120", None).await;
    let trajectory = http(addr, Method::POST, "/api/v1/trajectories", Some(example)).await;
    let planned = http(
        addr,
        Method::POST,
        "/api/v1/plans",
        Some(json!({"trajectory_id": trajectory["id"], "metric": "distance"})),
    )
    .await;
    let plan: skyhook::planning::Plan = serde_json::from_value(planned["plan"].clone()).unwrap();

    // The simulator in this process, hovering at the plan's start, over UDP in real time.
    let stop = Arc::new(AtomicBool::new(false));
    let sim_thread = {
        let lab = lab.clone();
        let stop = stop.clone();
        let robots = start_of(&plan);
        std::thread::spawn(move || {
            let cfg = lab_sim();
            let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots)).unwrap();
            let endpoints = Endpoints::from_configs(&lab, &cfg, 3);
            let options = RunOptions {
                status_period_s: 0.0,
                ..RunOptions::default()
            };
            run_realtime(&mut sim, &endpoints, &options, &stop, |_| {}).unwrap();
        })
    };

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
    // The store recorded it too.
    let stored = http(addr, Method::GET, &format!("/api/v1/missions/{id}"), None).await;
    assert_eq!(stored["status"]["phase"], "completed", "{stored}");
    assert_eq!(stored["final"], true);

    stop.store(true, Ordering::SeqCst);
    sim_thread.join().unwrap();
    server.stop().await.unwrap();
    gateway.stop();
    gateway_thread.join().unwrap();
    let _ = gateway.telemetry();
}
