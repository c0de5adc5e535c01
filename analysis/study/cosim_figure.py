"""``result.png`` of ``cablecam cosim run``: the recorded variables against time, one panel per
unit (variables without a unit share a panel), each line labelled by its ``slave.variable``.

Drawn on an Agg figure made directly (no pyplot: nothing global to close); matplotlib is imported
on the first figure, not with this module.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["MAX_LINES_PER_PANEL", "result_figure", "unit_panels"]

#: lines drawn in one panel: the legend of more would cover it (the rest is in the CSV)
MAX_LINES_PER_PANEL = 12
_NO_UNIT = "no unit"


def unit_panels(units: Mapping[str, str | None]) -> dict[str, list[str]]:
    """Recorded names grouped by unit, in the order the units first appear."""
    panels: dict[str, list[str]] = {}
    for name, unit in units.items():
        panels.setdefault(unit or _NO_UNIT, []).append(name)
    return panels


def result_figure(result: np.ndarray, units: Mapping[str, str | None],
                  path: str | Path) -> Path:
    """Draw the columns of ``result`` named in ``units`` against ``time`` and save the PNG.

    Parameters
    ----------
    result : numpy structured array
        ``time`` first, then the recorded variables.
    units : mapping
        Recorded name -> unit (None or "" for none): one panel per unit.
    path : path
        The PNG to write.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    panels = unit_panels(units) or {_NO_UNIT: []}
    fig = Figure(figsize=(9, 2.4 * len(panels) + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    t = result["time"]
    for ax, (unit, names) in zip(axes, panels.items(), strict=True):
        for name in names[:MAX_LINES_PER_PANEL]:
            ax.plot(t, result[name].astype(float), label=name,
                    drawstyle="steps-post" if result[name].dtype.kind in "iub" else "default")
        more = len(names) - MAX_LINES_PER_PANEL
        ax.set_ylabel(unit if unit == _NO_UNIT else f"[{unit}]")
        ax.grid(alpha=0.3)
        if names:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      title=f"+{more} more in result.csv" if more > 0 else None,
                      title_fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.savefig(path, dpi=90)
    return path
