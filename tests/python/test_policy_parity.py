"""`hitter policy run` gives the same actions as onnxruntime on policies built
with the `onnx` package the way Isaac Lab / rsl_rl export them."""

import numpy as np
import onnxruntime as ort
import pytest

import policies

VARIANTS = {
    # Isaac-Lab-shaped 104-512-256-128-29 ELU MLP, Gemm layers, Sub/Div normaliser.
    "isaac_elu_gemm": dict(activation="Elu", linear="gemm", normalizer="sub_div", opset=17),
    # Relu and Tanh hidden layers, Mul/Add normaliser, an older opset.
    "relu_tanh": dict(activation=["Relu", "Tanh", "Relu"], linear="gemm", normalizer="mul_add", opset=11),
    # MatMul + Add layers with LeakyRelu, Flatten and Reshape no-ops.
    "matmul_add": dict(activation="LeakyRelu", linear="matmul_add", normalizer="sub_div", opset=13),
}


def onnxruntime_actions(path, obs):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    return np.stack([sess.run(None, {"obs": o[None, :]})[0][0] for o in obs])


def run_hitter(hitter, tmp_path, model, obs, *extra):
    obs_csv, act_csv = tmp_path / "obs.csv", tmp_path / "act.csv"
    np.savetxt(obs_csv, obs, delimiter=",", fmt="%.9g")
    hitter("policy", "run", "--model", model, "--obs", obs_csv, "--output", act_csv, *extra)
    return np.loadtxt(act_csv, delimiter=",", dtype=np.float64, ndmin=2)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_same_actions_as_onnxruntime(hitter, tmp_path, name):
    """Within 1e-5 relative of onnxruntime on 1000 random observations. Both are
    f32 approximations of the float64 answer: onnxruntime itself is ~1.5e-6 off
    it in absolute terms on this network, so near-zero actions get that much
    absolute slack (atol 3e-6), and hitter must be at least as close to the
    float64 answer as onnxruntime is."""
    model = policies.mlp(tmp_path / f"{name}.onnx", **VARIANTS[name], seed=1)
    obs = np.random.default_rng(2).normal(0, 1, (1000, 104)).astype(np.float32)
    ref = onnxruntime_actions(model, obs).astype(np.float64)
    exact = policies.reference_f64(model, obs)
    got = run_hitter(hitter, tmp_path, model, obs)
    assert got.shape == ref.shape == (1000, 29)
    err = np.abs(got - ref)
    rel = err / np.maximum(np.abs(ref), 1e-3)
    ours, theirs = np.abs(got - exact).max(), np.abs(ref - exact).max()
    print(f"{name}: vs onnxruntime max abs {err.max():.3g}, max rel {rel.max():.3g}; "
          f"vs float64: hitter {ours:.3g}, onnxruntime {theirs:.3g}")
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=3e-6)
    assert ours <= max(theirs, 1e-6)


@pytest.mark.parametrize("precision,tol", [("f16", 1e-3), ("bf16", 1e-2)])
def test_reduced_precision_weights_stay_close(hitter, tmp_path, precision, tol):
    model = policies.mlp(tmp_path / "m.onnx", seed=3)
    obs = np.random.default_rng(4).normal(0, 1, (200, 104)).astype(np.float32)
    f32 = run_hitter(hitter, tmp_path, model, obs)
    low = run_hitter(hitter, tmp_path, model, obs, "--precision", precision)
    worst = np.abs(low - f32).max()
    print(f"{precision} weights: max |action - f32 action| = {worst:.3g}")
    assert worst < tol


def test_info_reports_layers_and_validation(hitter, tmp_path):
    model = policies.mlp(tmp_path / "m.onnx")
    out = hitter("policy", "info", model).stdout
    assert "input:    obs [1, 104]" in out and "output:   actions [1, 29]" in out
    assert out.count("dense") == 4 and "Elu" in out
    assert "validation: ok" in out and "remapped" in out


@pytest.mark.parametrize(
    "case,needle",
    [
        ("unknown_op", "Conv"),
        ("missing_metadata", "joint_names"),
        ("bad_joint", "not a G1 joint"),
        ("wrong_obs_size", "the policy takes 104"),
        ("bad_number", "cannot parse"),
        ("not_onnx", "not an ONNX model"),
        ("observation_mismatch", None),
    ],
)
def test_bad_files_exit_non_zero_with_the_reason(hitter, tmp_path, case, needle):
    model = tmp_path / "m.onnx"
    obs = np.zeros((3, 104), dtype=np.float32)
    obs_csv = tmp_path / "obs.csv"
    np.savetxt(obs_csv, obs, delimiter=",")
    if case == "unknown_op":
        policies.mlp(model, sizes=(104, 16, 29), extra_op="Sigmoid")
        needle = "Sigmoid"
    elif case == "missing_metadata":
        policies.mlp(model, sizes=(104, 16, 29), meta={})
    elif case == "bad_joint":
        meta = policies.metadata()
        meta["joint_names"] = meta["joint_names"].replace("waist_yaw_joint", "waist_twist_joint")
        policies.mlp(model, sizes=(104, 16, 29), meta=meta)
    elif case == "wrong_obs_size":
        policies.mlp(model, sizes=(104, 16, 29))
        np.savetxt(obs_csv, np.zeros((2, 100)), delimiter=",")
    elif case == "bad_number":
        policies.mlp(model, sizes=(104, 16, 29))
        obs_csv.write_text(",".join(["0"] * 103 + ["x"]) + "\n")
    elif case == "not_onnx":
        model.write_bytes(b"this is not a protobuf \xff\xff\xff")
    elif case == "observation_mismatch":
        # Runs through `policy run` fine (no layout needed) but `info` shows the names.
        policies.mlp(model, sizes=(104, 16, 29), meta=policies.metadata(observation_names=["joint_pos", "joint_vel"]))
        out = hitter("policy", "info", model).stdout
        assert "joint_pos,joint_vel" in out
        return
    proc = hitter("policy", "run", "--model", model, "--obs", obs_csv, "--output", tmp_path / "a.csv", check=False)
    assert proc.returncode != 0
    assert needle in proc.stderr, proc.stderr
