"""Frictional point contact between free rigid bodies and static geometry, at the velocity level.

Hard (non-penetrating) Coulomb contact with Pinocchio 4's constraint solvers, as measured in
the contact spike (docs/world.md):

1. coal finds the pairs closer than the margin and their contact patches
   (``pin.computeCollisions``, ``pin.computeContactPatches``): each patch point is a
   ``pin.PointContactConstraintModel`` whose frame has z along the patch normal, from
   shape 1 to shape 2;
2. the free velocity ``v_free = v + dt aba(q, v, tau)``, the Delassus operator of the
   contacts (``pin.ConstraintCholeskyDecomposition``) and ``g = J v_free`` plus, per point,
   ``gap/dt`` when apart (speculative contact: a body may close the gap in one step, no more)
   or ``baumgarte * gap/dt`` when penetrating (the position error, removed a fraction per step);
3. ADMM solves the cone complementarity problem (PGS when ADMM does not converge); the
   impulses ``lam`` give ``v+ = v_free + M^-1 J^T lam`` and the force ``lam/dt``.

:class:`ContactSolver` does 1-3 for any Pinocchio model and geometry (the stepper owns the
integration); :class:`ContactWorld` is a world's free objects stepped with it by
semi-implicit Euler.  The constraint models are rebuilt only when the set of contacts
(pairs and point counts) changes; otherwise their placements are updated in place, the
Cholesky structure is kept and the solver is warm-started with the last impulses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import coal
import numpy as np
import pinocchio as pin

from ..errors import ContactError
from ..frames import GRAVITY
from .spec import ContactParameters, World, WorldObject

GROUND = "ground"
# chol.compute's damping: 0 gives a NaN Delassus operator for redundant contacts (4 corners,
# 12 rows, on a 6-dof body), and PGS then "converges" to zero impulses (spike trap 1).
CHOLESKY_DAMPING = 1e-10
MU_PROX = 1e-6
# ADMM estimates the Delassus operator's spectrum (for its rho) with a Lanczos run every
# solve, as long as the problem by default: 3 steps give the same impulses at rest and cut a
# five-object step by a third (benchmarks/bench_contact.py); rho only sets ADMM's pace.
LANCZOS_SIZE = 3


class Contacts:
    """The contact points of one step, n of them, world frame.

    points_W (n, 3) m: midway between the two surfaces.  normals_W (n, 3): unit, from body 1
    to body 2.  forces_W (n, 3) N: the force on body 2 by body 1 (body 1 feels its opposite),
    mean over the step.  gaps (n,) m: signed distance at the step's start (< 0: penetrating).
    pairs (n,) int: index into ``names``, (body 1, body 2) per collision pair.  The arrays
    are made on first use (a stepper that logs every k-th step pays for those only).
    """

    def __init__(self, names, patches=(), impulses=np.zeros(0), dt=1.0, solver="", iterations=0, converged=True):
        self.names = names
        self._patches, self._impulses, self._dt = patches, impulses, dt
        self.solver, self.iterations, self.converged = solver, iterations, converged

    @cached_property
    def pairs(self) -> np.ndarray:
        return np.array([k for patch in self._patches for k in [patch[0]] * len(patch[3])], dtype=int)

    @cached_property
    def gaps(self) -> np.ndarray:
        return np.array([patch[2] for patch in self._patches for _ in patch[3]], dtype=float)

    @property
    def count(self) -> int:
        """How many contact points."""
        return sum(len(patch[3]) for patch in self._patches)

    @cached_property
    def _frames(self) -> np.ndarray:
        if not self._patches:
            return np.zeros((0, 3, 3))
        return np.repeat(np.array([patch[1] for patch in self._patches]), [len(patch[3]) for patch in self._patches], axis=0)

    @cached_property
    def points_W(self) -> np.ndarray:
        if not self._patches:
            return np.zeros((0, 3))
        return 0.5 * (np.concatenate([patch[3] for patch in self._patches]) + np.concatenate([patch[4] for patch in self._patches]))

    @cached_property
    def normals_W(self) -> np.ndarray:
        return self._frames[:, :, 2]

    @cached_property
    def forces_W(self) -> np.ndarray:
        return np.matmul(self._frames, self._impulses.reshape(-1, 3, 1))[:, :, 0] / self._dt

    @property
    def bodies(self) -> list[tuple[str, str]]:
        """(body 1, body 2) names per point."""
        return [self.names[k] for k in self.pairs]

    def force_on(self, name: str) -> np.ndarray:
        """The total contact force on one body, (3,) N, world frame."""
        if not self.pairs.size:
            return np.zeros(3)
        sign = np.array([(b == name) - (a == name) for a, b in self.names], dtype=float)[self.pairs]
        return sign @ self.forces_W


def frame_from_normal(n_W: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose z column is the unit normal n_W (3,): a contact frame."""
    nx, ny, nz = n_W.tolist()
    tx, ty, tz = (1.0, 0.0, 0.0) if abs(nx) < 0.9 else (0.0, 1.0, 0.0)
    dot = tx * nx + ty * ny + tz * nz
    tx, ty, tz = tx - dot * nx, ty - dot * ny, tz - dot * nz
    norm = (tx * tx + ty * ty + tz * tz) ** 0.5
    tx, ty, tz = tx / norm, ty / norm, tz / norm
    # np.cross costs ~10x this on 3-vectors: the frame is built once per patch per step
    return np.array([[tx, ny * tz - nz * ty, nx],
                     [ty, nz * tx - nx * tz, ny],
                     [tz, nx * ty - ny * tx, nz]])


