//! The ground station core: one MAVLink link per vehicle and one from motion capture, the
//! vehicle registry, commands with acknowledgement, heartbeats, the mission executor and the
//! mission's tlog.
//!
//! It owns its transports but no clock and no thread: [`GroundStation::poll`] is called with the
//! time (by the real-time runner over UDP, or by a lockstep test on the simulator's virtual
//! clock with in-memory transports), receives everything pending, runs what is due and sends.
//! Every frame to a vehicle is addressed to that vehicle's own link; frames on a vehicle's link
//! from any other system id are counted and ignored. From the moment a vehicle connects it is
//! sent its own motion-capture pose and the lab's origin ([`crate::gateway::vision`]); like every
//! frame sent, they are in the mission's tlog. It also reads the PX4 parameters a lab checks
//! from each connected vehicle ([`crate::gateway::params`]: PARAM_REQUEST_READ by name, a few
//! in flight, retried every `network.command_timeout_s` until answered), again from scratch
//! when a mission starts (so its tlog holds the values its preflight judged) and after a lost
//! link. With no mission, the operator's land of a team found airborne (a station restarted
//! while it flew) starts a recovery mission ([`GroundStation::recover`]).
//! Stock ground stations attached through `[gcs]` ([`crate::gateway::gcs`],
//! [`GroundStation::attach_gcs`]) are sent every vehicle frame after each poll's control step;
//! what they send is judged there, written to the tlog as received, and reaches a vehicle only
//! when the gate lets it.
//!
//! What it has to tell comes out as typed [`StationLog`] entries ([`GroundStation::take_log`]),
//! command outcomes as [`Finished`] ([`GroundStation::take_command_outcomes`], the newest
//! [`KEPT_COMMAND_OUTCOMES`] of them), and tlog write failures as a count in the mission's
//! status (`tlog_write_errors`), so a tlog that misses frames says so in the telemetry.

use crate::config::{Config, VehicleLinkConfig};
use crate::gateway::capture::{CaptureCounters, CaptureFeed};
use crate::gateway::commands::{
    CommandId, CommandKind, CommandRequest, CommandTracker, Finished, HeartbeatReport, SubmitError,
};
use crate::gateway::executor::{Action, MissionExecutor, StepView};
use crate::gateway::flight::HoldRefusal;
use crate::gateway::gcs::{Decision, GateContext, GcsForward, GcsKind, Judged, address_reply};
use crate::gateway::mission::{
    MissionError, MissionPhase, MissionStatus, PayloadTelemetry, Telemetry,
};
use crate::gateway::mocap::MocapState;
use crate::gateway::operator::{self, OperatorCommand, OperatorError};
use crate::gateway::outcome::{HoldReason, VehicleCommand};
use crate::gateway::params::{LabParam, ParamRequests, encode_param_id};
use crate::gateway::registry::{LinkState, VehicleState};
use crate::gateway::team::{self, TeamCommand, TeamError, TerminationStatus};
use crate::gateway::track::{
    CommandedSetpoint, MissionFiles, RateMeter, TrackRecord, TrackWriter, VehicleSetpoint,
};
use crate::gateway::vision::{Outgoing, VisionEvent, VisionForwarder, VisionRole};
use crate::link::codec::{
    Decoder, Encoder, Frame, SigningKeyFileError, link_codec, signing_options,
};
use crate::link::common::{
    AttitudeTargetTypemask, HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType, PARAM_REQUEST_READ_DATA, SET_ATTITUDE_TARGET_DATA,
};
use crate::link::tlog::TlogWriter;
use crate::link::transport::{MemoryTransport, Transport, TransportError, memory_pair};
use crate::mechanics::Vec3;
use crate::mocap::InputLog;
use crate::planning::Plan;
use serde::{Deserialize, Serialize};
use std::collections::{HashSet, VecDeque};
use std::fmt;
use std::sync::Arc;

/// Command outcomes kept for [`GroundStation::take_command_outcomes`] until a caller takes
/// them; beyond this the oldest is dropped. A mission ends at most nine commands (arm, OFFBOARD
/// and HOLD per vehicle) and an operator's a few more, so 256 keeps the outcomes of dozens of
/// missions for a caller that reads now and then, while a runner that never reads them (the
/// real-time one logs every outcome instead) holds at most 256 x 64 bytes.
pub const KEPT_COMMAND_OUTCOMES: usize = 256;

/// Something the ground station reports (one log line). JSON: tagged by `kind`, 0-based team
/// indices; `Display` is the line people read (vehicles counted from 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StationLog {
    /// A mission started.
    MissionStarted {
        /// Mission id.
        mission: String,
    },
    /// A mission's tlog could not be created: it flies without one.
    NoTlog {
        /// Mission id.
        mission: String,
        /// The error (names the path).
        error: String,
    },
    /// A frame could not be written to the mission's tlog. Logged once per mission; every
    /// failure is counted in the mission's `tlog_write_errors`.
    TlogWriteFailed {
        /// Mission id.
        mission: String,
        /// The first error (names the path).
        error: String,
    },
    /// A mission's track could not be created: it flies without one (no replay of its steps).
    NoTrack {
        /// Mission id.
        mission: String,
        /// The error (names the path).
        error: String,
    },
    /// A control step could not be appended to the mission's track: the track ends there (the
    /// flight and the tlog go on).
    TrackStopped {
        /// Mission id.
        mission: String,
        /// Records written before.
        records: u64,
        /// The error (names the path).
        error: String,
    },
    /// Receiving on a vehicle's link failed.
    VehicleLinkError {
        /// Team index.
        vehicle: usize,
        /// The transport's error.
        error: String,
    },
    /// Receiving on the motion-capture link failed.
    MocapLinkError {
        /// The transport's error.
        error: String,
    },
    /// The NatNet or VRPN input connected, lost its server, or met a kind of bad input for
    /// the first time.
    MocapInput {
        /// What happened.
        event: String,
        /// True for a lost server, bad input or a socket error.
        warning: bool,
    },
    /// Nothing valid came from a vehicle for `network.heartbeat_timeout_s`.
    VehicleLost {
        /// Team index.
        vehicle: usize,
        /// The timeout (s).
        timeout_s: f64,
    },
    /// A command ended.
    Command(VehicleCommand),
    /// A command was not sent: the same command to the same vehicle still waits for its ACK.
    CommandBusy {
        /// Team index.
        vehicle: usize,
        /// The command.
        #[serde(flatten)]
        command: CommandKind,
    },
    /// The operator sent a command to one vehicle (its outcome follows as a `Command`).
    OperatorCommand {
        /// Team index.
        vehicle: usize,
        /// The command.
        command: OperatorCommand,
        /// Sent past the interlock.
        forced: bool,
    },
    /// The operator's command to the whole team was taken by the mission.
    TeamCommand {
        /// Mission id.
        mission: String,
        /// The command.
        command: TeamCommand,
    },
    /// The operator's emergency stop: flight termination sent to these team indices.
    Terminated {
        /// Team indices the termination went to.
        vehicles: Vec<usize>,
    },
    /// The flying mission changed phase.
    PhaseChanged {
        /// Mission id.
        mission: String,
        /// The phase it left.
        from: MissionPhase,
        /// The phase it entered.
        to: MissionPhase,
    },
    /// Motion capture to a vehicle: connected, origin confirmed or not, stale or resumed.
    Vision {
        /// Team index.
        vehicle: usize,
        /// What happened.
        event: VisionEvent,
    },
    /// An attached ground station's command passed the gate and went to the vehicle (the
    /// vehicle's answer goes back to that ground station).
    GcsCommand {
        /// The ground station's address.
        gcs: String,
        /// Team index, `None` for a broadcast.
        vehicle: Option<usize>,
        /// What it asked.
        asked: GcsKind,
    },
    /// An attached ground station's frame was refused (logged with the STATUSTEXT sent: every
    /// refused command, at most one a second per kind for the rest, all of them counted).
    GcsRefused {
        /// The ground station's address.
        gcs: String,
        /// Team index addressed (the first one for a broadcast).
        vehicle: Option<usize>,
        /// What it asked.
        asked: GcsKind,
        /// Why.
        reason: String,
    },
    /// A mission ended and released its vehicles.
    MissionEnded {
        /// Mission id.
        mission: String,
        /// Its final phase.
        phase: MissionPhase,
        /// Why it held, if it did.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reason: Option<HoldReason>,
    },
}

