//! The telemetry websocket, `GET /api/v1/telemetry`.
//!
//! Each client gets its own task subscribed to [`MissionControl::subscribe`], a tokio watch
//! channel: the gateway only ever replaces the newest snapshot and never waits for anyone. The
//! task sends the newest snapshot at most `hz` times a second (skipping the ones in between).
//! Frames are serialized once per snapshot and shared between clients.
//!
//! A client that does not take its frames within `api.telemetry_send_timeout_s` is
//! disconnected, measured end to end: the task pings every quarter of that time and drops a
//! client whose pong is not back within half of it (looked at on every ping: a frame's next
//! ping follows within a quarter, its deadline passes within another half, and the next look
//! within a quarter more, so no untaken frame outlives the timeout by the schedule). A send that
//! completes proves only that the kernel took the bytes (a client that stopped reading was
//! found out only after megabytes had filled its socket buffers, about 135 s at 20 Hz); a pong
//! proves the client read everything sent before the ping. Browsers and websocket libraries
//! answer pings by themselves. A send is bounded by the same timeout and by the deadline of the
//! oldest unanswered ping, so a send blocked on a full socket cannot hold that deadline off.
//!
//! A frame is the gateway's [`Telemetry`] JSON plus `payload_attachments_m`: the payload's
//! attachment points in the world frame for the measured and desired poses, computed here so
//! the dashboard draws the triangle without redoing the kinematics, and `mission_final`.
//!
//! [`MissionControl::subscribe`]: crate::gateway::mission::MissionControl::subscribe

use super::AppState;
use super::auth::{Access, WS_PROTOCOL};
use super::error::{ApiError, ErrorCode};
use super::extract::ApiQuery;
use super::routes::{Content, Reply, Route, error, inline, schema};
use crate::gateway::mission::Telemetry;
use crate::mechanics::{EulerPose, Payload};
use axum::extract::State;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade, rejection};
use axum::http::{HeaderValue, Method, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{oneshot, watch};
use tokio::time::Instant;

/// The route of the telemetry websocket.
pub const ROUTES: &[Route] = &[Route {
    method: Method::GET,
    path: "/api/v1/telemetry",
    operation_id: "telemetry",
    tag: "telemetry",
    summary: "Websocket: telemetry frames (TelemetryFrame JSON text messages) at up to \
              api.telemetry_hz; slow clients skip to the newest frame or are dropped",
    access: Access::Observer,
    path_params: &[],
    query: Some(inline::<TelemetryQuery>),
    body: None,
    replies: &[
        Reply {
            status: 101,
            description: "Switching to the websocket protocol; messages are TelemetryFrame JSON",
            content: Content::Json(schema::<TelemetryFrame<'static>>),
        },
        error(426, "Not a websocket upgrade request"),
        error(503, "Too many telemetry clients"),
    ],
    handler: || get(telemetry),
}];

/// Most telemetry clients connected at once; more are refused with 503.
pub const MAX_TELEMETRY_CLIENTS: usize = 64;

/// Largest message a client may send (they are read and ignored) (bytes).
const MAX_CLIENT_MESSAGE_BYTES: usize = 4096;

/// The payload's attachment points in the world frame (m), per pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameAttachments {
    /// At the measured pose.
    pub measured: Option<[[f64; 3]; 3]>,
    /// At the desired pose.
    pub desired: Option<[[f64; 3]; 3]>,
}

/// One websocket message: the telemetry snapshot and the attachment points.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct TelemetryFrame<'a> {
    /// The gateway's snapshot, flattened into the frame.
    #[serde(flatten)]
    pub telemetry: &'a Telemetry,
    /// The payload triangle's corners (m, world).
    pub payload_attachments_m: FrameAttachments,
    /// Whether the mission's phase is final (null without a mission).
    pub mission_final: Option<bool>,
}

/// The payload's attachment points (m, world) at `pose`, if there is a valid one.
pub fn attachments(payload: &Payload, pose: Option<&EulerPose>) -> Option<[[f64; 3]; 3]> {
    let pose = pose?;
    pose.check("pose").ok()?;
    Some(
        payload
            .attachments_world(&pose.to_pose())
            .map(|p| [p.x, p.y, p.z]),
    )
}

