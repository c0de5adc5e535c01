"""Master overhead: 20,000 steps of 1 ms with the plant FMU alone (fixed torques) in

  (a) our master (cosim.Master; without recording and recording the platform position),
  (b) a bare fmpy loop with preallocated arrays (raw fmi2DoStep, position read each step),
  (c) OSP libcosim through libcosimpy, pinned to one core (taskset -c 0) and unpinned,
  (d) fmpy.simulate_fmu (position recorded every step),

printed side by side as microseconds per step and as ratios to (c pinned). Each case runs in
its own process; every time includes the FMU's initialization (its static equilibrium solve,
about 0.1 s), as libcosim's simulate_until and simulate_fmu do.
Run: ``python benchmarks/master_overhead.py [--steps 20000] [--nodes 10]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time

HOLD = [3.9358427, 2.0100592, 2.03639473, 2.27935931]  # about the holding torques at p1


def _start(nodes: int) -> dict:
    from cosim.loop.plant import per_cable

    return {"N_nodes": nodes, **dict(zip(per_cable("motor[{i}].tau"), HOLD, strict=True))}


def case_master(steps: int, nodes: int, record: bool) -> float:
    from cosim import FmuSlave, Master, System
    from cosim.loop.plant import per_axis
    from fmus import plant_fmu

    system = System()
    system.add("plant", FmuSlave(plant_fmu(), parameters=_start(nodes)))
    names = [f"plant.{n}" for n in per_axis("platform.r[{k}]")] if record else []
    master = Master(system, 1e-3)
    start = time.perf_counter()
    master.run(steps * 1e-3, record=names, progress=False)
    return time.perf_counter() - start


def case_bare(steps: int, nodes: int) -> float:
    from cosim import FmuSlave
    from cosim.loop.plant import per_axis
    from fmus import plant_fmu

    slave = FmuSlave(plant_fmu(), parameters=_start(nodes))
    start = time.perf_counter()  # initialization (the statics solve) counts, as in the others
    slave.initialize()
    read = slave.real_access(per_axis("platform.r[{k}]")).get
    do_step, comp = slave.raw("fmi2DoStep"), slave.component
    t = 0.0
    for n in range(steps):
        do_step(comp, t, 1e-3, 1)
        t = (n + 1) * 1e-3
        read()
    return time.perf_counter() - start


def case_libcosim(steps: int, nodes: int) -> float:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    from fmus import plant_fmu

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=1_000_000)  # ns
    slave = CosimLocalSlave(fmu_path=str(plant_fmu()), instance_name="plant")  # keep referenced
    index = execution.add_local_slave(local_slave=slave)
    refs = {v.name.decode(): (v.reference, v.type) for v in execution.slave_variables(index)}
    for name, value in _start(nodes).items():
        ref, vtype = refs[name]
        if vtype == CosimVariableType.INTEGER.value:
            execution.integer_initial_value(index, ref, int(value))
        else:
            execution.real_initial_value(index, ref, float(value))
    start = time.perf_counter()
    execution.simulate_until(target_time=steps * 1_000_000)
    return time.perf_counter() - start


def case_simulate_fmu(steps: int, nodes: int) -> float:
    from fmpy import simulate_fmu

    from cosim.loop.plant import per_axis
    from fmus import plant_fmu

    path = str(plant_fmu())
    start = time.perf_counter()
    simulate_fmu(path, start_values=_start(nodes), step_size=1e-3, stop_time=steps * 1e-3,
                 output=per_axis("platform.r[{k}]"), output_interval=1e-3)
    return time.perf_counter() - start


CASES = {
    "master": lambda s, n: case_master(s, n, record=False),
    "master+record": lambda s, n: case_master(s, n, record=True),
    "bare fmpy": case_bare,
    "libcosim pinned": case_libcosim,
    "libcosim": case_libcosim,
    "simulate_fmu": case_simulate_fmu,
}


def _run_in_subprocess(case: str, steps: int, nodes: int) -> float:
    cmd = [sys.executable, __file__, "--case", case, "--steps", str(steps), "--nodes", str(nodes)]
    if case.endswith("pinned"):
        if shutil.which("taskset") is None:
            return float("nan")
        cmd = ["taskset", "-c", "0", *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"{case}: failed\n{proc.stderr[-2000:]}", file=sys.stderr)
        return float("nan")
    return json.loads(proc.stdout.strip().splitlines()[-1])["seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--nodes", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--case", choices=list(CASES), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps({"seconds": CASES[args.case](args.steps, args.nodes)}))
        return
    from fmus import plant_fmu

    plant_fmu()  # build once before timing
    times = {c: min(_run_in_subprocess(c, args.steps, args.nodes) for _ in range(args.repeat))
             for c in CASES}
    ref = times["libcosim pinned"]
    print(f"plant FMU alone (N_nodes {args.nodes}), {args.steps} steps of 1 ms, best of "
          f"{args.repeat}")
    print(f"{'case':>16} {'total s':>9} {'us/step':>9} {'x libcosim pinned':>18}")
    for case, seconds in times.items():
        print(f"{case:>16} {seconds:9.3f} {seconds / args.steps * 1e6:9.2f} "
              f"{seconds / ref:18.2f}")


if __name__ == "__main__":
    main()
