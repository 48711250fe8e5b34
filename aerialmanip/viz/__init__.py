"""Watch a flight in MeshCat: the vehicle, its axes, its path, and the arm's reaction.

Two ways to look at a :class:`~aerialmanip.sim.result.SimResult`:

* **live** (:func:`play`, ``aerialmanip play RESULT.npz``): MeshCat's server runs in
  this process, bound to 127.0.0.1 only, and the flight is replayed in real time (or
  ``speed`` times faster) at about 30 frames per second until Ctrl-C;
* **a file** (:func:`write_flight_html`, ``aerialmanip play RESULT.npz --html FILE``,
  ``aerialmanip simulate --html``): one self-contained HTML page (three.js inlined, no
  network needed) that plays the flight as a MeshCat animation, looping.

What is drawn (see docs/viz.md):

* the robot from its URDF's visuals (boxes, cylinders, ``.dae``/``.stl``/``.obj``
  meshes), through :class:`pinocchio.visualize.MeshcatVisualizer`;
* the body axes B as a triad of arrows: x red, y green, z blue (FLU);
* the flown path p_WB (solid dark tube) and the reference p_ref_W (dashed brown tube);
* the arm's reaction on the body, TRUE (from ``f_arm_B``/``tau_arm_B``) and ESTIMATED
  by the observers (``m_B F_hat_W`` and ``J_B T_hat_B``) side by side: force arrows
  :data:`FORCE_SCALE` m per N (magenta true, yellow estimate), torque arrows
  :data:`TORQUE_SCALE` m per N m with a double head (purple true, cyan estimate).

The scene is drawn relative to the centre of the flight, so that MeshCat's camera,
which orbits the origin, frames it; the grid is the ground plane z = 0.

``import aerialmanip.viz`` is cheap: meshcat and ``pinocchio.visualize`` (slow to import) are
imported when a viewer is made.

The package: :mod:`.scene` (what is drawn, results checked against robots),
:mod:`.export` and :mod:`.page` (the HTML file), :mod:`.server` (MeshCat's server on
127.0.0.1, with its Host/Origin checks), :mod:`.playback` (live replay, ``play``),
:mod:`.demo` (a kinematic demo flight).  Every public name is importable from here; the
modules' private helpers are imported from their module.
"""

from __future__ import annotations

from .demo import demo_result
from .export import flight_animation, flight_html, write_flight_html
from .page import NAMESPACE_URIS, external_references, render_page, viewer_javascript, write_page
from .playback import LiveViewer, play, play_main
from .scene import (
    ARROWS,
    COLOURS,
    FORCE_SCALE,
    FRAME_RATE,
    MAX_ARROW_LENGTH,
    TORQUE_SCALE,
    FlightScene,
    ViewSettings,
    Wrenches,
    check_result_fits,
    frame_samples,
    result_wrenches,
    robot_for_result,
)
from .server import DEFAULT_PORT, LOOPBACK, MeshcatServer

__all__ = [
    "ARROWS", "COLOURS", "DEFAULT_PORT", "FORCE_SCALE", "FRAME_RATE", "LOOPBACK", "MAX_ARROW_LENGTH",
    "NAMESPACE_URIS", "TORQUE_SCALE", "FlightScene", "LiveViewer", "MeshcatServer", "ViewSettings", "Wrenches",
    "check_result_fits", "demo_result", "external_references", "flight_animation", "flight_html", "frame_samples",
    "play", "play_main", "render_page", "result_wrenches", "robot_for_result", "viewer_javascript",
    "write_flight_html", "write_page",
]
