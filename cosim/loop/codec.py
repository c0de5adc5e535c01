"""String parameters of the exported FMUs: lists of points and of numbers as text.

The waypoints and durations of a path have no fixed length, so the trajectory FMU takes them
as String parameters in the command line's own notation (``"x,y,z;x,y,z;..."`` and
``"10,5,5"``) instead of fixed-size Real arrays: any number of waypoints, readable in the SSP,
and set by every SSP engine tried (ours, libcosim, Ecos). Numbers are written with ``repr``, so
text -> float -> text round-trips exactly and the FMU plans exactly the path the in-process
loop plans.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = ["format_numbers", "format_points", "parse_numbers", "parse_points"]


def format_numbers(values: Iterable[float]) -> str:
    """``[10, 5, 5]`` -> ``"10.0,5.0,5.0"`` (exact: ``repr`` of each float)."""
    return ",".join(repr(float(v)) for v in values)


def format_points(points: np.ndarray) -> str:
    """Array (n, 3) -> ``"x,y,z;x,y,z;..."`` (exact)."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {points.shape}")
    return ";".join(format_numbers(p) for p in points)


def parse_numbers(text: str, name: str = "value") -> np.ndarray:
    """``"10,5,5"`` -> array of finite floats; ValueError naming ``name`` and the bad item."""
    items = [s.strip() for s in str(text).split(",")]
    out = []
    for n, item in enumerate(items):
        try:
            x = float(item)
        except ValueError:
            x = math.nan
        if not math.isfinite(x):
            raise ValueError(f"{name}: item {n + 1} {item!r} of {text!r} is not a finite "
                             "number; write numbers separated by commas, e.g. \"10,5,5\"")
        out.append(x)
    return np.array(out)


def parse_points(text: str, name: str = "points") -> np.ndarray:
    """``"x,y,z;x,y,z"`` -> array (n, 3); ValueError naming ``name`` and the bad point."""
    rows = []
    for n, part in enumerate(str(text).split(";")):
        try:
            xyz = parse_numbers(part, name)
        except ValueError:
            xyz = np.array([])
        if xyz.shape != (3,):
            raise ValueError(f"{name}: point {n + 1} {part.strip()!r} is not x,y,z; write "
                             "e.g. \"10,10,5;12,10,5\"")
        rows.append(xyz)
    return np.array(rows)
