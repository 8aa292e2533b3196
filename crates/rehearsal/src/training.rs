//! A training environment: HITTER's MDP on the session's own loop.
//!
//! One [`StrikeEnv`] is one simulated world playing protocol serves, one
//! episode per ball (serve → verdict → settle). Each step is one 50 Hz
//! control period: the learner's raw action `a` (29 floats, SDK order)
//! becomes the joint targets `q* = q_ready + ACTION_SCALE · a` held for the
//! period at the teacher's PD gains. The teacher (the model striking
//! controller) keeps running at its own rate on the same states, so every
//! step also yields its action, the label of distillation (DAgger): its
//! targets with its feed-forward torque folded in (`q + τ_ff / kp`, the same
//! PD torque at the tick).
//!
//! Observations come from the runtime's own [`ObservationBuilder`], built
//! from the same [`PolicyMetadata`] a deployed policy carries
//! ([`StrikeEnv::metadata_for`]), so training and `hitter sim
//! --controller` cannot disagree on a vector. Episodes reset in the same
//! step (the returned observation is the next ball's first).

use crate::error::{RehearsalError, Result};
use crate::session::{
    seeded_session, session_planner, BallInPlay, InProcess, Protocol, Session, EPISODE_S,
};
use crate::world::World;
use g1_model::{JointCommand, RobotState, JOINTS, NUM_JOINTS};
use g1_sim::game::{LauncherConfig, Outcome, Serve};
use g1_sim::{BaseMode, SimConfig, WorldContacts};
use nodes::ControllerSpec;
use policy_runtime::{
    ActionMap, CriticExtras, ObsConfig, ObsLayout, ObservationBuilder, PolicyMetadata, TaskCommand,
};
use serde::{Deserialize, Serialize};
use strike_control::StrikeSettings;

/// The student's joint target per unit of raw action, rad.
pub const ACTION_SCALE: f64 = 0.5;
/// The student's control period, s (HITTER's policy runs at 50 Hz).
pub const STUDENT_DT: f64 = 0.02;
/// Serves aimed per round: one protocol's worth. Aiming a serve costs about
/// 70 ms (a grid search over launch velocities), a third of a ball's
/// simulation, so each round is played [`ROUND_REPLAYS`] times, in a fresh
/// order each time (the mocap noise and the robot's state differ).
const SERVES_PER_ROUND: usize = 26;
const ROUND_REPLAYS: usize = 4;
/// Training seeds are offset so that no training serve is an evaluation
/// serve of `hitter sim --seed 1..` (those use the seed itself).
const TRAINING_SEED_OFFSET: u64 = 1 << 32;

/// Reward weights: each term's value per step times its weight is summed
/// (see [`RewardTerms`]). The defaults are this project's choices, scaled
/// so that a well-tracked strike earns terms of order 1 per step near the
/// strike time; they are not HITTER's (its paper does not list its weights).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// `exp(−|Δp|² / 0.05²)` of the racket against the plan, in the strike window.
    pub racket_pos: f64,
    /// `exp(−|Δv|² / 1²)` of the racket velocity, in the strike window.
    pub racket_vel: f64,
    /// `exp(−(1 − |n · n*|) / 0.05)` of the racket face normal against the plan's, in the window.
    pub racket_orient: f64,
    /// `exp(−|Δxy|² / 0.1²)` of the pelvis against the base target, before the strike.
    pub base_pos: f64,
    /// 1 per step on its feet.
    pub survival: f64,
    /// `|a − a_prev|²`.
    pub action_rate: f64,
    /// Radians beyond 95 % of each joint's range, summed.
    pub joint_limits: f64,
    /// `Σ (τ / τ_max)²`.
    pub torques: f64,
    /// 1 on the step the referee calls the ball returned.
    pub returned: f64,
    /// 1 on the step the robot falls.
    pub fell: f64,
    /// `Σ |v_foot|²` over the feet touching the floor, on the floating base
    /// (0 on the others, whose pelvis drags the feet): unitree_rl_gym's
    /// `contact_no_vel` for the G1, at its weight.
    pub foot_slip: f64,
    /// Bodies other than the feet touching the floor, table or net (a knee
    /// down, the racket on the table): legged_gym's `collision`, at its
    /// default weight.
    pub contacts: f64,
    /// Half-width of the strike window, s: racket terms count with weight
    /// `exp(−(t_strike − t)² / window²)`.
    pub strike_window: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            racket_pos: 2.0,
            racket_vel: 1.0,
            racket_orient: 0.5,
            base_pos: 0.2,
            survival: 0.05,
            action_rate: -0.01,
            joint_limits: -1.0,
            torques: -0.01,
            returned: 10.0,
            fell: -20.0,
            foot_slip: -0.2,
            contacts: -1.0,
            strike_window: 0.05,
        }
    }
}

