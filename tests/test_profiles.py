"""Issue 11: the blend shapes and tabulated profiles, checked against finite differences
and against the peak derivatives docs/scenarios.md states."""

from __future__ import annotations

import numpy as np
import pytest

from aerialmanip.errors import ConfigError
from aerialmanip.timelines import Tabulated, peak_derivatives, tabulated_from_dict
from aerialmanip.timelines import profile_from_dict
from aerialmanip.trajectories import BLENDS, Transition, Waypoints

# Peaks of d^k s / d tau^k on [0, 1], k = 1..4, as docs/scenarios.md states them.
DOCUMENTED_PEAKS = {
    "septic": (2.1875, 7.5132, 52.5, 840.0),
    "cosine": (np.pi / 2, np.pi**2 / 2, np.pi**3 / 2, np.pi**4 / 2),
    "minimum_jerk": (1.875, 10 / np.sqrt(3), 60.0, 360.0),
}


def _finite_difference_check(profile, times, h, rtol):
    """Each derivative order k+1 against the central difference of order k, relative to
    that order's largest magnitude over ``times``."""
    here = np.array([profile.derivatives(t) for t in times])
    numeric = np.array([(profile.derivatives(t + h)[:-1] - profile.derivatives(t - h)[:-1]) / (2 * h) for t in times])
    scale = np.max(np.abs(here[:, 1:]), axis=0) + 1e-12
    np.testing.assert_allclose(numeric / scale, here[:, 1:] / scale, atol=rtol)


@pytest.mark.parametrize("blend", list(BLENDS))
def test_a_blend_is_consistent_with_its_finite_differences(blend):
    move = Waypoints((0.0,), (Transition(1.0, 3.0, (2.0,)),), blend=blend)
    _finite_difference_check(move, np.linspace(1.05, 2.95, 23), h=1e-5, rtol=1e-5)


@pytest.mark.parametrize("blend", list(BLENDS))
def test_a_blend_has_the_documented_peak_derivatives(blend):
    # A unit move over T = 2 s: peak of d^k/dt^k is the tau-peak / T^k.
    duration = 2.0
    move = Waypoints((0.0,), (Transition(0.0, duration, (1.0,)),), blend=blend)
    peaks = peak_derivatives(move, 0.0, duration - 1e-12)[:, 0]
    expected = np.array(DOCUMENTED_PEAKS[blend]) / duration ** np.arange(1, 5)
    np.testing.assert_allclose(peaks[1:], expected, rtol=1e-3)
    assert move.value(duration)[0] == 1.0 and move.value(0.0)[0] == 0.0


@pytest.mark.parametrize("blend", list(BLENDS))
def test_every_blend_starts_and_ends_at_rest(blend):
    s = BLENDS[blend]
    for tau in (0.0, 1.0):
        assert abs(s(tau)[1]) < 1e-12  # zero velocity at both ends
    assert s(0.0)[0] == 0.0 and abs(s(1.0)[0] - 1.0) < 1e-12


def test_an_unknown_blend_is_refused():
    with pytest.raises(ConfigError, match="unknown blend 'sigmoid'"):
        profile_from_dict({"type": "waypoints", "initial": [0.0], "transitions": [[0, 1, [1.0]]], "blend": "sigmoid"})


def _table():
    times = np.array([0.0, 0.4, 1.0, 1.3, 2.0, 2.5])
    values = np.column_stack([np.sin(times), 0.3 * times**2])
    return times, values


def test_a_tabulated_profile_passes_through_its_samples_and_holds_outside():
    times, values = _table()
    profile = Tabulated(times, values)
    for t, y in zip(times, values):
        np.testing.assert_allclose(profile.value(t), y, atol=1e-12)
    np.testing.assert_array_equal(profile.derivatives(-1.0)[0], values[0])
    np.testing.assert_array_equal(profile.derivatives(9.0)[0], values[-1])
    assert not np.any(profile.derivatives(9.0)[1:])


def test_a_tabulated_profile_is_consistent_with_its_finite_differences_up_to_snap():
    times, values = _table()
    _finite_difference_check(Tabulated(times, values), np.linspace(0.05, 2.45, 29), h=1e-6, rtol=1e-4)


def test_a_tabulated_profile_joins_its_holds_with_continuous_velocity_acceleration_and_jerk():
    times, values = _table()
    profile = Tabulated(times, values)
    for end in (times[0] + 1e-9, times[-1] - 1e-9):
        np.testing.assert_allclose(profile.derivatives(end)[1:4], 0.0, atol=1e-4)  # jerk ~ snap x 1e-9 s


