"""Fixed-step integrators on the configuration manifold (through ``pin.integrate``).

Both take the generalized force ``tau`` (nv,) and the external forces as held over
the step (the controller's zero-order hold) and return the next state and the
acceleration at the step's start, which the logger uses to compute the truth.

semi-implicit Euler
    ``v' = v + a(q, v) dt``, ``q' = q (+) v' dt``: first order, symplectic-like,
    one ``pin.aba`` per step: the fast choice at small dt.
RK4
    classical Runge-Kutta in the chart ``q(t) = q0 (+) theta(t)`` around the step's
    start, where ``dtheta/dt = Jexp(theta)^-1 v``.  The free-flyer block of
    ``Jexp^-1`` is ``pin.Jlog6(pin.exp6(theta))``; arm joints are Euclidean.  Four
    ``pin.aba`` per step, fourth order on the manifold.

The vector glue between the Pinocchio calls stays numpy: numba glue kernels measured
slower here (each returns new arrays, and boxing them costs more than the numpy op;
benchmarks/bench_step.py).  With a compiled stack, the simulator's semi-implicit
Euler runs compiled end to end instead (:func:`aerialmanip.stack.compiled.euler_advance`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError

INTEGRATORS = ("rk4", "euler")


class SemiImplicitEuler:
    """One ``aba`` and one ``integrate`` per step."""

    name = "euler"

    def __init__(self, model: pin.Model, data: pin.Data):
        self.model, self.data = model, data

    def step(self, q, v, tau, f_ext, dt):
        a = _acceleration(self.model, self.data, q, v, tau, f_ext)
        v_next = v + a * dt
        return pin.integrate(self.model, q, v_next * dt), v_next, a


class RungeKutta4:
    """Classical RK4 in the exponential chart at the step's start (see module doc)."""

    name = "rk4"

    def __init__(self, model: pin.Model, data: pin.Data):
        if model.nq - 7 != model.nv - 6:
            raise ConfigError("the RK4 integrator supports arm joints with one coordinate each (revolute, prismatic)")
        self.model, self.data = model, data

    def _chart_rate(self, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
        rate = v.copy()
        rate[:6] = pin.Jlog6(pin.exp6(theta[:6])) @ v[:6]
        return rate

    def step(self, q, v, tau, f_ext, dt):
        model, data = self.model, self.data
        a1 = _acceleration(model, data, q, v, tau, f_ext)
        theta2 = 0.5 * dt * v  # Jexp(0) is the identity
        v2 = v + 0.5 * dt * a1
        a2 = _acceleration(model, data, pin.integrate(model, q, theta2), v2, tau, f_ext)
        rate2 = self._chart_rate(theta2, v2)
        theta3 = 0.5 * dt * rate2
        v3 = v + 0.5 * dt * a2
        a3 = _acceleration(model, data, pin.integrate(model, q, theta3), v3, tau, f_ext)
        rate3 = self._chart_rate(theta3, v3)
        theta4 = dt * rate3
        v4 = v + dt * a3
        a4 = _acceleration(model, data, pin.integrate(model, q, theta4), v4, tau, f_ext)
        rate4 = self._chart_rate(theta4, v4)
        theta = dt / 6.0 * (v + 2.0 * rate2 + 2.0 * rate3 + rate4)
        v_next = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return pin.integrate(model, q, theta), v_next, a1


def make_integrator(name: str, model: pin.Model, data: pin.Data):
    if name == "rk4":
        return RungeKutta4(model, data)
    if name == "euler":
        return SemiImplicitEuler(model, data)
    raise ConfigError(f"unknown integrator '{name}': choose one of {', '.join(INTEGRATORS)}")


def _acceleration(model, data, q, v, tau, f_ext):
    if f_ext is None:
        return pin.aba(model, data, q, v, tau)
    return pin.aba(model, data, q, v, tau, f_ext)
