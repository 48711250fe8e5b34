"""Cost of one closed-loop simulation step, against a bare ``pin.aba`` + ``pin.integrate`` loop.

Both are measured in the same run on the same model, so the ratio holds on any machine:

    python benchmarks/bench_step.py            # ~20 s
    python benchmarks/bench_step.py --literal  # also times thesis-4.1 --literal end to end (~1 min)

The closed-loop step is the simulator's own loop with control at every physics step
(observers, thrust and angular-velocity controllers, joint PD, rotor allocation,
references) and logging every 100 steps, semi-implicit Euler: thesis-4.1's arm routine
at dt = 1e-4 s.  The bare loop is semi-implicit Euler with ``pin.aba`` and
``pin.integrate`` and nothing else.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pinocchio as pin

import aerialmanip
from aerialmanip import scenarios
from aerialmanip.sim.simulator import Simulator


def bare_loop_us(robot, steps: int, dt: float = 1e-4) -> float:
    """Microseconds per step of aba + semi-implicit Euler + integrate, hover thrust."""
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(p_WB=[0, 0, 3], q_arm=[0.3, 0.2])
    v = np.zeros(robot.nv)
    tau = np.zeros(robot.nv)
    tau[2] = robot.total_mass * 9.81
    started = time.perf_counter()
    for _ in range(steps):
        a = pin.aba(model, data, q, v, tau)
        v = v + a * dt
        q = pin.integrate(model, q, v * dt)
    return (time.perf_counter() - started) / steps * 1e6


def closed_loop_us(duration: float, integrator: str = "euler", control_every_step: bool = True) -> tuple[float, int]:
    """Microseconds per physics step of the simulator on thesis-4.1 (from t = 3.5 s: the arm moves)."""
    scenario = scenarios.get("thesis-4.1")
    dt = 1e-4
    sim = {"dt": dt, "control_dt": dt if control_every_step else 1e-3, "joint_control_dt": dt if control_every_step else 1e-3,
           "log_dt": 100 * dt, "integrator": integrator}
    simulator = Simulator(scenario.replace(sim=sim))
    simulator.run(until=3.5)
    start_step, started = simulator.step_index, time.perf_counter()
    simulator.run(until=3.5 + duration)
    steps = simulator.step_index - start_step
    return (time.perf_counter() - started) / steps * 1e6, steps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200_000, help="steps of the bare loop")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds of the closed loop (at dt = 1e-4)")
    parser.add_argument("--literal", action="store_true", help="also time thesis-4.1 --literal end to end")
    args = parser.parse_args(argv)
    robot = aerialmanip.load()
    bare = min(bare_loop_us(robot, args.steps) for _ in range(3))
    closed, steps = closed_loop_us(args.duration)
    rk4_default, _ = closed_loop_us(min(args.duration, 2.0), integrator="rk4", control_every_step=False)
    print(f"bare aba + integrate loop:          {bare:7.2f} us/step  (baseline, {args.steps} steps, best of 3)")
    print(f"closed-loop step, control each step: {closed:7.2f} us/step  ratio {closed / bare:5.2f}x  ({steps} steps, Euler)")
    print(f"default rates (RK4, 1 kHz control):  {rk4_default:7.2f} us/step  ratio {rk4_default / bare:5.2f}x  (per physics step)")
    if args.literal:
        started = time.perf_counter()
        result = Simulator(scenarios.get("thesis-4.1", literal=True)).run()
        wall = time.perf_counter() - started
        print(f"thesis-4.1 --literal end to end:     {wall:7.1f} s for {result.meta['steps']:,} physics steps ({result.status.value})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
