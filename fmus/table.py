"""The FMU's variable table (``CablePlatform/variables.toml``), expanded into scalar variables.

This is the single source of truth for variable names, units, value references and the Table 1
defaults; the C header, ``modelDescription.xml`` and the Python defaults are all derived here.
"""

from __future__ import annotations

import itertools
import re
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

TABLE_PATH = Path(__file__).with_name("CablePlatform") / "variables.toml"

_INDEX = re.compile(r"\{([a-z])\}")
_TYPES = ("Real", "Integer", "Boolean")


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the model description.

    Attributes
    ----------
    name : str
        Modelica-style name, e.g. ``cable[2].T_platform``.
    vr : int
        Value reference, unique within ``type``.
    index : int
        1-based position in ``<ModelVariables>``.
    group : str
        Name pattern of the table row it comes from, e.g. ``cable[{i}].T_platform``.
    indices : tuple[int, ...]
        Its 1-based indices in the order of the group's index letters.
    """

    name: str
    type: str
    causality: str
    variability: str
    vr: int
    index: int
    group: str
    indices: tuple[int, ...]
    letters: tuple[str, ...]
    description: str = ""
    unit: str | None = None
    start: float | int | bool | None = None
    initial: str | None = None
    min: float | None = None
    max: float | None = None
    nominal: float | None = None
    state: bool = False
    derivative_of: str | None = None
    depends: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Group:
    """One row of the table (a possibly indexed family of scalars)."""

    pattern: str
    type: str
    letters: tuple[str, ...]
    shape: tuple[int, ...]
    base_vr: int
    c_name: str
    raw: dict[str, Any] = field(repr=False)


@dataclass(frozen=True)
class Table:
    """The expanded table: model data, dimensions, groups and scalar variables."""

    model: dict[str, Any]
    dims: dict[str, int]
    groups: tuple[Group, ...]
    variables: tuple[Variable, ...]

    def by_name(self) -> dict[str, Variable]:
        """Scalar variables keyed by name."""
        return {v.name: v for v in self.variables}

    def states(self) -> list[Variable]:
        """Continuous states, in the order of the state vector."""
        return [v for v in self.variables if v.state]

    def derivatives(self) -> list[Variable]:
        """Derivative variables, ordered like the states they belong to."""
        of = {v.derivative_of: v for v in self.variables if v.derivative_of}
        return [of[s.name] for s in self.states()]


def c_identifier(pattern: str) -> str:
    """C macro stem of a name pattern: ``cable[{i}].node[{j}].r[{k}]`` -> ``CABLE_NODE_R``."""
    stem = _INDEX.sub("", pattern).replace("[]", "").replace(".", "_")
    return re.sub(r"[^A-Za-z0-9_]", "_", stem).upper()


def _start_at(start: Any, idx: tuple[int, ...]) -> Any:
    value = start
    for i in idx:
        if isinstance(value, list):
            value = value[i - 1]
    if isinstance(value, list):
        raise ValueError(f"start value {start!r} has more levels than the name has indices")
    return value


def _name_matches(pattern: str, name: str) -> bool:
    regex = "".join("[^.]*" if ch == "*" else re.escape(ch) for ch in pattern)
    return re.fullmatch(regex + r"(\..*)?", name) is not None


def dependency_indices(table: Table, var: Variable) -> list[int] | None:
    """Model-variable indices of the knowns ``var`` depends on (None = all knowns)."""
    if var.depends is None:
        return None
    binding = dict(zip(var.letters, var.indices, strict=True))
    knowns = [v for v in table.variables if v.causality == "input" or v.state]
    found: set[int] = set()
    for pattern in var.depends:
        concrete = _INDEX.sub(lambda m: str(binding[m.group(1)]), pattern)
        hits = [v.index for v in knowns if _name_matches(concrete, v.name)]
        if not hits:
            raise ValueError(f"{var.name}: dependency {pattern!r} matches no input or state")
        found.update(hits)
    return sorted(found)


@lru_cache(maxsize=8)
def load_table(max_nodes: int | None = None, path: Path = TABLE_PATH) -> Table:
    """Read and expand the variable table.

    Parameters
    ----------
    max_nodes : int, optional
        Number of node slots per cable compiled into the FMU (the ``j`` dimension); defaults to
        the table's ``dims.max_nodes``. ``N_nodes`` can be set anywhere in ``0..max_nodes``.
    path : Path
        The TOML file.

    Returns
    -------
    Table
    """
    raw = tomllib.loads(path.read_text())
    dims = {key: int(val) for key, val in raw["dims"].items()}
    if max_nodes is not None:
        if not 0 <= max_nodes <= dims["max_nodes"]:
            raise ValueError(f"max_nodes must be in 0..{dims['max_nodes']}, got {max_nodes}")
        dims["max_nodes"] = max_nodes
    size = {"i": dims["i"], "k": dims["k"], "j": dims["max_nodes"]}
    next_vr = dict.fromkeys(_TYPES, 0)
    groups: list[Group] = []
    variables: list[Variable] = []
    for row in raw["variable"]:
        pattern = row["name"]
        vtype = row.get("type", "Real")
        if vtype not in _TYPES:
            raise ValueError(f"{pattern}: unsupported type {vtype}")
        letters = tuple(_INDEX.findall(pattern))
        shape = tuple(size[c] for c in letters)
        groups.append(Group(pattern, vtype, letters, shape, next_vr[vtype], c_identifier(pattern),
                            row))
        for idx in itertools.product(*(range(1, n + 1) for n in shape)):
            bind = dict(zip(letters, idx, strict=True))
            name = _INDEX.sub(lambda m, b=bind: str(b[m.group(1)]), pattern)
            deriv = row.get("derivative_of")
            if deriv is not None:
                deriv = _INDEX.sub(lambda m, b=bind: str(b[m.group(1)]), deriv)
            start = row.get("start")
            variables.append(Variable(
                name=name, type=vtype, causality=row["causality"],
                variability=row["variability"], vr=next_vr[vtype], index=len(variables) + 1,
                group=pattern, indices=idx, letters=letters,
                description=row.get("description", ""), unit=row.get("unit"),
                start=None if start is None else _start_at(start, idx),
                initial=row.get("initial"), min=row.get("min"), max=row.get("max"),
                nominal=row.get("nominal"), state=bool(row.get("state", False)),
                derivative_of=deriv,
                depends=None if "depends" not in row else tuple(row["depends"]),
            ))
            next_vr[vtype] += 1
    return Table(raw["model"], dims, tuple(groups), tuple(variables))


def names(pattern: str) -> list[str]:
    """Scalar names of an indexed pattern in table order: ``names("cable[{i}].sag")`` gives
    ``cable[1].sag`` .. ``cable[4].sag`` (letters i = cable, k = axis, j = node)."""
    dims = load_table().dims
    size = {"i": dims["i"], "k": dims["k"], "j": dims["max_nodes"]}
    letters = list(dict.fromkeys(_INDEX.findall(pattern)))
    return [pattern.format(**dict(zip(letters, idx, strict=True)))
            for idx in itertools.product(*(range(1, size[c] + 1) for c in letters))]


def defaults() -> dict[str, Any]:
    """Start values of all parameters and inputs, keyed by scalar name (Table 1 and the rest)."""
    return {v.name: v.start for v in load_table().variables if v.start is not None}


def default_array(pattern: str) -> Any:
    """Start values of one indexed parameter as a nested list, e.g. ``pulley[{i}].r[{k}]``."""
    for row in tomllib.loads(TABLE_PATH.read_text())["variable"]:
        if row["name"] == pattern:
            return row["start"]
    raise KeyError(f"no variable {pattern!r} in {TABLE_PATH.name}")
