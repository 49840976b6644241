//! Stock ground stations beside the station (`[gcs]`, issue 29): QGroundControl or MAVProxy
//! hear every vehicle, and what they send reaches the vehicle it addresses only through the
//! station's gate.
//!
//! Sans-IO: [`GcsForward`] holds, per attached ground station, a decoder, a bounded queue of
//! frames towards it, a token bucket and its counters ([`GcsStatus`]); the station owns the
//! sockets and passes the time in. Towards a ground station, every frame of every vehicle is
//! queued unchanged (the raw bytes, so a signed frame keeps its signature); the station's own
//! frames never are. From a ground station, each frame is rate-limited, decoded,
//! [classified](classify) into a [`GcsKind`], [routed](route) by its target system as
//! mavlink-router routes (`Routing` in mavlink-router's `src/mavlink-router/endpoint.cpp`:
//! target system 0 or none is a broadcast, to every vehicle; a known system gets it; nothing
//! is echoed to its sender) and [gated](gate): reads pass; disarm, land, hold and flight
//! termination go through the operator API's interlock ([`operator::check`]); the rest passes
//! only while no mission flies, and `gcs.mode = "observe"` refuses everything but reads. A
//! refused COMMAND_LONG/COMMAND_INT is answered with COMMAND_ACK `MAV_RESULT_DENIED`, and every
//! refusal with a STATUSTEXT naming the reason (at most one a second per kind for those without
//! an acknowledgement), both sent in the name of the vehicle addressed, which is whom
//! QGroundControl expects them from.

use crate::config::{GcsConfig, GcsMode};
use crate::gateway::operator::{self, OperatorCommand, OperatorError};
use crate::gateway::registry::VehicleState;
use crate::link::codec::{DecodeError, Decoder, Frame};
use crate::link::common::{
    COMMAND_ACK_DATA, MavCmd, MavMessage, MavResult, MavSeverity, STATUSTEXT_DATA,
};
use crate::link::px4::Px4Mode;
use mavlink::Message;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::fmt;
use std::net::SocketAddr;
use std::ops::Range;

/// What a ground station's frame asks for: the gate decides by this.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GcsKind {
    /// A read: parameter reads and lists, REQUEST_MESSAGE / SET_MESSAGE_INTERVAL and the other
    /// telemetry requests, mission and log downloads, PING.
    Read,
    /// HEARTBEAT.
    Heartbeat,
    /// TIMESYNC.
    Timesync,
    /// MAV_CMD_COMPONENT_ARM_DISARM with param1 = 0.
    Disarm,
    /// MAV_CMD_NAV_LAND, or a mode change to AUTO.LAND.
    Land,
    /// A mode change to HOLD (AUTO.LOITER).
    Hold,
    /// MAV_CMD_DO_FLIGHTTERMINATION with param1 = 1.
    Terminate,
    /// MAV_CMD_COMPONENT_ARM_DISARM with param1 = 1.
    Arm,
    /// Any other mode change (MAV_CMD_DO_SET_MODE, SET_MODE).
    ModeChange,
    /// PARAM_SET, PARAM_EXT_SET, PARAM_MAP_RC.
    ParamWrite,
    /// A mission, fence or rally upload, clear or jump; SET_HOME_POSITION,
    /// SET_GPS_GLOBAL_ORIGIN.
    MissionWrite,
    /// SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET, SET_ACTUATOR_CONTROL_TARGET.
    Setpoint,
    /// MANUAL_CONTROL, RC_CHANNELS_OVERRIDE.
    ManualControl,
    /// Any other COMMAND_LONG / COMMAND_INT (takeoff, return, reboot, calibration...).
    OtherCommand,
    /// Any other message.
    Other,
}

/// Every kind, in the order [`GcsStatus::kinds`] lists them.
pub const GCS_KINDS: [GcsKind; 15] = [
    GcsKind::Read,
    GcsKind::Heartbeat,
    GcsKind::Timesync,
    GcsKind::Disarm,
    GcsKind::Land,
    GcsKind::Hold,
    GcsKind::Terminate,
    GcsKind::Arm,
    GcsKind::ModeChange,
    GcsKind::ParamWrite,
    GcsKind::MissionWrite,
    GcsKind::Setpoint,
    GcsKind::ManualControl,
    GcsKind::OtherCommand,
    GcsKind::Other,
];

impl GcsKind {
    fn index(self) -> usize {
        GCS_KINDS.iter().position(|k| *k == self).unwrap_or(0)
    }

    /// Passes even an observing ground station.
    pub fn is_read(self) -> bool {
        matches!(self, GcsKind::Read | GcsKind::Heartbeat | GcsKind::Timesync)
    }

    /// The operator command of the same effect, for the interlock (`Terminate` has none: it
    /// is judged by [`operator::airborne`] alone).
    fn operator_command(self) -> Option<OperatorCommand> {
        match self {
            GcsKind::Disarm => Some(OperatorCommand::Disarm),
            GcsKind::Land => Some(OperatorCommand::Land),
            GcsKind::Hold => Some(OperatorCommand::Hold),
            _ => None,
        }
    }
}

