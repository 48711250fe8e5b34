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

import numpy as np

from aerialmanip.errors import ConfigError
from aerialmanip.params import ZERO3 as _ZERO3
from aerialmanip.params import floats3 as _floats3
from aerialmanip.params import inertia_matrix as _inertia
from aerialmanip.params import positive_number
from aerialmanip.control.se3 import GRAVITY, HEADING_EPS, SE3Gains, THRUST_EPS, _rows5, _yaw3  # the parameters and helpers are the package's; only the laws are kept here


# -- geometry on Python floats (numpy's per-call cost dominates on 3-vectors) --------------
def _frame(zx, zy, zz, hx, hy, hz):
    """Axes x, y completing the unit z-axis with heading h, and ``|z x h|``.

    ``y = z x h / |z x h|``, ``x = y x z``; None when ``|z x h| < HEADING_EPS``.
    """
    yx, yy, yz = zy * hz - zz * hy, zz * hx - zx * hz, zx * hy - zy * hx
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    if n < HEADING_EPS:
        return None
    yx, yy, yz = yx / n, yy / n, yz / n
    return (yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx, yx, yy, yz, n)


def _heading_frame(zx, zy, zz, cos_yaw, sin_yaw):
    """Like :func:`_frame` with ``h = b1_c``, and a fallback when z is (nearly) along b1_c.

    The fallback heading is -e3 for z along +b1_c (+e3 for z along -b1_c): the limit
    of the regular construction as the vehicle pitches from level towards the
    heading, i.e. nose down with b2 = the heading's left.  Returns (axes, singular).
    """
    axes = _frame(zx, zy, zz, cos_yaw, sin_yaw, 0.0)
    if axes is not None:
        return axes, False
    down = -1.0 if zx * cos_yaw + zy * sin_yaw > 0.0 else 1.0
    return _frame(zx, zy, zz, 0.0, 0.0, down), True


def _flat_rates(axes, z, c, jerk, snap, cos_yaw, sin_yaw, dyaw, ddyaw):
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
    zx, zy, zz = z
    jx, jy, jz = jerk
    sx, sy, sz = snap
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
    return (wx, wy, wz), (ax, ay, az)


def _reference_attitude(t, jerk, snap, yaw3):
    """(R_ref rows, W_d, dW_d, singular) of the thrust acceleration t (3-tuple) and yaw."""
    tx, ty, tz = t
    c = math.sqrt(tx * tx + ty * ty + tz * tz)
    yaw, dyaw, ddyaw = yaw3
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    if c < THRUST_EPS:  # free fall: no thrust direction, no attitude to follow
        z = (0.0, 0.0, 1.0)
    else:
        z = (tx / c, ty / c, tz / c)
    axes, singular = _heading_frame(z[0], z[1], z[2], cos_yaw, sin_yaw)
    if singular or c < THRUST_EPS:
        rates = (_ZERO3, _ZERO3)  # the heading frame is not differentiable here
    else:
        rates = _flat_rates(axes, z, c, jerk, snap, cos_yaw, sin_yaw, dyaw, ddyaw)
    return _rows(axes, z), rates[0], rates[1], singular or c < THRUST_EPS


def _rows(axes, z):
    """The rotation [x y z] as a row-major 9-tuple."""
    xx, xy, xz, yx, yy, yz, _ = axes
    return (xx, yx, z[0], xy, yy, z[1], xz, yz, z[2])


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
    t = (ax - Fx, ay - Fy, az + GRAVITY - Fz)
    R, W, dW, _ = _reference_attitude(t, rows[3], rows[4], _yaw3(yaw_ref))
    return np.array(R).reshape(3, 3), np.array(W), np.array(dW)


