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

The vector glue between the Pinocchio calls is compiled (:func:`rk4_stage`), in place
on one scratch array: ~20 numpy operations a step become four kernel calls.  With a
compiled stack the simulator's semi-implicit Euler runs compiled end to end
(:func:`aerialmanip.stack.compiled.euler_advance`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..jit import kernel

INTEGRATORS = ("rk4", "euler")

# rows of the RK4 scratch array
_V, _RATE_SUM, _A_SUM, _THETA, _V_STAGE = 0, 1, 2, 3, 4


@kernel
def rk4_stage(B, stage, a, J, dt):
    """Fold stage ``stage`` (1-4) of classical RK4 in the exponential chart into B.

    B rows: v (the step's start velocity), the weighted sums of the chart rates and of
    the accelerations, then the next chart point theta and the next stage velocity
    (both read by the caller).  a (nv,): the acceleration at this stage.  J (6, 6):
    ``Jlog6(exp6(theta))`` at this stage's chart point (unused at stage 1, where the
    rate is v).  At stage 4, theta and the stage velocity become the step's result.
    """
    nv = B.shape[1]
    weight = 1.0 if (stage == 1 or stage == 4) else 2.0
    rates = np.empty(nv)  # all rates first: they read the stage velocity the loop below overwrites
    for i in range(nv):
        if stage == 1:
            rates[i] = B[_V, i]
        elif i < 6:
            rate = 0.0
            for j in range(6):
                rate += J[i, j] * B[_V_STAGE, j]
            rates[i] = rate
        else:
            rates[i] = B[_V_STAGE, i]
    for i in range(nv):
        rate = rates[i]
        if stage == 1:
            B[_RATE_SUM, i] = rate
            B[_A_SUM, i] = a[i]
        else:
            B[_RATE_SUM, i] = B[_RATE_SUM, i] + weight * rate
            B[_A_SUM, i] = B[_A_SUM, i] + weight * a[i]
        if stage == 4:
            h = dt / 6.0
            B[_THETA, i] = h * B[_RATE_SUM, i]
            B[_V_STAGE, i] = B[_V, i] + h * B[_A_SUM, i]
        else:
            h = 0.5 * dt if stage < 3 else dt
            B[_THETA, i] = h * rate
            B[_V_STAGE, i] = B[_V, i] + h * a[i]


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
        self._scratch = np.zeros((5, model.nv))
        self._theta, self._v_stage = self._scratch[_THETA], self._scratch[_V_STAGE]
        self._no_J = np.zeros((6, 6))

    def step(self, q, v, tau, f_ext, dt):
        model, data, B = self.model, self.data, self._scratch
        theta, v_stage = self._theta, self._v_stage
        B[_V] = v
        a1 = _acceleration(model, data, q, v, tau, f_ext)
        rk4_stage(B, 1, a1, self._no_J, dt)  # Jexp(0) is the identity: the first rate is v
        for stage in (2, 3, 4):
            a = _acceleration(model, data, pin.integrate(model, q, theta), v_stage, tau, f_ext)
            rk4_stage(B, stage, a, pin.Jlog6(pin.exp6(theta[:6])), dt)
        return pin.integrate(model, q, theta), v_stage.copy(), a1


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
