"""What is drawn: a robot, its body axes, paths and the arm's reaction as arrows in MeshCat.

Also the checks that a result fits a robot, and which samples are shown when (:func:`frame_samples`).
meshcat and ``pinocchio.visualize`` are imported only when a scene is made.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import AerialManipError, ConfigError

FRAME_RATE = 30.0
"""Frames per second of playback; a result is decimated (or its samples used as they are) to this."""

MAX_FRAMES = 1e6
"""Most frames of one replay (about 9 hours at :data:`FRAME_RATE`): a tiny ``--speed``
would need more frame times than memory holds (or an infinite number)."""

FORCE_SCALE = 0.15
"""Length of a force arrow per newton, m/N (2 N, about the arm's weight, is 0.30 m)."""

TORQUE_SCALE = 2.0
"""Length of a torque arrow per newton metre, m/(N m) (0.15 N m is 0.30 m)."""

MAX_ARROW_LENGTH = 1.2
"""Arrows are clipped to this length, m (a clipped arrow keeps its direction)."""

COLOURS = {
    "force_true": 0xC2185B,
    "force_estimate": 0xF9A825,
    "torque_true": 0x512DA8,
    "torque_estimate": 0x00ACC1,
    "trail": 0x263238,
    "reference": 0x8D6E63,
    "axis_x": 0xE41A1C,
    "axis_y": 0x2CA02C,
    "axis_z": 0x1F5FD6,
    "grid": 0x9AA3AD,
    "contact": 0x2E7D32,
    "static_object": 0xA1887F,
    "free_object": 0x1565C0,
    "ground": 0xC8CFC0,
}
"""Colours of what is drawn over the robot (0xRRGGBB)."""

ARROWS = (
    # name, channel kind, colour key, label
    ("force_true", "force", "force_true", "arm reaction force, true"),
    ("force_estimate", "force", "force_estimate", "force estimate m_B F_hat"),
    ("torque_true", "torque", "torque_true", "arm reaction torque, true"),
    ("torque_estimate", "torque", "torque_estimate", "torque estimate J_B T_hat"),
)

_BACKGROUND_TOP = [0.97, 0.98, 0.99]  # RGB in 0..1
_BACKGROUND_BOTTOM = [0.74, 0.78, 0.83]
_Z = np.array([0.0, 0.0, 1.0])


# -- results and robots ---------------------------------------------------------------


def robot_for_result(result, source=None):
    """The robot a result was computed with, checked against the result.

    ``source`` (a URDF path or robot name, as :func:`aerialmanip.load` takes) overrides
    the one recorded in ``result.meta["robot"]``: its ``urdf`` when that file exists,
    else its ``name``, else a shipped or example-robot-data robot whose URDF has the
    same file name.  Raises :class:`AerialManipError` (one line) when none is found or
    the result does not fit the robot (see :func:`check_result_fits`).
    """
    from ..model import EXAMPLE_ROBOTS, SHIPPED_URDF_NAME
    from ..robot import load

    info = result.meta.get("robot") or {}
    if source is None:
        urdf = info.get("urdf")
        name = info.get("name")
        if urdf and Path(urdf).is_file():
            source = urdf
        elif name in EXAMPLE_ROBOTS:
            source = name
        elif urdf and Path(urdf).name == SHIPPED_URDF_NAME:
            source = None
        else:
            by_file = [key for key, rel in EXAMPLE_ROBOTS.items() if urdf and Path(rel).name == Path(urdf).name]
            if by_file:
                source = by_file[0]
            elif not urdf and not name:
                raise AerialManipError("the result does not say which robot flew it (meta['robot'] is missing)")
            else:
                raise AerialManipError(f"the robot of this result is not available: {urdf or name} not found")
    robot = load(source)
    check_result_fits(result, robot)
    return robot


def check_result_fits(result, robot) -> None:
    """Refuse (one line) a result whose state sizes or arm joints are not the robot's."""
    info = result.meta.get("robot") or {}
    q = np.asarray(result.q)
    v = np.asarray(result.v)
    nq = info.get("nq", q.shape[-1] if q.ndim == 2 else None)
    nv = info.get("nv", v.shape[-1] if v.ndim == 2 else None)
    label = info.get("name") or "another robot"
    if q.ndim != 2 or v.ndim != 2 or len(q) != len(v) or len(q) != len(result.t):
        raise AerialManipError(
            f"result arrays have inconsistent shapes (t {np.shape(result.t)}, q {q.shape}, v {v.shape})"
        )
    if (q.shape[1], v.shape[1]) != (robot.nq, robot.nv):
        raise AerialManipError(
            f"result has q with {q.shape[1]} columns and v with {v.shape[1]}, "
            f"but {robot.name} has nq={robot.nq}, nv={robot.nv}"
        )
    if (nq, nv) != (robot.nq, robot.nv):
        raise AerialManipError(
            f"result is for a robot with nq={nq}, nv={nv}, but {robot.name} has nq={robot.nq}, nv={robot.nv}"
        )
    joints = info.get("arm_joints")
    if joints is not None and tuple(joints) != tuple(robot.arm_joint_names):
        raise AerialManipError(
            f"result is for {label} with arm joints {list(joints)}, but {robot.name} has {list(robot.arm_joint_names)}"
        )
    if len(result.t) == 0:
        raise AerialManipError("result has no samples")


def frame_samples(t, fps: float = FRAME_RATE, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Which samples to show, and when: ``(indices, playback_times)``.

    One sample per frame at ``fps`` frames per second of playback, i.e. every
    ``speed / fps`` seconds of flight (the sample at or just after each frame time),
    the last sample always included; when the result is logged more coarsely than
    that, every sample is shown.  ``playback_times`` (s, from 0) are
    ``(t[i] - t[0]) / speed``.
    """
    t = np.asarray(t, dtype=float)
    if speed <= 0 or not math.isfinite(speed):
        raise ConfigError(f"speed must be a positive number, got {speed}")
    if fps <= 0 or not math.isfinite(fps):
        raise ConfigError(f"frame rate must be a positive number, got {fps}")
    if len(t) == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    duration = float(t[-1] - t[0])
    frames = duration * fps / speed  # a float first: a tiny speed makes it inf, or more than memory holds
    if frames > MAX_FRAMES:
        raise ConfigError(f"speed {speed:g} replays {duration:g} s of flight in {frames:.3g} frames "
                          f"({duration / speed / 3600:.3g} h): the limit is {MAX_FRAMES:,.0f} frames; raise the speed")
    n_frames = int(math.floor(frames + 1e-9)) + 1
    wanted = t[0] + np.arange(n_frames) * speed / fps
    indices = np.searchsorted(t, wanted - 1e-9, side="left").clip(0, len(t) - 1)
    indices = np.unique(np.append(indices, len(t) - 1))
    return indices, (t[indices] - t[0]) / speed


@dataclass
class Wrenches:
    """The arm's reaction on the body, true and estimated, in the world frame (N, N m).

    Each attribute is (N, 3).  True: ``R_WB f_arm_B`` and ``R_WB tau_arm_B`` (or, for a
    result without those channels, ``m_B F_true_W`` and ``R_WB J_B T_true_B``).
    Estimated: ``m_B F_hat_W`` and ``R_WB J_B T_hat_B``, with m_B =
    ``meta["robot"]["base_mass"]`` (the robot's ``base_mass`` when absent) and
    J_B = ``robot.base_inertia_B``.
    """

    force_true: np.ndarray
    force_estimate: np.ndarray
    torque_true: np.ndarray
    torque_estimate: np.ndarray


def result_wrenches(result, robot) -> Wrenches:
    """:class:`Wrenches` of every sample of ``result``."""
    from ..frames import QUAT_WB

    q = np.asarray(result.q)
    R = _rotations(q[:, QUAT_WB])
    m_B = float((result.meta.get("robot") or {}).get("base_mass", robot.base_mass))
    J_B = robot.base_inertia_B
    channels = result.channels
    if "f_arm_B" in channels and "tau_arm_B" in channels:
        force_true = np.einsum("nij,nj->ni", R, np.asarray(channels["f_arm_B"], dtype=float))
        torque_true = np.einsum("nij,nj->ni", R, np.asarray(channels["tau_arm_B"], dtype=float))
    else:
        force_true = m_B * np.asarray(result.F_true_W, dtype=float)
        torque_true = np.einsum("nij,nj->ni", R, np.asarray(result.T_true_B, dtype=float) @ J_B.T)
    force_estimate = m_B * np.asarray(result.F_hat_W, dtype=float)
    torque_estimate = np.einsum("nij,nj->ni", R, np.asarray(result.T_hat_B, dtype=float) @ J_B.T)
    return Wrenches(force_true, force_estimate, torque_true, torque_estimate)


def _rotations(quats_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) stored (x, y, z, w), normalised."""
    quat = np.asarray(quats_xyzw, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    x, y, z, w = quat.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


# -- geometry helpers -------------------------------------------------------------------


def _quat_z_to(direction: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation taking +z onto ``direction`` (any length > 0)."""
    import pinocchio as pin

    quat = pin.Quaternion.FromTwoVectors(_Z, np.asarray(direction, dtype=float))
    quat.normalize()
    return np.array(quat.coeffs())


def _quat_of(R: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    quat = pin.Quaternion(np.asarray(R, dtype=float))
    quat.normalize()
    return np.array(quat.coeffs())


def _matrix(position=None, quat_xyzw=None, scale=None) -> np.ndarray:
    """Homogeneous matrix (4, 4) = translation * rotation * scale."""
    T = np.eye(4)
    if quat_xyzw is not None:
        x, y, z, w = quat_xyzw
        T[:3, :3] = _rotations(np.array([[x, y, z, w]]))[0]
    if scale is not None:
        T[:3, :3] = T[:3, :3] @ np.diag(scale)
    if position is not None:
        T[:3, 3] = position
    return T


def _tube(points: np.ndarray, radius: float, sides: int = 10) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices (V, 3) and triangles (F, 3) of a tube along a polyline, or None if it has no length."""
    points = np.asarray(points, dtype=float)
    keep = [0]
    for i in range(1, len(points)):
        if np.linalg.norm(points[i] - points[keep[-1]]) > 1e-4:
            keep.append(i)
    points = points[keep]
    n = len(points)
    if n < 2:
        return None
    segments = np.diff(points, axis=0)
    segments /= np.linalg.norm(segments, axis=1, keepdims=True)
    tangents = np.vstack([segments[:1], segments[:-1] + segments[1:], segments[-1:]])
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
    normal = np.cross(tangents[0], [0.0, 0.0, 1.0] if abs(tangents[0][2]) < 0.9 else [1.0, 0.0, 0.0])
    normal /= np.linalg.norm(normal)
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rings = []
    for i in range(n):
        normal = normal - normal.dot(tangents[i]) * tangents[i]
        length = np.linalg.norm(normal)
        if length < 1e-9:  # tangent turned onto the normal: pick a new one
            normal = np.cross(tangents[i], [1.0, 0.0, 0.0])
            length = np.linalg.norm(normal)
        normal /= length
        binormal = np.cross(tangents[i], normal)
        rings.append(points[i] + radius * (np.outer(np.cos(angles), normal) + np.outer(np.sin(angles), binormal)))
    vertices = np.vstack(rings)
    faces = []
    for i in range(n - 1):
        for k in range(sides):
            a, b = i * sides + k, i * sides + (k + 1) % sides
            c, d = a + sides, b + sides
            faces.append((a, b, d))
            faces.append((a, d, c))
    return vertices, np.array(faces)


def _dashes(points: np.ndarray, dash: float, gap: float) -> list[np.ndarray]:
    """The polyline cut into dashes of length ``dash`` separated by ``gap`` (m)."""
    points = np.asarray(points, dtype=float)
    if len(points) < 2:
        return []
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    pieces = []
    start = 0.0
    while start < s[-1]:
        stop = min(start + dash, s[-1])
        inside = (s > start) & (s < stop)
        piece = np.vstack([_at(points, s, start), points[inside], _at(points, s, stop)])
        pieces.append(piece)
        start = stop + gap
    return pieces


def _at(points: np.ndarray, s: np.ndarray, value: float) -> np.ndarray:
    return np.array([np.interp(value, s, points[:, k]) for k in range(3)])


def _merge(meshes) -> tuple[np.ndarray, np.ndarray] | None:
    vertices, faces, offset = [], [], 0
    for mesh in meshes:
        if mesh is None:
            continue
        vertices.append(mesh[0])
        faces.append(mesh[1] + offset)
        offset += len(mesh[0])
    if not vertices:
        return None
    return np.vstack(vertices), np.vstack(faces)


# -- the scene ---------------------------------------------------------------------------


class _ArrowShape:
    """An arrow along +z of its node: a unit shaft stretched by the node 'shaft' scale,
    and one or two cones at the tip (node 'head', 'head2')."""

    def __init__(self, node, colour: int, radius: float, head_length: float, head_radius: float,
                 double: bool = False, opacity: float = 1.0):
        import meshcat.geometry as mg

        self.node = node
        self.radius = radius
        self.head_length = head_length
        self.double = double
        material = mg.MeshPhongMaterial(color=colour, opacity=opacity, shininess=60)
        shaft = _IntrinsicCylinder(1.0, radius, _matrix(position=[0, 0, 0.5], quat_xyzw=_QUAT_Y_TO_Z))
        node["shaft"].set_object(shaft, material)
        cone = _IntrinsicCylinder(head_length, 0.0, _matrix(position=[0, 0, head_length / 2], quat_xyzw=_QUAT_Y_TO_Z),
                                  radius_bottom=head_radius)
        node["head"].set_object(cone, material)
        if double:
            node["head2"].set_object(cone, material)

    def parts(self, length: float) -> dict[str, dict[str, list[float]]]:
        """Transforms of the parts for an arrow ``length`` m long (tip included)."""
        length = max(float(length), 1e-6)
        heads = 2 if self.double else 1
        head_span = self.head_length * (1.0 + 0.6 * (heads - 1))
        if length >= head_span:
            head_scale, shaft = 1.0, length - head_span
        else:
            head_scale, shaft = length / head_span, 0.0
        step = 0.6 * self.head_length * head_scale
        parts = {
            "shaft": {"scale": [1.0, 1.0, max(shaft + step * (heads - 1), 1e-6)]},
            "head": {"position": [0.0, 0.0, shaft + step * (heads - 1)], "scale": [head_scale] * 3},
        }
        if self.double:
            parts["head2"] = {"position": [0.0, 0.0, shaft], "scale": [head_scale] * 3}
        return parts


@functools.lru_cache(maxsize=None)
def _intrinsic_cylinder_class():
    import meshcat.geometry as mg

    class IntrinsicCylinder(mg.Cylinder):
        """A cylinder (or cone) with a fixed transform in its node (meshcat's is along y)."""

        def __init__(self, height, radius, transform, radius_bottom=None):
            if radius_bottom is None:
                super().__init__(height, radius)
            else:
                super().__init__(height, radiusTop=radius, radiusBottom=radius_bottom)
            self.radialSegments = 24
            self._transform = transform

        def intrinsic_transform(self):
            # meshcat flattens this row-major into three.js's column-major array: transpose.
            return self._transform.T

    return IntrinsicCylinder


def _IntrinsicCylinder(*args, **kwargs):
    return _intrinsic_cylinder_class()(*args, **kwargs)


# three.js cylinders and cones are along +y; this turns +y onto +z.
_QUAT_Y_TO_Z = np.array([math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)])


@dataclass
class ViewSettings:
    """How a flight is drawn.

    force_scale : m per N; torque_scale : m per N m (arrows clipped at max_arrow, m).
    show_vehicle : draw the robot's URDF visuals (False draws everything else).
    show_estimates : draw the observers' estimates beside the true wrench.
    """

    force_scale: float = FORCE_SCALE
    torque_scale: float = TORQUE_SCALE
    max_arrow: float = MAX_ARROW_LENGTH
    show_vehicle: bool = True
    show_estimates: bool = True


class FlightScene:
    """A robot, its body axes, paths and wrench arrows in a ``meshcat.Visualizer``.

    ``vis`` is any meshcat Visualizer (connected to a server, or recording for an
    HTML page).  Everything is drawn under ``vis`` (``/meshcat``), whose transform
    shifts the flight's centre (see :meth:`frame`) to MeshCat's origin.
    """

    def __init__(self, vis, robot, settings: ViewSettings | None = None):
        import meshcat.geometry as mg
        import pinocchio as pin

        self.vis = vis
        self.robot = robot
        self.settings = settings or ViewSettings()
        self.center = np.zeros(3)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            from pinocchio.visualize import MeshcatVisualizer
        self.pin_viz = MeshcatVisualizer(robot.model, None, robot.visual_model)
        self.pin_viz.initViewer(viewer=vis)
        self.pin_viz.loadViewerModel(rootNodeName="robot")
        self._visual_nodes = {self.pin_viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
                              for g in self.pin_viz.visual_model.geometryObjects}
        if not self.settings.show_vehicle:
            vis["robot"].set_property("visible", False)
        size = self._vehicle_radius()
        self.axis_length = 1.5 * size
        triad = vis["body_axes"]
        for axis, key in enumerate(("axis_x", "axis_y", "axis_z")):
            node = triad[("x", "y", "z")[axis]]
            shape = _ArrowShape(node, COLOURS[key], radius=0.006, head_length=0.045, head_radius=0.016)
            direction = np.eye(3)[axis]
            node.set_transform(_matrix(quat_xyzw=_quat_z_to(direction)))
            for part, pose in shape.parts(self.axis_length).items():
                node[part].set_transform(_matrix(position=pose.get("position"), scale=pose["scale"]))
        self.arrows: dict[str, _ArrowShape] = {}
        for name, kind, colour, _label in ARROWS:
            if name.endswith("estimate") and not self.settings.show_estimates:
                continue
            estimate = name.endswith("estimate")
            self.arrows[name] = _ArrowShape(
                vis["wrench"][name], COLOURS[colour], radius=0.011 if not estimate else 0.009,
                head_length=0.05, head_radius=0.024, double=(kind == "torque"),
            )
        # Arrow anchors in B, side by side, 12 cm apart: the forces beside the body
        # (true on its left, +y), the torques above it (true in front, +x).
        self.anchors_B = {
            "force_true": np.array([0.0, 0.06, 0.0]),
            "force_estimate": np.array([0.0, -0.06, 0.0]),
            "torque_true": np.array([0.06, 0.0, 0.07]),
            "torque_estimate": np.array([-0.06, 0.0, 0.07]),
        }
        # MeshCat's own grid and axes sit at its origin, which is the flight's centre here.
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", _BACKGROUND_TOP)
        vis["/Background"].set_property("bottom_color", _BACKGROUND_BOTTOM)
        self._mg = mg

    # -- static parts --------------------------------------------------------------------
    def _vehicle_radius(self) -> float:
        radii = [float(np.linalg.norm(rotor.p_B[:2])) for rotor in self.robot.rotors]
        return max(radii) if radii else 0.25

    def draw_paths(self, trail_W: np.ndarray | None, reference_W: np.ndarray | None) -> None:
        """The flown path (solid tube) and the reference (dashed tube), world frame, m."""
        mg = self._mg
        for name, points, colour, radius, dashed in (
            ("trail", trail_W, COLOURS["trail"], 0.007, False),
            ("reference", reference_W, COLOURS["reference"], 0.005, True),
        ):
            node = self.vis["paths"][name]
            if points is None or len(points) < 2:
                node.delete()
                continue
            if dashed:
                mesh = _merge(_tube(piece, radius, sides=8) for piece in _dashes(points, 0.05, 0.035))
            else:
                mesh = _tube(points, radius)
            if mesh is None:
                node.delete()
                continue
            node.set_object(mg.TriangularMeshGeometry(*mesh), mg.MeshPhongMaterial(color=colour, shininess=30))

    def draw_ground(self, around_W: np.ndarray, half_size: float) -> None:
        """A square grid on z = 0 (0.25 m cells; 0.5 m beyond 2 m) centred under ``around_W``, and the world axes."""
        mg = self._mg
        cell = 0.5 if half_size > 2.0 else 0.25
        half = math.ceil(half_size / cell) * cell
        cx, cy = (round(float(around_W[0]) / cell) * cell, round(float(around_W[1]) / cell) * cell)
        ticks = np.arange(-half, half + 1e-9, cell)
        lines = []
        for tick in ticks:
            lines += [[cx + tick, cy - half, 0.0], [cx + tick, cy + half, 0.0]]
            lines += [[cx - half, cy + tick, 0.0], [cx + half, cy + tick, 0.0]]
        self.vis["ground"]["grid"].set_object(
            mg.LineSegments(mg.PointsGeometry(np.array(lines, dtype=np.float32).T),
                            mg.LineBasicMaterial(color=COLOURS["grid"]))
        )
        axes = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1]], dtype=np.float32) * 0.5
        colours = np.array([[0.9, 0.1, 0.1]] * 2 + [[0.1, 0.6, 0.1]] * 2 + [[0.1, 0.3, 0.9]] * 2, dtype=np.float32)
        self.vis["ground"]["world_axes"].set_object(
            mg.LineSegments(mg.PointsGeometry(axes.T, color=colours.T), mg.LineBasicMaterial(vertexColors=True))
        )

    def frame(self, points_W: np.ndarray, direction=(1.0, -1.45, 0.75)) -> None:
        """Shift the scene so that the bounding box of ``points_W`` is at MeshCat's origin,
        and put the camera where it sees all of it, from ``direction`` (world frame)."""
        points_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
        points_W = points_W[np.all(np.isfinite(points_W), axis=1)]
        if len(points_W) == 0:
            points_W = np.zeros((1, 3))
        low, high = points_W.min(axis=0), points_W.max(axis=0)
        self.center = (low + high) / 2
        extent = float(max(np.max(high - low), 2.5 * self._vehicle_radius()))
        self.vis.set_transform(_matrix(position=-self.center))
        direction = np.asarray(direction, dtype=float)
        offset = direction / np.linalg.norm(direction) * (0.6 + 1.35 * extent)
        camera = self.vis["/Cameras/default/rotated/<object>"]
        camera.set_property("fov", 45)
        # The camera's node is rotated by +90 deg about x (three.js is y-up): W (x, y, z) is (x, z, -y) there.
        camera.set_property("position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.draw_ground(self.center, max(1.5, 0.5 * extent + 1.0))

    # -- moving parts -------------------------------------------------------------------
    def draw_world(self, world_table: dict, free_names: list[str]) -> None:
        """A scenario's world (its ``[world]`` table as the result's meta records it): the
        ground as a plate, the static objects where they stand, the free objects (posed by
        :meth:`poses`' ``world_state``) and the contact-force arrow."""
        self.world = _WorldDrawing(self, world_table, free_names)

    def poses(self, q: np.ndarray, wrench: dict[str, np.ndarray] | None = None,
              world_state=None) -> dict[str, dict[str, list[float]]]:
        """Node path (relative to ``vis``) -> its position/quaternion/scale for configuration q.

        ``wrench`` maps the names in :data:`ARROWS` to world vectors (N or N m); arrows
        not given are drawn with no length.  ``world_state``: (objects_q (n, 7), contact
        force on the robot (3,) N, the point it is drawn from (3,) m), world frame, for a
        scene with a world (:meth:`draw_world`).
        """
        import pinocchio as pin

        viz = self.pin_viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        poses = {}
        for geometry_id, geometry in enumerate(viz.visual_model.geometryObjects):
            placement = viz.visual_data.oMg[geometry_id]
            node = viz.getViewerNodeName(geometry, pin.GeometryType.VISUAL)
            poses[node] = {
                "position": placement.translation.tolist(),
                "quaternion": _quat_of(placement.rotation).tolist(),
                "scale": np.asarray(geometry.meshScale, dtype=float).tolist(),
            }
        p_WB = np.asarray(q[0:3], dtype=float)
        R_WB = _rotations(np.asarray(q[3:7], dtype=float)[None, :])[0]
        quat_WB = _quat_of(R_WB)
        poses["body_axes"] = {"position": p_WB.tolist(), "quaternion": quat_WB.tolist()}
        wrench = wrench or {}
        for name, shape in self.arrows.items():
            kind = "force" if name.startswith("force") else "torque"
            scale = self.settings.force_scale if kind == "force" else self.settings.torque_scale
            vector = np.asarray(wrench.get(name, np.zeros(3)), dtype=float)
            magnitude = float(np.linalg.norm(vector)) if np.all(np.isfinite(vector)) else 0.0
            length = min(magnitude * scale, self.settings.max_arrow)
            quat = _quat_z_to(vector) if magnitude > 1e-9 else quat_WB
            poses[f"wrench/{name}"] = {"position": (p_WB + R_WB @ self.anchors_B[name]).tolist(),
                                       "quaternion": quat.tolist()}
            for part, pose in shape.parts(length).items():
                poses[f"wrench/{name}/{part}"] = pose
        if world_state is not None and getattr(self, "world", None) is not None:
            poses.update(self.world.poses(*world_state))
        return poses

    def display(self, q: np.ndarray, wrench: dict[str, np.ndarray] | None = None, world_state=None) -> None:
        """Show configuration q (and the wrench arrows, and the world's state) now."""
        for node, pose in self.poses(q, wrench, world_state).items():
            self.vis[node].set_transform(_matrix(pose.get("position"), pose.get("quaternion"), pose.get("scale")))

    def keyframe(self, frame, q: np.ndarray, wrench: dict[str, np.ndarray] | None = None, world_state=None) -> None:
        """Add configuration q (and the arrows, and the world's state) to an animation frame
        (``animation.at_frame(vis, k)``)."""
        for node, pose in self.poses(q, wrench, world_state).items():
            target = frame[node]
            if "position" in pose:
                target.set_property("position", "vector3", pose["position"])
            if "quaternion" in pose:
                target.set_property("quaternion", "quaternion", pose["quaternion"])
            if "scale" in pose and node not in self._visual_nodes:  # a mesh's scale is fixed: set once by display()
                target.set_property("scale", "vector3", pose["scale"])


# -- playing a result -----------------------------------------------------------------------


class _Flight:
    """A result prepared for playback: the samples shown, their poses' inputs."""

    def __init__(self, result, robot, speed: float, fps: float):
        check_result_fits(result, robot)
        result = _finite_part(result)
        self.result = result
        self.robot = robot
        self.speed = float(speed)
        self.indices, self.times = frame_samples(result.t, fps, speed)
        self.wrenches = result_wrenches(result, robot)
        self.q = np.asarray(result.q, dtype=float)
        self.trail = self.q[:, 0:3]
        reference = np.asarray(result.channels.get("p_ref_W", np.zeros((0, 3))), dtype=float)
        self.reference = reference if reference.ndim == 2 and reference.shape[1:] == (3,) else None
        self.world = _world_of(result)

    def world_state(self, i: int):
        """Sample i's world (see :meth:`FlightScene.poses`), None without a world."""
        if self.world is None:
            return None
        channels = self.result.channels
        points = channels["contact_points_W"][i]
        points = points[np.all(np.isfinite(points), axis=1)]
        anchor = points.mean(axis=0) if len(points) else self.q[i, :3]
        return channels["objects_q"][i], channels["contact_force_W"][i], anchor

    def wrench(self, i: int) -> dict[str, np.ndarray]:
        return {name: getattr(self.wrenches, name)[i] for name, *_ in ARROWS}

    def prepare(self, scene: FlightScene) -> None:
        trail = self.trail[np.all(np.isfinite(self.trail), axis=1)]
        reference = None
        if self.reference is not None:
            reference = self.reference[np.all(np.isfinite(self.reference), axis=1)]
        scene.draw_paths(trail, reference)
        extent_points = trail if reference is None else np.vstack([trail, reference])
        scene.frame(extent_points)
        if self.world is not None:
            scene.draw_world(*self.world)
        first = self.indices[0]
        scene.display(self.q[first], self.wrench(first), self.world_state(first))

    def legend(self, scene: FlightScene) -> tuple[list[tuple[str, str]], list[str]]:
        entries = [(f"#{COLOURS[colour]:06x}", label) for name, _kind, colour, label in ARROWS if name in scene.arrows]
        entries += [(f"#{COLOURS['trail']:06x}", "flown path p_WB"), (f"#{COLOURS['reference']:06x}", "reference p_ref_W (dashed)")]
        if self.world is not None:
            entries += [(f"#{COLOURS['contact']:06x}", "contact force on the robot"),
                        (f"#{COLOURS['free_object']:06x}", "free objects"), (f"#{COLOURS['static_object']:06x}", "static objects")]
        entries += [(f"#{COLOURS['axis_x']:06x}", "body x (forward)"), (f"#{COLOURS['axis_y']:06x}", "body y (left)"),
                    (f"#{COLOURS['axis_z']:06x}", "body z (up)")]
        s = scene.settings
        notes = [
            f"force {s.force_scale:g} m/N, torque {s.torque_scale:g} m/(N m) (double head); arrows clipped at {s.max_arrow:g} m",
            f"{self.robot.name}, scenario {self.result.meta.get('scenario', '?')}, {_status_text(self.result)}",
        ]
        return entries, notes


WORLD_CHANNELS = ("objects_q", "contact_force_W", "contact_points_W")


def _world_of(result):
    """(the world table, the free objects' names) of a result flown in a world, else None."""
    table = (result.meta.get("parameters") or {}).get("world")
    names = (result.meta.get("world") or {}).get("objects")
    if not isinstance(table, dict) or names is None or not all(key in result.channels for key in WORLD_CHANNELS):
        return None
    if np.shape(result.channels["objects_q"])[1:] != (len(names), 7):
        raise AerialManipError(f"result's objects_q has shape {np.shape(result.channels['objects_q'])}, "
                               f"its meta names {len(names)} free objects")
    return table, list(names)


class _WorldDrawing:
    """The world's nodes under ``world/`` (see :meth:`FlightScene.draw_world`)."""

    def __init__(self, scene: "FlightScene", table: dict, free_names: list[str]):
        import pinocchio as pin

        mg = scene._mg
        vis = scene.vis["world"]
        ground = table.get("ground")
        if isinstance(ground, dict):
            normal = np.asarray(ground.get("normal", (0.0, 0.0, 1.0)), dtype=float)
            centre = scene.center.copy()
            centre[2] = float(ground.get("height", 0.0)) - 0.005
            vis["ground"].set_object(mg.Box([12.0, 12.0, 0.01]),
                                     mg.MeshLambertMaterial(color=COLOURS["ground"], opacity=0.55, transparent=True))
            vis["ground"].set_transform(_matrix(position=centre, quat_xyzw=_quat_z_to(normal)))
        self.free = free_names
        for obj in table.get("objects", []):
            geometry = _object_geometry(mg, obj)
            if "mass" in obj:
                vis["objects"][obj["name"]].set_object(geometry, mg.MeshPhongMaterial(color=COLOURS["free_object"]))
                continue
            R = pin.rpy.rpyToMatrix(*obj.get("rpy", (0.0, 0.0, 0.0)))
            vis["static"][obj["name"]].set_object(
                geometry, mg.MeshLambertMaterial(color=COLOURS["static_object"], opacity=0.85, transparent=True))
            vis["static"][obj["name"]].set_transform(_matrix(position=obj["p_W"], quat_xyzw=_quat_of(R)))
        self.arrow = _ArrowShape(vis["contact"], COLOURS["contact"], radius=0.011, head_length=0.05, head_radius=0.024)
        self.scale = scene.settings.force_scale
        self.max_arrow = scene.settings.max_arrow

    def poses(self, objects_q: np.ndarray, force_W: np.ndarray, anchor_W: np.ndarray) -> dict:
        poses = {f"world/objects/{name}": {"position": objects_q[i, :3].tolist(),
                                           "quaternion": np.asarray(objects_q[i, 3:7], float).tolist()}
                 for i, name in enumerate(self.free)}
        magnitude = float(np.linalg.norm(force_W)) if np.all(np.isfinite(force_W)) else 0.0
        poses["world/contact"] = {"position": np.asarray(anchor_W, float).tolist(),
                                  "quaternion": _quat_z_to(force_W).tolist() if magnitude > 1e-9 else [0.0, 0.0, 0.0, 1.0]}
        for part, pose in self.arrow.parts(min(magnitude * self.scale, self.max_arrow)).items():
            poses[f"world/contact/{part}"] = pose
        return poses


def _object_geometry(mg, obj: dict):
    """A world object's shape as a meshcat geometry (a cylinder's axis along its z)."""
    if obj["shape"] == "box":
        return mg.Box(obj["size"])
    if obj["shape"] == "sphere":
        return mg.Sphere(obj["radius"])
    return _IntrinsicCylinder(obj["length"], obj["radius"], _matrix(quat_xyzw=_QUAT_Y_TO_Z))


def _finite_part(result):
    """The result up to its first non-finite configuration (a diverged run is shown until it blew up)."""
    from ..sim.result import SimResult

    finite = np.all(np.isfinite(np.asarray(result.q, dtype=float)), axis=1) & np.isfinite(np.asarray(result.t, dtype=float))
    if finite.all():
        return result
    if not finite[0]:
        raise AerialManipError("result has no finite configuration to show (its first sample is not finite)")
    n = int(np.argmin(finite))
    channels = {key: (value[:n] if np.ndim(value) and len(value) == len(finite) else value)
                for key, value in result.channels.items()}
    return SimResult(channels, result.meta)


def _status_text(result) -> str:
    status = result.meta.get("status", "completed")
    message = result.meta.get("message", "")
    return f"{status}: {message}" if message else str(status)



def _meshcat():
    """Import meshcat (and its server module, which warns about a pyzmq API) quietly."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat
