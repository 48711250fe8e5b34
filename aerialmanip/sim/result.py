"""Simulation results: time-first arrays, saved as ``result.npz`` with a JSON ``meta``.

Keys (SI units; frames as named; N logged samples):

=================  ========  ==========================================================
key                shape     meaning
=================  ========  ==========================================================
t                  (N,)      time, s
q                  (N, nq)   configuration [p_WB, quat_WB (x, y, z, w), q_arm]
v                  (N, nv)   velocity [v_B, w_B, dq_arm]
p_ref_W            (N, 3)    position reference, m
q_arm_ref          (N, n)    arm joint reference, rad
w_ref_B            (N, 3)    angular velocity reference, rad/s
thrust             (N,)      total rotor thrust applied (achieved), N
torque_B           (N, 3)    rotor torque on the body applied (achieved), N m
tau_arm            (N, n)    arm joint torques applied (after effort limits), N m
rotor_thrusts      (N, r)    each rotor's thrust, N
F_hat_W, F_true_W  (N, 3)    force disturbance F_a, estimate and truth, m/s^2 (world)
T_hat_B, T_true_B  (N, 3)    torque disturbance T, estimate and truth, rad/s^2 (body)
v_hat_W            (N, 3)    force observer's velocity estimate, m/s
w_hat_B            (N, 3)    torque observer's angular-velocity estimate, rad/s
f_arm_B, tau_arm_B (N, 3)    the arm's reaction on the body (truth), N and N m
payload_mass       (N,)      mass attached at the end effector, kg
rotor_saturated    (N,)      the allocation clipped a rotor at this sample
arm_saturated      (N,)      an arm joint torque hit its effort limit
attitude_error_deg (N,)      angle between R_WB and the controller's attitude reference
                             (SE(3): R_d; thesis: the start turned by w_ref_B), deg
=================  ========  ==========================================================

With sensing ``sensors`` (docs/sensing.md) each sensor has its own clock and its own
time key; M IMU samples, K fixes, H headings, E encoder samples, L covariances:

=====================  ===========  ======================================================
key                    shape        meaning
=====================  ===========  ======================================================
imu_t                  (M,)         IMU sample times, s
imu_gyro_B             (M, 3)       gyroscope reading, rad/s, B
imu_accel_B            (M, 3)       accelerometer reading (specific force), m/s^2, B
imu_w_true_B           (M, 3)       true angular velocity, rad/s, B
imu_f_true_B           (M, 3)       true specific force at the base origin, m/s^2, B
imu_gyro_bias_B        (M, 3)       true gyro bias (turn-on + random walk), rad/s
imu_accel_bias_B       (M, 3)       true accelerometer bias, m/s^2
fix_t, fix_arrival_t   (K,)         instant a fix measures, and when the filter gets it, s
fix_p_W, fix_p_true_W  (K, 3)       fixed position and the truth, m, W
fix_quat_WB            (K, 4)       fixed attitude (x, y, z, w); NaN without attitude
fix_v_W, fix_v_true_W  (K, 3)       fixed velocity (NaN without) and the truth, m/s, W
heading_t              (H,)         heading sample times, s (none with mocap)
heading_yaw(_true)     (H,)         measured and true heading (ZYX yaw), rad
enc_t                  (E,)         encoder sample times, s
enc_q_arm(_true)       (E, n)       quantized joint angles and the truth, rad
enc_dq_arm(_true)      (E, n)       filtered-difference joint rates and the truth, rad/s
est_t                  (M,)         estimate times (one per IMU sample), s
est_p_W, est_v_W       (M, 3)       estimated position (m) and velocity (m/s), W
est_quat_WB            (M, 4)       estimated attitude (x, y, z, w)
est_gyro_bias_B        (M, 3)       estimated gyro bias, rad/s
est_accel_bias_B       (M, 3)       estimated accelerometer bias, m/s^2
est_sigma              (M, 15)      sqrt of the covariance diagonal, error-state order
                                    (dp m, dv m/s, dtheta rad, db_g rad/s, db_a m/s^2)
est_error              (M, 15)      true error state (truth minus estimate; attitude
                                    log(R_hat^T R), right/body side)
est_nees               (M,)         est_error^T P^-1 est_error
est_yaw, est_yaw_true  (M,)         estimated and true heading, rad
est_P_t, est_P_matrix  (L,), (L,15,15)  the full covariance, every 10th IMU sample
est_late_fixes         ()           fixes older than the filter's history (applied late)
=====================  ===========  ======================================================

What the stack read: ``q = [est_p_W, est_quat_WB, enc_q_arm]`` and
``v = [R_hat^T est_v_W, imu_gyro_B - est_gyro_bias_B, enc_dq_arm]`` (latest samples).

``meta`` holds the scenario, its parameters, dt, gains, the robot, the package
version, the exit status and its message, and ``sensing`` (truth or sensors).
"""

