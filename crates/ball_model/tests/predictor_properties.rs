//! Property tests of the predictor against closed-form drag-free flight, and
//! physical sanity with drag.
//!
//! Expectations: with `drag_k = 0`, RK4 integrates the parabola exactly, so the
//! located plane crossing and bounce times must equal the analytic ones to
//! < 1e-9 s whatever the step; with drag, mechanical energy per unit mass
//! (`|v|²/2 + g z`) never increases in flight or at a bounce (Ch, Cv ≤ 1); and
//! HITTER's forward Euler converges to the RK4 answer as its step shrinks.

use ball_model::{
    BallParams, BallState, Integrator, Predictor, PredictorSettings, StopReason, Table,
};
use proptest::prelude::*;

fn predictor(params: BallParams, integrator: Integrator, dt: f64) -> Predictor {
    let settings = PredictorSettings {
        integrator,
        dt,
        ..Default::default()
    };
    Predictor::new(params, Table::default(), settings).unwrap()
}

/// Analytic drag-free flight to the plane with table bounces: (t_cross, z, bounce times).
fn analytic(
    params: &BallParams,
    table: &Table,
    s: &BallState,
    plane_x: f64,
) -> Option<(f64, f64, Vec<f64>)> {
    let g = params.gravity;
    let r = params.radius;
    let (mut t, mut p, mut v) = (s.t, s.p, s.v);
    let mut bounces = vec![];
    for _ in 0..4 {
        let t_plane = (plane_x - p.x) / v.x;
        // z(t) = p.z + v.z t - g t²/2 = r, descending root.
        let disc = v.z * v.z + 2.0 * g * (p.z - r);
        let t_table = if disc >= 0.0 && v.z + disc.sqrt() > 0.0 {
            (v.z + disc.sqrt()) / g
        } else {
            f64::INFINITY
        };
        let at_table = p + v * t_table;
        let bounce =
            t_table.is_finite() && table.contains_xy(at_table.x, at_table.y) && t_table < t_plane;
        if !bounce {
            let z = p.z + v.z * t_plane - 0.5 * g * t_plane * t_plane;
            return (z > -table.height).then_some((t + t_plane, z, bounces));
        }
        t += t_table;
        p = at_table;
        p.z = r;
        let vz = v.z - g * t_table;
        v = nalgebra::Vector3::new(
            params.restitution_h * v.x,
            params.restitution_h * v.y,
            -params.restitution_v * vz,
        );
        bounces.push(t);
    }
    None
}

fn incoming() -> impl Strategy<Value = (BallState, f64)> {
    (
        -0.6f64..-0.05,
        -0.5f64..0.5,
        0.05f64..0.5,
        -7.0f64..-2.0,
        -1.0f64..1.0,
        -2.0f64..2.0,
        -1.37f64..-0.8,
        0.0f64..10.0,
    )
        .prop_map(|(x, y, z, vx, vy, vz, plane, t0)| {
            (BallState::new(t0, [x, y, z], [vx, vy, vz]), plane)
        })
}

