"""How long writing a flight's MCAP file takes, and how big it is: a 60 s flight of thesis-4.1.

    python benchmarks/bench_mcap.py                   # truth: ~30 s of simulation, then the export
    python benchmarks/bench_mcap.py --sensing mocap   # with /imu, /fix and /estimate/odom (1 kHz)

Simulates once (not timed), then writes the file ``--repeats`` times and prints the best
wall time, the size and the message count.  The summary is given, as ``simulate --mcap``
and ``export`` (which reads summary.json) give it; computing it is timed apart.  The goal
is under 2 s for the truth flight.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from aerialmanip.export import write_mcap
from aerialmanip.export.mcap_file import flight_summary
from aerialmanip.runner import scenario_from_arguments
from aerialmanip.sim.simulator import Simulator
from aerialmanip.viz.scene import robot_for_result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="thesis-4.1")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated s (default 60)")
    parser.add_argument("--sensing", choices=("truth", "mocap", "gnss"), default="truth")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    scenario = scenario_from_arguments(args.scenario, duration=args.duration, sensing=args.sensing)
    simulator = Simulator(scenario)
    result = simulator.run()
    robot = robot_for_result(result)
    started = time.perf_counter()
    summary = flight_summary(result)
    summary_time = time.perf_counter() - started
    print(f"{scenario.name}, {args.duration:g} s, sensing {args.sensing}: {len(result)} samples "
          f"({result.meta['status']})")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "flight.mcap"
        best = float("inf")
        for _ in range(args.repeats):
            started = time.perf_counter()
            write_mcap(result, path, robot=robot, summary=summary)
            best = min(best, time.perf_counter() - started)
        size = path.stat().st_size
        from mcap.reader import make_reader

        with open(path, "rb") as stream:
            statistics = make_reader(stream).get_summary().statistics
    print(f"write_mcap: {best:.3f} s (best of {args.repeats}), {size / 1e6:.2f} MB, "
          f"{statistics.message_count} messages on {statistics.channel_count} channels")
    print(f"(the summary itself, when not given: {summary_time:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
