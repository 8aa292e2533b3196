//! Allocation-free f32 MLP inference laid out for the CPU.
//!
//! Each dense layer pads its rows to a multiple of 16 columns and its row
//! count to a multiple of 8, and stores the weights in blocks of 8 rows,
//! chunk by chunk: for every 16-column chunk the 8 rows' 16 weights lie next
//! to each other (8 × 64 bytes). The kernel then reads one sequential stream
//! per layer, loads each 16-float slice of the input once per 8 rows, and keeps
//! 8 accumulators in flight to hide the fused multiply-add latency. The kernel is compiled
//! three times, for AVX-512, AVX2 + FMA and portable code; [`Kernel::detect`]
//! picks the best one the CPU supports, and [`Mlp::new`] refuses a kernel whose
//! CPU features the running CPU lacks, so [`Mlp::step`] never executes an
//! instruction the CPU does not have. Optionally the weights are stored as bf16
//! or f16 (half the bytes to stream; accumulation stays f32).

use crate::onnx::{Activation, ElementOp, PolicyGraph, Stage};
use crate::PolicyError;

/// How dense weights are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WeightPrecision {
    /// f32, the exported values (default).
    #[default]
    F32,
    /// bfloat16 storage (round to nearest even), f32 arithmetic.
    Bf16,
    /// IEEE half storage (round to nearest even), f32 arithmetic: more
    /// mantissa than bf16 and a one-instruction conversion (F16C).
    F16,
}

/// The SIMD kernel in use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// x86_64 with AVX-512F (and the AVX2, FMA and F16C it implies).
    Avx512,
    /// x86_64 with AVX2 and FMA; f16 weights also use F16C where the CPU has
    /// it (every AVX2 CPU does), else the portable f16 kernel.
    Avx2Fma,
    /// Any CPU.
    Portable,
}

impl Kernel {
    /// The best kernel this CPU runs.
    pub fn detect() -> Self {
        [Kernel::Avx512, Kernel::Avx2Fma]
            .into_iter()
            .find(|k| check_kernel(*k, cpu_has).is_ok())
            .unwrap_or(Kernel::Portable)
    }

    /// The target features the kernel's code is compiled with (rustc names).
    /// rustc lets `avx512f` imply `avx2`, `fma` and `f16c`, so code built for
    /// it may use them and they are required too.
    fn features(self) -> &'static [&'static str] {
        match self {
            Kernel::Avx512 => &["avx512f", "avx2", "fma", "f16c"],
            Kernel::Avx2Fma => &["avx2", "fma"],
            Kernel::Portable => &[],
        }
    }
}

/// Whether the running CPU (and OS) supports `feature`, one of the names in
/// [`Kernel::features`] or `f16c`; false off x86_64.
fn cpu_has(feature: &str) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        match feature {
            "avx512f" => has!("avx512f"),
            "avx2" => has!("avx2"),
            "fma" => has!("fma"),
            "f16c" => has!("f16c"),
            _ => false,
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = feature;
        false
    }
}

/// `Ok` when `has` reports every feature `kernel` is compiled with, else a
/// [`PolicyError::Model`] naming the missing ones.
fn check_kernel(kernel: Kernel, has: impl Fn(&str) -> bool) -> Result<(), PolicyError> {
    let missing: Vec<&str> = kernel
        .features()
        .iter()
        .copied()
        .filter(|f| !has(f))
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(PolicyError::Model(format!(
            "the {kernel:?} kernel needs CPU features this CPU lacks: {}",
            missing.join(", ")
        )))
    }
}

const LANES: usize = 16;
/// Rows per block: eight accumulator registers hide the FMA latency.
const ROWS: usize = 8;

#[derive(Debug, Clone)]
enum Weights {
    F32(Vec<f32>),
    Bf16(Vec<u16>),
    F16(Vec<Half>),
}

/// IEEE half-precision bits (a distinct type so the kernels pick the right conversion).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
struct Half(u16);

#[derive(Debug, Clone)]
enum Layer {
    Dense {
        inputs: usize,
        outputs: usize,
        /// Padded row length (multiple of 16).
        stride: usize,
        weights: Weights,
        bias: Vec<f32>,
    },
    Element {
        op: ElementOp,
        constant: Vec<f32>,
    },
    Activation(Activation),
}

