"""The sensing layer the simulator calls where the control stack's state is formed.

``Sensing.measure(t, q, v, a)`` takes the plant's state and acceleration at t, samples
every sensor that is due (the IMU, the position fix, the heading source, the encoders),
runs the estimator, and returns the (q, v) the stack reads, in the free-flyer layout:

    q = [p_hat_W, quat(R_hat_WB), q_arm from the encoders]
    v = [R_hat_WB^T v_hat_W, gyro - b_hat_g, dq_arm from the encoders]

so with sensing the stack never sees the plant.  Sensors sample on their own clocks,
at the first call at or after each sample is due: the calls are the simulator's joint
ticks (its finest control period), so a sensor may not run faster than that.
"""

from __future__ import annotations

import collections
import math

import numpy as np
import pinocchio as pin

from .. import frames
from ..errors import ConfigError
from .eskf import ErrorStateKalmanFilter, NominalState, initial_sigma
from .params import SensingConfig
from .sensors import Encoders, Heading, Imu, PositionFix, yaw_of

COVARIANCE_LOG_EVERY = 10
"""The full covariance is logged every this many IMU samples (its diagonal at each)."""


class Sensing:
    """Sensors + estimator between the plant and the stack (module doc)."""

    def __init__(self, config: SensingConfig, n_arm: int, tick: float):
        """config : the sensors.  n_arm : arm joints.  tick : s, the period of the calls."""
        self.config, self.n_arm = config, n_arm
        for what, rate in (("imu.rate", config.imu.rate), ("fix.rate", config.fix.rate), ("encoders.rate", config.encoders.rate),
                           ("heading.rate", config.heading.rate if config.heading else None)):
            if rate is not None and 1.0 / rate < tick * (1.0 - 1e-9):
                raise ConfigError(f"sensing.{what} = {rate:g} Hz is faster than the stack reads its state "
                                  f"({1.0 / tick:g} Hz): sensors sample where the stack reads")
        imu_rng, fix_rng, heading_rng, init_rng = np.random.default_rng(config.seed).spawn(4)
        self.imu = Imu(config.imu, imu_rng)
        self.fix = PositionFix(config.fix, fix_rng)
        self.heading = Heading(config.heading, heading_rng) if config.heading is not None else None
        self.encoders = Encoders(config.encoders, n_arm)
        self._init_rng = init_rng
        self.filter: ErrorStateKalmanFilter | None = None
        self._next = {"imu": 0.0, "fix": 0.0, "heading": 0.0, "encoders": 0.0}
        self._pending = collections.deque()  # fixes measured, not yet arrived: (arrival, kind, t, data)
        self._gyro = np.zeros(3)
        self._log = collections.defaultdict(list)
        self._imu_samples = 0

    # -- the hook's one call ---------------------------------------------------------------------
    def measure(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (q (nq,), v (nv,)) the stack reads at t (s), from the plant's q, v and a (nv,)."""
        if self.filter is None:
            self._start(t, q, v)
        imu_sampled = self._due("imu", t, self.imu.period)
        if imu_sampled:
            self._sample_imu(t, q, v, a)
        if self._due("fix", t, self.fix.period):
            self._queue_fix(t, self.fix.sample(q, v))
        if self.heading is not None and self._due("heading", t, self.heading.period):
            yaw, yaw_true = self.heading.sample(q)
            self._pending.append((t, "heading", t, yaw))
            self._append("heading", t=t, yaw=yaw, yaw_true=yaw_true)
        self._deliver(t)
        if self._due("encoders", t, self.encoders.period):
            q_enc, dq_enc = self.encoders.sample(t, q[7:])
            self._append("enc", t=t, q_arm=q_enc, dq_arm=dq_enc, q_arm_true=q[7:], dq_arm_true=v[6:])
        if imu_sampled:  # one estimate per IMU sample, after the fixes that arrived with it
            self._log_estimate(t, q, v)
        return self._stack_state()

    def _due(self, sensor: str, t: float, period: float) -> bool:
        if t < self._next[sensor] - 1e-9:
            return False
        while self._next[sensor] <= t + 1e-9:
            self._next[sensor] += period
        return True

    def _start(self, t, q, v) -> None:
        """The filter starts at the truth plus an error drawn from its initial covariance."""
        sigma = initial_sigma(self.config.imu, self.config.estimator)
        error = sigma[:9] * self._init_rng.standard_normal(9)
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        x0 = NominalState(p_W=q[:3] + error[:3], v_W=R_WB @ v[:3] + error[3:6], R_WB=R_WB @ pin.exp3(error[6:9]),
                          b_g=np.zeros(3), b_a=np.zeros(3))
        self.filter = ErrorStateKalmanFilter(self.config.imu, self.config.estimator, x0, t)

    def _sample_imu(self, t, q, v, a) -> None:
        gyro_B, accel_B, w_true_B, f_true_B = self.imu.sample(q, v, a)
        self.filter.propagate(t, gyro_B, accel_B)
        self._gyro = gyro_B
        self._imu_samples += 1
        self._append("imu", t=t, gyro_B=gyro_B, accel_B=accel_B, w_true_B=w_true_B, f_true_B=f_true_B,
                     gyro_bias_B=self.imu.gyro.bias, accel_bias_B=self.imu.accel.bias)

    def _queue_fix(self, t: float, fix: dict) -> None:
        """Log a fix when it is measured; the filter gets it when it arrives."""
        arrival = t + self.config.fix.latency
        self._pending.append((arrival, "fix", t, fix))
        quat = frames.quat_xyzw_from_rotation(fix["R_WB"]) if fix["R_WB"] is not None else np.full(4, np.nan)
        self._append("fix", t=t, arrival_t=arrival, p_W=fix["p_W"], p_true_W=fix["p_true_W"], quat_WB=quat,
                     v_W=fix["v_W"] if fix["v_W"] is not None else np.full(3, np.nan), v_true_W=fix["v_true_W"])

    def _deliver(self, t: float) -> None:
        """Hand the filter every measurement that has arrived by t, oldest measurement first."""
        fix_params = self.config.fix
        arrived = [item for item in self._pending if item[0] <= t + 1e-9]
        if not arrived:
            return
        self._pending = collections.deque(item for item in self._pending if item[0] > t + 1e-9)
        for _, kind, t_measured, data in sorted(arrived, key=lambda item: item[2]):
            if kind == "heading":
                self.filter.update_heading(t_measured, data, self.config.heading.noise)
            else:
                self.filter.update_fix(t_measured, data["p_W"], R_WB=data["R_WB"], v_W=data["v_W"], position_std=fix_params.position_noise,
                                       attitude_std=fix_params.attitude_noise, velocity_std=fix_params.velocity_noise)

    def _stack_state(self) -> tuple[np.ndarray, np.ndarray]:
        x = self.filter.x
        q_arm = self.encoders.q_arm if self.encoders.q_arm is not None else np.zeros(self.n_arm)
        dq_arm = self.encoders.dq_arm if self.encoders.dq_arm is not None else np.zeros(self.n_arm)
        q = np.concatenate([x.p_W, frames.quat_xyzw_from_rotation(x.R_WB), q_arm])
        v = np.concatenate([x.R_WB.T @ x.v_W, self.filter.body_rate(self._gyro), dq_arm])
        return q, v

    # -- log ----------------------------------------------------------------------------------------
    def _append(self, group: str, **values) -> None:
        for key, value in values.items():
            self._log[f"{group}_{key}"].append(np.array(value, dtype=float))

    def _log_estimate(self, t, q, v) -> None:
        x, P = self.filter.x, self.filter.P
        R_WB = frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])
        error = x.error_to(q[:3], R_WB @ v[:3], R_WB, self.imu.gyro.bias, self.imu.accel.bias)
        self._append("est", t=t, p_W=x.p_W, v_W=x.v_W, quat_WB=frames.quat_xyzw_from_rotation(x.R_WB), gyro_bias_B=x.b_g,
                     accel_bias_B=x.b_a, sigma=np.sqrt(np.diag(P)), error=error, nees=error @ np.linalg.solve(P, error),
                     yaw=yaw_of(x.R_WB), yaw_true=yaw_of(R_WB))
        if (self._imu_samples - 1) % COVARIANCE_LOG_EVERY == 0:
            self._append("est_P", t=t, matrix=P)

    def latest(self) -> dict | None:
        """The last IMU sample and the estimator then, for live telemetry (None before the
        first sample): t s, gyro_B rad/s and accel_B m/s^2 (specific force) in B, the estimate's
        1-sigma p_std_W m, v_std_W m/s and attitude_std rad (3,) each, and NEES (its consistency)."""
        if not self._log.get("imu_t") or not self._log.get("est_sigma"):
            return None
        sigma = self._log["est_sigma"][-1]
        return {"t": float(self._log["imu_t"][-1]), "gyro_B": self._log["imu_gyro_B"][-1].tolist(),
                "accel_B": self._log["imu_accel_B"][-1].tolist(), "p_std_W": sigma[0:3].tolist(),
                "v_std_W": sigma[3:6].tolist(), "attitude_std": sigma[6:9].tolist(), "nees": float(self._log["est_nees"][-1])}

    def channels(self) -> dict[str, np.ndarray]:
        """Every sensor sample and estimate beside its truth (keys: sim/result.py's table)."""
        out = {}
        for key, shape in channel_shapes(self.n_arm).items():
            values = self._log.get(key)
            out[key] = np.array(values) if values else np.zeros((0,) + shape)
        out["est_late_fixes"] = np.array(self.filter.late_fixes if self.filter else 0)
        return out


