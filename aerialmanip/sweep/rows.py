"""A sweep's rows: one flat dict per vehicle (index, status, message, parameter values, the
summary's metrics), and how two sets of rows are compared."""

from __future__ import annotations

import math

from .vehicle import Vehicle

TIMING_KEYS = ("wall_time_s", "steps_per_second", "real_time_factor")
"""Summary figures that differ from run to run: left out of the rows."""


def row_from_summary(vehicle: Vehicle, summary: dict) -> dict:
    """A vehicle's row: index, status, message, parameters, then the flattened metrics."""
    row = {"vehicle": vehicle.index, "status": summary.get("status"), "message": summary.get("message", "")}
    row.update(vehicle.values)
    for key, value in summary.items():
        if key in row or key in TIMING_KEYS or key in ("scenario", "controlled_axes"):
            continue
        row.update(_flat(key, value))
    return row


def _flat(key: str, value) -> dict:
    """A metric as row columns: a list of numbers as key_0, key_1 ...; a table (a world's
    placements per object) as key_name_field; lists of records (grasps) are left to summary.json."""
    if isinstance(value, dict):
        return {name: x for sub, inner in value.items() for name, x in _flat(f"{key}_{sub}", inner).items()}
    if isinstance(value, list):
        if not all(isinstance(x, (int, float)) for x in value):
            return {}
        return {f"{key}_{i}": float(x) for i, x in enumerate(value)}
    return {key: value}


def failed_row(vehicle: Vehicle, message: str) -> dict:
    """The row of a vehicle whose scenario could not be built or run."""
    return {"vehicle": vehicle.index, "status": "failed", "message": message, **vehicle.values}


def rows_equal(a: list[dict], b: list[dict], rtol: float, atol: float = 0.0) -> str | None:
    """None when the rows agree (numbers to ``rtol`` relative or ``atol`` absolute, the rest
    exactly), else the first difference.  ``atol`` is for metrics that are zero up to
    rounding (an uncontrolled axis's 1e-17 m), where a relative difference means nothing."""
    if len(a) != len(b):
        return f"{len(a)} rows against {len(b)}"
    for row_a, row_b in zip(a, b):
        if row_a.keys() != row_b.keys():
            return f"vehicle {row_a.get('vehicle')}: different columns"
        for key, x in row_a.items():
            y = row_b[key]
            if isinstance(x, float) and isinstance(y, float):
                if not (x == y or (math.isnan(x) and math.isnan(y)) or abs(x - y) <= max(rtol * max(abs(x), abs(y)), atol)):
                    return f"vehicle {row_a['vehicle']}: {key} {x!r} against {y!r}"
            elif x != y:
                return f"vehicle {row_a['vehicle']}: {key} {x!r} against {y!r}"
    return None
