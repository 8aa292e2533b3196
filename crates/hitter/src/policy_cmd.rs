//! `hitter policy info|run`.

use anyhow::{Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use policy_runtime::onnx::{self, Stage};
use policy_runtime::{Policy, PolicyMetadata, WeightPrecision};
use std::io::Write;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum PolicyCommand {
    /// Inputs, outputs, layers, metadata and the validation result of a policy.
    Info(InfoArgs),
    /// Run a policy on observations: one per row of OBS.csv (no header), raw
    /// outputs one per row of ACT.csv, same order, full f32 precision.
    Run(RunArgs),
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Precision {
    /// f32 weights (the exported values).
    F32,
    /// bf16 weight storage, f32 arithmetic.
    Bf16,
    /// IEEE half weight storage, f32 arithmetic.
    F16,
}

impl From<Precision> for WeightPrecision {
    fn from(p: Precision) -> Self {
        match p {
            Precision::F32 => WeightPrecision::F32,
            Precision::Bf16 => WeightPrecision::Bf16,
            Precision::F16 => WeightPrecision::F16,
        }
    }
}

#[derive(Args)]
pub struct InfoArgs {
    /// The ONNX file.
    model: PathBuf,
    /// TOML sidecar with the metadata keys (instead of the file's metadata_props).
    #[arg(long, value_name = "META.toml")]
    metadata: Option<PathBuf>,
}

#[derive(Args)]
pub struct RunArgs {
    #[arg(long, value_name = "MODEL.onnx")]
    model: PathBuf,
    #[arg(long, value_name = "OBS.csv")]
    obs: PathBuf,
    #[arg(long, value_name = "ACT.csv")]
    output: PathBuf,
    #[arg(long, value_name = "META.toml")]
    metadata: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "f32")]
    precision: Precision,
}

pub fn run(cmd: PolicyCommand) -> Result<()> {
    match cmd {
        PolicyCommand::Info(a) => info(&a),
        PolicyCommand::Run(a) => run_policy(&a),
    }
}

fn info(a: &InfoArgs) -> Result<()> {
    let bytes =
        std::fs::read(&a.model).with_context(|| format!("cannot read {}", a.model.display()))?;
    let graph = onnx::import(&bytes).with_context(|| format!("{}", a.model.display()))?;
    println!("model:    {}", a.model.display());
    println!("producer: {} (opset {})", graph.producer, graph.opset);
    println!("input:    {} [1, {}]", graph.input_name, graph.input_dim);
    println!("output:   {} [1, {}]", graph.output_name, graph.output_dim);
    println!("layers:");
    for s in &graph.stages {
        match s {
            Stage::Dense {
                inputs, outputs, ..
            } => println!("  dense {inputs} -> {outputs}"),
            Stage::Element { op, constant } => {
                println!("  element {op:?} by {} constant(s)", constant.len())
            }
            Stage::Activation(act) => println!("  {act:?}"),
        }
    }
    println!("metadata:");
    if graph.metadata.is_empty() {
        println!("  (none)");
    }
    for (k, v) in &graph.metadata {
        let short: String = v.chars().take(100).collect();
        println!("  {k} = {short}{}", if v.len() > 100 { "..." } else { "" });
    }
    let source = a.model.display().to_string();
    // The file's metadata_props with the sidecar's keys over them, as `Policy::load` reads them.
    let sidecar = a
        .metadata
        .as_deref()
        .map(policy_runtime::metadata::read_sidecar)
        .transpose()?;
    let sidecar_name = a.metadata.as_ref().map(|p| p.display().to_string());
    let meta = PolicyMetadata::resolve(
        &graph.metadata,
        sidecar.as_deref().zip(sidecar_name.as_deref()),
        &source,
    )?;
    if let Some(p) = &meta.provenance {
        println!("provenance: {p}");
    }
    let order = meta
        .validate(graph.output_dim)
        .context("validation against the G1 model failed")?;
    let identity = order.is_sdk_order();
    println!(
        "validation: ok ({} joints, {}; observation names: {})",
        g1_model::NUM_JOINTS,
        if identity {
            "already in SDK order"
        } else {
            "remapped from the policy's order to the SDK order"
        },
        meta.observation_names
            .as_ref()
            .map_or("not given".to_string(), |n| n.join(","))
    );
    if let Some(specs) = &meta.observation {
        let layout = policy_runtime::ObsLayout::from_specs(specs, &meta.source)?;
        println!(
            "observation layout: {} floats: {}",
            layout.dim(),
            layout.names().join(", ")
        );
    }
    Ok(())
}

fn run_policy(a: &RunArgs) -> Result<()> {
    let mut policy = Policy::load(&a.model, a.metadata.as_deref(), a.precision.into())?;
    let (n_in, n_out) = (policy.mlp().input_dim(), policy.mlp().output_dim());
    let rows = policy_runtime::obs_csv::read_observations(&a.obs, n_in)?;
    let mut act = vec![0.0f32; n_out];
    runtime::files::write_output::<anyhow::Error>(&a.output, &[&a.model, &a.obs], |out| {
        for row in &rows {
            policy.mlp_mut().step(row, &mut act)?;
            let line: Vec<String> = act.iter().map(|v| v.to_string()).collect();
            writeln!(out, "{}", line.join(","))?;
        }
        Ok(())
    })
}
