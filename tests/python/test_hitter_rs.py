"""The hitter_rs Python module: equal to the Rust CLI on the same inputs, batch
equal to a loop of singles, dtype/shape errors, and a numpy reference of the
flight model."""

import json

import numpy as np
import pytest

hitter_rs = pytest.importorskip("hitter_rs", reason="build it with `maturin develop -m py-bindings/Cargo.toml` (scripts/test does)")

from flight_numpy import predict_numpy  # noqa: E402

SHOT = [1.4, 0.1, 0.3, -5.5, -0.2, 1.2]


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([
        rng.uniform(1.2, 1.6, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0.15, 0.4, n),
        rng.uniform(-8, -4, n), rng.uniform(-0.8, 0.8, n), rng.uniform(-0.5, 2.0, n),
    ])


def test_predict_batch_equals_a_loop_of_singles():
    states = random_states(500)
    batch = hitter_rs.predict_batch(states, threads=2)
    for i, s in enumerate(states):
        one = hitter_rs.predict(list(s))
        assert batch["valid"][i] == one.valid
        if one.valid:
            assert batch["t_hit"][i] == one.t_hit
            assert list(batch["p_hit"][i]) == list(one.p_hit)
            assert list(batch["v_hit"][i]) == list(one.v_hit)
            assert batch["bounces"][i] == one.bounces


def test_float32_input_is_accepted_and_threads_do_not_change_results():
    states = random_states(300, seed=1)
    a = hitter_rs.predict_batch(states.astype(np.float32).astype(np.float64), threads=1)
    b = hitter_rs.predict_batch(states.astype(np.float32), threads=2)
    np.testing.assert_array_equal(a["t_hit"], b["t_hit"])
    np.testing.assert_array_equal(a["p_hit"], b["p_hit"])
    # Non-contiguous views are read correctly too.
    wide = np.zeros((300, 12))
    wide[:, ::2] = states
    c = hitter_rs.predict_batch(wide[:, ::2])
    np.testing.assert_array_equal(c["p_hit"], hitter_rs.predict_batch(states)["p_hit"])


@pytest.mark.parametrize("bad", [np.zeros((3, 5)), np.zeros(6), np.zeros((3, 6), dtype=np.int64), "abc"])
def test_bad_shapes_and_dtypes_raise_value_error(bad):
    with pytest.raises(ValueError):
        hitter_rs.predict_batch(bad)


def test_bad_values_raise_value_error():
    with pytest.raises(ValueError):
        hitter_rs.predict([1, 2, 3])
    with pytest.raises(ValueError):
        hitter_rs.predict([np.nan, 0, 0.3, -5, 0, 1])
    with pytest.raises(ValueError, match="restitution_v"):
        hitter_rs.BallParams(restitution_v=1.5)
    with pytest.raises(ValueError, match="spin"):
        hitter_rs.BallParams.from_toml("spin = 3\n")
    with pytest.raises(ValueError, match="spin_parallel"):
        hitter_rs.BallParams(spin_paralel_gain=0.5)  # misspelt: unknown key
    with pytest.raises(ValueError, match="magnus_k"):
        hitter_rs.BallParams(magnus_k=float("nan"))
    with pytest.raises(ValueError, match="not a parameter name"):
        hitter_rs.BallParams(**{"drag_k = 0.3\nrestitution_h": 0.5})  # no TOML through a name
    with pytest.raises(ValueError, match="spin_parallel_gain"):
        hitter_rs.BallParams(spin_parallel_gain=9.0)
    with pytest.raises(ValueError):
        hitter_rs.Planner("hit_plane_x = 1.0\n")


def test_numpy_reference_of_the_flight_model_agrees_to_1e6_m():
    states = random_states(400, seed=2)
    ours = hitter_rs.predict_batch(states)
    ref = predict_numpy(states, dt=1e-4)
    # The numpy reference has no net: compare the balls the Rust model lets through.
    both = ours["valid"] & ref["valid"] & (ours["bounces"] == ref["bounces"])
    assert both.sum() >= 0.95 * ours["valid"].sum() and both.sum() > 100
    err = np.linalg.norm(ours["p_hit"][both] - ref["p_hit"][both], axis=1)
    print(f"max |p_hit - numpy reference| = {err.max():.2e} m over {both.sum()} balls")
    assert err.max() < 1e-6
    assert np.abs(ours["t_hit"][both] - ref["t_hit"][both]).max() < 1e-6


