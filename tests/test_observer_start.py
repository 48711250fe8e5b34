"""Issue 11: where the observers start (docs/observers.md, 'Initial estimates')."""

from __future__ import annotations

import numpy as np
import pytest

from aerialmanip.errors import ConfigError
from aerialmanip.runner import load_scenario
from aerialmanip.sim.observer_start import HOVER_POSITION_TOLERANCE
from aerialmanip.sim.scenario import InitialState
from aerialmanip.sim.simulator import Simulator


def _start(scenario, robot):
    output = Simulator(scenario, robot=robot).stack.output()
    return output.F_hat_W.copy(), output.T_hat_B.copy()


def _static_reaction(simulator_or_robot, scenario):
    robot = simulator_or_robot
    q = Simulator(scenario, robot=robot).q
    zeros = np.zeros(robot.nv)
    return robot.disturbance_terms(q, zeros, zeros)


def test_a_run_starting_in_hover_starts_its_observers_at_the_arms_static_reaction(robot):
    scenario = load_scenario("arm-sweep")
    F_hat_W, T_hat_B = _start(scenario, robot)
    F_a_W, T_B = _static_reaction(robot, scenario)
    np.testing.assert_allclose(F_hat_W, F_a_W, atol=1e-12)
    np.testing.assert_allclose(T_hat_B, T_B, atol=1e-12)
    # By hand: the 0.2 kg arm hanging from a 2.5 kg body: F_z = -0.2 x 9.81 / 2.5.
    assert F_hat_W[2] == pytest.approx(-0.2 * 9.81 / 2.5, rel=1e-3)


def test_the_literal_form_keeps_its_observers_at_zero(robot):
    F_hat_W, T_hat_B = _start(load_scenario("thesis-4.2", literal=True), robot)
    assert not np.any(F_hat_W) and not np.any(T_hat_B)


@pytest.mark.parametrize("initial", [
    InitialState(p_WB=(0.0, 0.0, 1.5), v_W=(0.1, 0.0, 0.0)),
    InitialState(p_WB=(0.0, 0.0, 1.5), w_B=(0.0, 0.0, 0.01)),
    InitialState(p_WB=(0.0, 0.0, 1.5 + 2 * HOVER_POSITION_TOLERANCE)),
])
def test_a_run_not_starting_in_hover_starts_at_zero(robot, initial):
    F_hat_W, T_hat_B = _start(load_scenario("arm-sweep").replace(initial=initial), robot)
    assert not np.any(F_hat_W) and not np.any(T_hat_B)


def test_within_the_position_tolerance_still_counts_as_hover(robot):
    initial = InitialState(p_WB=(0.0, 0.0, 1.5 + 0.5 * HOVER_POSITION_TOLERANCE))
    F_hat_W, _ = _start(load_scenario("arm-sweep").replace(initial=initial), robot)
    assert F_hat_W[2] < -0.7


def test_initial_estimates_can_be_set_or_forced(robot):
    base = load_scenario("arm-sweep")
    F_hat_W, T_hat_B = _start(base.replace(observer_initial={"F_hat_W": [0.1, 0.2, 0.3]}), robot)
    np.testing.assert_array_equal(F_hat_W, [0.1, 0.2, 0.3])
    assert not np.any(T_hat_B)
    assert not np.any(_start(base.replace(observer_initial="zero"), robot)[0])
    moving = base.replace(initial=InitialState(p_WB=(0.0, 0.0, 1.5), v_W=(0.1, 0.0, 0.0)), observer_initial="hover")
    assert _start(moving, robot)[0][2] < -0.7


@pytest.mark.parametrize("value, message", [
    ("warm", "observer_initial 'warm': choose one of auto, hover, zero"),
    ({"F_hat": [0, 0, 0]}, "observer_initial.F_hat: unknown field"),
    ({"F_hat_W": [0, 0]}, "observer_initial.F_hat_W must be 3 finite numbers"),
    ({"T_hat_B": [0, float("inf"), 0]}, "observer_initial.T_hat_B must be 3 finite numbers"),
    ({"T_hat_B": "up"}, "observer_initial.T_hat_B must be 3"),
    (3, "observer_initial must be"),
])
def test_a_bad_observer_initial_is_refused(value, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario("arm-sweep").replace(observer_initial=value)


def test_starting_at_the_static_reaction_removes_the_initial_sag(robot):
    # Measured over the first second of arm-sweep under SE(3): 2e-8 m from the
    # static reaction, 3.0 cm from zeros (the observer learns the arm's weight while
    # the vehicle sags).
    base = load_scenario("arm-sweep").replace(duration=1.0)
    sag = {}
    for mode in ("auto", "zero"):
        result = Simulator(base.replace(observer_initial=mode), robot=robot).run()
        sag[mode] = float(np.max(np.abs(result.q[:, 2] - result.p_ref_W[:, 2])))
    assert sag["auto"] < 1e-6
    assert sag["zero"] > 0.02
