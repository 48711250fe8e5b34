"""Where the disturbance observers start: the rule of docs/observers.md.

A scenario's ``observer_initial`` is

``"auto"`` (default)
    the arm's static reaction at the initial state, ``robot.disturbance_terms(q0, 0, 0)``,
    when the run STARTS IN HOVER; zeros otherwise, and always zeros for the thesis's
    literal form (which starts its observers at zero, as the thesis does).
``"hover"``
    the arm's static reaction, whether or not the run starts in hover.
``"zero"``
    zeros.
a table ``{F_hat_W = [3 m/s^2], T_hat_B = [3 rad/s^2]}``
    those values (a missing one is zero).

A run starts in hover when, at t = 0, the base's linear and angular velocities are
exactly zero (the scenario's ``initial.v_W`` and ``initial.w_B``; the joints always
start at rest) and the position reference is within :data:`HOVER_POSITION_TOLERANCE`
of the initial position.  Then the arm's static reaction is the disturbance the
vehicle feels at t = 0 (its weight and moment at rest), and an observer started
there does not have to learn it while the vehicle sags.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError

HOVER_POSITION_TOLERANCE = 1e-3
"""m: the position reference at t = 0 counts as 'at the initial position' within this."""

MODES = ("auto", "hover", "zero")


def check_observer_initial(value):
    """The scenario field ``observer_initial``, checked: a mode name or a table of two 3-vectors."""
    if isinstance(value, str):
        if value not in MODES:
            raise ConfigError(f"observer_initial '{value}': choose one of {', '.join(MODES)}, or a table with F_hat_W and T_hat_B")
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"observer_initial must be {', '.join(MODES)} or a table with F_hat_W and T_hat_B, got {value!r}")
    unknown = sorted(set(value) - {"F_hat_W", "T_hat_B"})
    if unknown:
        raise ConfigError(f"observer_initial.{unknown[0]}: unknown field; expected F_hat_W (m/s^2) and T_hat_B (rad/s^2)")
    checked = {}
    for name in ("F_hat_W", "T_hat_B"):
        entry = value.get(name, (0.0, 0.0, 0.0))
        try:
            numbers = tuple(float(x) for x in entry)
        except (TypeError, ValueError):
            raise ConfigError(f"observer_initial.{name} must be 3 numbers, got {entry!r}") from None
        if len(numbers) != 3 or not all(math.isfinite(x) for x in numbers):
            raise ConfigError(f"observer_initial.{name} must be 3 finite numbers, got {entry!r}")
        checked[name] = numbers
    return checked


def starts_in_hover(q: np.ndarray, v: np.ndarray, p_ref_W_0: np.ndarray) -> bool:
    """The rule of the module doc: v (nv,) all zero and |p_ref_W(0) - p_WB(0)| <= tolerance."""
    return not np.any(v) and float(np.linalg.norm(np.asarray(p_ref_W_0) - q[:3])) <= HOVER_POSITION_TOLERANCE


def initial_estimates(scenario, robot, q: np.ndarray, v: np.ndarray, references) -> tuple[np.ndarray, np.ndarray]:
    """``(F_hat_W (3,) m/s^2, T_hat_B (3,) rad/s^2)`` the observers start at (module doc)."""
    mode = getattr(scenario, "observer_initial", "auto")
    if isinstance(mode, dict):
        return np.array(mode["F_hat_W"]), np.array(mode["T_hat_B"])
    static = mode == "hover" or (
        mode == "auto" and not scenario.literal and starts_in_hover(q, v, references.sample(0.0).p_W[0])
    )
    if not static:
        return np.zeros(3), np.zeros(3)
    zeros = np.zeros(robot.nv)
    F_a_W, T_B = robot.disturbance_terms(q, zeros, zeros)
    return np.asarray(F_a_W, dtype=float), np.asarray(T_B, dtype=float)
