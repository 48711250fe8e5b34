"""A validated robot description: URDF -> Pinocchio free-flyer model with named parts.

:func:`load_model` accepts the shipped vehicle (default), a URDF path, or the name of
an example-robot-data robot.  The result, :class:`RobotModel`, holds the Pinocchio
model with a free-flyer root, the arm joints, the end-effector frame, the rotors and
helpers for the state layout (see :mod:`aerialmanip.frames`).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import importlib.resources
import os
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import frames
from .errors import ModelError
from .validation import RotorSpec, UrdfSummary, validate_urdf

SHIPPED_URDF_NAME = "aerial_manipulator.urdf"

EXAMPLE_ROBOTS = {
    "borinot": "borinot_description/urdf/borinot_flying_arm_2.urdf",
    "iris": "iris_description/robots/iris_simple.urdf",
    "hector": "hector_description/robots/quadrotor_base.urdf",
    "hextilt": "hextilt_description/urdf/hextilt_flying_arm_5.urdf",
}
"""example-robot-data robots by name, relative to its ``robots/`` folder."""

END_EFFECTOR_NAMES = ("ee", "end_effector", "tool0", "gripper")


def shipped_urdf() -> Path:
    """Path of the shipped vehicle's URDF, in an installed package or a checkout.

    Installed, ``urdf/`` is the package data ``aerialmanip.urdf``; imported straight
    from a checkout (the source folder on sys.path), it is the ``urdf/`` beside it.
    """
    try:
        return Path(str(importlib.resources.files("aerialmanip.urdf") / SHIPPED_URDF_NAME))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "urdf" / SHIPPED_URDF_NAME


def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data (its robots live in ``share/example-robot-data``).

    example-robot-data 6 ships only data (no Python module): its files install under
    ``site-packages/cmeel.prefix/share/example-robot-data``.
    """
    try:
        distribution = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ModelError("example-robot-data is not installed: pip install example-robot-data") from None
    return Path(str(distribution.locate_file("cmeel.prefix/share")))


def resolve_source(source: str | os.PathLike | None) -> tuple[Path, list[str]]:
    """The URDF path and the mesh package folders for a ``load`` source."""
    if source is None:
        return shipped_urdf(), []
    text = os.fspath(source)
    if text in EXAMPLE_ROBOTS:
        share = example_robot_data_share()
        return share / "example-robot-data" / "robots" / EXAMPLE_ROBOTS[text], [str(share)]
    looks_like_path = text.endswith((".urdf", ".xml")) or os.sep in text or Path(text).exists()
    if not looks_like_path:
        known = ", ".join(sorted(EXAMPLE_ROBOTS))
        raise ModelError(f"unknown robot '{text}': give a URDF file or one of: {known}")
    share = _optional_example_robot_data_share()
    # realpath, not Path.resolve: it never raises (a symbolic-link loop is refused, in
    # one line, when the file is read: inputs.read_file_bytes).
    return Path(text), [os.path.dirname(os.path.realpath(text))] + share


def _optional_example_robot_data_share() -> list[str]:
    try:
        return [str(example_robot_data_share())]
    except ModelError:
        return []


@dataclass(frozen=True)
class Rotor:
    """One rotor, rigidly attached to the base.

    Thrust ``f`` (N) acts along ``axis_B`` at ``p_B``; the yaw reaction torque on the
    body is ``-spin * moment_coefficient * f * axis_B`` (a ccw rotor, ``spin = +1``,
    drags the body cw).
    """

    name: str
    frame_id: int
    p_B: np.ndarray  # (3,) m
    axis_B: np.ndarray  # (3,) unit
    spin: int  # +1 ccw, -1 cw seen from above
    thrust_coefficient: float  # N / (rad/s)^2
    moment_coefficient: float  # m
    max_rotor_speed: float  # rad/s
    time_constant_up: float | None = None  # s, motor lag declared in the URDF (None: ideal rotor)
    time_constant_down: float | None = None  # s (None: as time_constant_up)

    @property
    def max_thrust(self) -> float:
        """Largest thrust, N: ``thrust_coefficient * max_rotor_speed^2``."""
        return self.thrust_coefficient * self.max_rotor_speed**2


