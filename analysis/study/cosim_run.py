"""One run of any system of FMUs on disk, as ``cablecam cosim run`` does it.

:func:`plan_run` settles everything that can be refused before a run (stop time, step,
algorithm, rates, what to record) from the user's choices and the system's own default
experiment; :func:`run_system` runs it in memory and only then writes ``result.csv`` (the
project's CSV writer), ``result.json`` (what ran, timings, and on failure the error and the FMUs'
last messages) and ``result.png`` (:mod:`analysis.study.cosim_figure`). So a refused input
leaves no folder behind.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.study.cosim_figure import result_figure
from cosim.engine.functions import FunctionSlave
from cosim.engine.loading import LoadedSystem, SystemFileError, default_step
from cosim.engine.master import ALGORITHMS, AlgebraicLoopError, Master, SimulationError
from cosim.engine.osp import function_rates
from cosim.engine.result_csv import write_csv
from cosim.engine.system import System

__all__ = ["RECORDABLE", "CosimRun", "RunPlan", "check_writable", "plan_master", "plan_run",
           "record_names", "run_system", "slave_summary"]

#: port types the master's recorder can keep (String and Binary cannot)
RECORDABLE = ("Real", "Integer", "Boolean")
#: causalities ``--record all`` takes (an FMI 2.0 ``independent`` time has no value to get)
_ALL_CAUSALITIES = ("output", "input", "parameter", "calculatedParameter", "local")


def record_names(system: System, spec: str | Sequence[str] = "outputs") -> list[str]:
    """The ``slave.variable`` names to record.

    Parameters
    ----------
    system : System
    spec : str or list of str
        ``outputs`` (default: every output of every slave, as fmpy records a lone FMU), ``all``
        (every variable with a value), or names separated by commas (or a list of them).

    Raises
    ------
    SystemFileError
        A name that is not in the system, or a variable of a type that cannot be recorded.
    """
    if isinstance(spec, str) and spec in ("outputs", "all"):
        causalities = ("output",) if spec == "outputs" else _ALL_CAUSALITIES
        return [f"{s}.{p.name}" for s, slave in system.slaves.items()
                for p in slave.ports.values()
                if p.causality in causalities and p.type in RECORDABLE]
    names = [n.strip() for n in spec.split(",")] if isinstance(spec, str) else list(spec)
    out = []
    for name in names:
        if not name:
            continue
        try:
            _, port = system.resolve(name)
        except KeyError as exc:
            raise SystemFileError(f"--record {name}: {exc.args[0]}") from None
        if port.type not in RECORDABLE:
            raise SystemFileError(f"--record {name}: a {port.type} variable cannot be recorded "
                                  f"(only {', '.join(RECORDABLE)})")
        out.append(f"{name.partition('.')[0]}.{port.name}")
    if not out:
        raise SystemFileError(f"--record {spec!r} names no variable")
    return list(dict.fromkeys(out))


@dataclass
class RunPlan:
    """How a system is run: times, step, algorithm, rates, what is recorded."""

    start: float
    stop: float
    step: float
    algorithm: str
    rates: dict[str, int]
    record: list[str]
    rollback: bool = False
    real_time_factor: float | None = None
    stop_time_defined: bool = True

    def master(self, system: System) -> Master:
        """The master of this plan (refuses a bad step, rate or an algebraic loop)."""
        return Master(system, self.step, algorithm=self.algorithm, rates=self.rates,
                      rollback=self.rollback, real_time_factor=self.real_time_factor,
                      stop_time_defined=self.stop_time_defined)


def plan_run(loaded: LoadedSystem, *, stop: float | None = None, step: float | None = None,
             algorithm: str | None = None, rates: Mapping[str, int] | None = None,
             record: str | Sequence[str] = "outputs", rollback: bool = False,
             real_time_factor: float | None = None) -> RunPlan:
    """The :class:`RunPlan` of ``loaded``: the given values, else the system's default
    experiment, else fmpy's automatic step; SystemFileError/ValueError naming what is missing
    or wrong."""
    stop = loaded.stop if stop is None else float(stop)
    if stop is None:
        raise SystemFileError("the system has no default experiment with a stop time: give "
                              "--stop T (seconds)")
    if not (math.isfinite(stop) and stop > loaded.start):
        raise SystemFileError(f"stop time {stop:g} s must come after the start time "
                              f"{loaded.start:g} s")
    step = loaded.step if step is None else float(step)
    step = default_step(loaded.start, stop) if step is None else step
    algorithm = algorithm or loaded.algorithm or "gauss-seidel"
    if algorithm not in ALGORITHMS:
        raise SystemFileError(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    all_rates = {**loaded.rates, **(rates or {})}
    unknown = [s for s in all_rates if s not in loaded.system.slaves]
    if unknown:
        raise SystemFileError(f"--rates names no slave {', '.join(unknown)} (slaves: "
                              f"{', '.join(loaded.system.slaves)})")
    if loaded.kind == "osp" and rates:  # a function's rate follows its targets', as libcosim's
        given = {n: r for n, r in all_rates.items()
                 if n in rates or not isinstance(loaded.system.slaves[n], FunctionSlave)}
        all_rates = function_rates(loaded.system, given)
    return RunPlan(loaded.start, stop, step, algorithm, all_rates,
                   record_names(loaded.system, record), rollback, real_time_factor,
                   loaded.stop_time_defined)


def plan_master(loaded: LoadedSystem, plan: RunPlan) -> Master:
    """``plan.master(loaded.system)``; an algebraic loop that only the algorithm asked for
    has (Gauss-Seidel on an OSP file, which runs as Jacobi) is refused saying so."""
    try:
        return plan.master(loaded.system)
    except AlgebraicLoopError as exc:
        if loaded.algorithm is None or loaded.algorithm == plan.algorithm:
            raise
        raise AlgebraicLoopError(
            f"{plan.algorithm} cannot run this system: {exc}. The {loaded.kind.upper()} file "
            f"runs as {loaded.algorithm}" + (" (libcosim's fixedStep: every slave steps from "
                                             "the last communication point's values), which "
                                             "needs no order; leave out the algorithm"
                                             if loaded.kind == "osp" else "")) from None


def check_writable(out: Path) -> None:
    """Refuse an output folder that could not be made or written, without making it."""
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise ValueError(f"output directory {out}: {probe} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"output directory {out} cannot be written ({probe} is not writable)")


def slave_summary(loaded: LoadedSystem) -> dict[str, dict]:
    """Per slave: its file, FMI version, interface and model name (what is not an FMU: its
    class)."""
    out = {}
    for name, slave in loaded.system.slaves.items():
        md = getattr(slave, "model_description", None)
        if md is None:
            out[name] = {"type": type(slave).__name__}
            continue
        out[name] = {"file": str(slave.path), "fmi_version": md.fmiVersion,
                     "interface": slave.interface, "model": md.modelName,
                     "generation_tool": md.generationTool}
    return out


@dataclass
class CosimRun:
    """A finished (or failed) run: the result, what ``result.json`` says, the files."""

    result: np.ndarray
    summary: dict
    out: Path
    files: dict[str, Path] = field(default_factory=dict)
    error: SimulationError | None = None
    """The failure itself (its text is ``summary["error"]``), or None."""

    @property
    def message(self) -> str | None:
        """The failure's text (as ``result.json`` records it), or None."""
        return self.summary["error"]


