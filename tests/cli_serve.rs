//! `skyhook serve`: the binary starts the gateway over UDP and the API, prints its URL, serves
//! (and persists) until SIGTERM, then exits cleanly; bad arguments exit 2 with one line.

mod support;

use axum::http::Method;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::*;

fn skyhook() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_skyhook"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// A configuration on free loopback UDP ports, with the test token.
fn config_file(dir: &std::path::Path) -> std::path::PathBuf {
    let sockets: Vec<std::net::UdpSocket> = (0..4)
        .map(|_| std::net::UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    let port = |i: usize| sockets[i].local_addr().unwrap().port();
    let mut toml = String::new();
    for i in 0..3 {
        toml += &format!(
            "[[network.vehicles]]\nsystem_id = {}\nlisten = \"127.0.0.1:{}\"\nremote = \"127.0.0.1:9\"\n",
            i + 1,
            port(i)
        );
    }
    toml += &format!(
        "[mocap]\nlisten = \"127.0.0.1:{}\"\n[api]\ntoken = \"{TOKEN}\"\nbind = \"127.0.0.1:0\"\n",
        port(3)
    );
    let path = dir.join("lab.toml");
    std::fs::write(&path, toml).unwrap();
    drop(sockets);
    path
}

#[tokio::test]
async fn serve_prints_its_url_serves_and_stops_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_file(dir.path());
    let data = dir.path().join("store");
    let mut child = skyhook()
        .args(["serve", "--config"])
        .arg(&config)
        .arg("--data-dir")
        .arg(&data)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let line = tokio::task::spawn_blocking(move || {
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line).unwrap();
        line
    })
    .await
    .unwrap();
    let addr: std::net::SocketAddr = line
        .trim()
        .strip_prefix("serving on http://")
        .and_then(|s| s.strip_suffix('/'))
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .parse()
        .unwrap();
    let h = http(addr, Method::GET, "/api/v1/health", None, false)
        .await
        .expect(200);
    assert_eq!(h.json["token_configured"], true);
    // The real gateway's registry: three vehicles, none heard from.
    let v = http(addr, Method::GET, "/api/v1/vehicles", None, true)
        .await
        .expect(200);
    assert_eq!(v.json["items"].as_array().unwrap().len(), 3);
    assert_eq!(v.json["items"][0]["link"], "waiting");
    http(
        addr,
        Method::POST,
        "/api/v1/trajectories",
        Some(&example_upload("line")),
        true,
    )
    .await
    .expect(201);
    assert!(data.join(skyhook::store::DATABASE_FILE).exists());

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("skyhook serve did not stop on SIGTERM");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "{status}");
}

#[test]
fn bad_serve_arguments_exit_2_with_one_line() {
    for args in [
        vec!["serve", "--bind", "nonsense"],
        vec!["serve", "--config", "/nonexistent/lab.toml"],
        vec!["serve", "--data-dir", ""],
    ] {
        let out = skyhook().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
}
