"""Sweep specs: which scalars of a scenario vary, over what, for how many vehicles.

A spec is a TOML/YAML/JSON file or a built-in name (:data:`BUILT_INS`)::

    name = "payload-sweep"
    scenario = "arm-sweep"            # a built-in scenario or a scenario file
    vehicles = 256                    # grids: default the product of their sizes
    seed = 8                          # random draws are seeded: a sweep is reproducible
    duration = 12.0                   # optional: override the scenario's duration, s

    [base]                            # optional: fields merged into the scenario first
    events = [{type = "payload", time = 6.0, mass = 0.1}]

    [[parameters]]
    path = "events[0].mass"           # any scalar of the scenario file's table ...
    distribution = "uniform"          # uniform (low, high) | normal (mean, std)
    low = 0.0
    high = 0.3

    [[parameters]]
    path = "initial.p_WB[0]"
    values = [-0.1, 0.0, 0.1]         # ... or a grid (or grid = {start, stop, num})

Paths name a field of the scenario file (:mod:`aerialmanip.scenarios.files`) with
``.`` and ``[i]``; besides those, ``gains.<group>.<field>[i]`` changes one gain of
the scenario's gain set (e.g. ``gains.se3.k_x[0]``, ``gains.force_observer.K_F[2]``)
and ``robot.<link>.mass`` / ``robot.<link>.inertia.<ixx|ixy|...>`` one inertial
value of the robot's URDF (the controllers then know the changed robot too, unlike
a payload).

Grid parameters form a Cartesian product; vehicle k takes grid point k modulo its
size.  Random parameters are drawn for vehicle k from the generator seeded with
``(seed, k)``, so vehicle k is the same whatever the number of vehicles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..inputs import MAX_SWEEP_VEHICLES
from ..params import finite_number, finite_numbers, positive_number

DISTRIBUTIONS = ("uniform", "normal")
SPEC_FIELDS = {"name", "description", "scenario", "vehicles", "seed", "duration", "base", "parameters"}
PARAMETER_FIELDS = {"path", "values", "grid", "distribution", "low", "high", "mean", "std"}


@dataclass(frozen=True)
class Parameter:
    """One varied scalar: at ``path``, either grid ``values`` or a seeded ``distribution``
    (uniform on [low, high), or normal with mean and std), in the field's own units."""

    path: str
    values: tuple[float, ...] | None = None
    distribution: str | None = None
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None

    def __post_init__(self):
        if not isinstance(self.path, str) or not self.path:
            raise ConfigError(f"parameter path {self.path!r}: needs a non-empty path such as 'events[0].mass'")
        if (self.values is None) == (self.distribution is None):
            raise ConfigError(f"parameter '{self.path}': give either values (a grid) or a distribution")
        if self.values is not None:
            values = finite_numbers(f"parameter '{self.path}'", "values", self.values)
            if not values:
                raise ConfigError(f"parameter '{self.path}': values is empty")
            if len(values) > MAX_SWEEP_VEHICLES:
                raise ConfigError(f"parameter '{self.path}': {len(values):,} values, more than a sweep's "
                                  f"{MAX_SWEEP_VEHICLES:,} vehicles")
            object.__setattr__(self, "values", values)
            return
        if self.distribution not in DISTRIBUTIONS:
            raise ConfigError(f"parameter '{self.path}': unknown distribution {self.distribution!r}: choose uniform or normal")
        needed = ("low", "high") if self.distribution == "uniform" else ("mean", "std")
        for name in needed:
            object.__setattr__(self, name, finite_number(f"parameter '{self.path}'", name, getattr(self, name)))
        if self.distribution == "uniform" and not self.high > self.low:
            raise ConfigError(f"parameter '{self.path}': high {self.high} must exceed low {self.low}")
        if self.distribution == "normal" and not self.std > 0:
            raise ConfigError(f"parameter '{self.path}': std {self.std} must be positive")

    @property
    def is_grid(self) -> bool:
        return self.values is not None

    def draw(self, rng: np.random.Generator) -> float:
        if self.distribution == "uniform":
            return float(rng.uniform(self.low, self.high))
        return float(rng.normal(self.mean, self.std))


