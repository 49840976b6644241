//! The `skyhook` command line: parse arguments, load the config, call the library, print JSON.

use anyhow::{Context, Result};
use clap::{ArgGroup, Args, Parser, Subcommand, ValueEnum};
use skyhook::cli::{parse_numbers, parse_points};
use skyhook::config::Config;
use skyhook::gateway::mission::MissionControl;
use skyhook::mechanics::{DirectSolver, EulerPose, Payload};
use skyhook::planning::{self, Metric, PlanOptions, Trajectory};
use skyhook::solve::{self, DirectRequest, InverseRequest};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "skyhook",
    version,
    about = "Ground station for cable-suspended payloads carried by quadrotor teams"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve the mechanics once and print the answer as JSON.
    Solve {
        #[command(subcommand)]
        problem: Problem,
    },
    /// Plan robot configurations for a payload trajectory and print the plan as JSON.
    #[command(group(ArgGroup::new("input").required(true).args(["trajectory", "example"])))]
    Plan {
        /// Configuration file (TOML).
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Trajectory file (JSON: {"waypoints": [{"pose": {...}}, ...]}).
        #[arg(long)]
        trajectory: Option<PathBuf>,
        /// A built-in trajectory: circle, line or rotate120.
        #[arg(long)]
        example: Option<String>,
        /// Quality measure: distance (short robot paths) or frequency (stiff equilibria).
        #[arg(long, value_enum)]
        metric: MetricArg,
        /// Samples per waypoint (default: planner.samples of the config).
        #[arg(long, allow_hyphen_values = true, value_parser = clap::value_parser!(u64).range(1..=planning::MAX_SAMPLES as u64))]
        samples: Option<u64>,
        /// Sampler seed (default: planner.seed of the config).
        #[arg(long, allow_hyphen_values = true)]
        seed: Option<u64>,
    },
    /// The whole system on this machine: the simulator (three vehicles, cables, payload) as a
    /// separate process over MAVLink/UDP, the gateway, the API and dashboard; plans and flies
    /// the paper's circle and prints its Table 1. Keeps serving the dashboard until Ctrl-C
    /// unless --exit-after.
    Demo(DemoArgs),
    /// Fly the paper's experiments in lockstep (Table 1 over seeds 1..=N, Fig. 5, Fig. 6, the
    /// frequency check) and write DIR/report.html and DIR/report.json.
    Report(ReportArgs),
    /// Serve the operator API and dashboard, flying missions over MAVLink/UDP until Ctrl-C or
    /// SIGTERM. Prints the URL it serves on.
    Serve {
        /// Configuration file (TOML).
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Address to serve on (default: api.bind of the config, 127.0.0.1:8080).
        #[arg(long)]
        bind: Option<SocketAddr>,
        /// Directory of the persistent store (default: api.data_dir of the config).
        #[arg(long)]
        data_dir: Option<PathBuf>,
    },
    /// API tokens: make a new one, or hash one you have, for `[[api.tokens]]`.
    Token {
        #[command(subcommand)]
        action: TokenAction,
    },
    /// The vision bridge: motion capture to the vehicles as their external vision, from a
    /// process of its own (`[bridge]` of the config), until SIGINT, SIGTERM or SIGHUP.
    /// `skyhook serve` starts it when `bridge.enabled`; run it yourself under a service manager
    /// to keep it apart from the station's life entirely.
    Bridge {
        /// Configuration file (TOML).
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Directory of its lock file, bridge.lock (default: api.data_dir of the config).
        #[arg(long)]
        data_dir: Option<PathBuf>,
    },
}

/// `--metric` values.
#[derive(Clone, Copy, ValueEnum)]
enum MetricArg {
    Distance,
    Frequency,
}

impl From<MetricArg> for Metric {
    fn from(m: MetricArg) -> Metric {
        match m {
            MetricArg::Distance => Metric::Distance,
            MetricArg::Frequency => Metric::Frequency,
        }
    }
}

/// `--start` values of the demo.
#[derive(Clone, Copy, ValueEnum)]
enum StartArg {
    Ground,
    Hover,
}

