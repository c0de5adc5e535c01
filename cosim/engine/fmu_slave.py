"""FMUs as co-simulation slaves, through fmpy: FMI 1.0, 2.0 and 3.0, Co-Simulation and Model
Exchange.

A Model Exchange FMU is integrated between communication points by a solver the user names
(fmpy's CVode, scipy, or fixed-step RK4), with its state, time and step events
(:mod:`cosim.engine.me_driver`). It also gives its right-hand side to callers (linearization):
``state_names()``, ``continuous_states()``, ``set_continuous_states(x)``, ``derivatives()``,
``state_nominals()``; ``get`` and ``real_access`` read the outputs of the state set last.

Every FMI type of every version is read and written (:mod:`cosim.engine.fmi_types`); an FMU
that ends the simulation itself raises :class:`~cosim.engine.slave.SlaveTerminated`. The FMU's
log messages are formatted (:mod:`cosim.engine.fmu_log`) and the last ones go into every error.

FMI 1.0 differs where the standard does, and the code says so at each place: separate
Co-Simulation and Model Exchange archives, C functions prefixed by the model identifier
(``Id_fmiDoStep``), no initialization mode (values set before ``fmiInitialize[Slave]`` are start
values; inputs set and outputs read after it, at the start time, are the master's exchange
there), no FMU state (so no rollback), no reset but a new instance, and Model Exchange events
through ``fmiEventUpdate`` alone.

The hot path avoids fmpy's list wrappers (they build new ctypes arrays at every call): its
readers, writers and raw calls are in :mod:`cosim.engine.fmu_fast_path`.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException, FMU1Model, FMU1Slave
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2Discard

from cosim.engine import fmu_cache, fmu_log
from cosim.engine.fmi_types import FmiType, fmi_type
from cosim.engine.fmu_fast_path import DiscreteReader, RealAccess, bare
from cosim.engine.me_driver import SOLVERS, ModelExchangeDriver
from cosim.engine.slave import Port, Slave, SlaveError, SlaveTerminated
from cosim.engine.suggest import did_you_mean

__all__ = ["FmuError", "FmuSlave"]

_FMI2_TERMINATED, _FMI2_LAST_SUCCESSFUL_TIME = 3, 2  # fmi2StatusKind
_FMI1_TRUE = b"\x01"  # fmiBoolean is a char in FMI 1.0
_NO_FMI1_STATE = ("FMI 1.0 has no FMU state (fmiGetFMUstate came with FMI 2.0), so it cannot be "
                  "saved and restored for rollback")


class FmuError(SlaveError):
    """An FMI call failed; the message carries the FMU's own log messages."""


# pythonfmu's binaries forward no message with logging off, not even an error (the reason of a
# failed instantiation or step is lost): such FMUs are instantiated with logging on and then
# asked for these categories only (pythonfmu's own, and "" for its C++ side's messages)
_SILENT_EXPORTERS = ("PythonFMU",)
_FAILURE_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError",
                       "logStatusFatal", "")


def _platform_names() -> set[str]:
    """This machine's binaries folders: fmpy's FMI 2.0 name (``linux64``, what
    ``supported_platforms`` reports) and its FMI 3.0 platform tuple (``x86_64-linux``)."""
    return {fmpy.platform, fmpy.platform_tuple}