def _messages(system: System, n: int = 10) -> dict[str, list[str]]:
    out = {}
    for name, slave in system.slaves.items():
        try:
            got = list(slave.recent_messages(n))
        except Exception:  # a broken slave must not hide the run's own error
            got = []
        if got:
            out[name] = got
    return out


def run_system(loaded: LoadedSystem, plan: RunPlan, out: str | Path, *,
               progress: bool = False, load_time_s: float = 0.0) -> CosimRun:
    """Run ``loaded`` as ``plan`` says and write the results into ``out`` (made only after the
    run: everything refusable is refused first).

    Returns
    -------
    CosimRun
        ``summary["status"]`` is ``ok``, ``terminated`` (a slave ended the run early) or
        ``failed`` (then ``error`` and ``messages`` say why, and the CSV holds what was
        recorded until then).
    """
    out = Path(out)
    check_writable(out)
    system = loaded.system
    master = plan_master(loaded, plan)
    error, messages, failing = None, {}, None
    started = time.perf_counter()
    try:
        result = master.run(plan.stop, record=plan.record, start_time=plan.start,
                            progress=progress)
    except SimulationError as exc:
        result, error, failing = exc.result, exc, exc.slave or None
        messages = _messages(system)
    run_s = time.perf_counter() - started
    written = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    files = {"csv": write_csv(out / "result.csv", result)}
    units = {n: system.resolve(n)[1].unit for n in plan.record}
    if len(result) > 1:
        files["png"] = result_figure(result, units, out / "result.png")
    status = "failed" if error is not None else ("terminated" if master.terminated else "ok")
    summary = {
        "status": status, "error": None if error is None else str(error),
        "failing_slave": failing, "messages": messages,
        "system": {"kind": loaded.kind, "sources": [str(s) for s in loaded.sources],
                   "notes": loaded.notes, "warnings": loaded.warnings},
        "slaves": slave_summary(loaded),
        "connections": [str(c) for c in system.connections],
        "parameters": {f"{s}.{k}": _plain(v) for s, vals in system.values.items()
                       for k, v in vals.items()},
        "algorithm": plan.algorithm, "order": master.order, "step_s": plan.step,
        "start_s": plan.start, "stop_s": plan.stop, "stop_time_defined": plan.stop_time_defined,
        "rates": master.rates,
        "rollback": plan.rollback, "rollbacks": master.rollbacks,
        "init_sweeps": master.init_sweeps,
        "terminated": (None if master.terminated is None else
                       {"slave": master.terminated[0], "time_s": master.terminated[1]}),
        "real_time_factor": plan.real_time_factor, "overruns": master.overruns,
        "record": plan.record, "units": units, "rows": len(result),
        "end_time_s": float(result["time"][-1]) if len(result) else None,
    }
    summary["timings"] = {"load_s": load_time_s, "run_s": run_s,
                          "write_s": time.perf_counter() - written}
    files["json"] = out / "result.json"
    files["json"].write_text(json.dumps(summary, indent=2))
    return CosimRun(result, summary, out, files, error)


def _plain(value: object) -> object:
    """A start value as JSON takes it (bytes as hex)."""
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, np.generic):
        return value.item()
    return value
