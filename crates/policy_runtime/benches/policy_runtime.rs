//! `cargo bench -p policy_runtime`: one 104-512-256-128-29 ELU step at batch 1
//! (f32, f16 and bf16 weights) on the kernel `Kernel::detect` picks and, when
//! that is AVX-512, again on the AVX2 + FMA kernel, so the AVX2-only figures
//! (f16 against f32 in particular) come from the same run on any AVX-512 CPU.
//! `crates/policy_runtime/benches/ort_compare.py` times onnxruntime on the same
//! network in the same run.

use criterion::{criterion_group, criterion_main, Criterion};
use policy_runtime::mlp::{Kernel, Mlp, WeightPrecision};
use policy_runtime::onnx::PolicyGraph;
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let g = PolicyGraph::random_mlp(&[104, 512, 256, 128, 29], 0x9e37_79b9_7f4a_7c15);
    let obs: Vec<f32> = (0..104).map(|i| (i as f32 * 0.37).sin()).collect();
    let best = Kernel::detect();
    let mut kernels = vec![best];
    if best == Kernel::Avx512 {
        kernels.push(Kernel::Avx2Fma);
    }
    for kernel in kernels {
        for (name, precision) in [
            ("f32", WeightPrecision::F32),
            ("f16", WeightPrecision::F16),
            ("bf16", WeightPrecision::Bf16),
        ] {
            let mut mlp = Mlp::new(&g, precision, kernel).unwrap();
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
}

criterion_group!(policy, benches);
criterion_main!(policy);