impl StationLog {
    /// True for entries an operator should look at (lost links, failed writes or commands, a
    /// mission that did not complete); the rest is the normal course of a mission.
    pub fn is_warning(&self) -> bool {
        match self {
            StationLog::MissionStarted { .. } | StationLog::PhaseChanged { .. } => false,
            StationLog::Command(c) => {
                c.outcome != crate::gateway::commands::CommandOutcome::Accepted
            }
            StationLog::MissionEnded { phase, .. } => *phase != MissionPhase::Completed,
            StationLog::OperatorCommand { forced, .. } => *forced,
            StationLog::TeamCommand { .. } | StationLog::GcsCommand { .. } => false,
            StationLog::GcsRefused { .. } => true,
            StationLog::Terminated { .. } => true,
            StationLog::Vision { event, .. } => event.is_warning(),
            StationLog::MocapInput { warning, .. } => *warning,
            StationLog::NoTlog { .. }
            | StationLog::TlogWriteFailed { .. }
            | StationLog::NoTrack { .. }
            | StationLog::TrackStopped { .. }
            | StationLog::VehicleLinkError { .. }
            | StationLog::MocapLinkError { .. }
            | StationLog::VehicleLost { .. }
            | StationLog::CommandBusy { .. } => true,
        }
    }
}

impl fmt::Display for StationLog {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StationLog::MissionStarted { mission } => write!(f, "mission {mission}: started"),
            StationLog::NoTlog { mission, error } => {
                write!(f, "mission {mission}: no tlog: {error}")
            }
            StationLog::TlogWriteFailed { mission, error } => write!(
                f,
                "mission {mission}: tlog write failed: {error} (further failures are counted \
                 in the mission's tlog_write_errors)"
            ),
            StationLog::NoTrack { mission, error } => {
                write!(f, "mission {mission}: no track: {error}")
            }
            StationLog::TrackStopped {
                mission,
                records,
                error,
            } => write!(
                f,
                "mission {mission}: track stopped after {records} records: {error}"
            ),
            StationLog::VehicleLinkError { vehicle, error } => {
                write!(f, "vehicle {} link: {error}", vehicle + 1)
            }
            StationLog::MocapLinkError { error } => write!(f, "motion capture link: {error}"),
            StationLog::MocapInput { event, .. } => write!(f, "motion capture: {event}"),
            StationLog::VehicleLost { vehicle, timeout_s } => write!(
                f,
                "vehicle {} lost: nothing heard for {timeout_s} s",
                vehicle + 1
            ),
            StationLog::Command(c) => c.fmt(f),
            StationLog::CommandBusy { vehicle, command } => write!(
                f,
                "vehicle {}: {command} not sent: the same command is still waiting for its \
                 acknowledgement",
                vehicle + 1
            ),
            StationLog::Vision { vehicle, event } => write!(f, "vehicle {}: {event}", vehicle + 1),
            StationLog::TeamCommand { mission, command } => {
                write!(
                    f,
                    "mission {mission}: the operator asked the team to {command}"
                )
            }
            StationLog::Terminated { vehicles } => write!(
                f,
                "EMERGENCY STOP: flight termination sent to vehicles {:?}",
                vehicles.iter().map(|i| i + 1).collect::<Vec<_>>()
            ),
            StationLog::OperatorCommand {
                vehicle,
                command,
                forced,
            } => write!(
                f,
                "vehicle {}: the operator sent {command}{}",
                vehicle + 1,
                if *forced {
                    " (forced past the interlock)"
                } else {
                    ""
                }
            ),
            StationLog::PhaseChanged { mission, from, to } => {
                write!(f, "mission {mission}: {from} -> {to}")
            }
            StationLog::GcsCommand {
                gcs,
                vehicle,
                asked,
            } => {
                write!(
                    f,
                    "ground station {gcs}: {asked} sent to {}",
                    Target(*vehicle)
                )
            }
            StationLog::GcsRefused {
                gcs,
                vehicle,
                asked,
                reason,
            } => write!(
                f,
                "ground station {gcs}: {asked} to {} refused: {reason}",
                Target(*vehicle)
            ),
            StationLog::MissionEnded {
                mission,
                phase,
                reason,
            } => {
                write!(f, "mission {mission}: ended {phase}")?;
                match reason {
                    Some(r) => write!(f, " ({r})"),
                    None => Ok(()),
                }
            }
        }
    }
}

/// A ground station's target for the log: vehicle `i + 1`, or every vehicle.
struct Target(Option<usize>);

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(i) => write!(f, "vehicle {}", i + 1),
            None => f.write_str("every vehicle"),
        }
    }
}

/// The flying mission's tlog and how many frames it failed to take.
struct MissionTlog {
    writer: TlogWriter,
    mission: String,
    write_errors: u64,
}

/// Appends `bytes` to the mission's tlog, if there is one; counts a failure and logs the first.
fn tlog_frame(
    tlog: &mut Option<MissionTlog>,
    log: &mut Vec<StationLog>,
    unix_us: u64,
    bytes: &[u8],
) {
    let Some(t) = tlog else {
        return;
    };
    if let Err(e) = t.writer.write_frame(unix_us, bytes) {
        t.write_errors += 1;
        if t.write_errors == 1 {
            log.push(StationLog::TlogWriteFailed {
                mission: t.mission.clone(),
                error: e.to_string(),
            });
        }
    }
}

/// The emergency stop as the station sent it.
#[derive(Debug, Clone, PartialEq)]
pub struct TerminationSent {
    /// The mission it ended, if one was flying.
    pub mission: Option<String>,
    /// Per vehicle (system id, in the config's order): the id of its command, whose outcome
    /// arrives like any command's, or why it was not sent.
    pub vehicles: Vec<(u8, Result<CommandId, TerminationStatus>)>,
}

