//! The dashboard in headless Chromium during a real flight: the simulator core in this process
//! (its own thread, real time, UDP on loopback, the lab's realism), the real gateway and API.
//! The page plans the `line` example through its own form (plan preview charted), flies it
//! with its Fly button, and must show:
//! - the 3D scene: a WebGL canvas that is not blank (its pixels read back, the vehicles'
//!   colours found), while flying and while replaying;
//! - every chart with data points (live), the vehicles' landed state and commanded setpoints;
//! - the completed mission in `#missions`, newest first, which replays on a click: the slider
//!   moves the scene through the recorded track and the charts show the whole mission;
//! - no uncaught exception or console error.
//!
//! Screenshots are left in the target directory (`target/tmp/dashboard-*.png`).

#[path = "common/browser.rs"]
mod browser;
#[path = "common/live.rs"]
mod live;
#[path = "common/lockstep.rs"]
mod lockstep;
#[path = "common/sim_process.rs"]
mod sim_process;
#[path = "support/mod.rs"]
mod support;

use axum::http::Method;
use browser::{Browser, artifact};
use live::{LiveSim, LiveStation};
use lockstep::{plan_example, start_of};
use serde_json::Value;
use skyhook::planning::Metric;
use std::time::{Duration, Instant};
use support::TOKEN;

const WIDTH: u32 = 1600;
const HEIGHT: u32 = 1000;

/// Counts the pixels of the scene's WebGL canvas (read back: the renderer keeps its drawing
/// buffer): how many differ from the background, how many distinct colours, and how many are
/// each vehicle's colour (their bodies are unlit, so exactly it, give or take antialiasing).
const SCENE_PIXELS: &str = r#"(() => {
  const c = document.querySelector('#scene3d canvas');
  if (!c || !c.getContext('webgl2') && !c.getContext('webgl')) return null;
  const g = document.createElement('canvas');
  g.width = c.width; g.height = c.height;
  const x = g.getContext('2d');
  x.drawImage(c, 0, 0);
  const d = x.getImageData(0, 0, g.width, g.height).data;
  const robots = [[0xd1, 0x49, 0x5b], [0x2e, 0x86, 0xab], [0x3c, 0x9d, 0x4e]];
  const near = (i, c) => Math.abs(d[i] - c[0]) + Math.abs(d[i + 1] - c[1]) + Math.abs(d[i + 2] - c[2]) <= 12;
  let other = 0; const colours = new Set(); const robot = [0, 0, 0];
  for (let i = 0; i < d.length; i += 4) {
    if (!near(i, [0xf7, 0xf8, 0xfa])) other++;
    colours.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    robots.forEach((r, k) => { if (near(i, r)) robot[k]++; });
  }
  return { width: g.width, height: g.height, other, colours: colours.size, robot };
})()"#;

/// `data-points` of every `.chart` under `container`, by chart id.
fn chart_points(container: &str) -> String {
    format!(
        "Object.fromEntries([...document.querySelectorAll('{container} .chart')]\
         .map(c => [c.dataset.chart, Number(c.dataset.points)]))"
    )
}

/// Every chart under `container` has points (and there are `n` of them).
fn charts_have_points(container: &str, n: usize) -> String {
    format!(
        "(() => {{ const p = Object.values({}); return p.length === {n} && p.every(v => v > 0); }})()",
        chart_points(container)
    )
}

fn assert_scene_drawn(pixels: &Value, when: &str) {
    let total = pixels["width"].as_f64().unwrap() * pixels["height"].as_f64().unwrap();
    let other = pixels["other"].as_f64().unwrap();
    assert!(total > 100_000.0, "{when}: canvas too small: {pixels}");
    assert!(other / total > 0.02, "{when}: the scene is blank: {pixels}");
    assert!(pixels["colours"].as_u64().unwrap() > 50, "{when}: {pixels}");
    for (k, n) in pixels["robot"].as_array().unwrap().iter().enumerate() {
        assert!(
            n.as_u64().unwrap() >= 15,
            "{when}: vehicle {} not drawn: {pixels}",
            k + 1
        );
    }
}

