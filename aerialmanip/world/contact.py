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

import coal
import numpy as np
import pinocchio as pin

from ..errors import AerialManipError
from ..frames import GRAVITY
from .spec import ContactParameters, World, WorldObject

GROUND = "ground"
# chol.compute's damping: 0 gives a NaN Delassus operator for redundant contacts (4 corners,
# 12 rows, on a 6-dof body), and PGS then "converges" to zero impulses (spike trap 1).
CHOLESKY_DAMPING = 1e-10
MU_PROX = 1e-6


class ContactError(AerialManipError):
    """A contact the model cannot resolve (the solver's impulses are not finite)."""


@dataclass
class Contacts:
    """The contact points of one step, n of them, world frame.

    points_W (n, 3) m: midway between the two surfaces.  normals_W (n, 3): unit, from body 1
    to body 2.  forces_W (n, 3) N: the force on body 2 by body 1 (body 1 feels its opposite),
    mean over the step.  gaps (n,) m: signed distance at the step's start (< 0: penetrating).
    pairs (n,) int: index into ``names``, (body 1, body 2) per collision pair.
    """

    points_W: np.ndarray
    normals_W: np.ndarray
    forces_W: np.ndarray
    gaps: np.ndarray
    pairs: np.ndarray
    names: tuple[tuple[str, str], ...]
    solver: str = ""
    iterations: int = 0
    converged: bool = True

    @property
    def bodies(self) -> list[tuple[str, str]]:
        """(body 1, body 2) names per point."""
        return [self.names[k] for k in self.pairs]

    def force_on(self, name: str) -> np.ndarray:
        """The total contact force on one body, (3,) N, world frame."""
        sign = np.array([(b == name) - (a == name) for a, b in self.names], dtype=float)[self.pairs]
        return sign @ self.forces_W if self.pairs.size else np.zeros(3)

    @staticmethod
    def none(names) -> "Contacts":
        empty = np.zeros((0, 3))
        return Contacts(empty, empty, empty, np.zeros(0), np.zeros(0, dtype=int), names)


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
        self._joints = [(objects[a].parentJoint, objects[b].parentJoint) for a, b in self._pairs]
        self.admm = _solver("admm", params)
        self.pgs = _solver("pgs", params)
        self._signature = None
        self._impulses = np.zeros(0)
        self.rebuilds = 0
        self.fallbacks = 0       # steps where ADMM did not converge and PGS was asked
        self.unconverged = 0     # steps where neither converged (their impulses are used)

    def detect(self, data: pin.Data, q: np.ndarray) -> None:
        """Forward kinematics, the geometry's placements and the narrow phase at q."""
        pin.computeCollisions(self.model, data, self.geometry, self.geometry_data, q, False)
        pin.computeContactPatches(self.geometry, self.geometry_data)

    def _patches(self):
        """Active pairs' patch points: pair index (n,), contact frames R_WC (n, 3, 3) (z: the
        normal from shape 1 to shape 2), the points on shape 1 and on shape 2 (n, 3), world."""
        pairs, frames, points1, points2 = [], [], [], []
        for k, result in enumerate(self._patch_results):
            if not result.numContactPatches():
                continue
            patch = result.getContactPatch(0)
            size = patch.size()
            pairs += [k] * size
            frames += [frame_from_normal(patch.getNormal())] * size
            points1 += [patch.getPointShape1(i) for i in range(size)]
            points2 += [patch.getPointShape2(i) for i in range(size)]
        return np.array(pairs, dtype=int), frames, points1, points2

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
        # extract() is a reference into the list: kept, it saves ~1 us per point per step (as
        # does iterating Python lists rather than the wrapped vectors)
        self._points = [constraint.extract() for constraint in self.constraints]
        self._calcs = [(constraint.calc, cdata) for constraint, cdata in zip(self.constraints, self.constraint_data)]
        self.cholesky = pin.ConstraintCholeskyDecomposition(self.model, data, self.constraints, self.constraint_data)
        self._impulses = np.zeros(0)
        self.rebuilds += 1

    def _place(self, data, pairs, frames, points1, points2):
        """Each constraint's two anchors in its joints' frames (rotation: the contact frame)."""
        joints, oMi = self._joints, data.oMi
        for point, k, R_WC, p1, p2 in zip(self._points, pairs.tolist(), frames, points1, points2):
            j1, j2 = joints[k]
            # the universe's placement is the identity: skip its actInv
            point.joint1_placement = pin.SE3(R_WC, p1) if j1 == 0 else oMi[j1].actInv(pin.SE3(R_WC, p1))
            point.joint2_placement = oMi[j2].actInv(pin.SE3(R_WC, p2))

    def solve(self, data: pin.Data, v_free: np.ndarray, dt: float):
        """The impulses for one step of dt s from v_free (nv,), after :meth:`detect` at q.

        ``data`` must also hold ``pin.crba(model, data, q, pin.Convention.WORLD)`` (the constraint
        Jacobians read data.J and data.oMi).  Returns (J (3n, nv), lam (3n,) N s, Contacts).
        Raises ContactError when the impulses are not finite.
        """
        pairs, frames, points1, points2 = self._patches()
        if pairs.size == 0:
            self._signature, self._impulses = (), np.zeros(0)
            return None, np.zeros(0), Contacts.none(self.names)
        signature = tuple(pairs.tolist())
        warm = signature == self._signature
        if not warm:
            self._rebuild(data, pairs)
            self._signature = signature
        self._place(data, pairs, frames, points1, points2)
        model, constraints, constraint_data = self.model, self.constraints, self.constraint_data
        for calc, cdata in self._calcs:
            calc(model, data, cdata)
        self.cholesky.compute(model, data, constraints, constraint_data, CHOLESKY_DAMPING)
        delassus = self.cholesky.getDelassusOperatorCholeskyExpression()
        J = pin.getConstraintsJacobian(model, data, constraints, constraint_data)
        R_WC, points1, points2 = np.array(frames), np.array(points1), np.array(points2)
        normals = R_WC[:, :, 2]
        gaps = np.sum(normals * (points2 - points1), axis=1)
        g = J @ v_free
        g[2::3] += np.where(gaps > 0.0, gaps, self.params.baumgarte * gaps) / dt
        lam, used, iterations, converged = self._impulses_for(data, delassus, g, warm)
        if not np.all(np.isfinite(lam)):
            bad = sorted({self.names[k] for k in pairs[~np.isfinite(lam.reshape(-1, 3)).all(axis=1)]})
            raise ContactError("contact not resolved (non-finite impulses) between "
                               + ", ".join(f"{a} and {b}" for a, b in bad))
        self._impulses = lam
        forces_W = np.matmul(R_WC, lam.reshape(-1, 3, 1))[:, :, 0] / dt
        contacts = Contacts(0.5 * (points1 + points2), normals, forces_W, gaps, pairs, self.names,
                            used, iterations, converged)
        return J, lam, contacts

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
        friction_of = {}
        self.free = [obj for obj in world.objects if not obj.static]
        for obj in self.free:
            joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), obj.name)
            model.appendBodyToJoint(joint, pin.Inertia(obj.mass, np.zeros(3), obj.rotational_inertia()), pin.SE3.Identity())
            geometry.addGeometryObject(pin.GeometryObject(obj.name, joint, pin.SE3.Identity(), _shape(obj)))
            friction_of[obj.name] = obj.friction
        fixed = []
        if world.ground is not None:
            ground = world.ground
            plane = coal.Halfspace(np.array(ground.normal), ground.offset)
            fixed.append(geometry.addGeometryObject(pin.GeometryObject(GROUND, 0, pin.SE3.Identity(), plane)))
            friction_of[GROUND] = ground.friction
        for obj in world.objects:
            if obj.static:
                fixed.append(geometry.addGeometryObject(pin.GeometryObject(obj.name, 0, _pose(obj), _shape(obj))))
                friction_of[obj.name] = obj.friction
        moving = list(range(len(self.free)))
        pairs = [(a, b) for a in fixed for b in moving] + [(a, b) for i, a in enumerate(moving) for b in moving[i + 1:]]
        for a, b in pairs:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        names = [geometry.geometryObjects[i].name for i in range(len(geometry.geometryObjects))]
        friction = [np.sqrt(friction_of[names[a]] * friction_of[names[b]]) for a, b in pairs]
        self.model, self.geometry = model, geometry
        self.data = model.createData()
        self.solver = ContactSolver(model, geometry, friction, world.contact)
        self.q = pin.neutral(model)
        for i, obj in enumerate(self.free):
            pose = _pose(obj)
            self.q[7 * i:7 * i + 7] = pin.SE3ToXYZQUAT(pose)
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
        pin.crba(model, data, q, pin.Convention.WORLD)    # data.J and oMi for the constraints
        v_free = v + dt * pin.aba(model, data, q, v, tau)
        J, lam, contacts = self.solver.solve(data, v_free, dt)
        v_next = v_free if J is None else v + dt * pin.aba(model, data, q, v, tau + J.T @ (lam / dt))
        self.q = pin.integrate(model, q, v_next * dt)
        self.v = v_next
        self.t += dt
        return contacts
