"""Flying on sensors: the stack reads the estimator and the encoders, never the plant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aerialmanip import scenarios
from aerialmanip.errors import ConfigError
from aerialmanip.runner import scenario_from_arguments
from aerialmanip.sensing import preset
from aerialmanip.sensing.eskf import chi2_interval
from aerialmanip.sim.simulator import Simulator
from aerialmanip.stack import make_stack


class RecordingStack:
    """Delegates to a real stack and keeps every state it was handed."""

    def __init__(self, stack):
        self.stack, self.n_rotors, self.states = stack, stack.n_rotors, []

    def reset(self, t, state, F_hat_W=None, T_hat_B=None):
        return self.stack.reset(t, state, F_hat_W, T_hat_B)

    def step(self, t, state, reference):
        self.states.append((t, state.q.copy(), state.v.copy()))
        return self.stack.step(t, state, reference)

    def step_arm(self, t, state, reference):
        return self.stack.step_arm(t, state, reference)

    def output(self):
        return self.stack.output()

    def gains_dict(self):
        return self.stack.gains_dict()


@pytest.fixture(scope="module")
def mocap_flight(robot):
    scenario = scenarios.get("thesis-4.1").replace(duration=2.0, sensing=preset("mocap", seed=7))
    stack = RecordingStack(make_stack(scenario.stack_config(), robot))
    simulator = Simulator(scenario, robot=robot, stack=stack)
    return simulator.run(), stack.states


def test_with_sensors_the_stack_reads_the_estimate_and_the_encoders(mocap_flight):
    result, states = mocap_flight
    assert result.status.value == "completed"
    channels = result.channels
    times = np.array([t for t, _, _ in states])
    index = np.searchsorted(channels["est_t"], times)
    np.testing.assert_array_equal(channels["est_t"][index], times)  # 1 kHz IMU = 1 kHz control: one estimate per tick
    q_read = np.array([q for _, q, _ in states])
    w_read = np.array([v[3:6] for _, _, v in states])
    np.testing.assert_allclose(q_read[:, :3], channels["est_p_W"][index], atol=1e-12)
    np.testing.assert_allclose(w_read, channels["imu_gyro_B"][index] - channels["est_gyro_bias_B"][index], atol=1e-12)
    resolution = 2 * np.pi / 4096
    np.testing.assert_allclose(q_read[:, 7:] / resolution, np.round(q_read[:, 7:] / resolution), atol=1e-9)
    # ... which is not the plant: mm-level position error, gyro-noise-level rate error.
    log_index = np.searchsorted(times, channels["t"][:-1])
    plant_p = channels["q"][:-1, :3]
    read_error = np.linalg.norm(q_read[log_index, :3] - plant_p, axis=1)[100:]  # after 0.5 s
    assert 0 < np.sqrt(np.mean(read_error ** 2)) < 2e-3
    assert np.std(w_read - channels["imu_w_true_B"][index]) > 1e-3


def test_the_closed_loop_filter_nees_stays_in_its_chi_square_interval(mocap_flight):
    channels = mocap_flight[0].channels
    errors, covariances = channels["est_error"][::10], channels["est_P_matrix"]
    assert len(errors) == len(covariances)
    settled = slice(50, None)  # after 0.5 s
    for block, dof in ((slice(0, 3), 3), (slice(6, 9), 3), (slice(0, 15), 15)):
        nees = np.array([e[block] @ np.linalg.solve(P[block, block], e[block]) for e, P in zip(errors, covariances)])[settled]
        low, high = chi2_interval(dof)
        # One flight: errors are correlated in time (the biases' for the whole run), so
        # per-sample bounds, not those of a Monte-Carlo average (test_sensing.py has that).
        assert np.mean((nees >= low) & (nees <= high)) > 0.8
        assert low < np.mean(nees) < high


def test_every_sensor_sample_is_logged_beside_its_truth(mocap_flight, tmp_path):
    result = mocap_flight[0]
    reloaded = type(result).load(result.save(tmp_path / "result.npz"))
    channels = reloaded.channels
    assert len(channels["imu_t"]) == 2000 and len(channels["fix_t"]) == 200  # 0 ... 1.999 s at 1 kHz and 100 Hz
    np.testing.assert_allclose(channels["fix_arrival_t"] - channels["fix_t"], 0.01, atol=1e-9)
    fix_error = channels["fix_p_W"] - channels["fix_p_true_W"]
    assert np.std(fix_error) == pytest.approx(1e-3, rel=0.2)
    assert channels["heading_t"].shape == (0,)  # mocap's attitude carries the heading
    assert reloaded.meta["sensing"] == "sensors" and reloaded.meta["parameters"]["sensing"]["fix"]["kind"] == "mocap"


def test_a_seed_reproduces_a_flight_and_another_seed_changes_it(robot):
    def run(seed):
        scenario = scenarios.get("thesis-4.1").replace(duration=0.3, sensing=preset("gnss", seed=seed))
        return Simulator(scenario, robot=robot).run().channels

    first, again, other = run(1), run(1), run(2)
    for key in ("q", "imu_gyro_B", "fix_p_W", "est_p_W", "heading_yaw"):
        np.testing.assert_array_equal(first[key], again[key])
    assert not np.allclose(first["imu_gyro_B"], other["imu_gyro_B"])


def test_truth_stays_the_default_and_logs_no_sensor_channels(robot):
    scenario = scenarios.get("thesis-4.1").replace(duration=0.05)
    assert scenario.sensing.mode == "truth"
    result = Simulator(scenario, robot=robot).run()
    assert not any(key.startswith(("imu_", "est_", "fix_", "enc_")) for key in result.channels)


def test_sensing_choices_and_bad_rates_are_one_line_errors():
    assert scenario_from_arguments("arm-sweep", sensing="gnss").sensing.fix.kind == "gnss"
    assert scenario_from_arguments("arm-sweep", sensing="sensors").sensing.sensors
    scenario = scenarios.get("thesis-4.1").replace(duration=0.1, sensing=dataclasses.replace(
        preset("mocap"), imu=dataclasses.replace(preset("mocap").imu, rate=4000.0)))
    with pytest.raises(ConfigError, match="sensing.imu.rate = 4000 Hz is faster than the stack reads its state"):
        Simulator(scenario)


def test_a_scenario_file_with_a_bad_sensing_field_names_file_and_field(tmp_path, capsys):
    from aerialmanip.cli import main

    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nduration = 0.1\n[references.position]\ntype = "constant"\nvalues = [0, 0, 1]\n'
                    '[sensing]\npreset = "gnss"\n[sensing.fix]\nlatncy = 0.2\n')
    assert main(["simulate", str(path), "--no-plots", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("aerialmanip simulate: error: ") and "s.toml" in message
    assert "sensing.fix.latncy: unknown field" in message and "\n" not in message


def test_sweeps_and_live_sessions_fly_on_sensors_too(tmp_path):
    """sensing is a scenario field: a sweep's batch engine and a live session honour it."""
    import numpy as np

    from aerialmanip.live.session import SessionCore
    from aerialmanip.runner import load_scenario
    from aerialmanip.sweep.engines import run_vehicles
    from aerialmanip.sweep.rows import rows_equal
    from aerialmanip.sweep.spec import load_spec
    from aerialmanip.sweep.vehicle import make_vehicles

    spec_file = tmp_path / "s.toml"
    spec_file.write_text('name = "s"\nscenario = "arm-sweep"\nvehicles = 2\nduration = 0.3\n'
                         '[base.sim]\ncontrol_dt = 2e-3\njoint_control_dt = 1e-3\n'  # joint-only ticks read sensors too
                         '[base.sensing]\npreset = "mocap"\nmode = "sensors"\n'
                         '[[parameters]]\npath = "initial.p_WB[1]"\nvalues = [-0.05, 0.05]\n')
    vehicles = make_vehicles(load_spec(str(spec_file)))
    serial, batch = run_vehicles(vehicles, engine="serial"), run_vehicles(vehicles, engine="batch")
    assert [row["status"] for row in batch] == ["completed"] * 2
    assert rows_equal(serial, batch, 1e-9, 1e-12) is None  # joint ticks read the encoders in both

    scenario = load_scenario("arm-sweep").replace(duration=60.0)
    from aerialmanip.sensing.params import sensing_choice

    core = SessionCore(scenario.replace(sensing=sensing_choice(scenario.sensing, "mocap")))
    core.advance(0.3)
    result = core.sim.result()
    assert result.meta["sensing"] != "truth" and len(result.channels["imu_t"]) > 200  # 1 kHz IMU for 0.3 s
    estimate, truth = result.channels["est_p_W"][-1], core.sim.q[:3]
    assert 0.0 < np.linalg.norm(estimate - truth) < 0.01  # m: the stack flew on an estimate, not the plant


