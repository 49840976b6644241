//! A database written by store schema 2 (`tests/data/store_v2.sql`: a trajectory and two plans
//! of it made through `skyhook serve`'s API before plans were jobs) opens with today's store
//! (schema 3, then 4: a recovery mission may have no plan): every plan is a `done` job with
//! the request its plan records, the plans read back unchanged, and the file says schema 4.

use skyhook::jobs::{JobState, JobStatus};
use skyhook::planning::{Metric, Plan};
use skyhook::store::{DATABASE_FILE, Page, Store};

const FIXTURE: &str = include_str!("data/store_v2.sql");

/// The fixture's plans as (id, trajectory id, plan), read from its own SQL.
fn v2_plans() -> Vec<(String, String, Plan)> {
    FIXTURE
        .lines()
        .filter(|l| l.starts_with("INSERT INTO plans "))
        .map(|l| {
            let fields: Vec<&str> = l.split('\'').collect();
            let json = &l[l.find("'{").unwrap() + 1..l.rfind("}'").unwrap() + 1];
            let plan: Plan = serde_json::from_str(&json.replace("''", "'")).unwrap();
            (fields[1].to_string(), fields[3].to_string(), plan)
        })
        .collect()
}

#[tokio::test]
async fn a_schema_2_database_opens_with_its_plans_as_done_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let conn = rusqlite::Connection::open(dir.path().join(DATABASE_FILE)).unwrap();
    conn.execute_batch(FIXTURE).unwrap();
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    assert_eq!(version, 2);
    drop(conn);
    let store = Store::open(dir.path(), 1_766_000_000_000).expect("a schema-2 database opens");
    assert!(store.jobs_interrupted_at_open().is_empty());

    let v2 = v2_plans();
    assert_eq!(v2.len(), 2);
    let metrics: Vec<Metric> = v2.iter().map(|(_, _, p)| p.metric).collect();
    assert_eq!(metrics, [Metric::Distance, Metric::Frequency]);
    for (id, trajectory_id, plan) in &v2 {
        let job = store.job(id).await.unwrap().expect("a job per plan");
        assert_eq!(job.state, JobState::Done);
        assert_eq!(&job.trajectory_id, trajectory_id);
        assert_eq!(
            (job.request.metric, job.request.samples, job.request.seed),
            (plan.metric, 300, 7)
        );
        let stored = store.plan(id).await.unwrap().unwrap();
        assert_eq!(&stored.plan, plan, "{id}: the plan reads back unchanged");
        assert_eq!(job.created_at, stored.created_at);
    }
    let page = Page {
        limit: 10,
        offset: 0,
    };
    let listed = store.jobs(page).await.unwrap();
    assert_eq!(listed.len(), 2);
    for (job, summary) in &listed {
        assert_eq!(job.state.status(), JobStatus::Done);
        let summary = summary
            .as_ref()
            .expect("a done job lists its plan's totals");
        assert_eq!(summary.id, job.id);
        assert_eq!(summary.waypoints, 22);
    }
    // Newest first: the frequency plan was made second.
    assert_eq!(listed[0].0.request.metric, Metric::Frequency);
    drop(store);

    let conn = rusqlite::Connection::open(dir.path().join(DATABASE_FILE)).unwrap();
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .unwrap();
    assert_eq!(version, 5);
    // Opening again changes nothing (the migration ran once).
    drop(conn);
    let store = Store::open(dir.path(), 1_766_000_001_000).unwrap();
    assert_eq!(store.jobs(page).await.unwrap(), listed);
}
