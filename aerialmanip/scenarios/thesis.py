"""The thesis's two simulations (chapter 4), in our form and in its literal form.

Default form: smooth references (septic blends), rotor limits, our gains, physics
at 0.5 ms with RK4 and control at 1 kHz.  Literal form (``literal=True``): the
thesis's step references, unlimited actuators, Table 4.1's gains, one fixed step of
1e-5 s for physics and control (semi-implicit Euler).  docs/scenarios.md says what
each shows next to the thesis's figures.

Joint numbering: the thesis's §4.1 moves "q1" to 40 deg, "q2" to 30 deg, then returns
"q2 and q3" home; with Table 3.1's numbering (q1 shoulder, q2 elbow) we read it as
shoulder to 40 deg at 4-5 s, elbow to 30 deg at 7-8 s, shoulder home at 10 s and
elbow home at 11 s.
"""

from __future__ import annotations

import math

from ..sim.scenario import InitialState, Payload, References, Scenario, SimConfig
from ..trajectories import Constant, Sinusoids, Transition, Waypoints

# The thesis's step of 1e-5 s for observers and controllers.  Physics and the arm's
# joint loop run at half of it: with the true link inertias Table 4.1's arm PD has a
# pole near -2.56e5 1/s, which a loop sampled every 1e-5 s amplifies by |1 - 2.56| > 1
# per step (docs/scenarios.md).
LITERAL_SIM = SimConfig(dt=5e-6, control_dt=1e-5, joint_control_dt=5e-6, log_dt=1e-3, integrator="euler")
DEFAULT_SIM = SimConfig(dt=5e-4, control_dt=1e-3, log_dt=5e-3, integrator="rk4")

SHOULDER_DEG, ELBOW_DEG = 40.0, 30.0
PAYLOAD_KG, PICK_UP_S = 0.1, 10.0


def _form(literal: bool) -> dict:
    """The Scenario fields that make the default or the literal form (module doc)."""
    return {
        "controller": "thesis",
        "gains": "table-4.1" if literal else "default",
        "actuator_limits": not literal,
        "sim": LITERAL_SIM if literal else DEFAULT_SIM,
        "literal": literal,
    }


def _move(start: float, end: float, target, literal: bool) -> Transition:
    """A smooth move over [start, end], or the thesis's step at ``start``."""
    return Transition(start, start if literal else end, tuple(target))


def section_4_1(literal: bool = False) -> Scenario:
    """§4.1: take off to 3 m, arm routine, 100 g pick-up at t = 10 s, 14 s."""
    shoulder, elbow = math.radians(SHOULDER_DEG), math.radians(ELBOW_DEG)
    arm = Waypoints(
        (0.0, 0.0),
        (
            _move(4.0, 5.0, (shoulder, 0.0), literal),
            _move(7.0, 8.0, (shoulder, elbow), literal),
            _move(10.0, 11.0, (0.0, elbow), literal),
            _move(11.0, 12.0, (0.0, 0.0), literal),
        ),
    )
    climb = Waypoints((0.0, 0.0, 0.0), (_move(0.0, 3.0, (0.0, 0.0, 3.0), literal),))
    return Scenario(
        name="thesis-4.1",
        description="§4.1: take off to z = 3 m, shoulder to 40 deg and elbow to 30 deg, home again, 100 g pick-up at 10 s (14 s)",
        duration=14.0,
        references=References(position=climb, arm=arm, angular_velocity=Constant((0.0, 0.0, 0.0))),
        initial=InitialState(),
        events=(Payload(time=PICK_UP_S, mass=PAYLOAD_KG),),
        transient=3.0,
        **_form(literal),
    )


def section_4_2(literal: bool = False) -> Scenario:
    """§4.2: hover at 3 m, arm home, w_ref = (0.05 sin(pi t), 0.05 cos(pi t), 0) (thesis frame), 10 s.

    In FLU the thesis's body vector (a, b, c) is (a, -b, -c): w_ref_B = (0.05 sin(pi t),
    -0.05 cos(pi t), 0) rad/s.
    """
    w_ref = Sinusoids(amplitude=(0.05, -0.05, 0.0), frequency=(0.5, 0.5, 0.0), phase=(0.0, math.pi / 2, 0.0), offset=(0.0, 0.0, 0.0))
    return Scenario(
        name="thesis-4.2",
        description="§4.2: hover at 3 m with the arm at home while w_ref = (0.05 sin(pi t), 0.05 cos(pi t), 0) rad/s (10 s)",
        duration=10.0,
        references=References(position=Constant((0.0, 0.0, 3.0)), arm=Constant((0.0, 0.0)), angular_velocity=w_ref),
        initial=InitialState(p_WB=(0.0, 0.0, 3.0)),
        transient=2.0,
        **_form(literal),
    )
