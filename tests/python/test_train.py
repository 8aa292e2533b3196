"""The training side: the batched environment, DAgger, the export and its
round trip through the runtime (`hitter policy info`, `hitter policy run`
against onnxruntime, `hitter sim --controller`)."""

import csv
import json
import subprocess
import sys

import numpy as np
import onnxruntime as ort
import pytest
from conftest import ROOT

jax = pytest.importorskip("jax", reason="the training extra (pip install './py-bindings[train]') is not installed")

from hitter_rs.train import StrikeVecEnv  # noqa: E402
from hitter_rs.train.distill import DistillSettings, RunningStats, dagger, init_mlp  # noqa: E402
from hitter_rs.train.export import write_onnx  # noqa: E402


class LinearTeacher:
    """A stand-in environment whose teacher is a known linear map a* = K o:
    observations are random (they do not depend on the actions), so what
    DAgger must learn is exactly K."""

    def __init__(self, n=8, obs_dim=12, act_dim=5, seed=0):
        self.rng = np.random.default_rng(seed)
        self.K = self.rng.normal(0, 1, (act_dim, obs_dim)).astype(np.float32)
        self.scale = self.rng.uniform(0.2, 5.0, obs_dim).astype(np.float32)
        self.shift = self.rng.normal(0, 3.0, obs_dim).astype(np.float32)
        self.n, self.obs_dim = n, obs_dim

    def _obs(self):
        o = self.rng.normal(0, 1, (self.n, self.obs_dim)).astype(np.float32) * self.scale + self.shift
        self.o = o
        return o, {"teacher_action": o @ self.K.T, "outcome": np.zeros(self.n, np.uint8)}

    def reset(self):
        return self._obs()

    def step(self, actions, expert):
        assert actions.shape == (self.n, self.K.shape[0])
        o, info = self._obs()
        done = np.zeros(self.n, bool)
        return o, np.zeros(self.n), done, done, info


def forward(layers, mean, std, x):
    x = (x - mean) / std
    for w, b in layers[:-1]:
        x = x @ w.T + b
        x = np.where(x > 0, x, np.expm1(x))
    w, b = layers[-1]
    return x @ w.T + b


def test_dagger_learns_a_known_linear_teacher():
    env = LinearTeacher()
    s = DistillSettings(iterations=300, steps=4, updates=4, batch=256, hidden=(64, 64), lr=3e-3, lr_final=3e-4,
                        capacity=20_000, seed=1)
    layers, mean, std, rows = dagger(env, s)
    x = env.rng.normal(0, 1, (2000, env.obs_dim)).astype(np.float32) * env.scale + env.shift
    want = x @ env.K.T
    got = forward(layers, mean, std, x)
    rel = np.sqrt(np.mean((got - want) ** 2)) / np.sqrt(np.mean(want**2))
    print(f"relative RMS error on fresh inputs: {rel:.4f}; loss {rows[0]['loss']:.3g} -> {rows[-1]['loss']:.3g}")
    assert rel < 0.05
    assert rows[-1]["loss"] < 0.01 * rows[0]["loss"]
    # The normaliser saw the inputs' true statistics.
    np.testing.assert_allclose(mean, env.shift, atol=0.1 * env.scale.max())