/// A compiled MLP with its scratch buffers.
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Layer>,
    input_dim: usize,
    output_dim: usize,
    /// Checked against the CPU in [`Mlp::new`]; never changes afterwards.
    kernel: Kernel,
    /// The AVX2 kernel may run its F16C f16 dense kernel: true only when
    /// `kernel` is `Avx2Fma` and the CPU has F16C (checked in [`Mlp::new`]).
    avx2_f16c: bool,
    buf: [Vec<f32>; 2],
    flops: u64,
    weight_bytes: u64,
}

fn pad(n: usize, to: usize) -> usize {
    n.div_ceil(to) * to
}

/// Where weight (row `o`, column `i`) lives in the blocked layout.
#[inline(always)]
fn blocked_index(o: usize, i: usize, stride: usize) -> usize {
    let (block, k) = (o / ROWS, o % ROWS);
    let (chunk, l) = (i / LANES, i % LANES);
    block * ROWS * stride + chunk * ROWS * LANES + k * LANES + l
}

fn to_bf16(x: f32) -> u16 {
    half::bf16::from_f32(x).to_bits()
}

impl Mlp {
    /// Compiles an imported graph for `kernel` (use [`Kernel::detect`]).
    ///
    /// A [`PolicyError::Model`] if the running CPU lacks a feature `kernel`
    /// needs ([`Kernel::Portable`] always works).
    pub fn new(
        graph: &PolicyGraph,
        precision: WeightPrecision,
        kernel: Kernel,
    ) -> Result<Self, PolicyError> {
        // SAFETY: cpu_has(f) is true only where is_x86_feature_detected! finds
        // f on the running CPU.
        unsafe { Self::compile(graph, precision, kernel, cpu_has) }
    }

    /// [`Mlp::new`] trusting `has` about the CPU's features.
    ///
    /// # Safety
    /// `has(f)` may be true only if the running CPU supports `f` ([`cpu_has`],
    /// or a stricter test double): [`Mlp::step`] runs the code it allows.
    unsafe fn compile(
        graph: &PolicyGraph,
        precision: WeightPrecision,
        kernel: Kernel,
        has: impl Fn(&str) -> bool,
    ) -> Result<Self, PolicyError> {
        check_kernel(kernel, &has)?;
        let avx2_f16c = kernel == Kernel::Avx2Fma && has("f16c");
        let mut layers = Vec::with_capacity(graph.stages.len());
        let mut widest = graph.input_dim;
        let (mut flops, mut weight_bytes) = (0u64, 0u64);
        for stage in &graph.stages {
            layers.push(match stage {
                Stage::Dense {
                    inputs,
                    outputs,
                    weights,
                    bias,
                } => {
                    let stride = pad(*inputs, LANES);
                    let rows = pad(*outputs, ROWS);
                    let mut w = vec![0.0f32; rows * stride];
                    for o in 0..*outputs {
                        for i in 0..*inputs {
                            w[blocked_index(o, i, stride)] = weights[o * inputs + i];
                        }
                    }
                    widest = widest.max(stride).max(rows);
                    flops += 2 * (*inputs as u64) * (*outputs as u64);
                    let weights = match precision {
                        WeightPrecision::F32 => {
                            weight_bytes += 4 * w.len() as u64;
                            Weights::F32(w)
                        }
                        WeightPrecision::Bf16 => {
                            weight_bytes += 2 * w.len() as u64;
                            Weights::Bf16(w.into_iter().map(to_bf16).collect())
                        }
                        WeightPrecision::F16 => {
                            weight_bytes += 2 * w.len() as u64;
                            Weights::F16(
                                w.into_iter()
                                    .map(|x| Half(half::f16::from_f32(x).to_bits()))
                                    .collect(),
                            )
                        }
                    };
                    let mut b = bias.clone();
                    b.resize(rows, 0.0);
                    Layer::Dense {
                        inputs: *inputs,
                        outputs: *outputs,
                        stride,
                        weights,
                        bias: b,
                    }
                }
                Stage::Element { op, constant } => Layer::Element {
                    op: *op,
                    constant: constant.clone(),
                },
                Stage::Activation(a) => Layer::Activation(*a),
            });
        }
        let size = pad(widest, LANES);
        Ok(Self {
            layers,
            input_dim: graph.input_dim,
            output_dim: graph.output_dim,
            kernel,
            avx2_f16c,
            buf: [vec![0.0; size], vec![0.0; size]],
            flops,
            weight_bytes,
        })
    }

