"""A vectorised numpy implementation of the ball flight model (drag, gravity,
table bounce, crossing of the hit plane), written independently of the Rust
code: fixed-step RK4 over all balls at once, events by linear interpolation
inside the step. With a small step it is the reference the Rust predictor is
checked against; with the Rust step (10 ms) it is the numpy baseline of the
benchmark."""

import numpy as np


def predict_numpy(states, plane_x=-1.37, drag_k=0.1086, ch=0.8239, cv=0.8995, g=9.81, r=0.02,
                  half_length=1.37, half_width=0.7625, dt=1e-4, horizon=3.0):
    s = np.asarray(states, dtype=np.float64)
    p, v = s[:, :3].copy(), s[:, 3:].copy()
    n = len(s)
    t = np.zeros(n)
    done = np.zeros(n, bool)
    t_hit = np.zeros(n)
    p_hit = np.zeros((n, 3))
    v_hit = np.zeros((n, 3))
    bounces = np.zeros(n, np.int64)
    grav = np.array([0.0, 0.0, -g])

    def acc(v):
        return -drag_k * np.linalg.norm(v, axis=1, keepdims=True) * v + grav

    # Balls moving away from the plane never reach it.
    done |= (plane_x - p[:, 0]) * v[:, 0] <= 0
    steps = int(round(horizon / dt))
    for _ in range(steps):
        live = ~done
        if not live.any():
            break
        pl, vl = p[live], v[live]
        k1v = acc(vl); k1p = vl
        k2v = acc(vl + 0.5 * dt * k1v); k2p = vl + 0.5 * dt * k1v
        k3v = acc(vl + 0.5 * dt * k2v); k3p = vl + 0.5 * dt * k2v
        k4v = acc(vl + dt * k3v); k4p = vl + dt * k3v
        pn = pl + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
        vn = vl + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        idx = np.flatnonzero(live)
        # Bounce: centre reaches z = r over the table.
        fb = (pl[:, 2] > r) & (pn[:, 2] <= r)
        fb_frac = np.where(fb, (pl[:, 2] - r) / np.where(fb, pl[:, 2] - pn[:, 2], 1.0), 1.0)
        at = pl + fb_frac[:, None] * (pn - pl)
        over = (np.abs(at[:, 0]) <= half_length) & (np.abs(at[:, 1]) <= half_width)
        bounce = fb & over
        # Plane crossing.
        fp = (pl[:, 0] - plane_x) * (pn[:, 0] - plane_x) <= 0
        fp_frac = np.where(fp, (pl[:, 0] - plane_x) / np.where(fp, pl[:, 0] - pn[:, 0], 1.0), 1.0)
        plane_first = fp & (~bounce | (fp_frac < fb_frac))
        hit = idx[plane_first]
        f = fp_frac[plane_first][:, None]
        t_hit[hit] = t[hit] + f[:, 0] * dt
        p_hit[hit] = pl[plane_first] + f * (pn[plane_first] - pl[plane_first])
        v_hit[hit] = vl[plane_first] + f * (vn[plane_first] - vl[plane_first])
        done[hit] = True
        b = bounce & ~plane_first
        bi = idx[b]
        fbb = fb_frac[b][:, None]
        vb = vl[b] + fbb * (vn[b] - vl[b])
        vb = vb * np.array([ch, ch, -cv])
        pb = at[b].copy()
        pb[:, 2] = r
        # Finish the step after the bounce with the reflected velocity (first order: the rest is tiny).
        rest = (1 - fbb) * dt
        pn[b] = pb + vb * rest
        vn[b] = vb + acc(vb) * rest
        bounces[bi] += 1
        # Floor.
        floor = pn[:, 2] < -0.76 + r
        done[idx[floor & ~plane_first]] = True
        keep = ~plane_first
        p[idx[keep]] = pn[keep]
        v[idx[keep]] = vn[keep]
        t[idx[keep]] += dt
    valid = np.zeros(n, bool)
    valid[t_hit > 0] = True
    return dict(t_hit=t_hit, p_hit=p_hit, v_hit=v_hit, valid=valid, bounces=bounces)
