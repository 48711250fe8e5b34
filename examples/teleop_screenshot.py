"""Make docs/images/teleop.png: the live console in headless Chromium, mid-flight.

    python examples/teleop_screenshot.py                 # -> docs/images/teleop.png
    python examples/teleop_screenshot.py --out shot.png

Starts a live session and its console on an ephemeral loopback port, opens the page in
Debian's ``chromium`` through Playwright (no browser download), flies it from the
keyboard (forward and right, toward the camera; the arm's first joint forward) for a few seconds so that
the flown path, the target and the arm-reaction arrows show, and photographs it.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FLAGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "images" / "teleop.png"), help="PNG to write")
    parser.add_argument("--seconds", type=float, default=1.5, help="session time flown before the picture, s")
    args = parser.parse_args(argv)

    import aerialmanip
    from aerialmanip.console.server import ConsoleServer
    from aerialmanip.live.session import LiveSession
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        print("teleop_screenshot: chromium not found on PATH (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as folder:
        session = LiveSession(record=Path(folder) / "rec", quiet=True)
        server = ConsoleServer(session, aerialmanip.load(), port=0)
        server.start()
        session.start()
        try:
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path=chromium, args=LAUNCH_FLAGS)
                page = browser.new_page(viewport={"width": 1280, "height": 760})
                page.goto(server.url)
                page.wait_for_function("window.aerialmanipConsole && window.aerialmanipConsole.state !== null", timeout=60_000)
                page.mouse.click(640, 600)
                start = page.evaluate("window.aerialmanipConsole.state.t")
                for key in ("w", "d", "i"):
                    page.keyboard.down(key)
                page.wait_for_function(f"window.aerialmanipConsole.state.t > {start + args.seconds}", timeout=120_000)
                for key in ("w", "d", "i"):
                    page.keyboard.up(key)
                page.wait_for_timeout(300)
                Path(args.out).parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=args.out)
                browser.close()
        finally:
            server.stop()
            session.stop()
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
