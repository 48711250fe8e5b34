"""aerialmanip: model, control, simulate and teleoperate aerial manipulators.

A multirotor UAV carrying a robot arm, as a Pinocchio free-flyer model loaded from a
URDF.  Conventions (ENU world, FLU body, Pinocchio's state layout) are stated once in
:mod:`aerialmanip.frames`.

>>> import aerialmanip
>>> robot = aerialmanip.load()          # or a URDF path, or "borinot"
>>> robot.nq, robot.nv, round(robot.total_mass, 3)
(9, 8, 2.7)
"""

from .errors import AerialManipError, ConfigError, ModelError
from .robot import Robot, load

__version__ = "0.1.0"

__all__ = ["AerialManipError", "ConfigError", "ModelError", "Robot", "load", "__version__"]
