"""Builds Isaac-Lab-shaped policy files with the `onnx` package for the tests
and benchmarks: an MLP with a folded empirical normaliser and BeyondMimic-style
metadata, in the node patterns exporters produce."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

# Isaac Lab (breadth-first) joint order of the G1, and the BeyondMimic values in that order.
ISAAC_JOINTS = [
    "left_hip_pitch_joint", "right_hip_pitch_joint", "waist_yaw_joint", "left_hip_roll_joint",
    "right_hip_roll_joint", "waist_roll_joint", "left_hip_yaw_joint", "right_hip_yaw_joint",
    "waist_pitch_joint", "left_knee_joint", "right_knee_joint", "left_shoulder_pitch_joint",
    "right_shoulder_pitch_joint", "left_ankle_pitch_joint", "right_ankle_pitch_joint",
    "left_shoulder_roll_joint", "right_shoulder_roll_joint", "left_ankle_roll_joint",
    "right_ankle_roll_joint", "left_shoulder_yaw_joint", "right_shoulder_yaw_joint",
    "left_elbow_joint", "right_elbow_joint", "left_wrist_roll_joint", "right_wrist_roll_joint",
    "left_wrist_pitch_joint", "right_wrist_pitch_joint", "left_wrist_yaw_joint", "right_wrist_yaw_joint",
]
HITTER_TERMS = [
    "base_ang_vel", "projected_gravity", "base_forward_xy", "base_target_delta_xy", "racket_target_pos",
    "racket_target_vel", "time_to_strike", "joint_pos", "joint_vel", "actions",
]


def _gain(name: str) -> tuple[float, float, float, float]:
    """(kp, kd, action scale, default q) as in BeyondMimic's robots/g1.py."""
    if "hip_roll" in name or "knee" in name:
        kp, kd, effort = 99.0984, 6.3088, 139.0
    elif "hip_pitch" in name or "hip_yaw" in name or "waist_yaw" in name:
        kp, kd, effort = 40.1792, 2.5579, 88.0
    elif "ankle" in name or "waist_roll" in name or "waist_pitch" in name:
        kp, kd, effort = 28.5012, 1.8144, 50.0
    elif "wrist_pitch" in name or "wrist_yaw" in name:
        kp, kd, effort = 16.7783, 1.0681, 5.0
    else:
        kp, kd, effort = 14.2506, 0.9072, 25.0
    q0 = {"hip_pitch": -0.312, "knee": 0.669, "ankle_pitch": -0.363, "elbow": 0.6, "shoulder_pitch": 0.2}
    default = next((v for k, v in q0.items() if k in name), 0.0)
    if "shoulder_roll" in name:
        default = 0.2 if name.startswith("left") else -0.2
    return kp, kd, 0.25 * effort / kp, default


def metadata(joints=ISAAC_JOINTS, observation_names=HITTER_TERMS) -> dict[str, str]:
    vals = [_gain(j) for j in joints]
    fmt = lambda xs: ",".join(f"{x:.6g}" for x in xs)  # noqa: E731
    meta = {
        "joint_names": ",".join(joints),
        "joint_stiffness": fmt(v[0] for v in vals),
        "joint_damping": fmt(v[1] for v in vals),
        "action_scale": fmt(v[2] for v in vals),
        "default_joint_pos": fmt(v[3] for v in vals),
    }
    if observation_names is not None:
        meta["observation_names"] = ",".join(observation_names)
    return meta


