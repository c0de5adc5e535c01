"""Sweep configuration: the TOML file of ``cablecam sweep``, checked up front, and its cases.

A config holds a ``[base]`` table (fixed values), then either ``[grid]`` (a list of values per
parameter: their cartesian product) or ``[random]`` (``samples``, ``seed`` and one distribution
per parameter), plus the top-level keys ``metrics`` (what the results table shows),
``check_path`` (reject a path outside the wrench-feasible workspace before running it) and
``retries`` (how often Dask re-runs a case whose task raised)::

    metrics = ["mean_error_m", "turning_point_errors_m"]

    [base]
    waypoints = [[10, 10, 5], [11.5, 10, 5]]
    durations = [1.5]
    nodes = 2
    cable_density = 0.0456

    [grid]
    psi = [0.3, 0.5]
    "platform.m" = {linspace = [20, 30, 3]}

or, for a Monte Carlo (``seed`` here is the sampler's; the same seed draws the same cases, and
more samples keep the first ones)::

    [random]
    samples = 32
    seed = 1
    "motor[*].A" = {loguniform = [5e-4, 1.2e-3]}   # also uniform, normal
    noise_seed = {integers = [0, 999]}              # the loop's own seed, under its 2nd name
    planner = {choice = ["cubic", "quintic"]}

Parameters are what the options schema declares (:mod:`cosim.loop.options`): the loop options
(``planner``, ``cable_density``, ``gust``, ``controller``, ...), the parameters of the loop's
elements by their name in the loop (``obs.psi``, ``ctrl.bandwidth``, or the bare name or alias
when unique: ``psi``, ``bandwidth``, ``dob``; a plug-in controller named in ``[base]`` brings its
own), ``speed`` (a time-scale factor: every duration is divided by it and rounded to a whole
number of communication steps), and the plant FMU's parameters by their names in its variable
table (:mod:`cosim.loop.plant_parameters`: ``platform.m``, ``cable.E``, ``motor[2].A``;
``motor[*].A`` sets all four). A plant parameter changes the plant only: the controller keeps
its nominal model, so it is a model mismatch. Values are checked against the schema (type,
range) and every case is resolved to its full options up front; its id is a hash of those, so
the same run always has the same id whatever the file that asked for it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from cosim.control.parameters import ParameterError, ParameterInfo, check_value, parameter_infos
from cosim.engine.suggest import did_you_mean
from cosim.errors import AnalysisError
from cosim.loop.options import LoopOptions, element_plan
from cosim.loop.plant_parameters import (
    check_plant_parameters,
    free_parameters,
    plant_patterns,
    plant_scalars,
    value_kind,
    value_text,
)

__all__ = ["Case", "ConfigError", "Parameter", "SweepConfig", "distribution", "grid_values",
           "known_parameters", "load_config", "metric_kinds", "parse_config",
           "read_config_file", "sampler"]

C = TypeVar("C", bound="SweepConfig")  # what read_config_file's parse returns

DISTRIBUTIONS = ("uniform", "normal", "loguniform", "integers", "choice")
GRID_FORMS = ("linspace", "logspace")
TOP_LEVEL = ("metrics", "check_path", "retries", "base", "grid", "random")
DEFAULT_METRICS = ("mean_error_m", "max_error_m", "final_error_m", "turning_point_errors_m",
                   "tension_min_N", "slack_fraction")
RESERVED_COLUMNS = ("case", "status", "wall_time_s", "error")
_DEFAULT_WORDS = ("default", "auto", "none")
_ELEMENT_KEYS = ("controller", "observer", "elements", "gust", "noise", "torque_disturbance")
_PLUGIN_KEYS = ("controller", "observer", "elements")
_SPEED = ParameterInfo(name="speed", qualified="speed", kind="float", default=1.0,
                       description="time-scale factor: every duration is divided by it",
                       unit="", bounds=(("gt", 0.0),), optional=False, choices=None, size=None,
                       aliases=(), annotation=float)


class ConfigError(AnalysisError, ValueError):
    """A sweep config that cannot be run; the message names the key and what would be right."""


@dataclass(frozen=True)
class Parameter:
    """One sweepable parameter: its name, what it sets and the values it accepts.

    Attributes
    ----------
    name : str
        As written in the config (``psi``, ``obs.psi``, ``platform.m``, ``motor[*].A``).
    target : str
        ``option`` (a loop option), ``param`` (an element parameter), ``plant`` (plant FMU
        parameters) or ``speed``.
    key : str
        The loop option, the qualified element parameter (``obs.psi``) or the plant name.
    kind : str
        The declared kind (``float``, ``int``, ``bool``, ``choice``, ``points``, ...).
    plant_names : tuple of str
        The plant scalars it sets (``motor[*].A`` sets four).
    """

    name: str
    target: str
    key: str
    kind: str
    info: ParameterInfo | None = None
    plant_names: tuple[str, ...] = ()

    def sets(self) -> set[str]:
        """What it writes (to find two that collide)."""
        if self.target == "plant":
            return {f"plant {n}" for n in self.plant_names}
        return {self.key}

    def expected(self) -> str:
        """What a valid value looks like, for error messages."""
        if self.info is not None:
            return self.info.expected()
        return value_text(self.plant_names[0])

    def coerce(self, value: Any, where: str) -> Any:
        """``value`` as the canonical JSON-friendly value the schema accepts; ConfigError naming
        ``where``."""
        try:
            if self.target == "plant":
                check_plant_parameters({n: value for n in self.plant_names})
                return value
            if self.info.optional and isinstance(value, str) \
                    and value.lower() in _DEFAULT_WORDS:
                return None
            if self.target == "speed":
                if isinstance(value, bool) or not isinstance(value, int | float) \
                        or not math.isfinite(value) or value <= 0:
                    raise ParameterError(f"{where} = {value!r} is not valid: speed takes a "
                                         "positive number")
                return float(value)
            checked = check_value(self.info, value, where)
        except ParameterError as exc:
            raise ConfigError(str(exc).replace(f"plant parameter {self.name} = ",
                                               f"{where} = ")) from None
        return _plain(checked)


def _plain(value: Any) -> Any:
    """Tuples (as the schema keeps vectors and points) as lists, for JSON and TOML alike."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def _parameters(base: dict[str, Any]) -> dict[str, Parameter]:
    """Every sweepable name for a loop whose elements ``base`` decides: loop options, element
    parameters (qualified, plus bare names and aliases that are unique), ``noise_seed`` and
    ``speed``."""
    options = parameter_infos(LoopOptions)
    out = {n: Parameter(n, "option", n, i.kind, i) for n, i in options.items()
           if n not in ("params", "plant_parameters")}
    out["noise_seed"] = Parameter("noise_seed", "option", "seed", "int", options["seed"])
    out["speed"] = Parameter("speed", "speed", "speed", "float", _SPEED)
    bare: dict[str, list[Parameter]] = {}
    for slot, _, cls, owned in element_plan(base):
        for name, info in parameter_infos(cls.Parameters, owner=slot).items():
            if name in owned:
                continue
            for key in (name, *info.aliases):
                p = Parameter(f"{slot}.{key}", "param", info.qualified, info.kind, info)
                out[p.name] = p
                bare.setdefault(key, []).append(p)
    for key, ps in bare.items():
        if len(ps) == 1 and key not in out:
            out[key] = Parameter(key, "param", ps[0].key, ps[0].kind, ps[0].info)
    return out


