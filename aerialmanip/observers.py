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

Each observer's equations exist once, as a compiled kernel (:func:`force_observer_step`,
:func:`torque_observer_step`): a pure function of numbers over a state block and a
parameter block, addressed by offsets, that the fused control stacks inline.  The
classes are thin facades over the same kernels for API users.

Conventions: :mod:`aerialmanip.frames` (ENU world, FLU body, SI units).  The thesis
writes z down; each class states the ENU form next to the thesis's equation number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import frames
from .errors import ConfigError
from .jit import kernel
from .params import inertia_matrix as _inertia
from .params import non_negative_number
from .params import positive_number as _positive
from .params import state3 as _state3
from .params import vector3 as _vector3

INTEGRATORS = ("implicit", "explicit")
"""``update``'s time stepping: backward Euler (default) or forward Euler (thesis literal)."""

GRAVITY = frames.GRAVITY

# -- the kernels' blocks: slots relative to the block's offset ---------------------------
FORCE_STATE_SIZE = 9
"""Force-observer state block: v_hat_W (3) m/s, F_hat_W (3) m/s^2, v_prev_W (3) m/s (the
last measurement, for the explicit step)."""
FORCE_PARAM_SIZE = 8
"""Force-observer parameter block: m_B kg, K_ve (3) 1/s, K_F (3) 1/s^2, implicit (1.0/0.0)."""
TORQUE_STATE_SIZE = 9
"""Torque-observer state block: w_hat_B (3) rad/s, T_hat_B (3) rad/s^2, w_prev_B (3) rad/s."""
TORQUE_PARAM_SIZE = 31
"""Torque-observer parameter block: J_B (9, row-major) kg m^2, J_B^-1 (9), K2 (3) 1/s,
l1 (3) rad/s^3, l2 (3) 1/s, eps (3) rad/s, implicit (1.0/0.0)."""


# -- checks particular to the observers (the general ones: aerialmanip.params) ----------
def _integrator(owner: str, integrator: str) -> str:
    if integrator not in INTEGRATORS:
        raise ConfigError(f"{owner}: integrator must be one of {INTEGRATORS}, got {integrator!r}")
    return integrator


def _step(owner: str, dt) -> float:
    return non_negative_number(f"{owner}.update", "dt", dt)


# -- gains ----------------------------------------------------------------------------
@dataclass(frozen=True)
class ForceObserverGains:
    """Gains of the force observer, eqs 3.7-3.8 (diagonal matrices as 3-vectors, world axes).

    Each axis's estimation error obeys ``s^2 + K_ve s + K_F = 0``: natural frequency
    ``sqrt(K_F)``, damping ``K_ve / (2 sqrt(K_F))``.  Defaults: 5 rad/s, critically
    damped (1 % settling ~1.3 s); Table 4.1's set is :meth:`table_4_1` (1.41 rad/s,
    damping 0.71, ~4 s).  Scalars broadcast; values are stored as 3-tuples.
    """

    K_ve: float | tuple = 10.0
    """Velocity-error injection gain K_ve (eq 3.7), 1/s; > 0."""
    K_F: float | tuple = 25.0
    """Disturbance adaptation gain K_F (eq 3.8), 1/s^2; > 0."""

    def __post_init__(self):
        object.__setattr__(self, "K_ve", _vector3("ForceObserverGains", "K_ve", self.K_ve))
        object.__setattr__(self, "K_F", _vector3("ForceObserverGains", "K_F", self.K_F))

    @classmethod
    def table_4_1(cls) -> ForceObserverGains:
        """The thesis's values (Table 4.1): K_ve = 2 1/s, K_F = 2 1/s^2."""
        return cls(K_ve=2.0, K_F=2.0)

    @classmethod
    def default(cls) -> ForceObserverGains:
        """aerialmanip's defaults: K_ve = 10 1/s, K_F = 25 1/s^2 (see docs/observers.md)."""
        return cls()


