//! Shared by the API tests: a test double of the gateway's `MissionControl`, the test
//! configuration, request helpers, and a checker that validates every answer against the
//! server's own OpenAPI document.
//!
//! The double is NOT the gateway: it flies nothing. It keeps the contract of the trait (one
//! mission at a time, `Busy` while one flies, `NotActive` for aborting anything else, telemetry
//! through a watch channel that never blocks the publisher) so the API can be tested alone.

#![allow(dead_code)]

use axum::Router;
use axum::body::Body;
use axum::http::{HeaderMap, Method, Request, StatusCode, header};
use serde_json::Value;
use skyhook::api::{self, AppState, Auth};
use skyhook::config::Config;
use skyhook::gateway::commands::CommandOutcome;
use skyhook::gateway::flight::{AdoptRefusal, Observation, airborne_geometry};
use skyhook::gateway::mission::{
    MissionControl, MissionError, MissionEvent, MissionMetrics, MissionPhase, MissionStatus,
    PayloadTelemetry, PendingTermination, Telemetry,
};
use skyhook::gateway::mocap::Body as MocapBody;
use skyhook::gateway::operator::{self, OperatorCommand, OperatorError};
use skyhook::gateway::outcome::{EventKind, FailsafeReason, HoldReason};
use skyhook::gateway::registry::{LinkState, VehicleState};
use skyhook::gateway::team::{self, TeamCommand, TeamError};
use skyhook::gateway::track::VehicleSetpoint;
use skyhook::jobs::JobStatus;
use skyhook::link::px4::Px4Mode;
use skyhook::mechanics::{EulerPose, Payload, Vec3};
use skyhook::planning::Plan;
use skyhook::store::Store;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;
use tokio::sync::{oneshot, watch};
use tower::ServiceExt;

/// The bearer token of the test configuration.
pub const TOKEN: &str = "test-token-0123456789abcdef";

/// The default lab with a token, a small body limit and a quick planner.
pub fn test_config() -> Config {
    let mut c = Config::default();
    c.api.token = Some(TOKEN.to_string());
    c.api.max_body_bytes = 64 * 1024;
    c.planner.samples = 300;
    c.validate().unwrap();
    c
}

/// What the double was asked to do, and what it answers.
#[derive(Debug, Default)]
struct DoubleState {
    /// The current (or last) mission.
    current: Option<MissionStatus>,
    /// The plan of the current mission.
    plan: Option<Arc<Plan>>,
    /// Answer `Unavailable` to everything.
    unavailable: bool,
    /// Refuse every plan with `BadPlan(reason)`.
    refuse_plans: Option<String>,
    /// Ids passed to `start`, in order.
    started: Vec<String>,
    /// How the vehicles answer operator commands; `None`: never (the gateway stops first).
    vehicle_outcome: Option<CommandOutcome>,
    /// Operator commands sent past the interlock, in order.
    sent: Vec<(u8, OperatorCommand, bool)>,
    /// Team commands the mission took, in order.
    team: Vec<TeamCommand>,
    /// Emergency stops asked for.
    terminations: u32,
}

/// A test double of the gateway's mission interface (see the module doc).
pub struct DoubleControl {
    tx: watch::Sender<Arc<Telemetry>>,
    state: Mutex<DoubleState>,
    /// Snapshots published so far.
    published: AtomicU64,
}

/// A vehicle as a connected, armed PX4 in OFFBOARD reports itself.
pub fn vehicle(index: usize) -> VehicleState {
    let mut v = VehicleState::new(index, index as u8 + 1);
    v.link = LinkState::Connected;
    v.last_heartbeat_s = Some(0.0);
    v.last_heard_s = Some(0.0);
    v.armed = true;
    v.mode = Some(Px4Mode::Offboard);
    v.mode_name = Px4Mode::Offboard.name();
    v.battery_v = Some(11.1 + index as f64 / 10.0);
    v.battery_percent = Some(87.0 - index as f64);
    v.attitude_rad = Some([0.01, -0.02, 0.0]);
    v.position_m = Some([index as f64 - 1.0, 0.2, 1.9]);
    v.velocity_m_s = Some([0.0; 3]);
    v.loss_percent = 0.5 * index as f64;
    v
}

/// The payload hanging level at (0.45, 0.3, 1.0).
pub fn hanging_pose() -> EulerPose {
    EulerPose {
        position: [0.45, 0.3, 1.0],
        roll: 0.05,
        pitch: -0.03,
        yaw: 0.1,
    }
}

fn initial_telemetry() -> Telemetry {
    Telemetry {
        time_s: 0.0,
        vehicles: (0..3).map(vehicle).collect(),
        robots_m: (0..3)
            .map(|i| Some([i as f64 - 0.5, 0.2 + 0.1 * i as f64, 1.9]))
            .collect(),
        robot_goals_m: vec![None; 3],
        robot_references_m: vec![None; 3],
        payload: PayloadTelemetry {
            measured: Some(hanging_pose()),
            desired: None,
            tensions_n: Some([0.8, 0.8, 0.85]),
            cone_margin: Some(0.21),
            equilibrium_cone_margin: Some(0.2),
        },
        mission: None,
        step: None,
        setpoints: vec![VehicleSetpoint::default(); 3],
        gcs: Vec::new(),
    }
}

impl DoubleControl {
    /// Three connected vehicles, the payload hanging, no mission.
    pub fn new() -> Arc<DoubleControl> {
        Arc::new(DoubleControl {
            tx: watch::Sender::new(Arc::new(initial_telemetry())),
            state: Mutex::new(DoubleState::default()),
            published: AtomicU64::new(0),
        })
    }

    /// How the vehicles answer operator commands from now on (`None`: never).
    pub fn set_vehicle_outcome(&self, outcome: Option<CommandOutcome>) {
        self.state.lock().unwrap().vehicle_outcome = outcome;
    }

    /// Operator commands that got past the interlock: (system id, command, forced).
    pub fn sent_commands(&self) -> Vec<(u8, OperatorCommand, bool)> {
        self.state.lock().unwrap().sent.clone()
    }

    /// Team commands the mission took, in order.
    pub fn team_commands(&self) -> Vec<TeamCommand> {
        self.state.lock().unwrap().team.clone()
    }

    /// Emergency stops asked for so far.
    pub fn terminations(&self) -> u32 {
        self.state.lock().unwrap().terminations
    }

    /// Makes every call answer `Unavailable` (the gateway is down).
    pub fn set_unavailable(&self, unavailable: bool) {
        self.state.lock().unwrap().unavailable = unavailable;
    }

    /// Makes `start` refuse plans with `BadPlan(reason)`.
    pub fn refuse_plans(&self, reason: Option<&str>) {
        self.state.lock().unwrap().refuse_plans = reason.map(str::to_string);
    }

    /// Ids `start` accepted or refused, in order.
    pub fn started(&self) -> Vec<String> {
        self.state.lock().unwrap().started.clone()
    }

    /// Snapshots published so far.
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }

    /// Publishes a new snapshot: the current one changed by `f`. Never blocks.
    pub fn publish_with(&self, f: impl FnOnce(&mut Telemetry)) {
        let mut t = (**self.tx.borrow()).clone();
        f(&mut t);
        self.tx.send_replace(Arc::new(t));
        self.published.fetch_add(1, Ordering::Relaxed);
    }

    fn publish_mission(&self, status: &MissionStatus, plan: Option<&Plan>) {
        self.publish_with(|t| {
            t.mission = Some(status.clone());
            if let Some(plan) = plan {
                let k = (status.progress_s.round() as usize).min(plan.waypoints.len() - 1);
                let wp = &plan.waypoints[k];
                t.payload.desired = Some(wp.pose);
                t.robot_goals_m = wp.robots.iter().map(|&q| Some(q)).collect();
            }
        });
    }

    /// Moves the current mission to `phase` at `progress_s` (as the executor would).
    pub fn advance(&self, phase: MissionPhase, progress_s: f64) {
        let (status, plan) = {
            let mut s = self.state.lock().unwrap();
            let Some(m) = s.current.as_mut() else {
                return;
            };
            m.phase = phase;
            m.progress_s = progress_s;
            m.metrics.samples += 1;
            m.metrics.robot_rms_m = 0.095;
            m.metrics.payload_com_rms_m = 0.075;
            m.metrics.payload_orientation_rms_deg = 4.1;
            m.metrics.min_cone_margin = Some(0.12);
            m.metrics.max_tension_n = 1.1;
            let from = m
                .events
                .last()
                .map_or(MissionPhase::Pending, |e| match e.event {
                    EventKind::PhaseChanged { to, .. } => to,
                    _ => MissionPhase::Pending,
                });
            m.events.push(MissionEvent {
                t_s: progress_s,
                event: EventKind::PhaseChanged {
                    from,
                    to: phase,
                    reason: None,
                },
            });
            (m.clone(), s.plan.clone())
        };
        self.publish_mission(&status, plan.as_deref());
    }

    /// The current (or last) mission.
    pub fn current(&self) -> Option<MissionStatus> {
        self.state.lock().unwrap().current.clone()
    }

    /// Spawns a task that flies the current mission through the phases up to following and
    /// advances its progress at `hz` snapshots per second (`step` waypoints each), completing
    /// it at the end of the plan. The task ends with the mission.
    pub fn spawn_flight(self: &Arc<Self>, hz: f64, step: f64) -> tokio::task::JoinHandle<()> {
        let me = self.clone();
        tokio::spawn(async move {
            for phase in [
                MissionPhase::Preflight,
                MissionPhase::Streaming,
                MissionPhase::EnteringOffboard,
            ] {
                me.advance(phase, 0.0);
            }
            let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
            let mut progress = 0.0;
            loop {
                tick.tick().await;
                let Some(m) = me.current() else { return };
                if m.phase.is_final() {
                    return;
                }
                let end = m.waypoints.saturating_sub(1) as f64;
                progress = (progress + step).min(end);
                let phase = if progress >= end {
                    MissionPhase::Completed
                } else {
                    MissionPhase::Following
                };
                me.advance(phase, progress);
                me.publish_with(|t| t.time_s += 1.0 / hz);
            }
        })
    }

    /// Starts a task publishing snapshots at `hz` on the tokio clock (so a test on a paused
    /// clock counts publications against virtual time, whatever the machine's speed), whose
    /// `time_s` counts the publications (1, 2, 3...) and whose mission carries `event_bytes` of
    /// events (to make frames large); it stops when the returned handle is dropped.
    pub fn spawn_counter(self: &Arc<Self>, hz: f64, event_bytes: usize) -> Counter {
        let me = self.clone();
        let events: Vec<MissionEvent> = (0..event_bytes / 100)
            .map(|i| MissionEvent {
                t_s: i as f64,
                event: EventKind::Legacy {
                    message: "x".repeat(90),
                },
            })
            .collect();
        let task = tokio::spawn(async move {
            let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
            for n in 1u64.. {
                ticker.tick().await;
                let mission = MissionStatus {
                    id: "msn_counter".into(),
                    phase: MissionPhase::Following,
                    progress_s: 0.0,
                    waypoints: 2,
                    metrics: MissionMetrics::default(),
                    hold_reason: None,
                    tlog: None,
                    tlog_write_errors: 0,
                    events: events.clone(),
                };
                me.publish_with(|t| {
                    t.time_s = n as f64;
                    t.mission = Some(mission);
                });
            }
        });
        Counter { task }
    }
}

