"""Cost of a contact step (aerialmanip.world.contact) against a bare free-flyer step, same run.

    python benchmarks/bench_contact.py            # ~1 min: per-step microseconds and ratios
    python benchmarks/bench_contact.py --checks   # also the physics numbers of docs/world.md

Interleaved rounds (bare, case, bare, case, ...), medians; the last line is one JSON object.
Absolute times move 2-7x with the machine's load: read the ratios.  dt = 1 ms, objects at
rest after settling (the common case: contacts unchanged, warm-started).

``bare``       ``pin.aba`` + ``v + a dt`` + ``pin.integrate`` on one free flyer (a Python loop)
``free_fall``  ContactWorld.step, one box far from the ground: collision detection, no contact
``ground``     ContactWorld.step, one 0.2 m box resting on the ground (4 contact points)
``five``       ContactWorld.step, five objects resting on the ground (3 boxes, a sphere, a
               standing cylinder: 4 + 4 + 4 + 1 + 8 = 21 points, 15 pairs)
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import pinocchio as pin

from bench_step import interleaved  # run from benchmarks/ or as python benchmarks/bench_contact.py

from aerialmanip.world import World, WorldObject
from aerialmanip.world.contact import ContactWorld

DT = 1e-3


def _box(name, x, z=0.1):
    return WorldObject(name, "box", size=(0.2, 0.2, 0.2), p_W=(x, 0.0, z), mass=1.0)


CASES = {
    "free_fall": (_box("box", 0.0, z=1e6),),
    "ground": (_box("box", 0.0),),
    "five": (_box("a", 0.0), _box("b", 0.5), _box("c", 1.0),
             WorldObject("ball", "sphere", radius=0.1, p_W=(1.5, 0.0, 0.1), mass=1.0),
             WorldObject("can", "cylinder", radius=0.05, length=0.3, p_W=(2.0, 0.0, 0.15), mass=1.0)),
}


def bare_us(steps: int) -> float:
    """Microseconds per step of aba + semi-implicit Euler + integrate on one free flyer."""
    model = ContactWorld(World(objects=CASES["ground"])).model
    data = model.createData()
    q, v, tau = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    started = time.perf_counter()
    for _ in range(steps):
        v = v + DT * pin.aba(model, data, q, v, tau)
        q = pin.integrate(model, q, v * DT)
    return (time.perf_counter() - started) / steps * 1e6


def settled(objects) -> ContactWorld:
    sim = ContactWorld(World(objects=objects))
    for _ in range(300):
        sim.step(DT)
    return sim


def contact_us(sim: ContactWorld, steps: int, stats: dict) -> float:
    started = time.perf_counter()
    for _ in range(steps):
        contacts = sim.step(DT)
    elapsed = (time.perf_counter() - started) / steps * 1e6
    stats.update(points=int(contacts.pairs.size), iterations=contacts.iterations, solver=contacts.solver or "none",
                 rebuilds=sim.solver.rebuilds, fallbacks=sim.solver.fallbacks)
    return elapsed


def checks() -> None:
    """The numbers docs/world.md quotes, from the tests' own set-ups (tests/test_world_*.py)."""
    import math
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import test_world_contact as ours
    import test_world_mujoco as theirs
    from aerialmanip.frames import GRAVITY as g

    sim = ours.world(ours.box(p_W=(0, 0, 0.2)))
    f = np.array(ours.run(sim, 2.0, ours.ground_force("box")))[1500:, 2]
    print(f"rest: force {f.mean() / g - 1:+.1e} relative (ripple {f.std():.1e} N), height {sim.q[2] - 0.1:+.1e} m")
    for v0, mu in ((1.0, 0.5), (2.0, 0.3)):
        sim = ours.world(ours.box(friction=mu), friction=mu)
        sim.set_velocity("box", v_W=(v0, 0, 0))
        ours.run(sim, 1.2 * v0 / (mu * g) + 0.1)
        expected = v0**2 / (2 * mu * g)
        print(f"slide v0 {v0} mu {mu}: {sim.q[0]:.5f} m vs {expected:.5f} m ({100 * (sim.q[0] / expected - 1):+.2f} %)")
    theta = math.radians(20.0)
    sim, _ = ours.slope(theta, 0.5)
    p0 = sim.q[:3].copy()
    ours.run(sim, 2.0)
    print(f"slope 20 deg mu 0.5: drift {np.linalg.norm(sim.q[:3] - p0):.1e} m in 2 s")
    for mu in (0.2, 0.0):
        sim, down = ours.slope(theta, mu)
        p0 = sim.q[:3].copy()
        s = np.array(ours.run(sim, 1.0, lambda sim_, c: float((sim_.q[:3] - p0) @ down)))
        a = 2 * np.polyfit(DT * np.arange(1, s.size + 1), s, 2)[0]
        expected = g * (math.sin(theta) - mu * math.cos(theta))
        print(f"slope 20 deg mu {mu}: a {a:.5f} vs {expected:.5f} m/s^2 ({a / expected - 1:+.1e} relative)")
    for rpy in ((0, 0, 0), (0.3, 0.15, 0.3)):
        sim = ours.world(ours.box(p_W=(0, 0, 0.4), rpy=rpy))
        energy = np.array([sim.energy()] + ours.run(sim, 1.5, lambda sim_, c: sim_.energy()))
        print(f"drop rpy {rpy}: largest energy gain of a step {np.diff(energy).max():.1e} J, "
              f"{energy[0]:.3f} -> {energy[-1]:.3f} J, height {sim.q[2] - 0.1:+.1e} m")
    mujoco = theirs.mujoco
    model = mujoco.MjModel.from_xml_string(theirs.mjcf(0.5, z0=0.3))
    data = mujoco.MjData(model)
    low, force = [], []
    for _ in range(2000):
        mujoco.mj_step(model, data)
        low.append(data.qpos[2] - 0.1)
        force.append(theirs.mujoco_normal_force(model, data))
    print(f"MuJoCo {mujoco.__version__} drop: deepest {min(low) * 1e3:.1f} mm at impact, {low[-1] * 1e3:.3f} mm at rest, "
          f"force {np.mean(force[1500:]) / g - 1:+.1e} relative")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=1000, help="contact steps per round (the bare loop runs 20x)")
    parser.add_argument("--checks", action="store_true", help="also print the physics numbers of docs/world.md")
    args = parser.parse_args(argv)
    if args.checks:
        checks()
    report = {}
    for name, objects in CASES.items():
        sim, stats = settled(objects), {}
        bare, ours = interleaved(lambda: bare_us(20 * args.steps), lambda: contact_us(sim, args.steps, stats), args.rounds)
        report[name] = dict(bare_us=round(bare, 2), step_us=round(ours, 1), ratio=round(ours / bare, 1), **stats)
        print(f"{name:10s} {ours:8.1f} us/step  bare {bare:5.2f} us  ratio {ours / bare:6.1f}x  "
              f"{stats['points']} points, {stats['solver']} {stats['iterations']} its, {stats['rebuilds']} rebuilds")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
