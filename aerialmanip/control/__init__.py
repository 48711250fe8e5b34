"""Controllers of the thesis, in ENU/FLU: thrust (eq 3.5), body torque (eq 3.6), arm PD (eq 3.65).

* :class:`ThrustController` and :class:`AngularVelocityController` (:mod:`.thesis`)
  with gains :class:`PositionGains` and :class:`AngularVelocityGains`;
* :class:`JointPDController` (:mod:`.joint`) with gains :class:`JointPDGains`.

Each gains class has ``table_4_1()`` (the thesis's values) and ``default()``
(aerialmanip's, the field defaults); the reasons are in ``docs/observers.md``.
Controllers take disturbance estimates as arguments and never import an observer.
"""

from .joint import JointPDController, JointPDGains
from .se3 import SE3Controller, SE3Gains, attitude_error_deg, reference_attitude
from .thesis import AngularVelocityController, AngularVelocityGains, PositionGains, ThrustController

__all__ = [
    "AngularVelocityController",
    "AngularVelocityGains",
    "JointPDController",
    "JointPDGains",
    "PositionGains",
    "SE3Controller",
    "SE3Gains",
    "ThrustController",
    "attitude_error_deg",
    "reference_attitude",
]
