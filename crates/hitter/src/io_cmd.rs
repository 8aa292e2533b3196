//! Process roles over iceoryx2 (`hitter node ...`, `hitter run`), MCAP
//! conversion (`hitter log ...`) and deterministic replay (`hitter replay`).

use anyhow::{bail, Context, Result};
use ball_model::evaluation::{evaluate_set, PlaneRule};
use ball_model::{EstimatorSettings, Predictor, Sample, Trajectory};
use clap::{Args, Subcommand};
use mocap_io::convert::{mocap_from_xyz, PlannerPipeline};
use mocap_io::foxglove;
use mocap_io::messages::{Message, ROLES};
use mocap_io::transport::{event_loop, Bus, BusSettings, Flow, Subscriber, Wake};
use mocap_io::{
    BallEstimate, Heartbeat, JointCommand, Log, MocapFrame, Recorder, RobotState, StrikeCommand,
};
use planner::PlannerConfig;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

// Indices into `mocap_io::messages::ROLES`.
const ROLE_MOCAP: u8 = 0;
const ROLE_PLANNER: u8 = 1;
const ROLE_RECORDER: u8 = 2;
pub(crate) const ROLE_CONTROLLER: u8 = 3;
pub(crate) const ROLE_SIM: u8 = 4;
pub(crate) const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// Announces that this role is done (`beat` sends a state-1 heartbeat) every
/// 20 ms until `readers()` of its outputs have all left, 5 s have passed or a
/// signal arrives: a sample still queued when its publisher exits is not
/// delivered, so one message is not enough, and a reader leaves once it saw it.
pub(crate) fn announce_end(
    bus: &Bus,
    mut beat: impl FnMut() -> Result<()>,
    readers: impl Fn() -> usize,
) -> Result<()> {
    let ending = Instant::now();
    loop {
        beat()?;
        if readers() == 0
            || ending.elapsed() > Duration::from_secs(5)
            || !bus.wait(Duration::from_millis(20))
        {
            return Ok(());
        }
    }
}

/// A heartbeat that ends a data source's stream (recorded mocap or the simulator).
fn source_finished(hb: &Heartbeat) -> bool {
    (hb.role == ROLE_MOCAP || hb.role == ROLE_SIM) && hb.state == 1
}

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
    Sim(crate::lockstep::SimNodeArgs),
    /// The striking controller (or a trained policy): `hitter/robot_state`
    /// and `hitter/strike` in, `hitter/joint_cmd` out.
    Controller(crate::lockstep::ControllerNodeArgs),
}

#[derive(Args)]
pub struct MocapNodeArgs {
    /// A `t,x,y,z` CSV (the contract of `hitter ball predict`) or an MCAP log with `hitter/mocap`.
    #[arg(long, value_name = "FILE")]
    from: PathBuf,
    /// Replay speed: 1 real time, 10 ten times faster, 0 as fast as the readers take it.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Wait (up to 10 s) until this many subscribers listen before sending.
    #[arg(long, default_value_t = 0)]
    wait_subscribers: usize,
}

#[derive(Args)]
pub struct PlannerNodeArgs {
    /// Planner configuration (TOML, see `hitter plan --config`).
    #[arg(long, value_name = "C.toml")]
    config: Option<PathBuf>,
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
    #[arg(long, value_name = "C.toml")]
    planner_config: Option<PathBuf>,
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
    #[arg(long, default_value_t = 1.0)]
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

/// Kind of the log note that carries the planner configuration (TOML).
pub(crate) const PLANNER_CONFIG_NOTE: &str = "planner_config";

fn planner_config(path: &Option<PathBuf>) -> Result<PlannerConfig> {
    Ok(match path {
        Some(p) => PlannerConfig::from_toml_file(p)?,
        None => PlannerConfig::default(),
    })
}

/// Mocap frames from a CSV or an MCAP log.
pub fn read_frames(path: &Path) -> Result<Vec<MocapFrame>> {
    let head = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if head.starts_with(b"\x89MCAP") {
        let log = Log::open(path)?;
        if let Some(w) = &log.warning {
            eprintln!("warning: {w}");
        }
        return Ok(log.read::<MocapFrame>()?);
    }
    let traj = ball_data::read_tcsv(path)?;
    Ok(traj
        .samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let seen = s.p.iter().all(|x| x.is_finite());
            mocap_from_xyz(s.t, i as u64, seen.then(|| s.p.into()))
        })
        .collect())
}