def known_parameters(base: dict[str, Any] | None = None) -> list[str]:
    """Names a config may sweep: loop options, element parameters, ``speed`` and the plant
    parameter patterns."""
    return [*_parameters(base or {}), *plant_patterns()]


def parameter(name: str, where: str, base: dict[str, Any] | None = None) -> Parameter:
    """The :class:`Parameter` called ``name`` in the loop of ``base``; ConfigError listing the
    known names."""
    known = _parameters(base or {})
    if name in known:
        return known[name]
    try:
        matched = tuple(plant_scalars(name))
    except ParameterError as exc:  # one a loop option pins
        raise ConfigError(f"{where}: {str(exc).removeprefix('plant parameter ')}") from None
    if matched:
        return Parameter(name, "plant", name, value_kind(matched[0]), plant_names=matched)
    names = list(dict.fromkeys([*known, *free_parameters(), *plant_patterns()]))
    raise ConfigError(
        f"{where}: unknown parameter {name!r}{did_you_mean(name, names)} Known: loop options "
        f"and element parameters {', '.join(n for n in known if n not in ('speed', 'noise_seed'))}"
        "; noise_seed (= seed, the name to use in [random]); speed (a time-scale factor on the "
        f"durations); plant parameters {', '.join(plant_patterns())} (* = every index, or give "
        "one, e.g. motor[1].A; quote dotted names in TOML: \"platform.m\" = 30)")


