"""The batched training environment (Gymnasium's vector-env API)."""

from __future__ import annotations

import os

import numpy as np

from .. import _hitter_rs

NUM_JOINTS = 29

try:  # Gymnasium is optional: the class works without it, with the same API.
    import gymnasium as _gym

    _Base = _gym.vector.VectorEnv
except ImportError:  # pragma: no cover - exercised where gymnasium is absent
    _gym = None
    _Base = object


def file_text(path: str | os.PathLike | None) -> str | None:
    """The text of file ``path`` (``None`` without one): a world or reward
    file, recorded in a run's ``train.json`` so that what it trained in
    travels with it."""
    if path is None:
        return None
    with open(path, encoding="utf-8") as f:
        return f.read()


class StrikeVecEnv(_Base):
    """``num_envs`` worlds playing protocol serves, one episode per ball.

    Actions are raw policy actions, ``(N, 29)`` float32 in the Unitree SDK
    joint order: joint targets ``q_ready + 0.5 * a`` at the teacher's PD gains,
    held for one 50 Hz step. Observations are HITTER's 104-float actor
    observation built by the runtime's own builder; ``info`` carries the
    critic observation (``critic_obs``), the teacher's action at the new
    state (``teacher_action``, the distillation label), each reward term
    (``reward_terms``, columns :attr:`reward_names`) and ``outcome`` (0 not
    over, 1 missed, 2 hit not returned, 3 returned). Finished worlds serve
    their next ball in the same step (the observation is its first).

    ``world`` is a world file (``hitter sim --world``, docs/simulator.md): the
    simulated ball and mocap, and with ``[random]`` a fresh draw of the ball's
    keys for every served ball (domain randomisation); the planner keeps its
    own model, as it does in ``hitter sim``.
    """

    metadata = {"autoreset_mode": "SameStep"}

    def __init__(self, num_envs: int, seed: int = 0, base: str = "kinematic", rewards: str | None = None,
                 threads: int | None = None, world: str | os.PathLike | None = None):
        self._batch = _hitter_rs.StrikeEnvBatch(num_envs, seed=seed, base=base, rewards=rewards, threads=threads,
                                                world=None if world is None else os.fspath(world))
        self.num_envs = num_envs
        self.actor_dim = self._batch.actor_dim
        self.critic_dim = self._batch.critic_dim
        self.reward_names = list(_hitter_rs.StrikeEnvBatch.reward_names())
        self._last = None
        if _gym is not None:
            box = _gym.spaces.Box
            self.single_observation_space = box(-np.inf, np.inf, (self.actor_dim,), np.float32)
            self.single_action_space = box(-np.inf, np.inf, (NUM_JOINTS,), np.float32)
            self.observation_space = box(-np.inf, np.inf, (num_envs, self.actor_dim), np.float32)
            self.action_space = box(-np.inf, np.inf, (num_envs, NUM_JOINTS), np.float32)

    @staticmethod
    def student_metadata() -> dict[str, str]:
        """The ``metadata_props`` a policy trained here must carry."""
        return dict(_hitter_rs.StrikeEnvBatch.student_metadata())

    def _info(self, out) -> dict:
        return {k: out[k] for k in ("critic_obs", "teacher_action", "reward_terms", "outcome")}

    def reset(self, *, seed=None, options=None):
        """The current observations (worlds are made when the env is; ``seed``
        is fixed at construction, a different one is an error)."""
        if seed is not None:
            raise ValueError("StrikeVecEnv is seeded at construction: StrikeVecEnv(n, seed=...)")
        out = self._batch.observe()
        self._last = out
        return out["obs"], self._info(out)

    def step(self, actions, expert=None, shown=None):
        """One 50 Hz step; rows where ``expert`` is True let the teacher act;
        ``shown`` (N, 29): what the next observations show as the previous
        action instead of ``actions`` (an exploring learner's mean action,
        so that its noise does not feed back into its input)."""
        a = np.ascontiguousarray(actions, dtype=np.float32)
        e = None if expert is None else np.ascontiguousarray(expert, dtype=bool)
        s = None if shown is None else np.ascontiguousarray(shown, dtype=np.float32)
        out = self._batch.step(a, e, s)
        self._last = out
        terminated = out["done"] & ~out["truncated"]
        return out["obs"], out["reward"], terminated, out["truncated"], self._info(out)

    def teacher_action(self) -> np.ndarray:
        """The teacher's action at the current states (the label of the last observation)."""
        if self._last is None:
            self.reset()
        return self._last["teacher_action"]

    def close(self, **kwargs):
        self._batch = None