pub(crate) fn heartbeat(role: u8, state: u8, t: f64, seq: &mut u64) -> Heartbeat {
    *seq += 1;
    Heartbeat {
        t,
        role,
        state,
        pid: std::process::id(),
        seq: *seq,
    }
}

pub(crate) fn node_name(role: u8) -> String {
    format!("hitter-{}-{}", ROLES[role as usize], std::process::id())
}

pub fn run_node(cmd: NodeCommand) -> Result<()> {
    let settings = BusSettings::from_env();
    match cmd {
        NodeCommand::Mocap(a) => mocap_node(&a, &settings),
        NodeCommand::Planner(a) => planner_node(&a, &settings),
        NodeCommand::Recorder(a) => recorder_node(&a, &settings),
        NodeCommand::Sim(a) => crate::lockstep::sim_node(&a, &settings),
        NodeCommand::Controller(a) => crate::lockstep::controller_node(&a, &settings),
    }
}

fn mocap_node(a: &MocapNodeArgs, settings: &BusSettings) -> Result<()> {
    if !(a.speed.is_finite() && a.speed >= 0.0) {
        bail!("--speed must be >= 0, got {}", a.speed);
    }
    let frames = read_frames(&a.from)?;
    let bus = Bus::open(&node_name(ROLE_MOCAP), settings)?;
    let publisher = bus.publisher::<MocapFrame>()?;
    let beats = bus.publisher::<Heartbeat>()?;
    let mut seq = 0;
    let waited = Instant::now();
    while publisher.subscribers() < a.wait_subscribers {
        if !bus.wait(Duration::from_millis(2)) {
            return Ok(());
        }
        if waited.elapsed() > Duration::from_secs(10) {
            bail!(
                "only {} of {} subscribers on hitter/mocap after 10 s",
                publisher.subscribers(),
                a.wait_subscribers
            );
        }
    }
    let start = Instant::now();
    let t0 = frames.first().map_or(0.0, |f| f.t);
    let mut last_beat = Instant::now();
    for f in &frames {
        if a.speed > 0.0 {
            let due = start + Duration::from_secs_f64(((f.t - t0) / a.speed).max(0.0));
            let now = Instant::now();
            if due > now && !bus.wait(due - now) {
                break; // SIGINT / SIGTERM
            }
        }
        publisher.publish(f)?;
        if last_beat.elapsed() >= HEARTBEAT_PERIOD {
            beats.publish(&heartbeat(ROLE_MOCAP, 0, f.t, &mut seq))?;
            last_beat = Instant::now();
        }
    }
    let t_end = frames.last().map_or(0.0, |f| f.t);
    announce_end(
        &bus,
        || Ok(beats.publish(&heartbeat(ROLE_MOCAP, 1, t_end, &mut seq))?),
        || publisher.subscribers(),
    )?;
    eprintln!(
        "mocap: sent {} frames from {}",
        frames.len(),
        a.from.display()
    );
    Ok(())
}

