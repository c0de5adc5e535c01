"""Static equilibrium of the plant FMU at a pose (heavy, sagging cables) and a hover check."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cosim.control.element import LoopContext
from cosim.loop.plant import Plant, per_axis


@dataclass
class EquilibriumReport:
    """What the plant FMU's initialization found at a pose.

    Attributes
    ----------
    parameters : dict
        The FMU parameters that were set (others are Table 1 defaults).
    pose : ndarray
        Platform position (m).
    cables : dict of ndarray
        Per cable: ``T_platform``, ``T_pulley``, ``T_low`` (N), ``L0``, ``L_chord``, ``sag`` (m),
        ``tau_hold`` (N m).
    hover_s : float
        How long the platform was held with the holding torques (0 = not simulated).
    drift_m : float
        Largest distance from the start pose during the hover (NaN if not simulated).
    """

    parameters: dict
    pose: np.ndarray
    cables: dict[str, np.ndarray]
    hover_s: float = 0.0
    drift_m: float = float("nan")
    notes: list[str] = field(default_factory=list)


def equilibrium_report(pose: tuple[float, float, float] | None = None, rho: float | None = None,
                       n_nodes: int | None = None, tension_split: float | None = None,
                       hover_s: float = 0.0,
                       step: float = LoopContext.model_fields["step"].default
                       ) -> EquilibriumReport:
    """Initialize the plant FMU at ``pose`` and report its equilibrium.

    Parameters
    ----------
    pose : (x, y, z), optional
        Platform start position in m (default: the FMU's ``platform.r_start``, the paper's p1).
    rho : float, optional
        Cable linear density in kg/m (default Table 1).
    n_nodes : int, optional
        Lumped nodes per cable.
    tension_split : float, optional
        Position on the feasible null-space interval (0.5 = most robust).
    hover_s : float
        If positive, hold the platform with the holding torques this long and measure drift.
    step : float
        Communication step of the hover run (s).
    """
    params: dict = {}
    if pose is not None:
        params.update(dict(zip(per_axis("platform.r_start[{k}]"), map(float, pose), strict=True)))
    if rho is not None:
        params["cable.rho"] = float(rho)
    if n_nodes is not None:
        params["N_nodes"] = int(n_nodes)
    if tension_split is not None:
        params["tension_split"] = float(tension_split)
    if hover_s < 0 or not np.isfinite(hover_s):
        raise ValueError(f"hover time {hover_s} s must be a non-negative number")
    with Plant(params) as plant:
        plant.initialize()
        r0 = plant.r.get().copy()
        report = EquilibriumReport(params, r0, plant.equilibrium(), hover_s)
        if hover_s > 0:
            plant.hold()
            drift = 0.0
            for _ in range(round(hover_s / step)):
                plant.advance(step)
                drift = max(drift, float(np.linalg.norm(plant.r.get() - r0)))
            report.drift_m = drift
    return report


def format_report(report: EquilibriumReport) -> str:
    """A plain-text table of an :class:`EquilibriumReport`."""
    p = report.pose
    lines = [f"platform at [{p[0]:g}, {p[1]:g}, {p[2]:g}] m; parameters "
             f"{report.parameters or 'Table 1 defaults'}",
             f"{'cable':>5} {'T_platform':>11} {'T_pulley':>9} {'T_low':>8} {'L0':>8} "
             f"{'L_chord':>8} {'sag':>7} {'tau_hold':>9}",
             f"{'':>5} {'N':>11} {'N':>9} {'N':>8} {'m':>8} {'m':>8} {'m':>7} {'N m':>9}"]
    c = report.cables
    for i in range(len(c["L0"])):
        lines.append(f"{i + 1:>5} {c['T_platform'][i]:11.2f} {c['T_pulley'][i]:9.2f} "
                     f"{c['T_low'][i]:8.2f} {c['L0'][i]:8.3f} {c['L_chord'][i]:8.3f} "
                     f"{c['sag'][i]:7.3f} {c['tau_hold'][i]:9.4f}")
    if report.hover_s > 0:
        lines.append(f"hover {report.hover_s:g} s with the holding torques: largest drift "
                     f"{report.drift_m:.3e} m")
    return "\n".join(lines)