def _solver(kind: str, params: ContactParameters):
    tol = params.tolerance
    if kind == "admm":
        settings, solver, result = pin.ADMMSolverSettings(), pin.ADMMConstraintSolver(), pin.ADMMSolverResult()
        settings.mu_prox = MU_PROX
        settings.lanczos_size = LANCZOS_SIZE
    else:
        settings, solver, result = pin.PGSSolverSettings(), pin.PGSConstraintSolver(), pin.PGSSolverResult()
    settings.max_iterations = params.max_iterations
    settings.absolute_feasibility_tol = settings.relative_feasibility_tol = tol
    settings.absolute_complementarity_tol = settings.relative_complementarity_tol = tol
    settings.solve_ncp = True
    return solver, settings, result


class ContactSolver:
    """The contact impulses of a Pinocchio model's geometry over one step.

    model, geometry : the Pinocchio model and its GeometryModel, whose collision pairs are
    the ones that may touch.  friction : (n_pairs,) Coulomb coefficient per pair.
    params : the contact model's parameters.
    """

    def __init__(self, model: pin.Model, geometry: pin.GeometryModel, friction, params: ContactParameters):
        self.model, self.geometry, self.params = model, geometry, params
        self.friction = np.asarray(friction, dtype=float)
        self.geometry_data = pin.GeometryData(geometry)
        for request in self.geometry_data.collisionRequests:
            request.enable_contact = True          # pinocchio's default False: NaN normals for GJK pairs
            request.security_margin = params.margin
        for request in self.geometry_data.contactPatchRequests:
            request.max_num_patch = 1
            request.setPatchTolerance(params.patch_tolerance)
            request.setNumSamplesCurvedShapes(params.curved_samples)
        # the vector's elements, wrapped once: iterating it anew costs ~1 us per pair per step
        self._patch_results = list(self.geometry_data.contactPatchResults)
        objects = geometry.geometryObjects
        self._pairs = [(pair.first, pair.second) for pair in geometry.collisionPairs]
        self.names = tuple((objects[a].name, objects[b].name) for a, b in self._pairs)
        self.refresh()
        self.admm = _solver("admm", params)
        self.pgs = _solver("pgs", params)
        self._impulses = np.zeros(0)
        self.rebuilds = 0
        self.fallbacks = 0       # steps where ADMM did not converge and PGS was asked
        self.unconverged = 0     # steps where neither converged (their impulses are used)

    def refresh(self) -> None:
        """Read the pairs' joints and active flags anew (after a shape moved to another joint,
        as a grasp does); the next solve rebuilds its constraints."""
        objects = self.geometry.geometryObjects
        self._joints = [(objects[a].parentJoint, objects[b].parentJoint) for a, b in self._pairs]
        self._active = list(self.geometry_data.activeCollisionPairs)
        self._signature = None

    def detect(self, data: pin.Data, q: np.ndarray) -> None:
        """Forward kinematics, the geometry's placements and the narrow phase at q."""
        pin.computeCollisions(self.model, data, self.geometry, self.geometry_data, q, False)
        pin.computeContactPatches(self.geometry, self.geometry_data)

    def touching(self) -> bool:
        """True when the last :meth:`detect` found an active pair within the margin (else no
        solve is needed: the step is free)."""
        return any(active and result.numContactPatches() for active, result in zip(self._active, self._patch_results))

    def _patches(self):
        """The active pairs' patches: (pair index, R_WC (3, 3) the contact frame (z: the normal
        from shape 1 to shape 2), gap m, points on shape 1 (size, 3), on shape 2 (size, 3))."""
        patches = []
        for k, result in enumerate(self._patch_results):
            if not self._active[k] or not result.numContactPatches():
                continue
            patch = result.getContactPatch(0)
            size = range(patch.size())
            # a patch's points all carry its signed distance (docs/world.md, patch tolerance)
            patches.append((k, frame_from_normal(patch.getNormal()), patch.penetration_depth,
                            np.array([patch.getPointShape1(i) for i in size]),
                            np.array([patch.getPointShape2(i) for i in size])))
        return patches

    def _rebuild(self, data, pairs):
        self.constraints = pin.StdVec_ConstraintModel()
        self.constraint_data = pin.StdVec_ConstraintData()
        identity = pin.SE3.Identity()
        for k in pairs:
            j1, j2 = self._joints[k]
            point = pin.PointContactConstraintModel(self.model, j1, identity, j2, identity)
            point.setFriction(float(self.friction[k]))
            constraint = pin.ConstraintModel(point)
            self.constraints.append(constraint)
            self.constraint_data.append(constraint.createData())
        # extract() and the placements are references into the list, and their rotation and
        # translation numpy views of it: writing into the views costs a tenth of building
        # two pin.SE3 per point per step (as iterating Python lists, not the wrapped vectors)
        self._anchors = []
        for constraint in self.constraints:
            point = constraint.extract()
            one, two = point.joint1_placement, point.joint2_placement
            self._anchors.append((one.rotation, one.translation, two.rotation, two.translation))
        self._calcs = [(constraint.calc, cdata) for constraint, cdata in zip(self.constraints, self.constraint_data)]
        self.cholesky = pin.ConstraintCholeskyDecomposition(self.model, data, self.constraints, self.constraint_data)
        self._impulses = np.zeros(0)
        self.rebuilds += 1

    def _place(self, data, patches):
        """Each constraint's two anchors in its joints' frames (rotation: the contact frame)."""
        anchors, oMi, i = self._anchors, data.oMi, 0
        for k, R_WC, _, points1, points2 in patches:
            j1, j2 = self._joints[k]
            R_1C, p_1 = self._local(oMi, j1, R_WC, points1)
            R_2C, p_2 = self._local(oMi, j2, R_WC, points2)
            for n in range(len(points1)):
                R1, t1, R2, t2 = anchors[i + n]
                R1[:] = R_1C
                t1[:] = p_1[n]
                R2[:] = R_2C
                t2[:] = p_2[n]
            i += len(points1)

    @staticmethod
    def _local(oMi, joint, R_WC, points_W):
        """The contact frame and points (size, 3) in a joint's frame (the universe's: as they are)."""
        if joint == 0:
            return R_WC, points_W
        oMj = oMi[joint]
        R_WJ = oMj.rotation
        return R_WJ.T @ R_WC, (points_W - oMj.translation) @ R_WJ

    def solve(self, data: pin.Data, v_free: np.ndarray, dt: float):
        """The impulses for one step of dt s from v_free (nv,), after :meth:`detect` at q.

        ``data`` must also hold ``pin.crba(model, data, q, pin.Convention.WORLD)`` (the constraint
        Jacobians read data.J and data.oMi).  Returns (J (3n, nv), lam (3n,) N s, Contacts).
        Raises ContactError when the impulses are not finite.
        """
        patches = self._patches()
        if not patches:
            self._signature, self._impulses = (), np.zeros(0)
            return None, np.zeros(0), Contacts(self.names)
        signature = tuple((patch[0], len(patch[3])) for patch in patches)
        warm = signature == self._signature
        if not warm:
            self._rebuild(data, [patch[0] for patch in patches for _ in patch[3]])
            self._signature = signature
        self._place(data, patches)
        model, constraints, constraint_data = self.model, self.constraints, self.constraint_data
        for calc, cdata in self._calcs:
            calc(model, data, cdata)
        self.cholesky.compute(model, data, constraints, constraint_data, CHOLESKY_DAMPING)
        delassus = self.cholesky.getDelassusOperatorCholeskyExpression()
        J = pin.getConstraintsJacobian(model, data, constraints, constraint_data)
        g = J @ v_free
        kp = self.params.baumgarte
        g[2::3] += [gap / dt if gap > 0.0 else kp * gap / dt for patch in patches for gap in [patch[2]] * len(patch[3])]
        lam, used, iterations, converged = self._impulses_for(data, delassus, g, warm)
        if not np.isfinite(lam).all():
            bad = ~np.isfinite(lam.reshape(-1, 3)).all(axis=1)
            pairs = [patch[0] for patch in patches for _ in patch[3]]
            names = sorted({self.names[k] for k, b in zip(pairs, bad) if b})
            raise ContactError("contact not resolved (non-finite impulses) between "
                               + ", ".join(f"{a} and {b}" for a, b in names))
        self._impulses = lam
        return J, lam, Contacts(self.names, patches, lam, dt, used, iterations, converged)

    def _impulses_for(self, data, delassus, g, warm):
        solver, settings, result = self.admm
        if warm and self._impulses.size == g.size:
            result.setConstraintImpulseGuess(self._impulses)   # only valid for the same contact list
        else:
            result.clearConstraintImpulseGuess()
        if solver.solve(delassus, g, self.constraints, self.constraint_data, settings, result):
            return result.retrieveConstraintImpulses().copy(), "admm", result.iterations, True
        # ADMM's unconverged impulses are usually fine (spike trap 10); PGS never failed there.
        self.fallbacks += 1
        admm_lam = result.retrieveConstraintImpulses().copy()
        # ADMM leaves its rho + mu_prox in the operator's damping (the decomposition, updated
        # in place; updateDamping does not undo it): PGS solves the problem as posed, on a
        # decomposition computed anew, not that softened one
        self.cholesky.compute(self.model, data, self.constraints, self.constraint_data, CHOLESKY_DAMPING)
        delassus = self.cholesky.getDelassusOperatorCholeskyExpression()
        solver, settings, result = self.pgs
        converged = solver.solve(delassus, g, self.constraints, self.constraint_data, settings, result)
        lam = result.retrieveConstraintImpulses().copy()
        if not converged:
            self.unconverged += 1
            if not np.all(np.isfinite(lam)):
                lam = admm_lam
        return lam, "pgs", result.iterations, converged


