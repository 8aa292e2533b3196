//! Flight prediction with exact event location.
//!
//! The predictor integrates the flight model with a fixed step and, inside the
//! step where an event happens, finds the event time by root finding on the
//! integrator's own sub-step (`step(s, tau)` for `tau` in `[0, dt]`), so the
//! located time is exact for the chosen scheme: with RK4 and no drag it is the
//! analytic time to rounding. Events: crossing the hit plane `x = x_plane`, a
//! table bounce (the ball centre reaches `z = radius` over the table), the net,
//! and the floor. A ball that misses the table keeps falling.
//!
//! With [`BallModel::Spin`] the ball also carries a spin vector: Magnus
//! acceleration and spin decay in flight, the friction bounce at the table
//! (see [`crate::dynamics`]); [`Predictor::predict_estimate`] takes the spin
//! from the estimate, [`Predictor::predict_to_plane_spin`] from the caller.
//!
//! [`Predictor::predict_to_plane`] allocates nothing.

use crate::dynamics::{
    acceleration, bounce_velocity, spin_bounce_velocity, BallModel, BallState, Integrator,
};
use crate::estimator::BallEstimate;
use crate::params::{BallParams, ParamsError, Table};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Most table bounces recorded in one prediction.
pub const MAX_BOUNCES: usize = 4;

/// Settings of the [`Predictor`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorSettings {
    /// Ball model: HITTER's no-spin model or the spin model. Default: no spin.
    pub model: BallModel,
    /// Integration scheme. Default: RK4.
    pub integrator: Integrator,
    /// Fixed step, s. Default 25 ms: RK4 then stays within 0.1 µm of a 0.5 ms
    /// solution on incoming balls (measured over 2000 random shots; the
    /// property tests assert 1 µm), four orders below mocap noise. HITTER's
    /// Euler needs ≈1 ms for millimetre accuracy.
    pub dt: f64,
    /// Longest prediction, s. Default 3 s.
    pub horizon: f64,
    /// Stop after this many table bounces (at most [`MAX_BOUNCES`]). Default 3.
    pub max_bounces: usize,
    /// Fraction of an estimate's unexplained acceleration (fitted minus drag
    /// and gravity: mostly spin) that [`Predictor::predict_estimate`] carries
    /// on as a constant extra acceleration until the first bounce. 0 is
    /// HITTER's plain model. Default 0.25 (chosen on the recordings, see the
    /// README). Not used by the spin model, which explains that acceleration
    /// with the estimated spin.
    pub residual_accel_gain: f64,
}

impl Default for PredictorSettings {
    fn default() -> Self {
        Self {
            model: BallModel::NoSpin,
            integrator: Integrator::Rk4,
            dt: 0.025,
            horizon: 3.0,
            max_bounces: 3,
            residual_accel_gain: 0.25,
        }
    }
}

impl PredictorSettings {
    /// HITTER's scheme: forward Euler at 1 ms.
    pub fn euler() -> Self {
        Self {
            integrator: Integrator::Euler,
            dt: 0.001,
            ..Default::default()
        }
    }

    /// HITTER's plain prediction as issue 22 states it: forward Euler at 1
    /// ms and no curvature carried from the estimate (with
    /// [`BallParams::hitter_paper`] and [`EstimatorSettings::hitter_baseline`]
    /// it is `hitter ball eval --hitter-baseline`).
    ///
    /// [`EstimatorSettings::hitter_baseline`]: crate::EstimatorSettings::hitter_baseline
    pub fn hitter_plain() -> Self {
        Self {
            residual_accel_gain: 0.0,
            ..Self::euler()
        }
    }

    /// The spin model with the default integrator.
    pub fn spin() -> Self {
        Self {
            model: BallModel::Spin,
            ..Default::default()
        }
    }
}

/// Why a prediction stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The ball centre reached the plane `x = x_plane`.
    ReachedPlane,
    /// The time horizon ran out first.
    Horizon,
    /// The ball moves away from the plane and can never reach it.
    Receding,
    /// The ball hit the net.
    Net,
    /// The ball reached the floor.
    Floor,
    /// More bounces than `max_bounces`.
    MaxBounces,
}