@lru_cache(maxsize=1)
def metric_kinds() -> dict[str, str]:
    """The keys of :func:`analysis.study.metrics.loop_metrics` and whether each is a ``scalar`` or a
    ``list`` (asked of ``loop_metrics`` itself on a blank record of the real loop's names)."""
    from analysis.study.metrics import loop_metrics
    from cosim.loop.assembly import LoopRun, build_closed_loop

    opts = LoopOptions(nodes=0, cable_density=0.0456)
    loop = build_closed_loop(opts)
    record = loop.record
    loop.close()
    blank = np.zeros(3, dtype=[("time", float)] + [(n, float) for n in record])
    blank["time"] = [0.0, 1e-3, 2e-3]
    with np.errstate(all="ignore"):
        metrics = loop_metrics(LoopRun(opts, blank, 0.0))
    return {k: "list" if isinstance(v, list) else "scalar" for k, v in metrics.items()}


@dataclass(frozen=True)
class Case:
    """One run of a sweep.

    Attributes
    ----------
    id : str
        12 hex digits of the SHA-256 of ``options``: the same run has the same id.
    parameters : dict
        The swept parameters' values (name as in the config -> value).
    options : dict
        The full :class:`LoopOptions` (``LoopOptions.as_dict()`` form).
    """

    id: str
    parameters: dict
    options: dict

    def loop_options(self) -> LoopOptions:
        """The :class:`LoopOptions` of this case."""
        return LoopOptions(**self.options)


