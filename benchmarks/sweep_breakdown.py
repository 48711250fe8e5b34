"""Where a batch engine step's time goes: each compiled call and Pinocchio call of the loop
wrapped and timed, per vehicle-step (payload-sweep's vehicles, N = 256, one thread).

    python benchmarks/sweep_breakdown.py            # Euler, 2000 steps
    python benchmarks/sweep_breakdown.py --rk4
    python benchmarks/sweep_breakdown.py --picked-up  # every vehicle its own payload (plant model)

A profile, not a ratio: the wrapping adds its own cost (about a microsecond per call,
spread over the N vehicles), and absolute times move with load; read the shares.  The
ratios to abaInParallel are bench_sweep.py's.  The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

import pinocchio as pin

sys.path.insert(0, str(Path(__file__).parent))
from bench_sweep import lanes  # noqa: E402

from aerialmanip.sweep import batch, kernels  # noqa: E402

SPENT: collections.Counter = collections.Counter()


def _timed(name: str, function):
    def timed(*args):
        started = time.perf_counter()
        result = function(*args)
        SPENT[name] += time.perf_counter() - started
        return result
    return timed


def _instrument() -> None:
    """Wrap every call of the loop that is not Python glue, where the batch engine looks it up
    (the compiled plant's calls are made at each regrouping: the wrapped makers time them)."""
    for name in ("batch_tick", "batch_arm_tick", "batch_euler_advance", "batch_gather",
                 "batch_scatter", "rk4_stage", "add_gusts"):
        setattr(batch, name, _timed(name, getattr(batch, name)))
    for name in ("log_sample", "runaways"):
        setattr(kernels, name, _timed(name, getattr(kernels, name)))
    batch.pin = type("TimedPinocchio", (), {
        "abaInParallel": staticmethod(_timed("abaInParallel", pin.abaInParallel)),
        "rneaInParallel": staticmethod(_timed("rneaInParallel (gravity)", pin.rneaInParallel)),
        "ModelPool": pin.ModelPool,
    })
    native = batch.native.BatchDynamics
    for name, label in (("aba", "aba (compiled loop)"), ("gravity", "gravity (compiled loop)")):
        make = getattr(native, name)
        setattr(native, name, lambda self, *args, make=make, label=label: _timed(label, make(self, *args)))
    complete = batch.BatchRun._complete
    batch.BatchRun._complete = lambda self, k: _timed("final samples", complete)(self, k)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rk4", action="store_true", help="the RK4 form instead of semi-implicit Euler")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--picked-up", action="store_true", help="every vehicle carrying its own payload from t = 0")
    args = parser.parse_args()
    integrator, n = ("rk4" if args.rk4 else "euler"), 256
    _instrument()
    batch.BatchRun(lanes(n, integrator, 50), 1).run()  # compile and warm up
    SPENT.clear()
    run = batch.BatchRun(lanes(n, integrator, args.steps, picked_up=args.picked_up), 1)
    started = time.perf_counter()
    run.run()
    wall = time.perf_counter() - started
    per_step = 1e6 / (n * args.steps)
    parts = {name: seconds * per_step for name, seconds in SPENT.most_common()}
    parts["Python (the rest)"] = (wall - sum(SPENT.values())) * per_step
    print(f"{integrator}, N = {n}, {args.steps} steps: {wall * per_step:.2f} us per vehicle-step")
    for name, us in parts.items():
        print(f"  {name:28s} {us:.3f} us")
    print(json.dumps({"benchmark": "sweep_breakdown", "integrator": integrator, "us_per_vehicle_step": wall * per_step,
                      "parts_us": parts}))


if __name__ == "__main__":
    main()
