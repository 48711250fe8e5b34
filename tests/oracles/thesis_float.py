"""The thesis's UAV laws on Python floats: thrust from position (eq 3.5) and body torque
from angular velocity (eq 3.6), in ENU/FLU (docs/observers.md)."""

from __future__ import annotations

import math

from aerialmanip import frames


def thrust(m_B, gains, axes, norm, p_WB, v_W, R_WB, p_ref_W, v_ref_W, a_ref_W, F_hat_W):
    """(f, F_des_W): a_cmd = g e3 - S (K_v e_v + K_p e_p - a_ref) - F_hat, F_des = m_B a_cmd;
    f = |F_des| ("norm") or F_des . R e3 ("projection"), 0 when F_des points below the rotors."""
    c = [S * (-kv * (v - u) - kp * (p - r) + a) - F
         for S, kv, kp, v, u, p, r, a, F in zip(axes, gains.Kv, gains.Kp, v_W, v_ref_W, p_WB, p_ref_W, a_ref_W, F_hat_W)]
    c[2] += frames.GRAVITY
    F_des_W = tuple(m_B * x for x in c)
    along = sum(x * R_WB[i][2] for i, x in enumerate(c))
    if along <= 0.0:
        return 0.0, F_des_W
    return (m_B * math.sqrt(sum(x * x for x in c)) if norm else m_B * along), F_des_W


def rate_torque(J, gains, w_B, w_ref_B, dw_ref_B, T_hat_B, w_hat_B):
    """tau_B = J (-K1 (w_fb - w_ref) + dw_ref - T_hat) + w x J w, w_fb = w_hat (w_B when None)."""
    w_fb = w_B if w_hat_B is None else w_hat_B
    u = [-k * (f - r) + d - T for k, f, r, d, T in zip(gains.K1, w_fb, w_ref_B, dw_ref_B, T_hat_B)]
    h = [sum(J[i][k] * w_B[k] for k in range(3)) for i in range(3)]
    gyro = (w_B[1] * h[2] - w_B[2] * h[1], w_B[2] * h[0] - w_B[0] * h[2], w_B[0] * h[1] - w_B[1] * h[0])
    return tuple(sum(J[i][k] * u[k] for k in range(3)) + gyro[i] for i in range(3))
