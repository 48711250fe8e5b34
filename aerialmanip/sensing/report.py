"""Numbers that judge the estimator of a run with sensors (from its logged channels)."""

from __future__ import annotations

import math

import numpy as np

from .eskf import chi2_interval


def estimator_summary(channels: dict, transient: float = 0.0) -> dict:
    """Estimation errors after ``transient`` (s): position/velocity RMSE (3D, m and m/s),
    attitude and heading RMSE (deg), the mean NEES (15 states) and the fraction of
    samples inside its 95 % chi-square interval; {} for a run without sensors."""
    if "est_t" not in channels or not len(channels["est_t"]):
        return {}
    after = channels["est_t"] >= transient
    error = channels["est_error"][after]
    heading_error = np.remainder(channels["est_yaw"][after] - channels["est_yaw_true"][after] + math.pi, 2 * math.pi) - math.pi
    nees = channels["est_nees"][after]
    low, high = chi2_interval(15)
    return {
        "estimator_position_rmse_m": _rms3(error[:, 0:3]),
        "estimator_velocity_rmse_m_s": _rms3(error[:, 3:6]),
        "estimator_attitude_rmse_deg": math.degrees(_rms3(error[:, 6:9])),
        "estimator_heading_rmse_deg": math.degrees(float(np.sqrt(np.mean(heading_error ** 2)))),
        "estimator_nees_mean": float(np.mean(nees)),
        "estimator_nees_in_95_fraction": float(np.mean((nees >= low) & (nees <= high))),
        "estimator_late_fixes": int(channels.get("est_late_fixes", 0)),
    }


def _rms3(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(error ** 2, axis=1)))) if len(error) else math.nan
