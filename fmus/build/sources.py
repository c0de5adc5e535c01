"""Where the C sources are and which go into what: the FMU (physics, statics, glue, one FMI
version's entry points, the generated table), ``libcablestatics``, ``libcabledynamics`` and
``libcablekernels``; the digests that say when a build is stale.

Every C file name is unique across the folders: the FMU ships its sources flat in ``sources/``
(the FMI layout, which importers compile with ``-Isources``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from fmus.table import TABLE_PATH

PACKAGE_DIR = Path(__file__).resolve().parents[1]
FMU_DIR = PACKAGE_DIR / "CablePlatform"  # the FMU glue and its variable table
PHYSICS_DIR = PACKAGE_DIR / "physics"
STATICS_DIR = PACKAGE_DIR / "statics"
DYNAMICS_DIR = PACKAGE_DIR / "dynamics"
KERNEL_DIR = PACKAGE_DIR / "kernels"

FMI_VERSIONS = (2, 3)

# The plant's physics (no FMI): the FMU's and libcabledynamics' model.
PHYSICS_SOURCES = (PHYSICS_DIR / "model.c",)
PHYSICS_HEADERS = (PHYSICS_DIR / "model.h",)
# The chain statics, bottom-up by layer (statics_internal.h lists them): the FMU's
# initialization, and alone libcablestatics for controllers (cosim/robot/cable_statics.py).
STATICS_SOURCES = tuple(STATICS_DIR / f"statics_{layer}.c"
                        for layer in ("chain", "equilibrium", "family", "interval", "api"))
STATICS_HEADERS = (STATICS_DIR / "statics.h", STATICS_DIR / "statics_internal.h")
# The version-free FMU glue (state machine, checks, values, FMU states).
GLUE_SOURCES = (FMU_DIR / "glue.c",)
GLUE_HEADERS = (FMU_DIR / "glue.h",)
# The cables' inverse dynamics for controllers (cosim/robot/cable_dynamics.py): the FMU's own
# physics and statics with the kernel around them, and the generated variable table.
DYNAMICS_SOURCES = (DYNAMICS_DIR / "cable_dynamics.c", *PHYSICS_SOURCES, *STATICS_SOURCES)
DYNAMICS_HEADERS = (DYNAMICS_DIR / "cable_dynamics.h", *PHYSICS_HEADERS, *STATICS_HEADERS)
# The loop elements' per-step arithmetic (one pose's tension distribution, the observer's
# filters), as a shared library (cosim/robot/kernels.py).
KERNEL_SOURCES = (KERNEL_DIR / "kernels.c",)
KERNEL_HEADERS = (KERNEL_DIR / "kernels.h",)
# Generated from the table by fmus.build.codegen (into the build folder, never committed).
GENERATED_SOURCE = "variables.c"
GENERATED_HEADER = "variables.h"
# The Python that generates or compiles: a change to it rebuilds.
BUILD_CODE = (*sorted(Path(__file__).resolve().parent.glob("*.py")), PACKAGE_DIR / "table.py")


def check_fmi_version(fmi_version: int) -> int:
    """``fmi_version`` if it is one this FMU is built for (2 or 3), else a ValueError."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be 2 or 3 (FMI 2.0 or FMI 3.0), got {fmi_version!r}")
    return fmi_version


def fmu_files(fmi_version: int = 2) -> tuple[Path, ...]:
    """The committed C files of the FMU of one FMI version, sources then headers."""
    entry = FMU_DIR / f"fmi{check_fmi_version(fmi_version)}.c"
    return (*PHYSICS_SOURCES, *STATICS_SOURCES, *GLUE_SOURCES, entry, *PHYSICS_HEADERS,
            *STATICS_HEADERS, *GLUE_HEADERS)


def c_sources(fmi_version: int = 2) -> tuple[str, ...]:
    """Names of the C files compiled into the FMU of one FMI version (``variables.c`` is
    generated), as its ``sources/`` folder holds them."""
    return (*(p.name for p in fmu_files(fmi_version) if p.suffix == ".c"), GENERATED_SOURCE)


def digest(files: tuple[Path, ...], *settings: object) -> str:
    """Hash of ``files`` (name and content), the build code and ``settings`` (flags, options):
    a build whose stamp holds another digest is stale."""
    h = hashlib.sha256()
    for path in (*files, *BUILD_CODE):
        h.update(path.relative_to(PACKAGE_DIR).as_posix().encode() + path.read_bytes())
    h.update(repr(settings).encode())
    return h.hexdigest()


def fmu_inputs() -> tuple[Path, ...]:
    """Everything the FMU of either version is made from: its C files and the table."""
    return tuple(sorted({*fmu_files(2), *fmu_files(3), TABLE_PATH}))
