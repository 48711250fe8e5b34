"""The lane stepper: runs in lock-step, each segment of their schedule one compiled call.

:class:`LaneStepper` advances N :class:`~aerialmanip.sim.run.Run` records (lanes) that
share their clocks and robot: a sweep's vehicles, or a single run (a Simulator is a
one-lane batch).  Between two events of the lanes' merged
:class:`~aerialmanip.sim.schedule.Schedule` one kernel call (:func:`lane_segment`) runs
every physics step of every lane with no Python in between:

- the lanes' stack workspaces lie end to end in one vector W and the fused ticks
  (:func:`~aerialmanip.stack.compiled.batch_tick`) run over them on reference rows
  sampled a chunk of ticks at a time (lanes flying the same references share rows);
- the plant is Pinocchio's own compiled ``aba`` and the joint PD's gravity its
  ``computeGeneralizedGravity``, each lane with its own inertias (its payloads), called
  through function pointers into :mod:`aerialmanip.native` (:func:`~aerialmanip.jit.call_packed`);
- a windy segment folds the gusts active at each step into tau[:6] as a body wrench
  (exact for the free flyer, whose motion subspace is the identity in the body frame);
- semi-implicit Euler, or RK4 in the exponential chart (the kernels of
  :mod:`aerialmanip.sim.integrators`);
- the log, the truth from the base's Newton-Euler balance (:func:`log_sample`), and
  runaways checked at log ticks (:func:`runaways`): the kernel returns at the first one.

Python runs only at segment boundaries: events (a payload attaches: the lane's plant
inertias are read again), runaways (the lane stops at its last finite state), lanes that
complete, log growth, reference chunks.  The plant needs the compiled loop of
:mod:`aerialmanip.native`; where it cannot be built, :func:`plant` says why (one notice)
and runs are stepped through the stack contract instead
(:class:`~aerialmanip.sim.steppers.ContractStepper`).
"""

from __future__ import annotations

import json
import math
from functools import partial

import numpy as np

from .. import native
from ..dynamics import INERTIA_PARAMS, base_wrench_terms, inertia_params
from ..errors import AerialManipError
from .. import jit
from ..jit import call_packed, kernel
from ..stack import layout as L
from ..stack.compiled import batch_arm_tick, batch_euler_advance, batch_gather, batch_scatter, batch_tick, workspace_offsets
from .integrators import Q_STAGE, Q_START, RK4_ROWS, rk4_stage
from .references import fill_references
from .result import ExitStatus
from .run import Run, add_gusts, gust_table, log_channel_shapes, per_unit_terms, state_measures
from .schedule import Schedule

MIN_COLUMNS_PER_THREAD = 16
"""A batch uses a second thread from this many lanes per thread on: below it the threads'
start-up costs more than they save (2 threads are slower than 1 at N = 1)."""

REFERENCE_TICKS = 1024
"""Control ticks whose reference rows are sampled together (a fixed source's)."""

LONGEST_SEGMENT = 1 << 14
"""Physics steps one kernel call runs at most (Ctrl-C and progress are seen between calls)."""

# the argument blocks of the plant's calls (rows of LaneStepper.blocks)
ABA_START_HELD, ABA_START_GUST, ABA_STAGE_HELD, ABA_STAGE_GUST, GRAVITY = range(5)
# the clock's numbers (the kernel's first array)
C_DT, C_CONTROL, C_JOINT, C_LOG, C_EULER, C_GRAVITY, C_NQ, C_NV, C_WIDTH = range(9)


def plant(robot_model, threads: int):
    """The compiled plant (:class:`~aerialmanip.native.BatchDynamics`) for a robot, or None
    where it cannot be had (the reason printed once, as one notice line), or where numba's
    JIT is off (``NUMBA_DISABLE_JIT=1``: the kernels could not call it)."""
    if jit.disabled():
        return None
    return native.batch_dynamics(robot_model, threads)


