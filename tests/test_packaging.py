"""Packaging: every subpackage ships, and the layers import downward only."""

from __future__ import annotations

import subprocess
import sys
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_subpackage_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "aerialmanip").rglob("__init__.py")
    }
    assert on_disk | {"aerialmanip.urdf"} == listed


def test_core_import_does_not_pull_plotting_or_viewer():
    """matplotlib and meshcat are imported only where used (plots, viz)."""
    code = (
        "import sys, aerialmanip, aerialmanip.dynamics, aerialmanip.cli, aerialmanip.sim.simulator, aerialmanip.scenarios, aerialmanip.runner\n"
        "heavy = [m for m in ('matplotlib', 'meshcat', 'pinocchio.visualize') if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == ""
