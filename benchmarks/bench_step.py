"""Cost of a closed-loop simulation step against bare Pinocchio loops timed in the same run.

    python benchmarks/bench_step.py             # ~30 s: the two per-step ratios
    python benchmarks/bench_step.py --literal   # also thesis-4.1 --literal end to end

Interleaved rounds (baseline, closed loop, baseline, ...), medians; the last line is
one JSON object.  What is compared:

``euler``      the simulator with control at EVERY physics step (observers, thesis
               controllers, joint PD, rotor allocation, references, a log sample every
               100 steps), semi-implicit Euler at dt = 1e-4 s, against a bare Python
               loop of ``pin.aba`` + ``v + a dt`` + ``pin.integrate``.
``rk4``        the default form (thesis-4.1: RK4 at 0.5 ms, control at 1 kHz) against a
               bare Python RK4 loop: four ``pin.aba`` and the chart's
               ``pin.integrate`` / ``exp6`` / ``Jlog6`` per step, numpy glue, no control.
``literal``    ``thesis-4.1 --literal`` (2.8 M steps) wall time against its step count
               times the bare Euler step measured around it.
Targets (issue 8): each ratio <= 1.5.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np
import pinocchio as pin

import aerialmanip
from aerialmanip import scenarios
from aerialmanip.sim.simulator import Simulator


def _hover(robot):
    """Near hover, moving (the chart maps take their general branch, as in flight)."""
    q = robot.configuration(p_WB=[0, 0, 3], q_arm=[0.3, 0.2])
    v = np.full(robot.nv, 0.1)
    tau = np.zeros(robot.nv)
    tau[2] = robot.total_mass * 9.81
    return q, v, tau


def bare_euler_us(robot, steps: int, dt: float = 1e-4) -> float:
    """Microseconds per step of aba + semi-implicit Euler + integrate, hover thrust."""
    model, data = robot.model, robot.model.createData()
    q, v, tau = _hover(robot)
    started = time.perf_counter()
    for _ in range(steps):
        a = pin.aba(model, data, q, v, tau)
        v = v + a * dt
        q = pin.integrate(model, q, v * dt)
    return (time.perf_counter() - started) / steps * 1e6


def bare_rk4_us(robot, steps: int, dt: float = 5e-4) -> float:
    """Microseconds per step of a plain Python RK4 in the exponential chart (numpy glue)."""
    model, data = robot.model, robot.model.createData()
    q, v, tau = _hover(robot)

    def rate(theta, velocity):
        out = velocity.copy()
        out[:6] = pin.Jlog6(pin.exp6(theta[:6])) @ velocity[:6]
        return out

    started = time.perf_counter()
    for _ in range(steps):
        a1 = pin.aba(model, data, q, v, tau)
        t2, v2 = 0.5 * dt * v, v + 0.5 * dt * a1
        a2 = pin.aba(model, data, pin.integrate(model, q, t2), v2, tau)
        r2 = rate(t2, v2)
        t3, v3 = 0.5 * dt * r2, v + 0.5 * dt * a2
        a3 = pin.aba(model, data, pin.integrate(model, q, t3), v3, tau)
        r3 = rate(t3, v3)
        t4, v4 = dt * r3, v + dt * a3
        a4 = pin.aba(model, data, pin.integrate(model, q, t4), v4, tau)
        r4 = rate(t4, v4)
        q = pin.integrate(model, q, dt / 6.0 * (v + 2.0 * r2 + 2.0 * r3 + r4))
        v = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return (time.perf_counter() - started) / steps * 1e6


def euler_scenario(steps: int, dt: float = 1e-4):
    """thesis-4.1's arm routine with control at every physics step, semi-implicit Euler."""
    base = scenarios.get("thesis-4.1")
    sim = dict(dt=dt, control_dt=dt, joint_control_dt=dt, log_dt=100 * dt, integrator="euler")
    return base.replace(duration=steps * dt, sim=sim)


def closed_loop_us(scenario, robot) -> float:
    simulator = Simulator(scenario, robot=robot)
    started = time.perf_counter()
    simulator.run()
    return (time.perf_counter() - started) / simulator.step_index * 1e6


def interleaved(baseline, measured, rounds: int) -> tuple[float, float]:
    """Medians of baseline() and measured() over interleaved rounds."""
    base, ours = [], []
    for _ in range(rounds):
        base.append(baseline())
        ours.append(measured())
    return statistics.median(base), statistics.median(ours)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=20000, help="physics steps per Euler round")
    parser.add_argument("--literal", action="store_true", help="also time thesis-4.1 --literal end to end")
    args = parser.parse_args(argv)
    robot = aerialmanip.load()
    closed_loop_us(euler_scenario(200), robot)  # compile (or load the cache) outside the timing
    report = {}

    bare, ours = interleaved(lambda: bare_euler_us(robot, args.steps),
                             lambda: closed_loop_us(euler_scenario(args.steps), robot), args.rounds)
    report["euler"] = {"bare_us": round(bare, 3), "closed_loop_us": round(ours, 3), "ratio": round(ours / bare, 3)}
    print(f"euler, control every step: {ours:.2f} us vs bare {bare:.2f} us: {ours / bare:.2f}x", file=sys.stderr)

    rk4_steps = max(200, args.steps // 10)
    default = scenarios.get("thesis-4.1")
    default = default.replace(duration=rk4_steps * default.sim.dt)
    bare, ours = interleaved(lambda: bare_rk4_us(robot, rk4_steps), lambda: closed_loop_us(default, robot), args.rounds)
    report["rk4"] = {"bare_us": round(bare, 3), "closed_loop_us": round(ours, 3), "ratio": round(ours / bare, 3)}
    print(f"rk4, default form: {ours:.2f} us vs bare {bare:.2f} us: {ours / bare:.2f}x", file=sys.stderr)

    if args.literal:
        literal = scenarios.get("thesis-4.1", literal=True)
        before = bare_euler_us(robot, args.steps, dt=literal.sim.dt)
        started = time.perf_counter()
        simulator = Simulator(literal, robot=robot)
        simulator.run()
        wall = time.perf_counter() - started
        after = bare_euler_us(robot, args.steps, dt=literal.sim.dt)
        bare_total = simulator.step_index * statistics.median([before, after]) * 1e-6
        report["literal"] = {"steps": simulator.step_index, "wall_s": round(wall, 2), "bare_s": round(bare_total, 2),
                             "ratio": round(wall / bare_total, 3)}
        print(f"thesis-4.1 --literal: {wall:.1f} s for {simulator.step_index} steps, bare {bare_total:.1f} s: "
              f"{wall / bare_total:.2f}x", file=sys.stderr)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
