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


def run(name: str, lift: float = 0.0):
    """Run case ``name``; ``lift`` (m) raises the initial position (the chaos probe)."""
    import dataclasses

    from aerialmanip.sim.simulator import Simulator

    chosen = scenario(name)
    if lift:
        x, y, z = chosen.initial.p_WB
        chosen = chosen.replace(initial=dataclasses.replace(chosen.initial, p_WB=(x, y, z + lift)))
    return Simulator(chosen).run()


CHAOS_LIFT = 1e-12
"""m: the initial-altitude perturbation whose effect bounds what the literal form can reproduce."""
CHAOS_FLOOR = FIXTURES / "chaos_floor.json"


def chaos_floor(name: str) -> dict:
    """Per channel, the largest difference (relative to the channel's largest magnitude)
    between a run of case ``name`` and the same run lifted by CHAOS_LIFT."""
    import numpy as np

    base, lifted = run(name), run(name, lift=CHAOS_LIFT)
    floor = {}
    for key, value in base.channels.items():
        if value.dtype == bool:
            continue
        scale = float(np.max(np.abs(value), initial=0.0)) or 1.0
        floor[key] = float(np.max(np.abs(lifted.channels[key] - value), initial=0.0)) / scale
    return floor


def record(name: str) -> Path:
    result = run(name)
    result.meta["wall_time"] = 0.0  # not a number to compare
    return result.save(FIXTURES / f"{name}.npz")


if __name__ == "__main__":
    import json
    from concurrent.futures import ProcessPoolExecutor

    if sys.argv[1:2] == ["--chaos"]:  # python -m tests.regression.cases --chaos NAME...
        names = sys.argv[2:]
        with ProcessPoolExecutor(2) as pool:
            floors = dict(zip(names, pool.map(chaos_floor, names)))
        known = json.loads(CHAOS_FLOOR.read_text()) if CHAOS_FLOOR.exists() else {}
        CHAOS_FLOOR.write_text(json.dumps({**known, **floors}, indent=1, sort_keys=True) + "\n")
        print("wrote", CHAOS_FLOOR)
        sys.exit(0)
    names = sys.argv[1:] or list(CASES)
    FIXTURES.mkdir(exist_ok=True)
    with ProcessPoolExecutor(2) as pool:
        for path in pool.map(record, names):
            print("wrote", path, flush=True)
