"""Issue 11 section 2: first-order motor dynamics and linear body drag, between the
stack and the plant; off by default."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerialmanip import frames
from aerialmanip.errors import ConfigError
from aerialmanip.model import shipped_urdf
from aerialmanip.runner import load_scenario
from aerialmanip.sim.plant_effects import PlantEffects, check_plant
from aerialmanip.sim.simulator import Simulator


def test_plant_effects_are_off_by_default(robot):
    for name in ("thesis-4.1", "arm-sweep", "figure8-grasp"):
        assert Simulator(load_scenario(name), robot=robot).plant_effects is None


def test_a_motor_follows_a_thrust_step_with_its_time_constant(robot):
    tau_up, tau_down, dt = 0.03, 0.06, 1e-4
    effects = PlantEffects(robot.rotors, time_up=[tau_up], time_down=[tau_down])
    k_f = robot.rotors[0].thrust_coefficient
    f0, f1 = np.full(4, 5.0), np.full(4, 8.0)
    zeros = np.zeros(robot.nv)
    effects.apply(zeros, f0, zeros, dt)  # the rotors start at the first command's speed
    w0, w1 = math.sqrt(5.0 / k_f), math.sqrt(8.0 / k_f)
    steps = int(round(tau_up / dt))
    for _ in range(steps):
        tau = effects.apply(zeros, f1, zeros, dt)
    # After one time constant the speed has covered 1 - 1/e of the step (exact solution).
    expected_w = w1 + (w0 - w1) * math.exp(-1.0)
    np.testing.assert_allclose(effects.rotor_speeds, expected_w, rtol=1e-9)
    # thrust k_f w^2 per rotor, along z, no torque (symmetric X, equal rotors)
    assert tau[2] == pytest.approx(4 * k_f * expected_w**2, rel=1e-9)
    np.testing.assert_allclose(tau[3:6], 0.0, atol=1e-12)
    # slowing down uses the other time constant
    for _ in range(int(round(tau_down / dt))):
        effects.apply(zeros, f0, zeros, dt)
    w_start = expected_w
    np.testing.assert_allclose(effects.rotor_speeds, w0 + (w_start - w0) * math.exp(-1.0), rtol=1e-9)


def test_the_yaw_torque_follows_the_rotor_speeds(robot):
    effects = PlantEffects(robot.rotors, time_up=[0.02])
    zeros = np.zeros(robot.nv)
    thrusts = np.array([6.0, 6.0, 7.0, 7.0])  # the cw rotors (2, 3) pull harder: ccw yaw torque
    tau = effects.apply(zeros, thrusts, zeros, 1e-3)
    rotor = robot.rotors[0]
    k_tau = rotor.moment_coefficient * rotor.thrust_coefficient  # N m / (rad/s)^2
    w2 = thrusts / rotor.thrust_coefficient
    spins = np.array([r.spin for r in robot.rotors])
    assert tau[5] == pytest.approx(float(np.sum(-spins * k_tau * w2)), rel=1e-12)
    assert tau[5] > 0


def test_commands_beyond_the_speed_limit_are_held_at_it(robot):
    effects = PlantEffects(robot.rotors, time_up=[1e-6])
    zeros = np.zeros(robot.nv)
    tau = effects.apply(zeros, np.full(4, 100.0), zeros, 1e-3)
    np.testing.assert_allclose(effects.rotor_speeds, [r.max_rotor_speed for r in robot.rotors])
    assert tau[2] == pytest.approx(sum(r.max_thrust for r in robot.rotors))


def test_linear_drag_opposes_the_body_velocity(robot):
    effects = PlantEffects(robot.rotors, drag_B=[0.3, 0.4, 0.5])
    v = np.zeros(robot.nv)
    v[:3] = (1.0, -2.0, 0.5)
    tau = effects.apply(np.zeros(robot.nv), np.zeros(4), v, 1e-3)
    np.testing.assert_allclose(tau[:3], [-0.3, 0.8, -0.25])


def _observer_response(t, disturbance_W, F_hat_0, K_ve=10.0, K_F=25.0):
    """The force observer's estimate of a disturbance (n, 3) m/s^2 by its error system
    F_hat'' + K_ve F_hat' + K_F F_hat = K_F F (docs/observers.md), per axis."""
    from scipy import signal

    system = signal.StateSpace([[0.0, 1.0], [-K_F, -K_ve]], [[0.0], [K_F]], [[1.0, 0.0]], [[0.0]])
    return np.column_stack([signal.lsim(system, disturbance_W[:, i], t, X0=[F_hat_0[i], 0.0])[1] for i in range(3)])


