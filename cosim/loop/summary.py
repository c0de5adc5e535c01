"""A closed-loop run's headline numbers, from its recorded result alone: the tracking error,
the tension range, slack and saturation (what a notebook's summary of a run shows; the full
metrics of ``metrics.json`` are :func:`analysis.study.metrics.loop_metrics`'s)."""

from __future__ import annotations

import numpy as np

from cosim.loop.plant import per_cable
from cosim.loop.wiring import PLANT_OUTPUTS, TRAJECTORY_OUTPUTS

__all__ = ["POSITION", "REFERENCE", "TENSIONS", "headline", "tracking_error"]

# the loop's slaves are "plant" and "traj" (cosim.loop.assembly.build_closed_loop)
POSITION = [f"plant.{n}" for n in PLANT_OUTPUTS["X"]]
"""The platform's position as recorded (m)."""
REFERENCE = [f"traj.{n}" for n in TRAJECTORY_OUTPUTS["X_d"]]
"""The reference position as recorded (m)."""
TENSIONS = [f"plant.{n}" for n in PLANT_OUTPUTS["cable.T_pulley"]]
"""The cable tensions at the pulleys as recorded (N)."""
_LOWEST = [f"plant.{n}" for n in per_cable("cable[{i}].T_low")]
_SLACK = [f"plant.{n}" for n in per_cable("cable[{i}].slack")]
_SATURATED = [f"plant.{n}" for n in per_cable("motor[{i}].saturated")]


def _columns(result: np.ndarray, names: list[str]) -> np.ndarray:
    return np.stack([result[n] for n in names], axis=1)


def tracking_error(result: np.ndarray) -> np.ndarray:
    """``|X - X_d|`` per row of a closed-loop result (m): the platform's distance from the
    reference at each communication point.

    Raises
    ------
    KeyError
        The result does not hold the position or the reference.
    """
    missing = [n for n in POSITION + REFERENCE if n not in (result.dtype.names or ())]
    if missing:
        raise KeyError(f"the tracking error needs {missing} in the result (recorded by default)")
    return np.linalg.norm(_columns(result, POSITION) - _columns(result, REFERENCE), axis=1)


def headline(result: np.ndarray) -> dict[str, float]:
    """The run's headline numbers, under the names ``metrics.json`` gives them: the mean,
    largest and final tracking error (m), the lowest (anywhere on a cable) and highest (at a
    pulley) tension (N), and the fractions of the rows with a slack cable and with a saturated
    motor. Only what the result holds (an empty dict for a result without rows)."""
    names = set(result.dtype.names or ())
    if len(result) == 0:
        return {}
    out: dict[str, float] = {}
    if names.issuperset(POSITION + REFERENCE):
        e = tracking_error(result)
        out.update(mean_error_m=float(e.mean()), max_error_m=float(e.max()),
                   final_error_m=float(e[-1]))
    if names.issuperset(_LOWEST):
        out["tension_min_N"] = float(_columns(result, _LOWEST).min())
    if names.issuperset(TENSIONS):
        out["tension_max_N"] = float(_columns(result, TENSIONS).max())
    for key, flags in (("slack_fraction", _SLACK), ("saturation_fraction", _SATURATED)):
        if names.issuperset(flags):
            out[key] = float(_columns(result, flags).astype(bool).any(axis=1).mean())
    return out
