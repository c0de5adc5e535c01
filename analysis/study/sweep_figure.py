"""The summary figure of a sweep: a metric against the swept parameters.

One varying parameter: the metric against it (a line for a numeric grid, points for a random
sample, bars for categories); two: a heat map for a grid (points coloured by the metric for a
random sample); more: one panel per parameter. Failed cases are marked, never plotted as values.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["SummaryFigure", "metric_value", "summary_figure"]

_MAX_HEAT_LEVELS = 40  # more distinct values than this on an axis: points, not cells


@dataclass
class SummaryFigure:
    """What was drawn: ``kind`` (``line``, ``points``, ``bars``, ``heatmap``, ``scatter``,
    ``panels``, ``cases``), the parameters on the axes, and the data (``x`` values or
    categories, ``y`` values for a heat map's rows, ``values`` the metric: per x, or a
    ``len(y) x len(x)`` matrix for a heat map, NaN where a case failed or is missing)."""

    path: Path
    kind: str
    parameters: list[str]
    metric: str
    x: list = field(default_factory=list)
    y: list = field(default_factory=list)
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))


def metric_value(cell: str) -> float:
    """A results.csv metric cell as a number: a list gives its largest entry, true/false 1/0,
    empty NaN."""
    if cell in ("", "None"):
        return math.nan
    if cell in ("True", "False"):
        return float(cell == "True")
    if cell.startswith("["):
        items = [v for v in json.loads(cell) if v is not None]
        return float(max(items)) if items else math.nan
    try:
        return float(cell)
    except ValueError:
        return math.nan


def _numeric(cells: Sequence[str]) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return True


def _levels(cells: Sequence[str]) -> list:
    distinct = list(dict.fromkeys(cells))
    return sorted(distinct, key=float) if _numeric(distinct) else distinct


def _label(value) -> str:
    return f"{float(value):g}" if _numeric([value]) else str(value)


def summary_figure(rows: list[dict[str, str]], parameters: list[str], metric: str, mode: str,
                   path: str | Path) -> SummaryFigure:
    """Draw ``metric`` of the rows of results.csv against the parameters that vary.

    Parameters
    ----------
    rows : list of dict
        Rows of results.csv (text cells), one per case.
    parameters : list of str
        The swept parameters (those with one value only are left out).
    metric : str
        The metric column to draw (a list metric: its largest entry).
    mode : str
        ``grid`` or ``random`` (a grid of two parameters is a heat map).
    path : path
        The PNG to write.

    Returns
    -------
    SummaryFigure
    """
    path = Path(path)
    ok = np.array([r["status"] == "ok" for r in rows])
    values = np.array([metric_value(r[metric]) if good else math.nan
                       for r, good in zip(rows, ok, strict=True)])
    shown = metric + (" (largest entry)" if any(r[metric].startswith("[") for r in rows) else "")
    varying = [p for p in parameters if len({r[p] for r in rows}) > 1]
    heat = (len(varying) == 2 and mode == "grid"
            and all(len({r[p] for r in rows}) <= _MAX_HEAT_LEVELS for p in varying))
    if not varying:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.bar(range(len(rows)), np.nan_to_num(values), color=np.where(ok, "C0", "C3"))
        ax.set_xticks(range(len(rows)), [r["case"] for r in rows], rotation=45, fontsize=7)
        ax.set_ylabel(shown)
        ax.set_title("one case per bar (red: failed)")
        info = SummaryFigure(path, "cases", [], metric, [r["case"] for r in rows], [], values)
    elif len(varying) == 1:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        info = _one(ax, rows, varying[0], values, ok, mode, shown)
        info.path, info.metric = path, metric
    elif heat:
        fig, ax = plt.subplots(figsize=(7.5, 5.5))
        info = _heatmap(fig, ax, rows, varying, values, ok, shown)
        info.path, info.metric = path, metric
    elif len(varying) == 2 and all(_numeric([r[p] for r in rows]) for p in varying):
        fig, ax = plt.subplots(figsize=(7, 5.5))
        x, y = (np.array([float(r[p]) for r in rows]) for p in varying)
        sc = ax.scatter(x[ok], y[ok], c=values[ok], cmap="viridis", s=30)
        ax.scatter(x[~ok], y[~ok], marker="x", color="C3", label="failed")
        fig.colorbar(sc, ax=ax, label=shown)
        ax.set_xlabel(varying[0])
        ax.set_ylabel(varying[1])
        if (~ok).any():
            ax.legend()
        info = SummaryFigure(path, "scatter", varying, metric, x.tolist(), y.tolist(), values)
    else:
        cols = min(len(varying), 3)
        nrows = math.ceil(len(varying) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
        for ax, p in zip(axes.flat, varying, strict=False):
            _one(ax, rows, p, values, ok, "random", shown)
        for ax in list(axes.flat)[len(varying):]:
            ax.set_visible(False)
        info = SummaryFigure(path, "panels", varying, metric, [], [], values)
    fig.suptitle(f"sweep of {len(rows)} cases ({int((~ok).sum())} failed)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return info


def _one(ax, rows, p: str, values: np.ndarray, ok: np.ndarray, mode: str,
         shown: str) -> SummaryFigure:
    cells = [r[p] for r in rows]
    ax.set_xlabel(p)
    ax.set_ylabel(shown)
    if _numeric(cells):
        x = np.array([float(c) for c in cells])
        order = np.argsort(x, kind="stable")
        if mode == "grid":
            ax.plot(x[order][ok[order]], values[order][ok[order]], "o-")
            kind = "line"
        else:
            ax.plot(x[ok], values[ok], "o", alpha=0.7)
            kind = "points"
        if (~ok).any():
            floor = np.nanmin(values) if np.isfinite(values).any() else 0.0
            ax.plot(x[~ok], np.full((~ok).sum(), floor), "x", color="C3", label="failed")
            ax.legend()
        return SummaryFigure(Path(), kind, [p], "", x[order].tolist(), [], values[order])
    levels = _levels(cells)
    means = np.array([np.nanmean(values[[c == lv for c in cells]])
                      if np.isfinite(values[[c == lv for c in cells]]).any() else np.nan
                      for lv in levels])
    pos = np.arange(len(levels))
    ax.bar(pos, np.nan_to_num(means), color="C0", alpha=0.6)
    for i, lv in enumerate(levels):
        sel = np.array([c == lv for c in cells])
        ax.plot(np.full(sel.sum(), i), values[sel], "k.", alpha=0.6)
        if (sel & ~ok).any():
            ax.annotate(f"{int((sel & ~ok).sum())} failed", (i, 0), ha="center", va="bottom",
                        color="C3", fontsize=8)
    ax.set_xticks(pos, [_label(lv) for lv in levels], rotation=30 if len(levels) > 5 else 0)
    return SummaryFigure(Path(), "bars", [p], "", levels, [], means)


def _heatmap(fig, ax, rows, varying: list[str], values: np.ndarray, ok: np.ndarray,
             shown: str) -> SummaryFigure:
    px, py = varying
    xs, ys = _levels([r[px] for r in rows]), _levels([r[py] for r in rows])
    grid = np.full((len(ys), len(xs)), np.nan)
    failed = np.zeros_like(grid, dtype=bool)
    for r, v, good in zip(rows, values, ok, strict=True):
        i, j = ys.index(r[py]), xs.index(r[px])
        if good:  # one case per cell: the other swept parameters have one value each
            grid[i, j] = v
        failed[i, j] |= not good
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")
    im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", cmap=cmap, aspect="auto")
    fig.colorbar(im, ax=ax, label=shown)
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
    ax.set_xlabel(px)
    ax.set_ylabel(py)
    if grid.size <= 100:
        middle = np.nanmean(grid) if np.isfinite(grid).any() else 0.0
        for i in range(len(ys)):
            for j in range(len(xs)):
                text = "failed" if failed[i, j] and np.isnan(grid[i, j]) else (
                    "" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3g}")
                light = np.isfinite(grid[i, j]) and grid[i, j] > middle  # viridis: bright top
                ax.text(j, i, text, ha="center", va="center", fontsize=8,
                        color="C3" if text == "failed" else ("k" if light else "w"))
    return SummaryFigure(Path(), "heatmap", [px, py], "", xs, ys, grid)
