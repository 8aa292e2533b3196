"""PPO fine-tuning of a distilled actor with skrl (JAX backend), asymmetric:
the actor sees HITTER's 104-float observation, the critic the 208-float
critic observation. The actor starts from a ``policy.onnx`` (its normaliser
folded into the first layer, so the network is exactly the file's); the
critic starts fresh and is given ``warmup`` iterations of value-only updates
before the actor may move."""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class PpoSettings:
    iterations: int = 50
    envs: int = 16
    seed: int = 0
    #: steps per world per iteration (skrl's rollouts)
    rollouts: int = 32
    learning_epochs: int = 4
    mini_batches: int = 4
    #: 3e-5 took the distilled actor from 80% returns to none in 50 iterations
    policy_lr: float = 1e-6
    #: an epoch stops when the KL divergence from the rollout's policy exceeds this
    kl_threshold: float = 0.01
    value_lr: float = 1e-3
    #: initial exploration noise, raw action units. The strike is sensitive to
    #: joint noise at the teacher's stiff gains: the distilled actor, ~40 balls
    #: each, returned 66% without noise, 44% at 0.01, none at 0.03 (10% at 0.03
    #: when the observation shows the mean action, as this loop does).
    init_std: float = 0.005
    #: iterations of value-only updates before the actor is trained
    warmup: int = 10
    #: a world file (``hitter sim --world``), as ``distill --world``
    world: str | None = None
    #: a TOML file of reward weights (keys of ``rehearsal::training::RewardWeights``;
    #: missing keys keep their defaults, docs/training.md)
    rewards: str | None = None
    discount: float = 0.99
    gae_lambda: float = 0.95
    #: every this many iterations (0: never) the actor's mean plays
    #: ``eval_balls`` balls in fresh worlds seeded ``eval_seed`` (the same balls
    #: each time, none of them a training or ``hitter sim --seed`` ball), and
    #: ``policy.onnx`` is the checkpoint, the start included, that returned most
    eval_every: int = 10
    eval_balls: int = 128
    eval_seed: int = 1_000_000
    #: a checkpoint replaces the best one only when it returns more by this many
    #: standard errors of a difference of two such evaluations (``sqrt(2 n p (1 - p))``
    #: at the best's rate ``p``): one lucky evaluation is not an improvement
    eval_margin: float = 1.0


def read_actor(path):
    """The Gemm/Elu actor of an exported ``policy.onnx``, normaliser folded:
    ``[(W (out, in), b), ...]`` computing the same function on raw observations."""
    import onnx
    from onnx import numpy_helper

    try:
        model = onnx.load(str(path))
    except OSError:
        raise
    except Exception as e:  # protobuf's DecodeError and onnx's own: the file is not a model
        raise ValueError(f"{path}: not an ONNX model ({e})") from None
    init = {t.name: numpy_helper.to_array(t).astype(np.float64) for t in model.graph.initializer}
    ops = [n.op_type for n in model.graph.node]
    if ops[:2] != ["Sub", "Div"] or "Gemm" not in ops or "obs_mean" not in init:
        raise ValueError(f"{path}: not an actor exported by hitter_rs.train (nodes {ops})")
    mean, std = init["obs_mean"], init["obs_std"]
    layers, k = [], 0
    while f"w{k}" in init:
        layers.append((init[f"w{k}"], init[f"b{k}"]))
        k += 1
    w0, b0 = layers[0]
    layers[0] = (w0 / std, b0 - (w0 / std) @ mean)
    meta = {p.key: p.value for p in model.metadata_props}
    return [(w.astype(np.float32), b.astype(np.float32)) for w, b in layers], meta


class _Hold:
    """A learning-rate "scheduler" that changes nothing (skrl then passes the
    agent's current rate to every update, which the loop sets)."""

    def __init__(self, **_):
        pass

    def __call__(self, timestep):
        return 1.0


