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
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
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
        let median = percentile(&times, 0.5);
        let p99 = percentile(&times, 0.99);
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
