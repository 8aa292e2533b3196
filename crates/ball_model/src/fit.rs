//! The per-axis quadratic least-squares fit shared by the estimator (its
//! window) and the identification (local fits around samples and bounces).

use crate::trajectory::Sample;
use nalgebra::{Matrix3, Vector3};

/// x(t) = c0 + c1 τ + c2 τ² per axis, τ = t − t_ref.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct QuadraticFit {
    pub t_ref: f64,
    pub c: [Vector3<f64>; 3],
    /// Samples in the fit.
    pub n: usize,
    /// Time from the first to the last sample, s.
    pub span: f64,
    /// RMS residual over all axes, m.
    pub rms: f64,
    /// Variance of `c2` per unit sample variance (`[M⁻¹]₂₂` of the normal matrix).
    pub c2_var: f64,
}

/// A Gaussian prior on the quadratic coefficient: `c2 ~ N(mean, σ²)` with
/// `weight = (noise σ / prior σ)²` against unit-weight samples.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prior {
    pub weight: f64,
    pub mean: Vector3<f64>,
}

impl QuadraticFit {
    /// Fits `samples` (time-ordered, at least 3) around `t_ref`; `None` when
    /// the normal equations are singular or the result is not finite.
    pub fn new<'a>(
        samples: impl Iterator<Item = &'a Sample> + Clone,
        t_ref: f64,
        prior: Option<Prior>,
    ) -> Option<Self> {
        let mut s = [0.0f64; 5];
        let mut rhs = [Vector3::zeros(); 3];
        let (mut n, mut first, mut last) = (0usize, t_ref, t_ref);
        for smp in samples.clone() {
            if n == 0 {
                first = smp.t;
            }
            last = smp.t;
            n += 1;
            let tau = smp.t - t_ref;
            let mut pw = 1.0;
            for (k, sk) in s.iter_mut().enumerate() {
                *sk += pw;
                if k < 3 {
                    rhs[k] += smp.p * pw;
                }
                pw *= tau;
            }
        }
        if n < 3 {
            return None;
        }
        let mut m = Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]);
        if let Some(p) = prior {
            m[(2, 2)] += p.weight;
            rhs[2] += p.mean * p.weight;
        }
        let inv = m.try_inverse()?;
        let mut c = [Vector3::zeros(); 3];
        for axis in 0..3 {
            let sol = inv * Vector3::new(rhs[0][axis], rhs[1][axis], rhs[2][axis]);
            for k in 0..3 {
                c[k][axis] = sol[k];
            }
        }
        let mut fit = Self {
            t_ref,
            c,
            n,
            span: last - first,
            rms: 0.0,
            c2_var: inv[(2, 2)],
        };
        let sq: f64 = samples
            .map(|x| (x.p - fit.position(x.t)).norm_squared())
            .sum();
        fit.rms = (sq / (3 * n) as f64).sqrt();
        let finite = c.iter().all(|v| v.iter().all(|x| x.is_finite())) && fit.rms.is_finite();
        finite.then_some(fit)
    }

    pub fn position(&self, t: f64) -> Vector3<f64> {
        let tau = t - self.t_ref;
        self.c[0] + self.c[1] * tau + self.c[2] * (tau * tau)
    }

    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        self.c[1] + self.c[2] * (2.0 * (t - self.t_ref))
    }

    pub fn accel(&self) -> Vector3<f64> {
        self.c[2] * 2.0
    }

    /// Times where the fitted height is `z0`, in increasing order.
    pub fn z_roots(&self, z0: f64) -> Option<(f64, f64)> {
        let (a, b, c) = (self.c[2].z, self.c[1].z, self.c[0].z - z0);
        let disc = b * b - 4.0 * a * c;
        if a.abs() < 1e-12 || disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        let (r1, r2) = ((-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a));
        Some((self.t_ref + r1.min(r2), self.t_ref + r1.max(r2)))
    }

    /// The time at or before `t_max` where a falling fit (c2.z < 0) reaches
    /// height `z` on its descending branch.
    pub fn descending_time_at(&self, z: f64, t_max: f64) -> Option<f64> {
        if self.c[2].z >= 0.0 {
            return None;
        }
        self.z_roots(z)
            .map(|(_, late)| late)
            .filter(|&t| t <= t_max)
    }
}
