"""Geometric tracking control on SE(3) (Lee, Leok & McClamroch, CDC 2010), in ENU/FLU.

The paper writes z down with thrust along -b3; here the world is ENU and the thrust
acts along +b3 (body z up), so gravity enters with a + sign in the desired force::

    e_x = p_WB - p_ref_W,  e_v = v_W - v_ref_W
    F_des_W = -k_x e_x - k_v e_v + m_B g e3 + m_B xdd_ref_W - m_B F_hat_W
    f = max(0, F_des_W . R_WB e3)
    R_d = [b1_d b2_d b3_d]:  b3_d = F_des/|F_des|,  b1_c = (cos yaw, sin yaw, 0),
          b2_d = b3_d x b1_c / |b3_d x b1_c|,  b1_d = b2_d x b3_d
    e_R = vee(R_d^T R - R^T R_d) / 2,  e_W = w_B - R^T R_d W_d
    M_B = -k_R e_R - k_W e_W + w x J w - J (w x R^T R_d W_d - R^T R_d dW_d) - J T_hat_B

W_d and dW_d are the body angular velocity and acceleration of the REFERENCE
attitude R_ref, built like R_d from the feed-forward thrust acceleration
``t_ref = xdd_ref_W + g e3 - F_hat_W`` and the yaw reference.  They follow in closed
form from the reference's jerk and snap and yaw derivatives (differential flatness,
Mellinger & Kumar 2011; Faessler et al. 2018), with the derivatives of the feedback
terms and of F_hat neglected: see :func:`_flat_rates` and docs/se3.md.  At zero
tracking error R_d = R_ref, so W_d is then exact.

F_hat_W (m/s^2, W) and T_hat_B (rad/s^2, B) are disturbance estimates per unit mass /
inertia (from an observer or an oracle), compensated as the thesis's eqs 3.5/3.6 do;
the controller never imports an observer.  ``update`` works on Python floats and
allocates one array (M_B); the logged quantities are properties built on access.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import frames
from ..errors import ConfigError
from ..jit import kernel
from ..params import ZERO3 as _ZERO3
from ..params import floats3 as _floats3
from ..params import inertia_matrix as _inertia
from ..params import positive_number
from ..params import vector3 as _vector3

GRAVITY = frames.GRAVITY

HEADING_EPS = 1e-3
"""|b3 x b1_c| below this (b3 within 0.06 deg of the heading) counts as singular."""
THRUST_EPS = 1e-9
"""|F_des_W| (N) or |t_ref| (m/s^2) below this: no thrust direction to follow."""

SHIPPED_M_B = 2.5
"""The shipped vehicle's body mass, kg (robot.base_mass)."""
SHIPPED_J_B = ((0.028, 0.0, 0.0), (0.0, 0.053, 0.0), (0.0, 0.0, 0.029))
"""The shipped vehicle's body inertia about its CoM, kg m^2 (robot.base_inertia_B)."""
POSITION_BANDWIDTH = 3.0
"""Default position-loop natural frequency, rad/s."""
ATTITUDE_BANDWIDTH = 20.0
"""Default attitude-loop natural frequency, rad/s (all three body axes)."""
DAMPING = 1.0
"""Default damping ratio of both loops (critical)."""







def _pd_gains(mass, bandwidth, damping):
    """(k_p, k_d) per axis for ``mass s^2 + k_d s + k_p`` with natural frequency ``bandwidth``."""
    k_p = tuple(m * w * w for m, w in zip(mass, bandwidth))
    k_d = tuple(2.0 * damping * m * w for m, w in zip(mass, bandwidth))
    return k_p, k_d


_POSITION_DEFAULTS = _pd_gains((SHIPPED_M_B,) * 3, (POSITION_BANDWIDTH,) * 3, DAMPING)
_ATTITUDE_DEFAULTS = _pd_gains(tuple(SHIPPED_J_B[i][i] for i in range(3)), (ATTITUDE_BANDWIDTH,) * 3, DAMPING)


