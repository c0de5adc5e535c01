"""The master's steps: the schedule planned once per run, one run's state (:class:`Run`), its
frames and their rollback.

The schedule: for each step ``k`` of a frame of ``lcm(rates)`` base steps, the due slaves in
stepping order, each with its transfer (a tuple of moves, :mod:`cosim.engine.master_transfer`).
Rollback: a frame starts with every slave's state saved; when a step in it fails, every slave
returns to the frame's start and the frame runs again as two halves at half the base step,
recursively (rules in :mod:`cosim.engine.master`'s docstring and docs/master.md)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

from cosim.engine.master_init import blame, blamed
from cosim.engine.master_pacing import PROGRESS_CHUNK, Pacer
from cosim.engine.master_record import Recorder
from cosim.engine.master_transfer import Move, Outputs, transfer_moves
from cosim.engine.slave import SlaveError, SlaveTerminated
from cosim.engine.system import System

if TYPE_CHECKING:
    from cosim.engine.master import Master

__all__ = ["Due", "Run", "Stop", "jacobi_snapshots", "schedule"]

#: a due slave in the schedule: (name, rate, transfer's moves, do_step, its Outputs or None)
Due = tuple[str, int, tuple[Move, ...], Callable[[float, float], object], Outputs | None]


class Stop(Exception):
    """The callback asked to stop the run."""


def schedule(system: System, order: Sequence[str], rates: Mapping[str, int], frame: int,
             outputs: Mapping[str, Outputs], gauss_seidel: bool,
             snapshots: list | None) -> list[list[Due]]:
    """The schedule, computed once per run: for each step ``k`` of a frame (``k % frame``)
    the due slaves in stepping order (:data:`Due`).

    Under Jacobi a slave's outputs stay those of the step's start while the others' inputs
    are set, even where they depend on its own new inputs (as libcosim reads them once per
    step); only an instantaneous slave (a function) passes its new inputs on at once (its
    outputs are marked changed in its transfer), so its consumers see them in the same
    transfer; a connection carries a value only where both its ends are due (libcosim). The
    other types come from ``snapshots`` of the step's start."""
    slaves = system.slaves

    def moves(name: str, connections: Sequence | None = None) -> tuple[Move, ...]:
        mark = not gauss_seidel and slaves[name].instantaneous
        return transfer_moves(system, name, outputs, mark, connections, snapshots)
    transfers = {name: moves(name) for name in order}
    plan = []
    for k in range(frame):
        due = []
        for s in (s for s in order if k % rates[s] == 0):
            transfer = transfers[s]
            if not gauss_seidel:
                into = system.connections_into(s)
                now = [c for c in into if k % math.lcm(rates[c.source], rates[s]) == 0]
                if len(now) < len(into):
                    transfer = moves(s, now)
            due.append((s, rates[s], transfer, slaves[s].do_step, outputs.get(s)))
        plan.append(due)
    return plan


def jacobi_snapshots(system: System, outputs: Mapping[str, Outputs],
                     snapshots: Sequence[Callable[[], object]]) -> tuple[Callable, ...]:
    """What a Jacobi step reads at its start: the one read per change of the slaves that are
    not instantaneous, then the other types' ``snapshots``."""
    return tuple(o.get for n, o in outputs.items()
                 if not system.slaves[n].instantaneous) + tuple(snapshots)


