"""Intel TBB for Ecos: ecospy's engine (``libecosc.so``) links against ``libtbb.so.12``, which a
fresh machine may not have. The ``tbb`` package from PyPI ships it (in the environment's
``lib/``, outside the dynamic loader's search path); loading it first, under its soname, lets
``libecosc.so`` find it. A system copy (Debian's ``libtbb12``) is preferred when there is one.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
from pathlib import Path

from cosim.errors import EngineError

__all__ = ["SONAME", "TbbMissing", "load_tbb"]

SONAME = "libtbb.so.12"

_loaded: str | None = None


class TbbMissing(EngineError, ImportError):
    """Neither the system nor the ``tbb`` package provides ``libtbb.so.12``."""


def _system_tbb() -> str | None:
    """The soname when the dynamic loader finds it (system library, LD_LIBRARY_PATH)."""
    try:
        ctypes.CDLL(SONAME, mode=ctypes.RTLD_GLOBAL)
    except OSError:
        return None
    return SONAME


def _package_tbb() -> Path | None:
    """``libtbb.so.12`` of the installed ``tbb`` distribution (PyPI), if any."""
    try:
        files = importlib.metadata.distribution("tbb").files or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in files:
        if f.name == SONAME:
            path = Path(f.locate()).resolve()
            if path.is_file():
                return path
    return None


def load_tbb() -> str:
    """Make ``libtbb.so.12`` available to libraries loaded afterwards (call before importing
    ecospy) and return what was loaded: the soname (found by the system) or the path of the
    ``tbb`` package's copy.

    Raises
    ------
    TbbMissing
        Neither is there; the message says how to get it.
    """
    global _loaded
    if _loaded is None:
        found = _system_tbb()
        if found is None:
            path = _package_tbb()
            if path is None:
                raise TbbMissing(
                    f"Ecos (ecospy) needs Intel TBB's {SONAME}, found neither on the system nor "
                    "in the 'tbb' package: `pip install tbb` (part of cablecam's dev extra) or "
                    "`apt-get install libtbb12`")
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)  # its soname now satisfies ecospy
            found = str(path)
        _loaded = found
    return _loaded
