"""Microseconds per pose of the plant's chain statics (libcablestatics through
cosim.robot.cable_statics): cold, warm along the paper's quintic triangle at 1 kHz, and the
feasible interval, at 0, 5 and 10 nodes per cable and both cable densities.

Run: ``python benchmarks/cable_statics.py [--quick]``. Target: <= 50 us per warm pose at 10 nodes.

Columns (us per pose; "ev": vertical-balance solves per pose, each one Newton solve per chain):

- ``warm lam``: ``solve(X, -m a, lam)`` at every 1 ms sample, lam held (the control-step case);
  ``C`` is the same through the bare ctypes call (no result object), i.e. the library itself;
- ``warm best``: ``solve(X, -m a)`` (lam=None: interval and most robust point) at every sample;
- ``warm interval``: ``interval(X, -m a)`` at every sample;
- ``regulate``: ``regulate(X, -m a, lam, 0.5)`` at every sample, lam carried on (the heavy-cable
  controller's step: interval, the rate-limited lambda and its tensions in one call);
- ``rates``: ``rates(X, V, A, -m a, lam, 1e-3, -m jerk)`` (three solves) at every sample;
- ``cold lam`` / ``cold best`` / ``cold interval``: the same from scratch (``reset()`` before each
  call), at every 100th sample.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cosim.robot import CableStatics, CameraRobot
from cosim.robot.trajectory import paper_triangle, plan


def per_pose(fn, n: int, repeat: int) -> float:
    """Best over ``repeat`` runs of the mean time per call of ``fn(k)``, k = 0..n-1 (us)."""
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for k in range(n):
            fn(k)
        best = min(best, (time.perf_counter() - start) / n)
    return best * 1e6


def bench(robot: CameraRobot, n_nodes: int, s, repeat: int) -> str:
    """One row of the table for one robot and node count along the samples ``s``."""
    st = CableStatics(robot, n_nodes)
    F = -robot.mass * s.acceleration
    Fdot = -robot.mass * s.jerk
    n = len(s.t)
    lam = st.solve(s.position[0], F[0]).lam
    lib, P, Fb = st._lib, st._P, st._F

    def raw(k: int) -> None:  # the bare library call, for the Python overhead
        P[0], P[1], P[2] = s.position[k]
        Fb[0], Fb[1], Fb[2] = F[k]
        lib.cs_solve(st._r, P, Fb, lam, st._w, st._s)

    ev0 = st.evaluations
    warm = per_pose(lambda k: st.solve(s.position[k], F[k], lam), n, repeat)
    ev_warm = (st.evaluations - ev0) / (n * repeat)
    c_only = per_pose(raw, n, repeat)
    ev0 = st.evaluations
    best = per_pose(lambda k: st.solve(s.position[k], F[k]), n, repeat)
    ev_best = (st.evaluations - ev0) / (n * repeat)
    interval = per_pose(lambda k: st.interval(s.position[k], F[k]), n, repeat)
    held = [st.interval(s.position[0], F[0])[1]]

    def regulate(k: int) -> None:
        out = st.regulate(s.position[k], F[k], held[0], 0.5, local=True)
        held[0] = held[0] if out is None else out.lam

    regulated = per_pose(regulate, n, repeat)
    rates = per_pose(lambda k: st.rates(s.position[k], s.velocity[k], s.acceleration[k], F[k],
                                        lam, 1e-3, Fdot[k]), n, 1)
    idx = np.arange(0, n, 100)

    def cold(call) -> float:
        def run(j: int) -> None:
            st.reset()
            call(idx[j])
        return per_pose(run, len(idx), 1)

    cold_lam = cold(lambda k: st.solve(s.position[k], F[k], lam))
    cold_best = cold(lambda k: st.solve(s.position[k], F[k]))
    cold_iv = cold(lambda k: st.interval(s.position[k], F[k]))
    return (f"  {robot.cable_rho:<6} {n_nodes:2d} | {warm:8.1f} {c_only:6.1f} {ev_warm:4.1f} |"
            f" {best:9.1f} {ev_best:4.1f} | {interval:13.1f} | {regulated:8.1f} | {rates:5.1f} |"
            f" {cold_lam:8.1f} | {cold_best:9.1f} | {cold_iv:13.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one edge, one repetition")
    args = parser.parse_args()
    waypoints, durations = paper_triangle()
    traj = plan(waypoints, durations, "quintic")
    t = np.arange(0.0, durations[0] if args.quick else durations.sum(), 1e-3)
    s = traj.sample(t)
    repeat = 1 if args.quick else 3
    print(f"paper's quintic triangle, {len(t)} poses at 1 kHz, d'Alembert force -m a")
    print("  rho     N | warm lam      C   ev | warm best   ev | warm interval | regulate |"
          " rates |"
          " cold lam | cold best | cold interval")
    for rho in (0.456, 0.0456):
        robot = CameraRobot.paper().replace(cable_rho=rho)
        for n_nodes in (0, 5, 10):
            print(bench(robot, n_nodes, s, repeat), flush=True)


if __name__ == "__main__":
    main()
