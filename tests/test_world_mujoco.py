"""The same drop, rest, slide and slope in an independent engine: MuJoCo (issue 20, section 4).

Each test builds its MuJoCo model itself (MJCF below) beside our ContactWorld: a 0.2 m cube
of 1 kg, friction mu on both geoms (so MuJoCo's combination rule, the max, gives mu as ours,
the geometric mean, does), dt = 1 ms, semi-implicit Euler in both.  MuJoCo's contact is soft
(the spike measured 13.5 mm of penetration at impact, creep on a slope); ours is hard.
So we compare what both must get right, each with its stated tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerialmanip.frames import GRAVITY
from aerialmanip.world import Ground, World, WorldObject
from aerialmanip.world.contact import ContactWorld

mujoco = pytest.importorskip("mujoco")

DT = 1e-3
HALF = 0.1   # the cube's half edge, m


def mjcf(mu: float, tilt: float = 0.0, z0: float = 0.3, shape: str = 'type="box" size="0.1 0.1 0.1"') -> str:
    """A plane tilted by ``tilt`` rad about y and one free body with one geom of 1 kg."""
    friction = f'friction="{mu} 0.005 0.0001"'
    return f"""<mujoco><option timestep="{DT}" gravity="0 0 -{GRAVITY}" integrator="Euler"/>
      <worldbody>
        <geom name="ground" type="plane" size="20 20 0.1" {friction} euler="0 {math.degrees(tilt)} 0"/>
        <body name="body" pos="0 0 {z0}"><freejoint/><geom {shape} mass="1" {friction}/></body>
      </worldbody></mujoco>"""


def mujoco_normal_force(model, data) -> float:
    wrench, total = np.zeros(6), 0.0
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, wrench)
        total += wrench[0]                           # the contact frame's x is the normal
    return total


def ours(mu: float, normal=(0.0, 0.0, 1.0), **box) -> ContactWorld:
    crate = WorldObject("box", "box", size=(2 * HALF,) * 3, mass=1.0, friction=mu, **box)
    return ContactWorld(World(ground=Ground(friction=mu, normal=normal), objects=(crate,)))


def test_a_dropped_box_rests_on_the_same_force_and_height_in_mujoco():
    model = mujoco.MjModel.from_xml_string(mjcf(0.5, z0=0.3))
    data = mujoco.MjData(model)
    mj_force, mj_low = [], []
    for _ in range(2000):
        mujoco.mj_step(model, data)
        mj_force.append(mujoco_normal_force(model, data))
        mj_low.append(data.qpos[2] - HALF)           # flat drop: the bottom face's height
    sim = ours(0.5, p_W=(0.0, 0.0, 0.3))
    force, low = [], []
    for _ in range(2000):
        force.append(sim.step(DT).force_on("box")[2])
        low.append(sim.q[2] - HALF)
    mg = GRAVITY
    rest = slice(1500, 2000)
    assert abs(np.mean(force[rest]) - mg) < 0.005 * mg
    assert abs(np.mean(mj_force[rest]) - mg) < 0.005 * mg
    assert abs(np.mean(force[rest]) - np.mean(mj_force[rest])) < 0.005 * mg
    # MuJoCo rests a little in the ground (soft contact) and dips at impact; ours does not
    assert abs(data.qpos[2] - sim.q[2]) < 5e-4
    assert min(low) > -1e-6
    assert -0.02 < min(mj_low) < min(low)


@pytest.mark.parametrize("v0, mu", [(1.0, 0.5), (2.0, 0.3)])
def test_a_sliding_box_stops_at_the_same_distance_in_mujoco(v0, mu):
    model = mujoco.MjModel.from_xml_string(mjcf(mu, z0=HALF))
    data = mujoco.MjData(model)
    for _ in range(500):                              # settle on the ground first
        mujoco.mj_step(model, data)
    x0 = data.qpos[0]
    data.qvel[:] = 0.0
    data.qvel[0] = v0
    seconds = 1.2 * v0 / (mu * GRAVITY) + 0.1
    for _ in range(round(seconds / DT)):
        mujoco.mj_step(model, data)
    mj_distance = data.qpos[0] - x0
    sim = ours(mu, p_W=(0.0, 0.0, HALF))
    sim.set_velocity("box", v_W=(v0, 0.0, 0.0))
    for _ in range(round(seconds / DT)):
        sim.step(DT)
    expected = v0**2 / (2.0 * mu * GRAVITY)
    assert abs(mj_distance - expected) < 0.05 * expected
    assert abs(sim.q[0] - expected) < 0.05 * expected
    assert abs(sim.q[0] - mj_distance) < 0.01 * expected, (sim.q[0], mj_distance)


def test_a_box_on_a_slope_accelerates_alike_in_mujoco():
    theta, mu = math.radians(20.0), 0.2
    n = np.array([math.sin(theta), 0.0, math.cos(theta)])
    down = np.array([math.cos(theta), 0.0, -math.sin(theta)])
    model = mujoco.MjModel.from_xml_string(mjcf(mu, tilt=theta))
    data = mujoco.MjData(model)
    data.qpos[:3] = HALF * n
    data.qpos[3:7] = [math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0]    # w, x, y, z
    mujoco.mj_forward(model, data)
    sim = ours(mu, normal=tuple(n), p_W=tuple(HALF * n), rpy=(0.0, theta, 0.0))
    p0, mj_s, s = data.qpos[:3].copy(), [], []
    for _ in range(1000):
        mujoco.mj_step(model, data)
        sim.step(DT)
        mj_s.append(float((data.qpos[:3] - p0) @ down))
        s.append(float((sim.q[:3] - p0) @ down))
    t = DT * np.arange(1, 1001)
    late = slice(100, None)                           # MuJoCo's contact settles in its first steps
    mj_a = 2.0 * np.polyfit(t[late], mj_s[late], 2)[0]
    a = 2.0 * np.polyfit(t[late], s[late], 2)[0]
    expected = GRAVITY * (math.sin(theta) - mu * math.cos(theta))
    assert abs(mj_a - expected) < 0.05 * expected
    assert abs(a - mj_a) < 0.01 * expected, (a, mj_a)


def test_a_dropped_sphere_rests_alike_in_mujoco():
    model = mujoco.MjModel.from_xml_string(mjcf(0.5, z0=0.3, shape='type="sphere" size="0.1"'))
    data = mujoco.MjData(model)
    mj_force = []
    for _ in range(1500):
        mujoco.mj_step(model, data)
        mj_force.append(mujoco_normal_force(model, data))
    ball = WorldObject("ball", "sphere", radius=0.1, p_W=(0.0, 0.0, 0.3), mass=1.0)
    sim = ContactWorld(World(objects=(ball,)))
    force = [sim.step(DT).force_on("ball")[2] for _ in range(1500)]
    assert abs(np.mean(force[1000:]) - np.mean(mj_force[1000:])) < 0.005 * GRAVITY
    assert abs(sim.q[2] - data.qpos[2]) < 5e-4