@dataclass(frozen=True)
class SE3Gains:
    """Diagonal gains of the SE(3) controller: k_x, k_v on world axes; k_R, k_W on body axes.

    Linearised at hover each world axis obeys ``m s^2 + k_v s + k_x = 0`` and each body
    axis ``J_ii s^2 + k_W s + k_R = 0``.  The defaults are :meth:`for_vehicle` of the
    shipped vehicle (2.5 kg, J = diag(0.028, 0.053, 0.029)): position 3 rad/s and
    attitude 20 rad/s, both critically damped; the reasons are in docs/se3.md.
    """

    k_x: float | tuple = _POSITION_DEFAULTS[0]
    """Position gain, N/m (22.5); > 0."""
    k_v: float | tuple = _POSITION_DEFAULTS[1]
    """Velocity gain, N s/m (15); > 0."""
    k_R: float | tuple = _ATTITUDE_DEFAULTS[0]
    """Attitude gain, N m/rad ((11.2, 21.2, 11.6)); > 0."""
    k_W: float | tuple = _ATTITUDE_DEFAULTS[1]
    """Angular-velocity gain, N m s/rad ((1.12, 2.12, 1.16)); > 0."""

    def __post_init__(self):
        for name in ("k_x", "k_v", "k_R", "k_W"):
            object.__setattr__(self, name, _vector3("SE3Gains", name, getattr(self, name)))

    @classmethod
    def default(cls) -> SE3Gains:
        """The field defaults: :meth:`for_vehicle` of the shipped vehicle."""
        return cls()

    @classmethod
    def for_vehicle(
        cls,
        m_B: float,
        J_B,
        position_bandwidth=POSITION_BANDWIDTH,
        attitude_bandwidth=ATTITUDE_BANDWIDTH,
        damping: float = DAMPING,
    ) -> SE3Gains:
        """Gains placing the hover-linearised loops at the given natural frequencies (rad/s).

        ``k_x = m w_p^2, k_v = 2 zeta m w_p`` per world axis; ``k_R = J_ii w_a^2,
        k_W = 2 zeta J_ii w_a`` per body axis.  Bandwidths are scalars or 3-vectors.  An
        isotropic attitude bandwidth makes ``J^-1 k_R`` and ``J^-1 k_W`` multiples of the
        identity, which is the setting of Lee et al.'s almost-global stability proof.
        """
        owner = "SE3Gains.for_vehicle"
        m = positive_number(owner, "m_B", m_B)
        J = _inertia(owner, J_B)
        w_p = _vector3(owner, "position_bandwidth", position_bandwidth)
        w_a = _vector3(owner, "attitude_bandwidth", attitude_bandwidth)
        zeta = positive_number(owner, "damping", damping)
        k_x, k_v = _pd_gains((m,) * 3, w_p, zeta)
        k_R, k_W = _pd_gains(tuple(np.diag(J).tolist()), w_a, zeta)
        return cls(k_x=k_x, k_v=k_v, k_R=k_R, k_W=k_W)

    @classmethod
    def for_robot(cls, robot, **bandwidths) -> SE3Gains:
        """:meth:`for_vehicle` with ``robot.base_mass`` and ``robot.base_inertia_B``."""
        return cls.for_vehicle(robot.base_mass, robot.base_inertia_B, **bandwidths)


# -- the kernel: Lee et al.'s law on floats, compiled (numpy's per-call cost dominates on 3-vectors) --
SE3_PARAM_SIZE = 22
"""Parameter block: m_B kg, J_B (9, row-major) kg m^2, k_x (3) N/m, k_v (3) N s/m,
k_R (3) N m/rad, k_W (3) N m s/rad."""
SE3_OUT_SIZE = 44
"""Diagnostics block written by :func:`se3_law`: R_d (9, row-major), R_ref (9), W_d (3),
dW_d (3), e_R (3), e_W (3), e_x (3), e_v (3), F_des_W (3), w_ref_B (3), cos(angle), singular."""


def se3_params(m_B: float, J_B, gains: "SE3Gains") -> np.ndarray:
    """The SE(3) controller's parameter block (:data:`SE3_PARAM_SIZE`)."""
    return np.array([m_B, *np.asarray(J_B, dtype=float).ravel(), *gains.k_x, *gains.k_v, *gains.k_R, *gains.k_W])


