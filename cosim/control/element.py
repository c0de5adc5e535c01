"""Loop elements as plug-ins: the base class of every controller, observer, estimator, filter
and disturbance between the trajectory and the plant.

Write one class and it works everywhere (``cablecam run``, ``reproduce``, ``sweep``,
``export-ssp`` and the sampled-loop linearization of ``dob-design``); a controller is shown in
the README, this is an actuator that loses a share of every torque command::

    from cosim.control import LoopElement, Schema, parameter

    class GearLoss(LoopElement):
        \"\"\"The drives deliver (1 - loss) of the commanded torque.\"\"\"

        role = "actuator"
        inputs = {"tau_in": "tau"}
        outputs = {"tau": "tau"}

        class Parameters(Schema):
            loss: float = parameter(0.05, "share of the torque lost in the gears", ge=0, lt=1)

        def step(self, t, h):
            return {"tau": (1 - self.params.loss) * self.input("tau_in")}

(``cablecam run --element mymodule:GearLoss --loss 0.1``).

What a class declares:

- ``role``: where it sits in the loop, one of :data:`ROLES` in their order (sensor elements
  act on the measurements before the controller, actuators on the commands after the observer,
  environment elements write plant inputs such as ``F_ext``);
- ``inputs`` and ``outputs``: its port stems and the loop signal each carries, from the
  vocabulary of :mod:`cosim.control.signals` (an output that is the element's own, recorded but
  not a loop signal, is a :class:`~cosim.control.signals.Signal`);
- ``Parameters``: a :class:`~cosim.control.parameters.Schema` of its parameters (name, type,
  default, unit, range, description), validated before anything runs;
- ``step(t, h)``: the outputs for ``t + h`` from the inputs (``self.input(stem)``), as
  ``{stem: vector}``; ``setup(start_time)``, ``save()`` and ``restore(state)`` for its internal
  state (rollback, linearization); ``initial(t)``, optional, the outputs at the start from the
  inputs there, for an element whose start outputs follow its inputs (a pass-through
  actuator: in initialization mode the master passes values through it).

Every element gets a :class:`LoopContext`: the nominal robot model (``self.robot``), the
communication step, the path's durations, the seed and the plant's initial equilibrium.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from cosim.control.parameters import Schema, parameter, validate
from cosim.control.signals import Signal, signal
from cosim.engine.slave import PySlave, SlaveError
from cosim.robot import CameraRobot
from cosim.robot.trajectory import paper_triangle

__all__ = [
    "BUILTIN",
    "PLUGIN_PREFIX",
    "ROLES",
    "Equilibrium",
    "FrozenState",
    "LoopContext",
    "LoopElement",
    "element_spec",
    "load_element",
    "plugin_file",
]

ROLES = ("sensor", "controller", "observer", "actuator", "environment")
"""Where an element sits, in loop order: sensors act on the measurements, then the controller,
the observer, actuators on the commands; environment elements only write plant inputs."""

_PAPER_WAYPOINTS, _PAPER_DURATIONS = paper_triangle()
_VECTOR4 = tuple[float, float, float, float]
_ZERO4 = (0.0, 0.0, 0.0, 0.0)


class FrozenState:
    """A part of an element's saved state (:meth:`LoopElement.save`) that a linearization
    holds fixed: a slowly adapting estimate (the frozen-parameter analysis of an adaptive
    loop). A rollback restores it as any other part; ``value`` is what was saved."""

    __slots__ = ("value",)

    def __init__(self, value: object) -> None:
        self.value = value


class Equilibrium(Schema):
    """The plant's static equilibrium at the start (heavy cables), per cable: what an element
    may start from (the names and meaning of :meth:`cosim.loop.plant.Plant.equilibrium`)."""

    tau_hold: _VECTOR4 = parameter(_ZERO4, "holding torques of the motors", "N.m")
    L0: _VECTOR4 = parameter(_ZERO4, "unstretched cable lengths at motor angle 0", "m")
    T_pulley: _VECTOR4 = parameter(_ZERO4, "tensions at the pulleys", "N")
    T_platform: _VECTOR4 = parameter(_ZERO4, "tensions at the platform", "N")
    T_low: _VECTOR4 = parameter(_ZERO4, "lowest tension along each cable", "N")
    L_chord: _VECTOR4 = parameter(_ZERO4, "chord lengths pulley to platform", "m")
    sag: _VECTOR4 = parameter(_ZERO4, "largest sag below the chord", "m")

    def array(self, name: str) -> np.ndarray:
        """One field as a numpy array."""
        return np.asarray(getattr(self, name), dtype=float)


class LoopContext(Schema):
    """What every element of a loop knows beyond its own parameters (the defaults: the paper's
    robot and triangle with Table 1's cables)."""

    cable_rho: float = parameter(CameraRobot.paper().cable_rho,
                                 "cable density of the nominal model", "kg/m", ge=0)
    r_start: tuple[float, float, float] = parameter(
        tuple(map(float, _PAPER_WAYPOINTS[0])), "start position of the platform", "m")
    step: float = parameter(1e-3, "communication step", "s", gt=0)
    durations: tuple[float, ...] = parameter(tuple(map(float, _PAPER_DURATIONS)),
                                             "duration of each edge of the path", "s")
    seed: int = parameter(0, "seed of every random element", ge=0)
    equilibrium: Equilibrium | None = parameter(
        None, "the plant's equilibrium at the start (None outside a loop)", strict=False)

    @cached_property
    def robot(self) -> CameraRobot:
        """The nominal model: Table 1 with the loop's cable density, at the start pose."""
        return CameraRobot.paper().replace(cable_rho=float(self.cable_rho),
                                           start=np.array(self.r_start, dtype=float))


class NoParameters(Schema):
    """An element without parameters."""


def _ports(spec: Mapping[str, str | Signal], where: str) -> dict[str, Signal]:
    out = {}
    for stem, sig in spec.items():
        if not re.fullmatch(r"[A-Za-z_]\w*", stem):
            raise TypeError(f"{where}: port stem {stem!r} must be an identifier")
        out[stem] = sig if isinstance(sig, Signal) else signal(sig)
    return out


def _names(stem: str, sig: Signal) -> list[str]:
    return [stem] if sig.size == 1 else [f"{stem}[{k}]" for k in range(1, sig.size + 1)]


class LoopElement(PySlave):
    """Base class of a loop element (see the module docstring for what a subclass declares).

    Parameters
    ----------
    context : LoopContext, optional
        The loop around it (default: the paper's robot and triangle, no plant equilibrium).
    **parameters
        Its parameters by name; validated against ``Parameters``, derived defaults filled in
        by :meth:`resolve`, then :meth:`check`-ed.
    """

    role: ClassVar[str] = "controller"
    #: the slave's name in a loop for roles other than controller ("ctrl") and observer ("obs")
    slot: ClassVar[str] = ""
    inputs: ClassVar[Mapping[str, str | Signal]] = {}
    outputs: ClassVar[Mapping[str, str | Signal]] = {}
    #: whether the outputs depend directly on the inputs of the same step
    direct_feedthrough: ClassVar[bool] = True
    Parameters: ClassVar[type[Schema]] = NoParameters

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        where = f"{cls.__module__}.{cls.__qualname__}"
        if cls.role not in ROLES:
            raise TypeError(f"{where}: role {cls.role!r} is not one of {', '.join(ROLES)}")
        ins, outs = _ports(cls.inputs, where), _ports(cls.outputs, where)
        both = sorted(set(ins) & set(outs))
        if both:
            raise TypeError(f"{where}: {both} are both inputs and outputs; give the output "
                            "another stem (e.g. tau1 in, tau out)")
        if not (isinstance(cls.Parameters, type) and issubclass(cls.Parameters, Schema)):
            raise TypeError(f"{where}: Parameters must subclass cosim.control.Schema")

    def __init__(self, context: LoopContext | None = None, **parameters: Any) -> None:
        self.context = context if context is not None else LoopContext()
        self.params = self.configure(parameters, self.context)
        self._in = {stem: (sig, _names(stem, sig))
                    for stem, sig in _ports(self.inputs, type(self).__name__).items()}
        self._out = {stem: (sig, _names(stem, sig))
                     for stem, sig in _ports(self.outputs, type(self).__name__).items()}
        super().__init__(
            {n: (0.0, sig.unit or None) for sig, names in self._in.values() for n in names},
            {n: (0.0, sig.unit or None) for sig, names in self._out.values() for n in names},
            feedthrough=self.direct_feedthrough)
        # each stem's place in the value array (its names are declared in a row)
        self._in_at = {stem: self._stem_slice(names) for stem, (_, names) in self._in.items()}
        self._out_at = {stem: (sig.size, self._stem_slice(names))
                        for stem, (sig, names) in self._out.items()}
        # inputs first, then outputs, each in declaration order (PySlave's array)
        self._n_inputs = sum(sig.size for sig, _ in self._in.values())
        self._n_outputs = sum(sig.size for sig, _ in self._out.values())

    def _stem_slice(self, names: list[str]) -> slice:
        positions = [self.index_of(n) for n in names]
        assert positions == list(range(positions[0], positions[0] + len(names)))
        return slice(positions[0], positions[0] + len(names))

    # ------------------------------------------------------------------ parameters
    @classmethod
    def configure(cls, parameters: Mapping[str, Any], context: LoopContext,
                  owner: str = "") -> Schema:
        """The validated, resolved and checked parameters (ParameterError naming the bad one;
        ``owner`` prefixes names in messages, e.g. ``obs``)."""
        params = validate(cls.Parameters, parameters, owner or cls.default_slot())
        params = cls.resolve(params, context)
        cls.check(params, context)
        return params

    @classmethod
    def resolve(cls, params: Schema, context: LoopContext) -> Schema:
        """Fill in derived defaults (a ``None`` that depends on the context); default: as is."""
        return params

    @classmethod
    def check(cls, params: Schema, context: LoopContext) -> None:
        """Refuse parameter values that cannot work in ``context`` (ValueError naming the
        parameter); called before any run."""

    @classmethod
    def default_slot(cls) -> str:
        """The slave name this element gets in a loop."""
        if cls.role == "controller":
            return "ctrl"
        if cls.role == "observer":
            return "obs"
        return cls.slot or re.sub(r"(?<!^)(?=[A-Z])", "_", cls.__name__.lstrip("_")).lower()

    @classmethod
    def signal_ports(cls, which: str) -> dict[str, str]:
        """Port stem -> loop signal for ``which`` = ``"inputs"`` or ``"outputs"`` (the
        element's own outputs, which are no loop signal, left out)."""
        spec = cls.inputs if which == "inputs" else cls.outputs
        return {stem: s for stem, s in spec.items() if isinstance(s, str)}

    # ------------------------------------------------------------------ in the loop
    @property
    def robot(self) -> CameraRobot:
        """The nominal robot model of the context."""
        return self.context.robot

    def port_names(self, stem: str) -> list[str]:
        """The scalar port names of an input or output stem (``X`` -> ``X[1]``.. ``X[3]``)."""
        entry = self._in.get(stem) or self._out.get(stem)
        if entry is None:
            raise KeyError(f"{type(self).__name__} has no port {stem!r}")
        return entry[1]

    def input(self, stem: str) -> np.ndarray:
        """The current value of the input ``stem`` as a vector."""
        return self.value_array[self._in_at[stem]].copy()

    @property
    def input_values(self) -> np.ndarray:
        """Every input, stems in declaration order (:meth:`input_slice` says where each is): a
        live view of the element's values, for a hot path that reads them without copies. The
        array is never replaced (a rollback restores it in place), so a compiled kernel may keep
        its address from ``setup`` on."""
        return self.value_array[:self._n_inputs]

    @property
    def output_values(self) -> np.ndarray:
        """Every output, stems in declaration order (:meth:`output_slice`): a live view as
        :attr:`input_values`. A ``step`` that wrote its outputs here returns None."""
        return self.value_array[self._n_inputs:self._n_inputs + self._n_outputs]

    def input_slice(self, stem: str) -> slice:
        """Where the input ``stem`` lies in :attr:`input_values`."""
        return self._in_at[stem]

    def output_slice(self, stem: str) -> slice:
        """Where the output ``stem`` lies in :attr:`output_values`."""
        where = self._out_at[stem][1]
        return slice(where.start - self._n_inputs, where.stop - self._n_inputs)

    def step(self, t: float, h: float) -> Mapping[str, Any] | None:
        """The outputs for ``t + h`` by stem (vectors), from ``self.input(...)``."""
        raise NotImplementedError

    def initial(self, t: float) -> Mapping[str, Any] | None:
        """In initialization mode: the outputs at the start time ``t`` by stem, from
        ``self.input(...)`` (called whenever the master has set new inputs; leave internal
        state untouched). Default: None, the outputs keep what ``setup`` wrote."""
        return None

    def initial_outputs(self, t: float) -> None:
        self.write(self.initial(t) or {})

    def write(self, outputs: Mapping[str, Any]) -> None:
        """Set outputs by stem (vectors): what ``step`` returns, or, in ``setup``, the outputs
        at the start time (the values consumers and the record see before the first step)."""
        reals, at = self.value_array, self._out_at
        for stem, value in outputs.items():
            size, where = at[stem]
            vec = np.asarray(value, dtype=float)
            if vec.shape != (size,):
                vec = np.broadcast_to(vec, (size,))
            reals[where] = vec

    def do_step(self, t: float, h: float) -> None:
        try:
            result = self.step(t, h)
        except Exception as exc:
            raise SlaveError(f"{self.name}: step at t = {t:.6g} s failed: {exc}") from exc
        self.write(result or {})
        self.time = t + h


BUILTIN = {
    "paper": "cosim.control.feedforward:FeedForwardController",
    "heavy": "cosim.control.heavy_cable:HeavyCableController",
    "dob": "cosim.control.observer:DisturbanceObserver",
    "heavy-dob": "cosim.control.observer:HeavyCableObserver",
    "gust": "cosim.control.disturbances:Gust",
    "speed-noise": "cosim.control.disturbances:SpeedNoise",
    "torque-step": "cosim.control.disturbances:TorqueDisturbance",
}
"""Short names of the elements that come with cablecam (``--controller paper``)."""


PLUGIN_PREFIX = "cablecam_plugin_"
"""The module of a plug-in loaded from a file path is ``cablecam_plugin_<hash of the path>``."""


def element_spec(cls: type[LoopElement]) -> str:
    """``"module:Class"``, the text that names ``cls`` to :func:`load_element`."""
    return f"{cls.__module__}:{cls.__qualname__}"


def plugin_file(cls: type[LoopElement]) -> Path | None:
    """The file a plug-in named by path (``path/to/file.py:Class``) was loaded from, or None
    for a class of an importable module. Its module name, :data:`PLUGIN_PREFIX` and a hash,
    is known only to the process that loaded it: whatever runs the class elsewhere (an
    exported FMU) must carry this file under that name."""
    if not cls.__module__.startswith(PLUGIN_PREFIX):
        return None
    module = sys.modules.get(cls.__module__)
    origin = getattr(module, "__file__", None)
    return Path(origin) if origin else None


def load_element(spec: str | type[LoopElement]) -> type[LoopElement]:
    """The element class named by ``"package.module:Class"`` or ``"path/to/file.py:Class"``
    (a class is returned as it is); ValueError saying what is wrong."""
    if isinstance(spec, type):
        if not issubclass(spec, LoopElement):
            raise ValueError(f"{spec.__qualname__} is not a cosim.control.LoopElement")
        return spec
    text = BUILTIN.get(str(spec), str(spec))
    module_name, colon, attr = text.rpartition(":")
    if not colon or not module_name or not attr:
        raise ValueError(f"element {text!r}: write it as package.module:Class, "
                         "path/to/file.py:Class or one of the built-in names "
                         f"{', '.join(BUILTIN)}")
    try:
        if module_name.endswith(".py"):
            path = Path(module_name).resolve()
            if not path.is_file():
                raise FileNotFoundError(f"no file {path}")
            key = PLUGIN_PREFIX + hashlib.sha256(str(path).encode()).hexdigest()[:12]
            module = sys.modules.get(key)
            if module is None:
                loader = importlib.util.spec_from_file_location(key, path)
                module = importlib.util.module_from_spec(loader)
                sys.modules[key] = module
                loader.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except Exception as exc:
        raise ValueError(f"element {text!r}: cannot import {module_name}: "
                         f"{type(exc).__name__}: {exc}") from None
    cls = module
    for part in attr.split("."):
        cls = getattr(cls, part, None)
        if cls is None:
            from cosim.engine.suggest import did_you_mean

            known = [n for n, v in vars(module).items()
                     if isinstance(v, type) and issubclass(v, LoopElement)]
            raise ValueError(f"element {text!r}: {module_name} has no {attr!r}"
                             f"{did_you_mean(attr, known)}")
    if not (isinstance(cls, type) and issubclass(cls, LoopElement)):
        raise ValueError(f"element {text!r} is not a cosim.control.LoopElement subclass")
    return cls

