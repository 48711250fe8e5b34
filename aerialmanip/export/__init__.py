"""Flights in the files robotics tools open: MCAP with ROS 2 messages (docs/export.md).

:func:`write_mcap` (``aerialmanip export RESULT.npz --mcap OUT.mcap``, ``simulate --mcap``,
``teleop --mcap``) is in :mod:`.mcap_file`; the ROS 2 message definitions and their CDR
encoding in :mod:`.ros2`; the links' tf tree in :mod:`.links`; a world flight's scene and
contacts as markers in :mod:`.markers`; the MCAP container, written in bulk, in :mod:`.container`.  The optional ``mcap`` package is imported only when a file
is written.
"""

from __future__ import annotations

from .mcap_file import write_mcap

__all__ = ["write_mcap"]
