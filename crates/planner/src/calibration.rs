//! On-line calibration: the planner learns the world it plays in from the
//! frames it already sees.
//!
//! A lab's ball, table and racket differ from any fitted default (drag by
//! ±15 %, the bounce by ±5 %, the racket rubber's restitution over 0.78–0.90)
//! and the robot's arm does not deliver exactly the racket speed it is
//! commanded. Three estimates, each a Kalman filter on a constant with a
//! Gaussian prior at the configured value, bounded, with its uncertainty:
//!
//! - **drag** `k`, from the estimator's fitted acceleration over windows that
//!   do not overlap: the part along `-v̂` after gravity is `k |v|²`;
//! - **table restitution** `Cv` (and `Ch` with the no-spin model, where it is
//!   the model's horizontal bounce factor), from every bounce seen: the
//!   pre-bounce estimate flown to the contact against the post-bounce fit
//!   taken back to it;
//! - **racket**: from every return seen, the change of the ball's velocity
//!   along the racket normal `Δ = (v_out − v_in)·n` against the commanded
//!   closing speed `s = (v_racket − v_in)·n`. The impact law with a racket
//!   that moves `b` faster along its normal than commanded is
//!   `Δ = (1 + C_r)(s + b)`: linear in `(1 + C_r, (1 + C_r) b)`, so a
//!   two-state filter gives the effective restitution `C_r` and the velocity
//!   bias `b` together. Returns at one closing speed pin down their sum
//!   (what the planner needs at that speed); a spread of speeds separates
//!   them.
//!
//! Both the estimator's acceleration prior and the flights used to take the
//! observations back to the contact follow the *current* estimate, so a bias
//! toward the prior shrinks at every update: the fixed point is the world's
//! value (tested on seeded mismatched worlds, `tests/calibration.rs`).
//!
//! With `enabled = false` every estimate is still taken and reported (so a
//! log shows what calibration would have learned) but the planner keeps its
//! configuration. Deterministic: the estimates depend only on the frames and
//! the planner's own commands, so `hitter replay` reproduces them.

use ball_model::{BallEstimate, BallModel, BallParams, BallState, EstimateSource, Predictor};
use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Settings of the on-line calibration (`[calibration]` in the planner's
/// TOML). Every field has a documented default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSettings {
    /// Apply the estimates to the planner (and the estimator's prior).
    /// `false` still estimates and reports them. Default true.
    pub enabled: bool,
    /// Prior standard deviation of the drag coefficient, as a fraction of
    /// the configured `drag_k`. Default 0.25.
    pub drag_prior: f64,
    /// The estimate stays within this factor range of the configured
    /// `drag_k`. Default [0.5, 1.6].
    pub drag_bounds: [f64; 2],
    /// Fitted windows used for drag need at least this speed, m/s (the drag
    /// acceleration falls with the square of the speed). Default 3.
    pub drag_min_speed: f64,
    /// Prior standard deviation of `restitution_h` and `restitution_v`. Default 0.05.
    pub table_prior: f64,
    /// Standard deviation of one bounce's observed ratio. Default 0.03.
    pub bounce_noise: f64,
    /// Bounds of the table's restitution estimates. Default [0.5, 1.0].
    pub table_bounds: [f64; 2],
    /// Prior standard deviation of the racket's restitution. Default 0.08.
    pub racket_prior: f64,
    /// Bounds of the racket's restitution estimate. Default [0.5, 1.0].
    pub racket_bounds: [f64; 2],
    /// Prior standard deviation of the racket's velocity bias along its
    /// normal, m/s: returns at similar closing speeds hardly tell it from
    /// the restitution, so the prior keeps it small unless a spread of
    /// speeds shows otherwise. Default 0.15.
    pub bias_prior: f64,
    /// The velocity bias estimate stays within ± this, m/s. Default 1.0.
    pub bias_bound: f64,
    /// Standard deviation of one return's observed normal velocity change,
    /// m/s: the arm's racket velocity error at the impact dominates it (a
    /// median 0.2–0.8 m/s in the simulator, `racket_vel_error`). Default 0.5.
    pub return_noise: f64,
    /// Post-impact and post-bounce fits are used once they have this many
    /// samples. Default 10.
    pub min_samples: u32,
    /// ... and cover at least this long, s. Default 0.025.
    pub min_span: f64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            drag_prior: 0.25,
            drag_bounds: [0.5, 1.6],
            drag_min_speed: 3.0,
            table_prior: 0.05,
            bounce_noise: 0.03,
            table_bounds: [0.5, 1.0],
            racket_prior: 0.08,
            racket_bounds: [0.5, 1.0],
            bias_prior: 0.15,
            bias_bound: 1.0,
            return_noise: 0.5,
            min_samples: 10,
            min_span: 0.025,
        }
    }
}

