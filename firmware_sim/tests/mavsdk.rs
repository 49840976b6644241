//! MAVSDK, a stock ground-station library, against the standalone binary: `firmware-sim
//! --scenario hover` must give the native Python binding (`pip install mavsdk`, version 4)
//! attitude, position_velocity_ned and the flight mode (tests/mavsdk_smoke.py). Skipped, with
//! the reason printed, when python3 or mavsdk is not installed.

use std::net::SocketAddr;
use std::path::Path;
use std::process::{Command, Stdio};

mod udp;
use udp::{free_port, lab_file};

/// The script's exit status when mavsdk is not importable.
const SKIP: i32 = 77;

#[test]
fn mavsdk_gets_attitude_position_and_flight_mode_from_a_standalone_hover() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavsdk_smoke.py");
    let probe = Command::new("python3").arg("--version").output();
    if probe.is_err() {
        println!("skipping: python3 is not installed");
        return;
    }
    // Free ports for MAVSDK to bind (vehicle i's ground station) and for the vehicles.
    let gs: Vec<SocketAddr> = (0..3)
        .map(|_| SocketAddr::from(([127, 0, 0, 1], free_port())))
        .collect();
    let vehicles: Vec<u16> = (0..3).map(|_| free_port()).collect();
    let mocap = SocketAddr::from(([127, 0, 0, 1], free_port()));
    let dir = std::env::temp_dir().join(format!("firmware-sim-mavsdk-{}", std::process::id()));
    let lab_path = lab_file(&dir, &gs, &vehicles, mocap);

    let mut sim = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .arg("--config")
        .arg(&lab_path)
        .args(["--scenario", "hover", "--duration", "60", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = Command::new("python3")
        .arg(&script)
        .arg("--url")
        .arg(format!("udpin://{}", gs[0]))
        .args(["--timeout", "20"])
        .output()
        .unwrap();
    let _ = sim.kill();
    let _ = sim.wait();
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    if out.status.code() == Some(SKIP) {
        println!("skipping: {}", stdout.trim());
        return;
    }
    assert!(
        out.status.success(),
        "mavsdk_smoke.py failed ({:?}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    for key in [
        "attitude_deg",
        "position_ned_m",
        "\"flight_mode\": \"HOLD\"",
    ] {
        assert!(stdout.contains(key), "{key} missing:\n{stdout}");
    }
}
