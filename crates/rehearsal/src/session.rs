//! `hitter sim`: HITTER's protocol in the simulator, planner and striking
//! controller in the loop, in one process.

use crate::error::{RehearsalError, Result};
use crate::world::World;
use ball_model::evaluation::{summarize, EvalSummary, FrameResult, TrajectoryEval};
use ball_model::{BallModel, Predictor};
use g1_model::{JointCommand, RobotState};
use g1_sim::game::{
    LauncherConfig, Opponent, OpponentConfig, Outcome, Referee, Serve, VerdictReason,
};
use g1_sim::robot::BaseLimits;
use g1_sim::side::{mirror_contact, mirror_point, mirror_quat_wxyz, mirror_state, mirror_xy, Side};
use g1_sim::{BaseMode, Contact, MocapConfig, ModelSource, RobotConfig, Sim, SimConfig};
use messages::{BallEstimateMsg, CalibrationMsg, MocapFrame, StrikeMsg, Swing};
use mocap_io::Recorder;
use nodes::convert::{command_message, state_message};
use nodes::{ControllerNode, ControllerSpec, PlannerNode, PlannerOutput, TaskTracker};
use planner::PlannerConfig;
use runtime::notes::{PLANNER_CONFIG_NOTE, SIM_WORLD_NOTE};
use runtime::safety::{Safety, SafetyCounts, SafetyEvent, SafetyLimits};
use runtime::{RobotDrawing, SceneWriter};
use serde::{Deserialize, Serialize};
use std::io::BufWriter;
use std::path::Path;

/// The planner's configuration in a session on `base`: the model controller
/// strikes with the right arm on its own side, so forehands only.
///
/// On legs the striking plane is [`FLOATING_STRIKE_PLANE_OFFSET`] in front
/// of the pelvis, not HITTER's 0.4 m: the locomotion policy owns the waist, so
/// the arm swings alone, and an arm reaching 0.4 m forward is nearly
/// straight along the flight, where no joint rate moves the racket forward
/// (docs/simulator.md).
pub fn session_planner(base: BaseMode) -> PlannerConfig {
    let planner = PlannerConfig {
        forehand_only: true,
        ..PlannerConfig::default()
    };
    match base {
        BaseMode::Floating => PlannerConfig {
            strike_plane_offset: FLOATING_STRIKE_PLANE_OFFSET,
            ..planner
        },
        BaseMode::Kinematic | BaseMode::Fixed => planner,
    }
}

/// The striking plane's distance in front of the pelvis on legs, m.
/// Measured 2026-12-22, `hitter sim --base floating` with the policy's waist
/// and the base loop's earlier gain 2/s and 0.6 m/s, returns of 260: seeds
/// 1-10 119 at 0.4 m, 142 at 0.15, 152 at 0.2, 140 at 0.25; held-out seeds
/// 11-20 122 at 0.4, 136 at 0.15, 142 at 0.2.
pub const FLOATING_STRIKE_PLANE_OFFSET: f64 = 0.2;

/// The planner and the controller a session talks to: in this process
/// ([`InProcess`]), or other processes over iceoryx2 in lock-step
/// ([`crate::Remote`]).
pub trait Agents {
    /// The controller's period, s.
    fn control_dt(&self) -> f64;
    /// The controller's name for the report.
    fn controller_name(&self) -> String;
    /// Starts the controller from the robot's state at `t`.
    fn reset(&mut self, t: f64, state: &RobotState) -> Result<()>;
    /// The planner's answer to one mocap frame (and its ball estimate when
    /// the planner runs here).
    fn plan(&mut self, frame: &MocapFrame) -> Result<(Option<BallEstimateMsg>, StrikeMsg)>;
    /// The controller's joint command for the state at `t`; the controller
    /// builds its task from the strike commands [`Agents::plan`] passed on.
    fn control(&mut self, t: f64, state: &RobotState, out: &mut JointCommand) -> Result<()>;
    /// The session is over.
    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
    /// The planner's on-line calibration, when the last [`Agents::plan`]
    /// changed it and the planner runs here (a planner process publishes
    /// it on `hitter/calibration` itself).
    fn calibration_update(&self) -> Option<CalibrationMsg> {
        None
    }
    /// A velocity (x, y, world frame, m/s) for the kinematic pelvis when
    /// the agents walk the base themselves (a robot's walking service, as
    /// `hitter sim serve` takes it over DDS); `None` (the default) moves it
    /// to the planner's base target.
    fn base_velocity(&mut self, _now: f64) -> Option<[f64; 2]> {
        None
    }
}

/// Planner and controller in this process: the same nodes the planner and
/// controller processes run.
pub struct InProcess {
    planner: PlannerNode,
    controller: ControllerNode,
    output: PlannerOutput,
    dt: f64,
}

impl InProcess {
    /// The planner with `planner` and the controller `spec` describes.
    pub fn boxed(spec: &ControllerSpec, planner: PlannerConfig) -> Result<Box<dyn Agents>> {
        Ok(Box::new(Self {
            planner: PlannerNode::new(planner)?,
            controller: ControllerNode::new(spec.build()?, None)?,
            output: PlannerOutput::default(),
            dt: spec.dt(),
        }))
    }
}

impl Agents for InProcess {
    fn control_dt(&self) -> f64 {
        self.dt
    }

    fn controller_name(&self) -> String {
        self.controller.name().to_string()
    }

    fn reset(&mut self, _t: f64, state: &RobotState) -> Result<()> {
        self.controller.reset(state);
        Ok(())
    }

    fn plan(&mut self, frame: &MocapFrame) -> Result<(Option<BallEstimateMsg>, StrikeMsg)> {
        self.planner.process(frame, &mut self.output);
        self.controller.observe(&self.output.strike);
        Ok((Some(self.output.estimate), self.output.strike))
    }

    fn calibration_update(&self) -> Option<CalibrationMsg> {
        self.output.calibration
    }

    /// The controller node builds its task from the strike commands it was
    /// shown, as the controller process does.
    fn control(&mut self, t: f64, state: &RobotState, out: &mut JointCommand) -> Result<()> {
        self.controller.process(t, state, out)?;
        Ok(())
    }
}

/// The opponent G1's planner and controller, playing in its own (mirrored)
/// table frame: the same code as ours sees its end at x < 0.
struct Rival {
    agents: Box<dyn Agents>,
    tasks: TaskTracker,
    command: JointCommand,
}

