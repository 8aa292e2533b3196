"""DAgger: the student acts (mixed with the teacher while ``beta`` decays),
the teacher labels every state the student visits, the student regresses on
all labels gathered so far (Ross et al., 2011). JAX + optax; CPU by default,
a GPU when ``jax[cuda12]`` is installed."""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

HIDDEN = (512, 256, 128)


@dataclass
class DistillSettings:
    minutes: float = 20.0
    envs: int = 16
    seed: int = 0
    hidden: tuple = HIDDEN
    #: rollout steps per world between updates
    steps: int = 32
    #: gradient updates per rollout, and their batch
    updates: int = 16
    batch: int = 1024
    lr: float = 1e-3
    lr_final: float = 1e-4
    #: beta (the teacher's share of actions) decays from 1 to 0 over this share of the time
    beta_until: float = 0.3
    #: at most this many (observation, label) pairs are kept (oldest dropped)
    capacity: int = 1_000_000
    #: stop after this many iterations instead of the time (tests)
    iterations: int | None = None
    #: a world file (``hitter sim --world``): the simulated ball and mocap,
    #: its ``[random]`` keys drawn anew per served ball (domain randomisation)
    world: str | None = None
    extra: dict = field(default_factory=dict)


class RunningStats:
    """Observation mean and std over every sample seen (Welford, batched)."""

    def __init__(self, dim, floor=1e-2):
        self.n, self.mean, self.m2, self.floor = 0, np.zeros(dim), np.zeros(dim), floor

    def update(self, x):
        x = np.asarray(x, dtype=np.float64)
        n, mean = len(x), x.mean(0)
        delta = mean - self.mean
        total = self.n + n
        self.m2 += ((x - mean) ** 2).sum(0) + delta**2 * self.n * n / max(total, 1)
        self.mean += delta * n / max(total, 1)
        self.n = total

    @property
    def std(self):
        return np.maximum(np.sqrt(self.m2 / max(self.n, 1)), self.floor)


def init_mlp(rng: np.random.Generator, sizes):
    """He-style initialisation; the last layer small so the first actions are near zero."""
    layers = []
    for k, (i, o) in enumerate(zip(sizes[:-1], sizes[1:])):
        scale = np.sqrt(2.0 / i) * (0.01 if k == len(sizes) - 2 else 1.0)
        layers.append((rng.normal(0, scale, (o, i)).astype(np.float32), np.zeros(o, np.float32)))
    return layers


def _jax_fns(lr):
    import jax
    import jax.numpy as jnp
    import optax

    def forward(params, x):
        for w, b in params[:-1]:
            x = jax.nn.elu(x @ w.T + b)
        w, b = params[-1]
        return x @ w.T + b

    # The learning rate is a hyperparameter in the state: the loop sets it
    # from the share of the time budget spent (cosine decay).
    opt = optax.inject_hyperparams(optax.adam)(learning_rate=lr)

    def loss_fn(params, x, y):
        return jnp.mean((forward(params, x) - y) ** 2)

    @jax.jit
    def update(params, state, x, y):
        loss, grads = jax.value_and_grad(loss_fn)(params, x, y)
        upd, state = opt.update(grads, state, params)
        return optax.apply_updates(params, upd), state, loss

    return jax.jit(forward), update, opt


