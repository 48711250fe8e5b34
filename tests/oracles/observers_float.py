"""The disturbance observers' laws on Python floats, one step each (eqs 3.7-3.10 in ENU/FLU,
forward and backward Euler; docs/observers.md).  State: three 3-tuples."""

from __future__ import annotations

import math

from aerialmanip import frames


def force_step(m_B, gains, implicit, state, v_W, f, R_WB, dt):
    """(v_hat_W, F_hat_W, v_prev_W) after one step of eqs 3.7-3.8."""
    v_hat, F_hat, v_prev = state
    s = f / m_B
    a = (s * R_WB[0][2], s * R_WB[1][2], s * R_WB[2][2] - frames.GRAVITY)
    if implicit:  # e+ = (v+ - v_hat - dt (a + F_hat)) / (1 + dt K_ve + dt^2 K_F)
        e = [(v - h - dt * (ai + F)) / (1.0 + dt * kv + dt * dt * kf)
             for v, h, ai, F, kv, kf in zip(v_W, v_hat, a, F_hat, gains.K_ve, gains.K_F)]
        v_hat = tuple(v - ei for v, ei in zip(v_W, e))
    else:
        e = [p - h for p, h in zip(v_prev, v_hat)]
        v_hat = tuple(h + dt * (ai + F) + dt * kv * ei for h, ai, F, kv, ei in zip(v_hat, a, F_hat, gains.K_ve, e))
        v_prev = tuple(v_W)
    return v_hat, tuple(F + dt * kf * ei for F, kf, ei in zip(F_hat, gains.K_F, e)), v_prev


def _model_acceleration(J, J_inv, w, tau):
    """J^-1 (tau - w x J w)."""
    h = [sum(J[i][k] * w[k] for k in range(3)) for i in range(3)]
    r = (tau[0] - (w[1] * h[2] - w[2] * h[1]), tau[1] - (w[2] * h[0] - w[0] * h[2]), tau[2] - (w[0] * h[1] - w[1] * h[0]))
    return [sum(J_inv[i][k] * r[k] for k in range(3)) for i in range(3)]


def _implicit_axis(p, T_hat, dt, K2, l1, l2, eps):
    """Backward Euler on one axis, solved exactly: ``a e + d e/(|e| + eps) = c`` (a = 1 + dt K2,
    b = 1 + dt l2, d = dt^2 l1 / b, c = p + dt T_hat / b), e of c's sign, |e| the positive root."""
    a, b = 1.0 + dt * K2, 1.0 + dt * l2
    c = p + dt / b * T_hat
    magnitude = abs(c)
    B = a * eps + dt * dt * l1 / b - magnitude
    D = math.sqrt(B * B + 4.0 * a * eps * magnitude)
    x = 2.0 * magnitude * eps / (B + D) if B > 0.0 else (D - B) / (2.0 * a)
    phi = x / (x + eps)
    if c < 0.0:
        x, phi = -x, -phi
    return x, (T_hat - dt * l1 * phi) / b


def torque_step(J, J_inv, gains, implicit, state, w_B, tau_B, dt):
    """(w_hat_B, T_hat_B, w_prev_B) after one step of eqs 3.9-3.10 (plant-model form)."""
    w_hat, T_hat, w_prev = state
    axes = list(zip(gains.K2, gains.l1, gains.l2, gains.eps))
    if implicit:
        a = _model_acceleration(J, J_inv, w_B, tau_B)
        solved = [_implicit_axis(h + dt * ai - w, T, dt, *g) for h, ai, w, T, g in zip(w_hat, a, w_B, T_hat, axes)]
        return tuple(w + e for w, (e, _) in zip(w_B, solved)), tuple(T for _, T in solved), w_prev
    a = _model_acceleration(J, J_inv, w_prev, tau_B)  # the measurement at the start of the step
    e = [h - p for h, p in zip(w_hat, w_prev)]
    w_next = tuple(h + dt * (ai + T) - dt * K2 * ei for h, ai, T, ei, (K2, _, _, _) in zip(w_hat, a, T_hat, e, axes))
    T_next = tuple(T - dt * l1 * ei / (abs(ei) + eps) - dt * l2 * T for T, ei, (_, l1, l2, eps) in zip(T_hat, e, axes))
    return w_next, T_next, tuple(w_B)
