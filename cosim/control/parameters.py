"""Declared parameters: one schema (pydantic v2) for the loop's options and every element's
parameters, with name, type, default, unit, range and a one-line description each.

Everything that shows or checks a parameter reads it from here: the command line's flags, the
sweep's checks, the exported FMUs' parameters and ``metrics.json``'s ``options``. A parameter is
a field of a :class:`Schema` declared with :func:`parameter`::

    class Parameters(Schema):
        bandwidth: float = parameter(6.0, "platform loop bandwidth", "rad/s", gt=0)
        measure: Literal["tracker", "winch"] = parameter("tracker", "where X comes from")

A bad value is refused with a :class:`ParameterError` naming the parameter, the value and what
it takes (type, range, unit), e.g. ``bandwidth = -1.0 is outside its range (> 0 rad/s):
platform loop bandwidth``.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import annotated_types as at
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cosim.errors import ControlError

__all__ = [
    "ParameterError",
    "ParameterInfo",
    "Schema",
    "check_value",
    "describe",
    "parameter",
    "parameter_infos",
    "parse_text",
    "validate",
    "validation_message",
]


class ParameterError(ControlError, ValueError):
    """A parameter value or name that is refused; the message says which, why and what is
    accepted."""


class Schema(BaseModel):
    """Base of every parameter set: unknown names are refused, instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True,
                              arbitrary_types_allowed=True)


def parameter(default: Any, description: str, unit: str = "", *, ge: float | None = None,
              gt: float | None = None, le: float | None = None, lt: float | None = None,
              aliases: tuple[str, ...] = (), strict: bool = True) -> Any:
    """Declare one parameter (a field of a :class:`Schema`).

    Parameters
    ----------
    default : object
        The default value (the only place it is written down).
    description : str
        One line: what it is (and, for a derived default such as ``None``, how it is derived).
    unit : str
        SI unit symbol as FMI writes it (``"m"``, ``"N.m"``, ``"rad/s"``), or ``""``.
    ge, gt, le, lt : float, optional
        Range bounds (>=, >, <=, <).
    aliases : tuple of str
        Other names the command line and sweeps accept for it (``dob`` for the observer's
        ``enabled``).
    strict : bool
        Refuse values of another type for numbers and flags (``True`` for a number, ``1`` for
        a flag, ``"3"`` for either); vectors and lists stay lenient (TOML and JSON give lists).
    """
    extra = {"unit": unit, "aliases": list(aliases)}
    scalar = default is None or isinstance(default, int | float)  # bool is an int
    number = default is None or (isinstance(default, int | float)
                                 and not isinstance(default, bool))
    checked = strict and scalar  # a number, flag or optional number: type and finiteness
    return Field(default, description=description, ge=ge, gt=gt, le=le, lt=lt,
                 allow_inf_nan=False if checked and number else None,
                 strict=True if checked else None, json_schema_extra=extra)


@dataclass(frozen=True)
class ParameterInfo:
    """What is declared about one parameter.

    Attributes
    ----------
    name : str
        The field name (``psi``); ``qualified`` adds the owner (``obs.psi``).
    kind : str
        ``float``, ``int``, ``bool``, ``str``, ``choice``, ``vector`` (fixed length),
        ``numbers`` (any length), ``points`` (x, y, z each) or ``other``.
    optional : bool
        ``None`` is accepted (a derived default).
    choices : tuple or None
        The accepted values of a ``choice``.
    size : int or None
        Length of a ``vector``.
    """

    name: str
    qualified: str
    kind: str
    default: Any
    description: str
    unit: str
    bounds: tuple[tuple[str, float], ...]
    optional: bool
    choices: tuple | None
    size: int | None
    aliases: tuple[str, ...]
    annotation: Any
    field: Any = None

    def range_text(self) -> str:
        """``"> 0 s"``, ``"0..50"``, or ``""`` when unbounded."""
        unit = f" {self.unit}" if self.unit else ""
        b = dict(self.bounds)
        if "ge" in b and "le" in b:
            lo, hi = b["ge"], b["le"]
            return (f"{lo:g}..{hi:g}{unit}" if self.kind == "int"
                    else f"[{lo:g}, {hi:g}]{unit}")
        parts = [f"{op} {v:g}" for key, op in (("ge", ">="), ("gt", ">"), ("le", "<="),
                                              ("lt", "<")) if key in b for v in [b[key]]]
        return " and ".join(parts) + unit if parts else ""

    def expected(self) -> str:
        """What a valid value looks like, for messages and help texts."""
        text = {"float": "a number", "int": "a whole number", "bool": "true or false",
                "str": "a string", "vector": f"{self.size} numbers",
                "numbers": "numbers separated by commas",
                "points": "points x,y,z separated by ';'", "other": "a value"}.get(
                    self.kind, "")
        if self.kind == "choice":
            text = "one of " + ", ".join(repr(c) for c in self.choices or ())
        rng = self.range_text()
        if rng:
            text += f" ({rng})" if self.kind != "int" or ".." not in rng else f" in {rng}"
        elif self.unit and self.kind in ("float", "vector"):
            text += f" in {self.unit}"
        if self.optional:
            text += " or none"
        return text


