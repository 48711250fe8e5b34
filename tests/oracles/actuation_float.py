"""Actuator models: rotor allocation with saturation, arm torque limits, rotor layouts.

:class:`RotorAllocator`
    Maps a requested (thrust along body z, body torque) to rotor thrusts through the
    pseudo-inverse of the rotors' 4xN allocation matrix, keeps them in ``[0, f_max]``
    and returns what the rotors then ACHIEVE: that wrench, not the request, is what
    the plant (and the observers) must receive.
:class:`ArmTorqueLimiter` / :func:`limit_arm_torque`
    Clip joint torques at the URDF's effort limits, with a saturation flag.
:func:`layout_x`
    A quadrotor-X rotor set (PX4 numbering) for robots whose URDF declares no rotors.

Frames: body B (FLU), wrenches at the base origin, in B; thrust along each rotor's
``axis_B``; a ccw rotor (``spin = +1``) drags the body cw: reaction torque
``-spin * moment_coefficient * f * axis_B`` (see :class:`aerialmanip.model.Rotor`).
"""

from __future__ import annotations


import numpy as np

from aerialmanip.errors import ConfigError
from aerialmanip.model import Rotor
from aerialmanip.actuation import STRATEGIES, rotor_wrench_matrix  # the parameters and helpers are the package's; only the laws are kept here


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
        self._f_max = self.max_thrust.tolist()
        self._f_max_uniform = self._f_max[0] if all(f == self._f_max[0] for f in self._f_max) else None
        share = self.pinv[:, 0]
        self._prioritize = strategy == "prioritized" and bool(np.all(share > 0.0))
        if self._prioritize:  # (P_i0, f_max_i / P_i0 (the thrust that fills rotor i), P_i1, P_i2, P_i3)
            h = self.max_thrust / share
            self._columns = (share.tolist(), h.tolist(), *(self.pinv[:, j].tolist() for j in (1, 2, 3)))

    @property
    def n(self) -> int:
        """Number of rotors."""
        return len(self.rotors)

    @property
    def max_total_thrust(self) -> float:
        """Largest thrust along body z with zero torque, N."""
        if self._prioritize:
            return float(min(self._columns[1]))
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
        thrust = float(thrust)
        u = self.pinv @ np.array((thrust, tx, ty, tz))
        saturated = False
        if not self.unlimited:
            values = u.tolist()
            f_max = self._f_max_uniform
            if f_max is not None:
                saturated = min(values) < 0.0 or max(values) > f_max
            else:
                saturated = min(values) < 0.0 or any(x > m for x, m in zip(values, self._f_max))
            if saturated:
                u = self._saturate(u, thrust, tx, ty, tz)
        w = self.wrench_matrix @ u
        return u, w[:3], w[3:], saturated

    def _saturate(self, u, thrust, tx, ty, tz) -> np.ndarray:
        # Python floats: N is small, and numpy's per-call overhead dominates here.
        f_max = self._f_max
        if self._prioritize:
            share, h, c1, c2, c3 = self._columns
            u_rp = [a * tx + b * ty for a, b in zip(c1, c2)]
            # (1) roll/pitch, in units of collective thrust: y_i = u_rp_i / P_i0.  A thrust T
            # fits iff max(-y) <= T <= min(h - y); scale y down if that interval is empty.
            y = [x / s for x, s in zip(u_rp, share)]
            y_min = min(y)
            scale = 1.0
            for y_i, h_i in zip(y, h):
                spread = y_i - y_min
                if spread * scale > h_i:
                    scale = h_i / spread
            # (2) the thrust closest to the request that keeps roll/pitch feasible
            low = max(-scale * y_i for y_i in y)
            high = min(h_i - scale * y_i for y_i, h_i in zip(y, h))
            T = min(max(thrust, low), high)
            base = [s * T + scale * x for s, x in zip(share, u_rp)]
            # (3) the largest fraction of the yaw torque that still fits
            fraction = 1.0
            for b, c, m in zip(base, c3, f_max):
                step = c * tz
                if step > 0.0 and b + fraction * step > m:
                    fraction = max(0.0, (m - b) / step)
                elif step < 0.0 and b + fraction * step < 0.0:
                    fraction = max(0.0, -b / step)
            values = [b + fraction * c * tz for b, c in zip(base, c3)]
        else:
            values = u.tolist()
        return np.array([0.0 if x < 0.0 else (m if x > m else x) for x, m in zip(values, f_max)])