def case_id(options: dict) -> str:
    """Stable id of a run: a hash of its canonical JSON options."""
    text = json.dumps(options, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class Distribution:
    """A distribution of one parameter in ``[random]``."""

    parameter: Parameter
    name: str
    args: tuple

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (before coercion)."""
        if self.name == "uniform":
            return float(rng.uniform(*self.args))
        if self.name == "normal":
            return float(rng.normal(*self.args))
        if self.name == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]))))
        if self.name == "integers":
            return int(rng.integers(self.args[0], self.args[1] + 1))
        return self.args[int(rng.integers(len(self.args)))]


@dataclass
class SweepConfig:
    """A checked sweep config; :meth:`cases` lists its runs."""

    mode: str
    base: dict[str, Any]
    specs: dict[str, Parameter] = field(default_factory=dict)
    axes: dict[str, list] = field(default_factory=dict)
    distributions: dict[str, Distribution] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    metrics: list[str] = field(default_factory=lambda: list(DEFAULT_METRICS))
    check_path: bool = True
    retries: int = 2
    source: str = ""

    @property
    def parameters(self) -> list[str]:
        """The swept parameters, in the order of the config."""
        return list(self.axes) if self.mode == "grid" else list(self.distributions)

    def metric_columns(self) -> list[tuple[str, str, int | None]]:
        """``(column, metric key, 1-based index or None)`` per tabulated metric."""
        out = []
        for m in self.metrics:
            key, idx = _split_index(m)
            out.append((m, key, idx))
        return out

    def resolve(self, point: dict[str, Any], where: str) -> dict:
        """The full options of the case ``point`` (``LoopOptions.as_dict()``); ConfigError
        naming ``where``."""
        return _resolve(self.specs, self.base, point, where)

    def cases(self) -> list[Case]:
        """Every run, resolved and checked, without duplicates (first occurrence kept)."""
        if self.mode == "grid":
            names = list(self.axes)
            points = [dict(zip(names, combo, strict=True))
                      for combo in itertools.product(*self.axes.values())]
            where = "grid"
        else:
            rng = np.random.default_rng(self.seed)
            points = []
            # Sample by sample, parameter by parameter: raising `samples` keeps the first ones.
            for n in range(self.samples):
                point = {}
                for name, dist in self.distributions.items():
                    point[name] = dist.parameter.coerce(
                        dist.draw(rng), f"random draw {n + 1} of {name}")
                points.append(point)
            where = "random"
        cases: dict[str, Case] = {}
        for n, point in enumerate(points):
            options = self.resolve(point, f"{where} case {n + 1} ({_brief(point)})")
            cid = case_id(options)
            cases.setdefault(cid, Case(cid, point, options))
        return list(cases.values())


def _brief(point: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in point.items())


def _split_index(metric: str) -> tuple[str, int | None]:
    m = re.fullmatch(r"(.+)\[(\d+)\]", metric)
    return (m.group(1), int(m.group(2))) if m else (metric, None)


def _resolve(specs: dict[str, Parameter], base: dict[str, Any], point: dict[str, Any],
             where: str) -> dict:
    """The full options (``LoopOptions.as_dict()``) of ``base`` updated by ``point``."""
    data: dict[str, Any] = {}
    params: dict[str, Any] = {}
    plant: dict[str, Any] = {}
    speed = 1.0
    for name, value in [*base.items(), *point.items()]:
        p = specs[name]
        if p.target == "speed":
            speed = value
        elif p.target == "plant":
            plant[name] = value
        elif p.target == "param":
            params[p.key] = value
        else:
            data[p.key] = value
    if plant:
        data["plant_parameters"] = plant
    try:
        opts = LoopOptions(**data, params=params)
        if speed != 1.0:
            # Each edge a whole number of communication steps (the master runs whole steps
            # only): the factor is met to within half a step per edge.
            steps = np.maximum(np.round(np.asarray(opts.durations, dtype=float) / speed
                                        / opts.step), 1.0)
            opts = opts.replace(durations=np.round(steps * opts.step, 12).tolist())
    except ParameterError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return opts.as_dict()


def _is_parameter(name: str, base: dict[str, Any]) -> bool:
    try:
        parameter(name, "", base)
    except ConfigError:
        return False
    return True


def _flatten(table: dict, base: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables -> dotted names (``platform.m = 30`` and ``obs.psi = 0.3`` parse as
    nested tables); the value of a name that is a parameter stays whole (a distribution, a
    linspace)."""
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value and not _is_parameter(name, base):
            out.update(_flatten(value, base, name + "."))
        else:
            out[name] = value
    return out


def _number_list(value: Any, length: int, where: str, what: str) -> list[float]:
    ok = (isinstance(value, list) and len(value) == length
          and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                  for v in value))
    if not ok:
        raise ConfigError(f"{where} = {value!r}: give {what}")
    return [float(v) for v in value]


