"""Sim-to-sim: holosoma's locomotion policy walks the same in g1_sim (`hitter sim walk`)
and in MuJoCo on the same URDF (crates/g1_sim/benches/mujoco_walk.py), for the
commands of issue 24 and 60 s of seeded random commands: no fall, every mean
velocity within 30% (or 0.06 m/s) of MuJoCo's."""

import os
import subprocess
import sys

import pytest

from conftest import ROOT, hitter_bin


def test_g1_sim_walks_like_mujoco(policy):
    pytest.importorskip("mujoco")
    script = ROOT / "crates/g1_sim/benches/mujoco_walk.py"
    env = dict(os.environ, HITTER_LOCOMOTION_POLICY=str(policy))
    proc = subprocess.run(
        [sys.executable, str(script), "--policy", str(policy), "--compare", str(hitter_bin())],
        capture_output=True, text=True, env=env,
    )
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PASS" in proc.stdout
    assert "falls: g1_sim 0, MuJoCo 0" in proc.stdout
