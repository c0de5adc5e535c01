"""Master overhead: 20,000 steps of 1 ms with the plant FMU alone (fixed torques) in

  (a) our master (cosim.Master; without recording and recording the platform position),
  (b) a bare fmpy loop with preallocated arrays (raw fmi2DoStep, position read each step),
  (c) OSP libcosim through libcosimpy, pinned to one core (taskset -c 0) and unpinned,
  (d) fmpy.simulate_fmu (position recorded every step),
  (e) a bare C loop (``bare_loop.c`` beside this file, compiled on the fly), pinned like (c):
      the FMU's own cost, no master at all (position read each step),

printed side by side as microseconds per step (wall and the process's CPU time, which other
work on a shared machine barely moves), as CPU ratios to (c pinned) (target: our master
<= 1.0x) and as each case's CPU overhead per step and slave over the bare C loop (one slave).
Each case runs in its own process; every time includes the FMU's initialization (its static
equilibrium solve, about 0.1 s), as libcosim's simulate_until and simulate_fmu do.
Run: ``python benchmarks/master_overhead.py [--steps 20000] [--nodes 10]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HOLD = [3.9358427, 2.0100592, 2.03639473, 2.27935931]  # about the holding torques at p1


def _now() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(start: tuple[float, float]) -> dict[str, float]:
    """Wall and CPU seconds (the process's: libcosim may step on other threads) since
    ``start``."""
    return {"seconds": time.perf_counter() - start[0], "cpu": time.process_time() - start[1]}


def _start(nodes: int) -> dict:
    from cosim.loop.plant import per_cable

    return {"N_nodes": nodes, **dict(zip(per_cable("motor[{i}].tau"), HOLD, strict=True))}


def case_master(steps: int, nodes: int, record: bool) -> dict[str, float]:
    from cosim import FmuSlave, Master, System
    from cosim.loop.plant import per_axis
    from fmus import plant_fmu

    system = System()
    system.add("plant", FmuSlave(plant_fmu(), parameters=_start(nodes)))
    names = [f"plant.{n}" for n in per_axis("platform.r[{k}]")] if record else []
    master = Master(system, 1e-3)
    start = _now()
    master.run(steps * 1e-3, record=names, progress=False)
    return _since(start)


def case_bare(steps: int, nodes: int) -> dict[str, float]:
    from cosim import FmuSlave
    from cosim.loop.plant import per_axis
    from fmus import plant_fmu

    slave = FmuSlave(plant_fmu(), parameters=_start(nodes))
    start = _now()  # initialization (the statics solve) counts, as in the others
    slave.initialize()
    read = slave.real_access(per_axis("platform.r[{k}]")).get
    do_step, comp = slave.raw("fmi2DoStep"), slave.component
    t = 0.0
    for n in range(steps):
        do_step(comp, t, 1e-3, 1)
        t = (n + 1) * 1e-3
        read()
    return _since(start)


def case_libcosim(steps: int, nodes: int) -> dict[str, float]:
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
    start = _now()
    execution.simulate_until(target_time=steps * 1_000_000)
    return _since(start)


def case_simulate_fmu(steps: int, nodes: int) -> dict[str, float]:
    from fmpy import simulate_fmu

    from cosim.loop.plant import per_axis
    from fmus import plant_fmu

    path = str(plant_fmu())
    start = _now()
    simulate_fmu(path, start_values=_start(nodes), step_size=1e-3, stop_time=steps * 1e-3,
                 output=per_axis("platform.r[{k}]"), output_interval=1e-3)
    return _since(start)


def _bare_c(steps: int, nodes: int, pinned: bool) -> dict[str, float]:
    """Wall and CPU seconds of the bare C loop (compiled into a temporary folder, run in its
    own process)."""
    import fmpy
    from fmpy import extract, read_model_description

    from cosim.loop.plant import per_axis
    from fmus import plant_fmu
    from fmus.build.compiler import fmi_include_dir, shared_library_suffix

    if shutil.which("cc") is None or (pinned and shutil.which("taskset") is None):
        return {"seconds": float("nan"), "cpu": float("nan")}
    fmu = plant_fmu()
    md = read_model_description(str(fmu))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    start = _start(nodes)
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "bare_loop"
        subprocess.run(["cc", "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror",
                        f"-I{fmi_include_dir(2)}", str(Path(__file__).with_name("bare_loop.c")),
                        "-o", str(exe), "-ldl"], check=True)
        unzipped = Path(extract(str(fmu), unzipdir=str(Path(tmp) / "fmu")))
        library = (unzipped / "binaries" / fmpy.platform
                   / f"{md.coSimulation.modelIdentifier}{shared_library_suffix()}")
        reals = " ".join(f"{refs[n]}={v!r}" for n, v in start.items() if n != "N_nodes")
        reads = " ".join(str(refs[n]) for n in per_axis("platform.r[{k}]"))
        cmd = [str(exe), str(library), md.guid, str(steps), "1e-3", str(refs["N_nodes"]),
               str(start["N_nodes"]), reals, reads]
        if pinned:
            cmd = ["taskset", "-c", "0", *cmd]
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"bare C: failed\n{proc.stderr[-2000:]}", file=sys.stderr)
        return {"seconds": float("nan"), "cpu": float("nan")}
    return json.loads(proc.stdout.strip().splitlines()[-1])


CASES = {
    "master": lambda s, n: case_master(s, n, record=False),
    "master+record": lambda s, n: case_master(s, n, record=True),
    "bare fmpy": case_bare,
    "libcosim pinned": case_libcosim,
    "libcosim": case_libcosim,
    "simulate_fmu": case_simulate_fmu,
}


_NAN = {"seconds": float("nan"), "cpu": float("nan")}


def _run_in_subprocess(case: str, steps: int, nodes: int) -> dict[str, float]:
    cmd = [sys.executable, __file__, "--case", case, "--steps", str(steps), "--nodes", str(nodes)]
    if case.endswith("pinned"):
        if shutil.which("taskset") is None:
            return _NAN
        cmd = ["taskset", "-c", "0", *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"{case}: failed\n{proc.stderr[-2000:]}", file=sys.stderr)
        return _NAN
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _best(runs: list[dict[str, float]]) -> dict[str, float]:
    """The fastest of repeated runs, by CPU time."""
    return min(runs, key=lambda r: r["cpu"] if r["cpu"] == r["cpu"] else float("inf"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--nodes", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    parser.add_argument("--case", choices=list(CASES), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        print(json.dumps(CASES[args.case](args.steps, args.nodes)))
        return
    from fmus import plant_fmu

    plant_fmu()  # build once before timing
    times = {c: _best([_run_in_subprocess(c, args.steps, args.nodes)
                       for _ in range(args.repeat)]) for c in CASES}
    times["bare C pinned"] = _best([_bare_c(args.steps, args.nodes, pinned=True)
                                    for _ in range(args.repeat)])
    ref, floor = times["libcosim pinned"]["cpu"], times["bare C pinned"]["cpu"]
    per_step = 1e6 / args.steps
    print(f"plant FMU alone (N_nodes {args.nodes}), {args.steps} steps of 1 ms, best of "
          f"{args.repeat} by CPU time (the process's); target: master <= 1.00x libcosim pinned")
    print(f"{'case':>16} {'wall us/step':>13} {'CPU us/step':>12} {'x libcosim pinned':>18} "
          f"{'overhead us/step/slave':>23}")
    for case, t in times.items():
        print(f"{case:>16} {t['seconds'] * per_step:13.2f} {t['cpu'] * per_step:12.2f} "
              f"{t['cpu'] / ref:18.2f} {(t['cpu'] - floor) * per_step:23.2f}")


if __name__ == "__main__":
    main()
