"""Make docs/images/playback.png: a flight exported to HTML, photographed by headless Chromium.

    python examples/playback_screenshot.py                      # the demo flight -> docs/images/playback.png
    python examples/playback_screenshot.py --result out/result.npz --time 4.2 --out shot.png

Without ``--result`` it uses :func:`aerialmanip.viz.demo_result` (a kinematic demo flight
of the shipped vehicle, the same every time).  Needs Debian's ``chromium`` on PATH
(``apt-get install chromium``); the page is opened from disk, no network is used.
The HTML page is kept with ``--html FILE``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import aerialmanip
from aerialmanip import viz
from aerialmanip.sim.result import SimResult

REPO = Path(__file__).resolve().parent.parent
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--no-first-run", "--disable-extensions", "--hide-scrollbars", "--mute-audio",
)


def screenshot(page: Path, png: Path, moment: float, size=(1200, 800), timeout: float = 60.0) -> Path:
    """Photograph ``page`` at flight time ``moment`` (s) with headless Chromium."""
    chromium = shutil.which("chromium")
    if chromium is None:
        raise aerialmanip.AerialManipError("chromium not found on PATH (Debian: apt-get install chromium)")
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as profile:
        command = [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                   f"--screenshot={png.resolve()}", "--virtual-time-budget=1000", f"{page.resolve().as_uri()}#t={moment}"]
        try:
            run = subprocess.run(command, capture_output=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise aerialmanip.AerialManipError(f"chromium took more than {timeout:g} s") from None
    if run.returncode != 0 or not png.is_file():
        tail = run.stderr.decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
        raise aerialmanip.AerialManipError(f"chromium failed (exit {run.returncode}): {tail[0]}")
    return png


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--result", help="a result.npz to show (default: the demo flight)")
    parser.add_argument("--robot", default=None, help="robot of the demo flight (URDF or name; default: shipped)")
    parser.add_argument("--time", type=float, default=1.5, help="flight time of the picture, s (default 1.5)")
    parser.add_argument("--out", default=str(REPO / "docs" / "images" / "playback.png"), help="PNG to write")
    parser.add_argument("--html", default=None, help="also keep the exported HTML page here")
    parser.add_argument("--size", default="1200x800", help="picture size WxH in pixels (default 1200x800)")
    args = parser.parse_args(argv)
    try:
        width, height = (int(part) for part in args.size.lower().split("x"))
        if args.result:
            result = SimResult.load(args.result)
            robot = viz.robot_for_result(result)
        else:
            robot = aerialmanip.load(args.robot)
            result = viz.demo_result(robot, duration=3.0)
        with tempfile.TemporaryDirectory() as folder:
            page = Path(args.html) if args.html else Path(folder) / "flight.html"
            viz.write_flight_html(result, robot, page)
            png = screenshot(page, Path(args.out), args.time, (width, height))
    except aerialmanip.AerialManipError as error:
        print(f"playback_screenshot: error: {error}", file=sys.stderr)
        return 2
    except ValueError:
        print(f"playback_screenshot: error: --size must look like 1200x800, got {args.size!r}", file=sys.stderr)
        return 2
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
