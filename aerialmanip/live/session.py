"""The live session: the coupled simulator flown by an operator, paced to the wall clock.

:class:`SessionCore` is the session itself, free of time and processes (tests drive it
step by step): a :class:`~aerialmanip.sim.simulator.Simulator` whose references are
:class:`~aerialmanip.live.commands.OperatorReferences`, one operator at a time, the
state snapshot front ends display, and the recording.

:class:`LiveSession` runs a core in ITS OWN PROCESS (multiprocessing, spawn: a server
thread in the same process disturbs the pacing, docs/teleop.md), advancing it in chunks
of a few milliseconds, each ending at its wall-clock deadline (sleep, then a short
spin).  Front ends (the console server, a MAVLink endpoint) talk to it through two
channels only:

* ``session.inputs``: a queue of ``(client_id, Setpoint | Control)``;
* ``session.subscribe()``: a queue of state snapshots (dicts, JSON-plain) at
  ``state_rate`` (default 60 Hz); see :meth:`SessionCore.snapshot` for the keys.

Stopping (``stop()``, Ctrl-C or SIGTERM to the session's process, or the parent's
death) saves the recording: ``result.npz`` and ``summary.json`` in the schema of
``aerialmanip simulate`` plus ``commands.json`` (every operator input with its source).
"""

from __future__ import annotations

import gc
import json
import math
import multiprocessing
import os
import queue
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import frames
from ..errors import AerialManipError, ConfigError
from ..sim.scenario import InitialState, References, Scenario, SimConfig
from ..trajectories import Constant
from .commands import CommandLimits, Control, OperatorReferences, Setpoint

HOVER_HEIGHT = 1.5  # m, the default start
LIVE_DURATION = 1e7  # s: a live run has no planned end
LIVE_SIM = SimConfig(dt=5e-4, control_dt=1e-3, log_dt=1e-2, integrator="rk4")
FALLBACK_ROTORS = {"type": "x", "arm_length": 0.25, "height": 0.03, "max_thrust": 15.0, "moment_coefficient": 0.016}
CHUNK = 0.004  # s of simulated time per paced chunk
STATE_RATE = 60.0  # Hz of state snapshots
SPIN = 2e-4  # s spent spinning before each deadline (sleep wakes up ~0.1 ms late)
MAX_BEHIND = 0.1  # s behind the wall clock before the session slows down (re-anchors) instead of catching up
RTF_WINDOW = 2.0  # s of wall time the real-time factor is measured over
REPORT_EVERY = 10.0  # s of wall time between two terminal reports that the session cannot keep up
KEEPING_UP_RTF = 0.98  # below this real-time factor (over RTF_WINDOW) the displays say the session cannot keep up
REALTIME_PRIORITY = 10  # SCHED_FIFO priority the session's process asks for (1..99; audio servers use 20-90)
START_STEPS = ("starting the session's process", "loading the robot", "building the simulator",
               "the first chunk (loading compiled kernels)")


def hover_scenario(controller: str = "se3", compensation: str = "observer", gains: str = "default", robot: str | None = None) -> Scenario:
    """The default live start: hover at 1.5 m, arm hanging, SE(3) control with observer compensation."""
    return Scenario(
        name="teleop",
        description="live teleoperation from hover at 1.5 m",
        duration=LIVE_DURATION,
        references=References(position=Constant((0.0, 0.0, HOVER_HEIGHT))),
        robot=robot,
        initial=InitialState(p_WB=(0.0, 0.0, HOVER_HEIGHT)),
        controller=controller,
        compensation=compensation,
        gains=gains,
        sim=LIVE_SIM,
        transient=1.0,
        rotor_layout=FALLBACK_ROTORS,
    )


def live_scenario(scenario: Scenario | None = None, **overrides) -> Scenario:
    """A scenario made open-ended for a live session (None: :func:`hover_scenario`).

    A given scenario keeps its robot, start, events, controller and rates; its
    reference profiles are replaced by the operator's.  ``overrides``: Scenario fields
    (controller, compensation, gains, robot) that are not None.
    """
    changes = {key: value for key, value in overrides.items() if value is not None}
    if scenario is None:
        return hover_scenario(**changes)
    return scenario.replace(duration=LIVE_DURATION, **changes)