    pub fn input_dim(&self) -> usize {
        self.input_dim
    }
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }
    /// Floating-point operations of one step (2 per multiply-add).
    pub fn flops(&self) -> u64 {
        self.flops
    }
    /// Bytes of dense weights streamed per step (padding included).
    pub fn weight_bytes(&self) -> u64 {
        self.weight_bytes
    }

    /// One inference: `obs` (input_dim) to `out` (output_dim). Allocation-free.
    pub fn step(&mut self, obs: &[f32], out: &mut [f32]) -> Result<(), PolicyError> {
        if obs.len() != self.input_dim || out.len() != self.output_dim {
            return Err(PolicyError::Shape {
                what: "policy step",
                expected: format!("obs {} and out {}", self.input_dim, self.output_dim),
                found: format!("obs {} and out {}", obs.len(), out.len()),
            });
        }
        let (layers, buf, n) = (&self.layers, &mut self.buf, self.input_dim);
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: Mlp::new (compile) returned an error unless the CPU has
            // every feature of Kernel::Avx512 (avx512f, avx2, fma, f16c), which
            // covers the features run_avx512 is compiled with; `kernel` is
            // private and never changes after construction.
            Kernel::Avx512 => unsafe { run_avx512(layers, buf, n, obs, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: likewise, Mlp::new checked avx2 and fma for Avx2Fma, and
            // set avx2_f16c only where the CPU also has f16c.
            Kernel::Avx2Fma => unsafe { run_avx2(layers, buf, n, obs, out, self.avx2_f16c) },
            // Off x86_64, Mlp::new accepts only Kernel::Portable.
            _ => run_portable(layers, buf, n, obs, out),
        }
        Ok(())
    }
}

/// Dense kernel signature: weights (padded rows × stride), bias, stride,
/// padded row count, input (stride long, zero padded), output (≥ rows long).
type DenseF32 = fn(&[f32], &[f32], usize, usize, &[f32], &mut [f32]);

/// The whole forward pass with the given dense kernels (one per weight type).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn run_with(
    layers: &[Layer],
    buf: &mut [Vec<f32>; 2],
    input_dim: usize,
    obs: &[f32],
    out: &mut [f32],
    dense_f32: impl Fn(&[f32], &[f32], usize, usize, &[f32], &mut [f32]),
    dense_bf16: impl Fn(&[u16], &[f32], usize, usize, &[f32], &mut [f32]),
    dense_f16: impl Fn(&[Half], &[f32], usize, usize, &[f32], &mut [f32]),
) {
    let [a, b] = buf;
    let (mut cur, mut next) = (a, b);
    cur[..obs.len()].copy_from_slice(obs);
    cur[obs.len()..].fill(0.0);
    let mut width = input_dim;
    for layer in layers {
        match layer {
            Layer::Dense {
                inputs,
                outputs,
                stride,
                weights,
                bias,
            } => {
                // Padding columns of the input must be zero for the padded dot products.
                cur[*inputs..*stride].fill(0.0);
                let rows = pad(*outputs, ROWS);
                let (x, y) = (&cur[..*stride], &mut next[..]);
                match weights {
                    Weights::F32(w) => dense_f32(w, bias, *stride, rows, x, y),
                    Weights::Bf16(w) => dense_bf16(w, bias, *stride, rows, x, y),
                    Weights::F16(w) => dense_f16(w, bias, *stride, rows, x, y),
                }
                std::mem::swap(&mut cur, &mut next);
                width = *outputs;
            }
            Layer::Element { op, constant } => element(*op, constant, &mut cur[..width]),
            Layer::Activation(act) => activate(*act, &mut cur[..width]),
        }
    }
    out.copy_from_slice(&cur[..out.len()]);
}

