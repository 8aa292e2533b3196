"""`hitter g1 check` and `hitter g1 damp` against an independent stand-in G1 robot
(tests/python/g1_standin: PyPI cyclonedds 0.10.2 on Python 3.10, its own IDL and CRC).

The stand-in tests skip without .venv-dds (scripts/dds-env), unless
HITTER_REQUIRE_DDS=1 (CI).  No timing asserts: only counts > 0 and values."""

import json
import subprocess

import pytest

from conftest import hitter_bin
from standin_fixture import FAKE_CONTROLLER, StandIn, dds_domain, dds_python, f32, g1_layout  # noqa: F401

HITTER_TIMEOUT = 120  # s, for one hitter call (a hang fails instead of blocking the suite)


def require_g1(sub):
    """The hitter binary (`hitter g1 <sub>` is part of it)."""
    del sub
    return hitter_bin()


def run_hitter(binary, *args):
    return subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True, timeout=HITTER_TIMEOUT)


def assert_q_equal(got, want):
    assert len(got) == 29, got
    assert [f32(x) for x in got] == [f32(x) for x in want], (got, want)


# A pose with a distinct value per joint, so a wrong index or order shows.
DISTINCT_Q = [round(0.01 * (i + 1) * (-1) ** i, 4) for i in range(29)]


# -- the stand-in itself (no hitter needed) ---------------------------------

def test_crc_check_values_and_layout():
    g1_layout.self_test()
    assert g1_layout.low_cmd_crc(bytes(1004)) == 0xFE172F9F
    assert g1_layout.low_state_crc(bytes(2092)) == 0xD64BB04A


def test_standin_round_trip_with_a_fake_controller(dds_domain):
    """The stand-in publishes valid lowstate (some corrupted on request) and checks the
    CRC of what it receives: 5 good + 1 bad rt/lowcmd, 2 rt/arm_sdk."""
    with StandIn(dds_domain, extra_args=["--bad-crc-every", "10"]) as robot:
        proc = subprocess.run([str(dds_python()), str(FAKE_CONTROLLER), "--domain", str(dds_domain),
                               "--listen", "0.5", "--good", "5", "--bad", "1", "--arm", "2"],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
    fake = json.loads(proc.stdout.strip().splitlines()[-1])
    assert fake["lowstate"] > 0 and fake["lowstate_crc_bad"] > 0
    assert fake["lowstate_crc_ok"] > fake["lowstate_crc_bad"]
    assert fake["ticks_increasing"] and fake["mode_machine"] == 5
    assert fake["imu_quat_wxyz"] == [1.0, 0.0, 0.0, 0.0]
    assert_q_equal(fake["q"], g1_layout.STANDING_Q)
    assert robot.summary["lowstate_bad_crc_sent"] > 0
    # Best-effort on loopback: expect everything, but it is a datagram transport.
    oks = [r["crc_ok"] for r in robot.lowcmd]
    assert oks.count(True) >= 1 and oks.count(False) == 1, oks
    assert len(robot.arm_sdk) >= 1 and all(r["crc_ok"] and r["motor29_q"] == 1.0 for r in robot.arm_sdk)


# -- hitter g1 check ----------------------------------------------------------

def check_json(binary, domain, *extra):
    proc = run_hitter(binary, "g1", "check", "--domain", domain, "--interface", "lo", "--seconds", "1", "--json", *extra)
    assert proc.returncode == 0, f"hitter g1 check failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    try:
        out = json.loads(proc.stdout)
    except json.JSONDecodeError:  # tolerate log lines before a one-line JSON object
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("messages", "rate_hz", "crc_errors", "mode_machine", "q", "imu_quat_wxyz"):
        assert key in out, (key, out)
    return out


def test_check_reads_the_standin_and_sends_nothing(dds_domain):
    binary = require_g1("check")
    with StandIn(dds_domain, extra_args=["--q", ",".join(map(str, DISTINCT_Q))]) as robot:
        out = check_json(binary, dds_domain)
    assert out["messages"] > 0 and out["rate_hz"] > 0
    assert out["crc_errors"] == 0, "valid CRCs counted as errors: LowState_ layout/CRC differs from the stand-in's"
    assert out["mode_machine"] == 5
    assert_q_equal(out["q"], robot.q)
    assert [float(x) for x in out["imu_quat_wxyz"]] == [1.0, 0.0, 0.0, 0.0]
    assert robot.records == [], f"`g1 check` must be read-only, the robot got {len(robot.records)} commands"


def test_check_counts_crc_errors(dds_domain):
    binary = require_g1("check")
    with StandIn(dds_domain, extra_args=["--bad-crc-every", "10"]) as robot:
        out = check_json(binary, dds_domain)
    assert out["messages"] > 0
    assert 0 < out["crc_errors"] < out["messages"], out
    assert_q_equal(out["q"], robot.q)
    assert robot.records == []


def test_check_without_a_robot_fails(dds_domain):
    binary = require_g1("check")
    proc = run_hitter(binary, "g1", "check", "--domain", dds_domain, "--interface", "lo", "--json")
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    assert f"no rt/lowstate on domain {dds_domain} via lo" in proc.stderr


# -- hitter g1 damp -----------------------------------------------------------

def test_damp_sends_damping_commands(dds_domain):
    binary = require_g1("damp")
    with StandIn(dds_domain, extra_args=["--q", ",".join(map(str, DISTINCT_Q))]) as robot:
        proc = run_hitter(binary, "g1", "damp", "--domain", dds_domain, "--interface", "lo", "--seconds", "1")
    assert proc.returncode == 0, f"hitter g1 damp failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    cmds = robot.lowcmd
    assert cmds, "the stand-in received no rt/lowcmd"
    bad = [i for i, r in enumerate(cmds) if not r["crc_ok"]]
    assert not bad, f"{len(bad)} of {len(cmds)} commands have a wrong CRC, e.g. {cmds[bad[0]]['crc']:#x} " \
                    f"(stand-in computes {cmds[bad[0]]['crc_expected']:#x})"
    for r in cmds:
        assert r["mode_machine"] == 5
        assert r["mode"] == [1] * 29
        assert r["kp"] == [0.0] * 29
        assert all(kd > 0 for kd in r["kd"]), r["kd"]
        assert r["dq"] == [0.0] * 29 and r["tau"] == [0.0] * 29
        assert_q_equal(r["q"], robot.q)
    assert robot.arm_sdk == []


def test_damp_without_a_robot_fails(dds_domain):
    binary = require_g1("damp")
    proc = run_hitter(binary, "g1", "damp", "--domain", dds_domain, "--interface", "lo", "--seconds", "1")
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    assert f"no rt/lowstate on domain {dds_domain} via lo" in proc.stderr
