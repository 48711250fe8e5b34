"""Engines: ``run_vehicles(vehicles, threads) -> rows``, one row (a flat dict) per vehicle.

``serial``
    one :class:`~aerialmanip.sim.simulator.Simulator` per vehicle: exactly
    ``aerialmanip simulate`` of the vehicle's scenario, by construction.
``batch``
    all vehicles in lock-step; the plant through Pinocchio's ``aba`` per vehicle in
    one compiled call (:mod:`aerialmanip.native`; ``pin.abaInParallel`` where that cannot
    be built) (:mod:`.batch`), reproducing ``serial`` to 1e-9.

A row holds the vehicle's index, status and message, its parameter values and the
summary metrics of ``simulate`` (:func:`~aerialmanip.sim.summary.summarize`; lists
flattened to ``name_0, name_1, ...``), without the wall-time figures, which differ
from run to run.  A vehicle that diverges or whose scenario fails is a row with that
status and its message; the others go on.
"""

from __future__ import annotations

import math

from ..errors import AerialManipError
from .vehicle import Vehicle

TIMING_KEYS = ("wall_time_s", "steps_per_second", "real_time_factor")
ENGINES = ("batch", "serial")


def row_from_summary(vehicle: Vehicle, summary: dict) -> dict:
    """A vehicle's row: index, status, message, parameters, then the flattened metrics."""
    row = {"vehicle": vehicle.index, "status": summary.get("status"), "message": summary.get("message", "")}
    row.update(vehicle.values)
    for key, value in summary.items():
        if key in row or key in TIMING_KEYS or key in ("scenario", "controlled_axes"):
            continue
        if isinstance(value, list):
            row.update({f"{key}_{i}": float(x) for i, x in enumerate(value)})
        else:
            row[key] = value
    return row


def failed_row(vehicle: Vehicle, message: str) -> dict:
    """The row of a vehicle whose scenario could not be built or run."""
    return {"vehicle": vehicle.index, "status": "failed", "message": message, **vehicle.values}


def run_serial(vehicles: list[Vehicle], threads: int = 1, progress=None) -> list[dict]:
    """One Simulator per vehicle (``threads`` is unused: one vehicle runs at a time)."""
    from ..sim.simulator import Simulator
    from ..sim.summary import summarize

    rows, robots = [], {}
    for done, vehicle in enumerate(vehicles, start=1):
        if rows and rows[-1]["status"] == "interrupted":  # Ctrl-C: the rest are not flown, what was is kept
            rows.append(dict(failed_row(vehicle, "not flown: the sweep was interrupted"), status="interrupted"))
            continue
        try:
            scenario, robot = vehicle.build(robots=robots)
            rows.append(row_from_summary(vehicle, summarize(Simulator(scenario, robot=robot).run())))
        except AerialManipError as error:
            rows.append(failed_row(vehicle, str(error)))
        if progress is not None:
            progress(done, len(vehicles))
    return rows


def run_vehicles(vehicles: list[Vehicle], threads: int = 1, engine: str = "batch", progress=None) -> list[dict]:
    """Rows of ``vehicles`` (in their order) by ``engine`` ('batch' or 'serial')."""
    if engine == "serial":
        return run_serial(vehicles, threads, progress)
    if engine == "batch":
        from .batch import run_batch

        return run_batch(vehicles, threads, progress)
    raise AerialManipError(f"unknown sweep engine '{engine}': choose one of {', '.join(ENGINES)}")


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