impl fmt::Display for GcsKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            GcsKind::Read => "read",
            GcsKind::Heartbeat => "heartbeat",
            GcsKind::Timesync => "timesync",
            GcsKind::Disarm => "disarm",
            GcsKind::Land => "land",
            GcsKind::Hold => "hold",
            GcsKind::Terminate => "terminate",
            GcsKind::Arm => "arm",
            GcsKind::ModeChange => "mode change",
            GcsKind::ParamWrite => "param write",
            GcsKind::MissionWrite => "mission write",
            GcsKind::Setpoint => "setpoint",
            GcsKind::ManualControl => "manual control",
            GcsKind::OtherCommand => "command",
            GcsKind::Other => "message",
        })
    }
}

/// The kind of a COMMAND_LONG / COMMAND_INT (`p` its first three params). Deprecated
/// commands are classified too: stock ground stations still send them.
#[allow(deprecated)]
fn classify_command(command: MavCmd, p: [f32; 3]) -> GcsKind {
    use MavCmd::*;
    match command {
        MAV_CMD_REQUEST_MESSAGE
        | MAV_CMD_SET_MESSAGE_INTERVAL
        | MAV_CMD_GET_MESSAGE_INTERVAL
        | MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        | MAV_CMD_REQUEST_PROTOCOL_VERSION
        | MAV_CMD_REQUEST_CAMERA_INFORMATION
        | MAV_CMD_REQUEST_FLIGHT_INFORMATION
        | MAV_CMD_GET_HOME_POSITION => GcsKind::Read,
        MAV_CMD_COMPONENT_ARM_DISARM if p[0] < 0.5 => GcsKind::Disarm,
        MAV_CMD_COMPONENT_ARM_DISARM => GcsKind::Arm,
        MAV_CMD_NAV_LAND => GcsKind::Land,
        MAV_CMD_DO_FLIGHTTERMINATION if p[0] >= 0.5 => GcsKind::Terminate,
        MAV_CMD_DO_SET_MODE => match Px4Mode::from_set_mode_params(p[0], p[1], p[2]) {
            Some(mode) => classify_mode(mode),
            None => GcsKind::ModeChange,
        },
        _ => GcsKind::OtherCommand,
    }
}

fn classify_mode(mode: Px4Mode) -> GcsKind {
    match mode {
        Px4Mode::Hold => GcsKind::Hold,
        Px4Mode::Land => GcsKind::Land,
        _ => GcsKind::ModeChange,
    }
}

/// What `message` from a ground station asks for. Deprecated messages (SET_MODE,
/// MISSION_ITEM, REQUEST_DATA_STREAM...) are classified too: stock ground stations still send
/// them.
#[allow(deprecated)]
pub fn classify(message: &MavMessage) -> GcsKind {
    use MavMessage::*;
    match message {
        HEARTBEAT(_) => GcsKind::Heartbeat,
        TIMESYNC(_) => GcsKind::Timesync,
        PARAM_REQUEST_READ(_)
        | PARAM_REQUEST_LIST(_)
        | PARAM_EXT_REQUEST_READ(_)
        | PARAM_EXT_REQUEST_LIST(_)
        | MISSION_REQUEST_LIST(_)
        | MISSION_REQUEST(_)
        | MISSION_REQUEST_INT(_)
        | MISSION_REQUEST_PARTIAL_LIST(_)
        | MISSION_ACK(_)
        | LOG_REQUEST_LIST(_)
        | LOG_REQUEST_DATA(_)
        | LOG_REQUEST_END(_)
        | REQUEST_DATA_STREAM(_)
        | PING(_) => GcsKind::Read,
        COMMAND_LONG(c) => classify_command(c.command, [c.param1, c.param2, c.param3]),
        COMMAND_INT(c) => classify_command(c.command, [c.param1, c.param2, c.param3]),
        SET_MODE(m) => classify_mode(Px4Mode::from_custom_mode(m.custom_mode)),
        PARAM_SET(_) | PARAM_EXT_SET(_) | PARAM_MAP_RC(_) => GcsKind::ParamWrite,
        MISSION_COUNT(_)
        | MISSION_ITEM(_)
        | MISSION_ITEM_INT(_)
        | MISSION_CLEAR_ALL(_)
        | MISSION_SET_CURRENT(_)
        | MISSION_WRITE_PARTIAL_LIST(_)
        | SET_HOME_POSITION(_)
        | SET_GPS_GLOBAL_ORIGIN(_) => GcsKind::MissionWrite,
        SET_POSITION_TARGET_LOCAL_NED(_)
        | SET_POSITION_TARGET_GLOBAL_INT(_)
        | SET_ATTITUDE_TARGET(_)
        | SET_ACTUATOR_CONTROL_TARGET(_) => GcsKind::Setpoint,
        MANUAL_CONTROL(_) | RC_CHANNELS_OVERRIDE(_) => GcsKind::ManualControl,
        _ => GcsKind::Other,
    }
}

