"""The coupled simulator: ``pin.aba`` on the free-flyer model, nothing approximated.

A :class:`Simulator` is a :class:`~aerialmanip.sim.run.Run` (the run's pieces, state,
log and result) with the stepper that advances it (:mod:`aerialmanip.sim.steppers`; one
physics step is read there, top to bottom), through the run's one
:class:`~aerialmanip.sim.schedule.Schedule`.  ``step()`` takes one physics step,
``advance_to(t)`` steps to a simulated time (a live session's chunk), ``run(until=...)``
to the end with progress reports and Ctrl-C handling.

Divergence (NaN, inf, or a runaway state) stops the run with status ``diverged``
and a message; what was logged is kept.  Ctrl-C stops it with status
``interrupted``, also keeping the data.
"""

from __future__ import annotations

import time

from ..stack.contract import ControlStack, ReferenceSource
from .result import ExitStatus, SimResult
from .run import DivergenceLimits, Run
from .scenario import Scenario
from .steppers import stepper_for

__all__ = ["DivergenceLimits", "Simulator"]


class Simulator(Run):
    """Run a :class:`Scenario` on the coupled model: ``step()``, ``advance_to(t)``, ``run(until=...)``.

    Made as its :class:`~aerialmanip.sim.run.Run` (the same arguments), with the stepper
    that suits it (:func:`~aerialmanip.sim.steppers.stepper_for`) as ``stepper``.
    """

    def __init__(self, scenario: Scenario, robot=None, stack: ControlStack | None = None,
                 references: ReferenceSource | None = None, limits: DivergenceLimits = DivergenceLimits()):
        super().__init__(scenario, robot=robot, stack=stack, references=references, limits=limits)
        self.stepper = stepper_for(self)

    def step(self) -> bool:
        """Advance one physics step. Returns False once the run has ended."""
        self.complete_if_due()
        if self.done:
            return False
        self.stepper.advance(self, self.step_index + 1)
        return not self.done

    def advance_to(self, t: float) -> bool:
        """Advance to simulated time ``t`` (s; whole physics steps, at most to the run's end)
        or until the run stops.  Returns False once the run has ended."""
        end_step = min(self.total_steps, int(round(t / self.config.dt)))
        started = time.perf_counter()
        try:
            if end_step > self.step_index and not self.done:
                self.stepper.advance(self, end_step)
            self.complete_if_due()
        finally:
            self.wall_time += time.perf_counter() - started
        return not self.done

    def run(self, until: float | None = None, progress=None) -> SimResult:
        """Step until ``until`` (s; default the scenario's end) or until the run stops.

        progress : optional callable ``progress(t, duration)``, called about 100 times.
        """
        end_step = self.total_steps if until is None else min(self.total_steps, int(round(until / self.config.dt)))
        report_every = max(1, self.total_steps // 100)
        started = time.perf_counter()
        try:
            while not self.done and self.step_index < end_step:
                self.stepper.advance(self, min(end_step, (self.step_index // report_every + 1) * report_every))
                if progress is not None:
                    progress(self.t, self.scenario.duration)
            self.complete_if_due()
        except KeyboardInterrupt:
            self.finish(ExitStatus.INTERRUPTED, f"interrupted at t = {self.t:.4g} s")
        finally:
            self.wall_time += time.perf_counter() - started
        return self.result()
