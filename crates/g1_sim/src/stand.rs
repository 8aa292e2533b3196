//! Holding the standing pose under PD: the simulator's basic health check.

use crate::{BaseMode, JointModel, ModelSource, Sim, SimConfig, SimError};
use g1_model::JointCommand;
use g1_model::{JOINTS, NUM_JOINTS};
use serde::Serialize;

/// Which PD gains hold the pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Gains {
    /// BeyondMimic's real-robot standby controller (stiff; what holds a robot still).
    #[default]
    Standby,
    /// BeyondMimic's training gains (soft; a policy compensates gravity itself).
    Training,
}

impl Gains {
    /// Name as the CLI spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            Gains::Standby => "standby",
            Gains::Training => "training",
        }
    }

    /// The default pose held with these gains.
    pub fn command(self) -> JointCommand {
        let mut command = JointCommand {
            q: JOINTS.map(|j| j.default_q),
            ..JointCommand::default()
        };
        for (j, spec) in JOINTS.iter().enumerate() {
            (command.kp[j], command.kd[j]) = match self {
                Gains::Standby => (g1_model::STANDBY_KP[j], g1_model::STANDBY_KD[j]),
                Gains::Training => (spec.kp, spec.kd),
            };
        }
        command
    }
}

/// What `hitter sim stand` prints.
#[derive(Debug, Clone, Serialize)]
pub struct StandReport {
    /// Base mode used.
    pub base: &'static str,
    /// Gains used.
    pub gains: &'static str,
    /// Lowest pelvis height seen (table frame z), m.
    pub pelvis_z_min: f64,
    /// Highest pelvis height seen, m.
    pub pelvis_z_max: f64,
    /// Pelvis height at the start, m.
    pub pelvis_z_start: f64,
    /// Largest |q - q_default| over joints and time, rad.
    pub max_joint_error_rad: f64,
    /// Joint with the largest error.
    pub worst_joint: &'static str,
    /// Largest excursion beyond a joint limit, rad (0 when the limits hold).
    pub max_limit_violation_rad: f64,
    /// False if any state went NaN or infinite.
    pub finite: bool,
    /// Physics steps taken.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall-clock time of the stepping loop, s.
    pub wall_s: f64,
    /// Steps per wall-clock second.
    pub steps_per_s: f64,
    /// What the robot was built without (a mesh that could not be read, a
    /// degenerate hull), one line each.
    pub warnings: Vec<String>,
}

/// Holds the default pose for `seconds` with the default PD gains (optionally
/// with a ball in flight, as the benchmark does).
pub fn stand(
    config: SimConfig,
    model: &ModelSource,
    gains: Gains,
    seconds: f64,
    with_ball: bool,
) -> Result<StandReport, SimError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(SimError::Config(format!(
            "seconds must be positive, got {seconds}"
        )));
    }
    let mut sim = Sim::new(config, model)?;
    let command = gains.command();
    sim.set_command(&command)?;
    let steps = (seconds / config.dt).round() as u64;
    let z0 = sim.robot_state().base_pos[2];
    let (mut z_min, mut z_max, mut max_err, mut worst, mut max_violation) =
        (z0, z0, 0.0_f64, 0, 0.0_f64);
    let mut finite = true;
    let started = std::time::Instant::now();
    for i in 0..steps {
        let ball_gone = sim.ball().is_none_or(|b| !b.alive);
        if with_ball && (ball_gone || i % 500 == 0) {
            // A serve-like ball from the far end every second.
            let state = ball_model::BallState::new(0.0, [1.5, 0.2, 0.25], [-5.5, -0.2, 1.2]);
            sim.launch(&state)?;
        }
        sim.step();
        let state = sim.robot_state();
        let z = state.base_pos[2];
        z_min = z_min.min(z);
        z_max = z_max.max(z);
        for j in 0..NUM_JOINTS {
            let err = (state.q[j] - command.q[j]).abs();
            if err > max_err {
                max_err = err;
                worst = j;
            }
            let (lo, hi) = sim.robot().limits(j);
            max_violation = max_violation.max(lo - state.q[j]).max(state.q[j] - hi);
        }
        if !sim.is_finite() || !z.is_finite() {
            finite = false;
            break;
        }
        sim.drain_contacts();
        sim.drain_mocap();
    }
    let wall_s = started.elapsed().as_secs_f64();
    let warnings = sim.robot().warnings.clone();
    Ok(StandReport {
        warnings,
        base: config.robot.base.as_str(),
        gains: gains.as_str(),
        pelvis_z_min: z_min,
        pelvis_z_max: z_max,
        pelvis_z_start: z0,
        max_joint_error_rad: max_err,
        worst_joint: JOINTS[worst].name,
        max_limit_violation_rad: max_violation.max(0.0),
        finite,
        steps: sim.steps(),
        sim_s: sim.time(),
        wall_s,
        steps_per_s: sim.steps() as f64 / wall_s,
    })
}

/// One configuration of [`bench`] (the rows of `hitter bench sim`).
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub base: &'static str,
    pub joints: String,
    pub solver_iterations: usize,
    /// Physics step, s.
    pub dt: f64,
    pub steps: u64,
    pub steps_per_s: f64,
    pub realtime_factor: f64,
    pub max_joint_error_rad: f64,
    pub pelvis_drop_m: f64,
    pub finite: bool,
}

/// Steps per second of the standing G1 with a ball in flight, `seconds`
/// simulated per configuration: each base mode at 4 and 2 solver iterations
/// (impulse joints), and floating multibody joints with `multibody`.
pub fn bench(seconds: f64, multibody: bool) -> Result<Vec<BenchRow>, SimError> {
    let mut runs = vec![];
    for base in [BaseMode::Floating, BaseMode::Fixed, BaseMode::Kinematic] {
        for iterations in [4, 2] {
            runs.push((base, JointModel::Impulse, iterations));
        }
    }
    if multibody {
        runs.push((BaseMode::Floating, JointModel::Multibody, 4));
    }
    let mut rows = vec![];
    for (base, joints, iterations) in runs {
        let mut config = SimConfig::default();
        config.robot.base = base;
        config.robot.joints = joints;
        config.solver_iterations = iterations;
        let r = stand(config, &ModelSource::Builtin, Gains::Standby, seconds, true)?;
        rows.push(BenchRow {
            base: base.as_str(),
            joints: format!("{joints:?}").to_lowercase(),
            solver_iterations: iterations,
            dt: config.dt,
            steps: r.steps,
            steps_per_s: r.steps_per_s,
            realtime_factor: r.sim_s / r.wall_s,
            max_joint_error_rad: r.max_joint_error_rad,
            pelvis_drop_m: r.pelvis_z_start - r.pelvis_z_min,
            finite: r.finite,
        });
    }
    Ok(rows)
}

impl std::fmt::Display for StandReport {
    /// The two lines `hitter sim stand` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} base, {} gains, {:.1} s ({} steps in {:.2} s wall, {:.0} steps/s)",
            self.base, self.gains, self.sim_s, self.steps, self.wall_s, self.steps_per_s
        )?;
        writeln!(
            f,
            "pelvis z {:.4} .. {:.4} m (start {:.4}); largest joint error {:.3} rad at {}; limit violation {:.4} rad; finite: {}",
            self.pelvis_z_min,
            self.pelvis_z_max,
            self.pelvis_z_start,
            self.max_joint_error_rad,
            self.worst_joint,
            self.max_limit_violation_rad,
            self.finite
        )?;
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}