/// Where a ground station's frame goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// No target, or target system 0: every vehicle.
    Broadcast,
    /// The vehicle of this team index.
    Vehicle(usize),
    /// A target system no vehicle has (the station's own, motion capture's, another GCS's).
    Unknown(u8),
}

/// Routes `message` by its target system among the vehicles' `system_ids` (team order). The
/// component is not checked: a vehicle's link carries all of its components.
pub fn route(message: &MavMessage, system_ids: &[u8]) -> Route {
    match message.target_system_id() {
        None | Some(0) => Route::Broadcast,
        Some(sys) => match system_ids.iter().position(|s| *s == sys) {
            Some(i) => Route::Vehicle(i),
            None => Route::Unknown(sys),
        },
    }
}

/// Why the gate refused a frame.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "refusal", rename_all = "snake_case")]
pub enum Refusal {
    /// `gcs.mode = "observe"`: only reads pass.
    Observe,
    /// A mission flies: no mode change, arming, write, setpoint or manual control.
    MissionFlying,
    /// The operator API's interlock (or a vehicle not connected) refused it.
    Interlock {
        /// The interlock's reason.
        reason: String,
    },
}

impl Refusal {
    /// The reason in at most 50 characters minus the kind, for a STATUSTEXT.
    fn short(&self) -> String {
        match self {
            Refusal::Observe => "this GCS only observes".into(),
            Refusal::MissionFlying => "a mission is flying".into(),
            Refusal::Interlock { reason } => reason.clone(),
        }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::Observe => write!(f, "gcs.mode is observe: only reads pass"),
            Refusal::MissionFlying => write!(f, "a mission is flying"),
            Refusal::Interlock { reason } => f.write_str(reason),
        }
    }
}

/// What the gate knows of the team.
#[derive(Debug, Clone, Copy)]
pub struct GateContext<'a> {
    /// Every vehicle's state, team order.
    pub vehicles: &'a [VehicleState],
    /// Each vehicle's autopilot component id, team order.
    pub component_ids: &'a [u8],
    /// A mission holds the team.
    pub mission_active: bool,
}

/// The short reason of an interlock refusal (fits a STATUSTEXT).
fn interlock_reason(e: &OperatorError) -> String {
    match e {
        OperatorError::Interlock { why, .. } => why.to_string(),
        OperatorError::NotConnected { link, .. } => format!("vehicle link {link}"),
        other => other.to_string(),
    }
}

/// Judges a frame of `kind` for the vehicles `targets` (team indices): `Ok` to pass, else
/// why not. Disarm, land and hold are judged by [`operator::check`] without force, exactly as
/// the operator API's are; termination by [`operator::airborne`].
pub fn gate(
    mode: GcsMode,
    kind: GcsKind,
    targets: &[usize],
    ctx: &GateContext<'_>,
) -> Result<(), Refusal> {
    if kind.is_read() {
        return Ok(());
    }
    if mode == GcsMode::Observe {
        return Err(Refusal::Observe);
    }
    if let Some(command) = kind.operator_command() {
        for &i in targets {
            let Some(v) = ctx.vehicles.get(i) else {
                continue;
            };
            operator::check(
                ctx.vehicles,
                ctx.component_ids,
                ctx.mission_active,
                v.system_id,
                command,
                false,
            )
            .map_err(|e| Refusal::Interlock {
                reason: interlock_reason(&e),
            })?;
        }
        return Ok(());
    }
    if kind == GcsKind::Terminate {
        return match operator::airborne(ctx.vehicles, ctx.mission_active) {
            Some(why) => Err(Refusal::Interlock {
                reason: why.to_string(),
            }),
            None => Ok(()),
        };
    }
    if ctx.mission_active {
        return Err(Refusal::MissionFlying);
    }
    Ok(())
}

/// How one frame from a ground station ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Passed: send the frame's bytes to these vehicles (team indices).
    Forward {
        /// The vehicles.
        vehicles: Vec<usize>,
    },
    /// Refused: send `replies` to the ground station in the name of the vehicle
    /// (`from_system`, `from_component`).
    Refused {
        /// Why.
        refusal: Refusal,
        /// The vehicle addressed (team index; the first one for a broadcast).
        vehicle: Option<usize>,
        /// The identity the replies are sent as.
        from: (u8, u8),
        /// COMMAND_ACK DENIED (commands only), then a STATUSTEXT (unless one for this kind
        /// went out less than a second ago).
        replies: Vec<MavMessage>,
    },
    /// Addressed to a system no vehicle has: dropped.
    UnknownTarget(u8),
}

/// One frame received from a ground station and what became of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Judged {
    /// Where the frame's bytes are in the datagram.
    pub span: Range<usize>,
    /// The frame's sender (system, component).
    pub sender: (u8, u8),
    /// What it asked.
    pub kind: GcsKind,
    /// What became of it.
    pub decision: Decision,
}