def test_running_stats_match_numpy():
    x = np.random.default_rng(3).normal(2.0, 3.0, (1000, 4))
    s = RunningStats(4)
    for chunk in np.array_split(x, 7):
        s.update(chunk)
    np.testing.assert_allclose(s.mean, x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(s.std, x.std(0), rtol=1e-10)


def test_the_environment_steps_and_refuses_bad_actions():
    env = StrikeVecEnv(2, seed=3)
    obs, info = env.reset()
    assert obs.shape == (2, 104) and obs.dtype == np.float32
    assert info["critic_obs"].shape == (2, env.critic_dim)
    assert info["teacher_action"].shape == (2, 29)
    assert info["reward_terms"].shape == (2, len(env.reward_names))
    outcomes, rewards = [], []
    for _ in range(400):
        obs, reward, term, trunc, info = env.step(np.zeros((2, 29), np.float32), expert=np.ones(2, bool))
        rewards.append(reward)
        outcomes += [int(o) for o in info["outcome"][term | trunc]]
        if len(outcomes) >= 2:
            break
    assert len(outcomes) >= 2 and 3 in outcomes, outcomes  # the teacher returns balls
    assert np.isfinite(np.concatenate(rewards)).all()
    with pytest.raises(ValueError, match=r"actions must be \(2, 29\)"):
        env.step(np.zeros((3, 29), np.float32))
    bad = np.zeros((2, 29), np.float32)
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        StrikeVecEnv(0)
    with pytest.raises(ValueError, match="base"):
        StrikeVecEnv(1, base="floating")
    with pytest.raises(ValueError, match="racket_poz"):
        StrikeVecEnv(1, rewards="racket_poz = 1.0")


def test_the_observation_shows_the_action_taken_or_the_one_given():
    env = StrikeVecEnv(1, seed=6)
    env.reset()
    a = np.full((1, 29), 0.1, np.float32)
    obs, *_ = env.step(a)
    np.testing.assert_allclose(obs[0, -29:], a[0])  # HITTER's layout ends with the previous action
    shown = np.full((1, 29), -0.2, np.float32)
    obs, *_ = env.step(a, shown=shown)
    np.testing.assert_allclose(obs[0, -29:], shown[0])
    with pytest.raises(ValueError, match="shown"):
        env.step(a, shown=np.zeros((2, 29), np.float32))


def test_export_round_trip_through_the_runtime(hitter, tmp_path):
    """An exported actor: `hitter policy info` reads its metadata back as the
    environment wrote it, and `hitter policy run` on the environment's own
    observations gives onnxruntime's actions."""
    env = StrikeVecEnv(1, seed=4)
    obs, _ = env.reset()
    rows = [obs[0]]
    for _ in range(60):
        obs, *_ = env.step(np.zeros((1, 29), np.float32), expert=np.ones(1, bool))
        rows.append(obs[0])
    obs = np.stack(rows)
    rng = np.random.default_rng(5)
    layers = init_mlp(rng, (104, 512, 256, 128, 29))
    layers[-1] = (rng.normal(0, 0.05, layers[-1][0].shape).astype(np.float32), layers[-1][1])
    meta = env.student_metadata()
    path = write_onnx(tmp_path / "policy.onnx", layers, obs.mean(0), obs.std(0) + 0.1, meta)
    info = hitter("policy", "info", path).stdout
    assert "observation_names = base_ang_vel,projected_gravity" in info, info
    for key in ("joint_names", "joint_stiffness", "default_joint_pos", "action_scale"):
        assert f"{key} = {meta[key][:40]}" in info, (key, info)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    ref = np.stack([sess.run(None, {"obs": o[None, :]})[0][0] for o in obs])
    np.savetxt(tmp_path / "obs.csv", obs, delimiter=",", fmt="%.9g")
    hitter("policy", "run", "--model", path, "--obs", tmp_path / "obs.csv", "--output", tmp_path / "act.csv")
    got = np.loadtxt(tmp_path / "act.csv", delimiter=",", ndmin=2)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=3e-6)