/// One table bounce on the predicted path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounce {
    /// Contact time, s.
    pub t: f64,
    /// Ball centre at contact, m (z = radius).
    pub p: Vector3<f64>,
    /// Velocity just before contact, m/s.
    pub v_in: Vector3<f64>,
    /// Velocity just after contact, m/s.
    pub v_out: Vector3<f64>,
}

/// The table bounces of one prediction (fixed capacity, no allocation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounces {
    items: [Bounce; MAX_BOUNCES],
    len: usize,
}

impl Default for Bounces {
    fn default() -> Self {
        let zero = Vector3::zeros();
        Self {
            items: [Bounce {
                t: 0.0,
                p: zero,
                v_in: zero,
                v_out: zero,
            }; MAX_BOUNCES],
            len: 0,
        }
    }
}

impl Bounces {
    /// The bounces in time order.
    pub fn as_slice(&self) -> &[Bounce] {
        &self.items[..self.len]
    }
    /// Number of bounces.
    pub fn len(&self) -> usize {
        self.len
    }
    /// True when there were none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    fn push(&mut self, b: Bounce) {
        if self.len < MAX_BOUNCES {
            self.items[self.len] = b;
            self.len += 1;
        }
    }
}

/// Result of a prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Why it stopped.
    pub stop: StopReason,
    /// The state where it stopped: on the plane for [`StopReason::ReachedPlane`].
    pub state: BallState,
    /// Table bounces on the way.
    pub bounces: Bounces,
    /// Integration steps taken (event sub-steps not counted).
    pub steps: u32,
    /// Spin at `state.t`, rad/s (zero with the no-spin model).
    pub spin: Vector3<f64>,
}

impl Prediction {
    /// True when the ball reached the plane.
    pub fn reached_plane(&self) -> bool {
        self.stop == StopReason::ReachedPlane
    }
}

/// Errors of prediction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// The start state or the plane is NaN or infinite.
    #[error("cannot predict from a non-finite state or plane (t={t}, p={p:?}, v={v:?}, plane_x={plane_x})")]
    NonFinite {
        t: f64,
        p: [f64; 3],
        v: [f64; 3],
        plane_x: f64,
    },
    /// A start state no ball can have: faster than [`MAX_BALL_SPEED`] (the
    /// drag integration goes unstable far above it) or well below the floor.
    #[error("cannot predict from t={t}: speed {speed:.1} m/s, height {z:.2} m (at most {MAX_BALL_SPEED} m/s, at least 0.1 m below the floor at {floor_z} m)")]
    Unphysical {
        t: f64,
        speed: f64,
        z: f64,
        floor_z: f64,
    },
}

/// The fastest ball a predictor accepts, m/s (a smash reaches about 30; the
/// explicit drag integration went unstable near 4,000 and returned nonsense).
pub const MAX_BALL_SPEED: f64 = 100.0;

/// Errors building a predictor.
#[derive(Debug, thiserror::Error)]
pub enum PredictorError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("predictor setting `{name}` = {value} is invalid: {reason}")]
    Settings {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
}

/// Flight predictor: ball parameters, table and settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predictor {
    params: BallParams,
    table: Table,
    settings: PredictorSettings,
}

#[derive(Clone, Copy, PartialEq)]
enum Event {
    Plane,
    Table,
    Net,
    Floor,
}

/// The terms of the flight model that ride along with the state.
#[derive(Clone, Copy)]
struct Flight {
    /// Constant extra acceleration (the no-spin model's residual), m/s².
    bias: Vector3<f64>,
    /// Spin at the state's time (spin model), rad/s.
    spin: Option<Vector3<f64>>,
}

impl Flight {
    const PLAIN: Flight = Flight {
        bias: Vector3::new(0.0, 0.0, 0.0),
        spin: None,
    };
}

/// The finest integration step a predictor takes, s.
pub const MIN_DT: f64 = 1e-5;
/// The longest prediction, s (a table-tennis ball flies well under 3 s).
pub const MAX_HORIZON: f64 = 10.0;

/// Largest residual (m) accepted as "on the event surface".
const EVENT_TOLERANCE_M: f64 = 1e-12;
/// Bracket width (s) at which event location stops.
const EVENT_TOLERANCE_S: f64 = 1e-13;

