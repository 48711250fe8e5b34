"""A scenario's ``[world]`` table as frozen dataclasses, validated on construction.

```toml
[world.ground]                       # absent: no ground
height = 0.0                         # m, the plane z = height (through (0, 0, height) when tilted)
friction = 0.8                       # Coulomb coefficient
normal = [0, 0, 1]                   # the plane's upward normal, world frame (normalised)

[world.contact]                      # the contact model's parameters (every pair)
margin = 0.01                        # m, pairs closer than this become contacts

[[world.objects]]
name = "crate"
shape = "box"                        # box (size), sphere (radius), cylinder (radius, length)
size = [0.2, 0.2, 0.2]               # m, full edge lengths
p_W = [1.0, 0.0, 0.1]                # m, the shape's centre
rpy = [0.0, 0.0, 0.0]                # rad, roll-pitch-yaw of R_WO
mass = 0.15                          # kg; absent: static (a wall, a table, a shelf)
friction = 0.6
graspable = true
```

Every failure is one line naming the field and its value (``aerialmanip.params`` checks).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from ..errors import ConfigError
from ..params import finite_number, inertia_matrix, non_negative_number, positive_number, show, vector3

SHAPES = ("box", "sphere", "cylinder")
_SHAPE_FIELDS = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length")}


def _set(instance, name: str, value) -> None:
    object.__setattr__(instance, name, value)


@dataclass(frozen=True)
class Ground:
    """The ground: the half-space below the plane through (0, 0, ``height``) m with unit
    ``normal`` (world frame, pointing out of the ground), Coulomb ``friction``."""

    height: float = 0.0
    friction: float = 0.5
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self):
        _set(self, "height", finite_number("world.ground", "height", self.height))
        _set(self, "friction", non_negative_number("world.ground", "friction", self.friction))
        normal = np.array(vector3("world.ground", "normal", self.normal, positive=False))
        length = float(np.linalg.norm(normal))
        if length < 1e-9 or normal[2] <= 0.0:
            raise ConfigError(f"world.ground.normal must point up (a positive z component), got {show(self.normal)}")
        _set(self, "normal", tuple(float(x) for x in normal / length))

    @property
    def offset(self) -> float:
        """d of the plane n . p = d, m."""
        return self.normal[2] * self.height


@dataclass(frozen=True)
class ContactParameters:
    """The contact model's parameters, shared by every pair (docs/world.md, "The contact model").

    margin (m): pairs closer than this become contacts (they may approach by gap/dt in a step
    without an impulse: speculative contact).  baumgarte (1): the fraction of a penetration
    removed per step.  patch_tolerance (m): points of a face within this of the deepest point
    join its contact patch.  curved_samples: points on a curved face's rim (a cylinder's cap).
    tolerance, max_iterations: the ADMM (and PGS fallback) solver's stopping rule.
    """

    margin: float = 0.01
    baumgarte: float = 0.2
    patch_tolerance: float = 1e-4
    curved_samples: int = 8
    tolerance: float = 1e-8
    max_iterations: int = 200

    def __post_init__(self):
        for name in ("margin", "patch_tolerance", "tolerance"):
            _set(self, name, positive_number("world.contact", name, getattr(self, name)))
        baumgarte = finite_number("world.contact", "baumgarte", self.baumgarte)
        if not 0.0 <= baumgarte <= 1.0:
            raise ConfigError(f"world.contact.baumgarte must be in [0, 1], got {show(self.baumgarte)}")
        _set(self, "baumgarte", baumgarte)
        for name, least in (("curved_samples", 3), ("max_iterations", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                raise ConfigError(f"world.contact.{name} must be an integer >= {least}, got {show(value)}")
            _set(self, name, int(value))


@dataclass(frozen=True)
class WorldObject:
    """A rigid object: a ``shape`` centred at ``p_W`` (m) with orientation ``rpy`` (rad).

    box: ``size`` (3,) m, full edge lengths.  sphere: ``radius`` m.  cylinder: ``radius`` and
    ``length`` m, its axis along the object's z.  ``mass`` kg (None: static); ``inertia``
    (3, 3) or its diagonal (3,), kg m^2 about the centre in the object frame (None: a solid
    of uniform density).  ``friction``: Coulomb coefficient; a pair uses the geometric mean
    of its two.  ``graspable``: the gripper may hold it.  ``place_at`` (3,) m: where the
    scenario means to leave its centre (the summary's placement error).  ``mesh``: a mesh file, refused for
    now (not supported yet).
    """

    name: str
    shape: str
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    p_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass: float | None = None
    inertia: tuple | None = None
    friction: float = 0.5
    graspable: bool = False
    place_at: tuple[float, float, float] | None = None
    mesh: str | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"world.objects: name must be a non-empty string, got {show(self.name)}")
        owner = f"world.objects.{self.name}"
        if self.shape == "mesh" or self.mesh is not None:
            raise ConfigError(f"{owner}: mesh shapes (mesh = {show(self.mesh)}) are not supported yet; use box, sphere or cylinder")
        if self.shape not in SHAPES:
            raise ConfigError(f"{owner}.shape must be one of {', '.join(SHAPES)}, got {show(self.shape)}")
        for name in ("size", "radius", "length"):
            given = getattr(self, name) is not None
            if given != (name in _SHAPE_FIELDS[self.shape]):
                need = " and ".join(_SHAPE_FIELDS[self.shape])
                raise ConfigError(f"{owner}.{name}: a {self.shape} takes {need} only, got {name} = {show(getattr(self, name))}"
                                  if given else f"{owner}.{name}: a {self.shape} needs {need}")
        if self.size is not None:
            _set(self, "size", vector3(owner, "size", self.size))
        for name in ("radius", "length"):
            if getattr(self, name) is not None:
                _set(self, name, positive_number(owner, name, getattr(self, name)))
        _set(self, "p_W", vector3(owner, "p_W", self.p_W, positive=False))
        _set(self, "rpy", vector3(owner, "rpy", self.rpy, positive=False))
        _set(self, "friction", non_negative_number(owner, "friction", self.friction))
        if not isinstance(self.graspable, bool):
            raise ConfigError(f"{owner}.graspable must be true or false, got {show(self.graspable)}")
        if self.place_at is not None:
            _set(self, "place_at", vector3(owner, "place_at", self.place_at, positive=False))
        if self.mass is None:
            if self.inertia is not None:
                raise ConfigError(f"{owner}.inertia: a static object (no mass) takes no inertia")
            return
        _set(self, "mass", positive_number(owner, "mass", self.mass))
        if self.inertia is not None:
            J = np.asarray(self.inertia, dtype=float) if _is_numeric(self.inertia) else self.inertia
            if isinstance(J, np.ndarray) and J.shape == (3,):
                J = np.diag(J)
            _set(self, "inertia", tuple(map(tuple, inertia_matrix(f"{owner}.inertia", J).tolist())))

    @property
    def static(self) -> bool:
        return self.mass is None

    def rotational_inertia(self) -> np.ndarray:
        """(3, 3) kg m^2 about the centre, object frame: the given one, else the uniform solid's."""
        if self.inertia is not None:
            return np.array(self.inertia)
        m = self.mass
        if self.shape == "box":
            x, y, z = np.square(self.size)
            return m / 12.0 * np.diag([y + z, x + z, x + y])
        if self.shape == "sphere":
            return np.eye(3) * 0.4 * m * self.radius**2
        side = m * (3.0 * self.radius**2 + self.length**2) / 12.0
        return np.diag([side, side, 0.5 * m * self.radius**2])


def _is_numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True)
class World:
    """The ground (None: none), the contact parameters and the objects, names unique.
    capture_distance (m): a grip holds a graspable object whose surface is this close to the
    tool tip."""

    ground: Ground | None = field(default_factory=Ground)
    contact: ContactParameters = field(default_factory=ContactParameters)
    objects: tuple[WorldObject, ...] = ()
    capture_distance: float = 0.02

    def __post_init__(self):
        _set(self, "objects", tuple(self.objects))
        _set(self, "capture_distance", positive_number("world", "capture_distance", self.capture_distance))
        names = [obj.name for obj in self.objects]
        for name in names:
            if name == "ground" or names.count(name) > 1:
                raise ConfigError(f"world.objects: the name {name!r} is used twice (or is 'ground')")

    @classmethod
    def from_table(cls, table) -> "World":
        """A World from a scenario's ``[world]`` table (a dict, as TOML/YAML/JSON read it)."""
        if not isinstance(table, dict):
            raise ConfigError(f"world must be a table, got {show(table)}")
        _known("world", table, ("ground", "contact", "objects", "capture_distance"))
        ground = table.get("ground", {})
        objects = table.get("objects", [])
        if not isinstance(objects, list):
            raise ConfigError(f"world.objects must be a list of tables ([[world.objects]]), got {show(objects)}")
        return cls(ground=None if ground is False else _from(Ground, "world.ground", ground),
                   contact=_from(ContactParameters, "world.contact", table.get("contact", {})),
                   objects=tuple(_from(WorldObject, f"world.objects[{i}]", obj) for i, obj in enumerate(objects)),
                   **({"capture_distance": table["capture_distance"]} if "capture_distance" in table else {}))

    def to_dict(self) -> dict:
        """The ``[world]`` table this world reads from (JSON-plain; :meth:`from_table` of it is equal)."""
        def plain(instance):
            return {key: list(value) if isinstance(value, tuple) else value
                    for key, value in asdict(instance).items() if value is not None}

        objects = []
        for obj in self.objects:
            table = plain(obj)
            if obj.inertia is not None:
                table["inertia"] = [list(row) for row in obj.inertia]
            objects.append(table)
        return {"ground": False if self.ground is None else plain(self.ground), "contact": plain(self.contact),
                "objects": objects, "capture_distance": self.capture_distance}


def _known(owner: str, table: dict, allowed) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"{owner}.{unknown[0]}: unknown field; expected one of {', '.join(sorted(allowed))}")


def _from(cls, owner: str, table):
    if not isinstance(table, dict):
        raise ConfigError(f"{owner} must be a table, got {show(table)}")
    _known(owner, table, [f.name for f in fields(cls)])
    if cls is WorldObject:
        for required in ("name", "shape"):
            if required not in table:
                raise ConfigError(f"{owner}.{required}: missing")
    return cls(**table)