impl Rival {
    /// Plans on one mocap frame seen from the opponent's end (`base`: its
    /// robot's state, world frame).
    fn plan(&mut self, frame: &MocapFrame, base: &RobotState) -> Result<()> {
        let seen = MocapFrame {
            ball: mirror_point(frame.ball),
            base_pos: mirror_point(base.base_pos),
            base_quat_wxyz: mirror_quat_wxyz(base.base_quat_wxyz),
            ..*frame
        };
        let (_, strike) = self.agents.plan(&seen)?;
        self.tasks.observe(&strike);
        Ok(())
    }

    /// One control tick of the opponent robot.
    fn control(&mut self, now: f64, sim: &mut Sim) -> Result<()> {
        let state = mirror_state(&sim.robot_state_of(Side::Theirs)?);
        self.tasks.update_base_target();
        self.agents.control(now, &state, &mut self.command)?;
        sim.set_command_of(Side::Theirs, &self.command)?;
        sim.set_base_target_of(Side::Theirs, mirror_xy(self.tasks.base_target()))?;
        Ok(())
    }
}

/// Who returns our shots in a rally.
pub enum RallyOpponent {
    /// `g1_sim`'s scripted opponent (re-launches the ball from its racket).
    Scripted(Box<Opponent>),
    /// A second simulated G1 with its own planner and controller
    /// ([`Session::add_rival`]).
    G1,
}

/// Longest a ball may take from the serve to the verdict, s.
const BALL_TIMEOUT: f64 = 3.0;
/// Time between balls for the robot to settle, s.
const BETWEEN_BALLS: f64 = 0.6;
/// Longest a ball takes from its serve to the end of the settling, s.
pub(crate) const EPISODE_S: f64 = BALL_TIMEOUT + BETWEEN_BALLS;

/// A ball being played step by step ([`Session::start_ball`]).
pub struct BallInPlay {
    serve: Serve,
    launched_at: f64,
    /// Our referee (its verdict ends the flight; after it, it sees the
    /// contacts of the settling robot and ignores them).
    referee: Referee,
    stage: Stage,
}

impl BallInPlay {
    /// The referee's verdict, once there is one (the robot may still be settling).
    pub fn verdict(&self) -> Option<(Outcome, VerdictReason)> {
        match &self.stage {
            Stage::Flight => None,
            Stage::Settle {
                outcome, reason, ..
            } => Some((*outcome, *reason)),
            Stage::Over => None,
        }
    }
}

enum Stage {
    Flight,
    Settle {
        since: f64,
        outcome: Outcome,
        reason: VerdictReason,
        prediction: Box<Option<TrajectoryEval>>,
    },
    Over,
}

/// One ball of the session.
#[derive(Debug, Clone, Serialize)]
pub struct BallResult {
    /// Ball number.
    pub index: usize,
    /// Target (y, z) on the hit plane.
    pub target: [f64; 2],
    /// Serve speed, m/s.
    pub speed: f64,
    /// Serve spin, rad/s, table frame (zero without spin).
    pub spin: [f64; 3],
    /// The referee's verdict.
    pub outcome: Outcome,
    /// Why.
    pub reason: VerdictReason,
    /// The swing of the last plan, if any (JSON: 0 forehand, 1 backhand).
    pub swing: Option<Swing>,
    /// Racket position error at contact against the last plan, m.
    pub racket_pos_error: Option<f64>,
    /// Racket velocity error at contact against the last plan, m/s.
    pub racket_vel_error: Option<f64>,
    /// Distance of the pelvis (x, y) from the plan's base target at the
    /// planned strike time, m.
    pub base_error: Option<f64>,
    /// The robot fell during this ball (it was put back on its feet after).
    pub fell: bool,
    /// When it fell: how long it had stood since the session's start or the
    /// last time it was put back on its feet, s.
    pub stood_s: Option<f64>,
    /// Seconds since the previous ball's result that our robot touched the
    /// floor, table or net with a body other than its feet (the racket
    /// resting on the table, a knee down), at the control ticks.
    pub contact_s: f64,
    /// Every frame's predicted hit point against the true crossing.
    #[serde(skip)]
    pub prediction: Option<TrajectoryEval>,
}

/// The session's results.
#[derive(Debug, Clone, Serialize)]
pub struct SessionReport {
    pub balls: usize,
    pub hits: usize,
    pub returns: usize,
    pub hit_rate: f64,
    pub return_rate: f64,
    pub seed: u64,
    pub controller: String,
    pub base: &'static str,
    /// `arm` (the controller's racket) or `oracle` (`[racket] oracle`:
    /// every ball struck exactly as planned).
    pub racket: &'static str,
    /// Times the robot fell (each one put back on its feet).
    pub falls: usize,
    /// Seconds a body other than the feet touched the floor, table or net.
    pub contact_s: f64,
    pub sim_s: f64,
    pub wall_s: f64,
    /// Median distance of the pelvis from the plan's base target at the
    /// planned strike time, m.
    pub base_error_median: Option<f64>,
    /// Racket error at the planned strike time over the balls that had a
    /// plan: median position (m) and velocity (m/s) error.
    pub racket_pos_error_median: Option<f64>,
    pub racket_vel_error_median: Option<f64>,
    /// HITTER's Fig. 3 over the session: hit-point prediction error against
    /// the time before the true crossing (0.1 s bins, ±25 ms).
    pub prediction: EvalSummary,
    /// The planner's on-line calibration at the end (when it ran here and
    /// observed anything).
    pub calibration: Option<CalibrationMsg>,
    /// What the deploy's safety layer did (`hitter sim --safety`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetyCounts>,
    pub results: Vec<BallResult>,
}

/// Everything in the loop.
pub struct Session {
    sim: Sim,
    agents: Box<dyn Agents>,
    tasks: TaskTracker,
    command: JointCommand,
    /// The last valid plan of this ball, and the racket error once its strike time passed.
    plan: Option<StrikeMsg>,
    /// Racket position and velocity error and base error at the planned strike time.
    strike_error: Option<(f64, f64, f64)>,
    control_every: u64,
    /// Falls: when the robot went down in this ball (and how long it had
    /// stood), the count so far, and since when it has stood.
    fell: Option<f64>,
    falls: usize,
    up_since: f64,
    /// Seconds (control ticks) our robot touched the world with a body other
    /// than its feet, over the session and when the last result was taken.
    contact_s: f64,
    contact_s_reported: f64,
    log: Option<SessionLog>,
    /// This ball's per-frame predictions (time, strike time, hit point) and the
    /// truth they are scored against (HITTER's Fig. 3).
    predictions: Vec<(f64, f64, [f64; 3])>,
    planner: PlannerConfig,
    rival: Option<Rival>,
    /// The planner's latest on-line calibration (when it runs here).
    calibration: Option<CalibrationMsg>,
    /// Sent to the robot instead of the agents' command while set (a
    /// learner acting in a training environment; the agents' command is
    /// still computed, it is the teacher's label).
    command_override: Option<JointCommand>,
    /// The deploy's safety layer between the controller and the robot.
    safety: Option<SafetyStage>,
}

