"""The FMUs' variables as SSP sees them (their SSP types, units, whether a start value may
be set, the checks of a connection) and parameter values to and from their ``ssv`` literals;
shared by the reader and the writer."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import read_model_description

from cosim.engine.ssp.description import ParameterValue, SspConnection

__all__ = ["FmuVariables", "check_connection", "decode_value", "encode_value", "format_double"]

# FMI variable types -> SSP types (FMI 3 names included for a clear error message later).
_SSP_TYPE = {"Real": "Real", "Float32": "Real", "Float64": "Real", "Integer": "Integer",
             "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
             "Int32": "Integer", "Boolean": "Boolean", "String": "String",
             "Enumeration": "Enumeration"}
_INT32 = (-(2**31), 2**31 - 1)  # range of xs:int (ssv:Integer)


class FmuVariables:
    """The variables of one FMU file, looked up by name."""

    def __init__(self, path: Path, where: str) -> None:
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:
            raise ValueError(f"{where}: cannot read the model description of {path}: {exc}") \
                from exc
        if md.coSimulation is None:
            raise ValueError(f"{where}: {path.name} has no co-simulation interface")
        self.path = path
        self.fmi_version = md.fmiVersion
        self.variables = {v.name: v for v in md.modelVariables}
        self.units = {u.name: u for u in md.unitDefinitions}

    def variable(self, name: str, where: str) -> Any:
        """The FMU's variable ``name``; ValueError naming ``where`` and the FMU when it has none."""
        try:
            return self.variables[name]
        except KeyError:
            raise ValueError(f"{where}: {self.path.name} has no variable '{name}'") from None

    def ssp_type(self, var: Any, where: str) -> str:
        """The SSP type (``Real``, ``Integer``, ...) of ``var``; ValueError for an FMI type without
        an SSP 1.0 counterpart (``Int64``, ``Binary``, ...)."""
        kind = _SSP_TYPE.get(var.type)
        if kind is None:
            raise ValueError(f"{where}: variable '{var.name}' has unsupported type {var.type}")
        return kind

    @staticmethod
    def unit(var: Any) -> str | None:
        """The unit of ``var``: its own, else its declared type's, else None."""
        if var.unit:
            return var.unit
        return var.declaredType.unit if var.declaredType is not None else None

    def settable(self, var: Any) -> bool:
        """Whether a start value may be set before initialization (SSP 1.0, 5.3.3)."""
        if self.fmi_version == "1.0":
            return var.causality == "input" or var.start is not None
        return var.variability != "constant" and var.initial in ("exact", "approx")


def check_connection(con: SspConnection, fmus: Mapping[str, FmuVariables],
                     driven: set[str]) -> None:
    """Known components and variables, output -> input, same type, one driver per input."""
    where = f"connection {con}"
    for element in (con.start_element, con.end_element):
        if element not in fmus:
            raise ValueError(f"{where}: unknown component '{element}'")
    start_fmu, end_fmu = fmus[con.start_element], fmus[con.end_element]
    start = start_fmu.variable(con.start_connector, where)
    end = end_fmu.variable(con.end_connector, where)
    if start.causality != "output":
        raise ValueError(f"{where}: start '{con.start_element}.{con.start_connector}' is "
                         f"{start.causality}, not an output")
    if end.causality != "input":
        raise ValueError(f"{where}: end '{con.end_element}.{con.end_connector}' is "
                         f"{end.causality}, not an input")
    start_type, end_type = start_fmu.ssp_type(start, where), end_fmu.ssp_type(end, where)
    if start_type != end_type:
        raise ValueError(f"{where}: types differ ({start_type} -> {end_type})")
    key = f"{con.end_element}.{con.end_connector}"
    if key in driven:
        raise ValueError(f"{where}: input '{key}' is already connected")
    driven.add(key)



def format_double(x: float) -> str:
    """xs:double literal (round-trips exactly)."""
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(float(x))


def _a(kind: str) -> str:
    return ("an " if kind[0] in "AEIOU" else "a ") + kind


def encode_value(value: Any, kind: str, where: str) -> tuple[str, str]:
    """The ssv element name and value literal of ``value`` for a variable of SSP type ``kind``."""
    is_bool = isinstance(value, bool | np.bool_)
    if kind == "Real" and isinstance(value, numbers.Real) and not is_bool:
        return "Real", format_double(float(value))
    if kind == "Integer" and isinstance(value, numbers.Integral) and not is_bool:
        if not _INT32[0] <= int(value) <= _INT32[1]:
            raise ValueError(f"{where}: {value} is outside the 32-bit Integer range")
        return "Integer", str(int(value))
    if kind == "Boolean" and is_bool:
        return "Boolean", "true" if value else "false"
    if kind == "String" and isinstance(value, str):
        return "String", value
    if kind == "Enumeration":
        raise ValueError(f"{where}: Enumeration parameters are not supported")
    raise ValueError(f"{where}: {value!r} ({type(value).__name__}) does not fit "
                     f"{_a(kind)} variable")


def decode_value(parameter: Any, kind: str, unit: str | None, where: str) -> ParameterValue:
    """Typed value of an fmpy ``Parameter`` for a variable of SSP type ``kind``."""
    ptype, text = parameter.type, (parameter.value or "").strip()
    if ptype not in ("Real", "Integer", "Boolean", "String"):
        raise ValueError(f"{where}: {ptype or 'untyped'} parameter values are not supported")
    fits = {"Real": ("Real",), "Integer": ("Integer", "Real"), "Boolean": ("Boolean",),
            "String": ("String",)}
    if kind not in fits[ptype]:
        raise ValueError(f"{where}: {_a(ptype)} value does not fit {_a(kind)} variable")
    if ptype == "Real" and parameter.unit and unit and parameter.unit != unit:
        raise ValueError(f"{where}: unit '{parameter.unit}' differs from the variable's "
                         f"'{unit}' (no unit conversion)")
    try:
        if ptype == "Real":
            return float(text)
        if ptype == "Integer":
            return int(text) if kind == "Integer" else float(int(text))
        if ptype == "Boolean":
            return {"true": True, "1": True, "false": False, "0": False}[text]
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{where}: bad {ptype} value '{text}'") from exc
    return parameter.value or ""