impl RewardWeights {
    /// From TOML (keys of this struct; missing keys keep the defaults).
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let w: Self = toml::from_str(text)
            .map_err(|e| RehearsalError::Settings(format!("reward weights: {e}")))?;
        w.validate()?;
        Ok(w)
    }

    /// The terms' weights, in [`RewardTerms::NAMES`] order.
    pub fn weights(&self) -> [f64; RewardTerms::NAMES.len()] {
        [
            self.racket_pos,
            self.racket_vel,
            self.racket_orient,
            self.base_pos,
            self.survival,
            self.action_rate,
            self.joint_limits,
            self.torques,
            self.returned,
            self.fell,
            self.foot_slip,
            self.contacts,
        ]
    }

    fn validate(&self) -> Result<()> {
        let named = RewardTerms::NAMES.iter().zip(self.weights());
        if let Some((name, v)) = named.into_iter().find(|(_, v)| !v.is_finite()) {
            return Err(RehearsalError::Settings(format!(
                "reward weight {name} = {v} is not finite"
            )));
        }
        if !(self.strike_window.is_finite() && self.strike_window > 0.0) {
            return Err(RehearsalError::Settings(format!(
                "reward strike_window = {} must be positive",
                self.strike_window
            )));
        }
        Ok(())
    }
}

/// Each reward term's value on one step, before its weight.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RewardTerms {
    pub racket_pos: f64,
    pub racket_vel: f64,
    pub racket_orient: f64,
    pub base_pos: f64,
    pub survival: f64,
    pub action_rate: f64,
    pub joint_limits: f64,
    pub torques: f64,
    pub returned: f64,
    pub fell: f64,
    pub foot_slip: f64,
    pub contacts: f64,
}

impl RewardTerms {
    /// The names, in [`RewardTerms::values`] order.
    pub const NAMES: [&'static str; 12] = [
        "racket_pos",
        "racket_vel",
        "racket_orient",
        "base_pos",
        "survival",
        "action_rate",
        "joint_limits",
        "torques",
        "returned",
        "fell",
        "foot_slip",
        "contacts",
    ];

    pub fn values(&self) -> [f64; Self::NAMES.len()] {
        [
            self.racket_pos,
            self.racket_vel,
            self.racket_orient,
            self.base_pos,
            self.survival,
            self.action_rate,
            self.joint_limits,
            self.torques,
            self.returned,
            self.fell,
            self.foot_slip,
            self.contacts,
        ]
    }

    /// The weighted sum.
    pub fn total(&self, w: &RewardWeights) -> f64 {
        self.values()
            .iter()
            .zip(w.weights())
            .map(|(v, w)| v * w)
            .sum()
    }
}

/// What the robot and its task were on one step (the reward's inputs).
#[derive(Debug, Clone, Copy)]
pub struct RewardInputs<'a> {
    pub state: &'a RobotState,
    pub task: &'a TaskCommand,
    /// Racket position and velocity (world) and face normal.
    pub racket_pos: [f64; 3],
    pub racket_vel: [f64; 3],
    pub racket_normal: [f64; 3],
    /// The plan's racket face normal (zero without a plan).
    pub plan_normal: [f64; 3],
    pub action: &'a [f32],
    pub prev_action: &'a [f32],
    pub torques: &'a [f64; NUM_JOINTS],
    pub returned: bool,
    pub fell: bool,
    /// What of the robot touches the world.
    pub contacts: &'a WorldContacts,
    /// Whether the feet carry the robot (the floating base): only then is
    /// a touching foot's motion a slip.
    pub feet_carry: bool,
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| a[i] * b[i]).sum()
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum()
}

