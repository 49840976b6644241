//! Persistence across restarts, over TCP: upload, plan and fly, stop the server, start a new
//! one on the same data directory: everything is there, and the mission that was flying is
//! marked interrupted.

use crate::support::*;
use axum::http::Method;
use skyhook::gateway::mission::MissionPhase;
use std::sync::Arc;

#[tokio::test]
async fn everything_survives_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let config = Arc::new(served_config(dir.path()));
    let control = DoubleControl::new();
    let server = skyhook::api::start(config.clone(), control.clone())
        .await
        .unwrap();
    let addr = server.local_addr();
    assert_ne!(addr.port(), 0);
    let (t, p, m) = fly_example(addr, "rotate120").await;
    let tid = t.json["id"].as_str().unwrap().to_string();
    let pid = p.json["id"].as_str().unwrap().to_string();
    let mid = m.json["id"].as_str().unwrap().to_string();
    control.advance(MissionPhase::Following, 0.25);
    // The recorder writes the phase change; wait until the store has it.
    for _ in 0..200 {
        let r = server.state().store().mission(&mid).await.unwrap().unwrap();
        if r.status.phase == MissionPhase::Following {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    server.stop().await.unwrap();
    // The listener is closed.
    assert!(tokio::net::TcpStream::connect(addr).await.is_err());

    let server = skyhook::api::start(config, DoubleControl::new())
        .await
        .unwrap();
    let addr = server.local_addr();
    assert_eq!(
        server.state().store().interrupted_at_open(),
        std::slice::from_ref(&mid)
    );
    for (uri, before) in [
        (format!("/api/v1/trajectories/{tid}"), &t),
        (format!("/api/v1/plans/{pid}"), &p),
    ] {
        let after = http(addr, Method::GET, &uri, None, true).await.expect(200);
        assert_eq!(after.json, before.json, "{uri}");
    }
    let m2 = http(
        addr,
        Method::GET,
        &format!("/api/v1/missions/{mid}"),
        None,
        true,
    )
    .await
    .expect(200);
    assert_eq!(m2.json["live"], false);
    assert_eq!(m2.json["status"]["phase"], "interrupted");
    assert_eq!(m2.json["status"]["progress_s"], 0.25);
    let lists = ["/api/v1/trajectories", "/api/v1/plans", "/api/v1/missions"];
    for uri in lists {
        let l = http(addr, Method::GET, uri, None, true).await.expect(200);
        assert_eq!(l.json["items"].as_array().unwrap().len(), 1, "{uri}");
    }
    server.stop().await.unwrap();
}

#[tokio::test]
async fn run_serves_until_the_shutdown_future() {
    let dir = tempfile::tempdir().unwrap();
    let config = Arc::new(served_config(dir.path()));
    let db = dir.path().join(skyhook::store::DATABASE_FILE);
    let watched = db.clone();
    skyhook::api::run(config, DoubleControl::new(), async move {
        while !watched.exists() {
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
    })
    .await
    .unwrap();
    assert!(db.exists());
}

#[tokio::test]
async fn start_reports_a_busy_port() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = served_config(dir.path());
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    config.api.bind = taken.local_addr().unwrap();
    let e = skyhook::api::start(Arc::new(config), DoubleControl::new())
        .await
        .unwrap_err();
    assert!(matches!(e, skyhook::api::RunError::Bind { .. }), "{e}");
    assert!(e.to_string().contains("api.bind"), "{e}");
}