impl From<StartArg> for skyhook::config::MissionStart {
    fn from(s: StartArg) -> Self {
        match s {
            StartArg::Ground => skyhook::config::MissionStart::Ground,
            StartArg::Hover => skyhook::config::MissionStart::Hover,
        }
    }
}

/// `--example` values of the demo.
#[derive(Clone, Copy, ValueEnum)]
enum ExampleArg {
    Circle,
    Line,
    Rotate120,
}

impl ExampleArg {
    fn name(self) -> &'static str {
        match self {
            ExampleArg::Circle => "circle",
            ExampleArg::Line => "line",
            ExampleArg::Rotate120 => "rotate120",
        }
    }
}

#[derive(Subcommand)]
enum TokenAction {
    /// Print a new random token (256 bits) and the `[[api.tokens]]` table holding its hash.
    /// Give the token to its holder; only the hash goes in the configuration.
    New {
        /// The token's name (the audit trail's actor): letters, digits, `-`, `_`.
        #[arg(long)]
        name: String,
        /// Its roles: observer, operator, safety (comma-separated).
        #[arg(long, value_enum, value_delimiter = ',', default_value = "observer")]
        roles: Vec<RoleArg>,
    },
    /// Print the `sha256:` hash of a token read from standard input (one line).
    Hash,
}

/// `--roles` values.
#[derive(Clone, Copy, ValueEnum)]
enum RoleArg {
    Observer,
    Operator,
    Safety,
}

impl From<RoleArg> for skyhook::config::Role {
    fn from(r: RoleArg) -> Self {
        match r {
            RoleArg::Observer => skyhook::config::Role::Observer,
            RoleArg::Operator => skyhook::config::Role::Operator,
            RoleArg::Safety => skyhook::config::Role::Safety,
        }
    }
}

/// `skyhook token ...`.
fn token(action: TokenAction) -> anyhow::Result<()> {
    match action {
        TokenAction::New { name, roles } => {
            let roles: Vec<skyhook::config::Role> = roles.into_iter().map(Into::into).collect();
            let entry = skyhook::config::ApiToken {
                name,
                roles,
                hash: String::new(),
            };
            let secret = skyhook::api::generate_token().context("no randomness")?;
            let entry = skyhook::config::ApiToken {
                hash: skyhook::api::hash_token(&secret),
                ..entry
            };
            skyhook::config::check_tokens(std::slice::from_ref(&entry), "--name/--roles")?;
            let roles: Vec<String> = entry
                .roles
                .iter()
                .map(|r| format!("\"{}\"", r.name()))
                .collect();
            println!("token: {secret}");
            println!();
            println!("[[api.tokens]]");
            println!("name = \"{}\"", entry.name);
            println!("roles = [{}]", roles.join(", "));
            println!("hash = \"{}\"", entry.hash);
            Ok(())
        }
        TokenAction::Hash => {
            let mut line = String::new();
            std::io::stdin()
                .read_line(&mut line)
                .context("standard input")?;
            let token = line.trim_end_matches(['\r', '\n']);
            anyhow::ensure!(!token.is_empty(), "standard input: no token");
            println!("{}", skyhook::api::hash_token(token));
            Ok(())
        }
    }
}

#[derive(Subcommand)]
enum Problem {
    /// Direct problem: where does the payload hang for these robot positions?
    Direct {
        /// Configuration file (TOML).
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Robot positions in the world frame (m): "x,y,z;x,y,z;x,y,z".
        #[arg(long, allow_hyphen_values = true)]
        robots: String,
    },
    /// Inverse problem: where must the robots be to hold this payload pose?
    Inverse {
        /// Configuration file (TOML).
        #[arg(long, default_value = "config/default.toml")]
        config: PathBuf,
        /// Payload pose: "x,y,z,roll,pitch,yaw" (m, rad).
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Free parameters (x1^, y1^, y2^): "x1,y1,y2".
        #[arg(long, allow_hyphen_values = true)]
        params: String,
    },
}

