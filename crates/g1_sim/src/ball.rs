//! The ball: f64 flight with drag integrated at the sim step, and its contacts.
//!
//! A 2.7 g ball cannot move a 33 kg robot, so it is not a rapier rigid body:
//! it flies by RK4 on `ball_model`'s flight model (gravity plus quadratic drag,
//! applied every step) and its contacts are located inside the step (continuous
//! collision detection): the table top and floor as planes, the net as a slab,
//! the racket by a parry shape cast of the ball against the moving racket disc.
//! The responses are the models the planner uses, so the planner and the
//! simulator agree by construction of the laws, not by sharing code paths:
//! the table bounce `v⁺ = (Ch vx, Ch vy, −Cv vz)` and the racket law
//! `v⁺ = v − (1 + C_r) ((v − v_r)·n) n` (no tangential friction). The racket
//! receives the equal and opposite impulse.
//!
//! A ball of the spin model ([`BallModel::Spin`], [`SimBall::spinning`])
//! carries a spin: it flies with the Magnus term and spin decay and bounces
//! on the table by the friction bounce, both `ball_model`'s
//! ([`Integrator::step_spin`], [`ball_model::dynamics::spin_bounce_velocity`]),
//! so it is the ball the spin planner expects. The racket law has no
//! friction, so a racket touch leaves the spin as it was.

use ball_model::{BallModel, BallParams, BallState, Integrator, Table};
use nalgebra::{Isometry3, Vector3};
use rapier3d::parry::query::{cast_shapes, ShapeCastOptions};
use rapier3d::parry::shape::{Ball, Cylinder};
use serde::Serialize;

use crate::convert::{pose, vec};

/// Ball mass, kg (ITTF).
pub const BALL_MASS: f64 = 0.0027;

/// What the ball touched.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ContactKind {
    /// Bounce on the table top; `x` tells the half (x < 0 is ours).
    Table,
    /// Racket contact with the incoming and outgoing velocities.
    Racket {
        /// Velocity before, m/s.
        v_in: [f64; 3],
        /// Velocity after, m/s.
        v_out: [f64; 3],
        /// Racket velocity at the contact point, m/s.
        v_racket: [f64; 3],
        /// Face normal used, world frame.
        normal: [f64; 3],
    },
    /// The net.
    Net,
    /// The floor.
    Floor,
}

/// One contact event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Contact {
    /// Time of contact, s.
    pub t: f64,
    /// Ball centre at contact, m.
    pub p: [f64; 3],
    /// What it touched.
    #[serde(flatten)]
    pub kind: ContactKind,
    /// Ball state just after the contact.
    #[serde(skip)]
    pub after: BallState,
    /// Spin just after the contact, rad/s (zero for the no-spin model).
    #[serde(skip)]
    pub spin_after: Vector3<f64>,
}

/// Contacts found in one step (at most a handful).
#[derive(Debug, Clone, Copy, Default)]
pub struct StepContacts {
    items: [Option<Contact>; 4],
    len: usize,
}

impl StepContacts {
    fn push(&mut self, c: Contact) {
        if self.len < self.items.len() {
            self.items[self.len] = Some(c);
            self.len += 1;
        }
    }

    /// The contacts in time order.
    pub fn iter(&self) -> impl Iterator<Item = &Contact> {
        self.items[..self.len].iter().flatten()
    }

    /// True when the step had no contact.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// The racket as the ball sees it during one step.
#[derive(Debug, Clone, Copy)]
pub struct RacketState {
    /// Racket frame (z = face normal) at the start of the step.
    pub frame: Isometry3<f64>,
    /// Linear velocity of the face centre, m/s.
    pub velocity: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub angular_velocity: Vector3<f64>,
    /// Face radius, m.
    pub radius: f64,
}

/// Half thickness of the racket disc used for contact, m.
const RACKET_HALF_THICKNESS: f64 = 0.005;
/// Half thickness of the net, m.
const NET_HALF_THICKNESS: f64 = 0.001;
/// A racket contact is not repeated within this time, s.
const RACKET_REARM: f64 = 0.02;

/// The simulated ball.
#[derive(Debug, Clone)]
pub struct SimBall {
    /// Current state (table frame).
    pub state: BallState,
    /// Current spin, rad/s, table frame (zero for the no-spin model).
    pub spin: Vector3<f64>,
    model: BallModel,
    params: BallParams,
    table: Table,
    /// False once the ball lies on the floor (it is then frozen).
    pub alive: bool,
    last_racket_t: f64,
}

impl SimBall {
    /// A ball of HITTER's no-spin model at `state` with the given parameters.
    pub fn new(state: BallState, params: BallParams, table: Table) -> Self {
        Self {
            state,
            spin: Vector3::zeros(),
            model: BallModel::NoSpin,
            params,
            table,
            alive: true,
            last_racket_t: f64::NEG_INFINITY,
        }
    }