impl Predictor {
    /// Builds a predictor after validating every input.
    pub fn new(
        params: BallParams,
        table: Table,
        settings: PredictorSettings,
    ) -> Result<Self, PredictorError> {
        params.validate()?;
        table.validate()?;
        let bad = |name, value, reason| {
            Err(PredictorError::Settings {
                name,
                value,
                reason,
            })
        };
        // A prediction costs horizon / dt steps: both bounded, so a
        // configuration cannot make one take for ever (dt = 1e-12 hung the
        // planner; so did horizon = 1e12 with a ball below the floor).
        if !(settings.dt.is_finite() && (MIN_DT..=0.1).contains(&settings.dt)) {
            return bad("dt", settings.dt, "must be in [1e-5, 0.1] s");
        }
        if !(settings.horizon.is_finite()
            && settings.horizon > 0.0
            && settings.horizon <= MAX_HORIZON)
        {
            return bad("horizon", settings.horizon, "must be in (0, 10] s");
        }
        if !(settings.residual_accel_gain.is_finite()
            && (0.0..=2.0).contains(&settings.residual_accel_gain))
        {
            return bad(
                "residual_accel_gain",
                settings.residual_accel_gain,
                "must be in [0, 2]",
            );
        }
        if settings.max_bounces > MAX_BOUNCES {
            return bad("max_bounces", settings.max_bounces as f64, "must be <= 4");
        }
        Ok(Self {
            params,
            table,
            settings,
        })
    }

    /// The same predictor on another table (a recording's own, see
    /// [`crate::Trajectory::table`]).
    pub fn with_table(&self, table: Table) -> Result<Self, ParamsError> {
        table.validate()?;
        Ok(Self { table, ..*self })
    }

    /// A predictor with default table and settings.
    pub fn with_params(params: BallParams) -> Result<Self, PredictorError> {
        Self::new(params, Table::default(), PredictorSettings::default())
    }

    /// The ball parameters.
    pub fn params(&self) -> &BallParams {
        &self.params
    }
    /// The table.
    pub fn table(&self) -> &Table {
        &self.table
    }
    /// The settings.
    pub fn settings(&self) -> &PredictorSettings {
        &self.settings
    }

    /// Predicts the flight from `start` until the ball centre reaches the plane
    /// `x = plane_x` (or another stop). Allocation-free.
    pub fn predict_to_plane(
        &self,
        start: &BallState,
        plane_x: f64,
    ) -> Result<Prediction, PredictError> {
        self.predict_to_plane_biased(start, plane_x, &Vector3::zeros())
    }

    /// The answer when no integration is needed: the ball is on the plane, or
    /// moves away from it (drag and bounces never reverse v.x, so it never arrives).
    fn trivial(start: &BallState, plane_x: f64) -> Option<Prediction> {
        let gap = plane_x - start.p.x;
        let stop = if gap == 0.0 {
            StopReason::ReachedPlane
        } else if gap * start.v.x <= 0.0 {
            StopReason::Receding
        } else {
            return None;
        };
        Some(Prediction {
            stop,
            state: *start,
            bounces: Bounces::default(),
            steps: 0,
            spin: Vector3::zeros(),
        })
    }

    /// Predicts from a state estimate to the plane. The spin model uses the
    /// estimate's spin; the no-spin model carries `residual_accel_gain` of its
    /// unexplained acceleration until the first bounce (see
    /// [`PredictorSettings::residual_accel_gain`]).
    pub fn predict_estimate(
        &self,
        estimate: &BallEstimate,
        plane_x: f64,
    ) -> Result<Prediction, PredictError> {
        let v = estimate.state.v;
        let speed2 = v.norm_squared();
        let perpendicular = |x: Vector3<f64>| {
            if speed2 > 0.0 {
                x - v * (x.dot(&v) / speed2)
            } else {
                x
            }
        };
        if self.settings.model == BallModel::Spin {
            // Only the spin across the flight is seen (and shrunk); the
            // parallel part is the estimator's prior.
            let seen = perpendicular(estimate.spin);
            let shrink = self.shrinkage(&seen, estimate.spin_sigma);
            let w = estimate.spin - seen * (1.0 - shrink);
            return self.predict_to_plane_spin(&estimate.state, &w, plane_x);
        }
        let gain = self.settings.residual_accel_gain;
        if gain == 0.0 {
            return self.predict_to_plane(&estimate.state, plane_x);
        }
        // Magnus lift is perpendicular to the velocity: keep only that part, the
        // parallel part is drag-model error and noise in the fitted deceleration.
        let residual = perpendicular(estimate.accel - acceleration(&self.params, &v));
        let shrink = self.shrinkage(&residual, estimate.accel_sigma);
        self.predict_to_plane_biased(&estimate.state, plane_x, &(residual * (gain * shrink)))
    }

