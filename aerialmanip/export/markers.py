"""A world flight's scene as visualization_msgs markers: ground, objects and contacts (docs/export.md).

:func:`world_markers` gives one visualization_msgs/MarkerArray per logged sample, in ``world``:

- ``ground`` (id 0): the ground as a flat CUBE, its top face on the plane, wide enough for
  the flight and the objects;
- each static object (ns = its name, id 0): a CUBE, SPHERE or CYLINDER at its pose;
- each free object (ns = its name, id 0): the same, at its logged pose (``objects_q``);
- ``contact_points`` (id 0): a SPHERE_LIST of the sample's contact points, deleted (action
  DELETE) when there is none: Foxglove refuses a SPHERE_LIST without points;
- ``contact_forces`` (ids 0..): an ARROW per point, from the point along the force on the
  pair's second body there (``contact_forces_W``), FORCE_SCALE m per N; the ids the previous
  sample had and this one lacks are deleted.

Every marker is ADD with lifetime 0 (it lasts until replaced) and not frame-locked (``world``
is the fixed frame).  The ground and the static objects are repeated in every message:
Foxglove's 3D panel clears its markers on a seek and is then given only the last message
of each topic, so a scene sent once would vanish after the first seek.
"""

from __future__ import annotations

import numpy as np

from .. import frames
from . import ros2
from .ros2 import WORLD_FRAME

ARROW, CUBE, SPHERE, CYLINDER, SPHERE_LIST = 0, 1, 2, 3, 7
"""visualization_msgs/Marker types."""
ADD, DELETE = 0, 2
"""visualization_msgs/Marker actions."""

FORCE_SCALE = 0.01
"""Contact-force arrows' length per newton, m/N (10 N: 0.1 m)."""
POINT_DIAMETER = 0.02
"""The contact points' spheres, m."""
GROUND_THICKNESS = 0.01
"""The ground cube's thickness, m (its top face is the plane)."""
GROUND_MARGIN = 2.0
"""How far the ground reaches past the flight and the objects, m."""

COLORS = {
    "ground": (0.45, 0.5, 0.45, 0.5),   # translucent: Foxglove's grid at z = 0 shows through
    "static": (0.6, 0.6, 0.68, 0.85),
    "free": (0.9, 0.55, 0.15, 1.0),
    "contact_points": (0.95, 0.1, 0.1, 1.0),
    "contact_forces": (1.0, 0.85, 0.1, 1.0),
}
"""RGBA in [0, 1] of each kind of marker."""

_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def has_world(result) -> bool:
    """True when ``result`` was flown in a world (its meta holds the [world] table and the run's
    world channels were logged)."""
    return isinstance((result.meta.get("parameters") or {}).get("world"), dict) and "objects_q" in result.channels


def world_markers(result, t_ns: np.ndarray) -> list[bytes]:
    """The MarkerArray of every sample of a world flight (see the module), CDR."""
    from ..world.spec import World

    world = World.from_table(result.meta["parameters"]["world"])
    by_name = {obj.name: obj for obj in world.objects}
    free = [by_name[name] for name in (result.meta.get("world") or {}).get("objects", [obj.name for obj in world.objects if not obj.static])]
    static = [obj for obj in world.objects if obj.static]
    channels = result.channels
    objects_q = np.asarray(channels["objects_q"], dtype=float).reshape(len(t_ns), len(free), 7)
    points_W = np.asarray(channels["contact_points_W"], dtype=float)
    forces_W = np.asarray(channels["contact_forces_W"], dtype=float)
    counts = np.isfinite(points_W[:, :, 0]).sum(axis=1)  # the logged points come first, NaN after
    gone = np.maximum(np.concatenate([[0], counts[:-1]]) - counts, 0)
    fixed = _fixed_markers(world, static, _ground_extent(result, objects_q, static))

    def layout_of(key):
        count, deleted = key
        layout = ros2.CdrLayout().uint32(len(fixed) + len(free) + 1 + count + deleted)
        for draw in fixed:
            draw(layout)
        for i, obj in enumerate(free):
            _shape(layout, obj.name, obj, COLORS["free"], pose_block=f"object{i}")
        if count:
            _marker(layout, "contact_points", 0, SPHERE_LIST, ADD, scale=(POINT_DIAMETER,) * 3, color=COLORS["contact_points"],
                    points=("points", count))
        else:
            _marker(layout, "contact_points", 0, SPHERE_LIST, DELETE)
        for k in range(count):
            _marker(layout, "contact_forces", k, ARROW, ADD, scale=(0.008, 0.016, 0.02), color=COLORS["contact_forces"],
                    points=(f"arrow{k}", 2))
        for k in range(count, count + deleted):
            _marker(layout, "contact_forces", k, ARROW, DELETE)
        return layout

    def blocks_of(key, rows):
        count, _ = key
        blocks = {f"object{i}": objects_q[rows, i] for i in range(len(free))}
        if count:
            blocks["points"] = points_W[rows, :count].reshape(len(rows), -1)
            tips = points_W[rows, :count] + FORCE_SCALE * forces_W[rows, :count]
            for k in range(count):
                blocks[f"arrow{k}"] = np.hstack([points_W[rows, k], tips[:, k]])
        return blocks

    keys = list(zip(counts.tolist(), gone.tolist()))
    return ros2.fill_varying(keys, layout_of, t_ns, blocks_of)