/// The publishing task of [`DoubleControl::spawn_counter`]; aborted when dropped.
pub struct Counter {
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Counter {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl MissionControl for DoubleControl {
    /// The real interlock ([`operator::check`]) on the published vehicles and mission; then the
    /// scripted outcome.
    fn vehicle_command(
        &self,
        system_id: u8,
        command: OperatorCommand,
        force: bool,
    ) -> Result<oneshot::Receiver<CommandOutcome>, OperatorError> {
        let mut s = self.state.lock().unwrap();
        if s.unavailable {
            return Err(OperatorError::Unavailable);
        }
        let telemetry = self.tx.borrow().clone();
        let active = s.current.as_ref().is_some_and(|m| !m.phase.is_final());
        let components = vec![1; telemetry.vehicles.len()];
        operator::check(
            &telemetry.vehicles,
            &components,
            active,
            system_id,
            command,
            force,
        )?;
        s.sent.push((system_id, command, force));
        let (tx, rx) = oneshot::channel();
        if let Some(o) = s.vehicle_outcome {
            let _ = tx.send(o);
        }
        Ok(rx)
    }

    fn start(&self, id: String, plan: Arc<Plan>) -> Result<(), MissionError> {
        let status = {
            let mut s = self.state.lock().unwrap();
            s.started.push(id.clone());
            if s.unavailable {
                return Err(MissionError::Unavailable);
            }
            if let Some(m) = &s.current
                && !m.phase.is_final()
            {
                return Err(MissionError::Busy(m.id.clone()));
            }
            if let Some(reason) = &s.refuse_plans {
                return Err(MissionError::BadPlan(reason.clone()));
            }
            if plan.waypoints.len() < 2 {
                return Err(MissionError::BadPlan("fewer than 2 waypoints".into()));
            }
            let status = MissionStatus {
                id,
                phase: MissionPhase::Pending,
                progress_s: 0.0,
                waypoints: plan.waypoints.len(),
                metrics: MissionMetrics::default(),
                hold_reason: None,
                tlog: Some("/tmp/skyhook-double.tlog".into()),
                tlog_write_errors: 0,
                events: Vec::new(),
            };
            s.current = Some(status.clone());
            s.plan = Some(plan.clone());
            status
        };
        self.publish_mission(&status, Some(&plan));
        Ok(())
    }

    fn abort(&self, id: &str) -> Result<(), MissionError> {
        let status = {
            let mut s = self.state.lock().unwrap();
            if s.unavailable {
                return Err(MissionError::Unavailable);
            }
            match s.current.as_mut() {
                Some(m) if m.id == id && !m.phase.is_final() => {
                    m.phase = MissionPhase::Aborted;
                    m.hold_reason = Some(HoldReason::Aborted);
                    m.clone()
                }
                _ => return Err(MissionError::NotActive(id.to_string())),
            }
        };
        self.publish_mission(&status, None);
        Ok(())
    }

    /// As the station: only a mission in `holding` takes it; land turns it `descend`, resume
    /// `following` (the double's holds all come from following).
    fn team_command(&self, command: TeamCommand) -> Result<String, TeamError> {
        let status = {
            let mut s = self.state.lock().unwrap();
            if s.unavailable {
                return Err(TeamError::Unavailable);
            }
            let Some(m) = s.current.as_mut().filter(|m| !m.phase.is_final()) else {
                return Err(TeamError::NoMission);
            };
            if m.phase != MissionPhase::Holding {
                return Err(TeamError::NotHolding {
                    mission: m.id.clone(),
                    phase: m.phase,
                    command,
                });
            }
            m.phase = match command {
                TeamCommand::Land => MissionPhase::Descend,
                TeamCommand::Resume => MissionPhase::Following,
            };
            let m = m.clone();
            s.team.push(command);
            m
        };
        self.publish_mission(&status, None);
        Ok(status.id)
    }

    /// As the station: with no mission flying, the team as the double publishes it judged by
    /// the real [`airborne_geometry`] (every body fresh: the double has no clock); taken, the
    /// recovery mission `id` holds (no plan) until the double advances it.
    fn recover(&self, id: String) -> Result<(), TeamError> {
        let telemetry = self.tx.borrow().clone();
        let status = {
            let mut s = self.state.lock().unwrap();
            if s.unavailable {
                return Err(TeamError::Unavailable);
            }
            if let Some(m) = s.current.as_ref().filter(|m| !m.phase.is_final()) {
                return Err(TeamError::NoRecovery(MissionError::Busy(m.id.clone())));
            }
            let config = test_config();
            let payload = Payload::from_config(&config.payload);
            let robot = |i: usize| telemetry.robots_m.get(i).copied().flatten().map(Vec3::from);
            let (Some(measured), Some(a), Some(b), Some(c)) =
                (telemetry.payload.measured, robot(0), robot(1), robot(2))
            else {
                let reason = FailsafeReason::MotionCaptureLost {
                    bodies: vec![MocapBody::Payload],
                };
                return Err(TeamError::AirborneCannotFly { reason });
            };
            let obs = Observation {
                now_s: telemetry.time_s,
                vehicles: &telemetry.vehicles,
                robots_m: [a, b, c],
                payload: measured.to_pose(),
                calibrated: [false; 3],
                stale_bodies: &[],
            };
            airborne_geometry(&config, &payload, &obs).map_err(|e| match e {
                AdoptRefusal::NotAirborne(why) => TeamError::NotAirborne(why),
                AdoptRefusal::FaultStands(reason) => TeamError::AirborneCannotFly { reason },
            })?;
            let status = MissionStatus {
                id,
                phase: MissionPhase::Holding,
                progress_s: 0.0,
                waypoints: 0,
                metrics: MissionMetrics::default(),
                hold_reason: Some(HoldReason::Recovery),
                tlog: Some("/tmp/skyhook-double.tlog".into()),
                tlog_write_errors: 0,
                events: vec![MissionEvent {
                    t_s: telemetry.time_s,
                    event: EventKind::PhaseChanged {
                        from: MissionPhase::Pending,
                        to: MissionPhase::Holding,
                        reason: Some(HoldReason::Recovery),
                    },
                }],
            };
            s.current = Some(status.clone());
            s.plan = None;
            s.team.push(TeamCommand::Land);
            status
        };
        self.publish_mission(&status, None);
        Ok(())
    }

    /// The real choice of targets ([`team::termination_targets`]) on the published vehicles,
    /// each answered with the scripted outcome; the flying mission ends `aborted`.
    fn terminate(&self) -> Result<PendingTermination, TeamError> {
        let telemetry = self.tx.borrow().clone();
        let (mission, vehicles) = {
            let mut s = self.state.lock().unwrap();
            if s.unavailable {
                return Err(TeamError::Unavailable);
            }
            s.terminations += 1;
            let outcome = s.vehicle_outcome;
            let components = vec![1; telemetry.vehicles.len()];
            let vehicles = team::termination_targets(&telemetry.vehicles, &components)
                .into_iter()
                .map(|(i, target)| {
                    let sent = target.map(|_| {
                        let (tx, rx) = oneshot::channel();
                        if let Some(o) = outcome {
                            let _ = tx.send(o);
                        }
                        rx
                    });
                    (telemetry.vehicles[i].system_id, sent)
                })
                .collect();
            let mission = s.current.as_mut().filter(|m| !m.phase.is_final()).map(|m| {
                m.phase = MissionPhase::Aborted;
                m.hold_reason = Some(HoldReason::Terminated);
                m.clone()
            });
            (mission, vehicles)
        };
        if let Some(m) = &mission {
            self.publish_mission(m, None);
        }
        Ok(PendingTermination {
            mission: mission.map(|m| m.id),
            vehicles,
        })
    }

    fn telemetry(&self) -> Arc<Telemetry> {
        self.tx.borrow().clone()
    }

    fn subscribe(&self) -> watch::Receiver<Arc<Telemetry>> {
        self.tx.subscribe()
    }
}

/// A router over a fresh store with the double.
pub struct TestApp {
    /// The router under test.
    pub router: Router,
    /// Its state.
    pub state: AppState,
    /// The double behind it.
    pub control: Arc<DoubleControl>,
    /// The store's directory (deleted on drop).
    pub dir: tempfile::TempDir,
}

/// The app for `config` (the token from the config only: the environment is not read).
pub fn app_with(config: Config) -> TestApp {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path(), 1_700_000_000_000).unwrap();
    let control = DoubleControl::new();
    let auth = Auth::from_config_and_env(&config.api, |_| None).unwrap();
    let state = AppState::new(Arc::new(config), store, control.clone(), auth).unwrap();
    TestApp {
        router: api::router(state.clone()),
        state,
        control,
        dir,
    }
}

/// The app for [`test_config`].
pub fn app() -> TestApp {
    app_with(test_config())
}

/// An answer: status, headers, body as JSON (`Value::Null` when empty or not JSON) and text.
#[derive(Debug)]
pub struct Answer {
    /// Status.
    pub status: StatusCode,
    /// Headers.
    pub headers: HeaderMap,
    /// Body parsed as JSON, or null.
    pub json: Value,
    /// Body as text.
    pub text: String,
}

impl Answer {
    /// The answer to `method path`, checked against the OpenAPI document.
    fn checked(
        method: &Method,
        path: &str,
        status: StatusCode,
        headers: HeaderMap,
        bytes: &[u8],
    ) -> Answer {
        let answer = Answer {
            status,
            headers,
            json: serde_json::from_slice(bytes).unwrap_or(Value::Null),
            text: String::from_utf8_lossy(bytes).to_string(),
        };
        check_documented(method, path, &answer);
        answer
    }

