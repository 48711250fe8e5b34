"""Plant effects between the control stack and the rigid-body plant: motor lag and body drag.

Both are optional and off by default.  The control stack keeps assuming ideal rotors
and still air, so its observers see lag and drag as part of the disturbance.

Motor dynamics (as RotorPy and PX4's SITL model them)
    Each rotor's speed w_i (rad/s) follows its command with a first-order lag,
    ``dw_i/dt = (w_cmd_i - w_i) / tau_i``, with the time constant ``tau_up`` while
    speeding up and ``tau_down`` while slowing down (RotorS's timeConstantUp/Down).
    The command is the speed giving the stack's rotor thrust,
    ``w_cmd = sqrt(f_cmd / k_f)`` clipped to [0, w_max].  The rotor then produces
    thrust ``k_f w^2`` along its axis and yaw torque ``-spin k_tau w^2`` with
    ``k_tau = moment_coefficient k_f``; ``k_f``, ``k_tau`` and ``w_max`` are the
    rotor's (URDF rotor block: motorConstant, momentConstant, maxRotVelocity).  Over
    one physics step the command is constant, so the speed is advanced exactly,
    ``w <- w_cmd + (w - w_cmd) exp(-dt / tau)``, and the thrust is held over the step.
    The rotors start at the speed of the first command (a run starts in flight).
Linear body drag
    ``f_drag_B = -D v_B`` at the base origin, D = diag(drag_B) in N s/m (body axes),
    relative to still air.

Declared in the URDF (the vehicle's own values)::

    <gazebo>
      <plugin name="rotor_0_model" filename="librotors_gazebo_motor_model.so">
        ...                                   (the rotor block: motorConstant, ...)
        <timeConstantUp>0.0125</timeConstantUp>      <!-- s, in every rotor block or none -->
        <timeConstantDown>0.025</timeConstantDown>   <!-- s, optional: default timeConstantUp -->
      </plugin>
    </gazebo>
    <gazebo>
      <plugin name="body_drag" filename="aerialmanip_body_drag">
        <linkName>base_link</linkName>                          <!-- the root link -->
        <linearDragCoefficients>0.3 0.3 0.5</linearDragCoefficients>  <!-- N s/m -->
      </plugin>
    </gazebo>

(checked by :mod:`aerialmanip.validation` with the rest of the file), or in a
scenario's ``plant`` table::

    [plant]
    motor_time_constant = 0.03        # s: every rotor, or a list with one per rotor
    motor_time_constant_down = 0.05   # s, optional (default: motor_time_constant)
    drag_B = [0.3, 0.3, 0.5]          # N s/m, optional

The table overrides the URDF field by field (:func:`effect_values`): its
``motor_time_constant`` replaces the rotors' timeConstantUp and, unless the table also
gives ``motor_time_constant_down``, their timeConstantDown (the table's lag is the
same both ways); its ``motor_time_constant_down`` alone replaces timeConstantDown
only; its ``drag_B`` replaces the body drag (``[0, 0, 0]`` turns it off).  The URDF's
time constants belong to its rotors: a ``rotor_layout`` that replaces them flies ideal
rotors unless the table gives a lag.  Without either, the plant receives the stack's
wrench as it is.
"""

from __future__ import annotations


import numpy as np

from ..actuation import rotor_wrench_matrix
from ..errors import ConfigError
from ..params import MAX_BODY_DRAG, MAX_TIME_CONSTANT, at_most, finite_numbers, show

PLANT_FIELDS = ("motor_time_constant", "motor_time_constant_down", "drag_B")


def check_plant(value) -> dict | None:
    """A scenario's ``plant`` table, checked (module doc); None when absent."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ConfigError(f"plant must be a table with {', '.join(PLANT_FIELDS)}, got {value!r}")
    unknown = sorted(set(map(str, value)) - set(PLANT_FIELDS))
    if unknown:
        raise ConfigError(f"plant.{unknown[0]}: unknown field; expected one of {', '.join(PLANT_FIELDS)}")
    checked = {}
    for name in ("motor_time_constant", "motor_time_constant_down"):
        if name in value:
            checked[name] = list(_numbers(name, value[name], kind="positive"))
            at_most(f"plant.{name}", max(checked[name]), MAX_TIME_CONSTANT, "s")
    if "drag_B" in value:
        drag = _numbers("drag_B", value["drag_B"])
        if len(drag) == 1:
            drag = drag * 3
        if len(drag) != 3 or min(drag) < 0.0:
            raise ConfigError(f"plant.drag_B must be 3 non-negative numbers (N s/m), got {value['drag_B']!r}")
        at_most("plant.drag_B", max(drag), MAX_BODY_DRAG, "N s/m")
        checked["drag_B"] = list(drag)
    return checked


def _numbers(name: str, value, kind: str = "") -> tuple[float, ...]:
    """plant.``name``: a number or a non-empty list of them (:func:`aerialmanip.params.finite_numbers`)."""
    numbers = finite_numbers("plant", name, value, scalar=True, kind=kind)
    if not numbers:
        raise ConfigError(f"plant.{name} must be a number or a list of numbers, got {show(value)}")
    return numbers


def effect_values(plant: dict | None, rotors, urdf_rotors, urdf_drag_B) -> tuple:
    """``(time_up, time_down, drag_B)`` the plant flies: the scenario's ``plant`` table
    over the URDF's declarations (module doc), each None where neither gives one.

    rotors : the rotors flown; urdf_rotors : the URDF's (its time constants apply only
    when they are the ones flown); urdf_drag_B : the URDF's body drag or None."""
    plant = plant or {}
    declared = bool(rotors) and _same_rotors(rotors, urdf_rotors)
    urdf_up = [r.time_constant_up for r in rotors] if declared and rotors[0].time_constant_up is not None else None
    urdf_down = [r.time_constant_down or r.time_constant_up for r in rotors] if urdf_up is not None else None
    up = plant.get("motor_time_constant", urdf_up)
    if "motor_time_constant_down" in plant:
        down = plant["motor_time_constant_down"]
        if up is None:
            raise ConfigError("plant.motor_time_constant_down needs a speed-up time constant: plant.motor_time_constant "
                              "or the URDF rotor blocks' <timeConstantUp>")
    else:
        down = up if "motor_time_constant" in plant else urdf_down
    drag = plant.get("drag_B", urdf_drag_B)
    return up, down, drag


