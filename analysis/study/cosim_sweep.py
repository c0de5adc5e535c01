"""Parameter studies of any system of FMUs: the config of ``cablecam cosim sweep`` and its case
runner, on the runner of ``cablecam sweep`` (:func:`analysis.study.sweep.run_sweep`: Dask or
serial, resumable, a failing case a ``failed`` row).

A config names the system, how to run it, the metrics and the swept ``slave.variable``
parameters and inputs (quote dotted names in TOML)::

    system = "pair.ssp"                 # or ["a.fmu", "b.fmu"]; relative to this file
    # connections = "connections.toml"  # for FMU files: a connection file, and/or
    # connect = ["a.y=b.u"]
    # interface = "auto"                # cs | me
    stop = 2.0                          # default: the system's default experiment
    step = 0.1
    # algorithm = "jacobi"              # default: the system's, else gauss-seidel
    # rates = {slow = 2}

    [metrics]                           # expressions (analysis.study.cosim_metrics)
    x_final = "final(source.x)"
    gap_rms = "rms(ft.Float64_continuous_output - source.x)"

    [base]
    "source.k" = 1.0

    [grid]                              # or [random] with samples, seed and distributions
    "ft.Float64_continuous_input" = [0.0, 1.0]
    "source.k" = {linspace = [0.5, 2.0, 4]}

Grid forms, distributions and the checks are those of ``cablecam sweep``
(:mod:`analysis.study.sweep_config`); every name is checked against the loaded system (it
exists, is a parameter or an input, the value fits its type) and every metric against what can
be recorded, before any case runs. A case's id hashes its full run (system files, times,
values, metrics).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from analysis.study.cosim_metrics import MetricError, parse_metric
from analysis.study.cosim_run import RunPlan, plan_master, plan_run, record_names
from analysis.study.sweep import case_record
from analysis.study.sweep_config import (
    DISTRIBUTIONS,
    GRID_FORMS,
    Case,
    ConfigError,
    SweepConfig,
    distribution,
    grid_values,
    read_config_file,
    sampler,
)
from cosim.engine.connection_file import parse_connection
from cosim.engine.loading import SystemFileError, coerce_value, load_system
from cosim.engine.master import SimulationError
from cosim.engine.slave import Port
from cosim.engine.system import System

__all__ = ["CosimSweepConfig", "VariableParameter", "load_cosim_config", "parse_cosim_config",
           "run_cosim_case"]

TOP_LEVEL = ("system", "connections", "connect", "interface", "stop", "step", "algorithm",
             "rates", "metrics", "retries", "base", "grid", "random")
_KINDS = {"Real": "float", "Integer": "int", "Boolean": "bool", "String": "str"}
_SETTABLE = ("parameter", "input")
_FORMS = (*GRID_FORMS, *DISTRIBUTIONS)  # a table that is a value, not a level of names


@dataclass(frozen=True)
class VariableParameter:
    """A swept ``slave.variable``: what :mod:`analysis.study.sweep_config`'s grid and
    distribution checks ask of a parameter (``name``, ``kind``, ``info``, ``expected``,
    ``coerce``, ``sets``)."""

    name: str
    port: Port
    info: None = None

    @property
    def kind(self) -> str:
        """The value's kind from the port's type: ``float``, ``int``, ``bool``, ``str`` (else
        the type's own name)."""
        return _KINDS.get(self.port.type, self.port.type)

    @property
    def key(self) -> str:
        """The name the sweep's tables use: the ``slave.variable`` itself."""
        return self.name

    def sets(self) -> set[str]:
        """The names this parameter sets: its own."""
        return {self.name}

    def expected(self) -> str:
        """What a value must be, for an error message (``a number in m``)."""
        unit = f" in {self.port.unit}" if self.port.unit else ""
        return {"float": f"a number{unit}", "int": "a whole number",
                "bool": "true or false", "str": "text"}.get(self.kind, self.kind)

    def coerce(self, value: Any, where: str) -> Any:
        """``value`` as the port's type; :class:`ConfigError` naming ``where`` when it is not
        one."""
        try:
            return coerce_value(self.port, value, where)
        except SystemFileError as exc:
            raise ConfigError(str(exc)) from None


@dataclass
class CosimSweepConfig(SweepConfig):
    """A checked ``cosim sweep`` config; :meth:`cases` lists its runs (ids from the sweep
    runner's hash of the full run)."""

    run: dict = field(default_factory=dict)
    metric_texts: dict[str, str] = field(default_factory=dict)

    def resolve(self, point: dict[str, Any], where: str) -> dict:
        """The full run of one case: the system, the plan, every value, the metrics."""
        return {**self.run, "set": {**self.base, **point}, "metrics": self.metric_texts}

    def metric_columns(self) -> list[tuple[str, str, int | None]]:
        """One column per metric, named as in ``[metrics]`` (no list metrics here)."""
        return [(m, m, None) for m in self.metrics]

    def prepare(self) -> None:
        """Before the first case: import what a case runs (forked workers inherit it)."""
        import importlib

        for module in ("fmpy.fmi2", "fmpy.fmi3", "analysis.study.cosim_metrics"):
            importlib.import_module(module)


def _flatten(table: dict, system: System, prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables -> ``slave.variable`` names; a table that is a variable's value (a
    linspace, a distribution) stays whole."""
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        form = isinstance(value, dict) and len(value) == 1 and next(iter(value)) in _FORMS
        if isinstance(value, dict) and value and not form and not _known(system, name):
            out.update(_flatten(value, system, name + "."))
        else:
            out[name] = value
    return out


def _known(system: System, name: str) -> bool:
    try:
        system.resolve(name)
    except KeyError:
        return False
    return True


def _parameter(system: System, name: str, where: str) -> VariableParameter:
    try:
        _, port = system.resolve(name)
    except KeyError as exc:
        raise ConfigError(f"{where}: {exc.args[0]}") from None
    if port.causality not in _SETTABLE:
        raise ConfigError(f"{where}: {name} is {port.causality}; only parameters and inputs "
                          "can be swept")
    return VariableParameter(name, port)


def _paths(value: Any, base_dir: Path, key: str) -> list[str]:
    items = [value] if isinstance(value, str) else value
    if not (isinstance(items, list) and items and all(isinstance(v, str) for v in items)):
        raise ConfigError(f"{key} = {value!r}: give a file name or a list of .fmu file names")
    return [str((base_dir / v).resolve()) for v in items]


def parse_cosim_config(data: dict, base_dir: str | Path = ".",
                       source: str = "") -> CosimSweepConfig:
    """Check a parsed ``cosim sweep`` config (files relative to ``base_dir``) against its
    system and return it; ConfigError naming the key that is wrong."""
    base_dir = Path(base_dir)
    unknown = [k for k in data if k not in TOP_LEVEL]
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {', '.join(map(repr, unknown))}; a cosim "
                          f"sweep config has {', '.join(TOP_LEVEL)}")
    if "system" not in data:
        raise ConfigError("system = ...: name the .ssp, .ssd, OSP .xml or .fmu file(s) to run")
    if ("grid" in data) == ("random" in data):
        raise ConfigError("give exactly one of [grid] (lists of values: their cartesian "
                          "product) or [random] (samples, seed and a distribution per "
                          "parameter)")
    for key in ("base", "grid", "random", "metrics"):
        if key in data and not isinstance(data[key], dict):
            raise ConfigError(f"{key} must be a table ([{key}]), got {data[key]!r}")
    raw_metrics = data.get("metrics") or {}
    if not raw_metrics:
        raise ConfigError("[metrics] is empty: give at least one, e.g. x_final = "
                          "\"final(slave.x)\"")
    system = _paths(data["system"], base_dir, "system")
    conn_file = (None if data.get("connections") is None
                 else _paths(data["connections"], base_dir, "connections")[0])
    connect = data.get("connect", [])
    if not (isinstance(connect, list) and all(isinstance(c, str) for c in connect)):
        raise ConfigError(f"connect = {connect!r}: give a list of \"a.y=b.u\"")
    try:
        pairs = [parse_connection(c, "connect") for c in connect]
        loaded = load_system(system, connections=pairs, connection_file=conn_file,
                             interface=data.get("interface", "auto"))
    except (SystemFileError, ValueError) as exc:
        raise ConfigError(f"system: {exc}") from None
    try:
        metrics = {}
        for name, text in raw_metrics.items():
            try:
                metrics[name] = parse_metric(name, text)
                record_names(loaded.system, metrics[name].variables)
            except (MetricError, SystemFileError) as exc:
                raise ConfigError(f"metrics.{name}: {exc}") from None
        record = list(dict.fromkeys(v for m in metrics.values() for v in m.variables))
        try:
            plan = plan_run(loaded, stop=data.get("stop"), step=data.get("step"),
                            algorithm=data.get("algorithm"), rates=data.get("rates"),
                            record=record_names(loaded.system, record) if record else
                            "outputs")
            plan_master(loaded, plan)  # an algebraic loop, a bad rate: before any case
        except (SystemFileError, ValueError, TypeError, KeyError) as exc:
            raise ConfigError(f"run: {exc.args[0] if isinstance(exc, KeyError) else exc}"
                              ) from None
        run = {"system": system, "connection_file": conn_file,
               "connect": [list(p) for p in pairs], "interface": data.get("interface", "auto"),
               "plan": {"start": plan.start, "stop": plan.stop, "step": plan.step,
                        "algorithm": plan.algorithm, "rates": plan.rates,
                        "record": plan.record,
                        "stop_time_defined": plan.stop_time_defined}}
        flat_base = _flatten(data.get("base", {}), loaded.system)
        specs = {n: _parameter(loaded.system, n, f"base.{n}") for n in flat_base}
        base = {n: specs[n].coerce(v, f"base.{n}") for n, v in flat_base.items()}
        retries = data.get("retries", 2)
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ConfigError(f"retries = {retries!r}: give a whole number >= 0")
        cfg = CosimSweepConfig(mode="grid" if "grid" in data else "random", base=base,
                               specs=specs, metrics=list(metrics), check_path=False,
                               retries=retries, source=source, run=run,
                               metric_texts={n: m.text for n, m in metrics.items()})
        if cfg.mode == "grid":
            axes = _flatten(data["grid"], loaded.system)
            if not axes:
                raise ConfigError("[grid] is empty: give at least one slave.variable with a "
                                  "list of values")
            for name, raw in axes.items():
                specs[name] = _parameter(loaded.system, name, f"grid.{name}")
                cfg.axes[name] = grid_values(name, raw, specs[name])
        else:
            table = dict(data["random"])
            cfg.samples, cfg.seed = sampler(table)
            dists = _flatten(table, loaded.system)
            if not dists:
                raise ConfigError("[random] has no parameter: give at least one, e.g. "
                                  "\"ball.e\" = {uniform = [0.5, 0.9]}")
            for name, raw in dists.items():
                specs[name] = _parameter(loaded.system, name, f"random.{name}")
                cfg.distributions[name] = distribution(name, raw, specs[name])
    finally:
        loaded.close()
    both = [n for n in cfg.parameters if n in cfg.base]
    if both:
        raise ConfigError(f"{', '.join(both)} in both [base] and [{cfg.mode}]; keep each "
                          "parameter in one of them")
    clash = [m for m in cfg.metrics if m in cfg.parameters]
    if clash:
        raise ConfigError(f"metrics {clash} have the names of swept parameters (one column "
                          "each): rename them")
    cfg.cases()  # every case resolved now: a bad value is an error before any run
    return cfg


def load_cosim_config(path: str | Path) -> CosimSweepConfig:
    """Read and check a ``cosim sweep`` config file (see the module docstring)."""
    path = Path(path)
    return read_config_file(
        path, lambda data, text: parse_cosim_config(data, path.parent, source=text))


def run_cosim_case(case: Case, check_path: bool = True) -> dict:
    """Run one case of a ``cosim sweep`` (in a Dask worker or here); never raises.

    Returns the sweep runner's record: ``metrics`` by name (those of a run that failed
    part-way too, from what it recorded; None where they cannot be computed), ``error``.
    ``check_path`` is the closed loop's and means nothing here.
    """
    started = time.perf_counter()
    metrics, error = None, None
    try:
        o = case.options
        loaded = load_system(o["system"], connections=[tuple(p) for p in o["connect"]],
                             connection_file=o["connection_file"], parameters=o["set"],
                             interface=o["interface"])
        try:
            plan = RunPlan(**o["plan"])
            try:
                result = plan.master(loaded.system).run(plan.stop, record=plan.record,
                                                        start_time=plan.start)
            except SimulationError as exc:
                result, error = exc.result, f"{type(exc).__name__}: {exc}"
        finally:
            loaded.close()
        metrics = {}
        for name, text in o["metrics"].items():
            try:
                metrics[name] = parse_metric(name, text).evaluate(result)
            except (MetricError, ValueError, IndexError) as exc:
                if error is None:
                    raise
                metrics[name] = None
                error += f" (metric {name}: {exc})"
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
    return case_record(case, error, metrics, time.perf_counter() - started)
