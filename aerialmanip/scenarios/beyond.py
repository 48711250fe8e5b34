"""Scenarios beyond the thesis, for the SE(3) controller (issue 4's future work).

arm-sweep
    hover at 1.5 m while the arm sweeps through its workspace on smooth profiles (12 s).
figure8-grasp
    a figure-eight at 1 m/s peak speed; mid-flight the arm reaches down and picks up
    100 g, then stows (17 s).

Both use the SE(3) controller with observer compensation, the default gains and rotor
limits.  ``rotor_layout`` applies only to robots whose URDF declares no rotors (e.g.
example-robot-data's borinot): an X of 0.25 m arms and 15 N per rotor.
"""

from __future__ import annotations

import math

from ..sim.scenario import InitialState, Payload, References, Scenario, SimConfig
from ..trajectories import Constant, Lissajous, Transition, Waypoints

DEFAULT_SIM = SimConfig(dt=5e-4, control_dt=1e-3, log_dt=5e-3, integrator="rk4")
FALLBACK_ROTORS = {"type": "x", "arm_length": 0.25, "height": 0.03, "max_thrust": 15.0, "moment_coefficient": 0.016}
HOVER_HEIGHT = 1.5  # m


def _deg(*angles: float) -> tuple[float, ...]:
    return tuple(math.radians(a) for a in angles)


def arm_sweep() -> Scenario:
    """Hover at 1.5 m; the arm sweeps forward, folds, swings back and returns home."""
    sweep = Waypoints(
        (0.0, 0.0),
        (
            Transition(1.0, 3.0, _deg(80.0, 0.0)),
            Transition(3.5, 5.5, _deg(80.0, 90.0)),
            Transition(6.0, 8.5, _deg(-60.0, -90.0)),
            Transition(9.0, 11.0, (0.0, 0.0)),
        ),
    )
    return Scenario(
        name="arm-sweep",
        description="hover at 1.5 m while the arm sweeps through its workspace on smooth profiles (12 s)",
        duration=12.0,
        references=References(position=Constant((0.0, 0.0, HOVER_HEIGHT)), arm=sweep),
        initial=InitialState(p_WB=(0.0, 0.0, HOVER_HEIGHT)),
        controller="se3",
        sim=DEFAULT_SIM,
        transient=1.0,
        rotor_layout=FALLBACK_ROTORS,
    )


FIGURE8_HALF_LENGTH, FIGURE8_HALF_WIDTH = 1.5, 1.0  # m
FIGURE8_PEAK_SPEED = 1.0  # m/s, through the centre
FIGURE8_START, FIGURE8_RAMP = 1.0, 2.0  # s


def figure8_period() -> float:
    """Period (s) giving the peak speed: speed through the centre is w sqrt(a^2 + b^2)."""
    return 2.0 * math.pi * math.hypot(FIGURE8_HALF_LENGTH, FIGURE8_HALF_WIDTH) / FIGURE8_PEAK_SPEED


def figure8_grasp() -> Scenario:
    """One figure-eight at 1.5 m height; reach down, pick up 100 g at mid-flight, stow."""
    period = figure8_period()
    eight = Lissajous(
        center=(0.0, 0.0, HOVER_HEIGHT),
        half_length=FIGURE8_HALF_LENGTH,
        half_width=FIGURE8_HALF_WIDTH,
        period=period,
        start=FIGURE8_START,
        ramp=FIGURE8_RAMP,
        stop=FIGURE8_START + period,  # one full eight, back at the centre
    )
    stowed = _deg(75.0, -130.0)  # folded under the body
    mid_flight = FIGURE8_START + FIGURE8_RAMP / 2 + period / 2
    arm = Waypoints(
        stowed,
        (
            Transition(mid_flight - 3.5, mid_flight - 1.0, (0.0, 0.0)),  # reach straight down
            Transition(mid_flight + 1.0, mid_flight + 3.5, stowed),
        ),
    )
    return Scenario(
        name="figure8-grasp",
        description="a figure-eight at 1 m/s peak; mid-flight the arm reaches down, picks up 100 g and stows (17 s)",
        duration=17.0,
        references=References(position=eight, arm=arm),
        initial=InitialState(p_WB=(0.0, 0.0, HOVER_HEIGHT), q_arm=stowed),
        events=(Payload(time=mid_flight, mass=0.1),),
        controller="se3",
        sim=DEFAULT_SIM,
        transient=1.0,
        rotor_layout=FALLBACK_ROTORS,
    )
