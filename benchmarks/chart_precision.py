"""How exact the RK4 chart's rate is: ``aerialmanip.lie.chart_rate`` and Pinocchio's
``pin.Jlog6(pin.exp6(theta)) @ v`` against the same map in 50-digit arithmetic (mpmath),
worst relative error over random (theta, v) at each rotation angle.

    pip install mpmath && python benchmarks/chart_precision.py

Pinocchio's closed forms lose about eps / (1 - cos t) near t ~ 5e-4 rad, where the chart
lives at dt = 0.5 ms (docs/performance.md).  The last line printed is one JSON object.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
from mpmath import cos, matrix, mp, mpf, sin, sqrt

from aerialmanip.lie import chart_rate

mp.dps = 50
ANGLES = (1e-6, 1e-4, 5e-4, 1e-3, 1e-2, 0.1, 0.5, 0.99, 1.01, 2.0, 3.0)


def _skew(v):
    return matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def jlog6_of_exp6(theta) -> matrix:
    """Pinocchio's Jlog6 formula at exp6(theta), every step in 50 digits."""
    rho, w = matrix([mpf(x) for x in theta[:3]]), matrix([mpf(x) for x in theta[3:]])
    t = sqrt(sum(x * x for x in w))
    W, I = _skew(w), mp.eye(3)
    p = (I + (1 - cos(t)) / t**2 * W + (t - sin(t)) / t**3 * W * W) * rho
    st, ct = sin(t), cos(t)
    beta = 1 / t**2 - st / (2 * t * (1 - ct))
    diag = t * st / (2 * (1 - ct))
    beta_dot = -2 / t**4 + (1 + st / t) / (t**2 * 2 * (1 - ct))
    A = diag * I + beta * w * w.T + 0.5 * W
    wp = (w.T * p)[0]
    m = (beta_dot * wp) * w - (t**2 * beta_dot + 2 * beta) * p
    C = m * w.T + beta * w * p.T + wp * beta * I + 0.5 * _skew(p)
    B = C * A
    J = mp.zeros(6, 6)
    for i in range(3):
        for j in range(3):
            J[i, j], J[i, j + 3], J[i + 3, j + 3] = A[i, j], B[i, j], A[i, j]
    return J


def main() -> None:
    rng = np.random.default_rng(1)
    rows = []
    for angle in ANGLES:
        ours = theirs = 0.0
        for _ in range(30):
            theta, v = rng.normal(size=6), rng.normal(size=6)
            theta[3:] *= angle / np.linalg.norm(theta[3:])
            theta[:3] *= rng.uniform(0.01, 2.0)
            out = np.zeros(6)
            chart_rate(theta, 0, v, 0, out, 0)
            exact = np.array([float(x) for x in jlog6_of_exp6(theta) * matrix(list(v))])
            scale = np.abs(exact).max()
            ours = max(ours, np.abs(out - exact).max() / scale)
            theirs = max(theirs, np.abs(pin.Jlog6(pin.exp6(theta)) @ v - exact).max() / scale)
        rows.append({"angle_rad": angle, "chart_rate": ours, "pinocchio": theirs})
        print(f"angle {angle:8.0e} rad: chart_rate {ours:.1e}, pin.Jlog6(pin.exp6) {theirs:.1e}")
    print(json.dumps({"benchmark": "chart_precision", "worst_relative_error": rows}))


if __name__ == "__main__":
    main()