fn load_config(path: &PathBuf) -> Result<Config> {
    Config::load(path).with_context(|| format!("argument `--config` ({})", path.display()))
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    println!("{}", serde_json::to_string_pretty(value)?);
    Ok(())
}

/// Logs to stderr; `RUST_LOG` selects (default: `default_level`).
fn init_tracing(default_level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// `skyhook serve`: the gateway on its own thread, the API on tokio, until a signal.
fn serve(config_path: PathBuf, bind: Option<SocketAddr>, data_dir: Option<PathBuf>) -> Result<()> {
    use skyhook::bridge::process::keep_running;
    let mut config = load_config(&config_path)?;
    if let Some(bind) = bind {
        config.api.bind = bind;
    }
    if let Some(dir) = data_dir {
        config.api.data_dir = dir.display().to_string();
    }
    config
        .validate()
        .context("arguments `--bind` / `--data-dir`")?;
    init_tracing("info");
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    // Registered before anything is started: a signal during the start-up (the bridge, the
    // gateway, the store) is kept and ends the station through the clean stop below, instead
    // of killing it with the bridge left behind.
    let mut signals = {
        let _runtime = runtime.enter();
        skyhook::api::StopSignals::register()
            .context("installing the SIGINT / SIGTERM / SIGHUP handlers")?
    };
    let bridge = match config.bridge.enabled {
        true => Some(ensure_bridge(&config_path, &config)?),
        false => None,
    };
    let config = Arc::new(config);
    let (gateway, thread) = match skyhook::gateway::runtime::start_udp(config.clone()) {
        Ok(started) => started,
        Err(e) => {
            if let Some((bridge, how)) = bridge {
                stop_bridge(bridge, keep_running(how, None));
            }
            return Err(anyhow::Error::new(e).context(
                "starting the gateway (network.vehicles[].listen, mocap.listen or bridge.station_mocap)",
            ));
        }
    };
    let control: Arc<dyn MissionControl> = Arc::new(gateway.clone());
    let served = runtime.block_on(async {
        let server = skyhook::api::start(config, control.clone()).await?;
        println!("serving on http://{}/", server.local_addr());
        server
            .run_until(async move {
                let signal = signals.wait().await;
                tracing::info!("{signal}: stopping");
            })
            .await
    });
    let telemetry = control.telemetry();
    gateway.stop();
    let _ = thread.join();
    if let Some((bridge, how)) = bridge {
        stop_bridge(bridge, keep_running(how, Some(&telemetry.vehicles)));
    }
    Ok(served?)
}

/// The vision bridge for `serve`: the one already running for the data directory, or a new
/// one in a process group of its own.
fn ensure_bridge(
    config_path: &std::path::Path,
    config: &skyhook::config::Config,
) -> Result<(
    skyhook::bridge::process::BridgeProcess,
    skyhook::bridge::process::Attach,
)> {
    use skyhook::bridge::process::{Attach, ensure};
    let program = std::env::current_exe().context("finding the skyhook executable")?;
    let data_dir = PathBuf::from(&config.api.data_dir);
    let (bridge, how) = ensure(&program, config_path, &data_dir, Duration::from_secs(10))
        .context("bridge.enabled")?;
    match how {
        Attach::Started => tracing::info!(pid = bridge.pid(), "started the vision bridge"),
        Attach::Attached => {
            tracing::warn!(
                pid = bridge.pid(),
                "re-attached to the running vision bridge"
            )
        }
    }
    Ok((bridge, how))
}

/// At the station's stop: the bridge stops too unless it is to `keep` running (a vehicle may
/// be flying on its vision: [`skyhook::bridge::process::keep_running`]).
fn stop_bridge(bridge: skyhook::bridge::process::BridgeProcess, keep: bool) {
    let pid = bridge.pid();
    if keep {
        tracing::warn!(
            pid,
            "a vehicle may be flying on its vision: the bridge keeps running"
        );
        return;
    }
    match bridge.stop(Duration::from_secs(5)) {
        Ok(()) => tracing::info!(pid, "stopped the vision bridge"),
        Err(e) => tracing::warn!(pid, "the vision bridge: {e}"),
    }
}

/// `skyhook bridge`: the vision bridge on the wall clock until a signal, holding its lock.
fn bridge(config_path: PathBuf, data_dir: Option<PathBuf>) -> Result<()> {
    let mut config = load_config(&config_path)?;
    if let Some(dir) = data_dir {
        config.api.data_dir = dir.display().to_string();
    }
    config.validate().context("argument `--data-dir`")?;
    init_tracing("info");
    let lock =
        skyhook::bridge::process::BridgeLock::acquire(std::path::Path::new(&config.api.data_dir))?;
    let mut bridge = skyhook::bridge::Bridge::bind_udp(&config)?;
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let on_signal = Arc::clone(&stop);
    ctrlc::set_handler(move || on_signal.store(true, std::sync::atomic::Ordering::Relaxed))
        .context("installing the SIGINT / SIGTERM / SIGHUP handler")?;
    tracing::info!(
        pid = std::process::id(),
        lock = %lock.path().display(),
        mocap = %config.mocap.listen,
        relay = %config.bridge.station_mocap,
        "vision bridge running"
    );
    let clock: Arc<dyn skyhook::gateway::clock::Clock> =
        Arc::new(skyhook::gateway::clock::WallClock::new());
    skyhook::bridge::run(
        &mut bridge,
        clock,
        &stop,
        10.0,
        |line| tracing::info!("{line}"),
        |vehicle, event| match event.is_warning() {
            true => tracing::warn!(vehicle = vehicle + 1, "{event}"),
            false => tracing::info!(vehicle = vehicle + 1, "{event}"),
        },
    );
    tracing::info!("{}; stopped", bridge.status_line());
    drop(lock);
    Ok(())
}

/// Options of `skyhook demo`.
#[derive(Args)]
struct DemoArgs {
    /// Configuration file (TOML).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// Simulator settings (TOML): the lab's realism by default.
    #[arg(long, default_value = "config/sim-lab.toml")]
    sim: PathBuf,
    /// The trajectory to fly.
    #[arg(long, value_enum, default_value = "circle")]
    example: ExampleArg,
    /// Planning quality measure.
    #[arg(long, value_enum, default_value = "distance")]
    metric: MetricArg,
    /// How the team starts: on the floor (the mission from the ground to the ground) or
    /// hovering at the plan's first configuration.
    #[arg(long, value_enum, default_value = "ground")]
    start: StartArg,
    /// Exit when the mission ends instead of serving the dashboard.
    #[arg(long)]
    exit_after: bool,
    /// Print the summary as one JSON object on stdout (progress goes to stderr).
    #[arg(long)]
    json: bool,
    /// Address to serve the API and dashboard on (default: api.bind of the config).
    #[arg(long)]
    bind: Option<SocketAddr>,
    /// Directory of the persistent store (default: api.data_dir of the config).
    #[arg(long)]
    data_dir: Option<PathBuf>,
    /// The protocol motion capture comes in, the simulator serving it and the station reading
    /// it (default: mocap.source of the config): MAVLink ODOMETRY, OptiTrack NatNet or VRPN.
    #[arg(long, value_enum)]
    mocap: Option<MocapArg>,
}

/// `--mocap` values of the demo.
#[derive(Clone, Copy, ValueEnum)]
enum MocapArg {
    Mavlink,
    Natnet,
    Vrpn,
}

impl From<MocapArg> for skyhook::config::MocapSourceKind {
    fn from(m: MocapArg) -> Self {
        match m {
            MocapArg::Mavlink => skyhook::config::MocapSourceKind::Mavlink,
            MocapArg::Natnet => skyhook::config::MocapSourceKind::Natnet,
            MocapArg::Vrpn => skyhook::config::MocapSourceKind::Vrpn,
        }
    }
}

/// Options of `skyhook report`.
#[derive(Args)]
struct ReportArgs {
    /// Configuration file (TOML).
    #[arg(long, default_value = "config/default.toml")]
    config: PathBuf,
    /// The lab's realism for Table 1 and Fig. 6 (simulator settings, TOML).
    #[arg(long, default_value = "config/sim-lab.toml")]
    sim: PathBuf,
    /// Directory to write report.html and report.json into.
    #[arg(long)]
    out: PathBuf,
    /// Print report.json on stdout too.
    #[arg(long)]
    json: bool,
    /// Table 1 trials (simulator seeds 1..=N).
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u64).range(1..=64))]
    trials: u64,
    /// Fig. 5's impulse (N s).
    #[arg(long, default_value_t = skyhook::report::DEFAULT_IMPULSE_N_S, allow_hyphen_values = true)]
    impulse: f64,
}

