"""The arm's joint PD controller with gravity compensation, eq 3.65 with the correct sign.

The thesis prints ``u = K_p e_q + K_d dq + g(q)`` (3.65) with ``e_q = q_d - q``.  Its
own stability argument (3.69-3.70, ``dV/dt = -dq^T K_d dq``) needs ``-K_d dq``: with
the printed ``+K_d dq`` the derivative term injects energy and the arm is unstable.
Implemented::

    u = K_p (q_ref - q) + K_d (dq_ref - dq) + g(q)

which for ``dq_ref = 0`` is ``K_p e_q - K_d dq + g(q)``.  ``g(q)`` is the arm's
gravity torque on the moving base, ``pin.computeGeneralizedGravity(model, data, q)[6:]``
for the full configuration q (base orientation included), computed by the controller
in its own ``pin.Data``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import dynamics
from ..errors import ConfigError
from ..jit import kernel
from ..params import show as _show
from ..model import RobotModel




def _gains(name: str, value) -> tuple[float, ...]:
    """A positive finite scalar (1-tuple, broadcast later) or vector, as a tuple of floats."""
    try:
        array = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ConfigError(f"JointPDGains.{name} must be a number or a vector, got {_show(value)}") from None
    if array.ndim != 1 or array.size == 0:
        raise ConfigError(f"JointPDGains.{name} must be a number or a vector, got {_show(value)}")
    if not (np.all(np.isfinite(array)) and np.all(array > 0.0)):
        raise ConfigError(f"JointPDGains.{name} must be positive and finite, got {_show(value)}")
    return tuple(float(x) for x in array)


@dataclass(frozen=True)
class JointPDGains:
    """Diagonal joint gains of eq 3.65; a scalar applies to every joint.

    The defaults are for the shipped vehicle (2 joints), from :meth:`for_payload`
    (a 100 g payload sags less than 2 deg; critically damped per joint at q_arm = 0):
    Kp = (6.32, 2.81) N m/rad, Kd = (0.305, 0.0614) N m s/rad.  Table 4.1's set
    (:meth:`table_4_1`, Kp = 100, Kd = 20) needs dt <= 1e-5 s and asks 70 N m for a
    40 deg step from servos rated 1-1.5 N m; see docs/observers.md.
    """

    Kp: float | tuple = (6.32, 2.81)
    """Stiffness Kp per joint, N m/rad; > 0."""
    Kd: float | tuple = (0.305, 0.0614)
    """Damping Kd per joint, N m s/rad; > 0."""

    def __post_init__(self):
        object.__setattr__(self, "Kp", _gains("Kp", self.Kp))
        object.__setattr__(self, "Kd", _gains("Kd", self.Kd))

    @classmethod
    def table_4_1(cls) -> JointPDGains:
        """The thesis's values (Table 4.1): Kp = 100 N m/rad, Kd = 20 N m s/rad, every joint."""
        return cls(Kp=100.0, Kd=20.0)

    @classmethod
    def default(cls) -> JointPDGains:
        """aerialmanip's defaults for the shipped vehicle (the field defaults)."""
        return cls()

    @classmethod
    def for_payload(cls, robot: RobotModel, payload_mass: float = 0.1, max_sag_deg: float = 2.0, damping: float = 1.0) -> JointPDGains:
        """Gains stiff enough to hold a payload: ``Kp_i = m g L_i / max_sag``, ``Kd_i = 2 zeta sqrt(Kp_i M_ii)``.

        PD with gravity compensation of the arm alone cannot know a payload the
        controller is not told about (the thesis's 100 g pick-up): the joint sags until
        the spring ``Kp`` carries it.  L_i is the distance from joint i to the end
        effector (the stretched-out worst case), so the sag stays below ``max_sag_deg``
        in any pose.  Kd gives each joint alone (M_ii at q_arm = 0) the damping ratio
        ``damping``.  For the shipped vehicle: Kp = (6.32, 2.81) N m/rad,
        Kd = (0.305, 0.0614) N m s/rad, natural frequencies 41 and 91 rad/s.
        """
        for name, value in (("payload_mass", payload_mass), ("max_sag_deg", max_sag_deg), ("damping", damping)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"JointPDGains.for_payload: {name} must be positive and finite, got {_show(value)}")
        if robot.n_arm == 0 or robot.ee_frame_id is None:
            raise ConfigError(f"JointPDGains.for_payload: robot '{robot.name}' has no arm with an end effector")
        Kp = payload_mass * 9.81 * _payload_lever_arms(robot) / math.radians(max_sag_deg)
        M = dynamics.mass_matrix(robot, robot.neutral())[robot.v_arm_slice, robot.v_arm_slice]
        Kd = 2.0 * damping * np.sqrt(Kp * np.diag(M))
        return cls(Kp=tuple(Kp), Kd=tuple(Kd))

    @classmethod
    def from_inertia(cls, robot: RobotModel, bandwidth: float = 15.0, damping: float = 1.0, q_arm=None) -> JointPDGains:
        """Gains from the arm's inertia: ``Kp_i = M_ii w^2``, ``Kd_i = 2 zeta M_ii w``.

        M_ii is the diagonal of the arm block of ``mass_matrix`` at ``q_arm`` (default
        zero), base level: each joint alone (the others held) would have natural
        frequency ``bandwidth`` (rad/s) and damping ``damping``.
        """
        for name, value in (("bandwidth", bandwidth), ("damping", damping)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"JointPDGains.from_inertia: {name} must be positive and finite, got {_show(value)}")
        if robot.n_arm == 0:
            raise ConfigError(f"JointPDGains.from_inertia: robot '{robot.name}' has no arm joints")
        q = robot.configuration(q_arm=np.zeros(robot.n_arm) if q_arm is None else q_arm)
        M = dynamics.mass_matrix(robot, q)[robot.v_arm_slice, robot.v_arm_slice]
        diagonal = np.diag(M)
        return cls(Kp=tuple(diagonal * bandwidth**2), Kd=tuple(2.0 * damping * bandwidth * diagonal))


