"""The batch engine: N vehicles in lock-step, the plant through ``pin.abaInParallel``.

Each vehicle is a lane: its own :class:`~aerialmanip.sim.simulator.Simulator` supplies
everything but the plant step (control stack and references, payload events, the
log, divergence checks, the result), driven tick by tick exactly as the Simulator's
own loop drives it.  The plant step is done for all lanes at once:

- the accelerations by ``pin.abaInParallel(threads, pool, Q, V, TAU)`` with one
  :class:`pin.ModelPool` per distinct model: lanes are grouped by robot and by the
  payloads attached so far (a pick-up moves a lane to another group);
- the gusts folded into ``tau[:6]`` as a body wrench (exact for the free flyer,
  whose motion subspace is the identity in the body frame);
- the integrator (RK4 in the exponential chart, or semi-implicit Euler, as
  :mod:`aerialmanip.sim.integrators`) with its linear algebra vectorised over the
  lanes' columns; ``pin.integrate`` and the chart's ``Jlog6`` per column.

The control stacks are stepped per lane through the contract (``stack.step``): the
loop in :meth:`BatchRun._control_all` is where compiled batch kernels plug in.
Results equal the per-vehicle Simulator to rounding (tested to 1e-9).
"""

from __future__ import annotations

import sys
from collections import defaultdict

import numpy as np
import pinocchio as pin

from ..errors import AerialManipError
from ..sim.result import ExitStatus
from ..sim.scenario import Payload
from ..sim.simulator import Simulator, gust_wrench_B
from ..sim.summary import summarize
from ..stack.contract import VehicleState
from .engines import failed_row, row_from_summary

MIN_COLUMNS_PER_THREAD = 16
"""A group of lanes uses a second thread from this many lanes per thread on: below it the
threads' start-up costs more than they save (2 threads are slower than 1 at N = 1)."""


def cap_threads(threads: int) -> int:
    """Threads for pin's OpenMP pool and numba's together (at least 1); returns the cap."""
    threads = max(1, int(threads))
    numba = sys.modules.get("numba")
    if numba is not None:  # the compiled control kernels share the same cores
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    return threads


MAX_LANES = 256
"""Vehicles in lock-step at once: each keeps its whole log (about 1.3 MB for a 12 s
flight logged at 5 ms), so larger sweeps run in consecutive batches of this many."""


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
    """Rows of ``vehicles`` (in order); vehicles sharing dt and integrator run as one batch."""
    threads = cap_threads(threads)
    rows: dict[int, dict] = {}
    lanes_by_clock = defaultdict(list)
    robots: dict = {}
    for vehicle in vehicles:
        try:
            scenario, robot = vehicle.build(robots=robots)
            simulator = Simulator(scenario, robot=robot)
        except AerialManipError as error:
            rows[vehicle.index] = failed_row(vehicle, str(error))
            continue
        key = (simulator.config.dt, simulator.config.integrator)
        lanes_by_clock[key].append(_Lane(vehicle, simulator, robot_key=scenario.robot or vehicle.urdf))
    for lanes in lanes_by_clock.values():
        BatchRun(lanes, threads).run(progress)
        for lane in lanes:
            rows[lane.vehicle.index] = lane.row()
    return [rows[vehicle.index] for vehicle in vehicles]


class _Lane:
    """One vehicle: its Simulator (pieces of a step, log, result) and its state."""

    def __init__(self, vehicle, simulator: Simulator, robot_key):
        self.vehicle, self.sim = vehicle, simulator
        self.robot_key = robot_key
        self.payloads: tuple = ()
        self.failure: str | None = None

    @property
    def model_key(self):
        return (self.robot_key, self.payloads)

    @property
    def active(self) -> bool:
        return self.sim.status is None and self.failure is None

    def row(self) -> dict:
        if self.failure is not None:
            return failed_row(self.vehicle, self.failure)
        return row_from_summary(self.vehicle, summarize(self.sim.result()))