/// Taken and refused frames of one kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct KindCount {
    /// The kind.
    pub kind: GcsKind,
    /// Passed to a vehicle.
    pub taken: u64,
    /// Refused by the gate.
    pub refused: u64,
}

/// One attached ground station, as the API shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GcsStatus {
    /// Its UDP address (`gcs.forward[i]`).
    pub address: String,
    /// Vehicle frames sent to it.
    pub frames_forwarded: u64,
    /// Vehicle frames dropped because its queue was full (`gcs.queue_frames`).
    pub queue_dropped: u64,
    /// Sends to it that failed at the socket.
    pub send_errors: u64,
    /// Valid frames received from it.
    pub frames_received: u64,
    /// Candidates from it the decoder rejected (bad CRC, truncated, unknown message).
    pub frames_rejected: u64,
    /// Frames from it beyond `gcs.rate_limit_hz`, dropped.
    pub rate_limited: u64,
    /// Frames from it addressed to no vehicle, dropped.
    pub unknown_target: u64,
    /// Per kind with any traffic: taken and refused.
    pub kinds: Vec<KindCount>,
}

/// A token bucket of `rate_hz` tokens a second holding at most one second's worth.
#[derive(Debug, Clone)]
struct TokenBucket {
    rate_hz: f64,
    tokens: f64,
    last_s: Option<f64>,
}

impl TokenBucket {
    fn new(rate_hz: f64) -> TokenBucket {
        TokenBucket {
            rate_hz,
            tokens: rate_hz.max(1.0),
            last_s: None,
        }
    }

    /// Takes one token at `now_s`; false when none is left.
    fn take(&mut self, now_s: f64) -> bool {
        let capacity = self.rate_hz.max(1.0);
        if let Some(last) = self.last_s {
            let dt_s = (now_s - last).max(0.0);
            self.tokens = (self.tokens + dt_s * self.rate_hz).min(capacity);
        }
        self.last_s = Some(now_s);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// Least time between two STATUSTEXTs for refused frames of one kind without an
/// acknowledgement (s): a refused 50 Hz setpoint stream gets one a second.
const NOTICE_PERIOD_S: f64 = 1.0;

struct Peer {
    address: SocketAddr,
    decoder: Decoder,
    queue: VecDeque<Vec<u8>>,
    bucket: TokenBucket,
    /// Per kind ([`GCS_KINDS`] order): taken, refused.
    counts: [(u64, u64); GCS_KINDS.len()],
    last_notice_s: [Option<f64>; GCS_KINDS.len()],
    status: GcsStatus,
}

/// The attached ground stations. See the module documentation.
pub struct GcsForward {
    mode: GcsMode,
    queue_frames: usize,
    peers: Vec<Peer>,
    frames: Vec<Frame>,
    errors: Vec<DecodeError>,
}

impl fmt::Debug for GcsForward {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GcsForward")
            .field("peers", &self.peers.len())
            .finish_non_exhaustive()
    }
}

impl GcsForward {
    /// One peer per `config.forward` address.
    pub fn new(config: &GcsConfig) -> GcsForward {
        let peers = config
            .forward
            .iter()
            .map(|&address| Peer {
                address,
                decoder: Decoder::new(),
                queue: VecDeque::new(),
                bucket: TokenBucket::new(config.rate_limit_hz),
                counts: [(0, 0); GCS_KINDS.len()],
                last_notice_s: [None; GCS_KINDS.len()],
                status: GcsStatus {
                    address: address.to_string(),
                    frames_forwarded: 0,
                    queue_dropped: 0,
                    send_errors: 0,
                    frames_received: 0,
                    frames_rejected: 0,
                    rate_limited: 0,
                    unknown_target: 0,
                    kinds: Vec::new(),
                },
            })
            .collect();
        GcsForward {
            mode: config.mode,
            queue_frames: config.queue_frames,
            peers,
            frames: Vec::new(),
            errors: Vec::new(),
        }
    }

    /// The number of attached ground stations.
    pub fn len(&self) -> usize {
        self.peers.len()
    }

    /// True without any attached ground station.
    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }

    /// The address of ground station `g`.
    pub fn address(&self, g: usize) -> Option<SocketAddr> {
        self.peers.get(g).map(|p| p.address)
    }

    /// Queues one vehicle frame (its raw bytes) towards every ground station; a full queue
    /// drops it, counted.
    pub fn queue_vehicle_frame(&mut self, bytes: &[u8]) {
        let bound = self.queue_frames;
        for p in &mut self.peers {
            if p.queue.len() >= bound {
                p.status.queue_dropped += 1;
            } else {
                p.queue.push_back(bytes.to_vec());
            }
        }
    }

    /// The next frame queued towards ground station `g`.
    pub fn pop_queued(&mut self, g: usize) -> Option<Vec<u8>> {
        self.peers.get_mut(g)?.queue.pop_front()
    }

