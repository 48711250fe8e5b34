"""Shared fixtures: the robots are loaded once per session (loading takes ~10 ms each)."""

from __future__ import annotations

import numpy as np
import pytest

import aerialmanip


LIVE_FILES = ("test_teleop_browser", "test_teleop_cli", "test_teleop_ws", "test_live_session", "test_mavlink",
              "test_mavlink_guided", "test_mavlink_mission", "test_mavlink_vehicle", "test_mavlink_world",
              "test_mavlink_clock", "test_viz_server", "test_viz_browser", "test_sweep_dask", "test_loopback", "test_mcap")
"""Test files whose tests wait on the wall clock beside real-time sessions, servers, browsers or a
cluster: marked ``live``.  The README's command runs the others on two workers
(``-m "not live" -n 2``), then these alone on one (``-m live``): beside a busy worker, a
paced session's 50 Hz streams and acknowledgements came late (measured: 5 MAVLink tests
failed so)."""


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.stem in LIVE_FILES:
            item.add_marker(pytest.mark.live)


@pytest.fixture(scope="session")
def robot() -> aerialmanip.Robot:
    """The shipped vehicle: 2.5 kg quadrotor with the thesis's 2-DoF arm."""
    return aerialmanip.load()


@pytest.fixture(scope="session")
def borinot() -> aerialmanip.Robot:
    """example-robot-data's borinot: a real 2.65 kg multirotor with a 2-DoF arm."""
    return aerialmanip.load("borinot")


@pytest.fixture
def warm_xdg_cache(tmp_path):
    """An ``XDG_CACHE_HOME`` of its own for a subprocess, whose aerialmanip folder links the
    user's compiled kernels, native plant and URDF readings: a test about another cached
    thing (the console's certificate) does not pay a cold start (25-60 s) for them."""
    from aerialmanip import cache

    root = tmp_path / "cache"
    (root / "aerialmanip").mkdir(parents=True)
    for name in ("numba", "native", "urdf"):
        source = cache.folder(name)
        if source is not None:
            (root / "aerialmanip" / name).symlink_to(source, target_is_directory=True)
    return root


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def _random_state(robot, rng, moving_base: bool = True):
    """A random (q, v, a) with joint positions inside their limits."""
    q = robot.random_configuration(rng)
    v = rng.normal(size=robot.nv)
    a = rng.normal(size=robot.nv)
    if not moving_base:
        v[:6] = 0.0
        a[:6] = 0.0
    return q, v, a


@pytest.fixture
def random_state():
    """``random_state(robot, rng, moving_base=True) -> (q, v, a)``."""
    return _random_state


class ZeroInput:
    """A stack that applies nothing: free motion of the plant (the ControlStack contract, by hand).

    Shared by the plant tests (test_sim, test_named_bugs): ``from .conftest import ZeroInput``.
    """

    n_rotors = 0

    def __init__(self, robot):
        from aerialmanip.stack import zero_output

        self._output = zero_output(robot.nv, robot.n_arm, 0)

    def reset(self, t, state, F_hat_W=None, T_hat_B=None):
        return self._output

    def step(self, t, state, reference):
        return self._output

    step_arm = step

    def output(self):
        return self._output

    def gains_dict(self):
        return {}


@pytest.fixture(scope="session")
def native_built():
    """The batch engine's compiled plant (aerialmanip.native), built once for the session.
    Skips where it cannot be built here (no C++ compiler, say), with the reason, or fails
    when ``AERIALMANIP_REQUIRE_NATIVE=1`` (CI sets it: there it must be tested)."""
    import os

    from aerialmanip import native

    try:
        return native.library()
    except native.Unavailable as why:
        if os.environ.get("AERIALMANIP_REQUIRE_NATIVE") == "1":
            pytest.fail(f"the compiled plant cannot be built ({why}), and AERIALMANIP_REQUIRE_NATIVE=1 requires it")
        pytest.skip(f"the compiled plant cannot be built here: {why}")
