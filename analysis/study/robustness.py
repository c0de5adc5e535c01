"""A controller judged on plants that are not its model: the loop's controller and observer
kept nominal, the plant changed one parameter at a time and all together, on several paths.

The named set (:data:`MISMATCHES`, each at its full size): platform mass +-20 % (a payload
the model does not know), cable density +-10 %, cable modulus -20 %, rotor inertia x1.5, pulley
1 moved 5 cm along x (a mast surveyed 5 cm off), the plant's cables at 30 nodes against the
model's 10, and 0.3 N m of Coulomb drive friction; and all of them at half size together
(:data:`TOGETHER`: mass and density one way, the lighter). The changes go to the plant only
(``LoopOptions.plant_parameters``): the controller's model stays Table 1 with the loop's cable
density, and it sees only what a real one measures. Each change is relative to the model's
value, which is the plant's by the loop options alone (``platform.m`` 1.2 x the table's 25 kg,
``cable.rho`` 1.1 x the loop's ``cable_density``). Plant parameters the loop gives
(``--set``) are every case's base; a mismatch of the same parameter replaces its value.

:data:`LIMITS` are what a mismatched run must hold: its mean and largest error per cable
density, never slack, tensions and torques within the drives' limits.

Each case runs in a process of its own (:func:`analysis.study.isolated.run_isolated`): a case
that raises or takes its process down is a failed row and the study goes on.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from analysis.study.isolated import run_isolated
from analysis.study.metrics import loop_metrics
from analysis.study.run import check_path
from cosim.control.parameters import ParameterError
from cosim.engine.fmu_cache import model_description
from cosim.engine.suggest import did_you_mean
from cosim.loop.assembly import run_closed_loop
from cosim.loop.options import LoopOptions
from cosim.loop.plant_parameters import PLANT_PINNED, plant_owner, plant_scalars
from fmus import plant_fmu
from fmus.table import load_table

__all__ = ["ALL", "ALL_AT_HALF", "LIMITS", "LOOP_PATH", "MISMATCHES", "PATHS", "SIZES",
           "TOGETHER", "Case", "Mismatch", "case_index", "limits_for", "plant_change", "report",
           "robustness_cases", "row", "run_case", "run_cases", "run_robustness", "verdict"]

_TABLE = load_table().by_name()


def _nominal(opts: LoopOptions, name: str) -> float:
    """The model's value of plant parameter ``name`` (``motor[*].A``: its first index): the
    loop option that sets it in plant and model alike, else the variable table's start."""
    scalar = plant_scalars(name)[0]
    option = plant_owner(scalar)
    if option is not None and option not in PLANT_PINNED:
        return float(getattr(opts, option))
    return float(_TABLE[scalar].start)


@dataclass(frozen=True)
class Mismatch:
    """One plant parameter off its model: ``change(opts, size)`` gives the plant parameters at
    ``size`` (1 = the named set's size, 0.5 = half of it)."""

    name: str
    label: str
    change: Callable[[LoopOptions, float], dict[str, Any]]
    unit: str
    full: float
    """the change at size 1, in ``unit`` (for the figure's axis)"""


def _scaled(name: str, fraction: float) -> Callable[[LoopOptions, float], dict[str, Any]]:
    """The plant's ``name`` at (1 + fraction x size) times the model's."""
    def change(opts: LoopOptions, size: float) -> dict[str, Any]:
        return {name: _nominal(opts, name) * (1.0 + fraction * size)}
    return change


def _shifted(name: str, offset: float) -> Callable[[LoopOptions, float], dict[str, Any]]:
    """The plant's ``name`` at the model's + offset x size."""
    def change(opts: LoopOptions, size: float) -> dict[str, Any]:
        return {name: _nominal(opts, name) + offset * size}
    return change


def _nodes(opts: LoopOptions, size: float) -> dict[str, Any]:
    # the model's chains have the controller's 10 nodes; the plant's go from the loop's to 30
    return {"N_nodes": round(opts.nodes + (30 - opts.nodes) * size)}


