//! The ball game around the robot: a launcher that serves to a point on our
//! hit plane, HITTER's 26-ball protocol, a scripted opponent and a referee.

use crate::ball::{Contact, ContactKind};
use ball_model::{
    BallModel, BallParams, BallState, Predictor, PredictorSettings, StopReason, Table,
};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Why a serve could not be aimed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AimError {
    /// No launch direction at this speed reaches the point with one bounce on our half.
    #[error("no serve at {speed} m/s from {from:?} reaches (y, z) = {target:?} on x = {plane_x} after one bounce on our half (closest miss {miss:.3} m)")]
    Unreachable {
        /// Launch point.
        from: [f64; 3],
        /// Wanted (y, z) on the plane.
        target: [f64; 2],
        /// The plane.
        plane_x: f64,
        /// Launch speed, m/s.
        speed: f64,
        /// Distance of the best attempt from the target, m.
        miss: f64,
    },
    /// The launcher's settings cannot be served.
    #[error("launcher: {0}")]
    Config(String),
}

/// The largest serve spin a launcher draws, rad/s (about 160 rev/s).
pub const MAX_SPIN: f64 = 1000.0;

/// The most serves one protocol session plays (about 3 hours simulated; a
/// count from the command line is refused above it, not allocated).
pub const MAX_SERVES: usize = 10_000;

/// The ball a launcher aims: the laws that fly it and, for the spin model,
/// its spin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AimedBall {
    pub params: BallParams,
    pub table: Table,
    /// `None`: HITTER's no-spin model; `Some(ω)`: the spin model (Magnus
    /// flight, friction bounce) spinning at ω, rad/s, table frame.
    pub spin: Option<Vector3<f64>>,
}

impl AimedBall {
    /// A ball of the no-spin model.
    pub fn no_spin(params: BallParams, table: Table) -> Self {
        Self {
            params,
            table,
            spin: None,
        }
    }
}

/// What happens to the ball from a launch state: plane crossing (y, z) and the bounces.
fn shoot(
    predictor: &Predictor,
    spin: Option<&Vector3<f64>>,
    start: &BallState,
    plane_x: f64,
) -> Option<([f64; 2], usize, f64)> {
    let p = match spin {
        None => predictor.predict_to_plane(start, plane_x),
        Some(w) => predictor.predict_to_plane_spin(start, w, plane_x),
    }
    .ok()?;
    if p.stop != StopReason::ReachedPlane {
        return None;
    }
    let bounces = p.bounces.as_slice();
    let first_x = bounces.first().map_or(f64::NAN, |b| b.p.x);
    Some(([p.state.p.y, p.state.p.z], bounces.len(), first_x))
}