    /// `error.field` of an error answer.
    pub fn field(&self) -> Option<&str> {
        self.json["error"]["field"].as_str()
    }

    /// `error.code` of an error answer.
    pub fn code(&self) -> &str {
        self.json["error"]["code"].as_str().unwrap_or("")
    }

    /// Panics unless the status is `status`, showing the body.
    pub fn expect(self, status: u16) -> Answer {
        assert_eq!(self.status.as_u16(), status, "{}", self.text);
        self
    }

    /// Panics unless this is an error answer with `status`, `code` and `field`.
    pub fn expect_error(self, status: u16, code: &str, field: Option<&str>) -> Answer {
        assert_eq!(self.status.as_u16(), status, "{}", self.text);
        assert_eq!(self.code(), code, "{}", self.text);
        assert_eq!(self.field(), field, "{}", self.text);
        assert!(
            self.json["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty())
        );
        self
    }
}

/// A request builder with the test token.
pub fn request(method: Method, uri: &str) -> axum::http::request::Builder {
    Request::builder()
        .method(method)
        .uri(uri)
        .header(header::AUTHORIZATION, format!("Bearer {TOKEN}"))
}

/// A JSON request with the test token.
pub fn json_request(method: Method, uri: &str, body: &Value) -> Request<Body> {
    request(method, uri)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(body.to_string()))
        .unwrap()
}

/// Sends `req` to `router` and checks the answer against the OpenAPI document.
pub async fn send(router: &Router, req: Request<Body>) -> Answer {
    let method = req.method().clone();
    let path = req.uri().path().to_string();
    let response = router.clone().oneshot(req).await.unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let bytes = axum::body::to_bytes(response.into_body(), 64 << 20)
        .await
        .unwrap();
    Answer::checked(&method, &path, status, headers, &bytes)
}

/// `GET uri` with the token.
pub async fn get(router: &Router, uri: &str) -> Answer {
    send(
        router,
        request(Method::GET, uri).body(Body::empty()).unwrap(),
    )
    .await
}

/// `POST uri` with a JSON body and the token.
pub async fn post(router: &Router, uri: &str, body: &Value) -> Answer {
    send(router, json_request(Method::POST, uri, body)).await
}

/// `DELETE uri` with the token.
pub async fn delete(router: &Router, uri: &str) -> Answer {
    send(
        router,
        request(Method::DELETE, uri).body(Body::empty()).unwrap(),
    )
    .await
}

/// Polls between two GETs of a plan job (the job runs on the planning pool in real time).
pub const JOB_POLL: Duration = Duration::from_millis(10);

/// Polls allowed before a job counts as stuck (a test's bound, not a timing check).
pub const JOB_POLLS: usize = 60_000;

/// Polls `GET /api/v1/plans/{id}` until `until` holds for its answer; the answer. Checks on the
/// way that the progress stays in 0..=1 and never goes backwards.
pub async fn poll_job(router: &Router, id: &str, until: impl Fn(&Value) -> bool) -> Answer {
    let uri = format!("/api/v1/plans/{id}");
    let mut last = 0.0;
    for _ in 0..JOB_POLLS {
        let a = get(router, &uri).await.expect(200);
        let progress = a.json["progress"].as_f64().unwrap();
        assert!(
            (0.0..=1.0).contains(&progress) && progress >= last,
            "{progress} after {last}"
        );
        last = progress;
        if until(&a.json) {
            return a;
        }
        tokio::time::sleep(JOB_POLL).await;
    }
    panic!("plan job {id} never reached the awaited state");
}

/// True once a job's answer is final (`done`, `failed` or `cancelled`).
pub fn is_final(job: &Value) -> bool {
    serde_json::from_value::<JobStatus>(job["status"].clone()).is_ok_and(JobStatus::is_final)
}

/// Submits the plan `body` (202 expected, with its `Location`) and polls the job until it is
/// final; the final answer.
pub async fn plan_job(router: &Router, body: &Value) -> Answer {
    let a = post(router, "/api/v1/plans", body).await.expect(202);
    let id = a.json["id"].as_str().unwrap().to_string();
    assert_eq!(a.json["status"], "queued", "{}", a.text);
    assert_eq!(
        a.headers[header::LOCATION].to_str().unwrap(),
        format!("/api/v1/plans/{id}")
    );
    poll_job(router, &id, is_final).await
}

/// The server's OpenAPI document (built once).
pub fn document() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| skyhook::api::openapi::document(&test_config()).unwrap())
}

