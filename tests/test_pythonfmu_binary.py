"""pythonfmu's binaries reset their Python state a second time at process exit, in freed memory
(cosim/engine/pythonfmu_binary.py): the FMUs we build have that reset patched out.

The heap corruption it causes shows only sometimes (``corrupted double-linked list`` from the
subprocess of test_fmu_factory's late-build test, once in a full run); valgrind sees the access
to freed memory in every run of an unpatched FMU, which makes the regression test here.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.engine.pythonfmu_binary import patch_exit_reset, patch_fmu
from fmus import harness
from tests.fmu_factory import gain_fmu, mass_spring_fmu

# The library each exporter copies into its FMUs (as binaries/<platform>/<model>.so).
_INSTALLED = {
    "pythonfmu": "resources/binaries/linux64/libpythonfmu-export.so",
    "pythonfmu3": "resources/binaries/x86_64-linux/libpythonfmu-export.so",
}

pytestmark = pytest.mark.skipif(sys.platform != "linux" or struct.calcsize("P") != 8,
                                reason="the exporters' Linux x86_64 binaries")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """The factory's FMUs (as the other tests build them) by exporter."""
    out = tmp_path_factory.mktemp("patched_fmus")
    return {"pythonfmu": gain_fmu(out, name="ExitGain"),
            "pythonfmu3": mass_spring_fmu(out, fmi_version=3, name="ExitMassSpring")}


def _installed_path(exporter: str) -> Path:
    return Path(importlib.metadata.distribution(exporter).locate_file(exporter),
                _INSTALLED[exporter])


def _installed(exporter: str) -> bytes:
    return _installed_path(exporter).read_bytes()


def _binary(fmu: Path) -> tuple[str, bytes]:
    with zipfile.ZipFile(fmu) as archive:
        name, = (n for n in archive.namelist() if n.startswith("binaries/") and n.endswith(".so"))
        return name, archive.read(name)


