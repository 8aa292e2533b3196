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