fn planner_node(a: &PlannerNodeArgs, settings: &BusSettings) -> Result<()> {
    let mut pipeline = PlannerPipeline::new(planner_config(&a.config)?)?;
    let bus = Bus::open(&node_name(ROLE_PLANNER), settings)?;
    let beats_in = bus.subscriber::<Heartbeat>()?;
    let estimates = bus.publisher::<BallEstimate>()?;
    let strikes = bus.publisher::<StrikeCommand>()?;
    let beats = bus.publisher::<Heartbeat>()?;
    // Last: a mocap source that waits for its subscribers then finds every other port ready.
    let frames = bus.subscriber::<MocapFrame>()?;
    let (mut seq, mut t_latest, mut handled) = (0, 0.0, 0u64);
    let mut last_beat = Instant::now();
    let mut failure = None;
    // Plans every waiting frame; returns the time of the last one handled.
    let mut process = || -> Result<Option<f64>> {
        let mut latest = None;
        if !a.poll {
            frames.clear_wakeups(); // a syscall: the polling loop never sleeps on them
        }
        while let Some(f) = frames.receive()? {
            if a.echo {
                strikes.publish(&StrikeCommand {
                    t: f.t,
                    frame: f.frame,
                    ..Default::default()
                })?;
            } else {
                let (e, s) = pipeline.step(&f);
                estimates.publish(&e)?;
                strikes.publish(&s)?;
            }
            latest = Some(f.t);
            handled += 1;
        }
        Ok(latest)
    };
    let listeners = [(frames.listener(), None), (beats_in.listener(), None)];
    let mut on_wake = |wake| {
        let result = (|| -> Result<Flow> {
            t_latest = process()?.unwrap_or(t_latest);
            let mut source_done = false;
            beats_in.clear_wakeups();
            while let Some(hb) = beats_in.receive()? {
                source_done |= source_finished(&hb);
            }
            if source_done || wake == Wake::Stop {
                t_latest = process()?.unwrap_or(t_latest); // everything sent before the source ended
                return Ok(Flow::Stop);
            }
            if last_beat.elapsed() >= HEARTBEAT_PERIOD {
                beats.publish(&heartbeat(ROLE_PLANNER, 0, t_latest, &mut seq))?;
                last_beat = Instant::now();
            }
            Ok(Flow::Continue)
        })();
        result.unwrap_or_else(|e| {
            failure = Some(e);
            Flow::Stop
        })
    };
    if a.poll {
        // Spin: every pass handles waiting frames; heartbeats and signals once per tick.
        let mut tick = Instant::now();
        loop {
            let wake = if tick.elapsed() >= HEARTBEAT_PERIOD {
                tick = Instant::now();
                if bus.wait(Duration::ZERO) {
                    Wake::Timeout
                } else {
                    Wake::Stop
                }
            } else if frames.has_data()? {
                Wake::Data(0)
            } else {
                std::hint::spin_loop();
                continue;
            };
            if on_wake(wake) == Flow::Stop {
                break;
            }
        }
    } else {
        event_loop(&listeners, HEARTBEAT_PERIOD, on_wake)?;
    }
    if let Some(e) = failure {
        return Err(e);
    }
    announce_end(
        &bus,
        || Ok(beats.publish(&heartbeat(ROLE_PLANNER, 1, t_latest, &mut seq))?),
        || strikes.subscribers(),
    )?;
    eprintln!("planner: handled {handled} frames");
    Ok(())
}

/// Foxglove scene and transforms for a frame and the latest plan.
pub(crate) struct SceneWriter {
    predictor: Predictor,
    last_scene: f64,
}

impl SceneWriter {
    /// 30 Hz is plenty for a viewer.
    const PERIOD: f64 = 1.0 / 30.0;

    pub(crate) fn new(recorder: &mut Recorder<impl Write + Seek>) -> Result<Self> {
        let table = ball_model::Table::default();
        let scene = foxglove::static_scene(
            0.0,
            table.length,
            table.width,
            table.height,
            table.net_height,
        );
        recorder.write_json(
            foxglove::SCENE_TOPIC,
            "foxglove.SceneUpdate",
            foxglove::scene_update_schema,
            0.0,
            scene.to_string().as_bytes(),
        )?;
        Ok(Self {
            predictor: Predictor::with_params(ball_model::BallParams::default())?,
            last_scene: f64::NEG_INFINITY,
        })
    }