from __future__ import annotations

import enum
import json
import os
from pathlib import Path

import numpy as np

from ..errors import AerialManipError

REQUIRED_KEYS = (
    "t", "q", "v", "p_ref_W", "q_arm_ref", "w_ref_B", "thrust", "torque_B", "tau_arm", "rotor_thrusts",
    "F_hat_W", "F_true_W", "T_hat_B", "T_true_B", "v_hat_W", "w_hat_B",
)


class ExitStatus(str, enum.Enum):
    """Why a run ended."""

    RUNNING = "running"
    COMPLETED = "completed"
    DIVERGED = "diverged"
    INTERRUPTED = "interrupted"


class SimResult:
    """Logged channels of a run (attributes named as the keys above) and its ``meta``."""

    def __init__(self, channels: dict[str, np.ndarray], meta: dict):
        missing = [key for key in REQUIRED_KEYS if key not in channels]
        if missing:
            raise AerialManipError(f"simulation result lacks the channels {', '.join(missing)}")
        self.channels = channels
        self.meta = meta

    def __getattr__(self, name: str) -> np.ndarray:
        channels = self.__dict__.get("channels", {})
        if name in channels:
            return channels[name]
        raise AttributeError(name)

    def __len__(self) -> int:
        return len(self.channels["t"])

    @property
    def status(self) -> ExitStatus:
        return ExitStatus(self.meta.get("status", ExitStatus.COMPLETED.value))

    @property
    def message(self) -> str:
        return self.meta.get("message", "")

    def save(self, path: str | os.PathLike) -> Path:
        """Write ``path`` (.npz): every channel plus ``meta`` as a JSON string."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as stream:
            np.savez_compressed(stream, meta=np.array(json.dumps(self.meta)), **self.channels)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SimResult":
        """Read a result written by :meth:`save`; a bad file gives one clear line."""
        path = Path(path)
        if not path.is_file():
            raise AerialManipError(f"{path}: no such result file")
        try:
            with np.load(path, allow_pickle=False) as archive:
                channels = {key: archive[key] for key in archive.files if key != "meta"}
                meta = str(archive["meta"]) if "meta" in archive.files else None
        except (OSError, ValueError, EOFError) as error:
            raise AerialManipError(f"{path}: not a readable result file ({error.__class__.__name__}: {error})") from None
        except Exception as error:  # zipfile.BadZipFile and friends
            raise AerialManipError(f"{path}: not a readable result file ({error.__class__.__name__})") from None
        if meta is None:
            raise AerialManipError(f"{path}: result file has no 'meta' entry")
        try:
            meta = json.loads(meta)
        except (ValueError, RecursionError) as error:
            raise AerialManipError(f"{path}: its 'meta' entry is not JSON ({error.__class__.__name__})") from None
        if not isinstance(meta, dict):
            raise AerialManipError(f"{path}: its 'meta' entry is a {type(meta).__name__}, not a table")
        try:
            return cls(channels, meta)
        except AerialManipError as error:
            raise AerialManipError(f"{path}: {error}") from None