fn run_portable(
    layers: &[Layer],
    buf: &mut [Vec<f32>; 2],
    input_dim: usize,
    obs: &[f32],
    out: &mut [f32],
) {
    let f: DenseF32 = dense_rows::<f32>;
    run_with(
        layers,
        buf,
        input_dim,
        obs,
        out,
        f,
        dense_rows::<u16>,
        dense_rows::<Half>,
    )
}

/// The forward pass with the AVX-512 dense kernels (the closures inherit
/// this function's target features).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma,f16c")]
fn run_avx512(
    layers: &[Layer],
    buf: &mut [Vec<f32>; 2],
    input_dim: usize,
    obs: &[f32],
    out: &mut [f32],
) {
    run_with(
        layers,
        buf,
        input_dim,
        obs,
        out,
        |w, b, s, r, x, y| x86::dense_f32_avx512(w, b, s, r, x, y),
        |w, b, s, r, x, y| x86::dense_bf16_avx512(w, b, s, r, x, y),
        |w, b, s, r, x, y| x86::dense_f16_avx512(w, b, s, r, x, y),
    )
}

/// The forward pass with the AVX2 + FMA dense kernels; f16 weights use the
/// F16C kernel when `f16c`, else the portable one.
///
/// # Safety
/// `f16c` only if the CPU supports F16C.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2(
    layers: &[Layer],
    buf: &mut [Vec<f32>; 2],
    input_dim: usize,
    obs: &[f32],
    out: &mut [f32],
    f16c: bool,
) {
    run_with(
        layers,
        buf,
        input_dim,
        obs,
        out,
        |w, b, s, r, x, y| x86::dense_f32_avx2(w, b, s, r, x, y),
        |w, b, s, r, x, y| x86::dense_bf16_avx2(w, b, s, r, x, y),
        |w, b, s, r, x, y| {
            if f16c {
                // SAFETY: the caller guarantees F16C when f16c is set, and this
                // function has the avx2 and fma dense_f16_avx2 also needs.
                unsafe { x86::dense_f16_avx2(w, b, s, r, x, y) }
            } else {
                // Kernel::Avx2Fma does not require F16C.
                dense_rows::<Half>(w, b, s, r, x, y)
            }
        },
    )
}

#[inline(always)]
fn element(op: ElementOp, c: &[f32], x: &mut [f32]) {
    let at = |i: usize| if c.len() == 1 { c[0] } else { c[i] };
    for (i, v) in x.iter_mut().enumerate() {
        let k = at(i);
        *v = match op {
            ElementOp::Add => *v + k,
            ElementOp::Sub {
                constant_first: false,
            } => *v - k,
            ElementOp::Sub {
                constant_first: true,
            } => k - *v,
            ElementOp::Mul => *v * k,
            ElementOp::Div {
                constant_first: false,
            } => *v / k,
            ElementOp::Div {
                constant_first: true,
            } => k / *v,
        };
    }
}

#[inline(always)]
fn activate(act: Activation, x: &mut [f32]) {
    match act {
        Activation::Relu => x.iter_mut().for_each(|v| *v = v.max(0.0)),
        Activation::LeakyRelu(alpha) => x
            .iter_mut()
            .for_each(|v| *v = if *v >= 0.0 { *v } else { alpha * *v }),
        Activation::Tanh => x.iter_mut().for_each(|v| *v = v.tanh()),
        Activation::Elu(alpha) => {
            for v in x.iter_mut() {
                let e = exp_f32(v.min(0.0));
                *v = if *v > 0.0 { *v } else { alpha * (e - 1.0) };
            }
        }
    }
}

/// `e^x` for f32 to ≈1 ulp (Cephes' `expf`): range reduction by ln 2 and a
/// degree-6 polynomial; branch-free so loops over it vectorise.
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const C1: f32 = 0.693_359_4;
    const C2: f32 = -2.121_944_4e-4;
    // Round x·log2(e) to the nearest integer with the 1.5·2^23 trick (no
    // floor call, so the loop vectorises on any x86_64).
    const SHIFT: f32 = 12_582_912.0;
    let x = x.clamp(-87.3, 88.3);
    let t = x * LOG2E + SHIFT;
    let fx = t - SHIFT;
    let n = (t.to_bits() as i32) - (SHIFT.to_bits() as i32);
    let r = x - fx * C1 - fx * C2;
    let mut y = 1.987_569_1e-4f32;
    y = y * r + 1.398_199_9e-3;
    y = y * r + 8.333_452e-3;
    y = y * r + 4.166_579_6e-2;
    y = y * r + 1.666_666_5e-1;
    y = y * r + 0.5;
    y = y * r * r + r + 1.0;
    y * f32::from_bits(((n + 127) as u32) << 23)
}

