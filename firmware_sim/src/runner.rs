//! Real time: the [`Sim`] core paced by the wall clock, with one UDP socket per vehicle.
//!
//! Vehicle i binds `network.vehicles[i].remote` (PX4 SITL: 127.0.0.1:14580+i) and sends only
//! to the ground station's `network.vehicles[i].listen` (14540+i), plus the optional GCS
//! address (e.g. QGroundControl on 14550): explicit addressing, never "whoever sent last".
//! Datagrams arriving on vehicle i's socket from anyone are vehicle i's input. A vehicle with a
//! `network.vehicles[i].vision_remote` also binds that address: its second MAVLink instance, for
//! the vision bridge (PX4: `mavlink start -u 14590 -m minimal`), whose datagrams are vehicle i's
//! input too; like PX4's, it answers on its own instance and never moves the ground station's
//! link (this one sends nothing: a minimal instance's heartbeat is all PX4 would stream there, and
//! the bridge does not listen). The motion-capture source has its own socket and sends to
//! `mocap.listen` (14600).
//!
//! The loop ticks every millisecond: it drains the sockets (non-blocking), advances the
//! simulation to the elapsed wall time, sends what came out, prints a status line once per
//! period, and sleeps until the next tick. Send errors (nobody listening yet) are counted, not
//! fatal.

use crate::config::SimConfig;
use crate::mocap_server::CaptureServer;
use crate::sim::{Destination, Outbound, Sim};
use skyhook_core::config::Config;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The addresses of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoints {
    /// Per vehicle: the address it binds and the ground-station address it sends to.
    pub vehicles: Vec<(SocketAddr, SocketAddr)>,
    /// Per vehicle: the address of its MAVLink instance for the vision bridge, if it has one.
    pub vision_inputs: Vec<Option<SocketAddr>>,
    /// Also send every vehicle's output here (a stock GCS), if set.
    pub gcs: Option<SocketAddr>,
    /// The motion-capture source binds this.
    pub mocap_bind: SocketAddr,
    /// And sends to this.
    pub mocap_to: SocketAddr,
}

impl Endpoints {
    /// The addresses of `n` vehicles: the lab's `network.vehicles` where it has an entry, PX4
    /// SITL's defaults (127.0.0.1:14580+i bound, 127.0.0.1:14540+i ground station) beyond.
    pub fn from_configs(lab: &Config, cfg: &SimConfig, n: usize) -> Endpoints {
        let vehicles = (0..n)
            .map(|i| match lab.network.vehicles.get(i) {
                Some(v) => (v.remote, v.listen),
                None => {
                    let port = |base: usize| (base + i).min(65535) as u16;
                    (
                        SocketAddr::from(([127, 0, 0, 1], port(14580))),
                        SocketAddr::from(([127, 0, 0, 1], port(14540))),
                    )
                }
            })
            .collect();
        let vision_inputs = (0..n)
            .map(|i| lab.network.vehicles.get(i).and_then(|v| v.vision_remote))
            .collect();
        Endpoints {
            vehicles,
            vision_inputs,
            gcs: cfg.link.gcs_address,
            mocap_bind: cfg.mocap.bind,
            mocap_to: lab.mocap.listen,
        }
    }
}

/// Why a real-time run could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A socket could not be bound.
    #[error("cannot bind {what} to {addr}: {source}")]
    Bind {
        /// Which socket.
        what: String,
        /// The address.
        addr: SocketAddr,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The sockets and the simulator disagree on the number of vehicles.
    #[error("{endpoints} vehicle endpoints for {vehicles} simulated vehicles")]
    Mismatch {
        /// Endpoints given.
        endpoints: usize,
        /// Vehicles simulated.
        vehicles: usize,
    },
}

/// Options of a real-time run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Stop after this much time (s); `None`: until stopped.
    pub duration_s: Option<f64>,
    /// Status line period (s); 0: no status lines.
    pub status_period_s: f64,
    /// Loop period (s).
    pub tick_s: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            duration_s: None,
            status_period_s: 1.0,
            tick_s: 1e-3,
        }
    }
}

/// Totals of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunReport {
    /// Datagrams received.
    pub received: u64,
    /// Datagrams sent.
    pub sent: u64,
    /// Sends that failed.
    pub send_errors: u64,
}

