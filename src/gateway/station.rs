//! The ground station core: one MAVLink link per vehicle and one from motion capture, the
//! vehicle registry, commands with acknowledgement, heartbeats, the mission executor and the
//! mission's tlog.
//!
//! It owns its transports but no clock and no thread: [`GroundStation::poll`] is called with the
//! time (by the real-time runner over UDP, or by a lockstep test on the simulator's virtual
//! clock with in-memory transports), receives everything pending, runs what is due and sends.
//! Every frame to a vehicle is addressed to that vehicle's own link; frames on a vehicle's link
//! from any other system id are counted and ignored.

use crate::config::{Config, VehicleLinkConfig};
use crate::gateway::commands::{
    CommandId, CommandRequest, CommandTracker, Finished, HeartbeatReport, SubmitError,
};
use crate::gateway::executor::{Action, MissionExecutor};
use crate::gateway::mission::{
    MissionError, MissionPhase, MissionStatus, PayloadTelemetry, Telemetry,
};
use crate::gateway::mocap::MocapState;
use crate::gateway::registry::{LinkState, VehicleState};
use crate::link::codec::{
    Decoder, Encoder, Frame, SigningKeyFileError, link_codec, signing_options,
};
use crate::link::common::{
    AttitudeTargetTypemask, HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType, SET_ATTITUDE_TARGET_DATA,
};
use crate::link::tlog::TlogWriter;
use crate::link::transport::{MemoryTransport, Transport, TransportError, memory_pair};
use crate::planning::Plan;
use std::sync::Arc;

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
    decoder: Decoder,
    state: MocapState,
    counters: LinkCounters,
}

