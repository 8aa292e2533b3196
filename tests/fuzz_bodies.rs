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
    // A mocap calibration (`--calibration`), used on a point.
    if let Ok(c) = natnet_bridge::Calibration::from_toml_str(&text) {
        let _ = c.point([1.0, 2.0, 3.0]);
    }
    // The robot bridge's safety limits (`--safety`).
    if let Ok(limits) = toml::from_str::<runtime::safety::SafetyLimits>(&text) {
        let _ = runtime::safety::Safety::new(limits, 0.004, 0.0, &[0.0; g1_model::NUM_JOINTS]);
    }
}

/// What arrives from the network at a deployment: a NatNet FrameOfData in
/// every supported layout, and a `sport` RPC's JSON parameter.
pub fn natnet_frame(data: &[u8]) {
    const VERSIONS: [natnet::Version; 4] = [
        natnet::Version::new(3, 0, 0, 0),
        natnet::Version::new(3, 1, 0, 0),
        natnet::Version::new(4, 0, 0, 0),
        natnet::Version::V4_1,
    ];
    for version in VERSIONS {
        if let Ok(frame) = natnet_bridge::decode_frame(data, version, 10_000_000) {
            let mut source = natnet_bridge::MocapSource::new(
                natnet_bridge::Calibration::default(),
                Default::default(),
                "pelvis",
            );
            let _ = source.process(&frame);
        }
    }
    let mut request = g1_dds::idl::Request::default();
    request.header.identity.api_id = g1_dds::idl::sport_api::SET_VELOCITY;
    request.parameter = String::from_utf8_lossy(data).into_owned();
    let _ = g1_dds::sport::parse_set_velocity(&request);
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
pub const TARGETS: [(&str, Body); 7] = [
    ("recordings", recordings),
    ("configurations", configurations),
    ("onnx", onnx),
    ("mcap", mcap),
    ("urdf", urdf),
    ("observations", observations),
    ("natnet_frame", natnet_frame),
];
