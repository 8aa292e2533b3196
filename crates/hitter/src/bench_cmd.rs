//! `hitter bench ...`: whole-component timings on this machine.

use anyhow::Result;
use clap::{Args, Subcommand};
use policy_runtime::mlp::{Kernel, Mlp, WeightPrecision};
use policy_runtime::onnx::{self, PolicyGraph};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// One MLP step at batch 1: median, p99, achieved GB/s and GFLOP/s.
    Policy(PolicyBench),
    /// Transport latency: a mocap frame published here, answered by a
    /// `hitter node planner --echo` process, its strike command received back
    /// here (the whole hop without planner compute): median and tail.
    Ipc(IpcBench),
    /// Simulator steps per second: the standing G1 (standby PD) with a ball in
    /// flight, per base mode, joint model and solver iterations, one core.
    Sim(SimBench),
}

#[derive(Args)]
pub struct IpcBench {
    /// Timed round trips.
    #[arg(long, default_value_t = 20_000)]
    frames: usize,
    /// Frames per second to send (360: the mocap rate; 0: back to back).
    #[arg(long, default_value_t = 0.0, value_parser = crate::finite_f64)]
    rate: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct SimBench {
    /// Simulated seconds per configuration.
    #[arg(long, default_value_t = 10.0, value_parser = crate::finite_f64)]
    seconds: f64,
    /// Also time 1, 4, 8 and 16 G1s stepped in one rapier world (kinematic
    /// base): robot-steps per second, which rapier's SIMD joint solver raises
    /// once a world holds about 64 joints of one colour (8 G1s)
    #[arg(long)]
    shared_world: bool,
    /// Also time rapier's multibody joints (≈10x slower).
    #[arg(long)]
    multibody: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct PolicyBench {
    /// An ONNX policy; default a random 104-512-256-128-29 ELU MLP (HITTER's size).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Timed steps.
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Policy(a) => policy(&a),
        BenchCommand::Sim(a) => sim(&a),
        BenchCommand::Ipc(a) => ipc(&a),
    }
}

fn ipc(a: &IpcBench) -> Result<()> {
    let exe = std::env::current_exe()?;
    let echo_planner = |poll: bool| {
        let mut command = std::process::Command::new(&exe);
        command.args(["node", "planner", "--echo"]);
        if poll {
            command.arg("--poll");
        }
        command
    };
    let report = runtime::bench::ipc_round_trips(a.frames, a.rate, echo_planner)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "mocap frame -> planner process (echo) -> strike command back, {} frames, rate {}",
        a.frames,
        if a.rate > 0.0 {
            format!("{} Hz", a.rate)
        } else {
            "back to back".into()
        }
    );
    for (label, r) in [
        (
            "round trip, both sides sleep (WaitSet)",
            &report.round_trip_sleeping,
        ),
        (
            "round trip, both sides busy-poll",
            &report.round_trip_polling,
        ),
        (
            "publish + receive, one process",
            &report.publish_receive_same_process,
        ),
    ] {
        println!(
            "{label:<40} median {:>7.2} µs  p99 {:>7.2} µs  p99.9 {:>7.2} µs  max {:>8.1} µs",
            r.median_us, r.p99_us, r.p999_us, r.max_us
        );
    }
    Ok(())
}

