"""Pinocchio's ``aba`` and ``computeGeneralizedGravity`` over a batch's lanes in one compiled loop.

The batch engine (:mod:`aerialmanip.sweep.batch`) steps hundreds of vehicles together.
``pin.abaInParallel`` takes one :class:`pin.ModelPool`, that is one model, so once the
vehicles carry different payloads the plant costs one Python call per vehicle and step
(as much as the dynamics: docs/performance.md), and Pinocchio has no batched gravity.
``batch_dynamics.cpp`` is a loop over the lanes, each with its own inertias (its payloads),
calling Pinocchio's own compiled ``aba`` and ``computeGeneralizedGravity`` (the latter on the
arm alone, with the gravity seen from the base).  It contains no dynamics of its own, and
its results equal ``pin.abaInParallel`` and ``pin.rneaInParallel`` on each lane's model bit
for bit (checked on the robot before every batch uses it).

It is compiled once per Pinocchio installation with the system's C++ compiler (``$CXX``,
else ``c++``; seconds, see docs/performance.md) into the user's cache (``$AERIALMANIP_CACHE_DIR/native``; see
:mod:`aerialmanip.cache`), against the headers that the ``pin`` and ``cmeel-eigen`` wheels
install.  Where it cannot be built or fails its check, the batch engine says so in one
notice line and uses ``pin.abaInParallel`` per plant model instead: the same numbers,
slower after pick-ups.  ``AERIALMANIP_NATIVE=0`` chooses that path on purpose.

Layer: dynamics (imports nothing of the package but the cache).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import cache

SOURCE = Path(__file__).with_name("batch_dynamics.cpp")

DEFINES = ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",  # call libpinocchio_default's compiled algorithms
           # what Pinocchio's CMake package requires of code including its headers:
           "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30", "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
           "BOOST_FUSION_INVOKE_MAX_ARITY=12", "NDEBUG")
# No -march=native: the Model and Data objects are laid out by Pinocchio's wheel, and our
# code must agree with it on Eigen's alignment.
FLAGS = ("-O2", "-std=c++17", "-shared", "-fPIC", "-fopenmp", "-w")

_P = ctypes.c_void_p


class Unavailable(RuntimeError):
    """The compiled loop cannot be built or loaded here (the message says why, in one line)."""


def cmeel_prefix() -> Path:
    """The folder the ``pin`` wheel installs Pinocchio's headers and libraries into."""
    for parent in Path(pin.__file__).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    raise Unavailable(f"Pinocchio at {Path(pin.__file__).parent} is not a pip 'pin' install (no cmeel.prefix folder)")


def compile_command(output: Path) -> list[str]:
    """The compiler's command line that builds :data:`SOURCE` into ``output``."""
    prefix = cmeel_prefix()
    compiler = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    if not compiler:
        raise Unavailable("no C++ compiler (install g++, or set CXX)")
    eigen = next((p for p in (prefix / "include" / "eigen3", Path("/usr/include/eigen3")) if (p / "Eigen").is_dir()), None)
    if eigen is None:
        raise Unavailable("no Eigen headers (pip install cmeel-eigen)")
    python = Path(sysconfig.get_paths()["include"])
    if not (python / "Python.h").is_file():
        raise Unavailable(f"no Python headers ({python}/Python.h; on Debian: apt-get install python3-dev)")
    boost_python = f"boost_python{sys.version_info.major}{sys.version_info.minor}"
    if not list((prefix / "lib").glob(f"lib{boost_python}.so*")):
        raise Unavailable(f"no lib{boost_python}.so in {prefix / 'lib'}")
    lib = prefix / "lib"
    return [compiler, *FLAGS, *(f"-D{d}" for d in DEFINES), f"-I{prefix / 'include'}", f"-I{eigen}", f"-I{python}",
            str(SOURCE), "-o", str(output), f"-L{lib}", "-lpinocchio_default", f"-l{boost_python}", f"-Wl,-rpath,{lib}"]


