//! `hitter g1 ...`, `hitter node bridge` and `hitter run robot`: the real
//! robot over DDS (crate `g1_dds`).

use crate::io_cmd::node;
use anyhow::Result;
use clap::{Args, Subcommand};
use g1_dds::bridge::{BridgeMode, BridgeSettings};
use mocap_io::BusSettings;
use runtime::safety::SafetyLimits;

/// Where the robot is on the network.
#[derive(Args, Clone)]
pub struct DdsArgs {
    /// DDS domain id (the robot: 0; Unitree's MuJoCo simulator: 1).
    #[arg(long, default_value_t = 0)]
    pub domain: u16,
    /// The network interface the robot is on (e.g. `enp3s0`; `lo` for a
    /// local rehearsal).
    #[arg(long, value_name = "IF")]
    pub interface: String,
}

#[derive(Subcommand)]
pub enum G1Command {
    /// Listen to `rt/lowstate` (read-only: sends nothing): message rate, CRC
    /// errors, the robot variant, joint angles, IMU orientation.
    Check {
        #[command(flatten)]
        dds: DdsArgs,
        /// Listen this long after the first message, s.
        #[arg(long, default_value_t = 1.0, value_parser = crate::finite_f64)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Damp the robot: kp 0, the standby damping, at the measured pose, on
    /// `rt/lowcmd` at 500 Hz for `--seconds` (a limp but braked robot:
    /// hold it or hang it first).
    Damp {
        #[command(flatten)]
        dds: DdsArgs,
        #[arg(long, value_parser = crate::finite_f64)]
        seconds: f64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

pub fn run_g1(cmd: G1Command) -> Result<()> {
    match cmd {
        G1Command::Check { dds, seconds, json } => {
            let r = g1_dds::check(dds.domain, &dds.interface, seconds)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "rt/lowstate on domain {} via {}: {} messages ({:.1} Hz), {} CRC errors, mode_machine {}",
                    dds.domain, dds.interface, r.messages, r.rate_hz, r.crc_errors, r.mode_machine
                );
                for (name, q) in g1_model::joint_names().iter().zip(&r.q) {
                    println!("  {name:<28} {q:+.4} rad");
                }
                println!("  IMU quaternion (w x y z) {:?}", r.imu_quat_wxyz);
            }
        }
        G1Command::Damp { dds, seconds, json } => {
            let r = g1_dds::damp(dds.domain, &dds.interface, seconds)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "sent {} damping commands on rt/lowcmd ({} low states received)",
                    r.commands, r.states
                );
            }
        }
    }
    Ok(())
}

