//! `Mlp::new` accepts a SIMD kernel exactly when the running CPU has the
//! features that kernel's code is compiled with, so safe code cannot make
//! `Mlp::step` execute instructions the CPU lacks. The expectation here is
//! computed independently of the crate's own detection; on a CPU with every
//! feature all kernels must build, on one without some the matching kernels
//! must be refused with a `PolicyError::Model` naming them.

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