    pub(crate) fn frame(
        &mut self,
        recorder: &mut Recorder<impl Write + Seek>,
        f: &MocapFrame,
        estimate: Option<&BallEstimate>,
        strike: Option<&StrikeCommand>,
    ) -> Result<()> {
        if f.t - self.last_scene < Self::PERIOD {
            return Ok(());
        }
        self.last_scene = f.t;
        let mut path = vec![];
        let mut racket = None;
        if let (Some(e), Some(s)) = (estimate, strike.filter(|s| s.valid)) {
            let start = ball_model::BallState::new(e.t, e.p, e.v);
            let _ = self
                .predictor
                .rollout(&start, s.t_strike, |b| path.push(b.p.into()));
            racket = Some((s.racket_pos, s.racket_quat_wxyz));
            let pose = foxglove::racket_pose(f.t, s.racket_pos, s.racket_quat_wxyz);
            recorder.write_json(
                foxglove::RACKET_TOPIC,
                "foxglove.PoseInFrame",
                foxglove::pose_in_frame_schema,
                f.t,
                pose.to_string().as_bytes(),
            )?;
        }
        let scene = foxglove::dynamic_scene(f.t, f.ball_valid.then_some(f.ball), &path, racket);
        recorder.write_json(
            foxglove::SCENE_TOPIC,
            "foxglove.SceneUpdate",
            foxglove::scene_update_schema,
            f.t,
            scene.to_string().as_bytes(),
        )?;
        if f.base_valid {
            let tf = foxglove::base_transform(f.t, f.base_pos, f.base_quat_wxyz);
            recorder.write_json(
                foxglove::TF_TOPIC,
                "foxglove.FrameTransforms",
                foxglove::frame_transforms_schema,
                f.t,
                tf.to_string().as_bytes(),
            )?;
        }
        Ok(())
    }
}

/// The recorder's subscriptions.
struct RecorderPorts {
    frames: Subscriber<MocapFrame>,
    estimates: Subscriber<BallEstimate>,
    strikes: Subscriber<StrikeCommand>,
    beats: Subscriber<Heartbeat>,
    /// From the simulator or robot bridge, when one runs.
    robot_states: Subscriber<RobotState>,
    /// From the controller, when one runs.
    joint_commands: Subscriber<JointCommand>,
}

fn recorder_node(a: &RecorderNodeArgs, settings: &BusSettings) -> Result<()> {
    let bus = Bus::open(&node_name(ROLE_RECORDER), settings)?;
    let ports = RecorderPorts {
        estimates: bus.subscriber()?,
        strikes: bus.subscriber()?,
        beats: bus.subscriber()?,
        robot_states: bus.subscriber()?,
        joint_commands: bus.subscriber()?,
        frames: bus.subscriber()?, // last, see the planner
    };
    let mut recorder = Recorder::create(&a.output)?;
    let mut scene = SceneWriter::new(&mut recorder)?;
    if let Some(path) = &a.planner_config {
        let config = PlannerConfig::from_toml_file(path)?;
        recorder.note(0.0, PLANNER_CONFIG_NOTE, &config.to_toml_string())?;
    }
    let gap = Duration::from_millis(a.gap_ms);
    let mut state = RecorderState::default();
    let mut failure = None;
    let listeners = [
        (ports.frames.listener(), None),
        (ports.estimates.listener(), None),
        (ports.strikes.listener(), Some(gap)),
        (ports.beats.listener(), None),
        (ports.robot_states.listener(), None),
        (ports.joint_commands.listener(), None),
    ];
    event_loop(&listeners, Duration::from_millis(20), |wake| {
        let mut step = || -> Result<Flow> {
            state.drain(&ports, &mut recorder, &mut scene)?;
            state.check_gap(gap, &mut recorder)?;
            if wake == Wake::Stop || state.all_done() {
                // What the sources sent before they finished may still be queued.
                state.drain(&ports, &mut recorder, &mut scene)?;
                return Ok(Flow::Stop);
            }
            Ok(Flow::Continue)
        };
        step().unwrap_or_else(|e| {
            failure = Some(e);
            Flow::Stop
        })
    })?;
    let counts = recorder.finish()?;
    if let Some(e) = failure {
        return Err(e);
    }
    let total: u64 = counts.values().sum();
    eprintln!(
        "recorder: {} messages on {} topics to {}",
        total,
        counts.len(),
        a.output.display()
    );
    Ok(())
}