def _payload_lever_arms(robot: RobotModel) -> np.ndarray:
    """Distance (m) from each arm joint to the end effector with the arm at q_arm = 0.

    With the arm stretched horizontally, a payload m at the end effector loads joint i
    with m g times this distance: the worst static case for a straight arm.
    """
    data = robot.model.createData()
    q = robot.neutral()
    pin.framesForwardKinematics(robot.model, data, q)
    tip = data.oMf[robot.ee_frame_id].translation
    return np.array([np.linalg.norm(tip - data.oMi[j].translation) for j in robot.arm_joint_ids])


@kernel
def joint_pd_law(p, po, n, g, go, q, qo, dq, dqo, ref, rq, rdq, out, oo):
    """Eq 3.65 with the -Kd sign: ``u = g(q) + Kp (q_ref - q) + Kd (dq_ref - dq)``, N m.

    p[po:po+2n]: Kp (n) N m/rad then Kd (n) N m s/rad.  g[go:go+n]: the arm's gravity
    torques at q.  q[qo:qo+n] rad, dq[dqo:dqo+n] rad/s: joint angles and rates.
    ref[rq:rq+n] rad, ref[rdq:rdq+n] rad/s: reference.  Writes out[oo:oo+n].
    """
    for i in range(n):
        out[oo + i] = g[go + i] + p[po + i] * (ref[rq + i] - q[qo + i]) + p[po + n + i] * (ref[rdq + i] - dq[dqo + i])


def joint_pd_params(Kp, Kd) -> np.ndarray:
    """The joint law's parameter block: Kp (n) then Kd (n)."""
    return np.concatenate([np.asarray(Kp, dtype=float), np.asarray(Kd, dtype=float)])


class JointPDController:
    """Joint-space PD with gravity compensation (eq 3.65, correct sign) for a robot's arm.

    ``JointPDController(robot)`` uses ``JointPDGains.for_payload(robot)``; pass
    ``gains`` (e.g. ``JointPDGains.default()`` or ``.table_4_1()``) to override.
    Attributes ``Kp`` and ``Kd`` are the per-joint gains, (n_arm,).
    """

    def __init__(self, robot: RobotModel, gains: JointPDGains | None = None):
        if robot.n_arm == 0:
            raise ConfigError(f"JointPDController: robot '{robot.name}' has no arm joints")
        if robot.nq - 7 != robot.n_arm:
            raise ConfigError(
                f"JointPDController: robot '{robot.name}' has arm joints with nq != nv (continuous or spherical); "
                "only revolute/prismatic joints are supported"
            )
        self.robot = robot
        self.gains = JointPDGains.for_payload(robot) if gains is None else gains
        if not isinstance(self.gains, JointPDGains):
            raise ConfigError(f"JointPDController: gains must be JointPDGains, got {type(gains).__name__}")
        n = robot.n_arm
        self.Kp = _expand("Kp", self.gains.Kp, n, robot.label)
        self.Kd = _expand("Kd", self.gains.Kd, n, robot.label)
        self.model = robot.model
        self.data = robot.model.createData()
        self._params = joint_pd_params(self.Kp, self.Kd)
        self._n = n

    def gravity(self, q) -> np.ndarray:
        """The arm's gravity torques g(q), (n_arm,) N m, for the full configuration q (nq,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)[6:]

    def update(self, q, dq_arm, q_ref_arm, dq_ref_arm=None):
        """Return the joint torques u, (n_arm,) N m (not limited; see actuation).

        q (nq,): the full configuration (base orientation matters for g).
        dq_arm (n_arm,) rad/s: joint velocities (``v[6:]``).
        q_ref_arm (n_arm,) rad, dq_ref_arm (n_arm,) rad/s (default 0): reference.
        """
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        n = self._n
        reference = np.zeros(2 * n)
        reference[:n] = q_ref_arm
        if dq_ref_arm is not None:
            reference[n:] = dq_ref_arm
        u = np.empty(n)
        joint_pd_law(self._params, 0, n, g, 6, np.asarray(q, dtype=float), 7, np.asarray(dq_arm, dtype=float), 0,
                     reference, 0, n, u, 0)
        return u


def _expand(name: str, values: tuple, n: int, robot: str = "the robot") -> np.ndarray:
    if len(values) == 1:
        return np.full(n, values[0])
    if len(values) != n:
        raise ConfigError(f"JointPDGains.{name} has {len(values)} entries, {robot} has {n} arm joints")
    return np.array(values)
