"""The record of one run: everything a stepper advances and everything it leaves behind.

A :class:`Run` holds a run's pieces and state: the scenario, the robot and the plant's
own copy of its model (a payload changes the plant, not the robot), the control stack,
the reference source, sensing and plant effects, the state (q, v) and the held
generalized force tau, the :class:`~aerialmanip.sim.schedule.Schedule` with the events
still to come, the log, and how the run ended (status, message).  It does not step
itself: steppers do (:mod:`aerialmanip.sim.steppers` for one run, the batch engine of
:mod:`aerialmanip.sweep.batch` for many), through the public methods below:

- ``handle_events(k)``: the events due at step k (payloads attach to the plant);
- ``external_wrench(t, q)``, ``stack_state(t, q, v)``: what the plant and the stack see;
- ``record(t, a, row)``: a log sample (state, references, stack output, and the truth from
  ``pin.rnea`` at the state and its acceleration a);
- ``check_divergence(t)``, ``finish(status, message)``, ``advanced_to(k, samples)``;
- ``result()``: what has been logged so far, with its meta.

Divergence (NaN, inf, or a runaway state) ends a run with status ``diverged`` and a
message; Ctrl-C with ``interrupted``; what was logged is kept either way.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import __version__
from ..dynamics import arm_reaction_from_rnea
from ..errors import ConfigError
from ..jit import kernel
from ..lie import rotation_of_normalised_quaternion
from ..stack.compiled import CompiledStack
from ..stack.contract import ControlStack, ReferenceSource, VehicleState
from ..stack.layout import R_ARM, R_P, reference_size
from ..stack.stacks import plant_rotors
from .integrators import make_integrator
from .observer_start import initial_estimates
from .plant_effects import PlantEffects
from .references import AdmittanceReferences, ScenarioReferences, fill_references
from .result import ExitStatus, SimResult
from .scenario import TIMED_EVENTS, Grip, Gust, Payload, Scenario
from .schedule import Schedule, event_step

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


class Run:
    """One run of a :class:`Scenario` on the coupled model (module doc).

    scenario : what to run.  robot : a loaded robot (default: ``load(scenario.robot)``).
    stack : a :class:`~aerialmanip.stack.contract.ControlStack` (default: the scenario's).
    references : a :class:`~aerialmanip.stack.contract.ReferenceSource` (default: the
    scenario's profiles).  limits : what counts as a runaway state.
    """

    def __init__(self, scenario: Scenario, robot=None, stack: ControlStack | None = None,
                 references: ReferenceSource | None = None, limits: DivergenceLimits = DivergenceLimits()):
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
        # WORLD HOOK (issue 20): with a [world], the plant is the robot among the objects, stepped
        # with contact (semi-implicit Euler, docs/world.md); its step stands in for the integrator.
        self.world = None
        if scenario.world is not None:
            from ..world.plant import WorldPlant

            self.world = WorldPlant(self.robot, scenario.world, self.model)
            self.integrator = self.world
        else:
            self.integrator = make_integrator(self.config.integrator, self.model, self.data)
        self.last_a = np.zeros(self.model.nv)  # the last plant step's acceleration (the 'model' oracle's)
        if stack is None:
            stack = make_stack(scenario.stack_config(), self.robot, oracle=self._true_disturbance)
        self.stack = stack
        # Plant effects (issue 11): motor lag and body drag between the stack's output and the plant; None: ideal.
        self.plant_effects = PlantEffects.for_scenario(
            scenario, self.robot, plant_rotors(scenario.rotor_layout, self.robot), n_commands=self.stack.n_rotors)
        self.rotor_command = np.zeros(self.stack.n_rotors)
        self.references = references if references is not None else ScenarioReferences(
            scenario.references, self.robot.n_arm, joint_names=self.robot.arm_joint_names, robot=self.robot.label)
        if scenario.force_task is not None:  # the admittance loop reads the observer's last estimate
            m_B = self.robot.base_mass
            self.references = AdmittanceReferences(self.references, scenario.force_task,
                                                   lambda: m_B * self.stack.output().F_hat_W,
                                                   lambda: self.measured.q[:3])
        self.total_steps = int(round(scenario.duration / self.config.dt))
        self.schedule = Schedule(self.config, self.total_steps, scenario.events)
        self._timed = sorted((e for e in scenario.events if isinstance(e, TIMED_EVENTS)), key=lambda e: e.time)
        self.grasps: list[dict] = []  # each grip and release: {t, kind, object (None: nothing in reach)}
        self.gusts = [e for e in scenario.events if isinstance(e, Gust)]
        self.gust_table = gust_table([self.gusts])
        self.payload_mass = 0.0
        self.step_index = 0
        self.q, self.v = self._initial_state()
        self.tau = np.zeros(self.model.nv)
        self.sensing = _make_sensing(scenario, self.robot)  # None: the stack reads the truth
        # Observers start at the arm's static reaction when the run starts in hover (observer_start's rule).
        self.stack.reset(0.0, self.stack_state(0.0, self.q, self.v),
                         *initial_estimates(scenario, self.robot, self.q, self.v, self.references))
        # A compiled stack that reads the truth, on a plant without lag or drag, keeps the plant
        # state in its workspace (q, v, tau are views of it) and can be stepped compiled.
        self.compiled = (isinstance(self.stack, CompiledStack) and self.sensing is None and self.plant_effects is None
                         and self.world is None)
        if self.compiled:
            self.q, self.v, self.tau = self.stack.q, self.stack.v, self.stack.tau
        self.last_row = np.zeros(reference_size(self.robot.n_arm))  # the references of the last control tick, packed
        self.reference = None  # and as sampled (the contract's joint ticks between control ticks read it)
        self.status: ExitStatus | None = None
        self.message = ""
        self.wall_time = 0.0
        # Long (or open-ended, live) runs start with a bounded log that grows as needed.
        capacity = min(self.total_steps // self.config.log_every + 2, LOG_INITIAL_CAPACITY)
        self._log = _Log(self.robot, capacity, self.stack.n_rotors)
        self._world_log = None if self.world is None else _WorldLog(self.world, capacity)
        self._m_B, self._J_B_inv = self.robot.base_mass, np.linalg.inv(self.robot.base_inertia_B)

    # -- state -----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time, s (an integer number of physics steps)."""
        return self.step_index * self.config.dt

    @property
    def done(self) -> bool:
        return self.status is not None

    @property
    def batchable(self) -> bool:
        """True when a batch engine can step this run: the compiled stack reads the truth,
        the plant has no lag or drag and no world, and no 'model' oracle is needed between ticks."""
        return self.unbatchable_reason is None

    @property
    def unbatchable_reason(self) -> str | None:
        """Why a batch engine cannot step this run (None: it can), the first reason that holds."""
        if self.world is not None:
            return "a world with contact"
        if self.sensing is not None:
            return "sensors"
        if self.plant_effects is not None:
            return "motor lag or drag"
        if not isinstance(self.stack, CompiledStack):
            return "a stack that is not compiled"  # (a Python stack has no needs_oracle to ask)
        if self.stack.needs_oracle:
            return "'model' compensation"
        return None

    def _initial_state(self):
        init = self.scenario.initial
        q_arm = init.q_arm if init.q_arm is not None else np.zeros(self.robot.n_arm)
        if len(q_arm) != self.robot.n_arm:
            raise ConfigError(f"initial q_arm has {len(q_arm)} entries, {self.robot.label} has {self.robot.n_arm} arm joints")
        R_WB = pin.rpy.rpyToMatrix(*init.rpy)
        q = self.robot.configuration(p_WB=init.p_WB, R_WB=R_WB, q_arm=q_arm)
        v = self.robot.velocity(v_B=R_WB.T @ np.array(init.v_W), w_B=init.w_B)
        return q, v

    # -- SENSING HOOK: the one place the stack's state is formed (kept as ``measured``: what the
    #    tick in progress reads, a force task's admittance loop included) --------------------------
    def stack_state(self, t: float, q: np.ndarray, v: np.ndarray) -> VehicleState:
        """What the stack reads at t: the plant's (q, v) with sensing 'truth'; with sensors,
        the estimator's and encoders' state, sampled from the plant's q, v and the
        acceleration of the step that ended at t (the accelerometer reads the past)."""
        if self.sensing is None:
            self.measured = VehicleState(q, v)
        else:
            self.measured = VehicleState(*self.sensing.measure(t, q, v, self.last_a))
        return self.measured

    # -- events (the handlers of the schedule's events) ----------------------------------------------
    def handle_events(self, k: int) -> bool:
        """Apply the events due at physics step k, in time order: a payload attaches to the
        plant's model; a grip holds the object in reach, a release lets it go (the world's
        plant).  Returns True when the plant changed."""
        changed = False
        while self._timed and event_step(self._timed[0].time, self.config.dt) <= k:
            event = self._timed.pop(0)
            if isinstance(event, Payload):
                attach_payload(self.model, self.robot, event)
                self.payload_mass += event.mass
                changed = True
                continue
            held = self.grip() if isinstance(event, Grip) else self.release()
            changed = changed or held is not None
        return changed

    def grip(self) -> str | None:
        """Close the gripper now (a scenario's grip event, a live operator's or MAVLink's
        DO_GRIPPER): returns the name of the object it holds (None: nothing in reach, or no
        world).  Recorded in the result's meta (``world.grasps``)."""
        return self._grasp("grip")

    def release(self) -> str | None:
        """Open the gripper now: returns the name of the object let go (None: none held)."""
        return self._grasp("release")

    def _grasp(self, kind: str) -> str | None:
        if self.world is None:
            return None
        held = self.world.grip(self.q, self.v) if kind == "grip" else self.world.release(self.q, self.v)
        self.grasps.append({"t": self.t, "kind": kind, "object": held})
        return held

    @property
    def held(self) -> str | None:
        """The name of the object the gripper holds (None: none, or no world)."""
        if self.world is None or self.world.held is None:
            return None
        return self.world.free[self.world.held].name

    @property
    def landed(self) -> bool:
        """The vehicle stands on the ground or a static object (a fact of contact; False
        without a world)."""
        return self.world is not None and self.world.landed

    @property
    def next_event_step(self) -> float:
        """The physics step of the next event still to come (inf: none)."""
        return event_step(self._timed[0].time, self.config.dt) if self._timed else math.inf

    def external_wrench(self, t: float, q: np.ndarray):
        """The gusts active at t as Pinocchio external forces at configuration q (None: none active)."""
        wrench = gust_wrench_B(self.gust_table, t, q)
        if wrench is None:
            return None
        f_ext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        f_ext[1] = pin.Force(*wrench)
        return f_ext

    # -- truth and the log ------------------------------------------------------------------------
    def true_reaction(self, q, v, a):
        """The arm's reaction on the body and the thesis's F_a, T for the plant (payload included):
        (F_a_W m/s^2, T_B rad/s^2, f_arm_B N, tau_arm_B N m), each (3,)."""
        pin.rnea(self.model, self.truth_data, q, v, a)
        f_arm_B, tau_arm_B = arm_reaction_from_rnea(self.robot, self.truth_data)
        F_a_W, T_B = per_unit_disturbances(q, f_arm_B, tau_arm_B, self._m_B, self._J_B_inv)
        return F_a_W, T_B, f_arm_B, tau_arm_B

    def _true_disturbance(self, q, v):
        """The oracle of 'model' compensation: (F_a_W, T_B) at (q, v) with the last step's acceleration."""
        F_a_W, T_B, _, _ = self.true_reaction(q, v, self.last_a)
        return F_a_W, T_B

    def true_disturbance(self):
        """The arm's true reaction now: (F_a_W (3,) m/s^2, T_B (3,) rad/s^2) at the current
        state and the last step's acceleration (what a live display shows beside the estimates)."""
        return self._true_disturbance(self.q, self.v)

    def record(self, t: float, a: np.ndarray, row: np.ndarray | None = None) -> None:
        """A log sample at t of the current state with its acceleration a (nv,); ``row``: the
        packed references of the last control tick (default: :attr:`last_row`)."""
        if row is not None:
            self.last_row = row
        truth = self.true_reaction(self.q, self.v, a)
        self._log.append(t, self.q, self.v, self.last_row, self.stack.output(), truth, self.payload_mass)
        if self._world_log is not None:
            self._world_log.append(self.q)

    def check_divergence(self, t: float, q: np.ndarray | None = None, v: np.ndarray | None = None) -> bool:
        """True (and the run ends, diverged, with the reason) when the state (default the
        run's) is a runaway at time t."""
        reason = _runaway(self.q if q is None else q, self.v if v is None else v, self.limits)
        if reason is None:
            return False
        self.finish(ExitStatus.DIVERGED, f"diverged at t = {t:.6g} s: {reason}")
        return True

    def finish(self, status: ExitStatus, message: str) -> None:
        """End the run with ``status`` (a completed run logs its final sample)."""
        if status is ExitStatus.COMPLETED and self._log.size and self._log.last_time < self.t - 1e-12:
            self._record_final_sample()
        self.status, self.message = status, message

    def complete_if_due(self) -> None:
        """A run still going at its last step completes."""
        if self.status is None and self.step_index >= self.total_steps:
            self.finish(ExitStatus.COMPLETED, f"completed {self.scenario.duration:g} s")

    def _record_final_sample(self) -> None:
        if self.compiled and self.step_index:  # the references of the last control tick, as the contract loop logs them
            every = self.config.control_every
            last_tick = (self.step_index - 1) // every * every * self.config.dt
            self.last_row = fill_references(self.references, np.array([last_tick]), self.robot.n_arm)[0]
        f_ext = self.external_wrench(self.t, self.q)
        tau = self.tau if self.plant_effects is None or self.plant_effects.last_tau is None else self.plant_effects.last_tau
        args = (self.model, self.data, self.q, self.v, tau) + (() if f_ext is None else (f_ext,))
        if self.world is not None:  # the world's last step stands for the final instant's contacts
            self.record(self.t, self.last_a)
            return
        self.record(self.t, pin.aba(*args))

    # -- a run stepped by a batch engine (aerialmanip.sweep.batch) -------------------------------------
    def bind_workspace(self, buffer: np.ndarray) -> None:
        """Move the stack's workspace (and so the plant's q, v, tau) into ``buffer``, a view
        of an engine's vector of all workspaces."""
        self.stack.move_workspace(buffer)
        self.q, self.v, self.tau = self.stack.q, self.stack.v, self.stack.tau

    def log_into(self, arrays: dict[str, np.ndarray], size: int = 0) -> None:
        """Log into ``arrays`` (views of an engine's log block, channels as
        :func:`log_channel_shapes`), of which ``size`` samples are written."""
        self._log.use_storage(arrays, size)

    @property
    def log_size(self) -> int:
        """Samples logged so far."""
        return self._log.size

    @property
    def log_capacity(self) -> int:
        """Samples the log holds before it grows (enough for a run to its end)."""
        return self._log.capacity

    def advanced_to(self, k: int, samples: int) -> None:
        """An engine has stepped this run to physics step k and written ``samples`` samples
        into the log it was given (:meth:`log_into`)."""
        self.step_index = k
        self._log.size = samples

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
        if self._world_log is not None:
            channels.update(self._world_log.channels())
            meta["world"] = {"objects": [obj.name for obj in self.world.free], "grasps": self.grasps,
                             "contact_solver": {"rebuilds": self.world.solver.rebuilds,
                                                "fallbacks": self.world.solver.fallbacks,
                                                "unconverged": self.world.solver.unconverged},
                             "integrator": "semi-implicit Euler with contact"}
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


def _double(arrays: dict) -> None:
    """Double the length of each of a log's arrays, in place: runs without a fixed end (a live
    session) grow their log when it is full."""
    for key, array in arrays.items():
        arrays[key] = np.concatenate([array, np.zeros_like(array)])


class _Log:
    """Preallocated time-first arrays: memory grows with duration x log rate only.  They are
    made at the first sample, so a run whose log lives in a lane stepper's block
    (:meth:`use_storage`) never allocates its own."""

    def __init__(self, robot, capacity: int, n_rotors: int):
        self._shapes = log_channel_shapes(robot.n_arm, robot.nq, robot.nv, n_rotors)
        self._capacity = capacity
        self._own: dict | None = None
        self._n_arm = robot.n_arm
        self.size = 0

    @property
    def _arrays(self) -> dict[str, np.ndarray]:
        if self._own is None:
            self._own = {key: np.zeros((self._capacity,) + shape, dtype=bool if key in LOG_BOOLEANS else float)
                         for key, shape in self._shapes.items()}
        return self._own

    @_arrays.setter
    def _arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self._own = arrays

    def use_storage(self, arrays: dict[str, np.ndarray], size: int) -> None:
        """Log into ``arrays`` (one per channel, e.g. views of a batch engine's block), of
        which the first ``size`` samples are already written."""
        assert arrays.keys() == self._shapes.keys()
        self._arrays, self.size = dict(arrays), size

    @property
    def capacity(self) -> int:
        return self._capacity if self._own is None else len(self._own["t"])

    @property
    def last_time(self) -> float:
        return float(self._arrays["t"][self.size - 1]) if self.size else -math.inf

    def append(self, t, q, v, reference_row, output, truth, payload_mass) -> None:
        if self.size == len(self._arrays["t"]):
            _double(self._arrays)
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


MAX_LOGGED_POINTS = 16
"""Contact points a log sample keeps (the deepest first; the rest are in the total wrench)."""


class _WorldLog:
    """The world's channels, one sample with each of the run's (module doc of world.plant):

    contact_force_W, contact_torque_W (3,) N, N m: the total contact wrench on the robot about
    the base origin, world frame; contact_force_B, contact_torque_B: the same in B.
    landed (): the ground and static objects carry the vehicle (world.plant.LANDED_SUPPORT).
    support_force () N.  held () index of the held object (-1: none).  objects_q (n, 7),
    objects_v (n, 6): each free object's [p_WO, quat_WO (x, y, z, w)] and [v_O, w_O]
    (object frame).  contact_count ().  contact_points_W, contact_forces_W
    (MAX_LOGGED_POINTS, 3) m, N: the points and the force on body 2 there (NaN: unused).
    """

    def __init__(self, world, capacity: int):
        n = len(world.free)
        self.world = world
        self._shapes = {"contact_force_W": (3,), "contact_torque_W": (3,), "contact_force_B": (3,), "contact_torque_B": (3,),
                        "landed": (), "support_force": (), "held": (), "objects_q": (n, 7), "objects_v": (n, 6),
                        "contact_count": (), "contact_points_W": (MAX_LOGGED_POINTS, 3),
                        "contact_forces_W": (MAX_LOGGED_POINTS, 3)}
        self._arrays = {key: np.zeros((capacity,) + shape) for key, shape in self._shapes.items()}
        self.size = 0

    def append(self, q: np.ndarray) -> None:
        if self.size == len(self._arrays["landed"]):
            _double(self._arrays)
        i, arrays, world = self.size, self._arrays, self.world
        force_W, torque_W = world.contact_wrench_W(q[:3])
        R_WB = np.array(rotation_of_normalised_quaternion(q, 3)).reshape(3, 3)
        arrays["contact_force_W"][i], arrays["contact_torque_W"][i] = force_W, torque_W
        arrays["contact_force_B"][i], arrays["contact_torque_B"][i] = R_WB.T @ force_W, R_WB.T @ torque_W
        arrays["support_force"][i] = world.support_force()
        arrays["landed"][i] = world.landed
        arrays["held"][i] = -1 if world.held is None else world.held
        arrays["objects_q"][i] = world.q_objects.reshape(-1, 7)
        arrays["objects_v"][i] = world.v_objects.reshape(-1, 6)
        contacts = world.last_contacts
        count = len(contacts.pairs)
        arrays["contact_count"][i] = count
        keep = np.argsort(contacts.gaps)[:MAX_LOGGED_POINTS] if count else []
        arrays["contact_points_W"][i] = np.nan
        arrays["contact_forces_W"][i] = np.nan
        if count:
            arrays["contact_points_W"][i, :len(keep)] = contacts.points_W[keep]
            arrays["contact_forces_W"][i, :len(keep)] = contacts.forces_W[keep]
        self.size += 1

    def channels(self) -> dict[str, np.ndarray]:
        out = {key: array[: self.size].copy() for key, array in self._arrays.items()}
        out["landed"] = out["landed"].astype(bool)
        return out