    /// A ball of the spin model at `state` spinning at `spin` (rad/s, table
    /// frame; zero still bounces by friction).
    pub fn spinning(
        state: BallState,
        spin: Vector3<f64>,
        params: BallParams,
        table: Table,
    ) -> Self {
        Self {
            spin,
            model: BallModel::Spin,
            ..Self::new(state, params, table)
        }
    }

    /// The ball model it follows.
    pub fn model(&self) -> BallModel {
        self.model
    }

    /// Ball parameters.
    pub fn params(&self) -> &BallParams {
        &self.params
    }

    /// Free flight from `s`, spinning at `spin`, for `dt` (no contacts): the
    /// state and the spin after it (the spin is ignored by the no-spin model).
    pub fn fly(&self, s: &BallState, spin: &Vector3<f64>, dt: f64) -> (BallState, Vector3<f64>) {
        match self.model {
            BallModel::NoSpin => (Integrator::Rk4.step(&self.params, s, dt), *spin),
            BallModel::Spin => Integrator::Rk4.step_spin(&self.params, s, spin, dt),
        }
    }

    /// Flight from the current state (and spin) for `dt`: the state only.
    fn fly_on(&self, dt: f64) -> BallState {
        self.fly(&self.state, &self.spin, dt).0
    }

    /// Advances by `dt`, handling every contact inside the step.
    pub fn step(
        &mut self,
        dt: f64,
        racket: Option<&RacketState>,
    ) -> (StepContacts, Option<Vector3<f64>>) {
        let mut contacts = StepContacts::default();
        let mut racket_impulse = None;
        if !self.alive {
            self.state.t += dt;
            return (contacts, None);
        }
        let t_end = self.state.t + dt;
        for _ in 0..4 {
            let remaining = t_end - self.state.t;
            if remaining <= 1e-12 {
                break;
            }
            let (next, next_spin) = self.fly(&self.state, &self.spin, remaining);
            let hit = self.first_contact(&next, remaining, racket);
            match hit {
                None => {
                    (self.state, self.spin) = (next, next_spin);
                    break;
                }
                Some((tau, surface)) => {
                    let (mut at, mut spin) = self.fly(&self.state, &self.spin, tau);
                    let v_in = at.v;
                    let kind = match surface {
                        Surface::Table => {
                            match self.model {
                                BallModel::NoSpin => {
                                    at.v =
                                        ball_model::dynamics::bounce_velocity(&self.params, &at.v);
                                }
                                BallModel::Spin => {
                                    (at.v, spin) = ball_model::dynamics::spin_bounce_velocity(
                                        &self.params,
                                        &at.v,
                                        &spin,
                                    );
                                }
                            }
                            ContactKind::Table
                        }
                        Surface::Floor => {
                            at.v = Vector3::zeros();
                            self.alive = false;
                            ContactKind::Floor
                        }
                        Surface::Net => {
                            // A net ball loses almost everything and drops.
                            at.v = Vector3::new(-0.1 * at.v.x, 0.3 * at.v.y, 0.3 * at.v.z.min(0.0));
                            ContactKind::Net
                        }
                        Surface::Racket { v_racket, normal } => {
                            let kind = self.racket_bounce(&mut at, &v_racket, &normal);
                            racket_impulse = Some((v_in - at.v) * BALL_MASS);
                            kind
                        }
                    };
                    contacts.push(Contact {
                        t: at.t,
                        p: at.p.into(),
                        kind,
                        after: at,
                        spin_after: spin,
                    });
                    (self.state, self.spin) = (at, spin);
                    if !self.alive {
                        self.state.t = t_end;
                        break;
                    }
                }
            }
        }
        (contacts, racket_impulse)
    }

