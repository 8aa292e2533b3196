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

/// Two Gaussian priors on `c2` with one mean, a narrow and a wide one (weights
/// as in [`Prior`]), each taken with the probability that it explains the
/// window (its Bayesian evidence, even prior odds): a residual acceleration the
/// noise could explain is pulled to the mean, a clear one keeps the wide prior.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PriorMixture {
    pub mean: Vector3<f64>,
    pub narrow_weight: f64,
    pub wide_weight: f64,
    /// The sample noise variance the weights are relative to, m².
    pub noise_var: f64,
}

/// Sums of the normal equations of a quadratic fit.
struct NormalEquations {
    matrix: Matrix3<f64>,
    rhs: [Vector3<f64>; 3],
    n: usize,
    span: f64,
}

impl NormalEquations {
    fn new<'a>(samples: impl Iterator<Item = &'a Sample>, t_ref: f64) -> Option<Self> {
        let mut s = [0.0f64; 5];
        let mut rhs = [Vector3::zeros(); 3];
        let (mut n, mut first, mut last) = (0usize, t_ref, t_ref);
        for smp in samples {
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
        (n >= 3).then(|| Self {
            matrix: Matrix3::new(s[0], s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4]),
            rhs,
            n,
            span: last - first,
        })
    }
}

/// `inv · rhs` for each axis, as coefficients `[c0, c1, c2]`.
fn solve(inv: &Matrix3<f64>, rhs: &[Vector3<f64>; 3]) -> [Vector3<f64>; 3] {
    let mut c = [Vector3::zeros(); 3];
    for axis in 0..3 {
        let sol = inv * Vector3::new(rhs[0][axis], rhs[1][axis], rhs[2][axis]);
        for k in 0..3 {
            c[k][axis] = sol[k];
        }
    }
    c
}

