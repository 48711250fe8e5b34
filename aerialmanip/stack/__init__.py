"""Control stacks: observers, controllers and actuation composed behind one contract.

Layer: above observers and control (which never import each other), below sim, live
and cli.  :mod:`.contract` states the interface (:class:`ControlStack`,
:class:`StackOutput`, :class:`ReferenceSource`); :mod:`.registry` lists the
controllers, compensations and gain sets every front end offers.
"""

from .contract import ControlStack, ReferenceSample, ReferenceSource, StackOutput, VehicleState, zero_output
from .gains import GainSet, gain_set
from .compiled import make_stack
from .stacks import StackConfig

__all__ = [
    "ControlStack", "GainSet", "ReferenceSample", "ReferenceSource", "StackConfig", "StackOutput", "VehicleState",
    "gain_set", "make_stack", "zero_output",
]
