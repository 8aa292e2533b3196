//! `hitter sim walk`: the locomotion policy alone on the floating base, to
//! check that a policy trained elsewhere walks in this simulator (sim-to-sim,
//! compared with MuJoCo by `crates/g1_sim/benches/mujoco_walk.py`).

use crate::error::{RehearsalError, Result};
use g1_model::{JointCommand, RobotState};
use g1_sim::{BaseMode, ModelSource, RobotConfig, Sim, SimConfig};
use nalgebra::Vector3;
use policy_runtime::locomotion::LOCOMOTION_DT;
use policy_runtime::LocomotionPolicy;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// Seconds of standing (zero command) before the first command.
pub const STAND_S: f64 = 1.0;
/// How long each command of a random schedule holds, s.
pub const RANDOM_HOLD_S: f64 = 3.0;
/// Where the robot walks: far behind our end of the table, so no command
/// walks it into the table.
pub const WALK_BASE_XY: [f64; 2] = [-8.0, 0.0];

/// What to walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkSettings {
    /// Constant command after the standing second: vx, vy (pelvis frame,
    /// m/s), yaw rate (rad/s); ignored with `random`.
    pub command: [f64; 3],
    /// Total simulated time, s (standing included).
    pub seconds: f64,
    /// Seed of the random schedule and the simulator.
    pub seed: u64,
    /// A new command every [`RANDOM_HOLD_S`] drawn from the ranges below.
    pub random: bool,
}

/// The longest walk, s (an hour: 1.8 M physics steps, about 2 minutes).
pub const MAX_WALK_S: f64 = 3600.0;

impl WalkSettings {
    /// A duration past the standing second and at most [`MAX_WALK_S`], a
    /// command inside the policy's trained range.
    pub fn validate(&self) -> Result<()> {
        if !(self.seconds.is_finite() && self.seconds > STAND_S && self.seconds <= MAX_WALK_S) {
            return Err(RehearsalError::Settings(format!(
                "--seconds {} must exceed the {STAND_S} s of standing and be at most {MAX_WALK_S} s",
                self.seconds
            )));
        }
        if self.command.iter().any(|v| !v.is_finite() || v.abs() > 1.0) {
            return Err(RehearsalError::Settings(format!(
                "the command {:?} is outside the policy's trained range (|v| ≤ 1 m/s, |ω| ≤ 1 rad/s)",
                self.command
            )));
        }
        Ok(())
    }
}

/// Ranges of random commands: vx, vy, yaw rate.
pub const RANDOM_RANGES: [[f64; 2]; 3] = [[-0.3, 0.6], [-0.4, 0.4], [-0.6, 0.6]];

/// One command of the schedule and what the robot did under it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    pub start: f64,
    pub end: f64,
    pub command: [f64; 3],
    /// Mean (vx, vy, ωz), pelvis frame, over the segment's second half.
    pub mean_velocity: [f64; 3],
}

/// `hitter sim walk`'s JSON.
#[derive(Debug, Clone, Serialize)]
pub struct WalkReport {
    pub engine: &'static str,
    /// The constant command; null for a random schedule (see `segments`).
    pub command: Option<[f64; 3]>,
    /// Mean (vx, vy, ωz), pelvis frame, over the last half of the run.
    pub mean_velocity: [f64; 3],
    pub fell: bool,
    pub fell_at: Option<f64>,
    /// Lowest pelvis height above the floor, m.
    pub pelvis_z_min: f64,
    pub steps: u64,
    pub sim_s: f64,
    pub wall_s: f64,
    pub seed: u64,
    pub segments: Vec<Segment>,
}

/// The command schedule: (start time, command) pairs, the standing second first.
pub fn schedule(settings: &WalkSettings) -> Vec<(f64, [f64; 3])> {
    let mut out = vec![(0.0, [0.0; 3])];
    if !settings.random {
        out.push((STAND_S, settings.command));
        return out;
    }
    let mut rng = StdRng::seed_from_u64(settings.seed);
    let mut t = STAND_S;
    while t < settings.seconds {
        let c = RANDOM_RANGES.map(|[lo, hi]| (rng.random_range(lo..=hi) * 100.0).round() / 100.0);
        out.push((t, c));
        t += RANDOM_HOLD_S;
    }
    out
}

/// Pelvis-frame (vx, vy) and yaw rate of a state.
fn body_velocity(state: &RobotState) -> [f64; 3] {
    let v = state
        .base_rotation()
        .inverse_transform_vector(&Vector3::from(state.base_lin_vel));
    [v.x, v.y, state.base_ang_vel[2]]
}

/// Runs the locomotion policy on the floating base under the settings'
/// schedule, stopping at the first fall.
pub fn walk(policy: &mut LocomotionPolicy, settings: &WalkSettings) -> Result<WalkReport> {
    settings.validate()?;
    let started = std::time::Instant::now();
    let config = SimConfig {
        seed: settings.seed,
        base_xy: WALK_BASE_XY,
        robot: RobotConfig {
            base: BaseMode::Floating,
            ..RobotConfig::default()
        },
        ..SimConfig::default()
    };
    let mut sim = Sim::new(config, &ModelSource::Builtin)?;
    let every = (LOCOMOTION_DT / config.dt).round() as u64;
    let total = (settings.seconds / config.dt).round() as u64;
    let plan = schedule(settings);
    policy.reset();
    let mut command = JointCommand::default();
    // (t, body velocity) at every policy tick.
    let mut samples: Vec<(f64, [f64; 3])> = Vec::with_capacity((total / every) as usize + 1);
    let mut pelvis_z_min = f64::INFINITY;
    let mut fell_at = None;
    while sim.steps() < total {
        if sim.steps().is_multiple_of(every) {
            let t = sim.time();
            let state = sim.robot_state();
            let cmd = plan
                .iter()
                .rev()
                .find(|(start, _)| *start <= t + 1e-9)
                .map_or([0.0; 3], |(_, c)| *c);
            policy
                .step(&state, cmd, &mut command)
                .map_err(policy_runtime::ControlError::from)?;
            sim.set_command(&command)?;
            samples.push((t, body_velocity(&state)));
        }
        sim.step();
        pelvis_z_min = pelvis_z_min.min(sim.pelvis_height());
        if sim.fallen() || !sim.is_finite() {
            fell_at = Some(sim.time());
            break;
        }
    }
    let end = sim.time();
    let mean_over = |from: f64, to: f64| {
        let inside: Vec<&[f64; 3]> = samples
            .iter()
            .filter(|(t, _)| *t >= from && *t < to)
            .map(|(_, v)| v)
            .collect();
        let n = inside.len().max(1) as f64;
        [0, 1, 2].map(|k| inside.iter().map(|v| v[k]).sum::<f64>() / n)
    };
    let segments = plan
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, (start, c))| {
            let stop = plan.get(i + 1).map_or(settings.seconds, |(s, _)| *s);
            let mid = 0.5 * (start + stop);
            Segment {
                start: *start,
                end: stop,
                command: *c,
                mean_velocity: mean_over(mid, stop.min(end)),
            }
        })
        .collect();
    Ok(WalkReport {
        engine: "g1_sim (rapier3d)",
        command: (!settings.random).then_some(settings.command),
        mean_velocity: mean_over(0.5 * settings.seconds, end),
        fell: fell_at.is_some(),
        fell_at,
        pelvis_z_min,
        steps: sim.steps(),
        sim_s: end,
        wall_s: started.elapsed().as_secs_f64(),
        seed: settings.seed,
        segments,
    })
}
