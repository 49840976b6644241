//! A database written by store schema 1 (`tests/data/store_v1.sql`, recorded from real lockstep
//! flights before reasons and events were typed) opens with today's store: its missions are
//! migrated to typed reasons and events, word for word where the text cannot be typed, the one
//! left flying is marked interrupted, and trajectories and plans read back.

use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::outcome::{EventKind, HoldReason};
use skyhook::jobs::JobState;
use skyhook::planning::{Metric, Selection};
use skyhook::store::{DATABASE_FILE, Page, Store, migrate_v1_plan};

const FIXTURE: &str = include_str!("data/store_v1.sql");

/// The JSON document of the fixture's first row of `table`.
fn v1_document(table: &str) -> serde_json::Value {
    let line = FIXTURE
        .lines()
        .find(|l| l.starts_with(&format!("INSERT INTO {table} ")))
        .unwrap();
    let json = &line[line.find("'{").unwrap() + 1..line.rfind("}'").unwrap() + 1];
    serde_json::from_str(&json.replace("''", "'")).unwrap()
}

/// The fixture's (id, phase, failsafe_reason, event texts) per mission, read from its own JSON.
fn v1_missions() -> Vec<(String, String, Option<String>, Vec<String>)> {
    FIXTURE
        .lines()
        .filter(|l| l.starts_with("INSERT INTO missions"))
        .map(|l| {
            let json = &l[l.find("'{").unwrap() + 1..l.rfind("}'").unwrap() + 1];
            let v: serde_json::Value = serde_json::from_str(&json.replace("''", "'")).unwrap();
            let texts = v["events"]
                .as_array()
                .unwrap()
                .iter()
                .map(|e| e["text"].as_str().unwrap().to_string())
                .collect();
            (
                v["id"].as_str().unwrap().to_string(),
                v["phase"].as_str().unwrap().to_string(),
                v["failsafe_reason"].as_str().map(str::to_string),
                texts,
            )
        })
        .collect()
}

fn open_fixture(dir: &std::path::Path) -> Store {
    let conn = rusqlite::Connection::open(dir.join(DATABASE_FILE)).unwrap();
    conn.execute_batch(FIXTURE).unwrap();
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    assert_eq!(version, 1);
    drop(conn);
    Store::open(dir, 1_766_000_000_000).expect("a schema-1 database opens")
}

