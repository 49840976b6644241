//! What a mission recorded, over the router: `GET /api/v1/missions/{id}/track` (the station's
//! control steps, decimated, with the payload triangles) and `GET /api/v1/missions/{id}/tlog`
//! (the raw log as a download), both read from the files the station's own writers put at
//! `MissionFiles::of(config, id)`, with the access rules of the other reads.

use crate::support::*;
use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Method, Request, StatusCode, header};
use serde_json::json;
use skyhook::config::Config;
use skyhook::gateway::mission::MissionPhase;
use skyhook::gateway::station::gcs_heartbeat;
use skyhook::gateway::track::{
    CommandedSetpoint, MissionFiles, StepSample, TrackErrors, TrackRecord, TrackWriter,
    VehicleSetpoint,
};
use skyhook::link::codec::Encoder;
use skyhook::link::tlog::{TlogWriter, read_tlog};
use skyhook::mechanics::{EulerPose, Payload};
use std::net::SocketAddr;
use tower::ServiceExt;

/// Control step `k` of a made-up 20 Hz flight: the payload yawing slowly, errors growing.
fn record(k: usize) -> TrackRecord {
    let t = k as f64 * 0.05;
    let pose = EulerPose {
        position: [0.45 + 0.001 * k as f64, 0.3, 1.0],
        roll: 0.01,
        pitch: -0.02,
        yaw: 0.002 * k as f64,
    };
    let desired = EulerPose { yaw: 0.0, ..pose };
    TrackRecord {
        step: StepSample {
            t_s: 100.0 + t,
            phase: MissionPhase::Following,
            progress_s: 0.004 * k as f64,
            reference_s: Some(0.0041 * k as f64),
            robots_m: [[-0.4, -0.3, 1.9], [1.3, -0.3, 1.9], [0.45, 1.7, 1.9]],
            goals_m: Some([[-0.4, -0.3, 1.9], [1.3, -0.3, 1.9], [0.45, 1.7, 1.9]]),
            payload: pose,
            desired: Some(desired),
            tensions_n: Some([0.8, 0.81, 0.82]),
            eta: Some([[0.2, 0.3, 0.9], [0.25, 0.3, 0.9], [0.3, 0.2, 0.9]]),
            cone_min: Some([0.2, 0.25, 0.2]),
            cone_margin: Some(0.2),
            errors: Some(TrackErrors {
                robot_m: [0.001 * k as f64, 0.002, 0.003],
                robot_along_track_m: [0.0001 * k as f64, 0.0, 0.0],
                payload_com_m: 0.01,
                payload_orientation_deg: (0.002 * k as f64).to_degrees(),
            }),
        },
        attitudes_rad: vec![Some([0.0, 0.01, 0.0]); 3],
        setpoints: vec![
            VehicleSetpoint {
                commanded: Some(CommandedSetpoint {
                    t_s: 100.0 + t,
                    attitude_rad: [0.01, 0.0, 0.0],
                    thrust: 0.5,
                }),
                rate_hz: 20.0,
            };
            3
        ],
    }
}

/// A configuration whose mission files go to `dir`.
fn config_in(dir: &std::path::Path) -> Config {
    let mut c = test_config();
    c.api.data_dir = dir.display().to_string();
    c
}

/// Starts a mission of the rotate120 example through the API; returns its id.
async fn start_mission(app: &TestApp) -> String {
    let t = post(
        &app.router,
        "/api/v1/trajectories",
        &example_upload("rotate120"),
    )
    .await
    .expect(201);
    let p = plan_job(
        &app.router,
        &json!({"trajectory_id": t.json["id"], "metric": "distance", "samples": 300, "seed": 1}),
    )
    .await;
    let m = post(
        &app.router,
        "/api/v1/missions",
        &json!({"plan_id": p.json["id"]}),
    )
    .await
    .expect(201);
    m.json["id"].as_str().unwrap().to_string()
}

/// The raw answer (status, headers, bytes) of `GET uri` with the token.
async fn raw_get(app: &TestApp, uri: &str) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let req = request(Method::GET, uri).body(Body::empty()).unwrap();
    let response = app.router.clone().oneshot(req).await.unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let bytes = axum::body::to_bytes(response.into_body(), 64 << 20)
        .await
        .unwrap();
    (status, headers, bytes.to_vec())
}

