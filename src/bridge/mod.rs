//! The vision bridge (`skyhook bridge`): the vehicles' external vision from a process of its
//! own, so that a ground station that stops or dies in flight does not blind them.
//!
//! Indoors a PX4 vehicle has a position only from external vision. When the ground station
//! forwards it ([`crate::gateway::vision`]) and dies, every vehicle loses its offboard signal
//! *and* its position at once: its offboard-loss failsafe (COM_OBL_RC_ACT: Position or Hold)
//! needs a position, so PX4 falls through to a blind descent (commander
//! `failsafe/framework.cpp`, the fallback of a mode that cannot run), with a payload hanging
//! from three cables. With the bridge, vision keeps coming, each vehicle's EKF2 keeps its
//! position, and the failsafe holds the team where it was until a station comes back (the
//! restarted station adopts the team and the operator lands it).
//!
//! What the bridge does, and nothing else (no heartbeat, no command, no setpoint: a heartbeat
//! of the ground station's system would hide the station's death from PX4's data-link
//! monitor):
//! - binds `mocap.listen` and receives the motion-capture system's ODOMETRY, or, with a lab's
//!   own protocol (`mocap.source = "natnet" | "vrpn"`), reads that server
//!   ([`crate::gateway::capture`]) and turns each pose into the ODOMETRY a MAVLink source
//!   would send;
//! - relays every datagram (as it came, or as turned into ODOMETRY) to `bridge.station_mocap`, the ground station's
//!   motion-capture input while the bridge is on ([`crate::config::Config::station_mocap_address`]);
//! - sends each vehicle its own pose as VISION ODOMETRY at `vision.rate_hz` (the forwarder of
//!   the station, in its [`VisionRole::Bridge`] role: every vehicle counts as connected, no
//!   origin) to `network.vehicles[i].vision_remote`, as component [`BRIDGE_COMPONENT_ID`] of
//!   the ground station's system, signed like the station's link when signing is on.
//!
//! The ground station keeps the EKF origin (SET_GPS_GLOBAL_ORIGIN needs the vehicle's answer,
//! which only its link hears). [`Bridge`] is the sans-IO core over [`Transport`]s, polled with
//! the time; [`run`] paces it on a [`Clock`]; [`process`] starts, finds and stops the bridge
//! process for `skyhook serve`.

#[cfg(unix)]
pub mod process;

use crate::config::Config;
use crate::config::MocapSourceKind;
use crate::gateway::capture::{CaptureCounters, CaptureFeed, OpenInputError, open_input};
use crate::gateway::clock::Clock;
use crate::gateway::mocap::MocapState;
use crate::gateway::registry::LinkState;
use crate::gateway::vision::{Outgoing, VisionEvent, VisionForwarder, VisionRole, VisionStatus};
use crate::link::codec::{
    DecodeError, Decoder, Encoder, Frame, SigningKeyFileError, link_codec, signing_options,
};
use crate::link::transport::{Transport, TransportError, UdpListener, UdpTransport, memory_pair};
use crate::mocap::InputLog;
use serde::Serialize;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The bridge's MAVLink component id: 197, MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY, of the ground
/// station's system (`network.gcs_system_id`).
pub const BRIDGE_COMPONENT_ID: u8 = 197;

/// The longest the real-time loop sleeps between polls (s): motion capture at 100 Hz arrives
/// every 10 ms, and each datagram is relayed within this.
pub const POLL_PERIOD_S: f64 = 0.001;

/// Why a bridge could not start.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A socket could not be bound.
    #[error("{what}: {source}")]
    Bind {
        /// Which socket (the config field it comes from).
        what: String,
        /// The transport's error.
        source: TransportError,
    },
    /// The signing key file could not be read.
    #[error(transparent)]
    Signing(#[from] SigningKeyFileError),
    /// The NatNet or VRPN input could not be opened (`mocap.source`).
    #[error(transparent)]
    MocapInput(#[from] OpenInputError),
    /// One transport per configured vehicle is needed.
    #[error("{got} vehicle transports for {want} configured vehicles")]
    TransportCount {
        /// Given.
        got: usize,
        /// `network.vehicles`.
        want: usize,
    },
}

/// What the bridge has done, for its status line and the tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct BridgeCounters {
    /// Motion-capture datagrams received.
    pub mocap_datagrams: u64,
    /// Motion-capture samples taken in (ODOMETRY of a tracked body from the mocap system).
    pub mocap_samples: u64,
    /// Frames that did not decode (garbage, bad checksums, bad signatures).
    pub mocap_rejected: u64,
    /// Datagrams relayed to the ground station.
    pub relayed: u64,
    /// Relays that failed (the station's port is not local, a full buffer...).
    pub relay_errors: u64,
    /// ODOMETRY frames sent to the vehicles.
    pub odometry_sent: u64,
    /// Sends to a vehicle that failed.
    pub send_errors: u64,
}

