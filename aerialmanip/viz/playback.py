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
             pause: float = 1.0, clock=time.perf_counter, sleep=time.sleep, stop=None) -> None:
        """Replay ``result`` at ``speed`` times real time, about ``fps`` frames per second.

        Frames that fall behind the clock are skipped, so playback keeps to time.
        ``loop``: start again after ``pause`` s, until interrupted (KeyboardInterrupt
        propagates); otherwise return after one pass, showing the last frame.
        ``stop``: a :class:`StopRequest`, checked before every frame (a signal whose
        KeyboardInterrupt was swallowed still stops the replay).
        """
        check = stop.check if stop is not None else _never
        flight = _Flight(result, self.robot, speed, fps)
        flight.prepare(self.scene)
        while True:
            start = clock()
            for k, (i, playback_time) in enumerate(zip(flight.indices, flight.times)):
                check()
                due = start + playback_time
                late = clock() - due
                last = k == len(flight.indices) - 1
                if late > 1.0 / fps and not last:
                    continue  # behind: drop this frame
                if late < 0:
                    sleep(-late)
                self.scene.display(flight.q[i], flight.wrench(i), flight.world_state(i))
            if not loop:
                return
            check()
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
         loop: bool = True, out=None, stop=None) -> None:
    """Serve MeshCat on 127.0.0.1, print its URL, and replay ``result`` until Ctrl-C.

    ``robot`` defaults to the one recorded in the result (:func:`robot_for_result`).
    KeyboardInterrupt propagates after the server is closed; bad input raises
    :class:`AerialManipError`.  ``stop``: a :class:`StopRequest` (play_main's), checked
    before the server starts, once it serves and at every frame.
    """
    check = stop.check if stop is not None else _never
    serving = stop.serve if stop is not None else _never
    out = sys.stdout if out is None else out
    robot = robot_for_result(result) if robot is None else robot
    check_result_fits(result, robot)
    frame_samples(result.t, FRAME_RATE, speed)  # validates speed before the server starts
    check()
    with LiveViewer(robot, port=port) as viewer:
        serving()  # the imports are done (meshcat, trimesh: StopRequest): signals may raise at once
        duration = float(result.t[-1] - result.t[0])
        print(f"MeshCat viewer at {viewer.url} (127.0.0.1 only): {robot.name}, {duration:.2f} s "
              f"at x{speed:g}{', looping' if loop else ''}; Ctrl-C to stop", file=out, flush=True)
        if open_browser:
            import webbrowser

            webbrowser.open(viewer.url, new=2)
        viewer.play(result, speed=speed, loop=loop, stop=stop)


def _never() -> None:
    """No stop request: nothing to check."""


class StopRequest:
    """A SIGINT or SIGTERM received: remembered, and raised as KeyboardInterrupt.

    A KeyboardInterrupt raised by a signal handler lands on whatever bytecode the main
    thread runs, and while the viewer starts that is mostly imports, which do not
    survive it: trimesh guards its optional imports with ``except BaseException`` (about
    140 of them; pinocchio.visualize and yourdfpy import trimesh), which swallowed the
    interrupt so that the server played on forever; and an interrupt raised while a
    nanobind extension (manifold3d, which trimesh imports) registers its types aborts the
    process ("Critical nanobind error", SIGABRT).  So until the viewer serves, the
    handler only records the signal, and the start-up calls :meth:`check` between its
    stages; from :meth:`serve` on it also raises at once, which cuts the replay's sleeps
    short, and the replay checks again at every frame.  The handler only assigns
    attributes: no lock, which a handler must not take.  While it is installed, a
    KeyboardInterrupt that a finalizer could not raise, and after a signal any
    finalizer's error, is not printed as "Exception ignored ... Traceback"
    (:func:`_stop_on_signals`): the request has it.
    """

    def __init__(self):
        self.signal: int | None = None
        self.deferred = True  # starting: recorded, raised at the next check

    def __call__(self, signum, frame):
        self.signal = signum
        if not self.deferred:
            raise KeyboardInterrupt

    def check(self) -> None:
        """Raise KeyboardInterrupt when a signal was received."""
        if self.signal is not None:
            raise KeyboardInterrupt

    def serve(self) -> None:
        """The viewer serves: from now on a signal raises at once (and one received already now)."""
        self.deferred = False
        self.check()


@contextlib.contextmanager
def _stop_on_signals():
    """SIGINT and SIGTERM stop the server (a :class:`StopRequest`), whatever this process inherited.

    Python turns SIGINT into KeyboardInterrupt only when its parent left SIGINT at
    its default: a process started from a background job of a script (``cmd &``
    without job control), or from a parent that ignores SIGINT, inherits SIG_IGN, and
    then ``kill -INT`` (or the test's Ctrl-C) did nothing: the server played on
    forever.  SIGTERM, the polite stop of service managers, killed it without
    closing its sockets.  Both now unwind through the ``with LiveViewer`` block.
    Yields the request (None outside the main thread, where handlers cannot be set).
    """
    if threading.current_thread() is not threading.main_thread():
        yield None  # signal handlers can only be set from the main thread
        return
    stop = StopRequest()
    hook = sys.unraisablehook
    # Once stopping, a finalizer's error is the interrupt's echo (a ZipFile that np.load
    # was opening when it struck fails in __del__): no traceback for the user.
    sys.unraisablehook = lambda report: None if report.exc_type is KeyboardInterrupt or stop.signal else hook(report)
    previous = {number: signal.signal(number, stop) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        sys.unraisablehook = hook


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
        with _stop_on_signals() as stop:  # first: a signal while the result and robot load is not lost
            result = SimResult.load(result_path)
            check_result(result, result_path)
            robot = robot_for_result(result)
            if html is not None:
                if stop is not None:  # loaded, the imports done: a signal now stops the export at once
                    stop.serve()
                path = write_flight_html(result, robot, html, speed=speed)
                print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser, no network needed")
                return 0
            play(result, robot, speed=speed, port=port, open_browser=open_browser, stop=stop)
        return 0
    except AerialManipError as error:
        print(f"aerialmanip play: error: {one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aerialmanip play: stopped", file=sys.stderr)
        return 0
