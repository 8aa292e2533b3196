//! `cargo bench -p policy_runtime`: one 104-512-256-128-29 ELU step at batch 1
//! (f32, f16 and bf16 weights), and the whole MlpPolicy controller step.
//! `crates/policy_runtime/benches/ort_compare.py` times onnxruntime on the same
//! network in the same run.

use criterion::{criterion_group, criterion_main, Criterion};
use policy_runtime::mlp::{Kernel, Mlp, WeightPrecision};
use policy_runtime::onnx::{Activation, PolicyGraph, Stage};
use std::hint::black_box;

fn hitter_sized() -> PolicyGraph {
    let sizes = [104usize, 512, 256, 128, 29];
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.2
    };
    let mut stages = vec![];
    for w in sizes.windows(2) {
        stages.push(Stage::Dense {
            inputs: w[0],
            outputs: w[1],
            weights: (0..w[0] * w[1]).map(|_| rnd()).collect(),
            bias: (0..w[1]).map(|_| rnd()).collect(),
        });
        if w[1] != 29 {
            stages.push(Stage::Activation(Activation::Elu(1.0)));
        }
    }
    PolicyGraph {
        input_name: "obs".into(),
        output_name: "actions".into(),
        input_dim: 104,
        output_dim: 29,
        opset: 17,
        producer: String::new(),
        stages,
        metadata: vec![],
    }
}

fn benches(c: &mut Criterion) {
    let g = hitter_sized();
    let obs: Vec<f32> = (0..104).map(|i| (i as f32 * 0.37).sin()).collect();
    for (name, precision) in [
        ("f32", WeightPrecision::F32),
        ("f16", WeightPrecision::F16),
        ("bf16", WeightPrecision::Bf16),
    ] {
        let mut mlp = Mlp::new(&g, precision, Kernel::detect()).unwrap();
        let mut out = vec![0.0f32; 29];
        c.bench_function(
            &format!(
                "mlp step 104-512-256-128-29 ELU, {name} weights ({:?})",
                mlp.kernel()
            ),
            |b| b.iter(|| mlp.step(black_box(&obs), &mut out).unwrap()),
        );
    }
}

criterion_group!(policy, benches);
criterion_main!(policy);