impl QuadraticFit {
    /// Fits `samples` (time-ordered, at least 3) around `t_ref`; `None` when
    /// the normal equations are singular or the result is not finite.
    pub fn new<'a>(
        samples: impl Iterator<Item = &'a Sample> + Clone,
        t_ref: f64,
        prior: Option<Prior>,
    ) -> Option<Self> {
        let eq = NormalEquations::new(samples.clone(), t_ref)?;
        let (mut m, mut rhs) = (eq.matrix, eq.rhs);
        if let Some(p) = prior {
            m[(2, 2)] += p.weight;
            rhs[2] += p.mean * p.weight;
        }
        let inv = m.try_inverse()?;
        Self::finish(samples, t_ref, &eq, solve(&inv, &rhs), inv[(2, 2)])
    }

    /// Fits `samples` under a [`PriorMixture`]: the least-squares fit updated
    /// with each prior (a rank-one update of its covariance), mixed with the
    /// priors' posterior probabilities. Also returns the narrow prior's.
    pub fn with_prior_mixture<'a>(
        samples: impl Iterator<Item = &'a Sample> + Clone,
        t_ref: f64,
        mixture: &PriorMixture,
    ) -> Option<(Self, f64)> {
        let eq = NormalEquations::new(samples.clone(), t_ref)?;
        let inv = eq.matrix.try_inverse()?;
        let ls = solve(&inv, &eq.rhs);
        let s22 = inv[(2, 2)];
        let offset = mixture.mean - ls[2];
        let d2 = offset.norm_squared() / mixture.noise_var;
        // Per unit noise variance, c2's LS variance is s22 and a prior's 1/weight;
        // under a prior, c2 - mean ~ N(0, s22 + 1/weight) on each axis.
        let q = [1.0 / mixture.narrow_weight, 1.0 / mixture.wide_weight].map(|p| s22 + p);
        let log_evidence = q.map(|qk| -0.5 * d2 / qk - 1.5 * qk.ln());
        let narrow = 1.0 / (1.0 + (log_evidence[1] - log_evidence[0]).exp());
        let share = [narrow, 1.0 - narrow];
        let mut c = ls;
        let mut c2_var = 0.0;
        for (qk, wk) in q.iter().zip(share) {
            for (j, cj) in c.iter_mut().enumerate() {
                *cj += offset * (wk * inv[(j, 2)] / qk);
            }
            c2_var += wk * (s22 - s22 * s22 / qk);
        }
        // The spread between the two posteriors' c2 (mean over the axes).
        let gap = offset * (s22 / q[0] - s22 / q[1]);
        c2_var += narrow * (1.0 - narrow) * gap.norm_squared() / (3.0 * mixture.noise_var);
        Self::finish(samples, t_ref, &eq, c, c2_var).map(|fit| (fit, narrow))
    }

    fn finish<'a>(
        samples: impl Iterator<Item = &'a Sample>,
        t_ref: f64,
        eq: &NormalEquations,
        c: [Vector3<f64>; 3],
        c2_var: f64,
    ) -> Option<Self> {
        let mut fit = Self {
            t_ref,
            c,
            n: eq.n,
            span: eq.span,
            rms: 0.0,
            c2_var,
        };
        let sq: f64 = samples
            .map(|x| (x.p - fit.position(x.t)).norm_squared())
            .sum();
        fit.rms = (sq / (3 * eq.n) as f64).sqrt();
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// 30 samples at 100 Hz of a parabola with acceleration `accel`, with a
    /// deterministic ±1 mm zig-zag as noise.
    fn parabola(accel: Vector3<f64>) -> Vec<Sample> {
        window(accel, 30)
    }

    /// [`parabola`] with `n` samples.
    fn window(accel: Vector3<f64>, n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.01;
                let zig = if i % 2 == 0 { 1e-3 } else { -1e-3 };
                let p = Vector3::new(0.1, 0.2, 0.3)
                    + Vector3::new(5.0, -1.0, 2.0) * t
                    + accel * (0.5 * t * t)
                    + Vector3::repeat(zig);
                Sample { t, p }
            })
            .collect()
    }

    const NOISE: f64 = 2e-3;
    const MODEL: Vector3<f64> = Vector3::new(-0.5, 0.1, -9.81);

    /// Prior weight for an acceleration prior of `sigma_a` m/s² (c2 = a / 2).
    fn weight(sigma_a: f64) -> f64 {
        (2.0 * NOISE / sigma_a).powi(2)
    }

    fn mixture(narrow: f64, wide: f64) -> PriorMixture {
        PriorMixture {
            mean: MODEL * 0.5,
            narrow_weight: weight(narrow),
            wide_weight: weight(wide),
            noise_var: NOISE * NOISE,
        }
    }

    #[test]
    fn a_mixture_of_one_prior_twice_is_that_prior() {
        let samples = parabola(MODEL + Vector3::new(0.0, 3.0, 1.0));
        let t_ref = 0.15;
        let single = Prior {
            weight: weight(2.0),
            mean: MODEL * 0.5,
        };
        let plain = QuadraticFit::new(samples.iter(), t_ref, Some(single)).unwrap();
        let (mixed, _) =
            QuadraticFit::with_prior_mixture(samples.iter(), t_ref, &mixture(2.0, 2.0)).unwrap();
        for k in 0..3 {
            assert!((plain.c[k] - mixed.c[k]).norm() < 1e-9, "coefficient {k}");
        }
        assert!((plain.c2_var - mixed.c2_var).abs() < 1e-9 * plain.c2_var);
        assert!((plain.rms - mixed.rms).abs() < 1e-12);
    }

    #[test]
    fn the_narrow_prior_wins_on_the_model_and_loses_on_a_clear_residual() {
        let t_ref = 0.15;
        let on_model = parabola(MODEL);
        let (fit, narrow) =
            QuadraticFit::with_prior_mixture(on_model.iter(), t_ref, &mixture(1.0, 8.0)).unwrap();
        assert!(narrow > 0.7, "narrow share {narrow} on the model");
        assert!((fit.accel() - MODEL).norm() < 0.5, "{:?}", fit.accel());

        let residual = Vector3::new(0.0, 6.0, 4.0);
        let spun = parabola(MODEL + residual);
        let (fit, narrow) =
            QuadraticFit::with_prior_mixture(spun.iter(), t_ref, &mixture(1.0, 8.0)).unwrap();
        assert!(
            narrow < 1e-3,
            "narrow share {narrow} with a 7 m/s² residual"
        );
        let wide = Prior {
            weight: weight(8.0),
            mean: MODEL * 0.5,
        };
        let wide_only = QuadraticFit::new(spun.iter(), t_ref, Some(wide)).unwrap();
        assert!((fit.accel() - wide_only.accel()).norm() < 1e-2);
    }

    proptest! {
        /// Whatever the window and the priors, the mixture is a convex
        /// combination of its two components' posteriors.
        #[test]
        fn the_mixture_lies_between_its_components(
            residual in prop::array::uniform3(-20.0f64..20.0),
            narrow in 0.2f64..2.0,
            wide_factor in 1.0f64..10.0,
            n in 4usize..40,
        ) {
            let samples = window(MODEL + Vector3::from(residual), n);
            let t_ref = samples.iter().map(|s| s.t).sum::<f64>() / n as f64;
            let wide = narrow * wide_factor;
            let (fit, share) =
                QuadraticFit::with_prior_mixture(samples.iter(), t_ref, &mixture(narrow, wide))
                    .unwrap();
            prop_assert!((0.0..=1.0).contains(&share), "share {share}");
            let one = |sigma| {
                let prior = Prior { weight: weight(sigma), mean: MODEL * 0.5 };
                QuadraticFit::new(samples.iter(), t_ref, Some(prior)).unwrap()
            };
            let (a, b) = (one(narrow), one(wide));
            for axis in 0..3 {
                let (lo, hi) = (a.c[2][axis].min(b.c[2][axis]), a.c[2][axis].max(b.c[2][axis]));
                let c2 = fit.c[2][axis];
                prop_assert!(lo - 1e-9 <= c2 && c2 <= hi + 1e-9, "axis {axis}: {c2} not in [{lo}, {hi}]");
            }
            prop_assert!(fit.c2_var >= a.c2_var.min(b.c2_var) * (1.0 - 1e-9));
        }
    }
}