    /// Counts one send to ground station `g` (`ok`: it went out).
    pub fn count_send(&mut self, g: usize, ok: bool) {
        if let Some(p) = self.peers.get_mut(g) {
            if ok {
                p.status.frames_forwarded += 1;
            } else {
                p.status.send_errors += 1;
            }
        }
    }

    /// Every ground station's status.
    pub fn status(&self) -> Vec<GcsStatus> {
        self.peers
            .iter()
            .map(|p| GcsStatus {
                kinds: p
                    .counts
                    .iter()
                    .zip(GCS_KINDS)
                    .filter(|((taken, refused), _)| taken + refused > 0)
                    .map(|(&(taken, refused), kind)| KindCount {
                        kind,
                        taken,
                        refused,
                    })
                    .collect(),
                ..p.status.clone()
            })
            .collect()
    }

    /// Decodes one datagram from ground station `g` at `now_s` (s) and judges each frame,
    /// appending to `out`. Frames beyond the rate limit and rejected candidates are counted
    /// and left out.
    pub fn on_datagram(
        &mut self,
        g: usize,
        datagram: &[u8],
        now_s: f64,
        ctx: &GateContext<'_>,
        out: &mut Vec<Judged>,
    ) {
        let Some(peer) = self.peers.get_mut(g) else {
            return;
        };
        self.frames.clear();
        self.errors.clear();
        peer.decoder
            .decode_into(datagram, &mut self.frames, &mut self.errors);
        peer.status.frames_rejected += self.errors.len() as u64;
        let system_ids: Vec<u8> = ctx.vehicles.iter().map(|v| v.system_id).collect();
        for f in &self.frames {
            if !peer.bucket.take(now_s) {
                peer.status.rate_limited += 1;
                continue;
            }
            peer.status.frames_received += 1;
            let kind = classify(&f.message);
            let decision = judge(self.mode, peer, kind, &f.message, &system_ids, ctx, now_s);
            out.push(Judged {
                span: f.span.clone(),
                sender: (f.header.system_id as u8, f.header.component_id),
                kind,
                decision,
            });
        }
    }
}

/// Routes and gates one frame of `kind`, counting it on `peer`.
fn judge(
    mode: GcsMode,
    peer: &mut Peer,
    kind: GcsKind,
    message: &MavMessage,
    system_ids: &[u8],
    ctx: &GateContext<'_>,
    now_s: f64,
) -> Decision {
    let targets: Vec<usize> = match route(message, system_ids) {
        Route::Unknown(sys) => {
            peer.status.unknown_target += 1;
            return Decision::UnknownTarget(sys);
        }
        Route::Broadcast => (0..system_ids.len()).collect(),
        Route::Vehicle(i) => vec![i],
    };
    let count = &mut peer.counts[kind.index()];
    let refusal = match gate(mode, kind, &targets, ctx) {
        Ok(()) => {
            count.0 += 1;
            return Decision::Forward { vehicles: targets };
        }
        Err(r) => r,
    };
    count.1 += 1;
    let vehicle = targets.first().copied();
    let from = vehicle
        .map(|i| {
            (
                system_ids[i],
                ctx.component_ids.get(i).copied().unwrap_or(1),
            )
        })
        .unwrap_or((0, 0));
    let mut replies = Vec::new();
    let ack = denied_ack(message);
    let has_ack = ack.is_some();
    replies.extend(ack);
    let last = &mut peer.last_notice_s[kind.index()];
    if has_ack || last.is_none_or(|t| now_s - t >= NOTICE_PERIOD_S) {
        *last = Some(now_s);
        replies.push(notice(kind, &refusal));
    }
    Decision::Refused {
        refusal,
        vehicle,
        from,
        replies,
    }
}

/// COMMAND_ACK `MAV_RESULT_DENIED` for a refused COMMAND_LONG / COMMAND_INT, addressed to its
/// sender's target fields (`None` for messages without an acknowledgement).
fn denied_ack(message: &MavMessage) -> Option<MavMessage> {
    let command = match message {
        MavMessage::COMMAND_LONG(c) => c.command,
        MavMessage::COMMAND_INT(c) => c.command,
        _ => return None,
    };
    Some(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result: MavResult::MAV_RESULT_DENIED,
        ..COMMAND_ACK_DATA::DEFAULT
    }))
}

/// The STATUSTEXT naming why a frame of `kind` was refused (at most 50 characters).
pub fn notice_text(kind: GcsKind, refusal: &Refusal) -> String {
    let mut text = format!("skyhook: {kind} refused: {}", refusal.short());
    if text.len() > 50 {
        let mut cut = 50;
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        text.truncate(cut);
    }
    text
}