/// The reward terms of one step (a pure function; tested on hand-built states).
pub fn reward_terms(r: &RewardInputs<'_>, window: f64) -> RewardTerms {
    let planned = r.task.time_to_strike >= 0.0 || r.task.racket_vel != [0.0; 3];
    let near = if planned {
        (-(r.task.time_to_strike / window).powi(2)).exp()
    } else {
        0.0
    };
    let before = planned && r.task.time_to_strike > 0.0;
    let base = r.state.base_pos;
    let base_d2 =
        (base[0] - r.task.base_target_xy[0]).powi(2) + (base[1] - r.task.base_target_xy[1]).powi(2);
    let limits = (0..NUM_JOINTS)
        .map(|k| {
            let j = &JOINTS[k];
            let (mid, half) = ((j.upper + j.lower) / 2.0, (j.upper - j.lower) / 2.0);
            ((r.state.q[k] - mid).abs() - 0.95 * half).max(0.0)
        })
        .sum();
    RewardTerms {
        racket_pos: near * (-dist2(&r.racket_pos, &r.task.racket_pos) / 0.05f64.powi(2)).exp(),
        racket_vel: near * (-dist2(&r.racket_vel, &r.task.racket_vel)).exp(),
        racket_orient: near * (-(1.0 - dot(&r.racket_normal, &r.plan_normal).abs()) / 0.05).exp(),
        base_pos: if before {
            (-base_d2 / 0.1f64.powi(2)).exp()
        } else {
            0.0
        },
        survival: if r.fell { 0.0 } else { 1.0 },
        action_rate: r
            .action
            .iter()
            .zip(r.prev_action)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum(),
        joint_limits: limits,
        torques: (0..NUM_JOINTS)
            .map(|k| (r.torques[k] / JOINTS[k].effort).powi(2))
            .sum(),
        returned: f64::from(u8::from(r.returned)),
        fell: f64::from(u8::from(r.fell)),
        foot_slip: if r.feet_carry {
            let c = r.contacts;
            (0..2)
                .filter(|&f| c.feet_touching[f])
                .map(|f| c.feet_velocity[f].iter().map(|v| v * v).sum::<f64>())
                .sum()
        } else {
            0.0
        },
        contacts: r.contacts.other_bodies as f64,
    }
}

/// One world's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvSettings {
    /// Seeds the serves and the mocap noise (offset from evaluation seeds).
    pub seed: u64,
    pub base: BaseMode,
    /// The teacher's settings (the model striking controller).
    pub teacher: StrikeSettings,
    pub rewards: RewardWeights,
    pub launcher: LauncherConfig,
    /// The simulated world (`--world`): its ball and mocap, and with
    /// `[random]` a fresh draw of the ball's keys for every served ball,
    /// so training sees a spread of labs (domain randomisation). The
    /// launcher stays aimed with today's ball, as in `hitter sim`. Default:
    /// today's world, the planner's own model.
    pub world: World,
}

impl Default for EnvSettings {
    fn default() -> Self {
        Self {
            seed: 0,
            base: BaseMode::Kinematic,
            teacher: StrikeSettings::default(),
            rewards: RewardWeights::default(),
            launcher: LauncherConfig::default(),
            world: World::default(),
        }
    }
}

/// What one step returns besides the observation.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepInfo {
    pub reward: f64,
    pub terms: RewardTerms,
    /// The ball is over (this step's observation is the next ball's first).
    pub done: bool,
    /// The ball ended by the timeout rather than a verdict.
    pub truncated: bool,
    /// The finished ball's verdict (with `done`).
    pub outcome: Option<Outcome>,
}

/// One simulated world as an environment (see the module docs).
pub struct StrikeEnv {
    settings: EnvSettings,
    session: Session,
    ball: Option<BallInPlay>,
    serves: Vec<Serve>,
    next_serve: usize,
    round: u64,
    builder: ObservationBuilder,
    default_q: [f64; NUM_JOINTS],
    action_map: ActionMap,
    kp: [f64; NUM_JOINTS],
    kd: [f64; NUM_JOINTS],
    action: [f32; NUM_JOINTS],
    prev_action: [f32; NUM_JOINTS],
    /// What the observation shows as the previous action (the one taken,
    /// unless [`StrikeEnv::step_observing`] says otherwise).
    shown_action: [f32; NUM_JOINTS],
    /// The teacher's targets at the last step (the critic's reference velocity).
    prev_ref_q: [f64; NUM_JOINTS],
    body_poses: Vec<[f64; 7]>,
    episode_steps: u64,
    /// This ball's verdict was seen (its `returned` reward paid).
    verdict_seen: bool,
}

