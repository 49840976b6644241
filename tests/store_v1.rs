//! A database written by store schema 1 (`tests/data/store_v1.sql`, recorded from real lockstep
//! flights before reasons and events were typed) opens with today's store: its missions are
//! migrated to typed reasons and events, word for word where the text cannot be typed, the one
//! left flying is marked interrupted, and trajectories and plans read back.

use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::outcome::{EventKind, HoldReason};
use skyhook::store::{DATABASE_FILE, Page, Store};

const FIXTURE: &str = include_str!("data/store_v1.sql");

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
    assert_eq!(p.plan.waypoints.len(), 2);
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
                known: 2
            }
        ),
        "{err}"
    );
}
