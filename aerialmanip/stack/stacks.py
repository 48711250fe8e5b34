"""Building control stacks: their configuration, actuators, and :func:`make_stack`.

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

from ..actuation import RotorAllocator, layout_x
from ..errors import ConfigError
from . import registry


@dataclass(frozen=True)
class StackConfig:
    """How to build a stack (the scenario's control fields).

    controller, compensation, gains: names from :mod:`.registry`.  control_dt: the
    control period, s.  actuator_limits: rotor thrusts in [0, f_max] and joint efforts
    clipped.  position_axes: the axes the thesis's thrust controller regulates.
    rotor_layout: a rotor table for robots whose URDF declares none (see
    :func:`rotors_from_layout`).  gain_overrides: ``{group: {field: value}}`` changes
    to the gain set (see :func:`.gains.with_overrides`).
    """

    controller: str = "thesis"
    compensation: str = "observer"
    gains: str = "default"
    control_dt: float = 1e-3
    actuator_limits: bool = True
    position_axes: tuple = (False, False, True)
    rotor_layout: dict | None = None
    gain_overrides: dict | None = None

    def __post_init__(self):
        registry.check("controller", registry.CONTROLLERS, self.controller)
        registry.check("compensation", registry.COMPENSATIONS, self.compensation)
        registry.check("gain set", registry.GAIN_SETS, self.gains)
        if not (isinstance(self.control_dt, (int, float)) and math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ConfigError(f"control_dt must be a positive number of seconds, got {self.control_dt!r}")


class IdealActuator:
    """For robots without declared rotors: the body wrench is applied as requested.

    Same interface as :class:`~aerialmanip.actuation.RotorAllocator`; no rotor thrusts.
    """

    n = 0

    def allocate(self, thrust, torque_B):
        return np.zeros(0), np.array((0.0, 0.0, float(thrust))), np.asarray(torque_B, dtype=float), False


def make_actuator(config: StackConfig, robot):
    """The rotor allocator of the robot (or of the config's rotor_layout), or an ideal actuator."""
    rotors = robot.rotors
    if not rotors and config.rotor_layout:
        rotors = rotors_from_layout(config.rotor_layout)
    if not rotors:
        return IdealActuator()
    return RotorAllocator(rotors, unlimited=not config.actuator_limits)


def rotors_from_layout(layout: dict):
    """Rotors from a scenario's ``rotor_layout`` table (``type = "x"`` and :func:`layout_x` arguments).

    ``max_thrust`` (N) may replace ``max_rotor_speed``.
    """
    options = dict(layout)
    kind = options.pop("type", "x")
    if kind != "x":
        raise ConfigError(f"rotor_layout type '{kind}' is not supported (only 'x')")
    if "max_thrust" in options:
        coefficient = float(options.get("thrust_coefficient", 2.0e-5))
        options["max_rotor_speed"] = math.sqrt(float(options.pop("max_thrust")) / coefficient)
    try:
        return layout_x(**options)
    except TypeError as error:
        raise ConfigError(f"rotor_layout: {error}") from None


def make_stack(config: StackConfig, robot, oracle=None):
    """The control stack a config asks for: the fused compiled stack (:mod:`.compiled`).

    ``oracle(q, v) -> (F_a_W, T_B)`` serves 'model' compensation.
    """
    from .compiled import CompiledStack

    return CompiledStack(config, robot, oracle)