/// The launch velocity at `speed` from `from` that crosses `x = plane_x` at
/// `target` = (y, z) after exactly one bounce on the receiving half (the half
/// the plane is on). Newton iterations on (vy, vz) with a finite-difference
/// Jacobian over `ball_model`'s prediction of the ball's model (for a
/// spinning ball, the spin stays the same while the aim changes).
pub fn aim(
    ball: &AimedBall,
    from: [f64; 3],
    target: [f64; 2],
    plane_x: f64,
    speed: f64,
) -> Result<BallState, AimError> {
    let settings = PredictorSettings {
        dt: 0.005,
        residual_accel_gain: 0.0,
        ..PredictorSettings::default()
    };
    let table = &ball.table;
    let predictor = Predictor::new(ball.params, *table, settings).expect("validated params");
    let dir = (plane_x - from[0]).signum();
    let state = |vy: f64, vz: f64| {
        let vx2 = speed * speed - vy * vy - vz * vz;
        (vx2 > 0.0).then(|| BallState::new(0.0, from, [dir * vx2.sqrt(), vy, vz]))
    };
    let receiving_half = |x: f64| x * plane_x > 0.0 && x.abs() <= 0.5 * table.length;
    // (y, z) miss of a launch, when it is a legal serve (one bounce on the receiving half).
    let attempt = |v: [f64; 2]| -> Option<([f64; 2], f64)> {
        let s0 = state(v[0], v[1])?;
        let (hit, bounces, bx) = shoot(&predictor, ball.spin.as_ref(), &s0, plane_x)?;
        if bounces != 1 || !receiving_half(bx) {
            return None;
        }
        let err = [hit[0] - target[0], hit[1] - target[1]];
        Some((err, err[0].hypot(err[1])))
    };
    // Coarse grid over (vy, vz) for a legal serve near the target, then Newton.
    let flight = (plane_x - from[0]).abs() / speed;
    let vy0 = (target[0] - from[1]) / flight;
    let mut best: Option<([f64; 2], f64)> = None;
    for i in -10..=10 {
        for k in -40..=40 {
            let v = [vy0 + 0.1 * i as f64, 0.1 * k as f64];
            if let Some((_, miss)) = attempt(v) {
                if best.is_none_or(|(_, m)| miss < m) {
                    best = Some((v, miss));
                }
            }
        }
    }
    let mut best_miss = best.map_or(f64::INFINITY, |b| b.1);
    if let Some((mut v, _)) = best {
        for _ in 0..30 {
            let Some((err, miss)) = attempt(v) else { break };
            best_miss = best_miss.min(miss);
            if miss < 1e-4 {
                return Ok(state(v[0], v[1]).expect("checked by attempt"));
            }
            let h = 1e-5;
            let mut jac = [[0.0; 2]; 2];
            for k in 0..2 {
                let mut vk = v;
                vk[k] += h;
                let Some((ek, _)) = attempt(vk) else { break };
                jac[0][k] = (ek[0] - err[0]) / h;
                jac[1][k] = (ek[1] - err[1]) / h;
            }
            let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
            if det.abs() < 1e-12 {
                break;
            }
            let step = [
                (jac[1][1] * err[0] - jac[0][1] * err[1]) / det,
                (-jac[1][0] * err[0] + jac[0][0] * err[1]) / det,
            ];
            // Halve the step until the serve stays legal and the miss shrinks.
            let mut alpha = 1.0;
            loop {
                let trial = [v[0] - alpha * step[0], v[1] - alpha * step[1]];
                if attempt(trial).is_some_and(|(_, m)| m < miss) {
                    v = trial;
                    break;
                }
                alpha *= 0.5;
                if alpha < 1e-3 {
                    break;
                }
            }
            if alpha < 1e-3 {
                break;
            }
        }
    }
    Err(AimError::Unreachable {
        from,
        target,
        plane_x,
        speed,
        miss: best_miss,
    })
}

/// Like [`aim`], trying `preferred` first and then speeds across `range`
/// nearest first (0.25 m/s apart): lobs to a high point of the plane need a
/// slower ball than flat shots to a low one.
pub fn aim_in_range(
    ball: &AimedBall,
    from: [f64; 3],
    target: [f64; 2],
    plane_x: f64,
    preferred: f64,
    range: [f64; 2],
) -> Result<BallState, AimError> {
    let mut speeds: Vec<f64> = std::iter::once(preferred)
        .chain(
            (0..)
                .map(|i| range[0] + 0.25 * i as f64)
                .take_while(|s| *s <= range[1]),
        )
        .collect();
    speeds[1..].sort_by(|a, b| (a - preferred).abs().total_cmp(&(b - preferred).abs()));
    let mut last = None;
    for speed in speeds {
        match aim(ball, from, target, plane_x, speed) {
            Ok(s) => return Ok(s),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least the preferred speed was tried"))
}

/// Launcher settings (HITTER's protocol by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LauncherConfig {
    /// Launch point on the opponent's side, table frame, m.
    pub position: [f64; 3],
    /// Launch speed range, m/s: each serve draws a preferred speed uniformly
    /// and uses the nearest speed in the range that reaches its target.
    pub speed: [f64; 2],
    /// Our hit plane, x, m.
    pub hit_plane_x: f64,
    /// Target region on the hit plane: y range, m.
    pub y_range: [f64; 2],
    /// Target region: z range (ball centre above the table top), m.
    pub z_range: [f64; 2],
    /// Block size of the grid over the region, m.
    pub block: f64,
    /// Topspin range, rad/s (negative: backspin): each serve draws one
    /// uniformly, about the horizontal axis across its flight (`ẑ × d`, `d`
    /// the launch direction along x). Needs the spin ball model unless 0.
    pub topspin: [f64; 2],
    /// Sidespin range, rad/s, about +z, drawn the same way.
    pub sidespin: [f64; 2],
}

impl LauncherConfig {
    /// True when its serves spin.
    pub fn spins(&self) -> bool {
        self.topspin != [0.0; 2] || self.sidespin != [0.0; 2]
    }

    fn check_spin(&self, model: BallModel) -> Result<(), AimError> {
        for (name, r) in [("topspin", self.topspin), ("sidespin", self.sidespin)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return Err(AimError::Config(format!(
                    "{name} range {r:?} is not [low, high]"
                )));
            }
            // Beyond any serve (the fastest spin ~150 rev/s): --topspin
            // 1e308,1e308 searched 23 s before "closest miss inf m".
            if r[0].abs().max(r[1].abs()) > MAX_SPIN {
                return Err(AimError::Config(format!(
                    "{name} range {r:?} rad/s: at most {MAX_SPIN} rad/s either way"
                )));
            }
        }
        if self.spins() && model == BallModel::NoSpin {
            return Err(AimError::Config(format!(
                "topspin {:?} / sidespin {:?} rad/s need the spin ball model",
                self.topspin, self.sidespin
            )));
        }
        Ok(())
    }
}

