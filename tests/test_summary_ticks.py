"""Issue 11: saturation counted at every control tick, and the real-time factor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerialmanip.sim import InitialState, References
from aerialmanip.sim.scenario import Scenario, SimConfig
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize
from aerialmanip.trajectories import Constant


def _recovery(log_dt: float) -> Scenario:
    """SE(3) recovering from 150 deg of roll with rotor limits: the rotors saturate for a while."""
    return Scenario(
        name="recovery", duration=1.0, controller="se3",
        initial=InitialState(p_WB=(0.0, 0.0, 5.0), rpy=(math.radians(150.0), 0.0, 0.0)),
        references=References(position=Constant((0.0, 0.0, 5.0)), arm=Constant((0.0, 0.0))),
        sim=SimConfig(dt=5e-4, control_dt=1e-3, log_dt=log_dt),
    )


@pytest.fixture(scope="module")
def every_tick_logged():
    return Simulator(_recovery(log_dt=1e-3)).run()


def test_the_stack_counts_every_saturated_control_tick(every_tick_logged):
    # With one log sample per control tick (plus the final sample, which repeats the
    # last tick's output), the logged flags are an independent count of the same thing.
    ticks = every_tick_logged.meta["ticks"]
    assert ticks["control_ticks"] == 1000
    logged = int(np.sum(every_tick_logged.rotor_saturated[:-1]))
    assert logged > 20  # the recovery does saturate
    assert ticks["rotor_saturated_ticks"] == logged
    assert ticks["joint_ticks"] == 1000


def test_a_coarse_log_does_not_change_the_saturation_fraction(every_tick_logged):
    coarse = Simulator(_recovery(log_dt=0.1)).run()
    assert coarse.meta["ticks"] == every_tick_logged.meta["ticks"]
    summary = summarize(coarse)
    ticks = coarse.meta["ticks"]
    assert summary["rotor_saturation_fraction"] == ticks["rotor_saturated_ticks"] / ticks["control_ticks"]
    assert summary["rotor_saturated_ticks"] == ticks["rotor_saturated_ticks"]


def test_the_summary_has_the_real_time_factor(every_tick_logged):
    summary = summarize(every_tick_logged)
    meta = every_tick_logged.meta
    assert summary["real_time_factor"] == pytest.approx(meta["steps"] * meta["dt"] / meta["wall_time"])
    assert summary["real_time_factor"] > 0


def test_a_result_without_counters_falls_back_to_the_logged_flags(every_tick_logged):
    result = every_tick_logged
    old = type(result)(result.channels, {key: value for key, value in result.meta.items() if key != "ticks"})
    assert summarize(old)["rotor_saturation_fraction"] == pytest.approx(float(np.mean(result.rotor_saturated)))