/// A stored weight: f32 or bf16 bits.
trait Weight: Copy {
    fn get(self) -> f32;
}
impl Weight for f32 {
    #[inline(always)]
    fn get(self) -> f32 {
        self
    }
}
impl Weight for u16 {
    #[inline(always)]
    fn get(self) -> f32 {
        f32::from_bits((self as u32) << 16)
    }
}
impl Weight for Half {
    #[inline(always)]
    fn get(self) -> f32 {
        half::f16::from_bits(self.0).to_f32()
    }
}

/// Portable kernel over the blocked layout: 8 rows × 16 partial sums (plain
/// multiply-add, which LLVM vectorises with the baseline SSE2).
fn dense_rows<W: Weight>(
    w: &[W],
    bias: &[f32],
    stride: usize,
    rows: usize,
    x: &[f32],
    y: &mut [f32],
) {
    for (b, block) in w[..rows * stride].chunks_exact(ROWS * stride).enumerate() {
        let mut acc = [[0.0f32; LANES]; ROWS];
        for (chunk, xc) in block.chunks_exact(ROWS * LANES).zip(x.chunks_exact(LANES)) {
            for (k, a) in acc.iter_mut().enumerate() {
                let wk = &chunk[k * LANES..(k + 1) * LANES];
                for l in 0..LANES {
                    a[l] += wk[l].get() * xc[l];
                }
            }
        }
        for (k, a) in acc.iter().enumerate() {
            y[b * ROWS + k] = horizontal_sum(a) + bias[b * ROWS + k];
        }
    }
}

#[inline(always)]
fn horizontal_sum(a: &[f32; LANES]) -> f32 {
    let mut s = [0.0f32; 8];
    for i in 0..8 {
        s[i] = a[i] + a[i + 8];
    }
    let t = [s[0] + s[4], s[1] + s[5], s[2] + s[6], s[3] + s[7]];
    (t[0] + t[2]) + (t[1] + t[3])
}

