//! The `skyhook` command line: parse arguments, load the config, call the library, print JSON.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use skyhook::cli::{parse_numbers, parse_points};
use skyhook::config::Config;
use skyhook::mechanics::{DirectSolver, EulerPose, Payload};
use skyhook::solve::{self, DirectRequest, InverseRequest};
use std::path::PathBuf;
use std::process::ExitCode;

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
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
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
