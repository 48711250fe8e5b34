"""Live playback: a MeshCat server with a flight scene, replayed in real time until Ctrl-C.
"""

from __future__ import annotations

import contextlib
import io
import signal
import sys
import threading
import time

import numpy as np

from ..errors import AerialManipError
from .export import write_flight_html
from .scene import FRAME_RATE, FlightScene, ViewSettings, _Flight, _meshcat, check_result_fits, frame_samples, robot_for_result
from .server import MeshcatServer

class LiveViewer:
    """A :class:`MeshcatServer` with a :class:`FlightScene` of ``robot`` in it.

    >>> with LiveViewer(robot) as viewer:            # doctest: +SKIP
    ...     print(viewer.url)                         # open it in a browser
    ...     viewer.scene.display(robot.neutral())     # show a state
    ...     viewer.play(result, speed=0.5)            # replay a flight (until Ctrl-C)
    """

    def __init__(self, robot, port: int | None = None, settings: ViewSettings | None = None):
        meshcat = _meshcat()

        self.server = MeshcatServer(port)
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL: we print ours
                self.vis = meshcat.Visualizer(zmq_url=self.server.zmq_url)
            self.scene = FlightScene(self.vis, robot, settings)
            self.scene.frame(np.zeros((1, 3)))
            self.scene.display(robot.neutral())
        except BaseException:
            self.server.close()
            raise
        self.robot = robot

    @property
    def url(self) -> str:
        return self.server.web_url

    def play(self, result, speed: float = 1.0, fps: float = FRAME_RATE, loop: bool = True,
             pause: float = 1.0, clock=time.perf_counter, sleep=time.sleep) -> None:
        """Replay ``result`` at ``speed`` times real time, about ``fps`` frames per second.

        Frames that fall behind the clock are skipped, so playback keeps to time.
        ``loop``: start again after ``pause`` s, until interrupted (KeyboardInterrupt
        propagates); otherwise return after one pass, showing the last frame.
        """
        flight = _Flight(result, self.robot, speed, fps)
        flight.prepare(self.scene)
        while True:
            start = clock()
            for k, (i, playback_time) in enumerate(zip(flight.indices, flight.times)):
                due = start + playback_time
                late = clock() - due
                last = k == len(flight.indices) - 1
                if late > 1.0 / fps and not last:
                    continue  # behind: drop this frame
                if late < 0:
                    sleep(-late)
                self.scene.display(flight.q[i], flight.wrench(i))
            if not loop:
                return
            sleep(pause)

    def close(self) -> None:
        window = getattr(getattr(self, "vis", None), "window", None)
        if window is not None:
            with contextlib.suppress(Exception):
                window.zmq_socket.close(linger=0)
        self.server.close()

    def __enter__(self) -> "LiveViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def play(result, robot=None, *, speed: float = 1.0, port: int | None = None, open_browser: bool = False,
         loop: bool = True, out=None) -> None:
    """Serve MeshCat on 127.0.0.1, print its URL, and replay ``result`` until Ctrl-C.

    ``robot`` defaults to the one recorded in the result (:func:`robot_for_result`).
    KeyboardInterrupt propagates after the server is closed; bad input raises
    :class:`AerialManipError`.
    """
    out = sys.stdout if out is None else out
    robot = robot_for_result(result) if robot is None else robot
    check_result_fits(result, robot)
    frame_samples(result.t, FRAME_RATE, speed)  # validates speed before the server starts
    with LiveViewer(robot, port=port) as viewer:
        duration = float(result.t[-1] - result.t[0])
        print(f"MeshCat viewer at {viewer.url} (127.0.0.1 only): {robot.name}, {duration:.2f} s "
              f"at x{speed:g}{', looping' if loop else ''}; Ctrl-C to stop", file=out, flush=True)
        if open_browser:
            import webbrowser

            webbrowser.open(viewer.url, new=2)
        viewer.play(result, speed=speed, loop=loop)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def _stop_on_signals():
    """SIGINT and SIGTERM stop the server (KeyboardInterrupt), whatever this process inherited.

    Python turns SIGINT into KeyboardInterrupt only when its parent left SIGINT at
    its default: a process started from a background job of a script (``cmd &``
    without job control), or from a parent that ignores SIGINT, inherits SIG_IGN, and
    then ``kill -INT`` (or the test's Ctrl-C) did nothing: the server played on
    forever.  SIGTERM, the polite stop of service managers, killed it without
    closing its sockets.  Both now unwind through the ``with LiveViewer`` block.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    previous = {number: signal.signal(number, _raise_interrupt) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def play_main(result_path, speed: float = 1.0, html=None, port: int | None = None, open_browser: bool = False) -> int:
    """``aerialmanip play RESULT.npz [--speed X] [--html FILE] [--port N]``; returns the exit code.

    With ``html``: write the self-contained page there and exit.  Otherwise serve the
    live viewer on 127.0.0.1 until Ctrl-C (exit 0).  Bad input (missing or corrupt
    result, a result of another robot, a busy port, a bad speed): one line
    ``aerialmanip play: error: ...`` on stderr, exit code 2.
    """
    from ..inputs import check_result, one_line
    from ..sim.result import SimResult

    try:
        result = SimResult.load(result_path)
        check_result(result, result_path)
        robot = robot_for_result(result)
        if html is not None:
            path = write_flight_html(result, robot, html, speed=speed)
            print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser, no network needed")
            return 0
        with _stop_on_signals():
            play(result, robot, speed=speed, port=port, open_browser=open_browser)
        return 0
    except AerialManipError as error:
        print(f"aerialmanip play: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aerialmanip play: stopped", file=sys.stderr)
        return 0