/// Explicit AVX-512 and AVX2 kernels: eight rows per pass, one accumulator
/// register per row, fused multiply-adds.
///
/// Every function here that executes SIMD instructions carries the
/// `#[target_feature]`s of those instructions, so the compiler makes callers
/// without them use `unsafe`; the only such callers are `run_avx512` and
/// `run_avx2`, reached from [`Mlp::step`] after [`Mlp::new`] checked the CPU.
/// The pointer loops are bounded by `check`.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Half, LANES, ROWS};
    use std::arch::x86_64::*;

    /// Panics unless every pointer access of the kernels stays in bounds.
    #[inline(always)]
    fn check<W>(w: &[W], bias: &[f32], stride: usize, rows: usize, x: &[f32], y: &[f32]) {
        assert!(stride.is_multiple_of(LANES) && rows.is_multiple_of(ROWS));
        assert!(
            w.len() >= rows * stride && bias.len() >= rows && x.len() >= stride && y.len() >= rows
        );
    }

    #[target_feature(enable = "avx512f,fma")]
    pub fn dense_f32_avx512(
        w: &[f32],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
    ) {
        // SAFETY: dense_avx512 passes only pointers to 16 readable f32.
        let load = |p: *const f32| unsafe { _mm512_loadu_ps(p) };
        // SAFETY: `load` reads just the 16 f32 at its pointer; this function
        // has dense_avx512's target features.
        unsafe { dense_avx512(w, bias, stride, rows, x, y, load) }
    }

    #[target_feature(enable = "avx512f,fma")]
    pub fn dense_bf16_avx512(
        w: &[u16],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
    ) {
        let load = |p: *const u16| {
            // SAFETY: dense_avx512 passes only pointers to 16 readable u16.
            let v = unsafe { _mm256_loadu_si256(p.cast()) };
            _mm512_castsi512_ps(_mm512_slli_epi32::<16>(_mm512_cvtepu16_epi32(v)))
        };
        // SAFETY: `load` reads just the 16 u16 (32 bytes) at its pointer; same
        // target features.
        unsafe { dense_avx512(w, bias, stride, rows, x, y, load) }
    }

    #[target_feature(enable = "avx512f,fma")]
    pub fn dense_f16_avx512(
        w: &[Half],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
    ) {
        let load = |p: *const Half| {
            // SAFETY: dense_avx512 passes only pointers to 16 readable halves.
            let v = unsafe { _mm256_loadu_si256(p.cast()) };
            // vcvtph2ps on zmm is AVX-512F.
            _mm512_cvtph_ps(v)
        };
        // SAFETY: `load` reads just the 16 halves (32 bytes) at its pointer;
        // same target features.
        unsafe { dense_avx512(w, bias, stride, rows, x, y, load) }
    }

    /// The AVX-512 dense kernel over the blocked layout, with `load` turning the
    /// 16 weights at a pointer into f32 lanes.
    ///
    /// # Safety
    /// `load` must read nothing but the 16 `W` at the pointer it is given (this
    /// function only passes pointers with 16 weights left in `w`).
    #[target_feature(enable = "avx512f,fma")]
    #[inline]
    unsafe fn dense_avx512<W>(
        w: &[W],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
        load: impl Fn(*const W) -> __m512,
    ) {
        check(w, bias, stride, rows, x, y);
        let mut p = w.as_ptr();
        for r in (0..rows).step_by(ROWS) {
            let mut acc = [_mm512_setzero_ps(); ROWS];
            for c in (0..stride).step_by(LANES) {
                // SAFETY: check() guarantees stride inputs (c + 16 <= stride) and
                // rows × stride weights, read exactly once and in order, so the
                // 8 × 16 weights from p stay inside `w`.
                unsafe {
                    let xv = _mm512_loadu_ps(x.as_ptr().add(c));
                    for (k, a) in acc.iter_mut().enumerate() {
                        *a = _mm512_fmadd_ps(load(p.add(k * LANES)), xv, *a);
                    }
                    p = p.add(ROWS * LANES);
                }
            }
            for (k, a) in acc.iter().enumerate() {
                // SAFETY: check() guarantees rows outputs and biases.
                unsafe {
                    *y.get_unchecked_mut(r + k) =
                        _mm512_reduce_add_ps(*a) + *bias.get_unchecked(r + k);
                }
            }
        }
    }

    #[target_feature(enable = "avx")]
    #[inline]
    fn hsum256(v: __m256) -> f32 {
        let lo = _mm256_castps256_ps128(v);
        let hi = _mm256_extractf128_ps::<1>(v);
        let s = _mm_add_ps(lo, hi);
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_shuffle_ps::<1>(s, s));
        _mm_cvtss_f32(s)
    }

    #[target_feature(enable = "avx2,fma")]
    pub fn dense_f32_avx2(
        w: &[f32],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
    ) {
        // SAFETY: dense_avx2 passes only pointers to 8 readable f32.
        let load = |p: *const f32| unsafe { _mm256_loadu_ps(p) };
        // SAFETY: `load` reads just the 8 f32 at its pointer; this function has
        // dense_avx2's target features.
        unsafe { dense_avx2(w, bias, stride, rows, x, y, load) }
    }

    #[target_feature(enable = "avx2,fma")]
    pub fn dense_bf16_avx2(
        w: &[u16],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
    ) {
        let load = |p: *const u16| {
            // SAFETY: dense_avx2 passes only pointers to 8 readable u16.
            let v = unsafe { _mm_loadu_si128(p.cast()) };
            _mm256_castsi256_ps(_mm256_slli_epi32::<16>(_mm256_cvtepu16_epi32(v)))
        };
        // SAFETY: `load` reads just the 8 u16 (16 bytes) at its pointer; same
        // target features.
        unsafe { dense_avx2(w, bias, stride, rows, x, y, load) }
    }

    /// f16 weights on AVX2: vcvtph2ps (F16C) widens 8 halves at a time,
    /// exactly (every half is an f32).
    #[target_feature(enable = "avx2,fma,f16c")]
    pub fn dense_f16_avx2(
        w: &[Half],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
    ) {
        let load = |p: *const Half| {
            // SAFETY: dense_avx2 passes only pointers to 8 readable halves.
            let v = unsafe { _mm_loadu_si128(p.cast()) };
            _mm256_cvtph_ps(v)
        };
        // SAFETY: `load` reads just the 8 halves (16 bytes) at its pointer;
        // this function has dense_avx2's target features (and F16C for load).
        unsafe { dense_avx2(w, bias, stride, rows, x, y, load) }
    }

    /// The AVX2 dense kernel over the blocked layout (two 8-lane halves per
    /// 16-column chunk into one accumulator), with `load` turning the 8
    /// weights at a pointer into f32 lanes.
    ///
    /// # Safety
    /// `load` must read nothing but the 8 `W` at the pointer it is given (this
    /// function only passes pointers with 8 weights left in `w`).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn dense_avx2<W>(
        w: &[W],
        bias: &[f32],
        stride: usize,
        rows: usize,
        x: &[f32],
        y: &mut [f32],
        load: impl Fn(*const W) -> __m256,
    ) {
        check(w, bias, stride, rows, x, y);
        let mut p = w.as_ptr();
        for r in (0..rows).step_by(ROWS) {
            let mut acc = [_mm256_setzero_ps(); ROWS];
            for c in (0..stride).step_by(LANES) {
                // SAFETY: check() guarantees stride inputs (c + 16 <= stride) and
                // rows × stride weights, read exactly once and in order, so the
                // 8 × 16 weights from p stay inside `w`.
                unsafe {
                    let x0 = _mm256_loadu_ps(x.as_ptr().add(c));
                    let x1 = _mm256_loadu_ps(x.as_ptr().add(c + 8));
                    for (k, a) in acc.iter_mut().enumerate() {
                        let q = p.add(k * LANES);
                        *a = _mm256_fmadd_ps(load(q), x0, *a);
                        *a = _mm256_fmadd_ps(load(q.add(8)), x1, *a);
                    }
                    p = p.add(ROWS * LANES);
                }
            }
            for (k, a) in acc.iter().enumerate() {
                y[r + k] = hsum256(*a) + bias[r + k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_accurate() {
        let mut worst = 0.0f64;
        let mut x = -20.0f32;
        while x < 20.0 {
            let rel = ((exp_f32(x) as f64 - (x as f64).exp()) / (x as f64).exp()).abs();
            worst = worst.max(rel);
            x += 0.001_3;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
    }

    fn graph() -> PolicyGraph {
        // 3 -> 5 -> 2 with ELU, deterministic weights.
        let w1: Vec<f32> = (0..15).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.1).collect();
        let w2: Vec<f32> = (0..10).map(|i| ((i * 3 % 7) as f32 - 3.0) * 0.2).collect();
        PolicyGraph {
            input_name: "obs".into(),
            output_name: "actions".into(),
            input_dim: 3,
            output_dim: 2,
            opset: 17,
            producer: String::new(),
            stages: vec![
                Stage::Element {
                    op: ElementOp::Sub {
                        constant_first: false,
                    },
                    constant: vec![0.1, -0.2, 0.3],
                },
                Stage::Dense {
                    inputs: 3,
                    outputs: 5,
                    weights: w1,
                    bias: vec![0.01, 0.02, 0.03, 0.04, 0.05],
                },
                Stage::Activation(Activation::Elu(1.0)),
                Stage::Dense {
                    inputs: 5,
                    outputs: 2,
                    weights: w2,
                    bias: vec![0.5, -0.5],
                },
            ],
            metadata: vec![],
        }
    }

    fn reference(g: &PolicyGraph, x: &[f32]) -> Vec<f64> {
        let mut v: Vec<f64> = x.iter().map(|&a| a as f64).collect();
        for s in &g.stages {
            v = match s {
                Stage::Dense {
                    inputs,
                    outputs,
                    weights,
                    bias,
                } => (0..*outputs)
                    .map(|o| {
                        (0..*inputs)
                            .map(|i| weights[o * inputs + i] as f64 * v[i])
                            .sum::<f64>()
                            + bias[o] as f64
                    })
                    .collect(),
                Stage::Element { constant, .. } => {
                    v.iter().zip(constant).map(|(a, c)| a - *c as f64).collect()
                }
                Stage::Activation(_) => v
                    .iter()
                    .map(|&a| if a > 0.0 { a } else { a.exp() - 1.0 })
                    .collect(),
            };
        }
        v
    }

    #[test]
    fn every_kernel_matches_a_double_precision_reference() {
        let g = graph();
        let kernels = [Kernel::Portable, Kernel::Avx2Fma, Kernel::Avx512];
        for k in kernels
            .into_iter()
            .filter(|k| check_kernel(*k, cpu_has).is_ok())
        {
            let mut mlp = Mlp::new(&g, WeightPrecision::F32, k).unwrap();
            let x = [0.3f32, -1.2, 0.7];
            let mut y = [0.0f32; 2];
            mlp.step(&x, &mut y).unwrap();
            let r = reference(&g, &x);
            for i in 0..2 {
                assert!((y[i] as f64 - r[i]).abs() < 1e-6, "{k:?}: {y:?} vs {r:?}");
            }
        }
    }

    /// `compile` with a test double that hides CPU features (never adds any,
    /// so the code it allows still runs here).
    fn compile_without(
        hidden: &[&str],
        precision: WeightPrecision,
        kernel: Kernel,
    ) -> Result<Mlp, PolicyError> {
        let has = |f: &str| !hidden.contains(&f) && cpu_has(f);
        // SAFETY: `has` reports a subset of what cpu_has reports.
        unsafe { Mlp::compile(&graph(), precision, kernel, has) }
    }

    #[test]
    fn a_kernel_the_cpu_lacks_is_an_error() {
        for (hidden, kernel, named) in [
            (&["avx512f"][..], Kernel::Avx512, "avx512f"),
            (&["f16c"][..], Kernel::Avx512, "f16c"),
            (&["avx2"][..], Kernel::Avx2Fma, "avx2"),
            (&["fma"][..], Kernel::Avx2Fma, "fma"),
        ] {
            match compile_without(hidden, WeightPrecision::F32, kernel) {
                Err(PolicyError::Model(m)) => {
                    assert!(
                        m.contains(&format!("{kernel:?}")) && m.contains(named),
                        "{m}"
                    )
                }
                other => panic!("{kernel:?} without {hidden:?}: {other:?}"),
            }
        }
        let all = ["avx512f", "avx2", "fma", "f16c"];
        let mut mlp = compile_without(&all, WeightPrecision::F32, Kernel::Portable).unwrap();
        let mut y = [0.0f32; 2];
        mlp.step(&[0.3, -1.2, 0.7], &mut y).unwrap();
        assert!(check_kernel(Kernel::Portable, |_| false).is_ok());
    }

    #[test]
    fn f16_weights_on_avx2_use_f16c_only_where_the_cpu_has_it() {
        if check_kernel(Kernel::Avx2Fma, cpu_has).is_err() {
            return;
        }
        let f16 = WeightPrecision::F16;
        let native = compile_without(&[], f16, Kernel::Avx2Fma).unwrap();
        assert_eq!(native.avx2_f16c, cpu_has("f16c"));
        assert!(
            !compile_without(&[], f16, Kernel::Portable)
                .unwrap()
                .avx2_f16c
        );
        // Without F16C the f16 layers take the portable kernel, bit for bit.
        let mut fallback = compile_without(&["f16c"], f16, Kernel::Avx2Fma).unwrap();
        assert!(!fallback.avx2_f16c);
        let mut portable = compile_without(&[], f16, Kernel::Portable).unwrap();
        let x = [0.3f32, -1.2, 0.7];
        let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
        fallback.step(&x, &mut a).unwrap();
        portable.step(&x, &mut b).unwrap();
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
    }

    #[test]
    fn detect_picks_a_kernel_the_cpu_has() {
        assert!(check_kernel(Kernel::detect(), cpu_has).is_ok());
    }

    #[test]
    fn wrong_sizes_are_an_error() {
        let mut mlp = Mlp::new(&graph(), WeightPrecision::F32, Kernel::Portable).unwrap();
        let mut y = [0.0f32; 2];
        assert!(mlp.step(&[0.0; 4], &mut y).is_err());
        assert!(mlp.step(&[0.0; 3], &mut [0.0; 3]).is_err());
    }
}
