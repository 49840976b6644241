//! `skyhook demo --exit-after --json`: the README's main command end to end (simulator process,
//! gateway, API), on its own ports, flying the short 120 deg turn from the floor to the floor.

#[path = "common/sim_process.rs"]
mod sim_process;

use serde_json::Value;
use sim_process::{firmware_sim_binary, lab_on_ports, write_config};
use std::process::Command;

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
