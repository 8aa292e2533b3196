"""The robot bridge's safety layer against the independent stand-in G1
(tests/python/g1_standin: PyPI cyclonedds 0.10.2, its own IDL and CRC): what
the robot receives when the controller dies, the robot goes silent, the run is
dry, or the operator presses Ctrl-C.

Every wait is on a condition (a line the bridge prints, a process exit) with a
generous deadline; nothing asserts on elapsed time (the 3-period bound of the
watchdog is a unit test of runtime::safety, on its own clock)."""

import json
import os
import signal
import time

import pytest

from conftest import Proc
from standin_fixture import StandIn, dds_domain  # noqa: F401

DEADLINE = 60.0  # s, for any condition to come true


def bridge(domain, *extra):
    return ["node", "bridge", "--domain", domain, "--interface", "lo", *extra]


@pytest.fixture
def ipc_env(tmp_path):
    """Environment for processes that share one iceoryx2 root."""
    return {**os.environ, "HITTER_IPC_ROOT": str(tmp_path / "ipc")}


def mocap_csv(path, seconds=60.0):
    """A still ball far from the robot, 360 Hz: mocap flows, nothing to strike."""
    with open(path, "w") as f:
        f.write("t,x,y,z\n")
        for i in range(int(seconds * 360)):
            f.write(f"{i / 360:.6f},1.0,0.0,0.5\n")
    return path


def all_zero(values):
    return all(v == 0.0 for v in values)


def test_a_killed_controller_gets_the_robot_damped(dds_domain, ipc_env, tmp_path):
    procs = []
    with StandIn(dds_domain) as robot:
        try:
            mocap = Proc(["node", "mocap", "--from", mocap_csv(tmp_path / "still.csv")], ipc_env)
            controller = Proc(["node", "controller", "--rate-hz", "250"], ipc_env)
            b = Proc(bridge(dds_domain, "--release-unitree-controller"), ipc_env)
            procs = [mocap, controller, b]
            b.wait_for("start-up ramp done")
            controller.p.send_signal(signal.SIGKILL)
            watchdog = b.wait_for("watchdog: no joint command")
            b.p.send_signal(signal.SIGINT)
            code, _, lines = b.finish()
            assert code == 0, "\n".join(lines)
        finally:
            for p in procs:
                p.stop()
    cmds = robot.lowcmd
    assert cmds and all(c["crc_ok"] and c["mode_machine"] == 5 for c in cmds)
    damped = [i for i, c in enumerate(cmds) if all_zero(c["kp"])]
    assert damped, "the robot never saw kp 0"
    first = damped[0]
    assert first > 0 and not all_zero(cmds[first - 1]["kp"]), "it was controlled before"
    # From the first damping command on, the robot is only damped (latched),
    # braked (kd > 0) at the pose it was in.
    for c in cmds[first:]:
        assert all_zero(c["kp"]) and all(kd > 0 for kd in c["kd"]), watchdog


def test_silent_low_state_stops_the_bridge_with_the_reason(dds_domain, ipc_env):
    with StandIn(dds_domain, extra_args=["--stop-after", "1.5"]) as robot:
        b = Proc(bridge(dds_domain, "--release-unitree-controller"), ipc_env)
        try:
            code, _, lines = b.finish()
        finally:
            b.stop()
    assert code == 1, lines
    assert any("rt/lowstate silent for" in line and "stopped sending commands" in line
               for line in lines), lines
    assert robot.lowcmd, "it commanded the robot while the state flowed"


def test_a_dry_run_sends_nothing(dds_domain, ipc_env):
    with StandIn(dds_domain) as robot:
        b = Proc(bridge(dds_domain, "--release-unitree-controller", "--dry-run", "--seconds", "1",
                        "--json"), ipc_env)
        try:
            code, out, lines = b.finish()
        finally:
            b.stop()
    assert code == 0, lines
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["dry_run"] and summary["sent"] == 0 and summary["ticks"] > 0, summary
    assert summary["states"] > 0
    assert robot.records == [], "a dry run reached the robot"


def test_sigint_ramps_to_damping_and_exits_0(dds_domain, ipc_env):
    with StandIn(dds_domain) as robot:
        b = Proc(bridge(dds_domain, "--release-unitree-controller"), ipc_env)
        try:
            b.wait_for("sending on rt/lowcmd")
            # Commanded for a while: the stand-in has records before the stop.
            deadline = time.monotonic() + DEADLINE
            while not robot.record_file.exists() or robot.record_file.stat().st_size < 10_000:
                assert time.monotonic() < deadline, "no command reached the stand-in"
                time.sleep(0.05)
            b.p.send_signal(signal.SIGINT)
            code, _, lines = b.finish()
        finally:
            b.stop()
    assert code == 0, lines
    assert any("damping ramp done" in line for line in lines), lines
    cmds = robot.lowcmd
    assert not all_zero(cmds[0]["kp"]), "the start-up ramp holds the pose with the standby gains"
    last = cmds[-1]
    assert all_zero(last["kp"]) and all(kd > 0 for kd in last["kd"]), last


def test_arm_sdk_ramps_its_weight_in_and_out(dds_domain, ipc_env):
    with StandIn(dds_domain) as robot:
        b = Proc(bridge(dds_domain, "--arm-sdk", "--seconds", "3"), ipc_env)
        try:
            code, _, lines = b.finish()
        finally:
            b.stop()
    assert code == 0, lines
    cmds = robot.arm_sdk
    assert cmds and not robot.lowcmd, "arm_sdk mode never touches rt/lowcmd"
    weights = [c["motor29_q"] for c in cmds]
    assert weights[0] < 0.1 and max(weights) == 1.0 and weights[-1] == 0.0, weights[::50]
    rising = weights[: weights.index(1.0) + 1]
    assert rising == sorted(rising), "the weight ramps in monotonically"
    for c in cmds:
        # The legs (slots 0-11) stay Unitree's: nothing in them.
        assert all_zero(c["kp"][:12]) and all(m == 0 for m in c["mode"][:12]), c
