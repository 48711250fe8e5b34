"""Every built-in scenario reproduces the results recorded before the stack was compiled.

The fixtures (tests/regression/fixtures, written by ``python -m tests.regression.cases``
on the pure-Python stacks) are the reference: each channel must agree to 1e-9 of its
own largest magnitude.  A deliberate change of numbers re-records them, with the
reason in the commit.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerialmanip.sim.result import SimResult

from .regression.cases import CASES, FIXTURES, run

RTOL = 1e-9
LITERAL = {name for name, (_, literal, _) in CASES.items() if literal}


def _params():
    for name in CASES:
        marks = [pytest.mark.slow] if name in LITERAL else []
        yield pytest.param(name, marks=marks, id=name)


@pytest.mark.parametrize("name", list(_params()))
def test_a_built_in_scenario_reproduces_its_recorded_result(name):
    expected = SimResult.load(FIXTURES / f"{name}.npz")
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
        np.testing.assert_allclose(value, reference, rtol=RTOL, atol=RTOL * scale, err_msg=f"{name}: {key}")
