"""Lie-group maps on floats, for compiled kernels (which cannot call Pinocchio).

Pinocchio does these maps for the package everywhere Python runs: ``pin.exp3``,
``pin.integrate``, ``pin.Jlog6``.  Inside a numba kernel, and over N vehicles at
once (a sweep), there is no Pinocchio call to make, so the few maps the hot loops
need are written here once, on floats, and tests hold each to Pinocchio's
(tests/test_kernels.py):

- :func:`rotation_of_quaternion`: R_WB of a unit quaternion (Eigen's formula);
- :func:`exp3_rows`: the SO(3) exponential (Rodrigues);
- :func:`integrate_free_flyer`: ``pin.integrate`` for a free flyer followed by 1-DoF joints;
- :func:`chart_rate`: ``Jlog6(exp6(theta)) v``, the rate of the RK4 chart
  (:mod:`aerialmanip.sim.integrators`).

Conventions are Pinocchio's: quaternions stored (x, y, z, w), motions (linear, angular),
body-frame velocities.  Layer: next to ``frames`` (no package imports but :mod:`.jit`).
"""

from __future__ import annotations

import math

from .jit import kernel


@kernel
def rotation_of_quaternion(q, o):
    """R_WB (row-major 9-tuple) of the quaternion q[o:o+4] = (x, y, z, w): Eigen's formula."""
    return _rotation_of_xyzw(q[o], q[o + 1], q[o + 2], q[o + 3])


@kernel
def rotation_of_normalised_quaternion(q, o):
    """:func:`rotation_of_quaternion` of q[o:o+4] normalised first (as ``frames.rotation_from_quat_xyzw``)."""
    n = math.sqrt(q[o] * q[o] + q[o + 1] * q[o + 1] + q[o + 2] * q[o + 2] + q[o + 3] * q[o + 3])
    return _rotation_of_xyzw(q[o] / n, q[o + 1] / n, q[o + 2] / n, q[o + 3] / n)


@kernel
def _rotation_of_xyzw(x, y, z, w):
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return (1.0 - (tyy + tzz), txy - twz, txz + twy,
            txy + twz, 1.0 - (txx + tzz), tyz - twx,
            txz - twy, tyz + twx, 1.0 - (txx + tyy))


@kernel
def exp3_rows(rx, ry, rz):
    """exp of the rotation vector (rx, ry, rz) rad (Rodrigues), row-major 9-tuple."""
    angle2 = rx * rx + ry * ry + rz * rz
    angle = math.sqrt(angle2)
    if angle < 1e-4:  # Taylor: sin(a)/a and (1 - cos a)/a^2 to O(a^4)
        a = 1.0 - angle2 / 6.0
        b = 0.5 - angle2 / 24.0
    else:
        a = math.sin(angle) / angle
        b = (1.0 - math.cos(angle)) / angle2
    return (1.0 - b * (ry * ry + rz * rz), b * rx * ry - a * rz, b * rx * rz + a * ry,
            b * rx * ry + a * rz, 1.0 - b * (rx * rx + rz * rz), b * ry * rz - a * rx,
            b * rx * rz - a * ry, b * ry * rz + a * rx, 1.0 - b * (rx * rx + ry * ry))


