"""The compiler driver: the system C compiler (``$CC``, else ``cc``) with the project's flags,
the FMI headers (fmpy's bundled copy) and this machine's platform names."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

from cosim.errors import CablecamError
from fmus.build.sources import check_fmi_version

# -pthread: the glue's instance registry is guarded by a mutex. -O3 -fno-math-errno: sqrt
# inline (no errno path) and more inlining, ~18 % off the plant's step in the closed loop with
# the same bits (IEEE operations unchanged: never -ffast-math, nor -march=native, which would
# bring FMA contraction and a machine-bound binary). -ffp-contract=off: no a*b+c fused into one
# rounding, as GCC does in ISO C mode anyway; clang fuses by default, so without it the same
# sources would give other bits with CC=clang.
CFLAGS = ("-std=c11", "-O3", "-fno-math-errno", "-ffp-contract=off", "-Wall", "-Wextra",
          "-Wpedantic", "-Werror", "-fvisibility=hidden", "-fPIC", "-pthread")


class BuildError(CablecamError, RuntimeError):
    """The FMU could not be built (compiler missing or failing)."""


def c_compiler(cc: str | None = None) -> str:
    """``cc``, else ``$CC``, else ``cc``, when it is on the PATH (else a BuildError)."""
    cc = cc or os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found: install gcc or set CC")
    return cc


def platform_folder(fmi_version: int = 2) -> str:
    """The binaries folder name of this machine, the folder fmpy loads the binary from: FMI
    2.0's ``fmpy.platform`` (linux64, darwin64, win64), FMI 3.0's ``fmpy.platform_tuple``
    (x86_64-linux, ...)."""
    import fmpy

    return fmpy.platform_tuple if check_fmi_version(fmi_version) == 3 else fmpy.platform


def shared_library_suffix() -> str:
    """``.so``, ``.dylib`` or ``.dll``: fmpy's ``fmpy.sharedLibraryExtension``."""
    import fmpy

    return fmpy.sharedLibraryExtension


def fmi_include_dir(fmi_version: int = 2) -> Path:
    """Folder holding ``fmi2Functions.h`` / ``fmi3Functions.h`` (fmpy ships the standard
    headers of both versions)."""
    import fmpy

    path = Path(fmpy.__file__).parent / "c-code"
    header = f"fmi{check_fmi_version(fmi_version)}Functions.h"
    if not (path / header).exists():
        raise BuildError(f"FMI {fmi_version}.0 headers ({header}) not found in {path}; is fmpy "
                         "installed?")
    return path



def compile_shared(out: Path, sources: Sequence[Path], include: Sequence[Path], what: str,
                   defines: Sequence[str] = (), cc: str | None = None,
                   extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile ``sources`` into the shared library ``out`` with the project's flags.

    Parameters
    ----------
    out : Path
        The library; written atomically (a process loading it never sees half a file).
    sources : sequence of Path
        The C files.
    include : sequence of Path
        Folders searched for headers (``-I``), in order.
    what : str
        What is built, for the error message ("the statics library").
    defines : sequence of str
        Preprocessor macros (``-D``), e.g. the one that exports a library's API (everything
        else stays hidden).
    cc : str, optional
        The compiler (default: :func:`c_compiler`).
    extra_flags : tuple of str
        Extra compiler flags (a sanitizer build, say).
    """
    cc = c_compiler(cc)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    cmd = [cc, *CFLAGS, *extra_flags, *(f"-D{d}" for d in defines), "-shared",
           *(f"-I{folder}" for folder in include), "-o", str(tmp), *map(str, sources), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BuildError(f"compiling {what} failed:\n" + " ".join(cmd) + "\n"
                         + proc.stdout + proc.stderr)
    os.replace(tmp, out)
    return out
