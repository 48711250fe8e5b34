"""Cost of a contact step (aerialmanip.world.contact) against a bare free-flyer step, same run.

    python benchmarks/bench_contact.py            # ~1 min: per-step microseconds and ratios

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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=1000, help="contact steps per round (the bare loop runs 20x)")
    args = parser.parse_args(argv)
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
