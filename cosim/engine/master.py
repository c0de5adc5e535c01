"""Fixed-step co-simulation master: Gauss-Seidel (ordered by direct feed-through) or Jacobi,
multi-rate, values exchanged in initialization mode, optional step rollback, recording into
preallocated arrays.

Gauss-Seidel order: a slave whose output depends directly on its inputs (feed-through) steps
before the slaves it feeds, so they see the output computed from this step's inputs; a slave
without feed-through (its outputs are its state) steps after its consumers, so they use the
state at the start of the step (a sampled-data loop without a spurious delay). A cycle of
feed-through connections is an algebraic loop and is reported with its variables. Where the
second rule cannot hold for every pair (e.g. two state-output slaves feeding each other), the
classic Gauss-Seidel sequence results: the later slave sees the earlier one's new outputs.
Jacobi: every slave takes its inputs from the outputs at the start of the step, also where
an output depends directly on the slave's own inputs, which are set in the same transfer (as
libcosim reads a slave's outputs once per step); only an instantaneous slave (a function of
:mod:`cosim.engine.functions`) passes new inputs on at once, so that a consumer after it in
the order gets them in the same transfer (the default Jacobi order puts functions first).
Integers, Booleans and Strings too: they are read at the step's start. With rates,
a connection carries a value only at the points where both its ends are due (multiples of the
lcm of their rates, libcosim's rule): a fast slave fed by a slower one holds the value of
their last common point, not the slower one's output already computed past its own time.

Initialization (as the FMI standard means it, and as libcosim and Ecos do): every slave enters
initialization mode; then sweeps copy every connection's value into its input, slave by slave
in feed-through order (a feed-through slave before the slaves it feeds), until a sweep changes
no input (to ``init_tolerance``): a chain settles in one sweep (the second confirms it), an
algebraic loop (only runnable with ``order=`` or Jacobi) after as many as it needs, or the run
ends with :class:`InitializationError` naming the connections that did not settle. Then every
slave leaves initialization mode and the first step starts from consistent values.

Rollback (``rollback=True``) with rates: a slave is never asked to step from a time it is not
at. The run is cut into frames of ``lcm(rates)`` base steps (one base step without rates), at
whose start every slave is due; each frame begins with every slave's state saved. When any step
in the frame fails, every slave returns to the frame's start and the frame runs again as two
halves, each the same schedule at half the base step (every slave's own steps halved: a slave
of rate r steps r h / 2), recursively up to ``max_halvings`` times. The recorded communication
points stay those of the base step; a callback sees each of them once.

Per step the master does only what it planned once per run: the schedule (for each step of
a frame of ``lcm(rates)`` steps, the due slaves in order with their transfers), one move per
source and type into each slave (a numpy copy between Python slaves' value arrays, an FMU's
preallocated reader or writer otherwise) and one copy per slave into the preallocated record.
A slave read through a reader (an FMU) is read once per change, as libcosim reads a slave's
outputs once per step: after the master stepped it or set its inputs, and after each callback
(which may set inputs); a slave that changes another one's inputs behind the master's back
is not seen until that one steps.

Real-time pacing (``real_time_factor``): communication point ``t`` is due at wall time
``t * real_time_factor`` after the first step starts; the master sleeps until each point is
due. A point reached later than one paced step (``step * real_time_factor``) after it was due
is an overrun: the step that took it there made the run fall behind. The schedule then
restarts from that point (the run does not rush to catch up), so one slow step counts once and
``behind_s`` sums the time lost. Smaller delays (sleep jitter) are caught up by the next sleep.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from cosim.engine.result_csv import write_csv
from cosim.engine.slave import Slave, SlaveError, SlaveTerminated, as_index
from cosim.engine.system import Connection, System
from cosim.errors import EngineError

__all__ = ["AlgebraicLoopError", "InitializationError", "Master", "SimulationError",
           "write_csv"]

ALGORITHMS = ("gauss-seidel", "jacobi")


class AlgebraicLoopError(EngineError, ValueError):
    """The connections close a loop of direct feed-through."""


class SimulationError(EngineError, RuntimeError):
    """A run failed part-way; ``result`` holds everything recorded up to the failure, ``slave``
    names the failing slave and ``messages`` holds its last log messages (also in the text)."""

    def __init__(self, message: str, result: np.ndarray, time: float, slave: str,
                 messages: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.result, self.time, self.slave = result, time, slave
        self.messages = list(messages)

    def __reduce__(self) -> tuple:
        # a failed run crosses process boundaries (reproduce's workers): rebuild from all fields
        return type(self), (str(self), self.result, self.time, self.slave, self.messages)


class InitializationError(SimulationError):
    """Initialization failed: a slave refused, or connected values did not settle (``slave``
    is empty then and the message names the connections)."""


class _Stop(Exception):
    """The callback asked to stop the run."""


def _quoted(message: str, text: str) -> bool:
    """Whether ``text`` already quotes ``message``, also without the ``[status] category: ``
    an FMU's :meth:`~cosim.engine.slave.Slave.recent_messages` puts before each (its errors
    quote the bare text)."""
    body = message.split("] ", 1)[1] if message.startswith("[") and "] " in message else message
    return any(part in text for part in (message, body, body.split(": ", 1)[-1]))


def _topological(nodes: list[str], edges: set[tuple[str, str]]) -> list[str] | None:
    """Kahn's algorithm, ties broken by the order of ``nodes``; None if there is a cycle."""
    indeg = dict.fromkeys(nodes, 0)
    for _, b in edges:
        indeg[b] += 1
    out, ready = [], [n for n in nodes if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        out.append(n)
        for a, b in sorted(edges, key=lambda e: nodes.index(e[1])):
            if a == n:
                indeg[b] -= 1
                if indeg[b] == 0:
                    ready.append(b)
                    ready.sort(key=nodes.index)
    return out if len(out) == len(nodes) else None


def _feedthrough_loop(system: System, feed: dict[str, dict[str, frozenset[str]]]) -> list[str]:
    """Variables of a directed cycle through connections and feed-through, or []."""
    graph: dict[str, list[str]] = {}
    for c in system.connections:
        graph.setdefault(f"{c.source}.{c.source_var}", []).append(f"{c.target}.{c.target_var}")
    for slave, outs in feed.items():
        for out, ins in outs.items():
            for i in ins:
                graph.setdefault(f"{slave}.{i}", []).append(f"{slave}.{out}")
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(v: str) -> list[str]:
        state[v] = 1
        stack.append(v)
        for w in graph.get(v, []):
            if state.get(w) == 1:
                return [*stack[stack.index(w):], w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        state[v] = 2
        stack.pop()
        return []

    for v in list(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return []


def gauss_seidel_order(system: System) -> list[str]:
    """The Gauss-Seidel stepping order of the system's slaves (see the module docstring)."""
    names = list(system.slaves)
    feed = {n: s.feedthrough() for n, s in system.slaves.items()}
    must, prefer = set(), []
    for c in system.connections:
        if c.source == c.target:
            continue
        if feed[c.source].get(c.source_var):
            must.add((c.source, c.target))
        else:
            prefer.append((c.target, c.source))
    if _topological(names, must) is None:
        loop = _feedthrough_loop(system, feed)
        if loop:
            raise AlgebraicLoopError("algebraic loop through direct feed-through: "
                                     + " -> ".join(loop))
        raise AlgebraicLoopError("the feed-through connections admit no stepping order "
                                 f"(between {sorted({a for a, _ in must})}); use jacobi or "
                                 "give order=")
    edges = set(must)
    for edge in prefer:
        if _topological(names, edges | {edge}) is not None:
            edges.add(edge)
    order = _topological(names, edges)
    assert order is not None
    return order


def jacobi_order(system: System) -> list[str]:
    """The Jacobi order: the slaves as added, but the instantaneous ones (functions) first,
    each after the functions that feed it, so that their transfers come before those of their
    consumers (module docstring)."""
    names = list(system.slaves)
    functions = [n for n in names if system.slaves[n].instantaneous]
    edges = {(c.source, c.target) for c in system.connections
             if c.source in functions and c.target in functions and c.source != c.target}
    first = _topological(functions, edges)
    if first is None:
        loop = _feedthrough_loop(system, {n: system.slaves[n].feedthrough() for n in functions})
        raise AlgebraicLoopError("functions feed each other in a loop: " + " -> ".join(loop))
    return first + [n for n in names if n not in functions]


def initialization_order(system: System, order: Sequence[str]) -> list[str]:
    """The order of the initialization sweeps: ``order`` rearranged so that a feed-through
    slave comes before the slaves it feeds (unchanged where ``order`` already does, or where
    an algebraic loop leaves no such order: the sweeps iterate it then)."""
    feed = {n: s.feedthrough() for n, s in system.slaves.items()}
    must = {(c.source, c.target) for c in system.connections
            if c.source != c.target and feed[c.source].get(c.source_var)}
    return _topological(list(order), must) or list(order)


class _Outputs:
    """The Real outputs of a slave read through a reader (an FMU), read once per change: the
    union of what the transfers and the record take from it, read again only after the master
    set its inputs or stepped it, or a callback ran (as libcosim reads a slave's outputs once
    per step).

    ``values`` is one array for the run (a reader that returns a new array each time is copied
    into it), so that a consumer may keep views of it; it is read once when made (after
    initialization), to take a reader's own buffer (an FMU's) as that array."""

    def __init__(self, slave: Slave, names: Sequence[str]) -> None:
        self.names = list(dict.fromkeys(names))
        self.at = {n: i for i, n in enumerate(self.names)}
        self._read = slave.real_reader(self.names)
        self.fresh = False
        first = self._read()
        self.values = (first if isinstance(first, np.ndarray) and first.dtype == np.float64
                       and first.shape == (len(self.names),) else
                       np.array(first, dtype=float))

    def get(self) -> np.ndarray:
        """The current values (read if they may have changed)."""
        if not self.fresh:
            new = self._read()
            if new is not self.values:
                self.values[:] = new
            self.fresh = True
        return self.values

    def index(self, names: Sequence[str]) -> slice | np.ndarray:
        """Where ``names`` are in :meth:`get`'s array."""
        return as_index([self.at[n] for n in names])


def _contiguous_views(dst: np.ndarray, dst_at: object, src: np.ndarray,
                      src_at: object) -> tuple[memoryview, memoryview] | None:
    """``dst[dst_at]`` and ``src[src_at]`` as memoryviews made once, when both are
    contiguous slices of one-dimensional arrays of one dtype (else None): copying between
    them skips numpy's indexing at every call. Valid as long as the arrays are (a slave keeps
    its value array for its life, as the numpy moves assume too)."""
    if not (isinstance(dst_at, slice) and isinstance(src_at, slice)
            and dst_at.step in (None, 1) and src_at.step in (None, 1)
            and dst.ndim == src.ndim == 1 and dst.dtype == src.dtype
            and dst.flags.c_contiguous and src.flags.c_contiguous):
        return None
    return memoryview(dst)[dst_at], memoryview(src)[src_at]


def _real_move(source: Slave, target: Slave, source_vars: list[str], target_vars: list[str],
               cached: _Outputs | None = None) -> Callable[[], None]:
    """Copies Reals of one source into the target: one numpy copy between the slaves' value
    arrays where both keep one, else from the source's reader (or its ``cached`` outputs)
    into the target's array or writer."""
    into = target.real_array(target_vars, inputs=True)
    fro = source.real_array(source_vars)
    if fro is not None:
        src, src_at = fro
        if into is not None:
            dst, dst_at = into
            views = _contiguous_views(dst, dst_at, src, src_at)
            if views is not None:  # a third of numpy's cost for a slice into a slice
                dst_view, src_view = views

                def move() -> None:
                    dst_view[:] = src_view
                return move

            def move() -> None:
                dst[dst_at] = src[src_at]
            return move
        return target.real_writer_from(target_vars, src, src_at)
    elif cached is not None:
        at, get = cached.index(source_vars), cached.get
        if into is not None:  # the common case in one function: one call less per step
            dst, dst_at = into
            views = _contiguous_views(dst, dst_at, cached.values, at)
            if views is not None:
                dst_view, src_view = views

                def move() -> None:
                    get()  # read if stale, into the array the view looks at
                    dst_view[:] = src_view
                return move

            def move() -> None:
                dst[dst_at] = get()[at]
            return move

        def read() -> np.ndarray:
            return get()[at]
    else:
        read = source.real_reader(source_vars)
    if into is not None:
        dst, dst_at = into

        def move() -> None:
            dst[dst_at] = read()
    else:
        write = target.real_writer(target_vars)

        def move() -> None:
            write(read())
    return move


def _at_step_start(read: Callable[[], object], snapshots: list,
                   copy: Callable[[object], object] = np.copy) -> Callable[[], object]:
    """``read`` as it returned at the step's start: the function that reads it (into a
    ``copy``: a reader may refill one buffer) is appended to ``snapshots``, which a Jacobi
    master calls before a step's first transfer."""
    held = [copy(read())]

    def take() -> None:
        held[0] = copy(read())
    snapshots.append(take)
    return lambda: held[0]


def _discrete_move(source: Slave, target: Slave, source_vars: list[str],
                   target_vars: list[str],
                   snapshots: list | None = None) -> Callable[[], None]:
    """Copies Integers and Booleans of one source into the target (one read, one set); with
    ``snapshots``, the values of the step's start (:func:`_at_step_start`)."""
    read = source.discrete_reader(source_vars)
    if snapshots is not None:
        read = _at_step_start(read, snapshots)
    kinds = [(name, bool if target.port(name).type == "Boolean" else int)
             for name in target_vars]

    def move() -> None:
        target.set({name: kind(v) for (name, kind), v in zip(kinds, read(), strict=True)})
    return move


def _value_move(source: Slave, target: Slave, source_vars: list[str],
                target_vars: list[str], snapshots: list | None = None) -> Callable[[], None]:
    """Copies values of any type (String, Binary) of one source into the target; with
    ``snapshots``, the values of the step's start (:func:`_at_step_start`)."""
    def get() -> list:
        return source.get(source_vars)
    read = get if snapshots is None else _at_step_start(get, snapshots, list)

    def move() -> None:
        target.set(dict(zip(target_vars, read(), strict=True)))
    return move


class _Transfer:
    """Copies every connected value into one slave's inputs (or those of ``connections``):
    per source and type, one move built once (a numpy copy, or a preallocated reader and
    writer). With ``outputs`` (slave name -> :class:`_Outputs`), Reals of those sources come
    from their one read, and the target's own outputs are marked as changed (unless ``mark``
    is False: under Jacobi a slave's new inputs must not reach the others before it steps).
    With ``snapshots`` (Jacobi), the other types come from reads made at the step's start
    (:func:`_at_step_start`), but from an instantaneous slave as they are."""

    def __init__(self, system: System, target: str,
                 outputs: Mapping[str, _Outputs] | None = None, mark: bool = True,
                 connections: Sequence[Connection] | None = None,
                 snapshots: list | None = None) -> None:
        outputs = outputs or {}
        groups: dict[tuple[str, Callable], tuple[list[str], list[str]]] = {}
        for c in system.connections_into(target) if connections is None else connections:
            kind = system.slaves[c.source].port(c.source_var).type
            make = (_real_move if kind == "Real" else
                    _discrete_move if kind in ("Integer", "Boolean") else _value_move)
            srcs, dsts = groups.setdefault((c.source, make), ([], []))
            srcs.append(c.source_var)
            dsts.append(c.target_var)
        tgt = system.slaves[target]
        # Reals first, then the others, as they were always set
        order = sorted(groups, key=lambda key: key[1] is not _real_move)
        moves = []
        for src, make in order:
            source, (source_vars, target_vars) = system.slaves[src], groups[src, make]
            if make is _real_move:
                moves.append(make(source, tgt, source_vars, target_vars, outputs.get(src)))
                continue
            held = None if source.instantaneous else snapshots
            try:
                moves.append(make(source, tgt, source_vars, target_vars, held))
            except TypeError:  # e.g. an FMI 3.0 array variable: through get and set
                moves.append(_value_move(source, tgt, source_vars, target_vars, held))
        self.moves = tuple(moves)
        self._changed = outputs.get(target) if mark else None

    def __call__(self) -> None:
        for move in self.moves:
            move()
        if self._changed is not None:  # its inputs are set: outputs may follow them
            self._changed.fresh = False

    def fastest(self) -> Callable[[], None] | None:
        """What the schedule calls: None when there is nothing to copy, else the moves (and
        the mark of the target's outputs) in one function without a loop for up to three
        moves (a loop over a tuple and a call per move cost more than the moves' numpy copies
        save), else the transfer itself."""
        moves, changed = self.moves, self._changed
        if changed is None:
            if not moves:
                return None
            if len(moves) == 1:
                return moves[0]
            if len(moves) == 2:
                first, second = moves

                def two() -> None:
                    first()
                    second()
                return two
            if len(moves) == 3:
                first, second, third = moves

                def three() -> None:
                    first()
                    second()
                    third()
                return three
        elif len(moves) == 1:
            (first,) = moves

            def one_marked() -> None:
                first()
                changed.fresh = False
            return one_marked
        elif len(moves) == 2:
            first, second = moves

            def two_marked() -> None:
                first()
                second()
                changed.fresh = False
            return two_marked
        return self


class _Recorder:
    """Preallocated recording of chosen variables; a numpy structured array at the end.

    Per slave and sample one copy: a slave that keeps its Reals in an array copies that array
    whole, an FMU read once per change (:class:`_Outputs`) that one read whole (the chosen
    columns of both are taken out at the end); other Reals, Integers and Booleans by one
    preallocated reader per slave and kind."""

    def __init__(self, system: System, names: Sequence[str], rows: int) -> None:
        self.names = list(names)
        self.fields: list[tuple[str, type]] = [("time", np.float64)]
        groups: dict[tuple[str, bool], list[tuple[int, str]]] = {}
        for col, full in enumerate(self.names):
            slave, port = system.resolve(full)
            kind = {"Real": np.float64, "Integer": np.int64, "Boolean": np.bool_}.get(port.type)
            if kind is None:
                raise TypeError(f"{full} is a {port.type}: only Real, Integer and Boolean "
                                "variables can be recorded")
            self.fields.append((full, kind))
            groups.setdefault((slave, port.type == "Real"), []).append((col, port.name))
        self._groups = groups
        self._rows = rows
        # (block's flat memoryview, the array's memoryview, its length): a stable array (a
        # slave's own) copied whole into row n at [n * width, (n + 1) * width), half the cost
        # of numpy's block[n] = array
        self._arrays: list[tuple] = []
        # (refresh, flat block, the array's view, its length): an FMU's one read (_Outputs)
        self._cached: list[tuple] = []
        self._reads: list[tuple] = []  # (block, reader)
        self._columns: list[tuple] = []  # (block, column of the block, record column)
        self.time = np.zeros(rows)
        self.count = 0

    def reads(self) -> dict[str, list[str]]:
        """The Real variables it records, by slave."""
        out: dict[str, list[str]] = {}
        for (name, real), cols in self._groups.items():
            if real:
                out.setdefault(name, []).extend(v for _, v in cols)
        return out

    def attach(self, system: System, outputs: Mapping[str, _Outputs]) -> None:
        """Make the readers (after initialization; Reals of the slaves in ``outputs`` from
        their one read per change) and the blocks the samples go into."""
        rows = self._rows
        for (name, real), cols in self._groups.items():
            slave = system.slaves[name]
            variables = [v for _, v in cols]
            found = slave.real_array(variables) if real else None
            if found is not None and len(found[0]) <= max(64, 4 * len(cols)):
                array, where = found  # the whole array: one contiguous copy per sample
                block = np.zeros((rows, len(array)))
                picked = np.arange(len(array))[where]
                if array.ndim == 1 and array.dtype == block.dtype and array.flags.c_contiguous:
                    self._arrays.append((memoryview(block.reshape(-1)), memoryview(array),
                                         len(array)))
                else:
                    self._reads.append((block, lambda array=array: array))
            else:
                if real and name in outputs:  # its one read whole: no gather per sample
                    cached = outputs[name]
                    block = np.zeros((rows, len(cached.names)))
                    picked = np.array([cached.at[v] for v in variables])
                    self._cached.append((cached.get, memoryview(block.reshape(-1)),
                                         memoryview(cached.values), len(cached.names)))
                else:
                    read = (slave.real_reader(variables) if real
                            else slave.discrete_reader(variables))
                    block = np.zeros((rows, len(cols)))
                    picked = np.arange(len(cols))
                    self._reads.append((block, read))
            self._columns += [(block, int(j), col) for j, (col, _) in zip(picked, cols,
                                                                          strict=True)]

    def sample(self, t: float) -> None:
        n = self.count
        for flat, array, width in self._arrays:
            flat[n * width:(n + 1) * width] = array
        for refresh, flat, array, width in self._cached:
            refresh()  # read if stale, into the array the view looks at
            flat[n * width:(n + 1) * width] = array
        for block, read in self._reads:
            block[n] = read()
        self.time[n] = t
        self.count = n + 1

    def result(self) -> np.ndarray:
        out = np.zeros(self.count, dtype=self.fields)
        out["time"] = self.time[:self.count]
        for block, j, col in self._columns:
            out[self.names[col]] = block[:self.count, j]
        return out


class Master:
    """Runs a :class:`System` with a fixed communication step.

    Parameters
    ----------
    system : System
        The slaves and their connections.
    step : float
        Base communication step (s).
    algorithm : {"gauss-seidel", "jacobi"}
        Coupling scheme.
    rates : dict, optional
        Slave name -> integer multiple of ``step`` at which it steps (multi-rate).
    order : list of str, optional
        Explicit Gauss-Seidel order (default: from direct feed-through).
    rollback : bool
        If a step fails, return every slave to the start of its frame (``lcm(rates)`` base
        steps) and run the frame again as two halves at half the base step, each slave's own
        steps halved (module docstring), up to ``max_halvings`` times; needs every slave to
        get/set its state.
    max_halvings : int
        How deep a frame may be halved before the failure ends the run.
    init_tolerance : float
        A connected Real counts as settled in initialization when a sweep changes it by at most
        this, relative to ``max(1, |value|)``; other types must repeat exactly.
    max_init_sweeps : int
        Sweeps over the connections in initialization mode before :class:`InitializationError`.
    messages : int
        How many of the failing slave's last log messages an error carries.
    real_time_factor : float, optional
        Pace the run to the wall clock: one simulated second takes ``real_time_factor``
        seconds (1.0: real time, 2.0: half speed); None runs as fast as it can. After a run,
        ``overruns`` counts the steps that made it fall behind and ``behind_s`` the time lost
        (module docstring).
    stop_time_defined : bool
        Tell the slaves the run's stop time when they enter initialization (FMI's
        ``stopTimeDefined``; default). False tells them none, as libcosim does (OSP files): an
        FMU that refuses to step past its stop time then also takes a last step that ends an
        ulp beyond it (the step's start is ``start + k * step``).
    """

    def __init__(self, system: System, step: float, algorithm: str = "gauss-seidel",
                 rates: Mapping[str, int] | None = None, order: Sequence[str] | None = None,
                 rollback: bool = False, max_halvings: int = 4, init_tolerance: float = 1e-10,
                 max_init_sweeps: int = 100, messages: int = 10,
                 real_time_factor: float | None = None,
                 stop_time_defined: bool = True) -> None:
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"communication step {step!r} must be a positive number")
        if algorithm not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {algorithm!r}; use one of {ALGORITHMS}")
        if not system.slaves:
            raise ValueError("the system has no slaves")
        if real_time_factor is not None and not (np.isfinite(real_time_factor)
                                                 and real_time_factor > 0):
            raise ValueError(f"real_time_factor {real_time_factor!r} must be a positive number "
                             "(1.0: real time) or None (as fast as possible)")
        if not (init_tolerance >= 0 and max_init_sweeps >= 2):
            raise ValueError(f"init_tolerance {init_tolerance!r} must be >= 0 and "
                             f"max_init_sweeps {max_init_sweeps!r} >= 2 (the second sweep "
                             "confirms the first)")
        self.system, self.step, self.algorithm = system, float(step), algorithm
        self._gauss_seidel = algorithm == "gauss-seidel"
        self.rates = dict.fromkeys(system.slaves, 1)
        for name, rate in (rates or {}).items():
            if name not in system.slaves:
                raise KeyError(f"rates names unknown slave {name!r}")
            if int(rate) != rate or rate < 1:
                raise ValueError(f"rate of {name!r} must be a positive integer, got {rate!r}")
            self.rates[name] = int(rate)
        if order is not None:
            if sorted(order) != sorted(system.slaves):
                raise ValueError(f"order {list(order)} must list every slave once: "
                                 f"{list(system.slaves)}")
            self.order = list(order)
        else:
            self.order = (gauss_seidel_order(system) if algorithm == "gauss-seidel"
                          else jacobi_order(system))
        self.init_order = initialization_order(system, self.order)
        if rollback:
            cannot = [f"{n!r} ({s.state_refusal})" for n, s in system.slaves.items()
                      if not s.can_get_state]
            if cannot:
                raise ValueError(f"rollback needs every slave to get/set its state; "
                                 f"{', '.join(cannot)} cannot")
        self.rollback, self.max_halvings = rollback, max_halvings
        #: base steps per rollback frame: every slave is due at a frame's start
        self.frame = math.lcm(*self.rates.values())
        self.init_tolerance, self.max_init_sweeps = float(init_tolerance), int(max_init_sweeps)
        self.messages = messages
        self.stop_time_defined = bool(stop_time_defined)
        self.rollbacks = 0
        self.init_sweeps = 0
        self.real_time_factor = None if real_time_factor is None else float(real_time_factor)
        #: steps of the last run that made it fall behind the wall clock, and the time lost
        self.overruns, self.behind_s = 0, 0.0
        #: (slave, time) when a slave ended the last run early, else None
        self.terminated: tuple[str, float] | None = None
        self._outputs: dict[str, _Outputs] = {}  # per run: the slaves read once per change
        self._start_values: tuple = ()  # per run, Jacobi: their reads at a step's start
        self._marks: dict[str, bool] = {}  # per run: whose transfer marks its outputs changed
        self._snapshots: list | None = None  # per run, Jacobi: Integer, Boolean, String reads

    def run(self, stop_time: float, record: Sequence[str] = (), start_time: float = 0.0,
            csv_path: str | Path | None = None,
            callback: Callable[[float], bool | None] | None = None,
            progress: bool | None = None) -> np.ndarray:
        """Initialize every slave (values exchanged to a fixed point), step to ``stop_time``
        and return the recorded variables.

        Parameters
        ----------
        stop_time : float
            End of the run (a whole number of steps after ``start_time``).
        record : list of str
            ``"slave.variable"`` names to record at every communication point.
        csv_path : path, optional
            Also write the result as CSV (FMI cross-check style); written on failure too.
        callback : callable, optional
            Called as ``callback(t)`` after every communication point (once each, also when
            rollback repeats a frame); returning False stops the run.
        progress : bool, optional
            tqdm progress bar (default: on for long runs on a terminal).

        Returns
        -------
        numpy structured array with ``time`` first. When a slave ends the simulation itself
        (:class:`~cosim.engine.slave.SlaveTerminated`), the run ends after that step, whose
        row is the last, and ``self.terminated`` says ``(slave, time)``.

        Raises
        ------
        InitializationError
            A slave refused to initialize, or connected values did not settle.
        SimulationError
            A slave failed; ``.result`` holds what was recorded up to then, the message the
            failing slave's last log messages.
        """
        span = stop_time - start_time
        n_steps = round(span / self.step)
        if not np.isfinite(span) or span <= 0 or abs(n_steps * self.step - span) > 1e-9 * max(
                1.0, abs(span)):
            raise ValueError(f"stop_time - start_time = {span!r} s must be a positive whole "
                             f"number of steps of {self.step} s")
        recorder = _Recorder(self.system, record, n_steps + 1)
        self._t = start_time
        try:
            self._initialize(start_time, stop_time)
            self._outputs = self._read_once(recorder)
            # Jacobi: a slave's outputs stay those of the step's start while the others'
            # inputs are set, even where they depend on its own new inputs (as libcosim
            # reads them once per step); only an instantaneous slave (a function) passes its
            # new inputs on at once, so its consumers see them in the same transfer
            slaves = self.system.slaves
            self._marks = {name: self._gauss_seidel or slaves[name].instantaneous
                           for name in self.order}
            self._snapshots = None if self._gauss_seidel else []
            transfers = {name: _Transfer(self.system, name, self._outputs,
                                         mark=self._marks[name], snapshots=self._snapshots)
                         for name in self.order}
            recorder.attach(self.system, self._outputs)
        except InitializationError as exc:
            exc.result = recorder.result()  # no row, but the recorded columns
            raise
        except Exception as exc:
            slave = getattr(exc, "slave_name", "") or self._failing
            raise self._error(InitializationError, f"initialization failed in slave {slave!r}: "
                              f"{exc}", recorder.result(), start_time, slave, exc) from exc
        recorder.sample(start_time)
        show = progress if progress is not None else (sys.stderr.isatty() and n_steps > 20_000)
        bar = None
        if show:
            from tqdm import tqdm

            bar = tqdm(total=n_steps, unit="step", mininterval=0.5)
        self._start, self._recorder, self._callback, self._bar = (start_time, recorder,
                                                                  callback, bar)
        self._reported = 0
        self.terminated = None
        self.overruns, self.behind_s = 0, 0.0
        self._paced_from = (0, time.perf_counter())  # (communication point, its wall time)
        self._plan = self._phases(transfers)
        # Jacobi: what a step's transfers read, read at its start (the Reals' one read per
        # change of the slaves that are not instantaneous, the others' snapshots)
        self._start_values = tuple(o.get for n, o in self._outputs.items()
                                   if not self.system.slaves[n].instantaneous) + tuple(
            self._snapshots or ())
        try:
            if self.rollback:
                for n in range(0, n_steps, self.frame):
                    self._frame(n, min(self.frame, n_steps - n), 0, transfers)
            else:  # one frame: no state to save, the plain multi-rate schedule
                self._frame(0, n_steps, 0, transfers)
        except _Stop:
            pass
        except Exception as exc:  # a slave or our own bug: keep what was recorded
            result = recorder.result()
            if csv_path is not None:
                write_csv(csv_path, result)
            slave = getattr(exc, "slave_name", "") or self._failing
            raise self._error(SimulationError, f"run failed at t = {self._t:.6g} s in slave "
                              f"{slave!r}: {exc}", result, self._t, slave, exc) from exc
        finally:
            if bar is not None:  # it moves in chunks of 1000 steps: the rest at the end
                bar.update(self._reported - bar.n)
                bar.close()
            self._recorder = self._callback = self._bar = None
        result = recorder.result()
        if csv_path is not None:
            write_csv(csv_path, result)
        return result

    _failing = ""

    def _error(self, kind: type[SimulationError], message: str, result: np.ndarray, t: float,
               slave: str, exc: BaseException) -> SimulationError:
        """``kind`` with the failing slave's last log messages that ``exc`` does not already
        quote."""
        messages: list[str] = []
        if slave in self.system.slaves:
            try:
                messages = list(self.system.slaves[slave].recent_messages(self.messages))
            except Exception:  # a broken slave must not hide the first error
                messages = []
        text = str(exc)
        new = [m for m in messages if m and not _quoted(m, text)]
        if new:
            message += f" [last messages of {slave!r}: " + " | ".join(new) + "]"
        return kind(message, result, t, slave, messages)

    # -------------------------------------------------------------- initialization
    def _initialize(self, start_time: float, stop_time: float) -> None:
        """Restart the slaves that ran before, enter initialization mode everywhere, exchange
        values to a fixed point, leave it."""
        slaves = self.system.slaves
        self._restart()
        for name in self.order:
            self._failing = name
            slaves[name].enter_initialization(
                start_time, stop_time if self.stop_time_defined else None)
            slaves[name].started = True  # (a slave of the bare protocol does not say it)
        self._failing = ""
        transfers = {name: _Transfer(self.system, name) for name in self.order}
        self._settle(transfers, start_time)
        for name in self.order:
            self._failing = name
            slaves[name].exit_initialization()
        self._failing = ""

    def _restart(self) -> None:
        """Every slave that was initialized before (an earlier run, or by hand) back to its
        start state, and the system's values (``System.set``) applied again: each run starts
        from the same state, however often it is repeated. Before any step: the steps of the
        run cost the same."""
        slaves, values = self.system.slaves, self.system.values
        for name in self.order:
            slave = slaves[name]
            if not slave.started:
                continue
            self._failing = name
            slave.restart()
            if values.get(name):
                slave.set(dict(values[name]))
        self._failing = ""

    def _read_once(self, recorder: _Recorder) -> dict[str, _Outputs]:
        """One :class:`_Outputs` per slave whose connected or recorded Reals are read through
        a reader (not a value array)."""
        wanted: dict[str, list[str]] = {}
        slaves = self.system.slaves
        for c in self.system.connections:
            if slaves[c.source].port(c.source_var).type == "Real":
                wanted.setdefault(c.source, []).append(c.source_var)
        for name, variables in recorder.reads().items():
            wanted.setdefault(name, []).extend(variables)
        return {name: _Outputs(slaves[name], variables) for name, variables in wanted.items()
                if slaves[name].real_array(variables) is None}

    def _connected(self) -> list:
        """The value every connection carries now (its source output)."""
        slaves = self.system.slaves
        return [slaves[c.source].get([c.source_var])[0] for c in self.system.connections]

    def _settle(self, transfers: dict[str, _Transfer], t: float) -> None:
        """Gauss-Seidel sweeps in initialization mode until a sweep changes no connected value.
        """
        slaves = self.system.slaves
        previous: list | None = None
        for sweep in range(1, self.max_init_sweeps + 1):
            for name in self.init_order:
                self._failing = name
                transfers[name]()
                slaves[name].update_initial_outputs()
            self._failing = ""
            values = self._connected()
            if previous is not None and not self._unsettled(previous, values):
                self.init_sweeps = sweep
                return
            last, previous = previous, values
        moved = self._unsettled(last or values, values)
        shown = "; ".join(f"{c} changed from {a!r} to {b!r}" for c, a, b in moved[:5])
        more = f" (and {len(moved) - 5} more)" if len(moved) > 5 else ""
        raise InitializationError(
            f"initialization did not settle in {self.max_init_sweeps} sweeps (tolerance "
            f"{self.init_tolerance:g}): in the last sweep {shown}{more}; the algebraic loop "
            "through these variables has no fixed point the sweeps reach",
            np.zeros(0, dtype=[("time", np.float64)]), t, "")

    def _unsettled(self, before: list, after: list) -> list[tuple[Connection, object, object]]:
        out = []
        for c, a, b in zip(self.system.connections, before, after, strict=True):
            if isinstance(a, float | np.floating) or isinstance(b, float | np.floating):
                fa, fb = float(a), float(b)
                same = (fa == fb or (np.isnan(fa) and np.isnan(fb))
                        or abs(fa - fb) <= self.init_tolerance * max(1.0, abs(fa), abs(fb)))
            else:
                same = a == b
            if not same:
                out.append((c, a, b))
        return out

    # -------------------------------------------------------------- stepping
    def _communication_point(self, index: int) -> None:
        """Base communication point ``index`` reached: record it, report it once."""
        t = self._start + index * self.step
        self._recorder.sample(t)
        if index <= self._reported:
            return
        self._reported = index
        if self.real_time_factor is not None:
            self._pace(index)
        if self._bar is not None and index % 1000 == 0:
            self._bar.update(1000)
        if self._callback is not None:
            stop = self._callback(t) is False
            self._stale()  # it may have set inputs
            if stop:
                raise _Stop

    def _stale(self) -> None:
        """Every slave's outputs may have changed: read them again."""
        for outputs in self._outputs.values():
            outputs.fresh = False

    def _pace(self, index: int) -> None:
        """Sleep until communication point ``index`` is due; count an overrun when it is more
        than one paced step late, and restart the schedule from it then."""
        anchor, wall = self._paced_from
        paced_step = self.step * self.real_time_factor
        late = time.perf_counter() - (wall + (index - anchor) * paced_step)
        if late < 0:
            time.sleep(-late)
        elif late > paced_step:
            self.overruns += 1
            self.behind_s += late
            self._paced_from = (index, time.perf_counter())

    def _phases(self, transfers: dict[str, _Transfer]) -> list[list[tuple]]:
        """The schedule, computed once: for each step ``k`` of a frame (``k % lcm(rates)``)
        the due slaves in stepping order as ``(name, rate, transfer, do_step, outputs)``
        (transfer None when nothing flows in; outputs its :class:`_Outputs` or None)."""
        slaves, rates = self.system.slaves, self.rates
        plan = []
        for k in range(self.frame):
            due = []
            for s in (s for s in self.order if k % rates[s] == 0):
                transfer = transfers[s]
                if not self._gauss_seidel:  # Jacobi: only where both ends are due (libcosim)
                    into = self.system.connections_into(s)
                    now = [c for c in into if k % math.lcm(rates[c.source], rates[s]) == 0]
                    if len(now) < len(into):
                        transfer = _Transfer(self.system, s, self._outputs, self._marks[s], now,
                                             self._snapshots)
                due.append((s, rates[s], transfer.fastest(), slaves[s].do_step,
                            self._outputs.get(s)))
            plan.append(due)
        return plan

    def _frame(self, pos: int, m: int, depth: int, transfers: dict) -> None:
        """Run ``m`` steps of ``step / 2**depth`` from step position ``pos`` (in those units
        from the start): slave s steps when ``k % rate_s == 0``, by ``min(rate_s, m - k)``
        steps; every slave is due at ``k = 0``. On a failure with rollback, every slave
        returns to the frame's start and the frame runs again as two halves one level deeper.
        """
        slaves = self.system.slaves
        scale = 1 << depth
        h = self.step / scale
        start, phases = self._start, self._plan
        period = len(phases)
        saved = {s: slaves[s].get_state() for s in self.order} if self.rollback else {}
        mark = self._recorder.count
        one_step, sample = self._one_step, self._recorder.sample
        # at the base step with no pacing, bar or callback a point is only recorded: at
        # depth 0 each is reached once, at start + n * step as _communication_point has it
        quiet = (depth == 0 and self.real_time_factor is None and self._bar is None
                 and self._callback is None)
        try:
            for k in range(m):
                t = self._t = start + (pos + k) * h
                try:
                    one_step(phases[k % period], t, h, m - k)
                except SlaveTerminated as end:  # a normal early end: keep this step's row
                    self.terminated, self._failing = (self._failing, end.time), ""
                    sample(t + h)
                    raise _Stop from None
                n = pos + k + 1
                if quiet:
                    sample(start + n * h)
                    self._reported = n
                elif n % scale == 0:
                    self._communication_point(n // scale)
        except SlaveError:
            if not self.rollback or depth >= self.max_halvings:
                raise
            for s, state in saved.items():
                slaves[s].set_state(state)
            self._stale()
            self._recorder.count = mark  # those rows are computed again
            self._failing = ""
            self.rollbacks += 1
            self._frame(2 * pos, m, depth + 1, transfers)
            self._frame(2 * pos + m, m, depth + 1, transfers)
        finally:  # an FMU state holds the whole model (~15 kB for the plant): free each one
            for s, state in saved.items():
                slaves[s].free_state(state)

    def _one_step(self, due: list[tuple], t: float, h: float, left: int) -> None:
        """Step the ``due`` slaves from ``t``, each by ``min(rate, left)`` steps of ``h``,
        their inputs set first (Jacobi: all before the first step)."""
        gauss_seidel = self._gauss_seidel
        name = ""
        try:
            if not gauss_seidel:
                for read in self._start_values:  # every output as at the step's start
                    read()
                for entry in due:
                    name = entry[0]  # named in the error if its transfer fails
                    if entry[2] is not None:
                        entry[2]()
            ended: tuple[str, SlaveTerminated] | None = None
            for name, rate, transfer, step, outputs in due:
                if gauss_seidel and transfer is not None:
                    transfer()
                if outputs is not None:  # stepped: read its outputs again
                    outputs.fresh = False
                try:
                    step(t, h if rate == 1 else h * (rate if rate <= left else left))
                except SlaveTerminated as end:  # the others still finish this step
                    ended = ended or (name, end)
        except BaseException:
            self._failing = name
            raise
        if ended is not None:
            self._failing = ended[0]
            raise ended[1]