    /// The factor `max(0, 1 − c σ² / |x|²)` (`c` =
    /// [`BallParams::spin_shrinkage`]) by which a curvature term `x` seen
    /// with 1σ `sigma` per component is carried into a prediction: a term
    /// the window cannot tell from its noise is not carried to the long
    /// horizons, one well above it nearly whole, one of unknown (non-finite)
    /// uncertainty not at all.
    fn shrinkage(&self, x: &Vector3<f64>, sigma: f64) -> f64 {
        let c = self.params.spin_shrinkage;
        let x2 = x.norm_squared();
        if c == 0.0 {
            return 1.0;
        }
        if !sigma.is_finite() || x2 <= 0.0 {
            return 0.0;
        }
        (1.0 - c * sigma * sigma / x2).max(0.0)
    }

    /// [`Predictor::predict_to_plane`] with a constant extra acceleration
    /// `bias` (m/s²) acting until the first bounce: the part of a fitted
    /// acceleration that drag and gravity do not explain (mostly spin).
    pub fn predict_to_plane_biased(
        &self,
        start: &BallState,
        plane_x: f64,
        bias: &Vector3<f64>,
    ) -> Result<Prediction, PredictError> {
        let flight = Flight {
            bias: *bias,
            spin: None,
        };
        self.predict_flight(start, flight, bias, plane_x)
    }

    /// The plane prediction shared by the no-spin and spin entry points:
    /// `extra` (bias or spin) must be finite like the state.
    fn predict_flight(
        &self,
        start: &BallState,
        flight: Flight,
        extra: &Vector3<f64>,
        plane_x: f64,
    ) -> Result<Prediction, PredictError> {
        if !extra.iter().all(|x| x.is_finite()) {
            return Err(PredictError::NonFinite {
                t: start.t,
                p: start.p.into(),
                v: start.v.into(),
                plane_x,
            });
        }
        self.check_finite(start, plane_x)?;
        if let Some(mut done) = Self::trivial(start, plane_x) {
            done.spin = flight.spin.unwrap_or_else(Vector3::zeros);
            return Ok(done);
        }
        Ok(self.propagate(
            start,
            flight,
            Some(plane_x),
            start.t + self.settings.horizon,
            |_| {},
        ))
    }

    /// Predicts a spinning ball (spin `w` at `start.t`, rad/s, table frame) to
    /// the plane with the spin model's flight and bounce, whatever
    /// `settings.model` says. Allocation-free.
    pub fn predict_to_plane_spin(
        &self,
        start: &BallState,
        w: &Vector3<f64>,
        plane_x: f64,
    ) -> Result<Prediction, PredictError> {
        let flight = Flight {
            bias: Vector3::zeros(),
            spin: Some(*w),
        };
        self.predict_flight(start, flight, w, plane_x)
    }

    /// Free flight for `duration` seconds: drag and gravity only, no table,
    /// net or floor (for shooting problems such as aiming a return).
    /// Allocation-free; a non-finite input gives a non-finite output.
    pub fn fly(&self, start: &BallState, duration: f64) -> BallState {
        let zero = Vector3::zeros();
        let mut s = *start;
        let end = start.t + duration;
        while s.t < end {
            let dt = self.settings.dt.min(end - s.t);
            s = self
                .settings
                .integrator
                .step_biased(&self.params, &s, dt, &zero);
        }
        s
    }

    /// The state at time `t` (≥ `start.t`), through bounces; stops early at the
    /// net or the floor (see the returned [`StopReason`]; `Horizon` means `t` was reached).
    pub fn predict_until(&self, start: &BallState, t: f64) -> Result<Prediction, PredictError> {
        self.check_finite(start, t)?;
        Ok(self.propagate(start, Flight::PLAIN, None, t.max(start.t), |_| {}))
    }