impl CalibrationSettings {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let positive = [
            ("drag_prior", self.drag_prior),
            ("drag_min_speed", self.drag_min_speed),
            ("table_prior", self.table_prior),
            ("bounce_noise", self.bounce_noise),
            ("racket_prior", self.racket_prior),
            ("bias_prior", self.bias_prior),
            ("bias_bound", self.bias_bound),
            ("return_noise", self.return_noise),
            ("min_span", self.min_span),
        ];
        if let Some((name, _)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err((name, "must be finite and positive"));
        }
        let ordered = |[lo, hi]: [f64; 2], lowest: f64, highest: f64| {
            lo.is_finite() && hi.is_finite() && lowest <= lo && lo < hi && hi <= highest
        };
        if !ordered(self.drag_bounds, 0.0, 10.0) || self.drag_bounds[0] <= 0.0 {
            return Err(("drag_bounds", "must satisfy 0 < low < high <= 10"));
        }
        if !ordered(self.table_bounds, 0.0, 1.0) {
            return Err(("table_bounds", "must satisfy 0 <= low < high <= 1"));
        }
        if !ordered(self.racket_bounds, 0.0, 1.0) {
            return Err(("racket_bounds", "must satisfy 0 <= low < high <= 1"));
        }
        if self.min_samples < 3 {
            return Err(("min_samples", "must be at least 3"));
        }
        Ok(())
    }
}

/// A constant estimated from scalar observations: Gaussian prior, Kalman
/// update, the mean clamped to `bounds`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scalar {
    pub mean: f64,
    pub sigma: f64,
    /// Observations taken.
    pub n: u32,
    /// Observations rejected as outliers (see [`GATE`]).
    pub rejected: u32,
}

/// Observations farther from the estimate than this many standard
/// deviations of their prediction (the estimate's and the observation's
/// noise together) are outliers: a return the arm did not execute as
/// commanded, a bounce seen through a ghost marker. 3: a Gaussian
/// observation is rejected 0.3 % of the time.
pub const GATE: f64 = 3.0;

impl Scalar {
    fn prior(mean: f64, sigma: f64) -> Self {
        Self {
            mean,
            sigma,
            n: 0,
            rejected: 0,
        }
    }

    /// One observation `z` of the constant with standard deviation `noise`;
    /// one farther than [`GATE`] standard deviations of its prediction is
    /// rejected (counted, not used).
    fn observe(&mut self, z: f64, noise: f64, bounds: [f64; 2]) {
        if !(z.is_finite() && noise.is_finite() && noise > 0.0) {
            return;
        }
        let (p, r) = (self.sigma * self.sigma, noise * noise);
        if (z - self.mean).powi(2) > GATE * GATE * (p + r) {
            self.rejected += 1;
            return;
        }
        let gain = p / (p + r);
        self.mean = (self.mean + gain * (z - self.mean)).clamp(bounds[0], bounds[1]);
        self.sigma = (p * (1.0 - gain)).sqrt();
        self.n += 1;
    }
}

/// The racket's effective restitution and velocity bias, estimated together
/// (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RacketFilter {
    /// `[1 + C_r, (1 + C_r) b]`.
    x: Vector2<f64>,
    p: Matrix2<f64>,
    n: u32,
    rejected: u32,
}

impl RacketFilter {
    fn prior(c_r: f64, s: &CalibrationSettings) -> Self {
        let a = 1.0 + c_r;
        Self {
            x: Vector2::new(a, 0.0),
            p: Matrix2::new(s.racket_prior.powi(2), 0.0, 0.0, (a * s.bias_prior).powi(2)),
            n: 0,
            rejected: 0,
        }
    }

