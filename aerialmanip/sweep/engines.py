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

from ..errors import AerialManipError
from .batch import run_batch
from .rows import failed_row, row_from_summary
from .vehicle import Vehicle

ENGINES = ("batch", "serial")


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
        return run_batch(vehicles, threads, progress)
    raise AerialManipError(f"unknown sweep engine '{engine}': choose one of {', '.join(ENGINES)}")
