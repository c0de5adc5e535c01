"""Command-line flags derived from the options schema: one flag per loop option and per
parameter of the loop's elements, with the declared help, type, range and default.

The element parameters depend on which elements the command line names (``--controller``,
``--observer``, ``--element``, and the disturbance options that add elements), so the flags are
built in two passes: :func:`element_data` reads those from the arguments first, then
:func:`add_loop_flags` adds a flag per parameter of those elements: its bare name when that is
unique (``--psi``), else ``--slot.name`` (``--ctrl.kp``); its first alias for a flag that has
one (``--dob/--no-dob`` for the observer's ``enabled``). Every parameter is also reachable as
``--param NAME=VALUE``, and plant FMU parameters as ``--set NAME=VALUE``. Commands about the
plant alone take only the plant's options and ``--set`` (:func:`add_plant_flags`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from cosim.control.parameters import ParameterError, ParameterInfo, describe, parse_text
from cosim.loop.options import SHORTHANDS, LoopOptions, element_plan
from cosim.loop.plant_parameters import parse_plant_value

__all__ = ["add_loop_flags", "add_plant_flags", "element_data", "options_from_args"]

#: loop options that take their text as it is (the schema parses it) or are set otherwise
_RAW = {"waypoints", "durations"}
_SPECIAL = {"params", "plant_parameters", "elements"}
_ELEMENT_FLAGS = ("controller", "observer", "element", *(o.replace("_", "-") for o in SHORTHANDS))


def _help(info: ParameterInfo) -> str:
    return describe(info).replace("%", "%%")  # argparse formats help with %


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def element_data(argv: Sequence[str]) -> dict[str, Any]:
    """The options that decide the loop's elements, read from ``argv`` (unknown arguments are
    ignored: this is the first pass)."""
    pre = argparse.ArgumentParser(add_help=False)
    for name in _ELEMENT_FLAGS:
        pre.add_argument(f"--{name}", action="append" if name == "element" else "store")
    known, _ = pre.parse_known_args(list(argv))
    data: dict[str, Any] = {}
    for name in _ELEMENT_FLAGS:
        value = getattr(known, name.replace("-", "_"))
        if value is None:
            continue
        key = "elements" if name == "element" else name.replace("-", "_")
        if key in SHORTHANDS:
            try:
                value = float(value)
            except ValueError:
                continue  # the second pass reports it
        data[key] = value
    return data


def check_elements(argv: Sequence[str]) -> None:
    """Load the elements that ``argv`` names (``--controller``, ``--observer``, ...).

    Raises
    ------
    ValueError
        One does not load (no such file or class, not a loop element), saying which.
    """
    element_plan(element_data(argv))


def _element_parameters(data: dict[str, Any]) -> list[ParameterInfo]:
    """The parameters of the elements ``data`` names (those a loop option sets left out); the
    paper's elements when ``data`` names a bad one (the schema reports it later)."""
    from cosim.control.parameters import parameter_infos

    try:
        plan = element_plan(data)
    except ValueError:
        plan = element_plan({})
    return [info for slot, _, cls, owned in plan
            for name, info in parameter_infos(cls.Parameters, owner=slot).items()
            if name not in owned]


def _element_infos(data: dict[str, Any]) -> list[tuple[str, ParameterInfo]]:
    """(flag name, info) of every parameter of the elements ``data`` names."""
    infos = _element_parameters(data)
    bare: dict[str, int] = {}
    for info in infos:
        bare[info.name] = bare.get(info.name, 0) + 1
    options = set(LoopOptions.model_fields)
    out = []
    for info in infos:
        if info.aliases:
            flag = info.aliases[0]
        elif bare[info.name] == 1 and info.name not in options:
            flag = info.name
        else:
            flag = info.qualified
        out.append((flag, info))
    return out


