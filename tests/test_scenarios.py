"""Issue 4: SE(3) tracking with observer compensation, scenario files, other robots.

Closed-loop bounds are stated where asserted; each run is a few seconds of simulated time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerialmanip import scenarios
from aerialmanip.cli import main
from aerialmanip.errors import ConfigError
from aerialmanip.runner import load_scenario
from aerialmanip.sim import ExitStatus, Gust, InitialState, References, Scenario
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize
from aerialmanip.trajectories import Constant


@pytest.fixture(scope="module")
def arm_sweep_runs():
    base = scenarios.get("arm-sweep")
    return {mode: Simulator(base.replace(compensation=mode)).run() for mode in ("none", "observer", "model")}


def test_arm_sweep_with_observers_stays_within_one_centimetre(arm_sweep_runs):
    result = arm_sweep_runs["observer"]
    assert result.status is ExitStatus.COMPLETED
    assert summarize(result)["position_rmse_m"] <= 0.01


def test_arm_sweep_without_compensation_is_clearly_worse(arm_sweep_runs):
    with_observers = summarize(arm_sweep_runs["observer"])["position_rmse_m"]
    without = summarize(arm_sweep_runs["none"])["position_rmse_m"]
    oracle = summarize(arm_sweep_runs["model"])["position_rmse_m"]
    assert without > 5 * with_observers
    assert oracle < with_observers  # the model's exact reaction is the best one can do


def _hover(duration: float, **changes) -> Scenario:
    scenario = Scenario(
        name="hover", duration=duration, controller="se3", transient=0.0,
        references=References(position=Constant((0.0, 0.0, 1.5)), arm=Constant((0.0, 0.0))),
        initial=InitialState(p_WB=(0.0, 0.0, 1.5)),
    )
    return scenario.replace(**changes)


def test_constant_external_wrench_leaves_no_steady_state_error():
    gust = Gust(start=1.0, end=100.0, force_W=(2.0, -1.0, 1.0), torque_B=(0.05, -0.03, 0.02))
    compensated = Simulator(_hover(10.0, events=(gust,))).run()
    settled = compensated.t > 8.0
    position_error = np.abs(compensated.q[settled, :3] - compensated.p_ref_W[settled]).max()
    assert position_error < 1e-3  # m
    assert compensated.attitude_error_deg[settled].max() < 0.01  # deg
    uncompensated = Simulator(_hover(10.0, events=(gust,), compensation="none")).run()
    assert np.abs(uncompensated.q[settled, :3] - uncompensated.p_ref_W[settled]).max() > 0.03


def test_se3_recovers_from_150_degrees_off_with_rotor_limits():
    scenario = _hover(6.0, initial=InitialState(p_WB=(1.0, -1.0, 5.0), rpy=(math.radians(150.0), 0.0, 0.0)),
                      references=References(position=Constant((0.0, 0.0, 5.0)), arm=Constant((0.0, 0.0))))
    result = Simulator(scenario).run()
    assert result.status is ExitStatus.COMPLETED
    assert result.attitude_error_deg[0] > 149.0
    assert result.attitude_error_deg[result.t > 5.0].max() < 0.05  # deg
    assert np.linalg.norm(result.q[-1, :3] - result.p_ref_W[-1]) < 0.01  # m


def test_figure8_grasp_tracks_the_eight_and_picks_up_the_payload():
    result = Simulator(scenarios.get("figure8-grasp")).run()
    summary = summarize(result)
    assert result.status is ExitStatus.COMPLETED
    assert summary["position_rmse_m"] < 0.02
    assert result.payload_mass[-1] == pytest.approx(0.1)
    speeds = np.linalg.norm(np.gradient(result.p_ref_W, result.t, axis=0), axis=1)
    np.testing.assert_allclose(speeds.max(), 1.0, rtol=0.02, atol=0)  # m/s peak


def test_thesis_scenario_under_se3_holds_x_and_y():
    result = Simulator(scenarios.get("thesis-4.1").replace(controller="se3", duration=8.0)).run()
    assert np.abs(result.q[:, :2]).max() < 0.02  # m: the thesis's controller drifts 0.4 m here


def test_borinot_flies_the_arm_sweep_unchanged():
    scenario = scenarios.get("arm-sweep").replace(robot="borinot", duration=6.0)
    simulator = Simulator(scenario)
    result = simulator.run()
    assert simulator.robot.name.startswith("borinot")
    assert result.rotor_thrusts.shape[1] == 4  # the scenario's fallback layout: the URDF declares no rotors
    assert result.status is ExitStatus.COMPLETED
    assert summarize(result)["position_rmse_m"] < 0.03


# -- scenario files ---------------------------------------------------------------------------------
TOML_SCENARIO = """
name = "my-gusty-hover"
description = "hover at 1.5 m; the arm moves; a gust"
duration = 3.0
controller = "se3"
compensation = "observer"

