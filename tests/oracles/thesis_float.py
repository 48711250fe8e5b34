"""The thesis's UAV controllers: thrust from position (eq 3.5) and body torque from
angular velocity (eq 3.6), in ENU/FLU.

Both are small classes with their gains fixed at construction and no other state;
disturbance estimates (``F_hat_W``, ``T_hat_B``, ``w_hat_B``) come in as arguments,
from :mod:`aerialmanip.observers` or anywhere else.  ``update`` returns plain floats
and arrays (no objects per call): it runs once per control step.

Gains: :class:`PositionGains` and :class:`AngularVelocityGains`, frozen dataclasses
with Table 4.1's set (``table_4_1()``) and aerialmanip's defaults (``default()``, the
field defaults); the reasons for each default are in ``docs/observers.md``.
"""

from __future__ import annotations

import math

import numpy as np

from aerialmanip import frames
from aerialmanip.errors import ConfigError
from aerialmanip.params import ZERO3 as _ZERO3
from aerialmanip.params import positive_number
from aerialmanip.params import floats3 as _floats3
from aerialmanip.params import show as _show
from aerialmanip.control.thesis import AngularVelocityGains, PositionGains, THRUST_MODES, _axes_mask  # the parameters and helpers are the package's; only the laws are kept here


class ThrustController:
    """Thrust magnitude from position errors, eq 3.5 in ENU.

    Thesis (z down): ``f = m || g e3 + K_v e_v + K_p e_p - xdd_d + F_hat ||``  (3.5),
    from ``f R e3 = m (g e3 + K_v e_v + K_p e_p - xdd_d + F_hat)``  (3.14).

    ENU (z up), as implemented::

        a_cmd_W = g e3 - S (K_v e_v + K_p e_p - xdd_ref_W) - F_hat_W
        e_p = p_WB - p_ref_W,  e_v = v_W - v_ref_W
        F_des_W = m_B a_cmd_W                       (the desired thrust vector, N)
        f = ||F_des_W||                             (thrust_mode "norm", eq 3.5)
        f = max(0, F_des_W . R_WB e3)               (thrust_mode "projection")

    S = diag(axes) selects the controlled axes: the thesis (§4.1) controls z only, so
    by default x and y errors (and references) are ignored; ``F_hat_W`` is compensated
    on all axes as eq 3.5 writes it.  The thesis takes the norm because it commands
    the angular velocity separately, not the thrust direction.  Rotors cannot pull:
    in "norm" mode, when ``F_des_W`` points below the rotor plane
    (``F_des_W . R_WB e3 <= 0``, e.g. a commanded descent faster than free fall) the
    thrust is 0 instead of ``||F_des_W||`` pushing the wrong way.  f is never negative,
    and is not limited here (the rotor allocation saturates it).

    m_B : the UAV body's mass, kg (the thesis's m; F_hat_W is per unit m_B).
    """

    def __init__(
        self, m_B: float, gains: PositionGains | None = None, axes=(False, False, True), thrust_mode: str = "norm"
    ):
        self.m_B = positive_number("ThrustController", "m_B (kg)", m_B)
        self.gains = PositionGains() if gains is None else gains
        if not isinstance(self.gains, PositionGains):
            raise ConfigError(f"ThrustController: gains must be PositionGains, got {type(gains).__name__}")
        self.axes = _axes_mask(axes)
        if thrust_mode not in THRUST_MODES:
            raise ConfigError(f"ThrustController: thrust_mode must be one of {THRUST_MODES}, got {thrust_mode!r}")
        self.thrust_mode = thrust_mode
        self._norm = thrust_mode == "norm"
        self._Kp = tuple(k if on else 0.0 for k, on in zip(self.gains.Kp, self.axes))
        self._Kv = tuple(k if on else 0.0 for k, on in zip(self.gains.Kv, self.axes))
        self._S = tuple(1.0 if on else 0.0 for on in self.axes)

    @classmethod
    def for_robot(cls, robot, gains: PositionGains | None = None, **options) -> ThrustController:
        """A controller with m_B = ``robot.base_mass``."""
        return cls(robot.base_mass, gains, **options)

    def update(self, p_WB, v_W, R_WB, p_ref_W, v_ref_W=None, a_ref_W=None, F_hat_W=None):
        """Return ``(f, F_des_W)``: thrust f (float, N, >= 0) and the desired force (3,) N, W.

        p_WB (3,) m, v_W (3,) m/s: measured position and world-frame velocity.
        R_WB (3, 3): attitude (for the rotor-plane check / projection).
        p_ref_W (3,) m, v_ref_W (3,) m/s, a_ref_W (3,) m/s^2: reference (v, a default 0).
        F_hat_W (3,) m/s^2: disturbance estimate per unit m_B (default 0).
        """
        px, py, pz = _floats3(p_WB)
        vx, vy, vz = _floats3(v_W)
        rx, ry, rz = _floats3(p_ref_W)
        ux, uy, uz = _ZERO3 if v_ref_W is None else _floats3(v_ref_W)
        ax, ay, az = _ZERO3 if a_ref_W is None else _floats3(a_ref_W)
        Fx, Fy, Fz = _ZERO3 if F_hat_W is None else _floats3(F_hat_W)
        kpx, kpy, kpz = self._Kp
        kvx, kvy, kvz = self._Kv
        sx, sy, sz = self._S
        cx = -kvx * (vx - ux) - kpx * (px - rx) + sx * ax - Fx
        cy = -kvy * (vy - uy) - kpy * (py - ry) + sy * ay - Fy
        cz = frames.GRAVITY - kvz * (vz - uz) - kpz * (pz - rz) + sz * az - Fz
        m = self.m_B
        F_des_W = np.array((m * cx, m * cy, m * cz))
        if type(R_WB) is not np.ndarray:
            R_WB = np.asarray(R_WB, dtype=float)
        along = cx * R_WB.item(0, 2) + cy * R_WB.item(1, 2) + cz * R_WB.item(2, 2)
        if along <= 0.0:
            return 0.0, F_des_W
        if self._norm:
            return m * math.sqrt(cx * cx + cy * cy + cz * cz), F_des_W
        return m * along, F_des_W