#[tokio::test]
async fn a_schema_1_database_opens_migrated() {
    let dir = tempfile::tempdir().unwrap();
    let store = open_fixture(dir.path());
    let v1 = v1_missions();
    assert_eq!(v1.len(), 6);
    let page = Page {
        limit: 100,
        offset: 0,
    };
    let missions = store.missions(page).await.unwrap();
    assert_eq!(missions.len(), v1.len());

    // The one still `following` when schema 1's process stopped is interrupted now, typed.
    let (flying, ..) = v1
        .iter()
        .find(|(_, phase, ..)| phase == "following")
        .unwrap();
    assert_eq!(store.interrupted_at_open(), std::slice::from_ref(flying));

    for (id, phase, reason, texts) in &v1 {
        let m = store.mission(id).await.unwrap().unwrap().status;
        let expected = match (phase.as_str(), reason) {
            ("following", None) => Some(HoldReason::Interrupted {
                phase: MissionPhase::Following,
            }),
            (_, None) => None,
            ("aborted", Some(_)) => Some(HoldReason::Aborted),
            (_, Some(text)) => Some(HoldReason::Legacy {
                message: text.clone(),
            }),
        };
        assert_eq!(m.hold_reason, expected, "{id} ({phase})");
        assert_eq!(m.tlog_write_errors, 0);
        // Every recorded line kept, in order, as it was written.
        let legacy: Vec<&str> = m
            .events
            .iter()
            .filter_map(|e| match &e.event {
                EventKind::Legacy { message } => Some(message.as_str()),
                _ => None,
            })
            .collect();
        assert_eq!(legacy, texts.iter().map(String::as_str).collect::<Vec<_>>());
        if phase == "following" {
            assert_eq!(m.phase, MissionPhase::Interrupted);
            assert_eq!(m.events.len(), texts.len() + 1);
            assert!(matches!(
                m.events.last().unwrap().event,
                EventKind::PhaseChanged {
                    from: MissionPhase::Following,
                    to: MissionPhase::Interrupted,
                    reason: Some(HoldReason::Interrupted { .. }),
                }
            ));
        } else {
            assert_eq!(serde_json::to_value(m.phase).unwrap(), phase.as_str());
            assert_eq!(m.events.len(), texts.len());
        }
    }

    let trajectories = store.trajectories(page).await.unwrap();
    assert_eq!(trajectories.len(), 1);
    let t = store
        .trajectory(&trajectories[0].id)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(t.name.as_deref(), Some("turn"));
    let plans = store.plans(page).await.unwrap();
    assert_eq!(plans.len(), 1);
    let p = store.plan(&plans[0].id).await.unwrap().unwrap();
    assert_eq!(p.trajectory_id, t.id);
    // Through schema 2 to 3: the plan is a done job with the request it records.
    let job = store.job(&p.id).await.unwrap().unwrap();
    assert_eq!(job.state, JobState::Done);
    assert_eq!(
        (job.request.metric, job.request.samples, job.request.seed),
        (p.plan.metric, p.plan.samples_per_waypoint, p.plan.seed)
    );
    // Schema 1 planned one pose per trajectory waypoint.
    let plan = &p.plan;
    assert_eq!(plan.waypoints.len(), 2);
    assert_eq!(plan.trajectory_waypoints, 2);
    for (k, w) in plan.waypoints.iter().enumerate() {
        assert_eq!(w.trajectory_waypoint, k);
        assert_eq!(w.trajectory_s, k as f64);
    }
    assert_eq!(plan.waypoints[0].selection, Selection::MaxConeMargin);
    assert_eq!(plan.waypoints[1].selection, Selection::MinDistance);
    let steps = plan.waypoints.iter().flat_map(|w| w.step_m);
    assert_eq!(plan.totals.max_robot_step_m, steps.fold(0.0, f64::max));
    let v1 = v1_document("plans");
    assert_eq!(
        serde_json::to_value(plan.waypoints[1].robots).unwrap(),
        v1["waypoints"][1]["robots"]
    );
    drop(store);

    // Opening again changes nothing: the file is at the current version.
    let again = Store::open(dir.path(), 1_767_000_000_000).unwrap();
    assert!(again.interrupted_at_open().is_empty());
    assert_eq!(again.missions(page).await.unwrap(), missions);
}

#[test]
fn a_newer_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let conn = rusqlite::Connection::open(dir.path().join(DATABASE_FILE)).unwrap();
    conn.execute_batch("PRAGMA user_version = 99;").unwrap();
    drop(conn);
    let err = Store::open(dir.path(), 0).unwrap_err();
    assert!(
        matches!(
            err,
            skyhook::store::StoreError::Schema {
                found: 99,
                known: 5
            }
        ),
        "{err}"
    );
}

/// A frequency plan of schema 1 chose by the largest eig_min and recorded -eig_min; it reads
/// as schema 2's frequency choice with -f_min (Hz) from the pose's own frequencies.
#[test]
fn a_schema_1_frequency_plan_reads_with_schema_2s_frequency_figures() {
    let mut v1 = v1_document("plans");
    v1["metric"] = "frequency".into();
    for w in v1["waypoints"].as_array_mut().unwrap() {
        w["selection"] = "max_eig_min".into();
        w["metric_value"] = (-w["eig_min"].as_f64().unwrap()).into();
    }
    let plan = migrate_v1_plan(v1.clone()).unwrap();
    assert_eq!(plan.metric, Metric::Frequency);
    let mut lowest = 0.0;
    for (w, old) in plan
        .waypoints
        .iter()
        .zip(v1["waypoints"].as_array().unwrap())
    {
        assert_eq!(w.selection, Selection::MaxFrequency);
        let f_min = old["natural_frequencies_hz"][0].as_f64().unwrap();
        assert_eq!(w.metric_value, Some(-f_min));
        lowest += f_min;
    }
    let mean = lowest / plan.waypoints.len() as f64;
    assert!((plan.totals.mean_natural_frequency_hz - mean).abs() < 1e-12);
    // A selection schema 1 never wrote is corrupt, not guessed.
    v1["waypoints"][0]["selection"] = "max_frequency".into();
    assert!(migrate_v1_plan(v1).is_err());
}