/// Sets a form control's value the way a user does (an `input` event).
fn set_value(id: &str, value: &str) -> String {
    format!(
        "(() => {{ const e = document.getElementById('{id}'); e.value = '{value}'; \
         e.dispatchEvent(new Event('input')); e.dispatchEvent(new Event('change')); return e.value; }})()"
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_flies_a_mission_in_3d_charts_it_and_replays_it() {
    // The ports of telemetry_ws_sim.rs shifted by 32: the two never collide.
    let base = 40_032 + (std::process::id() % 300) as u16 * 64;
    let station = LiveStation::start(base, TOKEN).await;
    let (lab, addr) = (station.lab.clone(), station.addr);

    // The page will plan `line` with the configuration's defaults: the same plan as this one
    // (the planner is seeded), so the simulator hovers at its start.
    let plan = plan_example(&lab, "line", Metric::Distance);
    let sim = LiveSim::hover(lab.clone(), start_of(&plan));
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let v = support::http(addr, Method::GET, "/api/v1/vehicles", None, true).await;
        let items = v.json["items"].as_array().cloned().unwrap_or_default();
        if items.len() == 3 && items.iter().all(|v| v["link"] == "connected") {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "vehicles not connected: {}",
            v.text
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }

    let page = Browser::launch(WIDTH, HEIGHT).await;
    page.navigate(&format!("http://{addr}/#token={TOKEN}"))
        .await;
    let long = Duration::from_secs(60);
    page.wait_for(
        "the configuration and the examples loaded",
        "document.getElementById('team-size').textContent === '3' && \
         !!document.querySelector('#example option[value=line]') && \
         [...document.querySelectorAll('#vehicle-command-target option')].map(o => o.value) \
           .join() === '1,2,3'",
        long,
        "document.getElementById('error').textContent",
    )
    .await;

    // Plan through the page: the preview is charted before flying.
    page.eval(&set_value("example", "line")).await;
    page.eval("document.getElementById('example-load').click()")
        .await;
    page.wait_for(
        "the example in the form",
        "document.getElementById('trajectory').value.includes('waypoints')",
        long,
        "document.getElementById('trajectory').value",
    )
    .await;
    page.eval("document.getElementById('plan').click()").await;
    page.wait_for(
        "the plan and its preview",
        &format!(
            "!document.getElementById('fly').disabled && {}",
            charts_have_points("#plan-charts", 3)
        ),
        Duration::from_secs(120),
        &chart_points("#plan-charts"),
    )
    .await;
    let preview = page.eval(&chart_points("#plan-charts")).await;
    let waypoints = plan.waypoints.len() as u64;
    assert_eq!(preview["plan-cone"], waypoints, "{preview}");
    assert_eq!(preview["plan-tensions"], 3 * waypoints, "{preview}");
    let plan_id = page
        .eval("document.getElementById('plan-id').textContent")
        .await;

    // Fly with the page's button; watch it live.
    page.eval("document.getElementById('fly').click()").await;
    page.wait_for(
        "the mission following, every live chart with points",
        &format!(
            "document.getElementById('mission-phase').textContent === 'following' && {}",
            charts_have_points("#charts", 6)
        ),
        long,
        &format!(
            "[document.getElementById('mission-phase').textContent, {}]",
            chart_points("#charts")
        ),
    )
    .await;
    // Some seconds into the flight: the signals have history, the scene moves.
    tokio::time::sleep(Duration::from_secs(12)).await;
    let live = page.eval(&chart_points("#charts")).await;
    println!("live charts: {live}");
    for (chart, n) in live.as_object().unwrap() {
        assert!(n.as_u64().unwrap() >= 50, "{chart}: {live}");
    }
    let vehicles = page
        .eval(
            "[...document.querySelectorAll('#vehicles tbody tr')].map(r => \
             [r.querySelector('[data-field=landed]').textContent, \
              r.querySelector('[data-field=commanded]').textContent])",
        )
        .await;
    println!("vehicles: {vehicles}");
    for row in vehicles.as_array().unwrap() {
        assert_eq!(row[0], "in air", "{vehicles}");
        assert!(row[1].as_str().unwrap().ends_with('%'), "{vehicles}");
    }
    let pixels = page.eval(SCENE_PIXELS).await;
    println!("scene while flying: {pixels}");
    assert_scene_drawn(&pixels, "flying");
    let bytes = page
        .screenshot(&artifact("dashboard-flight.png"), WIDTH, HEIGHT, 0.75)
        .await;
    println!(
        "screenshot {} ({bytes} bytes)",
        artifact("dashboard-flight.png").display()
    );

    // The end: the mission is the newest row of #missions, completed.
    page.wait_for(
        "the mission completed and listed",
        "(() => { const r = document.querySelector('#missions tbody tr'); \
         return document.getElementById('mission-phase').textContent === 'completed' && \
         r && r.dataset.phase === 'completed' && \
         r.dataset.missionId === document.getElementById('mission-id').textContent; })()",
        Duration::from_secs(180),
        "[document.getElementById('mission-phase').textContent, \
          document.querySelector('#missions tbody').textContent]",
    )
    .await;
    let mission_id = page
        .eval("document.getElementById('mission-id').textContent")
        .await;
    // After the mission the charts hold all of it (the rolling window is gone).
    let whole = page.eval(&chart_points("#charts")).await;
    let stored = support::http(
        addr,
        Method::GET,
        &format!("/api/v1/missions/{}", mission_id.as_str().unwrap()),
        None,
        true,
    )
    .await
    .expect(200);
    assert_eq!(stored.json["plan_id"], plan_id);

    // Replay it: a click on its row, then the slider to the middle.
    page.eval("document.querySelector('#missions tbody tr').click()")
        .await;
    page.wait_for(
        "the replay loaded",
        "document.getElementById('scene3d').dataset.mode === 'replay' && \
         !document.getElementById('replay').disabled",
        long,
        "document.getElementById('replay-time').textContent",
    )
    .await;
    let max: u64 = page
        .eval("Number(document.getElementById('replay').max)")
        .await
        .as_u64()
        .unwrap();
    let total = page
        .eval(&format!(
            "fetch('/api/v1/missions/{}/track?max_points=3000', {{headers: {{Authorization: 'Bearer {TOKEN}'}}}}).then(r => r.json()).then(t => t.samples.length)",
            mission_id.as_str().unwrap()
        ))
        .await;
    assert_eq!(max + 1, total.as_u64().unwrap(), "slider over every sample");
    assert!(max > 100, "{max} samples");
    let middle = max / 2;
    page.eval(&set_value("replay", &middle.to_string())).await;
    page.wait_for(
        "the scene at the slider's sample",
        &format!("document.getElementById('scene3d').dataset.replayIndex === '{middle}'"),
        long,
        "document.getElementById('scene3d').dataset.replayIndex",
    )
    .await;
    let replay_time = page
        .eval("document.getElementById('replay-time').textContent")
        .await;
    assert!(
        replay_time.as_str().unwrap().contains("(following)"),
        "{replay_time}"
    );
    let replayed = page.eval(&chart_points("#charts")).await;
    println!("whole mission live {whole}, replayed {replayed}");
    for (chart, n) in replayed.as_object().unwrap() {
        assert!(n.as_u64().unwrap() > 0, "{chart}: {replayed}");
    }
    let pixels = page.eval(SCENE_PIXELS).await;
    println!("scene while replaying: {pixels}");
    assert_scene_drawn(&pixels, "replaying");
    page.screenshot(&artifact("dashboard-replay.png"), WIDTH, HEIGHT, 0.75)
        .await;

    // The vehicle command bar: HOLD on vehicle 2 of the team holding in the air. The operator
    // confirms once; the interlock refuses (409, needs force) and the page asks again; the
    // operator declines, so nothing is sent and the page says why.
    page.eval(
        "window.confirmed = []; window.confirm = (m) => { confirmed.push(m); return confirmed.length === 1; }; \
         document.getElementById('vehicle-command-target').value = '2'; \
         document.querySelector('#vehicle-command button[data-command=hold]').click()",
    )
    .await;
    page.wait_for(
        "the interlock's answer on the page",
        "document.getElementById('vehicle-command-result').dataset.outcome === 'refused' && \
         window.confirmed.length === 2 && /force/.test(window.confirmed[1])",
        long,
        "JSON.stringify([document.getElementById('vehicle-command-result').textContent, window.confirmed])",
    )
    .await;

    // The team bar: resume and land only answer a hold in the air (this mission has ended);
    // the emergency stop asks twice and sends nothing unless the word is typed, then reaches
    // every armed vehicle of the team hovering in HOLD.
    let disabled = page
        .eval("[document.getElementById('team-resume').disabled, document.getElementById('team-land').disabled]")
        .await;
    assert_eq!(disabled, serde_json::json!([true, true]));
    page.eval(
        "window.confirm = () => true; window.prompt = () => 'no'; \
         document.getElementById('team-terminate').click()",
    )
    .await;
    page.wait_for(
        "the declined emergency stop",
        "document.getElementById('team-command-result').textContent === 'emergency stop: not sent'",
        long,
        "document.getElementById('team-command-result').textContent",
    )
    .await;
    page.eval(
        "window.prompt = () => 'TERMINATE'; document.getElementById('team-terminate').click()",
    )
    .await;
    page.wait_for(
        "every vehicle's answer to the emergency stop",
        "document.getElementById('team-command-result').textContent === \
         'emergency stop: 1: accepted, 2: accepted, 3: accepted'",
        long,
        "document.getElementById('team-command-result').textContent",
    )
    .await;
    assert!(
        page.problems().is_empty(),
        "the page reported {:?}",
        page.problems()
    );

    drop(page);
    sim.stop();
    station.stop().await;
}