@kernel
def integrate_free_flyer(Q, qo, V, vo, dt, nv):
    """q <- q (+) v dt in place for a free flyer followed by 1-DoF joints (Pinocchio's map).

    The base moves by the SE(3) exponential of the body twist (v_B, w_B) dt:
    ``p += R (V(w) v)``, ``quat = quat * exp(w dt / 2)``, renormalised to first order as
    Pinocchio does; arm joints add ``dq dt``.  Tests hold it to ``pin.integrate``.
    """
    vx, vy, vz = V[vo] * dt, V[vo + 1] * dt, V[vo + 2] * dt
    wx, wy, wz = V[vo + 3] * dt, V[vo + 4] * dt, V[vo + 5] * dt
    angle2 = wx * wx + wy * wy + wz * wz
    angle = math.sqrt(angle2)
    if angle < 1e-4:  # Taylor expansions to O(angle^4)
        a1 = 0.5 - angle2 / 24.0
        a2 = 1.0 / 6.0 - angle2 / 120.0
        half_sin = 0.5 - angle2 / 48.0  # sin(angle/2) / angle
        half_cos = 1.0 - angle2 / 8.0
    else:
        a1 = (1.0 - math.cos(angle)) / angle2
        a2 = (angle - math.sin(angle)) / (angle2 * angle)
        half_sin = math.sin(0.5 * angle) / angle
        half_cos = math.cos(0.5 * angle)
    # translation in B: V(w) v = v + a1 w x v + a2 w x (w x v)
    cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx
    ccx, ccy, ccz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    tx, ty, tz = vx + a1 * cx + a2 * ccx, vy + a1 * cy + a2 * ccy, vz + a1 * cz + a2 * ccz
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_of_quaternion(Q, qo + 3)
    Q[qo] += r00 * tx + r01 * ty + r02 * tz
    Q[qo + 1] += r10 * tx + r11 * ty + r12 * tz
    Q[qo + 2] += r20 * tx + r21 * ty + r22 * tz
    # rotation: quat * (half_cos, half_sin w), Hamilton product, (x, y, z, w) storage
    x, y, z, w = Q[qo + 3], Q[qo + 4], Q[qo + 5], Q[qo + 6]
    ex, ey, ez, ew = half_sin * wx, half_sin * wy, half_sin * wz, half_cos
    nx = w * ex + x * ew + y * ez - z * ey
    ny = w * ey - x * ez + y * ew + z * ex
    nz = w * ez + x * ey - y * ex + z * ew
    nw = w * ew - x * ex - y * ey - z * ez
    scale = (3.0 - (nx * nx + ny * ny + nz * nz + nw * nw)) / 2.0  # first-order renormalisation
    if nx * x + ny * y + nz * z + nw * w < 0.0:
        scale = -scale  # stay in the hemisphere of the start, as Pinocchio does
    Q[qo + 3], Q[qo + 4], Q[qo + 5], Q[qo + 6] = nx * scale, ny * scale, nz * scale, nw * scale
    for i in range(6, nv):
        Q[qo + 1 + i] += V[vo + i] * dt


# -- the RK4 chart's rate: d theta / dt = Jexp(theta)^-1 v = Jlog6(exp6(theta)) v --------------------
CHART_SERIES_BELOW = 1.0
"""rad: below this rotation angle the chart's coefficients are their power series in t^2
(exact to rounding there: the terms fall by 1 / (2 pi)^2 each); above it, the closed forms,
whose cancellations cost at most ~1e-13 from there on."""

# Power series in t^2 (coefficient of t^0, t^2, ...), from the Bernoulli numbers:
# beta = 1/t^2 - cot(t/2)/(2t) = sum |B_2n| / (2n)! t^(2n-2); beta'(t)/t; (1 - cos t)/t^2; (t - sin t)/t^3.
_BETA_SERIES = (0.08333333333333333, 0.001388888888888889, 3.306878306878307e-05, 8.267195767195768e-07,
                2.08767569878681e-08, 5.284190138687493e-10, 1.3382536530684679e-11, 3.3896802963225827e-13,
                8.586062056277845e-15, 2.174868698558062e-16, 5.5090028283602295e-18)
_BETA_DOT_SERIES = (0.002777777777777778, 0.00013227513227513228, 4.96031746031746e-06, 1.670140559029448e-07,
                    5.2841901386874934e-09, 1.6059043836821613e-10, 4.745552414851616e-12, 1.3737699290044552e-13,
                    3.914763657404511e-15, 1.1018005656720459e-16)
_A1_SERIES = (0.5, -0.041666666666666664, 0.001388888888888889, -2.48015873015873e-05, 2.755731922398589e-07,
              -2.08767569878681e-09, 1.1470745597729725e-11, -4.779477332387385e-14, 1.5619206968586225e-16)
_A2_SERIES = (0.16666666666666666, -0.008333333333333333, 0.0001984126984126984, -2.7557319223985893e-06,
              2.505210838544172e-08, -1.6059043836821613e-10, 7.647163731819816e-13, -2.8114572543455206e-15,
              8.22063524662433e-18)


@kernel
def _series(coefficients, x):
    """sum c_k x^k (Horner)."""
    total = 0.0
    for i in range(len(coefficients) - 1, -1, -1):
        total = total * x + coefficients[i]
    return total


