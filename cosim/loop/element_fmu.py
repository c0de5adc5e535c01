"""A loop's elements and its trajectory generator as FMI 2.0 Co-Simulation FMUs, so a closed loop
ships as an SSP and runs in third-party masters.

Any :class:`~cosim.control.LoopElement` class exports the same way (:func:`element_fmu`): the
FMU's inputs and outputs are the element's ports, its parameters are the element's declared
parameters (bare names: ``psi``, ``bandwidth``) plus the loop context every element gets
(``loop.cable_rho``, ``loop.r_start[k]``, ``loop.step``, ``loop.durations``, ``loop.seed`` and
the plant's equilibrium at the start, ``loop.equilibrium.tau_hold[i]`` ...), all derived from the
one schema. :func:`fmu_parameter_values` gives the values of one element in a loop, so the FMU
builds exactly the element the in-process loop builds. The trajectory FMU takes the path as
String parameters (``waypoints``, ``durations``, ``planner``; see :mod:`cosim.loop.codec`).

Schema fields map onto FMI types: numbers and flags as Real, Integer and Boolean; choices and
strings as String; a fixed-length vector as Real ``name[1]``.. ``name[n]``; a list of numbers as
a String (``"10.0,5.0,5.0"``, exact); a nested schema with its fields under ``name.``; anything
else as JSON text.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import fmus
from cosim.control.element import (
    LoopContext,
    LoopElement,
    element_spec,
    load_element,
    plugin_file,
)
from cosim.control.parameters import ParameterInfo, Schema, parameter_infos
from cosim.engine.fmu_export import FmuParameter, export_slave_fmu
from cosim.engine.slave import PySlave
from cosim.loop.codec import format_numbers, format_points, parse_numbers, parse_points
from cosim.loop.options import LoopOptions
from cosim.loop.trajectory_slave import TrajectorySlave
from cosim.robot.trajectory import PLANNERS, plan
from fmus.table import TABLE_PATH

__all__ = [
    "CONTEXT_PREFIX",
    "ElementFactory",
    "TrajectoryFactory",
    "element_factory",
    "element_fmu",
    "fmu_identifier",
    "fmu_parameter_values",
    "trajectory_factory",
    "trajectory_fmu",
    "trajectory_parameter_values",
]

CONTEXT_PREFIX = "loop."
_COSIM = Path(__file__).resolve().parents[1]


def _schema_of(info: ParameterInfo) -> type[Schema] | None:
    """The nested parameter set a field holds (``LoopContext.equilibrium``), or None."""
    for candidate in (info.annotation, *typing.get_args(info.annotation)):
        if isinstance(candidate, type) and issubclass(candidate, Schema):
            return candidate
    return None


def _fields(model: type[Schema], prefix: str) -> Iterator[tuple[str, ParameterInfo, str, int]]:
    """(FMU name, info, FMI type, vector index or 0) of every FMU parameter of ``model``."""
    for name, info in parameter_infos(model).items():
        full = f"{prefix}{name}"
        nested = _schema_of(info)
        if nested is not None:
            yield from _fields(nested, f"{full}.")
        elif info.kind == "vector":
            for k in range(1, info.size + 1):
                yield f"{full}[{k}]", info, "Real", k
        else:
            kind = {"float": "Real", "int": "Integer", "bool": "Boolean"}.get(info.kind, "String")
            yield full, info, kind, 0


def _to_fmu(model: type[Schema], values: dict[str, Any], prefix: str) -> dict[str, Any]:
    """FMU parameter values of a parameter set (``values`` as from ``model_dump()``)."""
    out: dict[str, Any] = {}
    for name, info in parameter_infos(model).items():
        full, value = f"{prefix}{name}", values.get(name)
        nested = _schema_of(info)
        if nested is not None:
            out.update(_to_fmu(nested, value or nested().model_dump(), f"{full}."))
        elif info.kind == "vector":
            out.update({f"{full}[{k + 1}]": float(v) for k, v in enumerate(value)})
        elif info.kind in ("float", "int", "bool"):
            out[full] = {"float": float, "int": int, "bool": bool}[info.kind](value)
        elif info.kind in ("str", "choice"):
            out[full] = str(value)
        elif info.kind == "numbers":
            out[full] = format_numbers(value)
        else:
            out[full] = json.dumps(value)
    return out


def _from_fmu(model: type[Schema], values: dict[str, Any], prefix: str) -> dict[str, Any]:
    """The parameter set's values from FMU parameter values (inverse of :func:`_to_fmu`)."""
    out: dict[str, Any] = {}
    for name, info in parameter_infos(model).items():
        full = f"{prefix}{name}"
        nested = _schema_of(info)
        if nested is not None:
            out[name] = _from_fmu(nested, values, f"{full}.")
        elif info.kind == "vector":
            out[name] = tuple(float(values[f"{full}[{k}]"]) for k in range(1, info.size + 1))
        elif info.kind in ("float", "int", "bool", "str", "choice"):
            out[name] = values[full]
        elif info.kind == "numbers":
            out[name] = tuple(parse_numbers(str(values[full]), full).tolist())
        else:
            out[name] = json.loads(str(values[full]))
    return out


