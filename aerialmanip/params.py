"""Checks for parameters and gains: each failure is one line naming the owner, field and value.

Used by the frozen gain dataclasses of the observers and controllers (their
``__post_init__``) and by their constructors.  Layer: next to ``errors``, below
``observers`` and ``control``.
"""

from __future__ import annotations

import math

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


def _number(owner: str, name: str, value, kind: str, accept) -> float:
    """A finite float that ``accept`` takes; ``kind`` ("positive", ...) words the error."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name} must be a {kind + ' ' if kind else ''}number, got {show(value)}") from None
    if not (math.isfinite(number) and accept(number)):
        raise ConfigError(f"{owner}.{name} must be {kind + ' and ' if kind else ''}finite, got {show(value)}")
    return number


def positive_number(owner: str, name: str, value) -> float:
    """A finite float > 0."""
    return _number(owner, name, value, "positive", lambda x: x > 0.0)


def non_negative_number(owner: str, name: str, value) -> float:
    """A finite float >= 0."""
    return _number(owner, name, value, "non-negative", lambda x: x >= 0.0)


def finite_number(owner: str, name: str, value) -> float:
    """A finite float."""
    return _number(owner, name, value, "", lambda x: True)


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


def at_most(what: str, value: float, limit: float, unit: str, error=ConfigError) -> float:
    """``value`` if it is at most ``limit``, else ``error`` (one line naming ``what``)."""
    if value > limit:
        raise error(f"{what} {value:g} {unit} is absurd for an aerial robot (the limit is {limit:g} {unit})")
    return value
