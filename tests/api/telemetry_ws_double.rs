//! The telemetry websocket against the MissionControl TEST DOUBLE (not the gateway): frames at
//! most at the configured rate with skip-ahead to the newest snapshot, the token by header or
//! subprotocol, a client that never reads is dropped without blocking the publisher or the
//! other clients, and one that stops reading small frames (which kernel buffers would hold for
//! minutes) is dropped within `api.telemetry_send_timeout_s` by the ping deadline. (The
//! end-to-end test against the simulator belongs to the gateway.)
//!
//! The timing tests run on a paused tokio clock (`start_paused`): the server's rate ticker, its
//! ping schedule and send timeout, the double's publisher and the clients all count virtual
//! time, which moves only when every task waits, so their rates and deadlines are checked
//! exactly, whatever the machine's speed or load. Their sockets are real loopback TCP.

use crate::support::*;
use futures_util::StreamExt;
use serde_json::Value;
use skyhook::api::auth::{WS_PROTOCOL, ws_bearer_protocol};
use skyhook::api::{self, AppState, Auth};
use skyhook::config::Config;
use skyhook::store::Store;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message};

/// An API served over TCP on the test double.
pub(crate) struct Served {
    pub(crate) addr: SocketAddr,
    pub(crate) state: AppState,
    pub(crate) control: Arc<DoubleControl>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    _dir: tempfile::TempDir,
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }
}

/// Serves `config`'s API on an ephemeral loopback port (`api::serve`, the real server loop).
pub(crate) async fn serve_double(config: Config) -> Served {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path(), 0).unwrap();
    let control = DoubleControl::new();
    let auth = Auth::from_config_and_env(&config.api, |_| None).unwrap();
    let state = AppState::new(Arc::new(config), store, control.clone(), auth).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(api::serve(listener, state.clone(), async move {
        let _ = rx.await;
    }));
    Served {
        addr,
        state,
        control,
        stop: Some(tx),
        _dir: dir,
    }
}

fn ws_request(addr: SocketAddr, query: &str) -> tungstenite::handshake::client::Request {
    let mut req = format!("ws://{addr}/api/v1/telemetry{query}")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("authorization", format!("Bearer {TOKEN}").parse().unwrap());
    req
}

