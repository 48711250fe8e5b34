"""Steppers: what advances one :class:`~aerialmanip.sim.run.Run` through its schedule.

One physics step k (t = k dt), read top to bottom, in every stepper:

1. on a joint tick (and on control ticks the whole stack: observers, controllers,
   allocation, limits): the stack gives the generalized force tau (nv,), the achieved
   rotor wrench on the base and the arm's joint torques, held until the next tick
   (zero-order hold);
2. on an event's step: its handler (:meth:`~aerialmanip.sim.run.Run.handle_events`: a
   payload attaches to the plant; the controllers are not told);
3. the plant: ``pin.aba`` (with the gusts of a windy segment as an external wrench) and
   the integrator on the manifold;
4. on a log tick: the state at the step's start, with the acceleration there, is logged;
   the state the step reached is checked for a runaway (a run stops at the last finite
   state: the step that ran away is not kept).

:class:`ContractStepper` runs any :class:`~aerialmanip.stack.contract.ControlStack`
through its contract (sensors, motor lag and drag, Python stacks); :class:`CompiledStepper`
runs a compiled stack that reads the truth with one kernel call per tick, its plant state
in the stack's workspace.  Both take their segments from the run's
:class:`~aerialmanip.sim.schedule.Schedule`.  The batch engine
(:mod:`aerialmanip.sweep.batch`) is the third, over many runs.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..stack.compiled import advance_one, arm_tick, arm_tick_one, euler_advance, stack_tick, tick_one
from ..stack.layout import pack_reference, reference_size
from .run import REFERENCE_CHUNK, Run


def stepper_for(run: Run):
    """The fastest stepper that can advance ``run``."""
    return CompiledStepper() if run.compiled else ContractStepper()


class ContractStepper:
    """Any ControlStack, through the contract: a sample and a ``step`` per tick."""

    def advance(self, run: Run, end_step: int) -> None:
        """Physics steps of ``run`` up to ``end_step`` (or until it stops)."""
        for segment in run.schedule.segments(run.step_index, end_step):
            self._segment(run, segment)
            if run.done:
                return

    def _segment(self, run: Run, segment) -> None:
        schedule, stack, dt = run.schedule, run.stack, run.config.dt
        integrate = run.integrator.step
        effects = run.plant_effects
        q, v, k = run.q, run.v, segment.start
        try:
            while k < segment.stop:
                t = k * dt
                if schedule.is_joint(k):
                    run.q, run.v = q, v
                    self._tick(run, t, whole=schedule.is_control(k))
                if segment.event:
                    run.handle_events(k)
                tau = run.tau
                if effects is not None:  # PLANT EFFECTS HOOK (issue 11): lag and drag, see plant_effects
                    tau = effects.apply(tau, run.rotor_command, v, dt)
                f_ext = run.external_wrench(t, q) if segment.windy else None
                q_next, v_next, a = integrate(q, v, tau, f_ext, dt)
                run.last_a = a
                if schedule.is_log(k):
                    run.q, run.v = q, v
                    run.record(t, a)
                    if run.check_divergence(t + dt, q_next, v_next):
                        return
                q, v, k = q_next, v_next, k + 1
        finally:
            run.q, run.v, run.step_index = q, v, k

    @staticmethod
    def _tick(run: Run, t: float, whole: bool) -> None:
        state = run.stack_state(t, run.q, run.v)
        if whole:
            reference = run.references.sample(t)
            output = run.stack.step(t, state, reference)
            run.rotor_command = output.rotor_thrusts
            run.reference = reference
            row = np.zeros(reference_size(run.robot.n_arm))
            pack_reference(reference, row)
            run.last_row = row
        else:
            output = run.stack.step_arm(t, state, run.reference)
        run.tau = output.tau


class CompiledStepper:
    """A compiled stack reading the truth, its plant state in the stack's workspace: one
    kernel call per tick, references sampled a chunk of ticks at a time and, with
    semi-implicit Euler, the plant's step compiled around ``pin.aba`` too."""

    def advance(self, run: Run, end_step: int) -> None:
        """Physics steps of ``run`` up to ``end_step`` (or until it stops)."""
        longest = REFERENCE_CHUNK * run.config.control_every
        euler = run.config.integrator == "euler"
        for segment in run.schedule.segments(run.step_index, end_step, longest):
            rows, first_tick = run.reference_rows(segment.start, segment.stop)
            if euler and not segment.windy and not segment.event and not run.stack.needs_oracle:
                _euler_segment(run, segment.start, segment.stop, rows, first_tick)
            else:
                _general_segment(run, segment, rows, first_tick)
            if run.done:
                return


