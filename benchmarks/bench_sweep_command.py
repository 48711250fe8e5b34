"""A whole sweep as users run it, end to end, against ``pin.abaInParallel`` timed in the same run.

    python benchmarks/bench_sweep_command.py            # payload-sweep, 2 rounds (~3 min idle)
    python benchmarks/bench_sweep_command.py --rounds 3 --spec gust-sweep

Each round (interleaved, medians over rounds) times, on payload-sweep's 256 vehicles:

``aba``      one ``pin.abaInParallel`` call over the 256 vehicles' states, one thread, per
             vehicle (``benchmarks/bench_sweep.py``'s baseline); RK4 needs four a step.
``sweep_1``  ``aerialmanip sweep SPEC --threads 1``: its ``sweep.json`` wall time (making the
             vehicles, flying them, their summaries) per vehicle-step.
``sweep_2``  the same with ``--threads 2``.

Printed: ``sweep_1 / (4 aba)`` (the goal: <= 1.3) and the speed-up ``sweep_1 / sweep_2``
(the goal: >= 1.7 on two cores).  The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bench_sweep import aba_us  # noqa: E402

from aerialmanip.sweep.batch import cap_threads  # noqa: E402


def sweep_us(spec: str, threads: int) -> float:
    """Microseconds per vehicle-step of ``aerialmanip sweep SPEC --threads T``, from its sweep.json."""
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "aerialmanip.cli", "sweep", spec, "--threads", str(threads), "--out", out, "--quiet"]
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        summary = json.loads((Path(out) / "sweep.json").read_text())
    return summary["wall_time_s"] / summary["vehicle_steps"] * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spec", default="payload-sweep")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    cap_threads(1)
    samples = {"aba": [], "sweep_1": [], "sweep_2": []}
    for _ in range(args.rounds):
        samples["aba"].append(aba_us(256, 1, 2000))
        samples["sweep_1"].append(sweep_us(args.spec, 1))
        samples["sweep_2"].append(sweep_us(args.spec, 2))
    median = {key: statistics.median(values) for key, values in samples.items()}
    result = {"benchmark": "bench_sweep_command", "spec": args.spec, "rounds": args.rounds, "samples_us": samples,
              "aba_us_per_vehicle_step": median["aba"], "sweep_1_us_per_vehicle_step": median["sweep_1"],
              "sweep_2_us_per_vehicle_step": median["sweep_2"],
              "ratio_to_four_aba": median["sweep_1"] / (4 * median["aba"]),
              "speedup_1_to_2_threads": median["sweep_1"] / median["sweep_2"]}
    print(f"{args.spec}: abaInParallel {median['aba']:.2f} us; sweep --threads 1 {median['sweep_1']:.2f} us per "
          f"vehicle-step ({result['ratio_to_four_aba']:.2f}x four aba); --threads 2 {median['sweep_2']:.2f} us "
          f"({result['speedup_1_to_2_threads']:.2f}x faster)", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
