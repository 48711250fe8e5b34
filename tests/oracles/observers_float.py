"""The thesis's disturbance observers (eqs 3.7-3.10), in ENU/FLU, for a stepped simulation.

Two small classes with explicit state and no globals:

:class:`ForceObserver`
    Estimates the arm's force disturbance ``F_hat_W`` (m/s^2, world frame) from the
    measured velocity ``v_W`` and the thrust actually applied.
:class:`TorqueObserver`
    Estimates the arm's torque disturbance ``T_hat_B`` (rad/s^2, body frame) from the
    measured angular velocity ``w_B`` and the body torque actually applied.

Neither imports a controller: the estimates are attributes and return values, and a
controller receives them as arguments.

Calling order in a simulation step (time t_k; both observers work the same way)::

    v_hat_W, F_hat_W = force_observer.update(v_W, f_applied, R_WB, dt)   # v_W measured at t_k
    w_hat_B, T_hat_B = torque_observer.update(w_B, tau_applied_B, dt)    # w_B measured at t_k
    ... controllers use the estimates, the allocator returns the achieved f, tau_B ...
    f_applied, tau_applied_B = achieved thrust and torque, applied over [t_k, t_k + dt]

``update`` advances the observer over the step that just ended, during which the
plant received ``f_applied`` / ``tau_applied_B`` (the previous step's ACHIEVED values,
after rotor saturation), to the instant at which the new measurement was taken, and
returns the estimates at that instant.  Right after :meth:`reset` no step has ended:
use the attributes, or call ``update`` with ``dt = 0`` (a no-op for the estimates).

Discretization (see ``docs/observers.md``): the default ``integrator="implicit"`` is
backward Euler, solved in closed form (per axis for the torque observer), unconditionally
stable whatever the gains and dt; ``integrator="explicit"`` is forward Euler, the
literal fixed-step (Simulink ode1) form the thesis ran at dt = 1e-5.

Conventions: :mod:`aerialmanip.frames` (ENU world, FLU body, SI units).  The thesis
writes z down; each class states the ENU form next to the thesis's equation number.
"""

from __future__ import annotations

import math

import numpy as np

from aerialmanip import frames
from aerialmanip.errors import ConfigError
from aerialmanip.params import inertia_matrix as _inertia
from aerialmanip.params import positive_number as _positive
from aerialmanip.observers import ForceObserverGains, TorqueObserverGains, _integrator, _state3, _step  # the parameters and helpers are the package's; only the laws are kept here


# -- parameter validation (kept local: these modules import no sibling but frames/errors/model/dynamics)


# -- gains ----------------------------------------------------------------------------


