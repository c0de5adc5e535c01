"""The loop's Python slaves as pythonfmu Co-Simulation slaves (FMI 2.0).

Each class here wraps one existing slave -- :class:`~cosim.loop.trajectory_slave.TrajectorySlave`,
:class:`~cosim.control.feedforward.FeedForwardController`,
:class:`~cosim.control.observer.DisturbanceObserver` -- and adds nothing to its logic: the FMU's
inputs and outputs are the slave's ports (same names, units in the descriptions), its
parameters are what the in-process loop passes to the slave's constructor, and ``do_step`` is
the slave's ``do_step``. What the in-process loop derives before the run (the plan from
waypoints, durations and planner; the nominal robot; the controller's initial tension choice
from the plant's holding torques) the FMU derives from its parameters in initialization, with
the loop's own :func:`cosim.loop.assembly.control_slaves`.

FMI details that matter to masters:

* parameters are ``fixed`` (set before or in initialization mode; SSP engines differ: Ecos
  applies its parameter set after ``fmi2EnterInitializationMode``), so the wrapped slave is
  (re)built lazily from the current parameter values whenever an output is read in
  initialization mode, and once more, for good, in ``exit_initialization_mode``;
* outputs are ``initial="exact"`` with the slave's start values; during initialization they
  already show the values at the start time (the trajectory's start point);
* ModelStructure lists every output with the ``dependencies`` the Python slave declares as
  feed-through (pythonfmu writes none, which FMI reads as "depends on every input" and would
  make the trajectory look feed-through); Gauss-Seidel masters order the slaves by it;
* invalid parameters (unknown planner, bad waypoint text, psi <= 0, ...) are logged as an
  fmi2Error message naming the FMU and instance, and the first ``fmi2DoStep`` is refused
  (fmi2Discard): pythonfmu 0.7 mishandles Python exceptions (see ``_fail``), so none leaves.

The classes are bases: an exported FMU's slave module defines a subclass with a unique name
(``cosim.engine.fmu_export``), because every Python FMU loaded in one process shares
``sys.modules``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from cosim.engine.slave import PySlave
from cosim.loop.assembly import LoopOptions, control_slaves
from cosim.loop.codec import format_numbers, format_points, parse_numbers, parse_points
from cosim.loop.trajectory_slave import TrajectorySlave
from cosim.robot.trajectory import paper_triangle, plan

__all__ = [
    "ControllerFmu",
    "ObserverFmu",
    "Parameter",
    "TrajectoryFmu",
    "WrappedSlaveFmu",
    "hold_namespace",
]

_HELD: list[dict] = []


def hold_namespace(namespace: dict) -> None:
    """Keep one more reference to an FMU slave module's namespace.

    pythonfmu 0.7's binary, at every ``fmi2Instantiate``, re-executes the slave module's code
    in the module's namespace to find the class and then releases a reference to that namespace
    it never owned (``Py_DECREF`` of ``PyModule_GetDict``'s borrowed result). A module whose
    dict has few other owners (a short module without functions, like ours) has it freed after
    a few instantiations: the next one fails with "module has no attribute ..." and the process
    crashes in the garbage collector. The slave module calls this on every execution, which
    balances the stray release exactly.
    """
    _HELD.append(namespace)


_VARIABLE = {"Real": Real, "Boolean": Boolean, "String": String}
_CAST: dict[str, Callable[[object], object]] = {"Real": float, "Boolean": bool, "String": str}


@dataclass(frozen=True)
class Parameter:
    """One FMU parameter: name, FMI type, default, unit (for the description) and meaning."""

    name: str
    type: str
    default: object
    description: str
    unit: str = ""


def _vector(name: str, n: int, default: np.ndarray | float, description: str,
            unit: str) -> list[Parameter]:
    values = np.broadcast_to(np.asarray(default, dtype=float), (n,))
    return [Parameter(f"{name}[{k + 1}]", "Real", float(values[k]), f"{description} ({k + 1})",
                      unit) for k in range(n)]


def _gather(values: dict[str, object], name: str, n: int) -> np.ndarray:
    return np.array([values[f"{name}[{k}]"] for k in range(1, n + 1)], dtype=float)


class WrappedSlaveFmu(Fmi2Slave):
    """An FMI 2.0 Co-Simulation slave around a :class:`~cosim.engine.slave.PySlave`.

    Subclasses give ``PARAMETERS`` and ``make_slave(values)``, which builds the Python slave
    from a dict of parameter values (raising ValueError on bad values).
    """

    PARAMETERS: tuple[Parameter, ...] = ()
    description = "cablecam Python slave"

    @classmethod
    def make_slave(cls, values: dict[str, object]) -> PySlave:
        raise NotImplementedError

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)
        self.author = "cablecam"
        self._params = {p.name: p.default for p in self.PARAMETERS}
        self._start_time = 0.0
        self._dirty = True
        self._error: str | None = None
        self._slave = self._build()  # defaults: gives the ports and the start values
        for p in self.PARAMETERS:
            self.register_variable(_VARIABLE[p.type](
                p.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"{p.description} [{p.unit}]" if p.unit else p.description,
                start=p.default, getter=self._param_getter(p.name),
                setter=self._param_setter(p.name, _CAST[p.type])))
        self._inputs = [n for n, port in self._slave.ports.items() if port.causality == "input"]
        self._outputs = [n for n, port in self._slave.ports.items()
                         if port.causality == "output"]
        for name in self._inputs:
            port = self._slave.ports[name]
            self.register_variable(Real(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=f"[{port.unit}]" if port.unit else None, start=float(port.start),
                getter=self._value_getter(name), setter=self._input_setter(name)))
        for name in self._outputs:
            port = self._slave.ports[name]
            self.register_variable(Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, description=f"[{port.unit}]" if port.unit else None,
                getter=self._output_getter(name)))

    # ------------------------------------------------------------------ accessors
    def _param_getter(self, name: str) -> Callable[[], object]:
        return lambda: self._params[name]

    def _param_setter(self, name: str, cast: Callable[[object], object]) -> Callable:
        def setter(value: object) -> None:
            self._params[name] = cast(value)
            self._dirty = True
        return setter

    def _value_getter(self, name: str) -> Callable[[], object]:
        return lambda: self._slave.values[name]

    def _input_setter(self, name: str) -> Callable[[float], None]:
        def setter(value: float) -> None:
            self._slave.values[name] = float(value)
        return setter

    def _output_getter(self, name: str) -> Callable[[], float]:
        def getter() -> float:
            if self._dirty:  # a parameter changed in initialization mode: show its effect
                try:
                    self._slave = self._build()
                except Exception as exc:  # keep the last good outputs; reported at the step
                    self._dirty = False
                    self._fail("invalid parameters", exc)
            return self._slave.values[name]
        return getter

    def _build(self) -> PySlave:
        """The Python slave for the current parameters, initialized at the start time, with
        the inputs carried over from the previous one."""
        slave = self.make_slave(dict(self._params))
        previous = getattr(self, "_slave", None)
        if previous is not None:
            for name in self._inputs:
                slave.values[name] = previous.values[name]
        slave.name = self.instance_name
        slave.initialize(self._start_time)
        self._dirty = False
        return slave

    # ------------------------------------------------------------------ FMI
    # No Python exception may leave these methods. pythonfmu 0.7 turns one into fmi2Fatal with
    # its text, but on that path it releases its references to the class, the instance and the
    # log queue, and again when the instance is freed: the process later crashes in the garbage
    # collector. So a failure is logged as an fmi2Error message, and the next fmi2DoStep
    # returns false (fmi2Discard), which masters report as a failed step.
    def _fail(self, what: str, exc: Exception) -> None:
        self._error = f"{self.modelName} instance {self.instance_name!r}: {what}: {exc}"
        self.log(self._error, Fmi2Status.error)

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._start_time = float(start_time)
        self._dirty = True

    def exit_initialization_mode(self) -> None:
        try:
            self._slave = self._build()  # the final parameters, at the start time
            self._error = None
        except Exception as exc:
            self._fail("initialization failed", exc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._error is not None:
            self.log(f"no step taken: {self._error}", Fmi2Status.error)
            return False
        try:
            self._slave.do_step(current_time, step_size)
        except Exception as exc:
            self._fail(f"step at t = {current_time:.6g} s failed", exc)
            return False
        return True
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's description plus each output's ``dependencies`` (1-based indices of
        the inputs it feeds through, as the Python slave declares)."""
        root = super().to_xml({} if model_options is None else model_options)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        feed = self._slave.feedthrough()
        outputs = root.find("ModelStructure/Outputs")
        for unknown in [] if outputs is None else list(outputs):
            name = next(v.name for v in self.vars.values()
                        if index[v.name] == int(unknown.get("index")))
            unknown.set("dependencies", " ".join(str(index[i]) for i in self._inputs
                                                 if i in feed[name]))
        return root


_TRIANGLE = paper_triangle()
_DEFAULTS = LoopOptions()

_NOMINAL = (
    Parameter("cable_rho", "Real", float(_DEFAULTS.cable_density),
              "cable density of the nominal model", "kg/m"),
    *_vector("r_start", 3, _TRIANGLE[0][0], "start position of the platform (first waypoint)",
             "m"),
    Parameter("step", "Real", float(_DEFAULTS.step),
              "communication step the filters are discretized for", "s"),
)


def _control_slaves(values: dict[str, object], **options: object) -> tuple[PySlave, PySlave]:
    """The loop's own controller and observer (:func:`cosim.loop.assembly.control_slaves`) for
    the parameter ``values``: the nominal model, gains and initial tension choice are built
    exactly as in the in-process loop."""
    start = _gather(values, "r_start", 3)
    opts = LoopOptions(cable_density=float(values["cable_rho"]), step=float(values["step"]),
                       waypoints=np.array([start, start]), **options)
    equilibrium = {"tau_hold": _gather(values, "tau_hold", 4) if "tau_hold[1]" in values
                   else np.zeros(4),
                   "L0": _gather(values, "L0_start", 4) if "L0_start[1]" in values
                   else np.zeros(4)}
    return control_slaves(opts, equilibrium, start)


class TrajectoryFmu(WrappedSlaveFmu):
    """The trajectory generator: X_d, V_d, A_d, J_d of the path planned from ``waypoints``,
    ``durations`` and ``planner`` (no inputs)."""

    description = "cablecam trajectory generator (planned path X_d, V_d, A_d, J_d)"
    PARAMETERS = (
        Parameter("waypoints", "String", format_points(_TRIANGLE[0]),
                  "waypoints 'x,y,z;x,y,z;...' in m"),
        Parameter("durations", "String", format_numbers(_TRIANGLE[1]),
                  "duration of each edge 'd1,d2,...' in s"),
        Parameter("planner", "String", _DEFAULTS.planner,
                  "transition planner: none, parabolic, cubic, quintic or septic"),
    )

    @classmethod
    def make_slave(cls, values: dict[str, object]) -> PySlave:
        waypoints = parse_points(str(values["waypoints"]), "waypoints")
        durations = parse_numbers(str(values["durations"]), "durations")
        return TrajectorySlave(plan(waypoints, durations, str(values["planner"])))


class ControllerFmu(WrappedSlaveFmu):
    """The PD modified feed-forward controller (eq. 10) on the nominal robot."""

    description = "cablecam PD modified feed-forward controller (eq. 10)"
    PARAMETERS = (
        *_NOMINAL,
        Parameter("bandwidth", "Real", float(_DEFAULTS.bandwidth),
                  "platform loop bandwidth (critically damped)", "rad/s"),
        Parameter("winch_damping", "Real", 0.02, "collocated winch damping K_w", "N.m.s/rad"),
        Parameter("cable_weight", "Boolean", bool(_DEFAULTS.cable_weight_feedforward),
                  "feed forward the cables' weight and inertia"),
        Parameter("measure", "String", _DEFAULTS.measure,
                  "platform position from the 'tracker' or estimated from the 'winch' angles"),
        Parameter("platform_psi", "Real", float(_DEFAULTS.platform_psi),
                  "time constant of the platform-level observer (0: off)", "s"),
        *_vector("tau_hold", 4, 0.0, "plant's holding torque at the start (sets the initial "
                 "tension choice)", "N.m"),
        *_vector("L0_start", 4, 0.0, "plant's unstretched cable length at phi = 0 (for "
                 "measure='winch')", "m"),
    )

    @classmethod
    def make_slave(cls, values: dict[str, object]) -> PySlave:
        ctrl, _ = _control_slaves(
            values, bandwidth=float(values["bandwidth"]),
            winch_damping=float(values["winch_damping"]),
            cable_weight_feedforward=bool(values["cable_weight"]),
            measure=str(values["measure"]), platform_psi=float(values["platform_psi"]))
        return ctrl


class ObserverFmu(WrappedSlaveFmu):
    """The disturbance observer (eqs. 11-13), one per motor, on the nominal drives."""

    description = "cablecam disturbance observer (eqs. 11-13)"
    PARAMETERS = (
        *_NOMINAL,
        Parameter("psi", "Real", 0.3, "Q filter time constant", "s"),
        Parameter("enabled", "Boolean", bool(_DEFAULTS.dob),
                  "add the compensation tau_2 (false: pass tau_1 through)"),
    )

    @classmethod
    def make_slave(cls, values: dict[str, object]) -> PySlave:
        _, obs = _control_slaves(values, psi=float(values["psi"]),
                                 dob=bool(values["enabled"]))
        return obs