/// The safety layer of `hitter run robot`'s bridge in the loop: every
/// command to the simulated robot passes it, ticked at the bridge's rate
/// (500 Hz) with the newest controller command, as on the robot. The
/// session starts in the ready pose, so the start-up ramp is skipped.
struct SafetyStage {
    layer: Safety,
    /// Physics steps per tick.
    every: u64,
    wanted: Option<JointCommand>,
    out: JointCommand,
    events: Vec<SafetyEvent>,
}

impl SafetyStage {
    fn new(limits: SafetyLimits, control_dt: f64, sim: &Sim) -> Result<Self> {
        let limits = SafetyLimits {
            ramp_s: 0.0,
            ..limits
        };
        let layer = Safety::new(limits, control_dt, sim.time(), &sim.robot_state().q)
            .map_err(|e| RehearsalError::Settings(e.to_string()))?;
        let period = g1_dds::check::LOW_LEVEL_PERIOD.as_secs_f64();
        Ok(Self {
            layer,
            every: (period / sim.config().dt).round().max(1.0) as u64,
            wanted: None,
            out: JointCommand::default(),
            events: Vec::with_capacity(16),
        })
    }

    /// The command the layer lets through at `now`.
    fn tick(&mut self, now: f64, state: &RobotState) -> &JointCommand {
        let events = &mut self.events;
        self.layer
            .tick(now, state, self.wanted.as_ref(), &mut self.out, &mut |e| {
                events.push(e)
            });
        &self.out
    }
}

/// The MCAP log of a session: every topic the processes would publish, and
/// the Foxglove scene.
struct SessionLog {
    recorder: Recorder<BufWriter<std::fs::File>>,
    scene: SceneWriter,
    robot: RobotDrawing,
}

impl SessionLog {
    fn create(path: &Path, planner: &PlannerConfig) -> Result<Self> {
        let mut recorder = Recorder::create(path).map_err(|source| RehearsalError::CreateLog {
            path: path.to_path_buf(),
            source,
        })?;
        let scene = SceneWriter::for_planner(&mut recorder, planner)?;
        // `hitter replay` reads the planner configuration back from this note.
        recorder.note(0.0, PLANNER_CONFIG_NOTE, &planner.to_toml_string())?;
        let robot = RobotDrawing::new(g1_model::description::Description::g1())?;
        Ok(Self {
            recorder,
            scene,
            robot,
        })
    }

    fn frame(
        &mut self,
        frame: &MocapFrame,
        estimate: Option<&BallEstimateMsg>,
        strike: &StrikeMsg,
    ) -> Result<()> {
        self.recorder.write(frame)?;
        if let Some(e) = estimate {
            self.recorder.write(e)?;
        }
        self.recorder.write(strike)?;
        self.scene.frame(
            &mut self.recorder,
            frame,
            estimate.filter(|e| e.valid),
            Some(strike),
        )?;
        Ok(())
    }

    fn control(&mut self, t: f64, state: &RobotState, command: &JointCommand) -> Result<()> {
        self.recorder.write(&state_message(t, state))?;
        self.recorder.write(&command_message(t, command))?;
        self.robot.draw(&mut self.recorder, t, state)?;
        Ok(())
    }
}

fn mocap_message(s: &g1_sim::MocapSample) -> MocapFrame {
    MocapFrame {
        t: s.t,
        frame: s.frame,
        ball: s.ball.unwrap_or([0.0; 3]),
        ball_valid: s.ball.is_some(),
        base_pos: s.base_pos,
        base_quat_wxyz: s.base_quat_wxyz,
        base_valid: true,
    }
}

impl Session {
    /// A session of `agents` on the simulator; `log` names an MCAP file that
    /// receives every topic.
    pub fn new(
        config: SimConfig,
        model: &ModelSource,
        planner: PlannerConfig,
        mut agents: Box<dyn Agents>,
        log: Option<&Path>,
    ) -> Result<Self> {
        let sim = Sim::new(config, model)?;
        let control_every = (agents.control_dt() / config.dt).round().max(1.0) as u64;
        let state = sim.robot_state();
        agents.reset(sim.time(), &state)?;
        Ok(Self {
            sim,
            agents,
            tasks: TaskTracker::new([state.base_pos[0], state.base_pos[1]]),
            command: JointCommand::default(),
            plan: None,
            strike_error: None,
            control_every,
            fell: None,
            falls: 0,
            up_since: 0.0,
            contact_s: 0.0,
            contact_s_reported: 0.0,
            log: log.map(|p| SessionLog::create(p, &planner)).transpose()?,
            predictions: Vec::new(),
            planner,
            rival: None,
            calibration: None,
            command_override: None,
            safety: None,
        })
    }

    /// Puts the deploy's safety layer with `limits` between the controller
    /// and the robot.
    pub fn add_safety(&mut self, limits: SafetyLimits) -> Result<()> {
        let control_dt = self.control_every as f64 * self.sim.config().dt;
        self.safety = Some(SafetyStage::new(limits, control_dt, &self.sim)?);
        Ok(())
    }

    /// What the safety layer did so far (`None` without one).
    pub fn safety_counts(&self) -> Option<SafetyCounts> {
        self.safety.as_ref().map(|s| s.layer.counts())
    }

    /// Adds the opponent G1 at the other end with its own planner
    /// (`planner`, in its frame) and controller (`spec`).
    pub fn add_rival(&mut self, spec: &ControllerSpec, planner: PlannerConfig) -> Result<()> {
        self.sim.add_opponent()?;
        let state = mirror_state(&self.sim.robot_state_of(Side::Theirs)?);
        let mut agents = InProcess::boxed(spec, planner)?;
        agents.reset(self.sim.time(), &state)?;
        self.rival = Some(Rival {
            agents,
            tasks: TaskTracker::new([state.base_pos[0], state.base_pos[1]]),
            command: JointCommand::default(),
        });
        Ok(())
    }

    /// Writes a note to the log, if any.
    fn note(&mut self, kind: &str, text: &str) -> Result<()> {
        if let Some(log) = &mut self.log {
            log.recorder.note(self.sim.time(), kind, text)?;
        }
        Ok(())
    }

