//! `hitter sim ...`: the simulator's own checks (the closed-loop session comes with the controller).

use anyhow::{bail, Context, Result};
use ball_model::{BallParams, Table};
use clap::{Args, Subcommand, ValueEnum};
use g1_sim::stand::{stand, Gains};
use g1_sim::{BaseMode, ModelSource, SimBall, SimConfig};
use nodes::ControllerSpec;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `hitter sim`: a session of HITTER's protocol, or one of the checks.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SimArgs {
    #[command(subcommand)]
    command: Option<SimCommand>,
    #[command(flatten)]
    session: SessionArgs,
}

/// Which controller plays.
#[derive(Args, Clone)]
pub struct ControllerArgs {
    /// Settings of the model-based striking controller (TOML; keys of
    /// `strike_control::StrikeSettings`, or with --base floating of
    /// `strike_control::WholeBodySettings`; missing keys take the defaults).
    #[arg(long, value_name = "S.toml")]
    pub controller_config: Option<PathBuf>,
    /// `model` (the model-based striking controller) or the path of a trained
    /// ONNX policy (HITTER's 104-float observation, 29 actions, run at 50 Hz).
    #[arg(long, value_name = "model|PATH.onnx", default_value = "model")]
    pub controller: String,
    /// Metadata sidecar (TOML) of the ONNX policy, when the file has none.
    #[arg(long, value_name = "META.toml")]
    pub policy_metadata: Option<PathBuf>,
    /// How our robot's pelvis moves: `kinematic` (moved toward the planner's
    /// base target, no legs) or `floating` (on its own legs: the locomotion
    /// policy walks it and holds the waist, the model controller swings the arm).
    #[arg(long, value_enum, default_value = "kinematic")]
    pub base: SessionBase,
    /// The locomotion policy of `--base floating` (default: where
    /// scripts/fetch-policy puts holosoma's ppo_g1_29dof.onnx).
    #[arg(long, value_name = "PATH.onnx")]
    pub legs: Option<PathBuf>,
}

/// A session's base.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SessionBase {
    /// Pelvis moved kinematically toward the base target (no legs).
    Kinematic,
    /// Full dynamics on the robot's feet, legs from the locomotion policy.
    Floating,
}

impl From<SessionBase> for BaseMode {
    fn from(b: SessionBase) -> Self {
        match b {
            SessionBase::Kinematic => BaseMode::Kinematic,
            SessionBase::Floating => BaseMode::Floating,
        }
    }
}

/// What a protocol session plays.
#[derive(Args, Clone)]
pub struct ProtocolArgs {
    /// Seed of the serves and the mocap noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Number of balls.
    #[arg(long, default_value_t = 26)]
    pub balls: usize,
    /// Planner configuration (TOML, see `hitter plan --config`). Default: the
    /// defaults with forehands only (the model controller swings the right
    /// arm); keys the file does not set keep those (forehands only too).
    #[arg(long, value_name = "C.toml")]
    pub config: Option<PathBuf>,
    /// Spin the serves: topspin drawn uniformly from LOW..HIGH rad/s
    /// (negative: backspin), about the horizontal axis across the flight.
    /// Spinning serves make the simulated ball the spin model's (Magnus
    /// flight, friction bounce); the planner predicts with the model its
    /// config names (`[predictor] model = "spin"`), HITTER's no-spin by default.
    #[arg(long, value_name = "LOW,HIGH", value_parser = spin_range, allow_hyphen_values = true)]
    pub topspin: Option<[f64; 2]>,
    /// Sidespin of the serves, LOW..HIGH rad/s about +z (as --topspin).
    #[arg(long, value_name = "LOW,HIGH", value_parser = spin_range, allow_hyphen_values = true)]
    pub sidespin: Option<[f64; 2]>,
    /// Speed (m/s) and acceleration (m/s²) limits of the kinematic pelvis;
    /// default 1.5,8. Set to what legs deliver (0.2,1 for holosoma's policy
    /// sideways) for a bound on what a legged robot can reach.
    #[arg(long, value_name = "SPEED,ACCEL", value_parser = base_limits)]
    pub base_limits: Option<[f64; 2]>,
    /// The simulated world's ball and mocap, apart from the planner's
    /// configuration (TOML: `[ball]` with the ball parameter keys, `[mocap]`
    /// with rate_hz, noise_std_m, latency_s, dropout_prob; missing keys keep
    /// today's world).
    #[arg(long, value_name = "W.toml")]
    pub world: Option<PathBuf>,
    /// Our racket strikes every ball exactly as the last plan says at its
    /// strike time (velocity and face normal), wherever the arm is: what
    /// the plans alone would return, the controller's errors taken out
    /// (the world's `[racket] oracle = true`).
    #[arg(long)]
    pub oracle_racket: bool,
    /// Plan with the configured ball and racket, without learning them
    /// on-line (`[calibration] enabled = false`; the estimates are still
    /// reported), to measure what the calibration buys.
    #[arg(long)]
    pub no_calibration: bool,
    /// Put the safety layer of `hitter run robot`'s bridge between the
    /// controller and the simulated robot, ticked at 500 Hz (limits from
    /// S.toml as `run robot --safety` reads them, or the defaults), to
    /// measure what the deploy's limits cost without the wire's timing.
    #[arg(long, value_name = "S.toml")]
    pub safety: Option<Option<PathBuf>>,
    #[command(flatten)]
    pub controller: ControllerArgs,
}

