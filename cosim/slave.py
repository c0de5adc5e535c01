"""Co-simulation slaves. ``FmuSlave`` runs any FMI 2.0 Co-Simulation FMU through fmpy.

The hot path avoids fmpy's list wrappers (which build new ctypes arrays at every call): a
``RealAccess`` holds the value-reference and value arrays once and calls ``fmi2GetReal`` /
``fmi2SetReal`` directly on them.
"""

from __future__ import annotations

import ctypes
import difflib
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

__all__ = ["FmuError", "FmuSlave", "RealAccess"]

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


class FmuError(RuntimeError):
    """An FMI call failed; the message carries the FMU's own log messages."""


class RealAccess:
    """Preallocated ``fmi2GetReal``/``fmi2SetReal`` access to a fixed list of Real variables.

    Use ``get()`` (returns a numpy view on the value buffer, valid until the next call) and
    ``set(values)``.
    """

    def __init__(self, slave: FmuSlave, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._slave = slave
        refs = [slave.variable(n).valueReference for n in self.names]
        for n in self.names:
            if slave.variable(n).type != "Real":
                raise TypeError(f"{n} is a {slave.variable(n).type}, not a Real")
        self._vr = (ctypes.c_uint * len(refs))(*refs)
        self.values = np.zeros(len(refs))
        self._ptr = self.values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._n = len(refs)

    def get(self) -> np.ndarray:
        """Current values (a view on the internal buffer)."""
        s = self._slave
        status = s._get_real(s._fmu.component, self._vr, self._n, self._ptr)
        if status > 1:
            s._raise("fmi2GetReal", status)
        return self.values

    def set(self, values: Iterable[float]) -> None:
        """Set the variables to ``values``."""
        self.values[:] = values
        s = self._slave
        status = s._set_real(s._fmu.component, self._vr, self._n, self._ptr)
        if status > 1:
            s._raise("fmi2SetReal", status)


class FmuSlave:
    """An FMI 2.0 Co-Simulation FMU driven through fmpy.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    name : str
        Instance name (used in messages).
    parameters : dict, optional
        Start values (parameters, inputs) applied before initialization.
    logging : bool
        Ask the FMU for debug log messages (``loggingOn``).
    """

    def __init__(self, path: str | Path, name: str = "fmu", parameters: dict | None = None,
                 logging: bool = False) -> None:
        self.path = Path(path)
        self.name = name
        if not self.path.exists():
            raise FileNotFoundError(f"FMU {self.path} does not exist")
        try:
            self.model_description = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises plain Exceptions for broken archives
            raise FmuError(f"{self.path} is not a readable FMU: {exc}") from exc
        md = self.model_description
        if md.coSimulation is None:
            raise FmuError(f"{self.path} has no Co-Simulation interface")
        self._vars = {v.name: v for v in md.modelVariables}
        self.log: list[tuple[str, str, str]] = []  # (status, category, message)
        self._unzipped = extract(str(self.path))
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipped,
                              modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=f"{name}")
        self._callbacks = self._make_callbacks()
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging)
        except Exception as exc:
            raise FmuError(f"{name}: fmi2Instantiate failed: {self._log_text()}") from exc
        # raw ctypes functions (fmpy's methods raise on error; these return the status)
        self._get_real = self.raw("fmi2GetReal")
        self._set_real = self.raw("fmi2SetReal")
        self._do_step = self.raw("fmi2DoStep")
        self.time = 0.0
        self._pending = dict(parameters or {})
        self._initialized = False
        self._closed = False

    # -------------------------------------------------------------- plumbing
    def _make_callbacks(self) -> fmi2CallbackFunctions:
        def logger(env, instance, status, category, message):
            self.log.append((_STATUS[status] if 0 <= status < 6 else str(status),
                             (category or b"").decode(errors="replace"),
                             (message or b"").decode(errors="replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        self._logger_ref = cb.logger  # keep the ctypes callback alive
        return cb

    def _log_text(self, since: int = 0) -> str:
        msgs = [m for _, _, m in self.log[since:]]
        return "; ".join(msgs) if msgs else "(the FMU logged no message)"

    def _raise(self, function: str, status: int, since: int = 0) -> None:
        label = _STATUS[status] if 0 <= status < 6 else str(status)
        raise FmuError(f"{self.name}: {function} returned {label}: {self._log_text(since)}")

    def _call(self, function: str, *args: object) -> None:
        mark = len(self.log)
        try:
            getattr(self._fmu, function)(*args)
        except FMICallException as exc:
            self._raise("fmi2" + function[0].upper() + function[1:], exc.status, mark)

    def raw(self, function: str):
        """The FMU's C function ``function`` (argument types set by fmpy); returns the status
        instead of raising, for callers that check it themselves."""
        return getattr(self._fmu.dll, function)

    @property
    def component(self) -> object:
        """The ``fmi2Component`` of the instance."""
        return self._fmu.component

    # -------------------------------------------------------------- variables
    def variable(self, name: str):
        """The model-description variable ``name``; KeyError with close matches if unknown."""
        try:
            return self._vars[name]
        except KeyError:
            close = difflib.get_close_matches(name, self._vars, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise KeyError(f"{self.name} has no variable {name!r}{hint}") from None

    @property
    def variables(self) -> dict:
        """All variables of the model description, by name."""
        return dict(self._vars)

    def real_access(self, names: Sequence[str]) -> RealAccess:
        """Preallocated fast access to the Real variables ``names``."""
        return RealAccess(self, names)

    def set(self, values: dict[str, float | int | bool]) -> None:
        """Set variables by name (any type); before ``initialize`` parameters are stored and
        applied in initialization mode, as FMI requires for some importers."""
        for name in values:
            self.variable(name)
        if not self._initialized:
            self._pending.update(values)
            return
        self._apply(values)

    def _apply(self, values: dict[str, float | int | bool]) -> None:
        by_type: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            v = self.variable(name)
            refs, vals = by_type.setdefault(v.type, ([], []))
            refs.append(v.valueReference)
            vals.append(value)
        mark = len(self.log)
        for vtype, (refs, vals) in by_type.items():
            setter = {"Real": self._fmu.setReal, "Integer": self._fmu.setInteger,
                      "Boolean": self._fmu.setBoolean, "String": self._fmu.setString}[vtype]
            try:
                setter(refs, vals)
            except FMICallException as exc:
                self._raise(f"fmi2Set{vtype}", exc.status, mark)

    def get(self, names: Sequence[str]) -> list:
        """Values of variables by name (any type; convenience, not for the hot path)."""
        out = []
        mark = len(self.log)
        for name in names:
            v = self.variable(name)
            getter = {"Real": self._fmu.getReal, "Integer": self._fmu.getInteger,
                      "Boolean": self._fmu.getBoolean, "String": self._fmu.getString}[v.type]
            try:
                out.append(getter([v.valueReference])[0])
            except FMICallException as exc:
                self._raise(f"fmi2Get{v.type}", exc.status, mark)
        return out

    # -------------------------------------------------------------- life cycle
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Set up the experiment, apply the stored values and run initialization mode."""
        self._call("setupExperiment", None, start_time, stop_time)
        ordered = dict(sorted(self._pending.items(),
                              key=lambda kv: self.variable(kv[0]).type != "Integer"))
        self._apply(ordered)
        self._call("enterInitializationMode")
        self._call("exitInitializationMode")
        self._initialized = True
        self.time = start_time

    def do_step(self, h: float) -> None:
        """Advance by ``h`` from the current time."""
        status = self._do_step(self._fmu.component, self.time, h, 1)
        if status > 1:
            self._raise("fmi2DoStep", status)
        self.time += h

    def get_state(self) -> object:
        """An FMU state (``fmi2GetFMUstate``) to roll back to."""
        return self._fmu.getFMUstate()

    def set_state(self, state: object, time: float) -> None:
        """Restore an FMU state taken at ``time``."""
        self._fmu.setFMUstate(state)
        self.time = time

    def close(self) -> None:
        """Terminate and free the instance (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._initialized:
                self._fmu.terminate()
        except FMICallException:
            pass
        finally:
            self._fmu.freeInstance()
            shutil.rmtree(self._unzipped, ignore_errors=True)

    def __enter__(self) -> FmuSlave:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
