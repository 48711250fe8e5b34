"""The coupled simulator: the thesis's claims, conservation laws, convergence in dt, stops.

Tolerances are stated where they are asserted; the runs are short or shared.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import aerialmanip
from aerialmanip.stack import ControlStack
from aerialmanip import frames, scenarios
from aerialmanip.errors import ConfigError
from aerialmanip.sim import ExitStatus, Gust, InitialState, Payload, References, Scenario, SimConfig, SimResult
from aerialmanip.sim.simulator import Simulator
from aerialmanip.sim.summary import summarize
from aerialmanip.trajectories import Constant, Transition, Waypoints
from .conftest import ZeroInput

PAYLOAD_WEIGHT_PER_BODY_MASS = 0.1 * frames.GRAVITY / 2.5  # m/s^2: the 100 g pick-up seen by F_a


@pytest.fixture(scope="module")
def run_4_1() -> SimResult:
    return Simulator(scenarios.get("thesis-4.1")).run()


@pytest.fixture(scope="module")
def run_4_2() -> SimResult:
    return Simulator(scenarios.get("thesis-4.2")).run()


def _window(result: SimResult, start: float, end: float) -> np.ndarray:
    return (result.t >= start) & (result.t <= end)


# -- the thesis's claims -----------------------------------------------------------------------
def test_thesis_4_1_climbs_to_3_m_and_holds_it(run_4_1):
    assert run_4_1.status is ExitStatus.COMPLETED
    after_climb = _window(run_4_1, 4.0, 14.0)
    z_error = np.abs(run_4_1.q[after_climb, 2] - 3.0)
    # m, arm routine and pick-up included.  Measured 2.4 mm; the bound is about twice that, so
    # that a thrust law using the total mass (arm included) instead of the body's m_B, which
    # pre-compensates the arm twice and gives 8.2 mm, fails here.
    assert z_error.max() < 0.005


def test_thesis_4_1_joints_reach_40_and_30_degrees(run_4_1):
    for time, joint, target in ((6.0, 0, 40.0), (9.5, 0, 40.0), (9.5, 1, 30.0), (13.5, 0, 0.0), (13.5, 1, 0.0)):
        i = np.searchsorted(run_4_1.t, time)
        # measured at most 0.006 deg: 0.05 deg leaves room for integrator round-off, not for a wrong law
        assert abs(math.degrees(run_4_1.q[i, 7 + joint]) - target) < 0.05, (time, joint)


def test_thesis_4_1_force_estimate_tracks_truth_and_steps_by_the_payload(run_4_1):
    summary = summarize(run_4_1)
    assert summary["force_observer_rmse_m_s2"] < 0.1
    before = run_4_1.F_hat_W[_window(run_4_1, 8.5, 10.0), 2].mean()
    after = run_4_1.F_hat_W[_window(run_4_1, 12.5, 14.0), 2].mean()
    np.testing.assert_allclose(after - before, -PAYLOAD_WEIGHT_PER_BODY_MASS, rtol=0, atol=0.01)
    truth_step = run_4_1.F_true_W[_window(run_4_1, 12.5, 14.0), 2].mean() - run_4_1.F_true_W[_window(run_4_1, 8.5, 10.0), 2].mean()
    np.testing.assert_allclose(truth_step, -PAYLOAD_WEIGHT_PER_BODY_MASS, rtol=0, atol=0.005)


def test_thesis_4_1_angular_velocity_error_converges(run_4_1):
    error = np.linalg.norm(run_4_1.v[:, 3:6] - run_4_1.w_ref_B, axis=1)
    assert error[_window(run_4_1, 13.0, 14.0)].max() < 1e-3  # rad/s
    assert error.max() < 0.1


def test_thesis_4_2_angular_velocity_tracks_the_reference(run_4_2):
    assert run_4_2.status is ExitStatus.COMPLETED
    error = np.linalg.norm(run_4_2.v[:, 3:6] - run_4_2.w_ref_B, axis=1)
    assert error[run_4_2.t >= 1.0].max() < 2e-3  # rad/s, on a 0.05 rad/s reference
    assert abs(run_4_2.q[-1, 2] - 3.0) < 0.01  # z held while the thrust vector swings


def test_torque_estimate_tracks_truth_at_rest(run_4_1):
    still = _window(run_4_1, 13.0, 14.0)
    np.testing.assert_allclose(run_4_1.T_hat_B[still], run_4_1.T_true_B[still], rtol=0, atol=0.05)


# -- hover with the arm moving ----------------------------------------------------------------------
def _hover_with_arm_sweep(duration=6.0, **changes) -> Scenario:
    sweep = Waypoints((0.0, 0.0), (Transition(0.5, 2.0, (1.2, -0.8)), Transition(2.5, 4.0, (-0.6, 1.2)), Transition(4.5, 5.5, (0.0, 0.0))))
    base = Scenario(
        name="hover-sweep", duration=duration, initial=InitialState(p_WB=(0.0, 0.0, 1.0)),
        references=References(position=Constant((0.0, 0.0, 1.0)), arm=sweep), transient=0.0,
    )
    return base.replace(**changes)


def test_hover_with_the_arm_sweeping_keeps_altitude():
    result = Simulator(_hover_with_arm_sweep()).run()
    assert result.status is ExitStatus.COMPLETED
    assert np.abs(result.q[:, 2] - 1.0).max() < 0.01  # m: the thesis controller regulates z only
    assert summarize(result)["max_tilt_deg"] < 5.0


# -- physics of the plant -------------------------------------------------------------------------------


def test_the_zero_input_stack_meets_the_contract(robot):
    assert isinstance(ZeroInput(robot), ControlStack)


def _free_flight(dt: float, integrator: str, duration: float = 2.0):
    robot = aerialmanip.load()
    robot.model.gravity = pin.Motion.Zero()
    scenario = Scenario(
        name="free", duration=duration, references=References(position=Constant((0.0, 0.0, 0.0))),
        initial=InitialState(p_WB=(0.0, 0.0, 0.0), v_W=(0.3, -0.2, 0.1), w_B=(1.0, -2.0, 3.0), q_arm=(0.4, -0.3)),
        sim=SimConfig(dt=dt, control_dt=dt, log_dt=0.1, integrator=integrator),
    )
    simulator = Simulator(scenario, robot=robot, stack=ZeroInput(robot))
    simulator.v[6:] = (2.0, -3.0)  # the arm swings too
    simulator.run()
    return robot, simulator


@pytest.mark.parametrize("integrator, tolerance", [("rk4", 1e-7), ("euler", 1e-2)])
def test_free_motion_conserves_energy_and_momentum(integrator, tolerance):
    """No gravity, no input: energy and momentum are constant (drift stated per second)."""
    robot, simulator = _free_flight(dt=1e-3, integrator=integrator)
    result = simulator.result()
    energies = np.array([robot.mechanical_energy(q, v) for q, v in zip(result.q, result.v)])
    momenta = np.array([np.concatenate(robot.centroidal_momentum(q, v)) for q, v in zip(result.q, result.v)])
    duration = result.t[-1]
    assert np.ptp(energies) / energies[0] / duration < tolerance
    linear_scale = np.linalg.norm(momenta[0, :3])
    assert np.ptp(momenta[:, :3], axis=0).max() / linear_scale / duration < tolerance
    angular_scale = np.linalg.norm(momenta[0, 3:])
    assert np.ptp(momenta[:, 3:], axis=0).max() / angular_scale / duration < 10 * tolerance


def test_a_world_frame_gust_on_a_spinning_body_delivers_its_impulse():
    """Momentum gained = force_W x duration, though the body turns between control ticks."""
    robot = aerialmanip.load()
    robot.model.gravity = pin.Motion.Zero()
    force_W = np.array([1.0, 0.0, 0.0])
    scenario = Scenario(
        name="spin-gust", duration=1.0, references=References(position=Constant((0.0, 0.0, 0.0))),
        initial=InitialState(w_B=(0.0, 0.0, 3.0)), events=(Gust(start=0.0, end=0.5, force_W=tuple(force_W)),),
        sim=SimConfig(dt=1e-3, control_dt=0.1, log_dt=0.1, integrator="rk4"),
    )
    simulator = Simulator(scenario, robot=robot, stack=ZeroInput(robot))
    result = simulator.run()
    start, end = (np.concatenate(robot.centroidal_momentum(q, v))[:3] for q, v in ((result.q[0], result.v[0]), (result.q[-1], result.v[-1])))
    np.testing.assert_allclose(end - start, 0.5 * force_W, rtol=0, atol=2e-3)  # N s


def _final_state_error(dt: float, integrator: str, reference_dt: float = 1.25e-4):
    _, coarse = _free_flight(dt, integrator, duration=1.0)
    _, fine = _free_flight(reference_dt, "rk4", duration=1.0)
    return np.linalg.norm(pin.difference(coarse.model, fine.q, coarse.q))


def test_rk4_converges_at_fourth_order_on_the_manifold():
    errors = [_final_state_error(dt, "rk4") for dt in (4e-3, 2e-3)]
    ratio = errors[0] / errors[1]
    assert 12.0 < ratio < 20.0, errors  # 2^4 = 16


def test_semi_implicit_euler_converges_at_first_order():
    errors = [_final_state_error(dt, "euler") for dt in (2e-3, 1e-3)]
    ratio = errors[0] / errors[1]
    assert 1.7 < ratio < 2.3, errors


def test_closed_loop_results_at_dt_and_half_dt_agree():
    """thesis-4.1's first 6 s (climb and shoulder move) at dt and dt/2, control at 1 kHz."""
    base = scenarios.get("thesis-4.1").replace(duration=6.0)
    coarse = Simulator(base).run()
    fine = Simulator(base.replace(sim={"dt": base.sim.dt / 2})).run()
    np.testing.assert_allclose(coarse.t, fine.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(coarse.q[:, :3], fine.q[:, :3], rtol=0, atol=1e-6)  # m
    np.testing.assert_allclose(coarse.q[:, 7:], fine.q[:, 7:], rtol=0, atol=1e-6)  # rad


# -- events -----------------------------------------------------------------------------------------
def test_a_constant_gust_is_estimated_by_the_force_observer():
    force_W = (1.5, -1.0, 0.5)
    scenario = _hover_with_arm_sweep(duration=8.0).replace(
        references=References(position=Constant((0.0, 0.0, 1.0)), arm=Constant((0.0, 0.0))),
        events=(Gust(start=2.0, end=100.0, force_W=force_W),),
    )
    result = Simulator(scenario).run()
    settled = result.t > 6.0
    arm_part = result.F_true_W[settled].mean(axis=0)  # the arm's own share of F_a (its weight)
    np.testing.assert_allclose(result.F_hat_W[settled].mean(axis=0) - arm_part, np.array(force_W) / 2.5, rtol=0, atol=5e-3)


def test_payload_adds_its_weight_to_the_plant():
    scenario = _hover_with_arm_sweep(duration=1.0).replace(
        references=References(position=Constant((0.0, 0.0, 1.0)), arm=Constant((0.0, 0.0))),
        events=(Payload(time=0.5, mass=0.25),),
    )
    simulator = Simulator(scenario)
    simulator.run()
    np.testing.assert_allclose(pin.computeTotalMass(simulator.model), 2.7 + 0.25, rtol=0, atol=1e-12)
    np.testing.assert_allclose(simulator.robot.total_mass, 2.7, rtol=0, atol=1e-12)  # the robot is not touched
    result = simulator.result()
    assert result.payload_mass[result.t < 0.5].max() == 0.0 and result.payload_mass[-1] == 0.25


# -- the step API, logging and stops ----------------------------------------------------------------------------
def test_stepping_and_running_in_pieces_give_one_run():
    scenario = _hover_with_arm_sweep(duration=1.0)
    whole = Simulator(scenario).run()
    pieces = Simulator(scenario)
    pieces.run(until=0.3)
    for _ in range(7):
        assert pieces.step()
    pieces.run()
    split = pieces.result()
    np.testing.assert_allclose(split.q, whole.q, rtol=0, atol=0)
    assert split.status is ExitStatus.COMPLETED and not pieces.step()


def test_log_size_depends_on_duration_and_log_rate_only():
    scenario = _hover_with_arm_sweep(duration=1.0)
    for dt in (5e-4, 2.5e-4):
        result = Simulator(scenario.replace(sim={"dt": dt, "log_dt": 0.01})).run()
        assert len(result) == 101


def test_a_diverging_run_stops_with_its_status_and_keeps_its_data(tmp_path):
    """Table 4.1's arm gains sampled at 1 kHz: the arm loop's pole at -2.6e5 1/s blows up."""
    scenario = scenarios.get("thesis-4.1", literal=True).replace(sim={"dt": 1e-3, "control_dt": 1e-3, "joint_control_dt": 1e-3, "log_dt": 1e-3})
    result = Simulator(scenario).run()
    assert result.status is ExitStatus.DIVERGED
    assert result.message.startswith("diverged at t = ")
    assert 1 <= len(result) < 14000
    assert np.all(np.isfinite(result.q))
    saved = SimResult.load(result.save(tmp_path / "result.npz"))
    assert saved.status is ExitStatus.DIVERGED and len(saved) == len(result)
    assert summarize(saved)["status"] == "diverged"


def test_interrupting_a_run_keeps_what_was_computed():
    simulator = Simulator(_hover_with_arm_sweep(duration=2.0))

    def interrupt(t, duration):
        if t > 0.5:
            raise KeyboardInterrupt

    result = simulator.run(progress=interrupt)
    assert result.status is ExitStatus.INTERRUPTED
    assert 0.5 < result.t[-1] < 2.0


def test_result_round_trips_through_npz(tmp_path, run_4_2):
    path = run_4_2.save(tmp_path / "r.npz")
    loaded = SimResult.load(path)
    assert loaded.meta == run_4_2.meta
    for key, value in run_4_2.channels.items():
        np.testing.assert_array_equal(loaded.channels[key], value)
    assert loaded.meta["parameters"]["name"] == "thesis-4.2" and loaded.meta["version"] == aerialmanip.__version__


def test_a_corrupt_result_file_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip at all")
    with pytest.raises(aerialmanip.AerialManipError, match="bad.npz: not a readable result file"):
        SimResult.load(bad)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: SimConfig(dt=0.0), "dt must be positive"),
        (lambda: SimConfig(dt=float("nan")), "sim.dt must be positive and finite, got nan"),
        (lambda: SimConfig(dt=1e-3, control_dt=1.5e-3), "control_dt = 0.0015 s must be a whole multiple of dt"),
        (lambda: SimConfig(integrator="leapfrog"), "unknown integrator 'leapfrog'"),
        (lambda: scenarios.get("thesis-9"), "unknown scenario 'thesis-9'"),
        (lambda: Payload(time=1.0, mass=-0.1), "payload.mass must be positive"),
        (lambda: Gust(start=2.0, end=1.0), "gust end 1.0 s must be after its start"),
        (lambda: scenarios.get("thesis-4.1").replace(controller="pid"), "unknown controller 'pid'"),
        (lambda: Simulator(scenarios.get("thesis-4.1").replace(gains="fast")), "unknown gain set 'fast'"),
    ],
)
def test_invalid_configuration_is_refused_with_one_line(make, message):
    with pytest.raises(ConfigError, match=message) as refused:
        make()
    assert "\n" not in str(refused.value)


