"""Run one SSP archive in three co-simulation engines and return comparable results.

* ours: :meth:`cosim.engine.system.System.from_ssp` + :class:`cosim.engine.master.Master`, with
  ``algorithm="gauss-seidel"`` (default: feed-through order, no spurious delay in the sampled
  loop) or ``"jacobi"``;
* OSP libcosim (libcosimpy): its SSP loader (each component's first parameter set) and its
  fixed-step algorithm;
* Ecos (ecospy): its SSP loader, parameter set applied by name in ``init``, fixed-step
  algorithm.

The coupling schemes are not the same. libcosim's fixed-step algorithm steps every slave (in
parallel on a thread pool) from the outputs of the previous communication point and transfers
all connections afterwards; Ecos does the same (``std::execution::par``). Both are Jacobi:
every connection carries one communication step of delay, so the loop
traj -> ctrl -> obs -> plant has two steps more delay from the plant's outputs to its torque
input than under our Gauss-Seidel, which steps a feed-through slave before the slaves it
feeds. Compare like with like: the three engines with ``algorithm="jacobi"`` in ours; ours
Gauss-Seidel against the in-process loop. Both libcosim and Ecos propagate outputs to inputs
in initialization mode and transfer once more after ``fmi2ExitInitializationMode``, so the
first step's inputs are the post-initialization outputs, as in our master. (Under Jacobi the
plant therefore gets the observer's start output, zero torque, for the first two steps, in all
three engines alike; Gauss-Seidel has no such start.)

The two C++ engines step Python FMUs from worker threads that take turns on the GIL; timings and
the agreement measured between the engines are in docs/library-notes.md.

Results are numpy structured arrays (``time`` first, then ``"slave.variable"`` columns) at the
communication points; libcosim's row at the start time is the first one its observer sees,
after the first step, so its result starts at ``t = h`` (compare on common times).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.engine.master import Master
from cosim.engine.result import Result, RunInfo, as_result
from cosim.engine.ssp import read_ssp
from cosim.engine.system import System
from cosim.engine.tbb import load_tbb

__all__ = ["ENGINES", "EngineRun", "run_ecos", "run_libcosim", "run_ours"]

ENGINES = ("ours", "libcosim", "ecos")


@dataclass
class EngineRun:
    """One engine's run of an SSP: the recorded values and the wall time (load + run)."""

    engine: str
    algorithm: str
    result: np.ndarray
    wall_time_s: float


def _experiment(ssp: Path, stop: float | None, step: float | None) -> tuple[float, float]:
    description = read_ssp(ssp)
    if stop is None:
        if description.default_experiment is None:
            raise ValueError(f"{ssp} has no default experiment: give stop")
        stop = description.default_experiment[1]
    if step is None:
        if description.step_size is None:
            raise ValueError(f"{ssp} gives no step size: give step")
        step = description.step_size
    n = round(stop / step)
    if n < 1 or abs(n * step - stop) > 1e-9 * stop:
        raise ValueError(f"stop {stop} s is not a whole number of steps of {step} s")
    return float(stop), float(step)


def _structured(times: np.ndarray, names: Sequence[str], values: np.ndarray, step: float,
                engine: str) -> Result:
    """Another engine's samples as our master's :class:`Result` (no units: the engines do not
    report them), so that ``to_pandas`` / ``plot`` work on either."""
    out = np.zeros(len(times), dtype=[("time", float)] + [(n, float) for n in names])
    out["time"] = times
    for j, n in enumerate(names):
        out[n] = values[:, j]
    return as_result(out, RunInfo(slaves={}, step=step, algorithm=f"jacobi ({engine})"))


def _split(name: str) -> tuple[str, str]:
    slave, dot, var = name.partition(".")
    if not dot or not var:
        raise ValueError(f"record name {name!r} is not 'slave.variable'")
    return slave, var


