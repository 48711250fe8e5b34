"""A flight as one self-contained HTML page: a MeshCat animation recorded without a server.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import AerialManipError
from .scene import FRAME_RATE, FlightScene, ViewSettings, _Flight, _meshcat

def flight_animation(scene: FlightScene, flight: _Flight, fps: float = FRAME_RATE):
    """A ``meshcat.animation.Animation`` of the flight: one keyframe per shown sample,
    at its playback time (keyframe times are in frames of ``fps``)."""
    from meshcat.animation import Animation

    animation = Animation(default_framerate=fps)
    for i, playback_time in zip(flight.indices, flight.times):
        with animation.at_frame(scene.vis, float(playback_time * fps)) as frame:
            scene.keyframe(frame, flight.q[i], flight.wrench(i), flight.world_state(i))
    return animation


class _SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that keeps the scene instead of sending it.

    It stores commands in meshcat's own ``SceneTree`` the way meshcat's server does,
    so that ``Visualizer.static_html()`` (``get_scene``) can write the page offline,
    without a server or a port.
    """

    web_url = None

    def __init__(self, title: str = "aerialmanip"):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.title = title
        self.legend: list[tuple[str, str]] = []
        self.notes: list[str] = []
        self.clock: dict | None = None

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [part for part in data.get("path", "").split("/") if part]
        if kind == "set_animation":
            self.animation = packed
            return
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                from meshcat.servers.tree import SceneTree

                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        else:
            raise AerialManipError(f"the HTML export cannot record meshcat command {kind!r}")

    def commands(self) -> list[bytes]:
        from meshcat.servers.tree import walk

        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(node.object)
            commands.extend(node.properties)
            if node.transform is not None:
                commands.append(node.transform)
        if self.animation is not None:
            commands.append(self.animation)
        return commands

    def get_scene(self) -> str:
        from .page import render_page

        return render_page(self.commands(), title=self.title, legend=self.legend, notes=self.notes, clock=self.clock)

    def get_image(self):  # pinocchio's MeshcatVisualizer only checks that it exists
        raise AerialManipError("an HTML export cannot capture images")


def flight_html(result, robot, *, speed: float = 1.0, fps: float = FRAME_RATE, loop: bool = True,
                settings: ViewSettings | None = None) -> str:
    """The text of a self-contained HTML page that plays ``result`` (see :func:`write_flight_html`)."""
    meshcat = _meshcat()

    flight = _Flight(result, robot, speed, fps)
    title = f"aerialmanip: {result.meta.get('scenario', 'flight')} ({robot.name})"
    recorder = _SceneRecorder(title)
    vis = meshcat.Visualizer(window=recorder)
    scene = FlightScene(vis, robot, settings)
    flight.prepare(scene)
    if len(flight.indices) > 1:  # one sample is a still picture: no animation of no length
        animation = flight_animation(scene, flight, fps)
        vis.set_animation(animation, play=True, repetitions=math.inf if loop else 1)
    recorder.legend, recorder.notes = flight.legend(scene)
    t = np.asarray(result.t, dtype=float)
    recorder.clock = {"t0": float(t[0]), "speed": flight.speed, "duration": float(t[-1] - t[0])}
    return vis.static_html()


def write_flight_html(result, robot, path, *, speed: float = 1.0, fps: float = FRAME_RATE, loop: bool = True,
                      settings: ViewSettings | None = None) -> Path:
    """Write one self-contained HTML file that plays ``result`` flown by ``robot``.

    The page has MeshCat's viewer (three.js) inlined and needs no network: open it from
    disk in any WebGL browser.  The animation starts on load and loops (``loop=False``:
    plays once); frames are the samples at ``fps`` per second of playback, ``speed``
    times real time.  Refuses (AerialManipError, one line) a result that does not fit
    ``robot``.  Returns the path written.
    """
    from .page import write_page

    page = flight_html(result, robot, speed=speed, fps=fps, loop=loop, settings=settings)
    try:
        return write_page(page, path)
    except OSError as error:
        raise AerialManipError(f"{path}: cannot write the HTML file ({error.strerror or error})") from None