async fn next_frame<S>(ws: &mut S) -> Value
where
    S: futures_util::Stream<Item = Result<Message, tungstenite::Error>> + Unpin,
{
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a frame within 10 s")
            .expect("the stream is open")
            .unwrap();
        if let Message::Text(t) = msg {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

#[tokio::test(start_paused = true)]
async fn frames_respect_the_rate_and_skip_to_the_newest_snapshot() {
    let mut config = test_config();
    config.api.telemetry_hz = 20.0;
    let s = serve_double(config).await;
    // The publisher runs at 400 Hz, twenty times the websocket's rate.
    let publisher = s.control.spawn_counter(400.0, 0);
    let (mut ws, response) = tokio_tungstenite::connect_async(ws_request(s.addr, ""))
        .await
        .unwrap();
    assert_eq!(response.status(), 101);
    let first = next_frame(&mut ws).await;
    // The frame is the telemetry snapshot plus the attachment points.
    validate(
        &serde_json::json!({"$ref": "#/components/schemas/TelemetryFrame"}),
        &first,
    )
    .unwrap();
    assert_eq!(first["vehicles"].as_array().unwrap().len(), 3);
    assert_eq!(first["vehicles"][0]["mode_name"], "OFFBOARD");
    let corners = first["payload_attachments_m"]["measured"]
        .as_array()
        .unwrap();
    assert_eq!(corners.len(), 3);
    let start = Instant::now();
    let mut times = vec![first["time_s"].as_f64().unwrap()];
    while start.elapsed() < Duration::from_millis(1500) {
        times.push(next_frame(&mut ws).await["time_s"].as_f64().unwrap());
    }
    let elapsed = start.elapsed().as_secs_f64();
    let published = s.control.published() as f64;
    drop(publisher);
    let frames = times.len() as f64;
    // Never faster than api.telemetry_hz (one extra for the first frame, one for a tick
    // boundary), and at that rate (the publisher always has a newer snapshot).
    assert!(
        frames <= 20.0 * elapsed + 2.0,
        "{frames} frames in {elapsed} s"
    );
    assert!(
        frames >= 20.0 * elapsed - 2.0,
        "{frames} frames in {elapsed} s"
    );
    // On the publisher's own clock (time_s counts its 400 Hz publications): every frame is
    // newer than the last by about a period's 20 snapshots (less at most the one a frame waits
    // for), the ones in between skipped, not queued.
    let gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(gaps.iter().all(|&g| g >= 18.0), "{times:?}");
    // The last frame is a recent snapshot, not an old one from a queue.
    assert!(
        published - times.last().unwrap() <= 21.0,
        "last frame {} of {published} published",
        times.last().unwrap()
    );
    assert!(s.state.telemetry_clients() == 1);
}

#[tokio::test]
async fn the_token_by_subprotocol_and_the_refusals() {
    let s = serve_double(test_config()).await;
    // Browsers: the token as a subprotocol, the server selects the telemetry protocol.
    let mut req = format!("ws://{}/api/v1/telemetry?hz=5", s.addr)
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "sec-websocket-protocol",
        format!("{WS_PROTOCOL}, {}", ws_bearer_protocol(TOKEN))
            .parse()
            .unwrap(),
    );
    let (mut ws, response) = tokio_tungstenite::connect_async(req).await.unwrap();
    assert_eq!(response.headers()["sec-websocket-protocol"], WS_PROTOCOL);
    assert_eq!(next_frame(&mut ws).await["time_s"], 0.0);
    drop(ws);

    let refused = |status: u16, req| async move {
        match tokio_tungstenite::connect_async(req).await {
            Err(tungstenite::Error::Http(r)) => {
                assert_eq!(r.status().as_u16(), status);
                let body: Value = serde_json::from_slice(r.body().as_deref().unwrap()).unwrap();
                body["error"]["code"].as_str().unwrap().to_string()
            }
            other => panic!("expected HTTP {status}, got {other:?}"),
        }
    };
    let anon = format!("ws://{}/api/v1/telemetry", s.addr)
        .into_client_request()
        .unwrap();
    assert_eq!(refused(401, anon).await, "unauthorized");
    let mut wrong = format!("ws://{}/api/v1/telemetry", s.addr)
        .into_client_request()
        .unwrap();
    wrong.headers_mut().insert(
        "sec-websocket-protocol",
        format!(
            "{WS_PROTOCOL}, {}",
            ws_bearer_protocol("not-the-token-at-all")
        )
        .parse()
        .unwrap(),
    );
    assert_eq!(refused(401, wrong).await, "unauthorized");
    assert_eq!(
        refused(422, ws_request(s.addr, "?hz=1000")).await,
        "invalid"
    );
}

#[tokio::test(start_paused = true)]
async fn a_client_that_never_reads_is_dropped_and_blocks_nobody() {
    let mut config = test_config();
    config.api.telemetry_hz = 50.0;
    config.api.telemetry_send_timeout_s = 0.3;
    let s = serve_double(config).await;
    // 50 Hz of ~100 kB frames: 5 MB/s toward a client that takes nothing.
    let publisher = s.control.spawn_counter(100.0, 100_000);

    // The stalled client: a small receive buffer, the handshake, then never a read.
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = socket.connect(s.addr).await.unwrap();
    let (stalled, _) = tokio_tungstenite::client_async(ws_request(s.addr, ""), stream)
        .await
        .unwrap();
    // A healthy client next to it.
    let (mut healthy, _) = tokio_tungstenite::connect_async(ws_request(s.addr, "?hz=10"))
        .await
        .unwrap();
    assert_eq!(s.state.telemetry_clients(), 2);

    let start = Instant::now();
    let published_at_start = s.control.published();
    let mut healthy_frames = 0u64;
    while s.state.telemetry_clients() > 1 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the stalled client was not dropped"
        );
        next_frame(&mut healthy).await;
        healthy_frames += 1;
    }
    let stall = start.elapsed();
    println!(
        "a websocket client that never read 100 kB frames was seen dropped {stall:?} after \
         both clients connected (api.telemetry_send_timeout_s = 0.3 s)"
    );
    // Dropped by the send timeout or the ping deadline (pings every quarter of the timeout,
    // answered within half; a blocked send ends at that deadline), noticed by the next healthy
    // frame (a period of 10 Hz).
    let timeout = Duration::from_secs_f64(0.3);
    assert!(
        stall <= timeout + Duration::from_millis(100),
        "dropped {stall:?} after it connected"
    );
    // The healthy client kept getting frames while the other one stalled, and still does.
    assert!(healthy_frames >= 1);
    let before = next_frame(&mut healthy).await["time_s"].as_f64().unwrap();
    let after = next_frame(&mut healthy).await["time_s"].as_f64().unwrap();
    assert!(after > before);
    // The publisher never waited for a client: it kept its 100 Hz through the stall.
    let during = (s.control.published() - published_at_start) as f64;
    assert!(
        during >= 100.0 * stall.as_secs_f64() - 1.0,
        "{during} publications in {stall:?}"
    );
    drop(publisher);
    drop(stalled);
}