def test_params_round_trip_and_keywords():
    p = hitter_rs.BallParams(drag_k=0.12, restitution_h=0.8)
    assert p.drag_k == 0.12 and p.restitution_v == hitter_rs.BallParams().restitution_v
    spin = hitter_rs.BallParams(magnus_k=0.002, table_friction=0.26, spin_parallel_gain=-0.5)
    assert (spin.magnus_k, spin.table_friction, spin.spin_parallel_gain) == (0.002, 0.26, -0.5)
    assert spin.spin_decay == 0.0 and abs(spin.spin_inertia_ratio - 2 / 3) < 1e-15
    assert hitter_rs.BallParams.from_toml(spin.to_toml()) == spin
    assert hitter_rs.BallParams.from_toml(p.to_toml()) == p
    slow = hitter_rs.predict(SHOT, params=hitter_rs.BallParams(drag_k=0.2))
    assert slow.t_hit > hitter_rs.predict(SHOT).t_hit


def flown_csv(path, seed, accel, flying, bounce):
    """SHOT flown at 0.1 ms steps with `accel(v)` (and the table bounce if
    `bounce`) while `flying(samples so far, p)`, sampled at 360 Hz with 1 mm
    noise, written as a `t,x,y,z` CSV. Returns the path and the data rows."""
    model = hitter_rs.BallParams()
    rng = np.random.default_rng(seed)
    p, v = np.array(SHOT[:3]), np.array(SHOT[3:])
    rows, t, dt, k = [], 0.0, 1e-4, 0
    while flying(k, p):
        if t >= k / 360.0 - 1e-12:
            x, y, z = (float(c) for c in p + rng.normal(0, 0.001, 3))
            rows.append(f"{k / 360.0!r},{x!r},{y!r},{z!r}")
            k += 1
        p, v = p + v * dt, v + accel(v) * dt
        if bounce and p[2] < model.radius and v[2] < 0:
            v = v * np.array([model.restitution_h, model.restitution_h, -model.restitution_v])
        t += dt
    path.write_text("t,x,y,z\n" + "\n".join(rows) + "\n")
    return path, rows


def gravity_and_drag(v, model=hitter_rs.BallParams()):
    return -model.drag_k * np.linalg.norm(v) * v + np.array([0, 0, -model.gravity])


def shot_csv(tmp_path):
    """SHOT flown at 0.1 ms steps (drag, gravity, bounce), 150 samples at 360 Hz with 1 mm noise."""
    return flown_csv(tmp_path / "shot.csv", 5, gravity_and_drag, lambda k, p: k < 150, True)


def test_estimator_then_predict_equals_hitter_ball_predict(hitter, tmp_path):
    path, rows = shot_csv(tmp_path)
    out = tmp_path / "out.csv"
    hitter("ball", "predict", "--input", path, "--plane-x", "-1.37", "--output", out)
    cli = np.loadtxt(out, delimiter=",", skiprows=1)
    est = hitter_rs.Estimator()
    valid = 0
    for line, ref in zip(rows, cli):
        t, x, y, z = map(float, line.split(","))
        e = est.push(t, [x, y, z])
        hit = e.predict(-1.37) if e is not None else None
        ok = hit is not None and hit.valid
        assert ok == bool(ref[1]), f"row t={t}"
        if ok:
            valid += 1
            assert [hit.t_hit, hit.p_hit[1], hit.p_hit[2], *hit.v_hit] == list(ref[2:])
    assert valid > 100


def spinning_shot_csv(tmp_path, w=(0.0, 150.0, 40.0)):
    """SHOT with topspin and sidespin: drag, gravity and Magnus k_m (w x v),
    flown to just before the bounce, 360 Hz, 1 mm noise."""
    radius = hitter_rs.BallParams().radius

    def accel(v):
        return gravity_and_drag(v) + 0.0019 * np.cross(np.array(w), v)

    return flown_csv(tmp_path / "spin.csv", 11, accel, lambda k, p: p[2] > radius + 0.01, False)


