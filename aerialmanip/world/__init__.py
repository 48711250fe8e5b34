"""The world a vehicle meets: ground, static geometry and free rigid objects, and their contact.

``spec`` reads a scenario's ``[world]`` table into frozen dataclasses; ``contact`` steps the
free objects with frictional point contact (Pinocchio 4's constraint solvers over coal's
collision geometry).  Layer: with ``sim`` (it imports only ``params``, ``errors``, ``frames``).
See docs/world.md.
"""

from .spec import SHAPES, ContactParameters, Ground, World, WorldObject

__all__ = ["SHAPES", "ContactParameters", "Ground", "World", "WorldObject"]