def grid_values(name: str, raw: Any, p: Parameter) -> list:
    """The checked values of ``[grid] name = raw`` (a list, a linspace or a logspace) for the
    parameter ``p``; ConfigError naming ``grid.name``."""
    where = f"grid.{name}"
    if isinstance(raw, dict):
        (form, args), = raw.items()
        if form not in GRID_FORMS or len(raw) != 1:
            raise ConfigError(f"{where} = {raw!r}: a grid is a list of values or one of "
                              f"{{linspace = [a, b, n]}}, {{logspace = [a, b, n]}}")
        a, b, n = _number_list(args, 3, where, f"{{{form} = [a, b, n]}} with numbers a, b and "
                               "a count n >= 1")
        if n < 1 or n != int(n):
            raise ConfigError(f"{where}: the count n of {form} must be a whole number >= 1")
        if p.kind not in ("float",):
            raise ConfigError(f"{where}: {form} makes numbers; {p.name} takes {p.expected()} "
                              "(list the values instead)")
        if form == "logspace" and (a <= 0 or b <= 0):
            raise ConfigError(f"{where}: logspace needs positive ends, got {a:g} and {b:g}")
        values = (np.linspace(a, b, int(n)) if form == "linspace"
                  else np.geomspace(a, b, int(n))).tolist()
    elif isinstance(raw, list):
        values = raw
    else:
        raise ConfigError(f"{where} = {raw!r}: a grid parameter takes a list of values (or "
                          "{linspace = [a, b, n]}); put a fixed value in [base]")
    if not values:
        raise ConfigError(f"{where} is empty: give at least one value ({p.expected()})")
    out = [p.coerce(v, f"{where}[{i + 1}]") for i, v in enumerate(values)]
    for i, v in enumerate(out):
        if v in out[:i]:
            raise ConfigError(f"{where} lists {v!r} twice; give each value once")
    return out


def distribution(name: str, raw: Any, p: Parameter) -> Distribution:
    """The checked distribution of ``[random] name = raw`` for the parameter ``p``;
    ConfigError naming ``random.name``."""
    where = f"random.{name}"
    if not (isinstance(raw, dict) and len(raw) == 1 and next(iter(raw)) in DISTRIBUTIONS):
        raise ConfigError(f"{where} = {raw!r}: give one distribution, e.g. {{uniform = [a, b]}};"
                          f" known: {', '.join(DISTRIBUTIONS)}")
    (kind, args), = raw.items()
    numeric = {"uniform", "normal", "loguniform"}
    if kind in numeric and p.kind != "float":
        raise ConfigError(f"{where}: {kind} draws real numbers but {p.name} takes "
                          f"{p.expected()}; use {'integers' if p.kind == 'int' else 'choice'}")
    if kind == "integers" and p.kind != "int":
        raise ConfigError(f"{where}: integers draws whole numbers but {p.name} takes "
                          f"{p.expected()}")
    if kind == "uniform":
        a, b = _number_list(args, 2, where, "{uniform = [a, b]} with numbers a < b")
        if not a < b:
            raise ConfigError(f"{where}: uniform needs a < b, got [{a:g}, {b:g}]")
        return Distribution(p, kind, (a, b))
    if kind == "normal":
        mu, sigma = _number_list(args, 2, where, "{normal = [mean, sigma]} with sigma >= 0")
        if sigma < 0:
            raise ConfigError(f"{where}: normal needs sigma >= 0, got {sigma:g}")
        return Distribution(p, kind, (mu, sigma))
    if kind == "loguniform":
        a, b = _number_list(args, 2, where, "{loguniform = [a, b]} with 0 < a < b")
        if not 0 < a < b:
            raise ConfigError(f"{where}: loguniform needs 0 < a < b, got [{a:g}, {b:g}]")
        return Distribution(p, kind, (a, b))
    if kind == "integers":
        ok = (isinstance(args, list) and len(args) == 2
              and all(isinstance(v, int) and not isinstance(v, bool) for v in args))
        if not ok or args[0] > args[1]:
            raise ConfigError(f"{where} = {raw!r}: give {{integers = [low, high]}} with whole "
                              "numbers low <= high (both included)")
        for v in args:
            p.coerce(v, where)
        return Distribution(p, kind, (int(args[0]), int(args[1])))
    if not isinstance(args, list) or not args:
        raise ConfigError(f"{where}: choice needs a non-empty list of values ({p.expected()})")
    return Distribution(p, kind, tuple(p.coerce(v, f"{where}.choice[{i + 1}]")
                                       for i, v in enumerate(args)))