def _models(obs_space, state_space, act_space, hidden, init_std):
    import flax.linen as nn
    import jax.numpy as jnp
    from skrl.models.jax import DeterministicMixin, GaussianMixin, Model

    class Actor(GaussianMixin, Model):
        def __init__(self, observation_space=None, state_space=None, action_space=None, device=None, **kwargs):
            Model.__init__(self, observation_space=observation_space, state_space=state_space,
                           action_space=action_space, device=device, **kwargs)
            GaussianMixin.__init__(self, clip_actions=False, clip_log_std=True, min_log_std=-5, max_log_std=0.5)

        @nn.compact
        def __call__(self, inputs, role):
            x = inputs["observations"]
            for i, h in enumerate(hidden):
                x = nn.elu(nn.Dense(h, name=f"l{i}")(x))
            x = nn.Dense(act_space.shape[0], name=f"l{len(hidden)}")(x)
            log_std = self.param("log_std", lambda _: jnp.full(act_space.shape[0], np.log(init_std)))
            return x, {"log_std": log_std}

    class Critic(DeterministicMixin, Model):
        def __init__(self, observation_space=None, state_space=None, action_space=None, device=None, **kwargs):
            Model.__init__(self, observation_space=observation_space, state_space=state_space,
                           action_space=action_space, device=device, **kwargs)
            DeterministicMixin.__init__(self)

        @nn.compact
        def __call__(self, inputs, role):
            x = inputs["states"]
            for h in hidden:
                x = nn.elu(nn.Dense(h)(x))
            return nn.Dense(1)(x), {}

    spaces = dict(observation_space=obs_space, state_space=state_space, action_space=act_space)
    return Actor(**spaces), Critic(**spaces)


class _SkrlEnv:
    """StrikeVecEnv as skrl's JAX wrapper expects it (observations, critic
    states, rewards as (N, 1)), recording what each iteration earned."""

    def __init__(self, env):
        import gymnasium
        import jax

        self.env, self.num_envs, self.num_agents = env, env.num_envs, 1
        self.device = jax.devices()[0]
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (env.actor_dim,), np.float32)
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, (env.critic_dim,), np.float32)
        self.action_space = gymnasium.spaces.Box(-np.inf, np.inf, (29,), np.float32)
        self._state = None
        self.rewards, self.outcomes = [], []

    def reset(self):
        obs, info = self.env.reset()
        self._state = info["critic_obs"]
        return obs, {}

    def step(self, actions, shown=None):
        obs, reward, term, trunc, info = self.env.step(np.asarray(actions, dtype=np.float32), shown=shown)
        self._state = info["critic_obs"]
        self.rewards.append(reward)
        self.outcomes += [int(o) for o in info["outcome"][term | trunc]]
        col = lambda a: a.reshape(-1, 1)  # noqa: E731
        return obs, col(reward.astype(np.float32)), col(term), col(trunc), {}

    def state(self):
        return self._state

    def render(self, *a, **k):
        return None

    def close(self):
        pass


def _set_actor(policy, layers):
    import jax.numpy as jnp

    params = policy.state_dict.params
    inner = dict(params["params"])
    for i, (w, b) in enumerate(layers):
        inner[f"l{i}"] = {"kernel": jnp.asarray(w.T), "bias": jnp.asarray(b)}
    policy.state_dict = policy.state_dict.replace(params={**params, "params": inner})


def actor_mean(layers, obs):
    """The actor's mean action (numpy): ``layers`` as :func:`read_actor` gives them."""
    x = np.asarray(obs, np.float32)
    for w, b in layers[:-1]:
        x = x @ w.T + b
        x = np.where(x > 0, x, np.expm1(np.minimum(x, 0)))
    w, b = layers[-1]
    return (x @ w.T + b).astype(np.float32)