def add_loop_flags(parser: argparse.ArgumentParser, argv: Sequence[str] = (),
                   exclude: Sequence[str] = ()) -> None:
    """Add a flag for every loop option and every parameter of the elements ``argv`` names
    (default: the paper's controller and observer), except those in ``exclude`` (names or
    qualified names); plus ``--element``, ``--param`` and ``--set``."""
    from cosim.control.parameters import parameter_infos

    group = parser.add_argument_group("loop options")
    for name, info in parameter_infos(LoopOptions).items():
        if name in _SPECIAL or name in exclude:
            continue
        _option_flag(group, name, info)
    group.add_argument("--element", dest="opt:elements", action="append", default=None,
                       metavar="MODULE:CLASS",
                       help="a further loop element (sensor, actuator, disturbance); repeatable")
    group.add_argument("--param", dest="params", action="append", default=[],
                       metavar="NAME=VALUE", help="any element parameter by name (obs.psi or "
                       "a unique bare name); repeatable")
    _set_flag(group)
    elements = parser.add_argument_group("element parameters (of the elements named above)")
    for flag, info in _element_infos(element_data(argv)):
        if info.name in exclude or info.qualified in exclude:
            continue
        dest = f"par:{info.qualified}"
        if info.kind == "bool":
            elements.add_argument(_flag(flag), dest=dest, default=None,
                                  action=argparse.BooleanOptionalAction, help=_help(info))
        else:
            elements.add_argument(_flag(flag), dest=dest, default=None,
                                  metavar=None if info.kind == "choice" else
                                  flag.rpartition(".")[2].upper(),
                                  choices=info.choices if info.kind == "choice" else None,
                                  help=_help(info))


def _option_flag(group: argparse._ActionsContainer, name: str, info: ParameterInfo) -> None:
    group.add_argument(_flag(name), dest=f"opt:{name}", default=None,
                       metavar=name.upper() if info.kind != "choice" else None,
                       choices=info.choices if info.kind == "choice" else None,
                       help=_help(info))


def _set_flag(group: argparse._ActionsContainer) -> None:
    group.add_argument("--set", dest="plant", action="append", default=[],
                       metavar="NAME=VALUE", help="a plant FMU parameter by its FMU name "
                       "(platform.m, motor[2].A, motor[*].A for all), checked against the "
                       "FMU's variable table; repeatable")


def add_plant_flags(parser: argparse.ArgumentParser, options: Sequence[str]) -> None:
    """Add a flag for each of the loop ``options`` that set the plant (``nodes``,
    ``cable_density``, ...) and ``--set``: for commands about the plant alone, whose
    :func:`options_from_args` then holds only those."""
    from cosim.control.parameters import parameter_infos

    infos = parameter_infos(LoopOptions)
    group = parser.add_argument_group("plant options")
    for name in options:
        _option_flag(group, name, infos[name])
    _set_flag(group)


def _pairs(items: Sequence[str], flag: str) -> list[tuple[str, str]]:
    out = []
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise ParameterError(f"{flag} {item!r}: write NAME=VALUE, e.g. {flag} "
                                 + ("platform.m=30" if flag == "--set" else "obs.psi=0.3"))
        out.append((name.strip(), value))
    return out


def _element_parameter_infos(data: dict[str, Any]) -> dict[str, ParameterInfo]:
    """The parameters of the elements ``data`` names by qualified name, bare name and alias
    (a bare name or alias that two elements share is left out: the schema reports it)."""
    out: dict[str, ParameterInfo] = {}
    seen: dict[str, int] = {}
    for info in _element_parameters(data):
        slot = info.qualified.rpartition(".")[0]
        for key in (info.name, *info.aliases):
            out[f"{slot}.{key}"] = info
            seen[key] = seen.get(key, 0) + 1
            out.setdefault(key, info)
    return {k: v for k, v in out.items() if "." in k or seen.get(k) == 1}


def options_from_args(args: argparse.Namespace, **fixed: Any) -> LoopOptions:
    """The :class:`LoopOptions` of parsed arguments (only what was given; the rest is the
    schema's default), validated. ``fixed`` sets options the command decides itself."""
    from cosim.control.parameters import parameter_infos

    option_infos = parameter_infos(LoopOptions)
    data: dict[str, Any] = {}
    given: dict[str, Any] = {}
    for dest, value in vars(args).items():
        if value is None:
            continue
        if dest.startswith("opt:"):
            name = dest[4:]
            data[name] = (tuple(value) if name == "elements" else value if name in _RAW
                          else parse_text(option_infos[name], value))
        elif dest.startswith("par:"):
            given[dest[4:]] = value
    if data.get("waypoints") is not None and data.get("durations") is None:
        raise ParameterError("--waypoints needs --durations (one per edge)")
    data.update(fixed)
    given.update(_pairs(getattr(args, "params", None) or [], "--param"))
    infos = _element_parameter_infos(data)
    params = {name: parse_text(infos[name], value)
              if isinstance(value, str) and name in infos else value
              for name, value in given.items()}
    plant = {name: parse_plant_value(name, text)
             for name, text in _pairs(getattr(args, "plant", None) or [], "--set")}
    if plant:
        data["plant_parameters"] = plant
    return LoopOptions(**data, params=params)