def test_spin_estimator_equals_hitter_ball_spin_and_predict_model_spin(hitter, tmp_path):
    path, rows = spinning_shot_csv(tmp_path)
    assert len(rows) > 60
    spin_out, hit_out = tmp_path / "spin_out.csv", tmp_path / "hit_out.csv"
    hitter("ball", "spin", "--input", path, "--output", spin_out)
    hitter("ball", "predict", "--input", path, "--plane-x", "-1.37", "--model", "spin",
           "--output", hit_out)
    spins = np.loadtxt(spin_out, delimiter=",", skiprows=1)
    hits = np.loadtxt(hit_out, delimiter=",", skiprows=1)
    est = hitter_rs.Estimator(model="spin")
    compared = 0
    for line, ref, hit_ref in zip(rows, spins, hits):
        t, x, y, z = map(float, line.split(","))
        e = est.push(t, [x, y, z])
        assert (e is not None) == bool(ref[1]), f"row t={t}"
        if e is None:
            continue
        assert e.model == "spin"
        assert list(e.spin) == list(ref[2:]), f"row t={t}"
        hit = e.predict(-1.37)
        assert hit.valid == bool(hit_ref[1])
        if hit.valid:
            assert [hit.t_hit, hit.p_hit[1], hit.p_hit[2], *hit.v_hit] == list(hit_ref[2:])
        compared += 1
    assert compared > 30
    # The spin model's 0.25 s window (90 samples at 360 Hz; 31 samples see
    # only +-130 rad/s) recovers the spin perpendicular to v by the last
    # estimate; capped at 31 samples it does not.
    wide = hitter_rs.Estimator(model="spin")
    last = None
    for line in rows:
        t, x, y, z = map(float, line.split(","))
        last = wide.push(t, [x, y, z]) or last
    v = last.v / np.linalg.norm(last.v)
    w_perp = np.array([0.0, 150.0, 40.0])
    w_perp = w_perp - v * (w_perp @ v)
    cos = last.spin @ w_perp / (np.linalg.norm(last.spin) * np.linalg.norm(w_perp))
    assert np.degrees(np.arccos(min(cos, 1.0))) < 20, (last.spin, w_perp)
    assert abs(np.linalg.norm(last.spin) / np.linalg.norm(w_perp) - 1) < 0.25, (last.spin, w_perp)
    assert last.spin_sigma < 40
    narrow = hitter_rs.Estimator(window=31, model="spin")
    capped = None
    for line in rows:
        t, x, y, z = map(float, line.split(","))
        capped = narrow.push(t, [x, y, z]) or capped
    assert capped.spin_sigma > 2 * last.spin_sigma, (capped.spin_sigma, last.spin_sigma)
    with pytest.raises(ValueError, match="nospin"):
        hitter_rs.Estimator(model="magnus")
    with pytest.raises(ValueError, match="nospin"):
        hitter_rs.EstimatorBatch(2, model="magnus")


def test_estimator_batch_equals_separate_estimators():
    rng = np.random.default_rng(7)
    n, steps = 4, 60
    batch = hitter_rs.EstimatorBatch(n)
    singles = [hitter_rs.Estimator() for _ in range(n)]
    states = random_states(n, seed=3)
    for k in range(steps):
        t = np.full(n, k / 360.0)
        p = states[:, :3] + states[:, 3:] * t[:, None] + rng.normal(0, 0.001, (n, 3))
        p[:, 2] -= 4.905 * t**2
        if k == 20:
            p[1] = np.nan  # an invalid sample in one environment
        out = batch.push(t, p)
        for i, est in enumerate(singles):
            e = est.push(t[i], list(p[i]))
            assert out["valid"][i] == (e is not None)
            if e is not None:
                np.testing.assert_array_equal(out["p"][i], e.p)
                np.testing.assert_array_equal(out["v"][i], e.v)
    with pytest.raises(ValueError):
        batch.push(np.zeros(3), np.zeros((3, 3)))


def test_planner_equals_hitter_plan(hitter):
    cmd = hitter_rs.Planner().plan(SHOT)
    cli = json.loads(hitter("plan", "--state", ",".join(map(str, SHOT)), "--json").stdout)
    assert cmd.t_strike == cli["t_strike"]
    for key in ["racket_pos", "racket_vel", "racket_normal", "racket_quat_wxyz", "base_target", "v_in", "v_out", "landing"]:
        assert list(getattr(cmd, key)) == cli[key], key
    assert cmd.swing == cli["swing"]
    assert hitter_rs.Planner().plan([1.4, 0.1, 0.3, 5.5, -0.2, 1.2]) is None
    assert "not coming" in hitter_rs.Planner().why_not([1.4, 0.1, 0.3, 5.5, -0.2, 1.2])


def test_plan_batch_equals_a_loop_of_plans():
    planner = hitter_rs.Planner()
    states = random_states(200, seed=4)
    b = planner.plan_batch(states, threads=2)
    for i, s in enumerate(states):
        c = planner.plan(list(s))
        assert b["feasible"][i] == (c is not None)
        if c is not None:
            assert b["t_strike"][i] == c.t_strike
            np.testing.assert_array_equal(b["racket_vel"][i], c.racket_vel)
            np.testing.assert_array_equal(b["racket_quat_wxyz"][i], c.racket_quat_wxyz)
            assert b["swing"][i] == (c.swing == "backhand")
    assert b["feasible"].sum() > 50


