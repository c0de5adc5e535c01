"""The master's transfers: every connected value copied into a slave's inputs, planned once per
run as a tuple of moves that the schedule calls one after the other.

A move copies the values of one source and type into the target. There are two kinds:

* the fast move, for Reals from a value array (a Python slave's own, an FMU's one read per
  change) into another: one memoryview copy made once between contiguous slices (a third of
  numpy's cost), numpy's indexed copy otherwise (a reader and a writer would add two calls);
* the generic move, ``write(read())``, for everything else; from a value array into an FMU
  the FMU's own writer reads the array itself
  (:meth:`~cosim.engine.slave.Slave.real_writer_from`).

An FMU's Reals are read once per change (:class:`Outputs`): the move that needs them is
preceded by the read (``Outputs.get``, a no-op while the values are fresh) in the same tuple.
Under Jacobi the other types come from reads made at the step's start
(:func:`at_step_start`), except from an instantaneous slave.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from cosim.engine.slave import Slave, as_index
from cosim.engine.system import Connection, System

__all__ = ["Move", "Outputs", "at_step_start", "read_once", "run_moves", "transfer_moves"]

Move = Callable[[], object]


class Outputs:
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

    def stale(self) -> None:
        """The values may have changed: read them again at the next :meth:`get`."""
        self.fresh = False

    def index(self, names: Sequence[str]) -> slice | np.ndarray:
        """Where ``names`` are in :meth:`get`'s array."""
        return as_index([self.at[n] for n in names])


def read_once(system: System, recorded: Mapping[str, Sequence[str]]) -> dict[str, Outputs]:
    """One :class:`Outputs` per slave whose connected or ``recorded`` Reals are read through a
    reader (not a value array)."""
    wanted: dict[str, list[str]] = {}
    slaves = system.slaves
    for c in system.connections:
        if slaves[c.source].port(c.source_var).type == "Real":
            wanted.setdefault(c.source, []).append(c.source_var)
    for name, variables in recorded.items():
        wanted.setdefault(name, []).extend(variables)
    return {name: Outputs(slaves[name], variables) for name, variables in wanted.items()
            if slaves[name].real_array(variables) is None}


def _fast_move(dst: np.ndarray, dst_at: object, src: np.ndarray, src_at: object) -> Move:
    """The fast move ``dst[dst_at] = src[src_at]``: a copy between memoryviews made once when
    both are contiguous slices of one-dimensional arrays of one dtype (it skips numpy's
    indexing at every call), else numpy's copy. Valid as long as the arrays are (a slave keeps
    its value array for its life, an :class:`Outputs` its ``values``)."""
    if (isinstance(dst_at, slice) and isinstance(src_at, slice)
            and dst_at.step in (None, 1) and src_at.step in (None, 1)
            and dst.ndim == src.ndim == 1 and dst.dtype == src.dtype
            and dst.flags.c_contiguous and src.flags.c_contiguous):
        dst_view, src_view = memoryview(dst)[dst_at], memoryview(src)[src_at]

        def move() -> None:
            dst_view[:] = src_view
        return move

    def move() -> None:
        dst[dst_at] = src[src_at]
    return move


def _generic_move(read: Callable[[], object], write: Callable[[object], object]) -> Move:
    """The generic move: what ``read`` returns, given to ``write``."""
    def move() -> None:
        write(read())
    return move


def _real_moves(source: Slave, target: Slave, source_vars: list[str], target_vars: list[str],
                cached: Outputs | None) -> tuple[Move, ...]:
    """The moves of Reals of one source into the target: from the source's value array, or
    its ``cached`` one read (refreshed first), or its reader; into the target's value array or
    through its writer."""
    refresh: tuple[Move, ...] = ()
    fro = source.real_array(source_vars)
    if fro is None and cached is not None:
        fro = cached.values, cached.index(source_vars)
        refresh = (cached.get,)  # read if stale, into the array the move copies from
    if fro is None:  # neither (initialization: each sweep reads anew)
        return (_generic_move(source.real_reader(source_vars), target.real_writer(target_vars)),)
    src, src_at = fro
    into = target.real_array(target_vars, inputs=True)
    if into is not None:
        return (*refresh, _fast_move(*into, src, src_at))
    if not refresh:  # from a value array: the target's writer reads it itself
        return (target.real_writer_from(target_vars, src, src_at),)
    # from a one read: through the target's writer (an FMU's ME writer sets discrete inputs
    # through set(), for its events)
    return (*refresh, _generic_move(lambda: src[src_at], target.real_writer(target_vars)))