def evaluate(layers, envs, balls, seed, world=None):
    """``(returned, played)``: the actor's mean, without exploration, on the
    first ``balls // envs`` balls of each of ``envs`` fresh worlds seeded
    ``seed`` -- the same serves at every call, so checkpoints meet the same balls."""
    from .env import StrikeVecEnv

    per_world = max(1, balls // envs)
    env = StrikeVecEnv(envs, seed=seed, world=world)
    obs, _ = env.reset()
    played, returned = np.zeros(envs, int), 0
    while (played < per_world).any():
        obs, _, term, trunc, info = env.step(actor_mean(layers, obs))
        for k in np.nonzero((term | trunc) & (played < per_world))[0]:
            played[k] += 1
            returned += int(info["outcome"][k]) == 3
    env.close()
    return returned, envs * per_world


def _difference_se(returned, played):
    """The standard error, in balls, of the difference of two evaluations of
    ``played`` balls that each return at the rate ``returned / played``."""
    p = returned / played
    return float(np.sqrt(2.0 * played * p * (1.0 - p)))


def _actor_layers(policy, n):
    p = policy.state_dict.params["params"]
    return [(np.asarray(p[f"l{i}"]["kernel"]).T.copy(), np.asarray(p[f"l{i}"]["bias"])) for i in range(n)]


def run(init, output, settings: PpoSettings, argv=None):
    """``python -m hitter_rs.train ppo``: fine-tunes ``init`` and writes
    ``policy.onnx``, ``metrics.csv``, ``curve.png``, ``train.json``."""
    import jax
    from skrl import config as skrl_config
    from skrl.agents.jax.ppo import PPO, PPO_CFG
    from skrl.memories.jax import RandomMemory
    from skrl.resources.preprocessors.jax import RunningStandardScaler
    from tqdm import tqdm

    from .distill import write_metrics
    from .env import StrikeVecEnv, file_text
    from .export import atomic_write, copy_with_metadata, write_onnx

    skrl_config.jax.key = jax.random.PRNGKey(settings.seed)
    layers, meta = read_actor(init)
    hidden = tuple(w.shape[0] for w, _ in layers[:-1])
    os.makedirs(output, exist_ok=True)
    rewards_toml = file_text(settings.rewards)
    try:
        env = _SkrlEnv(StrikeVecEnv(settings.envs, seed=settings.seed, world=settings.world, rewards=rewards_toml))
    except ValueError as e:
        if settings.rewards is None or not str(e).startswith("reward weights"):
            raise
        raise ValueError(f"{settings.rewards}: {e}") from None
    policy, value = _models(env.observation_space, env.state_space, env.action_space, hidden, settings.init_std)
    for m, role in ((policy, "policy"), (value, "value")):
        m.init_state_dict(role=role)
    _set_actor(policy, layers)
    cfg = PPO_CFG(
        rollouts=settings.rollouts,
        learning_epochs=settings.learning_epochs,
        mini_batches=settings.mini_batches,
        discount_factor=settings.discount,
        gae_lambda=settings.gae_lambda,
        # The actor's rate is passed at every update (a scheduler that holds
        # it): 0 during the critic's warm-up, then settings.policy_lr.
        learning_rate=(0.0, settings.value_lr),
        learning_rate_scheduler=(_Hold, None),
        learning_rate_scheduler_kwargs=({}, {}),
        state_preprocessor=RunningStandardScaler,
        state_preprocessor_kwargs={"size": env.state_space},
        value_preprocessor=RunningStandardScaler,
        value_preprocessor_kwargs={"size": 1},
        entropy_loss_scale=0.0,
        kl_threshold=settings.kl_threshold,
    )
    cfg.experiment.write_interval = 0
    cfg.experiment.checkpoint_interval = 0
    cfg.experiment.directory = os.path.join(output, "skrl")
    memory = RandomMemory(memory_size=settings.rollouts, num_envs=settings.envs)
    agent = PPO(models={"policy": policy, "value": value}, memory=memory, observation_space=env.observation_space,
                state_space=env.state_space, action_space=env.action_space, cfg=cfg)
    agent.init()
    # Without the training mode skrl's agent acts but never updates (what
    # skrl's own trainers switch on).
    agent.enable_training_mode(True)
    def evaluate_actor(actor):
        return evaluate(actor, settings.envs, settings.eval_balls, settings.eval_seed, settings.world)

    best = None  # (iteration, layers, returned) of the best checkpoint
    if settings.eval_every:
        start_eval = evaluate_actor(layers)
        best = (0, layers, start_eval[0])
    obs, _ = env.reset()
    states = env.state()
    rows, started = [], time.monotonic()
    total = settings.iterations * settings.rollouts
    bar = tqdm(total=settings.iterations, unit="it", desc="ppo", file=sys.stderr)
    for t in range(total):
        it = t // settings.rollouts
        if t % settings.rollouts == 0 and it == settings.warmup:
            # The critic has learnt the values of the start; now the actor may move.
            agent.policy_learning_rate = settings.policy_lr
        agent.pre_interaction(timestep=t, timesteps=total)
        actions, outputs = agent.act(obs, states, timestep=t, timesteps=total)
        # The observation shows the mean action, as a deployed actor sees its own.
        next_obs, reward, term, trunc, infos = env.step(actions, shown=np.asarray(outputs["mean_actions"]))
        next_states = env.state()
        agent.record_transition(observations=obs, states=states, actions=actions, rewards=reward,
                                next_observations=next_obs, next_states=next_states, terminated=term,
                                truncated=trunc, infos=infos, timestep=t, timesteps=total)
        agent.post_interaction(timestep=t, timesteps=total)
        obs, states = next_obs, next_states
        if (t + 1) % settings.rollouts == 0:
            evaluated = float("nan")
            if settings.eval_every and ((it + 1) % settings.eval_every == 0 or it + 1 == settings.iterations):
                current = _actor_layers(policy, len(layers))
                got, _ = evaluate_actor(current)
                evaluated = got / start_eval[1]
                if got > best[2] + settings.eval_margin * _difference_se(best[2], start_eval[1]):
                    best = (it + 1, current, got)
            r = np.concatenate(env.rewards)
            outs = env.outcomes
            rows.append({
                "iteration": it + 1,
                "wall_s": round(time.monotonic() - started, 2),
                "samples": (t + 1) * settings.envs,
                "reward_mean": float(r.mean()),
                "episodes": len(outs),
                "return_rate": float(np.mean([o == 3 for o in outs])) if outs else float("nan"),
                "actor_training": int(it >= settings.warmup),
                "loss": float("nan"),
                "eval_return_rate": evaluated,
                "student_return_rate": float(np.mean([o == 3 for o in outs])) if outs else float("nan"),
                "beta": 0.0,
            })
            env.rewards, env.outcomes = [], []
            bar.update(1)
            bar.set_postfix(reward=f"{rows[-1]['reward_mean']:.3f}", ret=f"{rows[-1]['return_rate']:.2f}",
                            eval=f"{evaluated:.2f}")
    bar.close()
    agent.enable_training_mode(False)
    out_meta = {k: v for k, v in meta.items() if k != "hitter_training"}
    out_meta["hitter_training"] = json.dumps({"method": "ppo", "init": os.fspath(init), "seed": settings.seed,
                                              "iterations": settings.iterations,
                                              "kept_iteration": settings.iterations if best is None else best[0]})
    n_in = layers[0][0].shape[1]
    last = _actor_layers(policy, len(layers))
    if best is not None and best[0] == 0:
        # The start kept: its file's network exactly, not the fold of its normaliser
        # (equal to 1e-5, yet a chaotic session turns that into other balls).
        copy_with_metadata(init, os.path.join(output, "policy.onnx"), out_meta)
    else:
        write_onnx(os.path.join(output, "policy.onnx"), last if best is None else best[1], np.zeros(n_in),
                   np.ones(n_in), out_meta)
    if best is not None:
        write_onnx(os.path.join(output, "last.onnx"), last, np.zeros(n_in), np.ones(n_in), out_meta)
    write_metrics(os.path.join(output, "metrics.csv"), rows)
    _plot_rewards(os.path.join(output, "curve.png"), rows, f"PPO from {os.path.basename(os.fspath(init))}, "
                                                           f"{settings.envs} worlds, seed {settings.seed}")
    record = {"command": argv, "init": os.fspath(init), "settings": asdict(settings),
              "world_toml": file_text(settings.world), "rewards_toml": rewards_toml,
              "final": rows[-1]}
    if best is not None:
        record["best"] = {"iteration": best[0], "eval_returned": best[2], "start_eval_returned": start_eval[0],
                          "eval_balls": start_eval[1]}
    atomic_write(os.path.join(output, "train.json"), json.dumps(record, indent=2).encode())
    return rows


def _plot_rewards(path, rows, title):
    """Reward per step and returns against the iteration (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .export import save_figure

    it = [r["iteration"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(it, [r["reward_mean"] for r in rows], color="tab:blue", label="mean reward per step")
    ax.set_xlabel("iteration")
    ax.set_ylabel("reward", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(it, [r["return_rate"] for r in rows], color="tab:red", label="returns (balls ending in the iteration)")
    evaluated = [(r["iteration"], r["eval_return_rate"]) for r in rows if not np.isnan(r["eval_return_rate"])]
    if evaluated:
        ax2.plot(*zip(*evaluated), "o-", color="tab:green", label="returns of the mean actor (evaluation)")
    ax2.set_ylim(0, 1.02)
    warm = [r["iteration"] for r in rows if not r["actor_training"]]
    if warm:
        ax.axvspan(0, max(warm), color="0.9", label="critic warm-up")
    save_figure(fig, ax, ax2, title, path, legend="lower right")