def world_limits(scenario: Scenario, limits: CommandLimits) -> CommandLimits:
    """In a world with a ground, the fence's floor no higher than the ground (the default
    floor, 0.2 m, is above a vehicle standing on its feet: it could not land)."""
    ground = None if scenario.world is None else scenario.world.ground
    if ground is None or limits.geofence_min_W[2] <= ground.height:
        return limits
    low = limits.geofence_min_W
    return replace(limits, geofence_min_W=(low[0], low[1], ground.height))


def default_record_dir() -> Path:
    """results/teleop-YYYYmmdd-HHMMSS (UTC)."""
    return Path("results") / time.strftime("teleop-%Y%m%d-%H%M%S", time.gmtime())


def _plain(array) -> list:
    return [float(x) for x in np.asarray(array).ravel()]


class SessionCore:
    """A live session without a clock: advance it, feed it inputs, read snapshots, save it.

    scenario : a live scenario (:func:`live_scenario`).  robot : a loaded robot (default:
    the scenario's).  limits : the operator's :class:`CommandLimits`.
    """

    def __init__(self, scenario: Scenario, robot=None, limits: CommandLimits = CommandLimits()):
        from ..robot import load
        from ..sim.simulator import Simulator

        self.robot = robot if robot is not None else load(scenario.robot)
        q0 = self._initial_configuration(scenario)
        self.references = OperatorReferences.for_robot(self.robot, q0, limits)
        self.sim = Simulator(scenario, robot=self.robot, references=self.references)
        self.references.measure = lambda: (self.sim.q[:3].copy(), self.sim.q[7:].copy())
        self._kinematics = self.robot.model.createData()
        self.operator: str | None = None
        self.commands: list[dict] = []
        self.refused = 0
        self.stop_requested = ""
        self.wall_started = time.time()

    def _initial_configuration(self, scenario: Scenario) -> np.ndarray:
        init = scenario.initial
        q_arm = init.q_arm if init.q_arm is not None else np.zeros(self.robot.n_arm)
        if len(q_arm) != self.robot.n_arm:
            raise ConfigError(f"initial q_arm has {len(q_arm)} entries, robot '{self.robot.name}' has {self.robot.n_arm} arm joints")
        return self.robot.configuration(p_WB=init.p_WB, R_WB=pin.rpy.rpyToMatrix(*init.rpy), q_arm=q_arm)

    # -- time --------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.sim.t

    @property
    def running(self) -> bool:
        return not self.sim.done and not self.stop_requested

    def advance(self, duration: float) -> None:
        """Simulate ``duration`` s more (whole physics steps, at least one), in one call of
        :meth:`~aerialmanip.sim.simulator.Simulator.advance_to`."""
        sim = self.sim
        self.sim.advance_to(sim.t + max(duration, sim.config.dt))

    # -- inputs -------------------------------------------------------------------------------
    def handle(self, client_id: str, message) -> str | None:
        """Take one message from a client; returns None, or why it was refused (one line)."""
        t = self.t
        if isinstance(message, Control):
            return self._control(client_id, message, t)
        if not isinstance(message, Setpoint):
            return f"not a Setpoint or Control: {type(message).__name__}"
        if self.operator not in (None, client_id):
            self.refused += 1
            return f"{self.operator} has control; send a takeover to take it"
        try:
            self.references.command(t, message)
        except AerialManipError as error:
            return str(error)
        self.operator = client_id
        self._log_command(t, client_id, "setpoint", message.source, message.given())
        return None

    def _control(self, client_id: str, message: Control, t: float) -> str | None:
        kind = message.kind
        if kind == "takeover":
            self.operator = client_id
        elif kind == "release":
            if self.operator != client_id:
                return None
            self.operator = None
            self.references.hold(t, failsafe=True, reason=f"the operator {client_id} left" + (f" ({message.reason})" if message.reason else ""))
        elif kind == "hold":
            self.references.hold(t, reason=f"hold asked by {client_id}")
        elif kind == "failsafe":
            if self.operator != client_id:
                return f"{self.operator} has control"
            self.references.hold(t, failsafe=True, reason=message.reason or f"the operator {client_id}'s input ended")
        elif kind == "stop":
            self.stop_requested = message.reason or f"stopped by {client_id}"
        elif kind in ("gripper_close", "gripper_open"):  # the gripper (MAVLink's DO_GRIPPER): the operator's alone
            if self.operator not in (None, client_id):
                self.refused += 1
                return f"{self.operator} has control; send a takeover to take it"
            if self.sim.world is None:
                return "no world: there is nothing to grip (fly a scenario with a [world] table)"
            held = self.sim.grip() if kind == "gripper_close" else self.sim.release()
            self._log_command(t, client_id, kind, "", {"object": held})
            return None
        self._log_command(t, client_id, kind, "", {"reason": message.reason} if message.reason else {})
        return None

    def _log_command(self, t: float, client_id: str, kind: str, source: str, fields: dict) -> None:
        self.commands.append({"t": t, "wall": time.time() - self.wall_started, "client": client_id, "kind": kind,
                              "source": source, **fields})

    # -- what front ends see ------------------------------------------------------------------
    def snapshot(self, pacing: dict | None = None) -> dict:
        """The state front ends display, JSON-plain.

        t s; p_WB m; quat_WB (x, y, z, w); v_W m/s (world); w_B rad/s (body); q_arm rad;
        p_ee_W m; F_hat_W, F_true_W m/s^2 (W); T_hat_B, T_true_B rad/s^2 (B);
        rotor_thrusts N; rotor_saturated; p_ref_W m, yaw_ref rad, q_arm_ref rad (the
        operator's references); ee_target_W m or None; mode ("flying", "hold",
        "failsafe"), mode_since s and mode_reason (why it holds or failed safe, "" while
        flying); source and input_t s (of the last input, None before any); operator
        (client id or None); world (the scenario has a world), landed (standing on its
        feet: a fact of contact, False without a world) and held (the held object's name
        or None); in a world (else None) contact_force_W N (on the robot, W) and objects
        (each free object's name, p_W m and quat (x, y, z, w)); flying on sensors, sensing
        (:meth:`~aerialmanip.sensing.sensing.Sensing.latest`); status ("running", or why
        the simulation ended); and from ``pacing``: rtf, lateness_p50_ms, lateness_p99_ms,
        overruns, slowdowns, keeping_up (False when the session runs slower than the wall
        clock, :meth:`Pacer.keeping_up`).
        """
        sim, robot, references = self.sim, self.robot, self.references
        q, v = sim.q, sim.v
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        output = sim.stack.output()
        F_true_W, T_true_B = sim.true_disturbance()
        p_ee_W = None
        if robot.ee_frame_id is not None:
            pin.framesForwardKinematics(robot.model, self._kinematics, q)
            p_ee_W = _plain(self._kinematics.oMf[robot.ee_frame_id].translation)
        target = references.ee_target_W
        snapshot = {
            "type": "state", "t": self.t, "p_WB": _plain(q[:3]), "quat_WB": _plain(q[frames.QUAT_WB]),
            "v_W": _plain(R_WB @ v[:3]), "w_B": _plain(v[3:6]), "q_arm": _plain(q[7:]), "p_ee_W": p_ee_W,
            "F_hat_W": _plain(output.F_hat_W), "F_true_W": _plain(F_true_W), "T_hat_B": _plain(output.T_hat_B),
            "T_true_B": _plain(T_true_B), "rotor_thrusts": _plain(output.rotor_thrusts),
            "rotor_saturated": bool(output.rotor_saturated), "p_ref_W": _plain(references.p_W), "yaw_ref": references.yaw,
            "q_arm_ref": _plain(references.q_arm), "ee_target_W": None if target is None else _plain(target),
            "mode": references.mode, "mode_since": references.mode_since, "mode_reason": references.mode_reason,
            "source": references.source,
            "input_t": references.last_input_t if math.isfinite(references.last_input_t) else None, "operator": self.operator,
            "world": sim.world is not None, "landed": bool(sim.landed), "held": sim.held,
            "status": sim.status.value if sim.status else "running",
            "rtf": 1.0, "lateness_p50_ms": 0.0, "lateness_p99_ms": 0.0, "overruns": 0, "slowdowns": 0, "keeping_up": True,
            **self._world_state(q),
        }
        if sim.sensing is not None:  # flying on sensors: the last IMU sample and the estimator's uncertainty
            snapshot["sensing"] = sim.sensing.latest()
        if pacing:
            snapshot.update(pacing)
        return snapshot

    def _world_state(self, q: np.ndarray) -> dict:
        world = self.sim.world
        if world is None:
            return {"contact_force_W": None, "objects": None}
        objects = [{"name": obj.name, "p_W": _plain(world.q_objects[7 * i:7 * i + 3]),
                    "quat": _plain(world.q_objects[7 * i + 3:7 * i + 7])} for i, obj in enumerate(world.free)]
        return {"contact_force_W": _plain(world.contact_wrench_W(q[:3])[0]), "objects": objects}

    # -- recording ------------------------------------------------------------------------------
    def save(self, out_dir: str | os.PathLike, reason: str = "", pacing: dict | None = None, mcap: bool = False) -> Path:
        """Write result.npz, summary.json, commands.json and with ``mcap`` flight.mcap into ``out_dir``; returns it."""
        from ..sim.summary import summarize

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        result = self.sim.result()
        if self.sim.status is None:
            result.meta["status"] = "completed"
            result.meta["message"] = f"teleop session of {self.t:.4g} s ended" + (f" ({reason})" if reason else "")
        result.meta["teleop"] = {"commands": len(self.commands), "refused": self.refused, **(pacing or {})}
        result.save(out / "result.npz")
        summary = summarize(result)
        if pacing and "rtf" in pacing:  # paced: the factor the session ran at, and the computation's headroom apart
            summary.update(compute_time_s=summary["wall_time_s"], compute_real_time_factor=summary["real_time_factor"],
                           wall_time_s=pacing["wall_time_paced_s"], real_time_factor=pacing["rtf"])
        (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
        (out / "commands.json").write_text(json.dumps(self.commands, indent=1) + "\n")
        if mcap:
            from ..export import write_mcap

            write_mcap(result, out / "flight.mcap", robot=self.sim.robot, summary=summary)
        return out


@dataclass
class Pacer:
    """Ends each chunk at its wall-clock deadline and measures how well it does.

    lateness: how long after its deadline each chunk's wait ended, s.  overruns: chunks
    whose computation ended after their deadline.  slowdowns: times the session fell
    more than MAX_BEHIND behind and re-anchored its clock (it slowed down instead of
    drifting).
    """

    wall_start: float = field(default_factory=time.perf_counter)
    sim_start: float = 0.0
    overruns: int = 0
    slowdowns: int = 0
    behind: float = 0.0  # s of wall time given up at the slowdowns (the clock re-anchored by that much)
    lateness: list = field(default_factory=list)
    _window: deque = field(default_factory=lambda: deque(maxlen=4096))
    _sim_t: float = 0.0
    _last_slowdown: float = -math.inf

    def __post_init__(self):
        self.first_wall = self.wall_start  # wall_start moves when the session slows down; this does not

    def wait(self, sim_t: float) -> None:
        """Return at the wall time when simulated time ``sim_t`` is due."""
        deadline = self.wall_start + (sim_t - self.sim_start)
        now = time.perf_counter()
        if now > deadline:
            self.overruns += 1
            if now - deadline > MAX_BEHIND:
                self.slowdowns += 1
                self._last_slowdown = now
                self.behind += now - deadline
                self.wall_start += now - deadline
                deadline = now
        else:
            if deadline - now > SPIN:
                time.sleep(deadline - now - SPIN)
            while time.perf_counter() < deadline:
                pass
        now = time.perf_counter()
        self.lateness.append(now - deadline)
        self._window.append((now, sim_t))
        self._sim_t = sim_t

    @property
    def sim_t(self) -> float:
        """Simulated time of the last chunk waited for, s."""
        return self._sim_t if self.lateness else self.sim_start

    def rtf(self) -> float:
        """Simulated over wall time across the last RTF_WINDOW s."""
        if len(self._window) < 2:
            return 1.0
        now, sim_now = self._window[-1]
        for wall, sim_t in self._window:
            if now - wall <= RTF_WINDOW:
                break
        return (sim_now - sim_t) / (now - wall) if now > wall else 1.0

    def keeping_up(self) -> bool:
        """False when the session runs slower than the wall clock: a real-time factor under
        KEEPING_UP_RTF over the last RTF_WINDOW s, or a slowdown within it."""
        now = self._window[-1][0] if self._window else time.perf_counter()
        return self.rtf() >= KEEPING_UP_RTF and now - self._last_slowdown > RTF_WINDOW

    def stats(self, recent: int = 1000) -> dict:
        """rtf, lateness p50/p99 (ms) over the last ``recent`` chunks, overruns, slowdowns, keeping_up."""
        window = np.array(self.lateness[-recent:]) if self.lateness else np.zeros(1)
        p50, p99 = np.percentile(window, (50, 99)) * 1e3
        return {"rtf": self.rtf(), "lateness_p50_ms": float(p50), "lateness_p99_ms": float(p99), "overruns": self.overruns,
                "slowdowns": self.slowdowns, "keeping_up": self.keeping_up()}

    def totals(self) -> dict:
        """The whole run's pacing: chunks, real-time factor, lateness p50/p99/max (ms), overruns."""
        wall = time.perf_counter() - self.first_wall
        lateness = np.array(self.lateness) if self.lateness else np.zeros(1)
        return {"chunks": len(self.lateness), "wall_time_paced_s": wall,
                "rtf": (self._sim_t - self.sim_start) / wall if wall > 0 else 1.0,
                "lateness_p50_ms": float(np.percentile(lateness, 50) * 1e3),
                "lateness_p99_ms": float(np.percentile(lateness, 99) * 1e3),
                "lateness_max_ms": float(lateness.max() * 1e3), "overruns": self.overruns, "slowdowns": self.slowdowns}


@dataclass(frozen=True)
class SessionOptions:
    """How a process runs a session: chunk s, state_rate Hz, record directory, limits."""

    scenario: Scenario
    record: str
    limits: CommandLimits = CommandLimits()
    chunk: float = CHUNK
    state_rate: float = STATE_RATE
    quiet: bool = False
    mcap: bool = False
    realtime: bool = False


def _drain(inputs, core: SessionCore, limit: int = 200) -> None:
    for _ in range(limit):
        try:
            client_id, message = inputs.get_nowait()
        except queue.Empty:
            return
        except (EOFError, OSError, ValueError):
            return
        core.handle(client_id, message)


def _broadcast(outputs, snapshot: dict, wait: float = 0.0) -> None:
    """Put ``snapshot`` on every output; a full one is skipped (after ``wait`` s)."""
    for channel in outputs:
        try:
            channel.put(snapshot, timeout=wait) if wait > 0.0 else channel.put_nowait(snapshot)
        except queue.Full:
            pass  # a slow reader misses snapshots; it never slows the session


def run_paced(core: SessionCore, inputs, outputs, stop_event, chunk: float = CHUNK, state_rate: float = STATE_RATE,
              parent_alive=None, report=None) -> dict:
    """Advance ``core`` in chunks of ``chunk`` s paced to the wall clock until it stops.

    Inputs are drained before each chunk; a snapshot goes to every output at
    ``state_rate``.  Stops on ``stop_event``, a Control "stop", the simulation ending
    (divergence) or ``parent_alive()`` turning False.  Returns the pacing totals.
    The clock starts after the first chunk (:func:`warm_up`).
    """
    pacer = Pacer(sim_start=core.t)
    state_period = 1.0 / state_rate
    next_state = core.t
    next_check = time.perf_counter() + 1.0
    lag = LagReport(pacer, report) if report is not None else None
    while core.running and not stop_event.is_set():
        _drain(inputs, core)
        core.advance(chunk)
        pacer.wait(core.t)
        if core.t >= next_state - 1e-9:
            next_state += state_period
            _broadcast(outputs, core.snapshot(pacer.stats()))
        if time.perf_counter() > next_check:
            next_check += 1.0
            if parent_alive is not None and not parent_alive():
                core.stop_requested = "the parent process ended"
            if lag is not None:
                lag.check()
    return pacer.totals()


class LagReport:
    """Tells the terminal when the session cannot keep up: at the first slowdown, then at
    most once every REPORT_EVERY s, with how far it fell behind and the real-time factor it
    ran at over that stretch (its last REPORT_EVERY s).  ``check()`` about once a second."""

    def __init__(self, pacer: Pacer, report):
        self.pacer, self.report = pacer, report
        self.samples = deque(maxlen=int(REPORT_EVERY) + 2)  # (wall s, sim s, slowdowns, behind s), one per check
        self.samples.append(self._sample())
        self.next_report = -math.inf

    def _sample(self) -> tuple:
        pacer = self.pacer
        return time.perf_counter(), pacer.sim_t, pacer.slowdowns, pacer.behind

    def check(self) -> None:
        now = self._sample()
        self.samples.append(now)
        wall, sim_t, slowdowns, behind = now
        if wall < self.next_report:
            return
        since = next(sample for sample in self.samples if wall - sample[0] <= REPORT_EVERY + 0.5)
        new = slowdowns - since[2]
        if new <= 0 or wall <= since[0]:
            return
        self.next_report = wall + REPORT_EVERY
        self.report(f"cannot keep up with the wall clock: {behind - since[3]:.2f} s behind in the last {wall - since[0]:.1f} s "
                    f"({new} slowdown{'s' if new > 1 else ''}), real-time factor {(sim_t - since[1]) / (wall - since[0]):.3f}; "
                    "the session slows down rather than racing to catch up")


def warm_up(core: SessionCore, outputs, chunk: float = CHUNK) -> None:
    """One chunk and one snapshot before the clock starts: the first chunk loads the compiled
    kernels (~40 ms) and the first snapshot starts each output's feeder thread, costs that
    would otherwise make the paced run's first chunks late."""
    core.advance(chunk)
    _broadcast(outputs, core.snapshot())


def realtime_priority(priority: int = REALTIME_PRIORITY) -> str:
    """Ask for real-time scheduling (SCHED_FIFO at ``priority``) for this thread and those it starts.

    The session sleeps most of each chunk, so it takes little from other work, but a busy
    process beside it at normal priority delays its wake-ups and preempts its chunks by
    several ms (docs/teleop.md, "Pacing under load").  Allowed for root, CAP_SYS_NICE or an
    RLIMIT_RTPRIO of at least ``priority``; otherwise the session runs at normal priority.
    Returns what it got, one line.
    """
    if not hasattr(os, "sched_setscheduler"):
        return "normal priority (this system has no SCHED_FIFO)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as error:
        return (f"normal priority (real-time scheduling not permitted: {error.strerror}; "
                "allow it with an rtprio limit, e.g. in /etc/security/limits.conf)")
    return f"real-time priority (SCHED_FIFO {priority})"


def normal_priority() -> None:
    """Back to normal scheduling (after the paced run: saving needs no real-time priority, and
    at real-time priority this thread would not let the feeder threads run before it exits)."""
    if hasattr(os, "sched_setscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _flush(outputs, timeout: float) -> None:
    """Wait (at most ``timeout`` s) until every output's feeder thread has written what was put.

    The outputs' joins are cancelled (a reader that went away must not hang the exit), so the
    process would otherwise exit with "stopped" still in a feeder's buffer.
    multiprocessing.Queue has no public way to ask; its buffer is ``_buffer``.
    """
    deadline = time.monotonic() + timeout
    for channel in outputs:
        while getattr(channel, "_buffer", None) and time.monotonic() < deadline:
            time.sleep(0.01)


def _session_process(options: SessionOptions, inputs, outputs, events, stop_event) -> None:
    """The session's process: build, announce, run paced, save, announce."""
    stop_reason = []
    started = time.perf_counter()

    def progress(step: int) -> None:
        events.put({"type": "progress", "step": step, "steps": len(START_STEPS), "stage": START_STEPS[step],
                    "elapsed": time.perf_counter() - started})

    def on_signal(number, frame):
        stop_reason.append(signal.Signals(number).name)
        stop_event.set()

    for name in ("SIGINT", "SIGTERM", "SIGHUP"):  # Ctrl-C, kill, the terminal closing: stop and save
        signal.signal(getattr(signal, name), on_signal)
    for channel in outputs:
        channel.cancel_join_thread()  # exiting never waits for a reader that went away
    try:
        from ..robot import load

        progress(1)
        robot = load(options.scenario.robot)
        progress(2)
        core = SessionCore(options.scenario, robot=robot, limits=options.limits)
        progress(3)
        warm_up(core, outputs, options.chunk)
    except Exception as error:  # reported to the parent as one line
        message = str(error) if isinstance(error, AerialManipError) else f"{error.__class__.__name__}: {error}"
        events.put({"type": "error", "message": message})
        return
    parent = multiprocessing.parent_process()
    gc.collect()
    gc.freeze()  # the model, robot and stack are long-lived: later collections need not walk them
    priority = realtime_priority() if options.realtime else "normal priority (real-time scheduling not asked for)"
    events.put({"type": "ready", "t": core.t, "priority": priority, "elapsed": time.perf_counter() - started})

    def report(line):
        if not options.quiet:
            print(f"aerialmanip teleop: {line}", file=sys.stderr, flush=True)

    totals = {}
    try:
        totals = run_paced(core, inputs, outputs, stop_event, options.chunk, options.state_rate,
                           parent_alive=(parent.is_alive if parent is not None else None), report=report)
        totals["priority"] = priority
    finally:
        normal_priority()
        _drain(inputs, core)  # a "stop" sent with the stop event says why
        reason = (core.stop_requested or (stop_reason[0] if stop_reason else "")
                  or (core.sim.message if core.sim.done else "stopped"))
        try:
            path = core.save(options.record, reason, totals, mcap=options.mcap)
        except OSError as error:  # the folder went away or filled up during the flight: the flight is not lost
            fallback = default_record_dir()
            report(f"cannot save in {options.record} ({error.strerror or error}); saving in {fallback}")
            path = core.save(fallback, reason, totals, mcap=options.mcap)
        status = core.sim.status.value if core.sim.status else "completed"
        # Front ends first: the parent stops them once it hears "saved", and they pass "stopped" on before they close.
        _broadcast(outputs, {"type": "stopped", "record": str(path), "reason": reason}, wait=1.0)
        _flush(outputs, timeout=2.0)
        events.put({"type": "saved", "record": str(path), "t": core.t, "reason": reason, "status": status, **totals})


class LiveSession:
    """A :class:`SessionCore` in its own process, paced to the wall clock (module doc).

    scenario : a Scenario or None (hover at 1.5 m); made open-ended by :func:`live_scenario`.
    record : where the recording goes (default ``results/teleop-TIMESTAMP``).  limits :
    :class:`CommandLimits`.  chunk : s per paced chunk.  state_rate : Hz of snapshots.
    mcap : also write the recording as ``flight.mcap`` (ROS 2 messages, docs/export.md).
    realtime : ask for real-time scheduling (:func:`realtime_priority`; where the system
    does not allow it, the session runs at normal priority).  ``aerialmanip teleop`` asks;
    the default does not, so that a program's or a test's session slows down with the
    machine as its other processes do.  After :meth:`start`,
    ``priority`` says which it got.

    >>> with LiveSession(record="out") as session:        # doctest: +SKIP
    ...     states = session.subscribe()   # before start()
    ...     session.start()
    ...     session.send("me", Setpoint(velocity_W=(0.5, 0, 0), source="script"))
    ...     print(states.get(timeout=1)["p_WB"])
    """

    def __init__(self, scenario: Scenario | None = None, record=None, limits: CommandLimits = CommandLimits(),
                 chunk: float = CHUNK, state_rate: float = STATE_RATE, quiet: bool = False, mcap: bool = False,
                 realtime: bool = False, **overrides):
        if not (math.isfinite(chunk) and 0.0 < chunk <= 0.05):
            raise ConfigError(f"chunk must be in (0, 0.05] s, got {chunk!r}")
        if not (math.isfinite(state_rate) and 1.0 <= state_rate <= 1000.0):
            raise ConfigError(f"state_rate must be in [1, 1000] Hz, got {state_rate!r}")
        self.scenario = live_scenario(scenario, **overrides)
        limits = world_limits(self.scenario, limits)
        self.record = Path(record) if record is not None else default_record_dir()
        if mcap:
            from ..export.mcap_file import require_mcap

            require_mcap()  # before the flight, not when it is saved
        self.options = SessionOptions(self.scenario, str(self.record), limits, chunk, state_rate, quiet, mcap, bool(realtime))
        self._context = multiprocessing.get_context("spawn")
        self.inputs = self._context.Queue(maxsize=1024)
        self._outputs: list = []
        self._events = self._context.Queue()
        self._stop = self._context.Event()
        self._process = None
        self.saved: dict | None = None
        self.priority: str | None = None

    def subscribe(self, maxsize: int = 256):
        """A new queue of state snapshots (call before :meth:`start`)."""
        if self._process is not None:
            raise AerialManipError("subscribe() before start(): the session's process takes its channels when it starts")
        channel = self._context.Queue(maxsize=maxsize)
        self._outputs.append(channel)
        return channel

    def start(self, timeout: float = 120.0, progress=None) -> "LiveSession":
        """Start the session's process and wait until it flies (or report why not, one line).

        progress : called with each step of the start, ``{"type": "progress", "step",
        "steps", "stage", "elapsed"}`` (steps of :data:`START_STEPS`; elapsed s since the
        process started), so that front ends can show it while the session builds.
        """
        started = time.perf_counter()
        if progress is not None:
            progress({"type": "progress", "step": 0, "steps": len(START_STEPS), "stage": START_STEPS[0], "elapsed": 0.0})
        self._process = self._context.Process(
            target=_session_process, args=(self.options, self.inputs, self._outputs, self._events, self._stop),
            name="aerialmanip-session", daemon=False)
        self._process.start()
        while True:
            try:
                event = self._events.get(timeout=max(0.0, started + timeout - time.perf_counter()))
            except queue.Empty:
                self.kill()
                raise AerialManipError(f"the session did not start within {timeout:g} s") from None
            if event["type"] == "error":
                self._process.join(5.0)
                raise AerialManipError(f"the session could not start: {event['message']}")
            if event["type"] == "ready":
                self.priority = event.get("priority")
                return self
            if progress is not None:
                progress(event)

    @property
    def alive(self) -> bool:
        return self._process is not None and self._process.is_alive()

    def send(self, client_id: str, message) -> bool:
        """Queue ``(client_id, Setpoint | Control)`` for the session; False if the queue is full."""
        try:
            self.inputs.put_nowait((client_id, message))
            return True
        except queue.Full:
            return False

    def stop(self, timeout: float = 60.0, reason: str = "") -> dict | None:
        """Stop the session, wait for its recording; returns {"record": dir, pacing totals...}.
        ``reason`` (e.g. "SIGINT") is recorded and told to the clients in "stopped"."""
        if self._process is None:
            return self.saved
        if reason and self.alive:
            self.send("front end", Control("stop", reason=reason))  # read as the loop ends
        self._stop.set()
        self.wait(timeout)
        return self.saved

    def wait(self, timeout: float | None = None) -> dict | None:
        """Wait for the session to end by itself (or be stopped) and save."""
        if self._process is None:
            return self.saved
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.saved is None and (deadline is None or time.monotonic() < deadline):
            try:
                event = self._events.get(timeout=0.5)
            except queue.Empty:
                if not self._process.is_alive():
                    break  # it ended without saving (it never started, or it was killed)
                continue
            if event.get("type") == "saved":
                self.saved = event
        self._process.join(10.0)
        if self._process.is_alive():
            self.kill()
        return self.saved

    def kill(self) -> None:
        if self._process is not None and self._process.is_alive():
            self._process.terminate()
            self._process.join(5.0)

    def __enter__(self) -> "LiveSession":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