def test_the_force_observer_sees_drag_as_a_disturbance(robot):
    # Figure-eight at up to 1 m/s with drag: the observer estimates the arm's reaction
    # PLUS the drag's acceleration R_WB (-D v_B) / m_B, through its own linear dynamics.
    drag = np.array([0.6, 0.6, 0.6])
    scenario = load_scenario("figure8-grasp").replace(duration=6.0, plant={"drag_B": drag.tolist()})
    result = Simulator(scenario, robot=robot).run()
    drag_W = np.array([frames.rotation_from_quat_xyzw(q[frames.QUAT_WB]) @ (-drag * v[:3]) / robot.base_mass
                       for q, v in zip(result.q, result.v)])
    rows = result.t > 2.0  # the filter's start has decayed (e^-5t (1 + 5t) < 5e-4)
    rms = lambda x: float(np.sqrt(np.mean(np.sum(x[rows] ** 2, axis=1))))  # noqa: E731
    with_drag = _observer_response(result.t, result.F_true_W + drag_W, result.F_hat_W[0])
    without_drag = _observer_response(result.t, result.F_true_W, result.F_hat_W[0])
    assert rms(drag_W) > 0.1  # m/s^2: the drag is there
    # Measured 4.8e-4 m/s^2 (the same as without drag: sampling); leaving the drag out: 0.17.
    assert rms(result.F_hat_W - with_drag) < 2e-3
    assert rms(result.F_hat_W - without_drag) > 0.05


def test_a_vehicle_flies_with_motor_lag_and_the_observers_absorb_it(robot):
    base = load_scenario("arm-sweep").replace(duration=4.0)
    lagged = Simulator(base.replace(plant={"motor_time_constant": 0.03}), robot=robot)
    result = lagged.run()
    assert lagged.plant_effects.motors and result.status.value == "completed"
    # Measured 0.51 cm largest error (0.50 cm ideal); a lag the stack could not live with diverges.
    assert np.max(np.linalg.norm(result.q[:, :3] - result.p_ref_W, axis=1)) < 0.02


UP, DOWN, DRAG = (0.02, 0.025, 0.03, 0.035), (0.04, 0.045, 0.05, 0.055), (0.3, 0.4, 0.5)


def _urdf_with(tmp_path, up=UP, down=DOWN, drag=DRAG, name="declared.urdf"):
    """The shipped URDF with per-rotor time constants and a body-drag block added (None: left out)."""
    text = shipped_urdf().read_text()
    for i in range(4):
        lag = "" if up is None else f"<timeConstantUp>{up[i]}</timeConstantUp>"
        lag += "" if down is None else f"<timeConstantDown>{down[i]}</timeConstantDown>"
        text = text.replace(f"<motorNumber>{i}</motorNumber>", f"{lag}<motorNumber>{i}</motorNumber>")
    if drag is not None:
        block = ('<gazebo><plugin name="body_drag" filename="aerialmanip_body_drag"><linkName>base_link</linkName>'
                 f'<linearDragCoefficients>{" ".join(map(str, drag))}</linearDragCoefficients></plugin></gazebo>')
        text = text.replace("</robot>", block + "</robot>")
    path = tmp_path / name
    path.write_text(text)
    return path


def test_time_constants_and_drag_come_from_the_urdf(tmp_path):
    effects = Simulator(load_scenario("arm-sweep").replace(robot=str(_urdf_with(tmp_path)), duration=0.1)).plant_effects
    assert effects.motors
    np.testing.assert_array_equal(effects.time_up, UP)
    np.testing.assert_array_equal(effects.time_down, DOWN)
    np.testing.assert_array_equal(effects.drag_B, DRAG)


