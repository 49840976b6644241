//! A stock ground station beside the station (issue 29): pymavlink acting as QGroundControl
//! (system 255, component 190, `tests/data/gcs_peer.py`) attached through `[gcs] forward` to
//! the lockstep loop, paced near real time so that the peer's answers arrive during the
//! flight. It hears the three vehicles' heartbeats (and never the station's own frames), its
//! parameter read is answered, and its disarm of vehicle 1 and LAND of vehicle 3 during the
//! mission are refused by the operator API's interlock with COMMAND_ACK DENIED and a
//! STATUSTEXT, while the mission completes. Without Python's pymavlink the test is skipped
//! with a message, except with `CI=true`, where it fails.

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, lab_sim, plan_example, start_of};
use skyhook::config::Config;
use skyhook::gateway::gcs::{GcsKind, KindCount};
use skyhook::gateway::mission::MissionPhase;
use skyhook::link::common::MavMessage;
use skyhook::link::tlog::read_tlog_file;
use skyhook::link::transport::UdpTransport;
use skyhook::planning::Metric;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// The Python interpreter (`PYTHON`, else `python3`).
fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".into())
}

/// True when pymavlink imports; a missing one skips the test, or fails it with `CI=true`.
fn pymavlink_available() -> bool {
    let ok = Command::new(python())
        .args(["-c", "import pymavlink"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "pymavlink is missing (pip install pymavlink) and CI=true"
        );
        eprintln!("skipped: Python's pymavlink is missing (pip install pymavlink)");
    }
    ok
}

