"""The batch engine: N vehicles in lock-step, compiled, the plant through Pinocchio's ``aba``.

Each vehicle is a lane: its own :class:`~aerialmanip.sim.run.Run` record is built
(initial state, the stack's reset and observer start, references, schedule with its
payloads and gusts) and keeps its log and result; the engine is the batch stepper that
steps all lanes' runs together, through their public methods only:

- the lanes' stack workspaces lie end to end in one vector and one compiled call ticks
  them all (:func:`~aerialmanip.stack.compiled.batch_tick`), on reference rows sampled a
  chunk of ticks at a time and shared by lanes flying the same references;
- the joint PD's gravity g(q) by Pinocchio's ``computeGeneralizedGravity`` on the robot's
  nominal arm (what the controllers know; payloads are not told), and the accelerations
  by Pinocchio's ``aba`` on each lane's own plant model (its payloads), both in one
  compiled loop over the lanes (:mod:`aerialmanip.native`);
- where that loop cannot be built, ``pin.rneaInParallel`` at v = a = 0 and
  ``pin.abaInParallel(threads, pool, Q, V, TAU)`` with one :class:`pin.ModelPool` per
  distinct plant model instead (lanes grouped by the payloads attached so far): the same
  numbers bit for bit, slower once the vehicles carry different payloads;
- the gusts folded into ``tau[:6]`` as a body wrench (exact for the free flyer, whose
  motion subspace is the identity in the body frame);
- the integrator's glue (semi-implicit Euler, or RK4 in the exponential chart) compiled
  over the lanes' columns, with the same kernels as the Simulator's;
- the log compiled too, the truth from the base's Newton-Euler balance
  (:mod:`.kernels`), and runaways checked at log ticks.

Lanes whose run a batch cannot step (sensors, motor lag or drag, 'model' compensation,
a stack that is not compiled) run alone, each on a Simulator.  Results equal a
Simulator per vehicle to rounding (tested to 1e-9).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import defaultdict
from functools import partial

import numpy as np
import pinocchio as pin

from .. import native
from ..dynamics import INERTIA_PARAMS, inertia_params
from ..errors import AerialManipError
from ..sim.integrators import Q_STAGE, Q_START, RK4_ROWS, rk4_stage
from ..sim.references import fill_references
from ..sim.result import ExitStatus
from ..sim.run import Run, add_gusts, gust_table, log_channel_shapes
from ..sim.simulator import Simulator
from ..sim.summary import summarize
from ..stack.compiled import batch_arm_tick, batch_euler_advance, batch_gather, batch_scatter, batch_tick
from . import kernels
from .engines import failed_row, row_from_summary

MIN_COLUMNS_PER_THREAD = 16
"""A group of lanes uses a second thread from this many lanes per thread on: below it the
threads' start-up costs more than they save (2 threads are slower than 1 at N = 1)."""

MAX_LANES = 256
"""Vehicles in lock-step at once: each keeps its whole log (about 1.3 MB for a 12 s
flight logged at 5 ms), so larger sweeps run in consecutive batches of this many."""

REFERENCE_TICKS = 1024
"""Control ticks whose reference rows are sampled together."""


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
    for vehicle in vehicles:
        try:
            scenario, robot = vehicle.build(robots=robots)
            run = Run(scenario, robot=robot)
            lane = Lane(vehicle, run if run.batchable else Simulator(scenario, robot=robot),
                        robot_key=scenario.robot or vehicle.urdf)
        except AerialManipError as error:
            rows[vehicle.index] = failed_row(vehicle, str(error))
            continue
        (batches[lane.batch_key] if run.batchable else alone).append(lane)
    for lanes in batches.values():
        BatchRun(lanes, threads).run(progress)
    for lane in alone:
        lane.sim.run()
    for lanes in (*batches.values(), alone):
        for lane in lanes:
            rows[lane.vehicle.index] = lane.row()
    return [rows[vehicle.index] for vehicle in vehicles]


class Lane:
    """One vehicle: its run (the run's pieces, log and result; a Simulator when it runs
    alone) and its plant's identity."""

    def __init__(self, vehicle, run: Run, robot_key):
        self.vehicle, self.sim = vehicle, run
        self.robot_key = robot_key

    @property
    def batch_key(self):
        """Lanes with equal keys step together: the same clocks, robot and workspace layout."""
        config, stack = self.sim.config, self.sim.stack
        return (config.dt, config.integrator, config.control_every, config.joint_control_every, config.log_every,
                self.robot_key, stack.W.size, stack.n_rotors)

    @property
    def model_key(self):
        return (self.robot_key, self.sim.attached)

    def row(self) -> dict:
        return row_from_summary(self.vehicle, summarize(self.sim.result()))