def test_a_tabulated_profile_has_continuous_snap_across_its_samples():
    times, values = _table()
    profile = Tabulated(times, values)
    for knot in times[1:-1]:
        before, after = profile.derivatives(knot - 1e-9)[4], profile.derivatives(knot + 1e-9)[4]
        np.testing.assert_allclose(before, after, rtol=1e-5, atol=1e-5)


def test_a_csv_table_is_read_relative_to_the_given_folder(tmp_path):
    (tmp_path / "q.csv").write_text("# a comment\ntime, q\n0, 0\n1, 0.5\n2, 0.25\n")
    profile = tabulated_from_dict({"type": "tabulated", "file": "q.csv"}, "references.arm", base_dir=tmp_path)
    assert profile.dim == 1 and profile.value(1.0)[0] == pytest.approx(0.5)
    assert profile.to_dict()["times"] == [0.0, 1.0, 2.0]


@pytest.mark.parametrize(
    "data, message",
    [
        ({"type": "tabulated", "times": [0, 1], "values": [[0], [1], [2]]}, "one row of values per time"),
        ({"type": "tabulated", "times": [0, 0], "values": [0, 1]}, "times must increase strictly"),
        ({"type": "tabulated", "times": [0, 1], "values": [0, float("nan")]}, "must be finite"),
        ({"type": "tabulated", "times": [0], "values": [1]}, "at least 2 samples"),
        ({"type": "tabulated", "times": [0, 1]}, "needs a 'file' or both"),
        ({"type": "tabulated", "file": "missing.csv"}, "no such table file"),
        ({"type": "tabulated", "times": "soon", "values": [1, 2]}, "must be numbers"),
        ({"type": "tabulated", "file": 3}, "file must be a path"),
    ],
)
def test_a_bad_table_is_refused_in_one_line(tmp_path, data, message):
    with pytest.raises(ConfigError, match=message) as error:
        profile_from_dict(data, where="references.arm", base_dir=tmp_path)
    assert "\n" not in str(error.value)


def test_a_csv_with_a_bad_row_names_its_line(tmp_path):
    (tmp_path / "bad.csv").write_text("t, q\n0, 0\n1, oops\n")
    with pytest.raises(ConfigError, match=r"bad.csv:3:4: not a row of numbers"):
        tabulated_from_dict({"type": "tabulated", "file": "bad.csv"}, "references.arm", base_dir=tmp_path)


def test_under_se3_a_tabulated_position_keeps_the_attitude_reference_continuous_and_a_cosine_does_not():
    # SE(3) turns the reference's acceleration into the attitude reference: a profile
    # whose acceleration jumps (cosine, at its ends) makes the attitude error jump within
    # one control tick; the tabulated spline (continuous to snap inside, to jerk at its
    # ends) and the septic blend do not.  Measured largest step per 1 ms tick:
    # cosine 0.83 deg, tabulated 0.0031 deg, septic 0.00013 deg.
    from aerialmanip.sim import InitialState, References, Scenario, SimConfig
    from aerialmanip.sim.simulator import Simulator

    times = np.linspace(0.0, 4.0, 9)
    x = 0.5 * (1.0 - np.cos(np.pi * times / 4.0))
    profiles = {
        "tabulated": Tabulated(times, np.column_stack([x, 0.0 * x, 1.0 + 0.0 * x])),
        "cosine": Waypoints((0.0, 0.0, 1.0), (Transition(0.0, 4.0, (0.5, 0.0, 1.0)),), blend="cosine"),
    }
    steps, errors = {}, {}
    for name, position in profiles.items():
        scenario = Scenario(name=name, duration=4.5, controller="se3", initial=InitialState(p_WB=(0.0, 0.0, 1.0)),
                            references=References(position=position), sim=SimConfig(log_dt=1e-3))
        result = Simulator(scenario).run()
        steps[name] = float(np.max(np.abs(np.diff(result.attitude_error_deg))))
        errors[name] = float(np.max(np.linalg.norm(result.q[:, :3] - result.p_ref_W, axis=1)))
    assert steps["cosine"] > 0.5 and steps["tabulated"] < 0.02
    assert errors["tabulated"] < 0.01  # m; measured 2.6 mm
