"""Training HITTER's whole-body policy on hitter-rs's own simulator.

- :class:`StrikeVecEnv`: N simulated worlds of HITTER's strike MDP stepped in
  Rust on threads (GIL released), with Gymnasium's vector-env API.
- :mod:`hitter_rs.train.distill`: DAgger distillation of the model striking
  controller into HITTER's 104 -> [512, 256, 128] -> 29 ELU actor (JAX + optax).
- :mod:`hitter_rs.train.ppo`: PPO fine-tuning of a distilled actor with skrl
  (JAX backend), the critic on the privileged observation.
- :mod:`hitter_rs.train.export`: the actor as ONNX with the ``metadata_props``
  Isaac Lab / BeyondMimic write, loaded by ``hitter sim --controller`` as is.

Command line: ``python -m hitter_rs.train distill --output DIR [--minutes M]`` and
``python -m hitter_rs.train ppo --init DIR/policy.onnx --output DIR2 [--iterations N]``.
Install what it needs with ``pip install './py-bindings[train]'`` (CPU only).
"""

from .env import StrikeVecEnv  # noqa: F401

__all__ = ["StrikeVecEnv"]