def _library_path(command: list[str]) -> Path:
    """Where the build of ``command`` (its output named OUTPUT) is cached: named by everything
    it depends on (the source, the command with its include and library folders, Pinocchio's
    and Python's versions)."""
    key = hashlib.sha256("\0".join([SOURCE.read_text(), *command, pin.__version__, sys.version]).encode()).hexdigest()[:16]
    folder = cache.folder("native") or Path(tempfile.mkdtemp(prefix="aerialmanip-native-"))
    return folder / f"batch_dynamics-{key}.so"


def build() -> Path:
    """The compiled library's path, building it first if it is not cached (docs/performance.md)."""
    probe = compile_command(Path("OUTPUT"))
    target = _library_path(probe)
    if target.is_file():
        return target
    partial = target.with_name(f"{target.stem}.{os.getpid()}.partial.so")
    command = compile_command(partial)
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=900)
    except (OSError, subprocess.TimeoutExpired) as error:
        raise Unavailable(f"the C++ compiler did not run ({error})") from None
    if done.returncode != 0:
        first = next((line for line in done.stderr.splitlines() if "error" in line), done.stderr.strip()[:200])
        partial.unlink(missing_ok=True)
        raise Unavailable(f"compiling {SOURCE.name} failed: {first.strip()}")
    os.replace(partial, target)  # atomic: concurrent builders (Dask workers) never see a half file
    return target


_LIBRARY = None
_FAILED: Unavailable | None = None  # why the build failed: not tried again in this process


def library() -> ctypes.PyDLL:
    """The loaded library (built on first use); raises :class:`Unavailable`."""
    global _LIBRARY, _FAILED
    if _LIBRARY is None:
        if os.environ.get("AERIALMANIP_NATIVE", "1") == "0":
            raise Unavailable("AERIALMANIP_NATIVE=0")
        if _FAILED is not None:
            raise _FAILED
        try:
            _LIBRARY = _declare(ctypes.PyDLL(str(build())))  # PyDLL: the address functions need the GIL
        except OSError as error:
            _FAILED = Unavailable(f"loading the compiled loop failed: {error}")
            raise _FAILED from None
        except Unavailable as why:  # a failing compile costs seconds: once per process is enough
            _FAILED = why
            raise
    return _LIBRARY


def _declare(loaded: ctypes.PyDLL) -> ctypes.PyDLL:
    """The C signatures of batch_dynamics.cpp's functions, for ctypes."""
    long, int_ = ctypes.c_long, ctypes.c_int
    signatures = {
        "am_model_address": (_P, [ctypes.py_object]),
        "am_data_address": (_P, [ctypes.py_object]),
        "am_inertia_numbers": (long, []),
        "am_read_inertias": (None, [long, _P, _P]),
        "am_write_inertias": (None, [_P, _P]),
        "am_same_but_inertias": (int_, [_P, _P]),
        "am_aba": (int_, [long, int_, _P, _P, long, _P, _P, _P, _P, _P, _P]),
        "am_arm_gravity": (int_, [long, int_, _P, _P, long, long, _P, _P, _P]),
        "am_aba_packed": (int_, [_P]),
        "am_arm_gravity_packed": (int_, [_P]),
    }
    for name, (result, arguments) in signatures.items():
        function = getattr(loaded, name)
        function.restype, function.argtypes = result, arguments
    return loaded


