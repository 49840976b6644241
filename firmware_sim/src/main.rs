//! `firmware-sim`: simulated quadrotors carrying a payload, speaking MAVLink like PX4 SITL.
//!
//! Parses the command line, loads the lab and simulator configurations, builds the scenario and
//! runs it in real time for `--duration` seconds or until stopped by Ctrl-C (SIGINT), SIGTERM or
//! SIGHUP, printing one status line per second and a closing report. A signal stops the run
//! cleanly: the loop finishes its tick, the report is printed and the exit status is success.

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use firmware_sim::mocap_server::natnet::NatNetServer;
use firmware_sim::mocap_server::{CaptureServer, ServedBodies, VrpnServer};
use firmware_sim::runner::{Endpoints, RunOptions, run_realtime};
use firmware_sim::{Scenario, Sim, SimConfig, VisionSource};
use nalgebra::Vector3;
use skyhook_core::cli::parse_points;
use skyhook_core::config::{Config, MocapSourceKind};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ScenarioArg {
    /// Armed and holding position, payload at rest under the vehicles; vision from the
    /// simulator's motion capture, the lab's origin set, linear motors (tests, stock tools).
    Hover,
    /// Disarmed in HOLD on the floor around the payload, cables slack; vision and origin
    /// from the ground station, non-linear motors with differing hover thrusts (as a lab starts).
    Ground,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum VisionArg {
    /// VISION ODOMETRY received on each vehicle's own link, as PX4 takes it.
    Link,
    /// The simulator's own motion capture, as if a bridge forwarded it.
    #[value(name = "self")]
    Mocap,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum MocapArg {
    /// ODOMETRY per body from system `mocap.system_id` to `mocap.listen`.
    Mavlink,
    /// OptiTrack Motive's NatNet on `mocap.natnet` (multicast or unicast).
    Natnet,
    /// A VRPN server on `mocap.vrpn.server`, one tracker per body.
    Vrpn,
}

#[derive(Parser)]
#[command(
    name = "firmware-sim",
    version,
    about = "Software-in-the-loop quadrotors, cables and payload speaking MAVLink like PX4 SITL"
)]
struct Cli {
    /// Lab configuration (TOML): payload, vehicles, network, motion capture.
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Simulator configuration (TOML, see config/sim.toml). Omitted: the built-in defaults.
    #[arg(long)]
    sim: Option<PathBuf>,
    /// Override one simulator setting, e.g. `--set autopilot.com_of_loss_t_s=0.5` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Number of vehicles.
    #[arg(long, default_value_t = 3)]
    vehicles: usize,
    /// How the run starts.
    #[arg(long, value_enum, default_value = "hover")]
    scenario: ScenarioArg,
    /// Where each vehicle's external vision comes from. Omitted: `self` for hover, `link` for
    /// ground.
    #[arg(long, value_enum)]
    vision: Option<VisionArg>,
    /// The protocol motion capture is served in. Omitted: the lab's `mocap.source`.
    #[arg(long, value_enum)]
    mocap: Option<MocapArg>,
    /// Vehicle positions in the world frame, z up (m): "x,y,z;x,y,z;x,y,z". Omitted: a hover
    /// configuration over the middle of the workspace with the payload at 1 m, or for ground
    /// the vehicles on the floor around the payload.
    #[arg(long, allow_hyphen_values = true)]
    robots: Option<String>,
    /// Initial yaw of the vehicles (rad).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw: f64,
    /// Fly without the payload and cables.
    #[arg(long)]
    no_payload: bool,
    /// Also send every vehicle's output to this address (e.g. QGroundControl: 127.0.0.1:14550).
    #[arg(long)]
    gcs: Option<SocketAddr>,
    /// Seed of the random processes.
    #[arg(long)]
    seed: Option<u64>,
    /// Stop after this many seconds (default: run until Ctrl-C, SIGTERM or SIGHUP).
    #[arg(long)]
    duration: Option<f64>,
    /// No status lines.
    #[arg(long)]
    quiet: bool,
}

