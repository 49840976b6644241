//! The simulator as a separate process over UDP on loopback, for tests that want what a lab
//! would see.

#![allow(dead_code)]

use skyhook::config::Config;
use skyhook::demo::SimulatorProcess;
use skyhook::mechanics::Vec3;
use std::path::PathBuf;
use std::process::Command;

/// The `firmware-sim` binary built next to this test (same profile), built first if missing.
pub fn firmware_sim_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its path");
    // target/<profile>/deps/<test> -> target/<profile>/firmware-sim
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("a target directory");
    let bin = dir.join("firmware-sim");
    if !bin.exists() {
        let release = dir.ends_with("release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "-p", "firmware_sim", "--bin", "firmware-sim"]);
        if release {
            cmd.arg("--release");
        }
        let status = cmd
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building firmware-sim failed");
    }
    assert!(bin.exists(), "no firmware-sim at {}", bin.display());
    bin
}

/// The default lab on its own loopback ports (`base` + 0..2 for the ground station's vehicle
/// links, `base` + 40..42 for the vehicles, `base` + 50..52 for their vision-bridge instances,
/// `base` + 60 for motion capture, `base` + 61 for the bridge's relay to the station), so that
/// tests and a running demo do not collide.
pub fn lab_on_ports(base: u16) -> Config {
    let mut c = Config::default();
    for (i, v) in c.network.vehicles.iter_mut().enumerate() {
        v.listen = ([127, 0, 0, 1], base + i as u16).into();
        v.remote = ([127, 0, 0, 1], base + 40 + i as u16).into();
        v.vision_remote = Some(([127, 0, 0, 1], base + 50 + i as u16).into());
    }
    c.mocap.listen = ([127, 0, 0, 1], base + 60).into();
    c.bridge.station_mocap = ([127, 0, 0, 1], base + 61).into();
    c
}

/// Writes `config` as TOML to a temporary file.
pub fn write_config(config: &Config, name: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("skyhook-{name}-{}.toml", std::process::id()));
    std::fs::write(
        &path,
        toml::to_string(config).expect("the config serializes"),
    )
    .expect("writable temp dir");
    path
}

/// Starts `firmware-sim` hovering at `robots` with the lab config at `config_path` and the
/// realism of `config/sim-lab.toml` (the demo's own process wrapper: killed on drop).
pub fn start_sim_process(config_path: &std::path::Path, robots: &[Vec3]) -> SimulatorProcess {
    let robots: Vec<[f64; 3]> = robots.iter().map(|p| [p.x, p.y, p.z]).collect();
    let sim_lab = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim-lab.toml"));
    SimulatorProcess::start(
        &firmware_sim_binary(),
        config_path,
        Some(&robots),
        Some(sim_lab),
        None,
    )
    .expect("firmware-sim starts")
}

/// The lines `child` writes on its piped stderr, as they come (read on a thread of their own).
pub fn stderr_lines(child: &mut std::process::Child) -> std::sync::mpsc::Receiver<String> {
    use std::io::{BufRead, BufReader};
    let stderr = child.stderr.take().expect("stderr is piped");
    let (tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    lines
}
