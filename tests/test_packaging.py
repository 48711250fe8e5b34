"""Packaging: every subpackage ships, the version has one source, and the wheel installs and runs."""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib
from pathlib import Path

import numpy as np
import pytest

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


def test_version_is_single_sourced_from_the_package():
    """pyproject takes the version from aerialmanip.__version__ instead of repeating it."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in pyproject["project"]
    assert "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "aerialmanip.__version__"}


def test_cli_version_names_the_package_and_pinocchio():
    import pinocchio

    import aerialmanip

    result = subprocess.run([sys.executable, "-c", "from aerialmanip.cli import main; main(['--version'])"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"aerialmanip {aerialmanip.__version__} (Pinocchio {pinocchio.__version__})"


BUILD_LEFTOVERS = (".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache", ".cache", "site",
                   "results")


def _package_files_in_source_tree() -> set[str]:
    """Every file of the package as a wheel must hold it: aerialmanip/..., and urdf/ as aerialmanip/urdf/."""
    expected = set()
    for folder, prefix in ((ROOT / "aerialmanip", "aerialmanip"), (ROOT / "urdf", "aerialmanip/urdf")):
        for path in folder.rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                expected.add(f"{prefix}/{path.relative_to(folder).as_posix()}")
    return expected


def _run(command, cwd, timeout=600, interpreted=False):
    """Run a command of the installed package: no PYTHONPATH, so the source tree cannot leak in.

    interpreted: numba off.  Its cache is keyed by each kernel's source path, so from a
    fresh venv every kernel would compile again (25 s of CPU); the compiled kernels are
    tested from the source tree by the rest of the suite, packaging is tested here.
    """
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    if interpreted:
        env["NUMBA_DISABLE_JIT"] = "1"
    result = subprocess.run([str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{command} exited {result.returncode}:\n{result.stdout}\n{result.stderr}"
    return result.stdout


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_runs(tmp_path):
    """Build the sdist and, from it, the wheel; install the wheel alone into a new venv and fly from it.

    It builds from a copy of the checkout without earlier builds' leftovers: setuptools
    would take a stale ``*.egg-info/SOURCES.txt`` as the list of files to ship.
    The venv sees the test environment's packages (the dependencies) through a .pth that
    adds that site folder after its own, so aerialmanip itself can only come from the wheel.
    """
    import aerialmanip

    source, dist = tmp_path / "source", tmp_path / "dist"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(*BUILD_LEFTOVERS))
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", dist, source], cwd=tmp_path)
    (sdist,), (wheel,) = sorted(dist.glob("*.tar.gz")), sorted(dist.glob("*.whl"))
    _run([sys.executable, "-m", "twine", "check", "--strict", sdist, wheel], cwd=tmp_path)
    assert wheel.name.startswith(f"aerialmanip-{aerialmanip.__version__}-")

    with zipfile.ZipFile(wheel) as archive:
        in_wheel = set(archive.namelist())
        info = f"aerialmanip-{aerialmanip.__version__}.dist-info"
        entry_points = archive.read(f"{info}/entry_points.txt").decode()
    missing = sorted(_package_files_in_source_tree() - in_wheel)
    assert not missing, f"files of the package missing from {wheel.name}: {missing}"
    assert "aerialmanip = aerialmanip.cli:main" in entry_points

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=tmp_path)
    python = venv / "bin" / "python"
    venv_site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], cwd=tmp_path).strip())
    outer_sites = [path for path in site.getsitepackages() if Path(path).is_dir()]
    (venv_site / "test-environment.pth").write_text(
        "".join(f"import site; site.addsitedir({path!r})\n" for path in outer_sites))
    # --ignore-installed: the test environment may hold aerialmanip itself (CI installs it, not
    # editable), and pip would see it through the .pth and install nothing
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", "--ignore-installed",
          wheel], cwd=tmp_path)

    where = _run([python, "-c", "import aerialmanip, aerialmanip.native as n, aerialmanip.console.server as s\n"
                  "from aerialmanip.model import shipped_urdf\n"
                  "print(aerialmanip.__file__, n.SOURCE, s.STATIC, shipped_urdf(), sep='\\n')"],
                 cwd=tmp_path).split()
    for path in map(Path, where):
        assert path.is_relative_to(venv_site), f"{path} is not in the venv's site-packages {venv_site}"
        assert path.exists(), f"{path} is missing from the installed package"

    aerialmanip_cmd = venv / "bin" / "aerialmanip"
    version = _run([aerialmanip_cmd, "--version"], cwd=tmp_path)
    assert version.startswith(f"aerialmanip {aerialmanip.__version__} (Pinocchio ")
    info_text = _run([aerialmanip_cmd, "info"], cwd=tmp_path)
    assert f"({venv_site / 'aerialmanip' / 'urdf' / 'aerial_manipulator.urdf'})" in info_text
    assert "nq = 9, nv = 8" in info_text
    out = tmp_path / "flight"
    _run([aerialmanip_cmd, "simulate", "thesis-4.1", "--no-plots", "--duration", "0.5", "--out", out, "--quiet"],
         cwd=tmp_path, interpreted=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "thesis-4.1" and summary["status"] == "completed"
    assert abs(summary["duration_s"] - 0.5) < 1e-9
    with np.load(out / "result.npz") as result:
        assert abs(result["t"][-1] - 0.5) < 1e-9