/// The planner configuration of `--config` over the session's on `base`, with
/// `--no-calibration` applied.
pub fn planner_config(
    path: Option<&Path>,
    no_calibration: bool,
    base: BaseMode,
) -> Result<planner::PlannerConfig> {
    let session = rehearsal::session_planner(base);
    let mut planner = match path {
        Some(p) => planner::PlannerConfig::from_toml_file_over(&session, p)?,
        None => session,
    };
    if no_calibration {
        planner.calibration.enabled = false;
    }
    Ok(planner)
}

/// `--world W.toml`, or today's world; `--oracle-racket` gives it the oracle's racket.
pub fn world(path: Option<&Path>, oracle_racket: bool) -> Result<rehearsal::world::World> {
    let mut world: rehearsal::world::World = match path {
        Some(p) => rehearsal::world::World::from_toml_file(p)?,
        None => Default::default(),
    };
    world.racket.oracle |= oracle_racket;
    Ok(world)
}

impl ProtocolArgs {
    /// The session's protocol and controller.
    pub fn resolve(&self) -> Result<rehearsal::Rehearsal> {
        let base = self.controller.base.into();
        let planner = planner_config(self.config.as_deref(), self.no_calibration, base)?;
        let protocol = rehearsal::Protocol {
            seed: self.seed,
            balls: self.balls,
            planner,
            launcher: g1_sim::game::LauncherConfig {
                topspin: self.topspin.unwrap_or_default(),
                sidespin: self.sidespin.unwrap_or_default(),
                ..Default::default()
            },
            base,
            base_limits: self.base_limits.map_or_else(Default::default, |[s, a]| {
                g1_sim::robot::BaseLimits {
                    max_speed: s,
                    max_accel: a,
                }
            }),
            world: world(self.world.as_deref(), self.oracle_racket)?,
            safety: self
                .safety
                .as_ref()
                .map(|p| crate::robot_cmd::safety_limits(p.as_deref()))
                .transpose()?,
        };
        if self.base_limits.is_some() && self.controller.base != SessionBase::Kinematic {
            bail!("--base-limits limits the kinematic pelvis; on --base floating the legs set the limits");
        }
        Ok(rehearsal::Rehearsal {
            protocol,
            controller: controller_spec(&self.controller)?,
        })
    }
}

/// `SPEED,ACCEL` as two positive finite numbers.
fn base_limits(text: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
        })
        .collect::<Option<_>>()
        .ok_or_else(|| format!("{text:?}: expected two positive numbers SPEED,ACCEL"))?;
    <[f64; 2]>::try_from(v).map_err(|_| format!("{text:?}: expected SPEED,ACCEL"))
}

/// `LOW,HIGH` (rad/s) as a range, `LOW <= HIGH`, both finite.
fn spin_range(text: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [low, high] = parts.as_slice() else {
        return Err(format!("{text:?}: expected LOW,HIGH (rad/s)"));
    };
    let num = |s: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{s:?} is not a finite number (rad/s)"))
    };
    let range = [num(low)?, num(high)?];
    if range[0] > range[1] {
        return Err(format!("{text:?}: LOW must not exceed HIGH"));
    }
    Ok(range)
}