/// The documented path template matching `path` (`{x}` matches one segment; a last `{path}`
/// after `/static/` matches the rest).
pub fn template_for(path: &str) -> Option<String> {
    let segs: Vec<&str> = path.trim_start_matches('/').split('/').collect();
    let paths = document()["paths"].as_object()?;
    paths
        .keys()
        .find(|t| {
            let tsegs: Vec<&str> = t.trim_start_matches('/').split('/').collect();
            if t.starts_with("/static/") {
                return segs.len() >= 2 && segs[0] == "static";
            }
            tsegs.len() == segs.len()
                && tsegs
                    .iter()
                    .zip(&segs)
                    .all(|(t, s)| (t.starts_with('{') && !s.is_empty()) || t == s)
        })
        .cloned()
}

/// Validates `instance` against the component schema behind `schema` (a `$ref` or inline).
pub fn validate(schema: &Value, instance: &Value) -> Result<(), String> {
    let mut root = schema.clone();
    root["components"] = document()["components"].clone();
    let validator = jsonschema::validator_for(&root).map_err(|e| format!("bad schema: {e}"))?;
    let errors: Vec<String> = validator
        .iter_errors(instance)
        .map(|e| format!("{} at {}", e, e.instance_path))
        .collect();
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors.join("; "))
    }
}

