"""numba, configured once: where compiled kernels are cached, and the decorator they use.

Every control law of the package is one ``@kernel`` function: a pure function of
numbers (parameters, state, inputs -> outputs).  numba compiles it on first use and
caches the machine code in the user's cache directory, so later runs start warm:

* ``$AERIALMANIP_CACHE_DIR/numba`` if set, else ``$XDG_CACHE_HOME/aerialmanip/numba``
  (default ``~/.cache/aerialmanip/numba``; :mod:`aerialmanip.cache`);
* where that is not writable, a folder in the system's temporary directory, with
  one notice line on stderr (after the command; none after a one-line error);
* where nothing is writable, no cache (every run compiles: docs/performance.md), with one notice.

Import this module before numba is imported elsewhere, so that numba reads the
cache directory from the environment.  Layer: next to ``frames`` (imported by the
modules holding kernels: observers, control, actuation, stack).
"""

from __future__ import annotations

import os
from pathlib import Path

from . import cache


def _cache_dir() -> Path | None:
    """The cache folder to use (module doc), with one notice line when it is not the preferred one."""
    wanted = cache.preferred("numba")
    if cache.writable(wanted):
        return wanted
    stand_in = cache.fallback("numba")
    if cache.writable(stand_in):
        cache.notice(f"{wanted} is not writable; caching compiled kernels in {stand_in}")
        return stand_in
    cache.notice(f"no writable cache folder ({wanted}); kernels are compiled at every run")
    return None


CACHE_DIR = _cache_dir()
if CACHE_DIR is not None:
    os.environ.setdefault("NUMBA_CACHE_DIR", str(CACHE_DIR))

import numba  # noqa: E402  (after the cache folder is set)

if CACHE_DIR is not None and numba.config.CACHE_DIR != os.environ["NUMBA_CACHE_DIR"]:
    numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]  # numba was imported before us

kernel = numba.njit(cache=CACHE_DIR is not None, nogil=True, error_model="numpy")
"""The decorator of every compiled law: nopython, cached, GIL released, IEEE division
(x / 0 gives inf or nan as in numpy, instead of raising)."""


def disabled() -> bool:
    """True when numba's JIT is off (``NUMBA_DISABLE_JIT=1``): kernels run as Python."""
    return bool(numba.config.DISABLE_JIT)


def _call_packed_intrinsic():
    """``call_packed(function, block) -> int32``: from compiled code, call the C function at
    address ``function`` (int64) with one argument, the address ``block`` (int64) of its packed
    argument words, e.g. :mod:`aerialmanip.native`'s plant.  Both addresses are run-time
    values, so the kernels calling it stay cacheable (a ctypes function object would be
    frozen into the machine code as a constant)."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def call_packed(typingctx, function, block):
        signature = types.int32(types.int64, types.int64)

        def codegen(context, builder, sig, args):
            words = ir.IntType(64).as_pointer()
            pointer = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(32), [words]).as_pointer())
            return builder.call(pointer, [builder.inttoptr(args[1], words)])

        return signature, codegen

    return call_packed


call_packed = _call_packed_intrinsic()


@kernel
def call_packed_now(function, block):
    """:func:`call_packed` from Python (tests, one-off calls); returns the C function's int."""
    return call_packed(function, block)
