"""Reference profiles: analytic derivatives agree with finite differences; ends are smooth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerialmanip.errors import ConfigError
from aerialmanip.trajectories import (
    Constant,
    Lissajous,
    Sinusoids,
    Transition,
    Waypoints,
)
from aerialmanip.timelines import profile_from_dict

PROFILES = {
    "waypoints": Waypoints((0.0, 1.0), (Transition(1.0, 3.0, (2.0, -1.0)), Transition(4.0, 4.5, (0.5, 0.0)))),
    "sinusoids": Sinusoids((0.05, 0.05, 0.0), (0.5, 0.5, 0.0), (0.0, math.pi / 2, 0.0), (0.0, 0.0, 0.0)),
    "figure_eight": Lissajous((0.0, 0.0, 1.0), 2.0, 1.0, period=8.0, start=0.5, ramp=2.0, stop=9.0),
}
SAMPLE_TIMES = (0.7, 1.3, 2.2, 2.9, 4.2, 6.0, 9.8, 10.5)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_each_derivative_is_the_finite_difference_of_the_one_below(name):
    profile, h = PROFILES[name], 1e-5
    for t in SAMPLE_TIMES:
        ahead, behind = profile.derivatives(t + h), profile.derivatives(t - h)
        numeric = (ahead[:-1] - behind[:-1]) / (2 * h)
        exact = profile.derivatives(t)[1:]
        scale = max(1.0, float(np.max(np.abs(exact))))
        np.testing.assert_allclose(numeric, exact, rtol=0, atol=1e-4 * scale, err_msg=f"{name} at t = {t}")


def test_smooth_transition_starts_and_ends_at_rest():
    profile = PROFILES["waypoints"]
    for t in (1.0, 3.0):
        d = profile.derivatives(t)
        np.testing.assert_allclose(d[1:4], np.zeros((3, 2)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(profile.value(2.0), [1.0, 0.0], rtol=0, atol=1e-12)  # midway by symmetry
    np.testing.assert_allclose(profile.value(3.5), [2.0, -1.0], rtol=0, atol=0)


def test_step_transition_jumps():
    step = Waypoints((0.0,), (Transition(4.0, 4.0, (0.7,)),))
    assert step.value(3.999)[0] == 0.0 and step.value(4.0)[0] == 0.7


def test_figure_eight_starts_at_rest_and_reaches_its_speed():
    eight = PROFILES["figure_eight"]
    np.testing.assert_allclose(eight.derivatives(0.5)[1:4], np.zeros((3, 3)), rtol=0, atol=1e-12)
    # at full rate, the speed through the centre is sqrt((a w)^2 + (b w)^2) with w = 2 pi / period
    times = np.linspace(2.5, 8.5, 2001)
    speeds = [np.linalg.norm(eight.derivatives(t)[1]) for t in times]
    omega = 2 * np.pi / 8.0
    np.testing.assert_allclose(max(speeds), math.hypot(2.0 * omega, 1.0 * omega), rtol=1e-4, atol=0)


def test_profiles_round_trip_through_dicts():
    for profile in list(PROFILES.values()) + [Constant((1.0, 2.0))]:
        rebuilt = profile_from_dict(profile.to_dict())
        for t in SAMPLE_TIMES:
            np.testing.assert_allclose(rebuilt.derivatives(t), profile.derivatives(t), rtol=0, atol=0)


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"type": "spline"}, "unknown profile type 'spline'"),
        ({"type": "waypoints"}, "needs the field 'initial'"),
        ({"initial": [0]}, "expected a table with a 'type'"),
        ({"type": "waypoints", "initial": [0], "transitions": [[2, 1, [1]]]}, "end must not precede start"),
        ({"type": "waypoints", "initial": [0, 0], "transitions": [[1, 2, [1]]]}, "has 1 components, expected 2"),
    ],
)
def test_malformed_profiles_are_refused(bad, message):
    with pytest.raises(ConfigError, match=message):
        profile_from_dict(bad, where="arm")


def test_vectorised_profiles_give_exactly_the_scalar_numbers():
    """derivatives_many is what the compiled loop samples: it must equal derivatives bit for bit."""
    import numpy as np

    from aerialmanip import scenarios
    from aerialmanip.sim.references import ScenarioReferences
    from aerialmanip.stack.layout import pack_reference, reference_size

    for name in scenarios.names():
        scenario = scenarios.get(name)
        source = ScenarioReferences(scenario.references, 2)
        times = np.arange(0, int(scenario.duration * 200)) * 5e-3
        rows = source.fill(times)
        expected = np.zeros((len(times), reference_size(2)))
        for row, t in zip(expected, times):
            pack_reference(source.sample(float(t)), row)
        np.testing.assert_array_equal(rows, expected, err_msg=name)
    for blend in ("septic", "cosine", "minimum_jerk"):  # every blend, inside and after its move
        from aerialmanip.trajectories import Transition, Waypoints

        profile = Waypoints((0.0, 1.0), (Transition(0.5, 1.5, (1.0, -2.0)), Transition(2.0, 2.0, (0.0, 0.0))), blend=blend)
        times = np.linspace(0.0, 3.0, 301)
        np.testing.assert_array_equal(profile.derivatives_many(times), np.array([profile.derivatives(t) for t in times]))
