"""cosim.engine.archive: atomic writes. A failure part-way leaves the old target and no
temporary file; a reader sees the old file or the new one, never a part; write_zip's members
read back with zipfile."""

from __future__ import annotations

import hashlib
import os
import threading
import zipfile
from pathlib import Path

import pytest

from cosim.engine.archive import atomic_path, write_zip


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_success_replaces_the_target(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.bin.") and tmp.exists()
        assert target.read_bytes() == b"old"  # untouched while the block runs
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert _listing(tmp_path) == ["out.bin"]


@pytest.mark.parametrize("error", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_failure_part_way_keeps_the_old_target_and_no_temporary(tmp_path, error):
    target = tmp_path / "out.zip"
    write_zip(target, {"a.txt": "old"})
    with pytest.raises(type(error)):
        with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w") as zf:
            zf.writestr("a.txt", "new" * 1000)
            raise error
    assert _listing(tmp_path) == ["out.zip"]
    with zipfile.ZipFile(target) as zf:
        assert zf.read("a.txt") == b"old"


def test_failure_without_an_old_target_leaves_nothing(tmp_path):
    with pytest.raises(TypeError, match=r"zip member 'b': expected bytes, str or a path"):
        write_zip(tmp_path / "new.zip", [("a", b"x"), ("b", 3.0)])
    assert _listing(tmp_path) == []
    with pytest.raises(FileNotFoundError):  # the folder must exist
        write_zip(tmp_path / "missing" / "x.zip", {"a": b""})
    assert _listing(tmp_path) == []


def test_new_file_has_the_permissions_of_a_plain_new_file(tmp_path):
    plain = tmp_path / "plain"
    plain.write_bytes(b"")
    write_zip(tmp_path / "atomic.zip", {"a": b""})
    assert (tmp_path / "atomic.zip").stat().st_mode == plain.stat().st_mode


def test_a_reader_during_the_write_sees_the_old_file(tmp_path):
    """Deterministic interleaving: the reader opens and reads the target while the writer is
    half-way through (it has written part of the new archive), and again once it is done."""
    target = tmp_path / "x.zip"
    write_zip(target, {"v": "1" * 10_000})
    half_written, read_done = threading.Event(), threading.Event()
    seen = []

    def reader():
        half_written.wait()
        try:
            with zipfile.ZipFile(target) as zf:
                seen.append(zf.read("v")[:1] if zf.testzip() is None else "corrupt")
        except Exception as exc:  # a half-written zip: BadZipFile
            seen.append(repr(exc))
        finally:
            read_done.set()

    thread = threading.Thread(target=reader)
    thread.start()
    with atomic_path(target) as tmp, zipfile.ZipFile(tmp, "w") as zf:
        zf.writestr("v", "2" * 10_000)
        zf.fp.flush()
        half_written.set()
        assert read_done.wait(10)
        zf.writestr("w", "more")
    thread.join()
    with zipfile.ZipFile(target) as zf:
        assert zf.read("v")[:1] == b"2" and zf.read("w") == b"more"
    assert seen == [b"1"]


def test_an_open_reader_keeps_reading_the_old_file(tmp_path):
    target = tmp_path / "x.bin"
    target.write_bytes(b"a" * 100_000)
    with open(target, "rb") as old:
        first = old.read(10)
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"b" * 50)
        rest = old.read()
    assert first + rest == b"a" * 100_000
    assert target.read_bytes() == b"b" * 50


def test_concurrent_readers_never_see_a_partial_archive(tmp_path):
    """Stress: a writer rewrites a 1 MB archive 40 times while two readers keep opening it;
    every archive a reader opens is complete and self-consistent (its manifest is the hash of
    its payload)."""
    target = tmp_path / "x.zip"

    def archive(k: int) -> dict[str, bytes]:
        payload = hashlib.sha256(str(k).encode()).digest() * 32768  # 1 MiB
        return {"payload": payload, "manifest": hashlib.sha256(payload).hexdigest().encode()}

    write_zip(target, archive(0), compression=zipfile.ZIP_STORED)
    stop, errors, reads = threading.Event(), [], [0, 0]

    def reader(slot: int) -> None:
        while not stop.is_set():
            try:
                with zipfile.ZipFile(target) as zf:
                    payload, manifest = zf.read("payload"), zf.read("manifest")
                if hashlib.sha256(payload).hexdigest().encode() != manifest:
                    errors.append("inconsistent archive")
                reads[slot] += 1
            except Exception as exc:  # a torn file shows as BadZipFile, EOF, CRC errors
                errors.append(repr(exc))

    threads = [threading.Thread(target=reader, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    try:
        for k in range(1, 41):
            write_zip(target, archive(k), compression=zipfile.ZIP_STORED)
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert errors == []
    assert min(reads) > 0
    assert _listing(tmp_path) == ["x.zip"]


def test_write_zip_members(tmp_path):
    source = tmp_path / "inner.fmu"
    source.write_bytes(b"PK-like bytes" * 100)
    target = write_zip(tmp_path / "a.ssp", [
        ("SystemStructure.ssd", "<ssd ä/>"),
        ("resources/inner.fmu", (source, zipfile.ZIP_STORED)),
        ("data/raw.bin", b"\x00\x01" * 500),
    ])
    assert target == tmp_path / "a.ssp"
    with zipfile.ZipFile(target) as zf:
        infos = zf.infolist()
        assert [i.filename for i in infos] == ["SystemStructure.ssd", "resources/inner.fmu",
                                               "data/raw.bin"]
        assert [i.compress_type for i in infos] == [zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED,
                                                    zipfile.ZIP_DEFLATED]
        assert zf.read("SystemStructure.ssd").decode("utf-8") == "<ssd ä/>"
        assert zf.read("resources/inner.fmu") == source.read_bytes()
        assert zf.read("data/raw.bin") == b"\x00\x01" * 500
    write_zip(target, {"only": b"x"}, compression=zipfile.ZIP_STORED)  # a mapping, replaced
    with zipfile.ZipFile(target) as zf:
        assert zf.namelist() == ["only"] and zf.getinfo("only").compress_type == 0
    assert sorted(os.listdir(tmp_path)) == ["a.ssp", "inner.fmu"]