impl StrikeEnv {
    /// World `index` of a batch seeded `settings.seed`.
    pub fn new(settings: &EnvSettings, index: u64) -> Result<Self> {
        settings.rewards.validate()?;
        settings
            .world
            .validate()
            .map_err(|e| RehearsalError::Settings(format!("training world: {e}")))?;
        if settings.world.racket.oracle {
            return Err(RehearsalError::Settings(
                "a training world cannot have an oracle racket: the learner's racket has to strike the ball".into(),
            ));
        }
        if settings.base == BaseMode::Floating {
            return Err(RehearsalError::Settings(
                "the training environment distils the model controller on the kinematic or fixed base; the floating base's teacher (the whole-body controller) is not supported yet".into(),
            ));
        }
        let seed = TRAINING_SEED_OFFSET + settings.seed.wrapping_mul(1 << 16) + index;
        let (session, serves) = Self::session(settings, seed)?;
        let default_q = strike_control::ready_pose();
        let (kp, kd) = settings.teacher.joint_gains();
        let config = ObsConfig::default();
        let bodies = config.critic_bodies.len();
        let metadata = Self::metadata_for(&settings.teacher);
        let builder = ObservationBuilder::for_metadata(config, &metadata)?;
        let mut env = Self {
            builder,
            settings: settings.clone(),
            session,
            ball: None,
            serves,
            next_serve: 0,
            round: seed,
            default_q,
            action_map: ActionMap::new(
                g1_model::JointOrder::sdk_order(),
                default_q,
                [ACTION_SCALE; NUM_JOINTS],
            ),
            kp,
            kd,
            action: [0.0; NUM_JOINTS],
            prev_action: [0.0; NUM_JOINTS],
            shown_action: [0.0; NUM_JOINTS],
            prev_ref_q: default_q,
            body_poses: vec![[0.0; 7]; bodies],
            episode_steps: 0,
            verdict_seen: false,
        };
        env.serve_next()?;
        Ok(env)
    }

    fn session(settings: &EnvSettings, seed: u64) -> Result<(Session, Vec<Serve>)> {
        let protocol = Protocol {
            seed,
            balls: SERVES_PER_ROUND,
            planner: session_planner(settings.base),
            launcher: settings.launcher,
            base: settings.base,
            base_limits: Default::default(),
            world: settings.world,
            safety: None,
        };
        let spec = ControllerSpec::Model(Box::new(settings.teacher));
        let agents = InProcess::boxed(&spec, protocol.planner)?;
        let (_, serves, session) = seeded_session(&protocol, agents, None)?;
        Ok((session, serves))
    }

    /// The metadata a policy trained with the default teacher carries
    /// (`metadata_props` of the exported ONNX): see [`StrikeEnv::metadata_for`].
    pub fn student_metadata() -> PolicyMetadata {
        Self::metadata_for(&StrikeSettings::default())
    }

    /// The metadata a policy trained against `teacher` carries: SDK joint
    /// order, the teacher's gains, the ready pose, [`ACTION_SCALE`],
    /// HITTER's actor observation.
    pub fn metadata_for(teacher: &StrikeSettings) -> PolicyMetadata {
        let (kp, kd) = teacher.joint_gains();
        let terms = ObsLayout::hitter_actor(&ObsConfig::default());
        PolicyMetadata {
            joint_names: g1_model::joint_names().map(String::from).to_vec(),
            joint_stiffness: kp.to_vec(),
            joint_damping: kd.to_vec(),
            default_joint_pos: strike_control::ready_pose().to_vec(),
            action_scale: vec![ACTION_SCALE; NUM_JOINTS],
            observation_names: Some(terms.names().into_iter().map(String::from).collect()),
            observation: None,
            gait_period: None,
            action_clip: None,
            provenance: None,
            source: "hitter_rs training environment".into(),
        }
    }

    /// Actor and critic observation sizes.
    pub fn dims(&self) -> (usize, usize) {
        (self.builder.actor_dim(), self.builder.critic_dim())
    }