class BatchRun:
    """Lanes sharing dt and integrator, stepped together (see the module doc)."""

    def __init__(self, lanes: list[_Lane], threads: int):
        self.lanes, self.threads = lanes, threads
        config = lanes[0].sim.config
        self.dt, self.integrator = config.dt, config.integrator
        self.model = lanes[0].sim.model.copy()  # for pin.integrate: the Lie group does not depend on inertias
        self._pools: dict = {}

    # -- the loop (mirrors Simulator._advance, one physics step for every lane) ---------------------
    def run(self, progress=None) -> None:
        k, total = 0, max(lane.sim.total_steps for lane in self.lanes)
        report_every = max(1, total // 100)
        try:
            while True:
                lanes = [lane for lane in self.lanes if lane.active and self._continues(lane, k)]
                if not lanes:
                    break
                self._step(lanes, k)
                k += 1
                if progress is not None and k % report_every == 0:
                    progress(k, total)
        except KeyboardInterrupt:  # Ctrl-C: every vehicle keeps what it flew, the rows are written
            for lane in self.lanes:
                if lane.active:
                    lane.sim._finish(ExitStatus.INTERRUPTED, f"interrupted at t = {lane.sim.t:.4g} s")

    def _continues(self, lane: _Lane, k: int) -> bool:
        sim = lane.sim
        if k < sim.total_steps:
            return True
        sim._finish(ExitStatus.COMPLETED, f"completed {sim.scenario.duration:g} s")
        return False

    def _step(self, lanes: list[_Lane], k: int) -> None:
        t = k * self.dt
        lanes = self._control_all(lanes, k, t)
        if not lanes:
            return
        Q = np.column_stack([lane.sim.q for lane in lanes])
        V = np.column_stack([lane.sim.v for lane in lanes])
        TAU = np.column_stack([self._generalized_force(lane, t) for lane in lanes])
        Q_next, V_next, A = self._integrate(lanes, Q, V, TAU)
        for i, lane in enumerate(lanes):
            self._finish_step(lane, k, t, Q_next[:, i].copy(), V_next[:, i].copy(), A[:, i].copy())

    def _control_all(self, lanes: list[_Lane], k: int, t: float) -> list[_Lane]:
        """Control and joint ticks and due payloads, per lane through the stack contract."""
        stepped = []
        for lane in lanes:
            sim = lane.sim
            config = sim.config
            try:
                if k % config.control_every == 0:
                    sim._control(t)
                elif k % config.joint_control_every == 0:
                    sim.tau = sim.stack.step_arm(t, sim._stack_state(t, sim.q, sim.v), sim._reference).tau  # sensors too
                if k >= sim._next_payload_step:
                    sim._apply_due_payloads(t)
                    lane.payloads = self._attached(sim)
            except AerialManipError as error:
                lane.failure = str(error)
                continue
            stepped.append(lane)
        return stepped

    @staticmethod
    def _attached(sim: Simulator):
        """The payloads attached to a lane's plant so far (its model's identity)."""
        payloads = sorted((e for e in sim.scenario.events if isinstance(e, Payload)), key=lambda e: e.time)
        attached = payloads[: len(payloads) - len(sim._payloads)]
        return tuple((p.mass, p.radius, p.frame) for p in attached)

    def _generalized_force(self, lane: _Lane, t: float) -> np.ndarray:
        """The held tau with the active gusts folded into the base's wrench."""
        sim = lane.sim
        wrench = gust_wrench_B(sim._gusts, t, sim.q) if sim._gusts else None
        if wrench is None:
            return sim.tau
        tau = sim.tau.copy()
        tau[:3] += wrench[0]
        tau[3:6] += wrench[1]
        return tau

    def _finish_step(self, lane: _Lane, k: int, t: float, q_next, v_next, a) -> None:
        sim = lane.sim
        sim._last_a = a
        if k % sim.config.log_every == 0:
            sim._record(t, a)
            if sim._diverged(q_next, v_next, t + self.dt):
                return
        sim.q, sim.v, sim.step_index = q_next, v_next, k + 1

    # -- the plant, batched -------------------------------------------------------------------------------
    def _accelerations(self, lanes: list[_Lane], Q, V, TAU) -> np.ndarray:
        """ddq (nv, n) of every lane: one abaInParallel per group of lanes sharing a model."""
        A = np.empty_like(V)
        groups = defaultdict(list)
        for i, lane in enumerate(lanes):
            groups[lane.model_key].append(i)
        for key, columns in groups.items():
            pool = self._pool(key, lanes[columns[0]].sim.model)
            columns = np.array(columns)
            threads = min(self.threads, max(1, len(columns) // MIN_COLUMNS_PER_THREAD))
            a = pin.abaInParallel(threads, pool, np.asfortranarray(Q[:, columns]), np.asfortranarray(V[:, columns]),
                                  np.asfortranarray(TAU[:, columns]))
            A[:, columns] = np.reshape(a, (V.shape[0], len(columns)), order="F")
        return A

    def _pool(self, key, model: pin.Model) -> pin.ModelPool:
        if key not in self._pools:
            self._pools[key] = pin.ModelPool(model, self.threads)  # the pool needs a model per thread
        return self._pools[key]

    def _integrate(self, lanes, Q, V, TAU):
        if self.integrator == "euler":
            A = self._accelerations(lanes, Q, V, TAU)
            V_next = V + A * self.dt
            return self._configurations(Q, V_next * self.dt), V_next, A
        return self._rk4(lanes, Q, V, TAU)

    def _rk4(self, lanes, Q, V, TAU):
        """RungeKutta4.step of aerialmanip.sim.integrators over the lanes' columns."""
        dt = self.dt
        a1 = self._accelerations(lanes, Q, V, TAU)
        theta2 = 0.5 * dt * V
        v2 = V + 0.5 * dt * a1
        a2 = self._accelerations(lanes, self._configurations(Q, theta2), v2, TAU)
        rate2 = self._chart_rates(theta2, v2)
        theta3 = 0.5 * dt * rate2
        v3 = V + 0.5 * dt * a2
        a3 = self._accelerations(lanes, self._configurations(Q, theta3), v3, TAU)
        rate3 = self._chart_rates(theta3, v3)
        theta4 = dt * rate3
        v4 = V + dt * a3
        a4 = self._accelerations(lanes, self._configurations(Q, theta4), v4, TAU)
        rate4 = self._chart_rates(theta4, v4)
        theta = dt / 6.0 * (V + 2.0 * rate2 + 2.0 * rate3 + rate4)
        V_next = V + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return self._configurations(Q, theta), V_next, a1

    def _configurations(self, Q, DQ) -> np.ndarray:
        """q (+) dq per column (``pin.integrate``)."""
        return np.column_stack([pin.integrate(self.model, Q[:, i], DQ[:, i]) for i in range(Q.shape[1])])

    @staticmethod
    def _chart_rates(theta, V) -> np.ndarray:
        """d theta / dt = Jexp(theta)^-1 v per column: ``Jlog6(exp6(theta))`` on the free-flyer block."""
        rate = V.copy()
        for i in range(V.shape[1]):
            rate[:6, i] = pin.Jlog6(pin.exp6(theta[:6, i])) @ V[:6, i]
        return rate
