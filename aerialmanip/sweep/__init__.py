"""Sweeps: N vehicles of a scenario with varied parameters, in one process or on a Dask cluster.

>>> from aerialmanip.sweep import load_spec, make_vehicles, run_vehicles
>>> spec = load_spec("payload-sweep").replace(vehicles=4, duration=1.0)
>>> rows = run_vehicles(make_vehicles(spec))          # one row (a dict) per vehicle

Layers: above :mod:`aerialmanip.sim`, below the command line.  See docs/sweeps.md.
"""

from .engines import ENGINES, run_vehicles
from .spec import BUILT_INS, Parameter, SweepSpec, load_spec
from .vehicle import Vehicle, make_vehicles

__all__ = ["BUILT_INS", "ENGINES", "Parameter", "SweepSpec", "Vehicle", "load_spec", "make_vehicles", "run_vehicles"]