/// The bridge's options (also what `hitter run robot` passes on).
#[derive(Args, Clone)]
pub struct BridgeArgs {
    #[command(flatten)]
    pub dds: DdsArgs,
    /// Waist and arms on `rt/arm_sdk` while Unitree's controller balances
    /// the legs; the base walked by `sport` `SetVelocity`.
    #[arg(long, conflicts_with = "release_unitree_controller")]
    pub arm_sdk: bool,
    /// Every joint on `rt/lowcmd`. Unitree's own controller must have been
    /// released (motion_switcher ReleaseMode) first: the robot then stands
    /// only on what we send. Never implied.
    #[arg(long)]
    pub release_unitree_controller: bool,
    /// Run everything, send nothing to the robot (the commands are logged on
    /// `hitter/robot_cmd`).
    #[arg(long)]
    pub dry_run: bool,
    /// The controller's period, ms (the watchdog damps after 3 of them
    /// without a fresh joint command).
    #[arg(long, default_value_t = 4.0, value_parser = crate::finite_f64)]
    pub control_period_ms: f64,
    /// Safety limits (TOML, `runtime::safety::SafetyLimits`; missing keys
    /// keep their defaults).
    #[arg(long, value_name = "S.toml")]
    pub safety: Option<std::path::PathBuf>,
    /// Stop (damping ramp) after this long, s.
    #[arg(long, value_parser = crate::finite_f64)]
    pub seconds: Option<f64>,
    /// Run at this SCHED_FIFO priority (1-99; a warning when not permitted).
    #[arg(long, value_name = "PRIO")]
    pub realtime: Option<i32>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl BridgeArgs {
    pub fn settings(&self) -> Result<BridgeSettings> {
        let mode = match (self.arm_sdk, self.release_unitree_controller) {
            (true, _) => BridgeMode::ArmSdk,
            (false, true) => BridgeMode::FullBody,
            (false, false) => anyhow::bail!(
                "choose --arm-sdk (waist and arms; Unitree's controller keeps the legs) or \
                 --release-unitree-controller (every joint on rt/lowcmd, after releasing \
                 Unitree's controller)"
            ),
        };
        let safety = safety_limits(self.safety.as_deref())?;
        let control_period = self.control_period_ms * 1e-3;
        safety.validate(control_period)?;
        Ok(BridgeSettings {
            domain: self.dds.domain,
            interface: self.dds.interface.clone(),
            mode,
            dry_run: self.dry_run,
            control_period,
            safety,
            base: Default::default(),
            mocap_timeout: 0.1,
            seconds: self.seconds,
        })
    }
}

/// The safety limits in `path` (TOML, missing keys keep their defaults),
/// or the defaults.
pub fn safety_limits(path: Option<&std::path::Path>) -> Result<SafetyLimits> {
    let Some(p) = path else {
        return Ok(SafetyLimits::default());
    };
    let text = std::fs::read_to_string(p)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", p.display()))?;
    toml::from_str::<SafetyLimits>(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
}

/// `hitter node bridge`.
pub fn bridge_node(a: &BridgeArgs, bus: &BusSettings) -> Result<()> {
    let settings = a.settings()?;
    runtime::realtime::try_realtime("bridge", a.realtime);
    let summary = g1_dds::bridge::run_bridge(&settings, bus)?;
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        eprintln!(
            "bridge: {} low states ({} CRC errors), {} commands {} ({} ticks), safety {:?}{}",
            summary.states,
            summary.crc_errors,
            summary.sent,
            if summary.dry_run {
                "sent (dry run: none)"
            } else {
                "sent"
            },
            summary.ticks,
            summary.safety,
            summary.latency.map_or(String::new(), |l| format!(
                ", mocap in -> command out median {:.2} ms, p99 {:.2} ms ({} samples)",
                l.median_ms, l.p99_ms, l.samples
            )),
        );
    }
    Ok(())
}

/// A mocap calibration from TOML, or Motive's default Y-up frame.
pub fn calibration(path: &Option<std::path::PathBuf>) -> Result<natnet_bridge::Calibration> {
    Ok(match path {
        Some(p) => natnet_bridge::Calibration::from_file(p)?,
        None => natnet_bridge::Calibration::default(),
    })
}

/// Where the mocap server is.
#[derive(Args, Clone)]
pub struct NatNetArgs {
    /// The NatNet server (Motive): HOST[:PORT], PORT its command port
    /// (default 1510; data on PORT+1).
    #[arg(long, value_name = "HOST[:PORT]")]
    pub natnet: String,
    /// Receive the frames from this multicast group (Motive's default
    /// 239.255.42.99) instead of unicast.
    #[arg(long, value_name = "ADDR")]
    pub multicast: Option<std::net::Ipv4Addr>,
}

impl NatNetArgs {
    fn client(&self) -> Result<natnet_bridge::ClientSettings> {
        let server = natnet_bridge::parse_server(&self.natnet)
            .map_err(|e| anyhow::anyhow!("--natnet {}: {e}", self.natnet))?;
        Ok(match self.multicast {
            Some(group) => natnet_bridge::ClientSettings::multicast(server, group),
            None => natnet_bridge::ClientSettings::unicast(server),
        })
    }
}

#[derive(Subcommand)]
pub enum MocapCommand {
    /// Fit the mocap -> table transform from four markers, one on each
    /// corner of the table (nothing else marked but the robot's base rigid
    /// body, which tells the table's ends apart), and write it as TOML.
    Calibrate {
        #[command(flatten)]
        natnet: NatNetArgs,
        /// Average the markers over this long, s.
        #[arg(long, default_value_t = 2.0, value_parser = crate::finite_f64)]
        seconds: f64,
        /// Height of the marker centres above the table top, m.
        #[arg(long, default_value_t = 0.007, value_parser = crate::finite_f64)]
        marker_height: f64,
        /// The robot's base rigid body, as named in Motive.
        #[arg(long, default_value = "pelvis")]
        base_body: String,
        /// Where to write the calibration (TOML).
        #[arg(long, value_name = "T.toml")]
        output: std::path::PathBuf,
    },
    /// Listen to a NatNet server: frame rate, rigid bodies, unlabeled
    /// markers per frame, frames where a ball was picked.
    Check {
        #[command(flatten)]
        natnet: NatNetArgs,
        /// Listen this long, s.
        #[arg(long, default_value_t = 2.0, value_parser = crate::finite_f64)]
        seconds: f64,
        /// Mocap frame to table frame (TOML); default Motive's Y-up frame.
        #[arg(long, value_name = "T.toml")]
        calibration: Option<std::path::PathBuf>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

pub fn run_mocap(cmd: MocapCommand) -> Result<()> {
    match cmd {
        MocapCommand::Calibrate {
            natnet,
            seconds,
            marker_height,
            base_body,
            output,
        } => {
            runtime::files::check_writable(&output)?;
            let mut client = natnet_bridge::NatNetClient::connect(&natnet.client()?)?;
            let (capture, fit) = natnet_bridge::calibrate::calibrate(
                &mut client,
                seconds,
                marker_height,
                &base_body,
            )?;
            if capture.robot.is_none() {
                eprintln!(
                    "warning: no rigid body {base_body:?} in the stream: the table's two ends \
                     cannot be told apart, check that our robot's side came out at x < 0"
                );
            }
            let text = fit.calibration.to_toml_string();
            runtime::files::write_output::<anyhow::Error>(&output, &[], |f| {
                use std::io::Write;
                Ok(f.write_all(text.as_bytes())?)
            })?;
            println!(
                "{}: corners from {} frames ({} refused), residual rms {:.1} mm, max {:.1} mm",
                output.display(),
                capture.frames,
                capture.refused,
                fit.rms_residual_m * 1e3,
                fit.max_residual_m * 1e3
            );
        }
        MocapCommand::Check {
            natnet,
            seconds,
            calibration: calib,
            json,
        } => {
            let mut settings = natnet_bridge::CheckSettings::new(natnet.natnet.clone());
            settings.multicast = natnet.multicast;
            settings.seconds = seconds;
            settings.calibration = calibration(&calib)?;
            let r = natnet_bridge::check(&settings)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "{}: {} frames ({:.1} Hz), rigid bodies {:?}, unlabeled markers per frame \
                     (median) {}, ball in {} frames",
                    natnet.natnet,
                    r.frames,
                    r.rate_hz,
                    r.rigid_bodies,
                    r.unlabeled_markers_median,
                    r.ball_frames
                );
            }
        }
    }
    Ok(())
}

/// `hitter node natnet`'s options.
#[derive(Args, Clone)]
pub struct NatNetNodeArgs {
    #[command(flatten)]
    pub natnet: NatNetArgs,
    /// Mocap frame to table frame (TOML); default Motive's Y-up frame.
    #[arg(long, value_name = "T.toml")]
    pub calibration: Option<std::path::PathBuf>,
    /// The robot's pelvis rigid body, as named in Motive.
    #[arg(long, default_value = "pelvis")]
    pub base_body: String,
}

/// `hitter node natnet`.
pub fn natnet_node(a: &NatNetNodeArgs, bus: &BusSettings) -> Result<()> {
    let settings = natnet_bridge::role::MocapRoleSettings {
        client: a.natnet.client()?,
        calibration: calibration(&a.calibration)?,
        picker: Default::default(),
        base_body: a.base_body.clone(),
    };
    let s = natnet_bridge::role::run_natnet_source(&settings, bus)?;
    eprintln!(
        "natnet: {} frames ({} with the ball, {} with the base); server latency median {:.2} ms",
        s.frames,
        s.ball_frames,
        s.base_frames,
        s.server_latency.median_s * 1e3
    );
    Ok(())
}

/// `hitter run robot`.
#[derive(Args)]
pub struct RunRobotArgs {
    #[command(flatten)]
    pub bridge: BridgeArgs,
    #[command(flatten)]
    pub natnet: NatNetNodeArgs,
    #[command(flatten)]
    pub controller: crate::sim_cmd::ControllerArgs,
    /// Planner configuration (TOML); default: forehands only, as `hitter sim`.
    #[arg(long, value_name = "C.toml")]
    pub config: Option<std::path::PathBuf>,
    /// Plan with the configured ball and racket, without learning them
    /// on-line (as `hitter sim --no-calibration`).
    #[arg(long)]
    pub no_calibration: bool,
    /// Record every topic (mocap, plans, robot state, joint and robot
    /// commands, safety events) to MCAP.
    #[arg(long, value_name = "RUN.mcap")]
    pub output: Option<std::path::PathBuf>,
    /// iceoryx2 root directory shared by the processes (default: a fresh one).
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<std::path::PathBuf>,
    /// Leave the controller and the bridge at normal priority (by default
    /// they ask for SCHED_FIFO 80 and 90 of `--realtime`).
    #[arg(long)]
    pub no_realtime: bool,
}

/// The whole stack under the supervisor: mocap client, planner,
/// controller (free-running at its rate), bridge, recorder.
pub fn run_robot(a: &RunRobotArgs) -> Result<()> {
    // Every option is checked here, where a mistake is one clear error.
    a.bridge.settings()?;
    a.natnet.natnet.client()?;
    calibration(&a.natnet.calibration)?;
    // The robot's own locomotion walks it (`--arm-sdk`: sport mode's
    // SetVelocity) and the striking controller has the waist and the arms:
    // the kinematic base's planner.
    let planner = crate::sim_cmd::planner_config(
        a.config.as_deref(),
        a.no_calibration,
        g1_sim::BaseMode::Kinematic,
    )?;
    let controller = crate::sim_cmd::controller_spec(&a.controller)?;
    let dt = controller.dt();
    let rehearsal = rehearsal::Rehearsal {
        protocol: rehearsal::Protocol {
            seed: 0,
            balls: 0,
            planner,
            launcher: Default::default(),
            base: Default::default(),
            base_limits: Default::default(),
            world: Default::default(),
            safety: None,
        },
        controller,
    };
    let mut processes = runtime::Supervisor::new(a.ipc_root.as_deref())?;
    let settings = processes.write_settings("robot.json", &rehearsal)?;
    let settings = settings.display().to_string();
    if let Some(out) = &a.output {
        let out = out.display().to_string();
        let recorder = node("recorder", &["--output", &out, "--settings", &settings])?;
        processes.spawn("hitter node recorder", recorder)?;
    }
    processes.spawn(
        "hitter node planner",
        node("planner", &["--settings", &settings])?,
    )?;
    let rate = format!("{}", 1.0 / dt);
    let mut controller = vec!["--settings", settings.as_str(), "--rate-hz", rate.as_str()];
    let mut bridge = a.bridge.clone();
    if !a.no_realtime {
        controller.extend(["--realtime", "80"]);
        bridge.realtime = bridge.realtime.or(Some(90));
    }
    processes.spawn("hitter node controller", node("controller", &controller)?)?;
    processes.spawn(
        "hitter node bridge",
        node("bridge", &bridge_args(&bridge, dt))?,
    )?;
    let mut natnet = vec!["--natnet".to_string(), a.natnet.natnet.natnet.clone()];
    if let Some(m) = a.natnet.natnet.multicast {
        natnet.extend(["--multicast".into(), m.to_string()]);
    }
    if let Some(c) = &a.natnet.calibration {
        natnet.extend(["--calibration".into(), c.display().to_string()]);
    }
    natnet.extend(["--base-body".into(), a.natnet.base_body.clone()]);
    processes.spawn("hitter node natnet", node("natnet", &natnet)?)?;
    Ok(processes.supervise()?)
}

fn bridge_args(b: &BridgeArgs, control_dt: f64) -> Vec<String> {
    let mut v = vec![
        "--domain".to_string(),
        b.dds.domain.to_string(),
        "--interface".into(),
        b.dds.interface.clone(),
        "--control-period-ms".into(),
        (control_dt * 1e3).to_string(),
    ];
    for (flag, on) in [
        ("--arm-sdk", b.arm_sdk),
        ("--release-unitree-controller", b.release_unitree_controller),
        ("--dry-run", b.dry_run),
        ("--json", b.json),
    ] {
        if on {
            v.push(flag.into());
        }
    }
    if let Some(p) = &b.safety {
        v.extend(["--safety".into(), p.display().to_string()]);
    }
    if let Some(s) = b.seconds {
        v.extend(["--seconds".into(), s.to_string()]);
    }
    if let Some(p) = b.realtime {
        v.extend(["--realtime".into(), p.to_string()]);
    }
    v
}