@kernel
def _frame(zx, zy, zz, hx, hy, hz):
    """Axes x, y completing the unit z-axis with heading h, and ``|z x h|``.

    ``y = z x h / |z x h|``, ``x = y x z``.  Returns ``(ok, (xx, xy, xz, yx, yy, yz, n))``;
    ok is False when ``|z x h| < HEADING_EPS``.
    """
    yx, yy, yz = zy * hz - zz * hy, zz * hx - zx * hz, zx * hy - zy * hx
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    if n < HEADING_EPS:
        return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, n)
    yx, yy, yz = yx / n, yy / n, yz / n
    return True, (yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx, yx, yy, yz, n)


@kernel
def _heading_frame(zx, zy, zz, cos_yaw, sin_yaw):
    """Like :func:`_frame` with ``h = b1_c``, and a fallback when z is (nearly) along b1_c.

    The fallback heading is -e3 for z along +b1_c (+e3 for z along -b1_c): the limit
    of the regular construction as the vehicle pitches from level towards the
    heading, i.e. nose down with b2 = the heading's left.  Returns (axes, singular).
    """
    ok, axes = _frame(zx, zy, zz, cos_yaw, sin_yaw, 0.0)
    if ok:
        return axes, False
    down = -1.0 if zx * cos_yaw + zy * sin_yaw > 0.0 else 1.0
    ok, axes = _frame(zx, zy, zz, 0.0, 0.0, down)
    return axes, True


@kernel
def _flat_rates(axes, zx, zy, zz, c, jx, jy, jz, sx, sy, sz, cos_yaw, sin_yaw, dyaw, ddyaw):
    """Body angular velocity and acceleration of ``R = [x y z]`` (flatness, exact for R).

    R is the heading frame of the thrust acceleration ``t = c z`` (c = |t|); jerk and
    snap are dt/dt and d2t/dt2, W; x_c = (cos, sin, 0), y_c = (-sin, cos, 0).
    From ``dt = dc z + c w x z`` and ``y . x_c = 0`` (differentiated once and twice)::

        w_x = -y.j / c,  w_y = x.j / c,  w_z = (w_x z.x_c + dyaw y.y_c) / x.x_c
        dc = z.j
        dw_x = (-y.s - 2 dc w_x) / c + w_y w_z
        dw_y = (x.s - 2 dc w_y) / c - w_x w_z
        dw_z = w_x w_y + ((w_y w_z + dw_x) z.x_c - 2 dyaw w_z x.y_c
                          + 2 dyaw w_x z.y_c + ddyaw y.y_c) / x.x_c
    """
    xx, xy, xz, yx, yy, yz, _ = axes
    xc_x, yc_y = xx * cos_yaw + xy * sin_yaw, yy * cos_yaw - yx * sin_yaw  # x.x_c, y.y_c
    xc_z, yc_x, yc_z = zx * cos_yaw + zy * sin_yaw, xy * cos_yaw - xx * sin_yaw, zy * cos_yaw - zx * sin_yaw
    wx = -(yx * jx + yy * jy + yz * jz) / c
    wy = (xx * jx + xy * jy + xz * jz) / c
    wz = (wx * xc_z + dyaw * yc_y) / xc_x
    dc2 = 2.0 * (zx * jx + zy * jy + zz * jz)
    ax = (-(yx * sx + yy * sy + yz * sz) - dc2 * wx) / c + wy * wz
    ay = ((xx * sx + xy * sy + xz * sz) - dc2 * wy) / c - wx * wz
    az = wx * wy + (
        (wy * wz + ax) * xc_z - 2.0 * dyaw * (wz * yc_x - wx * yc_z) + ddyaw * yc_y
    ) / xc_x
    return wx, wy, wz, ax, ay, az


@kernel
def _rows(axes, zx, zy, zz):
    """The rotation [x y z] as a row-major 9-tuple."""
    xx, xy, xz, yx, yy, yz, _ = axes
    return (xx, yx, zx, xy, yy, zy, xz, yz, zz)