/// Reads one byte at a time up to the end of an HTTP head (nothing past it).
async fn read_head(tcp: &mut tokio::net::TcpStream) -> String {
    use tokio::io::AsyncReadExt;
    let mut head = Vec::new();
    while !head.ends_with(b"\r\n\r\n") {
        let mut b = [0u8; 1];
        let n = tokio::time::timeout(Duration::from_secs(10), tcp.read(&mut b))
            .await
            .expect("the handshake answer within 10 s")
            .unwrap();
        assert_eq!(n, 1, "closed during the handshake: {head:?}");
        head.push(b[0]);
    }
    String::from_utf8_lossy(&head).into_owned()
}

#[tokio::test(start_paused = true)]
async fn a_client_that_stops_reading_is_dropped_within_the_send_timeout() {
    let timeout = Duration::from_secs(1);
    let mut config = test_config();
    config.api.telemetry_hz = 20.0;
    config.api.telemetry_send_timeout_s = timeout.as_secs_f64();
    let s = serve_double(config).await;
    // Small frames (a few kB at 20 Hz): the kernel's socket buffers would take them for minutes
    // before a send blocked.
    let publisher = s.control.spawn_counter(50.0, 0);
    // A raw TCP websocket client: the upgrade, the 101 head, then never another read.
    let mut raw = tokio::net::TcpStream::connect(s.addr).await.unwrap();
    use tokio::io::AsyncWriteExt;
    raw.write_all(
        format!(
            "GET /api/v1/telemetry HTTP/1.1\r\nHost: {}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\nAuthorization: Bearer {TOKEN}\r\n\r\n",
            s.addr
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    let head = read_head(&mut raw).await;
    let stopped_reading = Instant::now();
    assert!(head.starts_with("HTTP/1.1 101"), "{head}");
    // A client that reads (tungstenite answers the pings as it reads), next to it.
    let (mut reading, _) = tokio_tungstenite::connect_async(ws_request(s.addr, ""))
        .await
        .unwrap();
    assert_eq!(s.state.telemetry_clients(), 2);
    while s.state.telemetry_clients() > 1 {
        assert!(
            stopped_reading.elapsed() < Duration::from_secs(30),
            "the client that stopped reading was not dropped"
        );
        next_frame(&mut reading).await;
    }
    let dropped_after = stopped_reading.elapsed();
    println!(
        "a websocket client that stopped reading was dropped {dropped_after:?} later \
         (api.telemetry_send_timeout_s = {timeout:?})"
    );
    // Within the send timeout, not after buffers filled; noticed by the reading client's next
    // frame (a 20 Hz period, and a 50 Hz publication it waits for).
    assert!(
        dropped_after <= timeout + Duration::from_millis(70),
        "dropped {dropped_after:?} after it stopped reading"
    );
    // The reading client stays, through several ping deadlines.
    let kept = Instant::now();
    while kept.elapsed() < timeout * 3 {
        next_frame(&mut reading).await;
    }
    assert_eq!(s.state.telemetry_clients(), 1);
    drop(publisher);
    drop(raw);
}
