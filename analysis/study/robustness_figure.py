"""The figure of a robustness study: mean and largest error against the mismatch size, one
panel per plant parameter (and one for all of them together), one colour per path, the limits
drawn. Failed cases are marked at the top of their panel, never plotted as values."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from analysis.study.figures import _figure, _save
from analysis.study.robustness import MISMATCHES, TOGETHER, limits_for

__all__ = ["panels", "robustness_figure"]

_TOGETHER_LABEL = "all together"


def panels(rows: Mapping[str, Mapping[str, Any]]
           ) -> dict[str, dict[str, list[tuple[float, Mapping[str, Any]]]]]:
    """Panel -> path -> [(x, row)] sorted by x: x is the change in the parameter's unit
    (:attr:`Mismatch.full` x size; for all together, the size), the nominal plant at 0."""
    out: dict[str, dict[str, list[tuple[float, Mapping[str, Any]]]]] = {}
    for m in MISMATCHES.values():
        out.setdefault(m.label, {})
    out[_TOGETHER_LABEL] = {}
    nominal = {r["path"]: r for r in rows.values() if not r["mismatches"]}
    for r in rows.values():
        names = tuple(r["mismatches"])
        if not names:
            continue
        if names == TOGETHER:
            label, x = _TOGETHER_LABEL, r["size"]
        else:
            m = MISMATCHES[names[0]]
            label, x = m.label, m.full * r["size"]
        out[label].setdefault(r["path"], []).append((x, r))
    for by_path in out.values():
        for path, points in by_path.items():
            if path in nominal:
                points.append((0.0, nominal[path]))
            points.sort(key=lambda p: p[0])
    return {label: by_path for label, by_path in out.items() if by_path}


def _unit(label: str) -> str:
    if label == _TOGETHER_LABEL:
        return "size (x the named set)"
    unit = next(m.unit for m in MISMATCHES.values() if m.label == label)
    return f"change of the plant ({unit})"


def _plain_ticks(ax: Any) -> None:
    """Log-scale ticks at 1, 2, 5 x 10^k labelled as plain numbers (5, 20, 50, not 2 x 10^1);
    the minor ones labelled too when the axis spans less than a factor 3 (else they crowd)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(plain)
    low, high = ax.get_ylim()
    ax.yaxis.set_minor_formatter(plain if high < 3 * low else NullFormatter())


def robustness_figure(rows: Mapping[str, Mapping[str, Any]], rho: float, path: Path) -> Path:
    """Draw the study's ``rows`` (:func:`analysis.study.robustness.row`) at cable density
    ``rho`` into ``path`` (PNG)."""
    from matplotlib.lines import Line2D

    data = panels(rows)
    cols = 4
    nrows = max(1, -(-len(data) // cols))
    fig, axes = _figure(nrows, cols, (4.0 * cols, 3.4 * nrows + 0.6), title=True)
    fig.subplots_adjust(hspace=0.45)
    limits = limits_for(rho)
    paths = list(dict.fromkeys(r["path"] for r in rows.values()))
    colours = {p: f"C{k}" for k, p in enumerate(paths)}
    for ax, (label, by_path) in zip(axes.flat, data.items(), strict=False):
        for p, points in by_path.items():
            ok = [(x, r) for x, r in points if r.get("completed")]
            xs = [x for x, _ in ok]
            ax.plot(xs, [1e3 * r["mean_error_m"] for _, r in ok], "o-", color=colours[p],
                    ms=4)
            ax.plot(xs, [1e3 * r["max_error_m"] for _, r in ok], "^--", color=colours[p],
                    ms=4)
            failed = [x for x, r in points if not r.get("completed")]
            ax.plot(failed, [0.97] * len(failed), "x", color="red", ms=8, mew=2,
                    transform=ax.get_xaxis_transform(), clip_on=False)
        ax.axhline(1e3 * limits["mean_error_m"], color="0.35", lw=1.0)
        ax.axhline(1e3 * limits["max_error_m"], color="0.35", lw=1.0, ls="--")
        ax.set_yscale("log")
        _plain_ticks(ax)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel(_unit(label), fontsize=9)
        ax.tick_params(labelsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("error (mm)")
    for ax in list(axes.flat)[len(data):]:
        ax.set_visible(False)
    handles = [Line2D([], [], color=colours[p], lw=2) for p in paths] + [
        Line2D([], [], color="k", marker="o", ms=4), Line2D([], [], color="k", ls="--",
                                                            marker="^", ms=4),
        Line2D([], [], color="0.35"), Line2D([], [], color="0.35", ls="--"),
        Line2D([], [], color="red", marker="x", ls="", mew=2)]
    labels = [f"path {p}" for p in paths] + [
        "mean", "max", f"mean limit {1e3 * limits['mean_error_m']:g} mm",
        f"max limit {1e3 * limits['max_error_m']:g} mm", "failed"]
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 1.0 - 0.3 /
               fig.get_figheight()), ncol=len(labels), frameon=False, fontsize=8)
    fig.suptitle(f"Tracking error against plant mismatch (controller's model nominal), cable "
                 f"density {rho:g} kg/m", fontsize=11, y=1.0 - 0.05 / fig.get_figheight(),
                 va="top")
    return _save(fig, Path(path))