class Buffer:
    """A ring of (observation, label) pairs."""

    def __init__(self, capacity, obs_dim, act_dim):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.size, self.at, self.capacity = 0, 0, capacity

    def add(self, obs, act):
        for o, a in zip(np.array_split(obs, max(1, len(obs) // 4096)), np.array_split(act, max(1, len(act) // 4096))):
            n = len(o)
            idx = (self.at + np.arange(n)) % self.capacity
            self.obs[idx], self.act[idx] = o, a
            self.at = (self.at + n) % self.capacity
            self.size = min(self.size + n, self.capacity)

    def sample(self, rng, n):
        idx = rng.integers(0, self.size, n)
        return self.obs[idx], self.act[idx]


def dagger(env, settings: DistillSettings, progress=None, log=None):
    """Runs DAgger on ``env`` (``reset()`` and ``step(actions, expert)`` with
    ``info["teacher_action"]`` the label of the returned observation and
    ``info["outcome"]`` 3 for a returned ball). Returns ``(layers, mean, std,
    rows)``: the actor (numpy, for :func:`export.write_onnx`), the
    normaliser, one metrics dict per iteration."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(settings.seed)
    obs, info = env.reset()
    label = info["teacher_action"]
    n, obs_dim = obs.shape
    act_dim = label.shape[1]
    budget = settings.minutes * 60.0
    forward, update, opt = _jax_fns(settings.lr)
    params = [tuple(jnp.asarray(p) for p in layer) for layer in init_mlp(rng, (obs_dim, *settings.hidden, act_dim))]
    state = opt.init(params)
    stats = RunningStats(obs_dim)
    stats.update(obs)
    buffer = Buffer(settings.capacity, obs_dim, act_dim)
    expert_steps = np.zeros(n)  # teacher steps in each world's current episode
    recent = []  # outcomes of recent student-only episodes
    rows, started, samples, it = [], time.monotonic(), 0, 0
    env_time = train_time = 0.0
    while True:
        elapsed = time.monotonic() - started
        if settings.iterations is not None and it >= settings.iterations:
            break
        if settings.iterations is None and elapsed >= budget:
            break
        frac = it / settings.iterations if settings.iterations else elapsed / budget
        beta = max(0.0, 1.0 - frac / settings.beta_until) if settings.beta_until > 0 else 0.0
        t0 = time.monotonic()
        batch_obs, batch_act, rewards, episodes = [], [], [], 0
        mean, std = stats.mean.astype(np.float32), stats.std.astype(np.float32)
        for _ in range(settings.steps):
            batch_obs.append(obs)
            batch_act.append(label)
            actions = np.asarray(forward(params, (obs - mean) / std), dtype=np.float32)
            expert = rng.random(n) < beta
            expert_steps += expert
            obs, reward, term, trunc, info = env.step(actions, expert)
            label = info["teacher_action"]
            rewards.append(reward)
            for k in np.nonzero(term | trunc)[0]:
                episodes += 1
                if expert_steps[k] == 0:
                    recent.append(int(info["outcome"][k]) == 3)
                expert_steps[k] = 0
        env_time += time.monotonic() - t0
        new_obs = np.concatenate(batch_obs)
        buffer.add(new_obs, np.concatenate(batch_act))
        stats.update(new_obs)
        samples += len(new_obs)
        t0 = time.monotonic()
        mean, std = stats.mean.astype(np.float32), stats.std.astype(np.float32)
        lr = settings.lr_final + (settings.lr - settings.lr_final) * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0)))
        state.hyperparams["learning_rate"] = jnp.asarray(lr, dtype=jnp.float32)
        losses = []
        for _ in range(settings.updates):
            x, y = buffer.sample(rng, settings.batch)
            params, state, loss = update(params, state, (x - mean) / std, y)
            losses.append(loss)
        loss = float(np.mean([float(v) for v in losses]))
        train_time += time.monotonic() - t0
        recent = recent[-200:]
        it += 1
        row = {
            "iteration": it,
            "wall_s": round(time.monotonic() - started, 2),
            "samples": samples,
            "beta": round(beta, 4),
            "lr": float(lr),
            "loss": loss,
            "reward_mean": float(np.mean(rewards)),
            "episodes": episodes,
            "student_return_rate": float(np.mean(recent)) if recent else float("nan"),
            "student_episodes": len(recent),
            "env_samples_per_s": round(samples / max(env_time, 1e-9), 1),
            "train_samples_per_s": round(it * settings.updates * settings.batch / max(train_time, 1e-9), 1),
        }
        rows.append(row)
        if log is not None:
            log(row)
        if progress is not None:
            progress(row, frac)
    layers = [(np.asarray(w), np.asarray(b)) for w, b in params]
    return layers, stats.mean.astype(np.float32), stats.std.astype(np.float32), rows


def write_metrics(path, rows):
    from .export import atomic_write

    if not rows:
        return
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, buf.getvalue().encode())


def plot_curve(path, rows, title):
    """Loss and the student's return rate against wall time (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .export import save_figure

    t = [r["wall_s"] / 60 for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(t, [r["loss"] for r in rows], color="tab:blue", label="imitation loss (MSE)")
    ax.set_xlabel("wall time, min")
    ax.set_ylabel("loss", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(t, [r["student_return_rate"] for r in rows], color="tab:red", label="returns (student-only balls)")
    ax2.plot(t, [r["beta"] for r in rows], color="tab:gray", ls="--", label="beta (teacher share)")
    ax2.set_ylim(0, 1.02)
    ax2.set_ylabel("rate", color="tab:red")
    save_figure(fig, ax, ax2, title, path)


def run(output, settings: DistillSettings, argv=None):
    """``python -m hitter_rs.train distill``: trains, then writes
    ``policy.onnx``, ``metrics.csv``, ``curve.png`` and ``train.json``."""
    from tqdm import tqdm

    from .env import StrikeVecEnv, file_text
    from .export import atomic_write, write_onnx

    os.makedirs(output, exist_ok=True)
    env = StrikeVecEnv(settings.envs, seed=settings.seed, world=settings.world)
    total = settings.iterations or int(settings.minutes * 60)
    bar = tqdm(total=total, unit="it" if settings.iterations else "s", desc="distill", file=sys.stderr)

    def progress(row, frac):
        bar.n = row["iteration"] if settings.iterations else min(int(row["wall_s"]), total)
        bar.set_postfix(loss=f"{row['loss']:.4f}", beta=f"{row['beta']:.2f}",
                        ret=f"{row['student_return_rate']:.2f}", samples=row["samples"])
        bar.refresh()

    layers, mean, std, rows = dagger(env, settings, progress=progress)
    bar.close()
    meta = env.student_metadata()
    meta["hitter_training"] = json.dumps({"method": "dagger", "seed": settings.seed, "samples": rows[-1]["samples"]})
    write_onnx(os.path.join(output, "policy.onnx"), layers, mean, std, meta)
    write_metrics(os.path.join(output, "metrics.csv"), rows)
    plot_curve(os.path.join(output, "curve.png"), rows,
               f"DAgger, {settings.envs} worlds, seed {settings.seed}, {rows[-1]['samples']} samples")
    record = {"command": argv, "settings": asdict(settings), "world_toml": file_text(settings.world),
              "final": rows[-1]}
    atomic_write(os.path.join(output, "train.json"), json.dumps(record, indent=2).encode())
    return rows