#[tokio::test]
async fn a_missions_track_is_decimated_with_its_payload_triangles() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_in(dir.path());
    let app = app_with(config.clone());
    let id = start_mission(&app).await;
    let uri = format!("/api/v1/missions/{id}/track");

    // Accepted but no control step yet: nothing recorded, and the answer says so.
    let none = get(&app.router, &uri)
        .await
        .expect_error(404, "not_found", Some("id"));
    assert!(none.text.contains("no recorded track"), "{}", none.text);

    // The station's writer at the path the API reads.
    let files = MissionFiles::of(&config, &id);
    assert!(files.track.starts_with(dir.path()), "{files:?}");
    let mut w = TrackWriter::create(&files.track).unwrap();
    for k in 0..250 {
        w.append(&record(k)).unwrap();
    }

    let all = get(&app.router, &uri).await.expect(200);
    assert_eq!(all.json["mission_id"], id.as_str());
    assert_eq!(all.json["total_samples"], 250);
    assert_eq!(all.json["stride"], 1);
    let samples = all.json["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 250);
    let back: TrackRecord = serde_json::from_value(samples[123].clone()).unwrap();
    assert_eq!(back, record(123));
    // The triangles are the payload model's attachment points at the recorded poses.
    let payload = Payload::from_config(&config.payload);
    let want = payload.attachments_world(&record(123).step.payload.to_pose());
    let got = &samples[123]["payload_attachments_m"]["measured"];
    for (i, p) in want.iter().enumerate() {
        for (j, x) in [p.x, p.y, p.z].iter().enumerate() {
            assert!((got[i][j].as_f64().unwrap() - x).abs() < 1e-12, "{got}");
        }
    }
    assert!(samples[123]["payload_attachments_m"]["desired"].is_array());

    // Decimated: evenly spaced, at most max_points, the last step kept.
    let some = get(&app.router, &format!("{uri}?max_points=50"))
        .await
        .expect(200);
    let kept = some.json["samples"].as_array().unwrap();
    assert_eq!(some.json["stride"], 6);
    assert!(kept.len() <= 50, "{}", kept.len());
    assert_eq!(kept[1]["t_s"], record(6).step.t_s);
    assert_eq!(kept.last().unwrap()["t_s"], record(249).step.t_s);
    assert_eq!(some.json["total_samples"], 250);

    // Bad queries name the parameter; unknown missions are 404 naming the id.
    for q in [
        "max_points=1",
        "max_points=20001",
        "max_points=abc",
        "points=5",
    ] {
        let a = get(&app.router, &format!("{uri}?{q}")).await;
        assert_eq!(a.status.as_u16(), 422, "{q}: {}", a.text);
        if q.starts_with("max_points") {
            assert_eq!(a.field(), Some("max_points"), "{q}: {}", a.text);
        }
    }
    get(&app.router, "/api/v1/missions/msn_nope/track")
        .await
        .expect_error(404, "not_found", Some("id"));
}

#[tokio::test]
async fn a_missions_tlog_downloads_as_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_in(dir.path());
    let app = app_with(config.clone());
    let id = start_mission(&app).await;
    let uri = format!("/api/v1/missions/{id}/tlog");
    get(&app.router, &uri)
        .await
        .expect_error(404, "not_found", Some("id"));

    // A real log: more than one 64 KiB chunk of heartbeats.
    let files = MissionFiles::of(&config, &id);
    let mut log = TlogWriter::create(&files.tlog).unwrap();
    let mut encoder = Encoder::new(255, 190);
    let hb = gcs_heartbeat();
    for k in 0..5000u64 {
        log.write_frame(1_700_000_000_000_000 + 1000 * k, &encoder.encode(&hb))
            .unwrap();
    }
    drop(log);
    let on_disk = std::fs::read(&files.tlog).unwrap();
    assert!(on_disk.len() > 2 * 64 * 1024, "{}", on_disk.len());

    let (status, headers, body) = raw_get(&app, &uri).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(headers[header::CONTENT_TYPE], "application/octet-stream");
    assert_eq!(
        headers[header::CONTENT_DISPOSITION],
        format!("attachment; filename=\"{id}.tlog\"").as_str()
    );
    assert_eq!(
        headers[header::CONTENT_LENGTH],
        on_disk.len().to_string().as_str()
    );
    assert_eq!(body, on_disk);
    assert_eq!(read_tlog(&body, 0).unwrap().len(), 5000);
    // Documented as such (the shared checker sees a non-JSON 200).
    get(&app.router, &uri).await.expect(200);
    get(&app.router, "/api/v1/missions/msn_nope/tlog")
        .await
        .expect_error(404, "not_found", Some("id"));
}

fn anonymous_get(uri: &str, peer: &str) -> Request<Body> {
    let mut req = Request::builder()
        .method(Method::GET)
        .uri(uri)
        .header(header::HOST, "127.0.0.1:8080")
        .body(Body::empty())
        .unwrap();
    req.extensions_mut()
        .insert(ConnectInfo(peer.parse::<SocketAddr>().unwrap()));
    req
}

#[tokio::test]
async fn track_and_tlog_follow_the_access_rules_of_the_reads() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = config_in(dir.path());
    config.api.open_reads_on_loopback = true;
    let app = app_with(config.clone());
    let id = start_mission(&app).await;
    let files = MissionFiles::of(&config, &id);
    TrackWriter::create(&files.track)
        .unwrap()
        .append(&record(0))
        .unwrap();
    TlogWriter::create(&files.tlog).unwrap();
    for what in ["track", "tlog"] {
        let uri = format!("/api/v1/missions/{id}/{what}");
        // Loopback reads are open when configured; a remote peer needs the token.
        let local = send(&app.router, anonymous_get(&uri, "127.0.0.1:40000")).await;
        assert_eq!(local.status.as_u16(), 200, "{what}: {}", local.text);
        send(&app.router, anonymous_get(&uri, "10.1.2.3:40000"))
            .await
            .expect_error(401, "unauthorized", None);
        let op = &document()["paths"][format!("/api/v1/missions/{{id}}/{what}")]["get"];
        assert_eq!(op["x-skyhook-access"], "observer", "{what}");
    }
    let tlog_200 = &document()["paths"]["/api/v1/missions/{id}/tlog"]["get"]["responses"]["200"];
    assert!(
        tlog_200["content"]["application/octet-stream"].is_object(),
        "{tlog_200}"
    );
}