#[derive(Default)]
struct RecorderState {
    t: f64,
    last_frame: Option<Instant>,
    last_strike: Option<Instant>,
    planner_silent_since: Option<Instant>,
    estimate: Option<BallEstimate>,
    strike: Option<StrikeCommand>,
    planner_pid: Option<u32>,
    source_done: bool,
    planner_done: bool,
    planner_seen: bool,
    controller_done: bool,
    controller_seen: bool,
}

trait Elapsed {
    fn elapsed(&self) -> Duration;
}

impl Elapsed for Option<Instant> {
    fn elapsed(&self) -> Duration {
        self.map_or(Duration::MAX, |t| t.elapsed())
    }
}

impl RecorderState {
    /// Writes everything waiting on every topic.
    fn drain(
        &mut self,
        ports: &RecorderPorts,
        recorder: &mut Recorder<impl Write + Seek>,
        scene: &mut SceneWriter,
    ) -> Result<()> {
        ports.frames.clear_wakeups();
        ports.estimates.clear_wakeups();
        ports.strikes.clear_wakeups();
        ports.beats.clear_wakeups();
        ports.robot_states.clear_wakeups();
        ports.joint_commands.clear_wakeups();
        while let Some(m) = ports.robot_states.receive()? {
            recorder.write(&m)?;
        }
        while let Some(m) = ports.joint_commands.receive()? {
            recorder.write(&m)?;
        }
        while let Some(f) = ports.frames.receive()? {
            recorder.write(&f)?;
            self.t = f.t;
            self.last_frame = Some(Instant::now());
            scene.frame(recorder, &f, self.estimate.as_ref(), self.strike.as_ref())?;
        }
        while let Some(e) = ports.estimates.receive()? {
            recorder.write(&e)?;
            self.estimate = Some(e);
        }
        while let Some(s) = ports.strikes.receive()? {
            recorder.write(&s)?;
            if let Some(since) = self.planner_silent_since.take() {
                let text = format!("planner back after {:.3} s", since.elapsed().as_secs_f64());
                recorder.note(s.t, "gap_end", &text)?;
            }
            self.last_strike = Some(Instant::now());
            self.strike = Some(s);
        }
        while let Some(hb) = ports.beats.receive()? {
            recorder.write(&hb)?;
            self.heartbeat(&hb, recorder)?;
        }
        Ok(())
    }

    /// Notes a planner that went quiet while mocap keeps coming.
    fn check_gap(
        &mut self,
        gap: Duration,
        recorder: &mut Recorder<impl Write + Seek>,
    ) -> Result<()> {
        let mocap_flowing = self.last_frame.elapsed() < gap;
        let planner_quiet = self.last_strike.is_some_and(|t| t.elapsed() >= gap);
        if mocap_flowing && planner_quiet && self.planner_silent_since.is_none() {
            self.planner_silent_since = self.last_strike;
            let text = format!(
                "planner silent for more than {} ms while mocap flows",
                gap.as_millis()
            );
            recorder.note(self.t, "gap", &text)?;
        }
        Ok(())
    }

    fn heartbeat(
        &mut self,
        hb: &Heartbeat,
        recorder: &mut Recorder<impl Write + Seek>,
    ) -> Result<()> {
        match hb.role {
            ROLE_MOCAP | ROLE_SIM => self.source_done |= source_finished(hb),
            ROLE_CONTROLLER => {
                self.controller_seen = true;
                self.controller_done = hb.state == 1;
            }
            ROLE_PLANNER => {
                self.planner_seen = true;
                self.planner_done = hb.state == 1;
                if let Some(old) = self.planner_pid.filter(|&p| p != hb.pid) {
                    let text = format!("planner restarted (pid {old} -> {})", hb.pid);
                    recorder.note(hb.t, "restart", &text)?;
                }
                self.planner_pid = Some(hb.pid);
            }
            _ => {}
        }
        Ok(())
    }

