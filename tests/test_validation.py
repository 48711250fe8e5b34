"""Each defective URDF is refused with one line naming the file and the defect.

The defects are made here from the shipped URDF, one edit each.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import aerialmanip
from aerialmanip.model import shipped_urdf
from aerialmanip.validation import validate_urdf

LINK_1_INERTIA = '<inertia ixx="1.3270833333e-4" ixy="0" ixz="0" iyy="1.3270833333e-4" iyz="0" izz="5.0e-6"/>'

DEFECTS = {
    "missing parent link": (
        '<parent link="link_1"/>',
        '<parent link="link_one"/>',
        r"joint 'arm_joint_2': parent link 'link_one' does not exist",
    ),
    "missing child link": (
        '<child link="ee"/>',
        '<child link="tip"/>',
        r"joint 'ee_joint': child link 'tip' does not exist",
    ),
    "negative mass": (
        '<mass value="0.1"/>',
        '<mass value="-0.1"/>',
        r"link 'link_1': mass -0.1 kg is negative",
    ),
    "mass not a number": ('<mass value="2.5"/>', '<mass value="heavy"/>', r"link 'base_link': mass: 'heavy' is not a number"),
    "nan mass": ('<mass value="2.5"/>', '<mass value="nan"/>', r"link 'base_link': mass: 'nan' is not finite"),
    "zero mass with inertia": ('<mass value="0.1"/>', '<mass value="0"/>', r"link 'link_1': mass is 0 kg but the inertia is not zero"),
    "negative principal moment": (
        LINK_1_INERTIA,
        LINK_1_INERTIA.replace('izz="5.0e-6"', 'izz="-5.0e-6"'),
        r"link 'link_1': inertia is not physically consistent: negative principal moment",
    ),
    "triangle inequality": (
        LINK_1_INERTIA,
        LINK_1_INERTIA.replace('izz="5.0e-6"', 'izz="3.0e-4"'),
        r"link 'link_1': inertia is not physically consistent: .* violate the triangle inequality",
    ),
    "two roots": (
        '<link name="ee">',
        '<link name="floating_part"/>\n  <link name="ee">',
        r"expected exactly one root link, found 2: 'base_link', 'floating_part'",
    ),
    "link with two parents": (
        '<child link="rotor_3"/>',
        '<child link="rotor_2"/>',
        r"joint 'rotor_3_joint': link 'rotor_2' already has the parent joint 'rotor_2_joint'",
    ),
    "joint cycle": (
        '<parent link="base_link"/>\n    <child link="link_1"/>',
        '<parent link="link_2"/>\n    <child link="link_1"/>',
        r"link 'link_1' is not connected to the root 'base_link' \(a joint cycle\)",
    ),
    "revolute without limit": (
        '<limit lower="-2.3561944902" upper="2.3561944902" effort="1.0" velocity="6.0"/>',
        "",
        r"joint 'arm_joint_2': a revolute joint needs a <limit>",
    ),
    "duplicate link": ('<link name="rotor_1">', '<link name="rotor_0">', r"link 'rotor_0' is defined twice"),
    "unknown joint type": ('name="arm_joint_2" type="revolute"', 'name="arm_joint_2" type="hinge"', r"joint 'arm_joint_2': type 'hinge'"),
    "bad origin": ('<origin xyz="0 0 -0.125" rpy="0 0 0"/>', '<origin xyz="0 -0.125" rpy="0 0 0"/>', r"joint 'arm_joint_2': origin: xyz='0 -0.125' needs three numbers"),
    "duplicate joint": ('name="arm_joint_2" type="revolute"', 'name="arm_joint_1" type="revolute"', r"joint 'arm_joint_1' is defined twice"),
    "negative effort": ('effort="1.0" velocity="6.0"', 'effort="-1" velocity="6.0"', r"joint 'arm_joint_2': limit effort -1 is negative"),
    "limit without velocity": ('effort="1.0" velocity="6.0"', 'effort="1.0"', r"joint 'arm_joint_2': <limit> has no 'velocity'"),
    "limit lower above upper": ('lower="-2.3561944902"', 'lower="3"', r"joint 'arm_joint_2': limit lower 3 is above upper 2.35619"),
    "zero axis": ('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 0"/>', r"joint 'arm_joint_1': axis is the zero vector"),
    "parent is the child": ('<child link="ee"/>', '<child link="link_2"/>', r"joint 'ee_joint': parent and child are the same link 'link_2'"),
    "joint without parent": ('<parent link="link_2"/>', '', r"joint 'ee_joint': no <parent link=...>"),
    "limit not a number": ('effort="1.0" velocity="6.0"', 'effort="strong" velocity="6.0"', r"joint 'arm_joint_2': <limit> effort: 'strong' is not a number"),
    "rotor on a missing link": ("<linkName>rotor_3</linkName>", "<linkName>rotor_9</linkName>", r"linkName 'rotor_9' is not a link"),
    "rotor without spin": ("<turningDirection>cw</turningDirection>", "<turningDirection>up</turningDirection>", r"turningDirection 'up'"),
}


def _defective(tmp_path, old: str, new: str):
    text = shipped_urdf().read_text()
    assert old in text, f"the fixture no longer finds {old!r} in the shipped URDF"
    path = tmp_path / "defective.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


def test_shipped_urdf_is_valid():
    summary = validate_urdf(shipped_urdf())
    assert summary.root_link == "base_link"
    assert [r.link for r in summary.rotors] == ["rotor_0", "rotor_1", "rotor_2", "rotor_3"]


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_defective_urdf_is_refused_with_a_named_reason(tmp_path, defect):
    old, new, message = DEFECTS[defect]
    path = _defective(tmp_path, old, new)
    with pytest.raises(aerialmanip.ModelError, match=message) as refused:
        aerialmanip.load(path)
    text = str(refused.value)
    assert text.startswith(str(path)), "the message names the file"
    assert "\n" not in text, "one line"


def test_pinocchio_alone_accepts_a_negative_mass(tmp_path):
    """Why we validate: Pinocchio builds this model silently and its dynamics are garbage."""
    path = _defective(tmp_path, '<mass value="0.1"/>', '<mass value="-0.1"/>')
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    assert model.inertias[2].mass == pytest.approx(-0.1)


def test_malformed_xml_names_the_line(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="x">\n  <link name="a">\n</robot>\n')
    with pytest.raises(aerialmanip.ModelError, match=r"broken.urdf:3:\d+: malformed XML"):
        aerialmanip.load(path)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("absent.urdf", None, r"absent.urdf: no such file"),
        ("folder.urdf", "<dir>", r"folder.urdf: is a directory"),
        ("empty.urdf", "", r"empty.urdf: file is empty"),
        ("sdf.urdf", "<sdf/>", r"sdf.urdf: root element is <sdf>, expected <robot>"),
    ],
)
def test_unreadable_files_are_refused(tmp_path, name, content, message):
    path = tmp_path / name
    if content == "<dir>":
        path.mkdir()
    elif content is not None:
        path.write_text(content)
    with pytest.raises(aerialmanip.ModelError, match=message):
        aerialmanip.load(path)


def test_massless_frames_and_degenerate_bodies_are_accepted(tmp_path):
    """A zero-mass, zero-inertia link is a frame; a point mass lies on the consistency boundary."""
    path = _defective(tmp_path, LINK_1_INERTIA, LINK_1_INERTIA.replace("1.3270833333e-4", "0").replace("5.0e-6", "0"))
    robot = aerialmanip.load(path)
    np.testing.assert_allclose(robot.model.inertias[2].inertia, np.zeros((3, 3)), rtol=0, atol=0)


def test_borinot_validates(borinot):
    summary = validate_urdf(borinot.urdf_path)
    assert summary.root_link == "borinot__base_link"
    assert summary.masses["flying_arm_2__ee"] == 0.0