@kernel
def _chart_coefficients(t):
    """(a1, a2, diag, beta, beta_dot_over_theta) at rotation angle t (rad).

    a1 = (1 - cos t)/t^2 and a2 = (t - sin t)/t^3 make exp6's translation V(w) rho;
    diag = (t/2) cot(t/2) and beta = (1 - diag)/t^2 make Jlog3 = diag I + beta w w^T + skew(w)/2;
    beta_dot_over_theta = beta'(t)/t enters Jlog6's coupling block.  Pinocchio's closed forms
    (``t st / (2 (1 - ct))``) lose about eps / (1 - cos t): 2e-6 relative at t = 5e-4, where
    the RK4 chart lives; the series lose nothing there.
    """
    t2 = t * t
    if t < CHART_SERIES_BELOW:
        beta = _series(_BETA_SERIES, t2)
        return (_series(_A1_SERIES, t2), _series(_A2_SERIES, t2), 1.0 - beta * t2, beta,
                _series(_BETA_DOT_SERIES, t2))
    half = 0.5 * t
    s, st = math.sin(half), math.sin(t)
    diag = half * math.cos(half) / s
    beta = (1.0 - diag) / t2
    beta_dot = -2.0 / (t2 * t2) + (1.0 + st / t) / (t2 * 4.0 * s * s)  # 2 (1 - cos t) = 4 sin^2(t/2)
    return 2.0 * s * s / t2, (t - st) / (t2 * t), diag, beta, beta_dot


@kernel
def chart_rate(theta, to, v, vo, out, oo):
    """out[oo:oo+6] <- Jlog6(exp6(theta)) v for the 6-vectors theta[to:] and v[vo:] (linear, angular).

    exp6(theta) = (exp3(phi), V(phi) rho) for theta = (rho, phi); its log is theta again
    (angles below pi), so Pinocchio's Jlog6 is evaluated at w = phi, p = V(phi) rho:
    ``[[A, C A], [0, A]]`` with A = Jlog3(phi) and C Pinocchio's coupling block.
    """
    r0, r1, r2 = theta[to], theta[to + 1], theta[to + 2]
    w0, w1, w2 = theta[to + 3], theta[to + 4], theta[to + 5]
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    t = math.sqrt(t2)
    a1, a2, diag, beta, beta_dot = _chart_coefficients(t)
    # p = V(w) rho = rho + a1 w x rho + a2 w x (w x rho), the translation of exp6(theta)
    c0, c1, c2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
    p0 = r0 + a1 * c0 + a2 * (w1 * c2 - w2 * c1)
    p1 = r1 + a1 * c1 + a2 * (w2 * c0 - w0 * c2)
    p2 = r2 + a1 * c2 + a2 * (w0 * c1 - w1 * c0)
    # u = A v_angular (the angular rate) and A v_linear
    va0, va1, va2 = v[vo + 3], v[vo + 4], v[vo + 5]
    vl0, vl1, vl2 = v[vo], v[vo + 1], v[vo + 2]
    wva = w0 * va0 + w1 * va1 + w2 * va2
    u0 = diag * va0 + beta * w0 * wva + 0.5 * (w1 * va2 - w2 * va1)
    u1 = diag * va1 + beta * w1 * wva + 0.5 * (w2 * va0 - w0 * va2)
    u2 = diag * va2 + beta * w2 * wva + 0.5 * (w0 * va1 - w1 * va0)
    wvl = w0 * vl0 + w1 * vl1 + w2 * vl2
    l0 = diag * vl0 + beta * w0 * wvl + 0.5 * (w1 * vl2 - w2 * vl1)
    l1 = diag * vl1 + beta * w1 * wvl + 0.5 * (w2 * vl0 - w0 * vl2)
    l2 = diag * vl2 + beta * w2 * wvl + 0.5 * (w0 * vl1 - w1 * vl0)
    # C u, C = m w^T + beta w p^T + (w.p beta) I + skew(p / 2), m = (bdt w.p) w - (t^2 bdt + 2 beta) p
    wp = w0 * p0 + w1 * p1 + w2 * p2
    k = t2 * beta_dot + 2.0 * beta
    m0, m1, m2 = beta_dot * wp * w0 - k * p0, beta_dot * wp * w1 - k * p1, beta_dot * wp * w2 - k * p2
    wu = w0 * u0 + w1 * u1 + w2 * u2
    pu = p0 * u0 + p1 * u1 + p2 * u2
    out[oo] = l0 + m0 * wu + beta * w0 * pu + wp * beta * u0 + 0.5 * (p1 * u2 - p2 * u1)
    out[oo + 1] = l1 + m1 * wu + beta * w1 * pu + wp * beta * u1 + 0.5 * (p2 * u0 - p0 * u2)
    out[oo + 2] = l2 + m2 * wu + beta * w2 * pu + wp * beta * u2 + 0.5 * (p0 * u1 - p1 * u0)
    out[oo + 3], out[oo + 4], out[oo + 5] = u0, u1, u2
