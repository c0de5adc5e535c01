"""The options schema of a closed loop: every option and default declared once, validated before
anything runs.

:class:`LoopOptions` holds the loop-level options (path, planner, step, plant resolution and
cable data, disturbances, which elements) and the parameters of its elements by name. Element
parameters are declared by each element class (:class:`cosim.control.LoopElement`'s
``Parameters``); here they are addressed as ``slot.name`` (``obs.psi``, ``ctrl.bandwidth``) or
by their bare name or alias when that is unique in the loop (``psi``, ``dob``)::

    LoopOptions(cable_density=0.0456, psi=0.3)            # obs.psi
    LoopOptions(controller="mypkg.control:PlainPD", observer=None, params={"ctrl.kp": 30.0})

Plant FMU parameters (``plant_parameters``) are checked against the FMU's own variable table
(:mod:`cosim.loop.plant_parameters`); they change the plant only, so they are a model mismatch
for the controller's nominal model.
A bad value raises :class:`~cosim.control.ParameterError` naming the option, its range and the
value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    PrivateAttr,
    ValidationError,
    model_validator,
)

from cosim.control.element import (
    BUILTIN,
    ROLES,
    Equilibrium,
    LoopContext,
    LoopElement,
    element_spec,
    load_element,
)
from cosim.control.parameters import (
    ParameterError,
    ParameterInfo,
    Schema,
    parameter,
    parameter_infos,
    validation_message,
)
from cosim.engine.suggest import did_you_mean
from cosim.loop.codec import parse_numbers, parse_points
from cosim.loop.plant_parameters import (
    PLANT_OWNED,
    PLANT_PINNED,
    check_plant_parameters,
    owned_values,
)
from cosim.loop.wiring import route
from cosim.robot.trajectory import PLANNERS, paper_triangle
from fmus.table import load_table

__all__ = [
    "DEFAULT_CONTROLLER",
    "DEFAULT_OBSERVER",
    "ElementSetup",
    "LoopOptions",
    "element_plan",
    "loop_parameters",
]

DEFAULT_CONTROLLER = BUILTIN["heavy"]
DEFAULT_OBSERVER = BUILTIN["heavy-dob"]
#: the loop options that add a disturbance element, and the element parameter each sets
SHORTHANDS = {"gust": (BUILTIN["gust"], "amplitude"), "noise": (BUILTIN["speed-noise"], "sigma"),
              "torque_disturbance": (BUILTIN["torque-step"], "amplitude")}

_WAYPOINTS, _DURATIONS = paper_triangle()
_TABLE = load_table().by_name()


def _bounds(name: str) -> dict[str, float]:
    v = _TABLE[name]
    return {k: getattr(v, attr) for k, attr in (("ge", "min"), ("le", "max"))
            if getattr(v, attr) is not None}


def _points(value: Any) -> Any:
    if isinstance(value, str):
        return parse_points(value, "waypoints")
    return np.asarray(value, dtype=float).tolist() if isinstance(value, np.ndarray) else value


def _check_points(value: tuple) -> tuple:
    if len(value) < 2 or not np.all(np.isfinite(value)):
        raise ValueError("waypoints needs at least two finite points x,y,z in metres (start "
                         "and end), e.g. \"10,10,5;30,25,10\"")
    return value


def _numbers(value: Any) -> Any:
    if isinstance(value, str):
        return parse_numbers(value, "durations")
    return np.asarray(value, dtype=float).tolist() if isinstance(value, np.ndarray) else value


def _check_durations(value: tuple) -> tuple:
    if not value or not all(np.isfinite(d) and d > 0 for d in value):
        raise ValueError(f"durations {list(value)}: every duration must be a positive number "
                         "of seconds, one per edge")
    return value


Points = Annotated[tuple[tuple[float, float, float], ...], BeforeValidator(_points),
                   AfterValidator(_check_points)]
Durations = Annotated[tuple[float, ...], BeforeValidator(_numbers),
                      AfterValidator(_check_durations)]


def _none_word(value: Any) -> Any:
    return None if isinstance(value, str) and value.strip().lower() in ("", "none") else value


def _full_spec(value: Any) -> Any:
    """A built-in element's short name (``paper``) as its ``module:Class``."""
    return BUILTIN.get(value, value) if isinstance(value, str) else value