    /// Closes the log; returns the message count per topic.
    pub fn finish_log(&mut self) -> Result<Option<std::collections::BTreeMap<String, u64>>> {
        Ok(match self.log.take() {
            Some(log) => Some(log.recorder.finish()?),
            None => None,
        })
    }

    /// One physics step with the planner on every mocap frame and the
    /// controller at its rate; the step's contacts go to the referee and are
    /// returned.
    fn step(&mut self, referee: &mut Referee) -> Result<Vec<Contact>> {
        let before = self.sim.time();
        // An oracle racket (if the world has one) strikes as the last plan says.
        self.sim
            .set_oracle_strike(self.plan.map(|p| g1_sim::OracleStrike {
                t: p.t_strike,
                velocity: p.racket_vel.into(),
                normal: p.racket_normal.into(),
            }));
        self.sim.step();
        let frames: Vec<_> = self.sim.drain_mocap().collect();
        if let Some(rival) = &mut self.rival {
            let base = self.sim.robot_state_of(Side::Theirs)?;
            for f in &frames {
                rival.plan(&mocap_message(f), &base)?;
            }
        }
        for f in &frames {
            let frame = mocap_message(f);
            let (estimate, strike) = self.agents.plan(&frame)?;
            let calibration = self.agents.calibration_update();
            if let Some(log) = &mut self.log {
                log.frame(&frame, estimate.as_ref(), &strike)?;
                if let Some(c) = &calibration {
                    log.recorder.write(c)?;
                }
            }
            self.calibration = calibration.or(self.calibration);
            self.tasks.observe(&strike);
            if strike.valid {
                self.plan = Some(strike);
                self.predictions
                    .push((frame.t, strike.t_strike, strike.racket_pos));
            }
        }
        let contacts: Vec<Contact> = self.sim.drain_contacts().collect();
        for c in &contacts {
            referee.contact(c);
        }
        if self.fell.is_none() && self.sim.fallen() {
            let t = self.sim.time();
            self.fell = Some(t - self.up_since);
            self.falls += 1;
            self.note(
                "fall",
                &format!("the robot fell after standing {:.2} s", t - self.up_since),
            )?;
        }
        // The racket against the plan when the planned strike time passes.
        if let (Some(plan), None) = (self.plan, self.strike_error) {
            if before < plan.t_strike && self.sim.time() >= plan.t_strike {
                let (frame, v, _) = self.sim.racket();
                let dp = frame.translation.vector - nalgebra::Vector3::from(plan.racket_pos);
                let dv = v - nalgebra::Vector3::from(plan.racket_vel);
                let base = self.sim.robot_state().base_pos;
                let db = ((base[0] - plan.base_target[0]).powi(2)
                    + (base[1] - plan.base_target[1]).powi(2))
                .sqrt();
                self.strike_error = Some((dp.norm(), dv.norm(), db));
            }
        }
        if self.sim.steps().is_multiple_of(self.control_every) {
            if self.sim.world_contacts().other_bodies > 0 {
                self.contact_s += self.control_every as f64 * self.sim.config().dt;
            }
            let now = self.sim.time();
            self.tasks.update_base_target();
            let state = self.sim.robot_state();
            self.agents.control(now, &state, &mut self.command)?;
            let sent = self.command_override.as_ref().unwrap_or(&self.command);
            if let Some(log) = &mut self.log {
                log.control(now, &state, sent)?;
            }
            match &mut self.safety {
                Some(stage) => {
                    stage.layer.command_arrived(now);
                    stage.wanted = Some(*sent);
                }
                None => self.sim.set_command(sent)?,
            }
            match self.agents.base_velocity(now) {
                Some(v) => self.sim.set_base_velocity(v),
                None => self.sim.set_base_target(self.tasks.base_target()),
            }
            if let Some(rival) = &mut self.rival {
                rival.control(now, &mut self.sim)?;
            }
        }
        self.guard()?;
        Ok(contacts)
    }

    /// The safety layer's tick, when it is due: its command goes to the
    /// robot and its events to the log.
    fn guard(&mut self) -> Result<()> {
        let Some(stage) = &mut self.safety else {
            return Ok(());
        };
        if !self.sim.steps().is_multiple_of(stage.every) {
            return Ok(());
        }
        let (now, state) = (self.sim.time(), self.sim.robot_state());
        self.sim.set_command(stage.tick(now, &state))?;
        for e in stage.events.drain(..) {
            if let Some(log) = &mut self.log {
                log.recorder.note(now, "safety", &e.to_string())?;
            }
        }
        Ok(())
    }

    /// Forgets the last ball's plan, racket error and predictions.
    fn new_ball(&mut self) {
        self.plan = None;
        self.strike_error = None;
        self.predictions.clear();
    }

    /// Follows the ball now in play to our referee's verdict; every contact
    /// also goes to `opponent`. Returns the verdict and what the shot was.
    fn follow_to_verdict(&mut self, mut opponent: Option<&mut Opponent>) -> Result<RallyShot> {
        let mut referee = Referee::new();
        self.new_ball();
        let start = self.sim.time();
        let plane_x = self.planner.hit_plane_x;
        let mut crossing = None;
        while referee.verdict().is_none() && self.sim.time() - start < BALL_TIMEOUT {
            let before = self.sim.ball().filter(|b| b.alive).map(|b| b.state.p.x);
            for c in self.step(&mut referee)? {
                if let Some(o) = opponent.as_deref_mut() {
                    o.contact(&c);
                }
            }
            // The ball as it flies through our hit plane (unless the racket
            // met it before), the incoming shot the strike had to meet.
            if let (None, Some(x0), Some(b)) = (crossing, before, self.sim.ball()) {
                if b.alive && x0 > plane_x && b.state.p.x <= plane_x && b.state.v.x < 0.0 {
                    crossing = Some((b.state.p, b.state.v.norm()));
                }
            }
        }
        let (outcome, reason) = referee.verdict().unwrap_or_else(|| referee.time_up());
        let errors = self.strike_error;
        Ok(RallyShot {
            outcome,
            reason,
            swing: self.plan.map(|p| p.swing()),
            strike_point: self.plan.map(|p| p.racket_pos),
            crossing: crossing.map(|(p, _)| [p.y, p.z]),
            crossing_speed: crossing.map(|(_, v)| v),
            racket_pos_error: errors.map(|e| e.0),
            racket_vel_error: errors.map(|e| e.1),
            base_error: errors.map(|e| e.2),
            contact_s: self.take_contact_s(),
        })
    }

