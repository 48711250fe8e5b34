"""Control stacks: observers + controllers + actuation behind :mod:`.contract`.

A stack's ``step(t, state, reference) -> StackOutput`` gives the generalized force
(nv,) the plant receives until the next tick: the ACHIEVED rotor wrench on the base
(after allocation and rotor limits) and the arm's joint torques (after effort
limits), with the estimates and flags the logger records.

The observers advance over the interval that just ended, with the measurement at its
end and the thrust and torque that were achieved during it, so that an estimate is
never fed with a command the plant did not receive.

Compensation of the arm's reaction (:data:`.registry.COMPENSATIONS`):

``observer``  the observers' F_hat and T_hat go to the controllers (the thesis);
``none``      zeros go to the controllers (the observers still run and are logged);
``model``     an ORACLE: the arm's true reaction, from ``pin.rnea`` on the plant
              (payload included) at the current state and the acceleration of the
              last physics step.  For comparison only: no real vehicle knows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..actuation import RotorAllocator, layout_hexarotor, layout_plus, layout_x
from ..errors import ConfigError
from . import registry
from .gains import check_gains


@dataclass(frozen=True)
class StackConfig:
    """How to build a stack (the scenario's control fields).

    controller, compensation, gains: names from :mod:`.registry` (gains may also be a
    table overriding a set, :func:`.gains.check_gains`).  control_dt: the
    control period, s.  actuator_limits: rotor thrusts in [0, f_max] and joint efforts
    clipped.  position_axes: the axes the thesis's thrust controller regulates.
    rotor_layout: a rotor table for robots whose URDF declares none, or replacing
    the URDF's with ``replace_urdf = true`` (see :func:`plant_rotors`).
    """

    controller: str = "thesis"
    compensation: str = "observer"
    gains: str | dict = "default"
    control_dt: float = 1e-3
    actuator_limits: bool = True
    position_axes: tuple = (False, False, True)
    rotor_layout: dict | None = None

    def __post_init__(self):
        registry.check("controller", registry.CONTROLLERS, self.controller)
        registry.check("compensation", registry.COMPENSATIONS, self.compensation)
        object.__setattr__(self, "gains", check_gains(self.gains))
        if not (isinstance(self.control_dt, (int, float)) and math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ConfigError(f"control_dt must be a positive number of seconds, got {self.control_dt!r}")


class IdealActuator:
    """For robots without declared rotors: the body wrench is applied as requested
    (the compiled tick does so when the allocation block is empty); no rotor thrusts."""

    n = 0

    def params(self) -> np.ndarray:
        """An empty allocation block (:func:`~aerialmanip.actuation.allocate_rotors` is not called)."""
        return np.zeros(0)


def make_actuator(config: StackConfig, robot):
    """The rotor allocator of the robot (or of the config's rotor_layout), or an ideal actuator."""
    return _actuator_for(plant_rotors(config.rotor_layout, robot), config.actuator_limits)


def _actuator_for(rotors, actuator_limits: bool):
    if not rotors:
        return IdealActuator()
    return RotorAllocator(rotors, unlimited=not actuator_limits)


def plant_rotors(layout: dict | None, robot) -> tuple:
    """The rotors a vehicle flies with: the URDF's rotor blocks, unless the URDF declares
    none or ``layout`` says ``replace_urdf = true``; then the layout's (() for none)."""
    rotors = tuple(robot.rotors)
    if not layout:
        return rotors
    if layout.get("type", "x") == "urdf":
        if not rotors:
            raise ConfigError(f"rotor_layout type 'urdf': robot '{robot.name}' declares no rotor blocks")
        return rotors
    if rotors and not layout.get("replace_urdf", False):
        return rotors
    return rotors_from_layout(layout)


LAYOUTS = {"x": layout_x, "+": layout_plus, "hexarotor": layout_hexarotor}
"""rotor_layout types besides 'urdf' (the URDF's own rotor blocks)."""


def rotors_from_layout(layout: dict):
    """Rotors from a scenario's ``rotor_layout`` table: ``type`` (x, +, hexarotor) and the
    :func:`~aerialmanip.actuation.layout_x` arguments; ``max_thrust`` (N) may replace
    ``max_rotor_speed``; ``replace_urdf`` is read by :func:`plant_rotors`."""
    if not isinstance(layout, dict):
        raise ConfigError(f"rotor_layout must be a table, got {layout!r}")
    options = {key: value for key, value in layout.items() if key != "replace_urdf"}
    kind = options.pop("type", "x")
    if not isinstance(kind, str) or kind not in LAYOUTS:
        raise ConfigError(f"rotor_layout type {kind!r} is not supported: choose one of {', '.join(LAYOUTS)}, urdf")
    if "max_thrust" in options:
        try:
            coefficient = float(options.get("thrust_coefficient", 2.0e-5))
            max_thrust = float(options.pop("max_thrust"))
        except (TypeError, ValueError):
            raise ConfigError("rotor_layout: max_thrust and thrust_coefficient must be numbers") from None
        if not (math.isfinite(max_thrust) and max_thrust > 0 and math.isfinite(coefficient) and coefficient > 0):
            raise ConfigError(f"rotor_layout: max_thrust must be positive and finite (N), got {max_thrust!r}")
        options["max_rotor_speed"] = math.sqrt(max_thrust / coefficient)
    try:
        return LAYOUTS[kind](**options)
    except (TypeError, ConfigError) as error:
        raise ConfigError(f"rotor_layout: {error}") from None
