//! Ball state estimation from raw mocap samples.
//!
//! A fixed-capacity ring buffer holds the latest `window` accepted samples (with
//! `window_span`, only those of the last `window_span` seconds); each
//! axis is fitted with a second-order polynomial by least squares (time axis
//! centred on the window's mean for conditioning), and position and velocity are
//! evaluated at the latest sample time. Optionally the quadratic coefficient is
//! pulled toward the flight model's acceleration (a Gaussian prior of standard
//! deviation `accel_prior_sigma`), which steadies short windows.
//!
//! Real mocap is handled explicitly, each case reported as a [`SampleEvent`]:
//! NaN or infinite rows, repeated or out-of-order timestamps, gaps longer than
//! `max_gap` (the buffer restarts), ghost-marker outliers (a sample farther than
//! `outlier_gate` from the fit's extrapolation is set aside; `outlier_run`
//! consecutive ones mean the ball really changed course, e.g. it was hit, and
//! the fit restarts from them), table bounces (the buffer is cleared so pre- and
//! post-bounce samples never mix), and balls that are not in flight (held,
//! rolling, on the floor), which are flagged by [`EstimateQuality::in_flight`].
//!
//! After a bounce, until the new buffer has `post_bounce_samples` samples, the
//! estimator keeps reporting the last pre-bounce estimate (its time of validity
//! stays before the bounce, and its source says so) so that a predictor can carry
//! it through the bounce with the bounce model.
//!
//! Spin: the part of the fitted acceleration that drag and gravity leave
//! unexplained is, in the spin model, the Magnus term `k_m (ω × v)`, linear in
//! the spin component perpendicular to the velocity: `ω⊥ = v × r / (k_m |v|²)`
//! for a residual `r` (evaluated at the window's mean time, where a quadratic
//! fit's constant acceleration belongs). Every estimate carries that spin and
//! its uncertainty (from the fit's covariance at `noise_sigma`); the
//! acceleration prior acts as a Gaussian prior on ω⊥ of standard deviation
//! `accel_prior_sigma / (k_m |v|)` for short windows. After a bounce, with
//! `accel_prior_narrow_sigma` (the spin settings), that prior is a mixture of
//! a narrow and the wide Gaussian around the carried spin's flight, each
//! weighed by its evidence: a new flight the carried spin explains within the
//! noise is held to it, one it does not (a bounce the model got wrong) is
//! fitted nearly freely. The parallel component
//! cannot be seen in flight and stays at its prior: before the first bounce
//! the set-up's `ω∥ = spin_parallel_gain · ω⊥_z`
//! ([`BallParams::spin_parallel_gain`], 0 by default), afterwards the
//! parallel part of the last pre-bounce spin carried through the bounce model.
//! With [`BallModel::Spin`] the acceleration prior follows the spin model too:
//! no Magnus term before the first bounce, afterwards that carried spin's.
//!
//! [`Estimator::push`] allocates nothing and never returns NaN.