fn run(cli: Cli) -> Result<()> {
    let lab = Config::load(&cli.config)
        .with_context(|| format!("argument `--config` ({})", cli.config.display()))?;
    let mut overrides = cli.overrides.clone();
    if let Some(g) = cli.gcs {
        overrides.push(format!("link.gcs_address=\"{g}\""));
    }
    if let Some(s) = cli.seed {
        overrides.push(format!("seed={s}"));
    }
    let cfg = match &cli.sim {
        Some(path) => SimConfig::load_with_overrides(path, &overrides)
            .with_context(|| format!("argument `--sim` ({})", path.display()))?,
        None => SimConfig::from_toml_with_overrides("", &overrides).context("argument `--set`")?,
    };
    if cli.vehicles == 0 || cli.vehicles > 254 {
        bail!("argument `--vehicles`: 1 to 254, got {}", cli.vehicles);
    }
    if let Some(d) = cli.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("argument `--duration`: must be a positive number of seconds, got {d}");
    }
    if !cli.yaw.is_finite() {
        bail!("argument `--yaw`: must be finite");
    }
    let robots = match &cli.robots {
        Some(text) => parse_points("--robots", text, cli.vehicles)?
            .into_iter()
            .map(Vector3::from)
            .collect(),
        None => match cli.scenario {
            ScenarioArg::Hover => Scenario::default_robots(&lab, cli.vehicles),
            ScenarioArg::Ground => Scenario::default_ground_robots(&lab, cli.vehicles),
        },
    };
    let mut scenario = match cli.scenario {
        ScenarioArg::Hover => Scenario::hover(robots),
        ScenarioArg::Ground => Scenario::ground(robots),
    };
    scenario.yaw_rad = cli.yaw;
    scenario.payload = !cli.no_payload;
    if let Some(v) = cli.vision {
        scenario.vision = match v {
            VisionArg::Link => VisionSource::Link,
            VisionArg::Mocap => VisionSource::Mocap,
        };
    }
    let mut sim = Sim::new(&lab, &cfg, &scenario).context("building the simulation")?;
    let endpoints = Endpoints::from_configs(&lab, &cfg, cli.vehicles);
    if !cli.quiet {
        let s = sim.settle_report();
        println!(
            "firmware-sim: {} vehicles, {:?} start, vision from {}, payload {} (settled in {:.1} s \
             simulated), physics {} Hz",
            cli.vehicles,
            cli.scenario,
            match sim.vision_source() {
                VisionSource::Link => "each vehicle's link",
                VisionSource::Mocap => "the simulator's motion capture",
            },
            if sim.payload().is_some() { "on" } else { "off" },
            s.time_s,
            cfg.physics.rate_hz
        );
        for (i, (bind, to)) in endpoints.vehicles.iter().enumerate() {
            println!(
                "  vehicle {} (system id {}): bound {bind}, sending to {to}{}",
                i,
                sim.system_id(i),
                endpoints
                    .gcs
                    .map(|g| format!(" and {g}"))
                    .unwrap_or_default()
            );
        }
        println!(
            "  motion capture (system id {}): sending to {}",
            lab.mocap.system_id, endpoints.mocap_to
        );
    }
    let protocol = cli.mocap.unwrap_or(match lab.mocap.source {
        MocapSourceKind::Mavlink => MocapArg::Mavlink,
        MocapSourceKind::Natnet => MocapArg::Natnet,
        MocapSourceKind::Vrpn => MocapArg::Vrpn,
    });
    let names = lab.mocap_body_names_for(sim.vehicle_count());
    let bodies = ServedBodies {
        names: names
            .robots
            .into_iter()
            .chain(sim.payload().is_some().then_some(names.payload))
            .collect(),
        up_axis: lab.mocap.up_axis,
    };
    let mut server = mocap_server(protocol, &lab, &cfg, bodies)?;
    if !cli.quiet
        && let Some(s) = &server
    {
        println!("  motion capture served: {}", s.describe());
    }
    let options = RunOptions {
        duration_s: cli.duration,
        status_period_s: if cli.quiet { 0.0 } else { 1.0 },
        ..RunOptions::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let on_signal = Arc::clone(&stop);
    ctrlc::set_handler(move || on_signal.store(true, Ordering::Relaxed))
        .context("installing the Ctrl-C / SIGTERM handler")?;
    let report = run_realtime(
        &mut sim,
        &endpoints,
        &options,
        &stop,
        server.as_deref_mut(),
        |line| println!("{line}"),
    )?;
    if !cli.quiet {
        println!(
            "firmware-sim: stopped at t={:.1} s; {} datagrams received, {} sent, {} send errors",
            sim.time_s(),
            report.received,
            report.sent,
            report.send_errors
        );
    }
    Ok(())
}

/// The server of `protocol`, bound where the lab's configuration says its clients find it;
/// `None` for MAVLink, which the runner sends itself.
fn mocap_server(
    protocol: MocapArg,
    lab: &Config,
    cfg: &SimConfig,
    bodies: ServedBodies,
) -> Result<Option<Box<dyn CaptureServer>>> {
    match protocol {
        MocapArg::Mavlink => Ok(None),
        MocapArg::Natnet => {
            let server = NatNetServer::bind(&lab.mocap.natnet, cfg.mocap.natnet_version, bodies)
                .context("argument `--mocap natnet`: starting the NatNet server")?;
            Ok(Some(Box::new(server)))
        }
        MocapArg::Vrpn => {
            let addr = lab.mocap.vrpn.server;
            let server = VrpnServer::bind(addr, bodies)
                .with_context(|| format!("mocap.vrpn.server: binding {addr} (TCP and UDP)"))?;
            Ok(Some(Box::new(server)))
        }
    }
}

/// With `FIRMWARE_SIM_DIE_WITH_PARENT` ([`skyhook_core::cli::DIE_WITH_PARENT_ENV`]) set to the
/// parent's process id, the kernel sends this process SIGTERM (its clean stop) when the parent
/// dies, even by SIGKILL, so that a killed `skyhook demo` leaves no simulator holding the vehicle
/// ports (`PR_SET_PDEATHSIG`, prctl(2)). Linux only; a no-op elsewhere.
#[cfg(target_os = "linux")]
fn die_with_parent() -> Result<()> {
    use skyhook_core::cli::DIE_WITH_PARENT_ENV;
    let Some(value) = std::env::var_os(DIE_WITH_PARENT_ENV) else {
        return Ok(());
    };
    let parent: libc::pid_t = value
        .to_str()
        .and_then(|v| v.trim().parse().ok())
        .with_context(|| {
            format!("environment {DIE_WITH_PARENT_ENV}: not a process id: {value:?}")
        })?;
    // SAFETY: PR_SET_PDEATHSIG takes a signal number and changes only this process's own
    // parent-death signal; getppid has no preconditions.
    let (set, now) = unsafe {
        (
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong),
            libc::getppid(),
        )
    };
    if set != 0 {
        bail!(
            "prctl(PR_SET_PDEATHSIG): {}",
            std::io::Error::last_os_error()
        );
    }
    // The parent died before the prctl: this process was re-parented and no signal will come.
    if now != parent {
        bail!("the parent process {parent} is gone ({DIE_WITH_PARENT_ENV})");
    }
    Ok(())
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent() -> Result<()> {
    Ok(())
}

fn main() -> ExitCode {
    if let Err(e) = die_with_parent() {
        eprintln!("firmware-sim: error: {e:#}");
        return ExitCode::FAILURE;
    }
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("firmware-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