    /// One return: normal velocity change `delta` at closing speed `closing`.
    fn observe(&mut self, closing: f64, delta: f64, s: &CalibrationSettings) {
        if !(closing.is_finite() && delta.is_finite()) {
            return;
        }
        let h = Vector2::new(closing, 1.0);
        let innovation = delta - h.dot(&self.x);
        let var = (h.transpose() * self.p * h)[0] + s.return_noise.powi(2);
        if innovation * innovation > GATE * GATE * var {
            self.rejected += 1;
            return;
        }
        let gain = self.p * h / var;
        self.x += gain * innovation;
        self.p -= gain * h.transpose() * self.p;
        self.p = 0.5 * (self.p + self.p.transpose());
        // Bounds on C_r and b, applied to the state.
        let a = self.x[0].clamp(1.0 + s.racket_bounds[0], 1.0 + s.racket_bounds[1]);
        let b = (self.x[1] / self.x[0]).clamp(-s.bias_bound, s.bias_bound);
        self.x = Vector2::new(a, a * b);
        self.n += 1;
    }

    fn restitution(&self) -> Scalar {
        Scalar {
            mean: self.x[0] - 1.0,
            sigma: self.p[(0, 0)].max(0.0).sqrt(),
            n: self.n,
            rejected: self.rejected,
        }
    }

    /// `b = β / α` and its standard deviation by the delta method.
    fn bias(&self) -> Scalar {
        let (a, beta) = (self.x[0], self.x[1]);
        let grad = Vector2::new(-beta / (a * a), 1.0 / a);
        Scalar {
            mean: beta / a,
            sigma: (grad.transpose() * self.p * grad)[0].max(0.0).sqrt(),
            n: self.n,
            rejected: self.rejected,
        }
    }
}

/// What one observation was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationKind {
    /// A fitted window's drag.
    Drag,
    /// A table bounce.
    Bounce,
    /// One of our returns.
    Return,
}

/// The calibration's estimates after an observation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationEstimate {
    /// The observation that produced this estimate.
    pub kind: ObservationKind,
    /// The estimates are applied to the planner.
    pub enabled: bool,
    pub drag_k: Scalar,
    pub restitution_h: Scalar,
    pub restitution_v: Scalar,
    pub racket_restitution: Scalar,
    /// The racket's velocity along its normal less the commanded one, m/s.
    pub racket_velocity_bias: Scalar,
}

/// A post-bounce fit that starts later than this after the contact belongs
/// to another flight (the ball left, a new one came), s.
const BOUNCE_FIT_DELAY: f64 = 0.05;

/// The estimator restarts (an outlier run, or a "bounce" for a low strike)
/// this close to the strike time mark the impact, s.
const IMPACT_WINDOW: f64 = 0.05;

/// Without a restart, a fit used for a return begins this long after the
/// strike time, s.
const UNSEEN_IMPACT_MARGIN: f64 = 0.01;

/// The return a strike was planned to produce, kept until the ball is seen
/// leaving.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PendingReturn {
    t_strike: f64,
    p_racket: Vector3<f64>,
    v_in: Vector3<f64>,
    v_racket: Vector3<f64>,
    normal: Vector3<f64>,
    v_out: Vector3<f64>,
}

/// The on-line calibration (see the module docs). No allocation.
#[derive(Debug, Clone)]
pub struct Calibration {
    settings: CalibrationSettings,
    model: BallModel,
    /// The configured parameters, where the estimates start.
    configured: BallParams,
    drag_scale_bounds: [f64; 2],
    drag: Scalar,
    restitution_h: Scalar,
    restitution_v: Scalar,
    racket: RacketFilter,
    /// The pre-bounce estimate of a bounce not yet observed.
    pending_bounce: Option<BallEstimate>,
    pending_return: Option<PendingReturn>,
    /// The latest restart of the estimator's window (gap, outlier run, bounce).
    last_restart: f64,
    /// The end of the last window used for drag.
    last_drag_window: f64,
    /// A window's drag awaiting confirmation.
    pending_drag: Option<PendingDrag>,
    /// The latest strike time.
    last_strike: f64,
}

/// One window's drag, kept until [`DRAG_CONFIRM`] has passed without a
/// bounce or restart.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PendingDrag {
    t_end: f64,
    k: f64,
    noise: f64,
}

