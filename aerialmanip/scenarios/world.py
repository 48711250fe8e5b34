"""Scenarios in a world: the vehicle on the ground, objects to pick and place (docs/world.md).

ground-takeoff
    standing on its feet with the arm stowed: take off to 1.5 m, move the arm, stow it and
    land (14 s).
pick-and-place
    a 150 g box on a table: fly over, descend, grip, carry it 2 m, set it on a shelf,
    release, fly away (24 s).
wall-push
    the arm held out forward, the tool tip presses a wall with 2 N, as in contact
    inspection: an admittance loop on the position reference fed by the force observer (15 s).

Both fly the SE(3) controller with observer compensation and step the world with contact
(semi-implicit Euler at dt = 0.5 ms, whatever ``sim.integrator`` says).
"""

from __future__ import annotations

from ..sim.scenario import ForceTask, Grip, InitialState, References, Release, Scenario, SimConfig
from ..trajectories import Constant, Transition, Waypoints
from ..world import World, WorldObject

WORLD_SIM = SimConfig(dt=5e-4, control_dt=1e-3, log_dt=5e-3, integrator="euler")
STANDING_HEIGHT = 0.185
"""m: the base's height standing on the shipped URDF's feet (spheres of 0.015 m at z = -0.17 m in B)."""
STOWED = (1.5, 2.2)
"""rad: the arm folded forward and up, clear of the ground when standing."""
ARM_DOWN_REACH = (-0.03, 0.0, -0.275)
"""m, in B: the tool tip with the arm hanging straight down (q = 0): the mount, a0, l1 + l2."""


def ground_takeoff() -> Scenario:
    """Stand, take off to 1.5 m, move the arm out and back, land on the feet."""
    up, down = 1.5, STANDING_HEIGHT - 0.03  # the landing reference sits below the feet: they, not the thrust, stop it
    position = Waypoints((0.0, 0.0, STANDING_HEIGHT),
                         (Transition(1.0, 4.0, (0.0, 0.0, up)), Transition(9.5, 12.5, (0.0, 0.0, down))))
    arm = Waypoints(STOWED, (Transition(5.0, 6.5, (0.8, -0.5)), Transition(7.0, 8.5, STOWED)))
    return Scenario(
        name="ground-takeoff",
        description="stand on the ground with the arm stowed, take off to 1.5 m, move the arm, land (14 s)",
        duration=14.0,
        references=References(position=position, arm=arm),
        initial=InitialState(p_WB=(0.0, 0.0, STANDING_HEIGHT), q_arm=STOWED),
        controller="se3",
        sim=WORLD_SIM,
        transient=1.0,
        world=World(),
    )


TABLE_TOP, SHELF_TOP, BOX_EDGE = 0.4, 0.6, 0.06  # m
BOX_AT, SHELF_AT = (1.0, 0.0), (1.0, 2.0)       # m, (x, y) in W


def _over(xy, tip_z: float) -> tuple[float, float, float]:
    """The base position (W, level, yaw 0) that puts the hanging arm's tip at (xy, tip_z)."""
    return (xy[0] - ARM_DOWN_REACH[0], xy[1] - ARM_DOWN_REACH[1], tip_z - ARM_DOWN_REACH[2])


def pick_and_place() -> Scenario:
    """Grip a box on a table, carry it 2 m, set it on a shelf, release it, fly away."""
    tip_clear = 0.012 + 0.004  # the tip's pad (radius 12 mm) just above the box top: in the capture distance
    grasp_at = _over(BOX_AT, TABLE_TOP + BOX_EDGE + tip_clear)
    place_at = _over(SHELF_AT, SHELF_TOP + BOX_EDGE + tip_clear)
    high = 1.1
    position = Waypoints((0.0, 0.0, high), (
        Transition(1.0, 4.0, (grasp_at[0], grasp_at[1], high)),
        Transition(4.5, 6.5, grasp_at),
        Transition(7.5, 9.5, (grasp_at[0], grasp_at[1], high)),
        Transition(10.0, 14.0, (place_at[0], place_at[1], high)),
        Transition(14.5, 16.5, place_at),
        Transition(17.5, 19.5, (place_at[0], place_at[1], high + 0.2)),
        Transition(20.0, 23.0, (0.0, place_at[1], high + 0.2)),
    ))
    table = WorldObject("table", "box", size=(0.6, 0.6, TABLE_TOP), p_W=(BOX_AT[0], BOX_AT[1], TABLE_TOP / 2), friction=0.6)
    shelf = WorldObject("shelf", "box", size=(0.5, 0.5, SHELF_TOP), p_W=(SHELF_AT[0], SHELF_AT[1], SHELF_TOP / 2), friction=0.6)
    box = WorldObject("box", "box", size=(BOX_EDGE,) * 3, p_W=(BOX_AT[0], BOX_AT[1], TABLE_TOP + BOX_EDGE / 2), mass=0.15,
                      friction=0.6, graspable=True, place_at=(SHELF_AT[0], SHELF_AT[1], SHELF_TOP + BOX_EDGE / 2))
    return Scenario(
        name="pick-and-place",
        description="grip a 150 g box on a table, carry it 2 m, set it on a shelf, release, fly away (24 s)",
        duration=24.0,
        references=References(position=position, arm=Constant((0.0, 0.0))),
        initial=InitialState(p_WB=(0.0, 0.0, high)),
        events=(Grip(7.0), Release(17.0)),
        controller="se3",
        sim=WORLD_SIM,
        transient=1.0,
        world=World(objects=(table, shelf, box)),
    )


WALL_FACE_X, PUSH_FORCE = 1.0, 2.0  # m (the wall's face, x in W), N
REACH_FORWARD = (1.5, 0.0)
"""rad: the arm held out forward, near horizontal."""
TIP_FORWARD_X = 0.2064
"""m: the tool pad's front ahead of the base with the arm at REACH_FORWARD (-0.03 + 0.225 sin 1.5 + 0.012)."""


def wall_push() -> Scenario:
    """Approach a wall with the arm out, press it with 2 N for 6 s, back away."""
    height = 1.2
    touch = WALL_FACE_X - TIP_FORWARD_X
    position = Waypoints((0.0, 0.0, height), (
        Transition(1.0, 4.0, (touch - 0.05, 0.0, height)),
        Transition(4.5, 5.5, (touch, 0.0, height)),
        Transition(12.5, 14.0, (touch - 0.3, 0.0, height)),
    ))
    arm = Waypoints((0.0, 0.0), (Transition(0.5, 3.0, REACH_FORWARD),))
    wall = WorldObject("wall", "box", size=(0.2, 2.0, 2.5), p_W=(WALL_FACE_X + 0.1, 0.0, 1.25), friction=1.0)
    return Scenario(
        name="wall-push",
        description="press a wall with the tool tip at 2 N through an admittance loop on the force observer (15 s)",
        duration=15.0,
        references=References(position=position, arm=arm),
        initial=InitialState(p_WB=(0.0, 0.0, height)),
        controller="se3",
        sim=WORLD_SIM,
        transient=1.0,
        world=World(objects=(wall,)),
        force_task=ForceTask(start=5.5, end=12.0, force=PUSH_FORCE, normal_W=(1.0, 0.0, 0.0), ramp=1.0),
    )
