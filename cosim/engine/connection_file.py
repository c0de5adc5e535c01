"""Connections between FMUs given by hand: ``a.y=b.u`` on a command line, or a small TOML/JSON
file.

A connection file holds a list ``connections`` (each entry ``"a.y -> b.u"``, ``"a.y=b.u"`` or a
pair ``["a.y", "b.u"]``: the output first, the input it drives second) and, optionally, a table
``parameters`` of start values by ``"slave.variable"``::

    # connections.toml
    connections = ["Source.Float64_continuous_output -> Sink.Float64_continuous_input"]

    [parameters]
    "Sink.Float64_tunable_parameter" = 2.5

JSON takes the same keys (``{"connections": [["a.y", "b.u"]], "parameters": {...}}``).
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import EngineError

__all__ = ["ConnectionFile", "ConnectionFileError", "parse_connection", "read_connection_file"]

_KEYS = ("connections", "parameters")


class ConnectionFileError(EngineError, ValueError):
    """A connection text or file that cannot be read; the message names the entry."""


@dataclass(frozen=True)
class ConnectionFile:
    """What a connection file says.

    Attributes
    ----------
    connections : list of (str, str)
        ``(source "slave.output", target "slave.input")`` pairs.
    parameters : dict
        Start values by ``"slave.variable"``.
    """

    connections: list[tuple[str, str]] = field(default_factory=list)
    parameters: dict[str, object] = field(default_factory=dict)


def parse_connection(text: str, where: str = "--connect") -> tuple[str, str]:
    """``"a.y=b.u"`` or ``"a.y -> b.u"`` as ``("a.y", "b.u")``; ConnectionFileError naming
    ``where`` when it is neither."""
    source, arrow, target = text.partition("->")
    if not arrow:
        source, arrow, target = text.partition("=")
    source, target = source.strip(), target.strip()
    if not (arrow and "." in source and "." in target):
        raise ConnectionFileError(f"{where} {text!r}: give a connection as slave.output=slave."
                                  "input (or slave.output -> slave.input)")
    return source, target


def _entry(entry: object, where: str) -> tuple[str, str]:
    if isinstance(entry, str):
        return parse_connection(entry, where)
    if (isinstance(entry, list) and len(entry) == 2
            and all(isinstance(e, str) and "." in e for e in entry)):
        return entry[0].strip(), entry[1].strip()
    raise ConnectionFileError(f"{where} = {entry!r}: give \"slave.output -> slave.input\" or a "
                              "pair [\"slave.output\", \"slave.input\"]")


def read_connection_file(path: str | Path) -> ConnectionFile:
    """Read a connection file (``.toml`` or ``.json``, see the module docstring).

    Raises
    ------
    ConnectionFileError
        The file is missing, does not parse, or has an entry of the wrong form (named).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConnectionFileError(f"connection file {path} does not exist") from None
    except OSError as exc:
        raise ConnectionFileError(f"connection file {path} cannot be read: {exc.strerror}") \
            from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise ConnectionFileError(f"connection file {path} is not valid {kind}: {exc}") from None
    if not isinstance(data, dict):
        raise ConnectionFileError(f"connection file {path}: expected a table with "
                                  f"{' and '.join(_KEYS)}")
    unknown = [k for k in data if k not in _KEYS]
    if unknown:
        raise ConnectionFileError(f"connection file {path}: unknown key(s) "
                                  f"{', '.join(map(repr, unknown))}; it has {', '.join(_KEYS)}")
    entries = data.get("connections", [])
    if not isinstance(entries, list):
        raise ConnectionFileError(f"connection file {path}: connections must be a list")
    parameters = data.get("parameters", {})
    if not isinstance(parameters, dict):
        raise ConnectionFileError(f"connection file {path}: parameters must be a table of "
                                  "\"slave.variable\" = value")
    connections = [_entry(e, f"{path}: connections[{i + 1}]") for i, e in enumerate(entries)]
    return ConnectionFile(connections, _flatten(parameters))


def _flatten(table: dict, prefix: str = "") -> dict[str, object]:
    # TOML reads an unquoted ``a.k = 1`` as the nested table {"a": {"k": 1}}
    out: dict[str, object] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out
