"""The project's FMUs: C sources, their variable table and the build.

``plant_fmu()`` returns the path of the CablePlatform FMU, building it on first use and again
whenever its sources change (the binary is never committed); ``plant_fmu(fmi_version=3)`` is the
same model as an FMI 3.0 FMU. ``statics_library()`` does the same
for ``libcablestatics``, the FMU's chain statics (``statics/``) as a shared library for
controllers, ``dynamics_library()`` for ``libcabledynamics``, the cables' inverse dynamics on
the FMU's own physics (``dynamics/cable_dynamics.c`` with ``physics/model.c``), and
``kernels_library()`` for ``libcablekernels`` (``kernels/kernels.c``: the loop elements'
per-step arithmetic).

The folders say what their C is: ``CablePlatform/`` the FMU glue (``glue.c``, ``fmi2.c``,
``fmi3.c``) and its variable table, ``physics/`` the plant's model (no FMI), ``statics/`` the
chains' statics (one file per layer), ``dynamics/`` the cables' inverse dynamics, ``kernels/``
the loop elements' arithmetic, ``harness/`` the C host; :mod:`fmus.build` builds them.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Callable
from pathlib import Path

from fmus.build.compiler import BuildError
from fmus.build.fmu import build_fmu, source_digest
from fmus.build.libraries import (
    build_dynamics_library,
    build_kernels_library,
    build_statics_library,
    dynamics_digest,
    dynamics_library_name,
    kernels_digest,
    kernels_library_name,
    statics_digest,
    statics_library_name,
)
from fmus.build.sources import check_fmi_version

__all__ = ["BuildError", "build_dir", "dynamics_library", "kernels_library", "plant_fmu",
           "plant_source_fmu", "statics_library"]


def build_dir() -> Path:
    """Where built FMUs live: ``$CABLECAM_BUILD_DIR``, else ``fmus/_build`` in the checkout when
    writable, else ``~/.cache/cablecam``."""
    env = os.environ.get("CABLECAM_BUILD_DIR")
    if env:
        return Path(env)
    local = Path(__file__).parent / "_build"
    try:
        local.mkdir(exist_ok=True)
        if os.access(local, os.W_OK):
            return local
    except OSError:
        pass
    return Path.home() / ".cache" / "cablecam"


def _cached(name: str, max_nodes: int | None, source_only: bool, rebuild: bool,
            extra_flags: tuple[str, ...] = (), fmi_version: int = 2) -> Path:
    out = build_dir()
    out.mkdir(parents=True, exist_ok=True)
    fmu = out / name
    stamp = out / (name + ".digest")
    digest = source_digest(max_nodes, extra_flags + (("source",) if source_only else ()),
                           fmi_version)
    with open(out / ".lock", "w") as lock:  # one builder at a time (tests, Dask workers)
        fcntl.flock(lock, fcntl.LOCK_EX)
        fresh = fmu.exists() and stamp.exists() and stamp.read_text() == digest
        if rebuild or not fresh:
            build_fmu(out, max_nodes=max_nodes, source_only=source_only, name=name,
                      extra_flags=extra_flags, fmi_version=fmi_version)
            stamp.write_text(digest)
    return fmu


def _version_suffix(fmi_version: int) -> str:
    return "_fmi3" if check_fmi_version(fmi_version) == 3 else ""


def plant_fmu(max_nodes: int | None = None, rebuild: bool = False,
              extra_flags: tuple[str, ...] = (), tag: str = "", fmi_version: int = 2) -> Path:
    """Path of the binary CablePlatform FMU, built when missing or stale.

    Parameters
    ----------
    max_nodes : int, optional
        Node slots per cable compiled in (default 50, the table's maximum). Smaller values give
        a variant with a smaller Model Exchange state vector (same physics), e.g. for CVode.
    rebuild : bool
        Build even when the cached FMU is up to date.
    extra_flags : tuple of str
        Extra C compiler flags (a sanitizer build, say); use with a distinct ``tag``.
    tag : str
        Suffix of the file name for variants.
    fmi_version : {2, 3}
        FMI 2.0 (default) or FMI 3.0: the same model, variables and binary behaviour
        (``CablePlatform_fmi3.fmu``).
    """
    suffix = (_version_suffix(fmi_version) + (f"_n{max_nodes}" if max_nodes is not None else "")
              + (f"_{tag}" if tag else ""))
    return _cached(f"CablePlatform{suffix}.fmu", max_nodes, False, rebuild, extra_flags,
                   fmi_version)


def plant_source_fmu(rebuild: bool = False, fmi_version: int = 2) -> Path:
    """Path of the source-only CablePlatform FMU (compile it anywhere with ``fmpy compile``),
    FMI 2.0 (default) or FMI 3.0 (``fmi_version=3``)."""
    return _cached(f"CablePlatform{_version_suffix(fmi_version)}-source.fmu", None, True,
                   rebuild, fmi_version=fmi_version)


def _library(name: str, digest: str, build: Callable[..., Path], rebuild: bool,
             extra_flags: tuple[str, ...], tag: str) -> Path:
    """A shared library in the build folder, built when missing, stale (its digest stamp) or
    asked for; ``tag`` goes into the file name (``libcablestatics_asan.so``)."""
    out = build_dir()
    out.mkdir(parents=True, exist_ok=True)
    if tag:
        stem, dot, suffix = name.partition(".")
        name = f"{stem}_{tag}{dot}{suffix}"
    lib = out / name
    stamp = out / (name + ".digest")
    with open(out / ".lock", "w") as lock:  # one builder at a time (tests, Dask workers)
        fcntl.flock(lock, fcntl.LOCK_EX)
        fresh = lib.exists() and stamp.exists() and stamp.read_text() == digest
        if rebuild or not fresh:
            build(lib, extra_flags=extra_flags)
            stamp.write_text(digest)
    return lib


def statics_library(rebuild: bool = False, extra_flags: tuple[str, ...] = (),
                    tag: str = "") -> Path:
    """Path of ``libcablestatics`` (the plant's chain statics), built when missing or stale.

    Parameters
    ----------
    rebuild : bool
        Build even when the cached library is up to date.
    extra_flags : tuple of str
        Extra C compiler flags (a sanitizer build, say); use with a distinct ``tag``.
    tag : str
        Suffix of the file name for variants (``libcablestatics_asan.so``).
    """
    return _library(statics_library_name(), statics_digest(extra_flags), build_statics_library,
                    rebuild, extra_flags, tag)


def dynamics_library(rebuild: bool = False, extra_flags: tuple[str, ...] = (),
                     tag: str = "") -> Path:
    """Path of ``libcabledynamics`` (the cables' inverse dynamics on the plant's own model.c),
    built when missing or stale; parameters as :func:`statics_library`."""
    return _library(dynamics_library_name(), dynamics_digest(extra_flags),
                    build_dynamics_library, rebuild, extra_flags, tag)


def kernels_library(rebuild: bool = False, extra_flags: tuple[str, ...] = (),
                    tag: str = "") -> Path:
    """Path of ``libcablekernels`` (the loop elements' per-step arithmetic: one pose's tension
    distribution, the observer's filters), built when missing or stale; parameters as
    :func:`statics_library`."""
    return _library(kernels_library_name(), kernels_digest(extra_flags), build_kernels_library,
                    rebuild, extra_flags, tag)
