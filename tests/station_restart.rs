//! The ground station process dies mid-flight (kill -9 of `skyhook serve` while following),
//! with the simulator as a process over UDP and the vision bridge (`skyhook bridge`) that
//! `serve` started in its own process group: the vehicles keep their vision, PX4's
//! offboard-loss failsafe holds the team in the air, the restarted station re-attaches to the
//! bridge, finds the team airborne and the mission `interrupted`, and the operator lands the
//! team through the API with no mission.

#[path = "common/sim_process.rs"]
mod sim_process;
#[path = "support/mod.rs"]
mod support;

use axum::http::Method;
use serde_json::{Value, json};
use sim_process::{firmware_sim_binary, lab_on_ports, write_config};
use skyhook::bridge::process::{Probe, probe};
use skyhook::demo::SimulatorProcess;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use support::TOKEN;

/// A `skyhook serve` process and its stderr lines.
struct Serve {
    child: Child,
    addr: std::net::SocketAddr,
    lines: mpsc::Receiver<String>,
}

impl Serve {
    fn start(config: &Path) -> Serve {
        let mut child = Command::new(env!("CARGO_BIN_EXE_skyhook"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["serve", "--config"])
            .arg(config)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("skyhook runs");
        let lines = sim_process::stderr_lines(&mut child);
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let addr = line
            .trim()
            .strip_prefix("serving on http://")
            .and_then(|s| s.strip_suffix('/'))
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
        Serve { child, addr, lines }
    }

    /// Every stderr line so far.
    fn stderr(&self) -> Vec<String> {
        self.lines.try_iter().collect()
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Kills the bridge left running for `data_dir` when the test ends, however it ends.
struct BridgeGuard(PathBuf);

impl Drop for BridgeGuard {
    fn drop(&mut self) {
        if let Ok(Probe::Running { pid: Some(pid) }) = probe(&self.0) {
            // SAFETY: kill(2) with a process id and a signal number.
            unsafe {
                libc::kill(pid as libc::pid_t, libc::SIGKILL);
            }
        }
    }
}

async fn call(
    addr: std::net::SocketAddr,
    method: Method,
    path: &str,
    body: Option<Value>,
) -> Value {
    let a = support::http(addr, method, path, body.as_ref(), true).await;
    assert!(a.status.is_success(), "{path}: {} {}", a.status, a.text);
    a.json
}

/// Polls `path` until `done` holds of its answer, within `timeout`; the last answer.
async fn poll(
    addr: std::net::SocketAddr,
    path: &str,
    timeout: Duration,
    what: &str,
    done: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let v = call(addr, Method::GET, path, None).await;
        if done(&v) {
            return v;
        }
        assert!(Instant::now() < deadline, "{what} within {timeout:?}: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn all_vehicles(v: &Value, pick: impl Fn(&Value) -> bool) -> bool {
    v["items"]
        .as_array()
        .is_some_and(|items| items.len() == 3 && items.iter().all(pick))
}

/// Flights on the wall clock with real-time processes: one at a time on a 2-core machine.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A ground mission flying the circle, with the station, the simulator (and the bridge) as
/// processes, caught in `following`.
struct Flight {
    _dir: tempfile::TempDir,
    data: PathBuf,
    config: PathBuf,
    sim: SimulatorProcess,
    serve: Serve,
    mission: String,
    bridge_pid: Option<u32>,
    /// Each vehicle's position when the flight was caught (m).
    held_at: Vec<[f64; 3]>,
}

fn positions(v: &Value) -> Vec<[f64; 3]> {
    v["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| serde_json::from_value(x["position_m"].clone()).expect("a position"))
        .collect()
}

/// Starts everything on ports from slot `slot`, plans and flies the circle from the floor,
/// and returns once it has followed for 2 s.
async fn fly_into_following(bridge: bool, slot: u16) -> Flight {
    let base = 20_000 + ((std::process::id() % 75) as u16 * 2 + slot) * 64;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let mut lab = lab_on_ports(base);
    lab.bridge.enabled = bridge;
    lab.mission.start = skyhook::config::MissionStart::Ground;
    lab.api.token = Some(TOKEN.into());
    lab.api.bind = ([127, 0, 0, 1], 0).into();
    lab.api.data_dir = data.display().to_string();
    lab.mission.tlog_dir = dir.path().join("logs").display().to_string();
    let config = write_config(&lab, &format!("restart-{slot}"));
    let sim_lab = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab.toml"));
    let sim = SimulatorProcess::start(&firmware_sim_binary(), &config, None, Some(sim_lab), None)
        .expect("firmware-sim starts");
    let serve = Serve::start(&config);
    let addr = serve.addr;
    let bridge_pid = match probe(&data).unwrap() {
        Probe::Running { pid: Some(pid) } => Some(pid),
        _ => None,
    };
    assert_eq!(
        bridge_pid.is_some(),
        bridge,
        "serve answered before its bridge ran"
    );
    poll(
        addr,
        "/api/v1/vehicles",
        Duration::from_secs(20),
        "connected",
        |v| all_vehicles(v, |x| x["link"] == "connected"),
    )
    .await;
    let example = call(addr, Method::GET, "/api/v1/examples/circle", None).await;
    let trajectory = call(addr, Method::POST, "/api/v1/trajectories", Some(example)).await;
    let queued = call(
        addr,
        Method::POST,
        "/api/v1/plans",
        Some(json!({"trajectory_id": trajectory["id"], "metric": "distance"})),
    )
    .await;
    let job = support::http_poll_job(addr, queued["id"].as_str().unwrap(), support::is_final)
        .await
        .json;
    assert_eq!(job["status"], "done", "{job}");
    let mission = call(
        addr,
        Method::POST,
        "/api/v1/missions",
        Some(json!({"plan_id": job["id"]})),
    )
    .await;
    let mission = mission["id"].as_str().unwrap().to_string();
    let path = format!("/api/v1/missions/{mission}");
    poll(addr, &path, Duration::from_secs(90), "following", |m| {
        let s = &m["status"];
        s["phase"] == "following" && s["progress_s"].as_f64().unwrap_or(0.0) > 2.0
    })
    .await;
    let held_at = positions(&call(addr, Method::GET, "/api/v1/vehicles", None).await);
    Flight {
        _dir: dir,
        data,
        config,
        sim,
        serve,
        mission,
        bridge_pid,
        held_at,
    }
}

impl Flight {
    /// kill -9 of the station, then `wait` for PX4's reaction: its offboard loss
    /// (COM_OF_LOSS_T, 1 s here) and failsafe. Longer than EKF2_NOAID_TOUT (5 s), after which a
    /// vehicle without vision has no position left.
    async fn kill_station(&mut self, wait: Duration) {
        self.serve.child.kill().unwrap();
        self.serve.child.wait().unwrap();
        assert!(self.sim.running(), "firmware-sim exited with the station");
        tokio::time::sleep(wait).await;
    }

    /// The station started again on the same configuration and data directory; the vehicles
    /// once heard.
    async fn restart(&mut self) -> Value {
        self.serve = Serve::start(&self.config);
        poll(
            self.serve.addr,
            "/api/v1/vehicles",
            Duration::from_secs(10),
            "heard",
            |v| all_vehicles(v, |x| x["link"] == "connected" && x["mode"].is_object()),
        )
        .await
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_station_dies_following_the_team_holds_on_the_bridges_vision_and_is_landed_after_restart()
 {
    let _one = ONE_AT_A_TIME.lock().await;
    let mut f = fly_into_following(true, 0).await;
    let _guard = BridgeGuard(f.data.clone());
    f.kill_station(Duration::from_secs(7)).await;
    assert_eq!(
        probe(&f.data).unwrap(),
        Probe::Running { pid: f.bridge_pid },
        "the bridge survives the station's death"
    );

    // The restarted station re-attaches to the same bridge and finds the team in the air,
    // where it was, each vehicle with a position from the bridge's vision.
    let vehicles = f.restart().await;
    let addr = f.serve.addr;
    assert_eq!(
        probe(&f.data).unwrap(),
        Probe::Running { pid: f.bridge_pid },
        "a second bridge was started"
    );
    let pos_horiz_rel = skyhook::gateway::health::EstimatorFlag::PosHorizRel.bit();
    for (v, was) in vehicles["items"].as_array().unwrap().iter().zip(&f.held_at) {
        assert_eq!(v["armed"], true, "{v}");
        assert_eq!(v["landed_state"], "in_air", "{v}");
        assert!(
            v["mode"]["mode"] == "position" || v["mode"]["mode"] == "hold",
            "PX4's offboard-loss action (COM_OBL_RC_ACT 0 or 5): {v}"
        );
        let flags = v["estimator"]["flags"]
            .as_u64()
            .expect("ESTIMATOR_STATUS heard") as u16;
        assert_ne!(
            flags & pos_horiz_rel,
            0,
            "still a position from vision: {v}"
        );
        let now: [f64; 3] = serde_json::from_value(v["position_m"].clone()).unwrap();
        let moved = (0..3)
            .map(|k| (now[k] - was[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(moved < 0.3, "held where it was: moved {moved:.3} m: {v}");
    }
    let path = format!("/api/v1/missions/{}", f.mission);
    let stored = call(addr, Method::GET, &path, None).await;
    assert_eq!(stored["status"]["phase"], "interrupted", "{stored}");
    let stderr = f.serve.stderr().join("\n");
    assert!(
        stderr.contains("re-attached to the running vision bridge"),
        "{stderr}"
    );

    // The operator lands the team through the API with no mission: a recovery mission adopts
    // the team as measured, brings it back to OFFBOARD and lands it.
    let landed = call(addr, Method::POST, "/api/v1/team/land", None).await;
    assert_eq!(landed["command"], "land", "{landed}");
    let recovery = landed["mission"].as_str().unwrap().to_string();
    assert_ne!(recovery, f.mission);
    let path = format!("/api/v1/missions/{recovery}");
    let done = poll(
        addr,
        &path,
        Duration::from_secs(120),
        "the recovery ends",
        |m| m["final"] == true,
    )
    .await;
    let status = &done["status"];
    assert_eq!(status["phase"], "completed", "{done}");
    let phases: Vec<&str> = status["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"]["kind"] == "phase_changed")
        .map(|e| e["event"]["to"].as_str().unwrap())
        .collect();
    let order = [
        "descend",
        "set_down",
        "release",
        "landing",
        "disarm",
        "completed",
    ];
    let mut at = 0;
    for p in &phases {
        if order.get(at) == Some(p) {
            at += 1;
        }
    }
    assert_eq!(at, order.len(), "phases {phases:?}");
    let times: Vec<String> = status["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"]["kind"] == "phase_changed")
        .map(|e| {
            format!(
                "{} {:.1}",
                e["event"]["to"],
                e["t_s"].as_f64().unwrap_or(f64::NAN)
            )
        })
        .collect();
    eprintln!("recovery: {}", times.join(", "));
    let vehicles = call(addr, Method::GET, "/api/v1/vehicles", None).await;
    for v in vehicles["items"].as_array().unwrap() {
        assert_eq!(v["armed"], false, "{v}");
        assert_eq!(v["landed_state"], "on_ground", "{v}");
    }
    // The first mission stays interrupted; the recovery is listed beside it.
    let first = call(
        addr,
        Method::GET,
        &format!("/api/v1/missions/{}", f.mission),
        None,
    )
    .await;
    assert_eq!(first["status"]["phase"], "interrupted", "{first}");
    f.sim.stop();
}

/// The control experiment: the same death without the bridge (the station forwarded vision
/// itself) leaves the vehicles without a position; the test above holds because of the bridge.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_the_bridge_the_stations_death_takes_the_vehicles_vision_with_it() {
    let _one = ONE_AT_A_TIME.lock().await;
    let mut f = fly_into_following(false, 1).await;
    f.kill_station(Duration::from_secs(7)).await;
    let vehicles = f.restart().await;
    let pos_horiz_rel = skyhook::gateway::health::EstimatorFlag::PosHorizRel.bit();
    let blind: Vec<&Value> = vehicles["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| {
            v["estimator"]["flags"]
                .as_u64()
                .is_none_or(|flags| flags as u16 & pos_horiz_rel == 0)
        })
        .collect();
    assert_eq!(
        blind.len(),
        3,
        "every vehicle lost its position: {vehicles}"
    );
    f.sim.stop();
}

/// A clean stop (SIGTERM) with nothing armed stops the bridge too: its lock released, its ports
/// free. (With a vehicle armed it would keep running: the flight above.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_clean_stop_with_nothing_armed_stops_the_bridge() {
    // The ports of the control flight's slot: one at a time.
    let _one = ONE_AT_A_TIME.lock().await;
    let base = 20_000 + ((std::process::id() % 75) as u16 * 2 + 1) * 64;
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let _guard = BridgeGuard(data.clone());
    let mut lab = lab_on_ports(base);
    lab.bridge.enabled = true;
    lab.api.token = Some(TOKEN.into());
    lab.api.bind = ([127, 0, 0, 1], 0).into();
    lab.api.data_dir = data.display().to_string();
    let config = write_config(&lab, "bridge-stop");
    let mut serve = Serve::start(&config);
    let Probe::Running { pid: Some(_) } = probe(&data).unwrap() else {
        panic!("no bridge running beside serve");
    };
    // SAFETY: kill(2) with a process id and a signal number.
    unsafe {
        libc::kill(serve.child.id() as libc::pid_t, libc::SIGTERM);
    }
    let status = serve.child.wait().unwrap();
    assert!(status.success(), "{status}: {:#?}", serve.stderr());
    assert_eq!(
        probe(&data).unwrap(),
        Probe::NotRunning,
        "{:#?}",
        serve.stderr()
    );
    std::net::UdpSocket::bind(lab.mocap.listen).expect("mocap.listen is free again");
    let log = std::fs::read_to_string(data.join("bridge.log")).unwrap();
    assert!(log.contains("stopped"), "{log}");
}