def _unwrap(annotation: Any) -> tuple[Any, bool]:
    """(the annotation without ``None``, whether ``None`` is allowed)."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return annotation, False


def _kind(annotation: Any) -> tuple[str, tuple | None, int | None]:
    if annotation is bool:
        return "bool", None, None
    if annotation is int:
        return "int", None, None
    if annotation is float:
        return "float", None, None
    if annotation is str:
        return "str", None, None
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return "choice", typing.get_args(annotation), None
    if origin is tuple:
        args = typing.get_args(annotation)
        if len(args) == 2 and args[0] is float and args[1] is Ellipsis:
            return "numbers", None, None
        if (len(args) == 2 and args[1] is Ellipsis
                and typing.get_args(args[0]) == (float, float, float)):
            return "points", None, None
        if args and Ellipsis not in args and all(a is float for a in args):
            return "vector", None, len(args)
    return "other", None, None


def parameter_infos(model: type[BaseModel], owner: str = "") -> dict[str, ParameterInfo]:
    """The declared parameters of ``model`` by field name (``owner`` prefixes ``qualified``)."""
    out = {}
    for name, f in model.model_fields.items():
        inner, optional = _unwrap(f.annotation)
        kind, choices, size = _kind(inner)
        bounds = []
        for m in f.metadata:
            for key, cls in (("ge", at.Ge), ("gt", at.Gt), ("le", at.Le), ("lt", at.Lt)):
                if isinstance(m, cls):
                    bounds.append((key, float(getattr(m, key))))
        extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
        out[name] = ParameterInfo(
            name=name, qualified=f"{owner}.{name}" if owner else name, kind=kind,
            default=f.default, description=f.description or "", unit=str(extra.get("unit", "")),
            bounds=tuple(bounds), optional=optional, choices=choices, size=size,
            aliases=tuple(extra.get("aliases", ())), annotation=f.annotation, field=f)
    return out


_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def parse_text(info: ParameterInfo, text: str) -> Any:
    """A value written as text (the command line) in the parameter's type; text that does not
    parse is returned as it is, for the schema to refuse with its usual message."""
    raw = text.strip()
    if info.optional and raw.lower() in ("none", "default", ""):
        return None
    try:
        if info.kind == "float":
            return float(raw)
        if info.kind == "int":
            return int(raw)
        if info.kind == "bool":
            if raw.lower() in _TRUE:
                return True
            if raw.lower() in _FALSE:
                return False
            return raw
        if info.kind == "vector":
            return tuple(float(v) for v in raw.split(","))
        if info.kind == "numbers":
            return tuple(float(v) for v in raw.split(","))
    except ValueError:
        return raw
    return raw


def describe(info: ParameterInfo) -> str:
    """One line for help texts: description, what it takes, the default."""
    default = info.default
    if default is None:
        shown = "none"
    elif info.kind in ("vector", "numbers"):
        shown = ",".join(f"{v:g}" for v in default)
    elif info.kind == "points":
        shown = ";".join(",".join(f"{v:g}" for v in p) for p in default)
    else:
        shown = repr(default)
    return f"{info.description}; {info.expected()}; default {shown}"


def _message(error: dict, infos: Mapping[str, ParameterInfo], owner: str) -> str:
    loc = error.get("loc") or ()
    name = str(loc[0]) if loc else ""
    prefix = f"{owner}." if owner else ""
    if error["type"] == "extra_forbidden":
        from cosim.engine.suggest import did_you_mean

        known = ", ".join(infos) or "none"
        return (f"unknown parameter {prefix}{name}{did_you_mean(name, list(infos))}; "
                f"{owner or 'this'} takes: {known}")
    info = infos.get(name)
    value = error.get("input")
    if info is None:  # a whole-model check
        return str(error.get("msg", "invalid value")).removeprefix("Value error, ")
    shown = f"{prefix}{name} = {value!r}"
    what = f"{prefix}{name} takes {info.expected()}"
    if error["type"] in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return (f"{shown} is outside its range ({info.range_text()})"
                f"{': ' + info.description if info.description else ''}")
    if error["type"] == "value_error":  # a validator's own message says it all
        return str(error.get("msg", "")).removeprefix("Value error, ")
    return f"{shown} is not valid: {what}"


def validate(model: type[Schema], values: Mapping[str, Any], owner: str = "",
             from_strings: bool = False) -> Schema:
    """``model(**values)``, or a :class:`ParameterError` whose message names every bad value
    with its owner (``obs.psi = -1.0 is outside its range (> 0 s): ...``).

    ``from_strings`` parses text values (the command line) before checking them.
    """
    try:
        if from_strings:
            return model.model_validate_strings(dict(values))
        return model.model_validate(dict(values))
    except ValidationError as exc:
        raise ParameterError(validation_message(exc, model, owner)) from None


def check_value(info: ParameterInfo, value: Any, where: str = "") -> Any:
    """``value`` checked against one declared parameter alone (type, range, validators), as
    the schema would store it; ParameterError naming ``where`` (default the parameter)."""
    from typing import Annotated

    from pydantic import TypeAdapter

    try:
        return TypeAdapter(Annotated[info.field.annotation, info.field]).validate_python(value)
    except ValidationError as exc:
        owner = info.qualified.rpartition(".")[0]
        text = "; ".join(dict.fromkeys(_message({**e, "loc": (info.name,)}, {info.name: info},
                                                 owner) for e in exc.errors()))
        if where:
            text = text.replace(f"{info.qualified} = ", f"{where} = ", 1)
        raise ParameterError(text) from None


def validation_message(exc: ValidationError, model: type[BaseModel], owner: str = "") -> str:
    """pydantic's errors as one message in the words of :func:`validate`."""
    infos = parameter_infos(model)
    return "; ".join(dict.fromkeys(_message(e, infos, owner) for e in exc.errors()))
