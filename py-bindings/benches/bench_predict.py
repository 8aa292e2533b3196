"""predict_batch on 100,000 states against a vectorised numpy implementation of
the same model (RK4 at the same 10 ms step, events by interpolation), in the
same run; thread scaling; per-call overhead of predict for one ball.

    .venv/bin/python py-bindings/benches/bench_predict.py [--n 100000]

For speed figures build the module in release: `maturin develop --release -m py-bindings/Cargo.toml`.
"""

import argparse
import pathlib
import sys
import time
import timeit

import numpy as np

import hitter_rs

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "tests" / "python"))
from flight_numpy import predict_numpy  # noqa: E402


def states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(1.2, 1.6, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0.15, 0.4, n),
                            rng.uniform(-8, -4, n), rng.uniform(-0.8, 0.8, n), rng.uniform(-0.5, 2.0, n)])


def best(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100_000)
    a = ap.parse_args()
    s = states(a.n)
    t_np = best(lambda: predict_numpy(s, dt=0.01), repeat=2)
    print(f"numpy vectorised, {a.n} balls: {t_np:.3f} s = {t_np / a.n * 1e6:.2f} µs per ball")
    base = None
    for threads in (1, 2):
        t = best(lambda: hitter_rs.predict_batch(s, threads=threads))
        base = base or t
        print(f"hitter_rs.predict_batch, {threads} thread(s): {t:.4f} s = {t / a.n * 1e6:.3f} µs per ball, "
              f"{t_np / t:.1f}x numpy, scaling {base / t:.2f}x")
    one = [1.4, 0.1, 0.3, -5.5, -0.2, 1.2]
    n = 20000
    receding = [1.4, 0.1, 0.3, 5.5, -0.2, 1.2]  # answered without integrating: pure call overhead
    t1 = min(timeit.repeat(lambda: hitter_rs.predict(one), number=n, repeat=3)) / n
    t_over = min(timeit.repeat(lambda: hitter_rs.predict(receding), number=n, repeat=3)) / n
    t0 = min(timeit.repeat(lambda: hitter_rs.predict_batch(s[:1]), number=n, repeat=3)) / n
    print(f"hitter_rs.predict, one incoming ball: {t1 * 1e6:.2f} µs per call; call overhead (receding ball, "
          f"no integration): {t_over * 1e6:.2f} µs; predict_batch of one row: {t0 * 1e6:.2f} µs")


if __name__ == "__main__":
    main()
