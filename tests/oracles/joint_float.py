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


import numpy as np
import pinocchio as pin

from aerialmanip.errors import ConfigError
from aerialmanip.model import RobotModel
from aerialmanip.control.joint import JointPDGains, _expand  # the parameters and helpers are the package's; only the laws are kept here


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
        self.Kp = _expand("Kp", self.gains.Kp, n)
        self.Kd = _expand("Kd", self.gains.Kd, n)
        self.model = robot.model
        self.data = robot.model.createData()
        self._q_arm = slice(7, robot.nq)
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
        u = pin.computeGeneralizedGravity(self.model, self.data, q)[6:]
        u += self.Kp * np.subtract(q_ref_arm, q[self._q_arm])
        if dq_ref_arm is None:
            u -= self.Kd * dq_arm
        else:
            u += self.Kd * np.subtract(dq_ref_arm, dq_arm)
        return u