/// The frame of `telemetry` as JSON text.
pub fn frame_json(payload: &Payload, telemetry: &Telemetry) -> Result<String, serde_json::Error> {
    let frame = TelemetryFrame {
        telemetry,
        payload_attachments_m: FrameAttachments {
            measured: attachments(payload, telemetry.payload.measured.as_ref()),
            desired: attachments(payload, telemetry.payload.desired.as_ref()),
        },
        mission_final: telemetry.mission.as_ref().map(|m| m.phase.is_final()),
    };
    serde_json::to_string(&frame)
}

/// The clients' shared state: how many there are, the last serialized frame, and the stop
/// signal for server shutdown.
#[derive(Debug)]
pub(crate) struct Hub {
    clients: AtomicUsize,
    cache: Mutex<Option<(Arc<Telemetry>, Utf8Bytes)>>,
    stop: watch::Sender<bool>,
}

impl Hub {
    pub(crate) fn new() -> Hub {
        Hub {
            clients: AtomicUsize::new(0),
            cache: Mutex::new(None),
            stop: watch::Sender::new(false),
        }
    }

    pub(crate) fn clients(&self) -> usize {
        self.clients.load(Ordering::Relaxed)
    }

    /// A receiver that turns true when the server stops.
    pub(crate) fn stop_signal(&self) -> watch::Receiver<bool> {
        self.stop.subscribe()
    }

    /// Tells every stream (and the recorder) to end.
    pub(crate) fn stop(&self) {
        self.stop.send_replace(true);
    }

    /// The frame of `snapshot`, serialized once however many clients send it.
    fn frame(&self, payload: &Payload, snapshot: &Arc<Telemetry>) -> Result<Utf8Bytes, ApiError> {
        let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((t, text)) = cache.as_ref()
            && Arc::ptr_eq(t, snapshot)
        {
            return Ok(text.clone());
        }
        let text = Utf8Bytes::from(frame_json(payload, snapshot).map_err(ApiError::internal)?);
        *cache = Some((snapshot.clone(), text.clone()));
        Ok(text)
    }
}

/// Counts a client for as long as it lives.
struct ClientSlot(AppState);

impl ClientSlot {
    /// A slot, or `None` when [`MAX_TELEMETRY_CLIENTS`] are connected.
    fn take(state: &AppState) -> Option<ClientSlot> {
        let n = state.hub().clients.fetch_add(1, Ordering::AcqRel);
        // Dropping the refused slot gives the count back.
        let slot = ClientSlot(state.clone());
        (n < MAX_TELEMETRY_CLIENTS).then_some(slot)
    }
}

impl Drop for ClientSlot {
    fn drop(&mut self) {
        self.0.hub().clients.fetch_sub(1, Ordering::AcqRel);
    }
}

/// `?hz=` of the telemetry endpoint.
#[derive(Debug, Clone, Default, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TelemetryQuery {
    /// Frames per second, in (0, `api.telemetry_hz`] (default `api.telemetry_hz`).
    #[schemars(extend("exclusiveMinimum" = 0.0, "x-maximum-from-config" = "api.telemetry_hz"))]
    pub hz: Option<f64>,
}

/// `GET /api/v1/telemetry`: upgrades to a websocket streaming [`TelemetryFrame`]s.
pub async fn telemetry(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<TelemetryQuery>,
    upgrade: Result<WebSocketUpgrade, rejection::WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let max_hz = state.config().api.telemetry_hz;
    let hz = q.hz.unwrap_or(max_hz);
    if !(hz.is_finite() && hz > 0.0 && hz <= max_hz) {
        return Err(ApiError::invalid(
            "hz",
            format!("must be in (0, {max_hz}] (api.telemetry_hz), got {hz}"),
        ));
    }
    let upgrade = match upgrade {
        Ok(u) => u,
        Err(e) => {
            let mut r = ApiError::new(
                ErrorCode::UpgradeRequired,
                format!("this endpoint is a websocket: {}", e.body_text()),
            )
            .into_response();
            r.headers_mut()
                .insert(header::UPGRADE, HeaderValue::from_static("websocket"));
            return Ok(r);
        }
    };
    let Some(slot) = ClientSlot::take(&state) else {
        return Err(ApiError::unavailable(format!(
            "too many telemetry clients (at most {MAX_TELEMETRY_CLIENTS})"
        )));
    };
    let period = Duration::from_secs_f64(1.0 / hz);
    let send_timeout = Duration::from_secs_f64(state.config().api.telemetry_send_timeout_s);
    Ok(upgrade
        .protocols([WS_PROTOCOL])
        .max_message_size(MAX_CLIENT_MESSAGE_BYTES)
        .on_upgrade(move |socket| stream(socket, state, period, send_timeout, slot)))
}

