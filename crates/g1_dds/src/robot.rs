//! The robot's side of the wire: what a G1 publishes and what it obeys,
//! for a simulator that stands in for the robot (`hitter sim serve`).
//!
//! It publishes `rt/lowstate` (mode_machine 5, sealed) and takes
//! `rt/lowcmd`, `rt/arm_sdk` and `sport` `SetVelocity` as the robot does:
//! a command with a wrong CRC or another `mode_machine` is dropped (the
//! robot reportedly ignores both); each motor keeps its last command until
//! a newer one arrives; before any command, and for the joints `rt/arm_sdk`
//! does not cover, "Unitree's controller" holds the standing pose at the
//! standby gains.

use crate::convert::{arm_sdk_weight, command_of, ARM_SDK_FIRST_JOINT};
use crate::dds::{drain, write, Link, Reader, Writer};
use crate::error::Result;
use crate::idl::{LowCmd, LowState, Request, ARM_SDK_TOPIC, LOW_CMD_TOPIC};
use crate::sport::{parse_set_velocity, VelocityCommand};
use g1_model::{JointCommand, RobotState, JOINTS, NUM_JOINTS, STANDBY_KD, STANDBY_KP};
use serde::Serialize;

/// The 29-DoF G1's `mode_machine`.
pub const G1_29DOF_MODE_MACHINE: u8 = 5;

/// What the robot side received.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RobotCounts {
    pub states_sent: u64,
    pub low_cmds: u64,
    pub arm_sdk_cmds: u64,
    pub sport_calls: u64,
    /// Dropped: wrong CRC.
    pub crc_errors: u64,
    /// Dropped: another `mode_machine`.
    pub wrong_machine: u64,
}

impl RobotCounts {
    /// Commands accepted, on `rt/lowcmd` and `rt/arm_sdk`.
    pub fn commands(&self) -> u64 {
        self.low_cmds + self.arm_sdk_cmds
    }
}

/// The robot's DDS endpoints and what it was last told.
pub struct RobotSide {
    states: Writer<LowState>,
    low_cmd: Reader<LowCmd>,
    arm_sdk: Reader<LowCmd>,
    sport: Reader<Request>,
    last_low: Option<JointCommand>,
    last_arm: Option<(JointCommand, f64)>,
    velocity: Option<VelocityCommand>,
    tick: u32,
    counts: RobotCounts,
}

impl RobotSide {
    /// The robot's endpoints on `link`.
    pub fn open(link: &Link) -> Result<Self> {
        Ok(Self {
            states: link.low_state_writer()?,
            low_cmd: link.low_cmd_reader(LOW_CMD_TOPIC)?,
            arm_sdk: link.low_cmd_reader(ARM_SDK_TOPIC)?,
            sport: link.sport_reader()?,
            last_low: None,
            last_arm: None,
            velocity: None,
            tick: 0,
            counts: RobotCounts::default(),
        })
    }

    /// What it received so far.
    pub fn counts(&self) -> RobotCounts {
        self.counts
    }

    /// Publishes the state: joints, and the IMU from the pelvis (orientation,
    /// angular velocity in the pelvis frame).
    pub fn publish(&mut self, state: &RobotState) -> Result<()> {
        let mut low = LowState {
            mode_machine: G1_29DOF_MODE_MACHINE,
            tick: self.tick,
            ..LowState::default()
        };
        self.tick = self.tick.wrapping_add(2);
        for j in 0..NUM_JOINTS {
            let m = &mut low.motor_state[j];
            m.mode = 1;
            m.q = state.q[j] as f32;
            m.dq = state.dq[j] as f32;
        }
        low.imu_state.quaternion = state.base_quat_wxyz.map(|x| x as f32);
        // Already in the pelvis frame, as the IMU measures it.
        low.imu_state.gyroscope = state.base_ang_vel.map(|x| x as f32);
        low.seal();
        write(&self.states, low, "rt/lowstate")?;
        self.counts.states_sent += 1;
        Ok(())
    }

    /// Takes the commands that arrived.
    pub fn poll(&mut self) {
        let mut bad = 0;
        let counts = &mut self.counts;
        let accept = |cmd: &LowCmd, counts: &mut RobotCounts| {
            if !cmd.crc_ok() {
                counts.crc_errors += 1;
                false
            } else if cmd.mode_machine != G1_29DOF_MODE_MACHINE {
                counts.wrong_machine += 1;
                false
            } else {
                true
            }
        };
        let last_low = &mut self.last_low;
        drain(&mut self.low_cmd, &mut bad, |cmd: LowCmd| {
            if accept(&cmd, counts) {
                counts.low_cmds += 1;
                *last_low = Some(command_of(&cmd));
            }
        });
        let last_arm = &mut self.last_arm;
        drain(&mut self.arm_sdk, &mut bad, |cmd: LowCmd| {
            if accept(&cmd, counts) {
                counts.arm_sdk_cmds += 1;
                *last_arm = Some((command_of(&cmd), arm_sdk_weight(&cmd)));
            }
        });
        let velocity = &mut self.velocity;
        let mut undecodable = 0;
        drain(&mut self.sport, &mut undecodable, |r: Request| {
            if let Some(v) = parse_set_velocity(&r) {
                counts.sport_calls += 1;
                *velocity = Some(v);
            }
        });
        self.counts.crc_errors += bad + undecodable;
    }

    /// The newest `SetVelocity` (taken: the caller times its duration).
    pub fn take_velocity(&mut self) -> Option<VelocityCommand> {
        self.velocity.take()
    }

    /// The joint command the robot's PD loop runs now.
    pub fn command(&self) -> JointCommand {
        if let Some(c) = self.last_low {
            return c;
        }
        let mut out = standing_command();
        if let Some((arm, w)) = &self.last_arm {
            for j in ARM_SDK_FIRST_JOINT..NUM_JOINTS {
                let blend = |own: f64, sdk: f64| own + w * (sdk - own);
                out.q[j] = blend(out.q[j], arm.q[j]);
                out.kp[j] = blend(out.kp[j], arm.kp[j]);
                out.kd[j] = blend(out.kd[j], arm.kd[j]);
                out.tau_ff[j] = blend(out.tau_ff[j], arm.tau_ff[j]);
            }
        }
        out
    }
}

/// "Unitree's controller" of the stand-in: the standing pose at the
/// standby gains.
pub fn standing_command() -> JointCommand {
    let mut c = JointCommand::default();
    for j in 0..NUM_JOINTS {
        c.q[j] = JOINTS[j].default_q;
        c.kp[j] = STANDBY_KP[j];
        c.kd[j] = STANDBY_KD[j];
    }
    c
}