/// The progress bar of `skyhook report` (simulated seconds flown, on stderr).
struct Bar(indicatif::ProgressBar);

impl skyhook::report::Progress for Bar {
    fn planned(&self, total_s: u64) {
        self.0.set_length(total_s);
    }
    fn flown(&self, seconds: u64) {
        self.0.inc(seconds);
    }
    fn finished(&self, what: &str) {
        self.0.println(format!("done: {what}"));
    }
}

/// Plans with a progress bar on stderr when stderr is a terminal (poses screened, then the
/// search), silently otherwise.
fn plan_with_bar(
    config: &skyhook::config::Config,
    trajectory: &Trajectory,
    options: &PlanOptions,
) -> Result<planning::Plan> {
    use std::io::IsTerminal;
    let planner = planning::Planner::new(config);
    let never = std::sync::atomic::AtomicBool::new(false);
    if !std::io::stderr().is_terminal() {
        return Ok(planner.plan(trajectory, options)?);
    }
    const STEPS: u64 = 1000;
    let bar = indicatif::ProgressBar::new(STEPS);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent}% planned")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    let mut progress = |fraction: f64| bar.set_position((fraction * STEPS as f64).round() as u64);
    let planned = planner.plan_with(trajectory, options, &mut progress, &never);
    bar.finish_and_clear();
    Ok(planned?)
}

