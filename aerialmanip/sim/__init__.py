"""The coupled simulator: scenarios as data, integrators, control stacks, results."""

from .result import ExitStatus, SimResult
from .scenario import Gust, InitialState, Payload, References, Scenario, SimConfig

__all__ = ["ExitStatus", "Gust", "InitialState", "Payload", "References", "Scenario", "SimConfig", "SimResult"]