# -- force observer --------------------------------------------------------------------
class ForceObserver:
    """Adaptive observer of the arm's force on the UAV, eqs 3.7-3.8 in ENU.

    Thesis (z down)::

        dv_hat/dt = g e3 - (u/m) R e3 + F_hat + K_ve (v - v_hat)           (3.7)
        dF_hat/dt = K_F (v - v_hat)                                        (3.8)

    ENU (z up), as implemented::

        dv_hat_W/dt = -g e3 + (f/m_B) R_WB e3 + F_hat_W + K_ve (v_W - v_hat_W)
        dF_hat_W/dt = K_F (v_W - v_hat_W)

    with the plant ``dv_W/dt = -g e3 + (f/m_B) R_WB e3 + F_a_W``, ``F_a_W = R_WB
    f_arm_B / m_B`` (m/s^2, world frame; :func:`aerialmanip.dynamics.disturbance_terms`).
    m_B is the UAV body's own mass (without the arm), kg.

    Attributes ``v_hat_W`` (3,) m/s and ``F_hat_W`` (3,) m/s^2 hold the estimates; they
    are rebound, never modified in place, by :meth:`update`.
    """

    def __init__(
        self,
        m_B: float,
        gains: ForceObserverGains | None = None,
        integrator: str = "implicit",
        v_hat_W=None,
        F_hat_W=None,
    ):
        self.m_B = _positive("ForceObserver", "m_B", m_B)
        self.gains = ForceObserverGains() if gains is None else gains
        if not isinstance(self.gains, ForceObserverGains):
            raise ConfigError(f"ForceObserver: gains must be ForceObserverGains, got {type(gains).__name__}")
        self.integrator = _integrator("ForceObserver", integrator)
        self._implicit = integrator == "implicit"
        self._K_ve = self.gains.K_ve
        self._K_F = self.gains.K_F
        self._dt = None
        self.reset(v_hat_W=v_hat_W, F_hat_W=F_hat_W)

    @classmethod
    def for_robot(cls, robot, gains: ForceObserverGains | None = None, **options) -> ForceObserver:
        """An observer with m_B = ``robot.base_mass`` (a :class:`~aerialmanip.model.RobotModel`)."""
        return cls(robot.base_mass, gains, **options)

    def reset(self, v_hat_W=None, F_hat_W=None, v_W=None) -> None:
        """Set the estimates (zeros when omitted).

        v_W : the velocity measured at this instant (m/s, W); used only by the explicit
        integrator (its first step starts from it); defaults to ``v_hat_W``.
        """
        self.v_hat_W = _state3("ForceObserver", "v_hat_W", v_hat_W)
        self.F_hat_W = _state3("ForceObserver", "F_hat_W", F_hat_W)
        self._v_prev = self.v_hat_W.tolist() if v_W is None else _state3("ForceObserver", "v_W", v_W).tolist()

    def _set_dt(self, dt: float) -> None:
        dt = _step("ForceObserver", dt)
        self._dt = dt
        self._dt_K_F = tuple(dt * k for k in self._K_F)
        self._dt_K_ve = tuple(dt * k for k in self._K_ve)
        # backward Euler: e+ = (v+ - v_hat - dt (a_model + F_hat)) / (1 + dt K_ve + dt^2 K_F)
        self._inv_den = tuple(1.0 / (1.0 + dt * kv + dt * dt * kf) for kv, kf in zip(self._K_ve, self._K_F))

    def update(self, v_W, f, R_WB, dt):
        """Advance one step; return ``(v_hat_W, F_hat_W)``, (3,) m/s and (3,) m/s^2.

        v_W : (3,) m/s, world frame, measured at the end of the step.
        f : float, N, the thrust APPLIED (achieved, after saturation) during the step.
        R_WB : (3, 3), the attitude with which it was applied (start of the step).
        dt : float, s, length of the step (>= 0).
        """
        if dt != self._dt:
            self._set_dt(dt)
        vx, vy, vz = v_W.tolist() if type(v_W) is np.ndarray else map(float, v_W)
        if type(R_WB) is not np.ndarray:
            R_WB = np.asarray(R_WB, dtype=float)
        s = float(f) / self.m_B
        ax = s * R_WB.item(0, 2)
        ay = s * R_WB.item(1, 2)
        az = s * R_WB.item(2, 2) - frames.GRAVITY
        hx, hy, hz = self.v_hat_W.tolist()
        Fx, Fy, Fz = self.F_hat_W.tolist()
        dt = self._dt
        kfx, kfy, kfz = self._dt_K_F
        if self._implicit:
            nx, ny, nz = self._inv_den
            ex = (vx - hx - dt * (ax + Fx)) * nx
            ey = (vy - hy - dt * (ay + Fy)) * ny
            ez = (vz - hz - dt * (az + Fz)) * nz
            self.v_hat_W = np.array((vx - ex, vy - ey, vz - ez))
        else:
            px, py, pz = self._v_prev
            ex, ey, ez = px - hx, py - hy, pz - hz
            kvx, kvy, kvz = self._dt_K_ve
            self.v_hat_W = np.array(
                (hx + dt * (ax + Fx) + kvx * ex, hy + dt * (ay + Fy) + kvy * ey, hz + dt * (az + Fz) + kvz * ez)
            )
            self._v_prev = (vx, vy, vz)
        self.F_hat_W = np.array((Fx + kfx * ex, Fy + kfy * ey, Fz + kfz * ez))
        return self.v_hat_W, self.F_hat_W

    def rates(self, v_W, f, R_WB) -> tuple[np.ndarray, np.ndarray]:
        """The continuous-time right-hand sides ``(dv_hat_W/dt, dF_hat_W/dt)`` at the current state."""
        error = np.asarray(v_W, dtype=float) - self.v_hat_W
        dv_hat = frames.G_W + (f / self.m_B) * np.asarray(R_WB)[:, 2] + self.F_hat_W + np.array(self._K_ve) * error
        return dv_hat, np.array(self._K_F) * error