fn bind(what: String, addr: SocketAddr) -> Result<UdpSocket, RunError> {
    let s = UdpSocket::bind(addr).map_err(|source| RunError::Bind {
        what: what.clone(),
        addr,
        source,
    })?;
    s.set_nonblocking(true)
        .map_err(|source| RunError::Bind { what, addr, source })?;
    Ok(s)
}

/// Runs `sim` in real time until `stop` is set or the duration has passed, calling `status`
/// with a status line once per period. With a `mocap_server`, motion capture goes to it (as
/// NatNet or VRPN) instead of as ODOMETRY to `endpoints.mocap_to`.
pub fn run_realtime(
    sim: &mut Sim,
    endpoints: &Endpoints,
    options: &RunOptions,
    stop: &AtomicBool,
    mut mocap_server: Option<&mut (dyn CaptureServer + 'static)>,
    mut status: impl FnMut(&str),
) -> Result<RunReport, RunError> {
    if mocap_server.is_some() {
        sim.serve_mocap_captures();
    }
    let mut captures = Vec::new();
    if endpoints.vehicles.len() != sim.vehicle_count() {
        return Err(RunError::Mismatch {
            endpoints: endpoints.vehicles.len(),
            vehicles: sim.vehicle_count(),
        });
    }
    let sockets = endpoints
        .vehicles
        .iter()
        .enumerate()
        .map(|(i, (b, _))| bind(format!("vehicle {i} (system id {})", sim.system_id(i)), *b))
        .collect::<Result<Vec<_>, _>>()?;
    let vision_inputs = endpoints
        .vision_inputs
        .iter()
        .enumerate()
        .filter_map(|(i, a)| a.map(|a| (i, a)))
        .map(|(i, a)| Ok((i, bind(format!("vehicle {i}'s vision instance"), a)?)))
        .collect::<Result<Vec<_>, RunError>>()?;
    let mocap = bind("the motion-capture source".into(), endpoints.mocap_bind)?;
    let mut report = RunReport::default();
    let mut buf = vec![0u8; 65_536];
    let mut out: Vec<Outbound> = Vec::new();
    let start = Instant::now();
    let t0 = sim.time_s();
    let mut next_status = options.status_period_s;
    loop {
        let elapsed = start.elapsed().as_secs_f64();
        if stop.load(Ordering::Relaxed) || options.duration_s.is_some_and(|d| elapsed >= d) {
            break;
        }
        let inputs = sockets
            .iter()
            .enumerate()
            .chain(vision_inputs.iter().map(|(i, s)| (*i, s)));
        for (i, s) in inputs {
            loop {
                match s.recv_from(&mut buf) {
                    Ok((len, _from)) => {
                        report.received += 1;
                        sim.handle_datagram(i, &buf[..len]);
                    }
                    Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                    // ICMP errors of earlier sends surface here on some systems: not fatal.
                    Err(_) => break,
                }
            }
        }
        let lag = elapsed - (sim.time_s() - t0);
        if lag > 0.0 {
            sim.step(lag);
        }
        if let Some(server) = mocap_server.as_deref_mut() {
            server.poll(sim.time_s());
            sim.poll_captures(&mut captures);
            for c in captures.drain(..) {
                server.publish(&c, sim.time_s());
            }
        }
        sim.poll_outbound(&mut out);
        for o in out.drain(..) {
            let mut send = |sock: &UdpSocket, to: SocketAddr| match sock.send_to(&o.bytes, to) {
                Ok(_) => report.sent += 1,
                Err(_) => report.send_errors += 1,
            };
            match o.to {
                Destination::Vehicle(i) => {
                    send(&sockets[i], endpoints.vehicles[i].1);
                    if let Some(g) = endpoints.gcs {
                        send(&sockets[i], g);
                    }
                }
                Destination::Mocap => send(&mocap, endpoints.mocap_to),
            }
        }
        if options.status_period_s > 0.0 && elapsed >= next_status {
            next_status += options.status_period_s;
            status(&sim.status_line());
        }
        let spent = start.elapsed().as_secs_f64() - elapsed;
        let wait = options.tick_s - spent;
        if wait > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(wait));
        }
    }
    Ok(report)
}
