"""The shared libraries built from the FMU's own C for controllers and loop elements:
``libcablestatics`` (the chain statics), ``libcabledynamics`` (the cables' inverse dynamics on
the plant's physics) and ``libcablekernels`` (the loop elements' per-step arithmetic), with the
FMU's flags; each exports only its API (``cs_*``, ``cd_*``, ``pk_*``)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from fmus.build.codegen import render_header, render_tables
from fmus.build.compiler import CFLAGS, compile_shared, shared_library_suffix
from fmus.build.sources import (
    DYNAMICS_DIR,
    DYNAMICS_HEADERS,
    DYNAMICS_SOURCES,
    GENERATED_HEADER,
    GENERATED_SOURCE,
    KERNEL_DIR,
    KERNEL_HEADERS,
    KERNEL_SOURCES,
    PHYSICS_DIR,
    STATICS_DIR,
    STATICS_HEADERS,
    STATICS_SOURCES,
    digest,
)
from fmus.table import TABLE_PATH, load_table


def statics_library_name() -> str:
    """File name of the statics library on this machine: ``libcablestatics.so`` etc."""
    return "libcablestatics" + shared_library_suffix()


def dynamics_library_name() -> str:
    """File name of the cable-dynamics library on this machine: ``libcabledynamics.so`` etc."""
    return "libcabledynamics" + shared_library_suffix()


def kernels_library_name() -> str:
    """File name of the loop elements' kernels on this machine: ``libcablekernels.so`` etc."""
    return "libcablekernels" + shared_library_suffix()


def statics_digest(extra_flags: tuple[str, ...] = ()) -> str:
    """Hash of everything that goes into the statics library (rebuilt only when stale)."""
    return digest(STATICS_SOURCES + STATICS_HEADERS, extra_flags, CFLAGS)


def dynamics_digest(extra_flags: tuple[str, ...] = ()) -> str:
    """Hash of everything that goes into the cable-dynamics library (its C sources, the
    variable table and the code that generates from it)."""
    return digest(DYNAMICS_SOURCES + DYNAMICS_HEADERS + (TABLE_PATH,), extra_flags, CFLAGS)


def kernels_digest(extra_flags: tuple[str, ...] = ()) -> str:
    """Hash of everything that goes into the kernels library (rebuilt only when stale)."""
    return digest(KERNEL_SOURCES + KERNEL_HEADERS, extra_flags, CFLAGS)


def build_statics_library(out: Path, cc: str | None = None,
                          extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile the FMU's own chain statics (``statics/``) into the shared library ``out``;
    ``CS_SHARED_LIBRARY`` exports the ``cs_*`` functions."""
    return compile_shared(out, STATICS_SOURCES, [STATICS_DIR], "the statics library",
                          ["CS_SHARED_LIBRARY"], cc, extra_flags)


def build_dynamics_library(out: Path, cc: str | None = None,
                           extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile the cable-dynamics kernel (``dynamics/cable_dynamics.c``) with the FMU's physics
    (``physics/model.c``, ``statics/``) and the generated variable table (``variables.c``, all
    the table's node slots) into the shared library ``out``; ``CD_SHARED_LIBRARY`` exports the
    ``cd_*`` functions."""
    table = load_table()
    with tempfile.TemporaryDirectory(prefix="cablecam-dynamics-") as tmp:
        generated = Path(tmp)
        (generated / GENERATED_HEADER).write_text(render_header(table))
        (generated / GENERATED_SOURCE).write_text(render_tables(table))
        return compile_shared(out, [*DYNAMICS_SOURCES, generated / GENERATED_SOURCE],
                              [generated, DYNAMICS_DIR, PHYSICS_DIR, STATICS_DIR],
                              "the cable-dynamics library", ["CD_SHARED_LIBRARY"], cc,
                              extra_flags)


def build_kernels_library(out: Path, cc: str | None = None,
                          extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile ``kernels/kernels.c`` (the loop elements' per-step arithmetic) into the shared
    library ``out``; exports the ``pk_*`` functions."""
    return compile_shared(out, KERNEL_SOURCES, [KERNEL_DIR], "the kernels library",
                          ["PK_SHARED_LIBRARY"], cc, extra_flags)