use crate::dynamics::{
    acceleration, decayed_spin, magnus_acceleration, spin_bounce_velocity, BallModel, BallState,
};
use crate::fit::{Prior, PriorMixture, QuadraticFit as Fit};
use crate::params::{BallParams, ParamsError, Table};
use crate::trajectory::Sample;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Settings of the [`Estimator`]. Every field has a documented default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSettings {
    /// Samples in the least-squares window (its capacity, with `window_span`).
    /// Default 31 (HITTER); 120 in [`EstimatorSettings::spin`].
    pub window: usize,
    /// Samples more than this before the latest leave the window, s: the fit
    /// covers a fixed stretch of flight whatever the mocap rate (at most
    /// `window` samples). `None`: the last `window` samples. Default `None`;
    /// 0.25 s in [`EstimatorSettings::spin`]: the spin estimate is the
    /// curvature of the window, whose noise at a given rate falls as the
    /// span to the power 2.5; 31 samples at 360 Hz span 86 ms and leave
    /// ±150 rad/s on a slow ball, which the spin planner turned into strike
    /// plans jumping by up to a metre (`hitter sim --topspin`, README).
    pub window_span: Option<f64>,
    /// Samples needed before a fresh fit is reported. Default 6.
    pub min_samples: usize,
    /// Report the last pre-bounce estimate after a bounce until the new fit is
    /// ready (see the module docs). Default true.
    pub hold_through_bounce: bool,
    /// Samples a post-bounce fit needs before it replaces the held pre-bounce
    /// estimate (at least `min_samples`). Default 10; 6 in
    /// [`EstimatorSettings::spin`], whose friction bounce is the less certain
    /// prediction (on every recording 6 beats 10 with the spin model; with the
    /// no-spin model it gains ≤ 1 mm there and shortens the simulated rallies,
    /// where the model bounce is exact; README).
    pub post_bounce_samples: usize,
    /// A longer gap between samples restarts the fit, s. Default 0.1.
    pub max_gap: f64,
    /// Largest distance of a sample from the fit's extrapolation, m. Default 0.05.
    pub outlier_gate: f64,
    /// Consecutive outliers that restart the fit from them. Default 3.
    pub outlier_run: usize,
    /// Largest plausible ball speed, m/s; faster jumps are outliers. Default 40.
    pub max_speed: f64,
    /// Height of a sample above the fit's extrapolation, near the table, that
    /// marks a bounce, m. Default 0.004.
    pub bounce_residual: f64,
    /// Bounces are looked for only below this height above the table top, m. Default 0.15.
    pub bounce_zone: f64,
    /// Standard deviation of the prior on the fitted acceleration around the
    /// flight model's value, m/s². `None`: plain quadratic fit. Default 4.
    pub accel_prior_sigma: Option<f64>,
    /// After a bounce, a narrower second acceleration prior around the same
    /// mean (the flight of the spin carried through the bounce), m/s², mixed
    /// with `accel_prior_sigma`'s: each is taken with the probability that it
    /// explains the window (its Bayesian evidence at `noise_sigma`, even
    /// odds), so a post-bounce flight the carried spin explains is held to it
    /// and one it does not keeps the wide prior. Before the first bounce the
    /// single wide prior (see the module docs). `None`: the single prior
    /// throughout; ignored without `accel_prior_sigma`. Default `None`;
    /// [`EstimatorSettings::spin`] 0.5.
    pub accel_prior_narrow_sigma: Option<f64>,
    /// Assumed mocap noise (per axis, 1σ), m; scales the prior. Default 0.002.
    pub noise_sigma: f64,
    /// Slower balls are not in flight, m/s. Default 1.0.
    pub min_flight_speed: f64,
    /// Largest RMS fit residual of a ball in flight, m. Default 0.01.
    pub max_rms_residual: f64,
    /// Largest deviation of the fitted acceleration from the flight model's for
    /// a ball in flight, m/s² (spin can reach ≈10). Default 20.
    pub max_accel_error: f64,
    /// Ball model the acceleration prior follows (see the module docs).
    /// Default: no spin.
    pub model: BallModel,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            window: 31,
            window_span: None,
            min_samples: 6,
            hold_through_bounce: true,
            post_bounce_samples: 10,
            max_gap: 0.1,
            outlier_gate: 0.05,
            outlier_run: 3,
            max_speed: 40.0,
            bounce_residual: 0.004,
            bounce_zone: 0.15,
            accel_prior_sigma: Some(4.0),
            accel_prior_narrow_sigma: None,
            noise_sigma: 0.002,
            min_flight_speed: 1.0,
            max_rms_residual: 0.01,
            max_accel_error: 20.0,
            model: BallModel::NoSpin,
        }
    }
}

impl EstimatorSettings {
    /// HITTER's plain estimator for comparison: 31-sample quadratic fits with
    /// no prior and no estimate held through the bounce (the robustness
    /// checks stay on).
    pub fn hitter_baseline() -> Self {
        Self {
            accel_prior_sigma: None,
            hold_through_bounce: false,
            ..Self::default()
        }
    }

    /// The settings that go with a ball model: [`Self::default`] for the
    /// no-spin model, [`Self::spin`] for the spin model.
    pub fn for_model(model: BallModel) -> Self {
        match model {
            BallModel::NoSpin => Self::default(),
            BallModel::Spin => Self::spin(),
        }
    }