    /// Like [`Predictor::predict_until`], calling `visit` with the state after
    /// every step and at every event (for drawing predicted paths).
    pub fn rollout(
        &self,
        start: &BallState,
        t: f64,
        visit: impl FnMut(&BallState),
    ) -> Result<Prediction, PredictError> {
        self.check_finite(start, t)?;
        Ok(self.propagate(start, Flight::PLAIN, None, t.max(start.t), visit))
    }

    fn check_finite(&self, s: &BallState, x: f64) -> Result<(), PredictError> {
        if !(s.is_finite() && x.is_finite()) {
            return Err(PredictError::NonFinite {
                t: s.t,
                p: s.p.into(),
                v: s.v.into(),
                plane_x: x,
            });
        }
        let (speed, floor_z) = (s.v.norm(), self.table.floor_z());
        if speed > MAX_BALL_SPEED || s.p.z < floor_z - 0.1 {
            return Err(PredictError::Unphysical {
                t: s.t,
                speed,
                z: s.p.z,
                floor_z,
            });
        }
        Ok(())
    }

    /// One step of `dt` from `s`; returns the new state and its flight terms.
    #[inline(always)]
    fn step(&self, s: &BallState, dt: f64, flight: &Flight) -> (BallState, Flight) {
        let integrator = self.settings.integrator;
        match flight.spin {
            None => (
                integrator.step_biased(&self.params, s, dt, &flight.bias),
                *flight,
            ),
            Some(w) => {
                let (next, w_next) = integrator.step_spin(&self.params, s, &w, dt);
                (
                    next,
                    Flight {
                        bias: flight.bias,
                        spin: Some(w_next),
                    },
                )
            }
        }
    }

    fn event_value(&self, event: Event, s: &BallState, plane_x: f64) -> f64 {
        match event {
            Event::Plane => s.p.x - plane_x,
            Event::Table => s.p.z - self.params.radius,
            Event::Net => s.p.x,
            Event::Floor => s.p.z - (self.table.floor_z() + self.params.radius),
        }
    }

    /// True when the event fires between `a` and `b` (values of its function).
    fn fires(event: Event, a: f64, b: f64) -> bool {
        match event {
            // Surfaces crossed in either direction.
            Event::Plane | Event::Net => (a > 0.0 && b <= 0.0) || (a < 0.0 && b >= 0.0),
            // Surfaces reached from above only.
            Event::Table | Event::Floor => a > 0.0 && b <= 0.0,
        }
    }

    /// Whether a located crossing really is the event (over the table, into the net).
    fn applies(&self, event: Event, s: &BallState) -> bool {
        match event {
            Event::Plane | Event::Floor => true,
            Event::Table => self.table.contains_xy(s.p.x, s.p.y),
            Event::Net => {
                self.table.has_net
                    && s.p.z < self.table.net_height + self.params.radius
                    && s.p.z > -self.params.radius
                    && s.p.y.abs() <= 0.5 * self.table.width + self.table.net_overhang
            }
        }
    }

    /// True when the ball is surely above the net over a whole step: a path
    /// with acceleration below `a_max` sags at most `a_max dt² / 8` under its
    /// chord (`a_max` bounds gravity, drag and a spin term of up to 30 m/s²).
    fn clears_net(&self, a: &BallState, b: &BallState) -> bool {
        let dt = b.t - a.t;
        let v_max = a.v.norm().max(b.v.norm());
        let a_max = self.params.gravity + 1.5 * self.params.drag_k * v_max * v_max + 30.0;
        let sag = 0.125 * a_max * dt * dt;
        a.p.z.min(b.p.z) - sag > self.table.net_height + self.params.radius
    }

    /// Finds `tau` in `(0, dt]` where the event function is zero (Illinois
    /// variant of regula falsi on the integrator's own sub-step).
    #[allow(clippy::too_many_arguments)]
    fn locate(
        &self,
        event: Event,
        s: &BallState,
        dt: f64,
        f0: f64,
        f1: f64,
        plane_x: f64,
        flight: &Flight,
    ) -> (f64, BallState, Flight) {
        let (mut a, mut fa, mut b, mut fb) = (0.0, f0, dt, f1);
        let (s_end, f_end) = self.step(s, dt, flight);
        let mut best = (dt, s_end, f_end);
        if fb == 0.0 {
            return best;
        }
        for _ in 0..64 {
            let c = (b - fb * (b - a) / (fb - fa)).clamp(a.min(b), a.max(b));
            let (sc, flight_c) = self.step(s, c, flight);
            let fc = self.event_value(event, &sc, plane_x);
            best = (c, sc, flight_c);
            if fc.abs() <= EVENT_TOLERANCE_M || (b - a).abs() <= EVENT_TOLERANCE_S {
                break;
            }
            if (fc > 0.0) != (fb > 0.0) {
                a = b;
                fa = fb;
            } else {
                fa *= 0.5;
            }
            b = c;
            fb = fc;
        }
        best
    }

