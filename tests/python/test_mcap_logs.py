"""Every MCAP file hitter writes opens in the official Python `mcap` reader with
CRC validation, and every JSON message validates against its channel's JSON Schema."""

import json
import math

import jsonschema
import pytest
from mcap.reader import make_reader


def write_shots(path, balls=3):
    # Drag-free serves toward our end, 1.5 s apart, 360 Hz, one dropout per ball.
    rows = ["t,x,y,z"]
    for b in range(balls):
        for k in range(260):
            t = k / 360.0
            x, y, z = 1.3 - 5.5 * t, 0.1 * (b - 1), 0.25 + 1.1 * t - 4.905 * t * t
            if z < 0.02:  # one bounce with restitution 0.9 on the table
                tb = (1.1 + math.sqrt(1.1**2 + 4 * 4.905 * 0.23)) / (2 * 4.905)
                vz = 0.9 * (4.905 * 2 * tb - 1.1)
                dt = t - tb
                z = 0.02 + vz * dt - 4.905 * dt * dt
            if x < -1.6:
                break
            rows.append(f"{1.5 * b + t},{x},{y},{z}" if k % 97 != 50 else f"{1.5 * b + t},,,")
    path.write_text("\n".join(rows) + "\n")


def check_log(path):
    counts = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        validators = {}
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            if schema.id not in validators:
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            validators[schema.id].validate(json.loads(message.data))
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


@pytest.fixture
def shots(tmp_path):
    p = tmp_path / "shots.csv"
    write_shots(p)
    return p


def test_from_csv_log_validates(hitter, shots, tmp_path):
    out = tmp_path / "in.mcap"
    hitter("log", "from-csv", shots, out)
    counts = check_log(out)
    assert counts["hitter/mocap"] == len(shots.read_text().splitlines()) - 1
    assert counts["/scene"] > 10


def test_multi_process_and_replay_logs_validate(hitter, shots, tmp_path):
    run = tmp_path / "run.mcap"
    hitter("run", "--from", shots, "--output", run, "--speed", "0", "--ipc-root", tmp_path / "ipc")
    counts = check_log(run)
    for topic in ("hitter/mocap", "hitter/estimate", "hitter/strike", "hitter/heartbeat"):
        assert counts.get(topic, 0) > 0, topic
    assert counts["hitter/strike"] == counts["hitter/mocap"]
    replayed = tmp_path / "replay.mcap"
    report = json.loads(hitter("replay", run, "--output", replayed, "--json").stdout)
    assert report["reproduced"] is True
    counts = check_log(replayed)
    assert counts["hitter/strike"] == report["frames"]
    assert counts.get("/tf", 0) == 0  # no base pose in a ball-only recording
    assert counts["/racket_target"] > 0


def test_a_wrong_schema_name_is_refused(hitter, tmp_path):
    # An MCAP whose hitter/mocap channel claims another schema: replay must refuse it clearly.
    from mcap.writer import Writer

    path = tmp_path / "wrong.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(name="other.Thing", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="hitter/mocap", message_encoding="json", schema_id=sid)
        w.add_message(channel_id=cid, log_time=0, data=b"{}", publish_time=0)
        w.finish()
    proc = hitter("replay", path, check=False)
    assert proc.returncode == 1
    assert "other.Thing" in proc.stderr and "hitter.MocapFrame" in proc.stderr


def test_sim_session_log_validates_and_replays(hitter, tmp_path):
    run = tmp_path / "sim.mcap"
    hitter("sim", "--balls", "2", "--log", run, "--json")
    counts = check_log(run)
    for topic in ("hitter/mocap", "hitter/estimate", "hitter/strike", "hitter/robot_state",
                  "hitter/joint_cmd", "/scene", "/tf", "/racket_target", "hitter/log"):
        assert counts.get(topic, 0) > 0, topic
    # 360 Hz mocap, 250 Hz control.
    assert counts["hitter/strike"] == counts["hitter/mocap"]
    assert 0.6 < counts["hitter/joint_cmd"] / counts["hitter/mocap"] < 0.75
    report = json.loads(hitter("replay", run, "--json").stdout)
    assert report["reproduced"] is True, report["first_difference"]


def test_multi_process_rehearsal_log_validates_and_replays(hitter, tmp_path):
    run = tmp_path / "rehearsal.mcap"
    out = hitter("run", "sim", "--balls", "2", "--json", "--output", run,
                 "--ipc-root", tmp_path / "ipc")
    assert json.loads(out.stdout)["balls"] == 2
    counts = check_log(run)
    for topic in ("hitter/mocap", "hitter/estimate", "hitter/strike", "hitter/robot_state",
                  "hitter/joint_cmd", "hitter/heartbeat", "/scene"):
        assert counts.get(topic, 0) > 0, topic
    assert counts["hitter/robot_state"] == counts["hitter/joint_cmd"]
    # The estimates carry the spin (BallEstimate v2), finite where valid.
    with open(run, "rb") as f:
        estimates = [
            json.loads(m.data)
            for _, channel, m in make_reader(f).iter_messages(topics=["hitter/estimate"])
        ]
    valid = [e for e in estimates if e["valid"]]
    assert len(valid) > 100
    assert all(len(e["spin"]) == 3 and math.isfinite(e["spin_sigma"]) for e in valid)
    report = json.loads(hitter("replay", run, "--json").stdout)
    assert report["reproduced"] is True, report["first_difference"]


def test_a_floating_base_log_draws_the_robot_stepping(hitter, policy, tmp_path):
    # The Foxglove scene draws the robot as its collision primitives, posed
    # every frame: on its own legs the soles stay on the floor and move.
    run = tmp_path / "floating.mcap"
    hitter("sim", "--base", "floating", "--legs", policy, "--balls", "2", "--log", run, "--json")
    check_log(run)
    lowest, soles = [], []
    with open(run, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=["/scene"]):
            for e in json.loads(message.data)["entities"]:
                if e["id"] != "robot":
                    continue
                cubes = sorted(e["cubes"], key=lambda c: c["pose"]["position"]["z"])
                lowest.append(cubes[0]["pose"]["position"]["z"])
                soles.append([c["pose"]["position"][k] for c in cubes[:2] for k in "xy"])
    assert len(lowest) > 60, "about 30 drawings a second"
    floor = -0.76
    assert all(abs(z - floor) < 0.05 for z in lowest), (min(lowest), max(lowest))
    spread = [max(s[i] for s in soles) - min(s[i] for s in soles) for i in range(4)]
    assert max(spread) > 0.03, f"the feet never moved: {spread}"
