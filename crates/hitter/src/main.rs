//! `hitter`: the command-line program of hitter-rs.
//!
//! Exit codes: 0 success; 1 an error (bad input file, bad parameters, I/O);
//! 2 a usage error (unknown flag, missing argument), as printed by clap, and
//! `hitter plan --state` when no strike is possible.

mod ball_cmd;
mod bench_cmd;
mod plan_cmd;
mod plot;
mod policy_cmd;
mod sim_cmd;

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
    /// Strike planning: one ball state, or the rally state machine over a recording.
    Plan(plan_cmd::PlanArgs),
    /// Trained policies: inspect and validate an ONNX file, run it on observations.
    #[command(subcommand)]
    Policy(policy_cmd::PolicyCommand),
    /// The simulator: standing check, a ball alone in the world.
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
    /// Benchmarks of whole components on this machine.
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Ball(cmd) => ball_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::Plan(args) => plan_cmd::run(args),
        Command::Policy(cmd) => policy_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::Sim(cmd) => sim_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::Bench(cmd) => bench_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
    }
}

/// Rust ignores SIGPIPE, so printing into a closed pipe (`hitter ... | head`)
/// would panic; restore the default action so the process ends quietly instead.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called once at the start of main, before any thread exists;
    // setting a signal's disposition to SIG_DFL has no other preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(1)
        }
    }
}
