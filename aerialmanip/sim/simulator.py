"""The coupled simulator: ``pin.aba`` on the free-flyer model, nothing approximated.

One physics step k (t = k dt), read top to bottom:

1. on a control tick: references at t, then the control stack (observers,
   controllers, allocation, limits) gives the generalized force tau (nv,): the
   achieved rotor wrench on the base and the arm's joint torques, held until the
   next tick (zero-order hold);
2. events: a payload due attaches to the plant (the controllers are not told); a
   gust adds an external wrench on the body;
3. the integrator advances (q, v) on the manifold and returns the acceleration at
   the step's start;
4. on a log tick: the state, the commands, the estimates and the truth the
   observers are after (the arm's reaction from ``pin.rnea`` at that state and its
   actual acceleration) are logged.

Divergence (NaN, inf, or a runaway state) stops the run with status ``diverged``
and a message; what was logged is kept.  Ctrl-C stops it with status
``interrupted``, also keeping the data.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import __version__
from ..dynamics import arm_reaction_from_rnea
from ..errors import ConfigError
from ..jit import kernel
from ..lie import rotation_of_normalised_quaternion
from ..stack.compiled import CompiledStack, advance_one, arm_tick, arm_tick_one, euler_advance, stack_tick, tick_one
from ..stack.contract import ControlStack, ReferenceSource, VehicleState
from ..stack.layout import R_ARM, R_P, pack_reference, reference_size
from ..stack.stacks import plant_rotors
from .integrators import make_integrator
from .observer_start import initial_estimates
from .plant_effects import PlantEffects
from .result import ExitStatus, SimResult
from .references import ScenarioReferences, fill_references
from .scenario import Gust, Payload, Scenario


REFERENCE_CHUNK = 4096
"""Control ticks whose references are sampled together (the compiled loop's chunk)."""
LOG_INITIAL_CAPACITY = 1 << 16
"""Samples the log holds before it first grows (it doubles each time it is full)."""


@dataclass(frozen=True)
class DivergenceLimits:
    """A state beyond these is a runaway: position (m), speed (m/s), angular rate (rad/s),
    joint rate (rad/s)."""

    position: float = 1e4
    speed: float = 1e3
    angular_rate: float = 1e3
    joint_rate: float = 1e4


class Simulator:
    """Run a :class:`Scenario` on the coupled model. ``step()`` / ``run(until=...)``."""

    def __init__(self, scenario: Scenario, robot=None, stack: ControlStack | None = None,
                 references: ReferenceSource | None = None, limits: DivergenceLimits = DivergenceLimits()):
        """scenario : what to run.  robot : a loaded robot (default: ``load(scenario.robot)``).
        stack : a :class:`~aerialmanip.stack.contract.ControlStack` (default: the scenario's).
        references : a :class:`~aerialmanip.stack.contract.ReferenceSource` (default: the
        scenario's profiles).  limits : what counts as a runaway state."""
        from ..robot import load
        from ..stack import make_stack

        self.scenario = scenario
        self.robot = robot if robot is not None else load(scenario.robot)
        self.config = scenario.sim
        self.limits = limits
        # The plant owns a copy of the model: a payload changes its inertia, not the robot's.
        self.model = self.robot.model.copy()
        self.data = self.model.createData()
        self.truth_data = self.model.createData()
        self.integrator = make_integrator(self.config.integrator, self.model, self.data)
        self._last_a = np.zeros(self.model.nv)
        if stack is None:
            stack = make_stack(scenario.stack_config(), self.robot, oracle=self._true_disturbance)
        self.stack = stack
        # Plant effects (issue 11): motor lag and body drag between the stack's output and the plant; None: ideal.
        self.plant_effects = PlantEffects.for_scenario(
            scenario, self.robot, plant_rotors(scenario.rotor_layout, self.robot), n_commands=self.stack.n_rotors)
        self._rotor_command = np.zeros(self.stack.n_rotors)
        self.references = references if references is not None else ScenarioReferences(
            scenario.references, self.robot.n_arm, joint_names=self.robot.arm_joint_names, robot=self.robot.label)
        self._payloads = sorted((e for e in scenario.events if isinstance(e, Payload)), key=lambda e: e.time)
        self._gusts = [e for e in scenario.events if isinstance(e, Gust)]
        self._gust_table = gust_table([self._gusts])
        self._payload_mass = 0.0
        self._next_payload_step = self._payload_step()
        self.step_index = 0
        self.total_steps = int(round(scenario.duration / self.config.dt))
        self._rows_cache = None  # (first tick, packed reference rows) of a fixed reference source
        self.q, self.v = self._initial_state()
        self.tau = np.zeros(self.model.nv)
        self.sensing = _make_sensing(scenario, self.robot)  # None: the stack reads the truth
        # Observers start at the arm's static reaction when the run starts in hover (observer_start's rule).
        self.stack.reset(0.0, self._stack_state(0.0, self.q, self.v),
                         *initial_estimates(scenario, self.robot, self.q, self.v, self.references))
        # The compiled loop serves the common case: the stack reads the truth and the plant
        # has no motor lag or drag; then the plant state lives in the stack's workspace.
        self._compiled = isinstance(self.stack, CompiledStack) and self.sensing is None and self.plant_effects is None
        if self._compiled:
            self.q, self.v, self.tau = self.stack.q, self.stack.v, self.stack.tau
        self.status: ExitStatus | None = None
        self.message = ""
        self.wall_time = 0.0
        # Long (or open-ended, live) runs start with a bounded log that grows as needed.
        capacity = min(self.total_steps // self.config.log_every + 2, LOG_INITIAL_CAPACITY)
        self._log = _Log(self.robot, capacity, self.stack.n_rotors)
        self._m_B, self._J_B_inv = self.robot.base_mass, np.linalg.inv(self.robot.base_inertia_B)

    # -- state -----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time, s (an integer number of physics steps)."""
        return self.step_index * self.config.dt

    @property
    def done(self) -> bool:
        return self.status is not None

    def _initial_state(self):
        init = self.scenario.initial
        q_arm = init.q_arm if init.q_arm is not None else np.zeros(self.robot.n_arm)
        if len(q_arm) != self.robot.n_arm:
            raise ConfigError(f"initial q_arm has {len(q_arm)} entries, {self.robot.label} has {self.robot.n_arm} arm joints")
        R_WB = pin.rpy.rpyToMatrix(*init.rpy)
        q = self.robot.configuration(p_WB=init.p_WB, R_WB=R_WB, q_arm=q_arm)
        v = self.robot.velocity(v_B=R_WB.T @ np.array(init.v_W), w_B=init.w_B)
        return q, v

    # -- stepping ------------------------------------------------------------------------
    def step(self) -> bool:
        """Advance one physics step. Returns False once the run has ended."""
        if self.status is None and self.step_index >= self.total_steps:
            self._finish(ExitStatus.COMPLETED, f"completed {self.scenario.duration:g} s")
        if self.status is not None:
            return False
        self._advance(self.step_index + 1)
        return self.status is None

    def run(self, until: float | None = None, progress=None) -> SimResult:
        """Step until ``until`` (s; default the scenario's end) or until the run stops.

        progress : optional callable ``progress(t, duration)``, called about 100 times.
        """
        end_step = self.total_steps if until is None else min(self.total_steps, int(round(until / self.config.dt)))
        report_every = max(1, self.total_steps // 100)
        started = time.perf_counter()
        try:
            while self.status is None and self.step_index < end_step:
                self._advance(min(end_step, (self.step_index // report_every + 1) * report_every))
                if progress is not None:
                    progress(self.t, self.scenario.duration)
            if self.status is None and self.step_index >= self.total_steps:
                self._finish(ExitStatus.COMPLETED, f"completed {self.scenario.duration:g} s")
        except KeyboardInterrupt:
            self._finish(ExitStatus.INTERRUPTED, f"interrupted at t = {self.t:.4g} s")
        finally:
            self.wall_time += time.perf_counter() - started
        return self.result()

    def _advance(self, end_step: int) -> None:
        """Physics steps up to ``end_step``."""
        if self._compiled:
            self._advance_compiled(end_step)
        else:
            self._advance_generic(end_step)

    def _advance_generic(self, end_step: int) -> None:
        """Any ControlStack, through the contract: a sample and a step per tick."""
        config, stack = self.config, self.stack
        dt, control_every, joint_every, log_every = config.dt, config.control_every, config.joint_control_every, config.log_every
        integrate = self.integrator.step
        q, v, k = self.q, self.v, self.step_index
        try:
            while k < end_step:
                t = k * dt
                if k % control_every == 0:
                    self.q, self.v = q, v
                    self._control(t)
                elif k % joint_every == 0:
                    self.tau = stack.step_arm(t, self._stack_state(t, q, v), self._reference).tau
                if k >= self._next_payload_step:
                    self._apply_due_payloads(t)
                tau = self.tau
                if self.plant_effects is not None:  # PLANT EFFECTS HOOK (issue 11): lag and drag, see plant_effects
                    tau = self.plant_effects.apply(tau, self._rotor_command, v, dt)
                q_next, v_next, a = integrate(q, v, tau, self._external_wrench(t, q), dt)
                self._last_a = a
                if k % log_every == 0:
                    self.q, self.v = q, v
                    self._record(t, a)
                    if self._diverged(q_next, v_next, t + dt):
                        return
                q, v, k = q_next, v_next, k + 1
        finally:
            self.q, self.v, self.step_index = q, v, k

    def _advance_compiled(self, end_step: int) -> None:
        """The hot loop for a compiled stack (locals only): one kernel call per control
        tick, references sampled a chunk of ticks at a time, and with semi-implicit Euler
        the plant's step compiled around ``pin.aba`` too.  The plant state lives in the
        stack's workspace (``self.q``, ``self.v`` are views of it)."""
        config, stack = self.config, self.stack
        dt, control_every, joint_every, log_every = config.dt, config.control_every, config.joint_control_every, config.log_every
        W, q, v, tau = stack.W, stack.q, stack.v, stack.tau
        gravity, gravity_args = stack.gravity_function()
        model, data, aba = self.model, self.data, pin.aba
        euler = config.integrator == "euler"
        integrate = self.integrator.step
        external_wrench = self._external_wrench if self._gusts else None
        oracle = stack.load_oracle if stack.needs_oracle else None
        k = self.step_index
        try:
            while k < end_step:
                chunk_end = min(end_step, k + REFERENCE_CHUNK * control_every, self._next_payload_step)
                payload_step = chunk_end <= k  # a payload attaches during this step: take it alone
                if payload_step:
                    chunk_end = k + 1
                rows, first_tick = self._reference_rows(k, chunk_end)
                flat, width = rows.ravel(), rows.shape[1]
                if euler and external_wrench is None and oracle is None and not payload_step:
                    k = self._euler_chunk(k, chunk_end, rows, first_tick, gravity, gravity_args)
                    if self.status is not None:
                        return
                    continue
                while k < chunk_end:
                    if k % joint_every == 0:
                        g = gravity(*gravity_args)
                        row = (k // control_every - first_tick) * width
                        if k % control_every == 0:
                            if oracle is not None:
                                oracle()
                            stack_tick(W, 0, flat, row, k * dt, g, 0)
                        else:
                            arm_tick(W, 0, flat, row, g, 0)
                    if k >= self._next_payload_step:
                        self._apply_due_payloads(k * dt)
                    f_ext = None if external_wrench is None else external_wrench(k * dt, q)
                    if euler:
                        a = aba(model, data, q, v, tau) if f_ext is None else aba(model, data, q, v, tau, f_ext)
                    else:
                        q_next, v_next, a = integrate(q, v, tau, f_ext, dt)
                    self._last_a = a  # the 'model' oracle's acceleration at the next tick
                    logged = k % log_every == 0
                    if logged:
                        self._row = rows[k // control_every - first_tick]
                        self._record(k * dt, a)
                        before = q.copy(), v.copy()
                    if euler:
                        euler_advance(W, 0, a, 0, dt)
                    else:
                        q[:], v[:] = q_next, v_next
                    k += 1
                    if logged and self._diverged(q, v, k * dt):
                        k = self._undo_diverged_step(k, before)
                        return
        finally:
            self.step_index = k

    def _euler_chunk(self, k, end, rows, first_tick, gravity, gravity_args) -> int:
        """Steps k..end-1 with semi-implicit Euler, no gusts, no oracle: the tightest loop
        (no per-step branches but the tick schedule; counters instead of modulo; each
        compiled call with the fewest arguments, since numba's dispatch costs per argument)."""
        config, stack = self.config, self.stack
        dt, control_every, joint_every, log_every = config.dt, config.control_every, config.joint_control_every, config.log_every
        W, q, v, tau = stack.W, stack.q, stack.v, stack.tau
        model, data, aba = self.model, self.data, pin.aba
        flat, width = rows.ravel(), rows.shape[1]
        to_joint, to_control, to_log = (-k) % joint_every, (-k) % control_every, (-k) % log_every
        row = (k // control_every - first_tick) * width  # the current tick's reference row
        a = None
        if control_every == 1:  # control at every physics step (the literal form's rates): no schedule
            return self._euler_every_step(k, end, rows, first_tick, gravity, gravity_args)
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
                    if self._logged_euler_step(k, a, rows[k // control_every - first_tick]):
                        return k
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
            if a is not None:
                self._last_a = a
        return k

    def _euler_every_step(self, k, end, rows, first_tick, gravity, gravity_args) -> int:
        """:meth:`_euler_chunk` when every physics step is a control tick."""
        config, stack = self.config, self.stack
        dt, log_every = config.dt, config.log_every
        W, q, v, tau = stack.W, stack.q, stack.v, stack.tau
        model, data, aba = self.model, self.data, pin.aba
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
                    if self._logged_euler_step(k, a, rows[k - first_tick]):
                        return k
                    k += 1
                else:
                    advance_one(W, a, dt)
                    k += 1
                row += width
        finally:
            if a is not None:
                self._last_a = a
        return k

    def _logged_euler_step(self, k: int, a, row) -> bool:
        """A log tick of the compiled Euler loops: record step k, take it, check the state.

        Returns True when the run diverged; then the step is undone (the run stops at the
        last finite state, as the generic loop, which never commits it) and k is kept.
        """
        self._row = row
        self._record(k * self.config.dt, a)
        q, v = self.stack.q, self.stack.v
        before = q.copy(), v.copy()
        advance_one(self.stack.W, a, self.config.dt)
        if self._diverged(q, v, (k + 1) * self.config.dt):
            q[:], v[:] = before
            return True
        return False

    def _undo_diverged_step(self, k: int, before) -> int:
        """A run stops at the last finite state: the step that diverged is not kept (as the
        generic loop, which never commits it).  Returns the step index to stop at."""
        self.q[:], self.v[:] = before
        return k - 1

    def _reference_rows(self, start_step: int, end_step: int):
        """Packed reference rows for the control ticks from the one at or before
        ``start_step`` up to ``end_step``; and the index of the first tick.

        A source that does not change while the run goes (``fixed``: a scenario's
        profiles) is sampled a whole chunk ahead and the rows are kept across calls, so
        that ``run()``'s progress chunks do not each sample their own; a live operator's
        is sampled for exactly the steps asked, when they are asked.
        """
        every, dt = self.config.control_every, self.config.dt
        first = start_step // every
        last = (end_step - 1) // every
        cached = self._rows_cache
        if cached is not None and cached[0] <= first and last < cached[0] + len(cached[1]):
            return cached[1][first - cached[0]:], first
        if getattr(self.references, "fixed", False):
            last = max(last, min(first + REFERENCE_CHUNK, (self.total_steps - 1) // every + 1) - 1)
        times = np.arange(first, last + 1) * every * dt
        rows = fill_references(self.references, times, self.robot.n_arm)
        if getattr(self.references, "fixed", False):
            self._rows_cache = (first, rows)
        return rows, first

    # -- SENSING HOOK: the one place the stack's state is formed --------------------------------
    def _stack_state(self, t: float, q: np.ndarray, v: np.ndarray) -> VehicleState:
        """What the stack reads at t: the plant's (q, v) with sensing 'truth'; with sensors,
        the estimator's and encoders' state, sampled from the plant's q, v and the
        acceleration of the step that ended at t (the accelerometer reads the past)."""
        if self.sensing is None:
            return VehicleState(q, v)
        return VehicleState(*self.sensing.measure(t, q, v, self._last_a))

    # -- pieces of a step ----------------------------------------------------------------------
    def _control(self, t: float) -> None:
        reference = self.references.sample(t)
        output = self.stack.step(t, self._stack_state(t, self.q, self.v), reference)
        self.tau, self._rotor_command = output.tau, output.rotor_thrusts
        self._reference = reference
        self._row = np.zeros(reference_size(self.robot.n_arm))
        pack_reference(reference, self._row)

    def _payload_step(self) -> float:
        """Index of the physics step at which the next payload attaches (inf: none left)."""
        if not self._payloads:
            return math.inf
        return math.ceil(self._payloads[0].time / self.config.dt - 1e-9)

    def _apply_due_payloads(self, t: float) -> None:
        while self._payloads and self._payloads[0].time <= t + 1e-12:
            payload = self._payloads.pop(0)
            attach_payload(self.model, self.robot, payload)
            self._payload_mass += payload.mass
        self._next_payload_step = self._payload_step()

    def _external_wrench(self, t: float, q: np.ndarray):
        """The gusts active at t as Pinocchio external forces at configuration q (None: none active)."""
        wrench = gust_wrench_B(self._gust_table, t, q)
        if wrench is None:
            return None
        f_ext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        f_ext[1] = pin.Force(*wrench)
        return f_ext

    def _true_reaction(self, q, v, a):
        """The arm's reaction on the body and the thesis's F_a, T for the plant (payload included)."""
        pin.rnea(self.model, self.truth_data, q, v, a)
        f_arm_B, tau_arm_B = arm_reaction_from_rnea(self.robot, self.truth_data)
        F_a_W, T_B = per_unit_disturbances(q, f_arm_B, tau_arm_B, self._m_B, self._J_B_inv)
        return F_a_W, T_B, f_arm_B, tau_arm_B

    def _true_disturbance(self, q, v):
        """The oracle of 'model' compensation: (F_a_W, T_B) at (q, v) with the last step's acceleration."""
        F_a_W, T_B, _, _ = self._true_reaction(q, v, self._last_a)
        return F_a_W, T_B

    def true_disturbance(self):
        """The arm's true reaction now: (F_a_W (3,) m/s^2, T_B (3,) rad/s^2) at the current
        state and the last step's acceleration (what a live display shows beside the estimates)."""
        return self._true_disturbance(self.q, self.v)

    def _record(self, t: float, a: np.ndarray) -> None:
        truth = self._true_reaction(self.q, self.v, a)
        self._log.append(t, self.q, self.v, self._row, self.stack.output(), truth, self._payload_mass)

    def _diverged(self, q: np.ndarray, v: np.ndarray, t: float) -> bool:
        reason = _runaway(q, v, self.limits)
        if reason is None:
            return False
        self._finish(ExitStatus.DIVERGED, f"diverged at t = {t:.6g} s: {reason}")
        return True

    def _finish(self, status: ExitStatus, message: str) -> None:
        if status is ExitStatus.COMPLETED and self._log.size and self._log.last_time < self.t - 1e-12:
            self._record_final_sample()
        self.status, self.message = status, message

    def _record_final_sample(self) -> None:
        if self._compiled and self.step_index:  # the references of the last control tick, as the generic loop logs them
            every = self.config.control_every
            last_tick = (self.step_index - 1) // every * every * self.config.dt
            self._row = fill_references(self.references, np.array([last_tick]), self.robot.n_arm)[0]
        f_ext = self._external_wrench(self.t, self.q)
        tau = self.tau if self.plant_effects is None or self.plant_effects.last_tau is None else self.plant_effects.last_tau
        args = (self.model, self.data, self.q, self.v, tau) + (() if f_ext is None else (f_ext,))
        self._record(self.t, pin.aba(*args))

    # -- a lane of a batch engine (aerialmanip.sweep.batch) ---------------------------------------
    # The engine steps the stacks and plants of many runs at once; each run's Simulator keeps
    # everything else (initial state, references, payloads, gusts, the log, the result).
    @property
    def batchable(self) -> bool:
        """True when a batch engine can step this run: the compiled stack reads the truth,
        the plant has no lag or drag, and no 'model' oracle is needed between ticks."""
        return self._compiled and not self.stack.needs_oracle

    def share_workspace(self, buffer: np.ndarray) -> None:
        """Move the stack's workspace (and so the plant's q, v, tau) into ``buffer``, a view
        of the engine's vector of all workspaces."""
        self.stack.move_workspace(buffer)
        self.q, self.v, self.tau = self.stack.q, self.stack.v, self.stack.tau

    def share_log(self, arrays: dict[str, np.ndarray], size: int = 0) -> None:
        """Log into ``arrays`` (views of the engine's log block, channels as
        :func:`log_channel_shapes`), of which ``size`` samples are written."""
        self._log.use_storage(arrays, size)

    def set_log_size(self, size: int) -> None:
        """The engine has written ``size`` samples into the shared log."""
        self._log.size = size

    @property
    def log_capacity(self) -> int:
        """Samples the log holds before it grows (enough for a run to its end)."""
        return len(self._log._arrays["t"])

    @property
    def next_payload_step(self) -> float:
        """Index of the physics step at which the next payload attaches (inf: none left)."""
        return self._next_payload_step

    def attach_due_payloads(self, t: float) -> None:
        """Attach the payloads due at t to the plant's model (a batch engine then rereads the lane's plant)."""
        self._apply_due_payloads(t)

    @property
    def payload_mass(self) -> float:
        """kg attached to the plant so far."""
        return self._payload_mass

    @property
    def gusts(self) -> list:
        return list(self._gusts)

    def finish(self, status: ExitStatus, message: str) -> None:
        """End the run with ``status`` (a completed run logs its final sample)."""
        self._finish(status, message)

    def check_divergence(self, t: float) -> bool:
        """True (and the run ends, diverged, with the reason) when the state is a runaway."""
        return self._diverged(self.q, self.v, t)

    # -- results --------------------------------------------------------------------------------
    def result(self) -> SimResult:
        """What has been logged so far, with meta (status, message, scenario, rates, robot)."""
        meta = {
            "scenario": self.scenario.name,
            "parameters": self.scenario.to_dict(),
            "dt": self.config.dt,
            "control_dt": self.config.control_dt,
            "log_dt": self.config.log_dt,
            "integrator": self.config.integrator,
            "gains": self.stack.gains_dict(),
            "robot": {"name": self.robot.name, "urdf": str(self.robot.urdf_path), "nq": self.robot.nq, "nv": self.robot.nv,
                      "arm_joints": list(self.robot.arm_joint_names), "base_mass": self.robot.base_mass},
            "version": __version__,
            "status": self.status.value if self.status else "running",
            "message": self.message,
            "steps": self.step_index,
            "wall_time": self.wall_time,
            "sensing": self.scenario.sensing.mode,
            "ticks": _tick_counts(self.stack.output()),
        }
        channels = self._log.channels()
        if self.sensing is not None:
            channels.update(self.sensing.channels())
        # JSON-plain (lists, not tuples), so that a saved and reloaded meta compares equal.
        return SimResult(channels, json.loads(json.dumps(meta)))


def _make_sensing(scenario: Scenario, robot):
    """The sensors and estimator of a scenario with sensing 'sensors' (None for 'truth')."""
    if not scenario.sensing.sensors:
        return None
    from ..sensing.sensing import Sensing

    return Sensing(scenario.sensing, robot.n_arm, tick=scenario.sim.joint_control_dt)


def attach_payload(model: pin.Model, robot, payload: Payload) -> None:
    """Add ``payload`` (a solid sphere) to the inertia of the joint carrying its frame, in ``model``."""
    frame_name = payload.frame or robot.ee_frame_name
    if frame_name is None or not model.existFrame(frame_name):
        raise ConfigError(f"payload frame '{frame_name}' is not a frame of robot '{robot.name}'")
    frame = model.frames[model.getFrameId(frame_name)]
    sphere = pin.Inertia.FromSphere(payload.mass, payload.radius)
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(sphere)


GUST_FIELDS = 8
"""A gust's row in the gust table: start, end (s), force_W (3,) N, torque_B (3,) N m."""


def gust_table(gusts_per_lane) -> np.ndarray:
    """(n, k, 8) rows of each vehicle's gusts, padded with gusts that never start."""
    most = max((len(gusts) for gusts in gusts_per_lane), default=0)
    table = np.zeros((len(gusts_per_lane), max(most, 1), GUST_FIELDS))
    table[:, :, 0] = math.inf
    for i, gusts in enumerate(gusts_per_lane):
        for k, gust in enumerate(gusts):
            table[i, k] = (gust.start, gust.end, *gust.force_W, *gust.torque_B)
    return table


@kernel
def add_gusts(TAU, nv, Q, nq, lanes, gusts, t):
    """Fold the gusts active at t into the base entries of TAU's columns (column j: vehicle
    lanes[j], its row of the :func:`gust_table` ``gusts``, its configuration at Q[j * nq]):
    the summed force seen in B at the column's attitude, and the summed torque.  Returns
    how many columns had a gust active.

    A free flyer's motion subspace is the identity in B, so a body wrench added to
    tau[:6] is exactly the external force ``pin.aba`` would take (the batch engine folds it).
    """
    count = 0
    for j in range(lanes.size):
        row = gusts[lanes[j]]
        fx = fy = fz = tx = ty = tz = 0.0
        active = False
        for k in range(row.shape[0]):
            if row[k, 0] <= t < row[k, 1]:
                active = True
                fx += row[k, 2]
                fy += row[k, 3]
                fz += row[k, 4]
                tx += row[k, 5]
                ty += row[k, 6]
                tz += row[k, 7]
        if not active:
            continue
        count += 1
        r = rotation_of_normalised_quaternion(Q, j * nq + 3)  # as frames.rotation_from_quat_xyzw
        o = j * nv
        TAU[o] += r[0] * fx + r[3] * fy + r[6] * fz  # R_WB^T force_W
        TAU[o + 1] += r[1] * fx + r[4] * fy + r[7] * fz
        TAU[o + 2] += r[2] * fx + r[5] * fy + r[8] * fz
        TAU[o + 3] += tx
        TAU[o + 4] += ty
        TAU[o + 5] += tz
    return count


_ONE_COLUMN = np.zeros(1, dtype=np.int64)


def gust_wrench_B(gusts: np.ndarray, t: float, q: np.ndarray):
    """The summed wrench of the gusts active at t on the base, at configuration q: (force_B (3,) N,
    torque_B (3,) N m), body frame; None when none is active.  gusts: one vehicle's
    :func:`gust_table` (the same kernel folds a sweep's gusts)."""
    wrench = np.zeros(6)
    if add_gusts(wrench, 6, q, q.size, _ONE_COLUMN, gusts, t) == 0:
        return None
    return wrench[:3], wrench[3:]


def _tick_counts(output) -> dict:
    """The stack's cumulative tick counters (StackOutput), for the summary's saturation fractions."""
    names = ("control_ticks", "rotor_saturated_ticks", "joint_ticks", "arm_saturated_ticks")
    return {name: int(getattr(output, name, 0)) for name in names}


@kernel
def state_measures(q, v):
    """(finite, |p_WB| m, |v_B| m/s, |w_B| rad/s, max |dq_arm| rad/s): what a runaway is judged by."""
    finite = True
    for x in q:
        finite = finite and math.isfinite(x)
    for x in v:
        finite = finite and math.isfinite(x)
    joint = 0.0
    for i in range(6, v.size):
        joint = max(joint, abs(v[i]))
    return (finite, math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]),
            math.sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]), joint)


@kernel
def per_unit_disturbances(q, f_arm_B, tau_arm_B, m_B, J_inv):
    """The thesis's F_a_W = R_WB f_arm_B / m_B (m/s^2) and T_B = J_B^-1 tau_arm_B (rad/s^2)."""
    wrench = np.empty(6)
    for i in range(3):
        wrench[i], wrench[3 + i] = f_arm_B[i], tau_arm_B[i]
    F0, F1, F2, T0, T1, T2 = per_unit_terms(q, 0, wrench, 0, m_B, J_inv)
    return np.array((F0, F1, F2)), np.array((T0, T1, T2))


@kernel
def per_unit_terms(q, qo, wrench, wo, m_B, J_inv):
    """(F_a_W, T_B) as 6 floats for the attitude q[qo+3:qo+7] and the arm's reaction
    wrench[wo:wo+6] = (f_arm_B N, tau_arm_B N m): :func:`per_unit_disturbances` without arrays."""
    R = rotation_of_normalised_quaternion(q, qo + 3)  # as frames.rotation_from_quat_xyzw
    f0, f1, f2, t0, t1, t2 = wrench[wo], wrench[wo + 1], wrench[wo + 2], wrench[wo + 3], wrench[wo + 4], wrench[wo + 5]
    return ((R[0] * f0 + R[1] * f1 + R[2] * f2) / m_B, (R[3] * f0 + R[4] * f1 + R[5] * f2) / m_B,
            (R[6] * f0 + R[7] * f1 + R[8] * f2) / m_B,
            J_inv[0, 0] * t0 + J_inv[0, 1] * t1 + J_inv[0, 2] * t2,
            J_inv[1, 0] * t0 + J_inv[1, 1] * t1 + J_inv[1, 2] * t2,
            J_inv[2, 0] * t0 + J_inv[2, 1] * t1 + J_inv[2, 2] * t2)


def _runaway(q: np.ndarray, v: np.ndarray, limits: DivergenceLimits) -> str | None:
    finite, position, speed, angular_rate, joint_rate = state_measures(q, v)
    if not finite:
        return "the state is not finite (NaN or inf)"
    checks = (
        (position, limits.position, "distance from the origin", "m"),
        (speed, limits.speed, "speed", "m/s"),
        (angular_rate, limits.angular_rate, "angular rate", "rad/s"),
        (joint_rate, limits.joint_rate, "joint rate", "rad/s"),
    )
    for value, limit, what, unit in checks:
        if value > limit:
            return f"{what} {value:.3g} {unit} exceeds {limit:g} {unit}"
    return None


LOG_BOOLEANS = ("rotor_saturated", "arm_saturated")
"""Log channels that hold flags (stored as 0.0 / 1.0 where a batch engine writes them)."""


def log_channel_shapes(n_arm: int, nq: int, nv: int, n_rotors: int) -> dict[str, tuple]:
    """The log's channels and the shape of one sample of each, in storage order (the one
    schema of a log row: the batch engine's compiled writer follows it)."""
    n = n_arm
    return {
        "t": (), "q": (nq,), "v": (nv,), "p_ref_W": (3,), "q_arm_ref": (n,), "w_ref_B": (3,),
        "thrust": (), "torque_B": (3,), "tau_arm": (n,), "rotor_thrusts": (n_rotors,),
        "F_hat_W": (3,), "F_true_W": (3,), "T_hat_B": (3,), "T_true_B": (3,), "v_hat_W": (3,), "w_hat_B": (3,),
        "f_arm_B": (3,), "tau_arm_B": (3,), "payload_mass": (), "rotor_saturated": (), "arm_saturated": (),
        "attitude_error_deg": (),
    }


class _Log:
    """Preallocated time-first arrays: memory grows with duration x log rate only."""

    def __init__(self, robot, capacity: int, n_rotors: int):
        shapes = log_channel_shapes(robot.n_arm, robot.nq, robot.nv, n_rotors)
        self._arrays = {key: np.zeros((capacity,) + shape, dtype=bool if key in LOG_BOOLEANS else float)
                        for key, shape in shapes.items()}
        self._n_arm = robot.n_arm
        self.size = 0

    def use_storage(self, arrays: dict[str, np.ndarray], size: int) -> None:
        """Log into ``arrays`` (one per channel, e.g. views of a batch engine's block), of
        which the first ``size`` samples are already written."""
        assert arrays.keys() == self._arrays.keys()
        self._arrays, self.size = dict(arrays), size

    @property
    def last_time(self) -> float:
        return float(self._arrays["t"][self.size - 1]) if self.size else -math.inf

    def _grow(self) -> None:
        # Runs without a fixed end (a live session) double the capacity when it is reached.
        for key, array in self._arrays.items():
            self._arrays[key] = np.concatenate([array, np.zeros_like(array)])

    def append(self, t, q, v, reference_row, output, truth, payload_mass) -> None:
        if self.size == len(self._arrays["t"]):
            self._grow()
        i, arrays = self.size, self._arrays
        arrays["t"][i] = t
        arrays["q"][i] = q
        arrays["v"][i] = v
        n = self._n_arm
        arrays["p_ref_W"][i] = reference_row[R_P:R_P + 3]
        arrays["q_arm_ref"][i] = reference_row[R_ARM:R_ARM + n]
        arrays["w_ref_B"][i] = output.w_ref_B
        arrays["thrust"][i] = output.thrust
        arrays["torque_B"][i] = output.torque_B
        arrays["tau_arm"][i] = output.tau_arm
        arrays["rotor_thrusts"][i] = output.rotor_thrusts
        arrays["F_hat_W"][i] = output.F_hat_W
        arrays["T_hat_B"][i] = output.T_hat_B
        arrays["v_hat_W"][i] = output.v_hat_W
        arrays["w_hat_B"][i] = output.w_hat_B
        arrays["F_true_W"][i], arrays["T_true_B"][i], arrays["f_arm_B"][i], arrays["tau_arm_B"][i] = truth
        arrays["payload_mass"][i] = payload_mass
        arrays["rotor_saturated"][i] = output.rotor_saturated
        arrays["arm_saturated"][i] = output.arm_saturated
        arrays["attitude_error_deg"][i] = output.attitude_error_deg
        self.size += 1

    def channels(self) -> dict[str, np.ndarray]:
        return {key: np.array(array[: self.size], dtype=bool if key in LOG_BOOLEANS else float)
                for key, array in self._arrays.items()}
