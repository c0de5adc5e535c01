"""Wall time of the paper's 20 s closed loop (real-time factor) and, per step, the share of the
plant FMU, each Python slave and the master, the master's split into transfers (connections),
recording and schedule.

Runs of the same loop: one untouched, whose wall and CPU time are the headline; one with every
slave's step timed, for the slaves' shares (the timers' own cost, measured on an empty
function, taken out), the plant's outputs apart (``plant out``: the FMU computes them at the
first read after a step, about 1 us at N_nodes 10, with the read's own call) and the master's
share in the loop (that run's total less all of these);
then three runs with every slave's step a no-op, which leave the master's work alone: all of
it, without transfers and without recording, whose differences split it (no timers in them).
In the full loop the slaves' code evicts the master's data from the caches, so its share there
is larger than alone. Every figure is this thread's CPU time, which other work on a shared
machine barely moves (compare runs by it when the load changes); the untouched run's wall time
is given too. Targets (issue 14): the loop at >= 20x real time (<= 50 us CPU per 1 ms step),
the master's own share (transfers, recording, schedule) <= 12 us.

Run: ``python benchmarks/closed_loop.py [--density 0.456] [--dob/--no-dob]
[--controller heavy|paper|module:Class]`` (default the loop's default controller).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

from cosim.engine.master import Master
from cosim.loop import LoopOptions, build_closed_loop

TARGET_STEP_US = 50.0  # 20x real time at 1 ms
TARGET_MASTER_US = 12.0


class _Clock:
    """CPU time and calls spent in the functions it wraps, by label."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, label: str, function: Callable) -> Callable:
        self.cpu.setdefault(label, 0.0)
        self.calls.setdefault(label, 0)
        cpu, calls, clock = self.cpu, self.calls, time.thread_time

        def timed(*args: object) -> object:
            start = clock()
            try:
                return function(*args)
            finally:
                cpu[label] += clock() - start
                calls[label] += 1

        return timed


def _timer_cost(n: int = 200_000) -> tuple[float, float]:
    """(CPU seconds a timed call adds in all, of which the timer counts inside) per call, for
    an empty function."""
    clock = _Clock()
    empty = clock.wrap("empty", lambda: None)
    start = time.thread_time()
    for _ in range(n):
        empty()
    whole = time.thread_time() - start
    bare = time.thread_time()
    for _ in range(n):
        (lambda: None)()
    bare = time.thread_time() - bare
    return (whole - bare) / n, clock.cpu["empty"] / n


class _Bare(Master):
    """The master without some of its work: its transfers (``moves=False``) or recording;
    with a ``clock``, the reads of an FMU's outputs timed as ``"<slave> out"``."""

    moves = True
    clock: _Clock | None = None

    def _read_once(self, recorder: object) -> dict:
        outputs = super()._read_once(recorder)
        if self.clock is not None:  # the FMU computes its outputs at the first read after a
            for name, cached in outputs.items():  # step: its work, not the master's
                cached._read = self.clock.wrap(f"{name} out", cached._read)
        return outputs

    def _phases(self, *args: object) -> list[list[tuple]]:
        phases = super()._phases(*args)
        if not self.moves:
            phases = [[(n, r, (), step, out) for n, r, _, step, out in due] for due in phases]
        return phases


def _run(opts: LoopOptions, clock: _Clock | None = None, idle: bool = False,
         moves: bool = True, record: bool = True) -> tuple[float, float]:
    """Wall and CPU seconds of one run: slave steps timed into ``clock`` if given; with
    ``idle`` every slave's step does nothing (the master's work alone), ``moves`` and
    ``record`` False leave out its transfers or its recording."""
    loop = build_closed_loop(opts)  # plant FMU, trajectory and elements, wired by signal
    for name, slave in loop.system.slaves.items():
        if idle:
            slave.do_step = _idle
        elif clock is not None:
            slave.do_step = clock.wrap(name, slave.do_step)
    master = _Bare(loop.system, opts.step)
    master.moves, master.clock = moves, clock
    start, cpu = time.perf_counter(), time.thread_time()
    master.run(opts.stop_time, record=loop.record if record else [], progress=False)
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    loop.close()
    return wall, cpu


def _idle(t: float, h: float) -> None:
    """A step that does nothing."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--density", type=float, default=0.456)
    parser.add_argument("--dob", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--controller", default=LoopOptions().controller)
    args = parser.parse_args()
    opts = LoopOptions(dob=args.dob, cable_density=args.density, controller=args.controller)
    steps = round(opts.stop_time / opts.step)
    us = 1e6 / steps
    wall, cpu = _run(opts)
    clock = _Clock()
    _, timed_cpu = _run(opts, clock)
    added, inside = _timer_cost()
    share = {label: clock.cpu[label] - clock.calls[label] * inside for label in clock.cpu}
    in_loop = timed_cpu - sum(clock.calls.values()) * added - sum(share.values())
    alone = min(_run(opts, idle=True)[1] for _ in range(3))
    no_moves = min(_run(opts, idle=True, moves=False)[1] for _ in range(3))
    no_record = min(_run(opts, idle=True, record=False)[1] for _ in range(3))
    split = {"transfers": alone - no_moves, "recording": alone - no_record}
    split["schedule"] = alone - sum(split.values())
    print(f"{args.controller} on the paper's triangle, rho {args.density:g} kg/m, observer "
          f"{'on' if args.dob else 'off'}: {wall:.2f} s wall for {opts.stop_time:g} s "
          f"simulated, real-time factor {opts.stop_time / wall:.2f}; CPU {cpu:.2f} s, "
          f"real-time factor {opts.stop_time / cpu:.2f} on CPU time (target >= "
          f"{opts.step * 1e6 / TARGET_STEP_US:g})")
    print(f"  CPU per {opts.step * 1e3:g} ms step (timer cost {inside * 1e6:.2f} us per timed "
          f"call taken out of each share; {added * 1e6:.2f} us per call in all)")
    for label, seconds in share.items():
        print(f"  {label:>10}: {seconds * us:7.1f} us")
    print(f"  {'master':>10}: {in_loop * us:7.1f} us (in the loop: the timed run's total less "
          "the slaves')")
    print(f"  {'total':>10}: {cpu * us:7.1f} us (target <= {TARGET_STEP_US:g})")
    print(f"  the master alone (slave steps no-ops, best of 3): {alone * us:.1f} us (target <= "
          f"{TARGET_MASTER_US:g})")
    for label, seconds in split.items():
        print(f"  {label:>10}: {seconds * us:7.1f} us")


if __name__ == "__main__":
    main()