impl Default for LauncherConfig {
    fn default() -> Self {
        Self {
            position: [1.6, 0.0, 0.15],
            speed: [3.5, 7.0],
            hit_plane_x: -1.37,
            // HITTER: a 1.2 m x 0.6 m region of the hit plane in 0.2 m blocks.
            y_range: [-0.6, 0.6],
            z_range: [0.15, 0.75],
            block: 0.2,
            topspin: [0.0; 2],
            sidespin: [0.0; 2],
        }
    }
}

/// One planned serve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Serve {
    /// Ball number from 0.
    pub index: usize,
    /// Target (y, z) on the hit plane, m.
    pub target: [f64; 2],
    /// Grid block (column along y, row along z).
    pub block: [usize; 2],
    /// Launch speed, m/s.
    pub speed: f64,
    /// Launch state (t = 0).
    pub launch: BallState,
    /// Spin at launch, rad/s, table frame (zero without spin).
    pub spin: Vector3<f64>,
}

/// HITTER's protocol: `n` balls spread over the hit-plane grid, every block
/// once before any repeats, a uniform point inside each block, seeded; each
/// serve aimed with `model` (the simulated ball's) and spinning as the
/// launcher says. Without spin the serves do not depend on the draws of the
/// spin ranges (none are made).
pub fn protocol(
    config: &LauncherConfig,
    params: &BallParams,
    table: &Table,
    model: BallModel,
    n: usize,
    seed: u64,
) -> Result<Vec<Serve>, AimError> {
    if n == 0 || n > MAX_SERVES {
        return Err(AimError::Config(format!(
            "{n} serves: a session serves 1 to {MAX_SERVES} balls"
        )));
    }
    config.check_spin(model)?;
    let mut rng = StdRng::seed_from_u64(seed ^ 0x6c61_756e_6368);
    let cols = ((config.y_range[1] - config.y_range[0]) / config.block)
        .round()
        .max(1.0) as usize;
    let rows = ((config.z_range[1] - config.z_range[0]) / config.block)
        .round()
        .max(1.0) as usize;
    let blocks = cols * rows;
    let mut order: Vec<usize> = (0..blocks).collect();
    let mut serves = Vec::with_capacity(n);
    for index in 0..n {
        if index % blocks == 0 {
            // A fresh random order of the blocks for every round over the grid.
            for i in (1..blocks).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
        }
        let b = order[index % blocks];
        let block = [b % cols, b / cols];
        let y = config.y_range[0] + (block[0] as f64 + rng.random::<f64>()) * config.block;
        let z = config.z_range[0] + (block[1] as f64 + rng.random::<f64>()) * config.block;
        let preferred = rng.random_range(config.speed[0]..=config.speed[1]);
        let (launch, spin) = spun_serve(config, params, table, model, [y, z], preferred, &mut rng)?;
        serves.push(Serve {
            index,
            target: [y, z],
            block,
            speed: launch.v.norm(),
            launch,
            spin,
        });
    }
    Ok(serves)
}

/// Spin draws per serve before a target that no drawn spin reaches is an error
/// (a launcher with strong topspin cannot lob to the top of the plane).
const SPIN_DRAWS: usize = 20;

