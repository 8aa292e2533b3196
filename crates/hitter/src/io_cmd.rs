//! Process roles over iceoryx2 (`hitter node ...`, `hitter run`), MCAP
//! conversion (`hitter log ...`) and deterministic replay (`hitter replay`):
//! the options, and calls into the `runtime` and `rehearsal` crates.

use crate::sim_cmd::{ControllerArgs, ProtocolArgs, ReportArgs};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use mocap_io::{BusSettings, Log, Recorder};
use planner::PlannerConfig;
use rehearsal::{Rehearsal, RemoteSettings};
use runtime::{ReplayConfig, SceneWriter, Supervisor};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Duration;

#[derive(Subcommand)]
pub enum NodeCommand {
    /// Publish recorded mocap frames (`t,x,y,z` CSV or an MCAP log) on `hitter/mocap`.
    Mocap(MocapNodeArgs),
    /// Estimator + strike planner: `hitter/mocap` in, `hitter/estimate` and `hitter/strike` out.
    Planner(PlannerNodeArgs),
    /// Write every topic to an MCAP log until the sources finish or SIGINT/SIGTERM.
    Recorder(RecorderNodeArgs),
    /// The simulator playing HITTER's protocol (the options of `hitter sim`):
    /// publishes mocap and robot state, waits in lock-step for the planner's
    /// strike command per frame and the controller's joint command per
    /// control tick; prints the session's report.
    Sim(SimNodeArgs),
    /// The striking controller (or a trained policy): `hitter/robot_state`
    /// and `hitter/strike` in, `hitter/joint_cmd` out.
    Controller(ControllerNodeArgs),
    /// The robot bridge: `rt/lowstate` -> `hitter/robot_state`,
    /// `hitter/joint_cmd` -> safety layer -> `rt/lowcmd` (or `rt/arm_sdk`
    /// and `sport` SetVelocity) at 500 Hz.
    Bridge(crate::robot_cmd::BridgeArgs),
    /// The NatNet (OptiTrack Motive) client: frames in, the ball picked among
    /// the unlabeled markers, the base from a named rigid body, in the table
    /// frame, on `hitter/mocap`.
    Natnet(crate::robot_cmd::NatNetNodeArgs),
}

#[derive(Args)]
pub struct MocapNodeArgs {
    /// A `t,x,y,z` CSV (the contract of `hitter ball predict`) or an MCAP log with `hitter/mocap`.
    #[arg(long, value_name = "FILE")]
    from: PathBuf,
    /// Replay speed: 1 real time, 10 ten times faster, 0 as fast as the readers take it.
    #[arg(long, default_value_t = 1.0, value_parser = crate::finite_f64)]
    speed: f64,
    /// Wait (up to 10 s) until this many subscribers listen before sending.
    #[arg(long, default_value_t = 0)]
    wait_subscribers: usize,
}

#[derive(Args)]
pub struct PlannerNodeArgs {
    /// Planner configuration (TOML, see `hitter plan --config`).
    #[arg(long, value_name = "C.toml", conflicts_with = "settings")]
    config: Option<PathBuf>,
    /// Take the planner configuration from rehearsal settings (JSON, written
    /// by `hitter run sim`).
    #[arg(long, value_name = "FILE")]
    settings: Option<PathBuf>,
    /// Answer each frame at once with an empty strike command, without planning
    /// (for measuring the transport alone, `hitter bench ipc`).
    #[arg(long)]
    echo: bool,
    /// Busy-poll the mocap topic instead of sleeping until woken: the lowest
    /// latency, at the price of one core kept at 100%.
    #[arg(long)]
    poll: bool,
}

#[derive(Args)]
pub struct RecorderNodeArgs {
    /// Output MCAP file.
    #[arg(long, value_name = "OUT.mcap")]
    output: PathBuf,
    /// Report a planner silent this long while mocap flows, ms.
    #[arg(long, default_value_t = 100)]
    gap_ms: u64,
    /// The planner's configuration (TOML), stored in the log as a
    /// `planner_config` note so `hitter replay` plans as the planner did.
    #[arg(long, value_name = "C.toml", conflicts_with = "settings")]
    planner_config: Option<PathBuf>,
    /// Take the planner configuration for that note from rehearsal settings
    /// (JSON, written by `hitter run sim`).
    #[arg(long, value_name = "FILE")]
    settings: Option<PathBuf>,
}

#[derive(Subcommand)]
pub enum LogCommand {
    /// Convert a `t,x,y,z` CSV into an MCAP log of `hitter/mocap` frames (plus the 3-D scene).
    FromCsv {
        /// Input CSV.
        input: PathBuf,
        /// Output MCAP.
        output: PathBuf,
    },
    /// Topics and message counts of an MCAP log.
    Info {
        /// The log.
        log: PathBuf,
    },
}