def test_negative_gains_are_refused():
    from aerialmanip.control import PositionGains

    with pytest.raises(ConfigError, match="Kp"):
        PositionGains(Kp=-1.0)


@pytest.mark.parametrize("integrator, control_every", [("euler", 1), ("euler", 2), ("rk4", 2)])
def test_the_compiled_loop_flies_exactly_as_the_contract_loop(integrator, control_every):
    """The compiled lane stepper (a Simulator is a one-lane batch; every-step Euler, scheduled
    Euler, RK4) against the contract stepper that drives the same stack through the
    ControlStack contract, tick by tick, with pin.aba, pin.rnea and Python integrators."""
    dt = 2e-4
    from aerialmanip import scenarios

    scenario = scenarios.get("thesis-4.1").replace(
        duration=0.6, sim=dict(dt=dt, control_dt=control_every * dt, joint_control_dt=dt, log_dt=10 * dt, integrator=integrator))
    from aerialmanip.sim.lanes import OneLane
    from aerialmanip.sim.steppers import ContractStepper

    compiled, generic = Simulator(scenario), Simulator(scenario)
    assert isinstance(compiled.stepper, OneLane)
    generic.stepper = ContractStepper()  # the same stack, driven through step()/step_arm() with VehicleState copies
    a, b = compiled.run(), generic.run()
    assert a.meta["steps"] == b.meta["steps"]
    for key, value in b.channels.items():
        np.testing.assert_allclose(a.channels[key], value, rtol=1e-12, atol=1e-12, err_msg=key)
