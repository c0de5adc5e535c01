"""Atomic file writing: a file (an FMU, an SSP archive, a result) appears complete or not at
all, never half-written, and a failure part-way leaves the previous file as it was.

Write to a temporary file beside the target (same directory, so the same file system) and
``os.replace`` it over the target at the end, which is atomic on POSIX and Windows::

    with atomic_path("out/closed_loop.ssp") as tmp:
        build_archive(tmp)                 # any writer that takes a path
    # here out/closed_loop.ssp is the new file; on an exception it is untouched

    write_zip("out/x.zip", {"a.txt": "text", "b.bin": b"bytes", "c.fmu": Path("c.fmu")})

The temporary file is hidden (``.<name>.<random>.tmp``), unique per call (concurrent writers
of one target do not collide: the last to finish wins) and is created with the permissions
a new file gets (``0o666`` less the umask), which the target then has.
"""

from __future__ import annotations

import os
import secrets
import zipfile
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

__all__ = ["Member", "atomic_path", "write_zip"]

Member = bytes | str | os.PathLike | tuple
"""A zip member's content: ``bytes``, ``str`` (written UTF-8), a path (``os.PathLike``, the
file is copied), or ``(content, compress_type)`` to override the archive's compression for
this member (e.g. ``zipfile.ZIP_STORED`` for an FMU, itself a zip)."""


@contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; replace ``target`` with it on success.

    The temporary file exists (empty) when the block starts; write it by path (opening it for
    writing truncates it). When the block ends normally it is moved over ``target`` with
    ``os.replace``; when it raises (any ``BaseException``), the temporary file is removed,
    ``target`` is left as it was, and the exception propagates. The folder of ``target``
    must exist.
    """
    target = Path(target)
    while True:
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:  # pragma: no cover - 48 random bits
            continue
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_zip(target: str | os.PathLike,
              members: Mapping[str, Member] | Iterable[tuple[str, Member]],
              compression: int = zipfile.ZIP_DEFLATED) -> Path:
    """Write the zip archive ``target`` atomically (:func:`atomic_path`) and return its path.

    Parameters
    ----------
    target : path
        The archive to write (replaced if it exists).
    members : mapping or iterable of (name, content)
        Archive names (``/``-separated) to :data:`Member` contents, in archive order.
    compression : int
        ``zipfile.ZIP_DEFLATED`` (default) or ``zipfile.ZIP_STORED`` for every member that
        does not give its own.
    """
    items = members.items() if isinstance(members, Mapping) else members
    with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w", compression) as zf:
        for name, member in items:
            content, kind = member if isinstance(member, tuple) else (member, compression)
            if isinstance(content, os.PathLike):
                zf.write(content, name, compress_type=kind)
            elif isinstance(content, bytes | str):
                zf.writestr(name, content, compress_type=kind)
            else:
                raise TypeError(f"zip member {name!r}: expected bytes, str or a path, got "
                                f"{type(content).__name__}")
    return Path(target)