def _metrics(raw: Any) -> list[str]:
    kinds = {k: v for k, v in metric_kinds().items() if k not in RESERVED_COLUMNS}
    if not (isinstance(raw, list) and raw and all(isinstance(m, str) for m in raw)):
        raise ConfigError(f"metrics = {raw!r}: give a non-empty list of metric names, e.g. "
                          f"{list(DEFAULT_METRICS[:2])}; known: {', '.join(kinds)}")
    for m in raw:
        key, idx = _split_index(m)
        if key in RESERVED_COLUMNS:
            raise ConfigError(f"metrics: {m!r} is always a column of results.csv; leave it out")
        if key not in kinds:
            hint = did_you_mean(key, kinds, template=" (did you mean {}?)")
            raise ConfigError(f"metrics: unknown metric {m!r}{hint}; known: {', '.join(kinds)}"
                              " (a list metric takes an index too, e.g. "
                              "turning_point_errors_m[1])")
        if idx is not None and (kinds[key] != "list" or idx < 1):
            raise ConfigError(f"metrics: {m!r}: only list metrics take an index, from 1 (list "
                              f"metrics: {', '.join(k for k, v in kinds.items() if v == 'list')})")
    if len(set(raw)) != len(raw):
        raise ConfigError(f"metrics = {raw!r} names a metric twice")
    return list(raw)


def sampler(table: dict) -> tuple[int, int]:
    """``samples`` and ``seed`` taken out of a ``[random]`` table, checked; ConfigError."""
    samples, seed = table.pop("samples", None), table.pop("seed", None)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"random.samples = {samples!r}: give the number of samples, a "
                          "whole number >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"random.seed = {seed!r}: give a whole number >= 0 (the same "
                          "seed draws the same cases)")
    return samples, seed


def _anchored(value: Any, folder: Path) -> Any:
    """``value`` with a plug-in named by a relative file path (``file.py:Class``) made absolute
    against ``folder``, so that a worker in another working folder loads the same file."""
    if isinstance(value, list):
        return [_anchored(v, folder) for v in value]
    if not isinstance(value, str):
        return value
    module, colon, name = value.rpartition(":")
    if colon and module.endswith(".py") and not Path(module).is_absolute():
        return f"{(folder / module).resolve()}:{name}"
    return value