/// How a session's report is shown.
#[derive(Args, Clone)]
pub struct ReportArgs {
    /// Print one JSON summary instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Save HITTER's Fig. 6 (each ball at its target on the hit plane,
    /// coloured by outcome, shaped by swing) as SVG or PNG (by the extension),
    /// and HITTER's Fig. 3 (the hit-point prediction error against the time
    /// before the crossing) beside it as FIG_prediction.svg|png.
    #[arg(long, value_name = "FIG.svg|FIG.png")]
    pub plot: Option<PathBuf>,
}

/// The protocol session (the main job).
#[derive(Args)]
pub struct SessionArgs {
    #[command(flatten)]
    protocol: ProtocolArgs,
    #[command(flatten)]
    report: ReportArgs,
    /// Record every topic (mocap, ball estimates, strike commands, robot
    /// state, joint commands, ball notes) and the Foxglove scene to MCAP.
    #[arg(long, value_name = "RUN.mcap")]
    log: Option<PathBuf>,
}

#[derive(Subcommand)]
pub enum SimCommand {
    /// Hold the standing pose under PD and report how well it held.
    ///
    /// Prints one JSON object (with --json) with pelvis_z_min, pelvis_z_max,
    /// max_joint_error_rad, max_limit_violation_rad, finite, steps, wall_s, ...
    Stand(StandArgs),
    /// A rally against the scripted opponent (or a second G1) until it ends:
    /// prints the number of consecutive returns and why it ended (`--json`:
    /// `{"shots", "opponent_shots", "ended_by", ...}`).
    Rally(RallyArgs),
    /// Fly one ball alone in the simulated world (table, net, floor) and write
    /// its states at 360 Hz: header `t,x,y,z,vx,vy,vz`, first row t = 0 with
    /// the given state.
    Ball(BallArgs),
    /// The pretrained locomotion policy (holosoma's ppo_g1_29dof.onnx,
    /// fetched by scripts/fetch-policy) alone on the floating base: 1 s of
    /// standing, then a constant command (or --random ones). `--json`:
    /// mean_velocity ([vx, vy, wz] over the last half, pelvis frame), fell,
    /// fell_at, pelvis_z_min, steps, wall_s, segments.
    Walk(WalkArgs),
    /// The simulator as a lab, in real time, on the real wire protocols: the
    /// simulated G1 publishes `rt/lowstate` and obeys `rt/lowcmd`,
    /// `rt/arm_sdk` and `sport` SetVelocity over DDS; the mocap streams as a
    /// NatNet server (PORT its command port, PORT+1 its data port; the ball
    /// as an unlabeled marker, the pelvis as the rigid body `pelvis`, 360
    /// Hz); the launcher serves HITTER's protocol once `hitter run robot` is
    /// connected and the referee prints `hitter sim`'s report.
    Serve(Box<ServeArgs>),
}

#[derive(Args)]
pub struct ServeArgs {
    #[command(flatten)]
    dds: crate::robot_cmd::DdsArgs,
    /// Serve NatNet on HOST:PORT (an IPv4 address of this machine).
    #[arg(long, value_name = "HOST:PORT")]
    natnet: String,
    /// Stream to this multicast group instead of to unicast clients.
    #[arg(long, value_name = "ADDR")]
    multicast: Option<std::net::Ipv4Addr>,
    /// The mocap frame to stream in (TOML, as `hitter run robot
    /// --calibration`); default Motive's Y-up frame centred on the table.
    #[arg(long, value_name = "T.toml")]
    calibration: Option<PathBuf>,
    /// Longest wait for the deploy side to connect, s.
    #[arg(long, default_value_t = 60.0, value_parser = crate::finite_f64)]
    connect_timeout: f64,
    /// Run at this SCHED_FIFO priority (1-99; a warning when not permitted):
    /// the simulated robot must keep its 500 Hz on a busy machine.
    #[arg(long, value_name = "PRIO")]
    realtime: Option<i32>,
    /// Commands flowing this long before the first serve (the bridge's
    /// start-up ramp), s.
    #[arg(long, default_value_t = 3.0, value_parser = crate::finite_f64)]
    warmup: f64,
    #[command(flatten)]
    protocol: ProtocolArgs,
    #[command(flatten)]
    report: ReportArgs,
}

