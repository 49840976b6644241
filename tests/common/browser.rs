//! Debian's headless Chromium for the dashboard tests: the command line (with SwiftShader for
//! WebGL), and a small DevTools-protocol client (evaluate JavaScript, wait for a condition,
//! capture a screenshot, collect the page's uncaught exceptions and console errors).
//!
//! Chromium is required, not optional: without it the tests fail and say how to install it.

#![allow(dead_code)]

use base64::Engine;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::Message;

/// Where Debian installs Chromium.
pub const CHROMIUM: &str = "/usr/bin/chromium";

/// Chromium headless with a fresh profile in `profile`, quiet (no network of its own), with
/// WebGL on SwiftShader (no GPU in CI).
pub fn chromium(profile: &Path) -> Command {
    assert!(
        Path::new(CHROMIUM).exists(),
        "this test needs Debian's headless Chromium at {CHROMIUM}: install it with \
         `apt-get install -y chromium` (.ci/run does)"
    );
    let mut cmd = Command::new(CHROMIUM);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--hide-scrollbars",
    ])
    .arg(format!("--user-data-dir={}", profile.display()));
    cmd
}

type Pending = Arc<Mutex<HashMap<u64, oneshot::Sender<Value>>>>;
type Sink = futures_util::stream::SplitSink<
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
    Message,
>;

/// A headless Chromium with one page, driven over the DevTools protocol. Killed on drop.
pub struct Browser {
    child: Child,
    _profile: tempfile::TempDir,
    sink: tokio::sync::Mutex<Sink>,
    pending: Pending,
    next_id: Mutex<u64>,
    session: String,
    /// Uncaught exceptions and console errors of the page, as text.
    pub problems: Arc<Mutex<Vec<String>>>,
    reader: tokio::task::JoinHandle<()>,
}

impl Drop for Browser {
    fn drop(&mut self) {
        self.reader.abort();
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The text of a `Runtime.exceptionThrown` or `Runtime.consoleAPICalled` (error) event.
fn problem_of(event: &Value) -> Option<String> {
    match event["method"].as_str()? {
        "Runtime.exceptionThrown" => {
            let d = &event["params"]["exceptionDetails"];
            Some(format!(
                "exception: {} {}",
                d["text"].as_str().unwrap_or(""),
                d["exception"]["description"].as_str().unwrap_or("")
            ))
        }
        "Runtime.consoleAPICalled" if event["params"]["type"] == "error" => {
            let args: Vec<String> = event["params"]["args"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|a| {
                    a["value"]
                        .as_str()
                        .map(str::to_string)
                        .or_else(|| a["description"].as_str().map(str::to_string))
                        .unwrap_or_default()
                })
                .collect();
            Some(format!("console.error: {}", args.join(" ")))
        }
        _ => None,
    }
}

impl Browser {
    /// Starts Chromium with a `width` x `height` window and opens one blank page.
    pub async fn launch(width: u32, height: u32) -> Browser {
        let profile = tempfile::tempdir().unwrap();
        let mut child = chromium(profile.path())
            .arg(format!("--window-size={width},{height}"))
            .arg("--remote-debugging-port=0")
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start chromium");
        // Chromium prints the browser's DevTools websocket on stderr.
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(at) = line.find("ws://") {
                    let _ = tx.send(line[at..].trim().to_string());
                }
            }
        });
        let url = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("chromium printed its DevTools address within 60 s");
        let (ws, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .expect("connect to chromium's DevTools");
        let (sink, mut source) = ws.split();
        let pending: Pending = Arc::new(Mutex::new(HashMap::new()));
        let problems = Arc::new(Mutex::new(Vec::new()));
        let reader = tokio::spawn({
            let pending = pending.clone();
            let problems = problems.clone();
            async move {
                while let Some(Ok(msg)) = source.next().await {
                    let Message::Text(text) = msg else { continue };
                    let Ok(v) = serde_json::from_str::<Value>(&text) else {
                        continue;
                    };
                    if let Some(id) = v["id"].as_u64() {
                        if let Some(tx) = pending.lock().unwrap().remove(&id) {
                            let _ = tx.send(v);
                        }
                    } else if let Some(p) = problem_of(&v) {
                        problems.lock().unwrap().push(p);
                    }
                }
            }
        });
        let mut browser = Browser {
            child,
            _profile: profile,
            sink: tokio::sync::Mutex::new(sink),
            pending,
            next_id: Mutex::new(0),
            session: String::new(),
            problems,
            reader,
        };
        let target = browser
            .call("Target.createTarget", json!({"url": "about:blank"}))
            .await;
        let attached = browser
            .call(
                "Target.attachToTarget",
                json!({"targetId": target["targetId"], "flatten": true}),
            )
            .await;
        browser.session = attached["sessionId"].as_str().unwrap().to_string();
        browser.call("Runtime.enable", json!({})).await;
        browser.call("Page.enable", json!({})).await;
        browser.set_viewport(width, height).await;
        browser
    }