def parse_config(data: dict, source: str = "", folder: Path | None = None) -> SweepConfig:
    """Check a parsed TOML config and return it as a :class:`SweepConfig`.

    ``folder``: where relative plug-in files (``controller = "file.py:Class"``, in ``[base]``
    or swept) are found, the config file's folder; None: the working folder.

    Raises
    ------
    ConfigError
        Naming the key that is wrong and what would be right.
    """
    unknown = [k for k in data if k not in TOP_LEVEL]
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {', '.join(map(repr, unknown))}; a sweep "
                          f"config has {', '.join(TOP_LEVEL)} (tables [base] and [grid] or "
                          "[random]; top-level keys before the first table)")
    for key in ("base", "grid", "random"):
        if key in data and not isinstance(data[key], dict):
            raise ConfigError(f"{key} must be a table ([{key}]), got {data[key]!r}")
    if ("grid" in data) == ("random" in data):
        raise ConfigError("give exactly one of [grid] (lists of values: their cartesian "
                          "product) or [random] (samples, seed and a distribution per "
                          "parameter)")
    folder = Path.cwd() if folder is None else Path(folder)
    raw_base = {k: _anchored(v, folder) if k in _PLUGIN_KEYS else v
                for k, v in data.get("base", {}).items()}
    plant = raw_base.pop("plant_parameters", {})
    if not isinstance(plant, dict):
        raise ConfigError(f"base.plant_parameters = {plant!r}: give a table of plant "
                          "parameters, or name them directly in [base] (\"platform.m\" = 30)")
    loop = {k: raw_base[k] for k in _ELEMENT_KEYS if k in raw_base}  # decides the elements
    try:
        element_plan(loop)
    except ValueError as exc:
        raise ConfigError(f"[base]: {exc}") from None
    flat_base = {**_flatten(raw_base, loop), **_flatten(plant, loop)}
    specs = {name: parameter(name, f"base.{name}", loop) for name in flat_base}
    base = {name: specs[name].coerce(v, f"base.{name}") for name, v in flat_base.items()}
    cfg = SweepConfig(mode="grid" if "grid" in data else "random", base=base, specs=specs,
                      source=source)
    if "metrics" in data:
        cfg.metrics = _metrics(data["metrics"])
    check = data.get("check_path", True)
    if not isinstance(check, bool):
        raise ConfigError(f"check_path = {check!r}: give true or false")
    cfg.check_path = check
    retries = data.get("retries", 2)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"retries = {retries!r}: give a whole number >= 0")
    cfg.retries = retries
    if cfg.mode == "grid":
        axes = {k: _anchored(v, folder) if k in _PLUGIN_KEYS else v
                for k, v in _flatten(data["grid"], loop).items()}
        if not axes:
            raise ConfigError("[grid] is empty: give at least one parameter with a list of "
                              "values, e.g. psi = [0.3, 0.5]")
        for name, raw in axes.items():
            specs[name] = parameter(name, f"grid.{name}", loop)
            cfg.axes[name] = grid_values(name, raw, specs[name])
    else:
        table = dict(data["random"])
        if isinstance(table.get("seed"), dict):
            raise ConfigError("random.seed is the sampler's seed (a whole number); draw the "
                              "loop's noise seed as noise_seed = {integers = [0, 999]}")
        cfg.samples, cfg.seed = sampler(table)
        dists = _flatten(table, loop)
        if not dists:
            raise ConfigError("[random] has no parameter: give at least one, e.g. "
                              "psi = {uniform = [0.2, 0.6]}")
        for name, raw in dists.items():
            specs[name] = parameter(name, f"random.{name}", loop)
            cfg.distributions[name] = distribution(name, raw, specs[name])
    both = [n for n in cfg.parameters if n in cfg.base]
    if both:
        raise ConfigError(f"{', '.join(both)} in both [base] and [{cfg.mode}]; keep each "
                          "parameter in one of them")
    for table, names in (("base", list(cfg.base)), (cfg.mode, cfg.parameters)):
        seen: dict[str, str] = {}
        for name in names:
            for target in specs[name].sets():
                if target in seen:
                    raise ConfigError(f"[{table}]: {seen[target]} and {name} both set "
                                      f"{target.removeprefix('plant ')}; keep one")
                seen[target] = name
    clash = [m for m in cfg.metrics if m in cfg.parameters]
    if clash:
        raise ConfigError(f"metrics {clash} are also swept parameters (one column each): leave "
                          "them out of metrics")
    cfg.cases()  # resolve every case now: a bad combination is an error before any run
    return cfg


def load_config(path: str | Path) -> SweepConfig:
    """Read and check a sweep config file (see the module docstring)."""
    return read_config_file(path, lambda data, text: parse_config(
        data, source=text, folder=Path(path).resolve().parent))


def read_config_file(path: str | Path, parse: Callable[[dict, str], C]) -> C:
    """``parse(data, text)`` of the sweep config file ``path`` (its TOML and its text); every
    ConfigError names the file (missing, unreadable, not TOML, or what ``parse`` refuses)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"sweep config {path} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"sweep config {path} cannot be read: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"sweep config {path} is not valid TOML: {exc}") from None
    try:
        return parse(data, text)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
