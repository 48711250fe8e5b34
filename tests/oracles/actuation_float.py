"""Rotor allocation with saturation on Python floats: the pseudo-inverse of the 4xN allocation
matrix, then, when a rotor leaves [0, f_max], 'clip' or 'prioritized' (roll/pitch first, then
the thrust, yaw given up first; docs/actuation.md)."""

from __future__ import annotations

import numpy as np

from aerialmanip.actuation import rotor_wrench_matrix


def allocate(allocator, thrust, torque_B):
    """(rotor thrusts, f_B, tau_B, saturated) for the rotors, limits and strategy of the package ``allocator``."""
    W = rotor_wrench_matrix(allocator.rotors)
    P, f_max = np.linalg.pinv(W[2:]), [r.max_thrust for r in allocator.rotors]
    tx, ty, tz = (float(x) for x in torque_B)
    u = (P @ np.array((thrust, tx, ty, tz))).tolist()
    saturated = not allocator.unlimited and any(x < 0.0 or x > m for x, m in zip(u, f_max))
    if saturated:
        share = P[:, 0].tolist()
        if allocator.strategy == "prioritized" and min(share) > 0.0:
            u = _prioritized(P, f_max, share, thrust, tx, ty, tz)
        u = [0.0 if x < 0.0 else (m if x > m else x) for x, m in zip(u, f_max)]
    u = np.array(u)
    w = W @ u
    return u, w[:3], w[3:], saturated


def _prioritized(P, f_max, share, thrust, tx, ty, tz):
    """(1) roll/pitch, scaled down only if even they do not fit; (2) the thrust closest to the
    request that keeps them; (3) the largest fraction of the yaw torque that still fits."""
    h = [m / s for m, s in zip(f_max, share)]  # the collective thrust that fills rotor i
    u_rp = [a * tx + b * ty for a, b in zip(P[:, 1].tolist(), P[:, 2].tolist())]
    y = [x / s for x, s in zip(u_rp, share)]  # roll/pitch in units of collective thrust
    scale = 1.0
    for y_i, h_i in zip(y, h):
        spread = y_i - min(y)
        if spread * scale > h_i:
            scale = h_i / spread
    low = max(-scale * y_i for y_i in y)
    high = min(h_i - scale * y_i for y_i, h_i in zip(y, h))
    T = min(max(thrust, low), high)
    base = [s * T + scale * x for s, x in zip(share, u_rp)]
    fraction = 1.0
    for b, c, m in zip(base, P[:, 3].tolist(), f_max):
        step = c * tz
        if step > 0.0 and b + fraction * step > m:
            fraction = max(0.0, (m - b) / step)
        elif step < 0.0 and b + fraction * step < 0.0:
            fraction = max(0.0, -b / step)
    return [b + fraction * c * tz for b, c in zip(base, P[:, 3].tolist())]
