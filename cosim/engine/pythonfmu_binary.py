"""pythonfmu's binaries reset their Python state twice at process exit: patched out of our FMUs.

The binary of pythonfmu 0.7 (FMI 2.0) and of pythonfmu3 0.3 (FMI 3.0), copied into every FMU
they export, keeps its ``PyState`` (the worker thread that owns the interpreter when the host
is not Python) in a namespace-scope ``std::shared_ptr`` (``(anonymous namespace)::pyState``)
and resets it in a library destructor function as well (``onLibraryUnload`` in
``.fini_array``, calling ``finalizePythonInterpreter``). At process exit the C++ static
destructors run first (``exit`` runs the ``__cxa_atexit`` handlers, then ``_dl_fini`` the
``.fini_array`` entries): the shared_ptr's destructor releases the last reference and frees
the state's 128-byte control block (with no instance left: fmpy, our master and libcosim free
theirs). ``finalizePythonInterpreter`` then resets the destroyed shared_ptr, whose stale
pointer still names the freed block, and decrements its reference count in freed memory. What
that word holds then depends on the heap: when the block heads a free chunk in one of glibc's
bins it is the chunk's ``bk`` link, and a later unlink aborts with ``corrupted double-linked
list``; mostly it is the tcache key or the middle of a chunk merged with its free neighbour
(seen in gdb), and nothing shows. valgrind sees the
invalid access in every run (``Invalid read of size 4 ... finalizePythonInterpreter``, the
block "free'd" by ``__run_exit_handlers``).

:func:`patch_fmu` points that ``.fini_array`` slot (an ``R_X86_64_RELATIVE`` relocation whose
addend is ``onLibraryUnload``) at the library's empty ``_fini`` (``DT_FINI``) instead, in every
ELF binary of the FMU that has the pattern. The static destructor still releases the state,
once, at exit or unload, as before. (When the library is really unloaded by ``dlclose`` the
destructor function runs first and the static destructor finds a null pointer, which was
safe; but fmpy's ``dlclose`` does not unload pythonfmu's libraries, whose ``STB_GNU_UNIQUE``
symbols make them ``NODELETE``: they run their destructors at exit.) A binary without the
pattern (another platform, a pythonfmu that keeps the state elsewhere, one already patched) is
left as it is.
"""

from __future__ import annotations

import os
import stat
import struct
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PATCH_VERSION", "patch_exit_reset", "patch_fmu"]

# Part of the content hashes of built FMUs: a new patch rebuilds cached ones.
PATCH_VERSION = "pythonfmu-exit-reset-1"

_STATE = b"_ZN12_GLOBAL__N_17pyStateE"  # (anonymous namespace)::pyState, a shared_ptr object
_UNLOAD = b"_ZN12_GLOBAL__N_115onLibraryUnloadEv"  # (anonymous namespace)::onLibraryUnload()
_RELATIVE = {62: 8, 183: 1027}  # e_machine -> R_*_RELATIVE: x86_64, aarch64
_SHT_SYMTAB, _SHT_RELA, _SHT_DYNAMIC, _SHT_FINI_ARRAY = 2, 4, 6, 15
_STT_OBJECT, _STT_FUNC = 1, 2
_DT_FINI = 13


@dataclass(frozen=True)
class _Section:
    type: int
    addr: int
    offset: int
    size: int
    link: int
    entsize: int


