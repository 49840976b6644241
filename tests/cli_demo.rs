//! `skyhook demo --exit-after --json`: the README's main command end to end (simulator process,
//! gateway, API), on its own ports, flying the short 120 deg turn from the floor to the floor;
//! and no orphans: SIGTERM (and SIGINT, SIGHUP) stop the demo and its simulator, and even
//! SIGKILL of the demo takes the simulator with it, leaving every port free.

#[path = "common/sim_process.rs"]
mod sim_process;

use serde_json::Value;
use sim_process::{firmware_sim_binary, lab_on_ports, write_config};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

#[test]
fn the_demo_flies_and_prints_its_summary_as_json() {
    // The demo finds firmware-sim next to its own executable.
    let sim = firmware_sim_binary();
    let skyhook = std::path::PathBuf::from(env!("CARGO_BIN_EXE_skyhook"));
    assert_eq!(
        sim.parent(),
        skyhook.parent(),
        "both binaries in one target directory"
    );
    let dir = tempfile::tempdir().unwrap();
    let base = 50_000 + (std::process::id() % 200) as u16 * 64;
    let mut lab = lab_on_ports(base);
    lab.mission.tlog_dir = dir.path().join("logs").display().to_string();
    let config = write_config(&lab, "demo");
    let out = Command::new(&skyhook)
        .args(["demo", "--example", "rotate120", "--exit-after", "--json"])
        .arg("--config")
        .arg(&config)
        .arg("--sim")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab.toml"))
        .args(["--bind", "127.0.0.1:0"])
        .arg("--data-dir")
        .arg(dir.path().join("data"))
        .output()
        .expect("skyhook runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}\n{stderr}", out.status);
    let summary: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(summary["phase"], "completed", "{summary}");
    for key in [
        "robot_rms_m",
        "payload_com_rms_m",
        "payload_orientation_rms_deg",
        "min_cone_margin",
        "max_tension_n",
        "setpoint_hz",
        "duration_s",
        "tlog",
    ] {
        assert!(!summary[key].is_null(), "missing {key}: {summary}");
    }
    assert_eq!(summary["setpoint_hz"].as_array().unwrap().len(), 3);
    // From the floor to the floor: the phases in order from 0 s, every vehicle disarmed, the
    // payload set down at the last waypoint.
    let phases: Vec<&str> = summary["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        phases,
        [
            "preflight",
            "arming",
            "takeoff",
            "tension",
            "lift",
            "climb",
            "following",
            "descend",
            "set_down",
            "release",
            "landing",
            "disarm",
            "completed"
        ],
        "{summary}"
    );
    let times: Vec<f64> = summary["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["t_s"].as_f64().unwrap())
        .collect();
    assert_eq!(times[0], 0.0);
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    assert_eq!(summary["all_disarmed"], true, "{summary}");
    assert_eq!(
        summary["payload_final_position"].as_array().unwrap().len(),
        3
    );
    let error = summary["payload_final_error_m"].as_f64().unwrap();
    assert!(error < 0.1, "set down {error} m from the last waypoint");
    let tlog = summary["tlog"].as_str().unwrap();
    let records = skyhook::link::tlog::read_tlog_file(tlog, 0).expect("the demo's tlog parses");
    assert!(records.len() > 500);
    // Progress went to stderr, naming the dashboard.
    assert!(stderr.contains("dashboard: http://127.0.0.1:"), "{stderr}");
    std::fs::remove_file(&config).ok();
}

/// A demo started on its own ports, with its stderr lines.
struct RunningDemo {
    child: Child,
    lines: mpsc::Receiver<String>,
    base: u16,
    api: Option<std::net::SocketAddr>,
    _dir: tempfile::TempDir,
    config: std::path::PathBuf,
}

impl RunningDemo {
    /// `skyhook demo` flying the circle on ports from `base`, its API on an ephemeral port.
    fn start(base: u16, name: &str) -> RunningDemo {
        firmware_sim_binary();
        let dir = tempfile::tempdir().unwrap();
        let mut lab = lab_on_ports(base);
        lab.mission.tlog_dir = dir.path().join("logs").display().to_string();
        let config = write_config(&lab, name);
        let mut child = Command::new(env!("CARGO_BIN_EXE_skyhook"))
            .args(["demo", "--exit-after", "--json", "--config"])
            .arg(&config)
            .arg("--sim")
            .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab.toml"))
            .args(["--bind", "127.0.0.1:0", "--data-dir"])
            .arg(dir.path().join("data"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("skyhook runs");
        let lines = sim_process::stderr_lines(&mut child);
        RunningDemo {
            child,
            lines,
            base,
            api: None,
            _dir: dir,
            config,
        }
    }

    /// Waits for a stderr line containing `needle` (noting the API's address on the way).
    fn wait_for(&mut self, needle: &str) {
        let deadline = Instant::now() + Duration::from_secs(120);
        let mut seen = Vec::new();
        while Instant::now() < deadline {
            let Ok(line) = self.lines.recv_timeout(Duration::from_millis(200)) else {
                if let Ok(Some(status)) = self.child.try_wait() {
                    panic!("the demo exited ({status}) before {needle:?}: {seen:#?}");
                }
                continue;
            };
            if let Some(rest) = line.strip_prefix("dashboard: http://") {
                self.api = rest.split('/').next().and_then(|a| a.parse().ok());
            }
            let found = line.contains(needle);
            seen.push(line);
            if found {
                return;
            }
        }
        panic!("no {needle:?} within 120 s: {seen:#?}");
    }

    /// The ports the demo and its simulator bind: the ground station's vehicle links and motion
    /// capture, the simulated vehicles' links and vision instances (see `lab_on_ports`).
    fn udp_ports(&self) -> Vec<u16> {
        let b = self.base;
        vec![
            b,
            b + 1,
            b + 2,
            b + 40,
            b + 41,
            b + 42,
            b + 50,
            b + 51,
            b + 52,
            b + 60,
        ]
    }
}

/// Process ids and states of the children of `parent` (from /proc).
fn children_of(parent: u32) -> Vec<(u32, char, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Some((comm, state, ppid)) = stat(pid) else {
            continue;
        };
        if ppid == parent {
            out.push((pid, state, comm));
        }
    }
    out
}

/// (command name, state, parent pid) of `pid`, if it exists.
fn stat(pid: u32) -> Option<(String, char, u32)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let comm = text[open + 1..close].to_string();
    let mut rest = text[close + 1..].split_whitespace();
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    Some((comm, state, ppid))
}

/// True once `pid` no longer runs (gone, or a zombie waiting for whoever inherited it).
fn dead(pid: u32) -> bool {
    stat(pid).is_none_or(|(_, state, _)| state == 'Z' || state == 'X')
}

fn wait_until(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !done() {
        assert!(Instant::now() < deadline, "{what} within {limit:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Starts a demo, waits for its simulator, signals the demo; checks that the simulator is gone
/// and every port is free afterwards.
fn signal_leaves_nothing_behind(signal: libc::c_int, base: u16, name: &str) {
    let mut demo = RunningDemo::start(base, name);
    demo.wait_for("vehicles connected");
    let sims: Vec<u32> = children_of(demo.child.id())
        .into_iter()
        .filter(|(_, _, comm)| comm.starts_with("firmware-sim"))
        .map(|(pid, _, _)| pid)
        .collect();
    assert_eq!(sims.len(), 1, "one simulator child: {sims:?}");
    let sim = sims[0];
    // SAFETY: kill(2) on our own child, not yet reaped.
    assert_eq!(
        unsafe { libc::kill(demo.child.id() as libc::pid_t, signal) },
        0
    );
    let signalled = Instant::now();
    let mut status = None;
    wait_until("the demo exits", Duration::from_secs(30), || {
        status = demo.child.try_wait().unwrap();
        status.is_some()
    });
    let status = status.unwrap();
    let exited = signalled.elapsed();
    if signal != libc::SIGKILL {
        // Its own orderly stop (an error: the mission did not end), the simulator stopped and
        // reaped before it exited.
        assert_eq!(status.code(), Some(2), "{status}");
        assert!(
            dead(sim),
            "firmware-sim {sim} still runs after the demo exited"
        );
        // Its last words name the signal (stderr closes once the demo and simulator are gone).
        let mut said = Vec::new();
        while let Ok(line) = demo.lines.recv_timeout(Duration::from_secs(5)) {
            said.push(line);
        }
        assert!(
            said.iter().any(|l| l.contains("stopped by SIG")),
            "no word of the signal: {said:#?}"
        );
    }
    wait_until(
        "the simulator dies with its parent",
        Duration::from_secs(10),
        || dead(sim),
    );
    let sim_gone = signalled.elapsed();
    for port in demo.udp_ports() {
        std::net::UdpSocket::bind(("127.0.0.1", port))
            .unwrap_or_else(|e| panic!("UDP port {port} is still taken: {e}"));
    }
    let api = demo.api.expect("the demo printed its dashboard address");
    std::net::TcpListener::bind(api).unwrap_or_else(|e| panic!("API port {api} still taken: {e}"));
    println!(
        "{name}: the demo exited {exited:?} after the signal ({status}), its simulator was \
         gone after {sim_gone:?}; every port free"
    );
    std::fs::remove_file(&demo.config).ok();
}

fn port_base(slot: u16) -> u16 {
    // Below the other process tests' ranges (udp_loop from 30_000, telemetry_ws_sim from 40_000,
    // the JSON demo from 50_000).
    20_000 + (std::process::id() % 75) as u16 * 128 + slot * 16
}

#[test]
fn sigterm_sigint_and_sighup_stop_the_demo_and_its_simulator() {
    for (k, (signal, name)) in [
        (libc::SIGTERM, "sigterm"),
        (libc::SIGINT, "sigint"),
        (libc::SIGHUP, "sighup"),
    ]
    .into_iter()
    .enumerate()
    {
        signal_leaves_nothing_behind(signal, port_base(k as u16), name);
    }
}

#[test]
fn the_simulator_dies_with_a_demo_killed_by_sigkill() {
    signal_leaves_nothing_behind(libc::SIGKILL, port_base(3), "sigkill");
}