/// `hitter run`: recorded mocap through planner and recorder (no
/// subcommand), or `hitter run sim`.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct RunArgs {
    #[command(subcommand)]
    command: Option<RunCommand>,
    #[command(flatten)]
    replay: RunReplayArgs,
}

#[derive(Subcommand)]
pub enum RunCommand {
    /// Rehearse in the simulator: `hitter node sim`, `node planner`, `node
    /// controller` (and `node recorder` with --output) as separate processes
    /// in lock-step. Prints the report `hitter sim` prints for the same
    /// options, ball for ball.
    Sim(RunSimArgs),
    /// The whole stack on a real G1 (or `hitter sim serve`): `hitter node
    /// natnet`, `node planner`, `node controller` (free-running at its
    /// rate), `node bridge` (DDS, through the safety layer) and, with
    /// --output, `node recorder`; SIGINT/SIGTERM ramps the robot to damping.
    Robot(crate::robot_cmd::RunRobotArgs),
}

#[derive(Args)]
pub struct RunReplayArgs {
    /// Mocap source (CSV or MCAP), as for `hitter node mocap --from`.
    #[arg(long, value_name = "FILE", required = true)]
    from: Option<PathBuf>,
    /// Output MCAP log.
    #[arg(long, value_name = "OUT.mcap", required = true)]
    output: Option<PathBuf>,
    /// Replay speed (0: as fast as possible).
    #[arg(long, default_value_t = 1.0, value_parser = crate::finite_f64)]
    speed: f64,
    /// Planner configuration.
    #[arg(long, value_name = "C.toml")]
    config: Option<PathBuf>,
    /// iceoryx2 root directory shared by the processes (default: a fresh one per run).
    #[arg(long, value_name = "DIR")]
    ipc_root: Option<PathBuf>,
}

#[derive(Args)]
pub struct RunSimArgs {
    #[command(flatten)]
    protocol: crate::sim_cmd::ProtocolArgs,
    #[command(flatten)]
    report: crate::sim_cmd::ReportArgs,
    /// Record every topic and the Foxglove scene to MCAP (a recorder process).
    #[arg(long, value_name = "OUT.mcap")]
    output: Option<PathBuf>,
    /// iceoryx2 root directory shared by the processes (default: a fresh one per run).
    #[arg(long, value_name = "DIR")]
    ipc_root: Option<PathBuf>,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The log to replay (its `hitter/mocap` frames are the input).
    log: PathBuf,
    /// Write the replay's outputs (mocap, estimates, strike commands, 3-D scene) here.
    #[arg(long, value_name = "OUT.mcap")]
    output: Option<PathBuf>,
    /// Planner configuration. Default: the one the log recorded (a
    /// `planner_config` note, written by `hitter sim --log`), else the defaults.
    #[arg(long, value_name = "C.toml")]
    config: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct SimNodeArgs {
    #[command(flatten)]
    protocol: ProtocolArgs,
    #[command(flatten)]
    report: ReportArgs,
    /// Take the protocol and the controller from this file (JSON, written by
    /// `hitter run sim`) instead of the options above.
    #[arg(long, value_name = "FILE")]
    settings: Option<PathBuf>,
    /// Wait (up to 10 s) until this many subscribers listen on `hitter/mocap`
    /// (the planner, and the recorder when one runs) before the first serve.
    #[arg(long, default_value_t = 1)]
    wait_subscribers: usize,
    /// Longest wait for the planner's or the controller's answer, s.
    #[arg(long, default_value_t = 10.0, value_parser = crate::finite_f64)]
    reply_timeout: f64,
    /// Longest wait for the planner and the controller to connect, s.
    #[arg(long, default_value_t = 10.0, value_parser = crate::finite_f64)]
    connect_timeout: f64,
}

#[derive(Args)]
pub struct ControllerNodeArgs {
    #[command(flatten)]
    controller: ControllerArgs,
    /// Take the controller from this file (JSON, written by `hitter run sim`)
    /// instead of the options above.
    #[arg(long, value_name = "FILE")]
    settings: Option<PathBuf>,
    /// Damp (kp 0) when the newest strike command is older than this, ms of
    /// the robot state's clock; 0 never damps.
    #[arg(long, default_value_t = 250.0, value_parser = crate::finite_f64)]
    deadline_ms: f64,
    /// Free-run at this rate (Hz) on the latest robot state, as on a robot,
    /// instead of answering each robot state as it arrives (the lock-step
    /// simulator).
    #[arg(long, value_name = "HZ", value_parser = crate::finite_f64)]
    rate_hz: Option<f64>,
    /// Run at this SCHED_FIFO priority (1-99; a warning when not permitted).
    #[arg(long, value_name = "PRIO")]
    realtime: Option<i32>,
}

fn planner_config(path: &Option<PathBuf>) -> Result<PlannerConfig> {
    Ok(match path {
        Some(p) => PlannerConfig::from_toml_file(p)?,
        None => PlannerConfig::default(),
    })
}

fn read_rehearsal(path: &Path) -> Result<Rehearsal> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not rehearsal settings", path.display()))
}