class AngularVelocityController:
    """Body torque from angular-velocity errors, eq 3.6.

    Thesis: ``tau = J (-K1 (Omega_hat - Omega_d) + dOmega_d + J^-1 (Omega x J Omega) - T_hat)``
    (3.6).  Implemented in FLU (the equation keeps its form under the FRD -> FLU
    rotation; all terms are body-frame vectors)::

        tau_B = J_B (-K1 (w_fb_B - w_ref_B) + dw_ref_B - T_hat_B) + w_B x J_B w_B

    The thesis feeds back the observer's estimate, ``w_fb_B = w_hat_B``; without it
    (``w_hat_B=None``) the measured ``w_B`` is used.  The gyroscopic term always uses
    the measured w_B.  J_B is the body's own inertia (without the arm), kg m^2, about
    the base origin.  With T_hat_B = T the loop is ``d(w - w_ref)/dt = -K1 (w - w_ref)``.
    """

    def __init__(self, J_B, gains: AngularVelocityGains | None = None):
        J = np.array(J_B, dtype=float)
        if J.shape != (3, 3) or not np.all(np.isfinite(J)) or not np.allclose(J, J.T, rtol=1e-9, atol=1e-12):
            raise ConfigError(
                f"AngularVelocityController: J_B must be a finite symmetric 3x3 inertia, kg m^2, got {_show(J_B)}"
            )
        if not np.all(np.linalg.eigvalsh(J) > 0.0):
            raise ConfigError(f"AngularVelocityController: J_B must be positive definite, got {_show(J_B)}")
        self.J_B = J
        self.gains = AngularVelocityGains() if gains is None else gains
        if not isinstance(self.gains, AngularVelocityGains):
            kind = type(gains).__name__
            raise ConfigError(f"AngularVelocityController: gains must be AngularVelocityGains, got {kind}")
        self._J = tuple(J.ravel().tolist())
        self._K1 = self.gains.K1

    @classmethod
    def for_robot(cls, robot, gains: AngularVelocityGains | None = None) -> AngularVelocityController:
        """A controller with J_B = ``robot.base_inertia_B``."""
        return cls(robot.base_inertia_B, gains)

    def update(self, w_B, w_ref_B, dw_ref_B=None, T_hat_B=None, w_hat_B=None):
        """Return the commanded body torque tau_B, (3,) N m, about the base origin, in B.

        w_B (3,) rad/s: measured angular velocity, B.  w_ref_B (3,) rad/s and dw_ref_B
        (3,) rad/s^2 (default 0): reference.  T_hat_B (3,) rad/s^2: torque-disturbance
        estimate (default 0).  w_hat_B (3,) rad/s: observer estimate fed back instead of
        w_B (the thesis's choice), default None (feed back w_B).
        """
        wx, wy, wz = _floats3(w_B)
        rx, ry, rz = _floats3(w_ref_B)
        dx, dy, dz = _ZERO3 if dw_ref_B is None else _floats3(dw_ref_B)
        Tx, Ty, Tz = _ZERO3 if T_hat_B is None else _floats3(T_hat_B)
        fx, fy, fz = (wx, wy, wz) if w_hat_B is None else _floats3(w_hat_B)
        k1x, k1y, k1z = self._K1
        ux = -k1x * (fx - rx) + dx - Tx
        uy = -k1y * (fy - ry) + dy - Ty
        uz = -k1z * (fz - rz) + dz - Tz
        J00, J01, J02, J10, J11, J12, J20, J21, J22 = self._J
        hx = J00 * wx + J01 * wy + J02 * wz
        hy = J10 * wx + J11 * wy + J12 * wz
        hz = J20 * wx + J21 * wy + J22 * wz
        return np.array(
            (
                J00 * ux + J01 * uy + J02 * uz + (wy * hz - wz * hy),
                J10 * ux + J11 * uy + J12 * uz + (wz * hx - wx * hz),
                J20 * ux + J21 * uy + J22 * uz + (wx * hy - wy * hx),
            )
        )


