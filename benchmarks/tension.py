"""Microseconds per pose of the tension distribution, single and batched.

Run: ``python benchmarks/tension.py``. Targets: <= 20 us single, <= 3 us per pose batched.
"""

from __future__ import annotations

import time

import numpy as np

from cosim.robot import CameraRobot


def best(fn, repeat: int = 5) -> float:
    """Best wall time of ``repeat`` calls (s)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    robot = CameraRobot.paper()
    rng = np.random.default_rng(0)
    X = robot.start
    n_single = 5000
    single = best(lambda: [robot.distribute_tensions(X) for _ in range(n_single)]) / n_single
    closest = best(lambda: [robot.distribute_tensions(X, method="closest", previous=np.ones(4))
                            for _ in range(n_single)]) / n_single
    general = best(lambda: [robot.distribute_tensions(X[None]) for _ in range(1000)]) / 1000
    print("tension distribution, Table 1 robot")
    print(f"  single pose, min-norm            {single * 1e6:8.2f} us")
    print(f"  single pose, closest             {closest * 1e6:8.2f} us")
    print(f"  batch of 1 (numpy path)          {general * 1e6:8.2f} us")
    for n in (1000, 100_000):
        poses = rng.uniform([5, 5, 2], [35, 25, 15], size=(n, 3))
        t = best(lambda p=poses: robot.distribute_tensions(p, raise_on_infeasible=False), 3)
        print(f"  batched, {n:>7} poses            {t / n * 1e6:8.3f} us per pose")


if __name__ == "__main__":
    main()
