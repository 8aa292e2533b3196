//! Allocations per control step after set-up: racket reference, forward
//! kinematics and Jacobians, the differential-IK QP (clarabel, updated in
//! place), gravity and inertia feed-forward.
//!
//! The controller's own code allocates nothing. Clarabel 0.11's `solve`
//! allocates once per call (and frees it): its internal timers reset the
//! "solve" timer by clearing its child timers, which drops the nested map of
//! the "IP iteration" timer, and the first nested timer started in the next
//! solve allocates that map again (`Timers::start_as_current` -> hashbrown
//! `reserve_rehash`, 404 bytes). No setting turns the timers off and no public
//! API keeps that map, so a step allocates exactly what one bare clarabel
//! solve allocates, and this test asserts that: one solve per step, nothing
//! else. Should clarabel stop allocating, the same assertion demands zero.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT};
use policy_runtime::control::{Controller, JointCommand};
use policy_runtime::obs::{RobotState, TaskCommand};
use strike_control::{StrikeController, StrikeSettings, ACTIVE};
#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

/// Allocations of one clarabel solve after set-up and an in-place update, on a
/// box QP of the controller's shape (10 rates, lower and upper bounds).
fn clarabel_solve_allocations() -> usize {
    const N: usize = ACTIVE.len();
    let mut colptr = vec![0];
    let mut rowval = vec![];
    for c in 0..N {
        rowval.extend(0..=c);
        colptr.push(rowval.len());
    }
    let nzval = (0..N)
        .flat_map(|c| (0..=c).map(move |r| if r == c { 1.0 } else { 0.1 }))
        .collect();
    let p = CscMatrix::new(N, N, colptr, rowval, nzval);
    let a = CscMatrix::new(
        2 * N,
        N,
        (0..=N).map(|c| 2 * c).collect(),
        (0..N).flat_map(|c| [c, N + c]).collect(),
        (0..N).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 50,
        presolve_enable: false,
        ..DefaultSettings::default()
    };
    let (q, b) = (vec![0.5; N], vec![1.0; 2 * N]);
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &[NonnegativeConeT(2 * N)], settings).unwrap();
    solver.solve();
    let mut q = vec![0.0; N];
    let counts: Vec<usize> = (0..10)
        .map(|k| {
            q.iter_mut()
                .enumerate()
                .for_each(|(i, q)| *q = ((i + k) as f64).sin() * 3.0);
            alloc_counter::count(|| {
                solver.update_q(&q).unwrap();
                solver.solve();
            })
            .1
        })
        .collect();
    assert!(counts.iter().all(|&n| n == counts[0]), "{counts:?}");
    counts[0]
}

/// The task at tick `i` of a swing: a strike 0.4 s ahead, then nothing
/// (follow-through and the return to the ready pose).
fn task(i: usize, dt: f64) -> TaskCommand {
    let none = TaskCommand {
        base_target_xy: [-1.8, 0.0],
        racket_pos: [0.0; 3],
        racket_vel: [0.0; 3],
        time_to_strike: 0.0,
    };
    let t_strike = 0.4 - i as f64 * dt;
    if t_strike > 0.0 {
        TaskCommand {
            racket_pos: [-1.45, -0.35, 0.95],
            racket_vel: [3.0, 0.3, 1.5],
            time_to_strike: t_strike,
            ..none
        }
    } else {
        none
    }
}

#[test]
fn a_control_step_allocates_only_in_clarabels_solve() {
    let per_solve = clarabel_solve_allocations();
    // Measured with clarabel 0.11.1: 1 (its timers, see the top of the file).
    assert!(
        per_solve <= 1,
        "a clarabel solve allocates {per_solve} times"
    );

    let settings = StrikeSettings::default();
    let mut c = StrikeController::new(settings).unwrap();
    let mut state = RobotState::standing([-1.8, 0.0, 0.76]);
    let mut out = JointCommand::default();
    c.reset(&state);
    for i in 0..5 {
        c.step(&state, &task(i, settings.dt), &mut out).unwrap();
    }
    let mut phases = [0; 3];
    let steps = 295;
    let before = alloc_counter::allocations();
    for i in 5..5 + steps {
        // The joints follow the targets, the base drifts sideways.
        for j in ACTIVE {
            state.q[j] = out.q[j];
        }
        state.base_pos[1] = 0.001 * i as f64;
        c.step(&state, &task(i, settings.dt), &mut out).unwrap();
        phases[c.phase() as usize] += 1;
    }
    let allocations = alloc_counter::allocations() - before;
    assert_eq!(
        allocations,
        steps * per_solve,
        "{steps} steps, one QP solve each allocating {per_solve} times"
    );
    assert!(phases.iter().all(|&n| n > 0), "ticks per phase {phases:?}");
    assert_eq!(c.qp_failures, 0);
    assert!(out.q.iter().all(|q| q.is_finite()));
}

/// The whole-body controller on legs (the striking arm and the waist's yaw,
/// holosoma's policy every fifth tick, the base loop): the same one clarabel
/// solve per step, nothing else. Needs the fetched policy; skips with a
/// message without it, unless `HITTER_REQUIRE_POLICY=1` (`.ci/run`).
#[test]
fn a_whole_body_step_allocates_only_in_clarabels_solve() {
    let path = policy_runtime::locomotion::holosoma_policy_path();
    if !path.is_file() {
        let required = std::env::var("HITTER_REQUIRE_POLICY").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "HITTER_REQUIRE_POLICY=1 but {} is missing",
            path.display()
        );
        eprintln!(
            "SKIPPED: {} not found (run scripts/fetch-policy)",
            path.display()
        );
        return;
    }
    let per_solve = clarabel_solve_allocations();
    let legs = policy_runtime::LocomotionPolicy::holosoma(&path).unwrap();
    let settings = strike_control::WholeBodySettings::default();
    assert!(
        settings.strike_waist_yaw,
        "the default swings the waist's yaw"
    );
    let dt = settings.strike.dt;
    let mut c = strike_control::WholeBody::new(settings, legs).unwrap();
    let mut state = RobotState::standing([-1.57, 0.0, 0.76]);
    let mut out = JointCommand::default();
    c.reset(&state);
    for i in 0..10 {
        c.step(&state, &task(i, dt), &mut out).unwrap();
    }
    let steps = 290;
    let before = alloc_counter::allocations();
    for i in 10..10 + steps {
        for j in 12..29 {
            state.q[j] = out.q[j];
        }
        state.base_pos[1] = 0.001 * i as f64;
        c.step(&state, &task(i, dt), &mut out).unwrap();
    }
    let allocations = alloc_counter::allocations() - before;
    assert_eq!(
        allocations,
        steps * per_solve,
        "{steps} steps, one QP solve each allocating {per_solve} times"
    );
    assert!(out.q.iter().all(|q| q.is_finite()));
}