fn sim(a: &SimBench) -> Result<()> {
    let rows = g1_sim::stand::bench(a.seconds, a.multibody)?;
    let shared = if a.shared_world {
        [1, 4, 8, 16]
            .into_iter()
            .map(|n| g1_sim::shared_world_bench(n, a.seconds))
            .collect::<Result<Vec<_>, _>>()?
    } else {
        vec![]
    };
    if a.json {
        // The configurations' array, as before; with --shared-world an
        // object holding it and the shared-world rows.
        let out = if a.shared_world {
            serde_json::json!({ "configurations": rows, "shared_world": shared })
        } else {
            serde_json::to_value(&rows)?
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "standing G1 + ball in flight, {} s simulated each, one core",
        a.seconds
    );
    println!(
        "{:<10} {:<10} {:>5} {:>8} {:>12} {:>10} {:>10}",
        "base", "joints", "iters", "dt ms", "steps/s", "x realtime", "joint err"
    );
    for r in &rows {
        println!(
            "{:<10} {:<10} {:>5} {:>8.1} {:>12.0} {:>10.1} {:>10.3}",
            r.base,
            r.joints,
            r.solver_iterations,
            r.dt * 1e3,
            r.steps_per_s,
            r.realtime_factor,
            r.max_joint_error_rad
        );
    }
    if !shared.is_empty() {
        println!("G1s in one rapier world (kinematic, 4 iterations), one core");
        println!(
            "{:<8} {:>16} {:>12} {:>10}",
            "robots", "robot-steps/s", "x 1 robot", "joint err"
        );
        let one = shared[0].robot_steps_per_s;
        for r in &shared {
            println!(
                "{:<8} {:>16.0} {:>12.2} {:>10.3}",
                r.robots,
                r.robot_steps_per_s,
                r.robot_steps_per_s / one,
                r.max_joint_error_rad
            );
        }
    }
    Ok(())
}

fn policy(a: &PolicyBench) -> Result<()> {
    let graph = match &a.model {
        Some(p) => onnx::import(&std::fs::read(p)?)?,
        None => PolicyGraph::random_mlp(&[104, 512, 256, 128, 29], 0x2545_f491_4f6c_dd1d),
    };
    let kernel = Kernel::detect();
    let mut results = vec![];
    let runs = [
        ("f32", WeightPrecision::F32, kernel),
        ("f16", WeightPrecision::F16, kernel),
        ("bf16", WeightPrecision::Bf16, kernel),
        ("f32 portable", WeightPrecision::F32, Kernel::Portable),
    ];
    if a.steps == 0 {
        anyhow::bail!("--steps must be at least 1");
    }
    for (label, precision, k) in runs {
        let mut mlp = Mlp::new(&graph, precision, k)?;
        let obs: Vec<f32> = (0..mlp.input_dim())
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect();
        let mut act = vec![0.0f32; mlp.output_dim()];
        for _ in 0..2000 {
            mlp.step(&obs, &mut act)?;
        }
        let mut times = Vec::with_capacity(a.steps);
        for _ in 0..a.steps {
            let t0 = Instant::now();
            mlp.step(std::hint::black_box(&obs), &mut act)?;
            times.push(t0.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let median = runtime::bench::quantile(&times, 0.5);
        let p99 = runtime::bench::quantile(&times, 0.99);
        results.push(serde_json::json!({
            "weights": label,
            "kernel": format!("{:?}", mlp.kernel()),
            "median_us": median * 1e6,
            "p99_us": p99 * 1e6,
            "gb_per_s": mlp.weight_bytes() as f64 / median / 1e9,
            "gflop_per_s": mlp.flops() as f64 / median / 1e9,
            "weight_bytes": mlp.weight_bytes(),
            "flops": mlp.flops(),
        }));
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!("policy step at batch 1, {} steps each, one core", a.steps);
    println!(
        "{:<14} {:>9} {:>10} {:>9} {:>8} {:>9}",
        "weights", "kernel", "median µs", "p99 µs", "GB/s", "GFLOP/s"
    );
    for r in &results {
        println!(
            "{:<14} {:>9} {:>10.2} {:>9.2} {:>8.1} {:>9.1}",
            r["weights"].as_str().unwrap_or(""),
            r["kernel"].as_str().unwrap_or(""),
            r["median_us"].as_f64().unwrap_or(0.0),
            r["p99_us"].as_f64().unwrap_or(0.0),
            r["gb_per_s"].as_f64().unwrap_or(0.0),
            r["gflop_per_s"].as_f64().unwrap_or(0.0)
        );
    }
    Ok(())
}