def _same_rotors(a, b) -> bool:
    # Identity: plant_rotors hands over the URDF's own Rotor objects (comparing fields
    # would compare numpy arrays).
    return len(a) == len(b) and all(x is y for x, y in zip(a, b))


class PlantEffects:
    """Motor lag and body drag applied to the stack's generalized force (module doc).

    rotors : the vehicle's rotors (the stack allocates to the same ones).
    time_up, time_down : (n,) s, or None for ideal rotors.  drag_B : (3,) N s/m or None.
    """

    def __init__(self, rotors, time_up=None, time_down=None, drag_B=None, vehicle: str = "the vehicle"):
        """vehicle : how errors name what flies the rotors (e.g. a robot's label)."""
        self.rotors = tuple(rotors)
        self.motors = time_up is not None
        n = len(self.rotors)
        if self.motors:
            if n == 0:
                raise ConfigError("plant: motor dynamics need rotors (the URDF's rotor blocks or a rotor_layout)")
            self.time_up = _per_rotor(time_up, n, "motor_time_constant", vehicle)
            self.time_down = _per_rotor(time_down if time_down is not None else time_up, n, "motor_time_constant_down", vehicle)
            self.k_f = np.array([r.thrust_coefficient for r in self.rotors])
            self.w_max = np.array([r.max_rotor_speed for r in self.rotors])
            self.wrench_matrix = rotor_wrench_matrix(self.rotors)  # per unit thrust, moment = coefficient x thrust
            self.w = None  # rotor speeds, rad/s: set by the first command
        self.drag_B = None if drag_B is None or not np.any(drag_B) else np.asarray(drag_B, dtype=float)
        self._tau = None

    @classmethod
    def for_scenario(cls, scenario, robot, rotors, n_commands: int | None = None) -> "PlantEffects | None":
        """The scenario's (and the URDF's) effects, or None when there are none.

        n_commands : the number of rotor thrusts the stack commands (must match ``rotors``
        when motors are simulated)."""
        up, down, drag = effect_values(scenario.plant, rotors, robot.rotors, getattr(robot, "drag_B", None))
        if up is None and (drag is None or not np.any(drag)):
            return None
        flown_from_urdf = _same_rotors(rotors, robot.rotors)
        vehicle = robot.label if flown_from_urdf else f"{robot.label} with the scenario's rotor_layout"
        if up is not None and n_commands is not None and n_commands != len(rotors):
            raise ConfigError(f"plant: the stack commands {n_commands} rotors, {vehicle} has {len(rotors)}")
        return cls(rotors, up, down, drag, vehicle=vehicle)

    @property
    def last_tau(self) -> np.ndarray | None:
        """The generalized force (nv,) last handed to the plant (None before the first step)."""
        return self._tau

    @property
    def rotor_speeds(self) -> np.ndarray | None:
        """The rotors' current speeds, rad/s (None before the first command or without motors)."""
        return None if not self.motors or self.w is None else self.w.copy()

    def apply(self, tau: np.ndarray, rotor_thrusts: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """The generalized force (nv,) the plant receives over the next step of ``dt`` s.

        tau : the stack's (nv,); rotor_thrusts : its rotor thrusts (n,) N; v : the
        plant's velocity (nv,), base twist in B.
        """
        if self._tau is None:
            self._tau = np.array(tau, dtype=float)
        out = self._tau
        out[:] = tau
        if self.motors:
            f_cmd = np.clip(np.asarray(rotor_thrusts, dtype=float), 0.0, None)
            w_cmd = np.minimum(np.sqrt(f_cmd / self.k_f), self.w_max)
            if self.w is None:
                self.w = w_cmd.copy()
            tau_i = np.where(w_cmd > self.w, self.time_up, self.time_down)
            self.w = w_cmd + (self.w - w_cmd) * np.exp(-dt / tau_i)
            out[:6] = self.wrench_matrix @ (self.k_f * self.w**2)
        if self.drag_B is not None:
            out[:3] -= self.drag_B * v[:3]
        return out


def _per_rotor(values, n: int, name: str, vehicle: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.size == 1:
        array = np.full(n, array[0])
    if array.size != n:
        raise ConfigError(f"plant.{name} has {array.size} entries, {vehicle} has {n} rotors")
    return array
