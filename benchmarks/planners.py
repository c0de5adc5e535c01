"""Milliseconds to plan and sample the paper's triangle with each planner (cosim.robot.trajectory).

For each planner: the time to plan the triangle (p1 -> p2 -> p3 -> p1, 10 / 5 / 5 s), to sample
it at 1 kHz in one vectorised call (20,001 samples) and to run a 1 kHz loop of ``sample_at``
calls, as a controller does, each the best of ``--repeat`` runs. Beside them the computation
times the paper reports (0.33 / 0.48 / 0.68 s for parabolic / cubic / fifth-order planning; it
does not say what exactly they cover).

Run: ``python benchmarks/planners.py [--rate 1000] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from cosim.robot.trajectory import PLANNERS, paper_triangle, plan

PAPER_SECONDS = {"parabolic": 0.33, "cubic": 0.48, "quintic": 0.68}


def best_ms(func: Callable[[], object], repeat: int) -> float:
    """Best wall time of ``repeat`` calls, in ms."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate in Hz")
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure (best is kept)")
    args = parser.parse_args()

    waypoints, durations = paper_triangle()
    total = float(np.sum(durations))
    n = round(total * args.rate) + 1
    times = np.linspace(0.0, total, n)
    time_list = times.tolist()

    print(f"paper triangle, {total:g} s, {n} samples at {args.rate:g} Hz, best of {args.repeat}")
    print(f"{'planner':<10} {'plan ms':>9} {'sample ms':>10} {'sample_at loop ms':>18} "
          f"{'us/call':>8} {'paper s':>8}")
    for method in PLANNERS:
        trajectory = plan(waypoints, durations, method)
        plan_ms = best_ms(lambda m=method: plan(waypoints, durations, m), args.repeat)
        sample_ms = best_ms(lambda tr=trajectory: tr.sample(times), args.repeat)

        def loop(tr=trajectory) -> None:
            sample_at = tr.sample_at
            for t in time_list:
                sample_at(t)

        loop_ms = best_ms(loop, args.repeat)
        paper = PAPER_SECONDS.get(method)
        paper_text = f"{paper:.2f}" if paper is not None else "n/a"
        print(f"{method:<10} {plan_ms:>9.3f} {sample_ms:>10.3f} {loop_ms:>18.2f} "
              f"{loop_ms / n * 1e3:>8.2f} {paper_text:>8}")


if __name__ == "__main__":
    main()
