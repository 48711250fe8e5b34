"""Checks for parameters and gains: each failure is one line naming the owner, field and value.

The one home of "finite", "positive", "3-vector" and of the physical bounds: used by
the frozen parameter dataclasses (gains, sensing, scenarios, setpoints, world objects:
their ``__post_init__``), by the readers of scenario, plant and sweep tables and by
the observers' and controllers' constructors.  Every message reads ``owner.field must
be ..., got VALUE`` on one line.  Layer: next to ``errors``, below everything else.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import ConfigError

ZERO3 = (0.0, 0.0, 0.0)


def show(value) -> str:
    """A one-line repr for error messages (arrays print on several lines)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return " ".join(repr(value).split())


def floats3(value) -> tuple:
    """Three Python floats from a (3,) array or sequence (fast for ndarrays: the controllers' hot path)."""
    return value.tolist() if type(value) is np.ndarray else tuple(map(float, value))


def vector3(owner: str, name: str, value, positive: bool = True) -> tuple[float, float, float]:
    """A scalar (broadcast) or a 3-vector of finite floats, > 0 each unless ``positive`` is False."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a number or a 3-vector, got {show(value)}") from None
    if array.ndim == 0:
        array = np.full(3, float(array))
    if array.shape != (3,):
        raise ConfigError(f"{owner}.{name} must be a number or a 3-vector, got {show(value)}")
    if not np.all(np.isfinite(array)) or (positive and not np.all(array > 0.0)):
        kind = "positive and finite" if positive else "finite"
        raise ConfigError(f"{owner}.{name} must be {kind}, got {show(value)}")
    return tuple(float(x) for x in array)


def is_number(value) -> bool:
    """A real number: not a bool or a string (TOML's true and JSON's "1" are not numbers)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


_KINDS = {"": lambda x: True, "positive": lambda x: x > 0.0, "non-negative": lambda x: x >= 0.0}


def _number(owner: str, name: str, value, kind: str) -> float:
    """A finite float that ``kind`` ("", "positive" or "non-negative") accepts."""
    if not is_number(value):
        raise ConfigError(f"{owner}.{name} must be a {kind + ' ' if kind else ''}number, got {show(value)}")
    number = float(value)
    if not (math.isfinite(number) and _KINDS[kind](number)):
        raise ConfigError(f"{owner}.{name} must be {kind + ' and ' if kind else ''}finite, got {show(value)}")
    return number


def positive_number(owner: str, name: str, value) -> float:
    """A finite float > 0."""
    return _number(owner, name, value, "positive")


def non_negative_number(owner: str, name: str, value) -> float:
    """A finite float >= 0."""
    return _number(owner, name, value, "non-negative")


def finite_number(owner: str, name: str, value) -> float:
    """A finite float."""
    return _number(owner, name, value, "")


def finite_numbers(owner: str, name: str, value, length: int | None = None, scalar: bool = False,
                   kind: str = "") -> tuple[float, ...]:
    """A list of finite floats (``length`` of them when given) that ``kind`` ("",
    "positive" or "non-negative") accepts; with ``scalar`` a lone number is a list of one."""
    items = [value] if scalar and is_number(value) else value
    if isinstance(items, np.ndarray):
        items = items.tolist() if items.ndim == 1 else None
    if not isinstance(items, (list, tuple)) or not all(is_number(x) for x in items):
        what = f"{kind} numbers" if kind else "numbers"
        raise ConfigError(f"{owner}.{name} must be {'a number or ' if scalar else ''}a list of {what}, got {show(value)}")
    if length is not None and len(items) != length:
        raise ConfigError(f"{owner}.{name} must be {length} numbers, got {show(value)}")
    floats = tuple(float(x) for x in items)
    if not all(math.isfinite(x) and _KINDS[kind](x) for x in floats):
        raise ConfigError(f"{owner}.{name} must be {kind + ' and ' if kind else ''}finite, got {show(value)}")
    return floats


def state3(owner: str, name: str, value) -> np.ndarray:
    """A (3,) array of finite floats; None is zeros (an initial estimate not given)."""
    return np.zeros(3) if value is None else np.array(finite_numbers(owner, name, value, 3))


def inertia_matrix(owner: str, J_B) -> np.ndarray:
    """A finite, symmetric, positive-definite (3, 3) rotational inertia, kg m^2."""
    try:
        J = np.array(J_B, dtype=float)
    except (TypeError, ValueError):
        J = np.zeros(0)
    if J.shape != (3, 3) or not np.all(np.isfinite(J)) or not np.allclose(J, J.T, rtol=1e-9, atol=1e-12):
        raise ConfigError(f"{owner}: J_B must be a finite symmetric 3x3 inertia, kg m^2, got {show(J_B)}")
    if not np.all(np.linalg.eigvalsh(J) > 0.0):
        raise ConfigError(f"{owner}: J_B must be positive definite, got eigenvalues {show(np.linalg.eigvalsh(J))}")
    return J


# -- physical bounds, checked where a value is read (URDF, scenario tables, results) -------------
# A finite value can still be absurd: a body drag of 1e300 passes every "finite and
# positive" check and then diverges the first step.  Each bound sits orders of magnitude
# above any aerial robot, so that only typos and crafted files meet it.

MAX_MASS = 1e4
"""Heaviest link (or payload) accepted, kg: a finite 1e30 kg is a typo, not a vehicle."""
MAX_INERTIA = 1e5
"""Largest inertia entry accepted, kg m^2."""
MAX_BODY_DRAG = 1e3
"""Largest linear body drag, N s/m: at 1 m/s that is 1 kN, a hundred times a heavy multirotor's weight."""
MAX_TIME_CONSTANT = 10.0
"""Slowest motor lag, s (real motors: 10 to 100 ms)."""
MAX_ROTOR_THRUST = 1e5
"""Largest thrust of one rotor, N (motorConstant * maxRotVelocity^2): lifts :data:`MAX_MASS`."""
MAX_ROTOR_SPEED = 1e5
"""Fastest rotor, rad/s (about 1e6 rpm; real props: 1e3 rad/s)."""
MAX_MOMENT_COEFFICIENT = 1.0
"""Largest yaw moment per newton of thrust, m (real props: about 0.01 to 0.05 m)."""
MAX_LENGTH = 100.0
"""Longest rotor arm or payload radius, m (real ones: centimetres to a metre)."""
MAX_FORCE = 1e6
"""Largest external force (a gust's norm), N: ten times :data:`MAX_ROTOR_THRUST`."""
MAX_TORQUE = 1e6
"""Largest external torque (a gust's norm), N m."""


def at_most(what: str, value: float, limit: float, unit: str, error=ConfigError) -> float:
    """``value`` if it is at most ``limit``, else ``error`` (one line naming ``what``)."""
    if value > limit:
        raise error(f"{what} {value:g} {unit} is absurd for an aerial robot (the limit is {limit:g} {unit})")
    return value