    /// Serves the next ball (a fresh round of serves when this one has been
    /// played [`ROUND_REPLAYS`] times).
    fn serve_next(&mut self) -> Result<()> {
        if self.next_serve == self.serves.len() * ROUND_REPLAYS {
            self.round = self.round.wrapping_add(0x9e37_79b9);
            let protocol_seed = self.round;
            // Aimed with today's ball, as the first round (`seeded_session`).
            self.serves = g1_sim::game::protocol(
                &self.settings.launcher,
                &SimConfig::default().ball,
                &self.session.sim().config().table,
                self.session.sim().config().ball_model,
                SERVES_PER_ROUND,
                protocol_seed,
            )?;
            self.next_serve = 0;
        }
        let n = self.serves.len();
        // A fixed permutation per replay (an odd stride is coprime with 26).
        let replay = self.next_serve / n;
        let stride = [1, 7, 11, 17][replay % 4];
        let serve = self.serves[(self.next_serve * stride + replay) % n];
        // Every served ball draws its own world (`[random]`): the round's
        // seed and the ball's place in it pick the draw.
        if let Some(ball) = self.settings.world.ball_for(self.round, self.next_serve) {
            self.session.set_world_ball(ball)?;
        }
        self.next_serve += 1;
        self.ball = Some(self.session.start_ball(&serve)?);
        // The previous action carries over: a deployed policy is not reset
        // between balls either.
        self.episode_steps = 0;
        self.verdict_seen = false;
        Ok(())
    }

    /// The student's command for raw action `a` (SDK order): the runtime's
    /// own action map, as a deployed policy's (a non-finite action is an error).
    pub fn command_for(&self, a: &[f32; NUM_JOINTS]) -> Result<JointCommand> {
        let mut cmd = JointCommand {
            kp: self.kp,
            kd: self.kd,
            ..JointCommand::default()
        };
        self.action_map.targets(a, &mut cmd.q)?;
        Ok(cmd)
    }

    /// The teacher's latest command (its own targets, gains and feed-forward).
    pub fn teacher_command(&self) -> &JointCommand {
        self.session.agents_command()
    }

    /// The teacher's action now: its targets with its feed-forward folded
    /// in, as a raw action.
    pub fn teacher_action(&self, out: &mut [f32; NUM_JOINTS]) {
        let c = self.session.agents_command();
        for (k, a) in out.iter_mut().enumerate() {
            let kp = if c.kp[k] > 0.0 { c.kp[k] } else { self.kp[k] };
            let q = c.q[k] + c.tau_ff[k] / kp;
            *a = ((q - self.default_q[k]) / ACTION_SCALE) as f32;
        }
    }

    /// One control period: `action` (raw, SDK order) acts, or the teacher
    /// when `None` (an expert step of DAgger). Writes the next observation.
    pub fn step(
        &mut self,
        action: Option<&[f32; NUM_JOINTS]>,
        actor: &mut [f32],
        critic: &mut [f32],
    ) -> Result<StepInfo> {
        self.step_observing(action, None, actor, critic)
    }

    /// [`StrikeEnv::step`], with the observation's previous-action term set
    /// to `shown` instead of the action taken: an exploring learner shows
    /// its mean action, so that its exploration noise does not feed back
    /// into its own input (a deployed policy sees its own, noise-free action).
    pub fn step_observing(
        &mut self,
        action: Option<&[f32; NUM_JOINTS]>,
        shown: Option<&[f32; NUM_JOINTS]>,
        actor: &mut [f32],
        critic: &mut [f32],
    ) -> Result<StepInfo> {
        let taken = match action {
            Some(a) => *a,
            None => {
                let mut a = [0.0; NUM_JOINTS];
                self.teacher_action(&mut a);
                a
            }
        };
        if taken
            .iter()
            .chain(shown.into_iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(RehearsalError::Settings("a non-finite action".into()));
        }
        self.prev_action = self.action;
        self.action = taken;
        self.shown_action = *shown.unwrap_or(&taken);
        let command = action.map(|a| self.command_for(a)).transpose()?;
        self.session.set_command_override(command)?;
        let every = (STUDENT_DT / self.session.sim().config().dt).round() as u64;
        let until = (self.session.sim().steps() / every + 1) * every;
        let mut ball = self.ball.take().expect("a ball is always in play");
        let result = self.session.advance_ball(&mut ball, until)?;
        self.episode_steps += 1;
        let now = self.session.sim().time();
        let state = self.session.sim().robot_state();
        let task = self.session.task(now);
        let (frame, v, _) = self.session.sim().racket();
        let normal = frame.rotation * nalgebra::Vector3::z();
        let verdict = ball.verdict();
        let returned = !self.verdict_seen && verdict.is_some_and(|(o, _)| o == Outcome::Returned);
        self.verdict_seen |= verdict.is_some();
        let fell = self.session.sim().fallen();
        let terms = reward_terms(
            &RewardInputs {
                state: &state,
                task: &task,
                racket_pos: frame.translation.vector.into(),
                racket_vel: v.into(),
                racket_normal: normal.into(),
                plan_normal: self.session.plan_normal(),
                action: &self.action,
                prev_action: &self.prev_action,
                torques: self.session.sim().robot().torques(),
                returned,
                fell,
                contacts: &self.session.sim().world_contacts(),
                feet_carry: self.settings.base == BaseMode::Floating,
            },
            self.settings.rewards.strike_window,
        );
        let mut info = StepInfo {
            reward: terms.total(&self.settings.rewards),
            terms,
            ..StepInfo::default()
        };
        self.ball = Some(ball);
        if let Some(r) = result {
            info.done = true;
            info.truncated = r.reason == g1_sim::game::VerdictReason::Timeout;
            info.outcome = Some(r.outcome);
            self.serve_next()?;
        }
        self.observe(actor, critic)?;
        Ok(info)
    }

