#!/usr/bin/env python3
"""Sim-to-sim check of `hitter sim walk`: the same locomotion policy on the same URDF in MuJoCo.

    .venv/bin/pip install mujoco onnxruntime        # once
    .venv/bin/python crates/g1_sim/benches/mujoco_walk.py --compare target/release/hitter

Runs holosoma's `ppo_g1_29dof.onnx` (scripts/fetch-policy) through onnxruntime
on the project's `g1_29dof_hitter.urdf` in MuJoCo, with the set-up `hitter sim
walk` uses: a floating base, explicit PD `kp (q* - q) - kd dq` at the policy's
gains every 2 ms step, clamped to the URDF effort limits, rotor armature as
g1_model's, 50 Hz policy, 1 s standing then the command. Prints the same JSON
keys as `hitter sim walk --json`. With `--compare HITTER` it also runs `hitter
sim walk` for the same commands (and for 60 s of seeded random commands,
segment by segment) and prints one table with both simulators, the relative
error and whether it passes (within 30% or 0.06 m/s, no fall).

The observation is built independently of the Rust runtime, from holosoma's
own definition (policies/base.py, locomotion.py, config_values/observation.py:
terms in sorted order, base_ang_vel x 0.25, dof_vel x 0.05, phase clock).
"""

import argparse
import json
import math
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import onnxruntime as ort

ROOT = Path(__file__).resolve().parents[3]
URDF = ROOT / "crates/g1_model/models/g1_29dof_hitter.urdf"
DT = 0.002
DECIMATION = 10
STAND_S = 1.0
DEFAULT = np.array([
    -0.312, 0.0, 0.0, 0.669, -0.363, 0.0,
    -0.312, 0.0, 0.0, 0.669, -0.363, 0.0,
    0.0, 0.0, 0.0,
    0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
    0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
])
A5020, A7520_14, A7520_22, A4010 = 0.003609725, 0.01017752, 0.025101925, 0.00425


def armature(sdk: int) -> float:
    if sdk in (0, 2, 6, 8, 12):
        return A7520_14
    if sdk in (1, 3, 7, 9):
        return A7520_22
    if sdk in (4, 5, 10, 11, 13, 14):
        return 2 * A5020
    if sdk in (20, 21, 27, 28):
        return A4010
    return A5020


def default_policy() -> Path:
    out = subprocess.run([str(ROOT / "scripts/fetch-policy")], check=True, capture_output=True, text=True)
    return Path(out.stdout.strip())


class Walker:
    def __init__(self, policy: Path):
        self.session = ort.InferenceSession(str(policy), providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        self.names = json.loads(meta["dof_names"])
        self.kp = np.array(json.loads(meta["kp"]))
        self.kd = np.array(json.loads(meta["kd"]))
        spec = mujoco.MjSpec.from_file(str(URDF))
        spec.option.timestep = DT
        pelvis = spec.worldbody.first_body()
        pelvis.add_freejoint()
        # g1_sim's robot links touch the world, never each other.
        for g in spec.geoms:
            g.contype, g.conaffinity = 1, 0
        floor = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1], friction=[1.0, 0.005, 0.0001])
        floor.contype, floor.conaffinity = 0, 1
        for i, name in enumerate(self.names):
            spec.joint(name).armature = armature(i)
        self.model = spec.compile()
        m = self.model
        self.qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.names])
        self.vadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in self.names])
        self.lower = np.array([m.jnt_range[m.joint(n).id][0] for n in self.names])
        self.upper = np.array([m.jnt_range[m.joint(n).id][1] for n in self.names])

        # MuJoCo's URDF import keeps the position limits, not the effort limits.
        tree = ET.parse(URDF)
        limits = {j.get("name"): float(j.find("limit").get("effort")) for j in tree.iter("joint") if j.find("limit") is not None}
        self.effort = np.array([limits[n] for n in self.names])

    def run(self, schedule, seconds: float):
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[self.qadr] = DEFAULT
        mujoco.mj_forward(m, d)
        # Soles 1 mm above the floor, as g1_sim spawns.
        lowest = min(d.geom_xpos[g][2] - (m.geom_size[g][2] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else 0.0)
                     for g in range(m.ngeom) if m.geom_bodyid[g] != 0)
        d.qpos[2] -= lowest - 0.001
        mujoco.mj_forward(m, d)
        action = np.zeros(29, dtype=np.float32)
        phase = np.array([0.0, math.pi])
        standing = False
        target = DEFAULT.copy()
        samples, fell_at, z_min = [], None, float("inf")
        steps = int(round(seconds / DT))
        start = time.perf_counter()
        first_obs = None
        for i in range(steps):
            if i % DECIMATION == 0:
                t = i * DT
                cmd = [c for s, c in schedule if s <= t + 1e-9][-1]
                phase = np.fmod(phase + 2 * math.pi * 0.02 + math.pi, 2 * math.pi) - math.pi
                if math.hypot(cmd[0], cmd[1]) < 0.01 and abs(cmd[2]) < 0.01:
                    phase, standing = np.array([math.pi, math.pi]), True
                elif standing:
                    phase, standing = np.array([0.0, math.pi]), False
                quat = d.qpos[3:7]  # w x y z
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, quat)
                rot = rot.reshape(3, 3)
                ang_vel = d.qvel[3:6]  # body frame for a free joint
                lin_vel = rot.T @ d.qvel[0:3]
                gravity = rot.T @ np.array([0.0, 0.0, -1.0])
                q, dq = d.qpos[self.qadr], d.qvel[self.vadr]
                terms = {
                    "actions": action,
                    "base_ang_vel": ang_vel * 0.25,
                    "command_ang_vel": [cmd[2]],
                    "command_lin_vel": cmd[:2],
                    "cos_phase": np.cos(phase),
                    "dof_pos": q - DEFAULT,
                    "dof_vel": dq * 0.05,
                    "projected_gravity": gravity,
                    "sin_phase": np.sin(phase),
                }
                obs = np.concatenate([np.asarray(terms[k], dtype=np.float32) for k in sorted(terms)])[None, :]
                if first_obs is None:
                    first_obs = obs[0].tolist()
                action = np.clip(self.session.run(None, {"actor_obs": obs})[0][0], -100, 100).astype(np.float32)
                target = np.clip(DEFAULT + 0.25 * action, self.lower, self.upper)
                samples.append((t, [lin_vel[0], lin_vel[1], ang_vel[2]]))
            q, dq = d.qpos[self.qadr], d.qvel[self.vadr]
            tau = np.clip(self.kp * (target - q) - self.kd * dq, -self.effort, self.effort)
            d.qfrc_applied[:] = 0.0
            d.qfrc_applied[self.vadr] = tau
            mujoco.mj_step(m, d)
            height = d.qpos[2]
            z_min = min(z_min, height)
            up = np.zeros(9)
            mujoco.mju_quat2Mat(up, d.qpos[3:7])
            if height < 0.45 or math.acos(max(-1.0, min(1.0, up[8]))) > 1.0:
                fell_at = (i + 1) * DT
                break
        wall = time.perf_counter() - start
        end = (i + 1) * DT

        def mean(a, b):
            inside = [v for t, v in samples if a <= t < b]
            return np.mean(inside, axis=0).tolist() if inside else [0.0, 0.0, 0.0]

        segments = []
        for k, (s, c) in enumerate(schedule[1:], start=1):
            stop = schedule[k + 1][0] if k + 1 < len(schedule) else seconds
            segments.append({"start": s, "end": stop, "command": list(c), "mean_velocity": mean(0.5 * (s + stop), min(stop, end))})
        return {
            "engine": f"mujoco {mujoco.__version__}",
            "mean_velocity": mean(0.5 * seconds, end),
            "fell": fell_at is not None,
            "fell_at": fell_at,
            "pelvis_z_min": z_min,
            "steps": i + 1,
            "sim_s": end,
            "wall_s": wall,
            "segments": segments,
            "first_observation": first_obs,
        }