/// One window's drag is noisier than its fit's acceleration uncertainty
/// says: over seeded closed loops (`tests/calibration.rs`), before this
/// factor, the estimates from some 500 windows in the planner's own world
/// spread about twice as far as their reported σ, and the slower return
/// flights read a few per cent low. Each window's noise is taken at this
/// multiple of the fit's, so the reported σ covers the spread.
const DRAG_NOISE_FACTOR: f64 = 2.0;

/// How long after its end a window's drag waits for a late-seen bounce, s.
const DRAG_CONFIRM: f64 = 0.02;

impl Calibration {
    /// Starts at the `configured` parameters (the planner's `[ball]`) for
    /// the ball `model` it predicts with.
    pub fn new(settings: CalibrationSettings, configured: BallParams, model: BallModel) -> Self {
        let s = &settings;
        let k = configured.drag_k;
        Self {
            settings,
            model,
            configured,
            drag_scale_bounds: [k * s.drag_bounds[0], k * s.drag_bounds[1]],
            drag: Scalar::prior(k, k * s.drag_prior),
            restitution_h: Scalar::prior(configured.restitution_h, s.table_prior),
            restitution_v: Scalar::prior(configured.restitution_v, s.table_prior),
            racket: RacketFilter::prior(configured.racket_restitution, s),
            pending_bounce: None,
            pending_return: None,
            last_restart: f64::NEG_INFINITY,
            last_drag_window: f64::NEG_INFINITY,
            pending_drag: None,
            last_strike: f64::NEG_INFINITY,
        }
    }

    pub fn settings(&self) -> &CalibrationSettings {
        &self.settings
    }

    /// The current estimates (`kind` names the latest observation).
    pub fn estimate(&self, kind: ObservationKind) -> CalibrationEstimate {
        CalibrationEstimate {
            kind,
            enabled: self.settings.enabled,
            drag_k: self.drag,
            restitution_h: self.restitution_h,
            restitution_v: self.restitution_v,
            racket_restitution: self.racket.restitution(),
            racket_velocity_bias: self.racket.bias(),
        }
    }

    /// The ball parameters the planner should use: the configured ones with
    /// the estimates in (or the configured ones when calibration is off).
    pub fn params(&self) -> BallParams {
        if !self.settings.enabled {
            return self.configured;
        }
        let mut p = self.configured;
        p.drag_k = self.drag.mean;
        p.restitution_v = self.restitution_v.mean;
        if self.model == BallModel::NoSpin {
            p.restitution_h = self.restitution_h.mean;
        }
        p.racket_restitution = self.racket.restitution().mean;
        p
    }

    /// The velocity bias the planner should take off its racket commands, m/s.
    pub fn velocity_bias(&self) -> f64 {
        if self.settings.enabled {
            self.racket.bias().mean
        } else {
            0.0
        }
    }

    /// The estimator restarted its window at `t` (a gap, an outlier run).
    pub fn restarted(&mut self, t: f64) {
        self.last_restart = t;
        self.pending_drag = None;
    }

    /// The estimator saw a bounce at `t`; `pre` is its estimate before it.
    pub fn bounced(&mut self, t: f64, pre: Option<&BallEstimate>) {
        self.last_restart = t;
        self.pending_drag = None;
        self.pending_bounce = pre.copied().filter(|e| {
            e.is_usable() && e.quality.samples >= self.settings.min_samples && e.state.t < t
        });
        // A low strike looks like a bounce to the estimator (a jump up near
        // the table): that one is the impact. A later bounce ends the
        // return's free flight, and what follows says nothing of the racket.
        let impact = self
            .pending_return
            .is_some_and(|r| (r.t_strike - IMPACT_WINDOW..r.t_strike + IMPACT_WINDOW).contains(&t));
        if !impact {
            self.pending_return = None;
        }
    }

    /// A strike was executed as `command` plans it (its racket velocity is
    /// what was commanded, the bias compensation included).
    pub fn struck(&mut self, command: &crate::StrikeCommand) {
        // A window near the strike may hold the first samples after an
        // impact the estimator has not yet seen.
        self.last_strike = command.t_strike;
        if self
            .pending_drag
            .is_some_and(|d| d.t_end >= command.t_strike - IMPACT_WINDOW)
        {
            self.pending_drag = None;
        }
        self.pending_return = Some(PendingReturn {
            t_strike: command.t_strike,
            p_racket: command.racket_pos,
            v_in: command.v_in,
            v_racket: command.racket_vel,
            normal: command.racket_normal,
            v_out: command.v_out,
        });
    }

