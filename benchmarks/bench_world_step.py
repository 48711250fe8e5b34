"""Cost of a vehicle's step in a world (issue 20, section 5), against the empty-world step, same run.

    python benchmarks/bench_world_step.py            # ~2 min: microseconds per physics step, ratios

Interleaved rounds (empty, case, empty, case, ...), medians; the last line is one JSON object.
Each round advances a Simulator (already stepped 0.2 s, compiled code loaded) by ``--steps``
physics steps of dt = 0.5 ms, control at 1 kHz, the SE(3) stack with observers hovering.
Absolute times move with the machine's load: read the ratios.

``empty``          the default form in empty space: RK4, the one-lane compiled stepper (the baseline)
``empty_contract`` the same in empty space through the contract stepper with semi-implicit Euler,
                   the stepper and integrator a world run uses (what the world adds beyond them)
``air``            a world with the ground, the vehicle 1.5 m above it: detection only
``ground``         the vehicle standing on its four feet on the ground (4 contact points)
``five``           standing on the ground, five objects resting around it (3 boxes, a sphere,
                   a standing cylinder: 4 + 21 points)
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from bench_step import interleaved  # run from benchmarks/ or as python benchmarks/bench_world_step.py

import aerialmanip
from aerialmanip.scenarios.world import STANDING_HEIGHT, STOWED, WORLD_SIM
from aerialmanip.sim.scenario import InitialState, References, Scenario, SimConfig
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.steppers import ContractStepper
from aerialmanip.trajectories import Constant
from aerialmanip.world import World, WorldObject


def _box(name, x, y):
    return WorldObject(name, "box", size=(0.2, 0.2, 0.2), p_W=(x, y, 0.1), mass=1.0)


FIVE = (_box("a", 0.6, 0.0), _box("b", -0.6, 0.0), _box("c", 0.0, 0.6),
        WorldObject("ball", "sphere", radius=0.1, p_W=(0.0, -0.6, 0.1), mass=1.0),
        WorldObject("can", "cylinder", radius=0.05, length=0.3, p_W=(0.6, 0.6, 0.15), mass=1.0))


def scenario(case: str) -> Scenario:
    standing = case in ("ground", "five")
    z = STANDING_HEIGHT if standing else 1.5
    world = {"empty": None, "empty_contract": None, "air": World(), "ground": World(), "five": World(objects=FIVE)}[case]
    sim = SimConfig(dt=5e-4, control_dt=1e-3, log_dt=5e-3, integrator="rk4") if case == "empty" else WORLD_SIM
    return Scenario(name=f"bench-{case}", duration=1e4, references=References(position=Constant((0.0, 0.0, z)),
                    arm=Constant(STOWED)), initial=InitialState(p_WB=(0.0, 0.0, z), q_arm=STOWED), controller="se3",
                    sim=sim, world=world)


def prepared(case: str, robot) -> Simulator:
    sim = Simulator(scenario(case), robot=robot)
    if case == "empty_contract":
        sim.stepper = ContractStepper()
    sim.advance_to(0.2)  # settled on its feet; compiled code loaded
    return sim


def step_us(sim: Simulator, steps: int) -> float:
    start = sim.step_index
    started = time.perf_counter()
    sim.advance_to((start + steps) * sim.config.dt)
    return (time.perf_counter() - started) / (sim.step_index - start) * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=2000, help="physics steps per round of a world case")
    args = parser.parse_args(argv)
    robot = aerialmanip.load()
    baseline = prepared("empty", robot)
    report = {}
    for case in ("empty_contract", "air", "ground", "five"):
        sim = prepared(case, robot)
        base, ours = interleaved(lambda: step_us(baseline, 20 * args.steps), lambda: step_us(sim, args.steps), args.rounds)
        points = len(sim.world.last_contacts.pairs) if sim.world is not None else 0
        report[case] = {"empty_us": round(base, 2), "step_us": round(ours, 1), "ratio": round(ours / base, 1), "points": points}
        print(f"{case:15s} {ours:8.1f} us/step  empty {base:5.2f} us  ratio {ours / base:6.1f}x  {points} points",
              file=sys.stderr)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
