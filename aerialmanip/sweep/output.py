"""What a sweep writes: ``sweep.csv``, ``sweep.json``, figures (plots imported lazily) and, for
exported vehicles, their flights as MCAP files."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

STATUS_KEYS = ("vehicle", "status", "message")


def columns(rows: list[dict]) -> list[str]:
    """Every key of the rows, in first-seen order (failed vehicles lack the metrics)."""
    seen: dict[str, None] = {}
    for row in rows:
        seen.update(dict.fromkeys(row))
    return list(seen)


def write_csv(rows: list[dict], path: Path) -> Path:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns(rows), restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({key: repr(value) if isinstance(value, float) else value for key, value in row.items()})
    return path


def write_json(record: dict, path: Path) -> Path:
    path.write_text(json.dumps(record, indent=2, allow_nan=True) + "\n")
    return path


def metric_names(rows: list[dict], parameters: list[str]) -> list[str]:
    """Numeric metric columns that vary across the completed vehicles."""
    done = [row for row in rows if row.get("status") in ("completed", "diverged")]
    names = []
    for key in columns(done):
        if key in STATUS_KEYS or key in parameters or key == "steps":
            continue
        values = [row.get(key) for row in done]
        numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
        if len(numbers) == len(values) and numbers and max(numbers) > min(numbers):
            names.append(key)
    return names


def save_figures(rows: list[dict], parameters: list[str], out: Path, name: str) -> list[Path]:
    """One figure per varied parameter (every varying metric against it) and one of histograms
    (drawn by :func:`aerialmanip.plots.sweep_figures`, the package's one matplotlib module)."""
    metrics = metric_names(rows, parameters)
    if not metrics:
        return []
    from ..plots import sweep_figures

    done = [row for row in rows if row.get("status") in ("completed", "diverged")]
    return sweep_figures(done, parameters, metrics, out, name)


def write_vehicle_flights(scenario_files: list[Path]) -> list[Path]:
    """Fly each exported vehicle's scenario file alone (the same flight as its sweep row) and
    write ``vehicle_K.mcap`` beside it (:func:`aerialmanip.export.write_mcap`)."""
    from ..export import write_mcap
    from ..scenarios.files import load_scenario_file
    from ..sim.simulator import Simulator

    paths = []
    for scenario_file in scenario_files:
        simulator = Simulator(load_scenario_file(scenario_file))
        paths.append(write_mcap(simulator.run(), Path(scenario_file).with_suffix(".mcap"), robot=simulator.robot))
    return paths
