"""The SSD and the files next to it, in an ``.ssp`` archive or a folder: parsed without
entity resolution, same-package URIs only."""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from urllib.parse import unquote, urlsplit

from lxml import etree

from cosim.engine.ssp.description import SSD_NAME, SSD_NS
from cosim.errors import EngineError

__all__ = ["MalformedXml", "is_ssd", "open_ssd", "parse_xml", "relative_uri"]


class MalformedXml(EngineError, ValueError):
    """A file that should be XML does not parse."""


def parse_xml(data: bytes, label: str) -> etree._Element:
    """The root element of ``data``, entities unresolved; :class:`MalformedXml` naming ``label``
    when it does not parse."""
    try:
        return etree.fromstring(data, parser=etree.XMLParser(resolve_entities=False))
    except etree.XMLSyntaxError as exc:
        raise MalformedXml(f"{label}: not well-formed XML: {exc}") from exc


def is_ssd(root: etree._Element) -> bool:
    """Whether ``root`` is an SSP ``SystemStructureDescription``."""
    return root.tag == f"{{{SSD_NS}}}SystemStructureDescription"


def relative_uri(uri: str, where: str) -> PurePosixPath:
    """The relative path of a same-package URI (no scheme, no fragment, no absolute path)."""
    parts = urlsplit(uri)
    if parts.scheme or parts.netloc or parts.fragment or parts.query:
        raise ValueError(f"{where}: only relative file URIs are supported, not '{uri}'")
    path = PurePosixPath(unquote(parts.path))
    if path.is_absolute() or not parts.path:
        raise ValueError(f"{where}: only relative file URIs are supported, not '{uri}'")
    return path


def open_ssd(path: Path) -> tuple[etree._Element, str, Callable[[PurePosixPath], bytes | None]]:
    """SystemStructure.ssd of an archive or a bare SSD: its root, a label for messages and a
    loader of files relative to it (``None`` when missing)."""
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    if zipfile.is_zipfile(path):
        label = f"{path.name}/{SSD_NAME}"

        def load_member(rel: PurePosixPath) -> bytes | None:
            try:
                with zipfile.ZipFile(path) as zf:
                    name = rel.as_posix()
                    return zf.read(name) if name in zf.namelist() else None
            except (zipfile.BadZipFile, OSError) as exc:
                raise ValueError(f"{path}: damaged SSP archive: {exc}") from exc

        data = load_member(PurePosixPath(SSD_NAME))
        if data is None:
            raise ValueError(f"{path}: SSP archive without {SSD_NAME} at its root")
        return parse_xml(data, label), label, load_member
    try:
        root = parse_xml(path.read_bytes(), str(path))
    except MalformedXml:
        root = None
    if root is None or not is_ssd(root):
        raise ValueError(f"{path}: neither an SSP archive (zip) nor an SSD file "
                         "(ssd:SystemStructureDescription)")
    base = path.parent

    def load_file(rel: PurePosixPath) -> bytes | None:
        file = base / rel
        return file.read_bytes() if file.is_file() else None

    return root, path.name, load_file