#[derive(Args)]
pub struct WalkArgs {
    /// Velocity command: vx, vy (pelvis frame, m/s), yaw rate (rad/s).
    #[arg(long, value_name = "VX,VY,WZ", default_value = "0.5,0,0", value_parser = command3, allow_hyphen_values = true)]
    command: [f64; 3],
    /// Simulated time, s (the first second stands).
    #[arg(long, default_value_t = 10.0, value_parser = crate::finite_f64)]
    seconds: f64,
    /// Seed of the simulator and of --random's commands.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A new random command every 3 s instead of --command (vx in
    /// [-0.3, 0.6], vy in [-0.4, 0.4], wz in [-0.6, 0.6]; see `segments`).
    #[arg(long)]
    random: bool,
    /// The policy file (default: where scripts/fetch-policy puts it).
    #[arg(long, value_name = "PATH.onnx")]
    policy: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// `VX,VY,WZ` as three finite numbers.
fn command3(text: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("{text:?}: expected three finite numbers VX,VY,WZ"))?;
    <[f64; 3]>::try_from(v).map_err(|_| format!("{text:?}: expected three numbers VX,VY,WZ"))
}

/// The locomotion policy, from --policy or the fetch script's cache.
pub fn locomotion_policy(
    path: Option<&std::path::Path>,
) -> Result<policy_runtime::LocomotionPolicy> {
    let path = path
        .map(PathBuf::from)
        .unwrap_or_else(policy_runtime::locomotion::holosoma_policy_path);
    Ok(policy_runtime::LocomotionPolicy::holosoma(&path)?)
}

fn walk_cmd(a: &WalkArgs) -> Result<()> {
    let settings = rehearsal::walk::WalkSettings {
        command: a.command,
        seconds: a.seconds,
        seed: a.seed,
        random: a.random,
    };
    // The settings first: a mistake there is reported without the policy file.
    settings.validate()?;
    let mut policy = locomotion_policy(a.policy.as_deref())?;
    let r = rehearsal::walk::walk(&mut policy, &settings)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
        return Ok(());
    }
    let [vx, vy, wz] = r.mean_velocity;
    match r.command {
        Some([cx, cy, cw]) => println!("command {cx:+.2} m/s, {cy:+.2} m/s, {cw:+.2} rad/s"),
        None => println!(
            "{} random commands, {} s each",
            r.segments.len(),
            rehearsal::walk::RANDOM_HOLD_S
        ),
    }
    println!("mean velocity over the last half: vx {vx:+.3} m/s, vy {vy:+.3} m/s, wz {wz:+.3} rad/s (pelvis frame)");
    match r.fell_at {
        Some(t) => println!("FELL at {t:.2} s"),
        None => println!("no fall"),
    }
    println!(
        "pelvis height min {:.3} m; {} steps, {:.1} s simulated in {:.2} s wall ({:.1}x real time)",
        r.pelvis_z_min,
        r.steps,
        r.sim_s,
        r.wall_s,
        r.sim_s / r.wall_s.max(1e-9)
    );
    Ok(())
}

