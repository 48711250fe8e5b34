"""The contact step against analytic mechanics (issue 20, section 4), and the [world] table.

A 0.2 m cube of 1 kg unless stated, dt = 1 ms, g = 9.81 m/s^2.  Tolerances: the issue's
(0.5 % of m g at rest, 5 % on the stopping distance and the slope's acceleration, 1 mm of
drift in 2 s below the friction angle), and the solver's for energy (docs/world.md).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip.errors import ConfigError
from aerialmanip.frames import GRAVITY
from aerialmanip.world import ContactParameters, Ground, World, WorldObject
from aerialmanip.world.contact import ContactError, ContactWorld

DT = 1e-3
# Largest energy gain of one step the solver may leave (tolerance 1e-8 on impulses of ~1e-2 N s;
# measured: 4e-8 J at rest).  A hard impact is plastic: the energy falls.
ENERGY_TOLERANCE = 1e-6


def box(name="box", p_W=(0.0, 0.0, 0.1), rpy=(0.0, 0.0, 0.0), mass=1.0, size=(0.2, 0.2, 0.2), friction=0.5):
    return WorldObject(name, "box", size=size, p_W=p_W, rpy=rpy, mass=mass, friction=friction)


def world(*objects, friction=0.5, normal=(0.0, 0.0, 1.0)):
    return ContactWorld(World(ground=Ground(friction=friction, normal=normal), objects=objects))


def run(sim: ContactWorld, seconds: float, record=None):
    """Steps sim for seconds; returns [record(sim, contacts)] per step."""
    out = []
    for _ in range(round(seconds / DT)):
        contacts = sim.step(DT)
        if record is not None:
            out.append(record(sim, contacts))
    return out


def ground_force(name):
    return lambda sim, contacts: contacts.force_on(name)


def test_a_box_resting_on_the_ground_carries_its_weight():
    sim = world(box(p_W=(0.0, 0.0, 0.2)))                 # dropped from 0.1 m
    forces = np.array(run(sim, 2.0, ground_force("box")))
    normal = forces[1500:, 2].mean()
    assert abs(normal - GRAVITY) < 0.005 * GRAVITY, normal
    assert np.abs(forces[1500:, :2]).max() < 1e-6           # no friction at rest on the flat
    assert abs(sim.q[2] - 0.1) < 1e-6                        # it sits on its face: no penetration
    assert sim.solver.rebuilds <= 3                          # the contact set is kept while it holds


def test_the_contacts_name_their_bodies_and_lie_on_the_ground():
    sim = world(box())
    contacts = run(sim, 0.05, lambda s, c: c)[-1]
    assert contacts.bodies == [("ground", "box")] * 4
    np.testing.assert_allclose(np.sort(np.abs(contacts.points_W[:, :2]), axis=0), 0.1, atol=1e-9)
    np.testing.assert_allclose(contacts.points_W[:, 2], 0.0, atol=1e-6)
    np.testing.assert_allclose(contacts.normals_W, [[0.0, 0.0, 1.0]] * 4, atol=1e-12)
    np.testing.assert_allclose(contacts.forces_W.sum(axis=0), [0.0, 0.0, GRAVITY], rtol=0.005, atol=1e-6)


@pytest.mark.parametrize("v0, mu", [(1.0, 0.5), (2.0, 0.3)])
def test_a_sliding_box_stops_after_v0_squared_over_2_mu_g(v0, mu):
    sim = world(box(friction=mu), friction=mu)
    sim.set_velocity("box", v_W=(v0, 0.0, 0.0))
    expected = v0**2 / (2.0 * mu * GRAVITY)
    run(sim, 1.2 * v0 / (mu * GRAVITY) + 0.1)              # past the stopping time
    assert abs(sim.q[0] - expected) < 0.05 * expected, (sim.q[0], expected)
    assert np.abs(sim.v[[0, 1, 3, 4, 5]]).max() < 1e-9      # stopped, and stays
    assert abs(sim.v[2]) < 1e-5                              # the solver's ripple at rest: 4e-6 m/s
    assert abs(sim.q[2] - 0.1) < 1e-6 and abs(sim.q[1]) < 1e-9


def slope(theta: float, mu: float):
    """A box resting on the ground tilted by theta (rad) about y: downhill is +x."""
    n = np.array([math.sin(theta), 0.0, math.cos(theta)])
    crate = box(p_W=tuple(0.1 * n), rpy=(0.0, theta, 0.0), friction=mu)
    return world(crate, friction=mu, normal=tuple(n)), np.array([math.cos(theta), 0.0, -math.sin(theta)])


def test_on_a_slope_below_the_friction_angle_a_box_stays():
    theta, mu = math.radians(20.0), 0.5                     # tan 20 deg = 0.36 < 0.5
    sim, _ = slope(theta, mu)
    p0 = sim.q[:3].copy()
    run(sim, 2.0)
    assert np.linalg.norm(sim.q[:3] - p0) < 1e-3


@pytest.mark.parametrize("mu", [0.2, 0.0])
def test_above_the_friction_angle_a_box_slides_at_g_sin_minus_mu_cos(mu):
    theta = math.radians(20.0)
    sim, down = slope(theta, mu)
    p0 = sim.q[:3].copy()
    s = np.array(run(sim, 1.0, lambda sim, c: float((sim.q[:3] - p0) @ down)))
    t = DT * np.arange(1, s.size + 1)
    a = 2.0 * np.polyfit(t, s, 2)[0]
    expected = GRAVITY * (math.sin(theta) - mu * math.cos(theta))
    assert abs(a - expected) < 0.05 * expected, (a, expected)


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.3, 0.15, 0.3)])
def test_a_dropped_box_never_gains_energy(rpy):
    sim = world(box(p_W=(0.0, 0.0, 0.4), rpy=rpy))
    energy = np.array([sim.energy()] + run(sim, 1.5, lambda sim, c: sim.energy()))
    assert np.diff(energy).max() < ENERGY_TOLERANCE
    assert energy[-1] < energy[0] - 0.5 * GRAVITY * 0.2    # the impact is plastic: the fall's energy is lost
    assert abs(sim.q[2] - 0.1) < 1e-4                        # on a face (the patch tolerance's tilt, docs)


def sphere(p_W, radius=0.1, mass=1.0):
    return WorldObject("ball", "sphere", radius=radius, p_W=p_W, mass=mass)


def cylinder(p_W, rpy=(0.0, 0.0, 0.0), radius=0.05, length=0.3, mass=2.0):
    return WorldObject("can", "cylinder", radius=radius, length=length, p_W=p_W, rpy=rpy, mass=mass)


@pytest.mark.parametrize("obj, height", [
    (sphere((0.0, 0.0, 0.15)), 0.1),
    (cylinder((0.0, 0.0, 0.2)), 0.15),                                 # standing on its cap
    (cylinder((0.0, 0.0, 0.1), rpy=(math.pi / 2, 0.0, 0.0)), 0.05),    # lying on its side
], ids=["sphere", "cylinder-standing", "cylinder-lying"])
def test_a_sphere_and_a_cylinder_rest_on_the_ground(obj, height):
    sim = world(obj)
    energy = [sim.energy()]
    forces = np.array(run(sim, 1.5, lambda s, c: (energy.append(s.energy()), c.force_on(obj.name))[1]))
    assert abs(forces[1000:, 2].mean() - obj.mass * GRAVITY) < 0.005 * obj.mass * GRAVITY
    assert abs(sim.q[2] - height) < 1e-6
    assert np.linalg.norm(sim.v) < 1e-5
    assert np.diff(energy).max() < ENERGY_TOLERANCE


def test_a_box_on_a_static_table_and_a_stack_carry_their_weights():
    table = WorldObject("table", "box", size=(1.0, 1.0, 0.5), p_W=(0.0, 0.0, 0.25))
    lower = box("lower", p_W=(0.0, 0.0, 0.62))
    upper = box("upper", p_W=(0.03, 0.02, 0.84), rpy=(0.0, 0.0, 0.3))
    sim = ContactWorld(World(objects=(table, lower, upper)))

    def pair_forces(s, contacts):
        names = contacts.bodies
        on = {pair: contacts.forces_W[[b == pair for b in names]].sum(axis=0) for pair in set(names)}
        return on.get(("table", "lower"), np.zeros(3))[2], on.get(("lower", "upper"), np.zeros(3))[2]

    forces = np.array(run(sim, 1.5, pair_forces))
    assert abs(forces[1000:, 0].mean() - 2 * GRAVITY) < 0.005 * 2 * GRAVITY    # the table carries both
    assert abs(forces[1000:, 1].mean() - GRAVITY) < 0.005 * GRAVITY            # the lower box the upper
    assert abs(sim.q[2] - 0.6) < 1e-5 and abs(sim.q[9] - 0.8) < 1e-5


def test_an_unresolvable_contact_raises_naming_the_bodies():
    sim = world(box("crate"))
    run(sim, 0.01)
    sim.v[:] = np.nan
    with pytest.raises(ContactError, match="ground and crate"):
        sim.step(DT)


def test_a_free_fall_has_no_contacts_and_is_exact():
    sim = world(box(p_W=(0.0, 0.0, 5.0)))
    contacts = run(sim, 0.5, lambda s, c: c)
    assert all(c.pairs.size == 0 for c in contacts)
    v_expected = -GRAVITY * 0.5
    assert abs(sim.velocity_W("box")[2] - v_expected) < 1e-9


# -- the [world] table ------------------------------------------------------------------

def test_a_world_table_reads_into_its_dataclasses():
    table = {"ground": {"height": 0.1, "friction": 0.8},
             "contact": {"margin": 0.02},
             "objects": [{"name": "crate", "shape": "box", "size": [0.2, 0.3, 0.4], "p_W": [1, 0, 0.3],
                          "mass": 0.15, "graspable": True},
                         {"name": "shelf", "shape": "box", "size": [1, 0.4, 0.05], "p_W": [3, 0, 1]},
                         {"name": "can", "shape": "cylinder", "radius": 0.05, "length": 0.2, "mass": 0.3,
                          "inertia": [1e-3, 1e-3, 4e-4]}]}
    w = World.from_table(table)
    assert w.ground == Ground(height=0.1, friction=0.8)
    assert w.contact == ContactParameters(margin=0.02)
    crate, shelf, can = w.objects
    assert crate.graspable and not crate.static and shelf.static
    np.testing.assert_allclose(crate.rotational_inertia(), 0.15 / 12 * np.diag([0.25, 0.2, 0.13]))
    np.testing.assert_allclose(can.rotational_inertia(), np.diag([1e-3, 1e-3, 4e-4]))
    sim = ContactWorld(w)
    assert sim.model.nq == 14 and len(sim.solver.names) == 2 + 2 + 1   # ground and shelf x 2 free, crate-can
    np.testing.assert_allclose(sim.pose("crate")[0], [1.0, 0.0, 0.3])


def test_a_world_without_ground_or_objects():
    assert World.from_table({"ground": False}).ground is None
    assert World.from_table({}).ground == Ground()          # a [world] table has a ground unless told
    with pytest.raises(ConfigError, match="world.ground must be a table, got True"):
        World.from_table({"ground": True})
    sim = ContactWorld(World.from_table({"ground": False, "objects": [
        {"name": "ball", "shape": "sphere", "radius": 0.1, "p_W": [0, 0, 0.05], "mass": 1.0}]}))
    assert sim.step(DT).pairs.size == 0                     # nothing to touch: below z = 0 is empty


def test_the_inertia_from_the_shape_is_the_uniform_solids():
    for obj in (box(size=(0.1, 0.2, 0.3), mass=2.0), sphere((0, 0, 0), radius=0.1, mass=3.0),
                cylinder((0, 0, 0), radius=0.05, length=0.4, mass=2.0)):
        shape = {"box": lambda o: pin.Inertia.FromBox(o.mass, *o.size),
                 "sphere": lambda o: pin.Inertia.FromSphere(o.mass, o.radius),
                 "cylinder": lambda o: pin.Inertia.FromCylinder(o.mass, o.radius, o.length)}[obj.shape](obj)
        np.testing.assert_allclose(obj.rotational_inertia(), shape.inertia, rtol=1e-12)


@pytest.mark.parametrize("table, message", [
    ({"objects": [{"name": "cup", "shape": "mesh", "mesh": "cup.stl"}]}, r"world.objects.cup: mesh shapes \(mesh = 'cup.stl'\) are not supported yet"),
    ({"objects": [{"name": "cup", "shape": "mesh"}]}, "world.objects.cup: mesh shapes .* not supported yet; use box, sphere or cylinder"),
    ({"objects": [{"name": "cup", "shape": "box", "size": 1, "colour": 1}]}, r"world.objects\[0\].colour: unknown field"),
    ({"objects": [{"name": "cup", "shape": "cone"}]}, "world.objects.cup.shape must be one of box, sphere, cylinder, got 'cone'"),
    ({"objects": [{"name": "b", "shape": "box", "size": [0.2, -1, 0.2]}]}, r"world.objects.b.size must be positive and finite, got \[0.2, -1, 0.2\]"),
    ({"objects": [{"name": "b", "shape": "box"}]}, "world.objects.b.size: a box needs size"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "size": [1, 1, 1]}]}, "world.objects.b.size: a sphere takes radius only"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "mass": -1}]}, "world.objects.b.mass must be positive and finite, got -1"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": float("nan")}]}, "world.objects.b.radius must be positive and finite, got nan"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "inertia": [1, 1, 1]}]}, "world.objects.b.inertia: a static object"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "mass": 1, "inertia": [1, -1, 1]}]}, "world.objects.b.inertia: J_B must be positive definite"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "p_W": [0, 0]}]}, r"world.objects.b.p_W must be a number or a 3-vector, got \[0, 0\]"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "friction": -0.1}]}, "world.objects.b.friction must be non-negative and finite, got -0.1"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 0.1, "graspable": "yes"}]}, "world.objects.b.graspable must be true or false, got 'yes'"),
    ({"objects": [{"shape": "sphere", "radius": 0.1}]}, r"world.objects\[0\].name: missing"),
    ({"objects": [{"name": "b", "shape": "sphere", "radius": 1}] * 2}, "the name 'b' is used twice"),
    ({"ground": {"hieght": 1}}, "world.ground.hieght: unknown field; expected one of friction, height, normal"),
    ({"ground": {"normal": [1, 0, 0]}}, r"world.ground.normal must point up .*got \[1, 0, 0\]"),
    ({"contact": {"baumgarte": 2}}, r"world.contact.baumgarte must be in \[0, 1\], got 2"),
    ({"contact": {"margin": 0}}, "world.contact.margin must be positive and finite, got 0"),
    ({"contact": {"max_iterations": 2.5}}, "world.contact.max_iterations must be an integer >= 1, got 2.5"),
    ({"objects": {"name": "b"}}, r"world.objects must be a list of tables"),
    ({"wind": 1}, "world.wind: unknown field"),
])
def test_a_bad_world_table_is_one_line_naming_the_field_and_value(table, message):
    with pytest.raises(ConfigError, match=message) as error:
        World.from_table(table)
    assert "\n" not in str(error.value)


def test_when_admm_does_not_converge_pgs_takes_the_step_and_the_box_still_rests():
    few = World(contact=ContactParameters(max_iterations=5), objects=(box(p_W=(0.0, 0.0, 0.2), rpy=(0.3, 0.15, 0.3)),))
    sim = ContactWorld(few)
    forces = np.array(run(sim, 2.0, ground_force("box")))
    assert sim.solver.fallbacks > 1000                      # the path is taken (measured: 1882 of 2000 steps)
    assert abs(forces[1500:, 2].mean() - GRAVITY) < 0.005 * GRAVITY
    assert abs(sim.q[2] - 0.1) < 1e-4


def test_a_box_sliding_into_a_static_wall_stops_at_its_face():
    mu = 0.01                                               # nearly frictionless (mu = 0: docs/world.md)
    wall = WorldObject("wall", "box", size=(0.1, 2.0, 1.0), p_W=(0.5, 0.0, 0.5), friction=mu)   # face at x = 0.45
    sim = ContactWorld(World(ground=Ground(friction=mu), objects=(box(friction=mu), wall)))
    sim.set_velocity("box", v_W=(1.0, 0.0, 0.0))
    impulse_x = 0.0
    for _ in range(600):
        contacts = sim.step(DT)
        impulse_x += contacts.force_on("box")[0] * DT
    assert abs(sim.q[0] - 0.35) < 1e-6 and abs(sim.q[2] - 0.1) < 1e-6    # at the face, not in it
    assert np.linalg.norm(sim.v) < 1e-6                     # a plastic impact: no rebound
    on_wall = np.array([b == ("wall", "box") for b in contacts.bodies])
    assert on_wall.sum() >= 3
    np.testing.assert_allclose(contacts.normals_W[on_wall], np.tile([-1.0, 0.0, 0.0], (on_wall.sum(), 1)), atol=1e-6)
    assert abs(impulse_x + 1.0) < 1e-6                      # the reported forces took the momentum m v0 = 1 N s


def test_the_pgs_fallback_solves_the_undamped_problem():
    # ADMM adds its rho to the Delassus operator's damping in place: PGS, asked after it,
    # must see the operator as it was (else it "converges" at once on a softened problem)
    sim = world(box(friction=0.5))
    sim.solver.admm[1].max_iterations = 1                  # ADMM never converges: every step is PGS's
    sim.set_velocity("box", v_W=(1.0, 0.0, 0.0))
    forces = np.array(run(sim, 0.5, ground_force("box")))
    expected = 1.0 / (2.0 * 0.5 * GRAVITY)
    assert sim.solver.fallbacks > 100                       # (at rest, warm-started ADMM converges in 0-1)
    assert abs(sim.q[0] - expected) < 0.05 * expected, (sim.q[0], expected)
    assert abs(forces[300:, 2].mean() - GRAVITY) < 0.005 * GRAVITY
    assert abs(sim.q[2] - 0.1) < 1e-6


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan")])
def test_a_step_needs_a_positive_time_step(dt):
    sim = world(box())
    with pytest.raises(ValueError, match="dt must be positive"):
        sim.step(dt)


def test_the_contact_solver_serves_an_articulated_model():
    """ContactSolver on a model it did not build: a free-flyer box with a passive arm
    (revolute about y) ending in a ball, all on the ground: at rest the ground carries the
    whole weight, shared between the box's corners and the ball (the lead's robot case)."""
    import coal

    from aerialmanip.world.contact import ContactSolver

    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY, 0.0, 0.0, 0.0]))
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(base, pin.Inertia.FromBox(1.0, 0.2, 0.2, 0.2), pin.SE3.Identity())
    arm = model.addJoint(base, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])), "arm")
    tip = pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0]))
    model.appendBodyToJoint(arm, pin.Inertia.FromSphere(0.2, 0.05), tip)
    geometry = pin.GeometryModel()
    ground = geometry.addGeometryObject(pin.GeometryObject("ground", 0, pin.SE3.Identity(), coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)))
    body = geometry.addGeometryObject(pin.GeometryObject("base", base, pin.SE3.Identity(), coal.Box(0.2, 0.2, 0.2)))
    ball = geometry.addGeometryObject(pin.GeometryObject("ball", arm, tip, coal.Sphere(0.05)))
    for shape in (body, ball):
        geometry.addCollisionPair(pin.CollisionPair(ground, shape))
    solver = ContactSolver(model, geometry, [0.5, 0.5], ContactParameters())
    data = model.createData()
    q, v, tau = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    q[2] = 0.1                                              # the box on the ground, the arm level: it falls
    forces = []
    for _ in range(1500):
        solver.detect(data, q)
        pin.crba(model, data, q, pin.Convention.WORLD)
        v_free = v + DT * pin.aba(model, data, q, v, tau)
        J, lam, contacts = solver.solve(data, v_free, DT)
        v = v_free if J is None else v + DT * pin.aba(model, data, q, v, tau + J.T @ (lam / DT))
        q = pin.integrate(model, q, v * DT)
        forces.append((contacts.force_on("base")[2], contacts.force_on("ball")[2]))
    forces = np.array(forces)[1000:].mean(axis=0)
    assert abs(forces.sum() - 1.2 * GRAVITY) < 0.005 * 1.2 * GRAVITY
    # the arm's moment about its joint: the ball carries its own weight, 0.2 g, less what the
    # ball's friction takes on the joint's 0.1 m height (statically indeterminate; measured -1.3 %)
    assert abs(forces[1] - 0.2 * GRAVITY) < 0.03 * 0.2 * GRAVITY
    pin.forwardKinematics(model, data, q)
    assert abs(data.oMi[arm].act(tip.translation)[2] - 0.05) < 1e-5   # the ball touches, not sinks