/// Why the ground station could not start.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    /// A transport could not be opened.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The signing key file is unreadable or malformed.
    #[error(transparent)]
    SigningKey(#[from] SigningKeyFileError),
    /// The number of transports does not match the configured vehicles.
    #[error("{got} vehicle transports for {want} configured vehicles")]
    TransportCount {
        /// Transports given.
        got: usize,
        /// Vehicles configured.
        want: usize,
    },
    /// The number of ground-station transports does not match `gcs.forward`.
    #[error("{got} ground-station transports for {want} addresses in gcs.forward")]
    GcsTransportCount {
        /// Transports given.
        got: usize,
        /// Addresses configured.
        want: usize,
    },
    /// The NatNet or VRPN input could not be opened (`mocap.source`).
    #[error(transparent)]
    MocapInput(#[from] crate::gateway::capture::OpenInputError),
}

/// The heartbeat the ground station sends every `network.heartbeat_period_s`: a GCS, no
/// autopilot, active.
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LinkCounters {
    /// Frames sent.
    pub sent: u64,
    /// Valid frames received.
    pub received: u64,
    /// Frames received from a system id that does not belong on this link.
    pub foreign: u64,
    /// Candidates rejected by the decoder (bad CRC, truncated, unknown, bad or missing signature).
    pub rejected: u64,
    /// Sends that failed at the transport.
    pub send_errors: u64,
}

struct VehicleLink {
    config: VehicleLinkConfig,
    transport: Box<dyn Transport>,
    encoder: Encoder,
    decoder: Decoder,
    state: VehicleState,
    counters: LinkCounters,
}

/// A setpoint's copies still to send (`network.setpoint_repeats`).
struct SetpointRepeat {
    message: MavMessage,
    next_s: f64,
    spacing_s: f64,
    left: u32,
}

struct MocapLink {
    transport: Box<dyn Transport>,
    /// NatNet or VRPN, turned into MAVLink datagrams (`mocap.source`); `None`: MAVLink on the
    /// transport only.
    capture: Option<CaptureFeed>,
    /// Scratch: the datagrams of the capture feed's last poll.
    captured: Vec<Vec<u8>>,
    /// Scratch: what the capture feed's input reported for the log.
    input_log: Vec<InputLog>,
    decoder: Decoder,
    state: MocapState,
    counters: LinkCounters,
}

/// The ground station. See the module documentation.
pub struct GroundStation {
    config: Arc<Config>,
    vehicles: Vec<VehicleLink>,
    mocap: MocapLink,
    vision: VisionForwarder,
    vision_out: Vec<Outgoing>,
    vision_events: Vec<(usize, VisionEvent)>,
    link_states: Vec<LinkState>,
    commands: CommandTracker,
    executor: Option<MissionExecutor>,
    last_mission: Option<MissionStatus>,
    tlog: Option<MissionTlog>,
    track: Option<TrackWriter>,
    commanded: Vec<Option<CommandedSetpoint>>,
    setpoint_rates: Vec<RateMeter>,
    next_heartbeat_s: f64,
    next_control_s: f64,
    now_s: f64,
    unix_us: u64,
    rx_buf: Vec<u8>,
    frames: Vec<Frame>,
    errors: Vec<crate::link::codec::DecodeError>,
    log: Vec<StationLog>,
    outcomes: VecDeque<Finished>,
    repeats: Vec<Option<SetpointRepeat>>,
    /// The commands the executor asked for and still waits on: only their outcomes are its.
    executor_commands: HashSet<CommandId>,
    /// Per vehicle, when each lab parameter was last asked for.
    param_requests: Vec<ParamRequests>,
    /// Scratch: the parameters to ask for now.
    params_due: Vec<LabParam>,
    /// The stock ground stations attached (`[gcs]`): queues, gate and counters.
    gcs: GcsForward,
    /// One transport per ground station, in `gcs.forward` order (empty until
    /// [`GroundStation::attach_gcs`]).
    gcs_links: Vec<Box<dyn Transport>>,
    /// Scratch: the frames of the last ground-station datagram, judged.
    gcs_judged: Vec<Judged>,
}

impl std::fmt::Debug for GroundStation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroundStation")
            .field("vehicles", &self.vehicles.len())
            .field(
                "mission",
                &self.executor.as_ref().map(|e| e.id().to_string()),
            )
            .finish_non_exhaustive()
    }
}

impl GroundStation {
    /// A ground station over the given transports: one per configured vehicle, in order, and one
    /// for motion capture.
    pub fn new(
        config: Arc<Config>,
        vehicle_transports: Vec<Box<dyn Transport>>,
        mocap_transport: Box<dyn Transport>,
    ) -> Result<GroundStation, StationError> {
        let want = config.network.vehicles.len();
        if vehicle_transports.len() != want {
            return Err(StationError::TransportCount {
                got: vehicle_transports.len(),
                want,
            });
        }
        let signing = signing_options(&config)?;
        let net = &config.network;
        let vehicles = vehicle_transports
            .into_iter()
            .zip(net.vehicles.iter())
            .enumerate()
            .map(|(i, (transport, vc))| {
                let (encoder, decoder) = link_codec(
                    net.gcs_system_id,
                    net.gcs_component_id,
                    signing.as_ref(),
                    i as u8,
                );
                VehicleLink {
                    config: vc.clone(),
                    transport,
                    encoder,
                    decoder,
                    state: VehicleState::new(i, vc.system_id),
                    counters: LinkCounters::default(),
                }
            })
            .collect();
        let mocap = MocapLink {
            transport: mocap_transport,
            capture: None,
            captured: Vec::new(),
            input_log: Vec::new(),
            decoder: Decoder::new(),
            state: MocapState::new(&config),
            counters: LinkCounters::default(),
        };
        let system_ids: Vec<u8> = net.vehicles.iter().map(|v| v.system_id).collect();
        let config_gcs = config.gcs.clone();
        Ok(GroundStation {
            // With the vision bridge on, it sends the ODOMETRY; the origin stays here, where the
            // vehicles' answers arrive.
            vision: VisionForwarder::new(&config.vision, &config.mocap, &system_ids).with_role(
                if config.bridge.enabled {
                    VisionRole::OriginOnly
                } else {
                    VisionRole::Station
                },
            ),
            vision_out: Vec::new(),
            vision_events: Vec::new(),
            link_states: Vec::with_capacity(want),
            commands: CommandTracker::new(net.command_timeout_s, net.command_retries),
            config,
            vehicles,
            mocap,
            executor: None,
            last_mission: None,
            tlog: None,
            track: None,
            commanded: vec![None; want],
            setpoint_rates: vec![RateMeter::default(); want],
            next_heartbeat_s: 0.0,
            next_control_s: 0.0,
            now_s: 0.0,
            unix_us: 0,
            rx_buf: Vec::new(),
            frames: Vec::new(),
            errors: Vec::new(),
            log: Vec::new(),
            outcomes: VecDeque::new(),
            repeats: (0..want).map(|_| None).collect(),
            executor_commands: HashSet::new(),
            param_requests: vec![ParamRequests::default(); want],
            params_due: Vec::new(),
            gcs: GcsForward::new(&config_gcs),
            gcs_links: Vec::new(),
            gcs_judged: Vec::new(),
        })
    }

    /// A ground station over in-memory transports (lockstep tests, replay): returns it with
    /// the far ends of its vehicle links, in vehicle order, and of its motion-capture link.
    pub fn in_memory(
        config: Arc<Config>,
    ) -> Result<(GroundStation, Vec<MemoryTransport>, MemoryTransport), StationError> {
        let mut ends: Vec<Box<dyn Transport>> = Vec::new();
        let mut wires = Vec::new();
        for _ in 0..config.network.vehicles.len() {
            let (a, b) = memory_pair();
            ends.push(Box::new(a));
            wires.push(b);
        }
        let (mocap_end, mocap_wire) = memory_pair();
        let station = GroundStation::new(config, ends, Box::new(mocap_end))?;
        Ok((station, wires, mocap_wire))
    }