def _sections(image: bytes) -> list[_Section]:
    shoff, = struct.unpack_from("<Q", image, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", image, 0x3A)
    sections = []
    for i in range(shnum):
        (_, sh_type, _, addr, offset, size, link, _, _, entsize) = struct.unpack_from(
            "<IIQQQQIIQQ", image, shoff + i * shentsize)
        sections.append(_Section(sh_type, addr, offset, size, link, entsize))
    return sections


def _symbols(image: bytes, sections: list[_Section]) -> dict[bytes, tuple[int, int, int]]:
    """name -> (type, value, size) of the wanted local symbols (the static symbol table)."""
    found: dict[bytes, tuple[int, int, int]] = {}
    for table in (s for s in sections if s.type == _SHT_SYMTAB):
        names = sections[table.link]
        for at in range(table.offset, table.offset + table.size, table.entsize or 24):
            st_name, st_info, _, _, value, size = struct.unpack_from("<IBBHQQ", image, at)
            start = names.offset + st_name
            name = image[start:image.index(b"\0", start)]
            if name in (_STATE, _UNLOAD):
                found[name] = (st_info & 0xF, value, size)
    return found


def _dt_fini(image: bytes, sections: list[_Section]) -> int | None:
    for dynamic in (s for s in sections if s.type == _SHT_DYNAMIC):
        for at in range(dynamic.offset, dynamic.offset + dynamic.size, 16):
            tag, value = struct.unpack_from("<qQ", image, at)
            if tag == _DT_FINI:
                return value
            if tag == 0:
                break
    return None


def patch_exit_reset(image: bytes) -> bytes | None:
    """The ELF shared library ``image`` with pythonfmu's second reset of its state at exit
    removed (its ``.fini_array`` slot pointed at the empty ``_fini``), or None when the image
    does not have that pattern (nothing to do)."""
    if image[:4] != b"\x7fELF" or image[4] != 2 or image[5] != 1:  # ELF64 little-endian
        return None
    machine, = struct.unpack_from("<H", image, 0x12)
    relative = _RELATIVE.get(machine)
    if relative is None:
        return None
    sections = _sections(image)
    symbols = _symbols(image, sections)
    state, unload = symbols.get(_STATE), symbols.get(_UNLOAD)
    if (state is None or unload is None or state[0] != _STT_OBJECT or state[2] != 16
            or unload[0] != _STT_FUNC):
        return None  # not the namespace-scope shared_ptr reset by a destructor function
    fini = _dt_fini(image, sections)
    arrays = [s for s in sections if s.type == _SHT_FINI_ARRAY]
    if fini is None or not arrays:
        return None
    patched = bytearray(image)
    count = 0
    for rela in (s for s in sections if s.type == _SHT_RELA):
        for at in range(rela.offset, rela.offset + rela.size, rela.entsize or 24):
            r_offset, r_info, addend = struct.unpack_from("<QQq", image, at)
            slot = next((a for a in arrays if a.addr <= r_offset < a.addr + a.size), None)
            if slot is None or r_info & 0xFFFFFFFF != relative or addend != unload[1]:
                continue
            struct.pack_into("<QQq", patched, at, r_offset, r_info, fini)
            in_file = slot.offset + (r_offset - slot.addr)
            if struct.unpack_from("<Q", image, in_file)[0] == unload[1]:
                struct.pack_into("<Q", patched, in_file, fini)
            count += 1
    return bytes(patched) if count else None


def patch_fmu(fmu: str | os.PathLike) -> list[str]:
    """Patch every binary of the FMU archive ``fmu`` in place (see the module's docstring);
    the archive members patched (none: the file is not rewritten)."""
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as archive:
        members = [(info, archive.read(info)) for info in archive.infolist()]
    changed = []
    for i, (info, data) in enumerate(members):
        if info.filename.startswith("binaries/") and not info.is_dir():
            patched = patch_exit_reset(data)
            if patched is not None:
                members[i] = (info, patched)
                changed.append(info.filename)
    if changed:
        handle, tmp = tempfile.mkstemp(prefix=f".{fmu.name}-", suffix=".zip", dir=fmu.parent)
        os.close(handle)
        try:
            os.chmod(tmp, stat.S_IMODE(fmu.stat().st_mode))  # mkstemp's file is private
            with zipfile.ZipFile(tmp, "w") as archive:
                for info, data in members:
                    archive.writestr(info, data)
            os.replace(tmp, fmu)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return changed