[initial]
p_WB = [0.0, 0.0, 1.5]

[references.position]
type = "constant"
values = [0.0, 0.0, 1.5]

[references.arm]
type = "waypoints"
initial = [0.0, 0.0]
transitions = [[0.5, 2.0, [0.6, -0.4]]]

[[events]]
type = "gust"
start = 1.0
end = 2.0
force_W = [1.0, 0.0, 0.0]

[[events]]
type = "payload"
time = 2.5
mass = 0.05

[sim]
dt = 5e-4
log_dt = 0.01
"""

YAML_SCENARIO = """
name: yaml-hover
duration: 1.0
controller: thesis
references:
  position: {type: constant, values: [0.0, 0.0, 1.0]}
initial:
  p_WB: [0.0, 0.0, 1.0]
"""


def test_a_toml_scenario_file_round_trips(tmp_path):
    path = tmp_path / "gusty.toml"
    path.write_text(TOML_SCENARIO)
    scenario = load_scenario(path)
    assert scenario.name == "my-gusty-hover" and len(scenario.events) == 2
    result = Simulator(scenario).run()
    assert result.status is ExitStatus.COMPLETED
    parameters = result.meta["parameters"]
    assert result.meta["scenario"] == "my-gusty-hover"
    assert parameters["controller"] == "se3" and parameters["duration"] == 3.0
    assert parameters["references"]["arm"]["transitions"] == [[0.5, 2.0, [0.6, -0.4]]]
    assert [e["type"] for e in parameters["events"]] == ["gust", "payload"]
    np.testing.assert_allclose(result.q_arm_ref[-1], [0.6, -0.4], rtol=0, atol=1e-12)
    assert result.payload_mass[-1] == pytest.approx(0.05)


def test_a_yaml_scenario_file_runs_from_the_command_line(tmp_path, capsys):
    path = tmp_path / "hover.yaml"
    path.write_text(YAML_SCENARIO)
    assert main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-plots", "--quiet"]) == 0
    assert "yaml-hover: completed 1 s" in capsys.readouterr().out


@pytest.mark.parametrize(
    "edit, message",
    [
        (("duration = 3.0", "durration = 3.0"), r"gusty.toml:4: field 'durration': unknown field"),
        (("duration = 3.0", "duration = -3.0"), r"gusty.toml:4: field 'duration': duration must be positive"),
        (('controller = "se3"', 'controller = "pid"'), r"gusty.toml:5: field 'controller': unknown controller 'pid'"),
        (('type = "waypoints"', 'type = "spline"'), r"field 'references.arm': unknown profile type 'spline'"),
        (("mass = 0.05", "mass = -0.05"), r"field 'events': events\[1\]: payload mass must be positive"),
        (('type = "gust"', 'type = "storm"'), r"field 'events': events\[0\]: needs type = 'payload', 'gust', 'grip' or 'release'"),
        (("dt = 5e-4", "dt = 0"), r"field 'sim.dt': dt must be positive"),
        (("[initial]", "[initial\n"), r"gusty.toml: malformed TOML"),
        (("p_WB = [0.0, 0.0, 1.5]", "p_WB = [0.0, 1.5]"), r"field 'initial.p_WB': initial p_WB: needs 3 components"),
    ],
)
def test_a_malformed_scenario_file_is_refused_with_line_and_field(tmp_path, edit, message):
    path = tmp_path / "gusty.toml"
    old, new = edit
    assert old in TOML_SCENARIO
    path.write_text(TOML_SCENARIO.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as refused:
        load_scenario(path)
    assert "\n" not in str(refused.value)


def test_a_malformed_scenario_file_exits_2_in_one_line(tmp_path, capsys):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nduration: [1\n")
    assert main(["simulate", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "broken.yaml: malformed YAML at line" in err[0]


def test_literal_form_exists_only_for_the_thesis():
    with pytest.raises(ConfigError, match="has no literal form"):
        scenarios.get("arm-sweep", literal=True)