    /// The default settings with the spin model's prior, a window of the last
    /// 0.25 s (at most 120 samples, see `window_span`), and the earlier
    /// hand-over to the post-bounce fit (see `post_bounce_samples`).
    pub fn spin() -> Self {
        Self {
            model: BallModel::Spin,
            window: 120,
            window_span: Some(0.25),
            post_bounce_samples: 6,
            accel_prior_narrow_sigma: Some(0.5),
            ..Self::default()
        }
    }
}

/// Errors building an estimator.
#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("estimator setting `{name}` is invalid: {reason}")]
    Settings {
        name: &'static str,
        reason: &'static str,
    },
}

/// What happened to one pushed sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleEvent {
    /// Added to the fit.
    Accepted,
    /// NaN or infinite time or position: ignored.
    Invalid,
    /// Same timestamp as the previous sample: ignored.
    Duplicate,
    /// Earlier than the previous sample: ignored.
    OutOfOrder,
    /// Too far from the fit (ghost marker?): set aside.
    Outlier,
    /// A gap longer than `max_gap`: the fit restarted with this sample.
    GapReset,
    /// A run of outliers: the fit restarted from them.
    OutlierReset,
    /// A table bounce: the buffer was cleared and restarted with this sample.
    Bounce,
    /// The latest time had jumped ahead (a glitch): after a run of
    /// [`TIME_JUMP_RUN`] samples behind it, the fit restarted with this one.
    TimeJumpReset,
}

/// Samples in a row behind the latest time that make the estimator take the
/// latest time for a glitch and restart (see [`SampleEvent::TimeJumpReset`]).
pub const TIME_JUMP_RUN: u32 = 3;

/// Where an estimate comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateSource {
    /// The current window's fit, evaluated at its latest sample.
    Fit,
    /// The last estimate before a detected bounce, held until the post-bounce
    /// fit has enough samples.
    HeldBeforeBounce,
}

/// Quality figures reported with every estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimateQuality {
    /// Samples in the fit.
    pub samples: u32,
    /// Time covered by the fit, s.
    pub span: f64,
    /// RMS residual of the fit over all axes, m.
    pub rms_residual: f64,
    /// Distance of the fitted acceleration from the flight model's, m/s².
    pub accel_error: f64,
    /// True when the motion looks like free flight (speed, residual and
    /// acceleration all plausible).
    pub in_flight: bool,
    /// Where the estimate comes from.
    pub source: EstimateSource,
}

/// A ball state estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BallEstimate {
    /// Position and velocity at the time of validity `state.t`.
    pub state: BallState,
    /// Fitted acceleration, m/s².
    pub accel: Vector3<f64>,
    /// Estimated spin at `state.t`, rad/s (zero when `magnus_k` is 0).
    pub spin: Vector3<f64>,
    /// Standard deviation of each component of the spin perpendicular to the
    /// velocity, rad/s (the parallel one is not observed in flight).
    pub spin_sigma: f64,
    /// How much to trust it.
    pub quality: EstimateQuality,
}

impl BallEstimate {
    /// True when a predictor should use it: the ball is in flight.
    pub fn is_usable(&self) -> bool {
        self.quality.in_flight
    }
}

/// The result of one [`Estimator::push`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Update {
    /// What happened to the sample.
    pub event: SampleEvent,
    /// The current estimate, if any.
    pub estimate: Option<BallEstimate>,
}

/// Counts of what the estimator has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EstimatorStats {
    pub accepted: u64,
    pub invalid: u64,
    pub duplicate: u64,
    pub out_of_order: u64,
    pub outliers: u64,
    pub gap_resets: u64,
    pub outlier_resets: u64,
    pub bounces: u64,
    pub time_jump_resets: u64,
}

/// Fixed-capacity ring of samples, oldest first.
#[derive(Debug, Clone)]
struct Ring {
    items: Vec<Sample>,
    head: usize,
    len: usize,
}