class LaneStepper:
    """Runs sharing their clocks, robot and workspace layout, stepped together (module doc).

    runs : :class:`~aerialmanip.sim.run.Run` records, each ``batchable``.  threads : at most
    this many threads for the plant.  dynamics : the compiled plant of the runs' robot
    (default: built, or :class:`~aerialmanip.native.Unavailable`).
    """

    def __init__(self, runs: list[Run], threads: int = 1, dynamics=None):
        self.runs, self.threads = list(runs), max(1, int(threads))
        first = self.runs[0]
        self.robot = first.robot
        self.schedule = Schedule.merged([run.schedule for run in self.runs])
        self.nq, self.nv, self.n = self.robot.nq, self.robot.nv, len(self.runs)
        self.native = dynamics if dynamics is not None else plant(self.robot.model, self.threads)
        if self.native is None:
            raise native.Unavailable("the compiled plant cannot be built here (see the notice above)")
        config = first.config
        self.clock = np.array([config.dt, config.control_every, config.joint_control_every, config.log_every,
                               config.integrator == "euler", self.robot.n_arm > 0 and self.native.arm_gravity,
                               self.nq, self.nv, L.reference_size(self.robot.n_arm)], dtype=float)
        self.dt = config.dt
        self.k = min(run.step_index for run in self.runs)
        self._share_workspaces()
        self.samples, self.LOG = 0, None
        self._share_logs(max(run.log_capacity for run in self.runs))
        self._references_by_lane()
        self.gusts = gust_table([run.gusts for run in self.runs])
        self.inertias = np.concatenate([inertia_params(run.model.inertias[1]) for run in self.runs])
        self.masses = np.array([run.robot.base_mass for run in self.runs])
        self.J_inv = np.linalg.inv(self.robot.base_inertia_B)
        self.payload_mass = np.array([run.payload_mass for run in self.runs])
        limits = first.limits
        self.limits = np.array([limits.position, limits.speed, limits.angular_rate, limits.joint_rate])
        self.functions = self.native.function_addresses
        self.active = [i for i, run in enumerate(self.runs) if not run.done]
        self._regroup()

    # -- set-up ---------------------------------------------------------------------------------------
    def _share_workspaces(self) -> None:
        self.stride = self.runs[0].stack.W.size
        self.W = np.zeros(self.n * self.stride)
        for i, run in enumerate(self.runs):
            run.bind_workspace(self.W[i * self.stride:(i + 1) * self.stride])

    def _share_logs(self, capacity: int) -> None:
        """One block LOG (samples, lanes, row) that every lane's log views (log_channel_shapes),
        holding ``capacity`` samples; what was logged is kept.  Sample-major: a logged sample's
        rows of all lanes are one contiguous stretch, written in order."""
        run = self.runs[0]
        shapes = log_channel_shapes(self.robot.n_arm, self.nq, self.nv, run.stack.n_rotors)
        width = sum(int(np.prod(shape)) for shape in shapes.values())
        block = np.zeros((capacity, self.n, width))
        if self.LOG is not None:  # growing: what was logged is kept
            block[:self.samples] = self.LOG[:self.samples]
        self.LOG = block
        for i, run in enumerate(self.runs):
            views, column = {}, 0
            for key, shape in shapes.items():
                size = int(np.prod(shape))
                views[key] = block[:, i, column] if shape == () else block[:, i, column:column + size]
                column += size
            run.log_into(views, run.log_size if run.done else self.samples)

    def _references_by_lane(self) -> None:
        """Lanes flying equal references share one source (and its sampled rows); equal as
        the scenario files write them (plain data), so that any profile compares."""
        self.sources, index, known = [], [], {}
        for run in self.runs:
            key = json.dumps(run.scenario.to_dict().get("references"), sort_keys=True, default=repr)
            if key not in known or not getattr(run.references, "fixed", False):
                known[key] = len(self.sources)
                self.sources.append(run.references)
            index.append(known[key])
        self.source_of_lane = np.array(index, dtype=np.int64)
        self.fixed = all(getattr(source, "fixed", False) for source in self.sources)
        self._rows_first, self._rows = 0, None

    def _reference_rows(self, tick: int, last_tick: int) -> int:
        """Make the rows hold ticks ``tick`` to ``last_tick`` at least where the sources are
        fixed (sampled REFERENCE_TICKS ahead), exactly those otherwise (a live operator's,
        sampled when asked); returns the last tick they hold."""
        if self._rows is None or not self._rows_first <= tick <= last_tick < self._rows_first + self._rows.shape[1]:
            every, dt = self.schedule.control_every, self.dt
            if self.fixed:
                last = max(run.total_steps for run in self.runs) // every + 1
                last_tick = max(last_tick, min(tick + REFERENCE_TICKS, last + 1) - 1)
            ticks = np.arange(tick, last_tick + 1)
            self._rows = np.stack([fill_references(source, ticks * every * dt, self.robot.n_arm)
                                   for source in self.sources])
            self._rows_first = tick
            self._flat_rows = self._rows.ravel()
            self._row_base = self.source_of_lane * (self._rows.shape[1] * self._rows.shape[2])
        return self._rows_first + self._rows.shape[1] - 1

    def _regroup(self) -> None:
        """The plant's columns: one per active lane, in order (after a lane stops)."""
        self.order = np.array(self.active, dtype=np.int64)
        count = len(self.order)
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
        if count:
            self.native.set_lanes([self.runs[i].model for i in self.order])
            batch_gather(self.W, self.stride, self.order, self.Q[Q_START], self.B[0], self.TAU)
            self._make_blocks()
        self._next_end = min((self.runs[i].total_steps for i in self.active), default=math.inf)
        self._event_steps = np.array([self.runs[i].next_event_step for i in self.active], dtype=float)

    def _make_blocks(self) -> None:
        """The plant's argument blocks (addresses of the arrays above, the lanes' inertias)."""
        count, threads = len(self.order), self.threads_for(len(self.order))
        # pin.aba's own (LOCAL) convention: a lane flies pin.aba's bits, whatever its company
        aba = partial(self.native.aba_block, threads, local=True)
        blocks = [aba(self.Q[Q_START], self.B[0], self.TAU, self.A),
                  aba(self.Q[Q_START], self.B[0], self.TAU_GUST, self.A),
                  aba(self.Q[Q_STAGE], self.B[4], self.TAU, self.stage_A),
                  aba(self.Q[Q_STAGE], self.B[4], self.TAU_GUST, self.stage_A)]
        gravity = (self.native.gravity_block(threads, count, self.Q[Q_START], self.G) if self.clock[C_GRAVITY]
                   else np.zeros_like(blocks[0]))
        width = max(len(block) for block in blocks + [gravity])
        self.blocks = np.zeros((5, width), dtype=np.int64)
        for row, block in enumerate(blocks + [gravity]):
            self.blocks[row, :len(block)] = block
        self.block_addresses = self.blocks.ctypes.data + np.arange(5, dtype=np.int64) * width * 8

    def threads_for(self, columns: int) -> int:
        return min(self.threads, max(1, columns // MIN_COLUMNS_PER_THREAD))

    # -- advancing ------------------------------------------------------------------------------------
    def advance(self, end: int) -> None:
        """Every active lane to physics step ``end`` (or until it stops): the lanes' runs
        hold their steps and logs afterwards, also on Ctrl-C."""
        try:
            while self.active:
                if self.k >= self._next_end:
                    self._complete(self.k)
                    continue
                if self.k >= end:
                    break
                self._segment(min(end, self._next_end))
        finally:
            self._sync()

    def _segment(self, end: int) -> None:
        """The next segment of the merged schedule before ``end``, in one kernel call (two
        around an event: the tick, the event's handler, then the step's plant)."""
        k, every, log_every = self.k, self.schedule.control_every, self.schedule.log_every
        # the steps before the log tick whose sample would take the last free row (one row is
        # kept for a final sample): a run as long as its log was sized for never grows it
        free = self.LOG.shape[0] - self.samples - 1
        room = -(-k // log_every) * log_every + free * log_every - k
        if room < 1:
            self._share_logs(2 * self.LOG.shape[0])
            return
        segment = next(self.schedule.segments(k, end, min(LONGEST_SEGMENT, room, REFERENCE_TICKS * every)))
        last_tick = self._reference_rows(k // every, (segment.stop - 1) // every)
        stop = min(segment.stop, (last_tick + 1) * every)
        if segment.event:
            self._kernel(k, k, tick_only=True)
            self._handle_events(k)
            if self.active:
                self._kernel(k, k + 1, skip_tick=True, windy=segment.windy)
        else:
            self._kernel(k, stop, windy=segment.windy)

    def _kernel(self, k: int, stop: int, tick_only: bool = False, skip_tick: bool = False, windy: bool = False) -> None:
        reached, samples, status = lane_segment(
            k, stop, tick_only, skip_tick, windy, self.clock, self.W, self.stride, self.order, self._flat_rows,
            self._row_base, self._rows_first, self.Q, self.B, self.TAU, self.TAU_GUST, self.A, self.stage_A, self.G,
            self.gusts, self.functions, self.block_addresses, self.inertias, self.masses, self.J_inv,
            self.payload_mass, self.LOG, self.samples, self._wrench, self.limits, self._flags, self._q_before,
            self._v_before)
        self.k, self.samples = int(reached), int(samples)
        if status < 0:
            raise RuntimeError(f"the compiled plant refused its arguments (code {-status})")
        if status > 0:
            self._stop_runaways(self.k)

    # -- events and lanes that stop -------------------------------------------------------------------
    def _handle_events(self, k: int) -> None:
        """The events due at step k, lane by lane (their runs' handlers), then the plant re-reads
        the inertias of the lanes whose plant changed.  A lane whose event cannot be applied (a
        payload on a frame its crafted model lacks: scenarios are checked before the run) ends
        diverged at step k with the reason; the others go on."""
        changed, failed = [], []
        for j in np.flatnonzero(self._event_steps <= k):
            i = int(self.order[j])
            run = self.runs[i]
            try:
                plant_changed = run.handle_events(k)
            except AerialManipError as error:
                run.advanced_to(k, self.samples)
                run.finish(ExitStatus.DIVERGED, str(error))
                failed.append(i)
                continue
            if plant_changed:
                changed.append(j)
                self.payload_mass[i] = run.payload_mass
                o = i * INERTIA_PARAMS
                self.inertias[o:o + INERTIA_PARAMS] = inertia_params(run.model.inertias[1])
            self._event_steps[j] = run.next_event_step
        if failed:  # a regrouping re-reads every lane's inertias and makes the blocks anew
            self.active = [i for i in self.active if i not in failed]
            self._regroup()
        elif changed and self.native.update_lanes(changed):
            self._make_blocks()

    def _stop_runaways(self, k: int) -> None:
        """Lanes whose state ran away during step k end diverged at the last finite state (the
        step undone), with the message of the state that ran away; the others took step k."""
        stopped = []
        for j in np.flatnonzero(self._flags):
            i = int(self.order[j])
            run = self.runs[i]
            run.advanced_to(k, self.samples)
            if run.check_divergence((k + 1) * self.dt):  # the message, from the state that ran away
                run.q[:] = self._q_before[j * self.nq:(j + 1) * self.nq]
                run.v[:] = self._v_before[j * self.nv:(j + 1) * self.nv]
                stopped.append(i)
        self.k = k + 1
        if stopped:
            self.active = [i for i in self.active if i not in stopped]
            self._regroup()

    def _complete(self, k: int) -> None:
        """Lanes whose run ends at step k complete, with their final sample: the state at the
        end, as the contract loop logs it (the last control tick's references, the held force).
        The compiled log writes it for every active lane at once, in row ``self.samples``:
        lanes that fly on overwrite theirs with their next sample."""
        final = self.samples > 0  # no step logs the state at the end (each logs its start)
        if final:
            lane_final_sample(k, self.clock, self.W, self.stride, self.order, self._flat_rows, self._row_base,
                              self._rows_first, self.Q, self.TAU, self.TAU_GUST, self.A, self.gusts, self.functions,
                              self.block_addresses, self.inertias, self.masses, self.J_inv, self.payload_mass,
                              self.LOG, self.samples, self._wrench)
        for i in self.active:
            run = self.runs[i]
            if run.total_steps <= k:
                run.advanced_to(k, self.samples + final)
                run.finish(ExitStatus.COMPLETED, f"completed {run.scenario.duration:g} s")
        self.active = [i for i in self.active if not self.runs[i].done]
        self._regroup()

    def _sync(self) -> None:
        """Every active lane's run holds the step reached, its log's size and the last
        step's acceleration (the live display's truth reads it)."""
        for j, i in enumerate(self.active):
            run = self.runs[i]
            run.advanced_to(self.k, self.samples)
            run.last_a[:] = self.A[j * self.nv:(j + 1) * self.nv]

    def interrupt(self) -> None:
        """Ctrl-C: every active lane ends interrupted at the step reached, keeping its log."""
        self._sync()
        for i in self.active:
            self.runs[i].finish(ExitStatus.INTERRUPTED, f"interrupted at t = {self.k * self.dt:.4g} s")
        self.active = []


class OneLane:
    """A Simulator's stepper when its run can be a one-lane batch: a :class:`LaneStepper`
    over that run alone (the ``advance(run, end_step)`` of the steppers)."""

    def __init__(self, run: Run, dynamics):
        self.lanes = LaneStepper([run], threads=1, dynamics=dynamics)

    def advance(self, run: Run, end_step: int) -> None:
        self.lanes.advance(end_step)


# -- the kernels ---------------------------------------------------------------------------------
@kernel
def lane_segment(k, stop, tick_only, skip_tick, windy, clock, W, stride, order, rows, row_base, rows_first,
                 Q, B, TAU, TAU_GUST, A, stage_A, G, gusts, functions, blocks, inertias, masses, J_inv,
                 payload_mass, LOG, samples, wrench, limits, flags, q_before, v_before):
    """Physics steps k..stop-1 of every lane ``order[j]`` (column j), as the module doc says;
    ``tick_only``: only step k's tick (an event's step: its handler runs before the plant);
    ``skip_tick``: step k's tick was run.  Returns (step reached, log samples, status): status
    0, or 1 when a lane ran away at a log tick (flags[j]; the step was taken for every lane,
    q_before / v_before hold the columns' state before it), or minus the plant's error code."""
    dt, control_every, joint_every, log_every = clock[C_DT], int(clock[C_CONTROL]), int(clock[C_JOINT]), int(clock[C_LOG])
    euler, has_gravity = clock[C_EULER] != 0.0, clock[C_GRAVITY] != 0.0
    nq, nv, width = int(clock[C_NQ]), int(clock[C_NV]), int(clock[C_WIDTH])
    count = order.size
    aba, gravity = functions[0], functions[1]
    while k < stop or tick_only:
        t = k * dt
        offset = (k // control_every - rows_first) * width
        if not skip_tick and k % joint_every == 0:
            if has_gravity:
                code = call_packed(gravity, blocks[GRAVITY])
                if code != 0:
                    return k, samples, -code
            if k % control_every == 0:
                batch_tick(W, stride, order, rows, row_base, offset, t, G, nv, TAU)
            else:
                batch_arm_tick(W, stride, order, rows, row_base, offset, G, nv, TAU)
        if tick_only:
            return k, samples, 0
        skip_tick = False
        force = TAU
        held_or_gust = 0
        if windy:
            TAU_GUST[:] = TAU
            add_gusts(TAU_GUST, nv, Q[Q_START], nq, order, gusts, t)
            force = TAU_GUST
            held_or_gust = 1
        logged = k % log_every == 0
        if logged:
            q_before[:] = Q[Q_START]
            v_before[:] = B[0]
        code = call_packed(aba, blocks[ABA_START_HELD + held_or_gust])
        if code != 0:
            return k, samples, -code
        if logged:
            log_sample(W, stride, order, rows, row_base, offset, A, force, inertias, masses, J_inv, payload_mass,
                       LOG, samples, t, wrench)
            samples += 1
        if euler:
            batch_euler_advance(W, stride, order, A, nv, dt, Q[Q_START], B[0])
        else:
            rk4_stage(B, Q, A, 1, count, dt)
            for stage in range(2, 5):
                code = call_packed(aba, blocks[ABA_STAGE_HELD + held_or_gust])
                if code != 0:
                    return k, samples, -code
                rk4_stage(B, Q, stage_A, stage, count, dt)
            batch_scatter(W, stride, order, Q[Q_STAGE], B[4])
            Q[Q_START, :] = Q[Q_STAGE]
            B[0, :] = B[4]
        if logged and runaways(W, stride, order, limits[0], limits[1], limits[2], limits[3], flags) > 0:
            return k, samples, 1
        k += 1
    return k, samples, 0


@kernel
def lane_final_sample(k, clock, W, stride, order, rows, row_base, rows_first, Q, TAU, TAU_GUST, A, gusts,
                      functions, blocks, inertias, masses, J_inv, payload_mass, LOG, s, wrench):
    """Row s of every lane's log at step k, a run's end: the state there, the references of the
    last control tick, the held force (with the gusts active at t), the truth from its
    acceleration."""
    dt, control_every, nq, nv, width = clock[C_DT], int(clock[C_CONTROL]), int(clock[C_NQ]), int(clock[C_NV]), int(clock[C_WIDTH])
    t = k * dt
    TAU_GUST[:] = TAU
    add_gusts(TAU_GUST, nv, Q[Q_START], nq, order, gusts, t)
    call_packed(functions[0], blocks[ABA_START_GUST])
    offset = ((k - 1) // control_every - rows_first) * width
    log_sample(W, stride, order, rows, row_base, offset, A, TAU_GUST, inertias, masses, J_inv, payload_mass, LOG, s, t, wrench)


@kernel
def log_sample(W, stride, lanes, ref, ref_base, ref_offset, A, TAU, inertias, masses, J_inv, payload_mass, LOG, s, t, wrench):
    """Row s of each vehicle's log, LOG[s, i, :], in the channel order of
    :func:`~aerialmanip.sim.run.log_channel_shapes`: the state at the step's start,
    the reference row, the stack's output and the truth the observers are after.

    The truth: the arm's reaction on the base is what the base body's own Newton-Euler
    terms need beyond the applied wrench, ``f_arm = I_B (a - a_g) + v x* I_B v - tau[:6]``
    (the balance tests/test_dynamics.py holds to ``pin.rnea``), with the plant's base
    inertia ``inertias[i]`` (a payload on the base changes it); then the thesis's per-unit
    F_a_W and T_B with the robot's nominal m_B = masses[i] and J_B^-1.  wrench: (6,) scratch.
    """
    for j in range(lanes.size):
        i = lanes[j]
        b = i * stride
        _, _, _, q, v, tau, rotors, _ = workspace_offsets(W, b)
        n = int(W[b + L.P0 + L.P_N_ARM])
        n_rotors = int(W[b + L.P0 + L.P_N_ROTORS])
        nv = 6 + n
        row = LOG[s, i]
        c = 0
        row[c] = t
        c += 1
        for k in range(nv + 1):
            row[c + k] = W[q + k]
        c += nv + 1
        for k in range(nv):
            row[c + k] = W[v + k]
        c += nv
        r = ref_base[i] + ref_offset
        c = _copy(ref, r + L.R_P, 3, row, c)
        c = _copy(ref, r + L.R_ARM, n, row, c)
        c = _copy(W, b + L.S_W_REF, 3, row, c)
        row[c] = W[b + L.S_THRUST]
        c += 1
        c = _copy(W, b + L.S_TORQUE, 3, row, c)
        c = _copy(W, tau + 6, n, row, c)
        c = _copy(W, rotors, n_rotors, row, c)
        # the truth, from the step's acceleration and the applied generalized force
        base_wrench_terms(W, q, W, v, A, j * nv, inertias, i * INERTIA_PARAMS, wrench, 0)
        for k in range(6):
            wrench[k] -= TAU[j * nv + k]
        F0, F1, F2, T0, T1, T2 = per_unit_terms(W, q, wrench, 0, masses[i], J_inv)
        c = _copy(W, b + L.S_FORCE + 3, 3, row, c)  # F_hat_W
        row[c], row[c + 1], row[c + 2] = F0, F1, F2
        c = _copy(W, b + L.S_TORQUE_OBS + 3, 3, row, c + 3)  # T_hat_B
        row[c], row[c + 1], row[c + 2] = T0, T1, T2
        c += 3
        c = _copy(W, b + L.S_FORCE, 3, row, c)  # v_hat_W
        c = _copy(W, b + L.S_TORQUE_OBS, 3, row, c)  # w_hat_B
        c = _copy(wrench, 0, 6, row, c)  # f_arm_B, tau_arm_B
        row[c] = payload_mass[i]
        row[c + 1] = W[b + L.S_ROTOR_SAT]
        row[c + 2] = W[b + L.S_ARM_SAT]
        row[c + 3] = W[b + L.S_ATT_ERR]


@kernel
def _copy(source, o, n, row, c):
    for k in range(n):
        row[c + k] = source[o + k]
    return c + n


@kernel
def runaways(W, stride, lanes, position, speed, angular_rate, joint_rate, flags):
    """flags[j] <- True where vehicle lanes[j]'s state is not finite or beyond a limit
    (:class:`~aerialmanip.sim.run.DivergenceLimits`); returns how many are."""
    count = 0
    for j in range(lanes.size):
        b = lanes[j] * stride
        _, _, _, q, v, _, _, _ = workspace_offsets(W, b)
        nv = 6 + int(W[b + L.P0 + L.P_N_ARM])
        finite, p, s, w, dq = state_measures(W[q:q + nv + 1], W[v:v + nv])
        flags[j] = not finite or p > position or s > speed or w > angular_rate or dq > joint_rate
        if flags[j]:
            count += 1
    return count