class Run:
    """One run's state and its stepping: the master's configuration is read at the start,
    everything that changes during the run lives here.

    Parameters
    ----------
    master : Master
        The configuration (system, step, order, rates, rollback).
    start_time : float
        Start of the run (s).
    recorder : Recorder
        Where the communication points go.
    """

    def __init__(self, master: Master, start_time: float, recorder: Recorder) -> None:
        self.slaves = master.system.slaves
        self.order, self.step, self.start = master.order, master.step, start_time
        self.rollback, self.max_halvings = master.rollback, master.max_halvings
        self.gauss_seidel = master.algorithm == "gauss-seidel"
        self.real_time_factor = master.real_time_factor
        self.recorder = recorder
        #: the time of the step running (of the failure after one)
        self.t = start_time
        #: initialization sweeps it took
        self.init_sweeps = 0
        #: frames run again as halves after a failed step
        self.rollbacks = 0
        #: (slave, time) when a slave ended the run early, else None
        self.terminated: tuple[str, float] | None = None
        self.pacer: Pacer | None = None
        self.plan: list[list[Due]] = []
        self.outputs: Mapping[str, Outputs] = {}
        self.start_values: tuple[Callable, ...] = ()
        self.callback: Callable[[float], bool | None] | None = None
        self.bar: object | None = None
        self.reported = 0  # the last communication point reported (paced, shown, called back)

    @property
    def overruns(self) -> int:
        """Steps that made the run fall behind the wall clock (0 unpaced)."""
        return 0 if self.pacer is None else self.pacer.overruns

    @property
    def behind_s(self) -> float:
        """The wall time those steps lost (s)."""
        return 0.0 if self.pacer is None else self.pacer.behind_s

    def steps(self, n_steps: int, plan: list[list[Due]], outputs: Mapping[str, Outputs],
              start_values: tuple[Callable, ...],
              callback: Callable[[float], bool | None] | None, bar: object | None) -> None:
        """Step ``n_steps`` base steps by ``plan`` (frame by frame with rollback); a callback's
        stop or a slave's end of the simulation ends it early."""
        self.plan, self.outputs, self.start_values = plan, outputs, start_values
        self.callback, self.bar = callback, bar
        if self.real_time_factor is not None:
            self.pacer = Pacer(self.step, self.real_time_factor)
        frame = len(plan)
        try:
            if self.rollback:
                for n in range(0, n_steps, frame):
                    self._frame(n, min(frame, n_steps - n), 0)
            else:  # one frame: no state to save, the plain multi-rate schedule
                self._frame(0, n_steps, 0)
        except Stop:
            pass

    def _communication_point(self, index: int) -> None:
        """Base communication point ``index`` reached: record it, report it once."""
        t = self.start + index * self.step
        self.recorder.sample(t)
        if index <= self.reported:
            return
        self.reported = index
        if self.pacer is not None:
            self.pacer.pace(index)
        if self.bar is not None and index % PROGRESS_CHUNK == 0:
            self.bar.update(PROGRESS_CHUNK)  # type: ignore[attr-defined]
        if self.callback is not None:
            stop = self.callback(t) is False
            self._stale()  # it may have set inputs
            if stop:
                raise Stop

    def _stale(self) -> None:
        """Every slave's outputs may have changed: read them again."""
        for outputs in self.outputs.values():
            outputs.fresh = False

    def _frame(self, pos: int, m: int, depth: int) -> None:
        """Run ``m`` steps of ``step / 2**depth`` from step position ``pos`` (in those units
        from the start): slave s steps when ``k % rate_s == 0``, by ``min(rate_s, m - k)``
        steps; every slave is due at ``k = 0``. On a failure with rollback, every slave
        returns to the frame's start and the frame runs again as two halves one level deeper.
        """
        slaves = self.slaves
        scale = 1 << depth
        h = self.step / scale
        start, phases = self.start, self.plan
        period = len(phases)
        saved = {s: slaves[s].get_state() for s in self.order} if self.rollback else {}
        mark = self.recorder.count
        one_step, sample = self._one_step, self.recorder.sample
        # at the base step with no pacing, bar or callback a point is only recorded: at
        # depth 0 each is reached once, at start + n * step as _communication_point has it
        quiet = (depth == 0 and self.pacer is None and self.bar is None
                 and self.callback is None)
        try:
            for k in range(m):
                t = self.t = start + (pos + k) * h
                try:
                    one_step(phases[k % period], t, h, m - k)
                except SlaveTerminated as end:  # a normal early end: keep this step's row
                    self.terminated = (blamed(end), end.time)
                    sample(t + h)
                    raise Stop from None
                n = pos + k + 1
                if quiet:
                    sample(start + n * h)
                    self.reported = n
                elif n % scale == 0:
                    self._communication_point(n // scale)
        except SlaveError:
            if not self.rollback or depth >= self.max_halvings:
                raise
            for s, state in saved.items():
                slaves[s].set_state(state)
            self._stale()
            self.recorder.count = mark  # those rows are computed again
            self.rollbacks += 1
            self._frame(2 * pos, m, depth + 1)
            self._frame(2 * pos + m, m, depth + 1)
        finally:  # an FMU state holds the whole model (~15 kB for the plant): free each one
            for s, state in saved.items():
                slaves[s].free_state(state)

    def _one_step(self, due: list[Due], t: float, h: float, left: int) -> None:
        """Step the ``due`` slaves from ``t``, each by ``min(rate, left)`` steps of ``h``,
        their inputs set first (Jacobi: all before the first step)."""
        gauss_seidel = self.gauss_seidel
        name = ""
        try:
            if not gauss_seidel:
                for read in self.start_values:  # every output as at the step's start
                    read()
                for entry in due:
                    name = entry[0]  # named in the error if its transfer fails
                    for move in entry[2]:
                        move()
            ended: tuple[str, SlaveTerminated] | None = None
            for name, rate, moves, step, outputs in due:
                if gauss_seidel:
                    for move in moves:
                        move()
                if outputs is not None:  # stepped: read its outputs again
                    outputs.fresh = False
                try:
                    step(t, h if rate == 1 else h * (rate if rate <= left else left))
                except SlaveTerminated as end:  # the others still finish this step
                    ended = ended or (name, end)
        except BaseException as exc:
            blame(exc, name)
            raise
        if ended is not None:
            blame(ended[1], ended[0])
            raise ended[1]
