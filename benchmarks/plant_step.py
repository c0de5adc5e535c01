"""Microseconds per 1 ms doStep of the CablePlatform FMU, through fmpy.

Each step sets the four motor torques, calls doStep and reads the platform position and the four
platform-end tensions, as a controller loop does. Two ways:

- preallocated: ``cosim.FmuSlave`` access objects (ctypes arrays made once, raw fmi2 calls);
- list wrappers: fmpy's ``setReal([...])`` / ``doStep`` / ``getReal([...])``, which build new
  ctypes arrays at every call.

Run: ``python benchmarks/plant_step.py [--steps 5000]``.
"""

from __future__ import annotations

import argparse
import time

from cosim import Plant
from cosim.loop.plant import per_axis, per_cable

READ = per_axis("platform.r[{k}]") + per_cable("cable[{i}].T_platform")


def preallocated(n_nodes: int, steps: int, rho: float | None) -> tuple[float, float]:
    """(us per step, internal step in s) with preallocated arrays."""
    params = {"N_nodes": n_nodes} | ({"cable.rho": rho} if rho else {})
    with Plant(params) as plant:
        plant.initialize()
        hold = plant.hold().copy()
        read = plant.real_access(READ)
        start = time.perf_counter()
        for _ in range(steps):
            plant.tau.set(hold)
            plant.advance(1e-3)
            read.get()
        elapsed = time.perf_counter() - start
        return elapsed / steps * 1e6, plant.get(["solver.h"])[0]


def list_wrappers(n_nodes: int, steps: int, rho: float | None) -> float:
    """us per step through fmpy's list wrappers."""
    params = {"N_nodes": n_nodes} | ({"cable.rho": rho} if rho else {})
    with Plant(params) as plant:
        plant.initialize()
        fmu = plant._fmu  # the fmpy FMU2Slave itself
        hold = list(plant.hold())
        tau_vr = [plant.variable(n).valueReference for n in per_cable("motor[{i}].tau")]
        read_vr = [plant.variable(n).valueReference for n in READ]
        t = plant.time
        start = time.perf_counter()
        for _ in range(steps):
            fmu.setReal(tau_vr, hold)
            fmu.doStep(t, 1e-3)
            t += 1e-3
            fmu.getReal(read_vr)
        elapsed = time.perf_counter() - start
        plant.time = t
        return elapsed / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = parser.parse_args()
    print(f"CablePlatform FMU, 1 ms doStep, best of {args.repeat} x {args.steps} steps, "
          "hovering at p1")
    print(f"{'rho kg/m':>9} {'N_nodes':>8} {'h_int ms':>9} {'prealloc us':>12} "
          f"{'lists us':>9} {'ratio':>6}")
    for rho in (0.456, 0.0456):
        for n in (0, 5, 10, 20):
            runs = [preallocated(n, args.steps, rho) for _ in range(args.repeat)]
            fast, h_int = min(runs)
            slow = min(list_wrappers(n, args.steps, rho) for _ in range(args.repeat))
            print(f"{rho:9.4f} {n:8d} {h_int * 1e3:9.3f} {fast:12.2f} {slow:9.2f} "
                  f"{slow / fast:6.2f}")


if __name__ == "__main__":
    main()
