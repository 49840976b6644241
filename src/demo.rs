//! `skyhook demo`: the whole system on one machine, as a lab would run it.
//!
//! The gateway binds its UDP links, the operator API and dashboard start, the example
//! trajectory is uploaded and planned through the API (its own routes, in process; the plan job
//! polled until done), the simulator starts as a separate process hovering at the plan's first
//! configuration and talks MAVLink over UDP on loopback, the mission is flown through the API, and the paper's Table 1
//! is printed from the mission's metrics. Then the demo keeps serving the dashboard until
//! Ctrl-C, or exits at once with `--exit-after`.

use crate::api::{self, RunError, Server};
use crate::config::{Config, MissionStart, MocapSourceKind};
use crate::gateway::mission::{
    MissionControl, MissionMetrics, MissionPhase, MissionStatus, Telemetry,
};
use crate::gateway::outcome::{EventKind, HoldReason, option_with_text};
use crate::gateway::registry::LinkState;
use crate::gateway::runtime::{GatewayHandle, start_udp};
use crate::gateway::station::StationError;
use crate::jobs::JobStatus;
use crate::link::px4::Px4Mode;
use crate::planning::{Metric, Plan};
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use serde::{Deserialize, Serialize};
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
    /// The planning metric.
    pub metric: Metric,
    /// Simulator settings passed to `firmware-sim --sim` (the lab's realism by default).
    pub sim_config: Option<PathBuf>,
    /// The `firmware-sim` binary; `None`: next to the running executable.
    pub sim_binary: Option<PathBuf>,
    /// Longest wait for the vehicles and motion capture to come up (s).
    pub connect_timeout_s: f64,
    /// How the team starts: from the floor (`firmware-sim --scenario ground`, the mission from
    /// the ground to the ground) or hovering at the plan's first configuration.
    pub start: MissionStart,
}

/// A phase the mission entered, and when.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseEntry {
    /// The phase's name, e.g. `set_down`.
    pub name: MissionPhase,
    /// When it was entered: seconds since the mission started, on the gateway's clock.
    pub t_s: f64,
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
    /// Why the team held, if it did (with its sentence as `text`).
    #[serde(serialize_with = "option_with_text")]
    pub hold_reason: Option<HoldReason>,
    /// The trajectory flown.
    pub example: String,
    /// The planning metric.
    pub metric: Metric,
    /// Planned poses in the plan (the trajectory's waypoints and those the planner inserted).
    pub waypoints: usize,
    /// RMS cross-track robot error (m): from the closest point of the planned path.
    pub robot_rms_m: f64,
    /// RMS along-track robot error (m): the lag behind the time-indexed reference.
    pub robot_along_track_rms_m: f64,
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
    /// How the team started (`ground` or `hover`).
    pub start: MissionStart,
    /// The phases the mission went through, in order, from preflight at 0 s.
    pub phases: Vec<PhaseEntry>,
    /// True when every vehicle was disarmed at the end.
    pub all_disarmed: bool,
    /// Where motion capture saw the payload at the end (W, m).
    pub payload_final_position: Option<[f64; 3]>,
    /// Horizontal distance of the payload at the end from the plan's last waypoint (m).
    pub payload_final_error_m: Option<f64>,
}

/// The phases `m` entered, in order, with their times since it started (its first event).
pub fn phase_entries(m: &MissionStatus) -> Vec<PhaseEntry> {
    let t0 = m.events.first().map_or(0.0, |e| e.t_s);
    m.events
        .iter()
        .filter_map(|e| match e.event {
            EventKind::PhaseChanged { to, .. } => Some(PhaseEntry {
                name: to,
                t_s: e.t_s - t0,
            }),
            _ => None,
        })
        .collect()
}

/// How the team ended: disarmed or not, and where the payload came to rest against the plan's
/// last waypoint (horizontally).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinalState {
    /// Every vehicle disarmed.
    pub all_disarmed: bool,
    /// The payload's measured position (W, m).
    pub payload_m: Option<[f64; 3]>,
    /// Its horizontal distance from the last waypoint (m).
    pub error_m: Option<f64>,
}

impl FinalState {
    /// From the telemetry `t` at the end of a mission flying `plan`.
    pub fn of(t: &Telemetry, plan: &Plan) -> FinalState {
        let payload_m = t.payload.measured.map(|p| p.position);
        let last = plan.waypoints.last().map(|w| w.pose.position);
        let error_m = match (payload_m, last) {
            (Some(p), Some(w)) => Some(((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2)).sqrt()),
            _ => None,
        };
        FinalState {
            all_disarmed: !t.vehicles.is_empty() && t.vehicles.iter().all(|v| !v.armed),
            payload_m,
            error_m,
        }
    }
}

