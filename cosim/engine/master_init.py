"""The master's initialization: the slaves that ran before restarted, every slave in
initialization mode, connected values exchanged in sweeps to a fixed point, initialization
mode left (the rules are in :mod:`cosim.engine.master`'s docstring and docs/master.md).

The slave a failure belongs to travels in the exception (:func:`blame`, :func:`blamed`), here
and in the steps (:mod:`cosim.engine.master_step`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from cosim.engine.master_transfer import run_moves, transfer_moves
from cosim.engine.slave import Slave
from cosim.engine.system import Connection, System

__all__ = ["blame", "blamed", "initialize", "unsettled"]


def blame(exc: BaseException, name: str) -> None:
    """Say that ``exc`` happened in slave ``name``, unless it already names one (the innermost
    caller knows best)."""
    if not getattr(exc, "slave_name", ""):
        try:
            exc.slave_name = name  # type: ignore[attr-defined]
        except AttributeError:  # an exception class with __slots__: it stays unnamed
            pass


def blamed(exc: BaseException) -> str:
    """The slave ``exc`` happened in ("" when none, or not a slave's failure)."""
    return getattr(exc, "slave_name", "") or ""


def _each(system: System, names: Sequence[str], act: Callable[[str, Slave], object]) -> None:
    """``act(name, slave)`` on the slaves ``names`` in turn; a failure names its slave."""
    name = ""
    try:
        for name in names:
            act(name, system.slaves[name])
    except Exception as exc:
        blame(exc, name)
        raise


def initialize(system: System, order: Sequence[str], init_order: Sequence[str],
               start_time: float, stop_time: float | None, tolerance: float,
               max_sweeps: int) -> tuple[int, list[tuple[Connection, object, object]]]:
    """Restart the slaves that ran before, enter initialization mode everywhere, exchange
    values to a fixed point and leave initialization mode.

    Parameters
    ----------
    system : System
        The slaves and their connections.
    order, init_order : list of str
        The stepping order (entering, leaving) and that of the sweeps.
    start_time : float
        Start of the run (s).
    stop_time : float or None
        Its end, None to tell the slaves none.
    tolerance : float
        Settled Reals: a sweep changes them by at most this, relative to ``max(1, |value|)``.
    max_sweeps : int
        Sweeps before giving up.

    Returns
    -------
    sweeps : int
        The sweeps it took.
    moved : list of (Connection, before, after)
        Empty when the values settled; else the connections that moved in the last sweep
        (initialization mode is not left then).
    """
    _restart(system, order)

    def enter(_: str, slave: Slave) -> None:
        slave.enter_initialization(start_time, stop_time)
        slave.started = True  # (a slave of the bare protocol does not say it)
    _each(system, order, enter)
    transfers = {name: transfer_moves(system, name) for name in order}

    def sweep(name: str, slave: Slave) -> None:
        run_moves(transfers[name])
        slave.update_initial_outputs()
    previous: list | None = None
    last: list | None = None
    values: list = []
    for sweeps in range(1, max_sweeps + 1):
        _each(system, init_order, sweep)
        values = _connected(system)
        if previous is not None and not unsettled(system, previous, values, tolerance):
            _each(system, order, lambda _, slave: slave.exit_initialization())
            return sweeps, []
        last, previous = previous, values
    return max_sweeps, unsettled(system, last or values, values, tolerance)


def _restart(system: System, order: Sequence[str]) -> None:
    """Every slave that was initialized before (an earlier run, or by hand) back to its start
    state, and the system's values (``System.set``) applied again: each run starts from the
    same state, however often it is repeated. Before any step: the steps of the run cost the
    same."""
    values = system.values

    def restart(name: str, slave: Slave) -> None:
        if slave.started:
            slave.restart()
            if values.get(name):
                slave.set(dict(values[name]))
    _each(system, order, restart)


def _connected(system: System) -> list:
    """The value every connection carries now (its source output)."""
    slaves = system.slaves
    return [slaves[c.source].get([c.source_var])[0] for c in system.connections]


def unsettled(system: System, before: list, after: list,
              tolerance: float) -> list[tuple[Connection, object, object]]:
    """The connections whose values moved from ``before`` to ``after`` (Reals by more than
    ``tolerance`` relative to ``max(1, |value|)``, other types at all)."""
    out = []
    for c, a, b in zip(system.connections, before, after, strict=True):
        if isinstance(a, float | np.floating) or isinstance(b, float | np.floating):
            fa, fb = float(a), float(b)
            same = (fa == fb or (np.isnan(fa) and np.isnan(fb))
                    or abs(fa - fb) <= tolerance * max(1.0, abs(fa), abs(fb)))
        else:
            same = a == b
        if not same:
            out.append((c, a, b))
    return out