/// Why a telemetry stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Disconnect {
    /// The client closed the socket or went away.
    ClientLeft,
    /// The server is shutting down: the client gets a close frame.
    ServerStopping,
    /// The gateway dropped its telemetry channel.
    GatewayStopped,
    /// A snapshot could not be serialized (a bug).
    FrameNotSerializable,
    /// Writing to the socket failed.
    SendFailed,
    /// A send did not complete within `api.telemetry_send_timeout_s`.
    ClientTooSlow,
    /// The client's pong to a ping did not come back within half of
    /// `api.telemetry_send_timeout_s`: it stopped reading.
    NoPong,
}

/// The pings of one client that are still waiting for their pong.
#[derive(Debug)]
struct Pings {
    /// The client must answer a ping within this time.
    deadline: Duration,
    next_id: u64,
    /// (id, sent at), oldest first.
    outstanding: VecDeque<(u64, Instant)>,
    /// The highest id the client's pongs have carried back (written by the reader).
    answered: Arc<AtomicU64>,
}

impl Pings {
    fn new(deadline: Duration) -> Pings {
        Pings {
            deadline,
            next_id: 1,
            outstanding: VecDeque::new(),
            answered: Arc::new(AtomicU64::new(0)),
        }
    }

    /// When the oldest unanswered ping's pong is due, if a ping is unanswered.
    fn answer_due(&mut self) -> Option<Instant> {
        let answered = self.answered.load(Ordering::Acquire);
        while self
            .outstanding
            .front()
            .is_some_and(|&(id, _)| id <= answered)
        {
            self.outstanding.pop_front();
        }
        self.outstanding
            .front()
            .map(|&(_, sent)| sent + self.deadline)
    }

    /// True when the oldest unanswered ping is older than the deadline.
    fn overdue(&mut self, now: Instant) -> bool {
        self.answer_due().is_some_and(|due| now > due)
    }

    /// Until when a send that starts at `now` may take, and why the client is dropped if it
    /// takes longer: `send_timeout`, or the oldest unanswered ping's deadline if that comes
    /// first (a send blocked on a full socket does not hold the ping deadline off).
    fn send_limit(&mut self, now: Instant, send_timeout: Duration) -> (Instant, Disconnect) {
        let send_by = now + send_timeout;
        match self.answer_due() {
            Some(due) if due < send_by => (due, Disconnect::NoPong),
            _ => (send_by, Disconnect::ClientTooSlow),
        }
    }

    /// The next ping, recorded as sent at `now`.
    fn ping(&mut self, now: Instant) -> Message {
        let id = self.next_id;
        self.next_id += 1;
        self.outstanding.push_back((id, now));
        Message::Ping(axum::body::Bytes::copy_from_slice(&id.to_be_bytes()))
    }
}

/// The ping id a pong carries back, if it is one of ours.
fn pong_id(payload: &[u8]) -> Option<u64> {
    Some(u64::from_be_bytes(payload.try_into().ok()?))
}

