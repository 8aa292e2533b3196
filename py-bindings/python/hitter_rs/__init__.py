"""hitter_rs: the hitter-rs ball model, estimator, strike planner and
observation builder for Python training code.

The numbers are exactly those of the Rust crates (and of the ``hitter`` CLI):
training and deployment cannot drift apart. Batched calls take ``(N, k)``
float64 (or float32) numpy arrays, release the GIL and split the work over
threads. Bad shapes and values raise ``ValueError``.

>>> import numpy as np, hitter_rs
>>> hit = hitter_rs.predict([1.4, 0.1, 0.3, -5.5, -0.2, 1.2])
>>> hit.valid, hit.bounces
(True, 1)
"""

from __future__ import annotations

import numpy as _np

from ._hitter_rs import (  # noqa: F401
    ACTOR_DIM,
    BallEstimate,
    BallParams,
    Estimator,
    EstimatorBatch,
    HitPrediction,
    Planner,
    StrikeCommand,
    Table,
    fit_params,
    observation_names,
    predict,
    predict_batch,
    sample_commands,
)
from ._hitter_rs import actor_observation_batch as _actor
from ._hitter_rs import critic_observation_batch as _critic

__all__ = [
    "ACTOR_DIM", "BallEstimate", "BallParams", "Estimator", "EstimatorBatch", "HitPrediction", "Planner",
    "StrikeCommand", "Table", "actor_observation", "critic_observation", "fit_params", "observation_names",
    "predict", "predict_batch", "sample_commands",
]


def _rows(x, width):
    a = _np.ascontiguousarray(_np.atleast_2d(_np.asarray(x, dtype=_np.float64)))
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"expected shape ({width},) or (N, {width}), got {_np.shape(x)}")
    return a


def actor_observation(q, dq, base_quat_wxyz, base_ang_vel, base_pos, base_target_xy, racket_pos, racket_vel,
                      time_to_strike, prev_action, joint_order="isaac", config=None):
    """HITTER's 104-float actor observation in the runtime's exact layout.

    Joint inputs are in the Unitree SDK order; the output's joint terms are in
    ``joint_order`` ("isaac": the policy's breadth-first order, or "sdk").
    Pass single vectors for one observation (returns ``(104,)``) or ``(N, ·)``
    arrays for a batch (returns ``(N, 104)``); float32.
    """
    single = _np.ndim(q) == 1
    out = _actor(_rows(q, 29), _rows(dq, 29), _rows(base_quat_wxyz, 4), _rows(base_ang_vel, 3), _rows(base_pos, 3),
                 _rows(base_target_xy, 2), _rows(racket_pos, 3), _rows(racket_vel, 3),
                 _np.atleast_1d(_np.asarray(time_to_strike, dtype=_np.float64)), _rows(prev_action, 29),
                 joint_order, config)
    return out[0] if single else out


def critic_observation(q, dq, base_quat_wxyz, base_ang_vel, base_pos, base_target_xy, racket_pos, racket_vel,
                       time_to_strike, prev_action, base_lin_vel, body_poses, time_left, ref_q, ref_dq,
                       joint_order="isaac", config=None):
    """The critic observation: the actor's plus base linear velocity, body poses
    (7 per body in the configured order), time left and reference joints."""
    single = _np.ndim(q) == 1
    poses = _np.asarray(body_poses, dtype=_np.float64)
    poses = poses.reshape(1 if single else poses.shape[0], -1)
    out = _critic(_rows(q, 29), _rows(dq, 29), _rows(base_quat_wxyz, 4), _rows(base_ang_vel, 3), _rows(base_pos, 3),
                  _rows(base_target_xy, 2), _rows(racket_pos, 3), _rows(racket_vel, 3),
                  _np.atleast_1d(_np.asarray(time_to_strike, dtype=_np.float64)), _rows(prev_action, 29),
                  _rows(base_lin_vel, 3), _np.ascontiguousarray(poses),
                  _np.atleast_1d(_np.asarray(time_left, dtype=_np.float64)), _rows(ref_q, 29), _rows(ref_dq, 29),
                  joint_order, config)
    return out[0] if single else out
