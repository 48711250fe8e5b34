"""Every built-in scenario reproduces the results recorded before the stack was compiled.

The fixtures (tests/regression/fixtures, written by ``python -m tests.regression.cases``
on the pure-Python stacks) are the reference: each channel must agree to 1e-9 of its
own largest magnitude.  A deliberate change of numbers re-records them, with the
reason in the commit.

One exception, measured: the thesis's literal form with Table 4.1's torque observer
(eps = 1e-6 rad/s, slope l1/eps = 5e8 near e = 0, an explicit step) amplifies any
rounding difference.  Lifting the initial altitude by 1e-12 m changes T_hat by up to
8 % of its peak (``python -m tests.regression.cases --chaos NAME`` measures this
floor into fixtures/chaos_floor.json).  No implementation that does not repeat the
old code's every rounding can agree below that floor, so each channel of a literal
case is held to max(1e-9, 10 x its floor).  Cases whose floor is below 1e-10 (e.g.
thesis-4.2 --literal) are held to 1e-9 like the rest.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from aerialmanip.sim.result import SimResult

from .regression.cases import CASES, CHAOS_FLOOR, FIXTURES, run

RTOL = 1e-9
LITERAL = {name for name, (_, literal, _) in CASES.items() if literal}


def _floor(name: str) -> dict:
    if name not in LITERAL:
        return {}
    return json.loads(CHAOS_FLOOR.read_text()).get(name, {})


def _params():
    for name in CASES:
        marks = [pytest.mark.slow] if name in LITERAL else []
        yield pytest.param(name, marks=marks, id=name)


@pytest.mark.parametrize("name", list(_params()))
def test_a_built_in_scenario_reproduces_its_recorded_result(name):
    expected = SimResult.load(FIXTURES / f"{name}.npz")
    floors = _floor(name)
    actual = run(name)
    assert actual.meta["status"] == expected.meta["status"]
    assert actual.meta["steps"] == expected.meta["steps"]
    assert set(actual.channels) >= set(expected.channels)
    for key, reference in expected.channels.items():
        value = actual.channels[key]
        assert value.shape == reference.shape, key
        if reference.dtype == bool:
            np.testing.assert_array_equal(value, reference, err_msg=key)
            continue
        scale = float(np.max(np.abs(reference), initial=0.0))
        tolerance = max(RTOL, 10.0 * floors.get(key, 0.0))
        np.testing.assert_allclose(value, reference, rtol=tolerance, atol=tolerance * scale, err_msg=f"{name}: {key}")
