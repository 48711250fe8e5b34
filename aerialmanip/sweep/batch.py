"""The batch engine: N vehicles in lock-step, each segment of their schedule one compiled call.

Each vehicle is a lane: its own :class:`~aerialmanip.sim.run.Run` record is built
(initial state, the stack's reset and observer start, references, schedule with its
payloads and gusts) and keeps its log and result.  Lanes sharing their clocks, robot and
workspace layout are stepped together by :class:`~aerialmanip.sim.lanes.LaneStepper`
(the same stepper a single Simulator is a one-lane batch of): the stacks' fused ticks,
Pinocchio's ``aba`` and gravity per lane through :mod:`aerialmanip.native`, the
integrator, the log and the runaway checks, all in one kernel call per segment.

Lanes whose run a batch cannot step (a world with contact, sensors, motor lag or drag,
'model' compensation, a stack that is not compiled), and every lane where the compiled
plant cannot be built, run alone through the contract stepper, as a Simulator would (one
notice line says how many and why).  Results equal a Simulator per vehicle to rounding
(tested to 1e-9).
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor

from ..errors import AerialManipError
from ..sim import lanes as lanes_module
from ..sim.lanes import LaneStepper, plant
from ..sim.run import Run
from ..sim.steppers import ContractStepper
from ..sim.summary import summarize
from .rows import failed_row, row_from_summary

MAX_LANES = 256
"""Vehicles in lock-step at once: each keeps its whole log (about 1.3 MB for a 12 s
flight logged at 5 ms), so larger sweeps run in consecutive batches of this many."""


def cap_threads(threads: int) -> int:
    """Threads for pin's OpenMP pool and numba's together (at least 1); returns the cap."""
    threads = max(1, int(threads))
    numba = sys.modules.get("numba")
    if numba is not None:  # the compiled kernels share the same cores
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    return threads


def run_batch(vehicles, threads: int = 1, progress=None) -> list[dict]:
    """Rows of ``vehicles`` (in order), in batches of at most :data:`MAX_LANES`."""
    vehicles = list(vehicles)
    batches = [vehicles[i:i + MAX_LANES] for i in range(0, len(vehicles), MAX_LANES)]
    rows = []
    for number, batch in enumerate(batches):
        report = None if progress is None else (lambda done, total, n=number: progress(n * total + done, len(batches) * total))
        rows += _run_lanes(batch, threads, report)
    return rows


def _run_lanes(vehicles, threads: int, progress) -> list[dict]:
    """Rows of ``vehicles`` (in order); lanes sharing their clocks and shapes run as one batch."""
    threads = cap_threads(threads)
    rows: dict[int, dict] = {}
    batches = defaultdict(list)
    alone = []
    robots: dict = {}
    plants: dict = {}  # id(robot) -> its compiled plant can be had (checked once per robot)
    for vehicle in vehicles:
        try:
            scenario, robot = vehicle.build(robots=robots)
            run = Run(scenario, robot=robot)
            if id(robot) not in plants:
                plants[id(robot)] = plant(robot.model, threads) is not None
            together = run.batchable and plants[id(robot)]
            lane = Lane(vehicle, run)
        except AerialManipError as error:
            rows[vehicle.index] = failed_row(vehicle, str(error))
            continue
        (batches[lane.batch_key] if together else alone).append(lane)
    reasons = [lane.sim.unbatchable_reason for lane in alone if lane.sim.unbatchable_reason]
    if reasons:  # (lanes alone for want of the compiled plant: plant() has said so)
        print(f"sweep: {len(reasons)} of {len(vehicles)} vehicles fly one at a time ({reasons[0]}; "
              "a batch steps compiled stacks on the truth in empty space)", file=sys.stderr)
    for lanes in batches.values():
        BatchRun(lanes, threads).run(progress)
    for lane in alone:
        _fly_alone(lane.sim)
    for lanes in (*batches.values(), alone):
        for lane in lanes:
            rows[lane.vehicle.index] = lane.row()
    return [rows[vehicle.index] for vehicle in vehicles]


def _fly_alone(run: Run) -> None:
    """Fly ``run`` to its end through the contract stepper (what a Simulator of it would do)."""
    started = time.perf_counter()
    try:
        ContractStepper().advance(run, run.total_steps)
        run.complete_if_due()
    finally:
        run.wall_time += time.perf_counter() - started


class Lane:
    """One vehicle: its run (the run's pieces, log and result)."""

    def __init__(self, vehicle, run: Run):
        self.vehicle, self.sim = vehicle, run

    @property
    def batch_key(self):
        """Lanes with equal keys step together: the same clocks, robot and workspace layout."""
        config, stack = self.sim.config, self.sim.stack
        return (config.dt, config.integrator, config.control_every, config.joint_control_every, config.log_every,
                id(self.sim.robot), stack.W.size, stack.n_rotors)

    def row(self) -> dict:
        return row_from_summary(self.vehicle, summarize(self.sim.result()))


class BatchRun:
    """Lanes sharing a batch key, flown to their ends by lane steppers: one per thread, each
    over its share of the lanes (:func:`thread_groups`), running in parallel (the kernels
    release the GIL: the whole step, ticks, plant, integrator and log, runs on every core)."""

    def __init__(self, lanes: list[Lane], threads: int):
        self.lanes, self.threads = lanes, threads
        self.steppers = [LaneStepper([lane.sim for lane in group], threads=1) for group in thread_groups(lanes, threads)]

    def run(self, progress=None) -> None:
        """Fly every lane to its end; ``progress(done, total)`` about 100 times; Ctrl-C ends
        every vehicle interrupted where it is, each keeping what it flew."""
        total = max(lane.sim.total_steps for lane in self.lanes)
        report_every = max(1, total // 100)
        started = time.perf_counter()
        pool = ThreadPoolExecutor(len(self.steppers)) if len(self.steppers) > 1 else None
        done = 0
        try:
            while any(stepper.active for stepper in self.steppers):
                done = min(total, (done // report_every + 1) * report_every)
                self._advance_all(pool, done)
                if progress is not None:
                    progress(done, total)
        except KeyboardInterrupt:  # Ctrl-C: every vehicle keeps what it flew, the rows are written
            for stepper in self.steppers:
                stepper.interrupt()
        finally:
            if pool is not None:
                pool.shutdown(wait=True)
            elapsed = time.perf_counter() - started
            for lane in self.lanes:
                lane.sim.wall_time += elapsed

    def _advance_all(self, pool, end: int) -> None:
        if pool is None:
            for stepper in self.steppers:
                stepper.advance(end)
            return
        futures = [pool.submit(stepper.advance, end) for stepper in self.steppers]
        try:
            for future in futures:
                future.result()
        finally:  # a Ctrl-C while waiting: the threads finish their chunk before the lanes are interrupted
            for future in futures:
                future.exception()


def thread_groups(lanes: list, threads: int) -> list[list]:
    """``lanes`` cut into at most ``threads`` contiguous groups of at least
    :data:`~aerialmanip.sim.lanes.MIN_COLUMNS_PER_THREAD` lanes each (below that a thread's
    start-up costs more than it saves)."""
    count = max(1, min(threads, len(lanes) // lanes_module.MIN_COLUMNS_PER_THREAD))
    size = -(-len(lanes) // count)
    return [lanes[i:i + size] for i in range(0, len(lanes), size)]