def _defaults(model: type[Schema], prefix: str, instance: Schema) -> list[FmuParameter]:
    values = _to_fmu(model, instance.model_dump(), prefix)
    return [FmuParameter(name, kind, values[name],
                         info.description + (f" ({k})" if k else ""), info.unit)
            for name, info, kind, k in _fields(model, prefix)]


class ElementFactory:
    """The FMU side of one element class: its FMU parameters and the element for values."""

    def __init__(self, spec: str) -> None:
        self.cls = load_element(spec)
        context = LoopContext()
        params = self.cls.configure({}, context)
        self.description = (f"cablecam {self.cls.role} {self.cls.__qualname__}: "
                            + (inspect.getdoc(self.cls) or "").split("\n")[0])
        self.parameters = (_defaults(LoopContext, CONTEXT_PREFIX, context)
                           + _defaults(self.cls.Parameters, "", params))

    def make(self, values: dict[str, object]) -> PySlave:
        """The element for these FMU parameter values (its context and its parameters)."""
        context = LoopContext(**_from_fmu(LoopContext, values, CONTEXT_PREFIX))
        return self.cls(context, **_from_fmu(self.cls.Parameters, values, ""))


def element_factory(spec: str) -> ElementFactory:
    """The :class:`~cosim.engine.fmu_export.SlaveFactory` of the element class ``spec``."""
    return ElementFactory(spec)


class TrajectoryFactory:
    """The trajectory generator: X_d, V_d, A_d, J_d of the path planned from ``waypoints``,
    ``durations`` and ``planner`` (no inputs)."""

    description = "cablecam trajectory generator (planned path X_d, V_d, A_d, J_d)"

    def __init__(self, argument: str = "") -> None:
        defaults = trajectory_parameter_values(*(LoopOptions.model_fields[k].default
                                                 for k in ("waypoints", "durations", "planner")))
        self.parameters = (
            FmuParameter("waypoints", "String", defaults["waypoints"],
                         "waypoints 'x,y,z;x,y,z;...'", "m"),
            FmuParameter("durations", "String", defaults["durations"],
                         "duration of each edge 'd1,d2,...'", "s"),
            FmuParameter("planner", "String", defaults["planner"],
                         f"transition planner: {', '.join(PLANNERS)}"),
        )

    def make(self, values: dict[str, object]) -> PySlave:
        """The element for these FMU parameter values (its context and its parameters)."""
        waypoints = parse_points(str(values["waypoints"]), "waypoints")
        durations = parse_numbers(str(values["durations"]), "durations")
        return TrajectorySlave(plan(waypoints, durations, str(values["planner"])))


def trajectory_factory(argument: str = "") -> TrajectoryFactory:
    """The :class:`~cosim.engine.fmu_export.SlaveFactory` of the trajectory generator."""
    return TrajectoryFactory(argument)


def _out_dir() -> Path:
    return fmus.build_dir() / "python"


def _sources(cls: type | None = None) -> list[Path]:
    files = [*sorted(_COSIM.rglob("*.py")), TABLE_PATH]
    if cls is not None:
        own = inspect.getsourcefile(cls)
        if own is not None and Path(own).resolve() not in files:
            files.append(Path(own).resolve())
    return files


def fmu_identifier(cls: type[LoopElement]) -> str:
    """The model identifier of ``cls``'s FMU: ``Cablecam<Class>``, with a short hash of its
    module for classes from outside cablecam (two classes of one name stay apart)."""
    name = f"Cablecam{cls.__qualname__.replace('.', '_')}"
    if cls.__module__.split(".")[0] not in ("cosim", "analysis"):
        name += "_" + hashlib.sha256(element_spec(cls).encode()).hexdigest()[:6]
    return name


def element_fmu(spec: str | type[LoopElement], rebuild: bool = False) -> Path:
    """The FMU of an element class (built when missing or stale). A plug-in loaded from a
    file path travels in the FMU's resources under its module name, so the FMU imports it
    wherever it runs, also once the file is gone or from another working directory."""
    cls = load_element(spec)
    own = plugin_file(cls)
    return export_slave_fmu(fmu_identifier(cls), f"{__name__}:element_factory",
                            element_spec(cls), _out_dir(), _sources(cls), rebuild,
                            modules={cls.__module__: own} if own is not None else None)


def trajectory_fmu(rebuild: bool = False) -> Path:
    """The trajectory generator's FMU (built when missing or stale)."""
    return export_slave_fmu("CablecamTrajectory", f"{__name__}:trajectory_factory", "",
                            _out_dir(), _sources(), rebuild)


def fmu_parameter_values(element: LoopElement) -> dict[str, Any]:
    """The FMU parameter values that make ``element`` (its context and its parameters)."""
    cls = type(element)
    return {**_to_fmu(LoopContext, element.context.model_dump(), CONTEXT_PREFIX),
            **_to_fmu(cls.Parameters, element.params.model_dump(), "")}


def trajectory_parameter_values(waypoints: Any, durations: Any, planner: str) -> dict[str, Any]:
    """The trajectory FMU's parameter values for a path (exact text)."""
    return {"waypoints": format_points(waypoints), "durations": format_numbers(durations),
            "planner": str(planner)}
