"""The regression cases: every built-in scenario in each form and stack, recorded before
the control stack was compiled (issue 8), so that the compiled layer can be held to them.

``python -m tests.regression.cases`` (from the repository root) rewrites the fixtures;
only do that for a deliberate change of numbers, and say why in the commit.
"""

from __future__ import annotations

import sys
from pathlib import Path

FIXTURES = Path(__file__).with_name("fixtures")

# name: (scenario, literal, overrides).  Literal forms take 2.8 M physics steps.
CASES = {
    "thesis-4.1": ("thesis-4.1", False, {}),
    "thesis-4.1-literal": ("thesis-4.1", True, {}),
    "thesis-4.1-se3": ("thesis-4.1", False, {"controller": "se3"}),
    "thesis-4.1-literal-se3": ("thesis-4.1", True, {"controller": "se3"}),
    "thesis-4.2": ("thesis-4.2", False, {}),
    "thesis-4.2-literal": ("thesis-4.2", True, {}),
    "thesis-4.2-se3": ("thesis-4.2", False, {"controller": "se3"}),
    "thesis-4.2-literal-se3": ("thesis-4.2", True, {"controller": "se3"}),
    "arm-sweep": ("arm-sweep", False, {}),
    "arm-sweep-none": ("arm-sweep", False, {"compensation": "none"}),
    "arm-sweep-model": ("arm-sweep", False, {"compensation": "model"}),
    "arm-sweep-thesis": ("arm-sweep", False, {"controller": "thesis"}),
    "figure8-grasp": ("figure8-grasp", False, {}),
    "thesis-4.1-euler": ("thesis-4.1", False, {"integrator": "euler"}),
    "arm-sweep-gust": ("arm-sweep", False, {"gust": True}),
    "arm-sweep-borinot": ("arm-sweep", False, {"robot": "borinot"}),
}


def scenario(name: str):
    """The scenario of case ``name``."""
    from aerialmanip.runner import scenario_from_arguments
    from aerialmanip.sim.scenario import Gust

    source, literal, overrides = CASES[name]
    overrides = dict(overrides)
    gust = overrides.pop("gust", False)
    result = scenario_from_arguments(source, literal=literal, **overrides)
    if gust:  # a gust between control ticks, on a turning body, world-frame force
        gusts = (Gust(start=2.0, end=6.0, force_W=(1.5, -1.0, 0.5), torque_B=(0.02, -0.01, 0.03)),)
        result = result.replace(events=tuple(result.events) + gusts)
    return result


def run(name: str):
    from aerialmanip.sim.simulator import Simulator

    return Simulator(scenario(name)).run()


def record(name: str) -> Path:
    result = run(name)
    result.meta["wall_time"] = 0.0  # not a number to compare
    return result.save(FIXTURES / f"{name}.npz")


if __name__ == "__main__":
    from concurrent.futures import ProcessPoolExecutor

    names = sys.argv[1:] or list(CASES)
    FIXTURES.mkdir(exist_ok=True)
    with ProcessPoolExecutor(2) as pool:
        for path in pool.map(record, names):
            print("wrote", path, flush=True)