# -- torque observer -------------------------------------------------------------------
class TorqueObserver:
    """Nonlinear observer of the arm's torque on the UAV, eqs 3.9-3.10, plant-model form.

    Thesis::

        dOmega_hat/dt = -K1 (Omega_hat - Omega_d) + dOmega_d - K2 (Omega_hat - Omega)   (3.9)
        dT_hat/dt     = -L1(e) e - L2 T_hat,   e = Omega_hat - Omega                    (3.10)

    (3.9) is the observer's model ``dOmega/dt = J^-1 (tau - Omega x J Omega) + T``
    (eq 3.4) with the thesis's controller (3.6) substituted for tau.  Implemented in
    the plant-model form, with the torque tau_B actually APPLIED::

        dw_hat_B/dt = J_B^-1 (tau_B - w_B x J_B w_B) + T_hat_B - K2 (w_hat_B - w_B)
        dT_hat_B/dt = -L1(e) e - L2 T_hat_B,   e = w_hat_B - w_B,
        L1(e) = diag(l1_i / (|e_i| + eps_i))

    which equals (3.9) when tau_B is (3.6)'s command and stays right under rotor
    saturation or with any other controller.  The z-down body frame (FRD) maps to FLU
    by a constant rotation by pi about x; every term is a vector and the gains are
    diagonal, so the equations keep their form.  T is ``J_B^-1 tau_arm_B`` (rad/s^2,
    body frame) and J_B the body's own inertia (without the arm), kg m^2.

    Attributes ``w_hat_B`` (3,) rad/s and ``T_hat_B`` (3,) rad/s^2 hold the estimates;
    they are rebound, never modified in place, by :meth:`update`.
    """

    def __init__(
        self,
        J_B,
        gains: TorqueObserverGains | None = None,
        integrator: str = "implicit",
        w_hat_B=None,
        T_hat_B=None,
    ):
        self.J_B = _inertia("TorqueObserver", J_B)
        self.gains = TorqueObserverGains() if gains is None else gains
        if not isinstance(self.gains, TorqueObserverGains):
            raise ConfigError(f"TorqueObserver: gains must be TorqueObserverGains, got {type(gains).__name__}")
        self.integrator = _integrator("TorqueObserver", integrator)
        self._implicit = integrator == "implicit"
        self._J = tuple(self.J_B.ravel().tolist())
        self._J_inv = tuple(np.linalg.inv(self.J_B).ravel().tolist())
        self._dt = None
        self.reset(w_hat_B=w_hat_B, T_hat_B=T_hat_B)

    @classmethod
    def for_robot(cls, robot, gains: TorqueObserverGains | None = None, **options) -> TorqueObserver:
        """An observer with J_B = ``robot.base_inertia_B`` (a :class:`~aerialmanip.model.RobotModel`)."""
        return cls(robot.base_inertia_B, gains, **options)

    def reset(self, w_hat_B=None, T_hat_B=None, w_B=None) -> None:
        """Set the estimates (zeros when omitted).

        w_B : the angular velocity measured at this instant (rad/s, B); used only by the
        explicit integrator (its first step starts from it); defaults to ``w_hat_B``.
        """
        self.w_hat_B = _state3("TorqueObserver", "w_hat_B", w_hat_B)
        self.T_hat_B = _state3("TorqueObserver", "T_hat_B", T_hat_B)
        self._w_prev = self.w_hat_B.tolist() if w_B is None else _state3("TorqueObserver", "w_B", w_B).tolist()

    def _set_dt(self, dt: float) -> None:
        dt = _step("TorqueObserver", dt)
        self._dt = dt
        g = self.gains
        axes = []
        for K2, l1, l2, eps in zip(g.K2, g.l1, g.l2, g.eps):
            a = 1.0 + dt * K2
            b = 1.0 + dt * l2
            d = dt * dt * l1 / b
            # per axis: (dt/b, a eps + d, 4 a eps, 1/(2a), eps, dt l1, 1/b, dt K2, dt l2)
            axes.append((dt / b, a * eps + d, 4.0 * a * eps, 0.5 / a, eps, dt * l1, 1.0 / b, dt * K2, dt * l2))
        self._axes = tuple(axes)

    def _model_acceleration(self, wx, wy, wz, tx, ty, tz):
        """J^-1 (tau - w x J w), as three floats."""
        J00, J01, J02, J10, J11, J12, J20, J21, J22 = self._J
        hx = J00 * wx + J01 * wy + J02 * wz
        hy = J10 * wx + J11 * wy + J12 * wz
        hz = J20 * wx + J21 * wy + J22 * wz
        rx = tx - (wy * hz - wz * hy)
        ry = ty - (wz * hx - wx * hz)
        rz = tz - (wx * hy - wy * hx)
        I00, I01, I02, I10, I11, I12, I20, I21, I22 = self._J_inv
        return (I00 * rx + I01 * ry + I02 * rz, I10 * rx + I11 * ry + I12 * rz, I20 * rx + I21 * ry + I22 * rz)

    def update(self, w_B, tau_B, dt):
        """Advance one step; return ``(w_hat_B, T_hat_B)``, (3,) rad/s and (3,) rad/s^2.

        w_B : (3,) rad/s, body frame, measured at the end of the step.
        tau_B : (3,) N m, the body torque APPLIED (achieved, after saturation) during the
            step, about the base origin, in B.
        dt : float, s, length of the step (>= 0).
        """
        if dt != self._dt:
            self._set_dt(dt)
        dt = self._dt
        tx, ty, tz = tau_B.tolist() if type(tau_B) is np.ndarray else map(float, tau_B)
        wx, wy, wz = w_B.tolist() if type(w_B) is np.ndarray else map(float, w_B)
        if self._implicit:
            ax, ay, az = self._model_acceleration(wx, wy, wz, tx, ty, tz)
            hx, hy, hz = self.w_hat_B.tolist()
            Tx, Ty, Tz = self.T_hat_B.tolist()
            X, Y, Z = self._axes
            ex, Tx = _implicit_axis(hx + dt * ax - wx, Tx, X)
            ey, Ty = _implicit_axis(hy + dt * ay - wy, Ty, Y)
            ez, Tz = _implicit_axis(hz + dt * az - wz, Tz, Z)
            self.w_hat_B = np.array((wx + ex, wy + ey, wz + ez))
            self.T_hat_B = np.array((Tx, Ty, Tz))
        else:
            px, py, pz = self._w_prev  # the measurement at the start of the step
            ax, ay, az = self._model_acceleration(px, py, pz, tx, ty, tz)
            hx, hy, hz = self.w_hat_B.tolist()
            Tx, Ty, Tz = self.T_hat_B.tolist()
            X, Y, Z = self._axes
            hx, Tx = _explicit_axis(hx, Tx, hx - px, ax, dt, X)
            hy, Ty = _explicit_axis(hy, Ty, hy - py, ay, dt, Y)
            hz, Tz = _explicit_axis(hz, Tz, hz - pz, az, dt, Z)
            self.w_hat_B = np.array((hx, hy, hz))
            self.T_hat_B = np.array((Tx, Ty, Tz))
            self._w_prev = (wx, wy, wz)
        return self.w_hat_B, self.T_hat_B

    def rates(self, w_B, tau_B) -> tuple[np.ndarray, np.ndarray]:
        """The continuous-time right-hand sides ``(dw_hat_B/dt, dT_hat_B/dt)`` at the current state."""
        w = np.asarray(w_B, dtype=float)
        g = self.gains
        error = self.w_hat_B - w
        model = np.array(self._model_acceleration(*w.tolist(), *np.asarray(tau_B, dtype=float).tolist()))
        dw_hat = model + self.T_hat_B - np.array(g.K2) * error
        dT_hat = -np.array(g.l1) * error / (np.abs(error) + np.array(g.eps)) - np.array(g.l2) * self.T_hat_B
        return dw_hat, dT_hat


