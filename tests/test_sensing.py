"""Sensor models and the error-state Kalman filter: statistics as configured, a consistent filter."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import frames
from aerialmanip.errors import ConfigError
from aerialmanip.sensing import (EncoderParams, EstimatorParams, HeadingParams, ImuParams, InertialChannelParams, SensingConfig, gnss_fix,
                                 mocap_fix, preset, sensing_from_dict)
from aerialmanip.sensing.allan import allan_deviation, fit_white_and_walk
from aerialmanip.sensing.eskf import ErrorStateKalmanFilter, NominalState, chi2_interval, initial_sigma
from aerialmanip.sensing.sensors import Encoders, InertialChannel, specific_force_B, yaw_of


@pytest.mark.parametrize("seed", [0, 1])
def test_gyro_allan_deviation_shows_the_configured_white_noise_and_random_walk(seed):
    # Densities of the ICM-42688-P order; a long static record (50 Hz, 5.5 h) drawn in one go.
    params = InertialChannelParams(noise_density=5e-5, bias_random_walk=2e-5, turn_on_bias=1e-2, saturation=35.0)
    rate = 50.0
    channel = InertialChannel(params, rate, np.random.default_rng(seed))
    readings = channel.measure(np.zeros((1_000_000, 3)))
    taus = np.geomspace(0.1, 400.0, 25)
    adev = allan_deviation(readings, rate, taus)
    assert adev.shape == (25, 3)
    # The three axes are independent draws of the same process: fit their mean Allan variance.
    white, walk = fit_white_and_walk(taus, np.sqrt(np.mean(adev ** 2, axis=1)))
    assert white == pytest.approx(params.noise_density, rel=0.10)
    assert walk == pytest.approx(params.bias_random_walk, rel=0.10)
    # The two slopes themselves: -1/2 well below the crossover, +1/2 well above it.
    low = np.polyfit(np.log(taus[:5]), np.log(adev[:5].mean(axis=1)), 1)[0]
    high = np.polyfit(np.log(taus[-4:]), np.log(adev[-4:].mean(axis=1)), 1)[0]
    assert low == pytest.approx(-0.5, abs=0.05)
    assert high == pytest.approx(0.5, abs=0.15)


def test_inertial_channel_saturates_and_keeps_its_bias_between_calls():
    params = InertialChannelParams(noise_density=0.0, bias_random_walk=0.0, turn_on_bias=0.1, saturation=2.0)
    channel = InertialChannel(params, 1000.0, np.random.default_rng(3))
    bias = channel.bias.copy()
    reading = channel.measure(np.array([0.5, 10.0, -10.0]))
    np.testing.assert_allclose(reading, [0.5 + bias[0], 2.0, -2.0])
    np.testing.assert_allclose(channel.measure(np.zeros(3)), bias)


def test_encoders_quantize_to_one_count_and_filter_the_rate():
    params = EncoderParams(counts_per_turn=1024, rate=1000.0, rate_cutoff=20.0)
    encoders = Encoders(params, n_arm=2)
    resolution = 2 * math.pi / 1024
    rates = np.array([0.7, -0.3])
    for k in range(2000):
        t = k / params.rate
        q, dq = encoders.sample(t, rates * t + np.array([0.1234, -0.5]))
        counts = q / resolution
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
        assert np.all(np.abs(q - (rates * t + np.array([0.1234, -0.5]))) <= resolution / 2 + 1e-12)
    # After 2 s (250 filter time constants) the rate is the ramp's, within a count per filter time constant.
    tau = 1 / (2 * math.pi * params.rate_cutoff)
    np.testing.assert_allclose(dq, rates, atol=resolution / tau)


def test_the_accelerometer_reads_the_arms_reaction_in_free_fall(robot):
    # No thrust: the only non-gravitational force on the base is the arm's reaction,
    # so the specific force at the base origin is f_arm_B / m_base (the arm shows in it).
    q = robot.configuration(p_WB=np.zeros(3), R_WB=pin.rpy.rpyToMatrix(0.2, -0.1, 0.4), q_arm=np.array([0.5, -0.8]))
    v = robot.velocity(v_B=np.array([0.3, -0.2, 0.1]), w_B=np.array([0.2, 0.5, -0.3]))
    v[6:] = [1.5, -2.0]
    tau = np.zeros(robot.nv)
    tau[6:] = [0.4, -0.2]
    a = robot.forward_dynamics(q, v, tau)
    f_arm_B, _ = robot.arm_reaction(q, v, a)
    np.testing.assert_allclose(specific_force_B(q, v, a), f_arm_B / robot.base_mass, atol=1e-9)
    assert np.linalg.norm(f_arm_B) > 0.1


def test_hovering_still_reads_plus_g_along_body_z(robot):
    q = robot.configuration(p_WB=np.zeros(3), R_WB=np.eye(3), q_arm=np.zeros(robot.n_arm))
    np.testing.assert_allclose(specific_force_B(q, np.zeros(robot.nv), np.zeros(robot.nv)), [0, 0, frames.GRAVITY])


def _filter_flight(seed: int, duration: float = 3.0, fix=None, heading=None):
    """A flight with known truth: the filter's NEES (n,) per IMU sample and its errors (n, 15).

    fix : PositionFixParams (default mocap).  heading : HeadingParams or None.
    """
    imu, estimator, fix = ImuParams(), EstimatorParams(), fix or mocap_fix()
    gyro_rng, accel_rng, fix_rng, init_rng, heading_rng = np.random.default_rng(seed).spawn(5)
    gyro, accel = InertialChannel(imu.gyro, imu.rate, gyro_rng), InertialChannel(imu.accel, imu.rate, accel_rng)
    dt, steps = 1.0 / imu.rate, int(duration * imu.rate)
    latency_steps, fix_every = round(fix.latency * imu.rate), round(imu.rate / fix.rate)
    heading_every = round(imu.rate / heading.rate) if heading else 0
    p, v, R = np.zeros(3), np.zeros(3), np.eye(3)
    error0 = initial_sigma(imu, estimator)[:9] * init_rng.standard_normal(9)
    x0 = NominalState(p + error0[:3], v + error0[3:6], R @ pin.exp3(error0[6:9]), np.zeros(3), np.zeros(3))
    kf = ErrorStateKalmanFilter(imu, estimator, x0, 0.0)
    nees, errors, pending = [], [], []
    for k in range(1, steps + 1):
        t = k * dt
        w_B = np.array([0.5 * np.sin(2 * t), 0.4 * np.cos(3 * t), 0.3])
        a_W = np.array([np.cos(t), np.sin(1.3 * t), 0.5 * np.sin(2 * t)])
        f_B = R.T @ (a_W - frames.G_W)
        p, v, R = p + v * dt + 0.5 * a_W * dt * dt, v + a_W * dt, R @ pin.exp3(w_B * dt)
        kf.propagate(t, gyro.measure(w_B), accel.measure(f_B))
        if k % fix_every == 0:
            noise = fix_rng.standard_normal(9)
            R_fix = R @ pin.exp3(fix.attitude_noise * noise[3:6]) if fix.attitude_noise else None
            v_fix = v + np.array(fix.velocity_noise) * noise[6:] if fix.velocity_noise else None
            pending.append((k + latency_steps, t, p + np.array(fix.position_noise) * noise[:3], R_fix, v_fix))
        while pending and pending[0][0] <= k:
            _, t_measured, p_fix, R_fix, v_fix = pending.pop(0)
            kf.update_fix(t_measured, p_fix, R_WB=R_fix, v_W=v_fix, position_std=fix.position_noise,
                          attitude_std=fix.attitude_noise, velocity_std=fix.velocity_noise)
        if heading_every and k % heading_every == 0:
            kf.update_heading(t, yaw_of(R) + heading.noise * heading_rng.standard_normal(), heading.noise)
        error = kf.x.error_to(p, v, R, gyro.bias, accel.bias)
        errors.append(error)
        nees.append(error @ np.linalg.solve(kf.P, error))
    return np.array(nees), np.array(errors)


def test_the_filter_is_consistent_its_nees_within_the_chi_square_bounds():
    runs = 8
    nees, errors = zip(*(_filter_flight(seed) for seed in range(runs)))
    average = np.mean(nees, axis=0)  # over Monte-Carlo runs, at each instant
    low, high = (bound / runs for bound in chi2_interval(15 * runs))
    inside = np.mean((average >= low) & (average <= high))
    assert inside >= 0.90, f"ANEES inside [{low:.1f}, {high:.1f}] for {inside:.0%} of the flight"
    assert np.mean(average) == pytest.approx(15.0, rel=0.15)
    errors = np.array(errors)
    # Mocap-class fixes with the latency handled: mm positions, sub-0.1-degree attitude.
    position_rms = math.sqrt(np.mean(np.sum(errors[:, 500:, :3] ** 2, axis=2)))
    attitude_rms_deg = math.degrees(math.sqrt(np.mean(np.sum(errors[:, 500:, 6:9] ** 2, axis=2))))
    assert position_rms < 2e-3 and attitude_rms_deg < 0.1


def test_the_filter_is_consistent_with_gnss_velocity_and_a_heading_source():
    # 10 Hz position + velocity 110 ms late, a 50 Hz heading: the updates mocap does not use.
    runs = 6
    nees, errors = zip(*(_filter_flight(seed, duration=2.5, fix=gnss_fix(), heading=HeadingParams()) for seed in range(runs)))
    average = np.mean(nees, axis=0)[1000:]  # after 1 s
    low, high = (bound / runs for bound in chi2_interval(15 * runs))
    assert np.mean((average >= low) & (average <= high)) >= 0.80
    assert np.mean(average) == pytest.approx(15.0, rel=0.2)
    heading_rms_deg = math.degrees(math.sqrt(np.mean(np.array(errors)[:, 1000:, 8] ** 2)))
    assert heading_rms_deg < 1.0  # below the 1-degree source: the gyro smooths it


def test_a_late_fix_corrects_the_past_not_the_present():
    # A fix at the rollback time and the same fix applied now differ by the motion since.
    imu, estimator = ImuParams(), EstimatorParams()
    x0 = NominalState(np.zeros(3), np.array([1.0, 0, 0]), np.eye(3), np.zeros(3), np.zeros(3))
    late, now = (ErrorStateKalmanFilter(imu, estimator, x0, 0.0) for _ in range(2))
    f_B = np.array([0.0, 0.0, frames.GRAVITY])
    for k in range(1, 51):
        for kf in (late, now):
            kf.propagate(k * 1e-3, np.zeros(3), f_B)
    std = (1e-3,) * 3
    late.update_fix(0.04, np.array([0.04, 0.0, 0.0]), position_std=std)  # where it truly was at 0.04 s
    now.update_fix(0.05, np.array([0.04, 0.0, 0.0]), position_std=std)
    assert late.x.p_W[0] == pytest.approx(0.05, abs=1e-6)  # re-propagated 10 ms at 1 m/s
    assert now.x.p_W[0] < 0.045


def test_sensing_tables_from_a_scenario_file_are_checked():
    config = sensing_from_dict({"preset": "gnss", "seed": 4, "imu": {"gyro": {"noise_density": 1e-3}}, "fix": {"latency": 0.05}})
    assert config.sensors and config.seed == 4 and config.fix.kind == "gnss"
    assert config.imu.gyro.noise_density == 1e-3 and config.fix.latency == 0.05
    assert sensing_from_dict("truth").mode == "truth"
    assert sensing_from_dict({"preset": "gnss", "heading": False}).heading is None
    assert sensing_from_dict({"preset": "mocap", "heading": {"noise": 0.01}}).heading.noise == 0.01
    for original in (preset("mocap"), preset("gnss", seed=3), SensingConfig()):  # a result's meta reloads as a table
        assert sensing_from_dict(json.loads(json.dumps(original.to_dict()))) == original
    with pytest.raises(ConfigError, match="sensing.imu.gyro.noise_densty: unknown field"):
        sensing_from_dict({"imu": {"gyro": {"noise_densty": 1e-3}}})
    with pytest.raises(ConfigError, match="noise_density must be non-negative"):
        sensing_from_dict({"imu": {"gyro": {"noise_density": -1}}})
    with pytest.raises(ConfigError, match="unknown sensing preset 'gps'"):
        sensing_from_dict("gps")


def test_a_late_fix_keeps_the_corrections_made_while_it_was_in_flight():
    imu, estimator = ImuParams(), EstimatorParams(attitude=math.radians(5.0))
    x0 = NominalState(np.zeros(3), np.zeros(3), pin.rpy.rpyToMatrix(0.0, 0.0, math.radians(3.0)), np.zeros(3), np.zeros(3))
    kf = ErrorStateKalmanFilter(imu, estimator, x0, 0.0)
    for k in range(1, 51):
        kf.propagate(k * 1e-3, np.zeros(3), np.array([0.0, 0.0, frames.GRAVITY]))
    kf.update_heading(0.05, 0.0, std=math.radians(0.1))  # the true heading is 0
    yaw = lambda: math.degrees(math.atan2(kf.x.R_WB[1, 0], kf.x.R_WB[0, 0]))  # noqa: E731
    assert abs(yaw()) < 0.05
    kf.update_fix(0.03, np.zeros(3), position_std=(1e-3,) * 3)  # measured before the heading, arrives after
    assert abs(yaw()) < 0.05


def test_sensing_imports_only_the_layers_below_it():
    import ast
    from pathlib import Path

    allowed = {"frames", "params", "errors", "model", "dynamics"}
    package = Path(__file__).resolve().parent.parent / "aerialmanip" / "sensing"
    for path in package.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 2:
                names = {node.module.split(".")[0]} if node.module else {alias.name for alias in node.names}
                assert names <= allowed, f"{path.name} imports {names - allowed}"
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                assert not node.module.startswith("aerialmanip"), f"{path.name}: absolute import {node.module}"


def test_the_sensing_layer_hands_each_fix_to_the_filter_at_the_instant_it_was_measured():
    """Cruising at 2 m/s past a mocap whose fixes arrive 50 ms late: the estimate tracks the
    vehicle's present position (mm), not where the fixes put it 10 cm ago.  Mutant: the
    filter given the fix's arrival time (the log's fix_t would still be right)."""
    import dataclasses

    from aerialmanip.sensing.sensing import Sensing

    config = preset("mocap", seed=11, fix=dataclasses.replace(mocap_fix(), latency=0.05))
    sensing = Sensing(config, n_arm=2, tick=1e-3)
    speed, errors = 2.0, []
    for k in range(2001):
        t = k * 1e-3
        q = np.array([speed * t, 0.0, 1.5, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])  # level, along world x
        v = np.array([speed, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        q_read, _ = sensing.measure(t, q, v, np.zeros(8))
        if t >= 1.0:
            errors.append(q_read[:3] - q[:3])
    errors = np.array(errors)
    assert sensing.channels()["fix_arrival_t"][0] == pytest.approx(0.05, abs=1e-9)
    assert np.abs(errors.mean(axis=0)).max() < 2e-3  # no lag: speed x latency would be 0.1 m
    assert np.sqrt(np.mean(errors ** 2)) < 3e-3


def test_the_filter_hears_of_a_fix_only_when_it_arrives():
    """The vehicle, at rest, is displaced by 0.3 m at t = 0.5 s (the IMU feels nothing): the
    estimate must not move before the first fix measured after it arrives, 0.2 s later.
    Mutant: fixes handed over when measured (the latency logged, not flown)."""
    import dataclasses

    from aerialmanip.sensing.sensing import Sensing

    config = preset("mocap", seed=5, fix=dataclasses.replace(mocap_fix(), latency=0.2))
    sensing = Sensing(config, n_arm=2, tick=1e-3)
    x_read = {}
    for k in range(1001):
        t = k * 1e-3
        q = np.array([0.3 if t >= 0.5 - 1e-9 else 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
        x_read[k] = sensing.measure(t, q, np.zeros(8), np.zeros(8))[0][0]
    assert max(abs(x_read[k]) for k in range(500, 699)) < 0.01  # the displacement is still in flight
    assert x_read[730] > 0.1  # and then it is heard (the filter, surprised, overshoots a little later)