/// `skyhook report`: see [`skyhook::report`].
fn report(args: ReportArgs) -> Result<()> {
    let config = load_config(&args.config)?;
    let lab_sim = firmware_sim::SimConfig::load(&args.sim)
        .with_context(|| format!("argument `--sim` ({})", args.sim.display()))?;
    if !(args.impulse.is_finite() && args.impulse >= 0.0) {
        anyhow::bail!(
            "argument `--impulse`: must be a finite number >= 0 N s, got {}",
            args.impulse
        );
    }
    let scratch = std::env::temp_dir().join(format!("skyhook-report-{}", std::process::id()));
    let options = skyhook::report::ReportOptions {
        trials: usize::try_from(args.trials).context("argument `--trials`")?,
        lab_sim,
        impulse_n_s: args.impulse,
        scratch_dir: scratch.display().to_string(),
    };
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} simulated s ({eta} left)",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    let started = std::time::Instant::now();
    let rep = skyhook::report::run(&config, &options, &Bar(bar.clone()));
    bar.finish_and_clear();
    std::fs::remove_dir_all(&scratch).ok();
    let rep = rep?;
    let json = skyhook::report::write(&args.out, &rep, &config)
        .with_context(|| format!("argument `--out` ({})", args.out.display()))?;
    eprintln!(
        "wrote {0}/report.html and {0}/report.json in {1:.1} s",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    if args.json {
        println!("{json}");
    }
    Ok(())
}

