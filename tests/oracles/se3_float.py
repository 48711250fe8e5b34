"""Lee, Leok & McClamroch's geometric SE(3) tracking law (CDC 2010) on Python floats, in
ENU/FLU, with the flatness feed-forward (W_d, dW_d of the reference attitude) and the
disturbance compensation (docs/se3.md has the equations)."""

from __future__ import annotations

import math

from aerialmanip.control.se3 import GRAVITY, HEADING_EPS, THRUST_EPS

ZERO3 = (0.0, 0.0, 0.0)


def _frame(z, h):
    """(x, y, |z x h|) completing unit z with heading h (y = z x h / |z x h|, x = y x z); None if degenerate."""
    y = (z[1] * h[2] - z[2] * h[1], z[2] * h[0] - z[0] * h[2], z[0] * h[1] - z[1] * h[0])
    n = math.sqrt(sum(c * c for c in y))
    if n < HEADING_EPS:
        return None
    y = tuple(c / n for c in y)
    return (y[1] * z[2] - y[2] * z[1], y[2] * z[0] - y[0] * z[2], y[0] * z[1] - y[1] * z[0]), y


def _heading_frame(z, cos_yaw, sin_yaw):
    """The frame of heading b1_c = (cos, sin, 0); for z along +-b1_c, of -+e3 instead. (axes, singular)."""
    axes = _frame(z, (cos_yaw, sin_yaw, 0.0))
    if axes is not None:
        return axes, False
    return _frame(z, (0.0, 0.0, -1.0 if z[0] * cos_yaw + z[1] * sin_yaw > 0.0 else 1.0)), True


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _flat_rates(x, y, z, c, jerk, snap, cos_yaw, sin_yaw, dyaw, ddyaw):
    """Body rates of R = [x y z], the heading frame of t = c z (jerk, snap: dt/dt, d2t/dt2)."""
    x_c, y_c = (cos_yaw, sin_yaw, 0.0), (-sin_yaw, cos_yaw, 0.0)
    wx, wy = -_dot(y, jerk) / c, _dot(x, jerk) / c
    wz = (wx * _dot(z, x_c) + dyaw * _dot(y, y_c)) / _dot(x, x_c)
    dc2 = 2.0 * _dot(z, jerk)
    ax = (-_dot(y, snap) - dc2 * wx) / c + wy * wz
    ay = (_dot(x, snap) - dc2 * wy) / c - wx * wz
    az = wx * wy + ((wy * wz + ax) * _dot(z, x_c) - 2.0 * dyaw * (wz * _dot(x, y_c) - wx * _dot(z, y_c))
                    + ddyaw * _dot(y, y_c)) / _dot(x, x_c)
    return (wx, wy, wz), (ax, ay, az)


def _columns(x, y, z):
    """[x y z] as a 3x3 list of rows."""
    return [[x[i], y[i], z[i]] for i in range(3)]


def se3(m_B, J, gains, p_WB, v_W, R, w_B, rows, yaw3, F_hat_W, T_hat_B) -> dict:
    """f, M_B and the step's logged quantities.  rows: p_ref and its derivatives to snap
    (five 3-tuples); yaw3: yaw and its two derivatives; R, J: 3x3 lists."""
    P, V, A, jerk, snap = rows
    yaw, dyaw, ddyaw = yaw3
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    t = (A[0] - F_hat_W[0], A[1] - F_hat_W[1], A[2] + GRAVITY - F_hat_W[2])  # feed-forward thrust acceleration
    e_x = [p - r for p, r in zip(p_WB, P)]
    e_v = [v - r for v, r in zip(v_W, V)]
    F_des = [m_B * ti - kx * ex - kv * ev for ti, kx, ex, kv, ev in zip(t, gains.k_x, e_x, gains.k_v, e_v)]
    b3 = (R[0][2], R[1][2], R[2][2])
    f = max(0.0, _dot(F_des, b3))
    n = math.sqrt(_dot(F_des, F_des))
    zd = tuple(c / n for c in F_des) if n > THRUST_EPS else b3  # no force asked: keep the thrust axis
    (xd, yd), singular_d = _heading_frame(zd, cos_yaw, sin_yaw)
    R_d = _columns(xd, yd, zd)
    c = math.sqrt(_dot(t, t))
    z = tuple(ti / c for ti in t) if c >= THRUST_EPS else (0.0, 0.0, 1.0)
    (x, y), singular_ref = _heading_frame(z, cos_yaw, sin_yaw)
    singular_ref = singular_ref or c < THRUST_EPS
    W_d, dW_d = (ZERO3, ZERO3) if singular_ref else _flat_rates(x, y, z, c, jerk, snap, cos_yaw, sin_yaw, dyaw, ddyaw)
    E = [[sum(R_d[k][i] * R[k][j] for k in range(3)) for j in range(3)] for i in range(3)]  # R_d^T R
    e_R = (0.5 * (E[2][1] - E[1][2]), 0.5 * (E[0][2] - E[2][0]), 0.5 * (E[1][0] - E[0][1]))
    u = [sum(E[k][i] * W_d[k] for k in range(3)) for i in range(3)]  # R^T R_d W_d
    d = [sum(E[k][i] * dW_d[k] for k in range(3)) for i in range(3)]
    e_W = tuple(w - ui for w, ui in zip(w_B, u))
    g = (w_B[1] * u[2] - w_B[2] * u[1] - d[0] + T_hat_B[0], w_B[2] * u[0] - w_B[0] * u[2] - d[1] + T_hat_B[1],
         w_B[0] * u[1] - w_B[1] * u[0] - d[2] + T_hat_B[2])
    h = [_dot(J[i], w_B) for i in range(3)]
    gyro = (w_B[1] * h[2] - w_B[2] * h[1], w_B[2] * h[0] - w_B[0] * h[2], w_B[0] * h[1] - w_B[1] * h[0])
    M_B = tuple(-kR * eR - kW * eW + gyro[i] - _dot(J[i], g)
                for i, (kR, eR, kW, eW) in enumerate(zip(gains.k_R, e_R, gains.k_W, e_W)))
    cos_angle = 0.5 * (E[0][0] + E[1][1] + E[2][2] - 1.0)
    return {"f": f, "M_B": M_B, "R_d": R_d, "R_ref": _columns(x, y, z), "W_d": W_d, "dW_d": dW_d, "e_R": e_R,
            "e_W": e_W, "w_ref_B": tuple(u), "F_des_W": tuple(F_des), "singular": singular_d or singular_ref,
            "attitude_error_deg": math.degrees(math.atan2(math.sqrt(_dot(e_R, e_R)), cos_angle))}