def mlp(
    path,
    sizes=(104, 512, 256, 128, 29),
    activation="Elu",
    linear="gemm",
    normalizer="sub_div",
    opset=17,
    meta: dict[str, str] | None = None,
    seed=0,
    extra_op: str | None = None,
):
    """Writes an MLP policy `obs` [1, N] -> `actions` [1, M] and returns its path."""
    rng = np.random.default_rng(seed)
    inits, nodes = [], []
    n_in = sizes[0]
    x = "obs"
    mean = rng.normal(0, 0.5, n_in).astype(np.float32)
    std = rng.uniform(0.5, 2.0, n_in).astype(np.float32)
    if normalizer == "sub_div":
        inits += [numpy_helper.from_array(mean, "norm_mean"), numpy_helper.from_array(std, "norm_std")]
        nodes += [helper.make_node("Sub", [x, "norm_mean"], ["norm_c"]), helper.make_node("Div", ["norm_c", "norm_std"], ["norm_out"])]
        x = "norm_out"
    elif normalizer == "mul_add":
        inits += [numpy_helper.from_array((1 / std).astype(np.float32), "norm_scale"), numpy_helper.from_array((-mean / std).astype(np.float32), "norm_shift")]
        nodes += [helper.make_node("Mul", [x, "norm_scale"], ["norm_m"]), helper.make_node("Add", ["norm_m", "norm_shift"], ["norm_out"])]
        x = "norm_out"
    for k, (i, o) in enumerate(zip(sizes[:-1], sizes[1:])):
        w = (rng.normal(0, 1.0 / np.sqrt(i), (o, i))).astype(np.float32)
        b = rng.normal(0, 0.1, o).astype(np.float32)
        y = f"h{k}"
        if linear == "gemm":
            inits += [numpy_helper.from_array(w, f"w{k}"), numpy_helper.from_array(b, f"b{k}")]
            nodes.append(helper.make_node("Gemm", [x, f"w{k}", f"b{k}"], [y], transB=1, name=f"gemm{k}"))
        else:
            inits += [numpy_helper.from_array(w.T.copy(), f"w{k}"), numpy_helper.from_array(b, f"b{k}")]
            nodes += [helper.make_node("MatMul", [x, f"w{k}"], [y + "_mm"]), helper.make_node("Add", [y + "_mm", f"b{k}"], [y])]
        x = y
        if k < len(sizes) - 2:
            act = activation if isinstance(activation, str) else activation[k % len(activation)]
            attrs = {"alpha": 1.0} if act == "Elu" else ({"alpha": 0.01} if act == "LeakyRelu" else {})
            nodes.append(helper.make_node(act, [x], [x + "_a"], **attrs))
            x = x + "_a"
    if linear != "gemm":
        inits.append(numpy_helper.from_array(np.array([1, sizes[-1]], dtype=np.int64), "out_shape"))
        nodes += [helper.make_node("Flatten", [x], ["flat"]), helper.make_node("Reshape", ["flat", "out_shape"], ["reshaped"])]
        x = "reshaped"
    if extra_op:
        nodes.append(helper.make_node(extra_op, [x], ["extra"]))
        x = "extra"
    nodes.append(helper.make_node("Identity", [x], ["actions"]))
    graph = helper.make_graph(
        nodes, "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, sizes[0]])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, sizes[-1]])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)], producer_name="hitter-tests")
    model.ir_version = 8
    for k, v in (metadata() if meta is None else meta).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def reference_f64(path, obs: np.ndarray) -> np.ndarray:
    """Evaluates a chain policy in float64 with numpy (the exact answer both
    onnxruntime and hitter approximate in f32)."""
    model = onnx.load(str(path))
    vals = {t.name: numpy_helper.to_array(t).astype(np.float64) for t in model.graph.initializer}
    vals["obs"] = obs.astype(np.float64)
    for n in model.graph.node:
        a = {x.name: helper.get_attribute_value(x) for x in n.attribute}
        i = [vals[k] for k in n.input]
        op = n.op_type
        if op == "Gemm":
            w = i[1].T if a.get("transB", 0) else i[1]
            y = a.get("alpha", 1.0) * i[0] @ w + a.get("beta", 1.0) * i[2]
        elif op == "MatMul":
            y = i[0] @ i[1]
        elif op in ("Add", "Sub", "Mul", "Div"):
            y = {"Add": np.add, "Sub": np.subtract, "Mul": np.multiply, "Div": np.divide}[op](i[0], i[1])
        elif op == "Elu":
            y = np.where(i[0] > 0, i[0], a.get("alpha", 1.0) * np.expm1(i[0]))
        elif op == "Relu":
            y = np.maximum(i[0], 0)
        elif op == "Tanh":
            y = np.tanh(i[0])
        elif op == "LeakyRelu":
            y = np.where(i[0] >= 0, i[0], a.get("alpha", 0.01) * i[0])
        elif op in ("Identity", "Flatten", "Reshape"):
            y = i[0]
        else:
            raise ValueError(op)
        vals[n.output[0]] = y
    return vals[model.graph.output[0].name]
