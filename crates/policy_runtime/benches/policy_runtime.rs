//! `cargo bench -p policy_runtime`: one 104-512-256-128-29 ELU step at batch 1
//! (f32, f16 and bf16 weights), and the whole MlpPolicy controller step.
//! `crates/policy_runtime/benches/ort_compare.py` times onnxruntime on the same
//! network in the same run.

use criterion::{criterion_group, criterion_main, Criterion};
use policy_runtime::mlp::{Kernel, Mlp, WeightPrecision};
use policy_runtime::onnx::PolicyGraph;
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let g = PolicyGraph::random_mlp(&[104, 512, 256, 128, 29], 0x9e37_79b9_7f4a_7c15);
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