/// Sends frames to one client until it leaves, stalls, or the server stops.
async fn stream(
    socket: WebSocket,
    state: AppState,
    period: Duration,
    send_timeout: Duration,
    _slot: ClientSlot,
) {
    let (mut sink, mut source) = socket.split();
    // A ping every quarter of the send timeout, answered within half of it: a frame is taken
    // (or the client dropped) within the send timeout of being sent.
    let mut pings = Pings::new(send_timeout / 2);
    let answered = pings.answered.clone();
    // The reader: takes (and ignores) what the client sends, notes pongs, sees it leave.
    let (left_tx, mut left) = oneshot::channel::<()>();
    let reader = tokio::spawn(async move {
        while let Some(Ok(msg)) = source.next().await {
            match msg {
                Message::Close(_) => break,
                Message::Pong(payload) => {
                    if let Some(id) = pong_id(&payload) {
                        answered.fetch_max(id, Ordering::AcqRel);
                    }
                }
                _ => {}
            }
        }
        let _ = left_tx.send(());
    });
    let mut snapshots = state.control().subscribe();
    snapshots.mark_changed();
    let mut stop = state.hub().stop_signal();
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut pinger = tokio::time::interval((send_timeout / 4).max(Duration::from_millis(1)));
    pinger.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // At most one frame per period, and only a new one: `due` once the period has passed.
    let mut due = false;
    let reason = loop {
        let message = tokio::select! {
            _ = ticker.tick(), if !due => {
                due = true;
                continue;
            }
            changed = snapshots.changed(), if due => {
                if changed.is_err() {
                    break Disconnect::GatewayStopped;
                }
                due = false;
                let snapshot = snapshots.borrow_and_update().clone();
                match state.hub().frame(state.payload(), &snapshot) {
                    Ok(text) => Message::Text(text),
                    Err(_) => break Disconnect::FrameNotSerializable,
                }
            }
            _ = pinger.tick() => {
                let now = Instant::now();
                if pings.overdue(now) {
                    break Disconnect::NoPong;
                }
                pings.ping(now)
            }
            _ = &mut left => break Disconnect::ClientLeft,
            _ = stop.wait_for(|s| *s) => break Disconnect::ServerStopping,
        };
        let (until, too_late) = pings.send_limit(Instant::now(), send_timeout);
        match tokio::time::timeout_at(until, sink.send(message)).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => break Disconnect::SendFailed,
            Err(_) => break too_late,
        }
    };
    tracing::debug!(?reason, "telemetry client disconnected");
    if reason == Disconnect::ServerStopping {
        let _ = tokio::time::timeout(send_timeout, sink.send(Message::Close(None))).await;
    }
    reader.abort();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_send_is_bounded_by_the_oldest_unanswered_pings_deadline() {
        let timeout = Duration::from_secs(2);
        let mut pings = Pings::new(timeout / 2);
        let t0 = Instant::now();
        // No ping out: the send timeout alone.
        assert_eq!(
            pings.send_limit(t0, timeout),
            (t0 + timeout, Disconnect::ClientTooSlow)
        );
        // A ping out: its pong is due before the send timeout would end.
        let Message::Ping(first) = pings.ping(t0) else {
            panic!("not a ping")
        };
        let later = t0 + Duration::from_millis(300);
        pings.ping(later);
        let start = t0 + Duration::from_millis(400);
        assert_eq!(
            pings.send_limit(start, timeout),
            (t0 + timeout / 2, Disconnect::NoPong)
        );
        assert!(!pings.overdue(t0 + timeout / 2));
        assert!(pings.overdue(t0 + timeout / 2 + Duration::from_millis(1)));
        // The first pong back: the second ping's deadline.
        pings
            .answered
            .store(pong_id(&first).unwrap(), Ordering::Release);
        assert!(!pings.overdue(t0 + timeout / 2 + Duration::from_millis(1)));
        assert_eq!(
            pings.send_limit(start, timeout),
            (later + timeout / 2, Disconnect::NoPong)
        );
        // Every pong back, or a deadline after the send timeout: the send timeout.
        pings.answered.store(2, Ordering::Release);
        assert_eq!(
            pings.send_limit(start, timeout),
            (start + timeout, Disconnect::ClientTooSlow)
        );
        pings.ping(start);
        assert_eq!(
            pings.send_limit(start, timeout / 4),
            (start + timeout / 4, Disconnect::ClientTooSlow)
        );
    }
}
