"""Seeded, stateful sensor samplers: IMU (gyro + accelerometer), position fix, heading, encoders.

Each sampler owns its own ``numpy.random.Generator`` (spawned from the sensing seed), so
a run is reproducible and changing one sensor's parameters leaves the others' noise
sequences alone.  Conventions: :mod:`aerialmanip.frames` (ENU world W, FLU body B).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .. import frames
from .params import EncoderParams, HeadingParams, ImuParams, InertialChannelParams, PositionFixParams


def specific_force_B(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """What an ideal accelerometer at the body origin reads, m/s^2, B (3,).

    f_B = a_cl_B - R_WB^T g_W, with the classical acceleration of the base origin from
    Pinocchio's spatial (body-frame) acceleration a[:6]: a_cl_B = a_lin + w_B x v_B.
    a : (nv,) the plant's generalized acceleration (the arm's motion is in it through
    the coupled dynamics).
    """
    R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
    a_classical_B = a[frames.V_B] + frames.cross(v[frames.W_B], v[frames.V_B])
    return a_classical_B - R_WB.T @ frames.G_W


class InertialChannel:
    """One 3-axis inertial channel: reading = clip(truth + bias + white noise), with the
    bias a constant turn-on value plus a random walk.  Shapes (n, 3), units of the channel."""

    def __init__(self, params: InertialChannelParams, rate: float, rng: np.random.Generator):
        self.params, self.dt, self.rng = params, 1.0 / rate, rng
        self.white_std = params.noise_density * math.sqrt(rate)
        self.walk_std = params.bias_random_walk * math.sqrt(self.dt)
        self.bias = params.turn_on_bias * rng.standard_normal(3)

    def errors(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next n samples' (bias, bias + white noise), each (n, 3): vectorised, for
        long sequences (Allan variance) and for the one-at-a-time path alike."""
        draws = self.rng.standard_normal((n, 2, 3))
        bias = self.bias + np.cumsum(self.walk_std * draws[:, 0], axis=0)
        self.bias = bias[-1].copy()
        return bias, bias + self.white_std * draws[:, 1]

    def measure(self, truth: np.ndarray) -> np.ndarray:
        """Readings (n, 3) of true values (n, 3) (or one (3,) reading of a (3,) truth)."""
        truth = np.asarray(truth, dtype=float)
        _, error = self.errors(1 if truth.ndim == 1 else len(truth))
        limit = self.params.saturation
        return np.clip(truth + (error[0] if truth.ndim == 1 else error), -limit, limit)


class Imu:
    """Gyroscope and accelerometer at the body origin, axes along B."""

    def __init__(self, params: ImuParams, rng: np.random.Generator):
        gyro_rng, accel_rng = rng.spawn(2)
        self.params, self.period = params, 1.0 / params.rate
        self.gyro = InertialChannel(params.gyro, params.rate, gyro_rng)
        self.accel = InertialChannel(params.accel, params.rate, accel_rng)

    def sample(self, q, v, a) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(gyro rad/s, accel m/s^2, true w_B, true specific force f_B), each (3,), B."""
        w_true = np.array(v[frames.W_B], dtype=float)
        f_true = specific_force_B(q, v, a)
        return self.gyro.measure(w_true), self.accel.measure(f_true), w_true, f_true


class PositionFix:
    """Position (and optionally attitude, velocity) of the body origin, with white noise."""

    def __init__(self, params: PositionFixParams, rng: np.random.Generator):
        self.params, self.period, self.rng = params, 1.0 / params.rate, rng
        self._position_std = np.array(params.position_noise)
        self._velocity_std = None if params.velocity_noise is None else np.array(params.velocity_noise)

    def sample(self, q, v) -> dict:
        """{'p_W' (3,) m, 'R_WB' (3, 3) or None, 'v_W' (3,) m/s or None, and the truths}."""
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        p_true, v_true = np.array(q[frames.P_WB], dtype=float), R_WB @ v[frames.V_B]
        noise = self.rng.standard_normal(9)
        fix = {"p_W": p_true + self._position_std * noise[:3], "R_WB": None, "v_W": None, "p_true_W": p_true, "v_true_W": v_true}
        if self.params.attitude_noise is not None:
            fix["R_WB"] = R_WB @ pin.exp3(self.params.attitude_noise * noise[3:6])
        if self._velocity_std is not None:
            fix["v_W"] = v_true + self._velocity_std * noise[6:9]
        return fix


def yaw_of(R_WB: np.ndarray) -> float:
    """Heading, rad: the yaw of the ZYX (roll-pitch-yaw) angles of R_WB."""
    return math.atan2(R_WB[1, 0], R_WB[0, 0])


class Heading:
    """A heading source (compass, dual-antenna GNSS): yaw of R_WB plus white noise, rad."""

    def __init__(self, params: HeadingParams, rng: np.random.Generator):
        self.params, self.period, self.rng = params, 1.0 / params.rate, rng

    def sample(self, q) -> tuple[float, float]:
        """(measured yaw, true yaw), rad."""
        true_yaw = yaw_of(frames.rotation_from_quat_xyzw(q[frames.QUAT_WB]))
        measured = true_yaw + self.params.noise * float(self.rng.standard_normal())
        return math.atan2(math.sin(measured), math.cos(measured)), true_yaw


class Encoders:
    """Joint encoders: angles quantized to one count; rates by a low-passed difference.

    q_k = round(q / r) r with r = 2 pi / counts; dq_k = dq_{k-1} + alpha ((q_k - q_{k-1}) / dt
    - dq_{k-1}), alpha = dt / (tau + dt), tau = 1 / (2 pi f_c): a first-order filter.
    """

    def __init__(self, params: EncoderParams, n_arm: int):
        self.params, self.period, self.n_arm = params, 1.0 / params.rate, n_arm
        self.resolution = params.resolution
        self.q_arm = self.dq_arm = None
        self._t = None

    def quantize(self, q_arm: np.ndarray) -> np.ndarray:
        return np.round(np.asarray(q_arm, dtype=float) / self.resolution) * self.resolution

    def sample(self, t: float, q_arm_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q_arm rad, dq_arm rad/s), each (n_arm,), at time t (s)."""
        counts = self.quantize(q_arm_true)
        if self._t is None:
            self.dq_arm = np.zeros(self.n_arm)
        else:
            dt = t - self._t
            tau = 1.0 / (2.0 * math.pi * self.params.rate_cutoff)
            self.dq_arm = self.dq_arm + dt / (tau + dt) * ((counts - self.q_arm) / dt - self.dq_arm)
        self.q_arm, self._t = counts, t
        return self.q_arm, self.dq_arm