def _relocations(image: bytes, start: int, count: int) -> list[int]:
    """The addends of the RELATIVE relocations of ``count`` .fini_array slots from ``start``."""
    shoff, = struct.unpack_from("<Q", image, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", image, 0x3A)
    found = {}
    for i in range(shnum):
        _, kind, _, _, offset, size, _, _, _, entsize = struct.unpack_from(
            "<IIQQQQIIQQ", image, shoff + i * shentsize)
        if kind == 4:  # SHT_RELA
            for at in range(offset, offset + size, entsize):
                r_offset, r_info, addend = struct.unpack_from("<QQq", image, at)
                if start <= r_offset < start + 8 * count and r_info & 0xFFFFFFFF == 8:
                    found[r_offset] = addend
    return [found[start + 8 * k] for k in range(count)]


@pytest.mark.parametrize("exporter", ["pythonfmu", "pythonfmu3"])
def test_the_installed_exporters_have_the_second_reset(exporter):
    """The pattern the patch removes: the installed library's destructor function
    (``onLibraryUnload``) in ``.fini_array``, which the patched copy replaces by ``_fini``
    and nothing else (8 bytes of one relocation, 8 of the slot's stored value at most)."""
    image = _installed(exporter)
    patched = patch_exit_reset(image)
    assert patched is not None, f"{exporter} {importlib.metadata.version(exporter)} changed"
    assert len(patched) == len(image)
    assert sum(a != b for a, b in zip(image, patched, strict=True)) <= 16
    assert patch_exit_reset(patched) is None  # idempotent: nothing left to patch
    if shutil.which("nm") is not None:  # the symbols by binutils, independently
        listing = subprocess.run(["nm", str(_installed_path(exporter))], capture_output=True,
                                 text=True, check=True).stdout
        table = {m[2]: int(m[0], 16) for m in re.findall(r"(\w+) (\w) (\S+)", listing)}
        start = table["__do_global_dtors_aux_fini_array_entry"]
        assert _relocations(image, start, 2) == [
            table["__do_global_dtors_aux"], table["_ZN12_GLOBAL__N_115onLibraryUnloadEv"]]
        assert _relocations(patched, start, 2) == [table["__do_global_dtors_aux"],
                                                   table["_fini"]]


def test_patch_leaves_other_files_alone(tmp_path):
    """Not an ELF image, or an ELF one without the pattern: unchanged, the archive not
    rewritten."""
    assert patch_exit_reset(b"MZ\x90\x00") is None
    assert patch_exit_reset(Path(sys.executable).resolve().read_bytes()) is None
    fmu = tmp_path / "plain.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("binaries/linux64/plain.so", b"\x7fELF not really")
        archive.writestr("modelDescription.xml", "<fmiModelDescription/>")
    before = fmu.read_bytes()
    assert patch_fmu(fmu) == []
    assert fmu.read_bytes() == before


def test_patched_archive_keeps_its_members_and_mode(tmp_path):
    """Only the binary changes: the other members, their order and the file's mode stay."""
    fmu = tmp_path / "Lib.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("modelDescription.xml", "<fmiModelDescription/>")
        archive.writestr("binaries/linux64/Lib.so", _installed("pythonfmu"))
        archive.writestr("resources/Lib.py", "x = 1\n")
    fmu.chmod(0o644)
    assert patch_fmu(fmu) == ["binaries/linux64/Lib.so"]
    assert fmu.stat().st_mode & 0o777 == 0o644
    with zipfile.ZipFile(fmu) as archive:
        assert archive.namelist() == ["modelDescription.xml", "binaries/linux64/Lib.so",
                                      "resources/Lib.py"]
        assert archive.read("resources/Lib.py") == b"x = 1\n"
        assert archive.read("binaries/linux64/Lib.so") == patch_exit_reset(_installed("pythonfmu"))
        assert archive.getinfo("resources/Lib.py").compress_type == zipfile.ZIP_DEFLATED
    assert patch_fmu(fmu) == []


@pytest.mark.parametrize("exporter", ["pythonfmu", "pythonfmu3"])
def test_built_fmus_are_patched(fmus, exporter):
    """Every FMU the factory builds (and cosim.engine.fmu_export, by the same call) carries the
    patched binary: nothing left to patch, and otherwise the exporter's library."""
    name, image = _binary(fmus[exporter])
    assert patch_exit_reset(image) is None, f"{name} still resets its state at exit"
    assert image == patch_exit_reset(_installed(exporter)), name


_SIMULATE = """
import sys
from fmpy import simulate_fmu
for path in sys.argv[1:]:
    simulate_fmu(path, stop_time=0.1, output_interval=0.01)
"""


def _memcheck(tmp_path: Path, label: str, *fmus: Path) -> list[str]:
    """valgrind memcheck of a Python process that simulates ``fmus`` with fmpy and exits: the
    errors whose stack runs through the libraries' exit-time destructors."""
    log = tmp_path / f"{label}.valgrind"
    run = subprocess.run(["valgrind", "--num-callers=12", f"--log-file={log}", sys.executable,
                          "-c", _SIMULATE, *map(str, fmus)],
                         env={**_clean_env(), "PYTHONMALLOC": "malloc"}, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    blocks = re.split(r"\n==\d+== \n", log.read_text())
    return [b for b in blocks if re.search(r"==\d+== (Invalid|Mismatched)", b)
            and ("finalizePythonInterpreter" in b or "_dl_fini" in b)]


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "PYTHONMALLOC"))}


def _unpatched_copy(fmu: Path, exporter: str, out: Path) -> Path:
    """``fmu`` with the exporter's library as it is installed (what an unpatched build has)."""
    name, _ = _binary(fmu)
    copy = out / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(copy, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, _installed(exporter) if info.filename == name else src.read(info))
    return copy


@pytest.mark.slow
@pytest.mark.skipif(not harness.valgrind_available(), reason="valgrind is not installed")
def test_valgrind_no_access_to_freed_memory_at_exit(fmus, tmp_path):
    """An FMU of each exporter simulated by fmpy in a process that then exits: no invalid
    access from the libraries' destructors (an unpatched FMU has one in every run: the
    control, which shows the check sees it)."""
    assert _memcheck(tmp_path, "patched", fmus["pythonfmu"], fmus["pythonfmu3"]) == []
    (tmp_path / "unpatched").mkdir()
    unpatched = _unpatched_copy(fmus["pythonfmu"], "pythonfmu", tmp_path / "unpatched")
    found = _memcheck(tmp_path, "unpatched", unpatched)
    assert found and "finalizePythonInterpreter" in found[0], found