/// The peer started, its port, and its stdout's lines after the first.
fn start_peer() -> (Child, u16, mpsc::Receiver<String>) {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/gcs_peer.py");
    let mut child = Command::new(python())
        .args([script, "120"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("the peer starts");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().expect("the peer prints its port").unwrap();
    let port: u16 = first
        .strip_prefix("port ")
        .and_then(|p| p.trim().parse().ok())
        .unwrap_or_else(|| panic!("the peer printed {first:?}"));
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, port, rx)
}

#[test]
fn qgroundcontrol_hears_every_vehicle_and_its_disarm_and_land_are_refused_in_flight() {
    if !pymavlink_available() {
        return;
    }
    let (mut child, port, lines) = start_peer();
    let gcs: SocketAddr = ([127, 0, 0, 1], port).into();
    let mut config = Config::default();
    config.gcs.forward = vec![gcs];
    config.validate().expect("a valid config");
    let station_id = config.network.gcs_system_id;
    let plan = plan_example(&config, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-gcs-{}", std::process::id()));
    let mut ls = Lockstep::new(
        config,
        lab_sim(),
        start_of(&plan),
        &dir.display().to_string(),
    )
    .expect("the lockstep loop starts");
    let link = UdpTransport::bind(([127, 0, 0, 1], 0).into(), gcs).unwrap();
    ls.station.attach_gcs(vec![Box::new(link)]).unwrap();

    // Near real time (1 ms of sleep every 2 ms simulated): the peer's replies arrive while the
    // vehicles fly.
    let mut steps = 0u64;
    let mut paced = |_: &mut Lockstep| {
        steps += 1;
        if steps.is_multiple_of(2) {
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    ls.run(10.0, |l| {
        paced(l);
        !l.station.all_connected()
    });
    assert!(ls.station.all_connected());
    ls.station.start_mission("gcs-1".into(), plan).unwrap();
    let mut report = None;
    ls.run(120.0, |l| {
        paced(l);
        if report.is_none() {
            report = lines.try_recv().ok();
        }
        let ended = l.station.mission().is_some_and(|m| m.phase.is_final());
        !(ended && report.is_some())
    });
    let report = report.or_else(|| lines.recv_timeout(Duration::from_secs(5)).ok());
    let _ = child.kill();
    let _ = child.wait();
    let report: serde_json::Value =
        serde_json::from_str(&report.expect("the peer reported")).expect("JSON");
    eprintln!("peer: {report}");

    // Every vehicle heard, only through the station; never the station itself.
    assert_eq!(report["heard"], serde_json::json!([1, 2, 3]));
    let systems: Vec<u64> = serde_json::from_value(report["systems"].clone()).unwrap();
    assert!(!systems.contains(&u64::from(station_id)), "{systems:?}");
    // The parameter read answered by vehicle 2.
    assert_eq!(report["param"]["system"], 2);
    assert_eq!(report["param"]["name"], "MPC_THR_HOVER");
    // Disarm (400) of vehicle 1 and DO_SET_MODE (176) LAND of vehicle 3: DENIED (2), in the
    // vehicles' names, with the reason.
    assert_eq!(report["acks"]["1:400"], 2, "{report}");
    assert_eq!(report["acks"]["3:176"], 2, "{report}");
    let texts: Vec<String> = report["texts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["text"].as_str().unwrap().to_string())
        .collect();
    assert!(
        texts.contains(&"skyhook: disarm refused: a mission holds the team".to_string()),
        "{texts:?}"
    );
    assert!(
        texts.contains(&"skyhook: land refused: a mission holds the team".to_string()),
        "{texts:?}"
    );

    // The mission flew to its end regardless, every vehicle still armed.
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
    for i in 0..3 {
        assert!(ls.sim.autopilot(i).status().armed, "vehicle {}", i + 1);
    }

    // The API's counters: forwarded frames, the refusals per kind, the read taken.
    let telemetry = ls.station.telemetry();
    let status = &telemetry.gcs[0];
    assert_eq!(status.address, gcs.to_string());
    assert!(status.frames_forwarded > 1000, "{status:?}");
    let count = |kind| {
        status
            .kinds
            .iter()
            .find(|k: &&KindCount| k.kind == kind)
            .copied()
    };
    assert_eq!(
        count(GcsKind::Disarm).map(|k| (k.taken, k.refused)),
        Some((0, 1))
    );
    assert_eq!(
        count(GcsKind::Land).map(|k| (k.taken, k.refused)),
        Some((0, 1))
    );
    assert!(count(GcsKind::Read).is_some_and(|k| k.taken >= 1 && k.refused == 0));
    assert!(
        count(GcsKind::Heartbeat).is_some_and(|k| k.taken >= 1),
        "{status:?}"
    );

    // The tlog: the GCS's disarm as received, and the DENIED sent back to it.
    let records = read_tlog_file(m.tlog.expect("a tlog"), 0).expect("the tlog parses");
    let disarm = records.iter().any(|r| {
        r.system_id == 255
            && matches!(&r.message, MavMessage::COMMAND_LONG(c)
                if c.command as u32 == 400 && c.target_system == 1 && c.param1 == 0.0)
    });
    assert!(disarm, "the GCS's disarm is in the tlog");
    let denied = records.iter().any(|r| {
        r.system_id == 1
            && matches!(&r.message, MavMessage::COMMAND_ACK(a)
                if a.command as u32 == 400 && a.result as u32 == 2 && a.target_system == 255)
    });
    assert!(denied, "the DENIED sent to the GCS is in the tlog");
}

/// Flies `line` for 12 s of simulated time from its start, with `gcs` ground stations attached
/// over in-memory links (a stock ground station that only listens); returns every vehicle's
/// position each 100 ms, the mission's metrics, the valid frames the station received from
/// the vehicles and, per ground station, the datagrams it got.
fn fly_line(gcs: usize) -> (Vec<[f64; 3]>, String, usize, Vec<usize>) {
    let mut config = Config::default();
    config.gcs.forward = (0..gcs)
        .map(|g| SocketAddr::from(([127, 0, 0, 1], 14550 + g as u16)))
        .collect();
    let plan = plan_example(&config, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-gcs{gcs}-{}", std::process::id()));
    let mut ls = Lockstep::new(
        config,
        lab_sim(),
        start_of(&plan),
        &dir.display().to_string(),
    )
    .expect("the lockstep loop starts");
    let mut wires = Vec::new();
    let mut ends: Vec<Box<dyn skyhook::link::transport::Transport>> = Vec::new();
    for _ in 0..gcs {
        let (a, b) = skyhook::link::transport::memory_pair();
        ends.push(Box::new(a));
        wires.push(b);
    }
    ls.station.attach_gcs(ends).unwrap();
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("timing".into(), plan).unwrap();
    let mut positions = Vec::new();
    let mut k = 0u64;
    ls.run(12.0, |l| {
        k += 1;
        if k.is_multiple_of(100) {
            for i in 0..3 {
                let p = l.sim.vehicle(i).body.position_m;
                positions.push([p.x, p.y, p.z]);
            }
        }
        true
    });
    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Following, "{:?}", m.hold_reason);
    assert!(m.progress_s > 3.0, "progress {} s", m.progress_s);
    let metrics = format!("{:?} {:?} {:?}", m.phase, m.progress_s, m.metrics);
    let heard: u64 = (0..3)
        .map(|i| ls.station.link_counters(i).unwrap().received)
        .sum();
    let got = wires.iter().map(|w| w.pending()).collect();
    (positions, metrics, heard as usize, got)
}

/// The control step's timing is the same with two ground stations attached: the lockstep
/// flight is identical to the bit (positions, progress, metrics with the setpoint rates),
/// while each ground station got every frame the station heard from the vehicles.
#[test]
fn two_attached_ground_stations_leave_the_flight_identical() {
    let (alone, alone_metrics, _, none) = fly_line(0);
    let (watched, watched_metrics, heard, got) = fly_line(2);
    assert!(none.is_empty());
    assert!(heard > 5000, "{heard} frames heard");
    assert_eq!(got, vec![heard, heard]);
    assert_eq!(alone_metrics, watched_metrics);
    assert_eq!(alone, watched);
}

/// True when MAVProxy's `mavproxy.py` runs; a missing one skips the test, or fails it with
/// `CI=true`.
fn mavproxy_available() -> bool {
    let ok = Command::new("mavproxy.py")
        .arg("--help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "MAVProxy is missing (pip install MAVProxy) and CI=true"
        );
        eprintln!("skipped: MAVProxy is missing (pip install MAVProxy)");
    }
    ok
}

/// MAVProxy (PyPI) attached through `[gcs] forward`, its target vehicle 3: its LAND mode
/// change and its disarm during the mission are refused with DENIED (it prints the
/// acknowledgements and the reason) and the mission completes. MAVProxy 1.8.75's own
/// `mode LAND` cannot send a PX4 mode (its `cmd_mode` hands pymavlink's `set_mode_px4` the
/// `px4_map` tuple, which fails to pack: "required argument is not a float"), so the test
/// types the frame `set_mode_px4` would send for LAND: `long DO_SET_MODE 1 4 6`
/// (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4 main mode AUTO, sub mode LAND).
#[test]
fn mavproxy_land_and_disarm_are_refused_during_the_mission() {
    use std::io::Write;
    if !mavproxy_available() {
        return;
    }
    // A free port for MAVProxy to listen on (udpin), chosen by the OS.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let gcs: SocketAddr = ([127, 0, 0, 1], port).into();
    let state = tempfile::tempdir().unwrap();
    let mut child = Command::new("mavproxy.py")
        .arg(format!("--master=udpin:{gcs}"))
        .args(["--target-system=3", "--source-system=255", "--nowait"])
        .arg(format!("--state-basedir={}", state.path().display()))
        .current_dir(state.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("MAVProxy starts");
    let mut stdin = child.stdin.take().unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in out.lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut config = Config::default();
    config.gcs.forward = vec![gcs];
    let plan = plan_example(&config, "line", Metric::Distance);
    let dir = std::env::temp_dir().join(format!("skyhook-mavproxy-{}", std::process::id()));
    let mut ls = Lockstep::new(
        config,
        lab_sim(),
        start_of(&plan),
        &dir.display().to_string(),
    )
    .expect("the lockstep loop starts");
    let link = UdpTransport::bind(([127, 0, 0, 1], 0).into(), gcs).unwrap();
    ls.station.attach_gcs(vec![Box::new(link)]).unwrap();
    let mut steps = 0u64;
    let mut printed = Vec::new();
    let mut sent_at = None;
    ls.connect(5.0).expect("the links come up");
    ls.station.start_mission("mavproxy-1".into(), plan).unwrap();
    ls.run(120.0, |l| {
        steps += 1;
        if steps.is_multiple_of(2) {
            std::thread::sleep(Duration::from_millis(1));
        }
        printed.extend(lines.try_iter());
        let heard_it = l.station.telemetry().gcs[0].frames_received > 0;
        let following = l.station.mission_phase() == Some(MissionPhase::Following);
        // MAVProxy knows vehicle 3 (its heartbeat) and talks: type the command.
        if sent_at.is_none() && heard_it && following && steps > 3000 {
            writeln!(stdin, "param fetch MPC_THR_HOVER").unwrap();
            writeln!(stdin, "long DO_SET_MODE 1 4 6").unwrap();
            writeln!(stdin, "disarm").unwrap();
            stdin.flush().unwrap();
            sent_at = Some(l.sim.time_s());
        }
        !l.station.mission().is_some_and(|m| m.phase.is_final())
    });
    std::thread::sleep(Duration::from_millis(500));
    printed.extend(lines.try_iter());
    let _ = child.kill();
    let _ = child.wait();
    let printed = printed.join("\n");
    eprintln!("MAVProxy:\n{printed}");
    assert!(sent_at.is_some(), "MAVProxy was never heard");

    let m = ls.station.mission().unwrap();
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
    let status = &ls.station.telemetry().gcs[0];
    let land = status.kinds.iter().find(|k| k.kind == GcsKind::Land);
    assert_eq!(
        land.map(|k| (k.taken, k.refused)),
        Some((0, 1)),
        "{status:?}"
    );
    assert!(printed.contains("DENIED"), "MAVProxy printed the DENIED");
    // It heard every vehicle through the station (MAVProxy prints each system it detects), and
    // its parameter read of vehicle 3 was answered.
    for sys in 1..=3 {
        assert!(
            printed.contains(&format!("Detected vehicle {sys}:1")),
            "MAVProxy never detected vehicle {sys}"
        );
    }
    assert!(
        printed
            .lines()
            .any(|l| l.contains("MPC_THR_HOVER") && l.contains('=')),
        "MAVProxy's parameter read was not answered"
    );
}