    /// The source finished and, when a planner or a controller runs, it
    /// finished too.
    fn all_done(&self) -> bool {
        self.source_done
            && (!self.planner_seen || self.planner_done)
            && (!self.controller_seen || self.controller_done)
    }
}

pub fn run_log(cmd: LogCommand) -> Result<()> {
    match cmd {
        LogCommand::FromCsv { input, output } => {
            let frames = read_frames(&input)?;
            let mut recorder = Recorder::create(&output)?;
            let mut scene = SceneWriter::new(&mut recorder)?;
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

/// The first field where two messages' JSON forms differ.
fn first_difference<T: Message>(a: &T, b: &T) -> Option<(String, String, String)> {
    let (ja, jb) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
    let (oa, ob) = (ja.as_object()?, jb.as_object()?);
    oa.iter()
        .find(|(k, v)| ob.get(*k).map(|w| w.to_string()) != Some(v.to_string()))
        .map(|(k, v)| {
            (
                k.clone(),
                v.to_string(),
                ob.get(k).map(|w| w.to_string()).unwrap_or_default(),
            )
        })
}

/// Cuts the frames into balls at gaps (unseen for > 0.15 s), for the evaluation.
fn ball_trajectories(frames: &[MocapFrame]) -> Vec<Trajectory> {
    let mut out = vec![];
    let mut current: Vec<Sample> = vec![];
    let mut last_seen = f64::NEG_INFINITY;
    for f in frames {
        if f.ball_valid {
            if f.t - last_seen > 0.15 && !current.is_empty() {
                out.push(std::mem::take(&mut current));
            }
            current.push(Sample::new(f.t, f.ball));
            last_seen = f.t;
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out.into_iter()
        .enumerate()
        .map(|(i, samples)| Trajectory {
            name: format!("ball {i}"),
            samples,
            spin: None,
        })
        .collect()
}

pub fn replay(a: &ReplayArgs) -> Result<ExitCode> {
    let log = Log::open(&a.log)?;
    if let Some(w) = &log.warning {
        eprintln!("warning: {w}");
    }
    let frames = log.read::<MocapFrame>()?;
    if frames.is_empty() {
        bail!("{}: no hitter/mocap frames to replay", a.log.display());
    }
    let logged: std::collections::HashMap<u64, StrikeCommand> = log
        .read::<StrikeCommand>()?
        .into_iter()
        .map(|s| (s.frame, s))
        .collect();
    let recorded = log
        .notes()
        .into_iter()
        .find(|(kind, _)| kind == PLANNER_CONFIG_NOTE);
    let config = match (&a.config, recorded) {
        (None, Some((_, text))) => {
            PlannerConfig::from_toml_str(&text, "the log's planner_config note")?
        }
        _ => planner_config(&a.config)?,
    };
    let mut pipeline = PlannerPipeline::new(config)?;
    let mut recorder = a.output.as_ref().map(|p| Recorder::create(p)).transpose()?;
    let mut scene = match recorder.as_mut() {
        Some(r) => Some(SceneWriter::new(r)?),
        None => None,
    };
    let (mut planned, mut compared) = (0usize, 0usize);
    let mut difference = None;
    for f in &frames {
        let (e, s) = pipeline.step(f);
        planned += s.valid as usize;
        if let Some(old) = logged.get(&f.frame) {
            compared += 1;
            if difference.is_none() && serde_json::to_string(old)? != serde_json::to_string(&s)? {
                let (field, was, now) = first_difference(old, &s).unwrap_or_default();
                difference = Some(
                    serde_json::json!({"frame": f.frame, "t": f.t, "field": field, "logged": was, "replayed": now}),
                );
            }
        }
        if let (Some(r), Some(sc)) = (recorder.as_mut(), scene.as_mut()) {
            r.write(f)?;
            r.write(&e)?;
            r.write(&s)?;
            sc.frame(r, f, Some(&e), Some(&s))?;
        }
    }
    if let Some(r) = recorder {
        r.finish()?;
    }
    let missing = frames.len().saturating_sub(compared);
    let predictor = Predictor::with_params(ball_model::BallParams::default())?;
    let (_, summary) = evaluate_set(
        &ball_trajectories(&frames),
        &predictor,
        &EstimatorSettings::default(),
        PlaneRule::default(),
    )?;
    let reproduced = (!logged.is_empty()).then_some(difference.is_none() && missing == 0);
    if a.json {
        let out = serde_json::json!({
            "frames": frames.len(),
            "strike_frames": planned,
            "logged_strike_commands": logged.len(),
            "compared": compared,
            "frames_without_logged_command": if logged.is_empty() { 0 } else { missing },
            "reproduced": reproduced,
            "first_difference": difference,
            "warning": log.warning,
            "eval": summary,
        });
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "{} mocap frames, {} with a strike planned",
            frames.len(),
            planned
        );
        match (reproduced, &difference) {
            (None, _) => println!("the log holds no strike commands to check"),
            (Some(true), _) => {
                println!("reproduced all {compared} logged strike commands bit for bit")
            }
            (Some(false), Some(d)) => println!("first difference: {d}"),
            (Some(false), None) => {
                println!("{missing} frames have no logged strike command (the planner missed them)")
            }
        }
        crate::ball_cmd::print_summary(&summary);
    }
    Ok(if reproduced == Some(false) {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Sends SIGTERM to a child process.
fn terminate(child: &std::process::Child) {
    #[cfg(unix)]
    // SAFETY: kill(2) with a pid we spawned and still own (not yet reaped) and
    // a valid signal number has no memory-safety preconditions.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
}

pub fn run(a: &RunArgs) -> Result<()> {
    match &a.command {
        Some(RunCommand::Sim(sim)) => run_sim(sim),
        None => run_replay(&a.replay),
    }
}

/// Child processes of `hitter run` sharing one iceoryx2 root.
struct Processes {
    root: PathBuf,
    fresh_root: bool,
    exe: PathBuf,
    children: Vec<(&'static str, std::process::Child)>,
}

impl Processes {
    fn new(ipc_root: &Option<PathBuf>) -> Result<Self> {
        let root = match ipc_root {
            Some(r) => r.clone(),
            None => std::env::temp_dir().join(format!("hitter-ipc-{}", std::process::id())),
        };
        Ok(Self {
            root,
            fresh_root: ipc_root.is_none(),
            exe: std::env::current_exe()?,
            children: Vec::new(),
        })
    }

    /// Starts `hitter node <role> args...`.
    fn spawn(&mut self, role: &'static str, args: &[String]) -> Result<()> {
        let child = std::process::Command::new(&self.exe)
            .args(["node", role])
            .args(args)
            .env("HITTER_IPC_ROOT", &self.root)
            .spawn()
            .with_context(|| format!("cannot start hitter node {role} {}", args.join(" ")))?;
        self.children.push((role, child));
        Ok(())
    }

    /// Waits for every child; on SIGINT/SIGTERM or when one fails, stops the
    /// others (the recorder then closes its log).
    fn supervise(mut self) -> Result<()> {
        let settings = BusSettings {
            root: Some(self.root.clone()),
            buffer: None,
        };
        let bus = Bus::open(&format!("hitter-run-{}", std::process::id()), &settings)?;
        let mut failed = None;
        let mut stopping = false;
        while !self.children.is_empty() {
            if !stopping && !bus.wait(Duration::from_millis(20)) {
                stopping = true;
                self.children.iter().for_each(|(_, c)| terminate(c));
            }
            if stopping {
                std::thread::sleep(Duration::from_millis(20));
            }
            let mut i = 0;
            while i < self.children.len() {
                if let Some(status) = self.children[i].1.try_wait()? {
                    let (name, _) = self.children.remove(i);
                    if !status.success() && failed.is_none() && !stopping {
                        failed = Some(format!("hitter node {name} failed: {status}"));
                        stopping = true;
                        self.children.iter().for_each(|(_, c)| terminate(c));
                    }
                } else {
                    i += 1;
                }
            }
        }
        drop(bus);
        if self.fresh_root {
            let _ = std::fs::remove_dir_all(&self.root);
        }
        match failed {
            Some(f) => bail!(f),
            None => Ok(()),
        }
    }
}

fn strings<const N: usize>(args: [&str; N]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

fn run_replay(a: &RunReplayArgs) -> Result<()> {
    let (Some(from), Some(output)) = (&a.from, &a.output) else {
        bail!("hitter run needs --from FILE and --output OUT.mcap (or `hitter run sim`)");
    };
    let mut processes = Processes::new(&a.ipc_root)?;
    let out = output.display().to_string();
    let from = from.display().to_string();
    let (mut recorder, mut planner) = (strings(["--output", &out]), vec![]);
    if let Some(c) = &a.config {
        let c = c.display().to_string();
        recorder.extend(strings(["--planner-config", &c]));
        planner.extend(strings(["--config", &c]));
    }
    processes.spawn("recorder", &recorder)?;
    processes.spawn("planner", &planner)?;
    let mocap = [
        "--from",
        &from,
        "--speed",
        &a.speed.to_string(),
        "--wait-subscribers",
        "2",
    ];
    processes.spawn("mocap", &strings(mocap))?;
    processes.supervise()
}

/// The command-line options that start a controller like `c`.
fn controller_options(c: &crate::sim_cmd::ControllerArgs) -> Vec<String> {
    let mut out = strings(["--controller", &c.controller]);
    if let Some(p) = &c.controller_config {
        out.extend(strings(["--controller-config", &p.display().to_string()]));
    }
    if let Some(p) = &c.policy_metadata {
        out.extend(strings(["--policy-metadata", &p.display().to_string()]));
    }
    out
}

fn run_sim(a: &RunSimArgs) -> Result<()> {
    // Check the options here, where a mistake is one clear error.
    let (protocol, _) = a.protocol.resolve()?;
    let mut processes = Processes::new(&a.ipc_root)?;
    std::fs::create_dir_all(&processes.root)
        .with_context(|| format!("cannot create {}", processes.root.display()))?;
    // Planner and simulator read one configuration file: the session's.
    let config = match &a.protocol.config {
        Some(p) => p.clone(),
        None => {
            let path = processes.root.join("planner.toml");
            std::fs::write(&path, protocol.planner.to_toml_string())
                .with_context(|| format!("cannot write {}", path.display()))?;
            path
        }
    };
    let config = config.display().to_string();
    let mut sim = strings([
        "--seed",
        &a.protocol.seed.to_string(),
        "--balls",
        &a.protocol.balls.to_string(),
        "--config",
        &config,
        "--wait-subscribers",
    ]);
    sim.push(if a.output.is_some() { "2" } else { "1" }.to_string());
    // The serves' spin is the simulator's to draw.
    for (flag, range) in [
        ("topspin", a.protocol.topspin),
        ("sidespin", a.protocol.sidespin),
    ] {
        if let Some([low, high]) = range {
            sim.push(format!("--{flag}={low},{high}"));
        }
    }
    sim.extend(controller_options(&a.protocol.controller));
    if a.report.json {
        sim.push("--json".to_string());
    }
    if let Some(p) = &a.report.plot {
        sim.extend(strings(["--plot", &p.display().to_string()]));
    }
    if let Some(out) = &a.output {
        let out = out.display().to_string();
        processes.spawn(
            "recorder",
            &strings(["--output", &out, "--planner-config", &config]),
        )?;
    }
    processes.spawn("planner", &strings(["--config", &config]))?;
    processes.spawn("controller", &controller_options(&a.protocol.controller))?;
    processes.spawn("sim", &sim)?;
    processes.supervise()
}