def _general_segment(run: Run, segment, rows, first_tick) -> None:
    """Any segment of a compiled run (events, gusts, the 'model' oracle, RK4), to its end
    or until the run stops; ``run.step_index`` is the step reached, also on Ctrl-C."""
    schedule, stack, dt = run.schedule, run.stack, run.config.dt
    W, q, v, tau = stack.W, stack.q, stack.v, stack.tau
    gravity, gravity_args = stack.gravity_function()
    model, data, aba = run.model, run.data, pin.aba
    euler = run.config.integrator == "euler"
    integrate = run.integrator.step
    oracle = stack.load_oracle if stack.needs_oracle else None
    control_every = schedule.control_every
    flat, width = rows.ravel(), rows.shape[1]
    k = segment.start
    try:
        while k < segment.stop:
            if schedule.is_joint(k):
                g = gravity(*gravity_args)
                row = (k // control_every - first_tick) * width
                if schedule.is_control(k):
                    if oracle is not None:
                        oracle()
                    stack_tick(W, 0, flat, row, k * dt, g, 0)
                else:
                    arm_tick(W, 0, flat, row, g, 0)
            if segment.event:
                run.handle_events(k)
            f_ext = run.external_wrench(k * dt, q) if segment.windy else None
            if euler:
                a = aba(model, data, q, v, tau) if f_ext is None else aba(model, data, q, v, tau, f_ext)
            else:
                q_next, v_next, a = integrate(q, v, tau, f_ext, dt)
            run.last_a = a  # the 'model' oracle's acceleration at the next tick
            logged = schedule.is_log(k)
            if logged:
                run.record(k * dt, a, rows[k // control_every - first_tick])
                before = q.copy(), v.copy()
            if euler:
                euler_advance(W, 0, a, 0, dt)
            else:
                q[:], v[:] = q_next, v_next
            k += 1
            if logged and run.check_divergence(k * dt):
                q[:], v[:] = before  # the run stops at the last finite state
                k -= 1
                return
    finally:
        run.step_index = k


def _euler_segment(run: Run, k: int, end: int, rows, first_tick) -> None:
    """Steps k..end-1 with semi-implicit Euler, no gusts, no oracle, no event: the tightest
    loop (no per-step branches but the tick schedule; counters instead of modulo; each
    compiled call with the fewest arguments, since numba's dispatch costs per argument).
    ``run.step_index`` is the step reached, also on Ctrl-C."""
    schedule, stack, dt = run.schedule, run.stack, run.config.dt
    control_every, joint_every, log_every = schedule.control_every, schedule.joint_every, schedule.log_every
    if control_every == 1:  # control at every physics step (the literal form's rates): no schedule
        _euler_every_step(run, k, end, rows, first_tick)
        return
    W, q, v, tau = stack.W, stack.q, stack.v, stack.tau
    gravity, gravity_args = stack.gravity_function()
    model, data, aba = run.model, run.data, pin.aba
    flat, width = rows.ravel(), rows.shape[1]
    to_joint, to_control, to_log = (-k) % joint_every, (-k) % control_every, (-k) % log_every
    row = (k // control_every - first_tick) * width  # the current tick's reference row
    a = None
    try:
        while k < end:
            if to_joint == 0:
                to_joint = joint_every
                if to_control == 0:
                    tick_one(W, flat, row, k * dt, gravity(*gravity_args))
                else:
                    arm_tick_one(W, flat, row, gravity(*gravity_args))
            if to_control == 0:
                to_control = control_every
            a = aba(model, data, q, v, tau)
            if to_log == 0:
                to_log = log_every
                if _logged_euler_step(run, k, a, rows[k // control_every - first_tick]):
                    return
                k += 1
            else:
                advance_one(W, a, dt)
                k += 1
            to_joint -= 1
            to_control -= 1
            to_log -= 1
            if to_control == 0:
                row += width
    finally:
        run.step_index = k
        if a is not None:
            run.last_a = a


def _euler_every_step(run: Run, k: int, end: int, rows, first_tick) -> None:
    """:func:`_euler_segment` when every physics step is a control tick."""
    stack, dt, log_every = run.stack, run.config.dt, run.schedule.log_every
    W, q, v, tau = stack.W, stack.q, stack.v, stack.tau
    gravity, gravity_args = stack.gravity_function()
    model, data, aba = run.model, run.data, pin.aba
    flat, width = rows.ravel(), rows.shape[1]
    row = (k - first_tick) * width
    next_log = k + (-k) % log_every
    a = None
    if len(gravity_args) != 3:  # a robot without an arm: no gravity pass at all
        gravity, gravity_args = (lambda _model, _data, _q, zeros=stack.gravity(): zeros), (None, None, None)
    g_model, g_data, g_q = gravity_args  # unpacked once: the call below is the hot loop's
    try:
        while k < end:
            tick_one(W, flat, row, k * dt, gravity(g_model, g_data, g_q))
            a = aba(model, data, q, v, tau)
            if k == next_log:
                next_log += log_every
                if _logged_euler_step(run, k, a, rows[k - first_tick]):
                    return
                k += 1
            else:
                advance_one(W, a, dt)
                k += 1
            row += width
    finally:
        run.step_index = k
        if a is not None:
            run.last_a = a


def _logged_euler_step(run: Run, k: int, a, row) -> bool:
    """A log tick of the compiled Euler loops: record step k, take it, check the state.

    Returns True when the run diverged; then the step is undone (the run stops at the
    last finite state, as the contract loop, which never commits it) and k is kept.
    """
    dt = run.config.dt
    run.record(k * dt, a, row)
    q, v = run.stack.q, run.stack.v
    before = q.copy(), v.copy()
    advance_one(run.stack.W, a, dt)
    if run.check_divergence((k + 1) * dt):
        q[:], v[:] = before
        return True
    return False
