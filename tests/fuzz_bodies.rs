//! The bodies of the fuzz targets (`fuzz/fuzz_targets/*.rs` call these) and of
//! the corpus replay test (`fuzz_corpus.rs`): one function per parser or
//! decoder the project has. Each takes arbitrary bytes and must return, never
//! panic, abort or hang; whatever it parses is also used a little, so the
//! values that come out of a parser are exercised too.

use std::path::Path;

/// Recording readers: every format, detected from the header.
pub fn recordings(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(trajs) = ball_data::parse_text(&text, Path::new("fuzz.csv"), None) {
        for t in &trajs {
            let _ = t.clean_samples();
        }
    }
}

/// The planner's and the ball model's TOML configurations, and what they build.
pub fn configurations(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(config) = planner::PlannerConfig::from_toml_str(&text, "fuzz.toml") {
        let estimator = ball_model::EstimatorSettings::for_model(config.predictor.model);
        let _ = planner::Rally::new(config, estimator);
        let _ = planner::PlannerConfig::from_toml_str(&config.to_toml_string(), "again");
    }
    if let Ok(params) = ball_model::BallParams::from_toml_str(&text, "fuzz.toml") {
        let _ = ball_model::Predictor::with_params(params);
    }
    // A policy metadata sidecar: merged, validated, its observation layout built.
    if let Ok(meta) =
        policy_runtime::PolicyMetadata::resolve(&[], Some((&text, "fuzz.toml")), "fuzz")
    {
        let _ = meta.validate(g1_model::NUM_JOINTS);
        if let Some(specs) = &meta.observation {
            let _ = policy_runtime::ObsLayout::from_specs(specs, "fuzz");
        }
    }
    // Training reward weights (`StrikeVecEnv(rewards=...)`): parsed and validated.
    let _ = rehearsal::training::RewardWeights::from_toml_str(&text);
}

/// ONNX policies; a policy that loads takes one step.
pub fn onnx(data: &[u8]) {
    use policy_runtime::{Policy, WeightPrecision};
    if let Ok(mut policy) = Policy::from_bytes(data, None, WeightPrecision::F32, "fuzz.onnx") {
        let (n_in, n_out) = (policy.mlp().input_dim(), policy.mlp().output_dim());
        let (obs, mut act) = (vec![0.5f32; n_in], vec![0.0f32; n_out]);
        let _ = policy.mlp_mut().step(&obs, &mut act);
    }
}

/// MCAP logs, and every topic's messages decoded.
pub fn mcap(data: &[u8]) {
    use mocap_io::messages::{Heartbeat, MocapFrame, StrikeMsg};
    if let Ok(log) = mocap_io::Log::from_bytes(data, Path::new("fuzz.mcap")) {
        let _ = log.read::<MocapFrame>();
        let _ = log.read::<StrikeMsg>();
        let _ = log.read::<Heartbeat>();
        let _ = log.notes();
    }
}

/// URDF robot descriptions.
pub fn urdf(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    if let Ok(desc) = g1_model::description::Description::from_urdf_str(&text, "fuzz.urdf") {
        let _ = desc.actuated_names().count();
    }
}

/// Observation CSVs of `hitter policy run`.
pub fn observations(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let _ = policy_runtime::obs_csv::parse_observations(&text, 3, "fuzz.csv");
}

/// A fuzz target's body.
pub type Body = fn(&[u8]);

/// Every body by its target name.
pub const TARGETS: [(&str, Body); 6] = [
    ("recordings", recordings),
    ("configurations", configurations),
    ("onnx", onnx),
    ("mcap", mcap),
    ("urdf", urdf),
    ("observations", observations),
];