class FmuSlave(Slave):
    """An FMU driven through fmpy.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    name : str
        Instance name (used in messages).
    parameters : dict, optional
        Start values (parameters, inputs) applied before initialization.
    logging : bool
        Ask the FMU for debug log messages.
    interface : {"auto", "cs", "me"}
        Co-Simulation (default when the FMU has it) or Model Exchange.
    solver : {"cvode", "scipy", "rk4"}
        Integrator for Model Exchange (fmpy's CVode, scipy's solve_ivp with ``method``, or
        fixed-step RK4 with ``max_step``).
    rtol : float
        Relative tolerance of the Model Exchange solver.
    max_step : float, optional
        Largest internal step of the Model Exchange solver.
    method : str
        scipy's solve_ivp method for ``solver="scipy"``.
    """

    def __init__(self, path: str | Path, name: str = "fmu", parameters: dict | None = None,
                 logging: bool = False, interface: str = "auto", solver: str = "cvode",
                 rtol: float = 1e-8, max_step: float | None = None,
                 method: str = "DOP853") -> None:
        self.path = Path(path)
        self.name = name
        self._closed = True  # until instantiated: close() has nothing to free
        if not self.path.is_file():
            raise FileNotFoundError(f"FMU {self.path} does not exist")
        try:
            md = fmu_cache.model_description(self.path)  # parsed once per process
        except Exception as exc:  # fmpy raises plain Exceptions for broken archives
            raise FmuError(f"{self.path} is not a readable FMU: {exc}") from exc
        self.model_description = md
        self.fmi_version = int(md.fmiVersion.split(".")[0])
        if self.fmi_version not in (1, 2, 3):
            raise FmuError(f"{self.path}: FMI {md.fmiVersion} is not supported (1.0, 2.0 and "
                           "3.0 are)")
        if interface not in ("auto", "cs", "me"):
            raise ValueError(f"interface must be 'auto', 'cs' or 'me', got {interface!r}")
        if solver not in SOLVERS:
            raise ValueError(f"unknown Model Exchange solver {solver!r}; use one of {SOLVERS}")
        if interface == "auto":
            interface = "cs" if md.coSimulation is not None else "me"
        if interface == "cs" and md.coSimulation is None:
            raise FmuError(f"{self.path} has no Co-Simulation interface")
        if interface == "me" and md.modelExchange is None:
            raise FmuError(f"{self.path} has no Model Exchange interface")
        self.interface = interface
        have = set(fmu_cache.platforms(self.path))
        if not have & _platform_names():
            hint = " (it has sources: run `fmpy compile` on it)" if "c-code" in have else ""
            raise FmuError(f"{self.path} has no binary for this platform "
                           f"{sorted(_platform_names())}; it has {sorted(have)}{hint}")
        self._vars = {v.name: v for v in md.modelVariables}
        self._ports = {}
        for v in md.modelVariables:
            kind = fmi_type(self.fmi_version, v.type)
            unit = v.unit or (v.declaredType.unit if v.declaredType else None)
            self._ports[v.name] = Port(v.name, kind.port if kind else v.type, v.causality,
                                       v.variability, unit, v.start, v.description or "")
        self.log: list[tuple[str, str, str]] = []  # (status, category, message)
        self._pending = dict(parameters or {})
        for n in self._pending:
            self.port(n)
        self._initialized = False
        self.time = 0.0
        self._inputs_changed = True
        self._deferred: dict[str, object] = {}  # Model Exchange: values for the next event
        self._solver_options = dict(solver=solver, rtol=rtol, max_step=max_step, method=method)
        self._me: ModelExchangeDriver | None = None
        # one extracted folder per process for FMUs that allow several instances in one
        self._unzipped = fmu_cache.unzip(self.path, shareable=not getattr(
            md.coSimulation if interface == "cs" else md.modelExchange,
            "canBeInstantiatedOnlyOncePerProcess", True))
        self._instantiate(logging)
        self._closed = False
        caps = md.coSimulation if interface == "cs" else md.modelExchange
        # fmpy releases spell the FMI 3.0 flag either way (FMPy issue #560)
        self.can_get_state = bool(getattr(caps, "canGetAndSetFMUstate", False)
                                  or getattr(caps, "canGetAndSetFMUState", False))
        if not self.can_get_state:
            self.state_refusal = _NO_FMI1_STATE if self.fmi_version == 1 else (
                "its model description does not declare canGetAndSetFMUstate")

    # -------------------------------------------------------------- plumbing
    def _instantiate(self, logging: bool) -> None:
        """Instantiate the FMU with our formatting logger, loading its library first when
        none is loaded (a new instance, :meth:`_reinstantiate`, reuses it), and point the
        shared handle at the instance. On failure the library and the folder are freed."""
        md = self.model_description
        me = self.interface == "me"
        self._logging = logging  # a new instance (restart, FMI 1.0's reset) is made alike
        # pythonfmu's (FMI 2.0) FMUs: logging on, then only the failure categories asked for
        self._failures_only = failures_only = (
            not logging and self.fmi_version > 1
            and (md.generationTool or "").startswith(_SILENT_EXPORTERS))
        logging = logging or failures_only
        ident = (md.modelExchange if me else md.coSimulation).modelIdentifier
        self._log_key: int | bytes | None = None
        if getattr(self, "_fmu", None) is None:
            self._load(ident)
        try:
            if self.fmi_version == 1:
                self._callbacks, self._log_key, instance = fmu_log.fmi1_callbacks(
                    self._log, self.name)
                self._fmu.instanceName = instance
                self._fmu.instantiate(functions=self._callbacks, loggingOn=logging)
                if self._fmu.component is None:  # fmpy checks it for models only
                    raise RuntimeError("the instance is NULL")
            elif self.fmi_version == 2:
                self._callbacks, self._log_key = fmu_log.fmi2_callbacks(self._log)
                self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging)
            else:
                self._fmu.instantiate(loggingOn=logging,
                                      logMessage=fmu_log.fmi3_logger(self._log))
        except Exception as exc:
            fmu_log.release(self._log_key)
            self._log_key = None
            self._fmu.freeLibrary()
            self._fmu = None
            self._unzipped.release()
            kind = {1: "Model" if me else "Slave", 2: "",
                    3: "ModelExchange" if me else "CoSimulation"}[self.fmi_version]
            raise FmuError(f"{self.name}: {self._fmi_name('Instantiate' + kind)} failed: "
                           f"{self._log_text()}") from exc
        if failures_only:
            self._hear_failures()
        # one handle object in every prebuilt argument tuple (raw_args, the step's), so that
        # a new instance (restart, FMI 1.0's reset) reaches them all by its value
        if not hasattr(self, "_handle"):
            self._handle = ctypes.c_void_p()
        self._handle.value = self.component
        if not me and not hasattr(self, "_step_args"):  # a new instance reuses them
            self._prepare_step()

    def _load(self, ident: str) -> None:
        """fmpy's FMU object of this version and interface: the library loaded."""
        me = self.interface == "me"
        md = self.model_description
        if self.fmi_version == 1:
            cls = FMU1Model if me else FMU1Slave
        elif self.fmi_version == 2:
            cls = FMU2Model if me else FMU2Slave
        else:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            cls = FMU3Model if me else FMU3Slave
        try:
            self._fmu = cls(guid=md.guid, unzipDirectory=self._unzipped,
                            modelIdentifier=ident, instanceName=self.name)
        except Exception as exc:  # fmpy: a plain Exception for a missing library/function
            self._unzipped.release()
            raise FmuError(f"{self.name}: cannot load the FMI {md.fmiVersion} library of "
                           f"{self.path}: {exc}") from exc

    def _prepare_step(self) -> None:
        """The per-step call untyped, with its arguments made once (only t and h change):
        ctypes then converts and checks nothing per step (its argument checks cost more than
        the call)."""
        self._do_step_bare = bare(self, "DoStep")
        if self.fmi_version == 3:
            self._flags = [ctypes.c_bool() for _ in range(3)]
            self._last = ctypes.c_double()
            self._step_args = (self._handle, ctypes.c_double(), ctypes.c_double(),
                               ctypes.c_bool(True), *(ctypes.pointer(f) for f in self._flags),
                               ctypes.pointer(self._last))
        else:  # FMI 1.0 and 2.0: (instance, t, h, noSetFMUStatePriorToCurrentPoint / newStep)
            self._step_args = (self._handle, ctypes.c_double(), ctypes.c_double(),
                               ctypes.c_char(_FMI1_TRUE) if self.fmi_version == 1
                               else ctypes.c_int(1))

    def _hear_failures(self) -> None:
        """Of an FMU instantiated with logging on only to hear its failures, ask for the
        failure categories alone (best effort: one that refuses keeps every message)."""
        try:
            self._fmu.setDebugLogging(True, list(_FAILURE_CATEGORIES))
        except Exception:
            pass

    def _log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        self.log.append((fmu_log.STATUS[status] if 0 <= status < 6 else str(status),
                         (category or b"").decode(errors="replace"),
                         (message or b"").decode(errors="replace")))

    def recent_messages(self, n: int = 10) -> list[str]:
        """The FMU's last ``n`` log messages as ``"[status] category: text"``, oldest first."""
        return [f"[{status}] {category}: {text}" if category else f"[{status}] {text}"
                for status, category, text in self.log[-n:]] if n > 0 else []

    def _log_text(self, since: int = 0) -> str:
        msgs = [m for _, _, m in self.log[since:]]
        return "; ".join(msgs) if msgs else "(the FMU logged no message)"

    def _error(self, message: str, since: int = 0) -> FmuError:
        return FmuError(f"{self.name}: {message} at t = {self.time:.6g} s: "
                        f"{self._log_text(since)}")

    def _raise(self, function: str, status: int, since: int = 0) -> None:
        label = fmu_log.STATUS[status] if 0 <= status < 6 else str(status)
        raise FmuError(f"{self.name}: {self._fmi_name(function)} returned {label} at t = "
                       f"{self.time:.6g} s: {self._log_text(since)}")

    def _fmi_name(self, function: str) -> str:
        """The standard's name of the function ``function`` (``DoStep``) in this FMU's
        version: ``fmi2DoStep``, ``fmi3DoStep``, FMI 1.0's ``fmiDoStep``."""
        return f"fmi{function}" if self.fmi_version == 1 else f"fmi{self.fmi_version}{function}"

    def _c_name(self, name: str) -> str:
        """The exported C symbol of the standard's ``name``: FMI 1.0 prefixes the model
        identifier (``BouncingBall_fmiDoStep``), later versions export the name as it is."""
        return f"{self._fmu.modelIdentifier}_{name}" if self.fmi_version == 1 else name

    def _call(self, function: str, *args: object) -> object:
        mark = len(self.log)
        try:
            return getattr(self._fmu, function)(*args)
        except FMICallException as exc:  # exc.function: fmpy's name, fmi1DoStep, fmi2DoStep
            self._raise(exc.function[4:], exc.status, mark)
        except Exception as exc:  # fmpy raises plain Exceptions for some failures
            raise FmuError(f"{self.name}: {function} failed at t = {self.time:.6g} s: {exc}; "
                           f"{self._log_text(mark)}") from exc
        return None

    def raw(self, function: str):
        """The FMU's C function ``function`` (fmpy's name: ``fmi2GetReal``, for FMI 1.0
        ``fmi1GetReal``; argument types set by fmpy); returns the status instead of raising,
        for callers that check it themselves."""
        if self.fmi_version == 1 and function.startswith("fmi1"):
            function = self._c_name("fmi" + function[4:])
        return getattr(self._fmu.dll, function)

    @property
    def component(self) -> object:
        """The FMI instance handle."""
        return self._fmu.component

    # -------------------------------------------------------------- variables
    @property
    def ports(self) -> Mapping[str, Port]:
        return self._ports

    @property
    def variables(self) -> dict:
        """fmpy's model-description variables, by name."""
        return dict(self._vars)

    def variable(self, name: str):
        """The model-description variable ``name``; KeyError with close matches if unknown."""
        try:
            return self._vars[name]
        except KeyError:
            raise KeyError(f"{self.name} has no variable {name!r}"
                           f"{did_you_mean(name, self._vars)}") from None

    def port(self, name: str) -> Port:
        self.variable(name)
        return self._ports[name]

    def _fmi_type(self, name: str) -> FmiType:
        v = self.variable(name)
        kind = fmi_type(self.fmi_version, v.type)
        if kind is None:
            raise TypeError(f"{self.name}.{name} is a {v.type}: it has no value to get or set")
        return kind

    def feedthrough(self) -> dict[str, frozenset[str]]:
        """Direct feed-through from the model description's ModelStructure (an output without
        a ``dependencies`` attribute depends on every input)."""
        inputs = frozenset(n for n, p in self._ports.items() if p.causality == "input")
        out = {}
        for unknown in self.model_description.outputs:
            deps = unknown.dependencies
            out[unknown.variable.name] = (inputs if deps is None
                                          else frozenset(d.name for d in deps) & inputs)
        for n, p in self._ports.items():  # outputs missing from ModelStructure
            if p.causality == "output" and n not in out:
                out[n] = inputs
        return out

    def real_access(self, names: Sequence[str]) -> RealAccess:
        """Preallocated fast access to the Real variables ``names`` (written at once, in any
        mode: for Model Exchange discrete inputs use :meth:`real_writer`)."""
        return RealAccess(self, names)

    def real_reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        return self.real_access(names).get

    def discrete_reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        return DiscreteReader(self, names)

    def real_writer(self, names: Sequence[str]) -> Callable[[Iterable[float]], None]:
        if self.interface == "me" and any(self._vars[n].variability != "continuous"
                                          for n in names if n in self._vars):
            return super().real_writer(names)  # through set(): discrete values wait for events
        return self.real_access(names).set

    def real_writer_from(self, names: Sequence[str], array: np.ndarray,
                         index: slice | np.ndarray) -> Callable[[], None]:
        write = (self.real_access(names).writer_from(array, index)
                 if type(self).real_writer is FmuSlave.real_writer else None)
        return write or super().real_writer_from(names, array, index)

    def set(self, values: Mapping[str, object]) -> None:
        """Set variables by name (any type); before initialization they are stored and
        applied in initialization mode. With Model Exchange, values other than continuous
        inputs are applied in event mode at the start of the next step."""
        for name in values:
            self._fmi_type(name)
        if not self._initialized:
            self._pending.update(values)
            return
        if self._me is not None:
            later = {n: v for n, v in values.items()
                     if not (self._vars[n].causality == "input"
                             and self._vars[n].variability == "continuous")}
            self._deferred.update(later)
            values = {n: v for n, v in values.items() if n not in later}
        self._apply(values)

    def _apply(self, values: Mapping[str, object]) -> None:
        by_call: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            v, kind = self.variable(name), self._fmi_type(name)
            refs, vals = by_call.setdefault(kind.call, ([], []))
            if v.shape:  # an FMI 3.0 array: one reference, its values flattened
                flat = np.asarray(value).ravel().tolist()
                if refs:  # one array per call keeps value counts unambiguous
                    self._call(f"set{kind.call}", refs, vals)
                    refs.clear()
                    vals.clear()
                self._call(f"set{kind.call}", [v.valueReference], [kind.python(x) for x in flat])
                continue
            refs.append(v.valueReference)
            vals.append(kind.python(value))
        for call, (refs, vals) in by_call.items():
            if refs:
                self._call(f"set{call}", refs, vals)
        if values:
            self._inputs_changed = True

    def get(self, names: Sequence[str]) -> list:
        """Values of variables by name (any type; an FMI 3.0 array as a numpy array of its
        shape; not for the hot path)."""
        out = []
        for name in names:
            v, kind = self.variable(name), self._fmi_type(name)
            if v.shape:
                count = int(np.prod(v.shape))
                vals = self._call(f"get{kind.call}", [v.valueReference], count)
                out.append(np.array([kind.python(x) for x in vals]).reshape(v.shape))
                continue
            out.append(kind.python(self._call(f"get{kind.call}", [v.valueReference])[0]))
        return out

    # -------------------------------------------------------------- life cycle
    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        """Set up the experiment, apply the stored values and enter initialization mode."""
        self.started = True  # from the first call on, also one that fails: a restart resets
        self.time = start_time
        self._run_mark = len(self.log)
        # structural (Integer) parameters first: they can change the meaning of the others
        ordered = dict(sorted(self._pending.items(),
                              key=lambda kv: self.port(kv[0]).type != "Integer"))
        if self.fmi_version == 3:
            self._apply(ordered)
            self._call("enterInitializationMode", None, start_time, stop_time)
        elif self.fmi_version == 2:
            self._call("setupExperiment", None, start_time, stop_time)
            self._apply(ordered)
            self._call("enterInitializationMode")
        else:
            # FMI 1.0 has no initialization mode: the stored values are start values set
            # before fmiInitialize[Slave]; after it, at the start time, inputs may be set and
            # outputs read (what the master's initialization sweeps do) until the first step
            if self.interface == "me":
                self._call("setTime", start_time)
            self._apply(ordered)
            self._initialize_fmi1(start_time, stop_time)
        self._initialized = True  # values set from now on go to the FMU directly

    def _initialize_fmi1(self, start_time: float, stop_time: float | None) -> None:
        """``fmiInitializeSlave`` (called bare: fmpy declares its result a string, which
        would read an error status as a pointer) or ``fmiInitialize`` (no tolerance control,
        as fmpy; its event information is the first event iteration's, done on exit)."""
        if self.interface == "me":
            self._call("initialize")
            return
        mark = len(self.log)
        status = bare(self, "InitializeSlave")(
            self._handle, ctypes.c_double(start_time),
            ctypes.c_char(_FMI1_TRUE if stop_time is not None else b"\x00"),
            ctypes.c_double(0.0 if stop_time is None else stop_time))
        if status > 1:
            self._raise("InitializeSlave", status, mark)

    def exit_initialization(self) -> None:
        """Leave initialization mode (Model Exchange: set up the solver)."""
        if self.fmi_version > 1:
            self._call("exitInitializationMode")
        if self.interface == "me":  # and, for Model Exchange, the initial event iteration
            md = self.model_description
            # FMI 1.0 has no needsCompletedIntegratorStep: fmiCompletedIntegratorStep is
            # called after every completed step
            completed = (self.fmi_version == 1
                         or bool(md.modelExchange.needsCompletedIntegratorStep))
            self._me = ModelExchangeDriver(
                self, md.numberOfContinuousStates, md.numberOfEventIndicators, completed,
                **self._solver_options)
            # the FMU is in event mode after init; FMI 1.0: fmiInitialize may leave the
            # iteration unconverged, and inputs set since are discrete values to take in
            self._me.event_iteration(self.time)

    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h`` (the FMU's own time must be ``t``).

        Raises
        ------
        SlaveTerminated
            The FMU ended the simulation (``self.time`` is where it stopped).
        FmuError
            An FMI call failed.
        """
        self.time = t
        if self._me is not None:
            self._me_step(t, h)
        elif self.fmi_version == 3:
            f, args = self._flags, self._step_args
            args[1].value, args[2].value = t, h
            status = self._do_step_bare(*args)
            if status > 1:
                self._raise("DoStep", status)
            if f[1].value:  # terminateSimulation
                self.time = self._last.value
                raise SlaveTerminated(f"{self.name} asked to terminate at t = "
                                      f"{self.time:.6g} s", self.time)
        else:
            mark = len(self.log)
            args = self._step_args
            args[1].value, args[2].value = t, h
            status = self._do_step_bare(*args)
            # FMI 1.0 has no "terminated" status: its Discard is a step that failed
            if (status == fmi2Discard and self.fmi_version == 2 and self._fmi2_terminated()
                    and not self._errors_logged()):
                self.time = self._fmi2_last_time(t + h)
                raise SlaveTerminated(f"{self.name} asked to terminate at t = "
                                      f"{self.time:.6g} s", self.time)
            if status > 1:
                self._raise("DoStep", status, mark)
        self.time = t + h

    def _errors_logged(self) -> bool:
        """Whether the FMU reported an error since initialization: then a Discard that says
        "terminated" is a failure (pythonfmu exports end so), not the model's own end."""
        return any(status in ("error", "fatal") for status, _, _ in self.log[self._run_mark:])

    def _fmi2_terminated(self) -> bool:
        value = ctypes.c_int(0)
        status = self.raw("fmi2GetBooleanStatus")(self.component, _FMI2_TERMINATED,
                                                  ctypes.byref(value))
        return status <= 1 and bool(value.value)

    def _fmi2_last_time(self, default: float) -> float:
        value = ctypes.c_double(default)
        status = self.raw("fmi2GetRealStatus")(self.component, _FMI2_LAST_SUCCESSFUL_TIME,
                                               ctypes.byref(value))
        return value.value if status <= 1 else default

    def _me_step(self, t: float, h: float) -> None:
        me = self._me
        try:
            if self._deferred:  # discrete inputs and parameters change at an event
                values, self._deferred = self._deferred, {}
                me.enter_event_mode(t)
                self._apply(values)
                me.event_iteration(t)
            if self._inputs_changed:
                me.restart = True  # inputs are held over the step: a new initial value problem
                self._inputs_changed = False
            me.step(t, h)
        except SlaveTerminated as end:
            self.time = end.time
            raise

    def advance(self, h: float) -> None:
        """Step from the slave's current time by ``h``."""
        self.do_step(self.time, h)

    # -------------------------------------------------------------- FMU states
    def _state_call(self, fmi2: str, fmi3: str, *args: object) -> object:
        if not self.can_get_state:
            raise FmuError(f"{self.name}: the FMU cannot get and set its state: "
                           f"{self.state_refusal}")
        return self._call(fmi3 if self.fmi_version == 3 else fmi2, *args)

    def get_state(self) -> object:
        """An FMU state to roll back to (``fmi2GetFMUstate``/``fmi3GetFMUState``): ``(state,
        time)``, for Model Exchange ``(state, time, next time event)``. FmuError when the FMU
        has none (every FMI 1.0 FMU: the standard has no FMU state)."""
        state = self._state_call("getFMUstate", "getFMUState")
        if self._me is None:
            return state, self.time
        return state, self.time, self._me.next_event

    def set_state(self, state: object, time: float | None = None) -> None:
        """Restore a state from :meth:`get_state` (``time`` for a bare fmpy state)."""
        rest: list = []
        if isinstance(state, tuple):
            state, time, *rest = state
        self._state_call("setFMUstate", "setFMUState", state)
        self.time = float(time)
        if self._me is not None:
            self._me.restart = True
            if rest:
                self._me.next_event = rest[0]
            else:  # a bare or deserialized state: an event iteration tells the next time event
                self._me.enter_event_mode(self.time)
                self._me.event_iteration(self.time)

    def free_state(self, state: object) -> None:
        """Release a state from :meth:`get_state` (``fmi2FreeFMUstate``/``fmi3FreeFMUState``)."""
        if isinstance(state, tuple):
            state = state[0]
        if not self._closed:
            self._state_call("freeFMUstate", "freeFMUState", state)

    def serialize_state(self, state: object) -> bytes:
        """A state from :meth:`get_state` as bytes (``SerializeFMUstate``/``...FMUState``)."""
        if isinstance(state, tuple):
            state = state[0]
        return self._state_call("serializeFMUstate", "serializeFMUState", state)

    def deserialize_state(self, data: bytes, time: float) -> object:
        """A state for :meth:`set_state` from :meth:`serialize_state`'s bytes, at ``time``."""
        return self._state_call("deSerializeFMUstate", "deserializeFMUState", data), time

    def reset(self) -> None:
        """Back to the instantiated state (``fmi2Reset``/``fmi3Reset``), as a fresh instance:
        the FMU's start values, then the parameters given at construction applied again at the
        next initialization (cheaper than a new instance: no library load, no allocation).
        FMI 1.0: a new instance in the library already loaded (:meth:`_reinstantiate`)."""
        if self.fmi_version == 1:
            self._reinstantiate()
        else:
            self._call("reset")
        self._fresh()

    def restart(self) -> None:
        """Back to the start state for a new run: :meth:`reset`, or, when the FMU refuses
        it, a new instance in its place; either way the values given before the first
        initialization (construction parameters, ``set`` before it) apply again at the next.

        Raises
        ------
        FmuError
            The instance is closed, or neither a reset nor a new instance worked.
        """
        if self._closed:
            raise FmuError(f"{self.name}: the instance is closed (terminate() or close() "
                           "freed it); to run again, make a new FmuSlave of "
                           f"{self.path.name}")
        try:
            self.reset()
        except FmuError as refused:
            if self._closed:  # the reset was a new instance already (FMI 1.0), and failed
                raise FmuError(f"{self.name}: cannot restart: {refused}; make a new "
                               f"FmuSlave of {self.path.name} to run again") from refused
            try:
                self._reinstantiate()
            except FmuError as exc:
                raise FmuError(f"{self.name}: cannot restart: the reset was refused "
                               f"({refused}) and a new instance failed ({exc}); make a new "
                               f"FmuSlave of {self.path.name} to run again") from exc
            self._fresh()

    def _reinstantiate(self) -> None:
        """Free this instance and instantiate the FMU again in the library already loaded
        (fmpy's ``freeInstance`` would unload it and leave the raw functions of readers and
        writers dangling); prebuilt arguments follow through the shared handle object
        (:meth:`_instantiate`). FMI 1.0's reset: FMI 1.0 Model Exchange has no reset, and
        ``fmiResetSlave`` is refused by FMUs after ``fmiTerminateSlave`` (the Reference FMUs
        among them), while the standard allows a new instance for both. On failure the slave
        is closed (library and folder freed) and FmuError raised."""
        self._me = None  # its solver memory refers to the old instance
        try:
            if self._initialized:
                self._fmu.terminate()
        except Exception:  # an FMU in error may refuse terminate; it is freed anyway
            pass
        free = (f"fmi{self.fmi_version}FreeInstance" if self.fmi_version > 1
                else "fmi1FreeModelInstance" if self.interface == "me"
                else "fmi1FreeSlaveInstance")
        getattr(self._fmu, free)(self._fmu.component)
        fmu_log.release(self._log_key)
        try:
            self._instantiate(self._logging)
        except FmuError:
            self._closed = True  # _instantiate freed the library and the folder
            raise

    def _fresh(self) -> None:
        """The slave's own state as a new instance's (after a reset or a new instance)."""
        self._initialized = False
        self._me = None
        self._deferred.clear()
        self._inputs_changed = True
        self.time = 0.0
        self.started = False

    # -------------------------------------------------------------- end
    def terminate(self) -> None:
        self.close()

    def close(self) -> None:
        """Terminate and free the instance (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self._me = None  # its CVode memory refers to this instance
        try:
            if self._initialized:
                self._fmu.terminate()
        except Exception:  # a failed FMU may refuse terminate; free it anyway
            pass
        finally:
            try:
                self._fmu.freeInstance()
            finally:
                fmu_log.release(self._log_key)
                self._unzipped.release()

    def __enter__(self) -> FmuSlave:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    # -------------------------------------------------------------- Model Exchange
    def state_names(self) -> list[str]:
        """Names of the continuous states, in the order of the FMI state vector (the
        ``ModelStructure/Derivatives`` order); available before initialization."""
        if self.fmi_version == 1:
            raise FmuError(f"{self.name}: an FMI 1.0 model description does not say which "
                           "variable each continuous state is (no ModelStructure/Derivatives)")
        return [d.variable.derivative.name for d in self.model_description.derivatives]

    def _me_ready(self, what: str) -> ModelExchangeDriver:
        if self.interface != "me":
            raise FmuError(f"{self.name}: {what} needs the Model Exchange interface "
                           "(FmuSlave(..., interface='me'))")
        if self._me is None or self._closed:
            raise FmuError(f"{self.name}: {what} needs an initialized, open instance "
                           "(call initialize() first)")
        return self._me

    def continuous_states(self) -> np.ndarray:
        """The continuous state vector x (``GetContinuousStates``), a new array."""
        return self._me_ready("continuous_states()").read_states().copy()

    def set_continuous_states(self, x: Iterable[float]) -> None:
        """Set the state vector x (``SetContinuousStates``, at the current time). Outputs
        read afterwards (:meth:`get`, :meth:`real_access`) and :meth:`derivatives` are those
        of the new state; the next :meth:`do_step` integrates from it."""
        me = self._me_ready("set_continuous_states()")
        x = np.asarray(x, dtype=float)
        if x.shape != (me.nx,):
            raise ValueError(f"{self.name}: a state vector of shape {x.shape} given, the model "
                             f"has {me.nx} states")
        me.write_states(x)
        me.restart = True  # an integrator with history (CVode) restarts

    def derivatives(self) -> np.ndarray:
        """dx/dt at the current time, states and inputs, a new array."""
        return self._me_ready("derivatives()").derivatives().copy()

    def state_nominals(self) -> np.ndarray:
        """Nominal magnitudes of the states (``GetNominalsOfContinuousStates``)."""
        return self._me_ready("state_nominals()").nominals()
