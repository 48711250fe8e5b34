"""What a sweep writes: ``sweep.csv``, ``sweep.json`` and figures (matplotlib imported lazily)."""

from __future__ import annotations

import csv
import json
import math
import re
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


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")


def save_figures(rows: list[dict], parameters: list[str], out: Path, name: str) -> list[Path]:
    """One figure per varied parameter (every varying metric against it) and one of histograms."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = metric_names(rows, parameters)
    if not metrics:
        return []
    done = [row for row in rows if row.get("status") in ("completed", "diverged")]
    diverged = [row.get("status") == "diverged" for row in done]
    files = []
    ncols = min(4, len(metrics))
    nrows = math.ceil(len(metrics) / ncols)
    for parameter in parameters:
        fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows), squeeze=False)
        x = [row[parameter] for row in done]
        for ax, metric in zip(axes.flat, metrics):
            y = [row[metric] for row in done]
            ax.scatter(x, y, s=6, c=["tab:red" if d else "tab:blue" for d in diverged])
            ax.set_title(metric, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.locator_params(nbins=4)  # fewer ticks: drawing them is most of a figure's cost
            ax.set_xlabel(parameter, fontsize=7)
        for ax in list(axes.flat)[len(metrics):]:
            ax.axis("off")
        fig.suptitle(f"{name}: metrics against {parameter} ({len(done)} vehicles; red: diverged)", fontsize=10)
        fig.subplots_adjust(hspace=0.7, wspace=0.35, top=1 - 0.6 / (2.4 * nrows), bottom=0.4 / (2.4 * nrows))  # tight_layout costs seconds
        files.append(out / f"sweep_vs_{_slug(parameter)}.png")
        fig.savefig(files[-1], dpi=90)
        plt.close(fig)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows), squeeze=False)
    for ax, metric in zip(axes.flat, metrics):
        ax.hist([row[metric] for row in done], bins=min(30, max(5, len(done) // 4)), color="tab:blue")
        ax.set_title(metric, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.locator_params(nbins=4)
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    fig.suptitle(f"{name}: distributions over {len(done)} vehicles", fontsize=10)
    fig.subplots_adjust(hspace=0.6, wspace=0.35, top=1 - 0.6 / (2.4 * nrows), bottom=0.3 / (2.4 * nrows))
    files.append(out / "sweep_histograms.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)
    return files