class RobotModel:
    """A validated aerial robot: Pinocchio model (free-flyer root) and its named parts.

    Attributes
    ----------
    model, data : pin.Model, pin.Data
        ``model.nq = 7 + n_arm_q``, ``model.nv = 6 + n_arm``.
    urdf_path : Path
    arm_joint_names : tuple of str
        Actuated joints after the root, in Pinocchio's order.
    ee_frame_name : str or None
        End-effector frame (``ee`` for the shipped vehicle), None without an arm.
    rotors : tuple of Rotor
        Empty when the URDF declares none.
    drag_B : tuple of 3 floats or None
        Linear body drag declared in the URDF, N s/m (:mod:`aerialmanip.sim.plant_effects`).
    base_mass : float
        Mass of the UAV body alone (the base link and what is fixed to it), kg.
    base_inertia_B : ndarray (3, 3)
        Rotational inertia of the body alone about the base origin, in B, kg m^2.
    base_com_B : ndarray (3,)
        The body's own centre of mass in B, m.
    arm_mass, total_mass : float
        kg.
    """

    def __init__(self, urdf_path: Path, package_dirs: list[str], summary: UrdfSummary):
        self.urdf_path = urdf_path
        self.package_dirs = list(package_dirs)
        self.name = summary.robot_name or urdf_path.stem
        self.base_link = summary.root_link
        self.model = _build_pinocchio_model(urdf_path)
        self.data = self.model.createData()
        self._check_model_inertias()
        self.arm_joint_names = tuple(self.model.names[j] for j in range(2, self.model.njoints))
        self.arm_joint_ids = tuple(range(2, self.model.njoints))
        self.arm_root_joint_ids = tuple(j for j in self.arm_joint_ids if self.model.parents[j] == 1)
        self.ee_frame_name = self._find_end_effector()
        self.ee_frame_id = self.model.getFrameId(self.ee_frame_name) if self.ee_frame_name else None
        self.base_frame_id = self.model.getFrameId(self.base_link)
        self.rotors = tuple(self._make_rotor(spec) for spec in summary.rotors)
        self.drag_B = summary.drag_B  # N s/m, the linear body drag the URDF declares (None: none)

    @property
    def label(self) -> str:
        """``robot 'NAME' from PATH``: how an error about a robot-sized input names the
        robot and the URDF it came from."""
        return f"robot '{self.name}' from {self.urdf_path}"

    # -- sizes and slices ------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def n_arm(self) -> int:
        """Number of arm velocity coordinates (nv - 6)."""
        return self.model.nv - 6

    @property
    def q_arm_slice(self) -> slice:
        """Slice of q holding the arm joint positions."""
        return slice(7, self.model.nq)

    @property
    def v_arm_slice(self) -> slice:
        """Slice of v holding the arm joint velocities."""
        return slice(6, self.model.nv)

    # -- masses ------------------------------------------------------------------
    @property
    def base_mass(self) -> float:
        return float(self.model.inertias[1].mass)

    @property
    def base_com_B(self) -> np.ndarray:
        return np.array(self.model.inertias[1].lever)

    @property
    def base_inertia_B(self) -> np.ndarray:
        """The body's rotational inertia about the base origin (not its CoM), in B."""
        return np.array(self.model.inertias[1].matrix()[3:, 3:])

    @property
    def total_mass(self) -> float:
        return float(pin.computeTotalMass(self.model))

    @property
    def arm_mass(self) -> float:
        return self.total_mass - self.base_mass

    # -- limits ------------------------------------------------------------------
    @property
    def q_arm_lower(self) -> np.ndarray:
        return np.array(self.model.lowerPositionLimit[self.q_arm_slice])

    @property
    def q_arm_upper(self) -> np.ndarray:
        return np.array(self.model.upperPositionLimit[self.q_arm_slice])

    @property
    def arm_effort_limit(self) -> np.ndarray:
        """Joint torque limits, N m (or N), shape (n_arm,)."""
        return np.array(self.model.effortLimit[self.v_arm_slice])

    @property
    def arm_velocity_limit(self) -> np.ndarray:
        return np.array(self.model.velocityLimit[self.v_arm_slice])

    # -- geometry -------------------------------------------------------------------
    @cached_property
    def visual_model(self) -> pin.GeometryModel:
        """The URDF's visual geometry (loaded on first use: meshes can be slow)."""
        with captured_c_stderr() as messages:
            try:
                return pin.buildGeomFromUrdf(
                    self.model, str(self.urdf_path), pin.GeometryType.VISUAL, package_dirs=self.package_dirs
                )
            except (ValueError, RuntimeError) as error:
                failure = error
        detail = _first_line(messages) or str(failure)
        raise ModelError(f"{self.urdf_path}: cannot load the visual geometry: {detail}")

    # -- state layout ------------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        """Neutral configuration (9,) for the shipped vehicle: origin, level, arm at zero."""
        return pin.neutral(self.model)

    def configuration(self, p_WB=None, R_WB=None, q_arm=None) -> np.ndarray:
        """Configuration q (nq,) from its parts; omitted parts take neutral values.

        p_WB : (3,) m; R_WB : (3, 3) rotation B -> W; q_arm : (n_arm,) rad.
        """
        q = self.neutral()
        if p_WB is not None:
            q[frames.P_WB] = np.asarray(p_WB, dtype=float)
        if R_WB is not None:
            q[frames.QUAT_WB] = frames.quat_xyzw_from_rotation(R_WB)
        if q_arm is not None:
            q[self.q_arm_slice] = np.asarray(q_arm, dtype=float)
        return q

    def velocity(self, v_B=None, w_B=None, dq_arm=None) -> np.ndarray:
        """Velocity v (nv,) from its parts (body frame for the base); omitted parts zero."""
        v = np.zeros(self.model.nv)
        if v_B is not None:
            v[frames.V_B] = np.asarray(v_B, dtype=float)
        if w_B is not None:
            v[frames.W_B] = np.asarray(w_B, dtype=float)
        if dq_arm is not None:
            v[self.v_arm_slice] = np.asarray(dq_arm, dtype=float)
        return v

    def p_WB(self, q: np.ndarray) -> np.ndarray:
        return np.array(q[frames.P_WB])

    def R_WB(self, q: np.ndarray) -> np.ndarray:
        return frames.rotation_from_quat_xyzw(q[frames.QUAT_WB])

    def q_arm(self, q: np.ndarray) -> np.ndarray:
        return np.array(q[self.q_arm_slice])

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration with a random pose and arm joints within their limits."""
        R_WB = pin.exp3(rng.normal(size=3))
        q_arm = rng.uniform(self.q_arm_lower, self.q_arm_upper)
        return self.configuration(p_WB=rng.normal(size=3), R_WB=R_WB, q_arm=q_arm)

    # -- construction helpers -------------------------------------------------------------
    def _check_model_inertias(self) -> None:
        # The XML checks cover each link; this catches what merging fixed links produced.
        for joint_id in range(1, self.model.njoints):
            inertia = self.model.inertias[joint_id]
            if not np.all(np.isfinite(inertia.matrix())):
                raise ModelError(f"{self.urdf_path}: body of joint '{self.model.names[joint_id]}' has a non-finite inertia")
        if self.model.inertias[1].mass <= 0.0:
            raise ModelError(f"{self.urdf_path}: base link '{self.base_link}' has no mass")

    def _find_end_effector(self) -> str | None:
        if not self.arm_joint_ids:
            return None
        body_frames = [f for f in self.model.frames if f.type == pin.FrameType.BODY]
        for wanted in END_EFFECTOR_NAMES:
            for frame in body_frames:
                if frame.name == wanted or frame.name.endswith("__" + wanted) or frame.name.endswith("_" + wanted):
                    return frame.name
        last_joint = self.arm_joint_ids[-1]
        on_last = [f for f in body_frames if f.parentJoint == last_joint]
        return on_last[-1].name

    def _make_rotor(self, spec: RotorSpec) -> Rotor:
        frame_id = self.model.getFrameId(spec.link)
        frame = self.model.frames[frame_id]
        if frame.parentJoint != 1:
            raise ModelError(f"{self.urdf_path}: rotor link '{spec.link}' is not rigidly attached to the base")
        placement = frame.placement
        return Rotor(
            name=spec.link,
            frame_id=frame_id,
            p_B=_frozen(placement.translation),
            axis_B=_frozen(placement.rotation[:, 2]),
            spin=spec.spin,
            thrust_coefficient=spec.thrust_coefficient,
            moment_coefficient=spec.moment_coefficient,
            max_rotor_speed=spec.max_rotor_speed,
            time_constant_up=spec.time_constant_up,
            time_constant_down=spec.time_constant_down,
        )

    def __repr__(self) -> str:
        return (
            f"RobotModel({self.name!r}, nq={self.nq}, nv={self.nv}, arm={list(self.arm_joint_names)}, "
            f"ee={self.ee_frame_name!r}, rotors={len(self.rotors)}, total_mass={self.total_mass:.3f} kg)"
        )


def _frozen(array: np.ndarray) -> np.ndarray:
    copy = np.array(array, dtype=float)
    copy.flags.writeable = False
    return copy


@contextlib.contextmanager
def captured_c_stderr():
    """Collect what C++ code writes to file descriptor 2 (urdfdom, assimp).

    Yields a list that holds the captured lines once the block ends.  Pinocchio gives
    the reason of a failed parse only on stderr; we turn it into our one-line error.
    """
    lines: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(sink.read().decode(errors="replace").splitlines())


def _first_line(lines: list[str]) -> str:
    for line in lines:
        if line.strip():
            return line.strip().removeprefix("Error:").strip()
    return ""


def _build_pinocchio_model(urdf_path: Path) -> pin.Model:
    with captured_c_stderr() as messages:
        try:
            return pin.buildModelFromUrdf(str(urdf_path), pin.JointModelFreeFlyer())
        except (ValueError, RuntimeError) as error:
            failure = error
    detail = _first_line(messages) or str(failure)
    raise ModelError(f"{urdf_path}: Pinocchio cannot build the model: {detail}")


def load_model(source: str | os.PathLike | None = None, cls: type = RobotModel):
    """Validate and load a robot (see :func:`resolve_source` for what ``source`` may be).

    ``cls`` is the class to build, :class:`RobotModel` or a subclass.
    """
    urdf_path, package_dirs = resolve_source(source)
    summary = validate_urdf(urdf_path)
    return cls(urdf_path, package_dirs, summary)