def test_a_urdf_with_lag_and_drag_flies_like_the_same_plant_table(tmp_path, robot):
    base = load_scenario("arm-sweep").replace(duration=1.0)
    declared = Simulator(base.replace(robot=str(_urdf_with(tmp_path)))).run()
    table = Simulator(base.replace(plant={"motor_time_constant": list(UP), "motor_time_constant_down": list(DOWN),
                                          "drag_B": list(DRAG)}), robot=robot).run()
    assert declared.status.value == table.status.value == "completed"
    # The same numbers through either declaration; leaving the lag and drag out moves v by far more.
    np.testing.assert_allclose(declared.q, table.q, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(declared.v, table.v, rtol=0.0, atol=1e-12)
    ideal = Simulator(base, robot=robot).run()
    assert np.max(np.abs(ideal.v - table.v)) > 1e-4


@pytest.mark.parametrize("plant, up, down, drag", [
    (None, UP, DOWN, DRAG),                                               # the URDF's values
    ({"motor_time_constant": 0.05}, [0.05] * 4, [0.05] * 4, DRAG),        # the table's lag, the same both ways
    ({"motor_time_constant_down": 0.07}, UP, [0.07] * 4, DRAG),           # only the slowing-down constant
    ({"motor_time_constant": 0.05, "motor_time_constant_down": 0.06}, [0.05] * 4, [0.06] * 4, DRAG),
    ({"drag_B": [0.1, 0.1, 0.2]}, UP, DOWN, (0.1, 0.1, 0.2)),              # the table's drag, the URDF's lag
    ({"drag_B": [0.0, 0.0, 0.0]}, UP, DOWN, None),                         # zero drag turns the URDF's off
], ids=["urdf", "table-up", "table-down-only", "table-both", "table-drag", "table-drag-off"])
def test_the_plant_table_overrides_the_urdf_field_by_field(plant, up, down, drag, tmp_path):
    scenario = load_scenario("arm-sweep").replace(robot=str(_urdf_with(tmp_path)), plant=plant, duration=0.1)
    effects = Simulator(scenario).plant_effects
    np.testing.assert_array_equal(effects.time_up, up)
    np.testing.assert_array_equal(effects.time_down, down)
    if drag is None:
        assert effects.drag_B is None
    else:
        np.testing.assert_array_equal(effects.drag_B, drag)


def test_a_urdf_lag_without_timeconstantdown_is_the_same_both_ways(tmp_path):
    urdf = _urdf_with(tmp_path, down=None, drag=None)
    effects = Simulator(load_scenario("arm-sweep").replace(robot=str(urdf), duration=0.1)).plant_effects
    np.testing.assert_array_equal(effects.time_down, UP)
    assert effects.drag_B is None


def test_a_down_constant_alone_needs_a_lag_to_slow(robot):
    with pytest.raises(ConfigError, match="plant.motor_time_constant_down needs a speed-up time constant"):
        Simulator(load_scenario("arm-sweep").replace(plant={"motor_time_constant_down": 0.05}), robot=robot)


def test_a_rotor_layout_that_replaces_the_urdf_rotors_flies_them_ideal(tmp_path):
    layout = {"type": "x", "arm_length": 0.25, "max_thrust": 13.5, "moment_coefficient": 0.016, "replace_urdf": True}
    scenario = load_scenario("arm-sweep").replace(robot=str(_urdf_with(tmp_path)), rotor_layout=layout, duration=0.1)
    effects = Simulator(scenario).plant_effects
    assert not effects.motors  # the time constants belong to the URDF's rotors
    np.testing.assert_array_equal(effects.drag_B, DRAG)  # the drag to the body


@pytest.mark.parametrize("plant, message", [
    ({"motor_lag": 0.03}, "plant.motor_lag: unknown field"),
    ({"motor_time_constant": 0.0}, "plant.motor_time_constant must be positive"),
    ({"motor_time_constant": "fast"}, "plant.motor_time_constant must be a number"),
    ({"motor_time_constant": float("nan")}, "must be positive and finite, got nan"),
    ({"drag_B": [0.1, 0.2]}, "plant.drag_B must be 3 non-negative numbers"),
    ({"drag_B": [-0.1, 0.2, 0.3]}, "plant.drag_B must be 3 non-negative numbers"),
    ([0.03], "plant must be a table"),
])
def test_a_bad_plant_table_is_refused(plant, message):
    with pytest.raises(ConfigError, match=message):
        check_plant(plant)


def test_time_constants_sized_differently_from_the_rotors_are_refused(robot):
    match = "plant.motor_time_constant has 3 entries, robot 'aerial_manipulator' from .*aerial_manipulator.urdf has 4 rotors"
    with pytest.raises(ConfigError, match=match):
        Simulator(load_scenario("arm-sweep").replace(plant={"motor_time_constant": [0.02, 0.02, 0.02]}), robot=robot)


def test_motor_dynamics_need_rotors(borinot):
    with pytest.raises(ConfigError, match="motor dynamics need rotors"):
        Simulator(load_scenario("arm-sweep").replace(robot="borinot", rotor_layout=None, plant={"motor_time_constant": 0.02}),
                  robot=borinot)


def test_info_shows_what_the_urdf_declares(tmp_path, robot):
    from aerialmanip.cli import describe
    from aerialmanip.robot import load

    declared = describe(load(str(_urdf_with(tmp_path))))
    assert [r["time_constant_up"] for r in declared["rotors"]] == list(UP)
    assert [r["time_constant_down"] for r in declared["rotors"]] == list(DOWN)
    assert declared["drag_B"] == list(DRAG)
    shipped = describe(robot)  # the shipped vehicle declares neither: today's numbers stand
    assert shipped["drag_B"] is None and all(r["time_constant_up"] is None for r in shipped["rotors"])
