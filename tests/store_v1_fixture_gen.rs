//! One-off generator of `tests/data/store_v1.sql`: a database written by schema version 1
//! (missions with prose reasons and events) from real lockstep flights. Run with
//! `SKYHOOK_FIXTURE_OUT=tests/data/store_v1.db cargo test --release -p skyhook --test
//! store_v1_fixture_gen -- --nocapture`, then `sqlite3 tests/data/store_v1.db .dump`.

#[path = "common/lockstep.rs"]
mod lockstep;

use firmware_sim::SimConfig;
use lockstep::{Lockstep, plan_example, start_of};
use skyhook::config::Config;
use skyhook::gateway::mission::{MissionPhase, MissionStatus};
use skyhook::gateway::station::GroundStation;
use skyhook::planning::{Metric, Trajectory};
use skyhook::store::Store;
use std::sync::Arc;

const T0_MS: u64 = 1_765_000_000_000;

async fn record(store: &Store, plan_id: &str, mut status: MissionStatus, at_ms: u64) -> String {
    let row = store
        .insert_mission(plan_id.to_string(), status.waypoints, at_ms)
        .await
        .unwrap();
    status.id = row.id.clone();
    store.update_mission(status, at_ms + 1_000).await.unwrap();
    row.id
}

#[tokio::test(flavor = "multi_thread")]
async fn generate() {
    let Ok(out) = std::env::var("SKYHOOK_FIXTURE_OUT") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let lab = Config::default();
    let store = Store::open(dir.path(), T0_MS).unwrap();
    let traj = Trajectory::example("rotate120").unwrap();
    let tr = store
        .insert_trajectory(Some("turn".into()), traj, T0_MS)
        .await
        .unwrap();
    let plan = plan_example(&lab, "rotate120", Metric::Distance);
    let pr = store
        .insert_plan(tr.id.clone(), (*plan).clone(), T0_MS + 1_000)
        .await
        .unwrap();
    let tlogs = dir.path().join("logs").display().to_string();

    // Completed, with a snapshot while following.
    let mut ls = Lockstep::new(lab.clone(), SimConfig::default(), start_of(&plan), &tlogs);
    ls.connect(5.0);
    ls.station.start_mission("m".into(), plan.clone()).unwrap();
    let mut following = None;
    ls.run(200.0, |l| {
        if following.is_none()
            && let Some(m) = l.station.mission()
            && m.phase == MissionPhase::Following
            && m.progress_s > 0.4
        {
            following = Some(m);
        }
        l.station.mission_active()
    });
    let completed = ls.station.mission().unwrap();
    assert_eq!(completed.phase, MissionPhase::Completed);
    let following = following.unwrap();
    record(&store, &pr.id, completed, T0_MS + 10_000).await;

    // Failsafe: vehicle 2's link cut while following.
    let mut ls = Lockstep::new(lab.clone(), SimConfig::default(), start_of(&plan), &tlogs);
    ls.connect(5.0);
    ls.station.start_mission("m".into(), plan.clone()).unwrap();
    ls.run(30.0, |l| {
        l.station.mission_phase() != Some(MissionPhase::Following)
    });
    ls.run(1.0, |_| true);
    ls.sim.set_link_cut(1, true);
    ls.run(10.0, |l| {
        l.station.mission_phase() == Some(MissionPhase::Following)
    });
    let failsafe = ls.station.mission().unwrap();
    assert_eq!(failsafe.phase, MissionPhase::Failsafe);
    record(&store, &pr.id, failsafe, T0_MS + 20_000).await;

    // Aborted by the operator while following.
    let mut ls = Lockstep::new(lab.clone(), SimConfig::default(), start_of(&plan), &tlogs);
    ls.connect(5.0);
    ls.station.start_mission("m".into(), plan.clone()).unwrap();
    ls.run(30.0, |l| {
        l.station.mission_phase() != Some(MissionPhase::Following)
    });
    ls.station.abort_mission("m").unwrap();
    ls.run(2.0, |l| l.station.mission_active());
    let aborted = ls.station.mission().unwrap();
    assert_eq!(aborted.phase, MissionPhase::Aborted);
    record(&store, &pr.id, aborted, T0_MS + 30_000).await;

    // Preflight failed: nobody answers.
    let mut cfg = lab.clone();
    cfg.mission.tlog_dir = tlogs.clone();
    let (mut station, _wires, _mocap) = GroundStation::in_memory(Arc::new(cfg)).unwrap();
    station.start_mission("m".into(), plan.clone()).unwrap();
    let mut t = 0.0;
    while station.mission_active() && t < 20.0 {
        t += 0.01;
        station.poll(t, (T0_MS * 1000) + (t * 1e6) as u64);
    }
    let failed = station.mission().unwrap();
    assert_eq!(failed.phase, MissionPhase::Failed);
    record(&store, &pr.id, failed, T0_MS + 40_000).await;

    // Flying when the process stopped: interrupted by schema 1's own open...
    record(&store, &pr.id, following.clone(), T0_MS + 50_000).await;
    drop(store);
    let store = Store::open(dir.path(), T0_MS + 60_000).unwrap();
    assert_eq!(store.interrupted_at_open().len(), 1);
    // ...and one still `following`, for the next version's open to interrupt.
    record(&store, &pr.id, following, T0_MS + 70_000).await;
    drop(store);
    std::fs::copy(dir.path().join("skyhook.db"), out).unwrap();
}