    /// Writes the actor and critic observations of the current state.
    pub fn observe(&mut self, actor: &mut [f32], critic: &mut [f32]) -> Result<()> {
        let now = self.session.sim().time();
        let state = self.session.sim().robot_state();
        let task = self.session.task(now);
        self.builder
            .actor(&state, &task, &self.shown_action, actor)?;
        let names = &self.builder.config().critic_bodies;
        for (pose, name) in self.body_poses.iter_mut().zip(names) {
            let p = self
                .session
                .sim()
                .link_pose(name)
                .ok_or_else(|| RehearsalError::Settings(format!("no link {name}")))?;
            let (t, q) = (p.translation.vector, p.rotation);
            *pose = [t.x, t.y, t.z, q.w, q.i, q.j, q.k];
        }
        let c = self.session.agents_command();
        let ref_q = c.q;
        let dt = STUDENT_DT;
        let ref_dq: [f64; NUM_JOINTS] =
            std::array::from_fn(|k| (ref_q[k] - self.prev_ref_q[k]) / dt);
        self.prev_ref_q = ref_q;
        let time_left = (EPISODE_S - self.episode_steps as f64 * dt).max(0.0);
        self.builder.critic(
            &state,
            &task,
            &self.shown_action,
            &CriticExtras {
                body_poses: &self.body_poses,
                time_left,
                ref_q: &ref_q,
                ref_dq: &ref_dq,
            },
            critic,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ball_model::BallParams;

    fn standing() -> RobotState {
        RobotState {
            q: strike_control::ready_pose(),
            ..RobotState::standing([-1.8, 0.0, 0.76])
        }
    }

    fn planned(time_to_strike: f64) -> TaskCommand {
        TaskCommand {
            base_target_xy: [-1.8, 0.0],
            racket_pos: [-1.5, 0.2, 0.9],
            racket_vel: [2.0, 0.0, 0.5],
            time_to_strike,
        }
    }

    fn inputs<'a>(
        state: &'a RobotState,
        task: &'a TaskCommand,
        torques: &'a [f64; NUM_JOINTS],
        actions: (&'a [f32], &'a [f32]),
    ) -> RewardInputs<'a> {
        RewardInputs {
            state,
            task,
            racket_pos: task.racket_pos,
            racket_vel: task.racket_vel,
            racket_normal: [0.0, 0.0, 1.0],
            plan_normal: [0.0, 0.0, 1.0],
            action: actions.0,
            prev_action: actions.1,
            torques,
            returned: false,
            fell: false,
            contacts: &STANDING,
            feet_carry: true,
        }
    }

    /// Both feet flat and still, nothing else touching.
    const STANDING: WorldContacts = WorldContacts {
        feet_touching: [true, true],
        feet_velocity: [[0.0; 3]; 2],
        other_bodies: 0,
    };

    const ZERO: [f32; NUM_JOINTS] = [0.0; NUM_JOINTS];
    const TAU: [f64; NUM_JOINTS] = [0.0; NUM_JOINTS];

    #[test]
    fn a_racket_on_the_plan_at_the_strike_time_earns_every_racket_term() {
        let (state, task) = (standing(), planned(0.0));
        let t = reward_terms(&inputs(&state, &task, &TAU, (&ZERO, &ZERO)), 0.05);
        assert_eq!(
            (t.racket_pos, t.racket_vel, t.racket_orient),
            (1.0, 1.0, 1.0)
        );
        // At the strike the base term is over; the face flipped is the same face.
        assert_eq!((t.base_pos, t.survival, t.joint_limits), (0.0, 1.0, 0.0));
        let mut r = inputs(&state, &task, &TAU, (&ZERO, &ZERO));
        r.racket_normal = [0.0, 0.0, -1.0];
        assert_eq!(reward_terms(&r, 0.05).racket_orient, 1.0);
    }