def run_ours(ssp: str | Path, record: Sequence[str], stop: float | None = None,
             step: float | None = None, algorithm: str = "gauss-seidel") -> EngineRun:
    """Run ``ssp`` in our master."""
    ssp = Path(ssp)
    stop, step = _experiment(ssp, stop, step)
    start = time.perf_counter()
    # logging on: pythonfmu forwards even its error messages only then (no cost measured)
    system = System.from_ssp(ssp, logging=True)
    try:
        result = Master(system, step, algorithm=algorithm).run(stop, record=list(record),
                                                                progress=False)
    finally:
        system.close()
    return EngineRun("ours", algorithm, result, time.perf_counter() - start)


def run_libcosim(ssp: str | Path, record: Sequence[str], stop: float | None = None,
                 step: float | None = None) -> EngineRun:
    """Run ``ssp`` in OSP libcosim (fixed-step, Jacobi-like); times are integer ns there."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssp = Path(ssp)
    stop, step = _experiment(ssp, stop, step)
    step_ns = round(step * 1e9)
    n_steps = round(stop / step)
    log_output_level(CosimLogLevel.WARNING)
    start = time.perf_counter()
    try:
        execution = CosimExecution.from_ssp_file(str(ssp.resolve()), step_size=step_ns)
    except AssertionError as exc:  # libcosimpy asserts on a null execution
        from libcosimpy._internal import get_last_error_message

        raise RuntimeError(f"libcosim could not load {ssp}: {get_last_error_message()}") from exc
    observer = CosimObserver.create_last_value()  # keep referenced for the whole run
    execution.add_observer(observer)
    refs: dict[str, list[int]] = {}
    columns: list[tuple[int, int]] = []  # (slave index, position in its reference list)
    for name in record:
        slave, var = _split(name)
        index = execution.slave_index_from_instance_name(slave)
        if index is None:
            raise ValueError(f"libcosim: no component {slave!r} in {ssp}")
        found = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        if var not in found:
            raise ValueError(f"libcosim: component {slave!r} has no variable {var!r}")
        refs.setdefault(index, []).append(found[var])
        columns.append((index, len(refs[index]) - 1))
    values = np.zeros((n_steps, len(record)))
    for n in range(n_steps):
        if not execution.step():
            from libcosimpy._internal import get_last_error_message

            raise RuntimeError(f"libcosim failed at step {n} (t = {n * step:g} s): "
                               f"{get_last_error_message()}")
        row = {i: observer.last_real_values(i, r) for i, r in refs.items()}
        values[n] = [row[i][k] for i, k in columns]
    wall = time.perf_counter() - start
    del execution, observer  # libcosim does not call fmi2Terminate; free in this order
    times = np.arange(1, n_steps + 1) * step_ns * 1e-9
    return EngineRun("libcosim", "jacobi", _structured(times, record, values, step, "libcosim"),
                     wall)


def run_ecos(ssp: str | Path, record: Sequence[str], stop: float | None = None,
             step: float | None = None, parameter_set: str = "cablecam") -> EngineRun:
    """Run ``ssp`` in Ecos (fixed-step, Jacobi-like), applying ``parameter_set``; Intel TBB
    comes from the system or the ``tbb`` package (:func:`cosim.engine.tbb.load_tbb`)."""
    load_tbb()  # before ecospy loads libecosc.so, which needs libtbb.so.12
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.lib import EcosLib

    ssp = Path(ssp)
    stop, step = _experiment(ssp, stop, step)
    n_steps = round(stop / step)
    EcosLib.set_log_level("warn")
    ids = [f"{s}::{v}" for s, v in map(_split, record)]
    start = time.perf_counter()
    sim = EcosSimulation(step_size=step, ssp_path=str(ssp.resolve()))
    try:
        if not sim.init(parameter_set=parameter_set):
            raise RuntimeError(f"Ecos could not initialize {ssp}: {EcosLib.get_last_error()}")
        values = np.zeros((n_steps + 1, len(record)))
        values[0] = [sim.get_real(i) for i in ids]
        for n in range(n_steps):
            sim.step()
            values[n + 1] = [sim.get_real(i) for i in ids]
        sim.terminate()
    finally:
        sim.free()
    wall = time.perf_counter() - start
    times = np.arange(n_steps + 1) * step
    return EngineRun("ecos", "jacobi", _structured(times, record, values, step, "ecos"), wall)
