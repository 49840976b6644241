//! A real flight in this process, in real time over UDP on loopback: the gateway and the API
//! on the lab configuration (own ports, a fresh data directory, the test token), and the
//! simulator core on its own thread with the lab's realism (`config/sim-lab.toml`).

#![allow(dead_code)]

use super::lockstep::lab_sim;
use super::sim_process::lab_on_ports;
use firmware_sim::runner::{Endpoints, RunOptions, run_realtime};
use firmware_sim::{Scenario, Sim};
use skyhook::config::Config;
use skyhook::gateway::runtime::{GatewayHandle, start_udp};
use skyhook::mechanics::Vec3;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// The gateway and the API serving it, on ports from `base` (see `lab_on_ports`).
pub struct LiveStation {
    /// The configuration both run with.
    pub lab: Arc<Config>,
    /// Where the API listens.
    pub addr: SocketAddr,
    gateway: GatewayHandle,
    gateway_thread: JoinHandle<()>,
    server: skyhook::api::Server,
    _dir: tempfile::TempDir,
}

impl LiveStation {
    /// Starts the gateway over UDP and the API (with `token`) on an ephemeral port, the store
    /// and the mission files in a fresh directory.
    pub async fn start(base: u16, token: &str) -> LiveStation {
        let mut lab = lab_on_ports(base);
        let dir = tempfile::tempdir().unwrap();
        lab.api.data_dir = dir.path().join("data").display().to_string();
        lab.api.bind = "127.0.0.1:0".parse().unwrap();
        lab.api.token = Some(token.into());
        let lab = Arc::new(lab);
        let (gateway, gateway_thread) = start_udp(lab.clone()).unwrap();
        let server = skyhook::api::start(lab.clone(), Arc::new(gateway.clone()))
            .await
            .unwrap();
        LiveStation {
            lab,
            addr: server.local_addr(),
            gateway,
            gateway_thread,
            server,
            _dir: dir,
        }
    }

    /// Stops the API, then the gateway, and waits for both.
    pub async fn stop(self) {
        self.server.stop().await.unwrap();
        self.gateway.stop();
        self.gateway_thread.join().unwrap();
    }
}

/// The simulator core hovering its three vehicles at `robots`, on its own thread in real
/// time, until `stop`.
pub struct LiveSim {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

impl LiveSim {
    /// Starts it for the station's configuration `lab`.
    pub fn hover(lab: Arc<Config>, robots: Vec<Vec3>) -> LiveSim {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = std::thread::spawn({
            let stop = stop.clone();
            move || {
                let cfg = lab_sim();
                let mut sim = Sim::new(&lab, &cfg, &Scenario::hover(robots)).unwrap();
                let endpoints = Endpoints::from_configs(&lab, &cfg, 3);
                let options = RunOptions {
                    status_period_s: 0.0,
                    ..RunOptions::default()
                };
                run_realtime(&mut sim, &endpoints, &options, &stop, None, |_| {}).unwrap();
            }
        });
        LiveSim { stop, thread }
    }

    /// Stops the simulator and waits for its thread.
    pub fn stop(self) {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().unwrap();
    }
}
