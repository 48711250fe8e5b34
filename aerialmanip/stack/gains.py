"""Named gain sets: every controller's and observer's gains under one name.

``default``
    aerialmanip's gains (docs/observers.md gives each reason).
``table-4.1``
    the thesis's Table 4.1 throughout, observers integrated explicitly as the thesis
    did (forward Euler).  The thesis has no SE(3) controller: its gains stay ours.

A scenario's ``gains`` is a set's name, or a table naming a set and overriding some
of its gains (:func:`check_gains`)::

    [gains]
    set = "default"                 # optional, default "default"
    observer_integrator = "implicit"  # optional: implicit | explicit
    [gains.position]                # sections: the fields of GainSet
    Kv = [20.0, 20.0, 25.0]
    [gains.force_observer]
    K_F = 16.0
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..control import AngularVelocityGains, JointPDGains, PositionGains, SE3Gains
from ..errors import AerialManipError, ConfigError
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


SECTIONS = {
    "position": PositionGains,
    "angular_velocity": AngularVelocityGains,
    "joint": JointPDGains,
    "force_observer": ForceObserverGains,
    "torque_observer": TorqueObserverGains,
    "se3": SE3Gains,
}
"""The gain tables a scenario may override, and the frozen dataclass each one fills."""

OBSERVER_INTEGRATORS = ("implicit", "explicit")


def check_gains(value):
    """A scenario's ``gains``, checked: a registered set's name, or a table (module doc)
    returned as a JSON-plain dict with ``set`` filled in.  Every overridden value is
    checked by its gain dataclass; the error names ``gains.<section>.<field>``."""
    if isinstance(value, str):
        return registry.check("gain set", registry.GAIN_SETS, value)
    if not isinstance(value, dict):
        raise ConfigError(f"gains must be a gain-set name or a table, got {value!r}")
    allowed = {"set", "observer_integrator", *SECTIONS}
    unknown = sorted(set(map(str, value)) - allowed)
    if unknown:
        raise ConfigError(f"gains.{unknown[0]}: unknown field; expected one of {', '.join(sorted(allowed))}")
    table = {"set": value.get("set", "default")}
    if not isinstance(table["set"], str):
        raise ConfigError(f"gains.set must be a gain-set name, got {table['set']!r}")
    registry.check("gain set", registry.GAIN_SETS, table["set"])
    if "observer_integrator" in value:
        integrator = value["observer_integrator"]
        if not isinstance(integrator, str) or integrator not in OBSERVER_INTEGRATORS:
            raise ConfigError(f"gains.observer_integrator: {integrator!r} is not one of {', '.join(OBSERVER_INTEGRATORS)}")
        table["observer_integrator"] = integrator
    for section, cls in SECTIONS.items():
        if section in value:
            table[section] = _checked_section(section, cls, value[section])
    return table


def _checked_section(section: str, cls, overrides) -> dict:
    if not isinstance(overrides, dict):
        raise ConfigError(f"gains.{section} must be a table of {cls.__name__} fields, got {overrides!r}")
    names = [f.name for f in dataclasses.fields(cls)]
    checked = {}
    for key, raw in overrides.items():
        if key not in names:
            raise ConfigError(f"gains.{section}.{key}: unknown gain; expected one of {', '.join(names)}")
        if isinstance(raw, bool) or isinstance(raw, str):
            raise ConfigError(f"gains.{section}.{key} must be a number or a list of numbers, got {raw!r}")
        try:
            value = getattr(cls(**{key: raw}), key)  # the dataclass checks (positive, finite, shape)
        except (AerialManipError, TypeError, ValueError) as error:
            raise ConfigError(f"gains.{section}.{key}: {error}") from None
        checked[key] = list(value) if isinstance(value, tuple) else value
    return checked


def gain_set(name, robot) -> GainSet:
    """The gain set called ``name`` for ``robot`` (arm gains depend on its inertia), or,
    for a table from :func:`check_gains`, its set with the table's overrides."""
    if isinstance(name, dict):
        return _with_overrides(check_gains(name), robot)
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


def _with_overrides(table: dict, robot) -> GainSet:
    base = gain_set(table["set"], robot)
    changes = {}
    for section in SECTIONS:
        if section in table:
            try:
                changes[section] = dataclasses.replace(getattr(base, section), **table[section])
            except (AerialManipError, TypeError, ValueError) as error:
                raise ConfigError(f"gains.{section}: {error}") from None
    if "observer_integrator" in table:
        changes["observer_integrator"] = table["observer_integrator"]
    for key in table.get("joint", {}):
        count = len(getattr(changes["joint"], key))
        if count not in (1, robot.n_arm):
            raise ConfigError(f"gains.joint.{key} has {count} entries, {robot.label} has {robot.n_arm} arm joints")
    label = table["set"] + ("+overrides" if len(table) > 1 else "")
    return dataclasses.replace(base, name=label, **changes)
