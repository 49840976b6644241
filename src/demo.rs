//! `skyhook demo`: the whole system on one machine, as a lab would run it.
//!
//! The gateway binds its UDP links, the operator API and dashboard start, the example
//! trajectory is uploaded and planned through the API (its own routes, in process), the
//! simulator starts as a separate process hovering at the plan's first configuration and talks
//! MAVLink over UDP on loopback, the mission is flown through the API, and the paper's Table 1
//! is printed from the mission's metrics. Then the demo keeps serving the dashboard until
//! Ctrl-C, or exits at once with `--exit-after`.

use crate::api::{self, RunError, Server};
use crate::config::Config;
use crate::gateway::mission::{MissionControl, MissionMetrics, MissionPhase, MissionStatus};
use crate::gateway::registry::LinkState;
use crate::gateway::runtime::{GatewayHandle, start_udp};
use crate::gateway::station::StationError;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use serde::Serialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tower::ServiceExt;

/// What the demo flies and how it reports.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Built-in trajectory: `circle`, `line` or `rotate120`.
    pub example: String,
    /// `distance` or `frequency`.
    pub metric: String,
    /// Simulator settings passed to `firmware-sim --sim` (the lab's realism by default).
    pub sim_config: Option<PathBuf>,
    /// The `firmware-sim` binary; `None`: next to the running executable.
    pub sim_binary: Option<PathBuf>,
    /// Longest wait for the vehicles and motion capture to come up (s).
    pub connect_timeout_s: f64,
}

