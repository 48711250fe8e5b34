"""The console's 3D scene: playback's :class:`~aerialmanip.viz.FlightScene`, fed live.

meshcat-python's ``Visualizer`` accepts any window with ``send(command)``; ours keeps
the scene tree (so a browser that connects late gets the whole scene) and batches the
commands of one frame into one websocket message for the bundled MeshCat viewer:
repeated ``[u32 little-endian length][msgpack command]`` (the page hands each command
to ``viewer.handle_command_bytestring``, what meshcat's own client does).
"""

from __future__ import annotations

import struct
from collections import deque

import numpy as np

from .. import frames

TRAIL_POINTS = 600  # flown-path samples kept (10 s at the 60 Hz state rate)
PATH_PERIOD = 0.5  # s between redraws of the flown path and the reference path
TARGET_COLOUR = 0x43A047  # the operator's position reference
EE_TARGET_COLOUR = 0xFF6F00  # the end-effector target
FRAME_HALF_SIZE = 1.5  # m: the first view shows this much around the vehicle (the page then follows it)
GROUND_HALF_SIZE = 4.0  # m: the ground grid drawn around the vehicle ...
GROUND_RECENTRE = 1.0  # m: ... and drawn again around it once it is this far from the grid's centre


def pack_batch(commands: list[bytes]) -> bytes:
    """Commands as one message: each prefixed by its length (u32, little-endian)."""
    return b"".join(struct.pack("<I", len(command)) + command for command in commands)


class SceneFeed:
    """A meshcat window that keeps the scene and hands out what changed."""

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.pending: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [part for part in data.get("path", "").split("/") if part]
        kind = data["type"]
        if kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            node = find_node(self.tree, path)
            if kind == "set_object":
                node.object, node.properties = packed, []
            elif kind == "set_transform":
                node.transform = packed
            elif kind == "set_property":
                # keep only the latest value of each property
                name = data.get("property")
                node.properties = [p for p in node.properties if umsgpack.unpackb(p).get("property") != name] + [packed]
        self.pending.append(packed)

    def flush(self) -> bytes:
        """What changed since the last flush, as one batch."""
        batch, self.pending = pack_batch(self.pending), []
        return batch

    def whole_scene(self) -> bytes:
        """The entire scene as one batch (for a viewer that just connected)."""
        from meshcat.servers.tree import walk

        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(node.object)
            commands.extend(node.properties)
            if node.transform is not None:
                commands.append(node.transform)
        return pack_batch(commands)

    def get_image(self):  # pinocchio's MeshcatVisualizer only checks that it exists
        raise NotImplementedError("the console cannot capture images")


class ConsoleScene:
    """Vehicle, arm, body axes, flown path, operator's targets and the arm-reaction arrows."""

    def __init__(self, robot, world=None):
        import meshcat
        import meshcat.geometry as mg

        from ..viz import FlightScene

        self.robot = robot
        self.feed = SceneFeed()
        self.vis = meshcat.Visualizer(window=self.feed)
        self.scene = FlightScene(self.vis, robot)
        self._frame_around((0.0, 0.0, 1.5))
        self._ground_centre = np.zeros(2)
        self._draw_ground((0.0, 0.0))
        self.scene.display(robot.neutral())
        for name, colour, radius in (("position_target", TARGET_COLOUR, 0.035), ("ee_target", EE_TARGET_COLOUR, 0.025)):
            self.vis["operator"][name].set_object(mg.Sphere(radius), mg.MeshLambertMaterial(color=colour, opacity=0.75, transparent=True))
        self.vis["operator"]["ee_target"].set_property("visible", False)
        self.trail: deque = deque(maxlen=TRAIL_POINTS)
        self.reference: deque = deque(maxlen=TRAIL_POINTS)
        self._next_paths = 0.0
        self._m_B = robot.base_mass
        self._J_B = robot.base_inertia_B
        self._ee_visible = False
        if world is not None:  # the world's ground, static and free objects, the contact arrow (docs/world.md)
            self.scene.draw_world(world.to_dict(), [obj.name for obj in world.objects if not obj.static])
        self.feed.flush()

    def _frame_around(self, p_W) -> None:
        """The first view (camera distance, the scene's offset) around the vehicle's position p_W (m).

        Only once: the page eases the scene's offset onto the vehicle from then on (console.js,
        "the view"), so the view follows smoothly instead of jumping.
        """
        x, y = float(p_W[0]), float(p_W[1])
        self.scene.frame(np.array([[x - FRAME_HALF_SIZE, y - FRAME_HALF_SIZE, 0.0], [x + FRAME_HALF_SIZE, y + FRAME_HALF_SIZE, 2.0]]))

    def _draw_ground(self, p_W) -> None:
        """The ground grid around the horizontal position p_W[:2] (m)."""
        self._ground_centre = np.array(p_W[:2], dtype=float)
        self.scene.draw_ground(np.array([self._ground_centre[0], self._ground_centre[1], 0.0]), GROUND_HALF_SIZE)

    def wrench(self, state: dict) -> dict[str, np.ndarray]:
        """The arrows' world vectors (N, N m), as playback draws them (viz.result_wrenches)."""
        R_WB = frames.rotation_from_quat_xyzw(np.array(state["quat_WB"]))
        return {
            "force_true": self._m_B * np.array(state["F_true_W"]),
            "force_estimate": self._m_B * np.array(state["F_hat_W"]),
            "torque_true": R_WB @ (self._J_B @ np.array(state["T_true_B"])),
            "torque_estimate": R_WB @ (self._J_B @ np.array(state["T_hat_B"])),
        }

    def update(self, state: dict) -> bytes:
        """Draw a state snapshot; returns the batch of commands to send."""
        q = np.concatenate([state["p_WB"], state["quat_WB"], state["q_arm"]])
        self.scene.display(q, self.wrench(state), self._world_state(state))
        self.vis["operator"]["position_target"].set_transform(_translation(state["p_ref_W"]))
        target = state.get("ee_target_W")
        if (target is not None) != self._ee_visible:
            self._ee_visible = target is not None
            self.vis["operator"]["ee_target"].set_property("visible", self._ee_visible)
        if target is not None:
            self.vis["operator"]["ee_target"].set_transform(_translation(target))
        if np.max(np.abs(np.array(state["p_WB"][:2]) - self._ground_centre)) > GROUND_RECENTRE:
            self._draw_ground(np.round(np.array(state["p_WB"][:2])))  # whole metres: the grid's lines stay put
        self.trail.append(state["p_WB"])
        self.reference.append(state["p_ref_W"])
        if state["t"] >= self._next_paths:
            self._next_paths = state["t"] + PATH_PERIOD
            self.scene.draw_paths(np.array(self.trail), np.array(self.reference))
        return self.feed.flush()


    @staticmethod
    def _world_state(state: dict):
        """(objects_q (n, 7), contact force (3,) N, its anchor (3,) m) of a state in a world, else None."""
        if state.get("objects") is None:
            return None
        objects_q = np.array([obj["p_W"] + obj["quat"] for obj in state["objects"]]).reshape(-1, 7)
        return objects_q, np.array(state["contact_force_W"]), np.array(state["p_WB"])


def _translation(p_W) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, 3] = p_W
    return matrix
