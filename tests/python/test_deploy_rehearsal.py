"""A deployment rehearsed on loopback: `hitter run robot` (NatNet client,
planner, controller, DDS bridge, recorder) against `hitter sim serve` (the G1 on
DDS, the mocap as a NatNet server), every byte through DDS and NatNet; and
`hitter mocap check` as a second client of the same stream.

Waits are on lines the programs print, with generous deadlines; no timing
asserts. The 26-ball figures of issue 19 come from scripts/deploy-rehearsal
(docs/deploy.md), not from this short test."""

import json
import signal

from conftest import Proc, free_port_pair
from standin_fixture import dds_domain  # noqa: F401
from test_mcap_logs import check_log

DEADLINE = 120.0  # s


def test_run_robot_plays_sim_serve_over_dds_and_natnet(hitter, dds_domain, tmp_path):
    port = free_port_pair()
    wire = ["--domain", dds_domain, "--interface", "lo", "--natnet", f"127.0.0.1:{port}"]
    serve = Proc(["sim", "serve", *wire, "--seed", "1", "--balls", "2", "--json"], None)
    robot = None
    try:
        serve.wait_for("waiting for `hitter run robot`", DEADLINE)
        log = tmp_path / "run.mcap"
        robot = Proc(["run", "robot", *wire, "--arm-sdk", "--json", "--output", log,
                      "--no-realtime", "--ipc-root", tmp_path / "ipc"], None)
        robot.wait_for("start-up ramp done", DEADLINE)
        check = hitter("mocap", "check", "--natnet", f"127.0.0.1:{port}", "--seconds", "0.5",
                       "--json")
        serve.wait_for("protocol done", DEADLINE)
        robot.p.send_signal(signal.SIGINT)
        code, robot_out, robot_err = robot.finish(DEADLINE)
        assert code == 0, "\n".join(robot_err)
        code, serve_out, serve_err = serve.finish(DEADLINE)
        assert code == 0, "\n".join(serve_err)
    finally:
        for p in (serve, robot):
            if p is not None:
                p.stop()

    stream = json.loads(check.stdout)
    assert stream["frames"] > 0 and stream["rigid_bodies"] == ["pelvis"], stream
    assert set(stream) == {"frames", "rate_hz", "rigid_bodies", "unlabeled_markers_median",
                           "ball_frames"}

    report = json.loads(serve_out.strip().splitlines()[-1])
    reference = json.loads(hitter("sim", "--balls", "2", "--json").stdout)
    assert set(report) == set(reference), "the report hitter sim prints"
    assert report["balls"] == 2 and report["controller"] == "wire"
    assert report["hits"] >= 1, report["results"]

    bridge = json.loads(next(line for line in robot_out.splitlines() if '"latency"' in line))
    assert bridge["sent"] > 0 and bridge["crc_errors"] == 0 and bridge["safety"]["watchdog"] == 0
    assert bridge["latency"]["samples"] > 0
    assert any("damping ramp done" in line for line in robot_err)

    counts = check_log(log)  # the official mcap reader, CRCs and JSON Schemas
    for topic in ("hitter/mocap", "hitter/strike", "hitter/robot_state", "hitter/joint_cmd",
                  "hitter/robot_cmd", "hitter/safety"):
        assert counts.get(topic, 0) > 0, (topic, counts)
    notes = [line for line in hitter("log", "info", log).stdout.splitlines()
             if line.startswith("note\tsafety\t")]
    # The start, and the stop after SIGINT: the recorder waits for the bridge's ramp.
    assert any("start-up ramp done" in line for line in notes), notes
    assert any("damping ramp done" in line for line in notes), notes
