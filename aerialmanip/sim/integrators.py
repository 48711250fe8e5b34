"""Fixed-step integrators on the configuration manifold.

Both take the generalized force ``tau`` (nv,) and the external forces as held over
the step (the controller's zero-order hold) and return the next state and the
acceleration at the step's start, which the logger uses to compute the truth.

semi-implicit Euler
    ``v' = v + a(q, v) dt``, ``q' = q (+) v' dt``: first order, symplectic-like,
    one ``pin.aba`` per step: the fast choice at small dt.
RK4
    classical Runge-Kutta in the chart ``q(t) = q0 (+) theta(t)`` around the step's
    start, where ``dtheta/dt = Jexp(theta)^-1 v``.  The free-flyer block of
    ``Jexp^-1`` is ``Jlog6(exp6(theta))``; arm joints are Euclidean.  Four
    ``pin.aba`` per step, fourth order on the manifold.

Between the four ``pin.aba`` calls everything is compiled (:func:`rk4_stage`), in place on
two scratch arrays, for one vehicle or N laid end to end (a sweep): the chart's rate and
``q (+) theta`` are the float maps of :mod:`aerialmanip.lie`, held to Pinocchio's by the
tests.  (``pin.Jlog6(pin.exp6(theta))``, used before, loses up to 2e-6 relative at the
chart's typical angles, theta ~ 5e-4 rad; :func:`~aerialmanip.lie.chart_rate` is exact to
rounding there.)  With a compiled stack the simulator's semi-implicit Euler runs compiled
end to end (:func:`aerialmanip.stack.compiled.euler_advance`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..jit import kernel
from ..lie import chart_rate, integrate_free_flyer

INTEGRATORS = ("rk4", "euler")

# rows of the RK4 scratch array B (rows x count * nv; vehicle j's entries at j * nv)
_V, _RATE_SUM, _A_SUM, _THETA, _V_STAGE, _RATE = 0, 1, 2, 3, 4, 5
RK4_ROWS = 6
# rows of the configuration array Q (2 x count * nq): the step's start, the stage's configuration
Q_START, Q_STAGE = 0, 1


@kernel
def rk4_stage(B, Q, a, stage, count, dt):
    """Fold stage ``stage`` (1-4) of classical RK4 in the exponential chart, for ``count``
    vehicles laid end to end (one vehicle: count = 1).

    B rows: v (the step's start velocity), the weighted sums of the chart rates and of
    the accelerations, the next chart point theta, the next stage velocity, scratch.
    Q rows: the step's start configuration and, written here, the next stage's
    configuration ``q0 (+) theta``.  a: this stage's accelerations (count * nv,).  The rate
    at a chart point is ``Jlog6(exp6(theta)) v`` on the free-flyer block (:func:`~aerialmanip.lie.chart_rate`;
    the first rate is v, Jexp(0) being the identity); arm joints are Euclidean.  At stage 4,
    theta, the stage velocity and the stage configuration become the step's result.
    """
    nv = B.shape[1] // count
    nq = Q.shape[1] // count
    weight = 1.0 if (stage == 1 or stage == 4) else 2.0
    theta, v_stage, rate = B[_THETA], B[_V_STAGE], B[_RATE]
    for j in range(count):
        o = j * nv
        # all rates first: they read the stage velocity the loop below overwrites
        if stage == 1:
            for i in range(nv):
                rate[o + i] = B[_V, o + i]
        else:
            chart_rate(theta, o, v_stage, o, rate, o)
            for i in range(6, nv):
                rate[o + i] = v_stage[o + i]
        for i in range(o, o + nv):
            if stage == 1:
                B[_RATE_SUM, i] = rate[i]
                B[_A_SUM, i] = a[i]
            else:
                B[_RATE_SUM, i] = B[_RATE_SUM, i] + weight * rate[i]
                B[_A_SUM, i] = B[_A_SUM, i] + weight * a[i]
            if stage == 4:
                h = dt / 6.0
                theta[i] = h * B[_RATE_SUM, i]
                v_stage[i] = B[_V, i] + h * B[_A_SUM, i]
            else:
                h = 0.5 * dt if stage < 3 else dt
                theta[i] = h * rate[i]
                v_stage[i] = B[_V, i] + h * a[i]
        qo = j * nq
        for i in range(qo, qo + nq):
            Q[Q_STAGE, i] = Q[Q_START, i]
        integrate_free_flyer(Q[Q_STAGE], qo, theta, o, 1.0, nv)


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
        self._B = np.zeros((RK4_ROWS, model.nv))
        self._Q = np.zeros((2, model.nq))
        self._v_stage, self._q_stage = self._B[_V_STAGE], self._Q[Q_STAGE]

    def step(self, q, v, tau, f_ext, dt):
        model, data, B, Q = self.model, self.data, self._B, self._Q
        B[_V], Q[Q_START] = v, q
        a1 = _acceleration(model, data, q, v, tau, f_ext)
        rk4_stage(B, Q, a1, 1, 1, dt)
        for stage in (2, 3, 4):
            rk4_stage(B, Q, _acceleration(model, data, self._q_stage, self._v_stage, tau, f_ext), stage, 1, dt)
        return self._q_stage.copy(), self._v_stage.copy(), a1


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
