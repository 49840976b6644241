//! The ground station and the simulator as separate processes over real UDP sockets on
//! loopback, on the wall clock: what a lab would run. A shorter flight than the lockstep test:
//! the first quarter of the paper's circle.

#[path = "common/lockstep.rs"]
mod lockstep;
#[path = "common/sim_process.rs"]
mod sim_process;

use lockstep::{plan_example, start_of};
use sim_process::{lab_on_ports, start_sim_process, write_config};
use skyhook::gateway::mission::{MissionControl, MissionPhase};
use skyhook::gateway::registry::LinkState;
use skyhook::gateway::runtime::start_udp;
use skyhook::link::px4::Px4Mode;
use skyhook::link::tlog::read_tlog_file;
use skyhook::planning::Metric;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[test]
fn flies_a_quarter_circle_over_udp_against_the_simulator_process() {
    // 500 slots of 64 ports: 30000 + 499 * 64 + 63 stays below 65536.
    let base = 30_000 + (std::process::id() % 500) as u16 * 64;
    let mut lab = lab_on_ports(base);
    let dir = std::env::temp_dir().join(format!("skyhook-udp-{}", std::process::id()));
    lab.mission.tlog_dir = dir.display().to_string();
    let config_path = write_config(&lab, "udp");
    let full = plan_example(&lab, "circle", Metric::Distance);
    let mut quarter = (*full).clone();
    quarter.waypoints.truncate(9);
    let plan = Arc::new(quarter);

    let mut sim = start_sim_process(&config_path, &start_of(&plan));
    let (gateway, thread) = start_udp(Arc::new(lab)).expect("the gateway binds its sockets");
    let deadline = Instant::now() + Duration::from_secs(20);
    while gateway
        .telemetry()
        .vehicles
        .iter()
        .any(|v| v.link != LinkState::Connected)
    {
        assert!(sim.running(), "firmware-sim exited");
        assert!(
            Instant::now() < deadline,
            "vehicles did not connect over UDP"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Motion capture arrives too.
    while gateway.telemetry().payload.measured.is_none() {
        assert!(Instant::now() < deadline, "no motion capture over UDP");
        std::thread::sleep(Duration::from_millis(50));
    }
    gateway
        .start("udp-1".into(), plan.clone())
        .expect("the mission starts");
    let deadline = Instant::now() + Duration::from_secs(90);
    let status = loop {
        let t = gateway.telemetry();
        if let Some(m) = &t.mission
            && m.phase.is_final()
            && !t.vehicles.iter().any(|v| v.mode == Some(Px4Mode::Offboard))
        {
            break m.clone();
        }
        assert!(sim.running(), "firmware-sim exited");
        assert!(
            Instant::now() < deadline,
            "the mission did not end: {:?}",
            t.mission.as_ref().map(|m| m.phase)
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    gateway.stop();
    thread.join().unwrap();
    for e in &status.events {
        println!("{:8.3} {}", e.t_s, e.event);
    }
    println!("{:#?}", status.metrics);
    assert_eq!(
        status.phase,
        MissionPhase::Completed,
        "{:?}",
        status.hold_reason
    );
    let m = &status.metrics;
    assert!(m.robot_rms_m < 0.05, "robot RMS {}", m.robot_rms_m);
    assert!(
        m.payload_com_rms_m < 0.04,
        "CoM RMS {}",
        m.payload_com_rms_m
    );
    assert!(m.payload_orientation_rms_deg < 3.0);
    assert!(m.min_cone_margin.unwrap() > 0.0);
    for hz in &m.setpoint_hz {
        assert!((hz - 20.0).abs() < 1.5, "setpoint rate {hz} Hz over UDP");
    }
    let records = read_tlog_file(status.tlog.unwrap(), 0).expect("the tlog parses");
    assert!(records.len() > 1000);
    std::fs::remove_dir_all(&dir).ok();
}
