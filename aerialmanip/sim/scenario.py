"""Scenarios are data: a robot, references, events, a controller, gains and rates.

Named scenarios (``aerialmanip.scenarios``) and scenario files are built from these
frozen dataclasses; the :class:`~aerialmanip.sim.simulator.Simulator` runs one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from ..params import MAX_MASS, at_most, finite_number, non_negative_number, positive_number, show, vector3
from ..sensing.params import SensingConfig
from ..stack import registry
from ..trajectories import Constant, Profile
from ..world.spec import World
from ..stack.gains import check_gains
from ..stack.stacks import StackConfig, rotors_from_layout
from .observer_start import check_observer_initial
from .plant_effects import check_plant

CONTROLLERS = registry.names(registry.CONTROLLERS)
COMPENSATIONS = registry.names(registry.COMPENSATIONS)


def _finite(values, what: str) -> tuple[float, ...]:
    try:
        numbers = tuple(float(x) for x in np.atleast_1d(values))
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: {values!r} is not a list of numbers") from None
    if not all(math.isfinite(x) for x in numbers):
        raise ConfigError(f"{what}: {values!r} is not finite")
    return numbers


def _positive(value, what: str) -> float:
    number = _finite(value, what)[0]
    if number <= 0.0:
        raise ConfigError(f"{what} must be positive, got {value!r}")
    return number


@dataclass(frozen=True)
class Payload:
    """At ``time`` (s) a mass (kg) attaches at ``frame`` (default: the end effector).

    Modelled as a solid sphere of ``radius`` (m) centred on the frame: the plant's
    inertia changes, the controllers are not told.
    """

    time: float
    mass: float
    frame: str | None = None
    radius: float = 0.02

    def __post_init__(self):
        object.__setattr__(self, "time", _finite(self.time, "payload time")[0])
        object.__setattr__(self, "mass", at_most("payload mass", _positive(self.mass, "payload mass"), MAX_MASS, "kg"))
        object.__setattr__(self, "radius", _positive(self.radius, "payload radius"))


@dataclass(frozen=True)
class Grip:
    """At ``time`` (s) the gripper closes: it holds the nearest graspable object of the
    scenario's world within the capture distance of the tool tip (docs/world.md)."""

    time: float

    def __post_init__(self):
        object.__setattr__(self, "time", _finite(self.time, "grip time")[0])


@dataclass(frozen=True)
class Release:
    """At ``time`` (s) the gripper opens: the held object leaves with the tip's velocity."""

    time: float

    def __post_init__(self):
        object.__setattr__(self, "time", _finite(self.time, "release time")[0])


@dataclass(frozen=True)
class ForceTask:
    """Press on a surface with a commanded force (docs/world.md, "Pushing on a wall").

    Between ``start`` and ``end`` (s) the contact force along ``normal_W`` (3,), the
    direction the tool pushes (into the surface, normalised), is commanded to ``force`` N,
    ramped in over ``ramp`` s.  An admittance outer loop moves the position reference
    along the normal by ``compliance`` (m/N) times the force error, the contact force
    estimated by the force observer (m_B F_hat_W . normal_W): the observer's integral
    action drives the error to zero (:class:`~aerialmanip.sim.references.AdmittanceReferences`).
    """

    start: float
    end: float
    force: float
    normal_W: tuple[float, float, float] = (1.0, 0.0, 0.0)
    ramp: float = 1.0
    compliance: float = 0.05

    def __post_init__(self):
        owner = "force_task"
        for name in ("start", "end"):
            object.__setattr__(self, name, finite_number(owner, name, getattr(self, name)))
        if self.end <= self.start:
            raise ConfigError(f"force_task.end {self.end:g} s must be after its start {self.start:g} s")
        object.__setattr__(self, "force", at_most("force_task.force", positive_number(owner, "force", self.force), MAX_TASK_FORCE, "N"))
        normal = np.array(vector3(owner, "normal_W", self.normal_W, positive=False))
        if np.linalg.norm(normal) < 1e-9:
            raise ConfigError(f"force_task.normal_W must not be zero, got {show(self.normal_W)}")
        object.__setattr__(self, "normal_W", tuple(float(x) for x in normal / np.linalg.norm(normal)))
        object.__setattr__(self, "ramp", non_negative_number(owner, "ramp", self.ramp))
        object.__setattr__(self, "compliance", at_most("force_task.compliance", positive_number(owner, "compliance", self.compliance),
                                                       1.0, "m/N"))

    def commanded(self, t: float) -> float:
        """The commanded force at t, N (0 outside the window; ramped in linearly)."""
        if not self.start <= t < self.end:
            return 0.0
        return self.force * (1.0 if self.ramp == 0.0 else min(1.0, (t - self.start) / self.ramp))


