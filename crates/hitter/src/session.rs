//! `hitter sim`: HITTER's protocol in the simulator, planner and striking
//! controller in the loop, in one process.

use anyhow::Result;
use g1_sim::game::{protocol, LauncherConfig, Outcome, Referee, Serve};
use g1_sim::{ModelSource, Sim, SimConfig};
use mocap_io::convert::PlannerPipeline;
use mocap_io::{MocapFrame, StrikeCommand};
use planner::PlannerConfig;
use policy_runtime::control::{Controller, JointCommand};
use policy_runtime::obs::TaskCommand;
use serde::Serialize;
use strike_control::{StrikeController, StrikeSettings};

/// Longest a ball may take from the serve to the verdict, s.
const BALL_TIMEOUT: f64 = 3.0;
/// Time between balls for the robot to settle, s.
const BETWEEN_BALLS: f64 = 0.6;

/// One ball of the session.
#[derive(Debug, Clone, Serialize)]
pub struct BallResult {
    /// Ball number.
    pub index: usize,
    /// Target (y, z) on the hit plane.
    pub target: [f64; 2],
    /// Serve speed, m/s.
    pub speed: f64,
    /// The referee's verdict.
    pub outcome: Outcome,
    /// Why.
    pub reason: &'static str,
    /// Forehand (0) or backhand (1) in the last plan, if any.
    pub swing: Option<u8>,
    /// Racket position error at contact against the last plan, m.
    pub racket_pos_error: Option<f64>,
    /// Racket velocity error at contact against the last plan, m/s.
    pub racket_vel_error: Option<f64>,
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
    pub controller: &'static str,
    pub base: &'static str,
    pub sim_s: f64,
    pub wall_s: f64,
    pub results: Vec<BallResult>,
}

/// Everything in the loop.
pub struct Session {
    sim: Sim,
    pipeline: PlannerPipeline,
    controller: StrikeController,
    command: JointCommand,
    latest: StrikeCommand,
    /// The last valid plan of this ball, and the racket error once its strike time passed.
    plan: Option<StrikeCommand>,
    strike_error: Option<(f64, f64)>,
    base_target: [f64; 2],
    control_every: u64,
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
    pub fn new(config: SimConfig, model: &ModelSource, settings: StrikeSettings) -> Result<Self> {
        let sim = Sim::new(config, model)?;
        let control_every = (settings.dt / config.dt).round().max(1.0) as u64;
        let mut controller = StrikeController::new(settings)?;
        controller.reset(&sim.robot_state());
        let base = sim.robot_state().base_pos;
        Ok(Self {
            sim,
            // The model controller strikes with the right arm on its own side.
            pipeline: PlannerPipeline::new(PlannerConfig {
                forehand_only: true,
                ..PlannerConfig::default()
            })?,
            controller,
            command: JointCommand::default(),
            latest: StrikeCommand::default(),
            plan: None,
            strike_error: None,
            base_target: [base[0], base[1]],
            control_every,
        })
    }

    /// One physics step with the planner on every mocap frame and the controller at its rate.
    fn step(&mut self, referee: &mut Referee) -> Result<()> {
        let before = self.sim.time();
        self.sim.step();
        let frames: Vec<_> = self.sim.drain_mocap().collect();
        for f in &frames {
            let (_, strike) = self.pipeline.step(&mocap_message(f));
            self.latest = strike;
            if strike.valid {
                self.plan = Some(strike);
            }
        }
        for c in self.sim.drain_contacts() {
            referee.contact(&c);
        }
        // The racket against the plan when the planned strike time passes.
        if let (Some(plan), None) = (self.plan, self.strike_error) {
            if before < plan.t_strike && self.sim.time() >= plan.t_strike {
                let (frame, v, _) = self.sim.racket();
                let dp = frame.translation.vector - nalgebra::Vector3::from(plan.racket_pos);
                let dv = v - nalgebra::Vector3::from(plan.racket_vel);
                self.strike_error = Some((dp.norm(), dv.norm()));
            }
        }
        if self.sim.steps().is_multiple_of(self.control_every) {
            let now = self.sim.time();
            let s = &self.latest;
            let task = if s.valid {
                self.base_target = s.base_target;
                TaskCommand {
                    base_target_xy: s.base_target,
                    racket_pos: s.racket_pos,
                    racket_vel: s.racket_vel,
                    time_to_strike: s.t_strike - now,
                }
            } else {
                TaskCommand {
                    base_target_xy: self.base_target,
                    racket_pos: [0.0; 3],
                    racket_vel: [0.0; 3],
                    time_to_strike: -1.0,
                }
            };
            let state = self.sim.robot_state();
            self.controller.step(&state, &task, &mut self.command)?;
            self.sim.set_command(&self.command)?;
            self.sim.set_base_target(self.base_target);
        }
        Ok(())
    }

    /// Plays one serve to its verdict.
    pub fn play(&mut self, serve: &Serve) -> Result<BallResult> {
        let mut referee = Referee::new();
        self.plan = None;
        self.strike_error = None;
        self.sim.launch(&serve.launch)?;
        let start = self.sim.time();
        while referee.verdict().is_none() && self.sim.time() - start < BALL_TIMEOUT {
            self.step(&mut referee)?;
        }
        let (outcome, reason) = referee.verdict().unwrap_or_else(|| referee.time_up());
        self.sim.remove_ball();
        let settle = self.sim.time();
        let mut idle = Referee::new();
        while self.sim.time() - settle < BETWEEN_BALLS {
            self.step(&mut idle)?;
        }
        let swing = self.plan.map(|p| p.swing);
        let (pos_err, vel_err) = self
            .strike_error
            .map_or((None, None), |(p, v)| (Some(p), Some(v)));
        Ok(BallResult {
            index: serve.index,
            target: serve.target,
            speed: serve.speed,
            outcome,
            reason,
            swing,
            racket_pos_error: pos_err,
            racket_vel_error: vel_err,
        })
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }
}

/// Runs HITTER's protocol: `balls` serves from `seed`.
pub fn run_protocol(
    balls: usize,
    seed: u64,
    settings: StrikeSettings,
    mut progress: impl FnMut(&BallResult),
) -> Result<SessionReport> {
    let started = std::time::Instant::now();
    let config = SimConfig {
        seed,
        ..SimConfig::default()
    };
    let serves = protocol(
        &LauncherConfig::default(),
        &config.ball,
        &config.table,
        balls,
        seed,
    )?;
    let mut session = Session::new(config, &ModelSource::Builtin, settings)?;
    let mut results = Vec::with_capacity(balls);
    for serve in &serves {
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
    let n = results.len().max(1) as f64;
    Ok(SessionReport {
        balls: results.len(),
        hits,
        returns,
        hit_rate: hits as f64 / n,
        return_rate: returns as f64 / n,
        seed,
        controller: "model",
        base: config.robot.base.as_str(),
        sim_s: session.sim().time(),
        wall_s: started.elapsed().as_secs_f64(),
        results,
    })
}