def _shape(obj: WorldObject):
    if obj.shape == "box":
        return coal.Box(*obj.size)
    if obj.shape == "sphere":
        return coal.Sphere(obj.radius)
    return coal.Cylinder(obj.radius, obj.length)


def _pose(obj: WorldObject) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*obj.rpy), np.array(obj.p_W))


@dataclass
class WorldShapes:
    """What :func:`add_world` put in a model and its geometry.  free: the world's free objects;
    joints, moving: each one's free-flyer joint and shape index; fixed: the ground's and the
    static objects' shape indices (on the universe); friction_of: each shape's Coulomb
    coefficient, by name."""

    free: list
    joints: list
    moving: list
    fixed: list
    friction_of: dict


def add_world(model: pin.Model, geometry: pin.GeometryModel, world: World) -> WorldShapes:
    """Add a world to ``model`` and ``geometry``: a free-flyer joint (after the model's own) with
    its body and shape per free object, and the ground's and static objects' shapes on the universe."""
    shapes = WorldShapes([obj for obj in world.objects if not obj.static], [], [], [], {})
    for obj in shapes.free:
        joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), obj.name)
        model.appendBodyToJoint(joint, pin.Inertia(obj.mass, np.zeros(3), obj.rotational_inertia()), pin.SE3.Identity())
        shapes.joints.append(joint)
        shapes.moving.append(geometry.addGeometryObject(pin.GeometryObject(obj.name, joint, pin.SE3.Identity(), _shape(obj))))
        shapes.friction_of[obj.name] = obj.friction
    if world.ground is not None:
        plane = coal.Halfspace(np.array(world.ground.normal), world.ground.offset)
        shapes.fixed.append(geometry.addGeometryObject(pin.GeometryObject(GROUND, 0, pin.SE3.Identity(), plane)))
        shapes.friction_of[GROUND] = world.ground.friction
    for obj in world.objects:
        if obj.static:
            shapes.fixed.append(geometry.addGeometryObject(pin.GeometryObject(obj.name, 0, _pose(obj), _shape(obj))))
            shapes.friction_of[obj.name] = obj.friction
    return shapes


