"""The one schedule of a run: its rates and its events, as event-free segments.

Every stepper (the contract loop, the fused compiled loop, the batch engine) advances a
run through the segments of its :class:`Schedule` and nothing else decides when a tick,
a log sample or an event happens.

Rates are whole multiples of the physics step dt (:class:`~aerialmanip.sim.scenario.SimConfig`):
at physics step k (t = k dt)

- a joint tick when ``k % joint_every == 0``, and the whole stack's tick (observers,
  controllers, allocation) when also ``k % control_every == 0`` (the joint loop divides
  the control loop);
- a log sample of the state at the step's start when ``k % log_every == 0``.

Events happen at the physics step they fall on, between that step's tick and its plant
step (the controllers are never told of them):

- ``payload``: a mass attaches to the plant (step ``ceil(time / dt)``);
- ``grip`` / ``release``: the gripper closes on the object in reach / opens (the same step rule);
- ``gust``: an external wrench acts while ``start <= t < end``; the steps that may see a
  gust form *windy* segments (the stepper then folds the gusts in), the others need not
  look.

:meth:`Schedule.segments` cuts ``[k, end)`` into :class:`Segment` s: a segment starting at
an event's step carries it (``event``: its handler runs after the tick of the segment's
first step, before the plant) and lasts that one step; every other segment is event-free.
Adding an event kind means a step here and a handler in :class:`~aerialmanip.sim.run.Run`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EVENT_KINDS = ("payload", "grip", "release")
"""Events that change the plant at a step (handled by :meth:`~aerialmanip.sim.run.Run.handle_events`)."""


def event_step(time: float, dt: float) -> int:
    """The physics step an event at ``time`` (s) falls on: the first k with k dt >= time
    (to a billionth of a step, so that a time written as a multiple of dt lands on it)."""
    return max(0, math.ceil(time / dt - 1e-9))


@dataclass(frozen=True)
class Segment:
    """Physics steps ``start`` to ``stop - 1``.  ``event``: the segment is the one step of an
    event (its handler runs between the tick and the plant).  ``windy``: a gust may act
    during it (the stepper folds in the gusts active at each step's time)."""

    start: int
    stop: int
    event: bool = False
    windy: bool = False


class Schedule:
    """The clock of one run: rates in physics steps, the run's length and its events.

    config : :class:`~aerialmanip.sim.scenario.SimConfig` (dt s and the multiples of dt).
    total_steps : the run's length in physics steps.  events : the scenario's events
    (Payload, Grip, Release at a step; Gust over a window).
    """

    def __init__(self, config, total_steps: int, events=()):
        from .scenario import TIMED_EVENTS, Gust

        self.dt = config.dt
        self.control_every = config.control_every
        self.joint_every = config.joint_control_every
        self.log_every = config.log_every
        self.total_steps = int(total_steps)
        self._event_steps = sorted({event_step(e.time, self.dt) for e in events if isinstance(e, TIMED_EVENTS)})
        # each gust's window, widened by a step on either side: rounding of k dt never hides a gust
        self._windows = sorted((max(0, math.floor(g.start / self.dt) - 1), math.ceil(g.end / self.dt) + 1)
                               for g in events if isinstance(g, Gust))

    @classmethod
    def merged(cls, schedules) -> "Schedule":
        """The schedule of runs stepped together (a batch): their common rates, every run's
        event steps and gust windows, the longest run's length.  Raises ValueError when the
        rates differ."""
        schedules = list(schedules)
        rates = {(s.dt, s.control_every, s.joint_every, s.log_every) for s in schedules}
        if len(rates) != 1:
            raise ValueError(f"runs stepped together need the same rates, got {sorted(rates)}")
        merged = cls.__new__(cls)
        merged.dt, merged.control_every, merged.joint_every, merged.log_every = rates.pop()
        merged.total_steps = max(s.total_steps for s in schedules)
        merged._event_steps = sorted({step for s in schedules for step in s._event_steps})
        merged._windows = sorted({window for s in schedules for window in s._windows})
        return merged

    # -- ticks ----------------------------------------------------------------------------------
    def is_control(self, k: int) -> bool:
        return k % self.control_every == 0

    def is_joint(self, k: int) -> bool:
        return k % self.joint_every == 0

    def is_log(self, k: int) -> bool:
        return k % self.log_every == 0

    def control_tick(self, k: int) -> int:
        """Index of the last control tick at or before step k."""
        return k // self.control_every

    # -- events -----------------------------------------------------------------------------------
    def next_event(self, k: int) -> float:
        """The first event step at or after k (inf: none)."""
        for step in self._event_steps:
            if step >= k:
                return step
        return math.inf

    def windy(self, start: int, stop: int) -> bool:
        """True when a gust may act during steps [start, stop)."""
        return any(first < stop and start < last for first, last in self._windows)

    def _wind_edge(self, k: int) -> float:
        """The next step after k at which windiness may change (inf: none)."""
        edges = [edge for window in self._windows for edge in window if edge > k]
        return min(edges, default=math.inf)

    def segments(self, k: int, end: int, longest: int | None = None):
        """The segments of steps [k, end) (module doc), in order; ``longest``: no segment is
        longer (a stepper's chunk)."""
        while k < end:
            if self.next_event(k) == k:
                yield Segment(k, k + 1, event=True, windy=self.windy(k, k + 1))
                k += 1
                continue
            stop = min(end, self.next_event(k), self._wind_edge(k))
            if longest is not None:
                stop = min(stop, k + longest)
            stop = int(stop)
            yield Segment(k, stop, windy=self.windy(k, stop))
            k = stop
