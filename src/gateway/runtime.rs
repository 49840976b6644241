//! The real-time runner: the ground station on its own thread over UDP, on the wall clock,
//! driven by the operator API through [`GatewayHandle`] (a [`MissionControl`]).
//!
//! The thread polls the links every millisecond, runs the control step on its schedule and
//! publishes a telemetry snapshot at `api.telemetry_hz` into a watch channel: readers always see
//! the newest snapshot and can never slow the control loop down.

use crate::config::{Config, MocapSourceKind};
use crate::gateway::capture::{CaptureFeed, open_input};
use crate::gateway::clock::{Clock, WallClock};
use crate::gateway::commands::{CommandId, CommandOutcome};
use crate::gateway::mission::{MissionControl, MissionError, PendingTermination, Telemetry};
use crate::gateway::operator::{OperatorCommand, OperatorError};
use crate::gateway::station::{GroundStation, StationError};
use crate::gateway::team::{TeamCommand, TeamError};
use crate::link::transport::{Transport, UdpTransport};
use crate::planning::Plan;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;
use tokio::sync::{oneshot, watch};

/// Longest the gateway thread sleeps between polls (s).
pub const POLL_PERIOD_S: f64 = 0.001;

enum Request {
    Start {
        id: String,
        plan: Arc<Plan>,
        reply: mpsc::Sender<Result<(), MissionError>>,
    },
    Abort {
        id: String,
        reply: mpsc::Sender<Result<(), MissionError>>,
    },
    Vehicle {
        system_id: u8,
        command: OperatorCommand,
        force: bool,
        reply: mpsc::Sender<Result<OutcomeReceiver, OperatorError>>,
    },
    Team {
        command: TeamCommand,
        reply: mpsc::Sender<Result<String, TeamError>>,
    },
    Recover {
        id: String,
        reply: mpsc::Sender<Result<(), TeamError>>,
    },
    Terminate {
        reply: mpsc::Sender<PendingTermination>,
    },
}

/// Where the gateway thread delivers the outcome of one operator command.
type OutcomeReceiver = oneshot::Receiver<CommandOutcome>;

/// The handle the API holds: requests go to the gateway thread, telemetry comes back.
#[derive(Clone)]
pub struct GatewayHandle {
    requests: mpsc::Sender<Request>,
    telemetry: watch::Receiver<Arc<Telemetry>>,
    stop: Arc<AtomicBool>,
}

impl std::fmt::Debug for GatewayHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GatewayHandle").finish_non_exhaustive()
    }
}

impl GatewayHandle {
    /// Sends the request `make` builds and waits (at most 2 s) for the gateway thread's
    /// answer; `unavailable` when it is not running.
    fn call<T, E: Clone>(
        &self,
        unavailable: E,
        make: impl FnOnce(mpsc::Sender<Result<T, E>>) -> Request,
    ) -> Result<T, E> {
        let (tx, rx) = mpsc::channel();
        self.requests
            .send(make(tx))
            .map_err(|_| unavailable.clone())?;
        rx.recv_timeout(Duration::from_secs(2))
            .map_err(|_| unavailable)?
    }

    /// Asks the gateway thread to stop (it finishes its current poll).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

impl MissionControl for GatewayHandle {
    fn start(&self, id: String, plan: Arc<Plan>) -> Result<(), MissionError> {
        self.call(MissionError::Unavailable, |reply| Request::Start {
            id,
            plan,
            reply,
        })
    }

    fn abort(&self, id: &str) -> Result<(), MissionError> {
        let id = id.to_string();
        self.call(MissionError::Unavailable, |reply| Request::Abort {
            id,
            reply,
        })
    }

    fn vehicle_command(
        &self,
        system_id: u8,
        command: OperatorCommand,
        force: bool,
    ) -> Result<OutcomeReceiver, OperatorError> {
        self.call(OperatorError::Unavailable, |reply| Request::Vehicle {
            system_id,
            command,
            force,
            reply,
        })
    }

    fn team_command(&self, command: TeamCommand) -> Result<String, TeamError> {
        self.call(TeamError::Unavailable, |reply| Request::Team {
            command,
            reply,
        })
    }

    fn recover(&self, id: String) -> Result<(), TeamError> {
        self.call(TeamError::Unavailable, |reply| Request::Recover {
            id,
            reply,
        })
    }

    fn terminate(&self) -> Result<PendingTermination, TeamError> {
        let (tx, rx) = mpsc::channel();
        self.requests
            .send(Request::Terminate { reply: tx })
            .map_err(|_| TeamError::Unavailable)?;
        rx.recv_timeout(Duration::from_secs(2))
            .map_err(|_| TeamError::Unavailable)
    }

    fn telemetry(&self) -> Arc<Telemetry> {
        self.telemetry.borrow().clone()
    }