impl Ring {
    fn with_capacity(n: usize) -> Self {
        Self {
            items: vec![
                Sample {
                    t: 0.0,
                    p: Vector3::zeros()
                };
                n
            ],
            head: 0,
            len: 0,
        }
    }
    fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }
    fn push(&mut self, s: Sample) {
        let cap = self.items.len();
        let idx = (self.head + self.len) % cap;
        self.items[idx] = s;
        if self.len < cap {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % cap;
        }
    }
    fn iter(&self) -> impl Iterator<Item = &Sample> + Clone + '_ {
        let cap = self.items.len();
        (0..self.len).map(move |i| &self.items[(self.head + i) % cap])
    }
    fn first(&self) -> Option<&Sample> {
        (self.len > 0).then(|| &self.items[self.head])
    }
    fn pop_front(&mut self) {
        if self.len > 0 {
            self.head = (self.head + 1) % self.items.len();
            self.len -= 1;
        }
    }
    fn last(&self) -> Option<&Sample> {
        (self.len > 0).then(|| &self.items[(self.head + self.len - 1) % self.items.len()])
    }
}

/// Most outliers remembered for a restart.
const PENDING_CAP: usize = 8;

/// The ball state estimator. Build once, then [`push`](Estimator::push) every sample.
#[derive(Debug, Clone)]
pub struct Estimator {
    settings: EstimatorSettings,
    params: BallParams,
    table: Table,
    ring: Ring,
    pending: [Sample; PENDING_CAP],
    pending_len: usize,
    last_time: Option<f64>,
    /// The run of samples older than `last_time` (latest time, count): a
    /// stream that stays behind means the time that jumped ahead was the glitch.
    behind: Option<(f64, u32)>,
    fit: Option<Fit>,
    held: Option<BallEstimate>,
    /// Spin carried through the last bounce (see the module docs), rad/s;
    /// `None` in the first flight phase.
    spin_prior: Option<Vector3<f64>>,
    stats: EstimatorStats,
}

