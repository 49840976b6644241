//! Plans as jobs (issue 13 item 6), with `oneshot`: a big plan cancelled while running, the
//! queue's 429 with `Retry-After`, a short plan not blocked by a long one, missions refused
//! for plans that are not done, and a job left running by a stopped server read back `failed`
//! / `interrupted` after a restart (over TCP).

use crate::support::*;
use axum::http::{Method, header};
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::Instant;

async fn upload(router: &axum::Router, name: &str) -> String {
    post(router, "/api/v1/trajectories", &example_upload(name))
        .await
        .expect(201)
        .json["id"]
        .as_str()
        .unwrap()
        .to_string()
}

/// A plan of the circle with 100 000 samples per pose: 33 poses, 3.3 million samples, seconds
/// of planning (about 5 s on one core).
fn big(trajectory_id: &str) -> Value {
    json!({"trajectory_id": trajectory_id, "metric": "distance", "samples": 100_000, "seed": 1})
}

fn id_of(a: &Answer) -> String {
    a.json["id"].as_str().unwrap().to_string()
}

fn running(job: &Value) -> bool {
    job["status"] == "running" && job["progress"].as_f64().unwrap() > 0.0
}

#[tokio::test]
async fn a_running_job_is_cancelled_and_stays_cancelled() {
    let app = app();
    let tid = upload(&app.router, "circle").await;
    let a = post(&app.router, "/api/v1/plans", &big(&tid))
        .await
        .expect(202);
    let id = id_of(&a);
    // Running, some poses screened.
    let r = poll_job(&app.router, &id, running).await;
    assert!(r.json["progress"].as_f64().unwrap() < 0.9, "{}", r.text);
    // A plan that is not done cannot be flown: 409 naming its status.
    let m = post(&app.router, "/api/v1/missions", &json!({"plan_id": id}))
        .await
        .expect_error(409, "conflict", Some("plan_id"));
    assert!(m.text.contains("is running"), "{}", m.text);

    let c = delete(&app.router, &format!("/api/v1/plans/{id}"))
        .await
        .expect(200);
    assert_eq!(c.json["status"], "cancelled", "{}", c.text);
    let at = c.json["progress"].as_f64().unwrap();
    assert!(at > 0.0 && at < 0.9, "cancelled while screening: {at}");
    // Stopped: it reads cancelled from now on, its progress where it stopped, and the runner
    // (its step stopped at the next sample batch) is free for the next job.
    let g = get(&app.router, &format!("/api/v1/plans/{id}"))
        .await
        .expect(200);
    assert_eq!(
        (g.json["status"].clone(), g.json["progress"].clone()),
        (json!("cancelled"), json!(at))
    );
    assert!(g.json.get("plan").is_none());
    assert!(app.state.jobs().live(&id).is_none());
    let stored = app.state.store().job(&id).await.unwrap().unwrap();
    assert_eq!(stored.state.status(), skyhook::jobs::JobStatus::Cancelled);
    delete(&app.router, &format!("/api/v1/plans/{id}"))
        .await
        .expect_error(409, "conflict", Some("id"));
    let m = post(&app.router, "/api/v1/missions", &json!({"plan_id": id}))
        .await
        .expect_error(409, "conflict", Some("plan_id"));
    assert!(m.text.contains("is cancelled"), "{}", m.text);
    let short = plan_job(
        &app.router,
        &json!({"trajectory_id": upload(&app.router, "rotate120").await, "metric": "distance"}),
    )
    .await;
    assert_eq!(short.json["status"], "done", "{}", short.text);
    // A done job cannot be cancelled either.
    delete(&app.router, &format!("/api/v1/plans/{}", id_of(&short)))
        .await
        .expect_error(409, "conflict", Some("id"));
    let list = get(&app.router, "/api/v1/plans").await.expect(200);
    let statuses: Vec<&Value> = list.json["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| &i["status"])
        .collect();
    assert_eq!(
        statuses,
        [&json!("done"), &json!("cancelled")],
        "newest first"
    );
}

#[tokio::test]
async fn beyond_max_queued_plans_the_answer_is_429_with_retry_after() {
    let mut config = test_config();
    config.api.max_queued_plans = 1;
    let app = app_with(config);
    let tid = upload(&app.router, "circle").await;
    // Two run, one waits: the fourth cannot be queued (whenever the runner starts the others).
    let mut accepted = Vec::new();
    let refused = loop {
        let a = post(&app.router, "/api/v1/plans", &big(&tid)).await;
        if a.status.as_u16() == 202 {
            accepted.push(id_of(&a));
            assert!(
                accepted.len() <= 3,
                "more than 2 running + 1 queued accepted"
            );
            continue;
        }
        break a.expect_error(429, "too_many_requests", None);
    };
    assert_eq!(refused.headers[header::RETRY_AFTER], "5");
    assert!(
        refused.text.contains("api.max_queued_plans"),
        "{}",
        refused.text
    );
    assert_eq!(app.state.jobs().queued(), 1);
    // Cancelling the waiting one frees its place.
    let waiting = accepted.last().unwrap().clone();
    let w = get(&app.router, &format!("/api/v1/plans/{waiting}"))
        .await
        .expect(200);
    assert_eq!(w.json["status"], "queued", "{}", w.text);
    let c = delete(&app.router, &format!("/api/v1/plans/{waiting}"))
        .await
        .expect(200);
    assert_eq!(
        (c.json["status"].clone(), c.json["progress"].clone()),
        (json!("cancelled"), json!(0.0))
    );
    let again = post(&app.router, "/api/v1/plans", &big(&tid))
        .await
        .expect(202);
    accepted.push(id_of(&again));
    for id in &accepted {
        let _ = delete(&app.router, &format!("/api/v1/plans/{id}")).await;
    }
}

/// Issue 13's "a 12 s plan blocks every other plan": a short plan submitted while a long one
/// runs finishes first, and the long one keeps running. The times are printed (not checked)
/// for docs/RELIABILITY.md.
#[tokio::test]
async fn a_long_plan_does_not_block_a_short_one() {
    let app = app();
    let circle = upload(&app.router, "circle").await;
    let turn = upload(&app.router, "rotate120").await;
    let long = post(&app.router, "/api/v1/plans", &big(&circle))
        .await
        .expect(202);
    let long_id = id_of(&long);
    poll_job(&app.router, &long_id, running).await;
    let started = Instant::now();
    let short = plan_job(
        &app.router,
        &json!({"trajectory_id": turn, "metric": "distance", "samples": 300, "seed": 1}),
    )
    .await;
    let short_s = started.elapsed().as_secs_f64();
    assert_eq!(short.json["status"], "done", "{}", short.text);
    let l = get(&app.router, &format!("/api/v1/plans/{long_id}"))
        .await
        .expect(200);
    assert_eq!(
        l.json["status"], "running",
        "the long plan is still running: {}",
        l.text
    );
    let at = l.json["progress"].as_f64().unwrap();
    let rest = poll_job(&app.router, &long_id, is_final).await;
    assert_eq!(rest.json["status"], "done", "{}", rest.text);
    println!(
        "short plan (rotate120, 22 poses x 300 samples) done {short_s:.2} s after it was \
         submitted behind the long one (circle, 33 poses x 100000 samples), which was at \
         {:.0} % then and finished {:.2} s after the short one was submitted",
        100.0 * at,
        started.elapsed().as_secs_f64()
    );
}

#[tokio::test]
async fn a_job_running_when_the_server_stops_reads_interrupted_after_restart() {
    let dir = tempfile::tempdir().unwrap();
    let config = Arc::new(served_config(dir.path()));
    let server = skyhook::api::start(config.clone(), DoubleControl::new())
        .await
        .unwrap();
    let addr = server.local_addr();
    let t = http(
        addr,
        Method::POST,
        "/api/v1/trajectories",
        Some(&example_upload("circle")),
        true,
    )
    .await
    .expect(201);
    let tid = t.json["id"].as_str().unwrap();
    let a = http(addr, Method::POST, "/api/v1/plans", Some(&big(tid)), true)
        .await
        .expect(202);
    let waiting = http(addr, Method::POST, "/api/v1/plans", Some(&big(tid)), true)
        .await
        .expect(202);
    let queued = http(addr, Method::POST, "/api/v1/plans", Some(&big(tid)), true)
        .await
        .expect(202);
    let id = id_of(&a);
    http_poll_job(addr, &id, running).await;
    server.stop().await.unwrap();

    let server = skyhook::api::start(config, DoubleControl::new())
        .await
        .unwrap();
    let addr = server.local_addr();
    let mut interrupted = server.state().store().jobs_interrupted_at_open().to_vec();
    interrupted.sort();
    let mut expected = vec![id.clone(), id_of(&waiting), id_of(&queued)];
    expected.sort();
    assert_eq!(interrupted, expected);
    for (job, was) in [(id, "running"), (id_of(&queued), "queued")] {
        let g = http(
            addr,
            Method::GET,
            &format!("/api/v1/plans/{job}"),
            None,
            true,
        )
        .await
        .expect(200);
        assert_eq!(g.json["status"], "failed", "{}", g.text);
        assert_eq!(g.json["error"]["code"], "interrupted", "{}", g.text);
        let message = g.json["error"]["message"].as_str().unwrap();
        assert!(
            message.contains(&format!("while the plan was {was}")),
            "{message}"
        );
    }
    server.stop().await.unwrap();
}
