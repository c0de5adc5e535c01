"""What loading an FMU costs once per process, not once per instance: the parsed model
description, the archive's platforms and its extracted folder.

A sweep or the reproduce matrix builds hundreds of instances of one FMU in each worker; fmpy
parses the model description (the plant's has thousands of variables) and extracts the
archive for every one. Here each FMU file version (path, size, modification time) is parsed
once per process; it is extracted once per process when its model description allows several
instances in one process (``canBeInstantiatedOnlyOncePerProcess`` false: every instance then
loads the same shared library, as the standard permits), else once per instance as fmpy does.
A process's shared folders are removed when it exits (also a multiprocessing or Dask worker,
which skips ``atexit``); a forked child extracts its own.
"""

from __future__ import annotations

import os
import shutil
from multiprocessing import util
from pathlib import Path

from fmpy import extract, read_model_description, supported_platforms
from fmpy.model_description import ModelDescription

__all__ = ["UnzippedFmu", "model_description", "platforms", "unzip"]

_Key = tuple[str, int, int]
_descriptions: dict[_Key, ModelDescription] = {}
_platforms: dict[_Key, frozenset[str]] = {}
_folders: dict[tuple[_Key, int], str] = {}  # (file version, pid) -> extracted folder


def _key(path: Path) -> _Key:
    stat = path.stat()
    return str(path.resolve()), stat.st_size, stat.st_mtime_ns


def model_description(path: str | Path) -> ModelDescription:
    """fmpy's model description of the FMU at ``path``, parsed once per file version (treat
    it as read-only: every instance of the FMU shares it)."""
    key = _key(Path(path))
    if key not in _descriptions:
        _descriptions[key] = read_model_description(str(path))
    return _descriptions[key]


def platforms(path: str | Path) -> frozenset[str]:
    """The platforms the FMU at ``path`` has binaries (or sources) for."""
    key = _key(Path(path))
    if key not in _platforms:
        _platforms[key] = frozenset(supported_platforms(str(path)))
    return _platforms[key]


class UnzippedFmu(str):
    """An extracted FMU folder; ``shared`` when other instances use it too (its owner, this
    module, removes it at exit), else the instance's own to remove."""

    shared: bool

    def __new__(cls, folder: str, shared: bool) -> UnzippedFmu:
        out = super().__new__(cls, folder)
        out.shared = shared
        return out

    def release(self) -> None:
        """Remove the folder if it is the instance's own."""
        if not self.shared:
            shutil.rmtree(self, ignore_errors=True)


def _remove(folder: str, owner: int) -> None:
    if os.getpid() == owner:  # never the folder of the process this one was forked from
        shutil.rmtree(folder, ignore_errors=True)


def unzip(path: str | Path, shareable: bool) -> UnzippedFmu:
    """The FMU at ``path`` extracted: this process's shared folder when ``shareable``, else a
    new folder of the caller's."""
    if not shareable:
        return UnzippedFmu(extract(str(path)), shared=False)
    key = (_key(Path(path)), os.getpid())
    folder = _folders.get(key)
    if folder is None or not os.path.isdir(folder):
        folder = extract(str(path))
        _folders[key] = folder
        util.Finalize(None, _remove, args=(folder, os.getpid()), exitpriority=0)
    return UnzippedFmu(folder, shared=True)
