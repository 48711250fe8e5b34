"""Validation of a URDF file before Pinocchio sees it.

Pinocchio accepts negative masses and inconsistent inertias silently, and reports a
missing parent link only on stderr.  Every check here names the file and the link or
joint at fault, in one line (:class:`~aerialmanip.errors.ModelError`).

Physical consistency of an inertia follows Wensing et al. (2017): the pseudo-inertia
is positive semi-definite, i.e. the mass is positive and the principal moments about
the centre of mass are non-negative and satisfy the triangle inequality
``I_a <= I_b + I_c``.  Degenerate bodies (point masses, thin rods) sit on the boundary
and are accepted.  A link with mass 0 and zero inertia is a massless frame (as
example-robot-data writes end-effector links); mass 0 with a non-zero inertia is not.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ModelError
from .inputs import read_file_bytes
from .params import (MAX_BODY_DRAG, MAX_INERTIA, MAX_MASS, MAX_MOMENT_COEFFICIENT, MAX_ROTOR_SPEED, MAX_ROTOR_THRUST,
                     MAX_TIME_CONSTANT, at_most)

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
INERTIA_RELATIVE_TOLERANCE = 1e-9
"""Round-off allowed in the triangle inequality, relative to the largest moment."""


@dataclass(frozen=True)
class RotorSpec:
    """A rotor as declared by a RotorS motor-model block (``<gazebo><plugin>``)."""

    link: str
    spin: int  # +1 ccw, -1 cw, seen from above (along the rotor's +z)
    thrust_coefficient: float  # N / (rad/s)^2
    moment_coefficient: float  # m: yaw reaction torque per newton of thrust
    max_rotor_speed: float  # rad/s
    number: int
    time_constant_up: float | None = None  # s, first-order motor lag speeding up (RotorS timeConstantUp)
    time_constant_down: float | None = None  # s, slowing down (RotorS timeConstantDown)


@dataclass
class UrdfSummary:
    """What validation read from the file (names only; Pinocchio builds the model)."""

    path: Path
    robot_name: str
    root_link: str
    links: list[str] = field(default_factory=list)
    joints: dict[str, tuple[str, str, str]] = field(default_factory=dict)  # type, parent, child
    masses: dict[str, float] = field(default_factory=dict)
    rotors: list[RotorSpec] = field(default_factory=list)
    meshes: list[str] = field(default_factory=list)  # visual mesh file names, as written
    drag_B: tuple[float, float, float] | None = None  # N s/m, linear body drag (a body-drag <gazebo> block)


def validate_urdf(path: str | os.PathLike) -> UrdfSummary:
    """Check a URDF file; return its summary or raise :class:`ModelError`.

    Checks, in order: the file exists and is readable; the XML is well formed with a
    ``<robot>`` root; link and joint names are present and unique; every joint's
    parent and child links exist; each link has at most one parent; there is exactly
    one root link and every link is reachable from it; masses are finite and
    positive; inertias are physically consistent; revolute and prismatic joints carry
    a ``<limit>`` with effort and velocity; rotor blocks name existing links, and their
    motor time constants (optional) are positive and given for every rotor or none; a
    body-drag block (optional) sits on the root link with three non-negative numbers.
    """
    path = Path(path)
    text, root = _parse_xml(path)
    where = str(path)
    summary = UrdfSummary(path=path, robot_name=root.get("name", ""), root_link="")
    _read_links(root, where, summary)
    _check_joint_text(root, where)
    reading = _yourdfpy_reading(text, where)
    _take_from_yourdfpy(reading, where, summary)
    _check_joints(reading["joints"], where, summary)
    summary.root_link = _find_single_root(where, summary)
    summary.rotors = _read_rotors(root, where, summary)
    summary.drag_B = _read_body_drag(root, where, summary)
    return summary


READING_FORMAT = b"reading 2"
"""Version of what the cache holds per file: bumped when the reading gains fields (2:
joints as a list with axis and limits), so that an older entry is never misread."""


def _yourdfpy_reading(text: bytes, where: str) -> dict:
    """What the package takes from yourdfpy's model of the file: link names, masses,
    joints (name, type, parent, child, axis, limits, in the file's order) and mesh file
    names.

    Importing yourdfpy (it imports trimesh) costs more than a short simulation
    (docs/performance.md): a successful reading is kept in the user's cache
    (:mod:`aerialmanip.cache`, ``urdf/``), keyed by the file's bytes, yourdfpy's
    version and :data:`READING_FORMAT`, so a URDF is read through yourdfpy once.
    Failures are never cached.
    """
    import hashlib
    import json
    from importlib.metadata import version

    from . import cache

    folder = cache.folder("urdf")
    key = hashlib.sha256(text + b"\0yourdfpy " + version("yourdfpy").encode() + b"\0" + READING_FORMAT).hexdigest()
    stored = None if folder is None else folder / f"{key}.json"
    if stored is not None and stored.is_file():
        try:
            return json.loads(stored.read_text())
        except (OSError, ValueError):
            pass  # a damaged entry is read again below
    robot = _yourdfpy_robot(text, where)
    reading = {
        "links": [link.name for link in robot.links],
        "masses": {link.name: float(link.inertial.mass) if link.inertial is not None else 0.0 for link in robot.links},
        "joints": [_joint_reading(joint) for joint in robot.joints],
        "meshes": [visual.geometry.mesh.filename for link in robot.links for visual in link.visuals
                   if visual.geometry is not None and visual.geometry.mesh is not None],
    }
    if stored is not None:
        try:
            stored.write_text(json.dumps(reading))
        except OSError:
            pass  # nothing lost: the next run reads the file through yourdfpy again
    return reading


def _joint_reading(joint) -> dict:
    """A yourdfpy joint as plain data (JSON for the cache)."""
    limit = joint.limit
    return {
        "name": joint.name, "type": joint.type, "parent": joint.parent, "child": joint.child,
        "axis": None if joint.axis is None else [float(x) for x in joint.axis],
        "limit": None if limit is None else {key: getattr(limit, key) for key in ("effort", "velocity", "lower", "upper")},
    }


def _yourdfpy_robot(text: bytes, where: str):
    """The file's model as yourdfpy reads it (links, joints, inertials, visuals, meshes).

    The tree is built by a hardened lxml parser (no entity resolution, no DTD, no
    network; the DOCTYPE was refused before) and handed to yourdfpy's parser: its own
    ``URDF.load`` would parse with lxml's defaults and, on an error, retry with
    ``recover=True``, silently dropping what it cannot read.
    """
    from lxml import etree
    from yourdfpy import URDF

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                             remove_blank_text=True)
    try:
        return URDF._parse_robot(etree.fromstring(text, parser))
    except (etree.XMLSyntaxError, KeyError, AttributeError, ValueError, TypeError) as error:
        raise ModelError(f"{where}: yourdfpy cannot read the robot: {error.__class__.__name__}: {error}") from None


def _take_from_yourdfpy(reading: dict, where: str, summary: UrdfSummary) -> None:
    """Links, masses, joints and meshes from yourdfpy's model, checked against the raw checks.

    The inertial checks in :func:`_read_links` stay on the XML because yourdfpy fills
    what is missing with defaults (a missing ``ixx`` becomes 1.0, a missing mass value
    0.0): only the text can tell a user which attribute they forgot.  What the rest of
    the package uses comes from here.
    """
    names = reading["links"]
    if names != summary.links:
        raise ModelError(f"{where}: yourdfpy reads the links {names}, the XML {summary.links}")
    summary.masses = dict(reading["masses"])
    summary.joints = {joint["name"]: (joint["type"], joint["parent"], joint["child"]) for joint in reading["joints"]}
    summary.meshes = list(reading["meshes"])


MAX_URDF_BYTES = 64 * 2**20
"""Largest URDF file read, bytes (meshes are separate files; a URDF is kilobytes)."""


def _parse_xml(path: Path) -> tuple[bytes, ET.Element]:
    text = read_file_bytes(path, "URDF file", MAX_URDF_BYTES, error=ModelError)
    if not text.strip():
        raise ModelError(f"{path}: file is empty")
    _refuse_doctype(path, text)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        line, column = error.position
        raise ModelError(f"{path}:{line}:{column}: malformed XML: {_parse_reason(error)}") from None
    if root.tag != "robot":
        raise ModelError(f"{path}: root element is <{root.tag}>, expected <robot>")
    return text, root


def _refuse_doctype(path: Path, text: bytes) -> None:
    """Refuse a document type declaration before the tree is built.

    A URDF needs none; a DTD is how XML defines entities, and entities are how a file
    expands to gigabytes ("billion laughs") or names an external file or URL for the
    parser to fetch.  expat reads the whole file once here, with external entities
    and parameter entities off, and stops at the first ``<!DOCTYPE``.
    """
    from xml.parsers import expat

    class Refused(Exception):
        pass

    def refuse(*args):
        raise Refused

    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    try:
        parser.Parse(text, True)
    except Refused:
        raise ModelError(f"{path}:{parser.CurrentLineNumber}: a DOCTYPE or entity declaration: "
                         "a URDF needs none, and they can expand or fetch content") from None
    except expat.ExpatError:
        pass  # reported with its position by ElementTree below


def _parse_reason(error: ET.ParseError) -> str:
    # ParseError's text ends with ": line L, column C", which we already print.
    return str(error).split(":")[0]


def _read_links(root: ET.Element, where: str, summary: UrdfSummary) -> None:
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            raise ModelError(f"{where}: a <link> has no name")
        if name in summary.masses:
            raise ModelError(f"{where}: link '{name}' is defined twice")
        summary.links.append(name)
        summary.masses[name] = _read_inertial(element, f"{where}: link '{name}'")
    if not summary.links:
        raise ModelError(f"{where}: no <link> in the robot")


def _read_inertial(link: ET.Element, where: str) -> float:
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0
    mass_element = inertial.find("mass")
    if mass_element is None:
        raise ModelError(f"{where}: <inertial> has no <mass>")
    mass = _float(mass_element.get("value"), f"{where}: mass")
    if mass < 0.0:
        raise ModelError(f"{where}: mass {mass:g} kg is negative")
    at_most(f"{where}: mass", mass, MAX_MASS, "kg", ModelError)
    inertia = _read_inertia_matrix(inertial, where)
    if mass == 0.0:
        if np.any(inertia != 0.0):
            raise ModelError(f"{where}: mass is 0 kg but the inertia is not zero")
        return 0.0
    _check_inertia(inertia, where)
    _vector(inertial.find("origin"), "xyz", f"{where}: inertial origin")
    _vector(inertial.find("origin"), "rpy", f"{where}: inertial origin")
    return mass


def _read_inertia_matrix(inertial: ET.Element, where: str) -> np.ndarray:
    element = inertial.find("inertia")
    if element is None:
        raise ModelError(f"{where}: <inertial> has no <inertia>")
    values = {}
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        if element.get(key) is None:  # URDF requires all six; yourdfpy would take 1.0 or 0.0
            raise ModelError(f"{where}: <inertia> has no '{key}' (URDF needs ixx, ixy, ixz, iyy, iyz, izz)")
        values[key] = _float(element.get(key), f"{where}: inertia {key}")
        at_most(f"{where}: inertia {key}", abs(values[key]), MAX_INERTIA, "kg m^2", ModelError)
    v = values
    return np.array(
        [[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]]
    )


def _check_inertia(inertia: np.ndarray, where: str) -> None:
    moments = np.linalg.eigvalsh(inertia)  # ascending; a rotation of the inertial frame keeps them
    scale = max(float(np.max(np.abs(moments))), 1e-300)
    tolerance = INERTIA_RELATIVE_TOLERANCE * scale
    if moments[0] < -tolerance:
        raise ModelError(
            f"{where}: inertia is not physically consistent: negative principal moment "
            f"{moments[0]:.6g} kg m^2 (principal moments {_moments(moments)})"
        )
    if moments[2] > moments[0] + moments[1] + tolerance:
        raise ModelError(
            f"{where}: inertia is not physically consistent: principal moments "
            f"{_moments(moments)} kg m^2 violate the triangle inequality "
            f"({moments[2]:.6g} > {moments[0]:.6g} + {moments[1]:.6g})"
        )


def _moments(moments: np.ndarray) -> str:
    return "(" + ", ".join(f"{m:.6g}" for m in moments) + ")"


MOVING_JOINT_TYPES = ("revolute", "continuous", "prismatic", "planar")
"""Joint types with an axis."""


def _check_joint_text(root: ET.Element, where: str) -> None:
    """What only the XML can check about joints, before yourdfpy reads them.

    yourdfpy cannot serve here: its parser indexes ``attrib["name"]`` and
    ``find("parent").get("link")`` (a joint without a name or a ``<parent>`` raises
    KeyError or AttributeError, naming no joint), converts every number with
    ``float`` (a typo fails the whole file, naming no joint; ``nan`` passes) and turns
    ``origin`` into a matrix (a wrong count of numbers is lost or fails unnamed).  So
    names, link references and the numbers' text are checked here, naming the joint;
    everything else about joints is checked on yourdfpy's model (:func:`_check_joints`).
    """
    for element in root.findall("joint"):
        name = element.get("name")
        if not name:
            raise ModelError(f"{where}: a <joint> has no name")
        at = f"{where}: joint '{name}'"
        for role in ("parent", "child"):
            reference = element.find(role)
            if reference is None or not reference.get("link"):
                raise ModelError(f"{at}: no <{role} link=...>")
        _vector(element.find("origin"), "xyz", f"{at}: origin")
        _vector(element.find("origin"), "rpy", f"{at}: origin")
        if element.get("type") in MOVING_JOINT_TYPES:
            _vector(element.find("axis"), "xyz", f"{at}: axis")
        for tag in ("limit", "dynamics", "calibration", "safety_controller"):
            detail = element.find(tag)
            for key, text in ({} if detail is None else detail.attrib).items():
                _float(text, f"{at}: <{tag}> {key}")


def _check_joints(joints: list[dict], where: str, summary: UrdfSummary) -> None:
    """Names, types, parent and child links, axes and limits, on yourdfpy's joints.

    yourdfpy keeps a missing ``<limit>`` as None and a missing effort or velocity as
    None (it does not refuse them), and a missing axis as (1, 0, 0), the URDF default:
    the checks below see exactly what is missing.
    """
    links = set(summary.links)
    seen: set[str] = set()
    children_seen: dict[str, str] = {}
    for joint in joints:
        name, joint_type, parent, child = joint["name"], joint["type"], joint["parent"], joint["child"]
        at = f"{where}: joint '{name}'"
        if name in seen:
            raise ModelError(f"{at} is defined twice")
        seen.add(name)
        if joint_type not in JOINT_TYPES:
            raise ModelError(f"{at}: type '{joint_type}' is not one of {', '.join(JOINT_TYPES)}")
        for role, link in (("parent", parent), ("child", child)):
            if link not in links:
                raise ModelError(f"{at}: {role} link '{link}' does not exist")
        if parent == child:
            raise ModelError(f"{at}: parent and child are the same link '{child}'")
        if child in children_seen:
            raise ModelError(f"{at}: link '{child}' already has the parent joint '{children_seen[child]}'")
        children_seen[child] = name
        if joint_type in MOVING_JOINT_TYPES and not np.any(joint["axis"]):
            raise ModelError(f"{at}: axis is the zero vector")
        if joint_type in ("revolute", "prismatic"):
            _check_limit(joint["limit"], joint_type, at)


def _check_limit(limit: dict | None, joint_type: str, at: str) -> None:
    if limit is None:
        raise ModelError(f"{at}: a {joint_type} joint needs a <limit> (effort, velocity)")
    for key in ("effort", "velocity"):
        if limit[key] is None:
            raise ModelError(f"{at}: <limit> has no '{key}'")
        if limit[key] < 0.0:
            raise ModelError(f"{at}: limit {key} {limit[key]:g} is negative")
    lower = 0.0 if limit["lower"] is None else limit["lower"]  # URDF's default, as Pinocchio reads it
    upper = 0.0 if limit["upper"] is None else limit["upper"]
    if lower > upper:
        raise ModelError(f"{at}: limit lower {lower:g} is above upper {upper:g}")


def _find_single_root(where: str, summary: UrdfSummary) -> str:
    children = {child for _, _, child in summary.joints.values()}
    roots = [link for link in summary.links if link not in children]
    if len(roots) != 1:
        listed = ", ".join(f"'{r}'" for r in roots[:5]) + (", ..." if len(roots) > 5 else "") or "none (the joints form a cycle)"
        raise ModelError(f"{where}: expected exactly one root link, found {len(roots)}: {listed}")
    reachable = _reachable_links(roots[0], summary)
    stranded = [link for link in summary.links if link not in reachable]
    if stranded:
        raise ModelError(f"{where}: link '{stranded[0]}' is not connected to the root '{roots[0]}' (a joint cycle)")
    return roots[0]


def _reachable_links(root_link: str, summary: UrdfSummary) -> set[str]:
    children_of: dict[str, list[str]] = {}
    for _, parent, child in summary.joints.values():
        children_of.setdefault(parent, []).append(child)
    seen, stack = {root_link}, [root_link]
    while stack:
        for child in children_of.get(stack.pop(), []):
            if child not in seen:
                seen.add(child)
                stack.append(child)
    return seen


def _read_rotors(root: ET.Element, where: str, summary: UrdfSummary) -> list[RotorSpec]:
    # yourdfpy cannot serve here: its model has no <gazebo> elements (URDF proper does
    # not define them), so the RotorS motor blocks are read from the XML tree.
    rotors = []
    for plugin in root.iter("plugin"):
        if plugin.find("motorConstant") is None:
            continue  # not a motor model
        at = f"{where}: rotor plugin '{plugin.get('name', '?')}'"
        link = (plugin.findtext("linkName") or "").strip()
        if link not in summary.masses:
            raise ModelError(f"{at}: linkName '{link}' is not a link of the robot")
        direction = (plugin.findtext("turningDirection") or "").strip().lower()
        if direction not in ("ccw", "cw"):
            raise ModelError(f"{at}: turningDirection '{direction}' is not 'ccw' or 'cw'")
        rotor = RotorSpec(
            link=link,
            spin=1 if direction == "ccw" else -1,
            thrust_coefficient=_positive(plugin, "motorConstant", at),
            moment_coefficient=_positive(plugin, "momentConstant", at, limit=(MAX_MOMENT_COEFFICIENT, "m")),
            max_rotor_speed=_positive(plugin, "maxRotVelocity", at, limit=(MAX_ROTOR_SPEED, "rad/s")),
            number=int(_float(plugin.findtext("motorNumber", str(len(rotors))), f"{at}: motorNumber")),
            time_constant_up=_positive(plugin, "timeConstantUp", at, optional=True, limit=(MAX_TIME_CONSTANT, "s")),
            time_constant_down=_positive(plugin, "timeConstantDown", at, optional=True, limit=(MAX_TIME_CONSTANT, "s")),
        )
        at_most(f"{at}: maximum thrust (motorConstant * maxRotVelocity^2)",
                rotor.thrust_coefficient * rotor.max_rotor_speed**2, MAX_ROTOR_THRUST, "N", ModelError)
        rotors.append(rotor)
    _check_motor_lag(rotors, where)
    return sorted(rotors, key=lambda rotor: rotor.number)


def _check_motor_lag(rotors: list[RotorSpec], where: str) -> None:
    """Motor lag is a property of the vehicle: every rotor block declares its time
    constants or none does (a lag on some rotors only is a forgotten line, not a model)."""
    for tag, attribute in (("timeConstantUp", "time_constant_up"), ("timeConstantDown", "time_constant_down")):
        declared = [rotor.link for rotor in rotors if getattr(rotor, attribute) is not None]
        if declared and len(declared) != len(rotors):
            missing = next(rotor.link for rotor in rotors if getattr(rotor, attribute) is None)
            raise ModelError(f"{where}: rotor '{declared[0]}' declares <{tag}> but rotor '{missing}' does not "
                             f"({len(declared)} of {len(rotors)} rotors): declare it in every rotor block or in none")
    if rotors and rotors[0].time_constant_down is not None and rotors[0].time_constant_up is None:
        raise ModelError(f"{where}: rotor '{rotors[0].link}' declares <timeConstantDown> without <timeConstantUp>")


BODY_DRAG_TAG = "linearDragCoefficients"
"""The element that makes a ``<gazebo><plugin>`` a body-drag block: three numbers, the
linear drag D (N s/m) along the base link's x, y, z axes; the plant adds ``-D v_B``."""


def _read_body_drag(root: ET.Element, where: str, summary: UrdfSummary) -> tuple[float, float, float] | None:
    # The package's own block (no Gazebo plugin models linear body drag): read from the
    # XML tree for the same reason as the rotor blocks.
    blocks = [plugin for plugin in root.iter("plugin") if plugin.find(BODY_DRAG_TAG) is not None]
    if not blocks:
        return None
    at = f"{where}: body drag plugin '{blocks[0].get('name', '?')}'"
    if len(blocks) > 1:
        raise ModelError(f"{at}: {len(blocks)} plugins declare <{BODY_DRAG_TAG}>; the body has one drag")
    link = (blocks[0].findtext("linkName") or "").strip()
    if link != summary.root_link:
        raise ModelError(f"{at}: linkName '{link}' is not the base link '{summary.root_link}' (drag acts on the body)")
    text = blocks[0].findtext(BODY_DRAG_TAG) or ""
    parts = text.split()
    if len(parts) != 3:
        raise ModelError(f"{at}: {BODY_DRAG_TAG} '{text.strip()}' needs three numbers (N s/m along x, y, z of the body)")
    drag = tuple(_float(part, f"{at}: {BODY_DRAG_TAG}") for part in parts)
    negative = [value for value in drag if value < 0.0]
    if negative:
        raise ModelError(f"{at}: {BODY_DRAG_TAG} {negative[0]:g} is negative (a drag takes energy out)")
    at_most(f"{at}: {BODY_DRAG_TAG}", max(drag), MAX_BODY_DRAG, "N s/m", ModelError)
    return drag


def _positive(plugin: ET.Element, tag: str, at: str, optional: bool = False, limit=None) -> float | None:
    """The positive number in ``<tag>``; ``limit``: (largest, unit) of :mod:`aerialmanip.params`."""
    text = plugin.findtext(tag)
    if text is None:
        if optional:
            return None
        raise ModelError(f"{at}: no <{tag}>")
    value = _float(text, f"{at}: {tag}")
    if value <= 0.0:
        raise ModelError(f"{at}: {tag} {value:g} is not positive")
    if limit is not None:
        at_most(f"{at}: {tag}", value, *limit, ModelError)
    return value


def _float(text: str | None, what: str) -> float:
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ModelError(f"{what}: '{text}' is not a number") from None
    if not math.isfinite(value):
        raise ModelError(f"{what}: '{text}' is not finite")
    return value


def _vector(element: ET.Element | None, key: str, what: str, default=(0.0, 0.0, 0.0)) -> np.ndarray:
    if element is None or element.get(key) is None:
        return np.array(default, dtype=float)
    parts = element.get(key, "").split()
    if len(parts) != 3:
        raise ModelError(f"{what}: {key}='{element.get(key)}' needs three numbers")
    return np.array([_float(part, f"{what}: {key}") for part in parts])