class SE3Controller:
    """Thrust f and body moment M_B of Lee et al.'s geometric tracking controller (module doc).

    m_B : body mass, kg; J_B : body inertia (3, 3) about the base origin (its CoM), kg
    m^2, B; gains : :class:`SE3Gains` (default: ``SE3Gains.for_vehicle(m_B, J_B)``,
    which for the shipped vehicle equals ``SE3Gains()``).

    After each :meth:`update`: ``R_d``, ``R_ref``, ``W_d``, ``dW_d``, ``e_R``, ``e_W``,
    ``e_x``, ``e_v``, ``F_des_W``, ``w_ref_B`` (= R^T R_d W_d, the logged angular-velocity
    reference), ``attitude_error_deg`` and ``singular`` (the heading frame of R_d or
    R_ref hit its fallback) describe the last step.
    """

    def __init__(self, m_B: float, J_B, gains: SE3Gains | None = None):
        self.m_B = positive_number("SE3Controller", "m_B (kg)", m_B)
        self.J_B = _inertia("SE3Controller", J_B)
        self.gains = SE3Gains.for_vehicle(self.m_B, self.J_B) if gains is None else gains
        if not isinstance(self.gains, SE3Gains):
            raise ConfigError(f"SE3Controller: gains must be SE3Gains, got {type(gains).__name__}")
        self._J = tuple(self.J_B.ravel().tolist())
        g = self.gains  # frozen: safe to unpack once
        self._kx, self._kv, self._kR, self._kW = g.k_x, g.k_v, g.k_R, g.k_W
        self.reset()

    @classmethod
    def for_robot(cls, robot, gains: SE3Gains | None = None) -> SE3Controller:
        """A controller with m_B = ``robot.base_mass``, J_B = ``robot.base_inertia_B``."""
        return cls(robot.base_mass, robot.base_inertia_B, gains)

    def reset(self) -> None:
        """Forget the last step: level references, zero errors."""
        identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        self._Rd = self._Rref = identity
        self._Wd = self._dWd = self._eR = self._eW = self._ex = self._ev = self._wref = _ZERO3
        self._Fdes = (0.0, 0.0, self.m_B * GRAVITY)
        self._cos_angle = 1.0
        self.singular = False

    def update(self, p_WB, v_W, R_WB, w_B, p_ref, yaw_ref, F_hat_W=None, T_hat_B=None):
        """Return ``(f, M_B)``: thrust along body z (float, N, >= 0) and moment (3,) N m, B.

        p_WB (3,) m and v_W (3,) m/s: position and velocity, W.  R_WB (3, 3): attitude.
        w_B (3,) rad/s: angular velocity, B.  p_ref (5, 3): reference position and its
        derivatives to snap, W (fewer rows: the rest are 0).  yaw_ref (5,) or (3,):
        yaw, rad, and its derivatives (a number: yaw only).  F_hat_W (3,) m/s^2 and
        T_hat_B (3,) rad/s^2: disturbance estimates to compensate (default 0).
        """
        px, py, pz = _floats3(p_WB)
        vx, vy, vz = _floats3(v_W)
        wx, wy, wz = _floats3(w_B)
        R = R_WB.tolist() if type(R_WB) is np.ndarray else np.asarray(R_WB, dtype=float).tolist()
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        P, V, A, jerk, snap = _rows5(p_ref)
        yaw3 = _yaw3(yaw_ref)
        Fx, Fy, Fz = _ZERO3 if F_hat_W is None else _floats3(F_hat_W)
        # feed-forward thrust acceleration (m/s^2): what R_ref, W_d and dW_d are built from
        t = (A[0] - Fx, A[1] - Fy, A[2] + GRAVITY - Fz)
        ex, ey, ez = px - P[0], py - P[1], pz - P[2]
        evx, evy, evz = vx - V[0], vy - V[1], vz - V[2]
        (kxx, kxy, kxz), (kvx, kvy, kvz) = self._kx, self._kv
        m = self.m_B
        Dx = m * t[0] - kxx * ex - kvx * evx
        Dy = m * t[1] - kxy * ey - kvy * evy
        Dz = m * t[2] - kxz * ez - kvz * evz
        f = Dx * r02 + Dy * r12 + Dz * r22
        f = f if f > 0.0 else 0.0  # rotors cannot pull
        Rd, singular_d = self._desired_attitude(Dx, Dy, Dz, (r02, r12, r22), yaw3)
        Rref, Wd, dWd, singular_ref = _reference_attitude(t, jerk, snap, yaw3)
        M = self._moment(Rd, (r00, r01, r02, r10, r11, r12, r20, r21, r22), (wx, wy, wz), Wd, dWd, T_hat_B)
        self._Rd, self._Rref, self._Wd, self._dWd = Rd, Rref, Wd, dWd
        self._ex, self._ev, self._Fdes = (ex, ey, ez), (evx, evy, evz), (Dx, Dy, Dz)
        self.singular = singular_d or singular_ref
        return f, M

    def _desired_attitude(self, Dx, Dy, Dz, b3, yaw3):
        """R_d (row-major 9-tuple) from F_des and the yaw; singular flag."""
        n = math.sqrt(Dx * Dx + Dy * Dy + Dz * Dz)
        z = (Dx / n, Dy / n, Dz / n) if n > THRUST_EPS else b3  # no force asked: keep the thrust axis
        yaw = yaw3[0]
        axes, singular = _heading_frame(z[0], z[1], z[2], math.cos(yaw), math.sin(yaw))
        return _rows(axes, z), singular

    def _moment(self, Rd, R, w, Wd, dWd, T_hat_B):
        """M_B from the attitude errors (Lee et al.'s eq. 16 with the -J T_hat_B compensation)."""
        d00, d01, d02, d10, d11, d12, d20, d21, d22 = Rd
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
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
        wx, wy, wz = w
        eWx, eWy, eWz = wx - ux, wy - uy, wz - uz
        Tx, Ty, Tz = _ZERO3 if T_hat_B is None else _floats3(T_hat_B)
        # J (w x u - R^T R_d dW_d + T_hat) and w x J w
        gx, gy, gz = wy * uz - wz * uy - dx + Tx, wz * ux - wx * uz - dy + Ty, wx * uy - wy * ux - dz + Tz
        J00, J01, J02, J10, J11, J12, J20, J21, J22 = self._J
        hx, hy, hz = J00 * wx + J01 * wy + J02 * wz, J10 * wx + J11 * wy + J12 * wz, J20 * wx + J21 * wy + J22 * wz
        (kRx, kRy, kRz), (kWx, kWy, kWz) = self._kR, self._kW
        self._eR, self._eW, self._wref = (eRx, eRy, eRz), (eWx, eWy, eWz), (ux, uy, uz)
        self._cos_angle = 0.5 * (E00 + E11 + E22 - 1.0)
        return np.array(
            (
                -kRx * eRx - kWx * eWx + (wy * hz - wz * hy) - (J00 * gx + J01 * gy + J02 * gz),
                -kRy * eRy - kWy * eWy + (wz * hx - wx * hz) - (J10 * gx + J11 * gy + J12 * gz),
                -kRz * eRz - kWz * eWz + (wx * hy - wy * hx) - (J20 * gx + J21 * gy + J22 * gz),
            )
        )

    # -- the last step, as arrays (built on access: update allocates only M_B) ----------------
    @property
    def R_d(self) -> np.ndarray:
        """Desired attitude (3, 3) of the last step."""
        return np.array(self._Rd).reshape(3, 3)

    @property
    def R_ref(self) -> np.ndarray:
        """Feed-forward reference attitude (3, 3): R_d at zero tracking error."""
        return np.array(self._Rref).reshape(3, 3)

    @property
    def W_d(self) -> np.ndarray:
        """Desired angular velocity (3,) rad/s, in the R_d (= R_ref) frame."""
        return np.array(self._Wd)

    @property
    def dW_d(self) -> np.ndarray:
        """Desired angular acceleration (3,) rad/s^2, in the R_d (= R_ref) frame."""
        return np.array(self._dWd)

    @property
    def e_R(self) -> np.ndarray:
        """Attitude error (3,), vee(R_d^T R - R^T R_d) / 2 (= sin(angle) * axis), B."""
        return np.array(self._eR)

    @property
    def e_W(self) -> np.ndarray:
        """Angular-velocity error (3,) rad/s, w_B - R^T R_d W_d, B."""
        return np.array(self._eW)

    @property
    def e_x(self) -> np.ndarray:
        """Position error (3,) m, p_WB - p_ref_W."""
        return np.array(self._ex)

    @property
    def e_v(self) -> np.ndarray:
        """Velocity error (3,) m/s, v_W - v_ref_W."""
        return np.array(self._ev)

    @property
    def F_des_W(self) -> np.ndarray:
        """Desired thrust vector (3,) N, W."""
        return np.array(self._Fdes)

    @property
    def w_ref_B(self) -> np.ndarray:
        """R^T R_d W_d (3,) rad/s, B: the angular-velocity reference the simulator logs."""
        return np.array(self._wref)

    @property
    def attitude_error_deg(self) -> float:
        """Angle between R and R_d at the last step, deg (from e_R and tr(R_d^T R))."""
        sx, sy, sz = self._eR
        return math.degrees(math.atan2(math.sqrt(sx * sx + sy * sy + sz * sz), self._cos_angle))
