"""Sim-to-sim: holosoma's locomotion policy walks the same in g1_sim (`hitter sim walk`)
and in MuJoCo on the same URDF (crates/g1_sim/benches/mujoco_walk.py), for the
commands of issue 24 and 60 s of seeded random commands: no fall, every mean
velocity within 30% (or 0.06 m/s) of MuJoCo's."""

import os
import pathlib
import subprocess
import sys

import pytest

from conftest import ROOT, hitter_bin


def policy_path() -> pathlib.Path:
    if os.environ.get("HITTER_LOCOMOTION_POLICY"):
        return pathlib.Path(os.environ["HITTER_LOCOMOTION_POLICY"])
    cache = os.environ.get("HITTER_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "hitter"
    )
    return pathlib.Path(cache) / "holosoma-inference-0.1.3" / "ppo_g1_29dof.onnx"


@pytest.fixture
def policy():
    p = policy_path()
    if not p.is_file():
        if os.environ.get("HITTER_REQUIRE_POLICY") == "1":
            pytest.fail(f"HITTER_REQUIRE_POLICY=1 but {p} is missing (scripts/fetch-policy fetches it)")
        pytest.skip(f"{p} not found: run scripts/fetch-policy")
    return p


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