/// One serve to `target` with a spin drawn from the launcher's ranges, drawn
/// again while no speed in range reaches the target with it. Without spin
/// ranges nothing is drawn.
fn spun_serve(
    config: &LauncherConfig,
    params: &BallParams,
    table: &Table,
    model: BallModel,
    target: [f64; 2],
    preferred: f64,
    rng: &mut StdRng,
) -> Result<(BallState, Vector3<f64>), AimError> {
    let mut draw = |r: [f64; 2]| {
        if r[0] == r[1] {
            r[0]
        } else {
            rng.random_range(r[0]..=r[1])
        }
    };
    let d = (config.hit_plane_x - config.position[0]).signum();
    let mut last = None;
    for _ in 0..if config.spins() { SPIN_DRAWS } else { 1 } {
        let (topspin, sidespin) = (draw(config.topspin), draw(config.sidespin));
        let spin = Vector3::new(0.0, d * topspin, sidespin);
        let ball = AimedBall {
            params: *params,
            table: *table,
            spin: (model == BallModel::Spin).then_some(spin),
        };
        let at = config.position;
        match aim_in_range(
            &ball,
            at,
            target,
            config.hit_plane_x,
            preferred,
            config.speed,
        ) {
            Ok(launch) => return Ok((launch, spin)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.expect("at least one draw"))
}

/// The referee's verdict on one ball.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The racket never touched it.
    Missed,
    /// Touched, but it did not land on the opponent's half.
    HitNotReturned,
    /// Crossed the net and landed on the opponent's half.
    Returned,
}

impl Outcome {
    /// Name as printed.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Missed => "missed",
            Outcome::HitNotReturned => "hit_not_returned",
            Outcome::Returned => "returned",
        }
    }
}

/// Why the referee decided as it did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VerdictReason {
    /// Unhit, it bounced on the opponent's half (a serve that came back).
    BouncedOnTheirHalf,
    /// Hit, it landed on the opponent's half: returned.
    LandedOnTheirHalf,
    /// Hit, it bounced on our own half.
    LandedOnOurHalf,
    /// Hit into the net.
    Net,
    /// Hit, it reached the floor without touching the table.
    Out,
    /// Unhit, it reached the floor.
    Floor,
    /// Still in the air when the ball's time was up.
    Timeout,
}

impl VerdictReason {
    /// The words reports print (and the JSON carries).
    pub fn as_str(self) -> &'static str {
        match self {
            VerdictReason::BouncedOnTheirHalf => "bounced on the opponent's half",
            VerdictReason::LandedOnTheirHalf => "landed on the opponent's half",
            VerdictReason::LandedOnOurHalf => "landed on our half",
            VerdictReason::Net => "net",
            VerdictReason::Out => "out",
            VerdictReason::Floor => "floor",
            VerdictReason::Timeout => "timeout",
        }
    }
}

impl std::fmt::Display for VerdictReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for VerdictReason {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// Follows one ball from the serve (or the opponent's shot) and decides.
#[derive(Debug, Clone, Default)]
pub struct Referee {
    hit: bool,
    verdict: Option<(Outcome, VerdictReason)>,
}

impl Referee {
    /// A referee for a new ball coming to our side.
    pub fn new() -> Self {
        Self::default()
    }

    /// The verdict and its reason, once decided.
    pub fn verdict(&self) -> Option<(Outcome, VerdictReason)> {
        self.verdict
    }

    /// True once the racket has touched the ball.
    pub fn was_hit(&self) -> bool {
        self.hit
    }

    /// Feeds one contact (in time order).
    pub fn contact(&mut self, c: &Contact) {
        if self.verdict.is_some() {
            return;
        }
        let x = c.p[0];
        self.verdict = match (c.kind, self.hit) {
            (ContactKind::Racket { .. }, false) => {
                self.hit = true;
                None
            }
            (ContactKind::Racket { .. }, true) => None, // a second touch of one swing
            (ContactKind::Table, false) if x > 0.0 => {
                Some((Outcome::Missed, VerdictReason::BouncedOnTheirHalf))
            }
            (ContactKind::Table, false) => None, // the serve's bounce on our half
            (ContactKind::Table, true) if x > 0.0 => {
                Some((Outcome::Returned, VerdictReason::LandedOnTheirHalf))
            }
            (ContactKind::Table, true) => {
                Some((Outcome::HitNotReturned, VerdictReason::LandedOnOurHalf))
            }
            (ContactKind::Net, true) => Some((Outcome::HitNotReturned, VerdictReason::Net)),
            (ContactKind::Net, false) => None,
            (ContactKind::Floor, true) => Some((Outcome::HitNotReturned, VerdictReason::Out)),
            (ContactKind::Floor, false) => Some((Outcome::Missed, VerdictReason::Floor)),
        };
    }

