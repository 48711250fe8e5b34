"""Named gain sets: every controller's and observer's gains under one name.

``default``
    aerialmanip's gains (docs/observers.md gives each reason).
``table-4.1``
    the thesis's Table 4.1 throughout, observers integrated explicitly as the thesis
    did (forward Euler).  The thesis has no SE(3) controller: its gains stay ours.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..control import AngularVelocityGains, JointPDGains, PositionGains, SE3Gains
from ..observers import ForceObserverGains, TorqueObserverGains
from . import registry

GAIN_SETS = registry.names(registry.GAIN_SETS)


@dataclass(frozen=True)
class GainSet:
    """The gains of one control stack (each a frozen dataclass with units)."""

    name: str
    position: PositionGains
    angular_velocity: AngularVelocityGains
    joint: JointPDGains
    force_observer: ForceObserverGains
    torque_observer: TorqueObserverGains
    se3: SE3Gains
    observer_integrator: str = "implicit"

    def to_dict(self) -> dict:
        def plain(value):
            return {key: list(v) if isinstance(v, tuple) else v for key, v in dataclasses.asdict(value).items()}

        return {
            "name": self.name,
            "position": plain(self.position),
            "angular_velocity": plain(self.angular_velocity),
            "joint": plain(self.joint),
            "force_observer": plain(self.force_observer),
            "torque_observer": plain(self.torque_observer),
            "se3": plain(self.se3),
            "observer_integrator": self.observer_integrator,
        }


def gain_set(name: str, robot) -> GainSet:
    """The gain set called ``name`` for ``robot`` (arm gains depend on its inertia)."""
    if name == "default":
        return GainSet(
            name=name,
            position=PositionGains.default(),
            angular_velocity=AngularVelocityGains.default(),
            joint=JointPDGains.for_payload(robot) if robot.n_arm else JointPDGains.default(),
            force_observer=ForceObserverGains.default(),
            torque_observer=TorqueObserverGains.default(),
            se3=SE3Gains.for_robot(robot),
        )
    if name == "table-4.1":
        return GainSet(
            name=name,
            position=PositionGains.table_4_1(),
            angular_velocity=AngularVelocityGains.table_4_1(),
            joint=JointPDGains.table_4_1(),
            force_observer=ForceObserverGains.table_4_1(),
            torque_observer=TorqueObserverGains.table_4_1(),
            se3=SE3Gains.for_robot(robot),  # the thesis has no SE(3) controller: ours
            observer_integrator="explicit",
        )
    registry.check("gain set", registry.GAIN_SETS, name)
    raise AssertionError(f"gain set {name!r} is registered but not built here")


GAIN_GROUPS = ("position", "angular_velocity", "joint", "force_observer", "torque_observer", "se3")


def with_overrides(gains: GainSet, overrides: dict | None) -> GainSet:
    """``gains`` with some fields changed: ``{"se3": {"k_x": [30, 30, 22.5]}, ...}``.

    Each changed group is rebuilt by its dataclass, so its checks apply; an unknown
    group or field is one ConfigError naming it.
    """
    if not overrides:
        return gains
    from ..errors import ConfigError

    changes = {}
    for group, fields in overrides.items():
        if group not in GAIN_GROUPS or not isinstance(fields, dict):
            raise ConfigError(f"gain_overrides: unknown gain group '{group}': choose one of {', '.join(GAIN_GROUPS)}")
        current = getattr(gains, group)
        known = {f.name for f in dataclasses.fields(current)}
        for name in fields:
            if name not in known:
                raise ConfigError(f"gain_overrides.{group}: unknown gain '{name}': choose one of {', '.join(sorted(known))}")
        values = {name: tuple(value) if isinstance(value, list) else value for name, value in fields.items()}
        changes[group] = dataclasses.replace(current, **values)
    return dataclasses.replace(gains, **changes)
