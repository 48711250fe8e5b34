"""The package's folder in the user's cache: compiled kernels, URDF readings.

``$AERIALMANIP_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/aerialmanip`` (default
``~/.cache/aerialmanip``), one subfolder per kind (``numba``, ``urdf``); where that is not writable, a folder in the system's
temporary directory; where nothing is writable, None (nothing is cached).  Light:
no numba, no yourdfpy (layer: next to ``errors``).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
import tempfile
from pathlib import Path

_notices: list[str] = []


def writable(folder: Path) -> bool:
    """True when ``folder`` exists (it is made) and a file can be written in it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder):
            pass
        return True
    except OSError:
        return False


def preferred(name: str) -> Path:
    """Where ``name``'s cache belongs (module doc), writable or not."""
    root = os.environ.get("AERIALMANIP_CACHE_DIR")
    if not root:
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "aerialmanip"
    return Path(root) / name


def fallback(name: str) -> Path:
    """The temporary directory's stand-in for ``name``'s cache."""
    user = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"aerialmanip-{name}-{user}"


def folder(name: str) -> Path | None:
    """``name``'s cache folder, silently: the preferred one, else the fallback, else None."""
    for candidate in (preferred(name), fallback(name)):
        if writable(candidate):
            return candidate
    return None



def notice(text: str) -> None:
    """A line for the user about the cache, ``aerialmanip: notice: ...``, kept until the
    command line takes it (:func:`take_notices`) or, in a script, printed on stderr when
    the process exits.  Kept, not printed at once: the folder is chosen when the package
    is imported, before the command line knows whether its command will fail, and a
    one-line error must stay one line."""
    line = f"aerialmanip: notice: {text}"
    if line not in _notices:
        _notices.append(line)


def take_notices() -> list[str]:
    """The notices given so far (each once), no longer kept."""
    lines = list(_notices)
    _notices.clear()
    return lines


@atexit.register
def _print_notices() -> None:
    with contextlib.suppress(OSError, ValueError):  # stderr closed: nobody to tell
        for line in take_notices():
            print(line, file=sys.stderr)
