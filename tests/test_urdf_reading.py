"""URDFs are read through yourdfpy, safely (issue 11, §5).

The XML is refused before any tree is built when it declares a DOCTYPE or entities
(expansion bombs, external files, network fetches); the model the package uses
(links, masses, joints, meshes) is yourdfpy's; every raw-attribute check stays.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import yourdfpy

import aerialmanip
from aerialmanip.model import shipped_urdf
from aerialmanip.validation import validate_urdf

ROBOT = '<robot name="r"><link name="base_link"><inertial><mass value="1"/>' \
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>{body}</robot>'


def _write(tmp_path, text: str):
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


LAUGHS = "".join(f'<!ENTITY l{i + 1} "{("&l%d;" % i) * 10}">' for i in range(9))

UNSAFE = {
    "billion laughs": f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY l0 "ha">{LAUGHS}]>'
                      + ROBOT.format(body="<!-- &l9; -->").replace('name="r"', 'name="&l9;"'),
    "external file entity": '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY secret SYSTEM "file:///etc/passwd">]>'
                            + ROBOT.replace('name="r"', 'name="&secret;"').format(body=""),
    "external DTD over the network": '<?xml version="1.0"?><!DOCTYPE robot SYSTEM "http://192.0.2.1/robot.dtd">'
                                     + ROBOT.format(body=""),
    "parameter entity": '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY % remote SYSTEM "http://192.0.2.1/x"> %remote;]>'
                        + ROBOT.format(body=""),
    "doctype alone": '<!DOCTYPE robot>' + ROBOT.format(body=""),
}


@pytest.mark.parametrize("kind", sorted(UNSAFE))
def test_doctypes_and_entities_are_refused_before_any_expansion_or_fetch(tmp_path, kind):
    path = _write(tmp_path, UNSAFE[kind])
    start = time.monotonic()
    with pytest.raises(aerialmanip.ModelError, match=r"robot.urdf:1: a DOCTYPE or entity declaration") as refused:
        aerialmanip.load(path)
    assert time.monotonic() - start < 5.0  # nothing expanded, nothing fetched (192.0.2.1 is unroutable)
    assert "root:" not in str(refused.value)  # /etc/passwd's text never reaches a message


@pytest.mark.parametrize("edit, message", [
    (('ixy="0" ', ''), r"link 'base_link': <inertia> has no 'ixy'"),  # yourdfpy alone would read 0.0
    (('ixx="0.01" ', ''), r"link 'base_link': <inertia> has no 'ixx'"),  # yourdfpy alone would read 1.0
    (('<mass value="1"/>', '<mass value="1e30"/>'), r"mass 1e\+30 kg is absurd"),
    (('izz="0.01"', 'izz="1e12"'), r"inertia izz 1e\+12 kg m\^2 is absurd"),
    (('<mass value="1"/>', '<mass/>'), r"mass: 'None' is not a number"),
])
def test_what_yourdfpy_would_default_is_refused_from_the_text(tmp_path, edit, message):
    path = _write(tmp_path, ROBOT.format(body="").replace(*edit))
    with pytest.raises(aerialmanip.ModelError, match=message):
        validate_urdf(path)


def test_the_summary_is_yourdfpys_model():
    summary = validate_urdf(shipped_urdf())
    model = yourdfpy.URDF.load(str(shipped_urdf()), build_scene_graph=False, load_meshes=False)
    assert summary.links == [link.name for link in model.robot.links]
    assert summary.masses == {link.name: (link.inertial.mass if link.inertial else 0.0) for link in model.robot.links}
    assert summary.joints == {j.name: (j.type, j.parent, j.child) for j in model.robot.joints}
    robot = aerialmanip.load()
    assert robot.base_mass == pytest.approx(summary.masses["base_link"])


def test_visual_meshes_are_listed_from_yourdfpy(borinot):
    summary = validate_urdf(borinot.urdf_path)
    assert summary.meshes and all(name.endswith((".dae", ".stl", ".obj")) for name in summary.meshes)
    assert np.isclose(sum(summary.masses.values()), borinot.total_mass, rtol=1e-9)


def test_a_urdf_is_read_through_yourdfpy_once_then_from_the_cache(tmp_path):
    """yourdfpy costs ~0.5 s to import: its reading of a file is cached by the file's bytes."""
    import os
    import subprocess
    import sys

    code = ("import sys, aerialmanip; robot = aerialmanip.load(sys.argv[1]); "
            "print('yourdfpy' in sys.modules, robot.nv)")
    env = dict(os.environ, AERIALMANIP_CACHE_DIR=str(tmp_path / "cache"))
    from aerialmanip.model import shipped_urdf

    urdf = tmp_path / "vehicle.urdf"
    urdf.write_bytes(shipped_urdf().read_bytes())

    def load():
        done = subprocess.run([sys.executable, "-c", code, str(urdf)], env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    assert load() == ["True", "8"]   # first reading: through yourdfpy
    assert load() == ["False", "8"]  # then from the cache, yourdfpy not even imported
    urdf.write_bytes(urdf.read_bytes().replace(b'mass value="2.5"', b'mass value="2.4"', 1))
    assert load()[0] == "True"       # other bytes: read through yourdfpy again
    for entry in (tmp_path / "cache" / "urdf").iterdir():
        entry.write_text("{damaged")
    assert load()[0] == "True"       # a damaged entry is not trusted


def test_the_joint_checks_read_yourdfpys_model(tmp_path, monkeypatch):
    """Types, links, axes and limits are checked on yourdfpy's joints, not on the XML: a
    model that differs from the text (here: yourdfpy reading no limit) is what is judged."""
    from aerialmanip import validation

    reading = validation._yourdfpy_reading(shipped_urdf().read_bytes(), "shipped")
    joints = {joint["name"]: joint for joint in reading["joints"]}
    assert joints["arm_joint_1"]["axis"] == [0.0, -1.0, 0.0] and joints["arm_joint_1"]["limit"]["effort"] == 1.5
    changed = {**reading, "joints": [dict(joint, limit=None) if joint["name"] == "arm_joint_1" else joint
                                     for joint in reading["joints"]]}
    monkeypatch.setattr(validation, "_yourdfpy_reading", lambda text, where: changed)
    with pytest.raises(aerialmanip.ModelError, match=r"joint 'arm_joint_1': a revolute joint needs a <limit>"):
        validate_urdf(shipped_urdf())


def test_a_cache_entry_of_the_older_format_is_not_read(tmp_path, monkeypatch):
    """The cache key carries the reading's format: an entry written before joints carried
    their axes and limits (format 1: joints as a name -> [type, parent, child] table) is ignored."""
    import hashlib
    import json
    from importlib.metadata import version

    monkeypatch.setenv("AERIALMANIP_CACHE_DIR", str(tmp_path / "cache"))
    text = shipped_urdf().read_bytes()
    old_key = hashlib.sha256(text + b"\0yourdfpy " + version("yourdfpy").encode()).hexdigest()
    folder = tmp_path / "cache" / "urdf"
    folder.mkdir(parents=True)
    (folder / f"{old_key}.json").write_text(json.dumps({"links": [], "masses": {}, "joints": {}, "meshes": []}))
    summary = validate_urdf(shipped_urdf())  # would fail ("yourdfpy reads the links []") if the old entry were read
    assert summary.joints["arm_joint_1"] == ("revolute", "base_link", "link_1")
    assert len(list(folder.iterdir())) == 2  # the new format's entry beside the old