class BatchDynamics:
    """The compiled loop for the lanes of one batch: one robot, lanes differing in inertias.

    ``set_lanes(models)`` names each column's plant model (``pin.Model`` objects: the robot's
    model with payloads added to link inertias; anything else is refused); ``aba`` and
    ``gravity`` then make calls that fill column-major arrays: Q of nq x n, V, TAU, A, G of
    nv x n (SI: m, rad; m/s, rad/s; N, N m; m/s^2, rad/s^2), with at most the ``threads``
    it was made with.  A call is made once and called every step (its arguments are bound,
    checked and converted once); make it again after ``set_lanes``,
    and after an ``update_lanes`` that returns True.
    """

    def __init__(self, nominal: pin.Model, threads: int):
        self.lib = library()
        self.nominal = nominal
        self.threads = max(1, int(threads))
        self.inertia_numbers = self.lib.am_inertia_numbers()
        # a copy of the robot and a workspace per thread; the copies take each lane's inertias
        self._thread_models = [nominal.copy() for _ in range(self.threads)]
        self._datas = [nominal.createData() for _ in range(self.threads)]
        self._model_addresses = (_P * self.threads)(*(self._address(m, "model") for m in self._thread_models))
        self._data_addresses = (_P * self.threads)(*(self._address(d, "data") for d in self._datas))
        self._nominal_address = self._address(nominal, "model")
        self._arm_gravity_workspaces(nominal)
        self._checked: dict[int, tuple] = {}  # id -> (model, address): the robot's but for inertias
        self.set_lanes([nominal])

    def _arm_gravity_workspaces(self, nominal: pin.Model) -> None:
        """Per thread, the robot with its free flyer locked (the arm alone, on a fixed base)
        and its Data, for :meth:`gravity`; none for a robot that is not a free flyer with an arm."""
        self._arms = None
        if nominal.njoints < 3 or nominal.joints[1].shortname() != "JointModelFreeFlyer" or nominal.parents[1] != 0:
            return
        arm = pin.buildReducedModel(nominal, [1], pin.neutral(nominal))
        self._arms = [arm.copy() for _ in range(self.threads)]  # each thread sets its copy's gravity
        self._arm_datas = [arm.createData() for _ in range(self.threads)]
        self._arm_addresses = (_P * self.threads)(*(self._address(m, "model") for m in self._arms))
        self._arm_data_addresses = (_P * self.threads)(*(self._address(d, "data") for d in self._arm_datas))
        self._gravity_W = np.array(nominal.gravity.linear, dtype=float)

    @property
    def arm_gravity(self) -> bool:
        """True when :meth:`gravity` can serve this robot (a free flyer carrying an arm)."""
        return self._arms is not None

    def _address(self, obj, kind: str) -> int:
        address = getattr(self.lib, f"am_{kind}_address")(obj)
        if not address:
            raise Unavailable(f"the compiled loop cannot see Pinocchio's {kind} objects (another Pinocchio build?)")
        return address

    def set_lanes(self, models) -> None:
        """Column k's plant model is ``models[k]``: ValueError unless it is the robot's model
        but for its inertias (checked once per model object; payloads change inertias only)."""
        models = list(models)
        if not models:
            raise ValueError("batch dynamics: no lanes")
        n, joints = len(models), self.nominal.njoints
        self._lane_models = models
        self._every = np.zeros((n, joints, self.inertia_numbers))  # every lane's inertias
        self._table = np.zeros(n * joints * self.inertia_numbers)  # those of the varying joints, lane-major
        self._varying = np.zeros(joints, dtype=np.int64)
        self.varying = self._varying[:0]
        self.lanes = n
        self.update_lanes(range(n))

    def update_lanes(self, columns) -> bool:
        """Read the inertias of the models of ``columns`` again (after a pick-up changed them).
        True when the number of joints whose inertias differ between lanes changed: the calls
        made by :meth:`aba` before must then be made again."""
        columns = list(columns)
        addresses = (_P * len(columns))(*(self._checked_address(j, self._lane_models[j]) for j in columns))
        fresh = np.zeros((len(columns), self.nominal.njoints, self.inertia_numbers))
        self.lib.am_read_inertias(len(columns), addresses, fresh.ctypes.data)
        self._every[columns] = fresh
        every = self._every
        # the joints whose inertias differ between lanes are written per lane (the table); the
        # others, the same in every lane, once into the threads' copies
        for address in self._model_addresses:
            self.lib.am_write_inertias(address, every[0].ctypes.data)
        varying = np.flatnonzero((every != every[:1]).any(axis=(0, 2)))
        changed = varying.size != self.varying.size
        self._varying[:varying.size] = varying
        self.varying = self._varying[:varying.size]
        self._table[:every.shape[0] * varying.size * self.inertia_numbers] = every[:, varying].ravel()
        return changed

    def _checked_address(self, k: int, model: pin.Model) -> int:
        known = self._checked.get(id(model))
        if known is None:
            address = self._address(model, "model")
            if not self.lib.am_same_but_inertias(self._nominal_address, address):
                raise ValueError(f"batch dynamics: lane {k}'s model is not robot '{self.nominal.name}' "
                                 "with other inertias (another tree, placement or limit)")
            known = self._checked[id(model)] = (model, address)  # the model kept: its id stays its own
        return known[1]

    def aba(self, threads: int, Q, V, TAU, A):
        """A call (no arguments) that sets A[:, k] = pin.aba(models[k], Q[:, k], V[:, k], TAU[:, k])
        for the lanes set now (WORLD convention, as abaInParallel).  It holds the arrays'
        addresses: make it again when they or the lanes change."""
        function, n, nq, nv = self.lib.am_aba, self.lanes, self.nominal.nq, self.nominal.nv
        arguments = (n, min(threads, self.threads), self._model_addresses, self._data_addresses, self.varying.size,
                     self._varying.ctypes.data, self._table.ctypes.data, *_addresses(Q, V, TAU, A, rows=(nq, nv, nv, nv), n=n))

        def call() -> None:
            if function(*arguments):
                raise ValueError("batch aba: the threads' workspaces are missing or a joint index is out of range")
        return call

    # -- the packed form: a compiled step loop calls the plant through function pointers ----------
    @property
    def function_addresses(self) -> np.ndarray:
        """(2,) int64: the addresses of ``am_aba_packed`` and ``am_arm_gravity_packed``, each
        taking one argument block (:meth:`aba_block`, :meth:`gravity_block`)."""
        cast = ctypes.cast
        return np.array([cast(self.lib.am_aba_packed, _P).value, cast(self.lib.am_arm_gravity_packed, _P).value],
                        dtype=np.int64)

    def aba_block(self, threads: int, Q, V, TAU, A, local: bool = False) -> np.ndarray:
        """The argument block of :meth:`aba`'s call (int64 words: counts and addresses), for
        ``am_aba_packed``; ``local``: Pinocchio's LOCAL convention (``pin.aba``'s default; WORLD
        otherwise).  It holds the addresses of the arrays and of this object's workspaces:
        keep both alive, and make it again after ``set_lanes`` or an ``update_lanes`` that returns True."""
        nq, nv, n = self.nominal.nq, self.nominal.nv, self.lanes
        words = [n, min(threads, self.threads), ctypes.addressof(self._model_addresses),
                 ctypes.addressof(self._data_addresses), self.varying.size, self._varying.ctypes.data,
                 self._table.ctypes.data, *_addresses(Q, V, TAU, A, rows=(nq, nv, nv, nv), n=n), int(local)]
        return np.array(words, dtype=np.int64)

    def gravity_block(self, threads: int, count: int, Q, G) -> np.ndarray:
        """The argument block of :meth:`gravity`'s call, for ``am_arm_gravity_packed``."""
        if not self.arm_gravity:
            raise ValueError(f"batch gravity: robot '{self.nominal.name}' is not a free flyer carrying an arm")
        nq, nv = self.nominal.nq, self.nominal.nv
        words = [count, min(threads, self.threads), ctypes.addressof(self._arm_addresses),
                 ctypes.addressof(self._arm_data_addresses), nq, nv, self._gravity_W.ctypes.data,
                 *_addresses(Q, G, rows=(nq, nv), n=count)]
        return np.array(words, dtype=np.int64)

    def gravity(self, threads: int, count: int, Q, G):
        """A call (no arguments) that sets the arm rows G[6:, k] of g(Q[:, k]) on the nominal
        model for k < count (rows 0-5 are not written).  Pinocchio's computeGeneralizedGravity
        on the arm alone with the gravity seen from the base: the whole robot's numbers bit for
        bit, for a third less work.  It holds the arrays' addresses."""
        if not self.arm_gravity:
            raise ValueError(f"batch gravity: robot '{self.nominal.name}' is not a free flyer carrying an arm")
        function, nq, nv = self.lib.am_arm_gravity, self.nominal.nq, self.nominal.nv
        arguments = (count, min(threads, self.threads), self._arm_addresses, self._arm_data_addresses, nq, nv,
                     self._gravity_W.ctypes.data, *_addresses(Q, G, rows=(nq, nv), n=count))

        def call() -> None:
            if function(*arguments):
                raise ValueError("batch gravity: the threads' workspaces are missing or of another size")
        return call