MISMATCHES: dict[str, Mismatch] = {m.name: m for m in (
    Mismatch("mass+20%", "platform mass", _scaled("platform.m", 0.2), "%", 20.0),
    Mismatch("mass-20%", "platform mass", _scaled("platform.m", -0.2), "%", -20.0),
    Mismatch("rho+10%", "cable density", _scaled("cable.rho", 0.1), "%", 10.0),
    Mismatch("rho-10%", "cable density", _scaled("cable.rho", -0.1), "%", -10.0),
    Mismatch("E-20%", "cable modulus", _scaled("cable.E", -0.2), "%", -20.0),
    Mismatch("inertia x1.5", "rotor inertia", _scaled("motor[*].A", 0.5), "%", 50.0),
    Mismatch("pulley 5 cm", "pulley 1 position", _shifted("pulley[1].r[1]", 0.05), "cm", 5.0),
    Mismatch("30 nodes", "plant nodes", _nodes, "nodes", 20.0),
    Mismatch("friction 0.3 N m", "drive friction", _shifted("motor[*].tau_coulomb", 0.3),
             "N m", 0.3),
)}
"""The named set, each at its full size."""

TOGETHER = ("mass-20%", "rho-10%", "E-20%", "inertia x1.5", "pulley 5 cm", "30 nodes",
            "friction 0.3 N m")
"""The mismatches of the combined case: one direction per parameter (a plant cannot be heavier
and lighter at once). The lighter one: without identification, -20 % mass and -10 % density
cost more than +20 % and +10 % (the figures are in docs/control-defaults.md)."""

ALL = "all"
ALL_AT_HALF = "all at half size"
ALL_SIZE = 0.5
"""The size of every mismatch in the combined case of the named set."""

SIZES = (0.25, 0.5, 1.0)
"""Default sizes of the error-against-size sweep (1: the named set itself)."""

PATHS: dict[str, tuple[tuple[tuple[float, float, float], ...], tuple[float, ...]]] = {
    "paper": (LoopOptions.model_fields["waypoints"].default,
              LoopOptions.model_fields["durations"].default),
    "low wide": (((20.0, 8.0, 6.0), (32.0, 20.0, 12.0), (12.0, 24.0, 8.0), (20.0, 8.0, 6.0)),
                 (8.0, 6.0, 6.0)),
    "high": (((15.0, 15.0, 10.0), (28.0, 10.0, 6.0), (25.0, 24.0, 4.0), (15.0, 15.0, 10.0)),
             (7.0, 7.0, 6.0)),
}
"""Triangles (waypoints, durations) the set runs on: the paper's and two others."""

LOOP_PATH = "loop"
"""The path name of the loop's own waypoints and durations (any path, e.g. a short one)."""

LIMITS = {0.456: {"mean_error_m": 0.02, "max_error_m": 0.06},
          0.0456: {"mean_error_m": 0.005, "max_error_m": 0.015}}
"""What a mismatched run must hold, per cable density (Table 1's and the 3 mm rope's)."""


class Case(NamedTuple):
    """What one case of a study is: its path, the mismatches applied (none: the nominal plant)
    and their size."""

    path: str
    mismatches: tuple[str, ...]
    size: float

    @property
    def named(self) -> bool:
        """One of the named set's runs (nominal, a mismatch at full size, all at half)."""
        return (not self.mismatches or (len(self.mismatches) == 1 and self.size == 1.0)
                or (self.mismatches == TOGETHER and self.size == ALL_SIZE))

    @property
    def plant(self) -> str:
        """The case's plant in words (the table's column)."""
        if not self.mismatches:
            return "nominal"
        if self.mismatches == TOGETHER:
            return ALL_AT_HALF if self.size == ALL_SIZE else f"{ALL} x{self.size:g}"
        name = self.mismatches[0]
        return name if self.size == 1.0 else f"{name} x{self.size:g}"


def limits_for(rho: float) -> dict[str, float]:
    """:data:`LIMITS` of the density nearest ``rho`` (on a log scale; massless: the light)."""
    return LIMITS[min(LIMITS, key=lambda r: abs(np.log(r / max(rho, 1e-12))))]


def plant_change(opts: LoopOptions, names: Iterable[str], size: float = 1.0) -> dict[str, Any]:
    """The plant parameters of the mismatches ``names`` together, each at ``size``, on those
    the loop already sets."""
    out: dict[str, Any] = dict(opts.plant_parameters)
    for name in names:
        out.update(MISMATCHES[name].change(opts, size))
    return out


def _check_paths(paths: Iterable[str]) -> tuple[str, ...]:
    paths = tuple(paths)
    known = (*PATHS, LOOP_PATH)
    unknown = [p for p in paths if p not in known]
    if unknown:
        hint = did_you_mean(unknown[0], known)
        raise ValueError(f"unknown path(s) {unknown}{hint}; the paths are "
                         f"{', '.join(map(repr, known))} ({LOOP_PATH!r}: the loop's own "
                         "waypoints and durations)")
    if not paths:
        raise ValueError("no path to run the study on: name at least one of "
                         f"{', '.join(map(repr, known))}")
    return tuple(dict.fromkeys(paths))


