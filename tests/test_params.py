"""aerialmanip.params, the one home of the number checks: every refusal is one line
``owner.field must be ..., got VALUE``, and what passes comes back as Python floats."""

from __future__ import annotations

import numpy as np
import pytest

from aerialmanip import params
from aerialmanip.errors import ConfigError

NAN, INF = float("nan"), float("inf")

REFUSED = [
    (params.finite_number, ("x",), "O.f must be a number, got 'x'"),
    (params.finite_number, (True,), "O.f must be a number, got True"),
    (params.finite_number, (NAN,), "O.f must be finite, got nan"),
    (params.positive_number, (0.0,), "O.f must be positive and finite, got 0.0"),
    (params.positive_number, (INF,), "O.f must be positive and finite, got inf"),
    (params.positive_number, ("1",), "O.f must be a positive number, got '1'"),
    (params.non_negative_number, (-1,), "O.f must be non-negative and finite, got -1"),
    (params.non_negative_number, (None,), "O.f must be a non-negative number, got None"),
    (params.finite_numbers, ("abc",), "O.f must be a list of numbers, got 'abc'"),
    (params.finite_numbers, ([1.0, "2"],), "O.f must be a list of numbers, got [1.0, '2']"),
    (params.finite_numbers, ([1.0, False],), "O.f must be a list of numbers, got [1.0, False]"),
    (params.finite_numbers, (np.zeros((2, 3)),), "O.f must be a list of numbers, got [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]"),
    (params.finite_numbers, ([1.0, 2.0], 3), "O.f must be 3 numbers, got [1.0, 2.0]"),
    (params.finite_numbers, ([1.0, NAN],), "O.f must be finite, got [1.0, nan]"),
    (params.finite_numbers, (2.0,), "O.f must be a list of numbers, got 2.0"),
    (params.finite_numbers, ("x", None, True), "O.f must be a number or a list of numbers, got 'x'"),
    (params.finite_numbers, ([1.0, 0.0], None, True, "positive"), "O.f must be positive and finite, got [1.0, 0.0]"),
    (params.finite_numbers, ([None], None, True, "positive"), "O.f must be a number or a list of positive numbers, got [None]"),
    (params.state3, ([0.0, 1.0],), "O.f must be 3 numbers, got [0.0, 1.0]"),
    (params.vector3, ([1.0, 2.0],), "O.f must be a number or a 3-vector, got [1.0, 2.0]"),
    (params.vector3, (-1.0,), "O.f must be positive and finite, got -1.0"),
    (params.vector3, ([0.0, INF, 0.0], False), "O.f must be finite, got [0.0, inf, 0.0]"),
]


@pytest.mark.parametrize("check, args, message", REFUSED, ids=[f"{c.__name__}-{i}" for i, (c, _, _) in enumerate(REFUSED)])
def test_a_refusal_is_one_line_naming_owner_field_and_value(check, args, message):
    with pytest.raises(ConfigError) as refused:
        check("O", "f", *args)
    assert str(refused.value) == message


ACCEPTED = [
    (params.finite_number, (np.float32(0.5),), 0.5),
    (params.positive_number, (3,), 3.0),
    (params.non_negative_number, (0,), 0.0),
    (params.finite_numbers, (np.array([1, 2, 3]), 3), (1.0, 2.0, 3.0)),
    (params.finite_numbers, ((),), ()),
    (params.finite_numbers, (0.02, None, True, "positive"), (0.02,)),
    (params.vector3, (2.0,), (2.0, 2.0, 2.0)),
]


@pytest.mark.parametrize("check, args, expected", ACCEPTED)
def test_what_passes_comes_back_as_python_floats(check, args, expected):
    value = check("O", "f", *args)
    assert value == expected
    assert all(type(x) is float for x in (value if isinstance(value, tuple) else (value,)))


def test_an_initial_estimate_not_given_is_zeros():
    assert params.state3("O", "f", None).tolist() == [0.0, 0.0, 0.0]
    assert params.state3("O", "f", (1, 2, 3)).tolist() == [1.0, 2.0, 3.0]


def test_a_physical_bound_names_the_field_value_and_limit():
    with pytest.raises(ConfigError, match=r"^gust.force_W's norm 2e\+06 N is absurd for an aerial robot \(the limit is 1e\+06 N\)$"):
        params.at_most("gust.force_W's norm", 2e6, params.MAX_FORCE, "N")
    assert params.at_most("payload.radius", 0.1, params.MAX_LENGTH, "m") == 0.1
