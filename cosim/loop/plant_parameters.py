"""The plant FMU's parameters as a loop sees them: names (with ``*`` indices), which ones the
loop options own, and their values checked and parsed against the FMU's variable table.

A name is a scalar of the table (``platform.m``, ``motor[2].A``) or a pattern with ``[*]`` for
every index (``motor[*].A`` sets ``motor[1].A`` .. ``motor[4].A``). Options, sweeps, the command
line's ``--set`` and the SSP export (through :meth:`cosim.loop.LoopOptions.plant_values`) all
ask this module, so a name means the same everywhere.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping
from functools import cache
from typing import Any

import numpy as np

from cosim.control.parameters import ParameterError
from cosim.engine.suggest import did_you_mean
from fmus.table import Variable, load_table

__all__ = [
    "PLANT_OWNED",
    "PLANT_PINNED",
    "check_plant_parameters",
    "free_parameters",
    "owned_values",
    "parse_plant_value",
    "plant_owner",
    "plant_patterns",
    "plant_scalars",
    "value_kind",
    "value_text",
]

PLANT_OWNED = {"N_nodes": "nodes", "cable.rho": "cable_density", "cable.c": "cable_damping",
               "platform.r_start": "waypoints", "motor[*].tau_coulomb": "drive_friction"}
"""Plant FMU parameters a loop option sets (one value for all their scalars). A key owns that
name and its elements (``platform.r_start`` owns ``platform.r_start[2]``); a ``[*]`` in it
stands for every index (``motor[*].tau_coulomb`` owns ``motor[3].tau_coulomb`` and nothing else
of ``motor[3]``). :func:`plant_owner` answers for a name. The option's value is the plant's
default: ``plant_parameters`` may set any of them again for the plant alone (a model mismatch:
``cable_density`` sets the plant and the nominal model, ``cable.rho`` the plant only), except
those of :data:`PLANT_PINNED`."""

PLANT_PINNED = frozenset({"waypoints"})
"""Loop options whose plant parameters ``plant_parameters`` cannot set: the plant starts where
the path starts."""

_TABLE = load_table().by_name()
_PARAMETERS = {n: v for n, v in _TABLE.items() if v.causality == "parameter"}
_INDEX = r"\[\d+\]"
_KINDS = {"Real": (float, "a number", "float"), "Integer": (int, "a whole number", "int"),
          "Boolean": (bool, "true or false", "bool")}
"""Per table type: the Python type, what a message calls it, the schema's kind."""


def _regex(name: str, index: str = _INDEX) -> str:
    """``name`` as a regular expression, each ``[*]`` standing for ``index``."""
    return re.escape(name).replace(r"\[\*\]", index)


def _matches(name: str, pool: Collection[str]) -> list[str]:
    """The names of ``pool`` that ``name`` (a scalar or a pattern with ``[*]``) stands for."""
    if "*" not in name:
        return [name] if name in pool else []
    pattern = re.compile(_regex(name))
    return [n for n in pool if pattern.fullmatch(n)]


def plant_owner(name: str) -> str | None:
    """The loop option that sets the plant parameter ``name`` (a scalar name, a vector's name
    or a pattern with ``*`` indices), or None (see :data:`PLANT_OWNED`)."""
    index = r"\[(?:\d+|\*)\]"
    for key, option in PLANT_OWNED.items():
        if re.fullmatch(_regex(key, index) + f"(?:{index})?", name):
            return option
    return None


def plant_scalars(name: str) -> list[str]:
    """The plant parameter scalars ``name`` sets, in table order (empty for an unknown name).

    Raises
    ------
    ParameterError
        ``name`` is one a loop option pins (:data:`PLANT_PINNED`).
    """
    owner = plant_owner(name)
    if owner in PLANT_PINNED:
        raise ParameterError(f"plant parameter {name} is set by the loop option {owner!r} "
                             "(one value for the loop); use that instead")
    return _matches(name, _PARAMETERS)


@cache
def _owned_scalars(key: str) -> tuple[str, ...]:
    option = PLANT_OWNED[key]
    return tuple(n for n in _PARAMETERS if plant_owner(n) == option)