@kernel
def reference_attitude_kernel(tx, ty, tz, jx, jy, jz, sx, sy, sz, yaw, dyaw, ddyaw):
    """(R_ref row-major 9-tuple, W_d (3), dW_d (3), singular) of the thrust acceleration t and yaw."""
    c = math.sqrt(tx * tx + ty * ty + tz * tz)
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    if c < THRUST_EPS:  # free fall: no thrust direction, no attitude to follow
        zx, zy, zz = 0.0, 0.0, 1.0
    else:
        zx, zy, zz = tx / c, ty / c, tz / c
    axes, singular = _heading_frame(zx, zy, zz, cos_yaw, sin_yaw)
    if singular or c < THRUST_EPS:
        rates = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the heading frame is not differentiable here
    else:
        rates = _flat_rates(axes, zx, zy, zz, c, jx, jy, jz, sx, sy, sz, cos_yaw, sin_yaw, dyaw, ddyaw)
    return _rows(axes, zx, zy, zz), (rates[0], rates[1], rates[2]), (rates[3], rates[4], rates[5]), singular or c < THRUST_EPS


@kernel
def se3_law(y, yo, p, po, px, py, pz, vx, vy, vz, R, wx, wy, wz, ref, ro, yaw, dyaw, ddyaw, Fx, Fy, Fz, Tx, Ty, Tz):
    """Thrust f (N, >= 0) and moment M_B (N m, B) of the SE(3) law (module doc).

    p[po:]: parameter block (:data:`SE3_PARAM_SIZE`).  (px, py, pz) m, (vx, vy, vz) m/s:
    position and velocity, W.  R: R_WB as a row-major 9-tuple.  (wx, wy, wz) rad/s:
    w_B.  ref[ro:ro+15]: the position reference and its derivatives to snap, row by
    row (5 x 3), W.  yaw, dyaw, ddyaw: heading reference, rad/s^k.  (Fx, Fy, Fz)
    m/s^2, W and (Tx, Ty, Tz) rad/s^2, B: disturbances to compensate.  Writes the
    diagnostics block ``y[yo:yo+44]`` (:data:`SE3_OUT_SIZE`).  Returns (f, Mx, My, Mz).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    m = p[po]
    # feed-forward thrust acceleration (m/s^2): what R_ref, W_d and dW_d are built from
    t0, t1, t2 = ref[ro + 6] - Fx, ref[ro + 7] - Fy, ref[ro + 8] + GRAVITY - Fz
    ex, ey, ez = px - ref[ro], py - ref[ro + 1], pz - ref[ro + 2]
    evx, evy, evz = vx - ref[ro + 3], vy - ref[ro + 4], vz - ref[ro + 5]
    k = po + 10
    Dx = m * t0 - p[k] * ex - p[k + 3] * evx
    Dy = m * t1 - p[k + 1] * ey - p[k + 4] * evy
    Dz = m * t2 - p[k + 2] * ez - p[k + 5] * evz
    f = Dx * r02 + Dy * r12 + Dz * r22
    f = f if f > 0.0 else 0.0  # rotors cannot pull
    # R_d from F_des and the yaw
    n = math.sqrt(Dx * Dx + Dy * Dy + Dz * Dz)
    if n > THRUST_EPS:
        zx, zy, zz = Dx / n, Dy / n, Dz / n
    else:  # no force asked: keep the thrust axis
        zx, zy, zz = r02, r12, r22
    axes, singular_d = _heading_frame(zx, zy, zz, math.cos(yaw), math.sin(yaw))
    Rd = _rows(axes, zx, zy, zz)
    Rref, Wd, dWd, singular_ref = reference_attitude_kernel(
        t0, t1, t2, ref[ro + 9], ref[ro + 10], ref[ro + 11], ref[ro + 12], ref[ro + 13], ref[ro + 14], yaw, dyaw, ddyaw)
    d00, d01, d02, d10, d11, d12, d20, d21, d22 = Rd
    # E = R_d^T R, E_ij = (column i of R_d) . (column j of R)
    E00 = d00 * r00 + d10 * r10 + d20 * r20
    E01 = d00 * r01 + d10 * r11 + d20 * r21
    E02 = d00 * r02 + d10 * r12 + d20 * r22
    E10 = d01 * r00 + d11 * r10 + d21 * r20
    E11 = d01 * r01 + d11 * r11 + d21 * r21
    E12 = d01 * r02 + d11 * r12 + d21 * r22
    E20 = d02 * r00 + d12 * r10 + d22 * r20
    E21 = d02 * r01 + d12 * r11 + d22 * r21
    E22 = d02 * r02 + d12 * r12 + d22 * r22
    eRx, eRy, eRz = 0.5 * (E21 - E12), 0.5 * (E02 - E20), 0.5 * (E10 - E01)
    a, b, c = Wd  # u = R^T R_d W_d = E^T W_d, and d = E^T dW_d
    ux, uy, uz = E00 * a + E10 * b + E20 * c, E01 * a + E11 * b + E21 * c, E02 * a + E12 * b + E22 * c
    a, b, c = dWd
    dx, dy, dz = E00 * a + E10 * b + E20 * c, E01 * a + E11 * b + E21 * c, E02 * a + E12 * b + E22 * c
    eWx, eWy, eWz = wx - ux, wy - uy, wz - uz
    # J (w x u - R^T R_d dW_d + T_hat) and w x J w
    gx, gy, gz = wy * uz - wz * uy - dx + Tx, wz * ux - wx * uz - dy + Ty, wx * uy - wy * ux - dz + Tz
    j = po + 1
    J00, J01, J02, J10, J11, J12, J20, J21, J22 = (p[j], p[j + 1], p[j + 2], p[j + 3], p[j + 4], p[j + 5],
                                                   p[j + 6], p[j + 7], p[j + 8])
    hx, hy, hz = J00 * wx + J01 * wy + J02 * wz, J10 * wx + J11 * wy + J12 * wz, J20 * wx + J21 * wy + J22 * wz
    k = po + 16
    Mx = -p[k] * eRx - p[k + 3] * eWx + (wy * hz - wz * hy) - (J00 * gx + J01 * gy + J02 * gz)
    My = -p[k + 1] * eRy - p[k + 4] * eWy + (wz * hx - wx * hz) - (J10 * gx + J11 * gy + J12 * gz)
    Mz = -p[k + 2] * eRz - p[k + 5] * eWz + (wx * hy - wy * hx) - (J20 * gx + J21 * gy + J22 * gz)
    for i in range(9):
        y[yo + i] = Rd[i]
        y[yo + 9 + i] = Rref[i]
    for i, value in enumerate((Wd[0], Wd[1], Wd[2], dWd[0], dWd[1], dWd[2], eRx, eRy, eRz, eWx, eWy, eWz,
                               ex, ey, ez, evx, evy, evz, Dx, Dy, Dz, ux, uy, uz)):
        y[yo + 18 + i] = value
    y[yo + 42] = 0.5 * (E00 + E11 + E22 - 1.0)
    y[yo + 43] = 1.0 if (singular_d or singular_ref) else 0.0
    return f, Mx, My, Mz


def _yaw3(yaw_ref):
    """(yaw, yaw rate, yaw acceleration) from a (5,), (5, 1) or (3,) derivative array, or a number."""
    if type(yaw_ref) is np.ndarray:
        values = yaw_ref.ravel().tolist()  # (5, 1), as Profile.derivatives gives it, works too
    elif isinstance(yaw_ref, (int, float)):
        return float(yaw_ref), 0.0, 0.0
    else:
        values = [float(x) for x in yaw_ref]
    if isinstance(values, float) or len(values) == 1:  # a 0-d or (1,) array: yaw only
        return (values if isinstance(values, float) else values[0]), 0.0, 0.0
    return values[0], values[1], values[2]


def _rows5(p_ref):
    """The position reference's (value, velocity, acceleration, jerk, snap) rows; missing rows are 0."""
    rows = p_ref.tolist() if type(p_ref) is np.ndarray else np.asarray(p_ref, dtype=float).tolist()
    if len(rows) < 5:
        rows = rows + [[0.0, 0.0, 0.0]] * (5 - len(rows))
    return rows


