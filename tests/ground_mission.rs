//! A mission from the floor to the floor in lockstep (the simulator's `--scenario ground`,
//! the ground station's `mission.start = "ground"`, one virtual clock, real MAVLink bytes).

#[path = "common/lockstep.rs"]
mod lockstep;

use lockstep::{Lockstep, lab_sim, plan_example};
use skyhook::config::Config;
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::outcome::EventKind;
use skyhook::planning::Metric;

fn tlog_dir(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("skyhook-{name}-{}", std::process::id()));
    d.display().to_string()
}

#[test]
fn flies_the_line_from_the_floor_to_the_floor() {
    let lab = Config::default();
    let plan = plan_example(&lab, "line", Metric::Distance);
    let mut ls = Lockstep::from_ground(lab, lab_sim(), &tlog_dir("ground-line")).unwrap();
    ls.connect(5.0).expect("the links come up");
    ls.station
        .start_mission("line-g".into(), plan.clone())
        .unwrap();
    let mut last = None;
    ls.run(400.0, |l| {
        let p = l.station.mission_phase();
        if p != last {
            let s = l.sim.payload().unwrap().body.position_m;
            let q: Vec<_> = (0..3).map(|i| l.sim.vehicle(i).body.position_m).collect();
            println!(
                "{:8.3} {:?} payload {:.3?} robots {:.2?}",
                l.sim.time_s(),
                p,
                s,
                q
            );
            last = p;
        }
        l.station.mission_active()
    });
    let m = ls.station.mission().unwrap();
    for e in &m.events {
        if !matches!(e.event, EventKind::Command(_)) {
            println!("{:8.3} {}", e.t_s, e.event);
        }
    }
    println!("{:#?}", m.metrics);
    assert_eq!(m.phase, MissionPhase::Completed, "{:?}", m.hold_reason);
}