    /// Decides a ball that is still in the air when its time is up.
    pub fn time_up(&mut self) -> (Outcome, VerdictReason) {
        *self.verdict.get_or_insert(if self.hit {
            (Outcome::HitNotReturned, VerdictReason::Timeout)
        } else {
            (Outcome::Missed, VerdictReason::Timeout)
        })
    }
}

/// Scripted opponent settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpponentConfig {
    /// The opponent strikes when the ball, after bouncing on its half, reaches this x, m.
    pub strike_x: f64,
    /// Return speed range, m/s.
    pub speed: [f64; 2],
    /// Where it aims on our hit plane (same region as the launcher).
    pub launcher: LauncherConfig,
}

impl Default for OpponentConfig {
    fn default() -> Self {
        Self {
            strike_x: 1.5,
            speed: [4.5, 6.0],
            launcher: LauncherConfig::default(),
        }
    }
}

/// A scripted opponent: returns every ball that bounced on its half with a
/// spin-free shot aimed at a random point of our hit plane. It misses only
/// a ball from which no shot in its speed range reaches any of the points
/// it draws.
#[derive(Debug, Clone)]
pub struct Opponent {
    config: OpponentConfig,
    params: BallParams,
    table: Table,
    rng: StdRng,
    bounced_on_its_half: bool,
}

impl Opponent {
    /// A seeded opponent.
    pub fn new(config: OpponentConfig, params: BallParams, table: Table, seed: u64) -> Self {
        Self {
            config,
            params,
            table,
            rng: StdRng::seed_from_u64(seed ^ 0x6f70_706f),
            bounced_on_its_half: false,
        }
    }

    /// Notes a contact (a bounce on its half arms the strike; a racket touch disarms it).
    pub fn contact(&mut self, c: &Contact) {
        match c.kind {
            ContactKind::Table if c.p[0] > 0.0 => self.bounced_on_its_half = true,
            ContactKind::Racket { .. } => self.bounced_on_its_half = false,
            _ => {}
        }
    }

    /// Given the ball now, the ball after the opponent's stroke, when it strikes.
    pub fn maybe_strike(&mut self, ball: &BallState) -> Option<BallState> {
        if !(self.bounced_on_its_half && ball.v.x > 0.0 && ball.p.x >= self.config.strike_x) {
            return None;
        }
        self.bounced_on_its_half = false;
        let l = self.config.launcher;
        let ball_model = AimedBall::no_spin(self.params, self.table);
        let from: [f64; 3] = ball.p.into();
        let mut drawn = [([0.0; 2], 0.0); Self::DRAWS];
        for d in &mut drawn {
            let y = self.rng.random_range(l.y_range[0]..=l.y_range[1]);
            let z = self.rng.random_range(l.z_range[0]..=l.z_range[1]);
            let speed = self
                .rng
                .random_range(self.config.speed[0]..=self.config.speed[1]);
            *d = ([y, z], speed);
            if let Ok(s) = aim(&ball_model, from, [y, z], l.hit_plane_x, speed) {
                return Some(BallState { t: ball.t, ..s });
            }
        }
        self.any_speed(ball, &drawn)
    }

    /// When no drawn speed reaches its point: the same points at any speed
    /// of the range. Eight unreachable draws in a row are rare (from a
    /// typical return, none in 200 seeds), but over a long rally they ended
    /// 12 of 40 rallies against the oracle racket's exact returns.
    fn any_speed(&self, ball: &BallState, drawn: &[([f64; 2], f64)]) -> Option<BallState> {
        let ball_model = AimedBall::no_spin(self.params, self.table);
        let plane_x = self.config.launcher.hit_plane_x;
        drawn.iter().find_map(|&(target, speed)| {
            aim_in_range(
                &ball_model,
                ball.p.into(),
                target,
                plane_x,
                speed,
                self.config.speed,
            )
            .ok()
            .map(|s| BallState { t: ball.t, ..s })
        })
    }

