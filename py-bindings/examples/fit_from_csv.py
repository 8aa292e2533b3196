"""Fit the ball model's drag and restitution from a recorded `t,x,y,z` CSV
(table frame; one or more throws separated by gaps), then predict with it.

    .venv/bin/python py-bindings/examples/fit_from_csv.py recording.csv [more.csv ...]

Without arguments it writes and fits a synthetic recording.
"""

import sys

import numpy as np

import hitter_rs


def load(path):
    data = np.genfromtxt(path, delimiter=",", names=True)
    return np.column_stack([data["t"], data["x"], data["y"], data["z"]])


def synthetic(path):
    rng = np.random.default_rng(3)
    rows = ["t,x,y,z"]
    t0 = 0.0
    for _ in range(20):
        p = np.array([1.4, rng.uniform(-0.3, 0.3), 0.3])
        v = np.array([rng.uniform(-7, -5), rng.uniform(-0.5, 0.5), rng.uniform(0.5, 1.5)])
        t = 0.0
        for k in range(200):
            for _ in range(28):
                a = -0.12 * np.linalg.norm(v) * v + np.array([0, 0, -9.81])
                p, v = p + v * 1e-4, v + a * 1e-4
                if p[2] < 0.02 and v[2] < 0 and abs(p[0]) < 1.37:
                    v = v * np.array([0.75, 0.75, -0.9])
            t += 28e-4
            q = p + rng.normal(0, 5e-4, 3)
            rows.append(f"{t0 + t},{q[0]},{q[1]},{q[2]}")
        t0 += t + 1.0
    with open(path, "w") as f:
        f.write("\n".join(rows) + "\n")
    return [path]


paths = sys.argv[1:] or synthetic("synthetic_throws.csv")
trajectories = []
for path in paths:
    data = load(path)
    # Split at gaps longer than 0.1 s: one trajectory per throw.
    cuts = np.flatnonzero(np.diff(data[:, 0]) > 0.1) + 1
    trajectories += [seg for seg in np.split(data, cuts) if len(seg) > 30]
params, report = hitter_rs.fit_params(trajectories)
print(f"{len(trajectories)} trajectories -> {params}")
print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in report.items()})
print(params.to_toml())