def _addresses(*arrays, rows, n) -> list[int]:
    """The data addresses of contiguous float64 arrays holding at least rows x n numbers."""
    found = []
    for array, size in zip(arrays, rows):
        if array.dtype != np.float64 or not (array.flags.c_contiguous or array.flags.f_contiguous) or array.size < size * n:
            raise ValueError(f"batch dynamics: an array of {array.size} {array.dtype} (contiguous: "
                             f"{array.flags.c_contiguous or array.flags.f_contiguous}) cannot hold {size} x {n} floats")
        found.append(array.ctypes.data)
    return found


def self_check(dynamics: BatchDynamics, threads: int, seed: int = 0) -> None:
    """Raise :class:`Unavailable` unless the loop equals pin.abaInParallel and
    pin.rneaInParallel bit for bit on random states of the nominal model and a heavier copy."""
    model = dynamics.nominal
    heavier = model.copy()
    last = model.njoints - 1
    heavier.inertias[last] = heavier.inertias[last] + pin.Inertia.FromSphere(0.137, 0.02)
    rng = np.random.default_rng(seed)
    n = 8
    Q = np.asfortranarray(np.stack([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
                                    for _ in range(n)], axis=1))
    V, TAU = (np.asfortranarray(rng.normal(size=(model.nv, n))) for _ in range(2))
    models = [model if k % 2 else heavier for k in range(n)]
    expected = np.zeros((model.nv, n), order="F")
    for k, m in enumerate(models):
        pin.abaInParallel(1, pin.ModelPool(m, 1), Q[:, k:k + 1], V[:, k:k + 1], TAU[:, k:k + 1], expected[:, k:k + 1])
    zeros = np.zeros((model.nv, n), order="F")
    g_expected = zeros.copy(order="F")
    pin.rneaInParallel(1, pin.ModelPool(model, 1), Q, zeros, zeros, g_expected)
    got, g_got = zeros.copy(order="F"), zeros.copy(order="F")
    dynamics.set_lanes(models)
    dynamics.aba(threads, Q, V, TAU, got)()
    if dynamics.arm_gravity:
        dynamics.gravity(threads, n, Q, g_got)()
    else:
        g_got = g_expected
    if not (np.array_equal(got, expected) and np.array_equal(g_got[6:], g_expected[6:])):
        raise Unavailable("the compiled loop disagrees with pin.abaInParallel (another Pinocchio build?)")


_NOTICED: set = set()


def batch_dynamics(nominal: pin.Model, threads: int) -> BatchDynamics | None:
    """The checked compiled loop for a robot, or None (one notice line on stderr, once per
    reason) where it cannot be had: the caller then uses pin.abaInParallel."""
    try:
        dynamics = BatchDynamics(nominal, threads)
        self_check(dynamics, threads)
        return dynamics
    except Unavailable as why:
        if str(why) not in _NOTICED and str(why) != "AERIALMANIP_NATIVE=0":
            _NOTICED.add(str(why))
            print(f"aerialmanip: notice: compiled plant unavailable, runs step through the stack contract ({why})",
                  file=sys.stderr)
        return None