@kernel
def angle_between_deg(x, o, R):
    """The angle (deg, in [0, 180]) of A^T B, A = x[o:o+9] (row-major), B = R (row-major 9-tuple)."""
    E = [0.0] * 9
    for i in range(3):
        for j in range(3):
            E[3 * i + j] = x[o + i] * R[j] + x[o + 3 + i] * R[3 + j] + x[o + 6 + i] * R[6 + j]
    sin = 0.5 * math.sqrt((E[7] - E[5]) ** 2 + (E[2] - E[6]) ** 2 + (E[3] - E[1]) ** 2)
    return math.degrees(math.atan2(sin, 0.5 * (E[0] + E[4] + E[8] - 1.0)))  # atan2: exact near 0 and 180


def attitude_error_deg(R_WB, R_d) -> float:
    """The angle (deg) of the rotation ``R_d^T R_WB`` between two attitudes, in [0, 180]."""
    R_d = np.ascontiguousarray(R_d, dtype=float).ravel()
    return angle_between_deg(R_d, 0, tuple(np.asarray(R_WB, dtype=float).ravel().tolist()))


def _reference_row(p_ref) -> np.ndarray:
    """The (5, 3) position reference (missing rows 0) as the kernel's 15 floats, row by row."""
    return np.array(_rows5(p_ref), dtype=float).ravel()