/// The ground station. See the module documentation.
pub struct GroundStation {
    config: Arc<Config>,
    vehicles: Vec<VehicleLink>,
    mocap: MocapLink,
    commands: CommandTracker,
    executor: Option<MissionExecutor>,
    last_mission: Option<MissionStatus>,
    tlog: Option<TlogWriter>,
    next_heartbeat_s: f64,
    next_control_s: f64,
    now_s: f64,
    unix_us: u64,
    rx_buf: Vec<u8>,
    frames: Vec<Frame>,
    errors: Vec<crate::link::codec::DecodeError>,
    log: Vec<String>,
    outcomes: Vec<Finished>,
    repeats: Vec<Option<SetpointRepeat>>,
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
            decoder: Decoder::new(),
            state: MocapState::new(&config.mocap, &config.network),
            counters: LinkCounters::default(),
        };
        Ok(GroundStation {
            commands: CommandTracker::new(net.command_timeout_s, net.command_retries),
            config,
            vehicles,
            mocap,
            executor: None,
            last_mission: None,
            tlog: None,
            next_heartbeat_s: 0.0,
            next_control_s: 0.0,
            now_s: 0.0,
            unix_us: 0,
            rx_buf: Vec::new(),
            frames: Vec::new(),
            errors: Vec::new(),
            log: Vec::new(),
            outcomes: Vec::new(),
            repeats: (0..want).map(|_| None).collect(),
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

    /// Lines logged since the last call (phase changes, lost links, command outcomes).
    pub fn take_log(&mut self) -> Vec<String> {
        std::mem::take(&mut self.log)
    }

    /// Commands that ended since the last call, with their outcomes.
    pub fn take_command_outcomes(&mut self) -> Vec<Finished> {
        std::mem::take(&mut self.outcomes)
    }

    /// The flying mission, or the last one.
    pub fn mission(&self) -> Option<MissionStatus> {
        self.executor
            .as_ref()
            .map(|e| e.status())
            .or_else(|| self.last_mission.clone())
    }

    /// True while a mission still drives the vehicles.
    pub fn mission_active(&self) -> bool {
        self.executor.is_some()
    }

    /// Starts flying `plan` as mission `id`; its tlog goes to `mission.tlog_dir/<id>.tlog`.
    pub fn start_mission(&mut self, id: String, plan: Arc<Plan>) -> Result<(), MissionError> {
        if let Some(e) = &self.executor {
            return Err(MissionError::Busy(e.id().to_string()));
        }
        let safe_id: String = id
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let mut exec = MissionExecutor::new(id.clone(), plan, self.config.clone())?;
        let path =
            std::path::Path::new(&self.config.mission.tlog_dir).join(format!("{safe_id}.tlog"));
        match TlogWriter::create(&path) {
            Ok(w) => {
                exec.set_tlog(path.display().to_string());
                self.tlog = Some(w);
            }
            Err(e) => {
                self.log.push(format!("mission {id}: no tlog: {e}"));
                self.tlog = None;
            }
        }
        self.log.push(format!("mission {id}: started"));
        self.executor = Some(exec);
        self.next_control_s = self.now_s;
        Ok(())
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
        let mut t = self.next_heartbeat_s;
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
    }

    fn receive(&mut self) {
        for i in 0..self.vehicles.len() {
            loop {
                let got = self.vehicles[i].transport.try_recv(&mut self.rx_buf);
                match got {
                    Ok(true) => self.on_vehicle_datagram(i),
                    Ok(false) => break,
                    Err(e) => {
                        self.log.push(format!("vehicle {} link: {e}", i + 1));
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
                    self.log.push(format!("motion capture link: {e}"));
                    break;
                }
            }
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
            if let Some(t) = &mut self.tlog {
                let _ = t.write_frame(self.unix_us, &self.rx_buf[f.span.clone()]);
            }
            let link = &mut self.vehicles[i];
            if f.header.system_id != u32::from(link.config.system_id) {
                link.counters.foreign += 1;
                continue;
            }
            link.counters.received += 1;
            if f.header.component_id != link.config.component_id {
                continue;
            }
            link.state.on_message(&f.header, &f.message, self.now_s);
            let (sys, comp) = (link.config.system_id, f.header.component_id);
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
            if let Some(t) = &mut self.tlog {
                let _ = t.write_frame(self.unix_us, &self.rx_buf[f.span.clone()]);
            }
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
        if let Some(t) = &mut self.tlog {
            let _ = t.write_frame(self.unix_us, &bytes);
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
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        for i in 0..self.vehicles.len() {
            self.send(i, &hb);
        }
    }

    fn check_links(&mut self) {
        let timeout = self.config.network.heartbeat_timeout_s;
        for i in 0..self.vehicles.len() {
            if self.vehicles[i].state.check_link(self.now_s, timeout) {
                self.log.push(format!(
                    "vehicle {} lost: nothing heard for {timeout} s",
                    i + 1
                ));
                let sys = self.vehicles[i].config.system_id;
                for done in self.commands.abandon(sys, self.now_s) {
                    self.command_finished(done);
                }
            }
        }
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
        self.log.push(format!(
            "vehicle {}: {:?} -> {:?}",
            i + 1,
            done.request.command,
            done.outcome
        ));
        if let Some(e) = &mut self.executor {
            e.on_command(i, &done.request, &done.outcome, self.now_s);
        }
        // Kept for the caller; bounded so an unread log cannot grow forever.
        if self.outcomes.len() >= 1024 {
            self.outcomes.remove(0);
        }
        self.outcomes.push(done);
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
                self.log.push(format!("vehicle {}: {e}", i + 1));
                Err(e)
            }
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
            self.log
                .push(format!("mission {}: {before:?} -> {after:?}", exec.id()));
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
                    let _ = self.command(vehicle, request);
                }
            }
        }
        // A finished mission that no longer needs its vehicles is retired.
        if let Some(exec) = &self.executor
            && !exec.active()
        {
            let status = exec.status();
            self.log.push(format!(
                "mission {}: ended {:?}{}",
                status.id,
                status.phase,
                status
                    .failsafe_reason
                    .as_ref()
                    .map(|r| format!(" ({r})"))
                    .unwrap_or_default()
            ));
            self.last_mission = Some(status);
            self.executor = None;
            self.tlog = None;
            self.repeats.iter_mut().for_each(|r| *r = None);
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
            robot_goals_m: match view.as_ref().and_then(|v| v.goals_m) {
                Some(g) => g.iter().map(|p| Some([p.x, p.y, p.z])).collect(),
                None => vec![None; self.vehicles.len()],
            },
            payload: PayloadTelemetry {
                measured: payload_measured,
                desired: view.as_ref().and_then(|v| v.desired_payload),
                tensions_n: view.as_ref().and_then(|v| v.tensions_n),
                cone_margin: view.as_ref().and_then(|v| v.cone_margin),
            },
            mission: self.mission(),
        }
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