class BatchRun:
    """Lanes sharing a batch key, stepped together (see the module doc)."""

    def __init__(self, lanes: list[Lane], threads: int):
        self.lanes, self.threads = lanes, threads
        first = lanes[0].sim
        config = first.config
        self.dt, self.euler = config.dt, config.integrator == "euler"
        self.control_every, self.joint_every, self.log_every = config.control_every, config.joint_control_every, config.log_every
        self.robot = first.robot
        self.nq, self.nv, self.n = self.robot.nq, self.robot.nv, len(lanes)
        self._share_workspaces()
        self._share_logs()
        self._references_by_lane()
        self.gusts = gust_table([lane.sim.gusts for lane in lanes])  # one table: the same kernel as each run's
        self._gust_window = _window(self.gusts)
        self.inertias = np.concatenate([inertia_params(lane.sim.model.inertias[1]) for lane in lanes])
        self.masses = np.array([lane.sim.robot.base_mass for lane in lanes])
        self.J_inv = np.linalg.inv(self.robot.base_inertia_B)
        self.payload_mass = np.zeros(self.n)
        limits = first.limits
        self.limits = (limits.position, limits.speed, limits.angular_rate, limits.joint_rate)
        self.native = native.batch_dynamics(self.robot.model, threads)  # None: the ModelPool path
        self._native_gravity = self.native is not None and self.native.arm_gravity
        self._gravity_pool = pin.ModelPool(self.robot.model, threads) if self.robot.n_arm and not self._native_gravity else None
        self._pools: dict = {}
        self.active = list(range(self.n))
        self._regroup()

    # -- set-up ---------------------------------------------------------------------------------------
    def _share_workspaces(self) -> None:
        self.stride = self.lanes[0].sim.stack.W.size
        self.W = np.zeros(self.n * self.stride)
        for i, lane in enumerate(self.lanes):
            lane.sim.bind_workspace(self.W[i * self.stride:(i + 1) * self.stride])

    def _share_logs(self) -> None:
        """One block LOG (samples, lanes, row) that every lane's log views (log_channel_shapes).
        Sample-major: a logged sample's rows of all lanes are one contiguous stretch, written
        in order (lane-major, each lane's row was a cache miss of its own: 0.06 us a step)."""
        sim = self.lanes[0].sim
        shapes = log_channel_shapes(self.robot.n_arm, self.nq, self.nv, sim.stack.n_rotors)
        width = sum(int(np.prod(shape)) for shape in shapes.values())
        capacity = max(lane.sim.log_capacity for lane in self.lanes)
        self.LOG = np.zeros((capacity, self.n, width))
        for i, lane in enumerate(self.lanes):
            views, column = {}, 0
            for key, shape in shapes.items():
                size = int(np.prod(shape))
                views[key] = self.LOG[:, i, column] if shape == () else self.LOG[:, i, column:column + size]
                column += size
            lane.sim.log_into(views)
        self.samples = 0

    def _references_by_lane(self) -> None:
        """Lanes flying equal references share one source (and its sampled rows); equal as
        the scenario files write them (plain data), so that any profile compares."""
        self.sources, index, known = [], [], {}
        for lane in self.lanes:
            key = json.dumps(lane.sim.scenario.to_dict().get("references"), sort_keys=True, default=repr)
            if key not in known:
                known[key] = len(self.sources)
                self.sources.append(lane.sim.references)
            index.append(known[key])
        self.source_of_lane = np.array(index, dtype=np.int64)
        self._rows_first, self._rows = 0, None

    def _reference_rows(self, tick: int):
        """(flat rows, row offset of ``tick``) with every source's rows for ``tick``."""
        if self._rows is None or not self._rows_first <= tick < self._rows_first + self._rows.shape[1]:
            every, dt = self.control_every, self.dt
            last = max(lane.sim.total_steps for lane in self.lanes) // every + 1
            ticks = np.arange(tick, min(tick + REFERENCE_TICKS, last + 1))
            self._rows = np.stack([fill_references(source, ticks * every * dt, self.robot.n_arm)
                                   for source in self.sources])
            self._rows_first = tick
            self._flat_rows = self._rows.ravel()
            self._row_base = self.source_of_lane * (self._rows.shape[1] * self._rows.shape[2])
        return self._flat_rows, (tick - self._rows_first) * self._rows.shape[2]

    def _regroup(self) -> None:
        """Order the active lanes by plant model: each group's columns are contiguous, so a
        slice of the column-major arrays is what its abaInParallel reads (the ModelPool
        plant's need; the compiled plant takes any order)."""
        by_model = defaultdict(list)
        for i in self.active:
            by_model[self.lanes[i].model_key].append(i)
        order, self.groups = [], []
        for key, members in by_model.items():
            start = len(order)
            order += members
            pool = None if self.native else self._plant(key, self.lanes[members[0]])
            self.groups.append((start, len(order), pool))
        self.order = np.array(order, dtype=np.int64)
        count = len(order)
        self.Q = np.zeros((2, count * self.nq))  # the step's start and a stage's configuration
        self.B = np.zeros((RK4_ROWS, count * self.nv))
        self.TAU = np.zeros(count * self.nv)
        self.TAU_GUST = np.zeros(count * self.nv)
        self.A = np.zeros(count * self.nv)
        self.stage_A = np.zeros(count * self.nv)
        self.G = np.zeros(count * self.nv)
        self._flags = np.zeros(count, dtype=np.bool_)
        self._wrench = np.zeros(6)
        self._q_before, self._v_before = np.zeros(count * self.nq), np.zeros(count * self.nv)
        if self.native is not None and count:
            self.native.set_lanes([self.lanes[i].sim.model for i in order])
        self._aba_calls = self._plant_calls()
        self._gravity_call = self._gravity()
        batch_gather(self.W, self.stride, self.order, self.Q[Q_START], self.B[0], self.TAU)
        self._payload_steps = np.full(self.n, math.inf)  # each lane's next pick-up step (inf: none, or inactive)
        for i in self.active:
            self._payload_steps[i] = self.lanes[i].sim.next_event_step
        self._next_payload = self._payload_steps.min()
        self._next_end = min((self.lanes[i].sim.total_steps for i in self.active), default=math.inf)

    def _plant(self, key, lane: Lane) -> pin.ModelPool:
        """The ModelPool of a plant model (a lone lane's too: ``pin.aba`` rounds differently
        from abaInParallel, and a lane's numbers must not depend on its company)."""
        if key not in self._pools:
            self._pools[key] = pin.ModelPool(lane.sim.model, self.threads)  # a model per thread
        return self._pools[key]

    # -- the loop (the Simulator's compiled loop, one physics step for every lane) ---------------------
    def run(self, progress=None) -> None:
        k, total = 0, max(lane.sim.total_steps for lane in self.lanes)
        report_every = max(1, total // 100)
        started = time.perf_counter()
        try:
            while self.active:
                if k >= self._next_end:
                    self._complete(k)
                    continue
                self._step(k)
                k += 1
                if progress is not None and k % report_every == 0:
                    progress(k, total)
        except KeyboardInterrupt:  # Ctrl-C: every vehicle keeps what it flew, the rows are written
            for i in self.active:
                self._set_steps(i, k)
                self.lanes[i].sim.finish(ExitStatus.INTERRUPTED, f"interrupted at t = {k * self.dt:.4g} s")
            self.active = []
        finally:
            elapsed = time.perf_counter() - started
            for lane in self.lanes:
                lane.sim.wall_time += elapsed

    def _step(self, k: int) -> None:
        """One physics step of every active lane.  Between steps Q[Q_START], B[0] and TAU hold
        the lanes' (q, v, tau) as columns (the plant's inputs): kept there by the integrator
        and the ticks, gathered afresh from the workspaces when the lanes are regrouped."""
        t, order = k * self.dt, self.order
        if k % self.joint_every == 0:
            self._control(k, t)
        if k >= self._next_payload:
            self._attach_payloads(k, t)
            order = self.order
        tau, force = self._applied_force(t)
        logged = k % self.log_every == 0
        if logged:  # kept to undo the step of a lane that runs away
            self._q_before[:], self._v_before[:] = self.Q[Q_START], self.B[0]
        if self.euler:
            self._accelerations("start", force)
            if logged:
                self._log(k // self.control_every, t, tau)
            batch_euler_advance(self.W, self.stride, order, self.A, self.nv, self.dt, self.Q[Q_START], self.B[0])
        else:
            self._rk4(logged, k, t, tau, force)
        if logged and kernels.runaways(self.W, self.stride, order, *self.limits, self._flags):
            self._stop_runaways(k)

    def _applied_force(self, t: float):
        """(the columns of the generalized force the plant applies at t, its name in the plant's
        calls): the stacks' held tau, or with the gusts active at t folded into a copy."""
        if not self._gust_window[0] <= t < self._gust_window[1]:
            return self.TAU, "held"
        self.TAU_GUST[:] = self.TAU
        add_gusts(self.TAU_GUST, self.nv, self.Q[Q_START], self.nq, self.order, self.gusts, t)
        return self.TAU_GUST, "gust"

    def _control(self, k: int, t: float) -> None:
        """A joint tick (and on control ticks the whole stack) for every active lane."""
        order, G = self.order, self.G
        if self._gravity_call is not None:
            self._gravity_call()
        rows, offset = self._reference_rows(k // self.control_every)
        if k % self.control_every == 0:
            batch_tick(self.W, self.stride, order, rows, self._row_base, offset, t, G, self.nv, self.TAU)
        else:
            batch_arm_tick(self.W, self.stride, order, rows, self._row_base, offset, G, self.nv, self.TAU)

    def _rk4(self, logged: bool, k: int, t: float, tau, force: str) -> None:
        """RungeKutta4.step over the columns: four accelerations, the chart glue compiled."""
        Q, B, count, dt = self.Q, self.B, len(self.order), self.dt
        self._accelerations("start", force)
        if logged:
            self._log(k // self.control_every, t, tau)  # the truth at the step's start needs a1
        rk4_stage(B, Q, self.A, 1, count, dt)
        for stage in (2, 3, 4):
            self._accelerations("stage", force)
            rk4_stage(B, Q, self.stage_A, stage, count, dt)
        batch_scatter(self.W, self.stride, self.order, Q[Q_STAGE], B[4])
        Q[Q_START], B[0] = Q[Q_STAGE], B[4]  # the next step starts where this one ended

    def _gravity(self):
        """The call that fills G with g(q) of every column, made once per grouping (None: no arm)."""
        count = len(self.order)
        if not self.robot.n_arm or not count:
            return None
        if self._native_gravity:  # the arm rows, all the joint PD reads
            return self.native.gravity(self.threads_for(count), count, self.Q[Q_START], self.G)
        rnea, pool, zeros = pin.rneaInParallel, self._gravity_pool, np.zeros((self.nv, count), order="F")
        Q, G, threads = self._columns(self.Q[Q_START], self.nq), self._columns(self.G, self.nv), self.threads_for(count)
        return lambda: rnea(threads, pool, Q, zeros, zeros, G)

    def _plant_calls(self) -> dict:
        """The plant's calls for each (configuration, velocity, force, result) the loop passes,
        made once per grouping (binding the arguments costs per call): one call of the
        compiled loop over every column, or one abaInParallel per group of lanes."""
        if self.native is not None:
            return self._native_calls()
        nq, nv, columns = self.nq, self.nv, self._columns
        arrays = {"start": (columns(self.Q[Q_START], nq), columns(self.B[0], nv)),
                  "stage": (columns(self.Q[Q_STAGE], nq), columns(self.B[4], nv))}
        forces = {"held": columns(self.TAU, nv), "gust": columns(self.TAU_GUST, nv)}
        results = {"start": columns(self.A, nv), "stage": columns(self.stage_A, nv)}
        calls = {}
        for point, (Q, V) in arrays.items():
            for force, TAU in forces.items():
                A = results[point]
                calls[point, force] = [partial(pin.abaInParallel, self.threads_for(end - start), pool, Q[:, start:end],
                                               V[:, start:end], TAU[:, start:end], A[:, start:end])
                                       for start, end, pool in self.groups]
        return calls

    def _native_calls(self) -> dict:
        if not len(self.order):
            return {}
        threads = self.threads_for(len(self.order))
        points = {"start": (self.Q[Q_START], self.B[0], self.A), "stage": (self.Q[Q_STAGE], self.B[4], self.stage_A)}
        forces = {"held": self.TAU, "gust": self.TAU_GUST}
        return {(point, force): [self.native.aba(threads, Q, V, TAU, A)]
                for point, (Q, V, A) in points.items() for force, TAU in forces.items()}

    def _accelerations(self, point: str, force: str) -> None:
        """ddq of every column at the step's start or a stage's point ('start', 'stage'), with
        the held or the gusty force."""
        for call in self._aba_calls[point, force]:
            call()

    def threads_for(self, columns: int) -> int:
        return min(self.threads, max(1, columns // MIN_COLUMNS_PER_THREAD))

    @staticmethod
    def _columns(flat: np.ndarray, rows: int) -> np.ndarray:
        """The column-major (rows, n) view of a flat array (no copy)."""
        return flat.reshape((rows, -1), order="F")

    # -- events ---------------------------------------------------------------------------------------
    def _attach_payloads(self, k: int, t: float) -> None:
        picked = [int(i) for i in np.flatnonzero(self._payload_steps <= k)]  # active lanes due now
        for i in picked:
            sim = self.lanes[i].sim
            try:
                sim.handle_events(k)
            except AerialManipError as error:  # checked before the run; kept for a crafted model
                self._set_steps(i, k)
                sim.finish(ExitStatus.DIVERGED, str(error))
                continue
            self._payload_steps[i] = sim.next_event_step
            self.payload_mass[i] = sim.payload_mass
            o = i * INERTIA_PARAMS
            self.inertias[o:o + INERTIA_PARAMS] = inertia_params(sim.model.inertias[1])
        if self.native is not None and all(self.lanes[i].sim.status is None for i in picked):
            self._reload_plant(picked)  # the lanes keep their columns: only their inertias changed
            return
        self.active = [i for i in self.active if self.lanes[i].sim.status is None]
        self._regroup()

    def _reload_plant(self, picked: list[int]) -> None:
        """After pick-ups, with the compiled plant: read the inertias of the lanes that picked
        up again (regrouping would rebuild every lane's columns and calls at each pick-up)."""
        columns = np.flatnonzero(np.isin(self.order, picked))
        if self.native.update_lanes(columns):
            self._aba_calls = self._plant_calls()
        self._next_payload = self._payload_steps.min()

    def _log(self, tick: int, t: float, tau, advance: bool = True) -> None:
        """Row ``self.samples`` of every active lane's log: the state at t, the references of
        control tick ``tick`` (the last one run), the stack's output, and the truth from A;
        ``advance``: the row is kept (the next sample goes in the next row)."""
        rows, offset = self._reference_rows(tick)
        kernels.log_sample(self.W, self.stride, self.order, rows, self._row_base, offset, self.A, tau,
                           self.inertias, self.masses, self.J_inv, self.payload_mass, self.LOG, self.samples, t,
                           self._wrench)
        self.samples += advance

    def _stop_runaways(self, k: int) -> None:
        """Lanes whose state ran away end diverged at the last finite state (the step undone)."""
        stopped = []
        for j in np.flatnonzero(self._flags):
            i = int(self.order[j])
            sim = self.lanes[i].sim
            self._set_steps(i, k)
            if sim.check_divergence((k + 1) * self.dt):  # the message, from the state that ran away
                sim.q[:] = self._q_before[j * self.nq:(j + 1) * self.nq]
                sim.v[:] = self._v_before[j * self.nv:(j + 1) * self.nv]
                stopped.append(i)
        if stopped:
            self.active = [i for i in self.active if i not in stopped]
            self._regroup()

    def _complete(self, k: int) -> None:
        """Lanes whose run ends at step k complete, with their final sample: the state at the
        end, as the Simulator logs it (the last control tick's references, the held force).
        The compiled log writes it for every active lane at once, in row ``self.samples``:
        lanes that fly on overwrite theirs with their next sample."""
        final = self.samples > 0  # no step logs the state at the end (each logs its start)
        if final:
            t = k * self.dt
            tau, force = self._applied_force(t)
            self._accelerations("start", force)
            self._log((k - 1) // self.control_every, t, tau, advance=False)
        for i in self.active:
            sim = self.lanes[i].sim
            if sim.total_steps <= k:
                self._set_steps(i, k, samples=self.samples + final)
                sim.finish(ExitStatus.COMPLETED, f"completed {sim.scenario.duration:g} s")
        self.active = [i for i in self.active if self.lanes[i].sim.status is None]
        self._regroup()

    def _set_steps(self, i: int, k: int, samples: int | None = None) -> None:
        """Lane i's Simulator: k steps taken and ``samples`` (default: the batch's) in its log."""
        self.lanes[i].sim.advanced_to(k, self.samples if samples is None else samples)


def _window(gusts: np.ndarray) -> tuple[float, float]:
    """[first start, last end) of all gusts: outside it no lane needs the gust kernel."""
    starts, ends = gusts[:, :, 0], gusts[:, :, 1]
    real = np.isfinite(starts)
    if not real.any():
        return math.inf, -math.inf
    return float(starts[real].min()), float(ends[real].max())