def reference_attitude(p_ref, yaw_ref, F_hat_W=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R_ref (3, 3), W_ref_B (3,) rad/s, dW_ref_B (3,) rad/s^2)`` of a reference by flatness.

    p_ref (5, 3): position and its derivatives to snap, W.  yaw_ref (5,) or (3,):
    yaw (rad) and its derivatives.  F_hat_W (3,) m/s^2, held constant.  R_ref is the
    heading frame of ``xdd_ref + g e3 - F_hat_W``: the attitude the SE(3) controller
    commands at zero tracking error; W_ref_B and dW_ref_B are its body rates.
    """
    rows = _rows5(p_ref)
    Fx, Fy, Fz = _ZERO3 if F_hat_W is None else _floats3(F_hat_W)
    ax, ay, az = rows[2]
    (jx, jy, jz), (sx, sy, sz) = rows[3], rows[4]
    R, W, dW, _ = reference_attitude_kernel(ax - Fx, ay - Fy, az + GRAVITY - Fz, jx, jy, jz, sx, sy, sz, *_yaw3(yaw_ref))
    return np.array(R).reshape(3, 3), np.array(W), np.array(dW)


class SE3Controller:
    """Thrust f and body moment M_B of Lee et al.'s geometric tracking controller (module doc).

    m_B : body mass, kg; J_B : body inertia (3, 3) about the base origin (its CoM), kg
    m^2, B; gains : :class:`SE3Gains` (default: ``SE3Gains.for_vehicle(m_B, J_B)``,
    which for the shipped vehicle equals ``SE3Gains()``).

    A facade over :func:`se3_law`.  After each :meth:`update`: ``R_d``, ``R_ref``,
    ``W_d``, ``dW_d``, ``e_R``, ``e_W``, ``e_x``, ``e_v``, ``F_des_W``, ``w_ref_B``
    (= R^T R_d W_d, the logged angular-velocity reference), ``attitude_error_deg`` and
    ``singular`` (the heading frame of R_d or R_ref hit its fallback) describe the last step.
    """

    def __init__(self, m_B: float, J_B, gains: SE3Gains | None = None):
        self.m_B = positive_number("SE3Controller", "m_B (kg)", m_B)
        self.J_B = _inertia("SE3Controller", J_B)
        self.gains = SE3Gains.for_vehicle(self.m_B, self.J_B) if gains is None else gains
        if not isinstance(self.gains, SE3Gains):
            raise ConfigError(f"SE3Controller: gains must be SE3Gains, got {type(gains).__name__}")
        self._params = se3_params(self.m_B, self.J_B, self.gains)
        self._y = np.zeros(SE3_OUT_SIZE)
        self.reset()

    @classmethod
    def for_robot(cls, robot, gains: SE3Gains | None = None) -> SE3Controller:
        """A controller with m_B = ``robot.base_mass``, J_B = ``robot.base_inertia_B``."""
        return cls(robot.base_mass, robot.base_inertia_B, gains)

    def reset(self) -> None:
        """Forget the last step: level references, zero errors."""
        self._y[:] = 0.0
        identity = np.eye(3).ravel()
        self._y[0:9] = self._y[9:18] = identity
        self._y[38] = self.m_B * GRAVITY  # F_des_W at hover
        self._y[42] = 1.0

    def update(self, p_WB, v_W, R_WB, w_B, p_ref, yaw_ref, F_hat_W=None, T_hat_B=None):
        """Return ``(f, M_B)``: thrust along body z (float, N, >= 0) and moment (3,) N m, B.

        p_WB (3,) m and v_W (3,) m/s: position and velocity, W.  R_WB (3, 3): attitude.
        w_B (3,) rad/s: angular velocity, B.  p_ref (5, 3): reference position and its
        derivatives to snap, W (fewer rows: the rest are 0).  yaw_ref (5,) or (3,):
        yaw, rad, and its derivatives (a number: yaw only).  F_hat_W (3,) m/s^2 and
        T_hat_B (3,) rad/s^2: disturbance estimates to compensate (default 0).
        """
        R = tuple(np.asarray(R_WB, dtype=float).ravel().tolist())
        F = _ZERO3 if F_hat_W is None else _floats3(F_hat_W)
        T = _ZERO3 if T_hat_B is None else _floats3(T_hat_B)
        f, Mx, My, Mz = se3_law(self._y, 0, self._params, 0, *_floats3(p_WB), *_floats3(v_W), R, *_floats3(w_B),
                                _reference_row(p_ref), 0, *_yaw3(yaw_ref), *F, *T)
        return f, np.array((Mx, My, Mz))

    @property
    def singular(self) -> bool:
        """The heading frame of R_d or R_ref hit its fallback at the last step."""
        return bool(self._y[43])

    # -- the last step, as arrays (built on access: update allocates only M_B) ----------------
    @property
    def R_d(self) -> np.ndarray:
        """Desired attitude (3, 3) of the last step."""
        return self._y[0:9].reshape(3, 3).copy()

    @property
    def R_ref(self) -> np.ndarray:
        """Feed-forward reference attitude (3, 3): R_d at zero tracking error."""
        return self._y[9:18].reshape(3, 3).copy()

    @property
    def W_d(self) -> np.ndarray:
        """Desired angular velocity (3,) rad/s, in the R_d (= R_ref) frame."""
        return self._y[18:21].copy()

    @property
    def dW_d(self) -> np.ndarray:
        """Desired angular acceleration (3,) rad/s^2, in the R_d (= R_ref) frame."""
        return self._y[21:24].copy()

    @property
    def e_R(self) -> np.ndarray:
        """Attitude error (3,), vee(R_d^T R - R^T R_d) / 2 (= sin(angle) * axis), B."""
        return self._y[24:27].copy()

    @property
    def e_W(self) -> np.ndarray:
        """Angular-velocity error (3,) rad/s, w_B - R^T R_d W_d, B."""
        return self._y[27:30].copy()

    @property
    def e_x(self) -> np.ndarray:
        """Position error (3,) m, p_WB - p_ref_W."""
        return self._y[30:33].copy()

    @property
    def e_v(self) -> np.ndarray:
        """Velocity error (3,) m/s, v_W - v_ref_W."""
        return self._y[33:36].copy()

    @property
    def F_des_W(self) -> np.ndarray:
        """Desired thrust vector (3,) N, W."""
        return self._y[36:39].copy()

    @property
    def w_ref_B(self) -> np.ndarray:
        """R^T R_d W_d (3,) rad/s, B: the angular-velocity reference the simulator logs."""
        return self._y[39:42].copy()

    @property
    def attitude_error_deg(self) -> float:
        """Angle between R and R_d at the last step, deg (from e_R and tr(R_d^T R))."""
        sx, sy, sz = self._y[24:27].tolist()
        return math.degrees(math.atan2(math.sqrt(sx * sx + sy * sy + sz * sz), float(self._y[42])))
