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
//! After a bounce the estimator keeps reporting the last pre-bounce estimate
//! (its time of validity stays before the bounce, and its source says so) so
//! that a predictor can carry it through the bounce with the bounce model, for
//! as long as the post-bounce samples agree with that. At the bounce the held
//! state is flown to the table contact (ball centre at the radius, descending;
//! with the held spin in the spin model) and through the model's bounce. On
//! every later sample the post-bounce samples `p_i` are compared with that
//! carried flight, the quadratic `p̂ = p_c + v_c τ + ½ a(v_c) τ²` from the
//! contact: `χ² = Σ |p_i − p̂(t_i)|² / σ²`, less the part of it a change of the
//! held state within its uncertainty (the pre-bounce fit's covariance of
//! position and velocity) explains. The fresh fit replaces the held estimate,
//! for good until the next bounce, once it has `min_samples` and either its own
//! `χ²` is lower than the carried flight's by more than
//! `carried_rejection_chi2` (a likelihood-ratio test rejects the carried
//! flight) or it has `post_bounce_samples`. `σ` is the pre-bounce window's
//! measured noise, within [¼, 1] × `noise_sigma`. So a bounce the model
//! predicts (in simulation) keeps the held estimate up to
//! `post_bounce_samples`, and a real one it gets wrong hands over at
//! `min_samples` or soon after.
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
    acceleration, bounce_velocity, decayed_spin, magnus_acceleration, spin_bounce_velocity,
    BallModel, BallState, Integrator,
};
use crate::fit::{Prior, PriorMixture, QuadraticFit as Fit};
use crate::params::{BallParams, ParamsError, Table};
use crate::trajectory::Sample;
use nalgebra::{Matrix2x3, Matrix3, Matrix6, Vector3, Vector6};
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
    /// 0.2 s in [`EstimatorSettings::spin`]: the spin estimate is the
    /// curvature of the window, whose noise at a given rate falls as the
    /// span to the power 2.5; 31 samples at 360 Hz span 86 ms and leave
    /// ±150 rad/s on a slow ball, which the spin planner turned into strike
    /// plans jumping by up to a metre (`hitter sim --topspin`, README).
    /// 0.25 s steadied the spin further but biases the state at the end of
    /// the window; once the prediction shrinks a noisy spin
    /// ([`BallParams::spin_shrinkage`]), 0.2 s predicts the held-out folds
    /// of every recording as well or better (5-fold cross-validation, fitted
    /// parameters: MPI-IS 0.1 s 0.50 → 0.33 cm, SpinDOE 0.3 s 6.92 → 6.53
    /// cm; docs/figures.md).
    pub window_span: Option<f64>,
    /// Samples needed before a fresh fit is reported. Default 6.
    pub min_samples: usize,
    /// Report the last pre-bounce estimate after a bounce until the
    /// post-bounce fit replaces it (see the module docs). Default true.
    pub hold_through_bounce: bool,
    /// Samples after which a post-bounce fit replaces the held pre-bounce
    /// estimate whatever the evidence (at least `min_samples`; earlier, from
    /// `min_samples` on, when the samples reject the held estimate's flight,
    /// see `carried_rejection_chi2` and the module docs). Default 10: with a
    /// fixed 6, simulated rallies, where the model bounce is exact, got
    /// shorter (README), and with the evidence rule the recordings do as well
    /// as with 6. 6 in [`EstimatorSettings::spin`], whose friction bounce is
    /// the less certain prediction: on every recording 6 beats 10 with the
    /// spin model, and with the evidence rule 8 and 10 still lose 0.3–0.8 mm
    /// at 0.2 s on SpinDOE (its post-bounce fit already leans on the carried
    /// spin through `accel_prior_narrow_sigma`).
    pub post_bounce_samples: usize,
    /// The likelihood-ratio statistic above which the post-bounce samples
    /// reject the held estimate's flight carried through the bounce, and the
    /// fresh fit replaces it from `min_samples` on, before
    /// `post_bounce_samples` (see the module docs and
    /// [`CARRIED_REJECTION_CHI2`] for the choice). `None`: the fixed count
    /// `post_bounce_samples`. Default 20 ([`CARRIED_REJECTION_CHI2`]); unused
    /// by [`EstimatorSettings::spin`], whose `post_bounce_samples` is
    /// `min_samples`, and by [`EstimatorSettings::hitter_baseline`], which
    /// holds nothing.
    pub carried_rejection_chi2: Option<f64>,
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
    /// [`EstimatorSettings::spin`] 0.75 (with the 0.2 s window; 0.5 held
    /// MPI-IS's launcher balls to a carried spin that timed their flight
    /// 1 ms worse at 0.3 s).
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
            carried_rejection_chi2: Some(CARRIED_REJECTION_CHI2),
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
    /// HITTER's plain estimator for comparison: 31-sample quadratic least
    /// squares with no prior, restarted at each bounce and reported once 8
    /// samples are in, no estimate held through the bounce (the robustness
    /// checks stay on: recordings have ghost markers and gaps).
    pub fn hitter_baseline() -> Self {
        Self {
            accel_prior_sigma: None,
            hold_through_bounce: false,
            min_samples: 8,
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
    /// 0.2 s (at most 120 samples, see `window_span`), and the earlier
    /// hand-over to the post-bounce fit (see `post_bounce_samples`).
    pub fn spin() -> Self {
        Self {
            model: BallModel::Spin,
            window: 120,
            window_span: Some(0.2),
            post_bounce_samples: 6,
            accel_prior_narrow_sigma: Some(0.75),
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
    /// fit replaces it (see the module docs for when).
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
    /// Standard deviation of each component of the fitted acceleration at
    /// `noise_sigma`, m/s² (from the fit's covariance, the prior included).
    pub accel_sigma: f64,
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

/// Steps of the flight of the held estimate to the table contact, and their
/// length, s: at most 0.5 s of flight.
const CARRY_STEPS: usize = 250;
const CARRY_DT: f64 = 0.002;
/// Halvings of the step that crosses the table (2 ms / 2³⁰, well below 1 ns).
const CARRY_BISECTIONS: usize = 30;
/// Changes of the held position (m) and velocity (m/s) whose carried flights
/// give the carried flight's derivatives by the held state (it is smooth in it).
const CARRY_DP: f64 = 1e-4;
const CARRY_DV: f64 = 1e-3;

/// Default of [`EstimatorSettings::carried_rejection_chi2`].
///
/// If the model bounce is right, the statistic is about χ² with 6 degrees
/// of freedom (the held position and velocity; the fresh fit's acceleration
/// is tied to the model's by its prior): its median at 6 samples on synthetic
/// shots with the model's bounce (2 mm noise) was 5.4, χ²₆'s is 5.3. 20 is
/// χ²₆'s 99.7 % quantile, so the up to 4 tests of a bounce (samples 6 to 9 of
/// the default settings) hand over early on about 1 % of the bounces the
/// model predicts:
/// measured, none of 200 synthetic shots at 1 mm noise (the simulator's), 2
/// at 2 mm (`noise_sigma`); a horizontal restitution 0.1 off hands over at 6
/// samples on 99 % of them at 1 mm (at 2 mm, 37–39 % at 6 and 83 % by 8). On
/// the four recordings the hand-over then does as well as a fixed 6 to
/// 0.1 mm at every horizon; 16.8 (χ²₆'s 99 %) does too but hands over early
/// on 3.5 % of the synthetic shots; 25 costs TT3D 0.2 mm at 0.1 s.
///
/// Without the held state's uncertainty in the test (the plain χ² of the
/// samples about the carried flight) 42 % of those synthetic shots at 2 mm
/// hand over early: the held state's own error (≈1 mm, 0.05 m/s at 2 mm
/// noise) is the size of the noise.
pub const CARRIED_REJECTION_CHI2: f64 = 20.0;

/// A flight through the table contact: the contact (time, ball centre) and
/// the velocity and flight acceleration just before and after it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Contact {
    t: f64,
    p: Vector3<f64>,
    v_in: Vector3<f64>,
    a_in: Vector3<f64>,
    v_out: Vector3<f64>,
    a_out: Vector3<f64>,
}

impl Contact {
    /// The ball centre at `t`: the quadratic from the contact (before it,
    /// the incoming one).
    fn position(&self, t: f64) -> Vector3<f64> {
        let tau = t - self.t;
        let (v, a) = if tau >= 0.0 {
            (self.v_out, self.a_out)
        } else {
            (self.v_in, self.a_in)
        };
        self.p + v * tau + a * (0.5 * tau * tau)
    }

    fn is_finite(&self) -> bool {
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        self.t.is_finite()
            && finite(&self.p)
            && finite(&self.v_in)
            && finite(&self.a_in)
            && finite(&self.v_out)
            && finite(&self.a_out)
    }
}

/// The held estimate carried through the bounce (see the module docs): its
/// flight, the flights of the held state with each of its six components
/// (position, velocity) moved by [`CARRY_DP`] or [`CARRY_DV`], the precision
/// of that state (the inverse of its covariance per unit noise variance, from
/// the pre-bounce fit) and the noise `σ` the flight is tested at.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Carried {
    flight: Contact,
    moved: [Contact; 6],
    precision: Matrix6<f64>,
    sigma: f64,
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
    /// The held estimate carried through the bounce (see the module docs).
    carried: Option<Carried>,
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
        if s.carried_rejection_chi2
            .is_some_and(|c| !(c.is_finite() && c >= 0.0))
        {
            return bad("carried_rejection_chi2", "must be finite and >= 0");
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
            carried: None,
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

    /// Follows other ball parameters from the next sample on (on-line
    /// calibration); the samples and the held estimate are kept.
    /// Allocation-free.
    pub fn set_params(&mut self, params: BallParams) -> Result<(), ParamsError> {
        params.validate()?;
        self.params = params;
        Ok(())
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
        self.carried = None;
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
    /// samples, or the held pre-bounce estimate until the post-bounce fit
    /// replaces it (see the module docs).
    pub fn estimate(&self) -> Option<BallEstimate> {
        if self.held.is_some() {
            return self.held;
        }
        self.fit
            .filter(|fit| fit.n >= self.settings.min_samples)
            .map(|fit| self.estimate_from(&fit))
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
            accel_sigma: self.accel_sigma(fit),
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
        let sigma_a = self.accel_sigma(fit);
        let w_mid = perpendicular + parallel;
        (
            decayed_spin(&self.params, &w_mid, t - fit.t_ref),
            sigma_a / (k_m * speed2.sqrt()),
        )
    }

    /// 1σ of each component of the fit's acceleration (`2 c2`) at the noise level.
    fn accel_sigma(&self, fit: &Fit) -> f64 {
        2.0 * self.settings.noise_sigma * fit.c2_var.max(0.0).sqrt()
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
        // A new held estimate is carried through this bounce (while the pre-
        // bounce window is still in the ring); one held from an earlier
        // bounce keeps the flight carried through that one.
        let tested = self.settings.carried_rejection_chi2.is_some()
            && self.settings.post_bounce_samples > self.settings.min_samples;
        self.carried = match before {
            Some(held) if tested => self
                .fit
                .and_then(|fit| self.carry_through_bounce(&held, &fit)),
            Some(_) => None,
            None => self.carried.filter(|_| self.held.is_some()),
        };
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
        if self.held.is_some() && self.fit.is_some_and(|f| self.hands_over(&f)) {
            self.held = None;
            self.carried = None;
        }
    }

    /// Whether the post-bounce fit `fit` replaces the held estimate (see the
    /// module docs): it has `min_samples` and either `post_bounce_samples` or
    /// evidence against the carried flight.
    fn hands_over(&self, fit: &Fit) -> bool {
        let s = &self.settings;
        if fit.n < s.min_samples {
            return false;
        }
        if fit.n >= s.post_bounce_samples.max(s.min_samples) {
            return true;
        }
        match (s.carried_rejection_chi2, &self.carried) {
            (Some(threshold), Some(carried)) => {
                self.carried_likelihood_ratio(carried, fit) > threshold
            }
            _ => false,
        }
    }

    /// `χ²` of the window's samples about the carried flight (marginalised
    /// over the held state's uncertainty) minus that about the fit, both at
    /// the carried flight's `σ`: twice the log-likelihood ratio of the fit
    /// over the carried flight.
    fn carried_likelihood_ratio(&self, carried: &Carried, fit: &Fit) -> f64 {
        let steps = [CARRY_DP, CARRY_DP, CARRY_DP, CARRY_DV, CARRY_DV, CARRY_DV];
        let mut about_carried = 0.0;
        let mut along = Vector6::zeros();
        let mut normal = carried.precision;
        for s in self.ring.iter() {
            let p = carried.flight.position(s.t);
            let r = s.p - p;
            let cols: [Vector3<f64>; 6] =
                std::array::from_fn(|k| (carried.moved[k].position(s.t) - p) / steps[k]);
            about_carried += r.norm_squared();
            for k in 0..6 {
                along[k] += cols[k].dot(&r);
                for l in 0..6 {
                    normal[(k, l)] += cols[k].dot(&cols[l]);
                }
            }
        }
        // Less the part of the residual that a change of the held state
        // explains, weighed by its uncertainty: the residual's covariance is
        // σ² (I + J C Jᵀ) for the held state's covariance σ² C, whose inverse
        // form (Woodbury) needs only the 6×6 `C⁻¹ + JᵀJ`.
        if let Some(chol) = normal.cholesky() {
            about_carried -= along.dot(&chol.solve(&along));
        }
        let about_fit = 3.0 * fit.n as f64 * fit.rms * fit.rms;
        (about_carried - about_fit) / (carried.sigma * carried.sigma)
    }

    /// The held estimate carried through the bounce (see [`Carried`]); `None`
    /// when it does not reach the table within [`CARRY_STEPS`] steps. `fit`
    /// is the fit the held estimate comes from.
    fn carry_through_bounce(&self, held: &BallEstimate, fit: &Fit) -> Option<Carried> {
        let flight = self.contact_of(&held.state, &held.spin)?;
        let mut moved = [flight; 6];
        for (k, m) in moved.iter_mut().enumerate() {
            let mut state = held.state;
            if k < 3 {
                state.p[k] += CARRY_DP;
            } else {
                state.v[k - 3] += CARRY_DV;
            }
            *m = self.contact_of(&state, &held.spin)?;
        }
        Some(Carried {
            flight,
            moved,
            precision: self.state_precision(fit, held.state.t)?,
            sigma: self.noise_estimate(fit),
        })
    }

    /// The noise `σ` the carried flight is tested at: the RMS residual of a
    /// plain quadratic fit of the pre-bounce window `fit` was fitted to (no
    /// prior, whose pull on a spinning ball's acceleration would read as
    /// noise), scaled for its 9 fitted coefficients, within
    /// [¼ `noise_sigma`, `noise_sigma`].
    ///
    /// Measured because `noise_sigma` (2 mm) is twice the simulator's noise
    /// and 3–14 times that of the MPI and Vicon recordings, where it would
    /// let wrong bounces hold (with `noise_sigma` alone TT3D loses 0.5 mm at
    /// 0.1 s against a fixed 6, and so it does with the measured noise
    /// floored at `noise_sigma`); at most `noise_sigma` because a noisier
    /// window (SpinDOE's reach 8 mm) is as often a flight the model does
    /// not describe, and its weaker test held wrong bounces (uncapped,
    /// SpinDOE loses 0.7 mm at 0.2 s); at least a quarter of it so that a
    /// smoothed stream does not make the test a hair trigger.
    fn noise_estimate(&self, fit: &Fit) -> f64 {
        let noise = self.settings.noise_sigma;
        let n = 3.0 * self.ring.len as f64;
        let rms = Fit::new(self.ring.iter(), fit.t_ref, None)
            .filter(|_| n > 9.0)
            .map_or(noise, |plain| plain.rms * (n / (n - 9.0)).sqrt());
        rms.clamp(0.25 * noise, noise)
    }

    /// The precision of the position and velocity of the window's fit `fit` at
    /// `t` (the inverse of their covariance per unit noise variance), ordered
    /// `(p, v)`; each axis has the same.
    fn state_precision(&self, fit: &Fit, t: f64) -> Option<Matrix6<f64>> {
        let mut sums = [0.0f64; 5];
        for s in self.ring.iter() {
            let tau = s.t - fit.t_ref;
            let mut pw = 1.0;
            for sk in sums.iter_mut() {
                *sk += pw;
                pw *= tau;
            }
        }
        let [s0, s1, s2, s3, s4] = sums;
        let mut normal = Matrix3::new(s0, s1, s2, s1, s2, s3, s2, s3, s4);
        if let Some(sigma_a) = self.settings.accel_prior_sigma {
            normal[(2, 2)] += (2.0 * self.settings.noise_sigma / sigma_a).powi(2);
        }
        let tau = t - fit.t_ref;
        let at = Matrix2x3::new(1.0, tau, tau * tau, 0.0, 1.0, 2.0 * tau);
        let cov = at * normal.try_inverse()? * at.transpose();
        let pv = cov.try_inverse()?;
        let mut precision = Matrix6::zeros();
        for axis in 0..3 {
            for (i, j) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                precision[(axis + 3 * i, axis + 3 * j)] = pv[(i, j)];
            }
        }
        precision.iter().all(|x| x.is_finite()).then_some(precision)
    }

    /// `state` (with spin `spin`, used by the spin model) flown to the table
    /// contact, ball centre at the radius descending, and through the bounce
    /// model; `None` when it does not reach the table within [`CARRY_STEPS`]
    /// steps.
    fn contact_of(&self, state: &BallState, spin: &Vector3<f64>) -> Option<Contact> {
        let params = &self.params;
        let with_spin = self.settings.model == BallModel::Spin;
        let r = params.radius;
        let step = |s: &BallState, w: &Vector3<f64>, dt: f64| {
            if with_spin {
                Integrator::Rk4.step_spin(params, s, w, dt)
            } else {
                (Integrator::Rk4.step(params, s, dt), *w)
            }
        };
        let accel = |v: &Vector3<f64>, w: &Vector3<f64>| {
            let a = acceleration(params, v);
            if with_spin {
                a + magnus_acceleration(params, w, v)
            } else {
                a
            }
        };
        let mut s = *state;
        let mut w = if with_spin { *spin } else { Vector3::zeros() };
        let mut contact = (s.p.z <= r && s.v.z < 0.0).then_some((s, w));
        for _ in 0..CARRY_STEPS {
            if contact.is_some() {
                break;
            }
            let (next, w_next) = step(&s, &w, CARRY_DT);
            if !next.is_finite() {
                return None;
            }
            if next.p.z <= r {
                // Bisect the step for the contact (the ball falls there, its
                // height decreases along the step).
                let (mut lo, mut hi) = (0.0, CARRY_DT);
                for _ in 0..CARRY_BISECTIONS {
                    let mid = 0.5 * (lo + hi);
                    if step(&s, &w, mid).0.p.z > r {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                contact = Some(step(&s, &w, hi));
            }
            s = next;
            w = w_next;
        }
        let (c, w_c) = contact?;
        let (v_out, w_out) = if with_spin {
            spin_bounce_velocity(params, &c.v, &w_c)
        } else {
            (bounce_velocity(params, &c.v), w_c)
        };
        let contact = Contact {
            t: c.t,
            p: c.p,
            v_in: c.v,
            a_in: accel(&c.v, &w_c),
            v_out,
            a_out: accel(&v_out, &w_out),
        };
        contact.is_finite().then_some(contact)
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
