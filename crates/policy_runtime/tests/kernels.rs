//! `Mlp::new` accepts a SIMD kernel exactly when the running CPU has the
//! features that kernel's code is compiled with, so safe code cannot make
//! `Mlp::step` execute instructions the CPU lacks. The expectation here is
//! computed independently of the crate's own detection; on a CPU with every
//! feature all kernels must build, on one without some the matching kernels
//! must be refused with a `PolicyError::Model` naming them.

use policy_runtime::onnx::Stage;
use policy_runtime::{Kernel, Mlp, PolicyError, PolicyGraph, WeightPrecision};

/// Whether this CPU has every feature `kernel` needs (AVX-512F code is built
/// by rustc with the AVX2, FMA and F16C it implies).
fn cpu_runs(kernel: Kernel) -> bool {
    #[cfg(target_arch = "x86_64")]
    use std::arch::is_x86_feature_detected as has;
    match kernel {
        Kernel::Portable => true,
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2Fma => has!("avx2") && has!("fma"),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => has!("avx512f") && has!("avx2") && has!("fma") && has!("f16c"),
        #[cfg(not(target_arch = "x86_64"))]
        _ => false,
    }
}

const KERNELS: [Kernel; 3] = [Kernel::Portable, Kernel::Avx2Fma, Kernel::Avx512];
const PRECISIONS: [WeightPrecision; 3] = [
    WeightPrecision::F32,
    WeightPrecision::F16,
    WeightPrecision::Bf16,
];

#[test]
fn mlp_new_accepts_a_kernel_iff_the_cpu_has_its_features() {
    let g = PolicyGraph::random_mlp(&[20, 33, 7], 5);
    let obs = [0.25f32; 20];
    let mut lacking = vec![];
    for kernel in KERNELS {
        for precision in PRECISIONS {
            match (Mlp::new(&g, precision, kernel), cpu_runs(kernel)) {
                (Ok(mut mlp), true) => {
                    assert_eq!(mlp.kernel(), kernel);
                    let mut out = [0.0f32; 7];
                    mlp.step(&obs, &mut out).unwrap();
                    assert!(out.iter().all(|v| v.is_finite()), "{kernel:?}: {out:?}");
                }
                (Err(PolicyError::Model(m)), false) => {
                    assert!(m.contains(&format!("{kernel:?}")), "{m}");
                    lacking.push((kernel, m));
                }
                (r, runs) => panic!(
                    "{kernel:?} {precision:?}: CPU runs it: {runs}, Mlp::new: {:?}",
                    r.map(|m| m.kernel())
                ),
            }
        }
    }
    eprintln!("kernels this CPU lacks: {lacking:?}");
}

#[test]
fn detect_picks_the_best_kernel_the_cpu_runs() {
    let best = KERNELS.into_iter().rev().find(|k| cpu_runs(*k)).unwrap();
    assert_eq!(Kernel::detect(), best);
}

/// HITTER's network with every dense weight rounded to a multiple of 2^-10:
/// exact in f16 (at most 7 significant bits here), so f16 storage changes nothing.
fn f16_exact_mlp() -> PolicyGraph {
    let mut g = PolicyGraph::random_mlp(&[104, 512, 256, 128, 29], 0x5eed);
    for stage in &mut g.stages {
        if let Stage::Dense { weights, .. } = stage {
            for w in weights {
                *w = (*w * 1024.0).round() / 1024.0;
                assert_eq!(half::f16::from_f32(*w).to_f32(), *w);
            }
        }
    }
    g
}

fn observations() -> Vec<Vec<f32>> {
    (0..8)
        .map(|k| {
            (0..104)
                .map(|i| ((i * 37 + k * 11) as f32 * 0.173).sin() * 1.5)
                .collect()
        })
        .collect()
}

fn run(mlp: &mut Mlp, obs: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0f32; mlp.output_dim()];
    mlp.step(obs, &mut out).unwrap();
    out
}

/// Each SIMD kernel widens f16 exactly and sums f16 layers in the same order
/// as f32 ones, so f16-exact weights give the f32 result to the bit.
#[test]
fn f16_exact_weights_give_the_f32_result_bit_for_bit_on_every_kernel() {
    let g = f16_exact_mlp();
    for kernel in KERNELS.into_iter().filter(|k| cpu_runs(*k)) {
        let mut f32s = Mlp::new(&g, WeightPrecision::F32, kernel).unwrap();
        let mut f16s = Mlp::new(&g, WeightPrecision::F16, kernel).unwrap();
        for obs in observations() {
            let (a, b) = (run(&mut f32s, &obs), run(&mut f16s, &obs));
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{kernel:?}");
        }
    }
}

/// The AVX2 f16 kernel (F16C) against the portable f16 kernel on weights
/// f16 really rounds: both widen f16 exactly, so they differ only by f32
/// rounding of a different summation order (and fused multiply-adds), far
/// below what the f16 rounding of the weights itself moves the outputs.
#[test]
fn avx2_f16_matches_the_portable_f16_kernel() {
    if !cpu_runs(Kernel::Avx2Fma) {
        return;
    }
    let g = PolicyGraph::random_mlp(&[104, 512, 256, 128, 29], 0x9e37_79b9_7f4a_7c15);
    let mut avx2 = Mlp::new(&g, WeightPrecision::F16, Kernel::Avx2Fma).unwrap();
    let mut portable = Mlp::new(&g, WeightPrecision::F16, Kernel::Portable).unwrap();
    let mut exact = Mlp::new(&g, WeightPrecision::F32, Kernel::Portable).unwrap();
    let (mut worst, mut rounding) = (0.0f32, 0.0f32);
    for obs in observations() {
        let (a, p, e) = (
            run(&mut avx2, &obs),
            run(&mut portable, &obs),
            run(&mut exact, &obs),
        );
        for i in 0..a.len() {
            worst = worst.max((a[i] - p[i]).abs() / (1.0 + p[i].abs()));
            rounding = rounding.max((p[i] - e[i]).abs() / (1.0 + e[i].abs()));
        }
    }
    eprintln!("AVX2 f16 vs portable f16: {worst:e}; f16 vs f32 weights: {rounding:e}");
    assert!(worst <= 1e-6, "AVX2 f16 vs portable f16: {worst:e}");
    assert!(
        rounding > 100.0 * 1e-6,
        "the test cannot tell f16 from f32: {rounding:e}"
    );
}
