"""The documentation site: ``mkdocs build --strict`` passes and the site holds what it promises.

Strict mode fails on a broken link, a missing anchor, a page left out of the navigation
and an API object mkdocstrings cannot find (mkdocs.yml's ``validation``).  The build
runs once per session and takes about 10 s.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    site_dir = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", ROOT / "mkdocs.yml", "--site-dir", site_dir],
        cwd=site_dir, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stderr[-4000:]}"
    return site_dir


def test_home_page_is_the_readme_with_links_into_the_site(site):
    home = (site / "index.html").read_text(encoding="utf-8")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert re.search(r'<h2 id="quick-start"', home) and "## Quick start" in readme
    assert 'href="errata/"' in home            # README's docs/errata.md
    assert 'src="images/vehicle.png"' in home  # README's docs/images/vehicle.png
    assert 'href="tutorial/"' in home          # README's examples/tutorial.ipynb
    assert (site / "images" / "vehicle.png").is_file()


def test_files_outside_docs_are_published_where_pages_link_them(site):
    conventions = (site / "conventions" / "index.html").read_text(encoding="utf-8")
    assert 'href="../source/aerialmanip/frames.py"' in conventions
    assert (site / "source" / "aerialmanip" / "frames.py").read_bytes() == (ROOT / "aerialmanip" / "frames.py").read_bytes()


def test_tutorial_notebook_is_rendered(site):
    page = (site / "tutorial" / "index.html").read_text(encoding="utf-8")
    assert "aerialmanip.load()" in page and "jp-CodeCell" in page
    assert (site / "tutorial" / "tutorial.ipynb").is_file()


@pytest.mark.parametrize("page, identifiers", [
    ("robot", ["aerialmanip.load", "aerialmanip.Robot", "aerialmanip.dynamics.arm_reaction"]),
    ("sim", ["aerialmanip.sim.Scenario", "aerialmanip.sim.simulator.Simulator", "aerialmanip.sim.SimResult"]),
    ("stack", ["aerialmanip.stack.contract.ControlStack", "aerialmanip.stack.contract.StackOutput",
               "aerialmanip.stack.make_stack"]),
    ("sweep", ["aerialmanip.sweep.SweepSpec", "aerialmanip.sweep.load_spec", "aerialmanip.sweep.run_vehicles"]),
    ("live", ["aerialmanip.live.session.LiveSession", "aerialmanip.live.commands.OperatorReferences"]),
])
def test_api_reference_documents_the_public_api(site, page, identifiers):
    html = (site / "api" / page / "index.html").read_text(encoding="utf-8")
    for identifier in identifiers:
        assert f'id="{identifier}"' in html, f"{identifier} is not documented on api/{page}"
    assert not re.search(r":(mod|class|func|meth|attr):<code>", html), "a Sphinx role was printed instead of linked"


def test_docstring_fields_keep_their_lines(site):
    """``q : (nq,) ...`` and ``v : (nv,) ...`` stay two lines; reST's ``::`` is not printed."""
    html = (site / "api" / "stack" / "index.html").read_text(encoding="utf-8")
    assert re.search(r"q_arm \(rad\)\]</code>\.<br>\s*v : \(nv,\)", html)
    assert "drives it:</p>" in html and "drives it::" not in html


def test_site_loads_nothing_from_other_hosts(site):
    """No web fonts, scripts or stylesheets from a CDN: the site builds and reads offline."""
    external = re.compile(r'<(?:script|link)\b[^>]*(?:src|href)="(?:https?:)?//[^"]*"[^>]*>')
    for page in site.rglob("*.html"):
        html = page.read_text(encoding="utf-8")
        assert not [tag for tag in external.findall(html) if "<script" in tag or "stylesheet" in tag], page
        assert "fonts.googleapis" not in html, page
