"""onnxruntime (one thread), numpy and hitter on the same HITTER-sized policy
(104-512-256-128-29 ELU, folded normaliser), in one run on this machine.

    .venv/bin/python crates/policy_runtime/benches/ort_compare.py [--steps N]

Needs a release build of hitter (`cargo build --release -p hitter`).
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np
import onnxruntime as ort

ROOT = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tests" / "python"))
import policies  # noqa: E402


def time_calls(fn, steps):
    for _ in range(500):
        fn()
    t = np.empty(steps)
    for i in range(steps):
        t0 = time.perf_counter()
        fn()
        t[i] = time.perf_counter() - t0
    return np.median(t) * 1e6, np.percentile(t, 99) * 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--hitter", default=str(ROOT / "target" / "release" / "hitter"))
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = policies.mlp(pathlib.Path(d) / "policy.onnx", seed=1)
        obs = np.random.default_rng(0).normal(0, 1, (1, 104)).astype(np.float32)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        ort_med, ort_p99 = time_calls(lambda: sess.run(None, {"obs": obs}), a.steps)
        # numpy, same math, float32.
        import onnx
        from onnx import numpy_helper
        W = {t.name: numpy_helper.to_array(t) for t in onnx.load(str(path)).graph.initializer}
        Wt = [W[f"w{k}"].T.copy() for k in range(4)]

        def np_step():
            x = (obs - W["norm_mean"]) / W["norm_std"]
            for k in range(4):
                x = x @ Wt[k] + W[f"b{k}"]
                if k < 3:
                    x = np.where(x > 0, x, np.expm1(x))
            return x

        np_med, np_p99 = time_calls(np_step, max(a.steps // 4, 1000))
        out = subprocess.run([a.hitter, "bench", "policy", "--model", str(path), "--steps", str(a.steps), "--json"],
                             check=True, capture_output=True, text=True).stdout
        ours = json.loads(out)
    print(f"{'implementation':<28} {'median µs':>10} {'p99 µs':>8} {'vs onnxruntime':>15}")
    print(f"{'onnxruntime 1 thread':<28} {ort_med:>10.2f} {ort_p99:>8.2f} {1.0:>14.2f}x")
    print(f"{'numpy f32':<28} {np_med:>10.2f} {np_p99:>8.2f} {ort_med / np_med:>14.2f}x")
    for r in ours:
        label = f"hitter {r['weights']} ({r['kernel']})"
        print(f"{label:<28} {r['median_us']:>10.2f} {r['p99_us']:>8.2f} {ort_med / r['median_us']:>14.2f}x"
              f"   {r['gb_per_s']:.1f} GB/s, {r['gflop_per_s']:.1f} GFLOP/s")


if __name__ == "__main__":
    main()
