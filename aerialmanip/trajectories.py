"""Reference profiles: time functions with analytic derivatives up to snap.

Every profile has ``dim`` components and ``derivatives(t) -> ndarray (5, dim)``: the
value and its first four time derivatives at time t (s).  The SE(3) controller needs
the reference's jerk and snap to form the desired angular velocity and acceleration;
taking them analytically avoids differentiating noisy signals.

Profiles are immutable and cheap to evaluate: they are sampled at every control tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError

ORDERS = 5  # value, velocity, acceleration, jerk, snap


class Profile:
    """Base class: a vector-valued function of time with derivatives up to snap."""

    dim: int

    def derivatives(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def value(self, t: float) -> np.ndarray:
        return self.derivatives(t)[0]

    def derivatives_many(self, times: np.ndarray) -> np.ndarray:
        """``derivatives`` at each time: (len(times), 5, dim).  Profiles override this with
        a vectorised form that computes the same numbers."""
        return np.array([self.derivatives(float(t)) for t in times]).reshape(len(times), ORDERS, self.dim)

    def to_dict(self) -> dict:
        raise NotImplementedError


def _held(value: np.ndarray) -> np.ndarray:
    """Derivatives (5, dim) of a constant value, read-only (it is shared between calls)."""
    out = np.zeros((ORDERS, value.size))
    out[0] = value
    out.flags.writeable = False
    return out


def _septic_blend(tau: float) -> tuple[float, float, float, float, float]:
    """s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 and its derivatives in tau.

    s rises from 0 to 1 on [0, 1] with zero velocity, acceleration and jerk at both
    ends: the smoothest polynomial step whose snap stays finite.
    """
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    s = t4 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3)
    ds = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3)
    dds = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3)
    ddds = tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3)
    dddds = 840.0 - 10080.0 * tau + 25200.0 * t2 - 16800.0 * t3
    return s, ds, dds, ddds, dddds


def _cosine_blend(tau: float) -> tuple[float, float, float, float, float]:
    """s(tau) = (1 - cos(pi tau)) / 2 and its derivatives in tau (the half-cosine step).

    Zero velocity at both ends, but the acceleration jumps to pi^2 / 2 there: a
    jerk impulse.  Fine for the arm's joints (their PD needs up to acceleration);
    under SE(3) a position step of this shape makes the attitude reference jump.
    """
    c, s_ = math.cos(math.pi * tau), math.sin(math.pi * tau)
    p = math.pi
    return 0.5 * (1.0 - c), 0.5 * p * s_, 0.5 * p**2 * c, -0.5 * p**3 * s_, -0.5 * p**4 * c


def _minimum_jerk_blend(tau: float) -> tuple[float, float, float, float, float]:
    """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (Flash & Hogan's minimum jerk) and its derivatives.

    Zero velocity and acceleration at both ends; the jerk jumps to 60 there.
    """
    t2 = tau * tau
    return (
        t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2),
        t2 * (30.0 - 60.0 * tau + 30.0 * t2),
        tau * (60.0 - 180.0 * tau + 120.0 * t2),
        60.0 - 360.0 * tau + 360.0 * t2,
        -360.0 + 720.0 * tau,
    )


BLENDS = {"septic": _septic_blend, "cosine": _cosine_blend, "minimum_jerk": _minimum_jerk_blend}
"""The shapes of a smooth waypoint transition, s(tau) on [0, 1] (docs/scenarios.md gives their peaks)."""


@dataclass(frozen=True)
class Transition:
    """A move from the current value to ``target`` between ``start`` and ``end`` (s).

    ``end == start`` is a step (the thesis's literal references).
    """

    start: float
    end: float
    target: tuple[float, ...]

    def __post_init__(self):
        if not (math.isfinite(self.start) and math.isfinite(self.end)) or self.end < self.start:
            raise ConfigError(f"transition from t = {self.start} s to t = {self.end} s: end must not precede start")
        if not all(math.isfinite(x) for x in self.target):
            raise ConfigError(f"transition target {self.target} is not finite")


@dataclass(frozen=True)
class Waypoints(Profile):
    """Start at ``initial``, then each transition moves to its target, in time order.

    Smooth transitions (``end > start``) follow ``blend`` (a name in :data:`BLENDS`,
    default the septic); steps jump.
    """

    initial: tuple[float, ...]
    transitions: tuple[Transition, ...] = ()
    blend: str = "septic"
    dim: int = field(init=False)

    def __post_init__(self):
        if not isinstance(self.blend, str) or self.blend not in BLENDS:
            raise ConfigError(f"unknown blend {self.blend!r}: choose one of {', '.join(BLENDS)}")
        object.__setattr__(self, "initial", tuple(float(x) for x in self.initial))
        object.__setattr__(self, "dim", len(self.initial))
        previous_end = -math.inf
        for transition in self.transitions:
            if len(transition.target) != self.dim:
                raise ConfigError(f"transition target {transition.target} has {len(transition.target)} components, expected {self.dim}")
            if transition.start < previous_end:
                raise ConfigError(f"transition at t = {transition.start} s starts before the previous one ends ({previous_end} s)")
            previous_end = transition.end
        self._precompute()

    def derivatives(self, t: float) -> np.ndarray:
        hold = self._holds[0]
        for index, (start, end, origin, delta) in enumerate(self._moves):
            if t < start:
                return hold
            if t < end:  # inside a smooth transition
                duration = end - start
                blend = self._shape((t - start) / duration)
                scale = np.array(blend) * self._time_scales[index]  # d^k s / dt^k = s^(k)(tau) / duration^k
                out = np.multiply.outer(scale, delta)
                out[0] += origin
                return out
            hold = self._holds[index + 1]
        return hold

    def derivatives_many(self, times: np.ndarray) -> np.ndarray:
        times = np.asarray(times, dtype=float)
        out = np.empty((times.size, ORDERS, self.dim))
        out[:] = self._holds[0]
        for index, (start, end, origin, delta) in enumerate(self._moves):
            after = times >= end
            out[after] = self._holds[index + 1]
            inside = (times >= start) & (times < end)
            if np.any(inside):
                tau = (times[inside] - start) / (end - start)
                if self._shape is _septic_blend:  # polynomial: vectorises to the same numbers
                    shape = np.array(_septic_blend(tau)).T
                else:  # math.sin/cos inside: per sample, as derivatives() does
                    shape = np.array([self._shape(float(x)) for x in tau])
                blend = shape * self._time_scales[index]  # (m, 5), as derivatives()
                out[inside] = blend[:, :, None] * delta
                out[inside, 0] += origin
        return out

    def _precompute(self) -> None:
        # Sampled at every control tick: constant stretches return a cached, read-only array.
        values = [np.array(self.initial)] + [np.array(tr.target, dtype=float) for tr in self.transitions]
        moves = tuple(
            (tr.start, tr.end, values[i], values[i + 1] - values[i]) for i, tr in enumerate(self.transitions)
        )
        object.__setattr__(self, "_moves", moves)
        scales = tuple(
            np.array([1.0 if tr.end == tr.start else (tr.end - tr.start) ** -k for k in range(ORDERS)]) for tr in self.transitions
        )
        object.__setattr__(self, "_time_scales", scales)
        object.__setattr__(self, "_holds", tuple(_held(value) for value in values))
        object.__setattr__(self, "_shape", BLENDS[self.blend])

    def to_dict(self) -> dict:
        out = {
            "type": "waypoints",
            "initial": list(self.initial),
            "transitions": [[tr.start, tr.end, list(tr.target)] for tr in self.transitions],
        }
        if self.blend != "septic":
            out["blend"] = self.blend
        return out


@dataclass(frozen=True)
class Sinusoids(Profile):
    """``offset + amplitude * sin(2 pi frequency t + phase)`` per component."""

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]  # Hz
    phase: tuple[float, ...]  # rad
    offset: tuple[float, ...]
    dim: int = field(init=False)

    def __post_init__(self):
        sizes = {len(self.amplitude), len(self.frequency), len(self.phase), len(self.offset)}
        if len(sizes) != 1:
            raise ConfigError("sinusoid amplitude, frequency, phase and offset need the same number of components")
        object.__setattr__(self, "dim", len(self.amplitude))

    def derivatives(self, t: float) -> np.ndarray:
        amplitude, omega = np.array(self.amplitude), 2.0 * np.pi * np.array(self.frequency)
        angle = omega * t + np.array(self.phase)
        sin, cos = np.sin(angle), np.cos(angle)
        return np.array(
            [
                np.array(self.offset) + amplitude * sin,
                amplitude * omega * cos,
                -amplitude * omega**2 * sin,
                -amplitude * omega**3 * cos,
                amplitude * omega**4 * sin,
            ]
        )

    def derivatives_many(self, times: np.ndarray) -> np.ndarray:
        amplitude, omega = np.array(self.amplitude), 2.0 * np.pi * np.array(self.frequency)
        angle = omega * np.asarray(times, dtype=float)[:, None] + np.array(self.phase)
        sin, cos = np.sin(angle), np.cos(angle)
        return np.stack(
            [np.array(self.offset) + amplitude * sin, amplitude * omega * cos, -amplitude * omega**2 * sin,
             -amplitude * omega**3 * cos, amplitude * omega**4 * sin],
            axis=1,
        )

    def to_dict(self) -> dict:
        return {
            "type": "sinusoids",
            "amplitude": list(self.amplitude),
            "frequency": list(self.frequency),
            "phase": list(self.phase),
            "offset": list(self.offset),
        }


@dataclass(frozen=True)
class Constant(Profile):
    """A constant vector."""

    values: tuple[float, ...]
    dim: int = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "values", tuple(float(x) for x in self.values))
        object.__setattr__(self, "dim", len(self.values))
        object.__setattr__(self, "_held", _held(np.array(self.values)))

    def derivatives(self, t: float) -> np.ndarray:
        return self._held

    def derivatives_many(self, times: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self._held, (len(times),) + self._held.shape).copy()

    def to_dict(self) -> dict:
        return {"type": "constant", "values": list(self.values)}


@dataclass(frozen=True)
class Lissajous(Profile):
    """A planar figure-eight ``center + (a sin(w t), b sin(2 w t) / 2, 0)`` in x, y.

    ``w`` ramps in smoothly over ``ramp`` seconds after ``start`` (septic blend of the
    phase rate), so the reference starts at rest; ``period`` (s) is one full eight.
    """

    center: tuple[float, float, float]
    half_length: float  # a, m
    half_width: float  # b, m
    period: float  # s
    start: float = 0.0  # s
    ramp: float = 2.0  # s
    stop: float = math.inf  # s: the phase freezes (with a smooth ramp-down) from here
    dim: int = field(init=False, default=3)

    def __post_init__(self):
        if self.period <= 0 or self.ramp <= 0:
            raise ConfigError(f"figure-eight period {self.period} s and ramp {self.ramp} s must be positive")

    def _phase(self, t: float) -> np.ndarray:
        """Phase theta(t) and its derivatives (5,), rad and rad/s^k."""
        rate = 2.0 * np.pi / self.period
        phase = np.zeros(ORDERS)
        phase += self._ramped_phase(t - self.start, rate)
        if t > self.stop:
            phase -= self._ramped_phase(t - self.stop, rate)
        return phase

    def _ramped_phase(self, s: float, rate: float) -> np.ndarray:
        # phase rate = rate * blend(s / ramp); its integral has a closed form via the blend's antiderivative.
        out = np.zeros(ORDERS)
        if s <= 0.0:
            return out
        if s >= self.ramp:
            out[0] = rate * (s - self.ramp / 2.0)  # the blend's integral over [0, 1] is 1/2
            out[1] = rate
            return out
        tau = s / self.ramp
        blend = _septic_blend(tau)
        integral = tau**5 * (7.0 - 14.0 * tau + 10.0 * tau**2 - 2.5 * tau**3)  # antiderivative of s(tau)
        out[0] = rate * self.ramp * integral
        for order in range(1, ORDERS):
            out[order] = rate * blend[order - 1] / self.ramp ** (order - 1)
        return out

    def derivatives(self, t: float) -> np.ndarray:
        theta = self._phase(t)
        out = np.zeros((ORDERS, 3))
        out[0] = self.center
        out[:, 0] += self.half_length * _sin_chain(theta, 1.0)
        out[:, 1] += 0.5 * self.half_width * _sin_chain(theta, 2.0)
        return out

    def to_dict(self) -> dict:
        return {
            "type": "figure_eight",
            "center": list(self.center),
            "half_length": self.half_length,
            "half_width": self.half_width,
            "period": self.period,
            "start": self.start,
            "ramp": self.ramp,
            "stop": None if math.isinf(self.stop) else self.stop,
        }


def _sin_chain(theta: np.ndarray, k: float) -> np.ndarray:
    """sin(k theta(t)) and its first four time derivatives by Faa di Bruno's formula."""
    u = k * theta  # derivatives of the inner function
    s, c = math.sin(u[0]), math.cos(u[0])
    d1, d2, d3, d4 = u[1], u[2], u[3], u[4]
    return np.array(
        [
            s,
            c * d1,
            c * d2 - s * d1**2,
            c * d3 - 3.0 * s * d1 * d2 - c * d1**3,
            c * d4 - 4.0 * s * d1 * d3 - 3.0 * s * d2**2 - 6.0 * c * d1**2 * d2 + s * d1**4,
        ]
    )
