"""An error-state Kalman filter on SO(3) x R^3 with velocity and IMU-bias states.

Nominal state x = (p_W m, v_W m/s, R_WB, b_g rad/s, b_a m/s^2); error state (15,)
dx = (dp, dv, dtheta, db_g, db_a) with the attitude error on the right (body side):
R_true = R_hat Exp(dtheta) (Sola, "Quaternion kinematics for the error-state Kalman
filter", 2017, sec. 5 and 7, local angular error).  Lie-group maps are Pinocchio's
(pin.exp3, pin.log3).

Inputs, at the IMU rate: the gyroscope w_m and the accelerometer (specific force) f_m,
both in B.  Over a sample interval dt (the sample closing the interval is used):

    a_W = R (f_m - b_a) + g_W,  p += v dt + a_W dt^2 / 2,  v += a_W dt,  R = R Exp((w_m - b_g) dt)

Updates: position (and optionally velocity, attitude) fixes and a heading.  A fix
measured at t_m arrives later (its latency): the filter keeps the last ``history``
seconds of (state, covariance, IMU sample), rolls back to t_m, updates there and
re-propagates the stored IMU samples to now ("buffer and re-propagate").
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import frames
from .params import EstimatorParams, ImuParams

P, V, TH, BG, BA = (slice(3 * i, 3 * i + 3) for i in range(5))
N_ERROR = 15
I3 = np.eye(3)


@dataclass
class NominalState:
    """p_W (3,) m, v_W (3,) m/s, R_WB (3, 3), b_g (3,) rad/s, b_a (3,) m/s^2."""

    p_W: np.ndarray
    v_W: np.ndarray
    R_WB: np.ndarray
    b_g: np.ndarray
    b_a: np.ndarray

    def copy(self) -> "NominalState":
        return NominalState(self.p_W.copy(), self.v_W.copy(), self.R_WB.copy(), self.b_g.copy(), self.b_a.copy())

    def error_to(self, p_W, v_W, R_WB, b_g, b_a) -> np.ndarray:
        """The error state (15,) that takes this estimate to the given (true) state."""
        return np.concatenate([p_W - self.p_W, v_W - self.v_W, pin.log3(self.R_WB.T @ R_WB), b_g - self.b_g, b_a - self.b_a])


class ErrorStateKalmanFilter:
    """ESKF driven by the IMU (module doc).  ``propagate``, ``update_*``, ``state``, ``P``."""

    def __init__(self, imu: ImuParams, estimator: EstimatorParams, x0: NominalState, t0: float):
        gyro, accel = imu.gyro, imu.accel
        # Continuous noise densities squared: the discrete covariances are these times dt.
        self._q_density = np.concatenate([
            np.full(3, (accel.noise_density * estimator.accel_noise_inflation) ** 2), np.full(3, gyro.noise_density ** 2),
            np.full(3, gyro.bias_random_walk ** 2), np.full(3, accel.bias_random_walk ** 2),
        ])
        sigma0 = np.maximum(initial_sigma(imu, estimator), 1e-12)  # a zero turn-on bias still needs P > 0
        self.x, self.P, self.t = x0.copy(), np.diag(sigma0 ** 2), float(t0)
        self._history = collections.deque(maxlen=int(math.ceil(estimator.history * imu.rate)) + 2)
        self._history.append(_Entry(self.t, self.x.copy(), self.P.copy(), None))
        self.late_fixes = 0  # fixes older than the history, applied at the current time

    # -- propagation ----------------------------------------------------------------------------
    def propagate(self, t: float, w_m_B: np.ndarray, f_m_B: np.ndarray) -> None:
        """Advance to t (s) with the IMU sample (w_m rad/s, f_m m/s^2, B) taken at t."""
        dt = t - self.t
        if dt <= 0.0:
            return
        self._propagate(self.x, dt, w_m_B, f_m_B)
        self.t = t
        self._history.append(_Entry(t, self.x.copy(), self.P.copy(), (dt, w_m_B.copy(), f_m_B.copy())))

    def _propagate(self, x: NominalState, dt: float, w_m_B, f_m_B) -> None:
        w_B, f_B = w_m_B - x.b_g, f_m_B - x.b_a
        R = x.R_WB
        a_W = R @ f_B + frames.G_W
        F = np.eye(N_ERROR)
        F[P, V] = dt * I3
        F[V, TH] = -dt * R @ frames.skew(f_B)
        F[V, BA] = -dt * R
        step = pin.exp3(w_B * dt)
        F[TH, TH] = step.T
        F[TH, BG] = -dt * I3
        x.p_W = x.p_W + x.v_W * dt + 0.5 * a_W * dt * dt
        x.v_W = x.v_W + a_W * dt
        x.R_WB = R @ step
        self.P = F @ self.P @ F.T
        self.P[np.arange(3, N_ERROR), np.arange(3, N_ERROR)] += self._q_density * dt
        self.P = 0.5 * (self.P + self.P.T)

    # -- updates ----------------------------------------------------------------------------------
    def update_fix(self, t_measured: float, p_W, R_WB=None, v_W=None, position_std=None, attitude_std=None, velocity_std=None) -> None:
        """A fix measured at t_measured (s, <= now): position (3,) m, optional attitude (3, 3)
        and velocity (3,) m/s, with their white-noise stds (per axis)."""

        def correct():
            residuals, jacobians, variances = [p_W - self.x.p_W], [_rows(P)], [np.asarray(position_std) ** 2]
            if R_WB is not None:
                residuals.append(pin.log3(self.x.R_WB.T @ R_WB))
                jacobians.append(_rows(TH))
                variances.append(np.full(3, attitude_std ** 2))
            if v_W is not None:
                residuals.append(v_W - self.x.v_W)
                jacobians.append(_rows(V))
                variances.append(np.asarray(velocity_std) ** 2)
            self._correct(np.concatenate(residuals), np.vstack(jacobians), np.concatenate(variances))

        self._at(t_measured, correct)

    def update_heading(self, t_measured: float, yaw: float, std: float) -> None:
        """A heading (ZYX yaw of R_WB, rad) measured at t_measured, white noise std rad."""

        def correct():
            R = self.x.R_WB
            c = R[:, 0]
            horizontal = c[0] ** 2 + c[1] ** 2
            # d yaw / d (world rotation vector), then through dphi_W = R dtheta.
            h_W = np.array([-c[0] * c[2], -c[1] * c[2], horizontal]) / horizontal
            H = np.zeros((1, N_ERROR))
            H[0, TH] = h_W @ R
            residual = math.remainder(yaw - math.atan2(R[1, 0], R[0, 0]), 2.0 * math.pi)
            self._correct(np.array([residual]), H, np.array([std ** 2]))

        self._at(t_measured, correct)

    def _correct(self, residual: np.ndarray, H: np.ndarray, variances: np.ndarray) -> None:
        S = H @ self.P @ H.T + np.diag(variances)
        K = np.linalg.solve(S, H @ self.P).T
        dx = K @ residual
        A = np.eye(N_ERROR) - K @ H
        self.P = A @ self.P @ A.T + (K * variances) @ K.T  # Joseph form
        x = self.x
        x.p_W, x.v_W = x.p_W + dx[P], x.v_W + dx[V]
        x.R_WB = x.R_WB @ pin.exp3(dx[TH])
        x.b_g, x.b_a = x.b_g + dx[BG], x.b_a + dx[BA]
        G = np.eye(N_ERROR)
        G[TH, TH] = I3 - 0.5 * frames.skew(dx[TH])  # the reset's Jacobian (Sola eq. 287)
        self.P = G @ self.P @ G.T
        self.P = 0.5 * (self.P + self.P.T)

    def _at(self, t_measured: float, correct) -> None:
        """Apply ``correct`` at the stored state of t_measured, then re-propagate to now,
        re-applying on the way the corrections made since (a heading that arrived while
        this fix was in flight is not lost)."""
        history = self._history
        index = next((i for i in range(len(history) - 1, -1, -1) if history[i].t <= t_measured + 1e-9), None)
        if index is None:  # older than the history: the best left is to apply it now
            self.late_fixes += 1
            index = len(history) - 1
        entry = history[index]
        self.x, self.P = entry.x.copy(), entry.P.copy()
        correct()
        entry.corrections.append(correct)
        entry.store(self.x, self.P)
        for j in range(index + 1, len(history)):
            entry = history[j]
            self._propagate(self.x, *entry.sample)
            for later in entry.corrections:
                later()
            entry.store(self.x, self.P)

    # -- output -----------------------------------------------------------------------------------
    def body_rate(self, w_m_B: np.ndarray) -> np.ndarray:
        """The angular velocity estimate, rad/s, B: the gyro minus its estimated bias."""
        return w_m_B - self.x.b_g


class _Entry:
    """One instant of the history: the state and covariance after its IMU sample and its
    corrections, the sample (dt, w_m, f_m) and the corrections (re-applied on re-propagation)."""

    __slots__ = ("t", "x", "P", "sample", "corrections")

    def __init__(self, t, x, P, sample):
        self.t, self.x, self.P, self.sample, self.corrections = t, x, P, sample, []

    def store(self, x: NominalState, P: np.ndarray) -> None:
        self.x, self.P = x.copy(), P.copy()


def initial_sigma(imu: ImuParams, estimator: EstimatorParams) -> np.ndarray:
    """The 1-sigma initial uncertainty (15,) of the error state."""
    return np.concatenate([np.full(3, estimator.position), np.full(3, estimator.velocity), np.full(3, estimator.attitude),
                           np.full(3, imu.gyro.turn_on_bias), np.full(3, imu.accel.turn_on_bias)])


def _rows(block: slice) -> np.ndarray:
    H = np.zeros((3, N_ERROR))
    H[:, block] = I3
    return H


def chi2_interval(dof: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided ``level`` interval of a chi-square variable with ``dof`` degrees of
    freedom (Wilson-Hilferty: (X / dof)^(1/3) is nearly normal; within 1 % of the exact
    quantiles for dof >= 9).  Only 0.95 and 0.99 are tabulated."""
    z = {0.95: 1.959963984540054, 0.99: 2.5758293035489004}[level]
    s = 2.0 / (9.0 * dof)
    return tuple(dof * (1.0 - s + sign * z * math.sqrt(s)) ** 3 for sign in (-1.0, 1.0))