def _fixed_markers(world, static, extent: float) -> list:
    """The markers that never change, as functions that write one into a layout: the ground (if
    any) and each static object."""
    markers = []
    if world.ground is not None:
        markers.append(lambda layout: _marker(layout, "ground", 0, CUBE, ADD, pose=_ground_pose(world.ground),
                                              scale=(2 * extent, 2 * extent, GROUND_THICKNESS), color=COLORS["ground"]))
    for obj in static:
        markers.append(lambda layout, obj=obj: _shape(layout, obj.name, obj, COLORS["static"], pose=_object_pose(obj)))
    return markers


def _ground_extent(result, objects_q: np.ndarray, static) -> float:
    """Half the ground's side, m: the farthest horizontal reach of the base, the free objects and
    the static objects' centres from the origin, plus GROUND_MARGIN."""
    reach = [np.abs(np.asarray(result.q, dtype=float)[:, :2]).ravel(), np.abs(objects_q[..., :2]).ravel(),
             np.abs([obj.p_W[:2] for obj in static]).ravel()]
    finite = np.concatenate([r[np.isfinite(r)] for r in reach] + [np.zeros(1)])
    return float(finite.max()) + GROUND_MARGIN


def _ground_pose(ground) -> np.ndarray:
    """The ground cube's centre and orientation: its z along the plane's normal n, its top face
    through (0, 0, height); the shortest rotation of e_z onto n, (x, y, z, w)."""
    n = np.asarray(ground.normal, dtype=float)
    quat = np.array([-n[1], n[0], 0.0, 1.0 + n[2]])
    centre = np.array([0.0, 0.0, ground.height]) - 0.5 * GROUND_THICKNESS * n
    return np.concatenate([centre, quat / np.linalg.norm(quat)])


def _object_pose(obj) -> np.ndarray:
    """A static object's [p_WO, quat_WO (x, y, z, w)] from its p_W and rpy."""
    import pinocchio as pin

    return np.concatenate([obj.p_W, frames.quat_xyzw_from_rotation(pin.rpy.rpyToMatrix(*obj.rpy))])


def _shape(layout, ns: str, obj, color, pose=None, pose_block: str | None = None) -> None:
    """An object's CUBE (scale: its size), SPHERE (its diameter) or CYLINDER (diameter, diameter,
    length: both have their axis along z)."""
    if obj.shape == "box":
        marker_type, scale = CUBE, obj.size
    elif obj.shape == "sphere":
        marker_type, scale = SPHERE, (2 * obj.radius,) * 3
    else:
        marker_type, scale = CYLINDER, (2 * obj.radius, 2 * obj.radius, obj.length)
    _marker(layout, ns, 0, marker_type, ADD, pose=pose, pose_block=pose_block, scale=scale, color=color)


def _marker(layout, ns: str, marker_id: int, marker_type: int, action: int, pose=None, pose_block: str | None = None,
            scale=(0.0, 0.0, 0.0), color=(0.0, 0.0, 0.0, 0.0), points: tuple[str, int] | None = None) -> None:
    """One visualization_msgs/Marker in ``world``, its fields in the .msg's order.  pose: fixed
    (7,) values, or the name of a (7,) block; points: (block name, count) of a geometry_msgs/Point[]."""
    layout.header(WORLD_FRAME).string(ns).int32(marker_id).int32(marker_type).int32(action)
    layout.float64s(pose_block, 7, _IDENTITY if pose is None and pose_block is None else pose)
    layout.float64s(None, 3, scale).float32s(color)
    layout.int32(0).uint32(0)  # lifetime 0: until replaced or deleted
    layout.boolean(False)  # frame_locked: world is the fixed frame
    name, count = points if points is not None else (None, 0)
    layout.float64_sequence(name, count, width=3)
    layout.uint32(0)  # colors: none (the marker's color)
    layout.string("")  # texture_resource
    layout.int32(0).uint32(0).string("").string("").uint32(0)  # texture: header (stamp 0, no frame), format, data
    layout.uint32(0)  # uv_coordinates
    layout.string("").string("")  # text, mesh_resource
    layout.string("").uint32(0)  # mesh_file: filename, data
    layout.boolean(False)  # mesh_use_embedded_materials