@dataclass(frozen=True)
class TorqueObserverGains:
    """Gains of the torque observer, eqs 3.9-3.10 (diagonal matrices as 3-vectors, body axes).

    ``L1(e) = diag(l1 / (|e_i| + eps))``, ``L2 = diag(l2)``.  Properties that follow
    (derived in docs/observers.md):

    * ceiling: the steady estimate cannot exceed ``l1 / l2`` in magnitude, per axis;
    * for ``|e| << eps`` the loop is linear: ``s^2 + (K2 + l2) s + K2 l2 + l1/eps = 0``;
    * below the ceiling the steady estimate is ``T / (1 + K2 l2 eps / l1)``;
    * for ``|e| >> eps`` the estimate slews at most at ``l1`` rad/s^3.

    Defaults: K2 = 75 1/s, l1 = 500 rad/s^3, l2 = 0.25 1/s, eps = 0.2 rad/s: ceiling
    2000 rad/s^2, linear loop 50 rad/s with damping 0.75, bias 0.75 %.  Table 4.1's set
    (:meth:`table_4_1`) has a ceiling of 0.25 rad/s^2, below this arm's torques.
    """

    K2: float | tuple = 75.0
    """Angular-velocity error injection gain K2 (eq 3.9), 1/s; > 0."""
    l1: float | tuple = 500.0
    """Numerator of L1(e) (eq 3.10), rad/s^3: the largest slew rate of T_hat; > 0."""
    l2: float | tuple = 0.25
    """Leakage gain L2 (eq 3.10), 1/s; > 0.  The ceiling is l1 / l2."""
    eps: float | tuple = 0.2
    """Boundary layer epsilon of L1(e) (eq 3.10), rad/s; > 0."""

    def __post_init__(self):
        for name in ("K2", "l1", "l2", "eps"):
            object.__setattr__(self, name, _vector3("TorqueObserverGains", name, getattr(self, name)))

    @classmethod
    def table_4_1(cls) -> TorqueObserverGains:
        """The thesis's values (Table 4.1): K2 = 1000, l1 = 500, l2 = 2000, eps = 1e-6."""
        return cls(K2=1000.0, l1=500.0, l2=2000.0, eps=1e-6)

    @classmethod
    def default(cls) -> TorqueObserverGains:
        """aerialmanip's defaults (see the class docstring and docs/observers.md)."""
        return cls()

    @property
    def ceiling(self) -> np.ndarray:
        """l1 / l2 per axis, rad/s^2: the largest steady |T_hat|."""
        return np.array(self.l1) / np.array(self.l2)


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
        self._K_ve = self.gains.K_ve
        self._K_F = self.gains.K_F
        self._params = force_observer_params(self.m_B, self.gains, integrator)
        self._state = np.zeros(FORCE_STATE_SIZE)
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

    def update(self, v_W, f, R_WB, dt):
        """Advance one step; return ``(v_hat_W, F_hat_W)``, (3,) m/s and (3,) m/s^2.

        v_W : (3,) m/s, world frame, measured at the end of the step.
        f : float, N, the thrust APPLIED (achieved, after saturation) during the step.
        R_WB : (3, 3), the attitude with which it was applied (start of the step).
        dt : float, s, length of the step (>= 0).
        """
        dt = _step("ForceObserver", dt)
        vx, vy, vz = v_W.tolist() if type(v_W) is np.ndarray else map(float, v_W)
        R_WB = np.asarray(R_WB, dtype=float)
        state = self._state
        state[0:3], state[3:6], state[6:9] = self.v_hat_W, self.F_hat_W, self._v_prev
        force_observer_step(state, 0, self._params, 0, vx, vy, vz, float(f), R_WB.item(0, 2), R_WB.item(1, 2), R_WB.item(2, 2), dt)
        self.v_hat_W, self.F_hat_W, self._v_prev = state[0:3].copy(), state[3:6].copy(), state[6:9].tolist()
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
        self._params = torque_observer_params(self.J_B, self.gains, integrator)
        self._state = np.zeros(TORQUE_STATE_SIZE)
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

    def _model_acceleration(self, wx, wy, wz, tx, ty, tz):
        """J^-1 (tau - w x J w), as three floats."""
        return _model_acceleration(self._params, 0, wx, wy, wz, tx, ty, tz)

    def update(self, w_B, tau_B, dt):
        """Advance one step; return ``(w_hat_B, T_hat_B)``, (3,) rad/s and (3,) rad/s^2.

        w_B : (3,) rad/s, body frame, measured at the end of the step.
        tau_B : (3,) N m, the body torque APPLIED (achieved, after saturation) during the
            step, about the base origin, in B.
        dt : float, s, length of the step (>= 0).
        """
        dt = _step("TorqueObserver", dt)
        tx, ty, tz = tau_B.tolist() if type(tau_B) is np.ndarray else map(float, tau_B)
        wx, wy, wz = w_B.tolist() if type(w_B) is np.ndarray else map(float, w_B)
        state = self._state
        state[0:3], state[3:6], state[6:9] = self.w_hat_B, self.T_hat_B, self._w_prev
        torque_observer_step(state, 0, self._params, 0, wx, wy, wz, tx, ty, tz, dt)
        self.w_hat_B, self.T_hat_B, self._w_prev = state[0:3].copy(), state[3:6].copy(), state[6:9].tolist()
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


# -- the kernels ---------------------------------------------------------------------
def force_observer_params(m_B: float, gains: ForceObserverGains, integrator: str) -> np.ndarray:
    """The force observer's parameter block (:data:`FORCE_PARAM_SIZE`)."""
    return np.array([m_B, *gains.K_ve, *gains.K_F, 1.0 if integrator == "implicit" else 0.0])


def torque_observer_params(J_B, gains: TorqueObserverGains, integrator: str) -> np.ndarray:
    """The torque observer's parameter block (:data:`TORQUE_PARAM_SIZE`)."""
    J = np.asarray(J_B, dtype=float)
    return np.array([*J.ravel(), *np.linalg.inv(J).ravel(), *gains.K2, *gains.l1, *gains.l2, *gains.eps,
                     1.0 if integrator == "implicit" else 0.0])


@kernel
def force_observer_step(x, xo, p, po, vx, vy, vz, f, r02, r12, r22, dt):
    """One step of eqs 3.7-3.8 (ENU) on the state block ``x[xo:xo+9]`` (module doc).

    p[po:po+8]: parameter block.  (vx, vy, vz) m/s: v_W measured at the end of the
    step; f N: thrust applied during it; (r02, r12, r22): body z in W at its start
    (R_WB's last column); dt s.  Backward Euler in closed form (implicit) or forward
    Euler (the thesis's fixed step)::

        implicit: e+ = (v+ - v_hat - dt (a_model + F_hat)) / (1 + dt K_ve + dt^2 K_F)
                  v_hat+ = v+ - e+,  F_hat+ = F_hat + dt K_F e+
        explicit: e = v_prev - v_hat,  v_hat+ = v_hat + dt (a_model + F_hat) + dt K_ve e,
                  F_hat+ = F_hat + dt K_F e
    """
    s = f / p[po]
    a0 = s * r02
    a1 = s * r12
    a2 = s * r22 - GRAVITY
    measured = (vx, vy, vz)
    acceleration = (a0, a1, a2)
    implicit = p[po + 7] != 0.0
    for i in range(3):
        h = x[xo + i]
        F = x[xo + 3 + i]
        kv = p[po + 1 + i]
        kf = p[po + 4 + i]
        v = measured[i]
        if implicit:
            e = (v - h - dt * (acceleration[i] + F)) * (1.0 / (1.0 + dt * kv + dt * dt * kf))
            x[xo + i] = v - e
        else:
            e = x[xo + 6 + i] - h
            x[xo + i] = h + dt * (acceleration[i] + F) + (dt * kv) * e
            x[xo + 6 + i] = v
        x[xo + 3 + i] = F + (dt * kf) * e


