"""Batch strike commands for simulated incoming balls the way a training
environment would: every step, each of N environments has a ball state; the
planner gives the racket target, velocity, orientation, base target and swing
type for all of them at once, and the commands become policy observations.

    .venv/bin/python py-bindings/examples/batch_strikes.py
"""

import numpy as np

import hitter_rs

N = 4096
rng = np.random.default_rng(0)
# Incoming balls just after the opponent's hit (table frame, flying toward -x).
states = np.column_stack([
    rng.uniform(1.2, 1.6, N), rng.uniform(-0.5, 0.5, N), rng.uniform(0.15, 0.4, N),
    rng.uniform(-8, -4, N), rng.uniform(-0.8, 0.8, N), rng.uniform(0.0, 2.0, N),
])
planner = hitter_rs.Planner()
cmd = planner.plan_batch(states)
ok = cmd["feasible"]
print(f"{ok.sum()} of {N} balls get a strike command; "
      f"{(cmd['swing'][ok] == 0).mean():.0%} forehand, strike in {cmd['t_strike'][ok].mean():.3f} s on average")

# The policy sees these commands through HITTER's observation (here with the robot standing still).
n = int(ok.sum())
stand = np.array([-0.312, 0, 0, 0.669, -0.363, 0] * 2 + [0, 0, 0] + [0.2, 0.2, 0, 0.6, 0, 0, 0] + [0.2, -0.2, 0, 0.6, 0, 0, 0])
# The pelvis stands 0.76 m above the floor: at table-top height, z = 0 in the table frame.
base = np.column_stack([cmd["base_target"][ok], np.zeros(n)])
obs = hitter_rs.actor_observation(
    q=np.tile(stand, (n, 1)), dq=np.zeros((n, 29)), base_quat_wxyz=np.tile([1.0, 0, 0, 0], (n, 1)),
    base_ang_vel=np.zeros((n, 3)), base_pos=base, base_target_xy=cmd["base_target"][ok],
    racket_pos=cmd["racket_pos"][ok], racket_vel=cmd["racket_vel"][ok], time_to_strike=cmd["t_strike"][ok],
    prev_action=np.zeros((n, 29)),
)
print("observation batch", obs.shape, obs.dtype, "; first slots:", dict(zip(hitter_rs.observation_names()[8:17], obs[0, 8:17].round(3))))

# Training can also sample commands directly from HITTER's MDP regions.
sampled = hitter_rs.sample_commands(N, seed=1)
print("sampled commands:", {k: v.shape for k, v in sampled.items()})