/// `skyhook demo`: see [`skyhook::demo`].
fn demo(args: DemoArgs) -> Result<()> {
    let mut config = load_config(&args.config)?;
    if let Some(bind) = args.bind {
        config.api.bind = bind;
    }
    if let Some(dir) = &args.data_dir {
        config.api.data_dir = dir.display().to_string();
    }
    if let Some(m) = args.mocap {
        config.mocap.source = m.into();
    }
    config
        .validate()
        .context("arguments `--bind` / `--data-dir` / `--mocap`")?;
    if !args.sim.exists() {
        anyhow::bail!("argument `--sim` ({}): no such file", args.sim.display());
    }
    // The demo narrates itself; the gateway's and the API's own logs only when asked for.
    init_tracing("warn");
    let options = skyhook::demo::DemoOptions {
        example: args.example.name().to_string(),
        metric: Metric::from(args.metric),
        sim_config: Some(args.sim.clone()),
        sim_binary: None,
        connect_timeout_s: 30.0,
        start: args.start.into(),
    };
    let json = args.json;
    let say = move |line: &str| {
        if json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    };
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async {
        // Registered before the simulator starts: a signal at any point ends the demo through
        // its destructors, which stop and reap the simulator (no orphan holds the ports).
        let mut signals = skyhook::api::StopSignals::register()
            .context("installing the SIGINT / SIGTERM / SIGHUP handlers")?;
        let demo = tokio::select! {
            demo = skyhook::demo::run(config, &args.config, options, say) => demo?,
            signal = signals.wait() => {
                anyhow::bail!("stopped by {signal} before the mission ended; the simulator was stopped")
            }
        };
        if json {
            println!("{}", serde_json::to_string_pretty(&demo.summary)?);
        } else {
            println!("\n{}", demo.summary.table());
        }
        if !args.exit_after {
            say(&format!(
                "serving the dashboard at {} until Ctrl-C (the vehicles hold)",
                demo.summary.dashboard
            ));
            signals.wait().await;
        }
        let completed = demo.summary.phase == skyhook::gateway::mission::MissionPhase::Completed;
        demo.shutdown().await?;
        anyhow::ensure!(completed, "the mission did not complete");
        Ok(())
    })
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Solve { problem } => match problem {
            Problem::Direct { config, robots } => {
                let robots = parse_points("--robots", &robots, 3)?;
                let config = load_config(&config)?;
                let mut solver = DirectSolver::new(&Payload::from_config(&config.payload));
                let req = DirectRequest {
                    robots: [robots[0], robots[1], robots[2]],
                };
                print_json(&solve::direct(&mut solver, &req)?)
            }
            Problem::Inverse {
                config,
                pose,
                params,
            } => {
                let p = parse_numbers("--pose", &pose, 6)?;
                let q = parse_numbers("--params", &params, 3)?;
                let config = load_config(&config)?;
                let req = InverseRequest {
                    pose: EulerPose {
                        position: [p[0], p[1], p[2]],
                        roll: p[3],
                        pitch: p[4],
                        yaw: p[5],
                    },
                    params: [q[0], q[1], q[2]],
                };
                print_json(&solve::inverse(&config, &req)?)
            }
        },
        Command::Plan {
            config,
            trajectory,
            example,
            metric,
            samples,
            seed,
        } => {
            let config = load_config(&config)?;
            let trajectory = match (trajectory, example) {
                (Some(path), _) => {
                    let arg = || format!("argument `--trajectory` ({})", path.display());
                    let text = std::fs::read_to_string(&path).with_context(arg)?;
                    Trajectory::from_json_str(&text).with_context(arg)?
                }
                (None, Some(name)) => Trajectory::example(&name).context("argument `--example`")?,
                (None, None) => unreachable!("clap requires --trajectory or --example"),
            };
            let mut options = PlanOptions::from_config(&config.planner, metric.into());
            if let Some(n) = samples {
                // Range-checked by clap against MAX_SAMPLES, so it fits.
                options.samples = usize::try_from(n).context("argument `--samples`")?;
            }
            options.seed = seed.unwrap_or(options.seed);
            print_json(&plan_with_bar(&config, &trajectory, &options)?)
        }
        Command::Serve {
            config,
            bind,
            data_dir,
        } => serve(config, bind, data_dir),
        Command::Bridge { config, data_dir } => bridge(config, data_dir),
        Command::Token { action } => token(action),
        Command::Demo(args) => demo(args),
        Command::Report(args) => report(args),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            // One line naming the argument: clap's message up to its usage hint, joined.
            let text = e.render().to_string();
            let msg: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.is_empty())
                .collect();
            eprintln!("{}", msg.join(" "));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the context chain joined.
            let msg = e
                .chain()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(": ");
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}