    fn propagate(
        &self,
        start: &BallState,
        mut flight: Flight,
        plane_x: Option<f64>,
        t_end: f64,
        mut visit: impl FnMut(&BallState),
    ) -> Prediction {
        const EVENTS: [Event; 4] = [Event::Plane, Event::Table, Event::Net, Event::Floor];
        let px = plane_x.unwrap_or(f64::NAN);
        let mut s = *start;
        let mut bounces = Bounces::default();
        let mut steps = 0u32;
        let finish = |stop, state, bounces, steps, flight: Flight| Prediction {
            stop,
            state,
            bounces,
            steps,
            spin: flight.spin.unwrap_or_else(Vector3::zeros),
        };
        loop {
            let remaining = t_end - s.t;
            if remaining <= 0.0 {
                return finish(StopReason::Horizon, s, bounces, steps, flight);
            }
            let dt = self.settings.dt.min(remaining);
            let (next, next_flight) = self.step(&s, dt, &flight);
            steps += 1;
            let mut first: Option<(f64, Event, BallState, Flight)> = None;
            for event in EVENTS {
                if event == Event::Plane && plane_x.is_none() {
                    continue;
                }
                let (f0, f1) = (
                    self.event_value(event, &s, px),
                    self.event_value(event, &next, px),
                );
                if !Self::fires(event, f0, f1)
                    || (event == Event::Net && (!self.table.has_net || self.clears_net(&s, &next)))
                {
                    continue;
                }
                let (tau, at, at_flight) = self.locate(event, &s, dt, f0, f1, px, &flight);
                if self.applies(event, &at) && first.is_none_or(|(t0, ..)| tau < t0) {
                    first = Some((tau, event, at, at_flight));
                }
            }
            let Some((_, event, at, at_flight)) = first else {
                s = next;
                flight = next_flight;
                visit(&s);
                continue;
            };
            visit(&at);
            match event {
                Event::Plane => {
                    return finish(StopReason::ReachedPlane, at, bounces, steps, at_flight)
                }
                Event::Net => return finish(StopReason::Net, at, bounces, steps, at_flight),
                Event::Floor => return finish(StopReason::Floor, at, bounces, steps, at_flight),
                Event::Table => {
                    let (v_out, spin_out) = match at_flight.spin {
                        Some(w) => {
                            let (v, w) = spin_bounce_velocity(&self.params, &at.v, &w);
                            (v, Some(w))
                        }
                        None => (bounce_velocity(&self.params, &at.v), None),
                    };
                    let mut p = at.p;
                    p.z = self.params.radius;
                    bounces.push(Bounce {
                        t: at.t,
                        p,
                        v_in: at.v,
                        v_out,
                    });
                    s = BallState {
                        t: at.t,
                        p,
                        v: v_out,
                    };
                    // The residual acceleration of the no-spin model stops at the bounce.
                    flight = Flight {
                        bias: Vector3::zeros(),
                        spin: spin_out,
                    };
                    if bounces.len() > self.settings.max_bounces {
                        return finish(StopReason::MaxBounces, s, bounces, steps, flight);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_drag() -> Predictor {
        Predictor::with_params(BallParams {
            drag_k: 0.0,
            ..Default::default()
        })
        .unwrap()
    }

    #[test]
    fn plane_crossing_is_exact_without_drag() {
        let pred = no_drag();
        let s = BallState::new(0.25, [1.0, 0.1, 0.3], [-5.0, 0.2, 1.0]);
        let out = pred.predict_to_plane(&s, -0.3).unwrap();
        assert_eq!(out.stop, StopReason::ReachedPlane);
        let t = 1.3 / 5.0;
        assert!(
            (out.state.t - (0.25 + t)).abs() < 1e-12,
            "{}",
            out.state.t - 0.25 - t
        );
        let z = 0.3 + t - 0.5 * 9.81 * t * t;
        assert!((out.state.p.z - z).abs() < 1e-12);
    }

    #[test]
    fn receding_ball_stops_at_once() {
        let pred = no_drag();
        let s = BallState::new(0.0, [0.0, 0.0, 0.3], [3.0, 0.0, 1.0]);
        assert_eq!(
            pred.predict_to_plane(&s, -1.37).unwrap().stop,
            StopReason::Receding
        );
    }

    #[test]
    fn ball_off_the_side_falls_to_the_floor() {
        let pred = no_drag();
        let s = BallState::new(0.0, [-0.5, 1.2, 0.3], [-1.0, 0.0, 0.0]);
        let out = pred.predict_to_plane(&s, -1.37).unwrap();
        assert_eq!(out.stop, StopReason::Floor);
        assert!(out.bounces.is_empty());
    }

    #[test]
    fn low_ball_hits_the_net() {
        let pred = no_drag();
        let s = BallState::new(0.0, [0.5, 0.0, 0.1], [-6.0, 0.0, 0.0]);
        assert_eq!(
            pred.predict_to_plane(&s, -1.37).unwrap().stop,
            StopReason::Net
        );
    }

    #[test]
    fn non_finite_input_is_an_error() {
        let pred = no_drag();
        let s = BallState::new(0.0, [f64::NAN, 0.0, 0.1], [-6.0, 0.0, 0.0]);
        assert!(pred.predict_to_plane(&s, -1.37).is_err());
    }

    #[test]
    fn bad_settings_are_rejected() {
        let settings = PredictorSettings {
            dt: 0.0,
            ..Default::default()
        };
        assert!(Predictor::new(BallParams::default(), Table::default(), settings).is_err());
    }

    /// Issue 23: `[predictor] dt = 1e-12` was accepted and `plan`, `sim` and
    /// `replay` never finished (cost linear in 1/dt); `horizon = 1e12` with a
    /// ball below the floor hung too; 1e-300 table lengths and 1e300 heights passed.
    #[test]
    fn issue_23_costly_or_unphysical_settings_are_refused() {
        for (dt, horizon) in [(1e-12, 3.0), (5e-6, 3.0), (0.025, 1e12), (0.025, 11.0)] {
            let settings = PredictorSettings {
                dt,
                horizon,
                ..Default::default()
            };
            let err = Predictor::new(BallParams::default(), Table::default(), settings)
                .unwrap_err()
                .to_string();
            assert!(err.contains("dt") || err.contains("horizon"), "{err}");
        }
        let fine = PredictorSettings {
            dt: MIN_DT,
            horizon: MAX_HORIZON,
            ..Default::default()
        };
        assert!(Predictor::new(BallParams::default(), Table::default(), fine).is_ok());
        for table in [
            Table {
                length: 1e-300,
                ..Table::default()
            },
            Table {
                height: 1e300,
                ..Table::default()
            },
            Table {
                net_overhang: f64::NAN,
                ..Table::default()
            },
        ] {
            assert!(table.validate().is_err(), "{table:?}");
        }
        assert!(Table::default().validate().is_ok() && Table::without_net().validate().is_ok());
    }

    /// Issue 23: the drag integrator went unstable above ~4,000 m/s and
    /// returned nonsense with exit code 0; a ball may not start under the floor.
    #[test]
    fn issue_23_unphysical_start_states_are_refused() {
        let pred = Predictor::with_params(BallParams::default()).unwrap();
        for s in [
            BallState::new(0.0, [1.0, 0.0, 0.3], [-4000.0, 0.0, 0.0]),
            BallState::new(0.0, [1.0, 0.0, 0.3], [-101.0, 0.0, 0.0]),
            BallState::new(0.0, [1.0, 0.0, -5.0], [-5.0, 0.0, 0.0]),
        ] {
            let err = pred.predict_to_plane(&s, -1.37).unwrap_err();
            assert!(matches!(err, PredictError::Unphysical { .. }), "{err}");
        }
        let fast_smash = BallState::new(0.0, [1.0, 0.0, 0.3], [-30.0, 0.0, -2.0]);
        assert!(pred.predict_to_plane(&fast_smash, -1.37).is_ok());
    }
}