MAX_TASK_FORCE = 100.0
"""N: a force task beyond this is a typo (the shipped vehicle's rotors give 54 N in all)."""

TIMED_EVENTS = (Payload, Grip, Release)
"""Events that happen at one physics step (the schedule's event steps)."""


@dataclass(frozen=True)
class Gust:
    """An external wrench on the body between ``start`` and ``end`` (s).

    force_W (3,) N in the world frame, torque_B (3,) N m in the body frame, both at
    the base origin.
    """

    start: float
    end: float
    force_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_B: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "start", _finite(self.start, "gust start")[0])
        object.__setattr__(self, "end", _finite(self.end, "gust end")[0])
        if self.end <= self.start:
            raise ConfigError(f"gust end {self.end} s must be after its start {self.start} s")
        object.__setattr__(self, "force_W", _vector3(self.force_W, "gust force_W"))
        object.__setattr__(self, "torque_B", _vector3(self.torque_B, "gust torque_B"))


def _vector3(values, what: str) -> tuple[float, float, float]:
    numbers = _finite(values, what)
    if len(numbers) != 3:
        raise ConfigError(f"{what}: needs 3 components, got {len(numbers)}")
    return numbers  # type: ignore[return-value]


@dataclass(frozen=True)
class InitialState:
    """Initial pose and velocity: p_WB (m), rpy (rad, roll-pitch-yaw of R_WB), q_arm (rad,
    default zeros), v_W (m/s, world), w_B (rad/s, body)."""

    p_WB: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_arm: tuple[float, ...] | None = None
    v_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    w_B: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ("p_WB", "rpy", "v_W", "w_B"):
            object.__setattr__(self, name, _vector3(getattr(self, name), f"initial {name}"))
        if self.q_arm is not None:
            object.__setattr__(self, "q_arm", _finite(self.q_arm, "initial q_arm"))


@dataclass(frozen=True)
class References:
    """What the controllers track.

    position : Profile (3,) p_ref_W, m.  arm : Profile (n,) q_arm_ref, rad (None: hold
    zero), or :class:`~aerialmanip.timelines.JointTimelines` (one profile per joint,
    by URDF name or index, bound to the robot by the simulator).  angular_velocity : Profile (3,) w_ref_B, rad/s, for the thesis's
    angular-velocity controller (None: zero).  yaw : Profile (1,) heading, rad, for SE(3).
    """

    position: Profile
    arm: Profile | None = None
    angular_velocity: Profile | None = None
    yaw: Profile = field(default_factory=lambda: Constant((0.0,)))

    def __post_init__(self):
        if self.position.dim != 3:
            raise ConfigError(f"position reference has {self.position.dim} components, expected 3")
        if self.angular_velocity is not None and self.angular_velocity.dim != 3:
            raise ConfigError(f"angular-velocity reference has {self.angular_velocity.dim} components, expected 3")
        if self.yaw.dim != 1:
            raise ConfigError(f"yaw reference has {self.yaw.dim} components, expected 1")


