"""The user-facing :class:`Robot`: a validated model plus its dynamics as methods.

>>> import numpy as np, aerialmanip
>>> robot = aerialmanip.load()                      # the thesis's vehicle
>>> q = robot.configuration(p_WB=[0, 0, 3], q_arm=[0.7, 0.5])
>>> f_arm_B, tau_arm_B = robot.arm_reaction(q, robot.velocity(), np.zeros(robot.nv))
"""

from __future__ import annotations

import os

import pinocchio as pin

from . import dynamics
from .model import RobotModel, load_model


class Robot(RobotModel):
    """A :class:`~aerialmanip.model.RobotModel` whose dynamics are methods.

    Each method is the function of the same name in :mod:`aerialmanip.dynamics`
    applied to this robot; see there for shapes, units and frames.
    """

    def mass_matrix(self, q):
        return dynamics.mass_matrix(self, q)

    def bias(self, q, v):
        return dynamics.bias(self, q, v)

    def gravity(self, q):
        return dynamics.gravity(self, q)

    def coriolis_matrix(self, q, v):
        return dynamics.coriolis_matrix(self, q, v)

    def forward_dynamics(self, q, v, tau, f_ext=None):
        return dynamics.forward_dynamics(self, q, v, tau, f_ext)

    def inverse_dynamics(self, q, v, a, f_ext=None):
        return dynamics.inverse_dynamics(self, q, v, a, f_ext)

    def base_wrench(self, f_B=None, tau_B=None):
        return dynamics.base_wrench(self, f_B, tau_B)

    def arm_reaction(self, q, v, a):
        return dynamics.arm_reaction(self, q, v, a)

    def disturbance_terms(self, q, v, a, m_B=None, J_B=None):
        return dynamics.disturbance_terms(self, q, v, a, m_B, J_B)

    def arm_lagrangian(self, q_arm, dq_arm, R_WB=None, v_base=None, a_base=None):
        return dynamics.arm_lagrangian(self, q_arm, dq_arm, R_WB, v_base, a_base)

    def ee_placement(self, q) -> pin.SE3:
        return dynamics.ee_placement(self, q)

    def ee_jacobian(self, q, reference=pin.LOCAL_WORLD_ALIGNED):
        return dynamics.ee_jacobian(self, q, reference)

    def center_of_mass(self, q):
        return dynamics.center_of_mass(self, q)

    def centroidal_momentum(self, q, v):
        return dynamics.centroidal_momentum(self, q, v)

    def mechanical_energy(self, q, v):
        return dynamics.mechanical_energy(self, q, v)

    def __repr__(self) -> str:
        return super().__repr__().replace("RobotModel(", "Robot(", 1)


def load(source: str | os.PathLike | None = None) -> Robot:
    """Load and validate a robot.

    source : None for the shipped vehicle (``urdf/aerial_manipulator.urdf``); a URDF
    path; or the name of an example-robot-data robot (``borinot``, ``iris``,
    ``hector``, ``hextilt``).  Raises :class:`~aerialmanip.errors.ModelError` with a
    one-line reason naming the file and the link or joint at fault.
    """
    return load_model(source, cls=Robot)