    fn subscribe(&self) -> watch::Receiver<Arc<Telemetry>> {
        self.telemetry.clone()
    }
}

/// Answers one request of the API on the gateway thread.
fn serve(
    station: &mut GroundStation,
    waiting: &mut HashMap<CommandId, oneshot::Sender<CommandOutcome>>,
    req: Request,
) {
    match req {
        Request::Start { id, plan, reply } => {
            let _ = reply.send(station.start_mission(id, plan));
        }
        Request::Abort { id, reply } => {
            let _ = reply.send(station.abort_mission(&id));
        }
        Request::Vehicle {
            system_id,
            command,
            force,
            reply,
        } => {
            let answer = station
                .operator_command(system_id, command, force)
                .map(|id| {
                    let (tx, rx) = oneshot::channel();
                    waiting.insert(id, tx);
                    rx
                });
            let _ = reply.send(answer);
        }
        Request::Team { command, reply } => {
            let _ = reply.send(station.team_command(command));
        }
        Request::Recover { id, reply } => {
            let _ = reply.send(station.recover(id));
        }
        Request::Terminate { reply } => {
            let sent = station.terminate();
            let mission = sent.mission;
            let vehicles = sent
                .vehicles
                .into_iter()
                .map(|(system_id, id)| {
                    let receiver = id.map(|id| {
                        let (tx, rx) = oneshot::channel();
                        waiting.insert(id, tx);
                        rx
                    });
                    (system_id, receiver)
                })
                .collect();
            let _ = reply.send(PendingTermination { mission, vehicles });
        }
    }
}

/// Binds one UDP socket per vehicle (`network.vehicles[i].listen`, sending to `.remote`) and
/// the motion-capture socket (`mocap.listen`, or `bridge.station_mocap` with the bridge on), and
/// starts the gateway thread on the wall clock.
pub fn start_udp(config: Arc<Config>) -> Result<(GatewayHandle, JoinHandle<()>), StationError> {
    let mut vehicles: Vec<Box<dyn Transport>> = Vec::new();
    for v in &config.network.vehicles {
        vehicles.push(Box::new(UdpTransport::bind(v.listen, v.remote)?));
    }
    // Motion capture comes from one source whose address we do not pick: accept any sender on
    // the mocap port, but only frames from the motion-capture system id (checked per frame).
    // With the vision bridge on, the bridge relays it here.
    // A lab's own protocol (NatNet, VRPN) is read here only without the bridge: with it, the
    // bridge reads the server and relays the poses as MAVLink.
    let own_protocol = config.mocap.source != MocapSourceKind::Mavlink && !config.bridge.enabled;
    let mocap: Box<dyn Transport> = if own_protocol {
        Box::new(crate::link::transport::memory_pair().0)
    } else {
        Box::new(crate::link::transport::UdpListener::bind(
            config.station_mocap_address(),
        )?)
    };
    let mut station = GroundStation::new(config.clone(), vehicles, mocap)?;
    station.attach_gcs(bind_gcs(&config)?)?;
    if own_protocol {
        let input = open_input(&config)?;
        station = station.with_capture_feed(CaptureFeed::new(&config, input));
    }
    Ok(spawn(station, config, Arc::new(WallClock::new())))
}

/// One UDP socket per ground station of `gcs.forward`, on an ephemeral port of the matching
/// address family, taking frames only from that ground station's address.
fn bind_gcs(config: &Config) -> Result<Vec<Box<dyn Transport>>, StationError> {
    let mut links: Vec<Box<dyn Transport>> = Vec::new();
    for to in &config.gcs.forward {
        let local: std::net::SocketAddr = if to.is_ipv4() {
            (std::net::Ipv4Addr::UNSPECIFIED, 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        links.push(Box::new(UdpTransport::bind(local, *to)?));
    }
    Ok(links)
}

/// Runs `station` on its own thread with `clock`.
pub fn spawn(
    mut station: GroundStation,
    config: Arc<Config>,
    clock: Arc<dyn Clock>,
) -> (GatewayHandle, JoinHandle<()>) {
    let (req_tx, req_rx) = mpsc::channel::<Request>();
    let (tel_tx, tel_rx) = watch::channel(Arc::new(station.telemetry()));
    let stop = Arc::new(AtomicBool::new(false));
    let stop_thread = stop.clone();
    let telemetry_period = 1.0 / config.api.telemetry_hz;
    let thread = std::thread::Builder::new()
        .name("skyhook-gateway".into())
        .spawn(move || {
            let mut next_telemetry = 0.0;
            let mut waiting: HashMap<CommandId, oneshot::Sender<CommandOutcome>> = HashMap::new();
            while !stop_thread.load(Ordering::SeqCst) {
                let now = clock.now_s();
                station.poll(now, clock.unix_us());
                for done in station.take_command_outcomes() {
                    if let Some(tx) = waiting.remove(&done.id) {
                        let _ = tx.send(done.outcome);
                    }
                }
                while let Ok(req) = req_rx.try_recv() {
                    serve(&mut station, &mut waiting, req);
                }
                if now >= next_telemetry {
                    next_telemetry = now + telemetry_period;
                    tel_tx.send_replace(Arc::new(station.telemetry()));
                }
                for entry in station.take_log() {
                    if entry.is_warning() {
                        tracing::warn!(target: "skyhook::gateway", "{entry}");
                    } else {
                        tracing::info!(target: "skyhook::gateway", "{entry}");
                    }
                }
                let wake = station
                    .next_deadline()
                    .min(next_telemetry)
                    .min(now + POLL_PERIOD_S);
                let sleep = (wake - clock.now_s()).clamp(0.0, POLL_PERIOD_S);
                if sleep > 0.0 {
                    std::thread::sleep(Duration::from_secs_f64(sleep));
                }
            }
        })
        .expect("spawning a thread");
    (
        GatewayHandle {
            requests: req_tx,
            telemetry: tel_rx,
            stop,
        },
        thread,
    )
}
