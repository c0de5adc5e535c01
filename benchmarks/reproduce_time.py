"""Wall time of ``cablecam reproduce`` split into its parts, beside the 30 s target.

Parts: the runs of the matrix in the worker processes (wall, from the start to the last run
done), inside them each run's start-up (loop build: the plant's equilibrium, FMU instances,
element checks), its loop and what the worker does after it (metrics); in the main process the
figures (drawn as soon as their runs are in, beside the workers), the planner timing and the
report, and how long the command took after the last run. The functions are wrapped for the
timing; nothing in the package is changed. Workers are forked, so they see the wrappers.

Run: ``python benchmarks/reproduce_time.py [--workers N] [--densities 0.0456,0.456]``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

import analysis.study.reproduce as rep
import cosim.loop.assembly as assembly

TARGET_S = 30.0


def _timed(module, name: str, spent: dict, key: str) -> None:
    fn = getattr(module, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[key] = spent.get(key, 0.0) + time.perf_counter() - start
    setattr(module, name, wrapper)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--densities", default=",".join(map(str, rep.DENSITIES)))
    args = parser.parse_args()
    densities = tuple(float(v) for v in args.densities.split(","))
    main_spent: dict[str, float] = {}
    for name, key in (("loop_metrics", "metrics"), ("compare_planners", "figures"),
                      ("compare_tracking", "figures"), ("run_figures", "figures"),
                      ("planner_times", "planner timing"), ("_report", "report")):
        _timed(rep, name, main_spent, key)
    queue = multiprocessing.get_context("fork").SimpleQueue()  # workers -> here
    run_closed_loop, build = rep.run_closed_loop, assembly.build_closed_loop
    worker: dict[str, float] = {}

    def built(*a, **k):
        return _call(build, worker, "build", *a, **k)

    def case(*a, **k):  # in a worker: the whole run and its loop build
        worker.clear()
        out = _call(run_closed_loop, worker, "case", *a, **k)
        queue.put((dict(worker), out.wall_time_s, time.time()))
        return out
    assembly.build_closed_loop, rep.run_closed_loop = built, case
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        start, began = time.perf_counter(), time.time()
        rep.reproduce(Path(tmp), densities=densities, workers=args.workers)
        total = time.perf_counter() - start
    cases = []
    while not queue.empty():
        cases.append(queue.get())
    n = len(cases)
    build_s = sum(s["build"] for s, _, _ in cases)
    loop_s = sum(w for _, w, _ in cases)
    case_s = sum(s["case"] for s, _, _ in cases)
    runs_wall = max(end for _, _, end in cases) - began  # until the last run was done
    workers = args.workers or min(n, os.cpu_count() or 1)
    print(f"cablecam reproduce, {n} runs on {workers} workers: {total:.1f} s wall (target <= "
          f"{TARGET_S:g} s); {os.cpu_count()} CPUs, load average {load:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after")
    print(f"  runs (pool start to last run): {runs_wall:6.1f} s, then {total - runs_wall:.1f} s "
          "to the end (the last figures, report)")
    print(f"    in the workers, summed     : {case_s:6.1f} s = loops {loop_s:.1f} s + start-up "
          f"{build_s:.1f} s + the rest {case_s - loop_s - build_s:.1f} s "
          f"({case_s / max(runs_wall, 1e-9):.2f} runs at a time)")
    print(f"    per run                    : loop {loop_s / n:.2f} s, start-up "
          f"{build_s / n:.3f} s, the rest {(case_s - loop_s - build_s) / n:.3f} s")
    print("  main process (figures drawn as their runs come in, beside the workers):")
    for key in ("metrics", "figures", "planner timing", "report"):
        print(f"    {key:27s}: {main_spent.get(key, 0.0):6.2f} s")


def _call(fn, spent: dict, key: str, *args, **kwargs):
    start = time.perf_counter()
    try:
        return fn(*args, **kwargs)
    finally:
        spent[key] = spent.get(key, 0.0) + time.perf_counter() - start


if __name__ == "__main__":
    main()
