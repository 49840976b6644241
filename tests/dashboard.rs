//! The dashboard in a real browser: the server (with the MissionControl TEST DOUBLE flying a
//! mission) is served on 127.0.0.1, Debian's headless Chromium loads `/`, and the DOM it
//! renders must show the vehicles and the mission phase from the telemetry websocket, i.e. the
//! JavaScript ran, took the token from the URL fragment and the websocket worked.
//!
//! Chromium is required, not optional: without it the test fails and says how to install it.
//! The same page during a real flight, in 3D and with its charts: tests/dashboard_live.rs.

#[path = "common/browser.rs"]
mod browser;
mod support;

use skyhook::gateway::gcs::{GcsKind, GcsStatus, KindCount};
use std::process::Stdio;
use std::sync::Arc;
use std::time::{Duration, Instant};
use support::*;

/// Runs headless Chromium on `url` and returns the DOM it dumps.
fn dump_dom(url: &str, budget_ms: u64) -> String {
    let profile = tempfile::tempdir().unwrap();
    let mut child = browser::chromium(profile.path())
        .arg(format!("--virtual-time-budget={budget_ms}"))
        .arg("--dump-dom")
        .arg(url)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start chromium");
    // Chromium must not hang the test suite.
    let deadline = Instant::now() + Duration::from_secs(90);
    loop {
        match child.try_wait().unwrap() {
            Some(_) => break,
            None if Instant::now() > deadline => {
                let _ = child.kill();
                panic!("chromium did not finish within 90 s");
            }
            None => std::thread::sleep(Duration::from_millis(50)),
        }
    }
    let out = child.wait_with_output().unwrap();
    let dom = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        dom.contains("</html>"),
        "chromium printed no DOM (status {}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    dom
}

/// The text of the element with `id` in `dom` (the first text after its opening tag).
fn text_of<'a>(dom: &'a str, id: &str) -> &'a str {
    let at = dom
        .find(&format!("id=\"{id}\""))
        .unwrap_or_else(|| panic!("no #{id} in the DOM"));
    let rest = &dom[at..];
    let start = rest.find('>').unwrap() + 1;
    let end = rest[start..].find('<').unwrap();
    &rest[start..start + end]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_shows_vehicles_and_mission_phase_from_live_telemetry() {
    let dir = tempfile::tempdir().unwrap();
    let control = DoubleControl::new();
    let server = skyhook::api::start(Arc::new(served_config(dir.path())), control.clone())
        .await
        .unwrap();
    let addr = server.local_addr();
    // Upload, plan and fly the line example through the API; the double then "flies" it.
    let (_, p, m) = fly_example(addr, "line").await;
    let plan_id = p.json["id"].as_str().unwrap().to_string();
    let mission_id = m.json["id"].as_str().unwrap().to_string();
    // 10 waypoints at 0.005 per snapshot and 20 Hz: following for 100 s, longer than the test.
    let flight = control.spawn_flight(20.0, 0.005);
    // A cone margin of its own: inside the guard band (below limits.cone_delta = 0.05) but
    // above failsafe.min_cone_margin, so the dashboard must show it as a warning only.
    // And a stock ground station attached through `[gcs] forward`, one of its disarms refused.
    control.publish_with(|t| {
        t.payload.cone_margin = Some(0.0437);
        t.gcs = vec![GcsStatus {
            address: "127.0.0.1:14550".into(),
            frames_forwarded: 4321,
            queue_dropped: 0,
            send_errors: 0,
            frames_received: 77,
            frames_rejected: 2,
            rate_limited: 5,
            unknown_target: 0,
            kinds: vec![
                KindCount {
                    kind: GcsKind::Read,
                    taken: 40,
                    refused: 0,
                },
                KindCount {
                    kind: GcsKind::Disarm,
                    taken: 0,
                    refused: 1,
                },
            ],
        }];
    });

    let url = format!("http://{addr}/#token={TOKEN}");
    let dom = tokio::task::spawn_blocking(move || dump_dom(&url, 8000))
        .await
        .unwrap();
    flight.abort();
    server.stop().await.unwrap();

    // The websocket opened and frames arrived.
    assert!(
        dom.contains("id=\"ws-state\" class=\"pill\" data-state=\"open\""),
        "{dom}"
    );
    let frames: u64 = text_of(&dom, "frame-count").parse().unwrap();
    assert!(frames >= 1, "{frames} frames");
    // The vehicle table rows come from the telemetry's registry.
    for sys in 1..=3 {
        assert!(dom.contains(&format!("data-system-id=\"{sys}\"")), "{dom}");
    }
    assert_eq!(dom.matches("<td>OFFBOARD</td>").count(), 3, "{dom}");
    assert!(dom.contains(">87 %<"), "{dom}");
    assert!(dom.contains("data-link=\"connected\""), "{dom}");
    // The mission panel shows the live phase and metrics of the mission flown.
    assert_eq!(text_of(&dom, "mission-phase"), "following", "{dom}");
    assert_eq!(text_of(&dom, "mission-id"), mission_id);
    assert_eq!(text_of(&dom, "m-robot"), "0.095");
    assert_eq!(text_of(&dom, "cone-margin"), "0.044", "{dom}");
    assert!(
        dom.contains("id=\"cone-margin\" class=\"value warn\""),
        "the shown margin is not marked as inside the guard band: {dom}"
    );
    // The attached ground station's row: its counters, its refused disarm marked.
    assert!(dom.contains("data-gcs=\"127.0.0.1:14550\""), "{dom}");
    assert!(dom.contains(">4321<") && dom.contains(">77<"), "{dom}");
    assert!(
        dom.contains("data-field=\"refused\" title=\"disarm: 1\" class=\"num warn\">1<")
            || dom.contains("class=\"num warn\" data-field=\"refused\" title=\"disarm: 1\">1<"),
        "{dom}"
    );
    // The dashboard fetched the mission's plan to draw the planned robot paths.
    assert_eq!(text_of(&dom, "plan-id"), plan_id, "{dom}");
    // The examples came from the API.
    assert!(dom.contains("circle (33 waypoints)"), "{dom}");
}
