"""Microseconds per pose of the tension distribution, single and batched, beside the targets.

Run: ``python benchmarks/tension.py``. Targets: <= 20 us single (the public call, arrays in and
out), <= 3 us per pose batched; the float-level call (``distribute_pose``, with the cable-weight
correction) is shown beside them. CPU time of this thread: other work on a shared machine barely
moves it.
"""

from __future__ import annotations

import time

import numpy as np

from cosim.robot import CameraRobot


def best(fn, repeat: int = 5) -> float:
    """Best CPU time of ``repeat`` calls (s)."""
    times = []
    for _ in range(repeat):
        start = time.thread_time()
        fn()
        times.append(time.thread_time() - start)
    return min(times)


def main() -> None:
    robot = CameraRobot.paper()
    rng = np.random.default_rng(0)
    X = robot.start
    n = 5000
    # poses near the start, each new: the one-pose cache does not answer
    poses = (X + rng.uniform(-0.5, 0.5, size=(n, 3))).tolist()
    f, previous = robot.required_wrench().tolist(), [300.0] * 4
    rows = [
        ("single pose, min-norm", 20.0,
         best(lambda: [robot.distribute_tensions(np.array(x)) for x in poses]) / n),
        ("single pose, closest, cable weight", 20.0,
         best(lambda: [robot.distribute_tensions(np.array(x), f, "closest", previous,
                                                 cable_weight=True) for x in poses]) / n),
        ("distribute_pose (floats), closest, weight", None,
         best(lambda: [robot.distribute_pose(x, f, "closest", previous, cable_weight=True)
                       for x in poses]) / n),
        ("batch of 1 (numpy path)", None,
         best(lambda: [robot.distribute_tensions(X[None]) for _ in range(1000)]) / 1000),
    ]
    for size in (1000, 100_000):
        batch = rng.uniform([5, 5, 2], [35, 25, 15], size=(size, 3))
        rows.append((f"batched, {size:>7} poses, per pose", 3.0,
                     best(lambda p=batch: robot.distribute_tensions(
                         p, raise_on_infeasible=False), 3) / size))
    print("tension distribution, Table 1 robot (CPU us per call)")
    for name, target, seconds in rows:
        goal = f"target <= {target:g} us" if target else ""
        print(f"  {name:<44} {seconds * 1e6:8.2f} us   {goal}")


if __name__ == "__main__":
    main()
