"""The Slave protocol of the co-simulation master, and Python slaves.

A slave has named variables (``Port``: type, causality, unit), can be initialized, stepped from
t to t + h with its inputs held, and read and written by name. The master talks to every slave
through this protocol only; FMUs implement it in ``cosim.engine.fmu_slave``.

Semantics (as FMI Co-Simulation): initialization is a mode, entered by
``enter_initialization(start, stop)`` (parameters and start values applied) and left by
``exit_initialization()``; in between the master sets inputs and reads outputs, and
``update_initial_outputs()`` makes the slave recompute the outputs that depend on the inputs
just set (an FMU does that itself when read). ``initialize`` does both steps for callers that
drive one slave alone. After ``do_step(t, h)`` the outputs belong to t + h and were computed
with the inputs set before the step. A slave declares which outputs depend directly on which
inputs (``feedthrough``); the master orders Gauss-Seidel steps and the initialization sweeps
from it.

A slave that entered initialization once is ``started``; ``restart()`` returns it to its start
state (as it was before its first initialization), and every
:class:`~cosim.engine.master.Master` run restarts the started slaves first, so that a system
run twice runs twice. A Python slave makes its internal state in ``setup`` (called at every
initialization); an FMU is reset (or instantiated anew); a slave of the bare protocol cannot
say it starts afresh and refuses a second run.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Mapping, MutableMapping, Sequence
from dataclasses import dataclass

import numpy as np

from cosim.engine.suggest import did_you_mean
from cosim.errors import EngineError

__all__ = ["Port", "PySlave", "Slave", "SlaveError", "SlaveTerminated"]

TYPES = ("Real", "Integer", "Boolean", "String", "Binary")
CAUSALITIES = ("input", "output", "parameter", "calculatedParameter", "local", "independent")


class SlaveError(EngineError, RuntimeError):
    """A slave failed; the message names the slave and, where known, the time."""


class SlaveTerminated(Exception):
    """A slave ended the simulation itself (an FMU's ``terminateSimulation``), at ``time``.

    Not a :class:`SlaveError`: nothing failed and a step must not be retried. The master ends
    the run there and keeps the result; the slave's outputs are those at ``time``.
    """

    def __init__(self, message: str, time: float) -> None:
        super().__init__(message)
        self.time = time


@dataclass(frozen=True)
class Port:
    """One variable of a slave.

    Attributes
    ----------
    name : str
        Variable name (FMI naming, e.g. ``platform.r[1]``).
    type : str
        ``Real``, ``Integer``, ``Boolean``, ``String`` or ``Binary`` (FMI 3.0 Float32 is a Real,
        its (U)Int8..64 and every Enumeration an Integer).
    causality : str
        ``input``, ``output``, ``parameter``, ``calculatedParameter``, ``local``, ...
    unit : str or None
        Unit symbol, when the slave gives one.
    start : object
        Start value, if any.
    """

    name: str
    type: str = "Real"
    causality: str = "local"
    variability: str = "continuous"
    unit: str | None = None
    start: object = None
    description: str = ""


class Slave(ABC):
    """What the master needs from a co-simulation slave."""

    #: set by :meth:`cosim.engine.system.System.add`
    name: str = "slave"
    #: whether get_state/set_state work (for step rollback)
    can_get_state: bool = False
    #: why not, when they do not (rollback's refusal says it)
    state_refusal: str = "it does not implement get_state/set_state"
    #: whether the slave entered initialization since it was made or last restarted (the
    #: master sets it, PySlave and FmuSlave also themselves); :meth:`restart` clears it
    started: bool = False
    #: outputs computed from the current inputs at once, with no state and no time (a
    #: function, :mod:`cosim.engine.functions`): a Jacobi master lets new inputs through it
    #: within one transfer, where a slave's outputs otherwise change only when it steps
    instantaneous: bool = False

    @property
    @abstractmethod
    def ports(self) -> Mapping[str, Port]:
        """All variables by name."""

    def feedthrough(self) -> dict[str, frozenset[str]]:
        """For each output, the inputs it depends on directly (default: all of them)."""
        inputs = frozenset(n for n, p in self.ports.items() if p.causality == "input")
        return {n: inputs for n, p in self.ports.items() if p.causality == "output"}

    @abstractmethod
    def set(self, values: Mapping[str, object]) -> None:
        """Set parameters (before initialization) or inputs (any time) by name."""

    @abstractmethod
    def get(self, names: Sequence[str]) -> list:
        """Values of variables by name."""

    @abstractmethod
    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        """Apply parameters and start values and enter initialization mode at ``start_time``:
        inputs can be set and outputs read until :meth:`exit_initialization`."""

    def exit_initialization(self) -> None:  # noqa: B027 - optional hook
        """Leave initialization mode: the slave is ready for its first step."""

    def update_initial_outputs(self) -> None:  # noqa: B027 - optional hook
        """In initialization mode, recompute the outputs from the inputs just set (default:
        nothing; an FMU computes them itself when they are read)."""

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Enter and leave initialization mode at ``start_time``, with the inputs as they are
        (a slave driven alone; the master exchanges values in between)."""
        self.enter_initialization(start_time, stop_time)
        self.update_initial_outputs()
        self.exit_initialization()

    @abstractmethod
    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h`` with the current inputs held."""

    def real_reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        """A preallocated reader of Real variables (override for speed)."""
        names = list(names)
        return lambda: np.asarray(self.get(names), dtype=float)

    def real_writer(self, names: Sequence[str]) -> Callable[[Iterable[float]], None]:
        """A preallocated writer of Real inputs (override for speed)."""
        names = list(names)
        return lambda values: self.set(dict(zip(names, values, strict=True)))

    def real_writer_from(self, names: Sequence[str], array: np.ndarray,
                         index: slice | np.ndarray) -> Callable[[], None]:
        """A function that sets the Real inputs ``names`` to ``array[index]`` as it is at each
        call (a master's move out of another slave's value array; override for speed)."""
        write = self.real_writer(names)
        return lambda: write(array[index])

    def real_array(self, names: Sequence[str],
                   inputs: bool = False) -> tuple[np.ndarray, slice | np.ndarray] | None:
        """Where the Real variables ``names`` live, if the slave keeps them in a numpy array:
        ``(array, index)`` with ``array[index]`` their current values, so that a master moves
        them with one numpy copy. ``inputs=True`` asks for writing: only when every name is an
        input the slave lets be set so. None (the default) when there is no such array: the
        master uses :meth:`real_reader` and :meth:`real_writer` then."""
        return None

    def discrete_reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        """A reader of Integer and Boolean variables as an int64 array (override for speed).
        """
        names = list(names)
        return lambda: np.array(self.get(names), dtype=np.int64)

    def get_state(self) -> object:
        """A snapshot to roll back to."""
        raise NotImplementedError(f"{self.name} cannot save its state")

    def set_state(self, state: object) -> None:
        """Restore a snapshot taken by :meth:`get_state`."""
        raise NotImplementedError(f"{self.name} cannot restore a state")

    def free_state(self, state: object) -> None:  # noqa: B027 - optional hook
        """Release a snapshot that is no longer needed (FMU states hold memory)."""

    def restart(self) -> None:
        """Return to the start state, as before the first initialization, so that the next
        :meth:`enter_initialization` begins a new run (clears :attr:`started`).

        The default refuses: a slave that implements only the abstract protocol cannot be
        known to start afresh, and running it on from where the last run left it gives wrong
        numbers silently.

        Raises
        ------
        SlaveError
            Always, saying how to run again.
        """
        raise SlaveError(f"slave {self.name!r} ({type(self).__name__}) ran before and cannot "
                         "restart: it has no restart() method; to run again, build the system "
                         "anew with new slave objects, or give the class a restart() that "
                         "returns it to its start state")

    def terminate(self) -> None:  # noqa: B027 - optional hook
        """End the simulation (free resources)."""

    def recent_messages(self, n: int = 10) -> list[str]:
        """The slave's last ``n`` log messages, oldest first (default: none); the master puts
        them into the errors it raises."""
        return []

    def port(self, name: str) -> Port:
        """The variable ``name``; KeyError listing close matches when unknown."""
        try:
            return self.ports[name]
        except KeyError:
            raise KeyError(f"slave {self.name!r} has no variable {name!r}"
                           f"{did_you_mean(name, self.ports)}") from None


def _port_spec(name: str, spec: object, causality: str) -> tuple[Port, object]:
    """``spec`` is a start value, or (start, unit)."""
    unit = None
    if isinstance(spec, tuple):
        spec, unit = spec
    vtype = ("Boolean" if isinstance(spec, bool | np.bool_) else
             "Integer" if isinstance(spec, int | np.integer) else
             "String" if isinstance(spec, str) else
             "Binary" if isinstance(spec, bytes) else "Real")
    return Port(name, vtype, causality, unit=unit, start=spec), spec


def as_index(positions: Sequence[int]) -> slice | np.ndarray:
    """A slice when ``positions`` are consecutive (numpy copies those fastest), else an index
    array."""
    first = positions[0] if positions else 0
    if list(positions) == list(range(first, first + len(positions))):
        return slice(first, first + len(positions))
    return np.array(positions, dtype=np.intp)


class _Values(MutableMapping):
    """A :class:`PySlave`'s values by name: the Reals read from and written into its array,
    the others (and names that are no port) kept in a dict."""

    __slots__ = ("_slave",)

    def __init__(self, slave: PySlave) -> None:
        self._slave = slave

    def __getitem__(self, name: str) -> object:
        slave = self._slave
        i = slave._real_index.get(name)
        if i is None:
            return slave._other[name]
        return float(slave._reals[i])

    def __setitem__(self, name: str, value: object) -> None:
        self._slave._store_one(name, value)

    def __delitem__(self, name: str) -> None:
        if name in self._slave._real_index:
            raise TypeError(f"{self._slave.name}: the Real {name!r} cannot be deleted")
        del self._slave._other[name]

    def __iter__(self) -> Iterator[str]:
        slave = self._slave
        yield from slave._ports
        yield from (n for n in slave._other if n not in slave._ports)

    def __len__(self) -> int:
        slave = self._slave
        return len(slave._ports) + sum(n not in slave._ports for n in slave._other)

    def __repr__(self) -> str:
        return repr(dict(self))


class PySlave(Slave):
    """A slave written in Python: subclass and implement :meth:`step`, or use
    :meth:`from_function`.

    The Real values live in one numpy array (port name -> index), so that the master moves
    connected values and records them with numpy copies; ``values`` is the mapping view of
    every value by name (read and written as a dict).

    Parameters
    ----------
    inputs, outputs, parameters : dict
        Name -> start value, or (start value, unit). The type follows the start value
        (float -> Real, int -> Integer, bool -> Boolean, str -> String, bytes -> Binary).
    feedthrough : bool or dict
        Whether outputs depend directly on inputs (True: all on all; False: none; or a dict
        output -> iterable of inputs).
    """

    can_get_state = True

    def __init__(self, inputs: Mapping[str, object] | None = None,
                 outputs: Mapping[str, object] | None = None,
                 parameters: Mapping[str, object] | None = None,
                 feedthrough: bool | Mapping[str, Iterable[str]] = True) -> None:
        self._ports: dict[str, Port] = {}
        starts: dict[str, object] = {}
        for causality, group in (("input", inputs), ("output", outputs),
                                 ("parameter", parameters)):
            for name, spec in (group or {}).items():
                if name in self._ports:
                    raise ValueError(f"variable {name!r} declared twice")
                self._ports[name], starts[name] = _port_spec(name, spec, causality)
        # a Real with a number for its start lives in the array (one without, e.g. None,
        # stays a dict entry as it is)
        reals = [n for n, p in self._ports.items() if p.type == "Real"
                 and isinstance(starts[n], float | int | np.floating | np.integer)]
        self._real_index: dict[str, int] = {n: i for i, n in enumerate(reals)}
        self._reals = np.array([float(starts[n]) for n in reals], dtype=float)
        self._other: dict[str, object] = {n: v for n, v in starts.items()
                                          if n not in self._real_index}
        self._view = _Values(self)
        self._store_plans: dict[tuple[str, ...], np.ndarray | None] = {}
        ins = frozenset(n for n, p in self._ports.items() if p.causality == "input")
        outs = [n for n, p in self._ports.items() if p.causality == "output"]
        if feedthrough is True:
            self._feed = dict.fromkeys(outs, ins)
        elif feedthrough is False:
            self._feed = dict.fromkeys(outs, frozenset())
        else:
            self._feed = {o: frozenset(feedthrough.get(o, ())) for o in outs}
            for o, deps in self._feed.items():
                if not deps <= ins:
                    raise ValueError(f"feedthrough of {o!r} names unknown inputs "
                                     f"{sorted(deps - ins)}")
        self.time = 0.0
        self._initialized = False
        self._start_values: tuple[np.ndarray, dict[str, object]] | None = None

    # -------------------------------------------------------------- values
    @property
    def values(self) -> MutableMapping[str, object]:
        """Every value by name (a live view: reading and writing it reads and writes the
        slave)."""
        return self._view

    @values.setter
    def values(self, new: Mapping[str, object]) -> None:
        for name, value in dict(new).items():
            self._store_one(name, value)

    @property
    def value_array(self) -> np.ndarray:
        """The Real values as one float64 array, in declaration order (:meth:`index_of` says
        where each is): a live view for a subclass's hot path. The array is never replaced (a
        restart or rollback restores it in place), so a compiled kernel may keep its address
        from ``setup`` on."""
        return self._reals

    def index_of(self, name: str) -> int:
        """Where the Real ``name`` lies in :attr:`value_array` (KeyError for a variable that
        is not there: no Real, or one without a numeric start)."""
        try:
            return self._real_index[name]
        except KeyError:
            raise KeyError(f"slave {self.name!r} has no Real {name!r} in its value array"
                           f"{did_you_mean(name, self._real_index)}") from None

    def _store_one(self, name: str, value: object) -> None:
        i = self._real_index.get(name)
        if i is None:
            self._other[name] = value
            return
        try:
            self._reals[i] = value
        except (TypeError, ValueError):
            raise SlaveError(f"{self.name}: {name} is a Real; {value!r} is not a "
                             "number") from None

    def _store(self, result: Mapping[str, object]) -> None:
        """Write ``result`` (name -> value): one numpy assignment when every name is an
        array-backed Real (the plan cached per key order)."""
        keys = tuple(result)
        try:
            where = self._store_plans[keys]
        except KeyError:
            index = self._real_index
            where = (np.array([index[k] for k in keys], dtype=np.intp)
                     if all(k in index for k in keys) else None)
            if len(self._store_plans) < 64:
                self._store_plans[keys] = where
        if where is None:
            for name, value in result.items():
                self._store_one(name, value)
            return
        try:
            self._reals[where] = list(result.values())
        except (TypeError, ValueError):  # name the value that is no number
            for name, value in result.items():
                self._store_one(name, value)

    # -------------------------------------------------------------- protocol
    @property
    def ports(self) -> Mapping[str, Port]:
        return self._ports

    def _positions(self, names: Sequence[str]) -> list[int] | None:
        index = self._real_index
        positions = [index.get(self.port(n).name) for n in names]
        return None if None in positions else positions  # type: ignore[return-value]

    def real_array(self, names: Sequence[str],
                   inputs: bool = False) -> tuple[np.ndarray, slice | np.ndarray] | None:
        # only where the subclass keeps this class's get/set (one that overrides them
        # meant every access to go through its own code)
        cls = type(self)
        if inputs:
            if (cls.set is not PySlave.set or cls.real_writer is not PySlave.real_writer
                    or any(self.port(n).causality != "input" for n in names)):
                return None
        elif cls.get is not PySlave.get or cls.real_reader is not PySlave.real_reader:
            return None
        positions = self._positions(names)
        if positions is None or not positions:
            return None
        return self._reals, as_index(positions)

    def real_reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        found = self.real_array(names) if type(self).get is PySlave.get else None
        if found is None:
            return super().real_reader(names)
        array, where = found
        if isinstance(where, slice):  # a slice is a view: the values change at the next step
            return lambda: array[where].copy()
        return lambda: array[where]

    def real_writer(self, names: Sequence[str]) -> Callable[[Iterable[float]], None]:
        names = list(names)
        found = (self.real_array(names, inputs=True) if type(self).set is PySlave.set
                 else None)
        if found is None:
            return super().real_writer(names)  # its error at the first call, as before
        array, where = found

        def write(vals: Iterable[float]) -> None:
            array[where] = vals

        return write

    def feedthrough(self) -> dict[str, frozenset[str]]:
        return dict(self._feed)

    def set(self, values: Mapping[str, object]) -> None:
        for name, value in values.items():
            p = self.port(name)
            if p.causality == "parameter" and self._initialized:
                raise SlaveError(f"{self.name}: parameter {name} can only be set before "
                                 "initialization")
            if p.causality not in ("input", "parameter"):
                raise SlaveError(f"{self.name}: {name} is an {p.causality} and cannot be set")
            self._store_one(p.name, value)

    def get(self, names: Sequence[str]) -> list:
        view = self._view
        return [view[self.port(n).name] for n in names]

    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        if not self.started:  # the values a restart returns to: as they are before any run
            self._start_values = (self._reals.copy(), dict(self._other))
        self.started = True
        self.time = start_time
        self.setup(start_time)
        self._initialized = True

    def restart(self) -> None:
        """Every value back to what it was when the slave first entered initialization (its
        start values and any value set before that), parameters settable again; ``setup``
        makes the internal state anew at the next initialization. A subclass with state that
        its ``setup`` does not make again resets it here too (and calls this)."""
        if self._start_values is not None:
            reals, other = self._start_values
            # in place: a master's memoryviews and a kernel's address point at this array
            self._reals[:] = reals
            self._other = dict(other)
        self.time = 0.0
        self._initialized = False
        self.started = False

    def update_initial_outputs(self) -> None:
        try:
            result = self.initial_outputs(self.time)
        except Exception as exc:
            raise SlaveError(f"{self.name}: initial outputs at t = {self.time:.6g} s failed: "
                             f"{exc}") from exc
        if result:
            self._store(result)

    def do_step(self, t: float, h: float) -> None:
        try:
            result = self.step(t, h)
        except Exception as exc:
            raise SlaveError(f"{self.name}: step at t = {t:.6g} s failed: {exc}") from exc
        if result:
            self._store(result)
        self.time = t + h

    def get_state(self) -> object:
        return (self._reals.copy(), dict(self._other)), self.time, self.save()

    def set_state(self, state: object) -> None:
        (reals, other), self.time, extra = state  # type: ignore[misc]
        self._reals[:] = reals  # in place: the master's copies keep pointing at the array
        self._other = dict(other)
        self.restore(extra)

    # -------------------------------------------------------------- for subclasses
    def setup(self, start_time: float) -> None:
        """Called once at initialization (parameters are set)."""

    def step(self, t: float, h: float) -> Mapping[str, object] | None:
        """Compute the outputs for ``t + h`` from ``self.values``; return them (or write them
        into ``self.values``)."""
        raise NotImplementedError

    def initial_outputs(self, t: float) -> Mapping[str, object] | None:
        """In initialization mode: the outputs at the start time ``t`` from the inputs set so
        far (called after every change of them; keep state untouched). Default: None, the
        outputs keep their start values or what :meth:`setup` wrote."""
        return None

    def save(self) -> object:
        """Internal state beyond ``values`` for rollback (override if any)."""
        return None

    def restore(self, state: object) -> None:
        """Restore what :meth:`save` returned."""

    @classmethod
    def from_function(cls, function: Callable[..., Mapping[str, object]],
                      inputs: Mapping[str, object], outputs: Mapping[str, object],
                      parameters: Mapping[str, object] | None = None,
                      feedthrough: bool | Mapping[str, Iterable[str]] = True) -> PySlave:
        """A slave whose outputs are ``function(t, h, **inputs, **parameters)`` (a dict).

        In initialization mode the outputs with direct feed-through are
        ``function(start_time, 0.0, ...)``: the outputs at the start from the inputs there (the
        function is pure, so calling it again is safe); the others keep their start values.
        """
        slave = cls(inputs, outputs, parameters, feedthrough)
        keys = [n for n, p in slave.ports.items() if p.causality in ("input", "parameter")]
        direct = {o for o, deps in slave.feedthrough().items() if deps}

        def step(t: float, h: float) -> Mapping[str, object]:
            return function(t, h, **{k: slave.values[k] for k in keys})

        def initial_outputs(t: float) -> Mapping[str, object] | None:
            if not direct:
                return None
            return {k: v for k, v in step(t, 0.0).items() if k in direct}

        slave.step = step  # type: ignore[method-assign]
        slave.initial_outputs = initial_outputs  # type: ignore[method-assign]
        return slave