    /// Attaches the ground stations of `gcs.forward`: one transport each, in order (the
    /// real-time runner binds a UDP socket per address). Until then nothing is forwarded.
    pub fn attach_gcs(&mut self, transports: Vec<Box<dyn Transport>>) -> Result<(), StationError> {
        if transports.len() != self.gcs.len() {
            return Err(StationError::GcsTransportCount {
                got: transports.len(),
                want: self.gcs.len(),
            });
        }
        self.gcs_links = transports;
        Ok(())
    }

    /// Takes motion capture from `feed` (a lab's NatNet or VRPN, [`CaptureFeed`]) as well as
    /// from the motion-capture transport: each pose goes through the same path as a MAVLink
    /// source's ODOMETRY (the tlog records it, the replay plays it).
    pub fn with_capture_feed(mut self, feed: CaptureFeed) -> GroundStation {
        self.mocap.capture = Some(feed);
        self
    }

    /// What the capture feed counted (`None` without one: the MAVLink source's counters are
    /// [`GroundStation::mocap_counters`]).
    pub fn capture_counters(&self) -> Option<&CaptureCounters> {
        self.mocap.capture.as_ref().map(CaptureFeed::counters)
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Every vehicle's state.
    pub fn vehicles(&self) -> Vec<VehicleState> {
        self.vehicles.iter().map(|v| v.state.clone()).collect()
    }

    /// Counters of vehicle link `i`.
    pub fn link_counters(&self, i: usize) -> Option<LinkCounters> {
        self.vehicles.get(i).map(|v| v.counters)
    }

    /// Counters of the motion-capture link.
    pub fn mocap_counters(&self) -> LinkCounters {
        self.mocap.counters
    }

    /// The motion capture as last received.
    pub fn mocap(&self) -> &MocapState {
        &self.mocap.state
    }

    /// What was forwarded to the vehicles: motion capture as external vision and the origin.
    pub fn vision(&self) -> &VisionForwarder {
        &self.vision
    }

    /// Entries logged since the last call (phase changes, lost links, command outcomes, tlog
    /// failures).
    pub fn take_log(&mut self) -> Vec<StationLog> {
        std::mem::take(&mut self.log)
    }

    /// Commands that ended since the last call (at most [`KEPT_COMMAND_OUTCOMES`], the newest),
    /// oldest first, with their outcomes.
    pub fn take_command_outcomes(&mut self) -> Vec<Finished> {
        std::mem::take(&mut self.outcomes).into()
    }

    /// The flying mission, or the last one.
    pub fn mission(&self) -> Option<MissionStatus> {
        match &self.executor {
            Some(e) => Some(self.status_of(e)),
            None => self.last_mission.clone(),
        }
    }

    /// The executor's status with the station's tlog write failures.
    fn status_of(&self, exec: &MissionExecutor) -> MissionStatus {
        MissionStatus {
            tlog_write_errors: self.tlog.as_ref().map_or(0, |t| t.write_errors),
            ..exec.status()
        }
    }

    /// True while a mission still drives the vehicles.
    pub fn mission_active(&self) -> bool {
        self.executor.is_some()
    }

    /// Starts flying `plan` as mission `id`; its tlog and its track go under
    /// `api.data_dir/mission.tlog_dir` ([`MissionFiles`]).
    pub fn start_mission(&mut self, id: String, plan: Arc<Plan>) -> Result<(), MissionError> {
        if let Some(e) = &self.executor {
            return Err(MissionError::Busy(e.id().to_string()));
        }
        let exec = MissionExecutor::new(id, plan, self.config.clone())?;
        self.begin_mission(exec);
        Ok(())
    }

    /// Flies `exec` from now: its tlog and track opened (it flies without them, logged, if
    /// they cannot be), the lab parameters read again.
    fn begin_mission(&mut self, mut exec: MissionExecutor) {
        let id = exec.id().to_string();
        let files = MissionFiles::of(&self.config, &id);
        self.tlog = match TlogWriter::create(&files.tlog) {
            Ok(writer) => {
                exec.set_tlog(files.tlog.display().to_string());
                Some(MissionTlog {
                    writer,
                    mission: id.clone(),
                    write_errors: 0,
                })
            }
            Err(e) => {
                self.log.push(StationLog::NoTlog {
                    mission: id.clone(),
                    error: e.to_string(),
                });
                None
            }
        };
        self.track = match TrackWriter::create(&files.track) {
            Ok(w) => Some(w),
            Err(e) => {
                self.log.push(StationLog::NoTrack {
                    mission: id.clone(),
                    error: e.to_string(),
                });
                None
            }
        };
        self.log.push(StationLog::MissionStarted { mission: id });
        // A recovery flies on the parameters its adoption judged; a new mission reads them
        // again for its tlog and preflight.
        if !exec.is_recovery() {
            self.forget_params(None);
        }
        self.executor = Some(exec);
        self.next_control_s = self.now_s;
    }

    /// Aborts mission `id`: the team holds.
    pub fn abort_mission(&mut self, id: &str) -> Result<(), MissionError> {
        match &mut self.executor {
            Some(e) if e.id() == id && !e.phase().is_final() => {
                e.abort(self.now_s);
                Ok(())
            }
            _ => Err(MissionError::NotActive(id.to_string())),
        }
    }

    /// The earliest time `poll` has work to do that does not depend on incoming data (s).
    pub fn next_deadline(&self) -> f64 {
        let mut t = self.next_heartbeat_s.min(self.vision.next_deadline());
        if self.executor.is_some() {
            t = t.min(self.next_control_s);
        }
        if let Some(c) = self.commands.next_deadline() {
            t = t.min(c);
        }
        for r in self.repeats.iter().flatten() {
            t = t.min(r.next_s);
        }
        t
    }

    /// Receives everything pending, then runs heartbeats, link checks, command retries and the
    /// control step when due, at time `now_s` (s, the caller's clock) and `unix_us` (for logs).
    pub fn poll(&mut self, now_s: f64, unix_us: u64) {
        self.now_s = now_s;
        self.unix_us = unix_us;
        self.receive();
        if now_s >= self.next_heartbeat_s {
            self.next_heartbeat_s = now_s + self.config.network.heartbeat_period_s;
            self.send_heartbeats();
        }
        self.check_links();
        self.forward_vision();
        self.request_params();
        self.poll_commands();
        self.send_repeats();
        if self.executor.is_some() && now_s >= self.next_control_s {
            let period = 1.0 / self.config.control.rate_hz;
            // Keep the phase of the schedule; after a stall, restart from now.
            self.next_control_s = if now_s - self.next_control_s > period {
                now_s + period
            } else {
                self.next_control_s + period
            };
            self.control_step();
        }
        // After the control step: forwarding to ground stations never delays a setpoint.
        self.flush_gcs();
    }

    /// Sends each attached ground station the vehicle frames queued for it.
    fn flush_gcs(&mut self) {
        for g in 0..self.gcs_links.len() {
            while let Some(bytes) = self.gcs.pop_queued(g) {
                let ok = self.gcs_links[g].send(&bytes).is_ok();
                self.gcs.count_send(g, ok);
            }
        }
    }

    /// Judges the frames of one datagram from ground station `g` (in `rx_buf`): each is
    /// written to the tlog as received, then sent on to its vehicles unchanged or refused
    /// with the replies (COMMAND_ACK DENIED, STATUSTEXT) sent to the ground station and
    /// written to the tlog too.
    fn on_gcs_datagram(&mut self, g: usize) {
        let vehicles = self.vehicles();
        let components = self.component_ids();
        let ctx = GateContext {
            vehicles: &vehicles,
            component_ids: &components,
            mission_active: self.executor.is_some(),
        };
        let mut judged = std::mem::take(&mut self.gcs_judged);
        judged.clear();
        self.gcs
            .on_datagram(g, &self.rx_buf, self.now_s, &ctx, &mut judged);
        let gcs = self
            .gcs
            .address(g)
            .map(|a| a.to_string())
            .unwrap_or_default();
        for j in judged.drain(..) {
            let bytes = self.rx_buf[j.span.clone()].to_vec();
            tlog_frame(&mut self.tlog, &mut self.log, self.unix_us, &bytes);
            match j.decision {
                Decision::Forward { vehicles } => {
                    if is_logged_command(j.kind) {
                        self.log.push(StationLog::GcsCommand {
                            gcs: gcs.clone(),
                            vehicle: (vehicles.len() == 1).then(|| vehicles[0]),
                            asked: j.kind,
                        });
                    }
                    for i in vehicles {
                        self.send_raw(i, &bytes);
                    }
                }
                Decision::Refused {
                    refusal,
                    vehicle,
                    from,
                    replies,
                } => {
                    if !replies.is_empty() {
                        self.log.push(StationLog::GcsRefused {
                            gcs: gcs.clone(),
                            vehicle,
                            asked: j.kind,
                            reason: refusal.to_string(),
                        });
                    }
                    let mut encoder = Encoder::new(from.0, from.1);
                    for mut reply in replies {
                        address_reply(&mut reply, j.sender);
                        let out = encoder.encode(&reply);
                        let ok = self.gcs_links[g].send(&out).is_ok();
                        self.gcs.count_send(g, ok);
                        tlog_frame(&mut self.tlog, &mut self.log, self.unix_us, &out);
                    }
                }
                Decision::UnknownTarget(_) => {}
            }
        }
        self.gcs_judged = judged;
    }

    fn receive(&mut self) {
        for i in 0..self.vehicles.len() {
            loop {
                let got = self.vehicles[i].transport.try_recv(&mut self.rx_buf);
                match got {
                    Ok(true) => self.on_vehicle_datagram(i),
                    Ok(false) => break,
                    Err(e) => {
                        self.log.push(StationLog::VehicleLinkError {
                            vehicle: i,
                            error: e.to_string(),
                        });
                        break;
                    }
                }
            }
        }
        loop {
            match self.mocap.transport.try_recv(&mut self.rx_buf) {
                Ok(true) => self.on_mocap_datagram(),
                Ok(false) => break,
                Err(e) => {
                    self.log.push(StationLog::MocapLinkError {
                        error: e.to_string(),
                    });
                    break;
                }
            }
        }
        self.poll_capture_feed();
        for g in 0..self.gcs_links.len() {
            loop {
                match self.gcs_links[g].try_recv(&mut self.rx_buf) {
                    Ok(true) => self.on_gcs_datagram(g),
                    Ok(false) => break,
                    // A ground station's socket error (e.g. ICMP unreachable) is its own; the
                    // vehicles' links go on.
                    Err(_) => break,
                }
            }
        }
    }

    /// Polls the NatNet or VRPN feed, if any, and takes each pose in as a motion-capture
    /// datagram.
    fn poll_capture_feed(&mut self) {
        let Some(feed) = self.mocap.capture.as_mut() else {
            return;
        };
        let mut captured = std::mem::take(&mut self.mocap.captured);
        feed.poll(self.now_s, &mut captured, &mut self.mocap.input_log);
        for datagram in captured.drain(..) {
            self.rx_buf.clear();
            self.rx_buf.extend_from_slice(&datagram);
            self.on_mocap_datagram();
        }
        self.mocap.captured = captured;
        for event in self.mocap.input_log.drain(..) {
            self.log.push(StationLog::MocapInput {
                warning: event.is_warning(),
                event: event.to_string(),
            });
        }
    }

    fn on_vehicle_datagram(&mut self, i: usize) {
        self.frames.clear();
        self.errors.clear();
        let link = &mut self.vehicles[i];
        link.decoder
            .decode_into(&self.rx_buf, &mut self.frames, &mut self.errors);
        link.counters.rejected += self.errors.len() as u64;
        let frames = std::mem::take(&mut self.frames);
        for f in &frames {
            tlog_frame(
                &mut self.tlog,
                &mut self.log,
                self.unix_us,
                &self.rx_buf[f.span.clone()],
            );
            let link = &mut self.vehicles[i];
            if f.header.system_id != u32::from(link.config.system_id) {
                link.counters.foreign += 1;
                continue;
            }
            link.counters.received += 1;
            // Every frame of the vehicle (any of its components), as it came.
            self.gcs.queue_vehicle_frame(&self.rx_buf[f.span.clone()]);
            let link = &mut self.vehicles[i];
            if f.header.component_id != link.config.component_id {
                continue;
            }
            link.state.on_message(&f.header, &f.message, self.now_s);
            let (sys, comp) = (link.config.system_id, f.header.component_id);
            if let Some(event) = self.vision.on_message(i, &f.message, self.now_s) {
                self.log.push(StationLog::Vision { vehicle: i, event });
            }
            match &f.message {
                MavMessage::COMMAND_ACK(ack) => {
                    if let Some(done) = self.commands.on_ack(sys, comp, ack, self.now_s) {
                        self.command_finished(done);
                    }
                }
                MavMessage::HEARTBEAT(hb) => {
                    let report = HeartbeatReport::from_heartbeat(hb);
                    for done in self.commands.on_heartbeat(sys, comp, &report, self.now_s) {
                        self.command_finished(done);
                    }
                }
                _ => {}
            }
        }
        self.frames = frames;
    }

    fn on_mocap_datagram(&mut self) {
        self.frames.clear();
        self.errors.clear();
        self.mocap
            .decoder
            .decode_into(&self.rx_buf, &mut self.frames, &mut self.errors);
        self.mocap.counters.rejected += self.errors.len() as u64;
        for f in &self.frames {
            tlog_frame(
                &mut self.tlog,
                &mut self.log,
                self.unix_us,
                &self.rx_buf[f.span.clone()],
            );
            match self
                .mocap
                .state
                .on_message(&f.header, &f.message, self.now_s)
            {
                Ok(_) => self.mocap.counters.received += 1,
                Err(crate::gateway::mocap::MocapReject::WrongSystem) => {
                    self.mocap.counters.foreign += 1
                }
                Err(_) => {}
            }
        }
    }

    fn send(&mut self, i: usize, msg: &MavMessage) {
        let link = &mut self.vehicles[i];
        let bytes = link.encoder.encode(msg);
        match link.transport.send(&bytes) {
            Ok(()) => link.counters.sent += 1,
            Err(_) => link.counters.send_errors += 1,
        }
        tlog_frame(&mut self.tlog, &mut self.log, self.unix_us, &bytes);
    }

    /// Sends a ground station's frame to vehicle `i` as it came (its own system id, sequence
    /// and signature).
    fn send_raw(&mut self, i: usize, bytes: &[u8]) {
        let link = &mut self.vehicles[i];
        match link.transport.send(bytes) {
            Ok(()) => link.counters.sent += 1,
            Err(_) => link.counters.send_errors += 1,
        }
    }

    /// Sends the setpoint copies that are due.
    fn send_repeats(&mut self) {
        for i in 0..self.repeats.len() {
            let Some(r) = self.repeats[i].as_mut() else {
                continue;
            };
            if self.now_s < r.next_s {
                continue;
            }
            let message = r.message.clone();
            r.left -= 1;
            r.next_s += r.spacing_s;
            if r.left == 0 {
                self.repeats[i] = None;
            }
            self.send(i, &message);
        }
    }

    fn send_heartbeats(&mut self) {
        let hb = gcs_heartbeat();
        for i in 0..self.vehicles.len() {
            self.send(i, &hb);
        }
    }

    fn check_links(&mut self) {
        let timeout = self.config.network.heartbeat_timeout_s;
        for i in 0..self.vehicles.len() {
            if self.vehicles[i].state.check_link(self.now_s, timeout) {
                self.log.push(StationLog::VehicleLost {
                    vehicle: i,
                    timeout_s: timeout,
                });
                let sys = self.vehicles[i].config.system_id;
                for done in self.commands.abandon(sys, self.now_s) {
                    self.command_finished(done);
                }
                // It may come back rebooted, with other parameters.
                self.forget_params(Some(i));
            }
        }
    }

    /// Forgets the lab parameters read from vehicle `only` (every vehicle for `None`): they
    /// are asked for again.
    fn forget_params(&mut self, only: Option<usize>) {
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            if only.is_none_or(|o| o == i) {
                v.state.params.clear();
                self.param_requests[i].reset();
            }
        }
    }