def _implicit_axis(p: float, T_hat: float, axis: tuple) -> tuple[float, float]:
    """One axis of the backward-Euler torque-observer step, solved exactly.

    Unknowns e+ = w_hat+ - w+ and T+: ``a e + d e/(|e| + eps) = c`` with
    ``a = 1 + dt K2``, ``b = 1 + dt l2``, ``d = dt^2 l1 / b``, ``c = p + (dt/b) T_hat``,
    ``p = w_hat + dt J^-1(tau - w x J w) - w+``.  The left side is odd and increasing,
    so e has the sign of c and x = |e| is the positive root of
    ``a x^2 + (a eps + d - |c|) x - |c| eps = 0`` (computed without cancellation).
    Then ``T+ = (T_hat - dt l1 e/(|e| + eps)) / b``.
    """
    dt_b, a_eps_d, four_a_eps, half_inv_a, eps, dt_l1, inv_b, _, _ = axis
    c = p + dt_b * T_hat
    magnitude = c if c >= 0.0 else -c
    B = a_eps_d - magnitude
    D = math.sqrt(B * B + four_a_eps * magnitude)
    x = 2.0 * magnitude * eps / (B + D) if B > 0.0 else (D - B) * half_inv_a
    phi = x / (x + eps)
    if c < 0.0:
        x, phi = -x, -phi
    return x, (T_hat - dt_l1 * phi) * inv_b


def _explicit_axis(w_hat: float, T_hat: float, e: float, a_model: float, dt: float, axis: tuple):
    """One axis of the forward-Euler step (the thesis's fixed-step form)."""
    eps, dt_l1, dt_K2, dt_l2 = axis[4], axis[5], axis[7], axis[8]
    magnitude = e if e >= 0.0 else -e
    w_next = w_hat + dt * (a_model + T_hat) - dt_K2 * e
    T_next = T_hat - dt_l1 * e / (magnitude + eps) - dt_l2 * T_hat
    return w_next, T_next
