"""Time to plan and sample the paper's triangle with each planner, and the trajectory slave's
cost per step, each beside its target (cosim.robot.trajectory, cosim.loop.trajectory_slave).

For each planner (p1 -> p2 -> p3 -> p1, 10 / 5 / 5 s): the time to plan the triangle, to sample
it at 1 kHz in one vectorised call (20,001 samples), both together (target <= 1 ms, issue 14),
and one ``sample_at`` call (the direct evaluation of one time); then the trajectory slave's
``do_step`` over the 1 kHz run (target <= 2 us per step). Each figure is the median of
``--repeat`` runs, in wall time and in this thread's CPU time (which other work on a shared
machine barely moves). Beside them the computation times the paper reports (0.33 / 0.48 /
0.68 s for parabolic / cubic / fifth-order planning; it does not say what exactly they cover).

Run: ``python benchmarks/planners.py [--rate 1000] [--repeat 51]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from analysis.study.reproduce import PAPER
from analysis.study.timing import median_time
from cosim.loop.trajectory_slave import TrajectorySlave
from cosim.robot.trajectory import PLANNERS, paper_triangle, plan

PAPER_SECONDS = PAPER["planner_time_s"]
TARGET_PLAN_AND_SAMPLE_MS = 1.0
TARGET_SLAVE_STEP_US = 2.0


def median_ms(func: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median wall and CPU time of ``repeat`` calls, in ms."""
    wall, cpu = median_time(func, repeat)
    return wall * 1e3, cpu * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate in Hz")
    parser.add_argument("--repeat", type=int, default=51, help="runs per figure (median)")
    args = parser.parse_args()

    waypoints, durations = paper_triangle()
    total = float(np.sum(durations))
    h = 1.0 / args.rate
    n = round(total * args.rate) + 1
    times = np.linspace(0.0, total, n)
    steps = n - 1
    first_second = times[:1000].tolist()  # 1000 sample_at calls: their ms are us per call

    print(f"paper triangle, {total:g} s, {n} samples at {args.rate:g} Hz, median of "
          f"{args.repeat} runs; wall / CPU")
    print(f"{'planner':<10} {'plan ms':>13} {'sample ms':>13} {'plan+sample ms':>15} "
          f"{'target':>7} {'sample_at us':>13} {'slave us/step':>14} {'target':>7} "
          f"{'paper s':>8}")
    for _ in range(3):  # warm up (first allocations, caches)
        plan(waypoints, durations).sample(times)
    for method in PLANNERS:
        trajectory = plan(waypoints, durations, method)
        plan_ms = median_ms(lambda m=method: plan(waypoints, durations, m), args.repeat)
        sample_ms = median_ms(lambda tr=trajectory: tr.sample(times), args.repeat)
        both_ms = median_ms(lambda m=method: plan(waypoints, durations, m).sample(times),
                            args.repeat)

        def direct(tr=trajectory) -> None:
            sample_at = tr.sample_at
            for t in first_second:
                sample_at(t)

        direct_us = median_ms(direct, args.repeat)
        slave = TrajectorySlave(trajectory)

        def run(slave=slave) -> None:
            slave.initialize(0.0, total)
            do_step = slave.do_step
            for k in range(steps):
                do_step(k * h, h)  # the master's t = start + k h

        slave_ms = median_ms(run, max(3, args.repeat // 10))
        slave_us = tuple(x / steps * 1e3 for x in slave_ms)
        paper = PAPER_SECONDS.get(method)
        paper_text = f"{paper:.2f}" if paper is not None else "n/a"
        print(f"{method:<10} {plan_ms[0]:>6.3f}/{plan_ms[1]:<6.3f} "
              f"{sample_ms[0]:>6.3f}/{sample_ms[1]:<6.3f} {both_ms[0]:>7.3f}/{both_ms[1]:<7.3f} "
              f"{TARGET_PLAN_AND_SAMPLE_MS:>7.1f} {direct_us[0]:>6.2f}/{direct_us[1]:<6.2f} "
              f"{slave_us[0]:>6.2f}/{slave_us[1]:<7.2f} {TARGET_SLAVE_STEP_US:>7.1f} "
              f"{paper_text:>8}")


if __name__ == "__main__":
    main()
