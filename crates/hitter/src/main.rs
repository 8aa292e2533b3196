//! `hitter`: the command-line program of hitter-rs.
//!
//! Exit codes: 0 success; 1 an error (bad input file, bad parameters, I/O);
//! 2 a usage error (unknown flag, missing argument, a number that is not a
//! finite number), as printed by clap; 3 `hitter plan --state` when no strike
//! is possible (the answer, not an error).

mod ball_cmd;
mod bench_cmd;
mod io_cmd;
mod plan_cmd;
mod policy_cmd;
mod robot_cmd;
mod sim_cmd;

/// `hitter plan --state`'s exit code when no strike is possible.
pub const EXIT_NO_STRIKE: u8 = 3;

/// A `--state x,y,z,vx,vy,vz` ball state (m, m/s) at t = 0.
pub fn parse_state(text: &str) -> anyhow::Result<ball_model::BallState> {
    ball_model::BallState::parse_xyz_vxyz(text).map_err(|e| anyhow::anyhow!("--state: {e}"))
}

/// A clap value parser for a number that must be finite (`nan`, `inf` and
/// `1e999` are usage errors, like `abc`).
pub fn finite_f64(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("{text:?} is not a finite number")),
        Err(e) => Err(format!("{text:?}: {e}")),
    }
}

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
    /// The simulator: HITTER's 26-ball protocol with planner and controller in
    /// the loop (no subcommand), or a check (stand, ball).
    Sim(sim_cmd::SimArgs),
    /// Process roles over iceoryx2 shared memory (run them together with `hitter run`).
    #[command(subcommand)]
    Node(io_cmd::NodeCommand),
    /// Start the roles as separate processes: recorded mocap, planner and recorder, or (`run sim`)
    /// the simulator, planner, controller and recorder; stop them cleanly on SIGINT/SIGTERM.
    Run(io_cmd::RunArgs),
    /// MCAP logs: convert a CSV, list topics.
    #[command(subcommand)]
    Log(io_cmd::LogCommand),
    /// Run the estimator and planner over a log's mocap frames in one process;
    /// check logged strike commands are reproduced bit for bit (exit 1 if not).
    Replay(io_cmd::ReplayArgs),
    /// Benchmarks of whole components on this machine.
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
    /// The Unitree G1 over DDS: check its low state (read-only), damp it.
    #[command(subcommand)]
    G1(robot_cmd::G1Command),
    /// Motion capture over OptiTrack NatNet: check a stream.
    #[command(subcommand)]
    Mocap(robot_cmd::MocapCommand),
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Ball(cmd) => ball_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::Plan(args) => plan_cmd::run(args),
        Command::Policy(cmd) => policy_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::Sim(cmd) => sim_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::Node(cmd) => io_cmd::run_node(cmd).map(|()| ExitCode::SUCCESS),
        Command::Run(args) => io_cmd::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Log(cmd) => io_cmd::run_log(cmd).map(|()| ExitCode::SUCCESS),
        Command::Replay(args) => io_cmd::replay(&args),
        Command::Bench(cmd) => bench_cmd::run(cmd).map(|()| ExitCode::SUCCESS),
        Command::G1(cmd) => robot_cmd::run_g1(cmd).map(|()| ExitCode::SUCCESS),
        Command::Mocap(cmd) => robot_cmd::run_mocap(cmd).map(|()| ExitCode::SUCCESS),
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

/// The error and its causes, `: `-separated; a cause whose text already
/// ends the message (library errors that print their source) is not repeated.
fn error_text(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        let cause = cause.to_string();
        if !text.ends_with(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = Cli::parse();
    if matches!(cli.command, Command::Node(_) | Command::Run(_)) {
        // Before any input is read: a signal must end a role cleanly from the start.
        mocap_io::transport::catch_termination_signals();
    }
    match run(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", error_text(&err));
            ExitCode::from(1)
        }
    }
}