pub fn run_node(cmd: NodeCommand) -> Result<()> {
    let bus = BusSettings::from_env();
    match cmd {
        NodeCommand::Bridge(a) => crate::robot_cmd::bridge_node(&a, &bus)?,
        NodeCommand::Natnet(a) => crate::robot_cmd::natnet_node(&a, &bus)?,
        NodeCommand::Mocap(a) => {
            let settings = runtime::MocapSourceSettings {
                from: a.from.clone(),
                speed: a.speed,
                wait_subscribers: a.wait_subscribers,
            };
            let sent = runtime::run_mocap_source(&settings, &bus)?;
            eprintln!("mocap: sent {sent} frames from {}", a.from.display());
        }
        NodeCommand::Planner(a) => {
            let config = match &a.settings {
                Some(p) => read_rehearsal(p)?.protocol.planner,
                None => planner_config(&a.config)?,
            };
            let settings = runtime::PlannerProcessSettings {
                config,
                echo: a.echo,
                poll: a.poll,
            };
            let handled = runtime::run_planner(&settings, &bus)?;
            eprintln!("planner: handled {handled} frames");
        }
        NodeCommand::Recorder(a) => {
            let settings = runtime::RecorderSettings {
                output: a.output.clone(),
                gap: Duration::from_millis(a.gap_ms),
                planner_config: match (&a.settings, &a.planner_config) {
                    (Some(p), _) => Some(read_rehearsal(p)?.protocol.planner),
                    (None, Some(p)) => Some(PlannerConfig::from_toml_file(p)?),
                    (None, None) => None,
                },
            };
            let counts = runtime::run_recorder(&settings, &bus)?;
            let total: u64 = counts.values().sum();
            eprintln!(
                "recorder: {total} messages on {} topics to {}",
                counts.len(),
                a.output.display()
            );
        }
        NodeCommand::Sim(a) => sim_node(&a, &bus)?,
        NodeCommand::Controller(a) => {
            let spec = match &a.settings {
                Some(p) => read_rehearsal(p)?.controller,
                None => crate::sim_cmd::controller_spec(&a.controller)?,
            };
            if !(a.deadline_ms.is_finite() && a.deadline_ms >= 0.0) {
                bail!("--deadline-ms must be >= 0, got {}", a.deadline_ms);
            }
            let deadline = (a.deadline_ms > 0.0).then_some(a.deadline_ms / 1e3);
            runtime::realtime::try_realtime("controller", a.realtime);
            let name = spec.name();
            let settings = runtime::ControllerProcessSettings {
                spec,
                deadline,
                rate_hz: a.rate_hz,
            };
            let summary = runtime::run_controller(&settings, &bus)?;
            eprintln!(
                "controller: {name} answered {} control ticks ({} damped, {} overruns; \
                 free-running: latest start {:.2} ms late, longest tick {:.2} ms)",
                summary.controlled,
                summary.damped,
                summary.overruns,
                summary.max_late * 1e3,
                summary.max_work * 1e3
            );
        }
    }
    Ok(())
}

/// `hitter node sim`: the protocol session with the planner and the
/// controller in other processes; prints the report `hitter sim` prints.
fn sim_node(a: &SimNodeArgs, bus: &BusSettings) -> Result<()> {
    let seconds = |name: &str, s: f64| {
        if s.is_finite() && s > 0.0 && s < 1e6 {
            Ok(Duration::from_secs_f64(s))
        } else {
            Err(anyhow::anyhow!("--{name} must be positive (s), got {s}"))
        }
    };
    let settings = RemoteSettings {
        wait_subscribers: a.wait_subscribers,
        connect_timeout: seconds("connect-timeout", a.connect_timeout)?,
        reply_timeout: seconds("reply-timeout", a.reply_timeout)?,
    };
    let rehearsal = match &a.settings {
        Some(p) => read_rehearsal(p)?,
        None => a.protocol.resolve()?,
    };
    let spec = &rehearsal.controller;
    let remote = rehearsal::Remote::connect(bus, spec.name(), spec.dt(), &settings)?;
    crate::sim_cmd::play_and_report(&rehearsal.protocol, Box::new(remote), &a.report, None)
}

