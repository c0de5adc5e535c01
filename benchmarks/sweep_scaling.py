"""Wall time of a 64-case sweep: serial in one process against a Dask LocalCluster.

The cases are a 4 x 4 x 4 grid, each a full closed-loop run on the plant FMU:
- ``--case paper`` (default): the paper's triangle (20 s) with the default loop (heavy-cable
  controller and observer, Table 1's cables, 10 nodes) over observer psi, winch servo bandwidth
  and speed factor: the sweep a researcher runs;
- ``--case edge``: the short case of issue 14's first measurement, the paper's controller on a
  light-cable edge (1.5 m in 1.5 s, ``--nodes`` per cable, default 2) over psi, platform loop
  bandwidth and speed factor. Its cases now take about 0.05 s, so Dask's fixed cost (about 1.4 s
  for the cluster) bounds its speed-up.
Both sweeps write their tables; the metrics must agree exactly.

Where a case's time goes is printed too: its loop (``wall_time_s`` of its metrics) and the rest
(path check, loop build, metrics), and what the Dask run spends beyond its cases' share (cluster
start and stop, scheduling). Target: >= 1.8x with 2 workers (issue 14).

Run: ``python benchmarks/sweep_scaling.py [--case paper|edge] [--workers 2] [--nodes 2]``. The
machine load is printed too: on a shared machine other processes take cores from both.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from analysis.study.sweep import read_results, run_sweep
from analysis.study.sweep_config import parse_config


def config(case: str, nodes: int):
    if case == "paper":
        return parse_config({
            "metrics": ["mean_error_m", "max_error_m", "tension_min_N"],
            "grid": {"psi": [0.2, 0.3, 0.4, 0.5], "servo_bandwidth": [15.0, 20.0, 25.0, 30.0],
                     "speed": [0.85, 0.9, 0.95, 1.0]}})
    return parse_config({
        "metrics": ["mean_error_m", "max_error_m", "tension_min_N"],
        "base": {"controller": "paper", "observer": "dob",
                 "waypoints": [[10.0, 10.0, 5.0], [11.5, 10.0, 5.0]], "durations": [1.5],
                 "cable_density": 0.0456, "nodes": nodes},
        "grid": {"psi": [0.3, 0.4, 0.5, 0.6], "bandwidth": [4.0, 5.0, 6.0, 7.0],
                 "speed": [0.8, 0.9, 1.0, 1.1]}})


def _loop_time(out: Path, case: str) -> float:
    """The loop's own wall time of a case (metrics.json), without its start-up."""
    record = json.loads((out / "cases" / case / "metrics.json").read_text())
    return float(record["metrics"]["wall_time_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--case", choices=("paper", "edge"), default="paper")
    parser.add_argument("--nodes", type=int, default=2, help="nodes per cable of the edge case")
    args = parser.parse_args()
    cfg = config(args.case, args.nodes)
    n = len(cfg.cases())
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        serial = run_sweep(cfg, Path(tmp) / "serial", serial=True, progress=False)
        t_serial = time.perf_counter() - start
        start = time.perf_counter()
        dask = run_sweep(cfg, Path(tmp) / "dask", workers=args.workers, progress=False)
        t_dask = time.perf_counter() - start
        a = {r["case"]: r for r in read_results(Path(tmp) / "serial")}
        b = {r["case"]: r for r in read_results(Path(tmp) / "dask")}
        loop = {name: sum(_loop_time(Path(tmp) / name, c) for c in rows)
                for name, rows in (("serial", a), ("dask", b))}
    case_wall = {name: sum(float(r["wall_time_s"]) for r in rows.values())
                 for name, rows in (("serial", a), ("dask", b))}
    keys = ("status", "mean_error_m", "max_error_m", "tension_min_N")
    same = a.keys() == b.keys() and all(a[c][k] == b[c][k] for c in a for k in keys)
    what = ("the paper's triangle, default loop, 10 nodes, 20 s simulated each"
            if args.case == "paper" else f"{args.nodes} nodes per cable, 1.5 s simulated each")
    print(f"{n} cases ({what}), {os.cpu_count()} "
          f"CPUs, load average {load:.2f} before, {os.getloadavg()[0]:.2f} after")
    print(f"  serial          : {t_serial:6.1f} s wall ({t_serial / n:.2f} s per case), "
          f"{serial.ok} ok, {serial.failed} failed; a case takes {case_wall['serial'] / n:.2f} s")
    print(f"  LocalCluster x{args.workers}: {t_dask:6.1f} s wall ({t_dask / n:.2f} s per case, "
          f"cluster start included), {dask.ok} ok, {dask.failed} failed; a case takes "
          f"{case_wall['dask'] / n:.2f} s in a worker, {case_wall['dask'] / t_dask:.2f} cases "
          "at a time on average")
    for name in ("serial", "dask"):
        print(f"  a case in {name:6s}: {case_wall[name] / n:.3f} s = loop {loop[name] / n:.3f} s "
              f"+ start-up and metrics {(case_wall[name] - loop[name]) / n:.3f} s")
    print(f"  Dask wall beyond its cases' share ({args.workers} workers): "
          f"{t_dask - case_wall['dask'] / args.workers:.1f} s (cluster start and stop, "
          "scheduling, results back)")
    print(f"  speed-up {t_serial / t_dask:.2f}x (target >= 1.8x with 2 workers; ideal "
          f"{args.workers}x: parallel efficiency {100 * t_serial / t_dask / args.workers:.0f} "
          f"%); identical results: {same}")


if __name__ == "__main__":  # workers are spawned processes: they must not rerun the benchmark
    main()