/// Panics unless the answer's status is documented for the operation and its JSON body
/// matches the documented schema. Answers of undocumented paths or methods (the 404 and 405
/// fallbacks) are checked to be JSON errors instead.
pub fn check_documented(method: &Method, path: &str, answer: &Answer) {
    let Some(template) = template_for(path) else {
        assert_eq!(
            answer.status,
            StatusCode::NOT_FOUND,
            "{path}: {}",
            answer.text
        );
        validate(&document()["components"]["schemas"]["Error"], &answer.json).unwrap();
        return;
    };
    let op = &document()["paths"][&template][method.as_str().to_ascii_lowercase()];
    if op.is_null() {
        if *method != Method::HEAD {
            assert_eq!(
                answer.status,
                StatusCode::METHOD_NOT_ALLOWED,
                "{method} {path}"
            );
            validate(&document()["components"]["schemas"]["Error"], &answer.json).unwrap();
        }
        return;
    }
    let reply = &op["responses"][answer.status.as_str()];
    assert!(
        !reply.is_null(),
        "{method} {template}: status {} is not documented; body {}",
        answer.status,
        answer.text
    );
    if let Some(schema) = reply["content"]["application/json"].get("schema") {
        if answer.status == StatusCode::SWITCHING_PROTOCOLS {
            return;
        }
        if let Err(e) = validate(schema, &answer.json) {
            panic!(
                "{method} {template} {}: the body does not match the document: {e}\nbody: {}",
                answer.status, answer.text
            );
        }
    }
}