@dataclass(frozen=True)
class SimConfig:
    """Rates and integration, in s.

    dt : physics step.  control_dt : observers and UAV controllers (a multiple of dt).
    joint_control_dt : the arm's joint controller (a multiple of dt dividing
    control_dt; default control_dt): a stiff arm loop can run faster than the rest.
    log_dt : logging (a multiple of dt).  integrator : 'rk4' or 'euler'.
    """

    dt: float = 5e-4
    control_dt: float = 1e-3
    log_dt: float = 1e-2
    integrator: str = "rk4"
    joint_control_dt: float | None = None

    def __post_init__(self):
        if self.joint_control_dt is None:
            object.__setattr__(self, "joint_control_dt", self.control_dt)
        for name in ("dt", "control_dt", "log_dt", "joint_control_dt"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        if self.control_every % self.joint_control_every:
            raise ConfigError(f"joint_control_dt = {self.joint_control_dt:g} s must divide control_dt = {self.control_dt:g} s")
        for name in ("control_dt", "log_dt", "joint_control_dt"):
            ratio = getattr(self, name) / self.dt
            if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
                raise ConfigError(f"{name} = {getattr(self, name):g} s must be a whole multiple of dt = {self.dt:g} s")
        if self.integrator not in ("rk4", "euler"):
            raise ConfigError(f"unknown integrator '{self.integrator}': choose rk4 or euler")

    @property
    def control_every(self) -> int:
        return int(round(self.control_dt / self.dt))

    @property
    def joint_control_every(self) -> int:
        return max(1, int(round(self.joint_control_dt / self.dt)))

    @property
    def log_every(self) -> int:
        return int(round(self.log_dt / self.dt))


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs, as data.

    robot : load() source (None: the shipped vehicle).  controller : 'thesis' or
    'se3'.  compensation : 'none', 'observer' or 'model' (the model's exact arm
    reaction, an oracle for comparison).  gains : a gain-set name ('default' or
    'table-4.1'), or a table of a set and overrides (:mod:`aerialmanip.stack.gains`).  actuator_limits : rotor thrusts in [0, f_max] and joint efforts
    clipped.  transient : s, excluded from the observer-error summary.
    position_axes : which axes the thesis's thrust controller regulates (its §4.1: z).
    rotor_layout : for robots whose URDF declares no rotors, e.g.
    ``{"type": "x", "arm_length": 0.25, "max_thrust": 15.0, "moment_coefficient": 0.016}``
    (types x, +, hexarotor, urdf; ``replace_urdf = true`` flies it instead of the URDF's).
    observer_initial : where the observers start ('auto', 'hover', 'zero' or
    ``{F_hat_W, T_hat_B}``; :mod:`aerialmanip.sim.observer_start`).
    plant : optional motor lag and body drag (:mod:`aerialmanip.sim.plant_effects`).
    world : the ground, objects and contact (:class:`~aerialmanip.world.World`, docs/world.md);
    None: empty space, as the thesis flies.  force_task : a commanded contact force
    (:class:`ForceTask`; needs a world).
    sensing : what the stack reads: the plant's state ('truth', the default) or sensors
    through an estimator (:class:`~aerialmanip.sensing.SensingConfig`, docs/sensing.md).
    """

    name: str
    duration: float
    references: References
    description: str = ""
    robot: str | None = None
    initial: InitialState = field(default_factory=InitialState)
    events: tuple = ()
    controller: str = "thesis"
    compensation: str = "observer"
    gains: str | dict = "default"
    actuator_limits: bool = True
    sim: SimConfig = field(default_factory=SimConfig)
    transient: float = 2.0
    position_axes: tuple[bool, bool, bool] = (False, False, True)
    rotor_layout: dict | None = None
    literal: bool = False
    sensing: SensingConfig = field(default_factory=SensingConfig)
    observer_initial: str | dict = "auto"
    plant: dict | None = None
    world: World | None = None
    force_task: ForceTask | None = None

    def __post_init__(self):
        if not self.name:
            raise ConfigError("a scenario needs a name")
        object.__setattr__(self, "duration", _positive(self.duration, "duration"))
        object.__setattr__(self, "transient", _finite(self.transient, "transient")[0])
        registry.check("controller", registry.CONTROLLERS, self.controller)
        registry.check("compensation", registry.COMPENSATIONS, self.compensation)
        object.__setattr__(self, "observer_initial", check_observer_initial(self.observer_initial))
        object.__setattr__(self, "gains", check_gains(self.gains))
        object.__setattr__(self, "plant", check_plant(self.plant))
        if self.rotor_layout and self.rotor_layout.get("type", "x") != "urdf":
            rotors_from_layout(self.rotor_layout)  # checked now, though the robot decides whether it is flown
        for event in self.events:
            if not isinstance(event, (Payload, Gust, Grip, Release)):
                raise ConfigError(f"unknown event {event!r}: use Payload, Gust, Grip or Release")
            if isinstance(event, (Grip, Release)) and self.world is None:
                raise ConfigError(f"a {type(event).__name__.lower()} event needs a [world] table with an object to hold")
        if self.world is not None and not isinstance(self.world, World):
            raise ConfigError(f"world must be a World, got {self.world!r}")
        if self.force_task is not None and (not isinstance(self.force_task, ForceTask) or self.world is None):
            raise ConfigError("force_task needs a [world] table with a surface to push on" if self.world is None
                              else f"force_task must be a ForceTask, got {self.force_task!r}")
        if not isinstance(self.sensing, SensingConfig):
            raise ConfigError(f"sensing must be a SensingConfig, got {self.sensing!r}")

    def stack_config(self) -> StackConfig:
        """The fields the control stack is built from."""
        return StackConfig(
            controller=self.controller, compensation=self.compensation, gains=self.gains, control_dt=self.sim.control_dt,
            actuator_limits=self.actuator_limits, position_axes=tuple(self.position_axes), rotor_layout=self.rotor_layout,
        )

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (``sim=...`` accepts a dict of SimConfig fields)."""
        if isinstance(changes.get("sim"), dict):
            changes["sim"] = dataclasses.replace(self.sim, **changes["sim"])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """A JSON-ready record of the scenario (stored in each result's meta)."""
        refs = self.references
        return {
            "name": self.name,
            "description": self.description,
            "duration": self.duration,
            "robot": self.robot,
            "controller": self.controller,
            "compensation": self.compensation,
            "gains": self.gains,
            "actuator_limits": self.actuator_limits,
            "literal": self.literal,
            "transient": self.transient,
            "position_axes": list(self.position_axes),
            "rotor_layout": self.rotor_layout,
            "sensing": self.sensing.to_dict(),
            "observer_initial": self.observer_initial,
            "plant": self.plant,
            **({} if self.world is None else {"world": self.world.to_dict()}),
            **({} if self.force_task is None else {"force_task": dataclasses.asdict(self.force_task)}),
            "sim": dataclasses.asdict(self.sim),
            "initial": dataclasses.asdict(self.initial),
            "events": [dict(type=type(e).__name__.lower(), **dataclasses.asdict(e)) for e in self.events],
            "references": {
                "position": refs.position.to_dict(),
                "arm": None if refs.arm is None else refs.arm.to_dict(),
                "angular_velocity": None if refs.angular_velocity is None else refs.angular_velocity.to_dict(),
                "yaw": refs.yaw.to_dict(),
            },
        }


# -- checks before a run (one line each, naming the event) -----------------------------------
def check_event_times(scenario, until: float | None = None) -> None:
    """Events at or after 0 and, with ``until`` (a scenario file's own duration), not after it.

    A built-in scenario shortened with ``--duration`` keeps its later events (they do
    not happen); a file that places an event after its own end is a mistake.
    """
    for index, event in enumerate(scenario.events):
        field = f"events[{index}]"
        if isinstance(event, Gust):
            start, end, what = event.start, event.end, f"gust from {event.start:g} s to {event.end:g} s"
        elif isinstance(event, TIMED_EVENTS):
            kind = type(event).__name__.lower()
            start, end, what = event.time, event.time, f"{kind} at {event.time:g} s"
        else:
            continue
        if start < 0 or (until is not None and end > until):
            span = f"0 to {until:g} s" if until is not None else "it starts at 0 s"
            raise ConfigError(f"{field}: {what} is outside the run ({span})")


def check_events(scenario, robot) -> None:
    """Event times (see :func:`check_event_times`) and payload frames that exist, before the run."""
    check_event_times(scenario)
    for index, event in enumerate(scenario.events):
        if isinstance(event, Payload):
            frame = event.frame or robot.ee_frame_name
            if frame is None or not robot.model.existFrame(frame):
                raise ConfigError(f"events[{index}]: payload frame '{frame}' is not a frame of robot '{robot.name}'")