def _check_sizes(sizes: Iterable[float]) -> tuple[float, ...]:
    sizes = tuple(float(s) for s in sizes)
    bad = [s for s in sizes if not (np.isfinite(s) and s > 0)]
    if bad:
        raise ValueError(f"mismatch sizes {bad}: every size must be a positive number, a "
                         "fraction of the named set's (0.5: half of it)")
    return tuple(sorted(set(sizes)))


def case_index(paths: Iterable[str] = ("paper",), sizes: Iterable[float] = ()
               ) -> dict[str, Case]:
    """The cases of a study by name (``"<path> | <plant>"``): on each path the nominal plant,
    each mismatch of the set, all of them at half size (the named set); then each mismatch and
    the combination at the further ``sizes`` (for the figure; a size the named set has is not
    run twice)."""
    index: dict[str, Case] = {}
    sizes = _check_sizes(sizes)
    for path in _check_paths(paths):
        cases = [Case(path, (), 0.0), *(Case(path, (n,), 1.0) for n in MISMATCHES),
                 Case(path, TOGETHER, ALL_SIZE)]
        cases += [Case(path, (n,), s) for n in MISMATCHES for s in sizes]
        cases += [Case(path, TOGETHER, s) for s in sizes]
        for case in cases:
            index.setdefault(f"{path} | {case.plant}", case)
    return index


def _path_options(opts: LoopOptions, path: str) -> LoopOptions:
    if path == LOOP_PATH:
        return opts
    waypoints, durations = PATHS[path]
    return opts.replace(waypoints=waypoints, durations=durations)


def robustness_cases(opts: LoopOptions, paths: Iterable[str] = ("paper",),
                     sizes: Iterable[float] = ()) -> dict[str, LoopOptions]:
    """The loop options of every case of :func:`case_index`, each checked.

    Raises
    ------
    ValueError
        An unknown path, a size that is not positive, a path outside the wrench-feasible
        workspace, or a case whose plant is not valid (named).
    """
    index = case_index(paths, sizes)
    bases = {}
    for path in dict.fromkeys(c.path for c in index.values()):
        bases[path] = _path_options(opts, path)
        try:
            check_path(bases[path])
        except ValueError as exc:
            raise ValueError(f"path {path!r}: {exc}") from None
    cases: dict[str, LoopOptions] = {}
    for name, case in index.items():
        base = bases[case.path]
        try:
            cases[name] = base.replace(plant_parameters=plant_change(base, case.mismatches,
                                                                     case.size))
        except ParameterError as exc:
            raise ValueError(f"robustness case {name!r}: {exc}") from None
    return cases


def verdict(metrics: Mapping[str, Any], rho: float) -> list[str]:
    """What a run breaks of :data:`LIMITS` (empty: it holds them all)."""
    if not metrics.get("completed"):
        at = metrics.get("failed_at_s")
        return [f"failed{'' if at is None else f' at {at:.2f} s'}: {metrics.get('error')}"]
    broken = [f"{key.split('_')[0]} {metrics[key] * 1e3:.1f} > {lim * 1e3:g} mm"
              for key, lim in limits_for(rho).items() if metrics[key] > lim]
    if metrics["slack_fraction"] > 0:
        broken.append(f"slack {metrics['slack_fraction']:.1%} of the time")
    if metrics["saturation_fraction"] > 0:
        broken.append(f"torque saturated {metrics['saturation_fraction']:.1%}")
    if metrics["tension_min_N"] < _TABLE["cable.T_min"].start:
        broken.append(f"tension {metrics['tension_min_N']:.1f} N below T_min")
    if metrics["tension_max_N"] > _TABLE["cable.T_max"].start:
        broken.append(f"tension {metrics['tension_max_N']:.0f} N above T_max")
    return broken


def run_case(options: dict) -> dict:
    """One case's metrics from its options (``LoopOptions.as_dict()``; in a worker process);
    never raises: a failure is a failed entry."""
    try:
        return loop_metrics(run_closed_loop(LoopOptions(**options)))
    except Exception as exc:  # a failing case is a failed row; the study goes on
        return _failed(f"{type(exc).__name__}: {exc}")


def _failed(reason: str) -> dict:
    return {"completed": False, "status": "failed", "failed_at_s": None, "error": reason}


