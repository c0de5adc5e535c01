"""A controller judged on plants that are not its model: the loop's controller and observer
kept nominal, the plant changed one parameter at a time and all together, on several paths.

The named set (:data:`MISMATCHES`, each at its full size): platform mass +-20 % (a payload
the model does not know), cable density +-10 %, cable modulus -20 %, rotor inertia x1.5, pulley
1 moved 5 cm along x (a mast surveyed 5 cm off), the plant's cables at 30 nodes against the
model's 10, and 0.3 N m of Coulomb drive friction; and all of them at half size together. The
changes go to the plant only (``LoopOptions.plant_parameters``): the controller's model stays
Table 1 with the loop's cable density, and it sees only what a real one measures.

:data:`LIMITS` are what a mismatched run must hold: its mean and largest error per cable
density, never slack, tensions and torques within the drives' limits.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.study.metrics import loop_metrics
from cosim.engine.fmu_cache import model_description
from cosim.loop.assembly import run_closed_loop
from cosim.loop.options import LoopOptions
from fmus import plant_fmu
from fmus.table import load_table

__all__ = ["LIMITS", "MISMATCHES", "PATHS", "Mismatch", "robustness_cases", "run_robustness",
           "verdict"]

_TABLE = load_table().by_name()


@dataclass(frozen=True)
class Mismatch:
    """One plant parameter off its model: ``change(opts, size)`` gives the plant parameters at
    ``size`` (1 = the named set's size, 0.5 = half of it, -1 the other way)."""

    name: str
    label: str
    change: Callable[[LoopOptions, float], dict[str, Any]]
    unit: str
    full: float
    """the change at size 1, in ``unit`` (for the figure's axis)"""


def _scaled(name: str, fraction: float, current: Callable[[LoopOptions], float] | None = None
            ) -> Callable[[LoopOptions, float], dict[str, Any]]:
    def change(opts: LoopOptions, size: float) -> dict[str, Any]:
        value = current(opts) if current else float(_TABLE[name.replace("*", "1")].start)
        return {name: value * (1.0 + fraction * size)}
    return change


def _pulley(opts: LoopOptions, size: float) -> dict[str, Any]:
    return {"pulley[1].r[1]": float(_TABLE["pulley[1].r[1]"].start) + 0.05 * size}


def _nodes(opts: LoopOptions, size: float) -> dict[str, Any]:
    return {"N_nodes": round(opts.nodes + (30 - opts.nodes) * size)}


def _friction(opts: LoopOptions, size: float) -> dict[str, Any]:
    return {"motor[*].tau_coulomb": opts.drive_friction + 0.3 * size}


MISMATCHES: dict[str, Mismatch] = {m.name: m for m in (
    Mismatch("mass+20%", "platform mass", _scaled("platform.m", 0.2), "%", 20.0),
    Mismatch("mass-20%", "platform mass", _scaled("platform.m", -0.2), "%", -20.0),
    Mismatch("rho+10%", "cable density", _scaled("cable.rho", 0.1,
                                                 lambda o: o.cable_density), "%", 10.0),
    Mismatch("rho-10%", "cable density", _scaled("cable.rho", -0.1,
                                                 lambda o: o.cable_density), "%", -10.0),
    Mismatch("E-20%", "cable modulus", _scaled("cable.E", -0.2), "%", -20.0),
    Mismatch("inertia x1.5", "rotor inertia", _scaled("motor[*].A", 0.5), "%", 50.0),
    Mismatch("pulley 5 cm", "pulley 1 position", _pulley, "cm", 5.0),
    Mismatch("30 nodes", "plant nodes", _nodes, "nodes", 20.0),
    Mismatch("friction 0.3 N m", "drive friction", _friction, "N m", 0.3),
)}
"""The named mismatch set, each at its full size."""

ALL_AT_HALF = "all at half size"

PATHS: dict[str, tuple[tuple[tuple[float, float, float], ...], tuple[float, ...]]] = {
    "paper": (LoopOptions.model_fields["waypoints"].default,
              LoopOptions.model_fields["durations"].default),
    "low wide": (((20.0, 8.0, 6.0), (32.0, 20.0, 12.0), (12.0, 24.0, 8.0), (20.0, 8.0, 6.0)),
                 (8.0, 6.0, 6.0)),
    "high": (((15.0, 15.0, 10.0), (28.0, 10.0, 6.0), (25.0, 24.0, 4.0), (15.0, 15.0, 10.0)),
             (7.0, 7.0, 6.0)),
}
"""Triangles (waypoints, durations) the set runs on: the paper's and two others."""

LIMITS = {0.456: {"mean_error_m": 0.02, "max_error_m": 0.06},
          0.0456: {"mean_error_m": 0.005, "max_error_m": 0.015}}
"""What a mismatched run must hold, per cable density (Table 1's and the 3 mm rope's)."""


def plant_change(opts: LoopOptions, names: Iterable[str], size: float = 1.0) -> dict[str, Any]:
    """The plant parameters of the mismatches ``names`` together, each at ``size``."""
    out: dict[str, Any] = dict(opts.plant_parameters)
    for name in names:
        out.update(MISMATCHES[name].change(opts, size))
    return out


def robustness_cases(opts: LoopOptions, paths: Iterable[str] = ("paper",),
                     sizes: Iterable[float] = ()) -> dict[str, LoopOptions]:
    """Named runs: on each path, the nominal plant, each mismatch of the set, all of them at
    half size; and each mismatch at the further ``sizes`` (for the figure)."""
    cases: dict[str, LoopOptions] = {}
    # one representative per parameter for the size sweep (the positive one)
    families = {m.label: m.name for m in reversed(MISMATCHES.values())}
    for path in paths:
        waypoints, durations = PATHS[path]
        base = opts.replace(waypoints=waypoints, durations=durations)
        cases[f"{path} | nominal"] = base
        for name in MISMATCHES:
            cases[f"{path} | {name}"] = base.replace(plant_parameters=plant_change(base, [name]))
        cases[f"{path} | {ALL_AT_HALF}"] = base.replace(
            plant_parameters=plant_change(base, MISMATCHES, 0.5))
        for size in sizes:
            for name in families.values():
                cases[f"{path} | {name} x{size:g}"] = base.replace(
                    plant_parameters=plant_change(base, [name], size))
    return cases


def verdict(metrics: dict, rho: float) -> list[str]:
    """What a run breaks of :data:`LIMITS` (empty: it holds them all)."""
    if not metrics.get("completed"):
        return [f"failed: {metrics.get('error')}"]
    limits = LIMITS.get(min(LIMITS, key=lambda r: abs(np.log(r / rho))), {})
    broken = [f"{key.split('_')[0]} {metrics[key] * 1e3:.1f} > {lim * 1e3:g} mm"
              for key, lim in limits.items() if metrics[key] > lim]
    if metrics["slack_fraction"] > 0:
        broken.append(f"slack {metrics['slack_fraction']:.1%} of the time")
    if metrics["saturation_fraction"] > 0:
        broken.append(f"torque saturated {metrics['saturation_fraction']:.1%}")
    table = load_table().by_name()
    if metrics["tension_min_N"] < table["cable.T_min"].start:
        broken.append(f"tension {metrics['tension_min_N']:.1f} N below T_min")
    if metrics["tension_max_N"] > table["cable.T_max"].start:
        broken.append(f"tension {metrics['tension_max_N']:.0f} N above T_max")
    return broken


def _run(options: dict) -> dict:
    try:
        return loop_metrics(run_closed_loop(LoopOptions(**options)))
    except Exception as exc:  # a failing case is a failed row; the study goes on
        return {"completed": False, "error": f"{type(exc).__name__}: {exc}"}


def run_robustness(opts: LoopOptions, out: Path, paths: Iterable[str] = ("paper",),
                   sizes: Iterable[float] = (), workers: int | None = None) -> dict[str, dict]:
    """Run :func:`robustness_cases` in parallel processes; write ``robustness.json`` and
    ``robustness.md`` into ``out``; return the metrics by case name."""
    cases = robustness_cases(opts, paths, sizes)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plant_fmu()  # built and parsed here: forked workers inherit both
    model_description(plant_fmu())
    results: dict[str, dict] = {}
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        futures = {pool.submit(_run, o.as_dict()): name for name, o in cases.items()}
        for future in as_completed(futures):
            results[futures[future]] = future.result()
    results = {name: results[name] for name in cases}
    slim = {name: {k: v for k, v in m.items() if k != "options"} for name, m in results.items()}
    (out / "robustness.json").write_text(json.dumps(
        {"cable_density_kg_m": opts.cable_density, "controller": opts.controller,
         "observer": opts.observer, "cases": slim}, indent=1))
    (out / "robustness.md").write_text(report(results, opts.cable_density))
    return results


def report(results: dict[str, dict], rho: float) -> str:
    """The table of a study: one row per case, its errors and what it breaks."""
    lines = [f"# Robustness, cable density {rho:g} kg/m", "",
             "| path | plant | mean (mm) | max (mm) | final (mm) | min T (N) | verdict |",
             "|---|---|---|---|---|---|---|"]
    for name, m in results.items():
        path, _, plant = name.partition(" | ")
        broken = verdict(m, rho)
        if m.get("completed"):
            lines.append(f"| {path} | {plant} | {m['mean_error_m'] * 1e3:.1f} | "
                         f"{m['max_error_m'] * 1e3:.1f} | {m['final_error_m'] * 1e3:.1f} | "
                         f"{m['tension_min_N']:.0f} | {'; '.join(broken) or 'ok'} |")
        else:
            lines.append(f"| {path} | {plant} | - | - | - | - | {'; '.join(broken)} |")
    return "\n".join(lines) + "\n"
