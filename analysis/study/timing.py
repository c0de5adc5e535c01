"""Wall and CPU time of repeated calls: the planner times of ``cablecam reproduce`` and
``benchmarks/planners.py`` measure them the same way (a cold first call, with its allocations
and caches, is several times a warm one, so one call says little)."""

from __future__ import annotations

import statistics
from collections.abc import Callable
from time import perf_counter, thread_time

__all__ = ["call_times", "median_time"]


def call_times(func: Callable[[], object], repeat: int,
               wall: Callable[[], float] | None = None,
               cpu: Callable[[], float] | None = None) -> tuple[list[float], list[float]]:
    """Wall and CPU time (s) of each of ``repeat`` calls of ``func``.

    Parameters
    ----------
    func
        Called without arguments; its result is dropped.
    repeat
        How many calls (>= 1).
    wall, cpu
        The clocks; by default ``time.perf_counter`` and ``time.thread_time`` (the thread's
        CPU time, which other work on a shared machine barely moves).

    Returns
    -------
    tuple of list of float
        The wall times and the CPU times, one per call, in call order.
    """
    if repeat < 1:
        raise ValueError(f"repeat must be at least 1 call, got {repeat}")
    wall, cpu = wall or perf_counter, cpu or thread_time
    walls, cpus = [], []
    for _ in range(repeat):
        start, used = wall(), cpu()
        func()
        cpus.append(cpu() - used)
        walls.append(wall() - start)
    return walls, cpus


def median_time(func: Callable[[], object], repeat: int, warmup: int = 0,
                **clocks: Callable[[], float]) -> tuple[float, float]:
    """Median wall and CPU time (s) of ``repeat`` calls of ``func`` after ``warmup`` calls
    that are not timed (``clocks``: ``wall``, ``cpu`` of :func:`call_times`)."""
    for _ in range(warmup):
        func()
    walls, cpus = call_times(func, repeat, **clocks)
    return statistics.median(walls), statistics.median(cpus)
