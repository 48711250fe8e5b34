"""What flying on sensors costs: thesis-4.1 with sensing truth, mocap and GNSS, in one run.

    python benchmarks/bench_sensing.py          # ~20 s

Prints each configuration's wall time (best of three) and its ratio to the truth run
measured in the same process, so the ratio holds on any machine.
"""

from __future__ import annotations

import argparse
import sys
import time

from aerialmanip import scenarios
from aerialmanip.sensing import SensingConfig, preset
from aerialmanip.sim.simulator import Simulator


def wall_time(sensing: SensingConfig, duration: float, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        simulator = Simulator(scenarios.get("thesis-4.1").replace(duration=duration, sensing=sensing))
        started = time.perf_counter()
        simulator.run()
        best = min(best, time.perf_counter() - started)
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated s per run (default 2)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    truth = wall_time(SensingConfig(), args.duration, args.repeats)
    print(f"truth   {truth:6.3f} s  (1.00x)")
    for name in ("mocap", "gnss"):
        seconds = wall_time(preset(name), args.duration, args.repeats)
        print(f"{name:7s} {seconds:6.3f} s  ({seconds / truth:.2f}x truth)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