@dataclass(frozen=True)
class SweepSpec:
    """A scenario, changes merged into it (``base``), the varied parameters, the number
    of vehicles, the seed and an optional duration override (s)."""

    name: str
    scenario: str
    parameters: tuple[Parameter, ...]
    vehicles: int | None = None
    seed: int = 0
    duration: float | None = None
    base: dict = field(default_factory=dict)
    description: str = ""

    def __post_init__(self):
        if not self.parameters:
            raise ConfigError(f"sweep '{self.name}': needs at least one parameter")
        paths = [p.path for p in self.parameters]
        if len(set(paths)) != len(paths):
            raise ConfigError(f"sweep '{self.name}': a parameter path is given twice")
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"sweep name must be a non-empty string, got {self.name!r}")
        if self.vehicles is not None and (not _is_whole(self.vehicles) or self.vehicles < 1):
            raise ConfigError(f"sweep '{self.name}': vehicles must be a positive whole number, got {self.vehicles!r}")
        if self.vehicles is not None and self.vehicles > MAX_SWEEP_VEHICLES:
            raise ConfigError(f"sweep '{self.name}': {self.vehicles:,} vehicles would not finish: the limit is {MAX_SWEEP_VEHICLES:,}")
        grid_size = math.prod(len(p.values) for p in self.parameters if p.is_grid)
        if grid_size > MAX_SWEEP_VEHICLES:
            raise ConfigError(f"sweep '{self.name}': a grid of {grid_size:,} points would not finish: the limit is "
                              f"{MAX_SWEEP_VEHICLES:,} vehicles")
        if not _is_whole(self.seed):
            raise ConfigError(f"sweep '{self.name}': seed must be a whole number, got {self.seed!r}")
        if self.duration is not None:
            object.__setattr__(self, "duration", positive_number(f"sweep '{self.name}'", "duration", self.duration))

    @property
    def grid_size(self) -> int:
        """The number of grid points (1 without grid parameters)."""
        return math.prod(len(p.values) for p in self.parameters if p.is_grid)

    def grid_point(self, k: int) -> tuple[float, ...]:
        """Grid point ``k`` (in the order of the grid parameters), numbered as
        ``itertools.product`` lists them: the last grid parameter varies fastest."""
        point = []
        for p in reversed([p for p in self.parameters if p.is_grid]):
            k, i = divmod(k, len(p.values))
            point.append(p.values[i])
        return tuple(reversed(point))

    def count(self) -> int:
        """The number of vehicles: as given, else the grid's size (random only: 1)."""
        if self.vehicles is not None:
            return self.vehicles
        return self.grid_size

    def values(self, k: int) -> dict[str, float]:
        """The parameter values of vehicle k, by path (in the spec's order)."""
        point = iter(self.grid_point(k % self.grid_size))
        rng = np.random.default_rng([self.seed, k])
        return {p.path: (next(point) if p.is_grid else p.draw(rng)) for p in self.parameters}

    def replace(self, **changes) -> "SweepSpec":
        import dataclasses

        return dataclasses.replace(self, **changes)


def _is_whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)  # true is not 1 vehicle


def parameter_from_dict(data, where: str) -> Parameter:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a table with a path and values or a distribution")
    unknown = sorted(set(data) - PARAMETER_FIELDS)
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}'; expected {', '.join(sorted(PARAMETER_FIELDS))}")
    fields = dict(data)
    grid = fields.pop("grid", None)
    if grid is not None:
        if "values" in fields:
            raise ConfigError(f"{where}: give values or grid, not both")
        if not isinstance(grid, dict) or set(grid) != {"start", "stop", "num"} or not _is_whole(grid["num"]) or grid["num"] < 1:
            raise ConfigError(f"{where}: grid needs start, stop and num (a positive whole number)")
        if grid["num"] > MAX_SWEEP_VEHICLES:  # before linspace allocates it
            raise ConfigError(f"{where}: grid num {grid['num']:,} is more than a sweep's {MAX_SWEEP_VEHICLES:,} vehicles")
        start, stop = (finite_number(where, f"grid.{name}", grid[name]) for name in ("start", "stop"))
        fields["values"] = tuple(float(x) for x in np.linspace(start, stop, grid["num"]))
    elif "values" in fields and not isinstance(fields["values"], (list, tuple)):
        raise ConfigError(f"{where}: values must be a list of numbers")
    try:
        return Parameter(**fields)
    except TypeError as error:
        raise ConfigError(f"{where}: {error}") from None