def test_observations_match_the_runtime_layout():
    names = hitter_rs.observation_names()
    assert len(names) == hitter_rs.ACTOR_DIM == 104
    assert names[17] == "joint_pos[left_hip_pitch_joint]" and names[16] == "time_to_strike"
    q = np.linspace(-0.1, 0.1, 29)
    args = dict(q=q, dq=np.zeros(29), base_quat_wxyz=[1, 0, 0, 0], base_ang_vel=[0.1, 0.2, 0.3], base_pos=[-1.8, 0, 0.76],
                base_target_xy=[-1.7, -0.2], racket_pos=[-1.37, -0.3, 0.25], racket_vel=[1.5, 0.1, 0.4], time_to_strike=0.42,
                prev_action=np.arange(29) * 0.5)
    o = hitter_rs.actor_observation(**args)
    assert o.shape == (104,) and o.dtype == np.float32
    assert o[16] == np.float32(0.42) and abs(o[5] + 1) < 1e-7 and o[75 + 3] == np.float32(1.5)
    batch = hitter_rs.actor_observation(**{k: np.stack([np.asarray(v, float)] * 3) if np.ndim(v) else np.full(3, v) for k, v in args.items()})
    assert batch.shape == (3, 104)
    np.testing.assert_array_equal(batch[2], o)
    critic = hitter_rs.critic_observation(**args, base_lin_vel=[0, 0, 0], body_poses=np.zeros((6, 7)), time_left=3.0,
                                          ref_q=np.zeros(29), ref_dq=np.zeros(29))
    assert len(critic) == len(hitter_rs.observation_names("critic"))
    np.testing.assert_array_equal(critic[:104], o)
    with pytest.raises(ValueError):
        hitter_rs.actor_observation(**{**args, "q": np.zeros(28)})


def test_sample_commands_follow_the_mdp():
    c = hitter_rs.sample_commands(4000, seed=1)
    fh = c["swing"] == 0
    assert 0.45 < fh.mean() < 0.55
    dy = c["racket_pos"][:, 1] - c["base_target"][:, 1]
    assert dy[fh].max() < dy[~fh].min(), "forehand and backhand regions overlap"
    np.testing.assert_allclose(c["racket_pos"][:, 0] - c["base_target"][:, 0], 0.4)
    again = hitter_rs.sample_commands(4000, seed=1)
    np.testing.assert_array_equal(c["racket_vel"], again["racket_vel"])
    with pytest.raises(ValueError, match="overlap"):
        hitter_rs.sample_commands(3, config="[forehand]\nracket_dy=[-0.5,0.3]\nracket_z=[0,0.5]\nracket_vx=[1,4]\nracket_vy=[-0.5,0.5]\nracket_vz=[0,2]\nbase_y=[-0.3,0.7]\n")


def test_fit_params_recovers_the_model():
    truth = dict(drag_k=0.13, ch=0.7, cv=0.88)
    rng = np.random.default_rng(8)
    trajs = []
    for s in random_states(60, seed=9):
        p, v = s[:3].copy(), s[3:].copy()
        rows, t = [], 0.0
        for k in range(int(0.6 * 360)):
            for _ in range(28):  # 28 sub-steps of 1e-4 s per 360 Hz frame (~2.78 ms)
                a = -truth["drag_k"] * np.linalg.norm(v) * v + np.array([0, 0, -9.81])
                p = p + v * 1e-4 + 0.5 * a * 1e-8
                v = v + a * 1e-4
                if p[2] < 0.02 and v[2] < 0 and abs(p[0]) < 1.37 and abs(p[1]) < 0.7625:
                    v = v * np.array([truth["ch"], truth["ch"], -truth["cv"]])
            t = (k + 1) * 28e-4
            rows.append([t, *(p + rng.normal(0, 3e-4, 3))])
        trajs.append(np.array(rows))
    for objective in ["prediction", "regression"]:
        params, report = hitter_rs.fit_params(trajs, objective=objective)
        assert report["status"] == "Solved" and report["bounces_used"] > 30
        assert abs(params.drag_k - truth["drag_k"]) < 0.01, objective
        assert abs(params.restitution_h - truth["ch"]) < 0.04, objective
        assert abs(params.restitution_v - truth["cv"]) < 0.04, objective
        assert ("prediction_frames" in report) == (objective == "prediction")
    assert report["at_bound"] == [False, False, False]
    with pytest.raises(ValueError, match="objective"):
        hitter_rs.fit_params(trajs, objective="vibes")