    /// One DevTools command (on the page once attached); panics on a protocol error.
    pub async fn call(&self, method: &str, params: Value) -> Value {
        let id = {
            let mut n = self.next_id.lock().unwrap();
            *n += 1;
            *n
        };
        let (tx, rx) = oneshot::channel();
        self.pending.lock().unwrap().insert(id, tx);
        let mut msg = json!({"id": id, "method": method, "params": params});
        if !self.session.is_empty() {
            msg["sessionId"] = json!(self.session);
        }
        self.sink
            .lock()
            .await
            .send(Message::Text(msg.to_string().into()))
            .await
            .expect("send to chromium");
        let answer = tokio::time::timeout(Duration::from_secs(60), rx)
            .await
            .unwrap_or_else(|_| panic!("chromium did not answer {method} within 60 s"))
            .expect("chromium's DevTools connection closed");
        assert!(
            answer.get("error").is_none(),
            "{method}: {}",
            answer["error"]
        );
        answer["result"].clone()
    }

    /// The page's viewport, in CSS pixels.
    pub async fn set_viewport(&self, width: u32, height: u32) {
        self.call(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false}),
        )
        .await;
    }

    /// Opens `url`.
    pub async fn navigate(&self, url: &str) {
        self.call("Page.navigate", json!({"url": url})).await;
    }

    /// The value of the JavaScript expression `expr` (promises awaited); panics if it throws.
    pub async fn eval(&self, expr: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({"expression": expr, "awaitPromise": true, "returnByValue": true}),
            )
            .await;
        assert!(
            r.get("exceptionDetails").is_none(),
            "{expr} threw: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    /// Waits until `expr` is truthy (polling every 250 ms; while it throws, e.g. before the page
    /// has loaded, it counts as false); panics after `timeout`, showing `explain` evaluated then.
    pub async fn wait_for(&self, what: &str, expr: &str, timeout: Duration, explain: &str) {
        let deadline = Instant::now() + timeout;
        let guarded =
            format!("(() => {{ try {{ return ({expr}); }} catch (e) {{ return false; }} }})()");
        let explain = format!(
            "(() => {{ try {{ return ({explain}); }} catch (e) {{ return String(e); }} }})()"
        );
        loop {
            let v = self.eval(&guarded).await;
            let truthy = match &v {
                Value::Bool(b) => *b,
                Value::Null => false,
                Value::Number(n) => n.as_f64() != Some(0.0),
                Value::String(s) => !s.is_empty(),
                _ => true,
            };
            if truthy {
                return;
            }
            if Instant::now() > deadline {
                let state = self.eval(&explain).await;
                panic!(
                    "{what}: not within {timeout:?}; page says {state}; problems {:?}",
                    self.problems()
                );
            }
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
    }

    /// Uncaught exceptions and console errors so far.
    pub fn problems(&self) -> Vec<String> {
        self.problems.lock().unwrap().clone()
    }

    /// A PNG of the whole page (the viewport grown to the page's height for the capture),
    /// scaled by `scale`, at `path`; returns its size in bytes.
    pub async fn screenshot(&self, path: &Path, width: u32, height: u32, scale: f64) -> usize {
        let metrics = self.call("Page.getLayoutMetrics", json!({})).await;
        let full = metrics["cssContentSize"]["height"]
            .as_f64()
            .unwrap_or(height as f64)
            .ceil() as u32;
        self.set_viewport(width, full.max(height)).await;
        // Let the page lay out and the charts and the scene redraw at the new size.
        tokio::time::sleep(Duration::from_millis(800)).await;
        let clip =
            json!({"x": 0, "y": 0, "width": width, "height": full.max(height), "scale": scale});
        let shot = self
            .call(
                "Page.captureScreenshot",
                json!({"format": "png", "clip": clip}),
            )
            .await;
        self.set_viewport(width, height).await;
        let png = base64::engine::general_purpose::STANDARD
            .decode(shot["data"].as_str().unwrap())
            .unwrap();
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).unwrap();
        }
        std::fs::write(path, &png).unwrap();
        png.len()
    }
}

/// A file under the target directory's `tmp` (kept after the test, as an artifact).
pub fn artifact(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}
