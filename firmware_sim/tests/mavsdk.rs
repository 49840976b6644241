//! MAVSDK, a stock ground-station library, against the standalone binary: `firmware-sim
//! --scenario hover` must give the native Python binding (`pip install mavsdk`, version 4)
//! attitude, position_velocity_ned and the flight mode (tests/mavsdk_smoke.py). Skipped, with
//! the reason printed, when python3 or mavsdk is not installed.

use std::net::UdpSocket;
use std::path::Path;
use std::process::{Command, Stdio};

/// The script's exit status when mavsdk is not importable.
const SKIP: i32 = 77;

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn mavsdk_gets_attitude_position_and_flight_mode_from_a_standalone_hover() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavsdk_smoke.py");
    let probe = Command::new("python3").arg("--version").output();
    if probe.is_err() {
        println!("skipping: python3 is not installed");
        return;
    }
    // Ports of our own: vehicle i listens on `remote`, sends to the ground station at `listen`.
    let ports: Vec<(u16, u16)> = (0..3).map(|_| (free_port(), free_port())).collect();
    let mut lab = String::new();
    for (i, (gs, vehicle)) in ports.iter().enumerate() {
        lab += &format!(
            "[[network.vehicles]]\nsystem_id = {}\nlisten = \"127.0.0.1:{gs}\"\nremote = \"127.0.0.1:{vehicle}\"\n\n",
            i + 1
        );
    }
    lab += &format!("[mocap]\nlisten = \"127.0.0.1:{}\"\n", free_port());
    let dir = std::env::temp_dir().join(format!("firmware-sim-mavsdk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let lab_path = dir.join("lab.toml");
    std::fs::write(&lab_path, lab).unwrap();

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
        .arg(format!("udpin://127.0.0.1:{}", ports[0].0))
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