/// Why the demo stopped.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The gateway could not bind its links.
    #[error("starting the gateway: {0}")]
    Gateway(#[from] StationError),
    /// The API could not start.
    #[error("starting the operator API: {0}")]
    Api(#[from] RunError),
    /// The token could not be generated.
    #[error("generating the API token: {0}")]
    Token(String),
    /// The simulator binary is missing or did not start.
    #[error("starting the simulator ({path}): {reason}")]
    Simulator {
        /// The binary.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// An API call answered an error.
    #[error("{what}: HTTP {status}: {body}")]
    Call {
        /// The call.
        what: String,
        /// Its status.
        status: u16,
        /// Its body.
        body: String,
    },
    /// The team did not come up or the mission did not end in time.
    #[error("{0}")]
    Timeout(String),
}

/// The demo's summary: the paper's Table 1 columns and the rest of the mission's metrics.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    /// Mission id.
    pub mission_id: String,
    /// Final phase (`completed` when all went well).
    pub phase: MissionPhase,
    /// Why the team held, if it did.
    pub failsafe_reason: Option<String>,
    /// The trajectory flown.
    pub example: String,
    /// The planning metric.
    pub metric: String,
    /// Waypoints in the plan.
    pub waypoints: usize,
    /// RMS robot position error (m).
    pub robot_rms_m: f64,
    /// RMS payload centre-of-mass error (m).
    pub payload_com_rms_m: f64,
    /// RMS payload orientation error (deg).
    pub payload_orientation_rms_deg: f64,
    /// Smallest measured cone margin.
    pub min_cone_margin: Option<f64>,
    /// Largest estimated cable tension (N).
    pub max_tension_n: f64,
    /// lambda_max (N).
    pub max_tension_limit_n: f64,
    /// Setpoint rate per vehicle (Hz).
    pub setpoint_hz: Vec<f64>,
    /// Time following the plan (s).
    pub duration_s: f64,
    /// The mission's tlog.
    pub tlog: Option<String>,
    /// The dashboard's address (with the token).
    pub dashboard: String,
}

impl DemoSummary {
    fn new(m: &MissionStatus, opts: &DemoOptions, limit: f64, dashboard: String) -> DemoSummary {
        let MissionMetrics {
            robot_rms_m,
            payload_com_rms_m,
            payload_orientation_rms_deg,
            min_cone_margin,
            max_tension_n,
            setpoint_hz,
            duration_s,
            ..
        } = m.metrics.clone();
        DemoSummary {
            mission_id: m.id.clone(),
            phase: m.phase,
            failsafe_reason: m.failsafe_reason.clone(),
            example: opts.example.clone(),
            metric: opts.metric.clone(),
            waypoints: m.waypoints,
            robot_rms_m,
            payload_com_rms_m,
            payload_orientation_rms_deg,
            min_cone_margin,
            max_tension_n,
            max_tension_limit_n: limit,
            setpoint_hz,
            duration_s,
            tlog: m.tlog.clone(),
            dashboard,
        }
    }

    /// The paper's Table 1 beside this run, as text.
    pub fn table(&self) -> String {
        let hz: Vec<String> = self.setpoint_hz.iter().map(|h| format!("{h:.1}")).collect();
        let margin = self
            .min_cone_margin
            .map_or("n/a".to_string(), |m| format!("{m:.3}"));
        let mut s = format!(
            "mission {} ({}, {} waypoints, {} metric): {:?}{}\n\n",
            self.mission_id,
            self.example,
            self.waypoints,
            self.metric,
            self.phase,
            self.failsafe_reason
                .as_ref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default()
        );
        s += "                                      this run    paper, Table 1 (trials 1-6)\n";
        s += &format!(
            "  Robot error (m)                     {:>8.3}    0.087 - 0.106\n",
            self.robot_rms_m
        );
        s += &format!(
            "  Payload center of mass error (m)    {:>8.3}    0.067 - 0.089\n",
            self.payload_com_rms_m
        );
        s += &format!(
            "  Payload orientation error (deg)     {:>8.2}    2.89 - 4.32\n",
            self.payload_orientation_rms_deg
        );
        s += &format!("  Minimum cone margin                 {margin:>8}\n");
        s += &format!(
            "  Maximum cable tension (N)           {:>8.3}    (lambda_max {:.3})\n",
            self.max_tension_n, self.max_tension_limit_n
        );
        s += &format!("  Setpoint rate per vehicle (Hz)      {}\n", hz.join(" "));
        s += &format!(
            "  Time following the plan (s)         {:>8.1}\n",
            self.duration_s
        );
        if let Some(t) = &self.tlog {
            s += &format!("  Telemetry log                       {t}\n");
        }
        s
    }
}

/// A `firmware-sim` process, stopped and reaped when dropped (also when the demo fails, or a
/// signal ends it), and told to die with this process even if this one is killed by SIGKILL
/// ([`crate::cli::DIE_WITH_PARENT_ENV`]). Linux delivers that signal when the *thread* that
/// started the child exits: start it from a thread that lives as long as the simulator should
/// (the demo starts it from the main thread).
#[derive(Debug)]
pub struct SimulatorProcess {
    child: Child,
}

/// How long a stopping simulator gets to print its report and exit on SIGTERM before it is
/// killed (s).
const SIMULATOR_STOP_GRACE_S: f64 = 2.0;

impl SimulatorProcess {
    /// Starts `binary` with the lab config at `config_path`, the vehicles hovering at `robots`
    /// (world frame, m) and, if given, the simulator settings at `sim_config`. Its stdout is
    /// discarded; its stderr is this process's.
    pub fn start(
        binary: &Path,
        config_path: &Path,
        robots: &[[f64; 3]],
        sim_config: Option<&Path>,
    ) -> Result<SimulatorProcess, DemoError> {
        let fail = |reason: String| DemoError::Simulator {
            path: binary.display().to_string(),
            reason,
        };
        if !binary.exists() {
            return Err(fail(
                "not found: build it with `cargo build --release --workspace`".into(),
            ));
        }
        let robots = robots
            .iter()
            .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
            .collect::<Vec<_>>()
            .join(";");
        let mut cmd = Command::new(binary);
        cmd.arg("--config")
            .arg(config_path)
            .arg("--robots")
            .arg(robots)
            .arg("--quiet")
            .env(
                crate::cli::DIE_WITH_PARENT_ENV,
                std::process::id().to_string(),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        if let Some(s) = sim_config {
            cmd.arg("--sim").arg(s);
        }
        let child = cmd.spawn().map_err(|e| fail(e.to_string()))?;
        Ok(SimulatorProcess { child })
    }

    /// The `firmware-sim` next to the running executable (where `cargo build` puts it).
    pub fn default_binary() -> PathBuf {
        std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(|d| d.join("firmware-sim")))
            .unwrap_or_else(|| PathBuf::from("firmware-sim"))
    }

    /// True while it runs.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Its process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Stops it: SIGTERM (its clean stop) and up to [`SIMULATOR_STOP_GRACE_S`] to exit, then
    /// SIGKILL; reaped either way, so no zombie is left.
    pub fn stop(&mut self) {
        if !self.running() {
            return;
        }
        #[cfg(unix)]
        {
            if let Ok(pid) = libc::pid_t::try_from(self.child.id()) {
                // SAFETY: kill(2) on our own child, which has not been reaped yet (try_wait
                // above saw it running), so the id cannot have been reused.
                unsafe { libc::kill(pid, libc::SIGTERM) };
                let deadline = Instant::now() + Duration::from_secs_f64(SIMULATOR_STOP_GRACE_S);
                while Instant::now() < deadline {
                    if !self.running() {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for SimulatorProcess {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A running demo: gateway, API and simulator.
pub struct Demo {
    /// The API server.
    pub server: Server,
    /// The gateway.
    pub gateway: GatewayHandle,
    gateway_thread: Option<std::thread::JoinHandle<()>>,
    /// The simulator.
    pub simulator: Option<SimulatorProcess>,
    /// The summary of the flown mission.
    pub summary: DemoSummary,
}

impl Demo {
    /// Stops the API, the gateway and the simulator.
    pub async fn shutdown(mut self) -> Result<(), DemoError> {
        let stopped = self.server.stop().await;
        self.gateway.stop();
        if let Some(t) = self.gateway_thread.take() {
            let _ = t.join();
        }
        self.simulator = None;
        Ok(stopped?)
    }
}

/// An API call through the router (the same handlers, middleware and auth as over HTTP).
async fn call(
    server: &Server,
    token: &str,
    method: &str,
    path: &str,
    body: Option<Value>,
) -> Result<Value, DemoError> {
    let mut req = Request::builder()
        .method(method)
        .uri(path)
        .header(header::AUTHORIZATION, format!("Bearer {token}"));
    let body = match body {
        Some(v) => {
            req = req.header(header::CONTENT_TYPE, "application/json");
            Body::from(v.to_string())
        }
        None => Body::empty(),
    };
    let what = format!("{method} {path}");
    let req = req.body(body).map_err(|e| DemoError::Call {
        what: what.clone(),
        status: 0,
        body: e.to_string(),
    })?;
    let resp = api::router(server.state().clone())
        .oneshot(req)
        .await
        .map_err(|e| DemoError::Call {
            what: what.clone(),
            status: 0,
            body: e.to_string(),
        })?;
    let status = resp.status();
    let bytes = axum::body::to_bytes(resp.into_body(), 16 << 20)
        .await
        .map_err(|e| DemoError::Call {
            what: what.clone(),
            status: status.as_u16(),
            body: e.to_string(),
        })?;
    let text = String::from_utf8_lossy(&bytes).into_owned();
    if !(status.is_success() || status == StatusCode::ACCEPTED) {
        return Err(DemoError::Call {
            what,
            status: status.as_u16(),
            body: text,
        });
    }
    serde_json::from_str(&text).map_err(|e| DemoError::Call {
        what,
        status: status.as_u16(),
        body: format!("not JSON ({e}): {text}"),
    })
}

/// Runs the demo up to the end of the mission; `progress` gets one line per notable event.
/// The caller keeps the returned [`Demo`] serving (or shuts it down).
pub async fn run(
    mut config: Config,
    config_path: &Path,
    opts: DemoOptions,
    mut progress: impl FnMut(&str),
) -> Result<Demo, DemoError> {
    let token = api::generate_token().map_err(|e| DemoError::Token(e.to_string()))?;
    config.api.token = Some(token.clone());
    config.api.open_reads_on_loopback = true;
    let config = Arc::new(config);
    let (gateway, gateway_thread) = start_udp(config.clone())?;
    let control: Arc<dyn MissionControl> = Arc::new(gateway.clone());
    let server = api::start(config.clone(), control).await?;
    let dashboard = format!("http://{}/#token={token}", server.local_addr());
    progress(&format!("dashboard: {dashboard}"));
    progress(&format!("API token: {token}"));

    let example = call(
        &server,
        &token,
        "GET",
        &format!("/api/v1/examples/{}", opts.example),
        None,
    )
    .await?;
    let trajectory = call(
        &server,
        &token,
        "POST",
        "/api/v1/trajectories",
        Some(example),
    )
    .await?;
    let trajectory_id = trajectory["id"].as_str().unwrap_or_default().to_string();
    let planned = call(
        &server,
        &token,
        "POST",
        "/api/v1/plans",
        Some(json!({
            "trajectory_id": trajectory_id,
            "metric": opts.metric,
            "samples": config.planner.samples,
            "seed": config.planner.seed,
        })),
    )
    .await?;
    let plan_id = planned["id"].as_str().unwrap_or_default().to_string();
    let plan: crate::planning::Plan =
        serde_json::from_value(planned["plan"].clone()).map_err(|e| DemoError::Call {
            what: "POST /api/v1/plans".into(),
            status: 201,
            body: format!("plan does not parse: {e}"),
        })?;
    progress(&format!(
        "planned `{}` ({} waypoints, {} metric): total robot path {:.2} m, min cone margin {:.3}",
        opts.example,
        plan.waypoints.len(),
        opts.metric,
        plan.totals.total_path_length,
        plan.totals.min_cone_margin
    ));

    let binary = opts
        .sim_binary
        .clone()
        .unwrap_or_else(SimulatorProcess::default_binary);
    let mut simulator = SimulatorProcess::start(
        &binary,
        config_path,
        &plan.waypoints[0].robots,
        opts.sim_config.as_deref(),
    )?;
    progress("simulator started: three vehicles hovering at the plan's first configuration");
    let deadline = Instant::now() + Duration::from_secs_f64(opts.connect_timeout_s);
    loop {
        let t = gateway.telemetry();
        let connected = t.vehicles.iter().all(|v| v.link == LinkState::Connected);
        if connected && t.payload.measured.is_some() {
            break;
        }
        if !simulator.running() {
            return Err(DemoError::Simulator {
                path: binary.display().to_string(),
                reason: "exited before the vehicles connected".into(),
            });
        }
        if Instant::now() > deadline {
            return Err(DemoError::Timeout(format!(
                "the vehicles did not connect within {} s (links: {:?})",
                opts.connect_timeout_s,
                t.vehicles.iter().map(|v| v.link).collect::<Vec<_>>()
            )));
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    progress("vehicles connected over MAVLink/UDP, motion capture streaming");

    let mission = call(
        &server,
        &token,
        "POST",
        "/api/v1/missions",
        Some(json!({ "plan_id": plan_id })),
    )
    .await?;
    let mission_id = mission["id"].as_str().unwrap_or_default().to_string();
    progress(&format!("mission {mission_id} started"));
    let mut phase = MissionPhase::Pending;
    let mut last_report = Instant::now();
    let status = loop {
        let t = gateway.telemetry();
        if let Some(m) = t.mission.as_ref().filter(|m| m.id == mission_id) {
            if m.phase != phase {
                phase = m.phase;
                progress(&format!("mission phase: {phase:?}"));
            }
            if phase == MissionPhase::Following && last_report.elapsed() > Duration::from_secs(10) {
                last_report = Instant::now();
                progress(&format!(
                    "  progress s = {:.2} of {}, cone margin {}",
                    m.progress_s,
                    m.waypoints.saturating_sub(1),
                    t.payload
                        .cone_margin
                        .map_or("n/a".into(), |c| format!("{c:.3}"))
                ));
            }
            // Final, and the vehicles released (holding on their own).
            let released = !t.vehicles.iter().any(|v| v.mode_name == "OFFBOARD");
            if m.phase.is_final() && released {
                break m.clone();
            }
        }
        if !simulator.running() {
            return Err(DemoError::Simulator {
                path: binary.display().to_string(),
                reason: "exited during the mission".into(),
            });
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let summary = DemoSummary::new(&status, &opts, config.limits.max_tension_n, dashboard);
    Ok(Demo {
        server,
        gateway,
        gateway_thread: Some(gateway_thread),
        simulator: Some(simulator),
        summary,
    })
}