/// Balls that bounce well inside the table (no grazing of an edge, where the
/// bounce count is discontinuous in the initial state).
fn central() -> impl Strategy<Value = (BallState, f64)> {
    (
        -0.6f64..-0.05,
        -0.3f64..0.3,
        0.1f64..0.5,
        -7.0f64..-3.0,
        -0.3f64..0.3,
        -1.0f64..2.0,
        -1.37f64..-1.0,
    )
        .prop_map(|(x, y, z, vx, vy, vz, plane)| {
            (BallState::new(0.0, [x, y, z], [vx, vy, vz]), plane)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn rk4_event_times_match_the_analytic_drag_free_flight((s, plane) in incoming(), dt in 0.001f64..0.05) {
        let params = BallParams { drag_k: 0.0, ..Default::default() };
        let pred = predictor(params, Integrator::Rk4, dt);
        let Some((t_ref, z_ref, bounces_ref)) = analytic(&params, pred.table(), &s, plane) else {
            return Ok(());
        };
        let out = pred.predict_to_plane(&s, plane).unwrap();
        prop_assert_eq!(out.stop, StopReason::ReachedPlane);
        prop_assert!((out.state.t - t_ref).abs() < 1e-9, "crossing {} vs {}", out.state.t, t_ref);
        prop_assert!((out.state.p.z - z_ref).abs() < 1e-8);
        prop_assert!((out.state.p.x - plane).abs() < 1e-9);
        prop_assert_eq!(out.bounces.len(), bounces_ref.len());
        for (b, t) in out.bounces.as_slice().iter().zip(&bounces_ref) {
            prop_assert!((b.t - t).abs() < 1e-9, "bounce {} vs {}", b.t, t);
        }
    }

    #[test]
    fn energy_never_increases_with_drag((s, _) in incoming(), k in 0.0f64..0.3) {
        let params = BallParams { drag_k: k, ..Default::default() };
        let pred = predictor(params, Integrator::Rk4, 0.005);
        let energy = |b: &BallState| 0.5 * b.v.norm_squared() + params.gravity * b.p.z;
        let mut last = energy(&s);
        let mut ok = true;
        pred.rollout(&s, s.t + 1.0, |b| {
            let e = energy(b);
            ok &= e <= last + 1e-9;
            last = e;
        }).unwrap();
        prop_assert!(ok);
    }

    #[test]
    fn euler_converges_to_rk4((s, plane) in central()) {
        let params = BallParams::default();
        let reference = predictor(params, Integrator::Rk4, 0.001).predict_to_plane(&s, plane).unwrap();
        prop_assume!(reference.reached_plane());
        // A bounce right at the plane makes "bounce first or plane first" a coin
        // toss between schemes (a discontinuity, not a convergence question).
        prop_assume!(reference.bounces.as_slice().iter().all(|b| (b.p.x - plane).abs() > 0.05));
        let err = |dt: f64| {
            let out = predictor(params, Integrator::Euler, dt).predict_to_plane(&s, plane).unwrap();
            if out.stop != StopReason::ReachedPlane || out.bounces.len() != reference.bounces.len() {
                return f64::INFINITY;
            }
            (out.state.p - reference.state.p).norm()
        };
        let (coarse, fine) = (err(2e-3), err(2e-4));
        prop_assert!(fine < 2e-3, "Euler at 0.2 ms is {fine} m off");
        // Below 0.1 mm the two errors can cancel by chance (CI found coarse
        // 10.8 µm against fine 20.2 µm: the 2 ms error crossed zero near the
        // plane); above, the finer step must win.
        prop_assert!(fine <= coarse.max(1e-4), "no convergence: {coarse} -> {fine}");
    }

    #[test]
    fn rk4_step_size_barely_matters_with_drag((s, plane) in incoming()) {
        let params = BallParams::default();
        let a = predictor(params, Integrator::Rk4, 0.0005).predict_to_plane(&s, plane).unwrap();
        let b = predictor(params, Integrator::Rk4, PredictorSettings::default().dt).predict_to_plane(&s, plane).unwrap();
        prop_assume!(a.reached_plane() && b.reached_plane() && a.bounces.len() == b.bounces.len());
        prop_assert!((a.state.p - b.state.p).norm() < 1e-6, "{}", (a.state.p - b.state.p).norm());
        prop_assert!((a.state.t - b.state.t).abs() < 1e-7);
    }
}

#[test]
fn a_ball_that_misses_the_table_keeps_falling() {
    let pred = predictor(BallParams::default(), Integrator::Rk4, 0.005);
    // Long ball: passes our end line above the table and would cross a plane behind it.
    let s = BallState::new(0.0, [-1.0, 0.0, 0.3], [-6.0, 0.0, 0.5]);
    let out = pred.predict_to_plane(&s, -6.0).unwrap();
    assert_eq!(out.stop, StopReason::Floor, "{out:?}");
    assert!(out.bounces.is_empty());
    assert!(out.state.p.z <= Table::default().floor_z() + 0.0201);
}

#[test]
fn bounce_restitution_is_applied() {
    let params = BallParams::default();
    let pred = predictor(params, Integrator::Rk4, 0.005);
    let s = BallState::new(0.0, [-0.2, 0.0, 0.3], [-3.0, 0.5, -1.0]);
    let out = pred.predict_to_plane(&s, -1.37).unwrap();
    let b = out.bounces.as_slice()[0];
    assert!((b.v_out.x - params.restitution_h * b.v_in.x).abs() < 1e-12);
    assert!((b.v_out.y - params.restitution_h * b.v_in.y).abs() < 1e-12);
    assert!((b.v_out.z + params.restitution_v * b.v_in.z).abs() < 1e-12);
    assert!((b.p.z - params.radius).abs() < 1e-12);
}