/// A trajectory body from an example, with a name.
pub fn example_upload(name: &str) -> Value {
    let t = skyhook::planning::Trajectory::example(name).unwrap();
    let mut v = serde_json::to_value(t).unwrap();
    v["name"] = Value::String(format!("example {name}"));
    v
}

/// One HTTP/1.1 request over TCP to a running server (with the test token when `token`), the
/// answer checked against the OpenAPI document.
pub async fn http(
    addr: std::net::SocketAddr,
    method: Method,
    path: &str,
    body: Option<&Value>,
    token: bool,
) -> Answer {
    use http_body_util::BodyExt;
    let stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    let (mut sender, conn) =
        hyper::client::conn::http1::handshake(hyper_util::rt::TokioIo::new(stream))
            .await
            .unwrap();
    tokio::spawn(conn);
    let mut b = Request::builder()
        .method(method.clone())
        .uri(path)
        .header(header::HOST, addr.to_string());
    if token {
        b = b.header(header::AUTHORIZATION, format!("Bearer {TOKEN}"));
    }
    let req = match body {
        Some(v) => b
            .header(header::CONTENT_TYPE, "application/json")
            .body(http_body_util::Full::new(axum::body::Bytes::from(
                v.to_string(),
            )))
            .unwrap(),
        None => b
            .body(http_body_util::Full::new(axum::body::Bytes::new()))
            .unwrap(),
    };
    let response = sender.send_request(req).await.unwrap();
    let status = response.status();
    let headers = response.headers().clone();
    let bytes = response.into_body().collect().await.unwrap().to_bytes();
    let path = path.split('?').next().unwrap_or(path);
    Answer::checked(&method, path, status, headers, &bytes)
}

/// [`poll_job`] over TCP.
pub async fn http_poll_job(
    addr: std::net::SocketAddr,
    id: &str,
    until: impl Fn(&Value) -> bool,
) -> Answer {
    let uri = format!("/api/v1/plans/{id}");
    for _ in 0..JOB_POLLS {
        let a = http(addr, Method::GET, &uri, None, true).await.expect(200);
        if until(&a.json) {
            return a;
        }
        tokio::time::sleep(JOB_POLL).await;
    }
    panic!("plan job {id} never reached the awaited state");
}

/// Uploads the example `name`, plans it and starts a mission of it over TCP; returns the
/// (trajectory, plan, mission) answers.
pub async fn fly_example(addr: std::net::SocketAddr, name: &str) -> (Answer, Answer, Answer) {
    let t = http(
        addr,
        Method::POST,
        "/api/v1/trajectories",
        Some(&example_upload(name)),
        true,
    )
    .await
    .expect(201);
    let queued = http(
        addr,
        Method::POST,
        "/api/v1/plans",
        Some(&serde_json::json!({"trajectory_id": t.json["id"], "metric": "distance"})),
        true,
    )
    .await
    .expect(202);
    let id = queued.json["id"].as_str().unwrap().to_string();
    let p = http_poll_job(addr, &id, is_final).await;
    assert_eq!(p.json["status"], "done", "{}", p.text);
    let m = http(
        addr,
        Method::POST,
        "/api/v1/missions",
        Some(&serde_json::json!({"plan_id": p.json["id"]})),
        true,
    )
    .await
    .expect(201);
    (t, p, m)
}

/// A configuration serving on an ephemeral loopback port with its store in `dir`.
pub fn served_config(dir: &std::path::Path) -> Config {
    let mut c = test_config();
    c.api.bind = "127.0.0.1:0".parse().unwrap();
    c.api.data_dir = dir.display().to_string();
    c
}
