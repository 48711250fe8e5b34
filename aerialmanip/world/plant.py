"""The robot in a world: one Pinocchio model of the vehicle and the free objects, stepped with contact.

The plant of a scenario with a ``[world]`` table (docs/world.md, "The robot in the world").
The model is the robot's (its joints first, so the robot's q and v are the head of the
world's) with one free-flyer joint per free object after it; the geometry is the robot's
URDF ``<collision>`` elements (feet, tool tip) and the world's shapes.  Pairs that may touch:
each robot shape against the ground, the static objects and the free objects; each free
object against the ground, the static objects and the other free objects (no robot
self-contact).

:meth:`WorldPlant.step` has the signature of the integrators (:mod:`aerialmanip.sim.integrators`):
it advances the robot's (q, v) by one semi-implicit Euler step with contact, the objects'
state kept inside, so the contract stepper runs a world scenario as it runs any other.

Grasping: :meth:`grip` holds the nearest graspable free object whose surface is within
``world.capture_distance`` of the tool tip, rigidly: its inertia joins the tip's link at its
actual relative pose (in the plant's and the truth's models), its shape moves to the tip's
joint (so what it touches pushes the robot) and its own free joint is parked on the tip's
motion; :meth:`release` gives it back its joint with the tip's velocity at its pose.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from ..errors import ModelError
from .contact import ContactError, Contacts, ContactSolver, _shape, add_pairs, add_world, object_configurations
from .spec import World

LANDED_SUPPORT = 0.1
"""A vehicle is landed when the ground and static objects carry more than this fraction of its weight."""


def robot_collision_model(robot) -> pin.GeometryModel:
    """The URDF's collision geometry (empty when it declares none), for the robot's model."""
    try:
        return pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.COLLISION,
                                     package_dirs=robot.package_dirs)
    except (ValueError, RuntimeError) as error:
        raise ModelError(f"{robot.urdf_path}: cannot load the collision geometry: {str(error).splitlines()[0]}") from None


class WorldPlant:
    """The robot and a :class:`World`, stepped with contact (module doc).

    robot : the loaded robot.  world : the scenario's world.  truth_model : the run's own
    copy of the robot's model (a held object's inertia joins it too, so the logged truth
    includes what the arm carries).
    """

    def __init__(self, robot, world: World, truth_model: pin.Model):
        self.robot, self.world, self.truth_model = robot, world, truth_model
        model = robot.model.copy()
        geometry = robot_collision_model(robot)
        self.robot_shapes = list(range(len(geometry.geometryObjects)))
        robot_friction = world.ground.friction if world.ground is not None else 0.5
        shapes = add_world(model, geometry, world)
        for index in self.robot_shapes:
            shapes.friction_of[geometry.geometryObjects[index].name] = robot_friction
        self.free, self._object_joints = shapes.free, shapes.joints
        moving, fixed = shapes.moving, shapes.fixed
        pairs = ([(a, b) for a in fixed for b in self.robot_shapes] + [(a, b) for a in moving for b in self.robot_shapes]
                 + [(a, b) for a in fixed for b in moving] + [(a, b) for i, a in enumerate(moving) for b in moving[i + 1:]])
        friction = add_pairs(geometry, pairs, shapes.friction_of)
        self._pairs = pairs
        self._moving = moving
        on_base = [obj.parentJoint == 1 for obj in geometry.geometryObjects]  # joint 1: the free flyer, the base
        self._standing = np.array([float((a in fixed and on_base[b]) or (b in fixed and on_base[a])) for a, b in pairs])
        self.model, self.geometry = model, geometry
        self.data = model.createData()
        self.solver = ContactSolver(model, geometry, friction, world.contact)
        self.nq, self.nv = robot.nq, robot.nv
        self.q_objects = object_configurations(self.free)
        self.v_objects = np.zeros(6 * len(self.free))
        self._tau = np.zeros(model.nv)
        self._objects_no_force = [pin.Force.Zero() for _ in range(model.njoints - robot.model.njoints)]
        self._tip_joint, self._tip_placement = self._tip()
        self.held: int | None = None      # index into self.free
        self._held_pose = pin.SE3.Identity()  # the held object's pose in the tip joint's frame
        self.last_contacts = Contacts(self.solver.names)
        self._robot_sign = self._signs()
        self.weight = robot.total_mass * float(np.linalg.norm(model.gravity.linear))  # N, the model's own g

    def _tip(self):
        frame_name = self.robot.ee_frame_name
        if frame_name is None:
            return None, None
        frame = self.model.frames[self.model.getFrameId(frame_name)]
        return frame.parentJoint, frame.placement

    def _signs(self) -> np.ndarray:
        """Per pair: +1 when the robot is its body 2, -1 its body 1, 0 neither (the robot's side
        of its contact force: forces are on body 2)."""
        robot_joints = range(1, self.robot.model.njoints)
        on_robot = [obj.parentJoint in robot_joints for obj in self.geometry.geometryObjects]
        return np.array([float(on_robot[b]) - float(on_robot[a]) for a, b in self._pairs])

    # -- the state -----------------------------------------------------------------------------
    def _combined(self, q: np.ndarray, v: np.ndarray):
        return np.concatenate([q, self.q_objects]), np.concatenate([v, self.v_objects])

    def object_index(self, name: str) -> int:
        for i, obj in enumerate(self.free):
            if obj.name == name:
                return i
        raise KeyError(f"no free object named {name!r}")

    def object_pose(self, i: int) -> pin.SE3:
        """Free object i's pose in W."""
        return pin.XYZQUATToSE3(self.q_objects[7 * i:7 * i + 7])

    # -- a step --------------------------------------------------------------------------------
    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, f_ext, dt: float):
        """One semi-implicit Euler step of dt s with contact from the robot's (q (nq,), v (nv,))
        under its generalized force tau (nv,) and external forces f_ext (Pinocchio's, per robot
        joint, None: none).  Returns (q_next, v_next, a (nv,) m/s^2 the robot's mean
        acceleration over the step, contact included); the objects advance with it and
        :attr:`last_contacts` holds the step's contacts.  Raises ContactError when the
        contacts cannot be resolved (the message names the bodies)."""
        model, data = self.model, self.data
        q_c, v_c = self._combined(q, v)
        if self.held is not None:
            self._park_held(q_c, v_c)
        tau_c = self._tau
        tau_c[:self.nv] = tau
        args = (model, data, q_c, v_c, tau_c)
        if f_ext is not None:  # the robot's joints' forces, none on the objects' joints
            args = args + (list(f_ext) + self._objects_no_force,)
        self.solver.detect(data, q_c)
        touching = self.solver.touching()
        if touching:
            pin.crba(model, data, q_c, pin.Convention.WORLD)   # data.J and oMi for the constraints
        v_free = v_c + dt * pin.aba(*args)
        J, lam, contacts = self.solver.solve(data, v_free, dt)  # (None, ... at once when not touching)
        if J is None:
            v_next = v_free
        else:
            impulse = J.T @ (lam / dt)
            v_next = v_c + dt * pin.aba(model, data, q_c, v_c, tau_c + impulse, *args[5:])
        q_next = pin.integrate(model, q_c, v_next * dt)
        self.last_contacts = contacts
        self.q_objects, self.v_objects = q_next[self.nq:].copy(), v_next[self.nv:].copy()
        a = (v_next[:self.nv] - v) / dt
        return q_next[:self.nq].copy(), v_next[:self.nv].copy(), a

    # -- what the log reads ----------------------------------------------------------------------
    def contact_wrench_W(self, p_WB: np.ndarray):
        """The last step's total contact wrench on the robot, world frame, about the base origin
        p_WB (3,) m: (force (3,) N, torque (3,) N m)."""
        contacts = self.last_contacts
        if not contacts.pairs.size:
            return np.zeros(3), np.zeros(3)
        forces = contacts.forces_W * self._robot_sign[contacts.pairs][:, None]
        return forces.sum(axis=0), np.cross(contacts.points_W - p_WB, forces).sum(axis=0)

    def support_force(self) -> float:
        """The upward force (N, world z) the ground and static objects put on the robot's base
        (its feet: the shapes of the base link; not the tool tip) in the last step."""
        contacts = self.last_contacts
        if not contacts.pairs.size:
            return 0.0
        forces = contacts.forces_W[:, 2] * self._robot_sign[contacts.pairs] * self._standing[contacts.pairs]
        return float(forces.sum())

    @property
    def landed(self) -> bool:
        """Standing on its feet: the ground and static objects carry more than LANDED_SUPPORT of
        the robot's weight through the base link's shapes."""
        return self.support_force() > LANDED_SUPPORT * self.weight

    # -- grasping ------------------------------------------------------------------------------
    def grip(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """Close the gripper at the robot's (q, v): hold the nearest graspable free object within
        the capture distance of the tool tip.  Returns its name (None: nothing in reach)."""
        if self.held is not None or self._tip_joint is None:
            return None
        q_c, v_c = self._combined(q, v)
        pin.forwardKinematics(self.model, self.data, q_c)
        oMtip = self.data.oMi[self._tip_joint] * self._tip_placement
        probe, probe_pose = coal.Sphere(1e-4), coal.Transform3s(oMtip.rotation, oMtip.translation)
        best, best_distance = None, self.world.capture_distance
        for i, obj in enumerate(self.free):
            if not obj.graspable:
                continue
            pose = self.object_pose(i)
            request, result = coal.DistanceRequest(), coal.DistanceResult()
            distance = coal.distance(probe, probe_pose, _shape(obj), coal.Transform3s(pose.rotation, pose.translation),
                                     request, result)
            if distance <= best_distance:
                best, best_distance = i, distance
        if best is not None:
            self._attach(best)
        return None if best is None else self.free[best].name

    def _attach(self, i: int) -> None:
        joint = self._tip_joint
        self._held_pose = self.data.oMi[joint].actInv(self.object_pose(i))
        inertia = self._held_pose.act(self.model.inertias[self._object_joints[i]])
        for model in (self.model, self.truth_model):
            model.inertias[joint] = model.inertias[joint] + inertia
        self._move_shape(i, joint, self._held_pose, active=False)
        self.held = i

    def release(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """Open the gripper: the held object (its name returned; None: none) leaves with the
        tip's velocity at its pose."""
        if self.held is None:
            return None
        i, joint = self.held, self._tip_joint
        q_c, v_c = self._combined(q, v)
        self._park_held(q_c, v_c)
        inertia = self._held_pose.act(self.model.inertias[self._object_joints[i]])
        for model in (self.model, self.truth_model):
            model.inertias[joint] = model.inertias[joint] - inertia
        self._move_shape(i, self._object_joints[i], pin.SE3.Identity(), active=True)
        self.held = None
        return self.free[i].name

    def _park_held(self, q_c: np.ndarray, v_c: np.ndarray) -> None:
        """The held object's free joint on the tip's motion (its pose and twist follow the grasp)."""
        pin.forwardKinematics(self.model, self.data, q_c, v_c)
        joint, i = self._tip_joint, self.held
        pose = self.data.oMi[joint] * self._held_pose
        self.q_objects[7 * i:7 * i + 7] = pin.SE3ToXYZQUAT(pose)
        self.v_objects[6 * i:6 * i + 6] = self._held_pose.actInv(self.data.v[joint]).vector
        q_c[self.nq + 7 * i:self.nq + 7 * i + 7] = self.q_objects[7 * i:7 * i + 7]
        v_c[self.nv + 6 * i:self.nv + 6 * i + 6] = self.v_objects[6 * i:6 * i + 6]

    def _move_shape(self, i: int, joint: int, placement: pin.SE3, active: bool) -> None:
        """Free object i's shape onto ``joint`` at ``placement``; its pairs with the robot's own
        shapes (de)activated, since a shape on the tip cannot push the tip."""
        shape = self._moving[i]
        geometry_object = self.geometry.geometryObjects[shape]
        geometry_object.parentJoint = joint
        geometry_object.placement = placement
        for k, (a, b) in enumerate(self._pairs):
            if shape in (a, b) and (a in self.robot_shapes or b in self.robot_shapes):
                if active:
                    self.solver.geometry_data.activateCollisionPair(k)
                else:
                    self.solver.geometry_data.deactivateCollisionPair(k)
        self.solver.refresh()
        self._robot_sign = self._signs()


__all__ = ["WorldPlant", "ContactError", "robot_collision_model", "LANDED_SUPPORT"]