class LoopOptions(Schema):
    """Everything that defines one closed-loop run; the defaults are the paper's scenario (the
    triangle p1 -> p2 -> p3 -> p1 in 10/5/5 s, quintic planning, Table 1's cables) with the
    best controller: the heavy-cable one with its disturbance observer (``controller="paper",
    observer="dob"`` is the paper's eq. 10 with the paper's observer)."""

    planner: Literal[*PLANNERS] = parameter("quintic", "transition planner of the path")
    waypoints: Points = parameter(tuple(map(tuple, _WAYPOINTS.tolist())),
                                  "path from start to end, 'x,y,z;x,y,z;...'", "m", strict=False)
    durations: Durations = parameter(tuple(_DURATIONS.tolist()),
                                     "duration of each edge, '10,5,5'", "s", strict=False)
    step: float = parameter(LoopContext.model_fields["step"].default, "communication step",
                            "s", gt=0)
    nodes: int = parameter(_TABLE["N_nodes"].start, "lumped masses per cable in the plant",
                           **_bounds("N_nodes"))
    cable_density: float = parameter(
        _TABLE["cable.rho"].start, "cable linear density, plant and nominal model (Table 1 "
        "prints 0.456; a 3 mm steel rope weighs 0.0456)", "kg/m", **_bounds("cable.rho"))
    cable_damping: float = parameter(
        20.0, "damping of each cable segment in the plant: about 2 % modal damping of the "
        "cable-stretch modes (Table 1's 0.2 leaves them undamped, see docs)", "N.s/m",
        **_bounds("cable.c"))
    gust: float = parameter(0.0, "peak of a 1 - cos gust along x, 2 s before the first turning "
                            "point (0: none)", "N")
    noise: float = parameter(0.0, "standard deviation of motor-speed noise (0: none)", "rad/s",
                             ge=0)
    torque_disturbance: float = parameter(
        0.0, "torque step at every motor from a quarter of the run (0: none)", "N.m")
    drive_friction: float = parameter(
        _TABLE["motor[1].tau_coulomb"].start, "Coulomb friction torque of every drive in the "
        "plant, tau tanh(omega/motor.omega_coulomb) against the motor speed (0: none, as in "
        "Table 1; the controller's model has none)", "N.m", **_bounds("motor[1].tau_coulomb"))
    seed: int = parameter(0, "seed of the random elements (speed noise)", ge=0)
    controller: Annotated[str, BeforeValidator(_full_spec)] = parameter(
        DEFAULT_CONTROLLER, "the controller element, package.module:Class, file.py:Class or a "
        f"built-in name ({', '.join(BUILTIN)})")
    observer: Annotated[str | None, BeforeValidator(_none_word),
                        BeforeValidator(_full_spec)] = parameter(
        DEFAULT_OBSERVER, "the observer element (none: no observer)")
    elements: Annotated[tuple[str, ...], BeforeValidator(
        lambda v: tuple(map(_full_spec, v)) if isinstance(v, list | tuple) else v)] = parameter(
        (), "further elements (sensors, actuators, disturbances), package.module:Class",
        strict=False)
    params: dict[str, Any] = parameter(
        {}, "element parameters by name: slot.name (obs.psi) or a unique bare name (psi)",
        strict=False)
    plant_parameters: Annotated[dict[str, Any], AfterValidator(
        check_plant_parameters)] = parameter(
        {}, "plant FMU parameters by FMU name, motor[*].A for every index (the plant only: "
        "a model mismatch; "
        f"{', '.join(k for k, o in PLANT_OWNED.items() if o not in PLANT_PINNED)} too, over "
        "their loop options)", strict=False)

    _setups: tuple[ElementSetup, ...] = PrivateAttr(default=())

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ParameterError(validation_message(exc, LoopOptions)) from None

    # ------------------------------------------------------------------ validation
    @model_validator(mode="before")
    @classmethod
    def _element_parameters(cls, data: Any) -> Any:
        """Route element parameters given as keywords into ``params`` under their qualified
        names (``LoopOptions(psi=0.3)`` -> ``params={"obs.psi": 0.3}``)."""
        if not isinstance(data, Mapping):
            return data
        data = dict(data)
        plan = element_plan(data)
        given = data.get("params") or {}
        if not isinstance(given, Mapping):
            raise ValueError(f"params = {given!r}: give a mapping name -> value")
        params: dict[str, Any] = {}
        for source in (given, {k: data.pop(k) for k in list(data) if k not in cls.model_fields}):
            for name, value in source.items():
                params[_qualify(str(name), plan)] = value
        for slot, _, _, owned in plan:
            for pname, option in owned.items():
                if f"{slot}.{pname}" in params:
                    raise ValueError(f"{slot}.{pname} is set by the loop option {option!r}; "
                                     "set that instead")
        data["params"] = params
        return data

    @model_validator(mode="after")
    def _resolve_elements(self) -> LoopOptions:
        if len(self.durations) != len(self.waypoints) - 1:
            raise ValueError(f"durations gives {len(self.durations)} values for "
                             f"{len(self.waypoints) - 1} edges (one per edge: one fewer than "
                             "the waypoints)")
        context = self.context()
        setups = []
        for slot, spec, element, owned in element_plan(self.model_dump(exclude={"params"})):
            given = {name.partition(".")[2]: v for name, v in self.params.items()
                     if name.partition(".")[0] == slot}
            given.update({p: getattr(self, option) for p, option in owned.items()})
            params = element.configure(given, context, owner=slot)
            setups.append(ElementSetup(slot, spec, element, params, frozenset(owned)))
        route([(s.slot, s.cls) for s in setups])  # every signal read is written before
        self._setups = tuple(setups)
        return self

    # ------------------------------------------------------------------ views
    @property
    def element_setups(self) -> tuple[ElementSetup, ...]:
        """The loop's elements in loop order, their parameters validated and resolved."""
        return self._setups

    def element(self, slot: str) -> ElementSetup | None:
        """The element in ``slot`` (``ctrl``, ``obs``, ...), or None."""
        return next((s for s in self._setups if s.slot == slot), None)

    def param(self, qualified: str, default: Any = None) -> Any:
        """The resolved value of an element parameter ``slot.name`` (``default`` when the loop
        has no such element or parameter)."""
        slot, _, name = qualified.partition(".")
        setup = self.element(slot)
        return default if setup is None else getattr(setup.params, name, default)

    def context(self, equilibrium: Equilibrium | Mapping | None = None) -> LoopContext:
        """The context the elements of this loop get (with the plant's equilibrium at the
        start, once it is known)."""
        if equilibrium is not None and not isinstance(equilibrium, Equilibrium):
            equilibrium = Equilibrium(**{k: tuple(map(float, np.asarray(equilibrium[k])))
                                         for k in Equilibrium.model_fields})
        return LoopContext(cable_rho=self.cable_density, r_start=tuple(self.waypoints[0]),
                           step=self.step, durations=self.durations, seed=self.seed,
                           equilibrium=equilibrium)

    @property
    def stop_time(self) -> float:
        """The path's end (s)."""
        return float(np.sum(self.durations))

    def plant_values(self) -> dict[str, Any]:
        """The plant FMU's start values of this loop: the options it owns (``PLANT_OWNED``),
        then ``plant_parameters`` with wildcards expanded."""
        owned = {option: getattr(self, option) for option in PLANT_OWNED.values()}
        owned["waypoints"] = self.waypoints[0]  # the plant starts at the first waypoint
        values = owned_values(owned)
        values.update(self.plant_parameters)
        return values

    def replace(self, **changes: Any) -> LoopOptions:
        """A copy with some options or element parameters changed (validated again)."""
        data = self.model_dump()
        params = dict(data.pop("params"))
        params.update(changes.pop("params", {}))
        data.update({k: v for k, v in changes.items() if k in type(self).model_fields})
        plan = element_plan(data)
        for name, value in changes.items():
            if name not in type(self).model_fields:
                params[_qualify(name, plan)] = value
        return LoopOptions(**data, params=params)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form with every element parameter resolved (``params`` lists them all
        by qualified name; ``LoopOptions(**as_dict())`` is the same loop)."""
        d = self.model_dump(mode="json", exclude={"params"})
        d["waypoints"] = [list(p) for p in self.waypoints]
        d["durations"] = list(self.durations)
        d["params"] = {f"{s.slot}.{k}": (list(v) if isinstance(v, tuple) else v)
                       for s in self._setups for k, v in s.params.model_dump().items()
                       if k not in s.owned}
        return d


@dataclass(frozen=True)
class ElementSetup:
    """One element of a loop: its slot (the slave's name), class, and parameters (validated,
    derived defaults resolved, checked)."""

    slot: str
    spec: str
    cls: type[LoopElement]
    params: Schema
    owned: frozenset[str] = field(default_factory=frozenset)

    def build(self, context: LoopContext) -> LoopElement:
        """The element for ``context``."""
        element = self.cls(context, **self.params.model_dump())
        element.name = self.slot
        return element


def element_plan(data: Mapping[str, Any]) -> list[tuple[str, str, type[LoopElement], dict]]:
    """(slot, spec, class, {element parameter: loop option owning it}) of every element the raw
    options ``data`` name, in loop order."""
    fields = LoopOptions.model_fields
    plan: list[tuple[str, str, type[LoopElement], dict]] = []

    def add(spec: Any, role: str | None, slot: str | None = None, owned: dict | None = None,
            what: str = "elements") -> None:
        cls = load_element(spec)
        if role is not None and cls.role != role:
            raise ValueError(f"{what} = {element_spec(cls)!r} is an element of role {cls.role}; "
                             f"{what} takes a {role}")
        if role is None and cls.role in ("controller", "observer"):
            raise ValueError(f"elements: {element_spec(cls)} is a {cls.role}; give it as "
                             f"{cls.role} = ...")
        name = slot or cls.default_slot()
        if any(name == p[0] for p in plan):
            raise ValueError(f"two elements in slot {name!r}: give one of them another `slot`")
        plan.append((name, element_spec(cls) if isinstance(spec, type) or spec in BUILTIN
                     else spec, cls, owned or {}))

    add(data.get("controller", fields["controller"].default), "controller", "ctrl",
        what="controller")
    observer = _none_word(data.get("observer", fields["observer"].default))
    if observer is not None:
        add(observer, "observer", "obs", what="observer")
    for option, (spec, pname) in SHORTHANDS.items():
        value = data.get(option, 0.0)
        if isinstance(value, int | float) and not isinstance(value, bool) and value:
            add(spec, None, owned={pname: option})
    extra = data.get("elements") or ()
    for spec in [extra] if isinstance(extra, str) else extra:
        add(spec, None)
    return sorted(plan, key=lambda p: ROLES.index(p[2].role))


def _names_of(cls: type[LoopElement]) -> dict[str, str]:
    """Parameter names and aliases of an element class -> field name."""
    out = {}
    for name, info in parameter_infos(cls.Parameters).items():
        out[name] = name
        out.update(dict.fromkeys(info.aliases, name))
    return out


def _qualify(name: str, plan: list) -> str:
    """``psi`` -> ``obs.psi`` (unique bare name or alias), ``obs.dob`` -> ``obs.enabled``."""
    slots = {slot: _names_of(cls) for slot, _, cls, _ in plan}
    head, dot, tail = name.partition(".")
    if dot and head in slots:
        if tail in slots[head]:
            return f"{head}.{slots[head][tail]}"
        raise ValueError(f"unknown parameter {name!r}{did_you_mean(tail, slots[head])}: "
                         f"{head} takes {', '.join(sorted(set(slots[head].values()))) or 'none'}")
    hits = sorted({f"{slot}.{names[name]}" for slot, names in slots.items() if name in names})
    if len(hits) == 1:
        return hits[0]
    if hits:
        raise ValueError(f"parameter {name!r} is ambiguous in this loop ({', '.join(hits)}): "
                         "give the slot, e.g. " + hits[0])
    known = [f"{slot}.{n}" for slot, names in slots.items() for n in names]
    options = list(LoopOptions.model_fields)
    raise ValueError(f"unknown option or parameter {name!r}"
                     f"{did_you_mean(name, options + known + [k.split('.')[1] for k in known])}"
                     f"; loop options: {', '.join(options)}; element parameters: "
                     f"{', '.join(known) or 'none'}")


def loop_parameters(opts: LoopOptions) -> dict[str, ParameterInfo]:
    """Every loop option and every element parameter of ``opts``'s loop, by the name the
    command line and sweeps use (loop options bare, element parameters qualified)."""
    out = {n: i for n, i in parameter_infos(LoopOptions).items() if n != "params"}
    for s in opts.element_setups:
        for name, info in parameter_infos(s.cls.Parameters, owner=s.slot).items():
            if name not in s.owned:
                out[info.qualified] = info
    return out
