"""Steppers: what advances one :class:`~aerialmanip.sim.run.Run` through its schedule.

One physics step k (t = k dt), read top to bottom, in every stepper:

1. on a joint tick (and on control ticks the whole stack: observers, controllers,
   allocation, limits): the stack gives the generalized force tau (nv,), the achieved
   rotor wrench on the base and the arm's joint torques, held until the next tick
   (zero-order hold);
2. on an event's step: its handler (:meth:`~aerialmanip.sim.run.Run.handle_events`: a
   payload attaches to the plant; the controllers are not told);
3. the plant: ``pin.aba`` (with the gusts of a windy segment as an external wrench) and
   the integrator on the manifold; in a world, the world's plant step with contact
   (:mod:`aerialmanip.world.plant`; a contact it cannot resolve ends the run diverged);
4. on a log tick: the state at the step's start, with the acceleration there, is logged;
   the state the step reached is checked for a runaway (a run stops at the last finite
   state: the step that ran away is not kept).

:class:`ContractStepper` runs any :class:`~aerialmanip.stack.contract.ControlStack`
through its contract (sensors, motor lag and drag, the 'model' oracle, Python stacks);
a compiled stack reading the truth is a one-lane batch of the lane stepper
(:mod:`aerialmanip.sim.lanes`: each segment one compiled call, the plant Pinocchio's
``aba`` through :mod:`aerialmanip.native`), which also steps a sweep's vehicles
together.  Both take their segments from the run's :class:`~aerialmanip.sim.schedule.Schedule`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ContactError
from ..stack.layout import pack_reference, reference_size
from .result import ExitStatus
from .run import Run


def stepper_for(run: Run):
    """The fastest stepper that can advance ``run``: a one-lane :class:`~aerialmanip.sim.lanes.LaneStepper`
    where the run is batchable and the compiled plant can be had, else the contract's."""
    if run.batchable:
        from .lanes import OneLane, plant

        dynamics = plant(run.robot.model, 1)
        if dynamics is not None:
            return OneLane(run, dynamics)
    return ContractStepper()


class ContractStepper:
    """Any ControlStack, through the contract: a sample and a ``step`` per tick."""

    def advance(self, run: Run, end_step: int) -> None:
        """Physics steps of ``run`` up to ``end_step`` (or until it stops)."""
        for segment in run.schedule.segments(run.step_index, end_step):
            self._segment(run, segment)
            if run.done:
                return

    def _segment(self, run: Run, segment) -> None:
        schedule, dt = run.schedule, run.config.dt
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
                try:
                    q_next, v_next, a = integrate(q, v, tau, f_ext, dt)
                except ContactError as error:  # the world's plant: a contact it cannot resolve ends the run
                    run.finish(ExitStatus.DIVERGED, f"diverged at t = {t:.6g} s: {error}")
                    return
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