def owned_values(options: Mapping[str, Any]) -> dict[str, Any]:
    """The plant start values the loop options of :data:`PLANT_OWNED` set, from ``options``
    (option -> its value for the plant: a number for every scalar, or one value per scalar for
    a vector such as ``platform.r_start``)."""
    values: dict[str, Any] = {}
    for key in PLANT_OWNED:
        scalars = _owned_scalars(key)
        value = options[PLANT_OWNED[key]]
        each = value if isinstance(value, tuple | list) else [value] * len(scalars)
        for scalar, v in zip(scalars, each, strict=True):
            values[scalar] = _KINDS[_TABLE[scalar].type][0](v)
    return values


@cache
def free_parameters() -> tuple[str, ...]:
    """The plant parameter scalars a loop may set in ``plant_parameters`` (those no loop
    option pins), in table order."""
    return tuple(n for n in _PARAMETERS if plant_owner(n) not in PLANT_PINNED)


@cache
def plant_patterns() -> tuple[str, ...]:
    """Group patterns of the free plant parameters with ``*`` for each index: ``motor[*].A``."""
    free = free_parameters()
    seen: list[str] = []
    for g in load_table().groups:
        pattern = re.sub(r"\{[a-z]\}", "*", g.pattern)
        if pattern not in seen and _matches(pattern, free):
            seen.append(pattern)
    return tuple(seen)


def value_kind(scalar: str) -> str:
    """The schema's kind of the plant scalar ``scalar``: ``float``, ``int`` or ``bool``."""
    return _KINDS[_TABLE[scalar].type][2]


def value_text(scalar: str) -> str:
    """What a value of the plant scalar ``scalar`` looks like, for messages: ``a number in
    kg``."""
    var = _TABLE[scalar]
    return _KINDS[var.type][1] + (f" in {var.unit}" if var.unit else "")


def check_plant_parameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """Plant FMU parameter values checked against the FMU's variable table (a name with ``*``
    as an index, ``motor[*].A``, sets every index); returns them by scalar name.

    Raises
    ------
    ParameterError
        An unknown name (with close matches), one a loop option pins (:data:`PLANT_PINNED`),
        a wrong type or a value outside the variable's range.
    """
    out: dict[str, Any] = {}
    for name, value in dict(values).items():
        matched = plant_scalars(name)
        if not matched:
            raise ParameterError(
                f"unknown plant parameter {name!r}{did_you_mean(name, _PARAMETERS)} (plant "
                "parameters are the FMU's, e.g. platform.m, cable.E, motor[2].A or motor[*].A "
                "for all four)")
        for scalar in matched:
            out[scalar] = _plant_value(_PARAMETERS[scalar], value, name)
    return out


def _plant_value(var: Variable, value: Any, name: str) -> Any:
    cast, text, _ = _KINDS[var.type]
    ok = (isinstance(value, bool) if var.type == "Boolean" else
          isinstance(value, int) and not isinstance(value, bool) if var.type == "Integer" else
          isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value))
    unit = f" {var.unit}" if var.unit else ""
    lo = "" if var.min is None else f">= {var.min:g}"
    hi = "" if var.max is None else f"<= {var.max:g}"
    rng = " and ".join(p for p in (lo, hi) if p)
    if not ok:
        raise ParameterError(f"plant parameter {name} = {value!r} is not valid: it takes {text}"
                             f"{f' ({rng}{unit})' if rng else ''}: {var.description}")
    if (var.min is not None and value < var.min) or (var.max is not None and value > var.max):
        raise ParameterError(f"plant parameter {name} = {value!r} is outside its range "
                             f"({rng}{unit}): {var.description}")
    return cast(value)


def parse_plant_value(name: str, text: str) -> Any:
    """A command-line ``--set NAME=TEXT`` value as the plant variable's type (the text as it
    is when it is not one: :func:`check_plant_parameters` then says what is wrong)."""
    matched = _matches(name, _TABLE)
    var = _TABLE[matched[0]] if matched else None
    text = text.strip()
    if var is not None and var.type == "Boolean":
        if text.lower() in ("true", "1", "yes", "on"):
            return True
        if text.lower() in ("false", "0", "no", "off"):
            return False
        return text
    if var is not None and var.type == "Integer":
        try:
            return int(text)
        except ValueError:
            return text
    try:
        return float(text)
    except ValueError:
        return text
