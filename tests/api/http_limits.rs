//! The HTTP server's limits over real TCP (`api::serve`): partial headers are closed after
//! `api.header_timeout_s` while `/api/v1/health` keeps answering, an idle keep-alive connection
//! lives past the header timeout and is closed after `api.idle_timeout_s`, a body that does not
//! arrive within `api.body_timeout_s` fails, at most `api.max_connections` are served at once,
//! and the peer address still reaches the loopback rule.

use crate::support::*;
use crate::telemetry_ws_double::serve_double;
use axum::http::Method;
use skyhook::config::Config;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::Instant;

fn limited(header_s: f64, idle_s: f64, body_s: f64, max_connections: usize) -> Config {
    let mut c = test_config();
    c.api.header_timeout_s = header_s;
    c.api.idle_timeout_s = idle_s;
    c.api.body_timeout_s = body_s;
    c.api.max_connections = max_connections;
    c.validate().unwrap();
    c
}

/// A connection that sent the start of a request's headers and stops there.
async fn partial_headers(addr: SocketAddr) -> (TcpStream, Instant) {
    let opened = Instant::now();
    let mut c = TcpStream::connect(addr).await.unwrap();
    c.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        .await
        .unwrap();
    (c, opened)
}

/// `count` connections holding partial headers.
async fn hold_partial(addr: SocketAddr, count: usize) -> Vec<(TcpStream, Instant)> {
    let mut held = Vec::with_capacity(count);
    for _ in 0..count {
        held.push(partial_headers(addr).await);
    }
    held
}

/// Reads (and discards) until the server closes the connection; when it did. Gives up (and
/// fails) after `limit`.
async fn closed_by_server(mut c: TcpStream, limit: Duration) -> Instant {
    let mut buf = [0u8; 4096];
    let read_all = async {
        loop {
            match c.read(&mut buf).await {
                Ok(0) | Err(_) => return Instant::now(),
                Ok(_) => {}
            }
        }
    };
    tokio::time::timeout(limit, read_all)
        .await
        .expect("the server closed the connection")
}

/// Asserts that `elapsed` ended because `limit` ran out: not before it (5% for the clocks), and
/// within 3 s of it (the watchdog's lateness on a loaded machine).
fn ended_by(what: &str, elapsed: Duration, limit: Duration) {
    assert!(
        elapsed >= limit.mul_f64(0.95),
        "{what} after {elapsed:?}, limit {limit:?}"
    );
    assert!(
        elapsed <= limit + Duration::from_secs(3),
        "{what} after {elapsed:?}, limit {limit:?}"
    );
}

/// Asks for `/api/v1/health` on a kept-alive connection; the answer's status.
async fn health_on(c: &mut TcpStream) -> u16 {
    c.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        .await
        .unwrap();
    read_response(c).await.0
}