fn notice(kind: GcsKind, refusal: &Refusal) -> MavMessage {
    let mut text = [0u8; 50];
    let s = notice_text(kind, refusal);
    text[..s.len()].copy_from_slice(s.as_bytes());
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_WARNING,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// Addresses `reply` (a COMMAND_ACK) to the ground station that sent the refused frame.
pub fn address_reply(reply: &mut MavMessage, sender: (u8, u8)) {
    if let MavMessage::COMMAND_ACK(ack) = reply {
        ack.target_system = sender.0;
        ack.target_component = sender.1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::gateway::registry::{LandedState, LinkState};
    use crate::link::codec::Encoder;
    use crate::link::common::{
        COMMAND_LONG_DATA, HEARTBEAT_DATA, MANUAL_CONTROL_DATA, PARAM_REQUEST_READ_DATA,
        PARAM_SET_DATA,
    };

    fn team(landed: LandedState, armed: bool) -> Vec<VehicleState> {
        (0..3)
            .map(|i| {
                let mut v = VehicleState::new(i, i as u8 + 1);
                v.link = LinkState::Connected;
                v.armed = armed;
                v.landed_state = Some(landed);
                v
            })
            .collect()
    }

    fn command(cmd: MavCmd, target: u8, p: [f32; 3]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: cmd,
            target_system: target,
            target_component: 1,
            param1: p[0],
            param2: p[1],
            param3: p[2],
            ..COMMAND_LONG_DATA::DEFAULT
        })
    }

    fn set_mode(mode: Px4Mode, target: u8) -> MavMessage {
        let [a, b, c] = mode.set_mode_params();
        command(MavCmd::MAV_CMD_DO_SET_MODE, target, [a, b, c])
    }

    #[test]
    #[allow(deprecated)]
    fn frames_are_classified_by_what_they_ask() {
        use MavCmd::*;
        let cases = [
            (
                command(MAV_CMD_COMPONENT_ARM_DISARM, 1, [0.0; 3]),
                GcsKind::Disarm,
            ),
            (
                command(MAV_CMD_COMPONENT_ARM_DISARM, 1, [1.0, 0.0, 0.0]),
                GcsKind::Arm,
            ),
            (command(MAV_CMD_NAV_LAND, 1, [0.0; 3]), GcsKind::Land),
            (
                command(MAV_CMD_DO_FLIGHTTERMINATION, 1, [1.0, 0.0, 0.0]),
                GcsKind::Terminate,
            ),
            (
                command(MAV_CMD_DO_FLIGHTTERMINATION, 1, [0.0; 3]),
                GcsKind::OtherCommand,
            ),
            (
                command(MAV_CMD_REQUEST_MESSAGE, 1, [33.0, 0.0, 0.0]),
                GcsKind::Read,
            ),
            (
                command(MAV_CMD_SET_MESSAGE_INTERVAL, 1, [33.0, 1e5, 0.0]),
                GcsKind::Read,
            ),
            (
                command(MAV_CMD_NAV_TAKEOFF, 1, [0.0; 3]),
                GcsKind::OtherCommand,
            ),
            (set_mode(Px4Mode::Hold, 1), GcsKind::Hold),
            (set_mode(Px4Mode::Land, 1), GcsKind::Land),
            (set_mode(Px4Mode::Position, 1), GcsKind::ModeChange),
            (
                MavMessage::SET_MODE(crate::link::common::SET_MODE_DATA {
                    custom_mode: Px4Mode::Land.custom_mode(),
                    target_system: 1,
                    ..crate::link::common::SET_MODE_DATA::DEFAULT
                }),
                GcsKind::Land,
            ),
            (
                MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA::DEFAULT),
                GcsKind::Read,
            ),
            (
                MavMessage::PARAM_SET(PARAM_SET_DATA::DEFAULT),
                GcsKind::ParamWrite,
            ),
            (
                MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA::DEFAULT),
                GcsKind::ManualControl,
            ),
            (
                MavMessage::HEARTBEAT(HEARTBEAT_DATA::DEFAULT),
                GcsKind::Heartbeat,
            ),
        ];
        for (m, want) in cases {
            assert_eq!(classify(&m), want, "{m:?}");
        }
    }

    #[test]
    fn frames_are_routed_by_target_system_as_mavlink_router_does() {
        let ids = [1, 2, 3];
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::DEFAULT);
        assert_eq!(route(&hb, &ids), Route::Broadcast);
        assert_eq!(
            route(&command(MavCmd::MAV_CMD_NAV_LAND, 0, [0.0; 3]), &ids),
            Route::Broadcast
        );
        assert_eq!(
            route(&command(MavCmd::MAV_CMD_NAV_LAND, 2, [0.0; 3]), &ids),
            Route::Vehicle(1)
        );
        assert_eq!(
            route(&command(MavCmd::MAV_CMD_NAV_LAND, 246, [0.0; 3]), &ids),
            Route::Unknown(246)
        );
    }

    #[test]
    fn the_gate_passes_reads_and_judges_the_rest() {
        let ground = team(LandedState::OnGround, false);
        let air = team(LandedState::InAir, true);
        let comps = [1, 1, 1];
        let ctx = |v: &'static str, mission| match v {
            "ground" => GateContext {
                vehicles: &ground,
                component_ids: &comps,
                mission_active: mission,
            },
            _ => GateContext {
                vehicles: &air,
                component_ids: &comps,
                mission_active: mission,
            },
        };
        let gate_mode = GcsMode::Gate;
        // Reads pass everywhere, even observing.
        for k in [GcsKind::Read, GcsKind::Heartbeat, GcsKind::Timesync] {
            assert_eq!(gate(GcsMode::Observe, k, &[0], &ctx("air", true)), Ok(()));
        }
        // Observe refuses the rest, on the ground too.
        assert_eq!(
            gate(
                GcsMode::Observe,
                GcsKind::ParamWrite,
                &[0],
                &ctx("ground", false)
            ),
            Err(Refusal::Observe)
        );
        // The interlock: disarm, land, hold, terminate of an airborne team.
        for k in [
            GcsKind::Disarm,
            GcsKind::Land,
            GcsKind::Hold,
            GcsKind::Terminate,
        ] {
            assert!(
                matches!(
                    gate(gate_mode, k, &[0], &ctx("air", false)),
                    Err(Refusal::Interlock { .. })
                ),
                "{k}"
            );
            assert!(
                matches!(
                    gate(gate_mode, k, &[1], &ctx("ground", true)),
                    Err(Refusal::Interlock { .. })
                ),
                "{k}"
            );
            assert_eq!(
                gate(gate_mode, k, &[1], &ctx("ground", false)),
                Ok(()),
                "{k}"
            );
        }
        // Writes: refused while a mission flies, passed without one.
        for k in [
            GcsKind::Arm,
            GcsKind::ModeChange,
            GcsKind::ParamWrite,
            GcsKind::Setpoint,
            GcsKind::ManualControl,
            GcsKind::OtherCommand,
            GcsKind::Other,
        ] {
            assert_eq!(
                gate(gate_mode, k, &[0], &ctx("ground", true)),
                Err(Refusal::MissionFlying),
                "{k}"
            );
            assert_eq!(
                gate(gate_mode, k, &[0], &ctx("ground", false)),
                Ok(()),
                "{k}"
            );
        }
    }

    fn forward(config: &GcsConfig) -> GcsForward {
        GcsForward::new(config)
    }

    fn one_gcs() -> GcsConfig {
        GcsConfig {
            forward: vec!["127.0.0.1:14550".parse().unwrap()],
            ..GcsConfig::default()
        }
    }

    #[test]
    fn a_refused_disarm_is_answered_denied_in_the_vehicles_name_and_counted() {
        let mut fwd = forward(&one_gcs());
        let air = team(LandedState::InAir, true);
        let ctx = GateContext {
            vehicles: &air,
            component_ids: &[1, 1, 1],
            mission_active: true,
        };
        let mut qgc = Encoder::new(255, 190);
        let mut bytes = qgc.encode(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 2, [0.0; 3]));
        bytes.extend(qgc.encode(&command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            2,
            [1.0, 0.0, 0.0],
        )));
        bytes.extend(qgc.encode(&command(MavCmd::MAV_CMD_NAV_LAND, 77, [0.0; 3])));
        bytes.extend(b"garbage");
        let mut out = Vec::new();
        fwd.on_datagram(0, &bytes, 0.0, &ctx, &mut out);
        assert_eq!(out.len(), 3);
        assert_eq!(out[0].kind, GcsKind::Disarm);
        assert_eq!(out[0].sender, (255, 190));
        let Decision::Refused {
            refusal,
            vehicle,
            from,
            replies,
        } = &out[0].decision
        else {
            panic!("{:?}", out[0]);
        };
        assert_eq!(*vehicle, Some(1));
        assert_eq!(*from, (2, 1));
        assert_eq!(
            refusal,
            &Refusal::Interlock {
                reason: "a mission holds the team".into()
            }
        );
        let MavMessage::COMMAND_ACK(ack) = &replies[0] else {
            panic!()
        };
        assert_eq!(ack.result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(ack.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        let MavMessage::STATUSTEXT(t) = &replies[1] else {
            panic!()
        };
        let text = String::from_utf8_lossy(&t.text.to_vec())
            .trim_end_matches('\0')
            .to_string();
        assert_eq!(text, "skyhook: disarm refused: a mission holds the team");
        assert_eq!(out[1].decision, Decision::Forward { vehicles: vec![1] });
        assert_eq!(out[2].decision, Decision::UnknownTarget(77));
        let s = &fwd.status()[0];
        assert_eq!(
            (s.frames_received, s.unknown_target, s.frames_rejected),
            (3, 1, 1)
        );
        assert_eq!(
            s.kinds,
            vec![
                KindCount {
                    kind: (GcsKind::Read),
                    taken: 1,
                    refused: 0
                },
                KindCount {
                    kind: (GcsKind::Disarm),
                    taken: 0,
                    refused: 1
                },
            ]
        );
    }

    #[test]
    fn refused_streams_get_one_notice_a_second_and_floods_are_limited() {
        let config = GcsConfig {
            rate_limit_hz: 10.0,
            ..one_gcs()
        };
        let mut fwd = forward(&config);
        let ground = team(LandedState::OnGround, false);
        let ctx = GateContext {
            vehicles: &ground,
            component_ids: &[1, 1, 1],
            mission_active: true,
        };
        let mut qgc = Encoder::new(255, 190);
        let mc = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            target: 1,
            ..MANUAL_CONTROL_DATA::DEFAULT
        });
        let mut out = Vec::new();
        // 30 frames in one instant: the bucket holds 10.
        for _ in 0..30 {
            fwd.on_datagram(0, &qgc.encode(&mc), 0.0, &ctx, &mut out);
        }
        assert_eq!(out.len(), 10);
        let notices = out
            .iter()
            .filter(
                |j| matches!(&j.decision, Decision::Refused { replies, .. } if !replies.is_empty()),
            )
            .count();
        assert_eq!(notices, 1);
        // 0.5 s later: 5 more tokens, no new notice yet; 1 s later: one more notice.
        out.clear();
        for _ in 0..10 {
            fwd.on_datagram(0, &qgc.encode(&mc), 0.5, &ctx, &mut out);
        }
        assert_eq!(out.len(), 5);
        assert!(out.iter().all(
            |j| matches!(&j.decision, Decision::Refused { replies, .. } if replies.is_empty())
        ));
        out.clear();
        fwd.on_datagram(0, &qgc.encode(&mc), 1.0, &ctx, &mut out);
        assert!(
            matches!(&out[0].decision, Decision::Refused { replies, .. } if replies.len() == 1)
        );
        let s = &fwd.status()[0];
        assert_eq!(s.rate_limited, 25);
        assert_eq!(
            s.kinds,
            vec![KindCount {
                kind: (GcsKind::ManualControl),
                taken: 0,
                refused: 16
            }]
        );
    }

    #[test]
    fn the_queue_towards_a_gcs_is_bounded() {
        let config = GcsConfig {
            queue_frames: 3,
            ..one_gcs()
        };
        let mut fwd = forward(&config);
        for k in 0..5u8 {
            fwd.queue_vehicle_frame(&[k]);
        }
        assert_eq!(fwd.status()[0].queue_dropped, 2);
        let mut sent = Vec::new();
        while let Some(b) = fwd.pop_queued(0) {
            fwd.count_send(0, true);
            sent.push(b);
        }
        assert_eq!(sent, vec![vec![0], vec![1], vec![2]]);
        assert_eq!(fwd.status()[0].frames_forwarded, 3);
    }

    proptest::proptest! {
        /// Whatever a ground station sends (garbage, or a valid frame with bytes flipped),
        /// nothing panics and every frame is judged or counted.
        #[test]
        fn any_datagram_is_judged_or_counted(
            noise in proptest::collection::vec(proptest::num::u8::ANY, 0..600),
            flips in proptest::collection::vec((0usize..64, proptest::num::u8::ANY), 0..4),
            target in proptest::num::u8::ANY,
            mission in proptest::bool::ANY,
        ) {
            let mut fwd = forward(&one_gcs());
            let air = team(LandedState::InAir, true);
            let ctx = GateContext { vehicles: &air, component_ids: &[1, 1, 1], mission_active: mission };
            let mut qgc = Encoder::new(255, 190);
            let mut bytes = qgc.encode(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, target, [0.0; 3]));
            for (at, x) in flips {
                let n = bytes.len();
                bytes[at % n] ^= x;
            }
            bytes.extend(noise);
            let mut out = Vec::new();
            fwd.on_datagram(0, &bytes, 0.0, &ctx, &mut out);
            let s = &fwd.status()[0];
            proptest::prop_assert_eq!(s.frames_received as usize, out.len());
            for j in &out {
                proptest::prop_assert!(j.span.end <= bytes.len());
                if let Decision::Forward { vehicles } = &j.decision {
                    proptest::prop_assert!(vehicles.iter().all(|&i| i < 3));
                    // Nothing that splits an airborne team passes.
                    proptest::prop_assert!(!matches!(j.kind, GcsKind::Disarm | GcsKind::Land | GcsKind::Hold | GcsKind::Terminate));
                }
            }
        }
    }

    #[test]
    fn notices_fit_a_statustext_and_the_bridge_component_matches() {
        for k in GCS_KINDS {
            let r = Refusal::Interlock {
                reason: "vehicle 200 is not landed".into(),
            };
            assert!(notice_text(k, &r).len() <= 50);
        }
        assert_eq!(
            crate::config::VISION_BRIDGE_COMPONENT_ID,
            crate::bridge::BRIDGE_COMPONENT_ID
        );
        assert_ne!(Config::default().network.gcs_system_id, 255);
    }
}