    /// Plays on until the opponent strikes our return (the ball is then
    /// re-launched from its racket); false if it never does.
    fn opponent_returns(&mut self, opponent: &mut Opponent) -> Result<bool> {
        let mut idle = Referee::new();
        let start = self.sim.time();
        while self.sim.time() - start < BALL_TIMEOUT {
            for c in self.step(&mut idle)? {
                opponent.contact(&c);
            }
            let Some(ball) = self.sim.ball().filter(|b| b.alive) else {
                return Ok(false);
            };
            if let Some(shot) = opponent.maybe_strike(&ball.state) {
                self.sim.launch(&shot)?;
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Follows our return to the opponent G1's verdict (its referee sees the
    /// contacts in its frame).
    fn follow_rival_to_verdict(&mut self) -> Result<(Outcome, VerdictReason)> {
        let mut theirs = Referee::new();
        let mut idle = Referee::new();
        let start = self.sim.time();
        while theirs.verdict().is_none() && self.sim.time() - start < BALL_TIMEOUT {
            for c in self.step(&mut idle)? {
                theirs.contact(&mirror_contact(&c));
            }
        }
        Ok(theirs.verdict().unwrap_or_else(|| theirs.time_up()))
    }

    /// A rally from `serve` until it ends or we have returned `max_shots`
    /// balls: each of our shots (the last one ends the rally unless the
    /// opponent or the limit did), the opponent's returns and why it ended.
    pub fn rally(
        &mut self,
        serve: &Serve,
        opponent: &mut RallyOpponent,
        max_shots: usize,
        mut progress: impl FnMut(usize),
    ) -> Result<(Vec<RallyShot>, usize, RallyEnd)> {
        self.sim.launch_spinning(&serve.launch, &serve.spin)?;
        let (mut ours, mut theirs) = (Vec::new(), 0);
        loop {
            let scripted = match opponent {
                RallyOpponent::Scripted(o) => Some(o.as_mut()),
                RallyOpponent::G1 => None,
            };
            let ours_now = self.follow_to_verdict(scripted)?;
            let (outcome, reason) = (ours_now.outcome, ours_now.reason);
            ours.push(ours_now);
            let shot = ours.len() + theirs;
            self.note(
                "shot",
                &format!("shot {shot} (ours) {}: {reason}", outcome.as_str()),
            )?;
            if outcome != Outcome::Returned {
                return Ok((ours, theirs, RallyEnd::Ours(outcome, reason)));
            }
            progress(ours.len());
            if ours.len() >= max_shots {
                return Ok((ours, theirs, RallyEnd::ShotLimit));
            }
            match opponent {
                RallyOpponent::Scripted(o) => {
                    if !self.opponent_returns(o)? {
                        return Ok((ours, theirs, RallyEnd::OpponentMissed));
                    }
                }
                RallyOpponent::G1 => {
                    let (outcome, reason) = self.follow_rival_to_verdict()?;
                    let end = RallyEnd::Opponent(outcome, reason);
                    self.note("shot", &format!("shot {} (opponent) {end}", shot + 1))?;
                    if outcome != Outcome::Returned {
                        return Ok((ours, theirs, end));
                    }
                }
            }
            theirs += 1;
        }
    }

    /// Plays one serve to its verdict and lets the robot settle.
    pub fn play(&mut self, serve: &Serve) -> Result<BallResult> {
        let mut ball = self.start_ball(serve)?;
        loop {
            if let Some(result) = self.advance_ball(&mut ball, u64::MAX)? {
                return Ok(result);
            }
        }
    }

    /// Serves `serve`; [`Session::advance_ball`] plays it.
    pub fn start_ball(&mut self, serve: &Serve) -> Result<BallInPlay> {
        self.sim.launch_spinning(&serve.launch, &serve.spin)?;
        self.new_ball();
        Ok(BallInPlay {
            serve: *serve,
            launched_at: self.sim.time(),
            referee: Referee::new(),
            stage: Stage::Flight,
        })
    }

    /// Plays `ball` on, one physics step at a time, until the simulator has
    /// made `until_step` steps or the ball is over: to the referee's verdict,
    /// then [`BETWEEN_BALLS`] for the robot to settle (and to be put back on
    /// its feet if it fell). Returns the ball's result once it is over.
    pub fn advance_ball(
        &mut self,
        ball: &mut BallInPlay,
        until_step: u64,
    ) -> Result<Option<BallResult>> {
        loop {
            match ball.stage {
                Stage::Flight => {
                    let start = ball.launched_at;
                    let over =
                        ball.referee.verdict().is_some() || self.sim.time() - start >= BALL_TIMEOUT;
                    if over {
                        let (outcome, reason) = ball
                            .referee
                            .verdict()
                            .unwrap_or_else(|| ball.referee.time_up());
                        let prediction = self.score_predictions(&ball.serve, start)?;
                        self.note(
                            "ball",
                            &format!("ball {} {}: {reason}", ball.serve.index, outcome.as_str()),
                        )?;
                        self.sim.remove_ball();
                        ball.stage = Stage::Settle {
                            since: self.sim.time(),
                            outcome,
                            reason,
                            prediction: Box::new(prediction),
                        };
                        continue;
                    }
                }
                Stage::Settle { since, .. } if self.sim.time() - since >= BETWEEN_BALLS => {
                    let Stage::Settle {
                        outcome,
                        reason,
                        prediction,
                        ..
                    } = std::mem::replace(&mut ball.stage, Stage::Over)
                    else {
                        unreachable!("matched above")
                    };
                    return Ok(Some(self.ball_result(
                        &ball.serve,
                        outcome,
                        reason,
                        *prediction,
                    )?));
                }
                Stage::Settle { .. } => {}
                Stage::Over => return Err(RehearsalError::BallOver(ball.serve.index)),
            }
            if self.sim.steps() >= until_step {
                return Ok(None);
            }
            self.step(&mut ball.referee)?;
        }
    }

    /// The result of a ball that is over (after it settled).
    fn ball_result(
        &mut self,
        serve: &Serve,
        outcome: Outcome,
        reason: VerdictReason,
        prediction: Option<TrajectoryEval>,
    ) -> Result<BallResult> {
        let stood_s = self.recover()?;
        let swing = self.plan.map(|p| p.swing());
        let (pos_err, vel_err, base_err) = self
            .strike_error
            .map_or((None, None, None), |(p, v, b)| (Some(p), Some(v), Some(b)));
        Ok(BallResult {
            index: serve.index,
            target: serve.target,
            speed: serve.speed,
            spin: serve.spin.into(),
            outcome,
            reason,
            swing,
            racket_pos_error: pos_err,
            racket_vel_error: vel_err,
            base_error: base_err,
            fell: stood_s.is_some(),
            stood_s,
            contact_s: self.take_contact_s(),
            prediction,
        })
    }

    /// If the robot fell during this ball: puts it back on its feet where it
    /// lies, restarts the controller from there and returns how long it had
    /// stood before the fall.
    fn recover(&mut self) -> Result<Option<f64>> {
        let Some(stood) = self.fell.take() else {
            return Ok(None);
        };
        self.sim.stand_up()?;
        let state = self.sim.robot_state();
        self.agents.reset(self.sim.time(), &state)?;
        self.tasks = TaskTracker::new([state.base_pos[0], state.base_pos[1]]);
        self.up_since = self.sim.time();
        self.note("fall", "the robot was put back on its feet")?;
        Ok(Some(stood))
    }

    /// Falls so far.
    pub fn falls(&self) -> usize {
        self.falls
    }

    /// Seconds our robot touched the world with a body other than its feet
    /// since the session started (see [`BallResult::contact_s`]).
    pub fn contact_s(&self) -> f64 {
        self.contact_s
    }

    /// The contact seconds since the last call.
    fn take_contact_s(&mut self) -> f64 {
        let since = self.contact_s - self.contact_s_reported;
        self.contact_s_reported = self.contact_s;
        since
    }

    /// Scores this ball's predictions of the hit point against its true
    /// crossing of the hit plane: the noise-free launch state flown by the
    /// simulated ball's model (the simulator's ball follows it to < 1 cm,
    /// tested in g1_sim), so the racket's touch does not hide the truth.
    fn score_predictions(&self, serve: &Serve, launched_at: f64) -> Result<Option<TrajectoryEval>> {
        let predictor = Predictor::new(
            self.sim.config().ball,
            self.sim.config().table,
            Default::default(),
        )?;
        let mut start = serve.launch;
        start.t = launched_at;
        let plane_x = self.planner.hit_plane_x;
        let truth = match self.sim.config().ball_model {
            BallModel::NoSpin => predictor.predict_to_plane(&start, plane_x)?,
            BallModel::Spin => predictor.predict_to_plane_spin(&start, &serve.spin, plane_x)?,
        };
        if !truth.reached_plane() {
            return Ok(None);
        }
        let (t_cross, p) = (truth.state.t, truth.state.p);
        let frames = self
            .predictions
            .iter()
            .filter(|(t, _, _)| *t < t_cross)
            .map(|&(t, t_strike, hit)| FrameResult {
                t,
                time_to_cross: t_cross - t,
                valid: true,
                pos_err: ((hit[1] - p.y).powi(2) + (hit[2] - p.z).powi(2)).sqrt(),
                time_err: (t_strike - t_cross).abs(),
            })
            .collect();
        Ok(Some(TrajectoryEval {
            name: format!("ball {}", serve.index),
            plane_x: self.planner.hit_plane_x,
            t_cross,
            yz_cross: [p.y, p.z],
            frames,
        }))
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// The simulated ball's physics from now on (a world's `[random]` draw);
    /// the planner keeps its own.
    pub fn set_world_ball(&mut self, ball: ball_model::BallParams) -> Result<()> {
        Ok(self.sim.set_ball_params(ball)?)
    }

    /// Sends `command` to the robot from now on, at every control tick,
    /// instead of the agents' (`None`: the agents' latest, now, and theirs
    /// again from then on).
    pub fn set_command_override(&mut self, command: Option<JointCommand>) -> Result<()> {
        self.command_override = command;
        let sent = self.command_override.as_ref().unwrap_or(&self.command);
        self.sim.set_command(sent)?;
        Ok(())
    }

    /// The agents' latest joint command (computed even while overridden).
    pub fn agents_command(&self) -> &JointCommand {
        &self.command
    }

    /// The task the controller follows at `now`, from the strike commands so far.
    pub fn task(&self, now: f64) -> policy_runtime::TaskCommand {
        let mut tasks = self.tasks;
        tasks.task(now)
    }

    /// The racket face normal of this ball's last plan (zero before one).
    pub fn plan_normal(&self) -> [f64; 3] {
        self.plan.map_or([0.0; 3], |p| p.racket_normal)
    }
}

/// What a protocol session plays: the seed of the serves and the mocap
/// noise, how many balls, the planner's configuration and the launcher's
/// (a launcher that spins its serves makes the simulated ball the spin
/// model's: Magnus flight and friction bounce).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    pub seed: u64,
    pub balls: usize,
    pub planner: PlannerConfig,
    pub launcher: LauncherConfig,
    /// How our robot's pelvis moves (floating: on its own legs).
    #[serde(default)]
    pub base: BaseMode,
    /// Speed and acceleration limits of the kinematic pelvis (set them to
    /// what legs deliver for a bound on what a legged robot can reach).
    #[serde(default)]
    pub base_limits: BaseLimits,
    /// The simulated world's ball and mocap (`--world`); the planner keeps
    /// its own configuration.
    #[serde(default)]
    pub world: World,
    /// The deploy's safety layer between the controller and the robot, with
    /// these limits (`hitter sim --safety`); none by default.
    #[serde(default)]
    pub safety: Option<SafetyLimits>,
}

impl Protocol {
    /// The simulated ball's model: the spin model when the serves spin.
    pub fn ball_model(&self) -> BallModel {
        if self.launcher.spins() {
            BallModel::Spin
        } else {
            BallModel::NoSpin
        }
    }
}

/// A whole rehearsal's settings: the protocol and the controller. `hitter run
/// sim` writes it once (JSON) for its simulator and controller processes, so
/// no child's settings can drift from the parent's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rehearsal {
    pub protocol: Protocol,
    pub controller: ControllerSpec,
}

/// The simulator of a session playing `protocol`: its seed, world, ball
/// model and base, the robot on the planner's striking line.
pub fn sim_config(protocol: &Protocol) -> SimConfig {
    SimConfig {
        seed: protocol.seed,
        ball: protocol.world.ball,
        mocap: protocol.world.mocap_config(MocapConfig::default()),
        ball_model: protocol.ball_model(),
        robot: RobotConfig {
            base: protocol.base,
            base_limits: protocol.base_limits,
            ..RobotConfig::default()
        },
        // The robot starts on the planner's striking line: a floating base
        // holds the x it starts at (its base loop moves it sideways only).
        base_xy: [
            protocol.planner.hit_plane_x - protocol.planner.strike_plane_offset,
            0.0,
        ],
        ..SimConfig::default()
    }
}

/// The simulator configuration, the first `balls` protocol serves and a
/// session of `agents` on the built-in G1, all from `seed`.
pub(crate) fn seeded_session(
    protocol: &Protocol,
    agents: Box<dyn Agents>,
    log: Option<&Path>,
) -> Result<(SimConfig, Vec<Serve>, Session)> {
    let config = sim_config(protocol);
    // The launcher is aimed with today's ball (a lab sets its launcher up
    // once); a world with another ball flies those serves its own way.
    let serves = g1_sim::game::protocol(
        &protocol.launcher,
        &SimConfig::default().ball,
        &config.table,
        config.ball_model,
        protocol.balls,
        protocol.seed,
    )?;
    let mut session = Session::new(config, &ModelSource::Builtin, protocol.planner, agents, log)?;
    session.note(SIM_WORLD_NOTE, &protocol.world.to_toml_string()?)?;
    session.sim.set_oracle_racket(protocol.world.racket.oracle);
    if let Some(limits) = protocol.safety {
        session.add_safety(limits)?;
    }
    Ok((config, serves, session))
}

/// Runs HITTER's protocol with `agents` (in this process or others).
pub fn run_protocol(
    protocol: &Protocol,
    agents: Box<dyn Agents>,
    log: Option<&Path>,
    mut progress: impl FnMut(&BallResult),
) -> Result<SessionReport> {
    let started = std::time::Instant::now();
    let (balls, seed) = (protocol.balls, protocol.seed);
    let (config, serves, mut session) = seeded_session(protocol, agents, log)?;
    let mut results = Vec::with_capacity(balls);
    for serve in &serves {
        if let Some(ball) = protocol.world.ball_for(seed, serve.index) {
            session.set_world_ball(ball)?;
        }
        let r = session.play(serve)?;
        progress(&r);
        results.push(r);
    }
    let hits = results
        .iter()
        .filter(|r| r.outcome != Outcome::Missed)
        .count();
    let returns = results
        .iter()
        .filter(|r| r.outcome == Outcome::Returned)
        .count();
    session.note(
        "summary",
        &format!("{} balls, {hits} hit, {returns} returned", results.len()),
    )?;
    session.finish_log()?;
    session.agents.finish()?;
    let n = results.len().max(1) as f64;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| v[v.len() / 2])
    };
    let evals: Vec<TrajectoryEval> = results
        .iter()
        .filter_map(|r| r.prediction.clone())
        .collect();
    let prediction = summarize(&evals, results.len() - evals.len(), 0.1, 0.025, 0.8);
    Ok(SessionReport {
        balls: results.len(),
        hits,
        returns,
        hit_rate: hits as f64 / n,
        return_rate: returns as f64 / n,
        seed,
        controller: session.agents.controller_name(),
        base: config.robot.base.as_str(),
        racket: protocol.world.racket.as_str(),
        falls: session.falls(),
        contact_s: session.contact_s(),
        sim_s: session.sim().time(),
        wall_s: started.elapsed().as_secs_f64(),
        base_error_median: median(results.iter().filter_map(|r| r.base_error).collect()),
        racket_pos_error_median: median(
            results.iter().filter_map(|r| r.racket_pos_error).collect(),
        ),
        racket_vel_error_median: median(
            results.iter().filter_map(|r| r.racket_vel_error).collect(),
        ),
        prediction,
        calibration: session.calibration,
        safety: session.safety_counts(),
        results,
    })
}