/// Reads one response (head and a `Content-Length` body) from `c`; its status code.
async fn read_response(c: &mut TcpStream) -> (u16, String) {
    let mut data = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        let n = tokio::time::timeout(Duration::from_secs(10), c.read(&mut buf))
            .await
            .expect("a response within 10 s")
            .unwrap();
        assert!(n > 0, "closed before a whole response: {data:?}");
        data.extend_from_slice(&buf[..n]);
        let text = String::from_utf8_lossy(&data).to_string();
        let Some(end) = text.find("\r\n\r\n") else {
            continue;
        };
        let length: usize = text[..end]
            .lines()
            .find_map(|l| {
                let (k, v) = l.split_once(':')?;
                k.eq_ignore_ascii_case("content-length")
                    .then(|| v.trim().parse().ok())?
            })
            .unwrap_or(0);
        if data.len() >= end + 4 + length {
            let status = text[9..12].parse().unwrap();
            return (status, text[end + 4..end + 4 + length].to_string());
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn partial_headers_are_closed_after_the_header_timeout_while_health_answers() {
    let header = Duration::from_secs(2);
    let s = serve_double(limited(header.as_secs_f64(), 30.0, 5.0, 1000)).await;
    let held = hold_partial(s.addr, 300).await;
    // While all 300 are held, the API answers on a connection of its own.
    http(s.addr, Method::GET, "/api/v1/health", None, false)
        .await
        .expect(200);
    let answered = Instant::now();
    let closes = futures_util::future::join_all(held.into_iter().map(|(c, opened)| async move {
        (
            opened,
            closed_by_server(c, header + Duration::from_secs(10)).await,
        )
    }))
    .await;
    let first_close = closes.iter().map(|&(_, closed)| closed).min().unwrap();
    assert!(
        answered < first_close,
        "health answered only after the held connections went"
    );
    let open_for: Vec<f64> = closes.iter().map(|&(o, c)| (c - o).as_secs_f64()).collect();
    println!(
        "{} partial-header connections closed {:.2} to {:.2} s after opening \
         (api.header_timeout_s = {}); /api/v1/health answered while all were held",
        open_for.len(),
        open_for.iter().copied().fold(f64::INFINITY, f64::min),
        open_for.iter().copied().fold(0.0, f64::max),
        header.as_secs_f64()
    );
    for (opened, closed) in closes {
        ended_by(
            "a partial-header connection closed",
            closed - opened,
            header,
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_keep_alive_connection_outlives_the_header_timeout_until_the_idle_timeout() {
    let (header, idle) = (Duration::from_millis(500), Duration::from_secs(3));
    let s = serve_double(limited(header.as_secs_f64(), idle.as_secs_f64(), 5.0, 100)).await;
    let mut c = TcpStream::connect(s.addr).await.unwrap();
    for _ in 0..2 {
        assert_eq!(health_on(&mut c).await, 200);
        // Longer than the header timeout between requests: kept alive all the same.
        tokio::time::sleep(header * 3).await;
    }
    assert_eq!(health_on(&mut c).await, 200);
    let idle_since = Instant::now();
    let closed = closed_by_server(c, idle + Duration::from_secs(10)).await;
    let after = closed - idle_since;
    println!("idle keep-alive connection closed after {after:?} (api.idle_timeout_s = {idle:?})");
    ended_by("the idle connection closed", after, idle);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_that_does_not_arrive_in_time_fails() {
    let body = Duration::from_secs(1);
    let s = serve_double(limited(5.0, 30.0, body.as_secs_f64(), 100)).await;
    let mut c = TcpStream::connect(s.addr).await.unwrap();
    let sent = Instant::now();
    c.write_all(
        format!(
            "POST /api/v1/trajectories HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer \
             {TOKEN}\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{{\"na"
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    let (status, text) = read_response(&mut c).await;
    let after = sent.elapsed();
    println!("a body 996 bytes short: {status} after {after:?} (api.body_timeout_s = {body:?})");
    assert_eq!(status, 400, "{text}");
    assert!(text.contains("api.body_timeout_s"), "{text}");
    ended_by("the short body answered", after, body);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_most_max_connections_are_open_at_once() {
    let header = Duration::from_secs(1);
    let s = serve_double(limited(header.as_secs_f64(), 30.0, 5.0, 20)).await;
    let held = hold_partial(s.addr, 20).await;
    // The 21st waits in the backlog until the header timeout frees the slots.
    let asked = Instant::now();
    http(s.addr, Method::GET, "/api/v1/health", None, false)
        .await
        .expect(200);
    let waited = asked.elapsed();
    println!("with 20 connections held at api.max_connections = 20, the 21st waited {waited:?}");
    let first_opened = held.iter().map(|&(_, o)| o).min().unwrap();
    assert!(
        Instant::now() - first_opened >= header.mul_f64(0.95),
        "served after {waited:?}, before any slot was free"
    );
    for (c, _) in held {
        closed_by_server(c, Duration::from_secs(10)).await;
    }
}

#[tokio::test]
async fn the_peer_address_reaches_the_loopback_rule() {
    let mut config = test_config();
    config.api.open_reads_on_loopback = true;
    let s = serve_double(config).await;
    // No token: the loopback peer (from the server's accept) and Host let the read in...
    http(s.addr, Method::GET, "/api/v1/vehicles", None, false)
        .await
        .expect(200);
    // ...but not a write.
    http(
        s.addr,
        Method::POST,
        "/api/v1/trajectories",
        Some(&example_upload("line")),
        false,
    )
    .await
    .expect(401);
}
