"""Wall time of the paper's 20 s closed loop (real-time factor) and, per step, the share of the
plant FMU, each Python slave, the master's transfers (connections), its recording and the rest
of the master (the schedule, callbacks, pacing checks).

Two runs of the same loop: one untouched, whose wall and CPU time are the headline; one with
every slave's step, every transfer and the recorder timed, for the shares. The timers' own cost
is measured on an empty function and taken out of that run (what each share counts of it, and
the whole of it from the total); the master's rest (the schedule) is that total less the
shares. A third run, every slave's step a no-op, gives the master's work alone (in the full loop
the slaves' code evicts the master's data from the caches, so its share there is larger).
Every figure is in this thread's CPU time, which other work on a shared machine barely
moves (compare runs by it when the load changes); the untouched run's wall time is given too.
Targets (issue 14): the loop at >= 20x real time (<= 50 us CPU per 1 ms step), the master's
own share (transfers, recording, schedule) <= 12 us.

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


class _TimedMaster(Master):
    """The master with its transfers and recorder timed (the slaves' steps are timed where
    the schedule takes them)."""

    clock: _Clock

    def _phases(self, transfers: dict) -> list[list[tuple]]:
        wrapped = {name: _Fixed(t.fastest() and self.clock.wrap("transfers", t.fastest()))
                   for name, t in transfers.items()}
        self._recorder.sample = self.clock.wrap("recording", self._recorder.sample)
        return super()._phases(wrapped)


class _Fixed:
    """A transfer as the schedule takes it (:meth:`_Transfer.fastest`), timed."""

    def __init__(self, call: Callable | None) -> None:
        self.call = call

    def fastest(self) -> Callable | None:
        return self.call


def _run(opts: LoopOptions, clock: _Clock | None, idle: bool = False) -> tuple[float, float]:
    """Wall and CPU seconds of one run (timed pieces into ``clock`` if given; with ``idle``
    every slave's step does nothing, so the run is the master's work alone)."""
    loop = build_closed_loop(opts)  # plant FMU, trajectory and elements, wired by signal
    if idle:
        for slave in loop.system.slaves.values():
            slave.do_step = _idle
    if clock is None:
        master = Master(loop.system, opts.step)
    else:
        for name, slave in loop.system.slaves.items():
            slave.do_step = clock.wrap(name, slave.do_step)
        master = _TimedMaster(loop.system, opts.step)
        master.clock = clock
    start, cpu = time.perf_counter(), time.thread_time()
    master.run(opts.stop_time, record=loop.record, progress=False)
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
    wall, cpu = _run(opts, None)
    clock = _Clock()
    _, timed_cpu = _run(opts, clock)
    _, idle_cpu = _run(opts, None, idle=True)
    added, inside = _timer_cost()
    share = {label: clock.cpu[label] - clock.calls[label] * inside for label in clock.cpu}
    us = 1e6 / steps
    print(f"{args.controller} on the paper's triangle, rho {args.density:g} kg/m, observer "
          f"{'on' if args.dob else 'off'}: {wall:.2f} s wall for {opts.stop_time:g} s "
          f"simulated, real-time factor {opts.stop_time / wall:.2f}; CPU {cpu:.2f} s, "
          f"real-time factor {opts.stop_time / cpu:.2f} on CPU time (target >= "
          f"{opts.step * 1e6 / TARGET_STEP_US:g})")
    print(f"  CPU per {opts.step * 1e3:g} ms step (timer cost {inside * 1e6:.2f} us per timed "
          f"call taken out of each share; {added * 1e6:.2f} us per call in all)")
    slaves = [label for label in share if label not in ("transfers", "recording")]
    timed_cpu = timed_cpu - sum(clock.calls.values()) * added  # the timers' cost taken out
    rest = timed_cpu - sum(share.values())
    for label in slaves:
        print(f"  {label:>10}: {share[label] * us:7.1f} us")
    master = share["transfers"] + share["recording"] + rest
    for label, seconds in (("transfers", share["transfers"]),
                           ("recording", share["recording"]), ("schedule", rest)):
        print(f"  {label:>10}: {seconds * us:7.1f} us")
    print(f"  {'master':>10}: {master * us:7.1f} us (transfers + recording + schedule; "
          f"target <= {TARGET_MASTER_US:g})")
    print(f"  {'alone':>10}: {idle_cpu * us:7.1f} us (the master with every slave's step "
          "a no-op: same transfers, recording and schedule, no other code between them)")
    print(f"  {'total':>10}: {timed_cpu * us:7.1f} us (target <= {TARGET_STEP_US:g}; "
          f"{cpu * us:.1f} us in the untouched run)")


if __name__ == "__main__":
    main()
