//! `hitter`: the command-line program of hitter-rs.
//!
//! Exit codes: 0 success; 1 an error (bad input file, bad parameters, I/O);
//! 2 a usage error (unknown flag, missing argument), as printed by clap.

mod ball_cmd;
mod plot;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// hitter-rs: a control runtime for humanoid table tennis (HITTER).
#[derive(Parser)]
#[command(name = "hitter", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Ball flight model: predict, fit parameters, evaluate on recordings.
    #[command(subcommand)]
    Ball(ball_cmd::BallCommand),
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Ball(cmd) => ball_cmd::run(cmd),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}