@kernel
def _model_acceleration(p, po, wx, wy, wz, tx, ty, tz):
    """J^-1 (tau - w x J w) from the torque parameter block, as three floats."""
    hx = p[po] * wx + p[po + 1] * wy + p[po + 2] * wz
    hy = p[po + 3] * wx + p[po + 4] * wy + p[po + 5] * wz
    hz = p[po + 6] * wx + p[po + 7] * wy + p[po + 8] * wz
    rx = tx - (wy * hz - wz * hy)
    ry = ty - (wz * hx - wx * hz)
    rz = tz - (wx * hy - wy * hx)
    i = po + 9
    return (p[i] * rx + p[i + 1] * ry + p[i + 2] * rz, p[i + 3] * rx + p[i + 4] * ry + p[i + 5] * rz,
            p[i + 6] * rx + p[i + 7] * ry + p[i + 8] * rz)


@kernel
def _implicit_axis(c_p, T_hat, dt, K2, l1, l2, eps):
    """One axis of the backward-Euler torque-observer step, solved exactly.

    Unknowns e+ = w_hat+ - w+ and T+: ``a e + d e/(|e| + eps) = c`` with
    ``a = 1 + dt K2``, ``b = 1 + dt l2``, ``d = dt^2 l1 / b``, ``c = p + (dt/b) T_hat``,
    ``p = w_hat + dt J^-1(tau - w x J w) - w+``.  The left side is odd and increasing,
    so e has the sign of c and x = |e| is the positive root of
    ``a x^2 + (a eps + d - |c|) x - |c| eps = 0`` (computed without cancellation).
    Then ``T+ = (T_hat - dt l1 e/(|e| + eps)) / b``.
    """
    a = 1.0 + dt * K2
    b = 1.0 + dt * l2
    d = dt * dt * l1 / b
    c = c_p + dt / b * T_hat
    magnitude = c if c >= 0.0 else -c
    B = (a * eps + d) - magnitude
    D = math.sqrt(B * B + (4.0 * a * eps) * magnitude)
    x = 2.0 * magnitude * eps / (B + D) if B > 0.0 else (D - B) * (0.5 / a)
    phi = x / (x + eps)
    if c < 0.0:
        x, phi = -x, -phi
    return x, (T_hat - (dt * l1) * phi) * (1.0 / b)


@kernel
def torque_observer_step(x, xo, p, po, wx, wy, wz, tx, ty, tz, dt):
    """One step of eqs 3.9-3.10 (plant-model form) on the state block ``x[xo:xo+9]``.

    p[po:po+31]: parameter block.  (wx, wy, wz) rad/s: w_B measured at the end of the
    step; (tx, ty, tz) N m: body torque applied during it; dt s.  Backward Euler solved
    per axis in closed form (:func:`_implicit_axis`), or forward Euler::

        e = w_hat - w_prev,  w_hat+ = w_hat + dt (J^-1(tau - w x J w) + T_hat) - dt K2 e,
        T_hat+ = T_hat - dt l1 e / (|e| + eps) - dt l2 T_hat
    """
    implicit = p[po + 30] != 0.0
    g = po + 18  # K2, l1, l2, eps: 3 each
    measured = (wx, wy, wz)
    if implicit:
        a0, a1, a2 = _model_acceleration(p, po, wx, wy, wz, tx, ty, tz)
    else:
        a0, a1, a2 = _model_acceleration(p, po, x[xo + 6], x[xo + 7], x[xo + 8], tx, ty, tz)
    acceleration = (a0, a1, a2)
    for i in range(3):
        h = x[xo + i]
        T = x[xo + 3 + i]
        K2, l1, l2, eps = p[g + i], p[g + 3 + i], p[g + 6 + i], p[g + 9 + i]
        w = measured[i]
        if implicit:
            e, T_next = _implicit_axis(h + dt * acceleration[i] - w, T, dt, K2, l1, l2, eps)
            x[xo + i] = w + e
        else:
            e = h - x[xo + 6 + i]
            magnitude = e if e >= 0.0 else -e
            x[xo + i] = h + dt * (acceleration[i] + T) - (dt * K2) * e
            T_next = T - (dt * l1) * e / (magnitude + eps) - (dt * l2) * T
            x[xo + 6 + i] = w
        x[xo + 3 + i] = T_next
