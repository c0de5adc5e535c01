"""Schema validation: the SSD against fmpy's bundled SSP 1.0 schema, and its inline and
referenced parameter sets against the SSV schema."""

from __future__ import annotations

import copy
from collections.abc import Callable
from functools import cache
from pathlib import Path, PurePosixPath

import fmpy.ssp.ssd as fmpy_ssd
from lxml import etree

from cosim.engine.ssp.description import NS
from cosim.engine.ssp.files import MalformedXml, is_ssd, open_ssd, parse_xml, relative_uri

__all__ = ["validate_ssd", "validation_errors"]

SCHEMA_DIR = Path(fmpy_ssd.__file__).parent / "schema"


@cache
def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA_DIR / name)))


def _schema_messages(schema: etree.XMLSchema, doc: etree._Element, label: str) -> list[str]:
    if schema.validate(doc):
        return []
    return [f"{label}, line {e.line}: {e.message}" for e in schema.error_log]


def validation_errors(root: etree._Element, label: str,
                       load: Callable[[PurePosixPath], bytes | None]) -> list[str]:
    """Schema errors of the SSD and of its inline and referenced parameter sets."""
    if not is_ssd(root):
        return [f"{label}: root element is {root.tag}, not ssd:SystemStructureDescription"]
    errors = _schema_messages(_schema("SystemStructureDescription.xsd"), root, label)
    # The SSD schema takes ParameterValues content laxly (xs:any): check the sets on their own.
    ssv = _schema("SystemStructureParameterValues.xsd")
    for ps in root.iterfind(".//ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS):
        errors += [m.replace(", line ", ", inline ParameterSet, line ", 1)  # copy keeps lines
                   for m in _schema_messages(ssv, copy.deepcopy(ps), label)]
    for binding in root.iterfind(".//ssd:ParameterBinding[@source]", NS):
        if binding.get("sourceBase", "SSD") != "SSD":
            continue
        try:
            rel = relative_uri(binding.get("source"), label)
        except ValueError as exc:
            errors.append(str(exc))
            continue
        data = load(rel)
        if data is None:
            errors.append(f"{label}, line {binding.sourceline}: parameter file '{rel}' not found")
            continue
        try:
            errors += _schema_messages(ssv, parse_xml(data, str(rel)), str(rel))
        except ValueError as exc:
            errors.append(str(exc))
    return errors


def validate_ssd(path: str | Path) -> list[str]:
    """Validate SystemStructure.ssd against fmpy's bundled SSP 1.0 schema (XSD 1.0).

    Inline ``ssv:ParameterSet`` elements and ``.ssv`` files referenced by parameter bindings are
    checked against the SSV schema too (the SSD schema itself skips them).

    Parameters
    ----------
    path : str or Path
        An ``.ssp`` archive or a bare ``.ssd`` file.

    Returns
    -------
    list of str
        Error messages with file and line; empty when valid.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        ``path`` is neither an SSP archive nor an SSD file, or an archive has no
        SystemStructure.ssd.
    """
    path = Path(path)
    try:
        root, label, load = open_ssd(path)
    except MalformedXml as exc:  # an archive's SSD that does not parse
        return [str(exc)]
    return validation_errors(root, label, load)