    /// Asks each connected vehicle for the lab parameters it has not answered yet (a few in
    /// flight, again after `network.command_timeout_s`): PARAM_REQUEST_READ by name.
    fn request_params(&mut self) {
        let timeout_s = self.config.network.command_timeout_s;
        let mut due = std::mem::take(&mut self.params_due);
        for i in 0..self.vehicles.len() {
            let v = &self.vehicles[i];
            if v.state.link != LinkState::Connected {
                continue;
            }
            due.clear();
            self.param_requests[i].due(self.now_s, &v.state.params, timeout_s, &mut due);
            let (system, component) = (v.config.system_id, v.config.component_id);
            for p in &due {
                let msg = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: system,
                    target_component: component,
                    param_id: encode_param_id(p.name()).into(),
                });
                self.send(i, &msg);
            }
        }
        self.params_due = due;
    }

    /// Each connected vehicle's own pose and the lab's origin, on its own link.
    fn forward_vision(&mut self) {
        self.link_states.clear();
        self.link_states
            .extend(self.vehicles.iter().map(|v| v.state.link));
        let mut out = std::mem::take(&mut self.vision_out);
        let mut events = std::mem::take(&mut self.vision_events);
        self.vision.poll(
            self.now_s,
            &self.link_states,
            &self.mocap.state,
            &mut out,
            &mut events,
        );
        for o in out.drain(..) {
            self.send(o.vehicle, &o.message);
        }
        for (vehicle, event) in events.drain(..) {
            self.log.push(StationLog::Vision { vehicle, event });
        }
        self.vision_out = out;
        self.vision_events = events;
    }

    fn poll_commands(&mut self) {
        let mut resend = Vec::new();
        let done = self.commands.poll(self.now_s, &mut resend);
        for (sys, cmd) in resend {
            if let Some(i) = self.index_of(sys) {
                self.send(i, &MavMessage::COMMAND_LONG(cmd));
            }
        }
        for d in done {
            self.command_finished(d);
        }
    }

    fn index_of(&self, system_id: u8) -> Option<usize> {
        self.vehicles
            .iter()
            .position(|v| v.config.system_id == system_id)
    }

    fn command_finished(&mut self, done: Finished) {
        let Some(i) = self.index_of(done.request.target_system) else {
            return;
        };
        self.log.push(StationLog::Command(VehicleCommand {
            vehicle: i,
            command: CommandKind::of(&done.request),
            outcome: done.outcome,
        }));
        // An operator's command (or one of an earlier mission) is not the executor's to judge.
        if self.executor_commands.remove(&done.id)
            && let Some(e) = &mut self.executor
        {
            e.on_command(i, &done.request, &done.outcome, self.now_s);
        }
        if self.outcomes.len() == KEPT_COMMAND_OUTCOMES {
            self.outcomes.pop_front();
        }
        self.outcomes.push_back(done);
    }

    /// Sends a command to vehicle `i` through the tracker (retries, ACK matching). The outcome
    /// arrives in [`GroundStation::take_command_outcomes`], the log and, during a mission, the
    /// executor.
    pub fn command(&mut self, i: usize, request: CommandRequest) -> Result<CommandId, SubmitError> {
        match self.commands.submit(request, self.now_s) {
            Ok((id, msg)) => {
                self.send(i, &MavMessage::COMMAND_LONG(msg));
                Ok(id)
            }
            Err(e) => {
                match e {
                    SubmitError::Busy { .. } => self.log.push(StationLog::CommandBusy {
                        vehicle: i,
                        command: CommandKind::of(&request),
                    }),
                }
                Err(e)
            }
        }
    }

    /// Each vehicle's autopilot component id, in the config's order.
    fn component_ids(&self) -> Vec<u8> {
        self.vehicles
            .iter()
            .map(|v| v.config.component_id)
            .collect()
    }

    /// The operator's `command` to the vehicle `system_id`, judged by the interlock of
    /// [`operator::check`] (a mission holding the team, or a vehicle not landed, counts as
    /// airborne) and sent through the tracker. Its outcome arrives like any command's, under
    /// the returned id; the executor never takes it for one of its own.
    pub fn operator_command(
        &mut self,
        system_id: u8,
        command: OperatorCommand,
        force: bool,
    ) -> Result<CommandId, OperatorError> {
        let components = self.component_ids();
        let (i, request) = operator::check(
            &self.vehicles(),
            &components,
            self.mission_active(),
            system_id,
            command,
            force,
        )?;
        self.log.push(StationLog::OperatorCommand {
            vehicle: i,
            command,
            forced: force,
        });
        self.command(i, request)
            .map_err(|_| OperatorError::Busy { system_id, command })
    }

    /// The operator's `command` to a team the mission holds in the air (see
    /// [`crate::gateway::team`]): the mission's id when its executor took it.
    pub fn team_command(&mut self, command: TeamCommand) -> Result<String, TeamError> {
        let now_s = self.now_s;
        let Some(exec) = self.executor.as_mut() else {
            return Err(TeamError::NoMission);
        };
        let mission = exec.id().to_string();
        let answer = match command {
            _ if exec.phase() != MissionPhase::Holding => Err(HoldRefusal::NotHolding),
            TeamCommand::Land => exec.land(now_s),
            TeamCommand::Resume => exec.resume(now_s),
        };
        match answer {
            Ok(()) => {}
            Err(HoldRefusal::NotHolding) => {
                return Err(TeamError::NotHolding {
                    mission,
                    phase: exec.phase(),
                    command,
                });
            }
            Err(HoldRefusal::FaultStands(reason)) => {
                return Err(TeamError::CannotFly {
                    mission,
                    command,
                    reason,
                });
            }
        }
        self.log.push(StationLog::TeamCommand {
            mission: mission.clone(),
            command,
        });
        Ok(mission)
    }

    /// The operator's land with no mission flying (after [`GroundStation::team_command`]
    /// answered [`TeamError::NoMission`]): the team found airborne is adopted as the recovery
    /// mission `id` ([`MissionExecutor::adopt`]) and landed, with its own tlog and track like
    /// any mission. Refused with the reason when the team is not airborne (nothing to land),
    /// a vehicle is lost or motion capture is stale, or a vehicle's parameters are not read
    /// yet; [`TeamError::NoRecovery`] with [`MissionError::Busy`] while a mission flies.
    pub fn recover(&mut self, id: String) -> Result<(), TeamError> {
        if let Some(e) = &self.executor {
            return Err(TeamError::NoRecovery(MissionError::Busy(
                e.id().to_string(),
            )));
        }
        let states = self.vehicles();
        let exec = MissionExecutor::adopt(
            id.clone(),
            self.config.clone(),
            self.now_s,
            &states,
            &self.mocap.state,
        )?;
        self.begin_mission(exec);
        self.log.push(StationLog::TeamCommand {
            mission: id,
            command: TeamCommand::Land,
        });
        Ok(())
    }

    /// The operator's emergency stop: MAV_CMD_DO_FLIGHTTERMINATION to every connected, armed
    /// vehicle, and the mission (if one flies) ends `aborted` for
    /// [`HoldReason::Terminated`], streaming and commanding nothing after it. Per vehicle, the
    /// id of its command (whose outcome arrives like any command's) or why it was not sent.
    pub fn terminate(&mut self) -> TerminationSent {
        let mission = self.executor.as_mut().map(|exec| {
            exec.terminate(self.now_s);
            exec.id().to_string()
        });
        self.repeats.iter_mut().for_each(|r| *r = None);
        let components = self.component_ids();
        let targets = team::termination_targets(&self.vehicles(), &components);
        let mut sent = Vec::new();
        let mut answer = Vec::new();
        for (i, target) in targets {
            let system_id = self.vehicles[i].config.system_id;
            let id = target.and_then(|request| {
                self.command(i, request)
                    .map_err(|_| TerminationStatus::Busy)
            });
            if id.is_ok() {
                sent.push(i);
            }
            answer.push((system_id, id));
        }
        self.log.push(StationLog::Terminated { vehicles: sent });
        TerminationSent {
            mission,
            vehicles: answer,
        }
    }

    fn control_step(&mut self) {
        let Some(exec) = &mut self.executor else {
            return;
        };
        let states: Vec<VehicleState> = self.vehicles.iter().map(|v| v.state.clone()).collect();
        // A new step supersedes the last one's copies.
        self.repeats.iter_mut().for_each(|r| *r = None);
        let repeats = self.config.network.setpoint_repeats;
        let spacing_s = 1.0 / (self.config.control.rate_hz * f64::from(repeats + 1));
        let before = exec.phase();
        let mut actions = Vec::new();
        exec.tick(self.now_s, &states, &self.mocap.state, &mut actions);
        let after = exec.phase();
        if before != after {
            self.log.push(StationLog::PhaseChanged {
                mission: exec.id().to_string(),
                from: before,
                to: after,
            });
        }
        for a in actions {
            match a {
                Action::Setpoint { vehicle, setpoint } => {
                    let v = &self.vehicles[vehicle];
                    let msg = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
                        time_boot_ms: (self.now_s * 1000.0) as u32,
                        q: setpoint.q_ned_frd,
                        body_roll_rate: setpoint.body_rates_frd_rad_s[0],
                        body_pitch_rate: setpoint.body_rates_frd_rad_s[1],
                        body_yaw_rate: setpoint.body_rates_frd_rad_s[2],
                        thrust: setpoint.thrust_normalized,
                        target_system: v.config.system_id,
                        target_component: v.config.component_id,
                        type_mask: AttitudeTargetTypemask::from_bits_truncate(setpoint.type_mask),
                        ..SET_ATTITUDE_TARGET_DATA::DEFAULT
                    });
                    self.send(vehicle, &msg);
                    self.commanded[vehicle] = CommandedSetpoint::from_mav(self.now_s, &setpoint);
                    self.setpoint_rates[vehicle].tick(self.now_s);
                    if repeats > 0 {
                        self.repeats[vehicle] = Some(SetpointRepeat {
                            message: msg,
                            next_s: self.now_s + spacing_s,
                            spacing_s,
                            left: repeats,
                        });
                    }
                }
                Action::Command { vehicle, request } => {
                    if let Ok(id) = self.command(vehicle, request) {
                        self.executor_commands.insert(id);
                    }
                }
            }
        }
        self.record_step();
        // A finished mission that no longer needs its vehicles is retired.
        if let Some(exec) = &self.executor
            && !exec.active()
        {
            let status = self.status_of(exec);
            self.log.push(StationLog::MissionEnded {
                mission: status.id.clone(),
                phase: status.phase,
                reason: status.hold_reason.clone(),
            });
            self.last_mission = Some(status);
            self.executor = None;
            self.tlog = None;
            self.repeats.iter_mut().for_each(|r| *r = None);
            self.track = None;
        }
    }

    /// What the station commands each vehicle now: the last setpoint and the setpoint rate.
    pub fn setpoints(&self) -> Vec<VehicleSetpoint> {
        self.commanded
            .iter()
            .zip(&self.setpoint_rates)
            .map(|(c, r)| VehicleSetpoint {
                commanded: *c,
                rate_hz: r.rate_hz(self.now_s),
            })
            .collect()
    }

    /// Appends this control step to the mission's track, if the executor flew one now. A write
    /// that fails is logged and ends the track (the tlog and the flight go on).
    fn record_step(&mut self) {
        let Some(exec) = self.executor.as_ref().filter(|_| self.track.is_some()) else {
            return;
        };
        let Some(step) = exec.view().step.as_ref().filter(|s| s.t_s == self.now_s) else {
            return;
        };
        let record = TrackRecord {
            step: step.clone(),
            attitudes_rad: self.vehicles.iter().map(|v| v.state.attitude_rad).collect(),
            setpoints: self.setpoints(),
        };
        let Some(track) = &mut self.track else {
            return;
        };
        if let Err(e) = track.append(&record) {
            let records = track.records();
            let mission = self
                .executor
                .as_ref()
                .map(|e| e.id().to_string())
                .unwrap_or_default();
            self.log.push(StationLog::TrackStopped {
                mission,
                records,
                error: e.to_string(),
            });
            self.track = None;
        }
    }

    /// The telemetry snapshot at the current time.
    pub fn telemetry(&self) -> Telemetry {
        let view = self.executor.as_ref().map(|e| e.view().clone());
        let payload_measured = self.mocap.state.payload().map(|s| s.pose().to_euler_pose());
        Telemetry {
            time_s: self.now_s,
            vehicles: self.vehicles(),
            robots_m: self
                .mocap
                .state
                .robots()
                .iter()
                .map(|s| s.map(|s| [s.position_m.x, s.position_m.y, s.position_m.z]))
                .collect(),
            robot_goals_m: per_vehicle(view.as_ref().and_then(|v| v.goals_m), self.vehicles.len()),
            robot_references_m: per_vehicle(
                view.as_ref().and_then(|v| v.robot_references_m),
                self.vehicles.len(),
            ),
            payload: PayloadTelemetry {
                measured: payload_measured,
                desired: view.as_ref().and_then(|v| v.desired_payload),
                tensions_n: view.as_ref().and_then(|v| v.tensions_n),
                cone_margin: view.as_ref().and_then(|v| v.cone_margin),
                equilibrium_cone_margin: view
                    .as_ref()
                    .and_then(|v| v.equilibrium)
                    .map(|e| e.margin)
                    .filter(|m| m.is_finite()),
            },
            mission: self.mission(),
            step: view.and_then(|v| v.step),
            setpoints: self.setpoints(),
            gcs: self.gcs.status(),
        }
    }

    /// What the mission executor computed at its last control step (`None` without a mission
    /// in flight).
    pub fn step_view(&self) -> Option<&StepView> {
        self.executor.as_ref().map(|e| e.view())
    }

    /// True when every vehicle's link is connected.
    pub fn all_connected(&self) -> bool {
        self.vehicles
            .iter()
            .all(|v| v.state.link == LinkState::Connected)
    }

    /// The phase of the current or last mission.
    pub fn mission_phase(&self) -> Option<MissionPhase> {
        match &self.executor {
            Some(e) => Some(e.phase()),
            None => self.last_mission.as_ref().map(|m| m.phase),
        }
    }
}