    /// The racket's impact law on `at`: the normal component of the
    /// velocity relative to the racket reversed and scaled by the racket's
    /// restitution, the tangential kept.
    fn racket_bounce(
        &mut self,
        at: &mut BallState,
        v_racket: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> ContactKind {
        let v_in = at.v;
        let rel = at.v - v_racket;
        at.v -= normal * ((1.0 + self.params.racket_restitution) * rel.dot(normal));
        self.last_racket_t = at.t;
        ContactKind::Racket {
            v_in: v_in.into(),
            v_out: at.v.into(),
            v_racket: (*v_racket).into(),
            normal: (*normal).into(),
        }
    }

    /// Strikes the ball where it is now with an ideal racket moving at
    /// `v_racket` with face normal `normal` (the side that meets the ball,
    /// as the planner's normal points: along the velocity change), as
    /// [`Sim`](crate::Sim)'s oracle racket does: the contact, or `None`
    /// when the ball is not in flight, was struck less than the rearm time
    /// ago or does not fly at that face.
    pub fn strike(&mut self, v_racket: &Vector3<f64>, normal: &Vector3<f64>) -> Option<Contact> {
        let n = normal.try_normalize(1e-9)?;
        if !self.alive || self.state.t - self.last_racket_t <= RACKET_REARM {
            return None;
        }
        if (self.state.v - v_racket).dot(&n) >= 0.0 {
            return None;
        }
        let mut at = self.state;
        let kind = self.racket_bounce(&mut at, v_racket, &n);
        self.state = at;
        Some(Contact {
            t: at.t,
            p: at.p.into(),
            kind,
            after: at,
            spin_after: self.spin,
        })
    }

    /// The earliest contact on the way from the current state to `next`.
    fn first_contact(
        &self,
        next: &BallState,
        dt: f64,
        racket: Option<&RacketState>,
    ) -> Option<(f64, Surface)> {
        let s = &self.state;
        let r = self.params.radius;
        let mut best: Option<(f64, Surface)> = None;
        let mut consider = |tau: f64, surface: Surface| {
            if best.is_none_or(|(t, _)| tau < t) {
                best = Some((tau, surface));
            }
        };
        // Table top: the centre descends through z = r over the table.
        if s.p.z >= r && next.p.z < r {
            let tau = self.crossing(dt, |b| b.p.z - r);
            let at = self.fly_on(tau);
            if self.table.contains_xy(at.p.x, at.p.y) {
                consider(tau, Surface::Table);
            }
        }
        let floor = self.table.floor_z() + r;
        if s.p.z >= floor && next.p.z < floor {
            consider(self.crossing(dt, |b| b.p.z - floor), Surface::Floor);
        }
        // Net: a thin sheet up to the net top. The ball meets its face where the
        // centre is r + half thickness from the middle and below the top; above
        // the top it clips the tape when its centre passes the middle less than
        // r above the top (the rounded edge, as `ball_model`'s predictor decides).
        let half_width = 0.5 * self.table.width + self.table.net_overhang;
        let over_net =
            |p: &Vector3<f64>, top: f64| p.z <= top && p.z > -r && p.y.abs() <= half_width;
        let reach = r + NET_HALF_THICKNESS;
        for face in [reach, -reach] {
            let side = (s.p.x - face) * (next.p.x - face);
            // Only the face toward which the ball comes (its own side's face).
            if side <= 0.0 && (s.p.x - face) * face > 0.0 {
                let tau = self.crossing(dt, |b| (b.p.x - face) * face.signum());
                let at = self.fly_on(tau);
                if over_net(&at.p, self.table.net_height) {
                    consider(tau, Surface::Net);
                }
            }
        }
        if s.p.x * next.p.x <= 0.0 && s.p.x != 0.0 {
            let sign = s.p.x.signum();
            let tau = self.crossing(dt, |b| b.p.x * sign);
            let at = self.fly_on(tau);
            if over_net(&at.p, self.table.net_height + r) {
                consider(tau, Surface::Net);
            }
        }
        if let Some(racket) = racket {
            if s.t - self.last_racket_t > RACKET_REARM {
                if let Some(hit) = self.racket_contact(next, dt, racket) {
                    consider(hit.0, hit.1);
                }
            }
        }
        best
    }

    /// Time in [0, dt] where `g` of the flown state crosses zero (g(0) >= 0 > g(dt)), by bisection.
    fn crossing(&self, dt: f64, g: impl Fn(&BallState) -> f64) -> f64 {
        let (mut lo, mut hi) = (0.0, dt);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if g(&self.fly_on(mid)) >= 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    fn racket_contact(
        &self,
        next: &BallState,
        dt: f64,
        racket: &RacketState,
    ) -> Option<(f64, Surface)> {
        let s = &self.state;
        let centre = racket.frame.translation.vector;
        // Cheap reject: farther than anything can travel in a step.
        let travel = (next.p - s.p).norm() + racket.velocity.norm() * dt + racket.radius + 0.1;
        if (s.p - centre).norm() > travel {
            return None;
        }
        // parry casts a disc (cylinder along local y) against the ball on straight lines.
        let disc_pose = racket.frame
            * nalgebra::UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                std::f64::consts::FRAC_PI_2,
            );
        let disc = Cylinder::new(RACKET_HALF_THICKNESS as f32, racket.radius as f32);
        let ball = Ball::new(self.params.radius as f32);
        let ball_pose = Isometry3::translation(s.p.x, s.p.y, s.p.z);
        let ball_vel = (next.p - s.p) / dt;
        let hit = cast_shapes(
            &pose(&disc_pose),
            vec(&racket.velocity),
            &disc,
            &pose(&ball_pose),
            vec(&ball_vel),
            &ball,
            ShapeCastOptions {
                max_time_of_impact: dt as f32,
                stop_at_penetration: true,
                ..ShapeCastOptions::default()
            },
        )
        .ok()??;
        let tau = (hit.time_of_impact as f64).clamp(0.0, dt);
        let at = self.fly_on(tau);
        let face_centre = centre + racket.velocity * tau;
        let contact_point = at.p;
        let v_racket = racket.velocity
            + racket
                .angular_velocity
                .cross(&(contact_point - face_centre));
        let mut normal = racket.frame.rotation * Vector3::z();
        if (at.v - v_racket).dot(&normal) > 0.0 {
            normal = -normal;
        }
        if (at.v - v_racket).dot(&normal) >= 0.0 {
            return None; // separating already
        }
        Some((tau, Surface::Racket { v_racket, normal }))
    }
}

#[derive(Debug, Clone, Copy)]
enum Surface {
    Table,
    Floor,
    Net,
    Racket {
        v_racket: Vector3<f64>,
        normal: Vector3<f64>,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use ball_model::Predictor;

    fn ball(p: [f64; 3], v: [f64; 3]) -> SimBall {
        SimBall::new(
            BallState::new(0.0, p, v),
            BallParams::default(),
            Table::default(),
        )
    }

    #[test]
    fn flight_with_one_bounce_matches_the_predictor() {
        // A serve-like ball: one bounce on our half, then off the end, above the floor at 1 s.
        let start = BallState::new(0.0, [1.0, 0.1, 0.25], [-5.0, -0.3, 1.2]);
        let mut b = ball([1.0, 0.1, 0.25], [-5.0, -0.3, 1.2]);
        let mut bounces = 0;
        for _ in 0..500 {
            let (c, _) = b.step(0.002, None);
            bounces += c.iter().filter(|c| c.kind == ContactKind::Table).count();
        }
        assert_eq!(bounces, 1);
        let p = Predictor::with_params(BallParams::default()).unwrap();
        let fine = ball_model::PredictorSettings {
            dt: 0.0005,
            ..Default::default()
        };
        let p = Predictor::new(*p.params(), *p.table(), fine).unwrap();
        let expected = p.predict_until(&start, 1.0).unwrap();
        assert_eq!(
            expected.bounces.len(),
            1,
            "set-up: the model predicts one bounce"
        );
        let err = (expected.state.p - b.state.p).norm();
        assert!(err < 1e-3, "sim vs predictor after 1 s: {err} m");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, ..Default::default() })]
        /// Serve-like balls: the simulator's ball (RK4 at the 2 ms sim step,
        /// contacts located in the step) against the model's predictor at 0.5 ms.
        #[test]
        fn sim_ball_tracks_the_model(
            x in 1.2..1.6f64, y in -0.3..0.3f64, z in 0.1..0.4f64,
            vx in -7.0..-4.0f64, vy in -0.5..0.5f64, vz in -0.5..1.5f64,
        ) {
            let start = BallState::new(0.0, [x, y, z], [vx, vy, vz]);
            let fine = ball_model::PredictorSettings { dt: 0.0005, ..Default::default() };
            let p = Predictor::new(BallParams::default(), Table::default(), fine).unwrap();
            let expected = p.predict_until(&start, 0.6).unwrap();
            proptest::prop_assume!(expected.stop == ball_model::StopReason::Horizon);
            let mut b = SimBall::new(start, BallParams::default(), Table::default());
            let mut bounces = 0;
            for _ in 0..300 {
                let (c, _) = b.step(0.002, None);
                bounces += c.iter().filter(|c| c.kind == ContactKind::Table).count();
            }
            proptest::prop_assert_eq!(bounces, expected.bounces.len());
            let err = (b.state.p - expected.state.p).norm();
            proptest::prop_assert!(err < 1e-4, "{} m after 0.6 s", err);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, ..Default::default() })]
        /// The same for spinning balls of the spin model: Magnus flight and the
        /// friction bounce, against the spin model's prediction (which also
        /// carries the spin through the bounce).
        #[test]
        fn spinning_sim_ball_tracks_the_spin_model(
            x in 1.2..1.6f64, y in -0.3..0.3f64, z in 0.1..0.4f64,
            vx in -7.0..-4.0f64, vy in -0.5..0.5f64, vz in -0.5..1.5f64,
            wx in -100.0..100.0f64, wy in -300.0..300.0f64, wz in -150.0..150.0f64,
        ) {
            let start = BallState::new(0.0, [x, y, z], [vx, vy, vz]);
            let w = Vector3::new(wx, wy, wz);
            let fine = ball_model::PredictorSettings { dt: 0.0005, ..ball_model::PredictorSettings::spin() };
            let p = Predictor::new(BallParams::default(), Table::default(), fine).unwrap();
            let expected = p.predict_to_plane_spin(&start, &w, -3.0).unwrap();
            let mut b = SimBall::spinning(start, w, BallParams::default(), Table::default());
            let mut bounces = 0;
            let steps = (expected.state.t / 0.002).floor() as usize;
            proptest::prop_assume!(steps > 10 && expected.stop == ball_model::StopReason::ReachedPlane);
            for _ in 0..steps {
                let (c, _) = b.step(0.002, None);
                bounces += c.iter().filter(|c| c.kind == ContactKind::Table).count();
            }
            // Fly the rest of the way to the prediction's time, then compare.
            let (last, spin) = b.fly(&b.state, &b.spin, expected.state.t - b.state.t);
            proptest::prop_assert_eq!(bounces, expected.bounces.len());
            let err = (last.p - expected.state.p).norm();
            proptest::prop_assert!(err < 2e-4, "{} m at the plane", err);
            proptest::prop_assert!((spin - expected.spin).norm() < 1e-6 * (1.0 + spin.norm()));
        }
    }

    #[test]
    fn the_net_stops_low_balls_and_lets_high_ones_pass() {
        for (z, hits) in [(0.10, true), (0.16, true), (0.18, false), (0.30, false)] {
            let params = BallParams {
                gravity: 0.0,
                drag_k: 0.0,
                ..BallParams::default()
            };
            let mut b = SimBall::new(
                BallState::new(0.0, [0.5, 0.0, z], [-5.0, 0.0, 0.0]),
                params,
                Table::default(),
            );
            let mut net = None;
            for _ in 0..100 {
                let (c, _) = b.step(0.002, None);
                net = net.or(c.iter().find(|c| c.kind == ContactKind::Net).copied());
            }
            assert_eq!(net.is_some(), hits, "z = {z}");
            if let Some(c) = net {
                assert!(
                    c.p[0] > 0.0 && b.state.p.x > -0.05,
                    "stays on the side it came from: {:?}",
                    b.state.p
                );
            }
        }
    }

    #[test]
    fn racket_reflects_with_restitution() {
        // Racket face normal +x at x = 0.5, still; ball flying +x at 5 m/s, no gravity.
        let params = BallParams {
            gravity: 0.0,
            drag_k: 0.0,
            ..BallParams::default()
        };
        let mut b = SimBall::new(
            BallState::new(0.0, [0.0, 0.0, 0.5], [5.0, 0.0, 0.0]),
            params,
            Table::default(),
        );
        let frame = Isometry3::from_parts(
            nalgebra::Translation3::new(0.5, 0.0, 0.5),
            nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &-Vector3::x()).unwrap(),
        );
        let racket = RacketState {
            frame,
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            radius: 0.075,
        };
        let mut out = None;
        for _ in 0..100 {
            let (c, _) = b.step(0.002, Some(&racket));
            for c in c.iter() {
                if let ContactKind::Racket { v_out, .. } = c.kind {
                    out = Some((c.p, v_out));
                }
            }
        }
        let (p, v) = out.expect("racket contact");
        assert!((p[0] - (0.5 - 0.005 - 0.02)).abs() < 1e-3, "{p:?}");
        assert!((v[0] + 0.85 * 5.0).abs() < 1e-6, "{v:?}");
    }
}