def at_step_start(read: Callable[[], object], snapshots: list,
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
                   target_vars: list[str], snapshots: list | None) -> Move:
    """The move of Integers and Booleans of one source into the target (one read, their types
    restored); with ``snapshots``, the values of the step's start (:func:`at_step_start`)."""
    read = source.discrete_reader(source_vars)
    if snapshots is not None:
        read = at_step_start(read, snapshots)
    kinds = [(name, bool if target.port(name).type == "Boolean" else int)
             for name in target_vars]

    def write(values: object) -> None:
        target.set({name: kind(v) for (name, kind), v in zip(kinds, values, strict=True)})
    return _generic_move(read, write)


def _value_move(source: Slave, target: Slave, source_vars: list[str], target_vars: list[str],
                snapshots: list | None) -> Move:
    """The move of values of any type (String, Binary) of one source into the target, through
    ``get`` and ``set``; with ``snapshots``, the values of the step's start
    (:func:`at_step_start`)."""
    def get() -> list:
        return source.get(source_vars)
    read = get if snapshots is None else at_step_start(get, snapshots, list)

    def write(values: object) -> None:
        target.set(dict(zip(target_vars, values, strict=True)))
    return _generic_move(read, write)


def transfer_moves(system: System, target: str, outputs: Mapping[str, Outputs] | None = None,
                   mark: bool = False, connections: Sequence[Connection] | None = None,
                   snapshots: list | None = None) -> tuple[Move, ...]:
    """The moves that copy every connected value into one slave's inputs (or those of
    ``connections``): per source and type, Reals first, then the others, as they were always
    set. With ``outputs`` (slave name -> :class:`Outputs`), Reals of those sources come from
    their one read; with ``mark``, the target's own outputs are marked as changed last (under
    Jacobi, an instantaneous slave's: its consumers later in the same transfer see its new
    inputs; under Gauss-Seidel the schedule marks a slave's outputs when it steps, right after
    its transfer). With ``snapshots`` (Jacobi), the other types come from reads made at the
    step's start (:func:`at_step_start`), but from an instantaneous slave as they are."""
    outputs = outputs or {}
    groups: dict[tuple[str, str], tuple[list[str], list[str]]] = {}
    for c in system.connections_into(target) if connections is None else connections:
        kind = system.slaves[c.source].port(c.source_var).type
        kind = kind if kind == "Real" else "discrete" if kind in ("Integer", "Boolean") else ""
        srcs, dsts = groups.setdefault((c.source, kind), ([], []))
        srcs.append(c.source_var)
        dsts.append(c.target_var)
    tgt = system.slaves[target]
    moves: list[Move] = []
    for src, kind in sorted(groups, key=lambda key: key[1] != "Real"):  # stable: Reals first
        source, (source_vars, target_vars) = system.slaves[src], groups[src, kind]
        if kind == "Real":
            moves += _real_moves(source, tgt, source_vars, target_vars, outputs.get(src))
            continue
        held = None if source.instantaneous else snapshots
        try:
            if kind == "discrete":
                moves.append(_discrete_move(source, tgt, source_vars, target_vars, held))
                continue
        except TypeError:  # e.g. an FMI 3.0 array variable: through get and set
            pass
        moves.append(_value_move(source, tgt, source_vars, target_vars, held))
    if mark and target in outputs:
        moves.append(outputs[target].stale)
    return tuple(moves)


def run_moves(moves: Sequence[Move]) -> None:
    """Call ``moves`` in turn (the schedule loops over them inline)."""
    for move in moves:
        move()