/// Why a rally ended (JSON and reports: `missed: floor`, `hit_not_returned:
/// net`, `opponent_missed`, `opponent missed: ...`, `shot_limit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RallyEnd {
    /// Our robot did not return the ball.
    Ours(Outcome, VerdictReason),
    /// The scripted opponent did not strike our return.
    OpponentMissed,
    /// The opponent G1 did not return the ball.
    Opponent(Outcome, VerdictReason),
    /// We returned the shot limit.
    ShotLimit,
}

impl std::fmt::Display for RallyEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RallyEnd::Ours(o, why) => write!(f, "{}: {why}", o.as_str()),
            RallyEnd::OpponentMissed => f.write_str("opponent_missed"),
            RallyEnd::Opponent(o, why) => write!(f, "opponent {}: {why}", o.as_str()),
            RallyEnd::ShotLimit => f.write_str("shot_limit"),
        }
    }
}

impl Serialize for RallyEnd {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One of our shots in a rally: the verdict and what the strike met.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RallyShot {
    pub outcome: Outcome,
    pub reason: VerdictReason,
    /// The last plan's swing (JSON: 0 forehand, 1 backhand).
    pub swing: Option<Swing>,
    /// The last plan's racket position at the strike (table frame), m.
    pub strike_point: Option<[f64; 3]>,
    /// Where the incoming ball flew through the hit plane (y, z), m; none
    /// when the racket met it before the plane or it never got there.
    pub crossing: Option<[f64; 2]>,
    /// Its speed there, m/s.
    pub crossing_speed: Option<f64>,
    /// Racket against the last plan at its strike time, m and m/s, and the
    /// pelvis from the plan's base target then, m.
    pub racket_pos_error: Option<f64>,
    pub racket_vel_error: Option<f64>,
    pub base_error: Option<f64>,
    /// Seconds since our previous shot that our robot touched the world
    /// with a body other than its feet (see [`BallResult::contact_s`]).
    pub contact_s: f64,
}

/// The result of `hitter sim rally`.
#[derive(Debug, Clone, Serialize)]
pub struct RallyReport {
    /// Consecutive balls our robot returned.
    pub shots: usize,
    /// Balls the opponent returned in the rally.
    pub opponent_shots: usize,
    /// Why the rally ended: `missed: ...`, `hit_not_returned: ...`,
    /// `opponent_missed` (scripted), `opponent missed: ...` /
    /// `opponent hit_not_returned: ...` (G1) or `shot_limit`.
    pub ended_by: RallyEnd,
    pub seed: u64,
    pub opponent: &'static str,
    pub base: &'static str,
    /// `arm` or `oracle`, as [`SessionReport::racket`].
    pub racket: &'static str,
    /// Times our robot fell.
    pub falls: usize,
    /// Seconds a body of ours other than the feet touched the floor, table or net.
    pub contact_s: f64,
    pub max_shots: usize,
    pub sim_s: f64,
    pub wall_s: f64,
    /// Our planner's on-line calibration at the end.
    pub calibration: Option<CalibrationMsg>,
    /// Each of our shots in order (`shots` returned ones, then the one
    /// that ended the rally, if ours did).
    pub our_shots: Vec<RallyShot>,
}

/// A rally: the launcher's first protocol serve, then the opponent
/// (`g1`: a second G1 with the same controller) returns our returns.
#[allow(clippy::too_many_arguments)]
pub fn run_rally(
    seed: u64,
    max_shots: usize,
    spec: &ControllerSpec,
    base: BaseMode,
    g1_opponent: bool,
    planner: PlannerConfig,
    world: World,
    log: Option<&Path>,
    progress: impl FnMut(usize),
) -> Result<RallyReport> {
    if max_shots == 0 {
        return Err(RehearsalError::Settings(
            "a rally needs a shot limit of at least 1".into(),
        ));
    }
    let started = std::time::Instant::now();
    let protocol = Protocol {
        seed,
        balls: 1,
        planner,
        launcher: LauncherConfig::default(),
        base,
        base_limits: Default::default(),
        world,
        safety: None,
    };
    let agents = InProcess::boxed(spec, protocol.planner)?;
    let (config, serves, mut session) = seeded_session(&protocol, agents, log)?;
    // A rally is one ball: `[random]` draws its world once.
    if let Some(ball) = protocol.world.ball_for(seed, 0) {
        session.set_world_ball(ball)?;
    }
    let mut opponent = if g1_opponent {
        session.add_rival(spec, protocol.planner)?;
        RallyOpponent::G1
    } else {
        let o = Opponent::new(OpponentConfig::default(), config.ball, config.table, seed);
        RallyOpponent::Scripted(Box::new(o))
    };
    let (our_shots, opponent_shots, ended_by) =
        session.rally(&serves[0], &mut opponent, max_shots, progress)?;
    let shots = our_shots
        .iter()
        .filter(|s| s.outcome == Outcome::Returned)
        .count();
    session.note("summary", &format!("{shots} shots, ended by {ended_by}"))?;
    session.finish_log()?;
    Ok(RallyReport {
        shots,
        opponent_shots,
        ended_by,
        seed,
        opponent: if g1_opponent { "g1" } else { "scripted" },
        base: base.as_str(),
        racket: protocol.world.racket.as_str(),
        falls: session.falls(),
        contact_s: session.contact_s(),
        max_shots,
        sim_s: session.sim().time(),
        wall_s: started.elapsed().as_secs_f64(),
        calibration: session.calibration,
        our_shots,
    })
}

/// What the base name means, for the text reports.
fn base_note(base: &str) -> &'static str {
    match base {
        "kinematic" => " (pelvis moved kinematically, no legs)",
        "floating" => " (on its own legs: holosoma's locomotion policy)",
        _ => "",
    }
}

