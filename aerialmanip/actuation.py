"""Actuator models: rotor allocation with saturation, arm torque limits, rotor layouts.

:class:`RotorAllocator`
    Maps a requested (thrust along body z, body torque) to rotor thrusts through the
    pseudo-inverse of the rotors' 4xN allocation matrix, keeps them in ``[0, f_max]``
    and returns what the rotors then ACHIEVE: that wrench, not the request, is what
    the plant (and the observers) must receive.
:class:`ArmTorqueLimiter` / :func:`limit_arm_torque`
    Clip joint torques at the URDF's effort limits, with a saturation flag.
:func:`layout_x`, :func:`layout_plus`, :func:`layout_hexarotor`
    Quadrotor X and + (PX4 numbering) and hexarotor X rotor sets, for robots whose
    URDF declares no rotors (or to fly another layout).

Frames: body B (FLU), wrenches at the base origin, in B; thrust along each rotor's
``axis_B``; a ccw rotor (``spin = +1``) drags the body cw: reaction torque
``-spin * moment_coefficient * f * axis_B`` (see :class:`aerialmanip.model.Rotor`).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError
from .jit import kernel
from .model import Rotor
from .params import MAX_LENGTH, at_most

STRATEGIES = ("prioritized", "clip")
"""Saturation strategies of :class:`RotorAllocator`."""


def rotor_wrench_matrix(rotors) -> np.ndarray:
    """The 6xN matrix of body wrenches [force; torque] (at the base origin, B) per unit rotor thrust.

    Column i: ``[axis_i; p_i x axis_i - spin_i * moment_coefficient_i * axis_i]``.
    """
    columns = []
    for rotor in rotors:
        axis = np.asarray(rotor.axis_B, dtype=float)
        p = np.asarray(rotor.p_B, dtype=float)
        torque = np.cross(p, axis) - rotor.spin * rotor.moment_coefficient * axis
        columns.append(np.concatenate([axis, torque]))
    return np.array(columns, dtype=float).T.reshape(6, len(columns))


def allocation_param_size(n: int) -> int:
    """Length of the allocation parameter block for n rotors (:func:`allocate_rotors`)."""
    return 2 + 4 * n + 6 * n + 3 * n


@kernel
def allocate_rotors(p, po, n, thrust, tx, ty, tz, u, uo):
    """Rotor thrusts for a requested (thrust N, torque_B N m) and the wrench they achieve.

    p[po:]: the allocation block of :meth:`RotorAllocator.params`: unlimited (1/0),
    prioritize (1/0), P = pinv(A) (n x 4, row-major), W (6 x n, row-major), f_max (n) N,
    share P[:, 0] (n), h = f_max / share (n).  Writes the rotor thrusts to u[uo:uo+n]
    and returns ``(f_x, f_y, f_z, tau_x, tau_y, tau_z, saturated)`` of the bounded
    thrusts (the strategy is :class:`RotorAllocator`'s).
    """
    P = po + 2
    W = P + 4 * n
    F = W + 6 * n
    S = F + n
    H = S + n
    saturated = False
    for i in range(n):
        k = P + 4 * i
        u[uo + i] = p[k] * thrust + p[k + 1] * tx + p[k + 2] * ty + p[k + 3] * tz
        if p[po] == 0.0 and (u[uo + i] < 0.0 or u[uo + i] > p[F + i]):
            saturated = True
    if saturated:
        if p[po + 1] != 0.0:
            _prioritize(p, P, F, S, H, n, thrust, tx, ty, tz, u, uo)
        for i in range(n):
            x, m = u[uo + i], p[F + i]
            u[uo + i] = 0.0 if x < 0.0 else (m if x > m else x)
    return (_achieved(p, W, n, u, uo, 0), _achieved(p, W, n, u, uo, 1), _achieved(p, W, n, u, uo, 2),
            _achieved(p, W, n, u, uo, 3), _achieved(p, W, n, u, uo, 4), _achieved(p, W, n, u, uo, 5), saturated)


@kernel
def _achieved(p, W, n, u, uo, r):
    """Row r of the achieved wrench: the allocation's wrench matrix (row-major at p[W:]) times u."""
    total = 0.0
    for i in range(n):
        total += p[W + r * n + i] * u[uo + i]
    return total


@kernel
def _prioritize(p, P, F, S, H, n, thrust, tx, ty, tz, u, uo):
    """Roll/pitch first, then the thrust, then as much yaw as fits (RotorAllocator's doc)."""
    # (1) roll/pitch, in units of collective thrust: y_i = u_rp_i / P_i0.  A thrust T
    # fits iff max(-y) <= T <= min(h - y); scale y down if that interval is empty.
    y_min = math.inf
    for i in range(n):
        y = (p[P + 4 * i + 1] * tx + p[P + 4 * i + 2] * ty) / p[S + i]
        y_min = min(y_min, y)
    scale = 1.0
    for i in range(n):
        spread = (p[P + 4 * i + 1] * tx + p[P + 4 * i + 2] * ty) / p[S + i] - y_min
        if spread * scale > p[H + i]:
            scale = p[H + i] / spread
    # (2) the thrust closest to the request that keeps roll/pitch feasible
    low, high = -math.inf, math.inf
    for i in range(n):
        y = (p[P + 4 * i + 1] * tx + p[P + 4 * i + 2] * ty) / p[S + i]
        low = max(low, -scale * y)
        high = min(high, p[H + i] - scale * y)
    T = min(max(thrust, low), high)
    # (3) the largest fraction of the yaw torque that still fits
    fraction = 1.0
    for i in range(n):
        base = p[S + i] * T + scale * (p[P + 4 * i + 1] * tx + p[P + 4 * i + 2] * ty)
        step = p[P + 4 * i + 3] * tz
        if step > 0.0 and base + fraction * step > p[F + i]:
            fraction = max(0.0, (p[F + i] - base) / step)
        elif step < 0.0 and base + fraction * step < 0.0:
            fraction = max(0.0, -base / step)
    for i in range(n):
        base = p[S + i] * T + scale * (p[P + 4 * i + 1] * tx + p[P + 4 * i + 2] * ty)
        u[uo + i] = base + fraction * p[P + 4 * i + 3] * tz


@kernel
def clip_joint_torques(u, uo, limit, lo, n):
    """Clip u[uo:uo+n] (N m) to [-limit, limit] (limit[lo:lo+n]) in place; True if any was beyond."""
    saturated = False
    for i in range(n):
        x, m = u[uo + i], limit[lo + i]
        if (x if x >= 0.0 else -x) > m:
            saturated = True
    if saturated:
        for i in range(n):
            x, m = u[uo + i], limit[lo + i]
            u[uo + i] = -m if x < -m else (m if x > m else x)
    return saturated


class RotorAllocator:
    """Rotor thrusts for a requested (thrust along body z, body torque), with saturation.

    Construction precomputes the 6xN wrench matrix ``W`` (:func:`rotor_wrench_matrix`),
    its 4xN part ``A`` (rows: body-z force, torque x, y, z) and ``P = pinv(A)``.
    :meth:`allocate` then costs a few microseconds.

    rotors : sequence of :class:`~aerialmanip.model.Rotor` (e.g. ``robot.rotors`` or
        :func:`layout_x`); at least 4, with A of rank 4.
    unlimited : no bounds at all (an ideal actuator; rotor thrusts may be negative).
    strategy : what to give up when ``P [f, tau]`` leaves ``[0, f_max]``:

        ``"prioritized"`` (default): keep roll/pitch torque first, then the thrust,
        and give up yaw torque first.  (1) roll/pitch alone, scaled down only if even
        they do not fit within the rotors' range; (2) the thrust closest to the request
        that keeps (1) feasible; (3) the largest fraction of the yaw torque that still
        fits.  Needs every rotor to share the collective thrust (``P[:, 0] > 0``, true
        of ordinary multirotors); otherwise falls back to ``"clip"``.
        ``"clip"``: clip each rotor thrust to ``[0, f_max]`` (the simplest choice; it
        distorts all four components at once, often with a large roll/pitch error).

        Both end with a clip, so thrusts are always within ``[0, f_max]``.
    """

    def __init__(self, rotors, unlimited: bool = False, strategy: str = "prioritized"):
        rotors = tuple(rotors)
        if len(rotors) < 4 or not all(isinstance(r, Rotor) for r in rotors):
            raise ConfigError(f"RotorAllocator: needs at least 4 Rotor objects, got {len(rotors)}")
        if strategy not in STRATEGIES:
            raise ConfigError(f"RotorAllocator: strategy must be one of {STRATEGIES}, got {strategy!r}")
        self.rotors = rotors
        self.unlimited = bool(unlimited)
        self.strategy = strategy
        self.wrench_matrix = rotor_wrench_matrix(rotors)
        self.allocation_matrix = self.wrench_matrix[2:, :].copy()
        if np.linalg.matrix_rank(self.allocation_matrix) < 4:
            names = ", ".join(r.name for r in rotors)
            raise ConfigError(f"RotorAllocator: rotors ({names}) cannot produce independent thrust and 3 torques")
        self.pinv = np.linalg.pinv(self.allocation_matrix)
        self.max_thrust = np.array([r.max_thrust for r in rotors], dtype=float)
        if not np.all(self.max_thrust > 0.0) or np.any(np.isnan(self.max_thrust)):
            got = self.max_thrust.tolist()
            raise ConfigError(f"RotorAllocator: every rotor needs a positive max_thrust, got {got}")
        share = self.pinv[:, 0]
        self._prioritize = strategy == "prioritized" and bool(np.all(share > 0.0))
        # h_i = f_max_i / P_i0: the collective thrust that fills rotor i alone
        h = self.max_thrust / share if self._prioritize else np.zeros(self.n)
        self._params = np.concatenate([
            [1.0 if self.unlimited else 0.0, 1.0 if self._prioritize else 0.0],
            self.pinv.ravel(), self.wrench_matrix.ravel(), self.max_thrust, share, h,
        ])

    @property
    def n(self) -> int:
        """Number of rotors."""
        return len(self.rotors)

    @property
    def max_total_thrust(self) -> float:
        """Largest thrust along body z with zero torque, N."""
        if self._prioritize:
            return float(np.min(self.max_thrust / self.pinv[:, 0]))
        return float(self.allocation_matrix[0] @ self.max_thrust)

    def wrench(self, rotor_thrusts) -> tuple[np.ndarray, np.ndarray]:
        """``(f_B, tau_B)``, (3,) N and (3,) N m at the base origin in B, of given rotor thrusts (N,) N."""
        w = self.wrench_matrix @ np.asarray(rotor_thrusts, dtype=float)
        return w[:3], w[3:]

    def allocate(self, thrust, torque_B):
        """Rotor thrusts for the request, and what they achieve.

        thrust : float, N, along body z.  torque_B : (3,) N m, about the base origin, B.
        Returns ``(rotor_thrusts (N,) N, f_B (3,) N, tau_B (3,) N m, saturated: bool)``;
        ``f_B, tau_B`` is the wrench of the returned (bounded) rotor thrusts.
        """
        tx, ty, tz = torque_B.tolist() if type(torque_B) is np.ndarray else map(float, torque_B)
        u = np.empty(self.n)
        fx, fy, fz, mx, my, mz, saturated = allocate_rotors(self._params, 0, self.n, float(thrust), tx, ty, tz, u, 0)
        return u, np.array((fx, fy, fz)), np.array((mx, my, mz)), saturated

    def params(self) -> np.ndarray:
        """The allocation parameter block of :func:`allocate_rotors`."""
        return self._params


def limit_arm_torque(u, limit) -> tuple[np.ndarray, bool]:
    """Clip joint torques u (n,) at ``[-limit, limit]`` (n,) N m; return ``(u_limited, saturated)``.

    Non-finite limits mean unlimited.  u is returned unchanged (same object) when
    within its limits.
    """
    u = np.asarray(u, dtype=float)
    limit = np.asarray(limit, dtype=float)
    if np.all(np.abs(u) <= limit):
        return u, False
    return np.minimum(np.maximum(u, -limit), limit), True


class ArmTorqueLimiter:
    """Joint torque limits of a robot's arm (``robot.arm_effort_limit``, N m), with a saturation log.

    ``apply(u)`` returns ``(u_limited, saturated)``; ``saturated_steps`` counts the
    calls that clipped, ``steps`` all calls, ``peak_request`` holds the largest |u_i|
    requested per joint (N m).
    """

    def __init__(self, robot=None, limit=None):
        if (robot is None) == (limit is None):
            raise ConfigError("ArmTorqueLimiter: give a robot or a limit (N m per joint), not both")
        limit = robot.arm_effort_limit if limit is None else limit
        limit = np.array(limit, dtype=float).reshape(-1)
        if limit.size == 0 or np.any(np.isnan(limit)) or np.any(limit <= 0.0):
            raise ConfigError(f"ArmTorqueLimiter: effort limits must be positive N m (or inf), got {limit.tolist()}")
        self.limit = limit
        self._limit = limit.tolist()
        self.reset()

    def reset(self) -> None:
        """Clear the saturation log."""
        self.steps = 0
        self.saturated_steps = 0
        self.peak_request = np.zeros(self.limit.size)

    def apply(self, u):
        """``(u_limited (n,) N m, saturated: bool)`` for requested joint torques u (n,) N m."""
        values = u.tolist() if type(u) is np.ndarray else [float(x) for x in u]
        if len(values) != len(self._limit):
            n = len(self._limit)
            raise ConfigError(f"ArmTorqueLimiter: got {len(values)} joint torques, the arm has {n} joints")
        self.steps += 1
        saturated = False
        for i, (x, m) in enumerate(zip(values, self._limit)):
            magnitude = x if x >= 0.0 else -x
            if magnitude > self.peak_request[i]:
                self.peak_request[i] = magnitude
            if magnitude > m:
                saturated = True
        if not saturated:
            return (u if type(u) is np.ndarray else np.array(values)), False
        self.saturated_steps += 1
        clipped = np.array(values)
        clip_joint_torques(clipped, 0, self.limit, 0, clipped.size)
        return clipped, True


def layout_x(
    arm_length: float,
    height: float = 0.0,
    thrust_coefficient: float = 2.0e-5,
    moment_coefficient: float = 0.016,
    max_rotor_speed: float = 822.0,
    prefix: str = "rotor_",
) -> tuple[Rotor, ...]:
    """Four rotors in a quadrotor X, PX4 numbering, thrust along body +z.

    arm_length : centre-to-rotor distance, m (rotors at ``(+-L, +-L, height) / sqrt 2``
    in x, y).  height : rotor plane above the base origin, m.  thrust_coefficient
    N/(rad/s)^2, moment_coefficient m, max_rotor_speed rad/s: as in
    :class:`~aerialmanip.model.Rotor` (defaults: the shipped vehicle's).
    Order: 0 front-right ccw, 1 back-left ccw, 2 front-left cw, 3 back-right cw
    (x forward, y left).  ``frame_id`` is -1: the rotors are not URDF frames.
    """
    _check_layout("layout_x", arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed)
    d = arm_length / math.sqrt(2.0)
    placements = (((d, -d), 1), ((-d, d), 1), ((d, d), -1), ((-d, -d), -1))
    return _layout("layout_x", placements, arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed, prefix)


def layout_plus(arm_length: float, height: float = 0.0, thrust_coefficient: float = 2.0e-5, moment_coefficient: float = 0.016,
                max_rotor_speed: float = 822.0, prefix: str = "rotor_") -> tuple[Rotor, ...]:
    """Four rotors in a quadrotor +, PX4 numbering (arguments as :func:`layout_x`).

    Order: 0 right ccw, 1 left ccw, 2 front cw, 3 back cw (x forward, y left).
    """
    _check_layout("layout_plus", arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed)
    L = arm_length
    placements = (((0.0, -L), 1), ((0.0, L), 1), ((L, 0.0), -1), ((-L, 0.0), -1))
    return _layout("layout_plus", placements, arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed, prefix)


def layout_hexarotor(arm_length: float, height: float = 0.0, thrust_coefficient: float = 2.0e-5, moment_coefficient: float = 0.016,
                     max_rotor_speed: float = 822.0, prefix: str = "rotor_") -> tuple[Rotor, ...]:
    """Six rotors in a hexarotor X (arms at 30 deg + k 60 deg from forward; arguments as :func:`layout_x`).

    Order: counter-clockwise seen from above starting at the front-right arm
    (azimuth -30 deg), spins alternating ccw, cw, ... (not PX4's motor numbering).
    """
    _check_layout("layout_hexarotor", arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed)
    placements = tuple(
        ((arm_length * math.cos(math.radians(-30.0 + 60.0 * k)), arm_length * math.sin(math.radians(-30.0 + 60.0 * k))),
         1 if k % 2 == 0 else -1)
        for k in range(6)
    )
    return _layout("layout_hexarotor", placements, arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed, prefix)


def _check_layout(owner, arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed) -> None:
    for name, value in (
        ("arm_length", arm_length),
        ("thrust_coefficient", thrust_coefficient),
        ("moment_coefficient", moment_coefficient),
        ("max_rotor_speed", max_rotor_speed),
    ):
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{owner}: {name} must be positive and finite, got {value!r}")
    at_most(f"{owner}: arm_length", arm_length, MAX_LENGTH, "m")
    if not (isinstance(height, (int, float)) and not isinstance(height, bool) and math.isfinite(height)):
        raise ConfigError(f"{owner}: height must be finite (m), got {height!r}")


def _layout(owner, placements, arm_length, height, thrust_coefficient, moment_coefficient, max_rotor_speed, prefix):
    """Rotors at ``placements`` ((x, y), spin) in the plane ``height`` above the base, thrust along +z."""
    rotors = []
    for index, ((x, y), spin) in enumerate(placements):
        p_B = np.array([x, y, float(height)])
        axis_B = np.array([0.0, 0.0, 1.0])
        p_B.flags.writeable = False
        axis_B.flags.writeable = False
        rotors.append(
            Rotor(
                name=f"{prefix}{index}",
                frame_id=-1,
                p_B=p_B,
                axis_B=axis_B,
                spin=spin,
                thrust_coefficient=float(thrust_coefficient),
                moment_coefficient=float(moment_coefficient),
                max_rotor_speed=float(max_rotor_speed),
            )
        )
    return tuple(rotors)