    /// Takes whatever observation the current estimate makes possible;
    /// `flight` is the planner's current flight predictor (no spin term).
    /// Returns its kind when one was taken (used, or rejected by the gate).
    pub fn observe(
        &mut self,
        now: f64,
        estimate: Option<&BallEstimate>,
        flight: &Predictor,
    ) -> Option<ObservationKind> {
        let e = estimate.filter(|e| e.is_usable() && e.quality.source == EstimateSource::Fit)?;
        if self.observe_return(now, e, flight) {
            return Some(ObservationKind::Return);
        }
        if self.observe_bounce(e, flight) {
            return Some(ObservationKind::Bounce);
        }
        self.observe_drag(now, e, flight)
            .then_some(ObservationKind::Drag)
    }

    /// A fit with enough samples. (A fit never mixes samples from both
    /// sides of a restart or a bounce: the estimator clears its window.)
    fn settled(&self, e: &BallEstimate) -> bool {
        e.quality.samples >= self.settings.min_samples && e.quality.span >= self.settings.min_span
    }

    fn observe_return(&mut self, now: f64, e: &BallEstimate, flight: &Predictor) -> bool {
        let Some(r) = self.pending_return else {
            return false;
        };
        if now - r.t_strike > 0.4 {
            self.pending_return = None;
            return false;
        }
        // The fit must hold only post-impact samples. The impact restarts
        // the estimator (an outlier run) near the strike time, and a fit
        // after that restart holds only later samples. A small deflection
        // (a slow ball met gently) may not restart it: then the fit must
        // begin after the strike time, past the hit's few milliseconds of
        // timing error.
        let fit_start = e.state.t - e.quality.span;
        let restarted_at_impact = self.last_restart > r.t_strike - IMPACT_WINDOW;
        let after_impact = if restarted_at_impact {
            fit_start >= r.t_strike - IMPACT_WINDOW
        } else {
            fit_start >= r.t_strike + UNSEEN_IMPACT_MARGIN
        };
        if !(after_impact && e.state.v.x > 0.0 && self.settled(e)) {
            return false;
        }
        self.pending_return = None;
        // Back to the impact with the planned flight's velocity change.
        let planned = BallState {
            t: r.t_strike,
            p: r.p_racket,
            v: r.v_out,
        };
        let dt = e.state.t - r.t_strike;
        let v_planned_now = flight.fly(&planned, dt).v;
        let v_out = e.state.v + (r.v_out - v_planned_now);
        let n = r.normal;
        let closing = (r.v_racket - r.v_in).dot(&n);
        let delta = (v_out - r.v_in).dot(&n);
        if closing <= 0.0 {
            return false;
        }
        self.racket.observe(closing, delta, &self.settings);
        true
    }

    fn observe_bounce(&mut self, e: &BallEstimate, flight: &Predictor) -> bool {
        let Some(pre) = self.pending_bounce else {
            return false;
        };
        // Twice the span of a return's fit: a bounce's velocity ratio wants
        // the post-bounce velocity to a few cm/s.
        if !(self.settled(e) && e.quality.span >= 2.0 * self.settings.min_span) {
            return false;
        }
        self.pending_bounce = None;
        // The pre-bounce state flown to its contact with the current model.
        let Ok(carried) = flight.predict_until(&pre.state, e.state.t) else {
            return false;
        };
        let Some(contact) = carried.bounces.as_slice().first().copied() else {
            return false;
        };
        // The first settled fit after this contact, on the same flight.
        let fit_start = e.state.t - e.quality.span;
        let same_flight = fit_start >= contact.t - 1e-3
            && fit_start - contact.t < BOUNCE_FIT_DELAY
            && e.state.v.x * contact.v_in.x > 0.0;
        if !same_flight || contact.v_in.z >= -0.5 {
            return false;
        }
        // The post-bounce fit taken back to the contact with the model's
        // velocity change over the same stretch.
        let model_out = BallState {
            t: contact.t,
            p: contact.p,
            v: contact.v_out,
        };
        let v_model_now = flight.fly(&model_out, e.state.t - contact.t).v;
        let v_out = e.state.v + (contact.v_out - v_model_now);
        let v_in = contact.v_in;
        let noise = self.settings.bounce_noise;
        let bounds = self.settings.table_bounds;
        self.restitution_v.observe(-v_out.z / v_in.z, noise, bounds);
        let h_in = v_in.xy();
        if self.model == BallModel::NoSpin && h_in.norm() > 1.0 {
            let ratio = v_out.xy().dot(&h_in) / h_in.norm_squared();
            self.restitution_h.observe(ratio, noise, bounds);
        }
        true
    }

