"""The CablePlatform FMU, binary or source-only, FMI 2.0 or FMI 3.0: its ``sources/`` folder
(the committed C files, flat, and the ones generated from the table), the model description,
the compiled binary, the zip.

One table, one physics and one version-free glue (``glue.c``) serve both interface versions:
``fmi2.c`` makes the FMI 2.0 FMU, ``fmi3.c`` the FMI 3.0 one (each Model Exchange and
Co-Simulation in one binary).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from cosim.engine.archive import write_zip
from fmus.build.codegen import render_header, render_tables
from fmus.build.compiler import (
    CFLAGS,
    compile_shared,
    fmi_include_dir,
    platform_folder,
    shared_library_suffix,
)
from fmus.build.description import (
    render_build_description,
    render_model_description,
    render_model_description_3,
)
from fmus.build.sources import (
    GENERATED_HEADER,
    GENERATED_SOURCE,
    c_sources,
    check_fmi_version,
    digest,
    fmu_files,
    fmu_inputs,
)
from fmus.table import Table, load_table


def generate_sources(table: Table, dest: Path, fmi_version: int = 2) -> None:
    """Write the C sources (committed and generated) and the model description into ``dest``
    (for FMI 3.0 also ``buildDescription.xml``)."""
    dest.mkdir(parents=True, exist_ok=True)
    files = fmu_files(fmi_version)
    if len({p.name for p in files}) != len(files):  # sources/ is flat
        raise ValueError(f"two of the FMU's C files share a name: {[p.name for p in files]}")
    for path in files:
        shutil.copy2(path, dest / path.name)
    (dest / GENERATED_HEADER).write_text(render_header(table))
    (dest / GENERATED_SOURCE).write_text(render_tables(table))
    if fmi_version == 3:
        (dest / "modelDescription.xml").write_text(render_model_description_3(table))
        (dest / "buildDescription.xml").write_text(render_build_description(table))
    else:
        (dest / "modelDescription.xml").write_text(render_model_description(table))


def compile_binary(src: Path, out: Path, cc: str | None = None,
                   extra_flags: tuple[str, ...] = (), fmi_version: int = 2) -> None:
    """Compile the FMU's sources in ``src`` into its shared library ``out``."""
    compile_shared(out, [src / f for f in c_sources(fmi_version)],
                   [src, fmi_include_dir(fmi_version)], "the CablePlatform FMU", cc=cc,
                   extra_flags=extra_flags)


def _zip(folder: Path, fmu: Path) -> None:
    """Zip the files under ``folder`` into ``fmu``, atomically: readers (another process that
    builds or loads the same FMU) never see a half-written archive."""
    write_zip(fmu, [(path.relative_to(folder).as_posix(), path)
                    for path in sorted(folder.rglob("*")) if path.is_file()])


def source_digest(max_nodes: int | None, extra_flags: tuple[str, ...] = (),
                  fmi_version: int = 2) -> str:
    """Hash of everything that goes into the FMU (used to rebuild only when stale)."""
    return digest(fmu_inputs(), max_nodes, extra_flags, CFLAGS, fmi_version)


def build_fmu(out_dir: Path, max_nodes: int | None = None, source_only: bool = False,
              extra_flags: tuple[str, ...] = (), name: str | None = None,
              fmi_version: int = 2) -> Path:
    """Build the FMU into ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : Path
        Destination folder (created when missing).
    max_nodes : int, optional
        Node slots per cable compiled in (default: the table's 50). A smaller value gives a
        smaller Model Exchange state vector; the physics is the same.
    source_only : bool
        Write a source FMU (no binary; compile it with ``fmpy compile``).
    extra_flags : tuple of str
        Extra compiler flags (e.g. sanitizers).
    name : str, optional
        File name of the FMU (default ``CablePlatform.fmu``).
    fmi_version : {2, 3}
        FMI 2.0 or FMI 3.0 (same model, table and glue; ``fmi2.c`` or ``fmi3.c``).
    """
    check_fmi_version(fmi_version)
    table = load_table(max_nodes)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ident = table.model["identifier"]
    fmu = out_dir / (name or f"{ident}.fmu")
    with tempfile.TemporaryDirectory(prefix="cablecam-fmu-") as tmp:
        root = Path(tmp) / "fmu"
        generate_sources(table, root / "sources", fmi_version)
        shutil.move(root / "sources" / "modelDescription.xml", root / "modelDescription.xml")
        if not source_only:
            binaries = root / "binaries" / platform_folder(fmi_version)
            binaries.mkdir(parents=True)
            compile_binary(root / "sources", binaries / f"{ident}{shared_library_suffix()}",
                           extra_flags=extra_flags, fmi_version=fmi_version)
        _zip(root, fmu)
    return fmu


if __name__ == "__main__":  # pragma: no cover - convenience: python -m fmus.build.fmu [dir]
    print(build_fmu(Path(sys.argv[1] if len(sys.argv) > 1 else "build")))
