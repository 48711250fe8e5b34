"""``aerialmanip sweep``: its parser and runner (cli.py adds the parser and nothing else).

A script does the same with :func:`run_sweep`.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

from ..errors import ConfigError
from ..inputs import check_out_dir, safe_name
from .engines import ENGINES, run_vehicles
from .output import save_figures, write_csv, write_json
from .spec import BUILT_INS, SweepSpec, load_spec
from .vehicle import make_vehicles


OUTPUT_FILES = ("sweep.csv", "sweep.json", "sweep_*.png")
"""What :func:`run_sweep` writes into its output folder (names and glob patterns)."""
EXPORT_FILES = ("vehicle_*.json", "vehicle_*.mcap", "robot-*.urdf")
"""What ``--export`` writes (with ``--mcap`` its flights; a changed robot's URDF is named by its content's hash)."""


def add_parser(commands) -> None:
    """Add the ``sweep`` subcommand to the command line's subparsers."""
    sweep = commands.add_parser(
        "sweep",
        help="run N vehicles of a scenario with varied parameters; write sweep.csv, sweep.json and figures",
        description="Run a sweep: a built-in (" + ", ".join(BUILT_INS) + ") or a .toml/.yaml/.json spec that varies "
        "scalars of a scenario over a grid or seeded distributions. Writes DIR/sweep.csv (a row per vehicle: its "
        "parameters and the summary metrics of 'simulate'), DIR/sweep.json and DIR/sweep_*.png. A diverging vehicle "
        "is marked diverged; the others go on. Exit code 0 when the sweep ran, 2 on bad input.",
    )
    sweep.add_argument("spec", help="a built-in sweep name or a spec file")
    sweep.add_argument("--out", metavar="DIR", help="output folder (default: results/sweep-<name>)")
    sweep.add_argument("--vehicles", type=int, metavar="N", help="number of vehicles (default: the spec's)")
    sweep.add_argument("--duration", type=float, metavar="S", help="simulated time of every vehicle, s (default: the scenario's)")
    sweep.add_argument("--threads", type=int, default=1, metavar="T", help="threads for the plant's Pinocchio calls (and numba) per process (default 1)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="tcp://HOST:8786 of a running Dask scheduler, or local:W for W local workers")
    sweep.add_argument("--chunk-size", type=int, metavar="C", help="vehicles per Dask task (default: about 4 tasks per worker)")
    sweep.add_argument("--engine", choices=ENGINES, default="batch", help="batch (all vehicles in lock-step, default) or serial (a Simulator per vehicle)")
    sweep.add_argument("--export", metavar="K", action="append", type=int,
                       help="write vehicle K's scenario file to DIR/vehicle_K.json (rerun it with 'aerialmanip simulate') and stop; repeatable")
    sweep.add_argument("--mcap", action="store_true", help="with --export: also fly each exported vehicle and write DIR/vehicle_K.mcap (docs/export.md)")
    sweep.add_argument("--no-plots", action="store_true", help="skip the figures")
    sweep.add_argument("--quiet", action="store_true", help="no progress on stderr")
    sweep.set_defaults(run=run_command)


def run_command(args) -> int:
    spec = load_spec(args.spec)
    if args.duration is not None:
        spec = spec.replace(duration=args.duration)
    if args.vehicles is not None:
        spec = spec.replace(vehicles=args.vehicles)
    out = Path(args.out) if args.out else Path("results") / safe_name(f"sweep-{spec.name}")  # the name is not a path
    if args.mcap and not args.export:
        raise ConfigError("--mcap writes the flights of exported vehicles: add --export K")
    if args.export:
        if args.mcap:
            from ..export.mcap_file import require_mcap

            require_mcap()
        paths = export_vehicles(spec, args.export, out)
        for path in paths:
            print(f"wrote {path}: rerun it alone with 'aerialmanip simulate {path}'")
        if args.mcap:
            from .output import write_vehicle_flights

            for path in write_vehicle_flights(paths):
                print(f"wrote {path}")
        return 0
    progress = None if args.quiet else _Progress(spec.name)
    record = run_sweep(spec, out, threads=args.threads, scheduler=args.scheduler, engine=args.engine,
                       chunk_size=args.chunk_size, plots=not args.no_plots, progress=progress)
    counts = ", ".join(f"{n} {status}" for status, n in record["status_counts"].items())
    print(f"{spec.name}: {record['vehicles']} vehicles ({counts}) in {record['wall_time_s']:.1f} s, "
          f"{record['vehicle_steps_per_second']:.3g} vehicle-steps/s; wrote {out / 'sweep.csv'}")
    return 0


def export_vehicles(spec: SweepSpec, indices: list[int], out: Path) -> list[Path]:
    """Write each vehicle's scenario file (and its URDF if the sweep changes the robot) into ``out``."""
    from ..scenarios.files import write_scenario_file

    count = spec.count()
    for k in indices:
        if not 0 <= k < count:
            raise ConfigError(f"--export {k}: the sweep has vehicles 0 to {count - 1}")
    check_out_dir(out, EXPORT_FILES)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for vehicle in make_vehicles(spec, count, indices=indices):
        scenario, _ = vehicle.build(urdf_dir=out.resolve())  # a changed robot: its URDF beside the file, by absolute path
        paths.append(write_scenario_file(scenario.replace(name=f"{spec.name}-vehicle-{vehicle.index}"), out / f"vehicle_{vehicle.index}.json"))
    return paths


def run_sweep(spec: SweepSpec, out, threads: int = 1, scheduler: str | None = None, engine: str = "batch",
              chunk_size: int | None = None, plots: bool = True, progress=None) -> dict:
    """Run every vehicle of ``spec``; write sweep.csv, sweep.json (returned) and figures into ``out``."""
    if threads < 1:
        raise ConfigError(f"--threads must be at least 1, got {threads}")
    if chunk_size is not None and chunk_size < 1:
        raise ConfigError(f"--chunk-size must be at least 1, got {chunk_size}")
    if scheduler is not None:
        from .distributed import parse_scheduler

        parse_scheduler(scheduler)  # before the vehicles are built
    out = Path(out)
    check_out_dir(out, OUTPUT_FILES)  # before the run: a sweep must not be lost to a bad --out
    vehicles = make_vehicles(spec)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    if scheduler is None:
        rows = run_vehicles(vehicles, threads=threads, engine=engine, progress=progress)
    else:
        from .distributed import run_on_cluster

        rows = run_on_cluster(scheduler, vehicles, engine=engine, threads=threads, chunk_size=chunk_size, progress=progress)
    wall = time.perf_counter() - started
    if hasattr(progress, "end"):
        progress.end()
    parameters = [p.path for p in spec.parameters]
    steps = sum(int(row.get("steps", 0) or 0) for row in rows)
    record = {
        "sweep": spec.name,
        "description": spec.description,
        "scenario": spec.scenario,
        "parameters": parameters,
        "seed": spec.seed,
        "vehicles": len(vehicles),
        "threads": threads,
        "engine": engine,
        "scheduler": scheduler or "in-process",
        "wall_time_s": wall,
        "vehicle_steps": steps,
        "vehicle_steps_per_second": steps / wall if wall > 0 else None,
        "status_counts": dict(Counter(row["status"] for row in rows)),
        "per_vehicle": [{key: row.get(key) for key in ("vehicle", "status", "message")} for row in rows],
    }
    files = [write_csv(rows, out / "sweep.csv"), write_json(record, out / "sweep.json")]
    if plots:
        files += save_figures(rows, parameters, out, spec.name)
    record["files"] = [str(f) for f in files]
    return record


class _Progress:
    """One line on stderr, rewritten in place: 'sweep NAME: 42%'."""

    def __init__(self, name: str):
        self.name, self.last = name, -1

    def __call__(self, done: int, total: int) -> None:
        percent = int(100 * done / max(total, 1))
        if percent != self.last:
            self.last = percent
            print(f"\rsweep {self.name}: {percent:3d}%", end="", file=sys.stderr, flush=True)

    def end(self) -> None:
        print(file=sys.stderr, flush=True)
