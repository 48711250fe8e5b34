"""Exceptions whose message is one line a user can act on.

The command line prints ``str(error)`` on stderr and exits with code 2; no traceback.
"""

from __future__ import annotations


class AerialManipError(Exception):
    """Base class: a problem with the user's input, stated in one line."""


class ModelError(AerialManipError):
    """A robot description (URDF file, robot name) that cannot be used."""


class ConfigError(AerialManipError):
    """An invalid parameter, gain, scenario or option."""


class ContactError(AerialManipError):
    """A contact the world's solver cannot resolve (its impulses are not finite): a run ends
    diverged with this message, which names the bodies (aerialmanip.world.contact)."""