def spec_from_dict(data, where: str) -> SweepSpec:
    """A checked spec from a file's table of fields (``where`` names it in errors)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: a sweep spec must be a table of fields")
    unknown = sorted(set(data) - SPEC_FIELDS)
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}'; expected one of {', '.join(sorted(SPEC_FIELDS))}")
    for required in ("name", "scenario", "parameters"):
        if required not in data:
            raise ConfigError(f"{where}: missing field '{required}'")
    if not isinstance(data["parameters"], list):
        raise ConfigError(f"{where}: 'parameters' must be a list of tables")
    if not isinstance(data.get("base", {}), dict):
        raise ConfigError(f"{where}: 'base' must be a table of scenario fields")
    fields = dict(data)
    fields["parameters"] = tuple(parameter_from_dict(p, f"{where}: parameters[{i}]") for i, p in enumerate(data["parameters"]))
    try:
        return SweepSpec(**fields)
    except ConfigError as error:
        raise ConfigError(f"{where}: {error}") from None


def load_spec(source: str) -> SweepSpec:
    """A built-in spec by name, or a spec file (.toml, .yaml/.yml, .json)."""
    if source in BUILT_INS:
        return BUILT_INS[source]()
    path = Path(source)
    if path.suffix.lower() not in (".toml", ".yaml", ".yml", ".json"):
        raise ConfigError(f"unknown sweep '{source}': choose one of {', '.join(BUILT_INS)} or give a .toml/.yaml/.json spec file")
    from ..scenarios.files import read_table_file  # the scenario files' formats and one-line errors

    spec = spec_from_dict(read_table_file(path), str(path))
    scenario = spec.scenario
    relative = Path(scenario)
    if scenario.endswith((".toml", ".yaml", ".yml", ".json")) and not relative.is_absolute() and not relative.exists():
        spec = spec.replace(scenario=str(path.parent / relative))  # a scenario file beside the spec
    return spec


def payload_sweep() -> SweepSpec:
    """arm-sweep under SE(3) with observers; a payload of 0-0.3 kg picked up between 3 and 9 s."""
    return SweepSpec(
        name="payload-sweep",
        description="arm-sweep (SE(3) + observers): a payload of 0-0.3 kg picked up mid-flight at 3-9 s, seeded uniform",
        scenario="arm-sweep",
        vehicles=256,
        seed=8,
        base={"events": [{"type": "payload", "time": 6.0, "mass": 0.1}]},
        parameters=(
            Parameter("events[0].mass", distribution="uniform", low=0.0, high=0.3),
            Parameter("events[0].time", distribution="uniform", low=3.0, high=9.0),
        ),
    )


def gust_sweep() -> SweepSpec:
    """arm-sweep under SE(3) with observers; a 2 s gust at 4 s on a 16 x 16 grid of horizontal forces."""
    return SweepSpec(
        name="gust-sweep",
        description="arm-sweep (SE(3) + observers): a 2 s gust from 4 s, force_W x and y on a 16 x 16 grid of -6..6 N",
        scenario="arm-sweep",
        seed=8,
        base={"events": [{"type": "gust", "start": 4.0, "end": 6.0, "force_W": [0.0, 0.0, 0.0]}]},
        parameters=(
            Parameter("events[0].force_W[0]", values=tuple(float(x) for x in np.linspace(-6.0, 6.0, 16))),
            Parameter("events[0].force_W[1]", values=tuple(float(x) for x in np.linspace(-6.0, 6.0, 16))),
        ),
    )


BUILT_INS = {"payload-sweep": payload_sweep, "gust-sweep": gust_sweep}
