"""Cost per vehicle-step of the sweep's batch engine, against ``pin.abaInParallel`` alone.

Both are measured in the same run, in interleaved rounds, on the same vehicles; the
medians' ratio is what to read (absolute times move 2-3x with machine load):

    python benchmarks/bench_sweep.py                 # N = 256 one thread, two threads, N = 1000 (~2-5 min)
    python benchmarks/bench_sweep.py --quick         # N = 256 one thread only

The vehicles are payload-sweep's (arm-sweep under SE(3) + observers), stepped from
t = 0 (before their pick-ups: one model, one ModelPool).  ``engine`` is the batch
engine's full step (control stacks through the Python contract, references, the
plant through abaInParallel, the integrator, logging); ``aba`` is one
``pin.abaInParallel(threads, pool, Q, V, TAU)`` call over the N vehicles; ``serial``
is a Simulator per vehicle (up to 16 of them), the serial engine.  The RK4
form calls abaInParallel four times a step, Euler once.  The last line printed is
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import pinocchio as pin

from aerialmanip.sweep.batch import BatchRun, _Lane, cap_threads
from aerialmanip.sweep.spec import load_spec
from aerialmanip.sweep.vehicle import make_vehicles
from aerialmanip.sim.simulator import Simulator


def lanes(n: int, integrator: str, steps: int) -> list[_Lane]:
    spec = load_spec("payload-sweep")
    spec = spec.replace(vehicles=n, base=dict(spec.base, sim={"integrator": integrator}))
    robots: dict = {}
    built = []
    for vehicle in make_vehicles(spec):
        scenario, robot = vehicle.build(robots=robots)
        scenario = scenario.replace(duration=steps * scenario.sim.dt)
        built.append(_Lane(vehicle, Simulator(scenario, robot=robot), robot_key=scenario.robot))
    return built


def engine_us(n: int, threads: int, integrator: str, steps: int) -> float:
    """Microseconds per vehicle-step of the batch engine's loop (setup not timed)."""
    batch = BatchRun(lanes(n, integrator, steps), threads)
    started = time.perf_counter()
    batch.run()
    return (time.perf_counter() - started) / (n * steps) * 1e6


def serial_us(n: int, steps: int) -> float:
    """Microseconds per vehicle-step of a Simulator per vehicle (the serial engine's loop), RK4."""
    simulators = [lane.sim for lane in lanes(min(n, 16), "rk4", steps)]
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
    started = time.perf_counter()
    for _ in range(steps):
        pin.abaInParallel(threads, pool, Q, V, TAU)
    return (time.perf_counter() - started) / (n * steps) * 1e6


def measure(n: int, threads: int, rounds: int, steps: int) -> dict:
    cap_threads(threads)
    samples = {"aba": [], "engine_euler": [], "engine_rk4": [], "serial_rk4": []}
    for _ in range(rounds):  # interleaved: load changes hit all three alike
        samples["aba"].append(aba_us(n, threads, 20 * steps))
        samples["engine_euler"].append(engine_us(n, threads, "euler", steps))
        samples["engine_rk4"].append(engine_us(n, threads, "rk4", steps))
        samples["serial_rk4"].append(serial_us(n, steps))
    median = {key: statistics.median(values) for key, values in samples.items()}
    return {
        "vehicles": n, "threads": threads, "rounds": rounds, "steps_per_round": steps,
        "aba_us_per_vehicle_step": median["aba"],
        "engine_euler_us_per_vehicle_step": median["engine_euler"],
        "engine_rk4_us_per_vehicle_step": median["engine_rk4"],
        "euler_ratio_to_aba": median["engine_euler"] / median["aba"],
        "rk4_ratio_to_aba": median["engine_rk4"] / median["aba"],
        "serial_rk4_us_per_vehicle_step": median["serial_rk4"],
        "rk4_ratio_to_serial": median["engine_rk4"] / median["serial_rk4"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 256, one thread only")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=10, help="physics steps of the engine per round")
    args = parser.parse_args()
    cases = [(256, 1)] if args.quick else [(256, 1), (256, 2), (1000, 1), (1000, 2)]
    results = []
    for n, threads in cases:
        result = measure(n, threads, args.rounds, args.steps)
        results.append(result)
        print(f"N = {n:4d}, {threads} thread(s): abaInParallel {result['aba_us_per_vehicle_step']:.2f} us, "
              f"engine euler {result['engine_euler_us_per_vehicle_step']:.1f} us ({result['euler_ratio_to_aba']:.1f}x), "
              f"rk4 {result['engine_rk4_us_per_vehicle_step']:.1f} us ({result['rk4_ratio_to_aba']:.1f}x); "
              f"a Simulator per vehicle (rk4) {result['serial_rk4_us_per_vehicle_step']:.1f} us per vehicle-step",
              flush=True)
    print(json.dumps({"benchmark": "bench_sweep", "results": results}))


if __name__ == "__main__":
    main()