def test_distill_command_writes_a_policy_the_simulator_plays(hitter, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hitter_rs.train", "distill", "--output", str(out),
                           "--iterations", "3", "--envs", "2", "--seed", "7"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "wrote" in proc.stdout
    for name in ("policy.onnx", "metrics.csv", "curve.png", "train.json"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert len(rows) == 3 and int(rows[-1]["samples"]) == 3 * 32 * 2
    record = json.loads((out / "train.json").read_text())
    assert record["settings"]["seed"] == 7 and record["command"][-1] == "7"
    sim = hitter("sim", "--controller", out / "policy.onnx", "--balls", "2", "--json")
    report = json.loads(sim.stdout)
    assert report["controller"] == "mlp" and report["balls"] == 2
    # An untrained policy with bad arguments is refused before any work.
    bad = subprocess.run([sys.executable, "-m", "hitter_rs.train", "distill", "--output", str(out), "--envs", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--envs" in bad.stderr


def test_ppo_starts_from_the_distilled_actor_exactly(hitter, tmp_path):
    """`ppo` with the actor frozen (all iterations critic warm-up) writes the
    actor it started from: the normaliser folded into the first layer, the
    same actions as the original file under onnxruntime; with the actor
    training it runs, writes its curve, and the result still plays."""
    init = tmp_path / "init.onnx"
    rng = np.random.default_rng(8)
    layers = init_mlp(rng, (104, 64, 64, 29))
    layers[-1] = (rng.normal(0, 0.1, layers[-1][0].shape).astype(np.float32), layers[-1][1])
    mean, std = rng.normal(0, 1, 104), rng.uniform(0.5, 2.0, 104)
    write_onnx(init, layers, mean, std, StrikeVecEnv.student_metadata())
    frozen, trained = tmp_path / "frozen", tmp_path / "trained"
    for out, warmup in ((frozen, 2), (trained, 1)):
        proc = subprocess.run([sys.executable, "-m", "hitter_rs.train", "ppo", "--init", str(init), "--output", str(out),
                               "--iterations", "2", "--envs", "2", "--warmup", str(warmup), "--policy-lr", "1e-4",
                               "--eval-every", "0"],
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        for name in ("policy.onnx", "metrics.csv", "curve.png", "train.json"):
            assert (out / name).is_file(), name
    obs = rng.normal(0, 1, (50, 104)).astype(np.float32) * std.astype(np.float32) + mean.astype(np.float32)

    def actions(path):
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        return np.stack([sess.run(None, {"obs": o[None, :]})[0][0] for o in obs])

    start = actions(init)
    np.testing.assert_allclose(actions(frozen / "policy.onnx"), start, rtol=1e-4, atol=1e-5)
    # With the actor training, PPO does move it: far beyond the fold's rounding.
    rounding = np.abs(actions(frozen / "policy.onnx") - start).max()
    moved = np.abs(actions(trained / "policy.onnx") - start).max()
    print(f"ppo: the trained actor moved {moved:.3g} (the fold rounds by {rounding:.3g})")
    assert moved > max(100 * rounding, 1e-4), f"the trained actor barely changed ({moved:.2g}; rounding {rounding:.2g})"
    rows = list(csv.DictReader(open(trained / "metrics.csv")))
    assert [r["actor_training"] for r in rows] == ["0", "1"]
    report = json.loads(hitter("sim", "--controller", trained / "policy.onnx", "--balls", "1", "--json").stdout)
    assert report["balls"] == 1
    same = subprocess.run([sys.executable, "-m", "hitter_rs.train", "ppo", "--init", str(frozen / "policy.onnx"),
                           "--output", str(frozen)], capture_output=True, text=True)
    assert same.returncode == 2 and "overwrite" in same.stderr


def _initialisers(path):
    import onnx

    return {t.name: t.SerializeToString() for t in onnx.load(str(path)).graph.initializer}


def test_ppo_keeps_the_checkpoint_that_returned_most_the_start_included(tmp_path, monkeypatch):
    """`ppo --eval-every K`: policy.onnx is the evaluated checkpoint that
    returned most; it has to beat the best before it, the start first, by the
    margin (standard errors of a difference); the evaluation plays the same
    balls every time."""
    import onnx

    from hitter_rs.train import ppo

    init = tmp_path / "init.onnx"
    rng = np.random.default_rng(3)
    layers = init_mlp(rng, (104, 32, 29))
    layers[-1] = (rng.normal(0, 0.1, layers[-1][0].shape).astype(np.float32), layers[-1][1])
    write_onnx(init, layers, np.zeros(104), np.ones(104), StrikeVecEnv.student_metadata())
    start, _ = ppo.read_actor(init)
    # The real evaluation, twice on the same worlds: the same balls, the same verdicts.
    first = ppo.evaluate(start, envs=2, balls=2, seed=5)
    assert first == ppo.evaluate(start, envs=2, balls=2, seed=5) and first[1] == 2

    obs = rng.normal(0, 1, (20, 104)).astype(np.float32)
    start_actions = ppo.actor_mean(start, obs)
    # (the start's score, then iterations 1-3), margin, the iteration kept. At 1 of
    # 2 balls the standard error of a difference is 1 ball: 2 is not enough at margin 1.
    for scores, margin, kept in (((1, 1, 1, 1), 1.0, 0), ((1, 2, 1, 1), 1.0, 0), ((1, 2, 1, 1), 0.0, 1)):
        calls = iter(scores)
        monkeypatch.setattr(ppo, "evaluate", lambda *a, **k: (next(calls), 2))
        out = tmp_path / f"run{''.join(map(str, scores))}_{margin}"
        settings = ppo.PpoSettings(iterations=3, envs=2, warmup=0, policy_lr=1e-3, eval_every=1, eval_balls=2,
                                   eval_margin=margin)
        rows = ppo.run(init, out, settings)
        assert [float(r["eval_return_rate"]) for r in rows] == [s / 2 for s in scores[1:]]
        best = json.loads((out / "train.json").read_text())["best"]
        meta = {p.key: p.value for p in onnx.load(str(out / "policy.onnx")).metadata_props}
        assert json.loads(meta["hitter_training"])["kept_iteration"] == kept and "joint_names" in meta
        assert (best["iteration"], best["start_eval_returned"], best["eval_balls"]) == (kept, scores[0], 2)
        kept_actions = ppo.actor_mean(ppo.read_actor(out / "policy.onnx")[0], obs)
        last_actions = ppo.actor_mean(ppo.read_actor(out / "last.onnx")[0], obs)
        assert np.abs(last_actions - start_actions).max() > 1e-3, "lr 1e-3 must move the actor"
        if kept == 0:  # the start's file, its network unchanged
            assert _initialisers(out / "policy.onnx") == _initialisers(init)
            np.testing.assert_allclose(kept_actions, start_actions, rtol=1e-4, atol=1e-5)
        else:  # the first iteration's actor: neither the start nor the last
            assert np.abs(kept_actions - start_actions).max() > 1e-4
            assert np.abs(kept_actions - last_actions).max() > 1e-4


def test_bad_inputs_are_one_line_errors(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "hitter_rs.train", *map(str, args)], capture_output=True, text=True)

    missing = run("ppo", "--init", tmp_path / "none.onnx", "--output", tmp_path / "o", "--iterations", "1")
    assert missing.returncode == 1 and "none.onnx" in missing.stderr and "Traceback" not in missing.stderr
    foreign = tmp_path / "foreign.onnx"
    foreign.write_bytes(b"not an onnx file")
    bad = run("ppo", "--init", foreign, "--output", tmp_path / "o", "--iterations", "1")
    assert bad.returncode == 1 and "Traceback" not in bad.stderr, bad.stderr
    no_balls = run("ppo", "--init", foreign, "--output", tmp_path / "o", "--eval-every", "5", "--eval-balls", "0")
    assert no_balls.returncode == 2 and "--eval-balls" in no_balls.stderr
    weights = tmp_path / "rewards.toml"
    weights.write_text("racket_poss = 1.0\n")
    typo = run("ppo", "--init", ROOT / "models/hitter_dagger/policy.onnx", "--output", tmp_path / "o", "--rewards", weights)
    assert typo.returncode == 1 and "Traceback" not in typo.stderr, typo.stderr
    assert "rewards.toml" in typo.stderr and "racket_poss" in typo.stderr
    blocked = tmp_path / "file"
    blocked.write_text("x")
    out = run("distill", "--output", blocked, "--iterations", "1", "--envs", "1")
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr


def test_a_world_file_trains_in_that_world_and_is_recorded(tmp_path):
    """`--world` (domain randomisation through `hitter sim`'s world files):
    the run plays in it and records it; a bad key is a one-line error naming
    the key and the file."""
    world = tmp_path / "spread.toml"
    world.write_text("[random]\ndrag_k = [0.0923, 0.1249]\nracket_restitution = [0.78, 0.90]\n"
                     "[mocap]\nrate_hz = 240.0\n")
    env = StrikeVecEnv(1, seed=2, world=world)
    obs, _ = env.reset()
    obs, reward, *_ = env.step(np.zeros((1, 29), np.float32), expert=np.ones(1, bool))
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "hitter_rs.train", "distill", "--output", str(out),
                           "--iterations", "1", "--envs", "1", "--world", str(world)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "train.json").read_text())
    assert record["settings"]["world"] == str(world)
    assert record["world_toml"] == world.read_text()
    world.write_text("[random]\ndrag = [0.09, 0.12]\n")
    bad = subprocess.run([sys.executable, "-m", "hitter_rs.train", "distill", "--output", str(tmp_path / "o"),
                          "--iterations", "1", "--envs", "1", "--world", str(world)], capture_output=True, text=True)
    assert bad.returncode == 1 and "Traceback" not in bad.stderr, bad.stderr
    assert "drag" in bad.stderr and "spread.toml" in bad.stderr, bad.stderr
    with pytest.raises(ValueError, match="oracle"):
        world.write_text("[racket]\noracle = true\n")
        StrikeVecEnv(1, world=world)