impl std::fmt::Display for SessionReport {
    /// The summary `hitter sim` prints: rates, racket error, the 0.3 s prediction.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} balls: {} hit ({:.1}%), {} returned ({:.1}%); seed {}, {} controller, {} base{}{}; {} falls; {:.1} s of contacts besides the feet; {:.1} s simulated in {:.1} s",
            self.balls,
            self.hits,
            100.0 * self.hit_rate,
            self.returns,
            100.0 * self.return_rate,
            self.seed,
            self.controller,
            self.base,
            base_note(self.base),
            racket_note(self.racket),
            self.falls,
            self.contact_s,
            self.sim_s,
            self.wall_s
        )?;
        if let Some(b) = self.base_error_median {
            writeln!(
                f,
                "pelvis at the planned strike time: median {:.1} cm from the plan's base target",
                100.0 * b
            )?;
        }
        if let (Some(p), Some(v)) = (self.racket_pos_error_median, self.racket_vel_error_median) {
            writeln!(
                f,
                "racket at the planned strike time: median {:.1} cm, {v:.2} m/s from the plan",
                100.0 * p
            )?;
        }
        if let Some(c) = &self.calibration {
            writeln!(f, "{}", calibration_line(c))?;
        }
        if let Some(c) = &self.safety {
            writeln!(
                f,
                "safety layer, limits that acted (joint x 500 Hz tick): position {}, rate {}, torque {}, \
                 velocity {}, not finite {}; watchdog {}",
                c.position, c.rate, c.torque, c.velocity, c.not_finite, c.watchdog
            )?;
        }
        if let Some(b) = self.prediction.bin(0.3).filter(|b| b.valid > 0) {
            writeln!(
                f,
                "hit-point prediction 0.3 s before the crossing: median {:.1} cm, {:.1} ms ({} frames)",
                100.0 * b.pos_median,
                1e3 * b.time_median,
                b.valid
            )?;
        }
        Ok(())
    }
}