def row(case: Case, opts: LoopOptions, metrics: Mapping[str, Any],
        base: Mapping[str, Any] | None = None) -> dict:
    """A case's entry of ``robustness.json``: what it is, the plant parameters it changes
    (against ``base``, those the study's loop set), its verdict and its metrics (without the
    options: the case's plant says what differs)."""
    base = base or {}
    changed = {k: v for k, v in opts.plant_parameters.items() if base.get(k) != v}
    broken = verdict(metrics, opts.cable_density)
    return {"path": case.path, "plant": case.plant, "mismatches": list(case.mismatches),
            "size": case.size, "named": case.named, "plant_parameters": changed,
            "holds": not broken, "verdict": broken,
            **{k: v for k, v in metrics.items() if k != "options"}}


def run_cases(cases: Mapping[str, LoopOptions], workers: int | None = None,
              progress: bool = False, desc: str = "robustness") -> dict[str, dict]:
    """Run ``cases`` in processes of their own, ``workers`` at a time (default: the CPU
    count); their metrics by name, in the order of ``cases``. A case that raises or whose
    process dies is a failed entry (``completed`` false, ``error`` says why)."""
    from fmus import dynamics_library, kernels_library, statics_library

    plant_fmu()  # built and parsed here: forked workers inherit both
    model_description(plant_fmu())
    for build in (statics_library, dynamics_library, kernels_library):
        build()  # here once, not by every worker at the same time on a fresh checkout
    jobs = {name: o.as_dict() for name, o in cases.items()}
    done = run_isolated(run_case, jobs, workers or os.cpu_count() or 1, _failed)
    if progress:
        from tqdm import tqdm

        done = tqdm(done, total=len(jobs), unit="run", desc=desc)
    results = dict(done)
    return {name: results[name] for name in cases}


def run_robustness(opts: LoopOptions, out: Path, paths: Iterable[str] = ("paper",),
                   sizes: Iterable[float] = (), workers: int | None = None,
                   progress: bool = False, *,
                   cases: Mapping[str, LoopOptions] | None = None) -> dict[str, dict]:
    """Run the study of ``opts``'s controller (:func:`robustness_cases`), ``workers`` cases
    at a time; write ``robustness.json``, ``robustness.md`` and ``robustness.png`` into
    ``out``; return the rows (:func:`row`) by case name.

    Every case is checked before anything runs or ``out`` is made (:func:`robustness_cases`
    raises ValueError naming what is wrong); a case that fails is a failed row. ``cases``:
    those of ``robustness_cases(opts, paths, sizes)`` when the caller has built them already
    (so that they are not built and checked twice).
    """
    from analysis.study.identification import (
        identification_figure,
        identification_study,
        motion_study,
    )
    from analysis.study.robustness_figure import robustness_figure

    if cases is None:
        cases = robustness_cases(opts, paths, sizes)
    index = case_index(paths, sizes)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    metrics = run_cases(cases, workers, progress)
    wall = time.perf_counter() - start
    rows = {name: row(index[name], cases[name], metrics[name], opts.plant_parameters)
            for name in cases}
    nominal = {c.path: cases[n] for n, c in index.items() if not c.mismatches}
    (out / "robustness.json").write_text(json.dumps({
        "cable_density_kg_m": opts.cable_density, "controller": opts.controller,
        "observer": opts.observer, "limits": limits_for(opts.cable_density),
        "paths": {p: {"waypoints": [list(w) for w in o.waypoints],
                      "durations": list(o.durations)} for p, o in nominal.items()},
        "sizes": sorted({c.size for c in index.values() if c.mismatches}),
        "wall_time_s": wall, "cases": rows}, indent=1))
    (out / "robustness.md").write_text(report(rows, opts.cable_density, about=_about(opts))
                                       + f"\nFigures: `robustness.png`; `identification.png`, "
                                       "how well the estimate at rest finds the payload and "
                                       "the cable density, and how the estimate in motion "
                                       f"refines them. {len(rows)} runs in {wall:.1f} s.\n")
    robustness_figure(rows, opts.cable_density, out / "robustness.png")
    if opts.cable_density > 0:  # how well the estimate at rest finds payload and density
        study = identification_study(opts.cable_density, tuple(opts.waypoints[0]))
        motion = motion_study(opts)  # and in motion, along the loop's path
        (out / "identification.json").write_text(json.dumps({**study, "motion": motion},
                                                            indent=1))
        identification_figure([study], out / "identification.png", motion)
    return rows


def _about(opts: LoopOptions) -> str:
    ctrl = opts.controller.rpartition(":")[2]
    obs = "no observer" if opts.observer is None else opts.observer.rpartition(":")[2]
    return (f"Controller {ctrl} with {obs}, {opts.planner} planning, its model nominal "
            f"(Table 1, cable density {opts.cable_density:g} kg/m); only the plant differs.")


