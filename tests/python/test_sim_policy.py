"""`hitter sim --controller PATH.onnx`: a policy through policy_runtime plays
the protocol (an untrained random MLP here: it runs, it does not return balls)."""

import json

import policies


def test_sim_runs_an_onnx_policy_as_the_controller(hitter, tmp_path):
    model = policies.mlp(tmp_path / "policy.onnx", seed=5)
    out = hitter("sim", "--balls", "1", "--controller", model, "--json")
    report = json.loads(out.stdout)
    assert report["controller"] == "mlp"
    assert report["balls"] == 1
    assert report["results"][0]["outcome"] in ("missed", "hit_not_returned", "returned")


def test_a_bad_policy_file_is_a_clear_error(hitter, tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx file")
    proc = hitter("sim", "--balls", "1", "--controller", bad, check=False)
    assert proc.returncode != 0
    assert "bad.onnx" in proc.stderr


def test_a_policy_in_the_controller_process_plays_as_in_one_process(hitter, tmp_path):
    model = policies.mlp(tmp_path / "policy.onnx", seed=5)
    args = ("--balls", "1", "--seed", "2", "--controller", model, "--json")
    one = json.loads(hitter("sim", *args).stdout)
    many = json.loads(hitter("run", "sim", *args, "--ipc-root", tmp_path / "ipc").stdout)
    for report in (one, many):
        report.pop("wall_s")
    assert many["controller"] == "mlp"
    assert one == many