def hitter_walk(hitter: str, args) -> dict:
    out = subprocess.run([hitter, "sim", "walk", "--json", *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def close(ours: float, theirs: float) -> bool:
    return abs(ours - theirs) <= max(0.06, 0.3 * abs(theirs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", type=Path, help="ppo_g1_29dof.onnx (default: scripts/fetch-policy)")
    ap.add_argument("--command", default="0.5,0,0", help="VX,VY,WZ (without --compare)")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--compare", metavar="HITTER", help="also run `HITTER sim walk` and print the comparison")
    ap.add_argument("--random-seconds", type=float, default=60.0, help="length of the random-command run of --compare")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    walker = Walker(a.policy or default_policy())
    if not a.compare:
        cmd = [float(v) for v in a.command.split(",")]
        print(json.dumps(walker.run([(0.0, [0.0, 0.0, 0.0]), (STAND_S, cmd)], a.seconds)))
        return
    rows, ok = [], True
    for cmd in ([0.5, 0.0, 0.0], [0.0, 0.4, 0.0], [0.0, -0.4, 0.0], [0.0, 0.0, 0.5]):
        ours = hitter_walk(a.compare, ["--command", ",".join(map(str, cmd)), "--seconds", str(a.seconds), "--seed", str(a.seed)])
        theirs = walker.run([(0.0, [0.0, 0.0, 0.0]), (STAND_S, cmd)], a.seconds)
        rows.append((str(cmd), ours, theirs, ours["mean_velocity"], theirs["mean_velocity"]))
    ours = hitter_walk(a.compare, ["--random", "--seconds", str(a.random_seconds), "--seed", str(a.seed)])
    schedule = [(0.0, [0.0, 0.0, 0.0])] + [(s["start"], s["command"]) for s in ours["segments"]]
    theirs = walker.run(schedule, a.random_seconds)
    for so, st in zip(ours["segments"], theirs["segments"]):
        rows.append((f"random @{so['start']:.0f}s {so['command']}", ours, theirs, so["mean_velocity"], st["mean_velocity"]))
    print(f"{'command':<38} {'g1_sim vx vy wz':>24} {'MuJoCo vx vy wz':>24}  within")
    for name, o, t, vo, vt in rows:
        within = all(close(x, y) for x, y in zip(vo, vt)) and not o["fell"] and not t["fell"]
        ok &= within
        fmt = lambda v: " ".join(f"{x:+.3f}" for x in v)
        print(f"{name:<38} {fmt(vo):>24} {fmt(vt):>24}  {'yes' if within else 'NO'}")
    print(f"falls: g1_sim {sum(r[1]['fell'] for r in rows[:4]) + ours['fell']}, MuJoCo {sum(r[2]['fell'] for r in rows[:4]) + theirs['fell']}")
    print(f"wall, 60 s random: g1_sim {ours['wall_s']:.2f} s, MuJoCo+onnxruntime (Python loop) {theirs['wall_s']:.2f} s")
    print("PASS" if ok else "FAIL: some velocity differs by more than 30% (and 0.06 m/s) or a robot fell")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