struct VisionLink {
    transport: Box<dyn Transport>,
    encoder: Encoder,
}

/// The bridge's core over its transports. See the module documentation.
pub struct Bridge {
    mocap_in: Box<dyn Transport>,
    /// A lab's own protocol, turned into ODOMETRY datagrams; `None`: MAVLink on `mocap_in`.
    capture: Option<CaptureFeed>,
    captured: Vec<Vec<u8>>,
    input_log: Vec<InputLog>,
    relay: Box<dyn Transport>,
    vehicles: Vec<VisionLink>,
    decoder: Decoder,
    mocap: MocapState,
    forwarder: VisionForwarder,
    links: Vec<LinkState>,
    counters: BridgeCounters,
    rx_buf: Vec<u8>,
    frames: Vec<Frame>,
    errors: Vec<DecodeError>,
    out: Vec<Outgoing>,
    events: Vec<(usize, VisionEvent)>,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge")
            .field("vehicles", &self.vehicles.len())
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl Bridge {
    /// A bridge receiving motion capture on `mocap_in`, relaying it on `relay`, and sending
    /// vehicle i's vision on `vehicle_transports[i]` (team order, one per configured vehicle).
    pub fn new(
        config: &Config,
        mocap_in: Box<dyn Transport>,
        relay: Box<dyn Transport>,
        vehicle_transports: Vec<Box<dyn Transport>>,
    ) -> Result<Bridge, BridgeError> {
        let net = &config.network;
        if vehicle_transports.len() != net.vehicles.len() {
            return Err(BridgeError::TransportCount {
                got: vehicle_transports.len(),
                want: net.vehicles.len(),
            });
        }
        let signing = signing_options(config)?;
        let vehicles = vehicle_transports
            .into_iter()
            .enumerate()
            .map(|(i, transport)| VisionLink {
                transport,
                encoder: link_codec(
                    net.gcs_system_id,
                    BRIDGE_COMPONENT_ID,
                    signing.as_ref(),
                    i as u8,
                )
                .0,
            })
            .collect();
        let system_ids: Vec<u8> = net.vehicles.iter().map(|v| v.system_id).collect();
        Ok(Bridge {
            mocap_in,
            capture: None,
            captured: Vec::new(),
            input_log: Vec::new(),
            relay,
            vehicles,
            decoder: Decoder::new(),
            mocap: MocapState::new(config),
            forwarder: VisionForwarder::new(&config.vision, &config.mocap, &system_ids)
                .with_role(VisionRole::Bridge),
            links: vec![LinkState::Connected; net.vehicles.len()],
            counters: BridgeCounters::default(),
            rx_buf: Vec::new(),
            frames: Vec::new(),
            errors: Vec::new(),
            out: Vec::new(),
            events: Vec::new(),
        })
    }

    /// Binds the bridge's UDP sockets from `config`: `mocap.listen`, and one ephemeral socket
    /// towards `bridge.station_mocap` and towards each vehicle's vision address.
    pub fn bind_udp(config: &Config) -> Result<Bridge, BridgeError> {
        let bind_err = |what: String| move |source| BridgeError::Bind { what, source };
        let own_protocol = config.mocap.source != MocapSourceKind::Mavlink;
        let mocap_in: Box<dyn Transport> = if own_protocol {
            Box::new(memory_pair().0)
        } else {
            Box::new(
                UdpListener::bind(config.mocap.listen)
                    .map_err(bind_err(format!("mocap.listen {}", config.mocap.listen)))?,
            )
        };
        let to = config.bridge.station_mocap;
        let relay = UdpTransport::bind(ephemeral_towards(to), to)
            .map_err(bind_err(format!("bridge.station_mocap {to}")))?;
        let mut vehicles: Vec<Box<dyn Transport>> = Vec::new();
        for (i, v) in config.network.vehicles.iter().enumerate() {
            let to = v.vision_address();
            let t = UdpTransport::bind(ephemeral_towards(to), to).map_err(bind_err(format!(
                "network.vehicles[{i}].vision_remote {to}"
            )))?;
            vehicles.push(Box::new(t));
        }
        let bridge = Bridge::new(config, mocap_in, Box::new(relay), vehicles)?;
        Ok(if own_protocol {
            bridge.with_capture_feed(CaptureFeed::new(config, open_input(config)?))
        } else {
            bridge
        })
    }

    /// Reads motion capture from `feed` (a lab's NatNet or VRPN) as well as from the
    /// motion-capture transport.
    pub fn with_capture_feed(mut self, feed: CaptureFeed) -> Bridge {
        self.capture = Some(feed);
        self
    }

    /// What the capture feed counted, with one.
    pub fn capture_counters(&self) -> Option<&CaptureCounters> {
        self.capture.as_ref().map(CaptureFeed::counters)
    }

    /// What the capture feed's input reported since the last call (connections, the first bad
    /// input of each kind), for the log.
    pub fn take_input_log(&mut self) -> Vec<InputLog> {
        std::mem::take(&mut self.input_log)
    }

    fn poll_capture_feed(&mut self, now_s: f64) {
        let Some(feed) = self.capture.as_mut() else {
            return;
        };
        let mut captured = std::mem::take(&mut self.captured);
        feed.poll(now_s, &mut captured, &mut self.input_log);
        for datagram in captured.drain(..) {
            self.rx_buf.clear();
            self.rx_buf.extend_from_slice(&datagram);
            self.on_mocap_datagram(now_s);
        }
        self.captured = captured;
    }

    /// Everything due at `now_s` (s, the bridge's clock): every motion-capture datagram waiting
    /// is relayed and taken in, then each vehicle's vision sent when its period has come.
    /// Returns the forwarder's events (a body going stale, forwarding resumed).
    pub fn poll(&mut self, now_s: f64) -> Vec<(usize, VisionEvent)> {
        while let Ok(true) = self.mocap_in.try_recv(&mut self.rx_buf) {
            self.on_mocap_datagram(now_s);
        }
        self.poll_capture_feed(now_s);
        self.forwarder.poll(
            now_s,
            &self.links,
            &self.mocap,
            &mut self.out,
            &mut self.events,
        );
        for o in self.out.drain(..) {
            let Some(link) = self.vehicles.get_mut(o.vehicle) else {
                continue;
            };
            let bytes = link.encoder.encode(&o.message);
            match link.transport.send(&bytes) {
                Ok(()) => self.counters.odometry_sent += 1,
                Err(_) => self.counters.send_errors += 1,
            }
        }
        std::mem::take(&mut self.events)
    }

    fn on_mocap_datagram(&mut self, now_s: f64) {
        self.counters.mocap_datagrams += 1;
        match self.relay.send(&self.rx_buf) {
            Ok(()) => self.counters.relayed += 1,
            Err(_) => self.counters.relay_errors += 1,
        }
        self.frames.clear();
        self.errors.clear();
        self.decoder
            .decode_into(&self.rx_buf, &mut self.frames, &mut self.errors);
        self.counters.mocap_rejected += self.errors.len() as u64;
        for f in &self.frames {
            if self.mocap.on_message(&f.header, &f.message, now_s).is_ok() {
                self.counters.mocap_samples += 1;
            }
        }
    }

    /// The earliest time (s) a poll has something to send; motion capture may arrive before.
    pub fn next_deadline(&self) -> f64 {
        self.forwarder.next_deadline()
    }

    /// What the bridge has done.
    pub fn counters(&self) -> BridgeCounters {
        self.counters
    }

    /// Per vehicle, what was forwarded to it.
    pub fn statuses(&self) -> Vec<VisionStatus> {
        self.forwarder.statuses()
    }

    /// One line on the bridge's state: counters and each vehicle's forwarding.
    pub fn status_line(&self) -> String {
        let c = self.counters;
        let vehicles: Vec<String> = self
            .statuses()
            .iter()
            .enumerate()
            .map(|(i, s)| format!("{}: {} sent", i + 1, s.odometry_sent))
            .collect();
        format!(
            "motion capture {} datagrams ({} samples, {} rejected), relayed {} ({} failed), \
             odometry {} ({} failed) [{}]",
            c.mocap_datagrams,
            c.mocap_samples,
            c.mocap_rejected,
            c.relayed,
            c.relay_errors,
            c.odometry_sent,
            c.send_errors,
            vehicles.join(", ")
        )
    }
}

/// An ephemeral local address of the same family as `to`, on the loopback when `to` is local.
fn ephemeral_towards(to: SocketAddr) -> SocketAddr {
    let ip = match (to.ip().is_loopback(), to) {
        (true, SocketAddr::V4(_)) => IpAddr::V4(Ipv4Addr::LOCALHOST),
        (true, SocketAddr::V6(_)) => IpAddr::V6(Ipv6Addr::LOCALHOST),
        (false, SocketAddr::V4(_)) => IpAddr::V4(Ipv4Addr::UNSPECIFIED),
        (false, SocketAddr::V6(_)) => IpAddr::V6(Ipv6Addr::UNSPECIFIED),
    };
    SocketAddr::new(ip, 0)
}

/// Runs `bridge` on `clock` until `stop` is set, calling `status` with a status line every
/// `status_period_s` (0: never) and with what a NatNet or VRPN input reports (connections, the
/// first bad input of each kind), and `event` with each forwarder event.
pub fn run(
    bridge: &mut Bridge,
    clock: Arc<dyn Clock>,
    stop: &AtomicBool,
    status_period_s: f64,
    mut status: impl FnMut(&str),
    mut event: impl FnMut(usize, VisionEvent),
) {
    let mut next_status = clock.now_s() + status_period_s;
    while !stop.load(Ordering::Relaxed) {
        let now = clock.now_s();
        for (i, e) in bridge.poll(now) {
            event(i, e);
        }
        for e in bridge.take_input_log() {
            status(&format!("motion capture: {e}"));
        }
        if status_period_s > 0.0 && now >= next_status {
            next_status = now + status_period_s;
            status(&bridge.status_line());
        }
        let sleep = (bridge.next_deadline() - clock.now_s()).clamp(0.0, POLL_PERIOD_S);
        if sleep > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(sleep));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::codec::Decoder;
    use crate::link::transport::{MemoryTransport, memory_pair};
    use mavlink::MavHeader;
    use mavlink::dialects::common::{MavEstimatorType, MavFrame, MavMessage, ODOMETRY_DATA};

    struct Rig {
        bridge: Bridge,
        mocap: MemoryTransport,
        station: MemoryTransport,
        vehicles: Vec<MemoryTransport>,
        mocap_encoders: Vec<Encoder>,
    }

    fn rig() -> Rig {
        let config = Config::default();
        let (mocap_end, mocap) = memory_pair();
        let (relay_end, station) = memory_pair();
        let mut ends: Vec<Box<dyn Transport>> = Vec::new();
        let mut vehicles = Vec::new();
        for _ in 0..3 {
            let (a, b) = memory_pair();
            ends.push(Box::new(a));
            vehicles.push(b);
        }
        let bridge = Bridge::new(&config, Box::new(mocap_end), Box::new(relay_end), ends).unwrap();
        // Robot i is component i+1 of the mocap system, the payload component 100.
        let mocap_encoders = (1..=3)
            .map(|c| Encoder::new(config.mocap.system_id, c))
            .collect();
        Rig {
            bridge,
            mocap,
            station,
            vehicles,
            mocap_encoders,
        }
    }

    fn odometry(time_usec: u64, x: f32) -> MavMessage {
        MavMessage::ODOMETRY(ODOMETRY_DATA {
            time_usec,
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            x,
            y: 0.5,
            z: -1.0,
            q: [1.0, 0.0, 0.0, 0.0],
            estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
            ..ODOMETRY_DATA::default()
        })
    }

    fn received(t: &mut MemoryTransport) -> Vec<(MavHeader, MavMessage)> {
        let mut d = Decoder::new();
        let mut buf = Vec::new();
        let mut out = Vec::new();
        while let Ok(true) = t.try_recv(&mut buf) {
            out.extend(
                d.decode(&buf)
                    .frames
                    .into_iter()
                    .map(|f| (f.header, f.message)),
            );
        }
        out
    }

    #[test]
    fn every_datagram_is_relayed_as_it_came_and_each_vehicle_gets_its_own_pose_as_vision() {
        let mut r = rig();
        let mut sent = Vec::new();
        for (i, e) in r.mocap_encoders.iter_mut().enumerate() {
            let bytes = e.encode(&odometry(1_000, i as f32));
            r.mocap.send(&bytes).unwrap();
            sent.push(bytes);
        }
        r.mocap.send(b"not mavlink").unwrap();
        r.bridge.poll(0.0);
        let mut relayed = Vec::new();
        let mut buf = Vec::new();
        while let Ok(true) = r.station.try_recv(&mut buf) {
            relayed.push(buf.clone());
        }
        sent.push(b"not mavlink".to_vec());
        assert_eq!(relayed, sent, "every datagram relayed unchanged, in order");
        let c = r.bridge.counters();
        assert_eq!((c.mocap_datagrams, c.relayed, c.mocap_samples), (4, 4, 3));
        assert_eq!((c.odometry_sent, c.send_errors, c.relay_errors), (3, 0, 0));
        assert!(c.mocap_rejected >= 1);
        for (i, v) in r.vehicles.iter_mut().enumerate() {
            let frames = received(v);
            assert_eq!(
                frames.len(),
                1,
                "vehicle {i}: one ODOMETRY, no origin, no heartbeat"
            );
            let (h, m) = &frames[0];
            assert_eq!(
                (h.system_id, h.component_id),
                (
                    u32::from(Config::default().network.gcs_system_id),
                    BRIDGE_COMPONENT_ID
                ),
                "the ground station's system, the VIO component"
            );
            let MavMessage::ODOMETRY(o) = m else {
                panic!("vehicle {i} got {m:?}");
            };
            assert_eq!(
                o.estimator_type,
                MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION
            );
            assert!(
                (o.x - i as f32).abs() < 1e-6,
                "vehicle {i} got robot {}'s pose",
                o.x
            );
        }
    }

    #[test]
    fn a_natnet_or_vrpn_feed_is_relayed_as_odometry_and_forwarded_as_vision() {
        use crate::gateway::capture::{Scripted, report_of};
        use crate::mocap::{CaptureReport, UpAxis};
        let mut r = rig();
        let mut config = Config::default();
        config.mocap.up_axis = UpAxis::Y;
        let input = Scripted::default();
        let pending = input.pending.clone();
        r.bridge = r
            .bridge
            .with_capture_feed(CaptureFeed::new(&config, Box::new(input)));
        let level = nalgebra::Rotation3::identity();
        let bodies = (0..3)
            .map(|i| {
                report_of(
                    &format!("robot{}", i + 1),
                    [0.5, i as f64, 1.0],
                    &level,
                    UpAxis::Y,
                    true,
                )
            })
            .chain([report_of("wand", [0.0, 0.0, 0.0], &level, UpAxis::Y, true)])
            .collect();
        pending.lock().unwrap().push(CaptureReport {
            frame: 1,
            capture_s: 3.0,
            bodies,
        });
        r.bridge.poll(0.0);
        let relayed = received(&mut r.station);
        assert_eq!(relayed.len(), 3, "the three robots, not the wand");
        for (i, (h, m)) in relayed.iter().enumerate() {
            assert_eq!((h.system_id, h.component_id), (250, i as u8 + 1));
            let MavMessage::ODOMETRY(o) = m else {
                panic!("{m:?}");
            };
            // W (0.5, i, 1.0) in NED: north = y, east = x, down = -z.
            assert!((o.x - i as f32).abs() < 1e-6 && (o.y - 0.5).abs() < 1e-6);
            assert!((o.z + 1.0).abs() < 1e-6 && o.vx.is_nan());
            assert_eq!(o.time_usec, 3_000_000);
        }
        assert_eq!(r.bridge.capture_counters().unwrap().ignored["wand"], 1);
        for (i, v) in r.vehicles.iter_mut().enumerate() {
            let frames = received(v);
            assert_eq!(frames.len(), 1, "vehicle {i}: its own pose as vision");
        }
    }

    #[test]
    fn vision_goes_on_at_the_rate_without_any_vehicle_answering_and_stops_when_stale() {
        let mut r = rig();
        let period = 1.0 / Config::default().vision.rate_hz;
        let mut t = 0.0;
        let mut time_us = 0;
        while t < 1.0 {
            time_us += 10_000;
            for e in r.mocap_encoders.iter_mut() {
                r.mocap.send(&e.encode(&odometry(time_us, 0.0))).unwrap();
            }
            r.bridge.poll(t);
            t += 0.01;
        }
        let got = received(&mut r.vehicles[0]).len() as f64;
        assert!((got - 1.0 / period).abs() <= 2.0, "{got} frames in 1 s");
        // Motion capture stops: nothing once the samples are older than mocap.timeout_s.
        let stale_after = Config::default().mocap.timeout_s;
        let events: Vec<_> = (0..100)
            .flat_map(|k| r.bridge.poll(t + k as f64 * 0.01))
            .collect();
        assert!(events.contains(&(0, VisionEvent::Stale)));
        let late = received(&mut r.vehicles[0]).len() as f64;
        assert!(
            late <= stale_after / period + 1.0,
            "{late} frames after the last sample"
        );
    }
}