    /// Drag from a window once no bounce or restart followed it within
    /// [`DRAG_CONFIRM`] (the estimator sees a bounce a sample or two late,
    /// and those samples would have bent the window's fit); then the next
    /// window that does not overlap it is kept for confirmation.
    fn observe_drag(&mut self, now: f64, e: &BallEstimate, flight: &Predictor) -> bool {
        let confirmed = self.pending_drag.filter(|d| now >= d.t_end + DRAG_CONFIRM);
        if let Some(d) = confirmed {
            self.drag.observe(d.k, d.noise, self.drag_scale_bounds);
            self.pending_drag = None;
        }
        let start = e.state.t - e.quality.span;
        let fresh = start > self.last_drag_window
            && start > self.last_strike + UNSEEN_IMPACT_MARGIN
            && self.pending_drag.is_none()
            && e.quality.samples >= 2 * self.settings.min_samples
            && self.settled(e);
        if fresh {
            // The fitted acceleration is the window's; so is its mean velocity.
            let v_mid = e.state.v - e.accel * (0.5 * e.quality.span);
            let speed = v_mid.norm();
            if speed >= self.settings.drag_min_speed {
                let gravity = Vector3::new(0.0, 0.0, -flight.params().gravity);
                let along = -(e.accel - gravity).dot(&v_mid) / speed;
                self.pending_drag = Some(PendingDrag {
                    t_end: e.state.t,
                    k: along / (speed * speed),
                    noise: DRAG_NOISE_FACTOR * e.accel_sigma.max(0.1) / (speed * speed),
                });
                self.last_drag_window = e.state.t;
            }
        }
        confirmed.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scalar_converges_on_repeated_observations_within_its_bounds() {
        let mut s = Scalar::prior(0.85, 0.05);
        for _ in 0..200 {
            s.observe(0.80, 0.03, [0.5, 1.0]);
        }
        assert!((s.mean - 0.80).abs() < 1e-3, "{s:?}");
        assert!(s.sigma < 0.003 && s.n == 200);
        s.observe(f64::NAN, 0.03, [0.5, 1.0]);
        assert_eq!(s.n, 200, "a NaN observation is ignored");
        for _ in 0..50 {
            s.observe(2.0, 0.03, [0.5, 1.0]);
        }
        assert!(s.mean <= 1.0);
    }

    #[test]
    fn the_racket_filter_separates_restitution_and_bias_over_a_spread_of_speeds() {
        let s = CalibrationSettings::default();
        let mut f = RacketFilter::prior(0.85, &s);
        let (c_r, b) = (0.78, -0.25);
        for i in 0..1000 {
            let closing = 3.0 + 8.0 * ((i * 37 % 101) as f64 / 100.0);
            f.observe(closing, (1.0 + c_r) * (closing + b), &s);
        }
        let (r, bias) = (f.restitution(), f.bias());
        assert!((r.mean - c_r).abs() < 0.01, "{r:?}");
        assert!((bias.mean - b).abs() < 0.05, "{bias:?}");
        assert!(r.sigma < 0.01 && bias.sigma < 0.1);
    }

    #[test]
    fn settings_errors_name_the_field() {
        let bad = CalibrationSettings {
            racket_bounds: [0.9, 0.8],
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "racket_bounds");
        assert!(CalibrationSettings::default().validate().is_ok());
    }

    #[test]
    fn switched_off_it_estimates_but_leaves_the_parameters_alone() {
        let configured = BallParams::default();
        let settings = CalibrationSettings {
            enabled: false,
            ..Default::default()
        };
        let mut c = Calibration::new(settings, configured, BallModel::NoSpin);
        c.restitution_v.observe(0.95, 0.01, [0.5, 1.0]);
        assert_eq!(c.params(), configured);
        assert_eq!(c.velocity_bias(), 0.0);
        assert!(c.estimate(ObservationKind::Bounce).restitution_v.mean > configured.restitution_v);
    }
}