def _cell(text: str, width: int = 200) -> str:
    """Text fit for a Markdown table cell: one line, no column bars, at most ``width``."""
    text = " ".join(str(text).split()).replace("|", "\\|")
    return text if len(text) <= width else text[:width - 3] + "..."


def _mm(m: Mapping[str, Any], key: str) -> str:
    return f"{m[key] * 1e3:.1f}" if m.get("completed") else "-"


def _limits_text(rho: float) -> str:
    lim = limits_for(rho)
    return (f"mean <= {lim['mean_error_m'] * 1e3:g} mm, max <= {lim['max_error_m'] * 1e3:g} "
            f"mm, never slack, no torque saturated, tensions within "
            f"[{_TABLE['cable.T_min'].start:g}, {_TABLE['cable.T_max'].start:g}] N")


def _definitions(rows: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """What each case of the named set gives the plant (from the first path's rows)."""
    first = next(iter(rows.values()))["path"] if rows else None
    lines = []
    for r in rows.values():
        if r["path"] != first or not r["named"] or not r["mismatches"]:
            continue
        values = ", ".join(f"`{k} = {v:.6g}`" if isinstance(v, float) else f"`{k} = {v}`"
                           for k, v in r["plant_parameters"].items()) or "as the base loop"
        lines.append(f"- {r['plant']}: {values}")
    return lines


def _size_table(rows: Mapping[str, Mapping[str, Any]], rho: float) -> list[str]:
    """Mean / max error per mismatch and size (bold: a limit broken); empty without sizes
    beyond the named set."""
    if all(r["named"] for r in rows.values()):
        return []
    sizes = sorted({r["size"] for r in rows.values() if r["mismatches"]})
    lines = ["| path | mismatch | " + " | ".join(f"x{s:g}" for s in sizes) + " |",
             "|---|---|" + "---|" * len(sizes)]
    families: dict[tuple[str, tuple[str, ...]], dict[float, Mapping[str, Any]]] = {}
    for r in rows.values():
        if r["mismatches"]:
            families.setdefault((r["path"], tuple(r["mismatches"])), {})[r["size"]] = r
    for (path, names), by_size in families.items():
        cells = []
        for s in sizes:
            r = by_size.get(s)
            if r is None:
                cells.append("")
            elif not r["completed"]:
                cells.append("failed")
            else:
                text = f"{_mm(r, 'mean_error_m')} / {_mm(r, 'max_error_m')}"
                cells.append(text if r["holds"] else f"**{text}**")
        label = ALL if names == TOGETHER else names[0]
        lines.append(f"| {path} | {label} | " + " | ".join(cells) + " |")
    return lines


def report(results: Mapping[str, Mapping[str, Any]], rho: float, heading: str = "#",
           about: str = "") -> str:
    """The Markdown of a study at one cable density: the verdict on the named set, what each
    mismatch gives the plant, one row per case of the named set, and (with further sizes)
    the errors against the mismatch size. ``results``: rows of :func:`row` by case name."""
    named = {n: r for n, r in results.items() if r["named"]}
    broken = [f"{n} ({_cell('; '.join(r['verdict']), 120)})" for n, r in named.items()
              if not r["holds"]]
    lines = [f"{heading} Robustness, cable density {rho:g} kg/m", ""]
    if about:
        lines += [about, ""]
    lines += [f"Limits: {_limits_text(rho)}.", "",
              f"**Verdict: {len(named) - len(broken)} of {len(named)} runs of the named set "
              "hold the limits" + ("." if not broken else "; broken: " + ", ".join(broken)
                                   + ".") + "**", "",
              "The set (changes to the plant, against the controller's model):", "",
              *_definitions(results), "",
              "| path | plant | mean (mm) | max (mm) | final (mm) | min T (N) | verdict |",
              "|---|---|---|---|---|---|---|"]
    for r in named.values():
        tension = f"{r['tension_min_N']:.0f}" if r.get("completed") else "-"
        lines.append(f"| {r['path']} | {r['plant']} | {_mm(r, 'mean_error_m')} | "
                     f"{_mm(r, 'max_error_m')} | {_mm(r, 'final_error_m')} | {tension} | "
                     f"{_cell('; '.join(r['verdict'])) or 'ok'} |")
    sizes = _size_table(results, rho)
    if sizes:
        lines += ["", f"{heading}# Error against mismatch size (mean / max, mm; bold: a limit "
                  "broken)", "", *sizes]
    return "\n".join(lines) + "\n"