impl DemoSummary {
    fn new(
        m: &MissionStatus,
        end: &FinalState,
        opts: &DemoOptions,
        limit: f64,
        dashboard: String,
    ) -> DemoSummary {
        let MissionMetrics {
            robot_rms_m,
            robot_along_track_rms_m,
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
            hold_reason: m.hold_reason.clone(),
            example: opts.example.clone(),
            metric: opts.metric,
            waypoints: m.waypoints,
            robot_rms_m,
            robot_along_track_rms_m,
            payload_com_rms_m,
            payload_orientation_rms_deg,
            min_cone_margin,
            max_tension_n,
            max_tension_limit_n: limit,
            setpoint_hz,
            duration_s,
            tlog: m.tlog.clone(),
            dashboard,
            start: opts.start,
            phases: phase_entries(m),
            all_disarmed: end.all_disarmed,
            payload_final_position: end.payload_m,
            payload_final_error_m: end.error_m,
        }
    }

    /// The paper's Table 1 beside this run, as text.
    pub fn table(&self) -> String {
        let hz: Vec<String> = self.setpoint_hz.iter().map(|h| format!("{h:.1}")).collect();
        let margin = self
            .min_cone_margin
            .map_or("n/a".to_string(), |m| format!("{m:.3}"));
        let mut s = format!(
            "mission {} ({}, {} planned poses, {} metric): {}{}\n\n",
            self.mission_id,
            self.example,
            self.waypoints,
            self.metric.name(),
            self.phase,
            self.hold_reason
                .as_ref()
                .map(|r| format!(" ({r})"))
                .unwrap_or_default()
        );
        s += "                                      this run    paper, Table 1 (trials 1-6)\n";
        s += &format!(
            "  Robot error, cross-track (m)        {:>8.3}    0.087 - 0.106\n",
            self.robot_rms_m
        );
        s += &format!(
            "  Robot error, along-track (m)        {:>8.3}\n",
            self.robot_along_track_rms_m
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
        if let Some(e) = self.payload_final_error_m {
            s += &format!("  Payload final error (m)             {e:>8.3}\n");
        }
        s += &format!(
            "  All vehicles disarmed               {:>8}\n",
            self.all_disarmed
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
    binary: PathBuf,
}

/// How long a stopping simulator gets to print its report and exit on SIGTERM before it is
/// killed (s).
const SIMULATOR_STOP_GRACE_S: f64 = 2.0;

/// How often the demo polls its plan job.
const PLAN_POLL_PERIOD: Duration = Duration::from_millis(100);

/// The fields of a plan job's answer the demo reads.
#[derive(Debug, Deserialize)]
struct PolledJob {
    status: JobStatus,
    #[serde(default)]
    plan: Option<Plan>,
}

impl SimulatorProcess {
    /// Starts `binary` with the lab config at `config_path` and, if given, the simulator
    /// settings at `sim_config`: the vehicles hovering at `robots` (world frame, m), or with
    /// `robots` `None` on the floor in the simulator's ground layout (`--scenario ground`);
    /// motion capture served in `mocap`'s protocol (`None`: the config file's
    /// `mocap.source`). Its stdout is discarded; its stderr is this process's.
    pub fn start(
        binary: &Path,
        config_path: &Path,
        robots: Option<&[[f64; 3]]>,
        sim_config: Option<&Path>,
        mocap: Option<MocapSourceKind>,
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
        let mut cmd = Command::new(binary);
        cmd.arg("--config").arg(config_path);
        match robots {
            Some(robots) => {
                let robots = robots
                    .iter()
                    .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
                    .collect::<Vec<_>>()
                    .join(";");
                cmd.arg("--robots").arg(robots);
            }
            None => {
                cmd.arg("--scenario").arg("ground");
            }
        }
        cmd.arg("--quiet")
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
        if let Some(m) = mocap {
            cmd.arg("--mocap").arg(m.to_string());
        }
        let child = cmd.spawn().map_err(|e| fail(e.to_string()))?;
        Ok(SimulatorProcess {
            child,
            binary: binary.to_path_buf(),
        })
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

    /// `Ok` while it runs, else the error that it exited `when` (e.g. "during the mission").
    pub fn check_running(&mut self, when: &str) -> Result<(), DemoError> {
        if self.running() {
            return Ok(());
        }
        Err(DemoError::Simulator {
            path: self.binary.display().to_string(),
            reason: format!("exited {when}"),
        })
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

/// The running services of a demo: gateway, API, and what calling the API needs.
struct Services {
    config: Arc<Config>,
    gateway: GatewayHandle,
    gateway_thread: std::thread::JoinHandle<()>,
    server: Server,
    token: String,
    dashboard: String,
}

impl Services {
    /// Binds the gateway's links and starts the API with a fresh token (reads open on
    /// loopback, as the dashboard on this machine needs).
    async fn start(mut config: Config, progress: &mut dyn FnMut(&str)) -> Result<Self, DemoError> {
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
        Ok(Services {
            config,
            gateway,
            gateway_thread,
            server,
            token,
            dashboard,
        })
    }

    /// An API call with the demo's token.
    async fn call(
        &self,
        method: &str,
        path: &str,
        body: Option<Value>,
    ) -> Result<Value, DemoError> {
        call(&self.server, &self.token, method, path, body).await
    }

    /// Uploads the example and plans it through the API; returns the plan's id and the plan.
    async fn plan(
        &self,
        opts: &DemoOptions,
        progress: &mut dyn FnMut(&str),
    ) -> Result<(String, Plan), DemoError> {
        let example = self
            .call("GET", &format!("/api/v1/examples/{}", opts.example), None)
            .await?;
        let trajectory = self
            .call("POST", "/api/v1/trajectories", Some(example))
            .await?;
        let request = json!({
            "trajectory_id": trajectory["id"].as_str().unwrap_or_default(),
            "metric": opts.metric,
            "samples": self.config.planner.samples,
            "seed": self.config.planner.seed,
        });
        let queued = self.call("POST", "/api/v1/plans", Some(request)).await?;
        let plan_id = queued["id"].as_str().unwrap_or_default().to_string();
        let plan = self.wait_for_plan(&plan_id).await?;
        progress(&format!(
            "planned `{}` ({} waypoints, {} poses, {} metric): total robot path {:.2} m, largest \
             robot step {:.3} m, min cone margin {:.3}, lowest natural frequency {:.3} Hz",
            opts.example,
            plan.trajectory_waypoints,
            plan.waypoints.len(),
            opts.metric.name(),
            plan.totals.total_path_length,
            plan.totals.max_robot_step_m,
            plan.totals.min_cone_margin,
            plan.totals.min_natural_frequency_hz
        ));
        Ok((plan_id, plan))
    }

    /// Polls the plan job `plan_id` until it is final: its plan when `done`, its answer as the
    /// error otherwise.
    async fn wait_for_plan(&self, plan_id: &str) -> Result<Plan, DemoError> {
        let path = format!("/api/v1/plans/{plan_id}");
        loop {
            let answer = self.call("GET", &path, None).await?;
            let job: PolledJob =
                serde_json::from_value(answer.clone()).map_err(|e| DemoError::Call {
                    what: format!("GET {path}"),
                    status: 200,
                    body: format!("plan job does not parse: {e}"),
                })?;
            match (job.status, job.plan) {
                (JobStatus::Done, Some(plan)) => return Ok(plan),
                (JobStatus::Queued | JobStatus::Running, _) => {
                    tokio::time::sleep(PLAN_POLL_PERIOD).await;
                }
                _ => {
                    return Err(DemoError::Call {
                        what: format!("plan job {plan_id}"),
                        status: 200,
                        body: answer.to_string(),
                    });
                }
            }
        }
    }

    /// Waits until every vehicle's link is up and motion capture sees the payload.
    async fn wait_for_team(
        &self,
        simulator: &mut SimulatorProcess,
        timeout_s: f64,
    ) -> Result<(), DemoError> {
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
        loop {
            let t = self.gateway.telemetry();
            let connected = t.vehicles.iter().all(|v| v.link == LinkState::Connected);
            if connected && t.payload.measured.is_some() {
                return Ok(());
            }
            simulator.check_running("before the vehicles connected")?;
            if Instant::now() > deadline {
                return Err(DemoError::Timeout(format!(
                    "the vehicles did not connect within {timeout_s} s (links: {:?})",
                    t.vehicles.iter().map(|v| v.link).collect::<Vec<_>>()
                )));
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Starts the mission of `plan_id` through the API and follows it until it is final and
    /// no vehicle is in OFFBOARD any more (the team holds on its own).
    async fn fly(
        &self,
        plan_id: &str,
        simulator: &mut SimulatorProcess,
        progress: &mut dyn FnMut(&str),
    ) -> Result<MissionStatus, DemoError> {
        let mission = self
            .call(
                "POST",
                "/api/v1/missions",
                Some(json!({ "plan_id": plan_id })),
            )
            .await?;
        let mission_id = mission["id"].as_str().unwrap_or_default().to_string();
        progress(&format!("mission {mission_id} started"));
        let mut watch = MissionWatch::new();
        loop {
            let t = self.gateway.telemetry();
            if let Some(m) = t.mission.as_ref().filter(|m| m.id == mission_id) {
                watch.report(&t, m, progress);
                // Over once no vehicle needs the station: out of OFFBOARD (holding on its own)
                // or disarmed (on the floor).
                let released = t
                    .vehicles
                    .iter()
                    .all(|v| v.mode != Some(Px4Mode::Offboard) || !v.armed);
                if m.phase.is_final() && released {
                    return Ok(m.clone());
                }
            }
            simulator.check_running("during the mission")?;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    fn into_demo(self, simulator: SimulatorProcess, summary: DemoSummary) -> Demo {
        Demo {
            server: self.server,
            gateway: self.gateway,
            gateway_thread: Some(self.gateway_thread),
            simulator: Some(simulator),
            summary,
        }
    }
}

/// What the demo narrates of a flying mission: phase changes, and the progress every 10 s
/// while following.
struct MissionWatch {
    phase: MissionPhase,
    last_report: Instant,
}

impl MissionWatch {
    fn new() -> MissionWatch {
        MissionWatch {
            phase: MissionPhase::Pending,
            last_report: Instant::now(),
        }
    }

    fn report(&mut self, t: &Telemetry, m: &MissionStatus, progress: &mut dyn FnMut(&str)) {
        if m.phase != self.phase {
            self.phase = m.phase;
            progress(&format!("mission phase: {}", m.phase));
        }
        if m.phase == MissionPhase::Following
            && self.last_report.elapsed() > Duration::from_secs(10)
        {
            self.last_report = Instant::now();
            progress(&format!(
                "  progress s = {:.2} of {}, cone margin {}",
                m.progress_s,
                m.waypoints.saturating_sub(1),
                t.payload
                    .cone_margin
                    .map_or("n/a".into(), |c| format!("{c:.3}"))
            ));
        }
    }
}

/// Runs the demo up to the end of the mission; `progress` gets one line per notable event.
/// The caller keeps the returned [`Demo`] serving (or shuts it down).
pub async fn run(
    config: Config,
    config_path: &Path,
    opts: DemoOptions,
    mut progress: impl FnMut(&str),
) -> Result<Demo, DemoError> {
    let progress: &mut dyn FnMut(&str) = &mut progress;
    let mut config = config;
    config.mission.start = opts.start;
    let services = Services::start(config, progress).await?;
    let (plan_id, plan) = services.plan(&opts, progress).await?;
    let binary = opts
        .sim_binary
        .clone()
        .unwrap_or_else(SimulatorProcess::default_binary);
    let (robots, narration) = match opts.start {
        MissionStart::Hover => (
            Some(&plan.waypoints[0].robots[..]),
            "simulator started: three vehicles hovering at the plan's first configuration",
        ),
        MissionStart::Ground => (
            None,
            "simulator started: three vehicles disarmed on the floor around the resting payload",
        ),
    };
    let mut simulator = SimulatorProcess::start(
        &binary,
        config_path,
        robots,
        opts.sim_config.as_deref(),
        Some(services.config.mocap.source),
    )?;
    progress(narration);
    services
        .wait_for_team(&mut simulator, opts.connect_timeout_s)
        .await?;
    progress(&format!(
        "vehicles connected over MAVLink/UDP, motion capture streaming ({})",
        services.config.mocap.source
    ));
    let status = services.fly(&plan_id, &mut simulator, progress).await?;
    let limit = services.config.limits.max_tension_n;
    let end = FinalState::of(&services.gateway.telemetry(), &plan);
    let summary = DemoSummary::new(&status, &end, &opts, limit, services.dashboard.clone());
    Ok(services.into_demo(simulator, summary))
}
