"""The control-stack contract: what a stack reads, what it returns, where references come from.

Everything above this layer (the simulator, sweeps, the live session, MAVLink) talks
to a control stack only through these types, and every stack (thesis, SE(3), or
yours) implements them.  Conventions: :mod:`aerialmanip.frames` (ENU world W, FLU
body B, Pinocchio's free-flyer layout, SI units).

A stack's life, as the simulator drives it::

    output = stack.reset(t0, state)                      # estimates initialised, nothing applied yet
    on each control tick:   output = stack.step(t, state, references.sample(t))
    between control ticks:  output = stack.step_arm(t, state, reference)   # joint loop only
    the plant receives output.tau (held until the next tick)

``state`` is what the stack MEASURES: the plant's exact state when sensing is
``truth``, an estimator's output otherwise; it never reaches into the plant.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class VehicleState:
    """The state a stack reads, in Pinocchio's free-flyer layout.

    q : (nq,) ``[p_WB (m), quat_WB (x, y, z, w), q_arm (rad)]``.
    v : (nv,) ``[v_B (m/s), w_B (rad/s), dq_arm (rad/s)]``, base twist in the body frame.
    """

    q: np.ndarray
    v: np.ndarray


@dataclass
class ReferenceSample:
    """References at one instant.

    p_W (5, 3): position reference and its derivatives up to snap, m/s^k, W.
    yaw (5,): heading and its derivatives, rad/s^k (SE(3)).
    w_B, dw_B (3,): angular-velocity reference and its rate, rad/s and rad/s^2, B
    (the thesis's angular-velocity controller).
    q_arm, dq_arm, ddq_arm (n_arm,): arm joint reference, rad, rad/s, rad/s^2.
    """

    p_W: np.ndarray
    yaw: np.ndarray
    w_B: np.ndarray
    dw_B: np.ndarray
    q_arm: np.ndarray
    dq_arm: np.ndarray
    ddq_arm: np.ndarray


@runtime_checkable
class ReferenceSource(Protocol):
    """Where a stack's references come from: a scenario's profiles, or a live operator.

    ``n_arm`` is the number of arm joints the samples carry.  ``sample(t)`` returns the
    references at time t (s).  A source may change between calls (a live operator's
    does); the simulator asks again at every control tick and never caches a sample
    beyond the tick it was taken for.
    """

    n_arm: int

    def sample(self, t: float) -> ReferenceSample: ...


@dataclass
class StackOutput:
    """What a stack hands the plant and the logger after a tick (SI units, frames named).

    tau (nv,): the generalized force for the plant, held until the next tick: the
    ACHIEVED rotor wrench on the base (tau[:3] N, tau[3:6] N m, body frame, after
    allocation and rotor limits) and the arm's joint torques (tau[6:], N m, after
    effort limits).
    thrust: achieved total thrust along body z, N.  torque_B (3,): achieved rotor
    torque, N m, B.  tau_arm (n_arm,): joint torques applied, N m.
    rotor_thrusts (n_rotors,): each rotor's thrust, N.
    F_hat_W (3,) m/s^2 and v_hat_W (3,) m/s: the force observer's estimates, W.
    T_hat_B (3,) rad/s^2 and w_hat_B (3,) rad/s: the torque observer's, B.
    w_ref_B (3,): the angular-velocity reference the attitude loop tracks, rad/s, B.
    attitude_error_deg: angle between R_WB and the controller's attitude reference.
    rotor_saturated / arm_saturated: the allocation clipped a rotor / a joint torque
    hit its effort limit at this tick.
    control_ticks, rotor_saturated_ticks: control ticks since reset, and how many of
    them clipped a rotor.  joint_ticks, arm_saturated_ticks: joint-loop ticks since
    reset (control ticks included), and how many hit an effort limit.  Counted at
    every tick, so a saturation between log samples is not missed.
    """

    tau: np.ndarray
    thrust: float
    torque_B: np.ndarray
    tau_arm: np.ndarray
    rotor_thrusts: np.ndarray
    F_hat_W: np.ndarray
    v_hat_W: np.ndarray
    T_hat_B: np.ndarray
    w_hat_B: np.ndarray
    w_ref_B: np.ndarray
    attitude_error_deg: float
    rotor_saturated: bool
    arm_saturated: bool
    control_ticks: int = 0
    rotor_saturated_ticks: int = 0
    joint_ticks: int = 0
    arm_saturated_ticks: int = 0

    def copy(self) -> "StackOutput":
        """A snapshot whose arrays a later tick cannot change."""
        return StackOutput(**{f.name: _copied(getattr(self, f.name)) for f in fields(self)})


def _copied(value):
    return value.copy() if isinstance(value, np.ndarray) else value


@runtime_checkable
class ControlStack(Protocol):
    """Observers, controllers and actuation behind one interface (module doc).

    ``n_rotors``: length of ``StackOutput.rotor_thrusts``.
    ``reset(t, state, F_hat_W=None, T_hat_B=None)``: start at time t from the measured
    state, with initial disturbance estimates (default zero); returns the output
    before any tick (nothing applied: tau = 0).
    ``step(t, state, reference)``: one control tick at time t.
    ``step_arm(t, state, reference)``: the arm's joint loop alone (when it runs faster
    than the rest); the rotor wrench and the estimates are held.
    ``output()``: the last output (the logger records it; it reads no other attribute).
    ``gains_dict()``: the gains in use, JSON-plain, for the result's meta.

    Outputs may share arrays with the stack: :meth:`StackOutput.copy` to keep one.
    """

    n_rotors: int

    def reset(self, t: float, state: VehicleState, F_hat_W=None, T_hat_B=None) -> StackOutput: ...

    def step(self, t: float, state: VehicleState, reference: ReferenceSample) -> StackOutput: ...

    def step_arm(self, t: float, state: VehicleState, reference: ReferenceSample) -> StackOutput: ...

    def output(self) -> StackOutput: ...

    def gains_dict(self) -> dict: ...


def zero_output(nv: int, n_arm: int, n_rotors: int) -> StackOutput:
    """An output that applies nothing and estimates nothing."""
    return StackOutput(
        tau=np.zeros(nv), thrust=0.0, torque_B=np.zeros(3), tau_arm=np.zeros(n_arm), rotor_thrusts=np.zeros(n_rotors),
        F_hat_W=np.zeros(3), v_hat_W=np.zeros(3), T_hat_B=np.zeros(3), w_hat_B=np.zeros(3), w_ref_B=np.zeros(3),
        attitude_error_deg=0.0, rotor_saturated=False, arm_saturated=False,
    )
