"""Overlapping Allan deviation, and the white-noise / random-walk fit that reads a
sensor's noise density N and bias random walk K from it (IEEE Std 952 model:
sigma^2(tau) = N^2 / tau + K^2 tau / 3, bias instability and quantization ignored)."""

from __future__ import annotations

import numpy as np


def allan_deviation(samples: np.ndarray, rate: float, taus: np.ndarray) -> np.ndarray:
    """Overlapping Allan deviation of rate samples (n,) or (n, k) at cluster times taus (s).

    Returns (len(taus),) or (len(taus), k), in the samples' unit.
    """
    samples = np.asarray(samples, dtype=float)
    theta = np.concatenate([np.zeros((1,) + samples.shape[1:]), np.cumsum(samples, axis=0)]) / rate
    out = []
    for tau in taus:
        m = int(round(tau * rate))
        second_difference = theta[2 * m:] - 2.0 * theta[m:-m] + theta[: -2 * m]
        out.append(np.sqrt(np.mean(second_difference ** 2, axis=0) / (2.0 * (m / rate) ** 2)))
    return np.array(out)


def fit_white_and_walk(taus: np.ndarray, adev: np.ndarray) -> tuple[float, float]:
    """(N, K) from an Allan deviation curve (one axis) by least squares on sigma^2(tau) =
    N^2 / tau + K^2 tau / 3, each point weighted by 1 / sigma^2 (relative errors)."""
    taus, variance = np.asarray(taus, dtype=float), np.asarray(adev, dtype=float) ** 2
    design = np.column_stack([1.0 / taus, taus / 3.0]) / variance[:, None]
    (n2, k2), *_ = np.linalg.lstsq(design, np.ones_like(variance), rcond=None)
    return float(np.sqrt(max(n2, 0.0))), float(np.sqrt(max(k2, 0.0)))