pub fn run_log(cmd: LogCommand) -> Result<()> {
    match cmd {
        LogCommand::FromCsv { input, output } => {
            runtime::files::refuse_input_as_output(&output, &[&input])?;
            let frames = runtime::read_frames(&input, |w| eprintln!("warning: {w}"))?;
            let mut recorder = Recorder::create(&output)?;
            let config = PlannerConfig::default();
            let mut scene = SceneWriter::for_planner(&mut recorder, &config)?;
            for f in &frames {
                recorder.write(f)?;
                scene.frame(&mut recorder, f, None, None)?;
            }
            recorder.finish()?;
            eprintln!(
                "{} frames from {} to {}",
                frames.len(),
                input.display(),
                output.display()
            );
            Ok(())
        }
        LogCommand::Info { log } => {
            let log = Log::open(&log)?;
            if let Some(w) = &log.warning {
                eprintln!("warning: {w}");
            }
            for (topic, n) in log.topics() {
                println!("{topic}\t{n}");
            }
            for (kind, text) in log.notes() {
                println!("note\t{kind}\t{text}");
            }
            Ok(())
        }
    }
}

pub fn replay(a: &ReplayArgs) -> Result<ExitCode> {
    let config = match &a.config {
        Some(p) => ReplayConfig::Given(Box::new(PlannerConfig::from_toml_file(p)?)),
        None => ReplayConfig::FromLog,
    };
    let report = runtime::replay(&a.log, &config, a.output.as_ref())?;
    if let Some(w) = &report.warning {
        eprintln!("warning: {w}");
    }
    if report.config_source == "defaults" {
        eprintln!(
            "warning: {} has no planner_config note; replaying with the default planner configuration (--config names another)",
            a.log.display()
        );
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{report}");
    }
    Ok(if report.reproduced == Some(false) {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

pub fn run(a: &RunArgs) -> Result<()> {
    match &a.command {
        Some(RunCommand::Sim(sim)) => run_sim(sim),
        Some(RunCommand::Robot(robot)) => crate::robot_cmd::run_robot(robot),
        None => run_replay(&a.replay),
    }
}

/// `hitter node <role> args...` as a command.
pub(crate) fn node(role: &str, args: &[impl AsRef<std::ffi::OsStr>]) -> Result<Command> {
    let mut command = Command::new(std::env::current_exe()?);
    command.args(["node", role]).args(args);
    Ok(command)
}

fn run_replay(a: &RunReplayArgs) -> Result<()> {
    let (Some(from), Some(output)) = (&a.from, &a.output) else {
        bail!("hitter run needs --from FILE and --output OUT.mcap (or `hitter run sim`)");
    };
    runtime::files::refuse_input_as_output(output, &[from])?;
    let mut processes = Supervisor::new(a.ipc_root.as_deref())?;
    let out = output.display().to_string();
    let from = from.display().to_string();
    let (mut recorder, mut planner) = (vec!["--output", out.as_str()], vec![]);
    let config = a.config.as_ref().map(|c| c.display().to_string());
    if let Some(c) = &config {
        recorder.extend(["--planner-config", c.as_str()]);
        planner.extend(["--config", c.as_str()]);
    }
    processes.spawn("hitter node recorder", node("recorder", &recorder)?)?;
    processes.spawn("hitter node planner", node("planner", &planner)?)?;
    let speed = a.speed.to_string();
    let mocap = [
        "--from",
        &from,
        "--speed",
        &speed,
        "--wait-subscribers",
        "2",
    ];
    processes.spawn("hitter node mocap", node("mocap", &mocap)?)?;
    Ok(processes.supervise()?)
}

fn run_sim(a: &RunSimArgs) -> Result<()> {
    // Check the options here, where a mistake is one clear error.
    let rehearsal = a.protocol.resolve()?;
    let mut processes = Supervisor::new(a.ipc_root.as_deref())?;
    // One file holds everything the children need; none rebuilds a flag list.
    let settings = processes.write_settings("rehearsal.json", &rehearsal)?;
    let settings = settings.display().to_string();
    let readers = if a.output.is_some() { "2" } else { "1" };
    let mut sim = vec![
        "--settings",
        settings.as_str(),
        "--wait-subscribers",
        readers,
    ];
    if a.report.json {
        sim.push("--json");
    }
    let plot = a.report.plot.as_ref().map(|p| p.display().to_string());
    if let Some(p) = &plot {
        sim.extend(["--plot", p.as_str()]);
    }
    if let Some(out) = &a.output {
        let out = out.display().to_string();
        let recorder = node("recorder", &["--output", &out, "--settings", &settings])?;
        processes.spawn("hitter node recorder", recorder)?;
    }
    let planner = node("planner", &["--settings", &settings])?;
    processes.spawn("hitter node planner", planner)?;
    let controller = node("controller", &["--settings", &settings])?;
    processes.spawn("hitter node controller", controller)?;
    processes.spawn("hitter node sim", node("sim", &sim)?)?;
    Ok(processes.supervise()?)
}