    #[test]
    fn racket_terms_fall_off_with_the_error_and_away_from_the_strike_time() {
        let (state, task) = (standing(), planned(0.0));
        let mut r = inputs(&state, &task, &TAU, (&ZERO, &ZERO));
        r.racket_pos[1] += 0.05;
        r.racket_vel[0] += 1.0;
        let t = reward_terms(&r, 0.05);
        assert!((t.racket_pos - (-1.0f64).exp()).abs() < 1e-12);
        assert!((t.racket_vel - (-1.0f64).exp()).abs() < 1e-12);
        // One window before the strike: weight e^-1, and the base term counts.
        let early = planned(0.05);
        let t = reward_terms(&inputs(&state, &early, &TAU, (&ZERO, &ZERO)), 0.05);
        assert!((t.racket_pos - (-1.0f64).exp()).abs() < 1e-12);
        assert_eq!(t.base_pos, 1.0);
        // Without a plan nothing racket-related is paid.
        let idle = TaskCommand {
            base_target_xy: [-1.8, 0.0],
            racket_pos: [0.0; 3],
            racket_vel: [0.0; 3],
            time_to_strike: -1.0,
        };
        let t = reward_terms(&inputs(&state, &idle, &TAU, (&ZERO, &ZERO)), 0.05);
        assert_eq!(
            (t.racket_pos, t.racket_vel, t.racket_orient, t.base_pos),
            (0.0, 0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn penalties_measure_what_they_name() {
        let mut state = standing();
        let elbow = &JOINTS[25];
        state.q[25] = elbow.upper + 0.1; // 0.1 rad beyond the limit
        let half = (elbow.upper - elbow.lower) / 2.0;
        let mut tau = TAU;
        tau[25] = elbow.effort / 2.0;
        let mut a = ZERO;
        a[3] = 0.5;
        let task = planned(0.3);
        let t = reward_terms(&inputs(&state, &task, &tau, (&a, &ZERO)), 0.05);
        assert!(
            (t.joint_limits - (0.1 + 0.05 * half)).abs() < 1e-9,
            "{}",
            t.joint_limits
        );
        assert!((t.torques - 0.25).abs() < 1e-12);
        assert!((t.action_rate - 0.25).abs() < 1e-12);
        let w = RewardWeights::default();
        let expected: f64 = (0..RewardTerms::NAMES.len())
            .map(|i| t.values()[i] * w.weights()[i])
            .sum();
        assert_eq!(t.total(&w), expected);
        assert_eq!((t.foot_slip, t.contacts), (0.0, 0.0), "standing still");
    }

    #[test]
    fn a_touching_foot_that_moves_slips_and_other_bodies_down_are_counted() {
        let (state, task) = (standing(), planned(0.3));
        // The left foot slides at 0.3 m/s, the right one swings in the air.
        let sliding = WorldContacts {
            feet_touching: [true, false],
            feet_velocity: [[0.3, 0.0, 0.0], [2.0, 0.0, 1.0]],
            other_bodies: 2,
        };
        let mut r = inputs(&state, &task, &TAU, (&ZERO, &ZERO));
        r.contacts = &sliding;
        let t = reward_terms(&r, 0.05);
        assert!((t.foot_slip - 0.09).abs() < 1e-12, "{}", t.foot_slip);
        assert_eq!(t.contacts, 2.0);
        // A kinematic pelvis drags its feet: no slip is the policy's.
        r.feet_carry = false;
        let t = reward_terms(&r, 0.05);
        assert_eq!((t.foot_slip, t.contacts), (0.0, 2.0));
        let w = RewardWeights::default();
        assert_eq!((w.foot_slip, w.contacts), (-0.2, -1.0));
    }

    #[test]
    fn reward_weights_from_toml_keep_defaults_and_name_bad_keys() {
        let w = RewardWeights::from_toml_str("racket_pos = 3.0").unwrap();
        assert_eq!(w.racket_pos, 3.0);
        assert_eq!(w.torques, RewardWeights::default().torques);
        let e = RewardWeights::from_toml_str("racket_poz = 3.0").unwrap_err();
        assert!(e.to_string().contains("racket_poz"), "{e}");
        let e = RewardWeights::from_toml_str("strike_window = 0.0").unwrap_err();
        assert!(e.to_string().contains("strike_window"), "{e}");
        let e = RewardWeights::from_toml_str("fell = nan").unwrap_err();
        assert!(e.to_string().contains("fell"), "{e}");
    }

    #[test]
    fn the_student_metadata_is_what_the_runtime_loads() {
        let m = StrikeEnv::student_metadata();
        let order = m.validate(NUM_JOINTS).expect("valid for the G1");
        assert!(order.is_sdk_order());
        let b = ObservationBuilder::for_metadata(ObsConfig::default(), &m).unwrap();
        let names: Vec<String> = b.actor_terms().iter().map(|s| s.to_string()).collect();
        assert_eq!(m.observation_names.as_ref(), Some(&names));
        assert_eq!(b.actor_dim(), policy_runtime::ACTOR_DIM);
        // The gains are the teacher's, joint by joint.
        let (kp, kd) = StrikeSettings::default().joint_gains();
        assert_eq!(m.joint_stiffness, kp.to_vec());
        assert_eq!(m.joint_damping, kd.to_vec());
    }

    /// Plays no ball: moves `env` on to the next serve `n` times, recording
    /// the simulated ball's racket restitution of each served ball.
    fn serve_through(env: &mut StrikeEnv, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                let e = env.session.sim().config().ball.racket_restitution;
                env.serve_next().unwrap();
                e
            })
            .collect()
    }

    #[test]
    fn a_world_draws_every_served_ball_its_own_physics_and_keeps_the_serves() {
        // Drag too: a serve aimed with a drawn ball would fly another way.
        let text = "[random]\nracket_restitution = [0.78, 0.90]\ndrag_k = [0.0923, 0.1249]\n[mocap]\nrate_hz = 240.0\n";
        let world = World::from_toml_str(text, "spread.toml").unwrap();
        let mut spread = StrikeEnv::new(
            &EnvSettings {
                world,
                ..EnvSettings::default()
            },
            3,
        )
        .unwrap();
        let mut today = StrikeEnv::new(&EnvSettings::default(), 3).unwrap();
        assert_eq!(spread.session.sim().config().mocap.rate, 240.0);
        // A round and a few balls: past the point where the serves are aimed anew.
        let balls = SERVES_PER_ROUND * ROUND_REPLAYS + 6;
        let drawn = serve_through(&mut spread, balls);
        assert!(drawn.iter().all(|e| (0.78..=0.90).contains(e)), "{drawn:?}");
        let mut distinct = drawn.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        assert!(
            distinct.len() > balls * 9 / 10,
            "{} distinct draws",
            distinct.len()
        );
        let (lo, hi) = (distinct[0], distinct[distinct.len() - 1]);
        assert!(lo < 0.80 && hi > 0.88, "draws cover the range: {lo}..{hi}");
        // Today's world keeps today's ball; both aim the launcher with it,
        // so the serves of the second round are the same too.
        let default = BallParams::default().racket_restitution;
        assert!(serve_through(&mut today, balls)
            .iter()
            .all(|&e| e == default));
        assert_eq!(spread.serves, today.serves);
        assert_eq!(spread.round, today.round);
    }

    #[test]
    fn an_oracle_or_unphysical_training_world_is_refused_by_name() {
        let oracle = World::from_toml_str("[racket]\noracle = true\n", "o.toml").unwrap();
        let settings = EnvSettings {
            world: oracle,
            ..EnvSettings::default()
        };
        let e = StrikeEnv::new(&settings, 0).err().expect("refused");
        assert!(e.to_string().contains("oracle"), "{e}");
        let mut world = World::default();
        world.mocap.noise_std_m = -1.0;
        let settings = EnvSettings {
            world,
            ..EnvSettings::default()
        };
        let e = StrikeEnv::new(&settings, 0).err().expect("refused");
        assert!(e.to_string().contains("noise_std_m"), "{e}");
    }

    #[test]
    fn the_floating_base_is_refused_with_the_reason() {
        let settings = EnvSettings {
            base: BaseMode::Floating,
            ..EnvSettings::default()
        };
        let e = StrikeEnv::new(&settings, 0).err().expect("refused");
        assert!(e.to_string().contains("floating"), "{e}");
    }
}
