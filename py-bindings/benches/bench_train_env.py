#!/usr/bin/env python3
"""Training-environment throughput against MuJoCo stepping the same robot, in one run.

    .venv/bin/python py-bindings/benches/bench_train_env.py [--seconds 20]

Measures `hitter_rs.train.StrikeVecEnv` (50 Hz steps: 10 physics steps of 2 ms,
the planner on every 360 Hz mocap frame, the teacher at 250 Hz, observations)
with one world on one thread and with two worlds on two threads, and MuJoCo
stepping the project's URDF (`g1_29dof_hitter.urdf`) at 2 ms with explicit PD
at the teacher's gains and g1_model's armature holding the ready pose, pelvis welded (as the kinematic base: no legs
dynamics) and free on a floor, one thread. Prints one JSON object; the ratio
is our physics steps per second per core over MuJoCo's.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
URDF = ROOT / "crates/g1_model/models/g1_29dof_hitter.urdf"


def bench_env(worlds, seconds, expert):
    from hitter_rs.train import StrikeVecEnv

    env = StrikeVecEnv(worlds, seed=9, threads=worlds)
    env.reset()
    zeros = np.zeros((worlds, 29), np.float32)
    mask = np.full(worlds, expert)
    for _ in range(20):
        env.step(zeros, mask)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(zeros, mask)
        steps += 1
    wall = time.perf_counter() - start
    return steps * worlds / wall


def bench_mujoco(seconds, floating):
    import mujoco

    sys.path.insert(0, str(ROOT / "crates/g1_sim/benches"))
    from mujoco_walk import armature

    from hitter_rs.train import StrikeVecEnv

    spec = mujoco.MjSpec.from_file(str(URDF))
    spec.option.timestep = 0.002
    if floating:
        spec.worldbody.first_body().add_freejoint()
        floor = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1])
        floor.contype, floor.conaffinity = 0, 1
        for g in spec.geoms:
            if g is not floor:
                g.contype, g.conaffinity = 1, 0
    # The teacher's gains and g1_model's rotor armature, joint by joint (SDK order).
    meta = StrikeVecEnv.student_metadata()
    names = meta["joint_names"].split(",")
    for i, name in enumerate(names):
        spec.joint(name).armature = armature(i)
    model = spec.compile()
    data = mujoco.MjData(model)
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in names])
    vadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in names])
    if floating:
        data.qpos[2] = 0.8
    q0 = np.array([float(v) for v in meta["default_joint_pos"].split(",")])
    data.qpos[qadr] = q0
    kp = np.array([float(v) for v in meta["joint_stiffness"].split(",")])
    kd = np.array([float(v) for v in meta["joint_damping"].split(",")])
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(100):
            data.qfrc_applied[vadr] = kp * (q0 - data.qpos[qadr]) - kd * data.qvel[vadr]
            mujoco.mj_step(model, data)
        steps += 100
    rate = steps / (time.perf_counter() - start)
    if not np.isfinite(data.qpos).all() or data.time < 0.5 * steps * 0.002:
        raise RuntimeError("MuJoCo went unstable (it resets on NaN): the numbers would mean nothing")
    return rate, mujoco.__version__


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=20.0, help="per measurement")
    a = p.parse_args()
    physics_per_env_step = 10
    env1 = bench_env(1, a.seconds, expert=False)
    env1_teacher = bench_env(1, a.seconds, expert=True)
    env2 = bench_env(2, a.seconds, expert=False)
    mj_fixed, version = bench_mujoco(a.seconds, floating=False)
    mj_free, _ = bench_mujoco(a.seconds, floating=True)
    per_core = env1 * physics_per_env_step
    print(json.dumps({
        "cpus": os.cpu_count(),
        "env_steps_per_s_1_world_1_thread": round(env1, 1),
        "env_steps_per_s_1_world_teacher_acting": round(env1_teacher, 1),
        "env_steps_per_s_2_worlds_2_threads": round(env2, 1),
        "physics_steps_per_s_per_core": round(per_core, 1),
        "mujoco": version,
        "mujoco_steps_per_s_fixed_base": round(mj_fixed, 1),
        "mujoco_steps_per_s_floating_base": round(mj_free, 1),
        "ratio_per_core_vs_mujoco_fixed": round(per_core / mj_fixed, 3),
        "ratio_per_core_vs_mujoco_floating": round(per_core / mj_free, 3),
        "scaling_2_threads": round(env2 / env1, 2),
    }, indent=1))


if __name__ == "__main__":
    main()