    /// Points and speeds drawn per stroke before the range is searched.
    const DRAWS: usize = 8;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aimed_serves_cross_the_plane_at_the_target() {
        let params = BallParams::default();
        let table = Table::default();
        let predictor = Predictor::with_params(params).unwrap();
        for (y, z, speed) in [
            (0.0, 0.3, 5.0),
            (-0.5, 0.7, 6.5),
            (0.55, 0.2, 5.5),
            (-0.3, 0.5, 6.0),
        ] {
            let s = aim_in_range(
                &AimedBall::no_spin(params, table),
                [1.6, 0.0, 0.15],
                [y, z],
                -1.37,
                speed,
                [3.5, 7.0],
            )
            .unwrap();
            let p = predictor.predict_to_plane(&s, -1.37).unwrap();
            assert_eq!(p.bounces.len(), 1);
            assert!(p.bounces.as_slice()[0].p.x < 0.0);
            assert!(
                (p.state.p.y - y).abs() < 1e-3 && (p.state.p.z - z).abs() < 1e-3,
                "{:?}",
                p.state.p
            );
        }
    }

    #[test]
    fn unreachable_targets_are_reported() {
        let err = aim(
            &AimedBall::no_spin(BallParams::default(), Table::default()),
            [1.6, 0.0, 0.15],
            [0.0, 3.0],
            -1.37,
            3.0,
        );
        assert!(matches!(err, Err(AimError::Unreachable { .. })), "{err:?}");
    }

    #[test]
    fn protocol_covers_every_block_before_repeating() {
        let serves = protocol(
            &LauncherConfig::default(),
            &BallParams::default(),
            &Table::default(),
            BallModel::NoSpin,
            26,
            1,
        )
        .unwrap();
        assert_eq!(serves.len(), 26);
        let mut seen = std::collections::HashSet::new();
        for s in &serves[..18] {
            assert!(
                seen.insert(s.block),
                "block {:?} twice in the first round",
                s.block
            );
        }
        for s in &serves {
            let c = LauncherConfig::default();
            assert!(s.target[0] >= c.y_range[0] && s.target[0] <= c.y_range[1]);
            assert!(s.target[1] >= c.z_range[0] && s.target[1] <= c.z_range[1]);
        }
        let again = protocol(
            &LauncherConfig::default(),
            &BallParams::default(),
            &Table::default(),
            BallModel::NoSpin,
            26,
            1,
        )
        .unwrap();
        assert_eq!(serves, again);
    }

    #[test]
    fn the_opponent_returns_a_ball_onto_our_hit_plane() {
        let params = BallParams::default();
        let table = Table::default();
        let mut opponent = Opponent::new(OpponentConfig::default(), params, table, 3);
        // Our return: it bounced on the opponent's half and rises past their strike line.
        opponent.contact(&contact(ContactKind::Table, 0.9));
        let ball = BallState::new(2.0, [1.55, 0.1, 0.25], [4.0, 0.2, 1.0]);
        let shot = opponent.maybe_strike(&ball).expect("a return");
        assert_eq!(shot.t, 2.0);
        assert!(shot.v.x < 0.0);
        let p = Predictor::with_params(params)
            .unwrap()
            .predict_to_plane(&shot, -1.37)
            .unwrap();
        assert!(p.reached_plane() && p.bounces.len() == 1 && p.bounces.as_slice()[0].p.x < 0.0);
        let c = OpponentConfig::default().launcher;
        assert!(p.state.p.y >= c.y_range[0] - 1e-3 && p.state.p.y <= c.y_range[1] + 1e-3);
        // Disarmed until the next bounce on its half.
        assert!(opponent.maybe_strike(&ball).is_none());
    }

