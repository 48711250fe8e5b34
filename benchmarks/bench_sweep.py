"""Cost per vehicle-step of the sweep's batch engine, against ``pin.abaInParallel`` alone.

Both are measured in the same run, in interleaved rounds, on the same vehicles; the
medians' ratios are what to read (absolute times move 2-3x with machine load):

    python benchmarks/bench_sweep.py                 # N = 256 and 1000, one and two threads (~5 min)
    python benchmarks/bench_sweep.py --quick         # N = 256, one thread (~1 min)

The vehicles are payload-sweep's (arm-sweep under SE(3) + observers, control and joint
PD at 1 kHz on a 2 kHz plant, logged at 200 Hz), flown from t = 0 for ``--steps``
physics steps.  ``engine`` is the batch engine's whole loop as a sweep runs it (the lane
stepper: stack ticks, the joint PD's gravity pass, references, the plant through
aerialmanip.native, the integrator, the log with its truth, runaway checks, each run's
final sample, one kernel call per segment; set-up not timed).  ``aba`` is one
``pin.abaInParallel(threads, pool, Q, V, TAU, A)`` call over the N vehicles, the target's
unit: semi-implicit Euler needs one per step, RK4 four, so ``euler_ratio`` is engine /
aba and ``rk4_ratio`` is engine / (4 aba).  ``picked_up`` is the Euler engine once every
vehicle carries its own payload (a distinct plant model each), against the same aba.
``serial`` is a Simulator per vehicle (up to 16 of them), the serial engine, RK4.
The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import pinocchio as pin

from aerialmanip.sim.run import Run
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sweep.batch import BatchRun, Lane, cap_threads
from aerialmanip.sweep.spec import load_spec
from aerialmanip.sweep.vehicle import make_vehicles


def lanes(n: int, integrator: str, steps: int, picked_up: bool = False) -> list[Lane]:
    spec = load_spec("payload-sweep")
    base = dict(spec.base, sim={"integrator": integrator})
    if picked_up:  # the payloads attach at the first step: one plant model per vehicle
        base["events"] = [dict(base["events"][0], time=0.0)]
        spec = spec.replace(parameters=spec.parameters[:1])
    spec = spec.replace(vehicles=n, base=base)
    robots: dict = {}
    built = []
    for vehicle in make_vehicles(spec):
        scenario, robot = vehicle.build(robots=robots)
        scenario = scenario.replace(duration=steps * scenario.sim.dt)
        built.append(Lane(vehicle, Run(scenario, robot=robot)))
    return built


def engine_us(n: int, threads: int, integrator: str, steps: int, picked_up: bool = False) -> float:
    """Microseconds per vehicle-step of the batch engine's loop (set-up not timed)."""
    batch = BatchRun(lanes(n, integrator, steps, picked_up), threads)
    started = time.perf_counter()
    batch.run()
    return (time.perf_counter() - started) / (n * steps) * 1e6


def serial_us(n: int, steps: int) -> float:
    """Microseconds per vehicle-step of a Simulator per vehicle (the serial engine's loop), RK4."""
    simulators = [Simulator(lane.sim.scenario, robot=lane.sim.robot) for lane in lanes(min(n, 16), "rk4", steps)]
    started = time.perf_counter()
    for simulator in simulators:
        simulator.run()
    return (time.perf_counter() - started) / (len(simulators) * steps) * 1e6


def aba_us(n: int, threads: int, steps: int) -> float:
    """Microseconds per vehicle-step of abaInParallel alone on the same vehicles' state."""
    simulators = [lane.sim for lane in lanes(n, "euler", 1)]
    pool = pin.ModelPool(simulators[0].model, threads)
    Q = np.asfortranarray(np.column_stack([s.q for s in simulators]))
    V = np.asfortranarray(np.column_stack([s.v for s in simulators]))
    TAU = np.zeros_like(V, order="F")
    TAU[2] = 2.7 * 9.81  # hover thrust
    A = np.zeros_like(V, order="F")
    started = time.perf_counter()
    for _ in range(steps):
        pin.abaInParallel(threads, pool, Q, V, TAU, A)
    return (time.perf_counter() - started) / (n * steps) * 1e6


def measure(n: int, threads: int, rounds: int, steps: int) -> dict:
    cap_threads(threads)
    samples = {"aba": [], "engine_euler": [], "engine_rk4": [], "engine_picked_up": [], "serial_rk4": []}
    for _ in range(rounds):  # interleaved: load changes hit all alike
        samples["aba"].append(aba_us(n, threads, steps))
        samples["engine_euler"].append(engine_us(n, threads, "euler", steps))
        samples["engine_rk4"].append(engine_us(n, threads, "rk4", steps))
        samples["engine_picked_up"].append(engine_us(n, threads, "euler", steps, picked_up=True))
        samples["serial_rk4"].append(serial_us(n, steps))
    median = {key: statistics.median(values) for key, values in samples.items()}
    return {
        "vehicles": n, "threads": threads, "rounds": rounds, "steps_per_round": steps,
        "aba_us_per_vehicle_step": median["aba"],
        "engine_euler_us_per_vehicle_step": median["engine_euler"],
        "engine_rk4_us_per_vehicle_step": median["engine_rk4"],
        "engine_picked_up_us_per_vehicle_step": median["engine_picked_up"],
        "euler_ratio": median["engine_euler"] / median["aba"],
        "rk4_ratio": median["engine_rk4"] / (4.0 * median["aba"]),
        "picked_up_ratio": median["engine_picked_up"] / median["aba"],
        "serial_rk4_us_per_vehicle_step": median["serial_rk4"],
        "rk4_speedup_over_serial": median["serial_rk4"] / median["engine_rk4"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 256, one thread only")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=2000, help="physics steps per vehicle per round (1 s of flight)")
    args = parser.parse_args()
    cases = [(256, 1)] if args.quick else [(256, 1), (256, 2), (1000, 1), (1000, 2)]
    results = []
    for n, threads in cases:
        result = measure(n, threads, args.rounds, args.steps)
        results.append(result)
        print(f"N = {n:4d}, {threads} thread(s): abaInParallel {result['aba_us_per_vehicle_step']:.2f} us; "
              f"engine euler {result['engine_euler_us_per_vehicle_step']:.2f} us ({result['euler_ratio']:.2f}x one aba), "
              f"rk4 {result['engine_rk4_us_per_vehicle_step']:.2f} us ({result['rk4_ratio']:.2f}x four), "
              f"euler after the pick-ups {result['engine_picked_up_us_per_vehicle_step']:.2f} us "
              f"({result['picked_up_ratio']:.2f}x); a Simulator per vehicle (rk4) "
              f"{result['serial_rk4_us_per_vehicle_step']:.1f} us", flush=True)
    print(json.dumps({"benchmark": "bench_sweep", "results": results}))


if __name__ == "__main__":
    main()