impl Estimator {
    /// Builds an estimator; all buffers are allocated here.
    pub fn new(
        settings: EstimatorSettings,
        params: BallParams,
        table: Table,
    ) -> Result<Self, EstimatorError> {
        params.validate()?;
        table.validate()?;
        let bad = |name, reason| Err(EstimatorError::Settings { name, reason });
        let s = &settings;
        if s.window < 3 || s.window > 10_000 {
            return bad("window", "must be in [3, 10000]");
        }
        if s.min_samples < 3 || s.min_samples > s.window {
            return bad("min_samples", "must be in [3, window]");
        }
        if s.post_bounce_samples > s.window {
            return bad("post_bounce_samples", "must be <= window");
        }
        if s.outlier_run == 0 || s.outlier_run > PENDING_CAP {
            return bad("outlier_run", "must be in [1, 8]");
        }
        let positive = [
            ("max_gap", s.max_gap),
            ("outlier_gate", s.outlier_gate),
            ("max_speed", s.max_speed),
            ("bounce_residual", s.bounce_residual),
            ("bounce_zone", s.bounce_zone),
            ("noise_sigma", s.noise_sigma),
            ("max_rms_residual", s.max_rms_residual),
            ("max_accel_error", s.max_accel_error),
            ("accel_prior_sigma", s.accel_prior_sigma.unwrap_or(1.0)),
            ("window_span", s.window_span.unwrap_or(1.0)),
            (
                "accel_prior_narrow_sigma",
                s.accel_prior_narrow_sigma.unwrap_or(1.0),
            ),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(name, "must be finite and positive");
            }
        }
        if !(s.min_flight_speed.is_finite() && s.min_flight_speed >= 0.0) {
            return bad("min_flight_speed", "must be finite and >= 0");
        }
        Ok(Self {
            ring: Ring::with_capacity(settings.window),
            settings,
            params,
            table,
            pending: [Sample {
                t: 0.0,
                p: Vector3::zeros(),
            }; PENDING_CAP],
            pending_len: 0,
            last_time: None,
            behind: None,
            fit: None,
            held: None,
            spin_prior: None,
            stats: EstimatorStats::default(),
        })
    }

    /// An estimator with default settings and table.
    pub fn with_params(params: BallParams) -> Result<Self, EstimatorError> {
        Self::new(EstimatorSettings::default(), params, Table::default())
    }

    /// The settings.
    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// Counts of sample events so far.
    pub fn stats(&self) -> &EstimatorStats {
        &self.stats
    }

    /// Forgets every sample (the statistics are kept).
    pub fn reset(&mut self) {
        self.ring.clear();
        self.pending_len = 0;
        self.last_time = None;
        self.behind = None;
        self.fit = None;
        self.held = None;
        self.spin_prior = None;
    }

    /// Adds one mocap sample (time s, ball centre m) and returns what happened
    /// and the current estimate. Allocation-free.
    pub fn push(&mut self, t: f64, p: [f64; 3]) -> Update {
        let event = self.ingest(t, Vector3::from(p));
        match event {
            SampleEvent::Invalid => self.stats.invalid += 1,
            SampleEvent::Duplicate => self.stats.duplicate += 1,
            SampleEvent::OutOfOrder => self.stats.out_of_order += 1,
            SampleEvent::Outlier => self.stats.outliers += 1,
            SampleEvent::Accepted => self.stats.accepted += 1,
            SampleEvent::GapReset => self.stats.gap_resets += 1,
            SampleEvent::OutlierReset => self.stats.outlier_resets += 1,
            SampleEvent::Bounce => self.stats.bounces += 1,
            SampleEvent::TimeJumpReset => self.stats.time_jump_resets += 1,
        }
        Update {
            event,
            estimate: self.estimate(),
        }
    }

    /// The current estimate, if any: the window's fit once it has enough
    /// samples, or the held pre-bounce estimate while a post-bounce fit fills.
    pub fn estimate(&self) -> Option<BallEstimate> {
        let from_fit = self.fit.and_then(|fit| {
            let needed = if self.held.is_some() {
                self.settings
                    .post_bounce_samples
                    .max(self.settings.min_samples)
            } else {
                self.settings.min_samples
            };
            (fit.n >= needed).then(|| self.estimate_from(&fit))
        });
        from_fit.or(self.held)
    }

    fn estimate_from(&self, fit: &Fit) -> BallEstimate {
        let t = self.ring.last().map_or(fit.t_ref, |s| s.t);
        let v = fit.velocity(t);
        let accel = fit.accel();
        let accel_error = (accel - acceleration(&self.params, &v)).norm();
        let s = &self.settings;
        let p = fit.position(t);
        let in_flight = v.norm() >= s.min_flight_speed
            && fit.rms <= s.max_rms_residual
            && accel_error <= s.max_accel_error
            && !self.is_resting_or_rolling(&p, &v);
        let (spin, spin_sigma) = self.spin_from(fit, t);
        BallEstimate {
            state: BallState { t, p, v },
            accel,
            spin,
            spin_sigma,
            quality: EstimateQuality {
                samples: fit.n as u32,
                span: fit.span,
                rms_residual: fit.rms,
                accel_error,
                in_flight,
                source: EstimateSource::Fit,
            },
        }
    }

    /// The spin the fit's acceleration implies, at time `t`, and its 1σ (see
    /// the module docs).
    fn spin_from(&self, fit: &Fit, t: f64) -> (Vector3<f64>, f64) {
        let k_m = self.params.magnus_k;
        let v = fit.velocity(fit.t_ref);
        let speed2 = v.norm_squared();
        if k_m == 0.0 || speed2 < 1e-6 {
            return (Vector3::zeros(), 0.0);
        }
        let residual = fit.accel() - acceleration(&self.params, &v);
        let perpendicular = v.cross(&residual) / (k_m * speed2);
        let along = v / speed2.sqrt();
        let parallel = match self.spin_prior {
            Some(carried) => along * carried.dot(&along),
            None => along * (self.params.spin_parallel_gain * perpendicular.z),
        };
        let sigma_a = 2.0 * self.settings.noise_sigma * fit.c2_var.max(0.0).sqrt();
        let w_mid = perpendicular + parallel;
        (
            decayed_spin(&self.params, &w_mid, t - fit.t_ref),
            sigma_a / (k_m * speed2.sqrt()),
        )
    }

    /// A ball at table-top height with little vertical speed (rolling, held
    /// on the table) or at floor height is not in flight.
    fn is_resting_or_rolling(&self, p: &Vector3<f64>, v: &Vector3<f64>) -> bool {
        const HEIGHT_TOL: f64 = 0.015;
        const VZ_TOL: f64 = 0.5;
        let r = self.params.radius;
        let on_table =
            self.table.contains_xy(p.x, p.y) && (p.z - r).abs() < HEIGHT_TOL && v.z.abs() < VZ_TOL;
        let on_floor = p.z < self.table.floor_z() + r + 0.05;
        on_table || on_floor
    }

    fn ingest(&mut self, t: f64, p: Vector3<f64>) -> SampleEvent {
        if !(t.is_finite() && p.iter().all(|x| x.is_finite())) {
            return SampleEvent::Invalid;
        }
        let sample = Sample { t, p };
        if self.last_time.is_some_and(|last| t > last) {
            self.behind = None;
        }
        if let Some(last) = self.last_time {
            if t == last {
                return SampleEvent::Duplicate;
            }
            if t < last {
                return self.behind_the_clock(sample);
            }
            if t - last > self.settings.max_gap {
                self.reset();
                self.accept(sample);
                return SampleEvent::GapReset;
            }
        }
        if self.is_bounce(&sample) {
            self.start_after_bounce(sample);
            return SampleEvent::Bounce;
        }
        if self.is_outlier(&sample) {
            return self.set_aside(sample);
        }
        self.pending_len = 0;
        self.accept(sample);
        SampleEvent::Accepted
    }

    /// A sample older than the latest: a single one is a reordered sample and
    /// ignored; [`TIME_JUMP_RUN`] in a row, each later than the one before, are
    /// a stream whose latest time jumped ahead by a glitch, and the fit
    /// restarts from them instead of ignoring every sample until the stream's
    /// clock catches up with the glitch (one sample 1 s late blinded the
    /// estimator for the rest of a recording).
    fn behind_the_clock(&mut self, sample: Sample) -> SampleEvent {
        let run = match self.behind {
            Some((prev, n)) if sample.t > prev => n + 1,
            _ => 1,
        };
        if run < TIME_JUMP_RUN {
            self.behind = Some((sample.t, run));
            return SampleEvent::OutOfOrder;
        }
        self.reset();
        self.accept(sample);
        SampleEvent::TimeJumpReset
    }

    /// A sample well above the fit's extrapolation while the extrapolated ball
    /// has reached the table top (over the table) is the first after a bounce.
    fn is_bounce(&self, s: &Sample) -> bool {
        let Some(fit) = self.fit.filter(|f| f.n >= 3) else {
            return false;
        };
        let r = self.params.radius;
        let margin = 0.05;
        let over_table = s.p.x.abs() <= 0.5 * self.table.length + margin
            && s.p.y.abs() <= 0.5 * self.table.width + margin;
        let predicted = fit.position(s.t);
        let last_t = self.ring.last().map_or(s.t, |l| l.t);
        over_table
            && fit.velocity(last_t).z < 0.0
            && s.p.z - r < self.settings.bounce_zone
            && predicted.z < r + self.settings.bounce_residual
            && s.p.z - predicted.z > self.settings.bounce_residual
            && (s.p - predicted).norm() < self.settings.outlier_gate * 4.0
    }

    fn is_outlier(&self, s: &Sample) -> bool {
        match (self.fit.filter(|f| f.n >= 3), self.ring.last()) {
            (Some(fit), _) => (s.p - fit.position(s.t)).norm() > self.settings.outlier_gate,
            (None, Some(last)) => (s.p - last.p).norm() > self.settings.max_speed * (s.t - last.t),
            (None, None) => false,
        }
    }

    fn set_aside(&mut self, s: Sample) -> SampleEvent {
        self.last_time = Some(s.t);
        self.pending[self.pending_len] = s;
        self.pending_len += 1;
        if self.pending_len < self.settings.outlier_run {
            return SampleEvent::Outlier;
        }
        // The ball changed course (hit, caught, re-acquired): restart from the run.
        let run = self.pending;
        let n = self.pending_len;
        self.reset();
        for s in &run[..n] {
            self.accept(*s);
        }
        SampleEvent::OutlierReset
    }

    fn start_after_bounce(&mut self, s: Sample) {
        // Samples after the fitted contact time were already post-bounce (the
        // bounce showed too little in them to be seen): move them to the new fit.
        let mut carried = [s; PENDING_CAP];
        let mut n_carried = 0;
        if let Some(t_c) = self
            .fit
            .and_then(|f| f.descending_time_at(self.params.radius, s.t))
        {
            while n_carried + 1 < PENDING_CAP
                && self.ring.len > 3
                && self.ring.last().is_some_and(|l| l.t > t_c)
            {
                carried[n_carried] = *self.ring.last().expect("checked");
                self.ring.len -= 1;
                n_carried += 1;
            }
            if n_carried > 0 {
                self.fit = self.refit();
            }
        }
        // Hold the last pre-bounce estimate (if it was a good one) for the predictor.
        let before = self
            .fit
            .filter(|_| self.settings.hold_through_bounce)
            .map(|f| self.estimate_from(&f))
            .filter(|e| e.quality.in_flight);
        self.spin_prior = Some(self.spin_after_bounce(s.t));
        self.held = before
            .or(self.held.filter(|_| self.settings.hold_through_bounce))
            .map(|mut e| {
                e.quality.source = EstimateSource::HeldBeforeBounce;
                e
            });
        self.ring.clear();
        self.pending_len = 0;
        self.fit = None;
        for c in carried[..n_carried].iter().rev() {
            self.accept(*c);
        }
        self.accept(s);
    }

    /// The spin just after a bounce detected at the sample time `t_sample`:
    /// the pre-bounce fit's spin carried to the contact and through the
    /// bounce model (zero when there is no good pre-bounce fit).
    fn spin_after_bounce(&self, t_sample: f64) -> Vector3<f64> {
        let Some(fit) = self.fit else {
            return Vector3::zeros();
        };
        let before = self.estimate_from(&fit);
        if !before.quality.in_flight || self.params.magnus_k == 0.0 {
            return Vector3::zeros();
        }
        let t_c = fit
            .descending_time_at(self.params.radius, t_sample)
            .unwrap_or(before.state.t)
            .max(before.state.t);
        let w_c = decayed_spin(&self.params, &before.spin, t_c - before.state.t);
        spin_bounce_velocity(&self.params, &fit.velocity(t_c), &w_c).1
    }

    fn accept(&mut self, s: Sample) {
        self.last_time = Some(s.t);
        self.ring.push(s);
        if let Some(span) = self.settings.window_span {
            // Keep three samples whatever the span: a fit needs them.
            while self.ring.len > 3 && self.ring.first().is_some_and(|f| s.t - f.t > span) {
                self.ring.pop_front();
            }
        }
        self.fit = self.refit();
        let enough = self.fit.is_some_and(|f| {
            f.n >= self
                .settings
                .post_bounce_samples
                .max(self.settings.min_samples)
        });
        if enough {
            self.held = None;
        }
    }

    fn refit(&self) -> Option<Fit> {
        let n = self.ring.len;
        if n < 3 {
            return None;
        }
        let t_ref = self.ring.iter().map(|s| s.t).sum::<f64>() / n as f64;
        let Some(sigma_a) = self.settings.accel_prior_sigma else {
            return Fit::new(self.ring.iter(), t_ref, None);
        };
        // Prior c2 ~ N(a_model / 2, (sigma_a / 2)^2) weighed against the noise.
        let v_guess = self.fit.map_or_else(Vector3::zeros, |f| f.velocity(t_ref));
        let mut a_model = acceleration(&self.params, &v_guess);
        if let (BallModel::Spin, Some(w)) = (self.settings.model, self.spin_prior) {
            a_model += magnus_acceleration(&self.params, &w, &v_guess);
        }
        let noise = self.settings.noise_sigma;
        let weight = |sigma: f64| (2.0 * noise / sigma).powi(2);
        // After a bounce the prior's mean is a prediction (the flight of the
        // spin carried through the bounce), which the narrow component trusts;
        // before it the mean (no spin) predicts nothing, and a narrow component
        // would only shrink real spin.
        match self.spin_prior.and(self.settings.accel_prior_narrow_sigma) {
            None => {
                let prior = Prior {
                    weight: weight(sigma_a),
                    mean: a_model * 0.5,
                };
                Fit::new(self.ring.iter(), t_ref, Some(prior))
            }
            Some(narrow) => {
                let mixture = PriorMixture {
                    mean: a_model * 0.5,
                    narrow_weight: weight(narrow),
                    wide_weight: weight(sigma_a),
                    noise_var: noise * noise,
                };
                Fit::with_prior_mixture(self.ring.iter(), t_ref, &mixture).map(|(fit, _)| fit)
            }
        }
    }
}
