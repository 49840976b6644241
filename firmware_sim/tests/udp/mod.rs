//! Loopback UDP plumbing for the tests that run the real binary: free ports, listening
//! sockets, a lab file naming them.

#![allow(dead_code)]

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A UDP port free on loopback a moment ago.
pub fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A non-blocking socket on a free loopback port.
pub fn listener() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_nonblocking(true).unwrap();
    s
}

/// A lab file in `dir`: vehicle i (system id i + 1) listens on 127.0.0.1:`vehicle_ports[i]` and
/// sends to the ground station at `gs[i]`; motion capture goes to `mocap`.
pub fn lab_file(
    dir: &Path,
    gs: &[SocketAddr],
    vehicle_ports: &[u16],
    mocap: SocketAddr,
) -> PathBuf {
    let mut lab = String::new();
    for (i, (g, port)) in gs.iter().zip(vehicle_ports).enumerate() {
        lab += &format!(
            "[[network.vehicles]]\nsystem_id = {}\nlisten = \"{g}\"\nremote = \"127.0.0.1:{port}\"\n\n",
            i + 1
        );
    }
    lab += &format!("[mocap]\nlisten = \"{mocap}\"\n");
    std::fs::create_dir_all(dir).unwrap();
    let lab_path = dir.join("lab.toml");
    std::fs::write(&lab_path, lab).unwrap();
    lab_path
}

/// Three ground-station sockets, a motion-capture socket and the vehicles' ports, named in a
/// lab file in a temporary directory (removed on drop).
pub struct UdpLab {
    /// Vehicle i's ground-station socket.
    pub gs: Vec<UdpSocket>,
    /// The motion-capture receiver.
    pub mocap: UdpSocket,
    /// The port vehicle i listens on.
    pub vehicle_ports: Vec<u16>,
    /// The directory holding the lab file.
    pub dir: PathBuf,
    /// The lab file.
    pub lab_path: PathBuf,
}

impl UdpLab {
    /// A fresh lab; `tag` names its directory.
    pub fn new(tag: &str) -> UdpLab {
        let gs: Vec<UdpSocket> = (0..3).map(|_| listener()).collect();
        let mocap = listener();
        let vehicle_ports: Vec<u16> = (0..3).map(|_| free_port()).collect();
        let dir = std::env::temp_dir().join(format!("firmware-sim-{tag}-{}", std::process::id()));
        let gs_addrs: Vec<SocketAddr> = gs.iter().map(|s| s.local_addr().unwrap()).collect();
        let lab_path = lab_file(&dir, &gs_addrs, &vehicle_ports, mocap.local_addr().unwrap());
        UdpLab {
            gs,
            mocap,
            vehicle_ports,
            dir,
            lab_path,
        }
    }

    /// The address vehicle i listens on.
    pub fn vehicle(&self, i: usize) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], self.vehicle_ports[i]))
    }

    /// `firmware-sim --config <the lab file>`, to add arguments to and spawn.
    pub fn firmware_sim(&self) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_firmware-sim"));
        c.arg("--config").arg(&self.lab_path);
        c
    }
}

impl Drop for UdpLab {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}