/// Whether a passed ground-station frame of `kind` is logged as the ground station's command.
fn is_logged_command(kind: GcsKind) -> bool {
    !matches!(
        kind,
        GcsKind::Read
            | GcsKind::Heartbeat
            | GcsKind::Timesync
            | GcsKind::Setpoint
            | GcsKind::ManualControl
            | GcsKind::Other
    )
}

/// One optional position per vehicle (world, m): `points` for the first three, `None` for the
/// rest (or all of them without points).
fn per_vehicle(points: Option<[Vec3; 3]>, n: usize) -> Vec<Option<[f64; 3]>> {
    (0..n)
        .map(|i| points.and_then(|g| g.get(i).map(|p| [p.x, p.y, p.z])))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gateway::commands::CommandOutcome;
    use crate::gateway::outcome::{EventKind, PreflightFailure};
    use crate::planning::{Metric, PlanOptions, Planner, Trajectory};
    use std::path::Path;

    /// A station over in-memory links nobody answers, its tlogs under `tlog_dir`.
    fn lonely_station(tlog_dir: &Path) -> GroundStation {
        let mut config = Config::default();
        config.mission.tlog_dir = tlog_dir.display().to_string();
        GroundStation::in_memory(Arc::new(config)).unwrap().0
    }

    fn plan() -> Arc<Plan> {
        let config = Config::default();
        let options = PlanOptions {
            metric: Metric::Distance,
            samples: 300,
            seed: 1,
        };
        let trajectory = Trajectory::example("rotate120").unwrap();
        Arc::new(Planner::new(&config).plan(&trajectory, &options).unwrap())
    }

    /// Polls every 10 ms of station time for `seconds`.
    fn run(station: &mut GroundStation, from_s: f64, seconds: f64) {
        let steps = (seconds / 0.01).round() as u64;
        for k in 1..=steps {
            let t = from_s + k as f64 * 0.01;
            station.poll(t, 1_765_000_000_000_000 + (t * 1e6) as u64);
        }
    }

    /// A lonely station (tlogs under `dir`) flying mission `id` for `seconds`.
    fn flying(dir: &Path, id: &str, seconds: f64) -> GroundStation {
        let mut station = lonely_station(dir);
        station.start_mission(id.into(), plan()).unwrap();
        run(&mut station, 0.0, seconds);
        station
    }

    #[test]
    fn preflight_without_vehicles_fails_naming_the_first_one() {
        let dir = tempfile::tempdir().unwrap();
        let mut station = flying(dir.path(), "m-1", 6.0);
        let m = station.mission().unwrap();
        assert_eq!(m.phase, MissionPhase::Failed);
        let failure = HoldReason::Preflight(PreflightFailure::NotConnected {
            vehicle: 0,
            link: LinkState::Waiting,
        });
        assert_eq!(m.hold_reason.as_ref(), Some(&failure));
        assert!(matches!(
            &m.events.last().unwrap().event,
            EventKind::PhaseChanged {
                from: MissionPhase::Preflight,
                to: MissionPhase::Failed,
                reason: Some(r),
            } if *r == failure
        ));
        let log = station.take_log();
        assert_eq!(
            log.first(),
            Some(&StationLog::MissionStarted {
                mission: "m-1".into()
            })
        );
        let ended = log.last().unwrap();
        assert_eq!(
            ended,
            &StationLog::MissionEnded {
                mission: "m-1".into(),
                phase: MissionPhase::Failed,
                reason: Some(failure),
            }
        );
        assert!(ended.is_warning());
        assert!(!station.mission_active());
    }

    #[test]
    fn an_abort_holds_for_the_operator() {
        let dir = tempfile::tempdir().unwrap();
        let mut station = flying(dir.path(), "m-2", 0.5);
        station.abort_mission("m-2").unwrap();
        let m = station.mission().unwrap();
        assert_eq!(m.phase, MissionPhase::Aborted);
        assert_eq!(m.hold_reason, Some(HoldReason::Aborted));
        assert!(matches!(
            station.abort_mission("m-2"),
            Err(MissionError::NotActive(_))
        ));
    }

    /// Every frame the station sends or receives goes to the tlog; a tlog on a full disk
    /// (`/dev/full`: every write fails with ENOSPC) loses them all, and says so once in the log
    /// and by the count in the mission's status and the telemetry.
    #[cfg(target_os = "linux")]
    #[test]
    fn tlog_write_failures_are_counted_and_shown() {
        let dir = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink("/dev/full", dir.path().join("full-1.tlog")).unwrap();
        let mut station = flying(dir.path(), "full-1", 2.5);
        let m = station.mission().unwrap();
        // Three heartbeats to each of three vehicles at least (t = 0, 1, 2 s).
        assert!(m.tlog_write_errors >= 9, "{}", m.tlog_write_errors);
        let telemetry = station.telemetry();
        assert_eq!(
            telemetry.mission.unwrap().tlog_write_errors,
            m.tlog_write_errors
        );
        let failures: Vec<_> = station
            .take_log()
            .into_iter()
            .filter(|e| matches!(e, StationLog::TlogWriteFailed { .. }))
            .collect();
        assert_eq!(failures.len(), 1, "{failures:?}");
        assert!(failures[0].is_warning());
        // A tlog that writes counts nothing.
        let fine = flying(dir.path(), "fine-1", 2.5);
        assert_eq!(fine.mission().unwrap().tlog_write_errors, 0);
    }

    #[test]
    fn command_outcomes_keep_the_newest_within_the_bound() {
        let dir = tempfile::tempdir().unwrap();
        let mut station = lonely_station(dir.path());
        let total = KEPT_COMMAND_OUTCOMES as u64 + 40;
        for id in 0..total {
            station.command_finished(Finished {
                id,
                request: CommandRequest::arm(1, 1),
                outcome: CommandOutcome::TimedOut { attempts: 4 },
                at_s: 0.0,
            });
        }
        let kept = station.take_command_outcomes();
        assert_eq!(kept.len(), KEPT_COMMAND_OUTCOMES);
        assert_eq!(
            kept.first().unwrap().id,
            total - KEPT_COMMAND_OUTCOMES as u64
        );
        assert_eq!(kept.last().unwrap().id, total - 1);
        assert!(station.take_command_outcomes().is_empty());
        // The bound's explanation counts 64 bytes an outcome.
        assert!(std::mem::size_of::<Finished>() <= 64);
        let log = station.take_log();
        assert_eq!(log.len(), total as usize);
        assert_eq!(
            log[0],
            StationLog::Command(VehicleCommand {
                vehicle: 0,
                command: CommandKind::Arm,
                outcome: CommandOutcome::TimedOut { attempts: 4 },
            })
        );
    }
}
