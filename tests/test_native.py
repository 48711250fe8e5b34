"""The compiled loop over a batch's lanes (aerialmanip.native): Pinocchio's own aba and
computeGeneralizedGravity per lane, each lane with its own model.  It must equal
pin.abaInParallel / pin.rneaInParallel bit for bit, and the batch engine's numbers must not
depend on whether it is there."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import native


@pytest.fixture(scope="module")
def dynamics_of(native_built):
    made = {}

    def make(robot, threads):
        if threads not in made:
            made[threads] = native.BatchDynamics(robot.model, threads)
        return made[threads]
    return make


def _heavier(model: pin.Model, mass: float) -> pin.Model:
    """A copy of ``model`` carrying a sphere of ``mass`` kg on its last link (a payload)."""
    heavier = model.copy()
    last = model.njoints - 1
    heavier.inertias[last] = heavier.inertias[last] + pin.Inertia.FromSphere(mass, 0.03)
    return heavier


def _states(model: pin.Model, n: int, seed: int):
    rng = np.random.default_rng(seed)
    Q = np.asfortranarray(np.stack([pin.randomConfiguration(model, -2 * np.ones(model.nq), 2 * np.ones(model.nq))
                                    for _ in range(n)], axis=1))
    V, TAU = (np.asfortranarray(rng.normal(scale=3.0, size=(model.nv, n))) for _ in range(2))
    return Q, V, TAU


@pytest.mark.parametrize("lanes", ["each its own payload", "one payload for all"])
@pytest.mark.parametrize("threads", [1, 2])
def test_each_lane_with_its_own_model_equals_abainparallel_bit_for_bit(robot, dynamics_of, threads, lanes):
    """40 lanes, every one with a different payload (and some with none), or all with the
    same one (no inertia differs between lanes, but all differ from the robot's): the one
    compiled call equals 40 one-lane abaInParallel calls on ModelPools of those models, exactly."""
    dynamics = dynamics_of(robot, threads)
    n = 40
    if lanes == "one payload for all":
        models = [_heavier(robot.model, 0.2)] * n
    else:
        models = [robot.model if k % 5 == 0 else _heavier(robot.model, 0.01 * k) for k in range(n)]
    Q, V, TAU = _states(robot.model, n, seed=threads)
    expected = np.zeros((robot.nv, n), order="F")
    for k, model in enumerate(models):
        pin.abaInParallel(1, pin.ModelPool(model, 1), Q[:, k:k + 1], V[:, k:k + 1], TAU[:, k:k + 1], expected[:, k:k + 1])
    got = np.full((robot.nv, n), np.nan, order="F")
    dynamics.set_lanes(models)
    dynamics.aba(threads, Q, V, TAU, got)()
    np.testing.assert_array_equal(got, expected)
    # and the payloads do matter: the nominal model for every lane gives other numbers
    dynamics.set_lanes([robot.model] * n)
    dynamics.aba(threads, Q, V, TAU, got)()
    assert not np.array_equal(got, expected)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_arms_gravity_equals_rnea_at_rest_bit_for_bit(robot, borinot, dynamics_of, threads):
    """g(q)'s arm rows, from the arm alone with the gravity seen from the base, equal the
    whole robot's rnea(q, 0, 0) exactly (the shipped robot, and borinot on its own loop);
    rows 0-5 are not written."""
    for vehicle in (robot, borinot):
        dynamics = dynamics_of(robot, threads) if vehicle is robot else native.BatchDynamics(borinot.model, threads)
        assert dynamics.arm_gravity
        n = 33
        Q, _, _ = _states(vehicle.model, n, seed=10 + threads)
        zeros = np.zeros((vehicle.nv, n), order="F")
        expected = zeros.copy(order="F")
        pin.rneaInParallel(1, pin.ModelPool(vehicle.model, 1), Q, zeros, zeros, expected)
        got = np.full((vehicle.nv, n), np.nan, order="F")
        dynamics.gravity(threads, n, Q, got)()
        np.testing.assert_array_equal(got[6:], expected[6:])
        assert np.isnan(got[:6]).all()
        # the gravity torques are not zero, and they depend on the attitude, not only the joints
        assert np.abs(expected[6:]).max() > 0.01
        level = Q.copy(order="F")
        level[3:7] = np.array([[0.0], [0.0], [0.0], [1.0]])
        dynamics.gravity(threads, n, level, got)()
        assert not np.allclose(got[6:], expected[6:])


def test_a_robot_without_an_arm_has_no_arm_gravity(native_built):
    dynamics = native.BatchDynamics(_free_flyer_alone(), 1)
    assert not dynamics.arm_gravity
    with pytest.raises(ValueError, match="not a free flyer carrying an arm"):
        dynamics.gravity(1, 1, np.zeros((7, 1)), np.zeros((6, 1)))


def test_the_self_check_catches_a_loop_that_ignores_the_lanes_models(robot, native_built):
    """The loader's check is not a formality: a loop that flew every lane on the nominal
    model (payloads lost) is refused."""
    class PayloadBlind(native.BatchDynamics):
        def set_lanes(self, models):
            super().set_lanes([self.nominal] * len(models))

    native.self_check(native.BatchDynamics(robot.model, 1), 1)  # the real one passes
    with pytest.raises(native.Unavailable, match="disagrees"):
        native.self_check(PayloadBlind(robot.model, 1), 1)


@pytest.mark.parametrize("change", ["another tree", "a joint placement", "a joint limit", "gravity"])
def test_a_lane_model_that_is_more_than_the_robot_with_payloads_is_refused(robot, dynamics_of, change):
    """Lanes share the threads' copies of the robot and bring only their inertias: a model
    that differs in anything else cannot be flown that way, and is refused by name."""
    dynamics = dynamics_of(robot, 1)
    other = robot.model.copy()
    if change == "another tree":
        other = pin.buildSampleModelHumanoidRandom()
    elif change == "a joint placement":
        other.jointPlacements[2].translation = other.jointPlacements[2].translation + np.array([0.0, 0.0, 1e-9])
    elif change == "a joint limit":
        other.upperPositionLimit[-1] += 0.1
    else:
        other.gravity = pin.Motion(np.array([0.0, 0.0, -9.80, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="lane 1's model is not robot"):
        dynamics.set_lanes([_heavier(robot.model, 0.1), other])


def test_arrays_too_small_or_not_float_are_refused_before_the_call(robot, dynamics_of):
    dynamics = dynamics_of(robot, 1)
    dynamics.set_lanes([robot.model] * 3)
    Q, V, TAU = _states(robot.model, 3, seed=0)
    with pytest.raises(ValueError, match="cannot hold"):
        dynamics.aba(1, Q, V, TAU, np.zeros((robot.nv, 2), order="F"))
    with pytest.raises(ValueError, match="cannot hold"):
        dynamics.gravity(1, 3, Q.astype(np.float32), np.zeros((robot.nv, 3)))


def test_objects_that_are_not_pinocchio_models_are_refused(robot, dynamics_of):
    dynamics = dynamics_of(robot, 1)
    with pytest.raises(native.Unavailable, match="model"):
        dynamics.set_lanes([robot.model, "not a model"])


def test_without_a_compiler_it_says_so_once_and_runs_step_through_the_contract(tmp_path, monkeypatch, capsys, robot):
    """No compiler (CXX names nothing, an empty cache): one notice line, then a Simulator steps
    through the stack contract (a sweep flies each vehicle so, tests/test_sweep.py)."""
    from aerialmanip import scenarios
    from aerialmanip.sim.simulator import Simulator
    from aerialmanip.sim.steppers import ContractStepper

    monkeypatch.setenv("AERIALMANIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(native, "_LIBRARY", None)
    monkeypatch.setattr(native, "_FAILED", None)
    monkeypatch.setattr(native, "_NOTICED", set())
    assert native.batch_dynamics(robot.model, 1) is None
    monkeypatch.setenv("CXX", "/bin/false")  # not tried again: the first failure is remembered
    assert native.batch_dynamics(robot.model, 1) is None
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("aerialmanip: notice: compiled plant unavailable, runs step "
                                                   "through the stack contract")
    assert "the C++ compiler did not run" in lines[0]
    simulator = Simulator(scenarios.get("arm-sweep").replace(duration=0.05), robot=robot)
    assert isinstance(simulator.stepper, ContractStepper) and simulator.run().meta["status"] == "completed"
    assert not capsys.readouterr().err  # said once


def test_a_compile_error_is_one_line_naming_it(tmp_path, monkeypatch, robot, native_built):
    broken = tmp_path / "batch_dynamics.cpp"
    broken.write_text("#include <no_such_header.hpp>\n")
    monkeypatch.setenv("AERIALMANIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(native, "SOURCE", broken)
    with pytest.raises(native.Unavailable, match="compiling batch_dynamics.cpp failed: .*no_such_header"):
        native.build()
    assert not list((tmp_path / "native").glob("*.so"))  # nothing half-built is left to be loaded


def test_aerialmanip_native_0_chooses_the_fallback_silently(monkeypatch, capsys, robot):
    monkeypatch.setenv("AERIALMANIP_NATIVE", "0")
    monkeypatch.setattr(native, "_LIBRARY", None)
    monkeypatch.setattr(native, "_FAILED", None)
    assert native.batch_dynamics(robot.model, 1) is None
    assert capsys.readouterr().err == ""


def _free_flyer_alone() -> pin.Model:
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(joint, pin.Inertia(2.5, np.array([0.01, 0.0, -0.02]), np.diag([0.03, 0.03, 0.05])),
                            pin.SE3.Identity())
    return model


@pytest.mark.parametrize("make", [_free_flyer_alone, pin.buildSampleModelHumanoid], ids=["free flyer alone", "humanoid"])
def test_other_trees_equal_abainparallel_too(make, native_built):
    """Nothing in the loop is particular to the shipped robot: a lone free flyer (no arm) and
    Pinocchio's 28-DoF sample humanoid, lanes with different inertias on different links."""
    model = make()
    dynamics = native.BatchDynamics(model, 1)
    n = 12
    models = []
    for k in range(n):
        lane = model.copy()
        joint = 1 + k % (model.njoints - 1)
        lane.inertias[joint] = lane.inertias[joint] + pin.Inertia.FromSphere(0.05 * (k + 1), 0.02)
        models.append(lane)
    Q, V, TAU = _states(model, n, seed=5)
    expected = np.zeros((model.nv, n), order="F")
    for k, lane in enumerate(models):
        pin.abaInParallel(1, pin.ModelPool(lane, 1), Q[:, k:k + 1], V[:, k:k + 1], TAU[:, k:k + 1], expected[:, k:k + 1])
    got = np.full((model.nv, n), np.nan, order="F")
    dynamics.set_lanes(models)
    dynamics.aba(1, Q, V, TAU, got)()
    np.testing.assert_array_equal(got, expected)
    assert dynamics.varying.size == min(n, model.njoints - 1)


@pytest.mark.parametrize("threads", [1, 2])
def test_the_packed_calls_from_compiled_code_equal_pin_aba_and_the_arm_gravity(robot, dynamics_of, threads):
    """The lane stepper's plant: am_aba_packed / am_arm_gravity_packed through a function pointer
    from numba (jit.call_packed), LOCAL convention: pin.aba on each lane's model bit for bit
    (what a one-lane Simulator flew before), and the arm rows of pin.computeGeneralizedGravity."""
    from aerialmanip.jit import call_packed_now

    dynamics = dynamics_of(robot, threads)
    models = [robot.model if k % 3 else _heavier(robot.model, 0.05 * (k + 1)) for k in range(24)]
    Q, V, TAU = _states(robot.model, len(models), seed=7)
    A, G = np.zeros_like(V, order="F"), np.zeros_like(V, order="F")
    dynamics.set_lanes(models)
    aba, gravity = dynamics.function_addresses
    assert call_packed_now(aba, dynamics.aba_block(threads, Q, V, TAU, A, local=True).ctypes.data) == 0
    assert call_packed_now(gravity, dynamics.gravity_block(threads, len(models), Q, G).ctypes.data) == 0
    for k, model in enumerate(models):
        data = model.createData()
        np.testing.assert_array_equal(A[:, k], pin.aba(model, data, Q[:, k], V[:, k], TAU[:, k]))
        g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), Q[:, k])
        np.testing.assert_array_equal(G[6:, k], g[6:])
