"""Issue 11: gains as tables in scenario files (a named set plus overrides) and --gains FILE."""

from __future__ import annotations

import numpy as np
import pytest

from aerialmanip.cli import main
from aerialmanip.errors import ConfigError
from aerialmanip.runner import load_scenario, scenario_from_arguments
from aerialmanip.sim.simulator import Simulator
from aerialmanip.stack.gains import SECTIONS, check_gains, gain_set

OVERRIDES = {
    "set": "default",
    "position": {"Kv": [20.0, 20.0, 25.0]},
    "angular_velocity": {"K1": 40.0},
    "joint": {"Kp": [7.0, 3.0]},
    "force_observer": {"K_F": 16.0, "K_ve": 8.0},
    "torque_observer": {"K2": 60.0},
    "se3": {"k_x": 30.0},
}


def test_every_controller_and_observer_has_a_gain_table():
    assert set(SECTIONS) == {"position", "angular_velocity", "joint", "force_observer", "torque_observer", "se3"}


def test_overrides_replace_only_the_named_gains(robot):
    base, changed = gain_set("default", robot), gain_set(OVERRIDES, robot)
    assert changed.position.Kv == (20.0, 20.0, 25.0) and changed.position.Kp == base.position.Kp
    assert changed.angular_velocity.K1 == (40.0,) * 3
    assert changed.joint.Kp == (7.0, 3.0) and changed.joint.Kd == base.joint.Kd
    assert changed.force_observer.K_F == (16.0,) * 3 and changed.force_observer.K_ve == (8.0,) * 3
    assert changed.torque_observer.K2 == (60.0,) * 3 and changed.torque_observer.l1 == base.torque_observer.l1
    assert changed.se3.k_x == (30.0,) * 3 and changed.se3.k_R == base.se3.k_R
    assert changed.name == "default+overrides"


def test_the_stack_flies_with_the_overridden_gains(robot):
    scenario = load_scenario("arm-sweep").replace(duration=0.2, gains={"set": "table-4.1", "se3": {"k_x": 30.0}})
    simulator = Simulator(scenario, robot=robot)
    assert simulator.stack.gains.force_observer.K_F == (2.0,) * 3  # Table 4.1's
    assert simulator.stack.gains.se3.k_x == (30.0,) * 3
    result = simulator.run()
    assert result.meta["gains"]["se3"]["k_x"] == [30.0] * 3
    assert result.meta["gains"]["observer_integrator"] == "explicit"


@pytest.mark.parametrize("table, message", [
    ({"set": "fancy"}, "unknown gain set 'fancy'"),
    ({"set": 3}, "gains.set must be a gain-set name"),
    ({"positon": {"Kp": 1.0}}, "gains.positon: unknown field"),
    ({"position": {"Kq": 1.0}}, "gains.position.Kq: unknown gain; expected one of Kp, Kv"),
    ({"position": {"Kp": -1.0}}, "gains.position.Kp: PositionGains.Kp must be positive"),
    ({"position": {"Kp": [1.0, 2.0]}}, "gains.position.Kp: PositionGains.Kp must be a number or a 3-vector"),
    ({"force_observer": {"K_F": float("nan")}}, "gains.force_observer.K_F"),
    ({"torque_observer": {"eps": "small"}}, "gains.torque_observer.eps must be a number"),
    ({"se3": {"k_R": True}}, "gains.se3.k_R must be a number"),
    ({"joint": 5.0}, "gains.joint must be a table"),
    ({"observer_integrator": "rk4"}, "gains.observer_integrator: 'rk4' is not one of implicit, explicit"),
    ([1, 2], "gains must be a gain-set name or a table"),
])
def test_a_bad_gain_table_is_refused_in_one_line(table, message):
    with pytest.raises(ConfigError, match=message) as error:
        check_gains(table)
    assert "\n" not in str(error.value)


def test_joint_gains_sized_differently_from_the_arm_are_refused_before_the_run(robot):
    with pytest.raises(ConfigError, match="gains.joint.Kp has 3 entries, robot .aerial_manipulator. from .*aerial_manipulator.urdf has 2 arm joints"):
        Simulator(load_scenario("arm-sweep").replace(gains={"joint": {"Kp": [1.0, 2.0, 3.0]}}), robot=robot)


def test_a_scenario_file_carries_its_gain_table(tmp_path):
    path = tmp_path / "tuned.toml"
    path.write_text(
        'name = "tuned"\nduration = 1.0\n[references.position]\ntype = "constant"\nvalues = [0.0, 0.0, 1.0]\n'
        '[initial]\np_WB = [0.0, 0.0, 1.0]\n[gains]\nset = "default"\n[gains.force_observer]\nK_F = 16.0\n'
    )
    assert load_scenario(path).gains == {"set": "default", "force_observer": {"K_F": [16.0, 16.0, 16.0]}}
    path.write_text(path.read_text().replace("K_F = 16.0", "K_F = -16.0"))
    with pytest.raises(ConfigError, match=r"tuned.toml:\d+: field 'gains': gains.force_observer.K_F"):
        load_scenario(path)


@pytest.mark.parametrize("suffix, text", [
    (".toml", "set = 'default'\n[force_observer]\nK_F = 16.0\n"),
    (".yaml", "gains:\n  force_observer:\n    K_F: 16.0\n"),
    (".json", '{"force_observer": {"K_F": 16.0}}'),
])
def test_gains_option_takes_a_file(tmp_path, suffix, text):
    path = tmp_path / f"gains{suffix}"
    path.write_text(text)
    scenario = scenario_from_arguments("arm-sweep", gains=str(path))
    assert scenario.gains["force_observer"] == {"K_F": [16.0] * 3}
    assert scenario_from_arguments("arm-sweep", gains="table-4.1").gains == "table-4.1"


def test_gains_file_errors_name_the_file(tmp_path, capsys):
    path = tmp_path / "gains.toml"
    path.write_text("[se3]\nk_W = 0\n")
    assert main(["simulate", "arm-sweep", "--gains", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "gains.se3.k_W" in err[0]
    assert main(["simulate", "arm-sweep", "--gains", str(tmp_path / "none.toml"), "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.toml" in err[0]


def test_overridden_gains_change_the_flight(robot):
    base = load_scenario("arm-sweep").replace(duration=1.5, observer_initial="zero")
    slow = Simulator(base.replace(gains={"force_observer": {"K_F": 4.0, "K_ve": 4.0}}), robot=robot).run()
    fast = Simulator(base, robot=robot).run()
    sag = lambda r: float(np.max(np.abs(r.q[:, 2] - r.p_ref_W[:, 2])))  # noqa: E731
    # A slower force observer (2 rad/s instead of 5) learns the arm's weight later: a deeper sag.
    assert sag(slow) > 1.5 * sag(fast)
