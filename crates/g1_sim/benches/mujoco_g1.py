#!/usr/bin/env python3
"""Baseline for `hitter bench sim`: MuJoCo stepping the Menagerie G1 standing, with a ball in flight.

    python3 -m venv /tmp/mj && /tmp/mj/bin/pip install mujoco
    /tmp/mj/bin/python crates/g1_sim/benches/mujoco_g1.py ../shared/robots/g1/mjcf/scene.xml

Same set-up as `hitter bench sim`: 2 ms step (Menagerie's default), the
`stand` keyframe held by the model's position actuators, a 40 mm 2.7 g ball
re-served every second, one thread. Prints one JSON object.
"""

import json
import sys
import time

import mujoco


def main() -> None:
    scene = sys.argv[1] if len(sys.argv) > 1 else "../shared/robots/g1/mjcf/scene.xml"
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
    spec = mujoco.MjSpec.from_file(scene)
    ball = spec.worldbody.add_body(name="ball", pos=[2.0, 0.2, 1.0])
    ball.add_freejoint()
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], mass=0.0027)
    model = spec.compile()
    data = mujoco.MjData(model)
    key = model.key("stand").id
    mujoco.mj_resetDataKeyframe(model, data, key)
    data.ctrl[:] = model.key_ctrl[key] if model.nu else 0
    ball_qpos = model.jnt_qposadr[model.body("ball").jntadr[0]]
    ball_qvel = model.jnt_dofadr[model.body("ball").jntadr[0]]
    steps = int(round(seconds / model.opt.timestep))
    z0 = data.qpos[2]
    z_min = z0
    start = time.perf_counter()
    for i in range(steps):
        if i % int(round(1.0 / model.opt.timestep)) == 0:
            data.qpos[ball_qpos:ball_qpos + 3] = [2.0, 0.2, 1.0]
            data.qvel[ball_qvel:ball_qvel + 6] = [-5.5, -0.2, 1.2, 0, 0, 0]
        mujoco.mj_step(model, data)
        z_min = min(z_min, data.qpos[2])
    wall = time.perf_counter() - start
    print(json.dumps({
        "engine": f"mujoco {mujoco.__version__}",
        "dt": model.opt.timestep,
        "steps": steps,
        "steps_per_s": steps / wall,
        "realtime_factor": steps * model.opt.timestep / wall,
        "pelvis_drop_m": z0 - z_min,
        "nbody": model.nbody,
    }))


if __name__ == "__main__":
    main()