    #[test]
    fn the_opponent_returns_a_ball_that_none_of_its_drawn_speeds_reaches() {
        // Where the scripted opponent missed in the oracle racket's rally of
        // seed 1: our return at its strike line and its eight draws (points
        // on our hit plane, speeds), each unreachable at its own speed.
        let params = BallParams::default();
        let table = Table::default();
        let ball = BallState::new(
            1.0,
            [
                1.504_944_657_282_624,
                0.223_496_879_642_411_1,
                0.358_042_223_299_161_74,
            ],
            [
                2.793_338_555_106_230_6,
                0.715_675_394_386_324,
                -0.197_929_978_014_96,
            ],
        );
        let drawn = [
            ([-0.039_040_75, 0.193_699_25], 5.487_852_73),
            ([0.162_964_48, 0.727_589_09], 5.644_934_44),
            ([0.112_027_59, 0.619_610_72], 5.886_750_91),
            ([0.529_884_43, 0.603_825_78], 4.573_165_68),
            ([0.125_443_51, 0.603_755_25], 4.742_319_73),
            ([-0.550_139_47, 0.563_591_63], 5.907_313_40),
            ([0.131_660_15, 0.737_010_34], 5.599_066_48),
            ([-0.546_537_18, 0.704_533_27], 4.955_838_55),
        ];
        let c = OpponentConfig::default();
        let aimed = AimedBall::no_spin(params, table);
        for (target, speed) in drawn {
            let e = aim(&aimed, ball.p.into(), target, -1.37, speed);
            assert!(
                matches!(e, Err(AimError::Unreachable { .. })),
                "{target:?} {speed}"
            );
        }
        let opponent = Opponent::new(c, params, table, 0);
        let shot = opponent
            .any_speed(&ball, &drawn)
            .expect("a return at another speed");
        assert_eq!(shot.t, 1.0);
        let speed = shot.v.norm();
        assert!(
            speed >= c.speed[0] - 1e-9 && speed <= c.speed[1] + 1e-9,
            "{speed} m/s"
        );
        let p = Predictor::with_params(params)
            .unwrap()
            .predict_to_plane(&shot, -1.37)
            .unwrap();
        assert!(p.reached_plane() && p.bounces.len() == 1 && p.bounces.as_slice()[0].p.x < 0.0);
        // It reaches one of the drawn points.
        let hit = [p.state.p.y, p.state.p.z];
        let near = |t: [f64; 2]| (t[0] - hit[0]).hypot(t[1] - hit[1]) < 0.01;
        assert!(drawn.iter().any(|&(t, _)| near(t)), "crossed at {hit:?}");
    }

    fn contact(kind: ContactKind, x: f64) -> Contact {
        Contact {
            t: 0.0,
            p: [x, 0.0, 0.02],
            kind,
            after: BallState::new(0.0, [x, 0.0, 0.02], [0.0; 3]),
            spin_after: Vector3::zeros(),
        }
    }

    #[test]
    fn referee_labels() {
        let racket = ContactKind::Racket {
            v_in: [0.0; 3],
            v_out: [0.0; 3],
            v_racket: [0.0; 3],
            normal: [1.0, 0.0, 0.0],
        };
        let cases: [(&[(ContactKind, f64)], Outcome); 5] = [
            (
                &[
                    (ContactKind::Table, -0.5),
                    (racket, -1.4),
                    (ContactKind::Table, 0.8),
                ],
                Outcome::Returned,
            ),
            (
                &[
                    (ContactKind::Table, -0.5),
                    (racket, -1.4),
                    (ContactKind::Net, 0.0),
                ],
                Outcome::HitNotReturned,
            ),
            (
                &[
                    (ContactKind::Table, -0.5),
                    (racket, -1.4),
                    (ContactKind::Floor, 2.0),
                ],
                Outcome::HitNotReturned,
            ),
            (
                &[(ContactKind::Table, -0.5), (ContactKind::Floor, -2.0)],
                Outcome::Missed,
            ),
            (
                &[
                    (ContactKind::Table, -0.5),
                    (racket, -1.4),
                    (ContactKind::Table, -0.3),
                ],
                Outcome::HitNotReturned,
            ),
        ];
        for (events, expected) in cases {
            let mut r = Referee::new();
            for (kind, x) in events {
                r.contact(&contact(*kind, *x));
            }
            assert_eq!(r.verdict().map(|v| v.0), Some(expected), "{events:?}");
        }
        assert_eq!(Referee::new().time_up().0, Outcome::Missed);
    }
}