impl std::fmt::Display for RallyReport {
    /// The line `hitter sim rally` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "rally of {} returns ({} by the opponent), ended by {}; seed {}, {} opponent, {} base{}{}; {} falls; {:.1} s of contacts besides the feet; {:.1} s simulated in {:.1} s",
            self.shots,
            self.opponent_shots,
            self.ended_by,
            self.seed,
            self.opponent,
            self.base,
            base_note(self.base),
            racket_note(self.racket),
            self.falls,
            self.contact_s,
            self.sim_s,
            self.wall_s
        )?;
        if let Some(c) = &self.calibration {
            write!(f, "\n{}", calibration_line(c))?;
        }
        Ok(())
    }
}

/// What a report's line says of an oracle racket (nothing of the arm's).
fn racket_note(racket: &str) -> &'static str {
    if racket == "oracle" {
        ", oracle racket (every ball struck exactly as planned)"
    } else {
        ""
    }
}

/// The calibration's estimates in one line of a report.
fn calibration_line(c: &CalibrationMsg) -> String {
    let [drags, bounces, returns] = c.observations;
    let rejected: u32 = c.rejected.iter().sum();
    format!(
        "calibration ({}; {drags} drag windows, {bounces} bounces, {returns} returns, {rejected} rejected): \
         drag_k {:.4} ± {:.4}, restitution_h {:.3} ± {:.3}, restitution_v {:.3} ± {:.3}, \
         racket_restitution {:.3} ± {:.3}, racket velocity bias {:+.2} ± {:.2} m/s",
        if c.enabled { "applied" } else { "estimated, not applied" },
        c.drag_k[0],
        c.drag_k[1],
        c.restitution_h[0],
        c.restitution_h[1],
        c.restitution_v[0],
        c.restitution_v[1],
        c.racket_restitution[0],
        c.racket_restitution[1],
        c.racket_velocity_bias[0],
        c.racket_velocity_bias[1],
    )
}