def add_pairs(geometry: pin.GeometryModel, pairs, friction_of: dict) -> list[float]:
    """Make ``pairs`` (shape indices) collision pairs of ``geometry``; returns each pair's Coulomb
    coefficient, the geometric mean of its two shapes' (``friction_of``, by name)."""
    for a, b in pairs:
        geometry.addCollisionPair(pin.CollisionPair(a, b))
    names = [obj.name for obj in geometry.geometryObjects]
    return [np.sqrt(friction_of[names[a]] * friction_of[names[b]]) for a, b in pairs]


def object_configurations(free) -> np.ndarray:
    """The free objects' initial configurations, (7 n,): [p_WO, quat_WO (x, y, z, w)] each."""
    if not free:
        return np.zeros(0)
    return np.concatenate([pin.SE3ToXYZQUAT(_pose(obj)) for obj in free])


class ContactWorld:
    """A world's free objects, each a free-flyer joint, stepped with contact.

    State (Pinocchio's layout, one free flyer per free object in the world's order):
    ``q`` (7 n,) [p_WO, quat_WO (x, y, z, w)], ``v`` (6 n,) [v_O, w_O] (object-frame
    velocities).  Static objects and the ground are geometry of the universe.
    """

    def __init__(self, world: World, gravity: float = GRAVITY):
        self.world = world
        model = pin.Model()
        model.gravity = pin.Motion(np.array([0.0, 0.0, -gravity, 0.0, 0.0, 0.0]))
        geometry = pin.GeometryModel()
        shapes = add_world(model, geometry, world)
        self.free = shapes.free
        moving, fixed = shapes.moving, shapes.fixed
        pairs = [(a, b) for a in fixed for b in moving] + [(a, b) for i, a in enumerate(moving) for b in moving[i + 1:]]
        friction = add_pairs(geometry, pairs, shapes.friction_of)
        self.model, self.geometry = model, geometry
        self.data = model.createData()
        self.solver = ContactSolver(model, geometry, friction, world.contact)
        self.q = object_configurations(self.free)
        self.v = np.zeros(model.nv)
        self.t = 0.0
        self._zero = np.zeros(model.nv)

    def index(self, name: str) -> int:
        """The free object's index in the state (its joint is index + 1)."""
        for i, obj in enumerate(self.free):
            if obj.name == name:
                return i
        raise KeyError(f"no free object named {name!r} (static objects and the ground have no state)")

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(p_WO (3,) m, R_WO (3, 3)) of a free object."""
        i = self.index(name)
        pose = pin.XYZQUATToSE3(self.q[7 * i:7 * i + 7])
        return pose.translation.copy(), pose.rotation.copy()

    def set_velocity(self, name: str, v_W=(0.0, 0.0, 0.0), w_W=(0.0, 0.0, 0.0)) -> None:
        """Set a free object's twist from world-frame velocities (m/s, rad/s)."""
        i = self.index(name)
        R_WO = self.pose(name)[1]
        self.v[6 * i:6 * i + 6] = np.concatenate([R_WO.T @ np.asarray(v_W, float), R_WO.T @ np.asarray(w_W, float)])

    def velocity_W(self, name: str) -> np.ndarray:
        """A free object's linear velocity, (3,) m/s, world frame."""
        i = self.index(name)
        return self.pose(name)[1] @ self.v[6 * i:6 * i + 3]

    def energy(self) -> float:
        """Kinetic plus potential energy of the free objects, J (potential 0 at z = 0)."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, self.q, self.v)
        return kinetic + pin.computePotentialEnergy(self.model, self.data, self.q)

    def step(self, dt: float, tau: np.ndarray | None = None) -> Contacts:
        """Advance dt s by semi-implicit Euler with contact; tau (nv,) the generalized force
        on the objects besides gravity (None: none).  Returns the step's contacts."""
        if not dt > 0.0:
            raise ValueError(f"ContactWorld.step: dt must be positive, got {dt!r}")
        model, data, q, v = self.model, self.data, self.q, self.v
        tau = self._zero if tau is None else tau
        self.solver.detect(data, q)
        if self.solver.touching():
            pin.crba(model, data, q, pin.Convention.WORLD)    # data.J and oMi for the constraints
        v_free = v + dt * pin.aba(model, data, q, v, tau)
        J, lam, contacts = self.solver.solve(data, v_free, dt)
        v_next = v_free if J is None else v + dt * pin.aba(model, data, q, v, tau + J.T @ (lam / dt))
        self.q = pin.integrate(model, q, v_next * dt)
        self.v = v_next
        self.t += dt
        return contacts