def test_the_gyro_noise_sweep_runs_as_a_sweep_and_the_torque_observer_degrades():
    """examples/sweeps/gyro-noise.toml through the sweep command's engine: a sensor
    parameter is a sweep parameter like any other."""
    from pathlib import Path

    from aerialmanip.sweep.engines import run_vehicles
    from aerialmanip.sweep.spec import load_spec
    from aerialmanip.sweep.vehicle import make_vehicles

    spec = load_spec(str(Path(__file__).resolve().parents[1] / "examples" / "sweeps" / "gyro-noise.toml"))
    spec = spec.replace(duration=1.0)
    quiet, loud = make_vehicles(spec, indices=[0, 7])
    rows = run_vehicles([quiet, loud])
    assert [row["status"] for row in rows] == ["completed", "completed"]
    assert rows[1]["sensing.imu.gyro.noise_density"] == 200 * rows[0]["sensing.imu.gyro.noise_density"]
    assert rows[1]["torque_observer_rmse_rad_s2"] > 2.0 * rows[0]["torque_observer_rmse_rad_s2"]


def test_a_fix_latency_changes_what_the_stack_reads(robot):
    """Two flights alike but for the mocap's latency (10 ms and 80 ms): the stack reads
    other estimates, a larger error behind the climbing vehicle with the later fixes.
    Mutant: the fixes handed to the filter when measured (the latency only logged)."""
    def flight(latency):
        fix = dataclasses.replace(preset("mocap").fix, latency=latency)
        scenario = scenarios.get("thesis-4.1").replace(duration=1.5, sensing=preset("mocap", seed=7, fix=fix))
        channels = Simulator(scenario, robot=robot).run().channels
        return np.linalg.norm(channels["est_error"][:, 0:3], axis=1), channels["fix_arrival_t"] - channels["fix_t"]

    early, early_delay = flight(0.01)
    late, late_delay = flight(0.08)
    np.testing.assert_allclose(early_delay, 0.01, atol=1e-9)
    np.testing.assert_allclose(late_delay, 0.08, atol=1e-9)
    settled = slice(300, None)  # after 0.3 s
    assert np.sqrt(np.mean(late[settled] ** 2)) > 1.5 * np.sqrt(np.mean(early[settled] ** 2))