#[derive(Args)]
pub struct RallyArgs {
    /// Seed of the first serve, the opponent and the mocap noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this many returns (a rally that reaches it ends `shot_limit`).
    #[arg(long, default_value_t = 150)]
    max_shots: usize,
    /// Who returns our returns.
    #[arg(long, value_enum, default_value = "scripted")]
    opponent: OpponentArg,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Settings of the striking controller (TOML).
    #[arg(long, value_name = "S.toml")]
    controller_config: Option<PathBuf>,
    /// Record every topic and the Foxglove scene to MCAP.
    #[arg(long, value_name = "RUN.mcap")]
    log: Option<PathBuf>,
    /// How our robot's pelvis moves (`floating`: on the locomotion policy's legs).
    #[arg(long, value_enum, default_value = "kinematic")]
    base: SessionBase,
    /// The locomotion policy of `--base floating`.
    #[arg(long, value_name = "PATH.onnx")]
    legs: Option<PathBuf>,
    /// The simulated world's ball and mocap (as `hitter sim --world`).
    #[arg(long, value_name = "W.toml")]
    world: Option<PathBuf>,
    /// Our racket strikes exactly as planned (as `hitter sim --oracle-racket`).
    #[arg(long)]
    oracle_racket: bool,
    /// Our planner's configuration (as `hitter sim --config`).
    #[arg(long, value_name = "C.toml")]
    config: Option<PathBuf>,
    /// Plan without on-line calibration (as `hitter sim --no-calibration`).
    #[arg(long)]
    no_calibration: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OpponentArg {
    /// A scripted opponent returning every ball to a random point of our hit plane.
    Scripted,
    /// A second simulated G1 at the other end, with its own planner and
    /// controller in its mirrored frame (the same ones as ours).
    G1,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum BaseArg {
    /// Full dynamics on the feet.
    Floating,
    /// Pelvis welded in place.
    Fixed,
    /// Pelvis driven kinematically (stand-in for trained legs).
    Kinematic,
}

impl From<BaseArg> for BaseMode {
    fn from(b: BaseArg) -> Self {
        match b {
            BaseArg::Floating => BaseMode::Floating,
            BaseArg::Fixed => BaseMode::Fixed,
            BaseArg::Kinematic => BaseMode::Kinematic,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum GainsArg {
    /// BeyondMimic's real-robot standby controller (legs kp 150-350).
    Standby,
    /// BeyondMimic's training gains (soft: the knees and waist sag).
    Training,
}

#[derive(Args)]
pub struct StandArgs {
    /// Simulated time, s.
    #[arg(long, default_value_t = 10.0, value_parser = crate::finite_f64)]
    seconds: f64,
    /// How the pelvis moves.
    #[arg(long, value_enum, default_value = "floating")]
    base: BaseArg,
    /// PD gains holding the default pose.
    #[arg(long, value_enum, default_value = "standby")]
    gains: GainsArg,
    /// Load this URDF instead of the built-in description (meshes become convex hulls).
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct BallArgs {
    /// Initial state `x,y,z,vx,vy,vz` (m, m/s, table frame).
    #[arg(long, value_name = "x,y,z,vx,vy,vz", allow_hyphen_values = true)]
    state: String,
    /// Simulated time, s.
    #[arg(long, default_value_t = 1.0, value_parser = crate::finite_f64)]
    seconds: f64,
    /// Ball parameters (the TOML of `hitter ball predict`).
    #[arg(long, value_name = "P.toml")]
    params: Option<PathBuf>,
    /// Output CSV.
    #[arg(long, value_name = "OUT.csv")]
    output: PathBuf,
}

pub fn run(args: SimArgs) -> Result<()> {
    match args.command {
        Some(SimCommand::Stand(a)) => stand_cmd(&a),
        Some(SimCommand::Ball(a)) => ball_cmd(&a),
        Some(SimCommand::Rally(a)) => rally_cmd(&a),
        Some(SimCommand::Walk(a)) => walk_cmd(&a),
        Some(SimCommand::Serve(a)) => serve_cmd(&a),
        None => session_cmd(&args.session),
    }
}

pub fn controller_spec(a: &ControllerArgs) -> Result<ControllerSpec> {
    if a.controller == "model" {
        return model_spec(a.base, &a.controller_config, a.legs.as_deref());
    }
    if a.legs.is_some() {
        bail!("--legs sets the locomotion policy of the model controller on --base floating; a trained whole-body policy moves its own legs");
    }
    if a.controller_config.is_some() {
        bail!("--controller-config sets the model controller; it does not apply to a policy");
    }
    Ok(ControllerSpec::Policy {
        path: PathBuf::from(&a.controller),
        metadata: a.policy_metadata.clone(),
    })
}

/// The model controller for a base: the striking controller alone on the
/// kinematic base (`config`: `StrikeSettings` TOML), or on the legs of the
/// locomotion policy at `legs` (default: the fetch script's cache) on the
/// floating base (`config`: `WholeBodySettings` TOML, `[strike]`,
/// `[base_loop]`, `arm_observation`).
fn model_spec(
    base: SessionBase,
    config: &Option<PathBuf>,
    legs: Option<&std::path::Path>,
) -> Result<ControllerSpec> {
    match base {
        SessionBase::Kinematic => Ok(ControllerSpec::Model(Box::new(read_toml(config)?))),
        SessionBase::Floating => Ok(ControllerSpec::WholeBody {
            settings: Box::new(read_toml(config)?),
            legs: legs
                .map(PathBuf::from)
                .unwrap_or_else(policy_runtime::locomotion::holosoma_policy_path),
        }),
    }
}

/// A settings struct from TOML (missing keys take the defaults), or the defaults.
fn read_toml<T: serde::de::DeserializeOwned + Default>(path: &Option<PathBuf>) -> Result<T> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            Ok(toml::from_str(&text).with_context(|| format!("{}", p.display()))?)
        }
        None => Ok(T::default()),
    }
}

fn rally_cmd(a: &RallyArgs) -> Result<()> {
    let spec = model_spec(a.base, &a.controller_config, a.legs.as_deref())?;
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} rally: {pos} returns")
            .expect("a valid template"),
    );
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let g1 = a.opponent == OpponentArg::G1;
    let report = rehearsal::run_rally(
        a.seed,
        a.max_shots,
        &spec,
        a.base.into(),
        g1,
        planner_config(a.config.as_deref(), a.no_calibration, a.base.into())?,
        world(a.world.as_deref(), a.oracle_racket)?,
        a.log.as_deref(),
        |n| bar.set_position(n as u64),
    )?;
    bar.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}

fn session_cmd(a: &SessionArgs) -> Result<()> {
    let rehearsal = a.protocol.resolve()?;
    let agents = rehearsal::InProcess::boxed(&rehearsal.controller, rehearsal.protocol.planner)?;
    play_and_report(&rehearsal.protocol, agents, &a.report, a.log.as_deref())
}

/// Plays the protocol with `agents`, printing each ball as it ends (or a
/// progress bar with `--json`), then the report and the figures.
pub fn play_and_report(
    protocol: &rehearsal::Protocol,
    agents: Box<dyn rehearsal::Agents>,
    a: &ReportArgs,
    log: Option<&std::path::Path>,
) -> Result<()> {
    report_with(protocol, a, |progress| {
        Ok(rehearsal::run_protocol(protocol, agents, log, progress)?)
    })
}

/// `hitter sim serve`.
fn serve_cmd(a: &ServeArgs) -> Result<()> {
    // Before anything else: SIGINT/SIGTERM end the session cleanly.
    mocap_io::transport::catch_termination_signals();
    runtime::realtime::try_realtime("sim serve", a.realtime);
    if a.protocol.controller.base != SessionBase::Kinematic {
        bail!(
            "sim serve plays the kinematic pelvis (moved by sport SetVelocity): the floating \
             base over DDS needs the legs' policy on the deploy side, which `hitter run robot` \
             does not run yet"
        );
    }
    let (address, port) = natnet_bridge::parse_server(&a.natnet)
        .map(|s| (*s.ip(), s.port()))
        .with_context(|| format!("--natnet {}", a.natnet))?;
    let seconds = |name: &str, s: f64| {
        if (0.0..1e6).contains(&s) {
            Ok(std::time::Duration::from_secs_f64(s))
        } else {
            Err(anyhow::anyhow!("--{name} must be >= 0 s, got {s}"))
        }
    };
    let protocol = a.protocol.resolve()?.protocol;
    if protocol.world.racket.oracle {
        bail!(
            "sim serve cannot play an oracle racket: it strikes as the plans say, and sim \
             serve's plans are made on the deploy side of the wire"
        );
    }
    let settings = rehearsal::serve::ServeSettings {
        protocol,
        domain: a.dds.domain,
        interface: a.dds.interface.clone(),
        natnet_address: address,
        natnet_port: port,
        multicast: a.multicast,
        calibration: crate::robot_cmd::calibration(&a.calibration)?,
        connect_timeout: seconds("connect-timeout", a.connect_timeout)?,
        warmup: seconds("warmup", a.warmup)?,
    };
    let mut counts = None;
    report_with(&settings.protocol, &a.report, |progress| {
        let (report, c) = rehearsal::serve::serve(&settings, progress)?;
        counts = Some(c);
        Ok(report)
    })?;
    if let Some(c) = counts {
        eprintln!(
            "sim serve: {} low states sent; received {} rt/lowcmd, {} rt/arm_sdk, {} sport \
             calls ({} bad CRC, {} wrong mode_machine dropped); {} NatNet frames; {} ticks late",
            c.robot.states_sent,
            c.robot.low_cmds,
            c.robot.arm_sdk_cmds,
            c.robot.sport_calls,
            c.robot.crc_errors,
            c.robot.wrong_machine,
            c.mocap_frames,
            c.late_ticks
        );
    }
    Ok(())
}

/// Plays a protocol with `run` (given the per-ball progress callback) and
/// prints its report as `hitter sim` does.
fn report_with(
    protocol: &rehearsal::Protocol,
    a: &ReportArgs,
    run: impl FnOnce(&mut dyn FnMut(&rehearsal::BallResult)) -> Result<rehearsal::SessionReport>,
) -> Result<()> {
    if let Some(p) = &a.plot {
        figures::Format::of(p).context("--plot")?;
        runtime::files::check_writable(p).context("--plot")?;
    }
    let bar = indicatif::ProgressBar::new(protocol.balls as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} balls {msg}")
            .expect("a valid template"),
    );
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut returns = 0;
    let report = run(&mut |r: &rehearsal::BallResult| {
        returns += (r.outcome == g1_sim::game::Outcome::Returned) as usize;
        bar.set_message(format!("{returns} returned"));
        bar.inc(1);
        if !a.json {
            bar.suspend(|| {
                let spin = if r.spin == [0.0; 3] {
                    String::new()
                } else {
                    let [_, wy, wz] = r.spin;
                    format!("  spin y {wy:+4.0} z {wz:+4.0} rad/s")
                };
                println!(
                    "ball {:>2}  target y {:+.2} z {:.2}  {:.1} m/s{spin}  {:<17} {}",
                    r.index,
                    r.target[0],
                    r.target[1],
                    r.speed,
                    r.outcome.as_str(),
                    r.reason
                )
            });
        }
    })?;
    bar.finish_and_clear();
    if let Some(path) = &a.plot {
        write_figures(&report, path)?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}

fn write_figures(report: &rehearsal::SessionReport, path: &std::path::Path) -> Result<()> {
    figures::session_figure(report, &g1_sim::game::LauncherConfig::default(), path)
        .with_context(|| format!("cannot write the figure {}", path.display()))?;
    let fig3 = path.with_file_name(format!(
        "{}_prediction.{}",
        path.file_stem().and_then(|s| s.to_str()).unwrap_or("fig"),
        path.extension().and_then(|s| s.to_str()).unwrap_or("svg")
    ));
    figures::eval_figure(&report.prediction, &fig3, "hitter sim (simulated mocap)")
        .with_context(|| format!("cannot write the figure {}", fig3.display()))
}

pub fn model_source(urdf: &Option<PathBuf>) -> ModelSource {
    match urdf {
        Some(p) => ModelSource::Urdf(p.clone()),
        None => ModelSource::Builtin,
    }
}

fn stand_cmd(a: &StandArgs) -> Result<()> {
    let mut config = SimConfig::default();
    config.robot.base = a.base.into();
    let gains = match a.gains {
        GainsArg::Standby => Gains::Standby,
        GainsArg::Training => Gains::Training,
    };
    let report = stand(config, &model_source(&a.urdf), gains, a.seconds, false)?;
    if a.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}

fn ball_cmd(a: &BallArgs) -> Result<()> {
    let start = crate::parse_state(&a.state)?;
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        bail!("--seconds must be positive, got {}", a.seconds);
    }
    let params = match &a.params {
        Some(p) => BallParams::from_toml_file(p)?,
        None => BallParams::default(),
    };
    params.validate()?;
    let table = Table::default();
    // The same start-state checks a prediction makes (speed, floor), and not
    // inside the table top.
    ball_model::Predictor::new(params, table, Default::default())?.predict_until(&start, 0.0)?;
    let inside_table = start.p.x.abs() < 0.5 * table.length
        && start.p.y.abs() < 0.5 * table.width
        && start.p.z < params.radius
        && start.p.z > -0.05;
    if inside_table {
        bail!(
            "--state: the ball would start inside the table top (z {} m)",
            start.p.z
        );
    }
    let mut ball = SimBall::new(start, params, table);
    let rate = 360.0;
    let rows = (a.seconds * rate).round();
    if rows > 1e7 {
        bail!(
            "--seconds {}: more than 10^7 rows; fly a shorter time",
            a.seconds
        );
    }
    runtime::files::write_output::<anyhow::Error>(&a.output, &[], |out| {
        writeln!(out, "t,x,y,z,vx,vy,vz")?;
        for k in 0..=rows as u64 {
            if k > 0 {
                // The simulator's ball step, one mocap period long (contacts located inside).
                let target = k as f64 / rate;
                ball.step(target - ball.state.t, None);
                ball.state.t = target;
            }
            let s = &ball.state;
            writeln!(
                out,
                "{},{},{},{},{},{},{}",
                s.t, s.p.x, s.p.y, s.p.z, s.v.x, s.v.y, s.v.z
            )?;
        }
        Ok(())
    })
}
