"""The exported flight page in a real browser: headless Chromium, WebGL on SwiftShader.

Chromium is found on PATH as ``chromium`` (Debian: ``apt-get install chromium``).
Without it these tests are skipped with the reason, or fail when the environment
variable ``AERIALMANIP_REQUIRE_BROWSER=1`` is set (CI sets it).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from aerialmanip import viz

pytestmark = pytest.mark.browser

WINDOW = (640, 480)
CHROMIUM_GUARD_S = 180.0
"""Wall-clock limit of one batch of screenshots, s: only a hang guard (what is drawn is
judged at Chromium's virtual time, ``--virtual-time-budget``).  Measured on the 2-core
machine at load 4 (other jobs beside it): one shot 4.4 s (budget 0.2 s) to 7.4 s
(budget 2.5 s), three in parallel 19.9 s; the 25 s limit this replaces failed under
load.  180 s is about ten times the loaded batch, more than that of an idle one."""
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--no-first-run", "--disable-extensions", "--hide-scrollbars", "--mute-audio",
)


@pytest.fixture(scope="module")
def chromium() -> str:
    path = shutil.which("chromium")
    if path is None:
        reason = "headless Chromium not found on PATH (Debian: apt-get install chromium)"
        if os.environ.get("AERIALMANIP_REQUIRE_BROWSER") == "1":
            pytest.fail(f"{reason}, and AERIALMANIP_REQUIRE_BROWSER=1 requires the browser tests to run")
        pytest.skip(reason)
    return path


@pytest.fixture(scope="module")
def pages(robot, tmp_path_factory) -> dict[str, Path]:
    """The same 8 s flight exported with and without the vehicle.

    8 s: longer than the screenshots' time plus Chromium's capture delay (about 1 s,
    real time), so that a looping animation cannot come round to the same frame.
    """
    folder = tmp_path_factory.mktemp("pages")
    result = viz.demo_result(robot, duration=8.0, dt=0.02)
    return {
        "flight": viz.write_flight_html(result, robot, folder / "flight.html"),
        "no_vehicle": viz.write_flight_html(result, robot, folder / "no_vehicle.html",
                                            settings=viz.ViewSettings(show_vehicle=False)),
    }


def screenshots(chromium: str, shots: list[tuple[str, int]], timeout: float = CHROMIUM_GUARD_S) -> list[np.ndarray]:
    """Screenshots (H, W, 3) uint8 of ``(url, virtual_time_budget_ms)`` pairs, taken in
    parallel, all within ``timeout`` s of wall clock (a hang guard for the batch)."""
    import time

    from PIL import Image

    deadline = time.monotonic() + timeout
    with tempfile.TemporaryDirectory() as folder:
        runs = []
        for k, (url, budget) in enumerate(shots):
            png = Path(folder) / f"shot{k}.png"
            command = [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={folder}/profile{k}",
                       f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--screenshot={png}",
                       f"--virtual-time-budget={budget}", url]
            runs.append((png, subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)))
        images = []
        for png, process in runs:
            try:
                _, err = process.communicate(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                for _, each in runs:
                    each.kill()
                    each.communicate()
                pytest.fail(f"chromium took more than {timeout:g} s (wall clock) for {png.name}: hung")
            assert png.is_file(), f"chromium wrote no screenshot: {err.decode(errors='replace')[-500:]}"
            images.append(np.asarray(Image.open(png).convert("RGB")))
        return images


def central(image: np.ndarray) -> np.ndarray:
    """The middle of the view (the vehicle stays near it; the legend and controls are outside)."""
    h, w = image.shape[:2]
    return image[int(0.3 * h):int(0.9 * h), int(0.25 * w):int(0.85 * w)].astype(int)


def changed_fraction(a: np.ndarray, b: np.ndarray, threshold: int = 40) -> float:
    return float(np.mean(np.abs(a - b).max(axis=2) > threshold))


def test_screenshot_shows_the_vehicle(chromium, pages):
    """The same moment (t = 2 s, paused) with and without the vehicle's URDF visuals."""
    with_vehicle, without = screenshots(chromium, [(pages["flight"].as_uri() + "#t=2.0", 500),
                                                   (pages["no_vehicle"].as_uri() + "#t=2.0", 500)])
    assert with_vehicle.shape == (WINDOW[1], WINDOW[0], 3)
    # the scene rendered at all: not one flat colour
    assert np.ptp(central(without).reshape(-1, 3), axis=0).max() > 100
    difference = changed_fraction(central(with_vehicle), central(without))
    assert difference > 0.03, f"only {difference:.1%} of the central pixels change when the vehicle is drawn"


def test_animation_plays_on_its_own(chromium, pages):
    """Without '#t=', the page starts playing on load: later virtual times show other frames."""
    early, late = screenshots(chromium, [(pages["flight"].as_uri(), 200), (pages["flight"].as_uri(), 2500)])
    difference = changed_fraction(central(early), central(late))
    assert difference > 0.02, f"only {difference:.1%} of the central pixels changed between 0.2 s and 2.5 s"


def test_a_moment_can_be_shown_paused(chromium, pages):
    """'#t=SECONDS' shows that moment and stays there (how docs/images/playback.png is made)."""
    first, second, other = screenshots(chromium, [(pages["flight"].as_uri() + "#t=1.0", 200),
                                                  (pages["flight"].as_uri() + "#t=1.0", 2500),
                                                  (pages["flight"].as_uri() + "#t=3.0", 200)])
    assert changed_fraction(central(first), central(second)) < 0.002
    assert changed_fraction(central(first), central(other)) > 0.02