def channel_shapes(n_arm: int) -> dict[str, tuple]:
    """Every sensing channel with the shape of one sample (so empty logs keep their shape)."""
    three, four, arm, scalar = (3,), (4,), (n_arm,), ()
    return {
        "imu_t": scalar, "imu_gyro_B": three, "imu_accel_B": three, "imu_w_true_B": three, "imu_f_true_B": three,
        "imu_gyro_bias_B": three, "imu_accel_bias_B": three,
        "fix_t": scalar, "fix_arrival_t": scalar, "fix_p_W": three, "fix_p_true_W": three, "fix_quat_WB": four,
        "fix_v_W": three, "fix_v_true_W": three,
        "heading_t": scalar, "heading_yaw": scalar, "heading_yaw_true": scalar,
        "enc_t": scalar, "enc_q_arm": arm, "enc_dq_arm": arm, "enc_q_arm_true": arm, "enc_dq_arm_true": arm,
        "est_t": scalar, "est_p_W": three, "est_v_W": three, "est_quat_WB": four, "est_gyro_bias_B": three,
        "est_accel_bias_B": three, "est_sigma": (15,), "est_error": (15,), "est_nees": scalar, "est_yaw": scalar,
        "est_yaw_true": scalar, "est_P_t": scalar, "est_P_matrix": (15, 15),
    }

