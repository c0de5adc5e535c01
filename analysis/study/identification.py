"""How well and how fast the estimate at rest (:func:`cosim.robot.identification.identify_at_rest`)
finds what the controller does not know: the payload and the cable density of the plant FMU at
rest at a pose, the controller's model nominal; its Gauss-Newton convergence; and its bias when
the plant has what the model cannot explain (a pulley off); each as the least-squares fit of
the tensions alone and as the controller's estimate, the density weighed against its prior
(``density_prior``). The truth is what the plant was given."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.study.figures import _figure, _save
from cosim.loop.options import LoopOptions
from cosim.loop.plant import Plant
from cosim.robot.identification import DENSITY_PRIOR, identify_at_rest

__all__ = ["identification_figure", "identification_study"]

MASSES = (20.0, 22.5, 25.0, 27.5, 30.0)
DENSITY_FACTORS = (0.9, 0.95, 1.0, 1.05, 1.1)
PULLEY_OFFSETS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)


def _tensions(opts: LoopOptions, plant: dict) -> np.ndarray:
    with Plant(opts.replace(plant_parameters=plant).plant_values()) as p:
        p.initialize()
        return p.equilibrium()["T_pulley"]


def identification_study(rho: float, pose: tuple[float, float, float] = (10.0, 10.0, 5.0)
                         ) -> dict[str, list]:
    """The estimates at rest at ``pose`` for a plant of cable density ``rho`` x each factor and
    each mass (``grid``: true mass and density, the least-squares estimates, its iterations,
    the estimates with the prior and the density's standard deviation with it), the estimate's
    error after each Gauss-Newton step (a plant 20 % heavier, 10 % denser), and its bias with
    pulley 1 moved along x (``pulley``: the offset in m, the least-squares fit's mass and
    density bias and residual in N, the biases with the prior): lists of plain numbers."""
    pose = tuple(map(float, pose))
    opts = LoopOptions(cable_density=rho, waypoints=[pose, (pose[0] + 1.0, *pose[1:])],
                       durations=[5.0])
    nominal = opts.context().robot
    X = np.array(pose)
    grid = []
    for factor in DENSITY_FACTORS:
        for mass in MASSES:
            T = _tensions(opts, {"platform.m": mass, "cable.rho": rho * factor})
            e = identify_at_rest(nominal, X, T)
            p = identify_at_rest(nominal, X, T, density_prior=DENSITY_PRIOR)
            grid.append([mass, rho * factor, e.mass, e.cable_rho, e.iterations, p.mass,
                         p.cable_rho, p.rho_std])
    T = _tensions(opts, {"platform.m": 30.0, "cable.rho": rho * 1.1})
    steps = []
    for k in range(1, 8):
        e = identify_at_rest(nominal, X, T, max_iterations=k)
        steps.append([k, abs(e.mass - 30.0) / 30.0, abs(e.cable_rho - 1.1 * rho) / (1.1 * rho)])
    pulley = []
    start = float(nominal.pulleys[0, 0])
    for offset in PULLEY_OFFSETS:
        T = _tensions(opts, {"pulley[1].r[1]": start + offset})
        e = identify_at_rest(nominal, X, T)
        p = identify_at_rest(nominal, X, T, density_prior=DENSITY_PRIOR)
        pulley.append([offset, e.mass / nominal.mass - 1.0, e.cable_rho / rho - 1.0, e.residual,
                       p.mass / nominal.mass - 1.0, p.cable_rho / rho - 1.0])
    return {"rho": rho, "pose": list(pose), "grid": grid, "iterations": steps,
            "pulley": pulley}


def identification_figure(studies: list[dict], path: Path) -> Path:
    """Estimated against true mass and density, the error per Gauss-Newton step, the bias
    against a pulley's offset; one line style per cable density."""
    fig, ax = _figure(1, 4, (17, 3.8), title=True)
    fig.subplots_adjust(wspace=0.35)
    ax = ax[0]
    fig.suptitle("The estimate at rest: the plant FMU's payload and cable density from its load "
                 "cells and the tracker (the controller's model nominal)")
    for study, style in zip(studies, ("-o", "--s"), strict=False):
        rho, g = study["rho"], np.array(study["grid"])
        tag = f"rho {rho:g} kg/m"
        marker = style[-1]
        ax[0].plot(g[:, 0], g[:, 2], marker, fillstyle="none",
                   label=f"{tag}: error <= {np.abs(g[:, 2] - g[:, 0]).max():.0e} kg")
        ax[1].plot(g[:, 1] / rho, g[:, 3] / rho, marker, fillstyle="none",
                   label=f"{tag}: error <= {np.abs(g[:, 3] / g[:, 1] - 1).max():.0e}")
        ax[1].errorbar(g[:, 1] / rho, g[:, 6] / rho, yerr=g[:, 7] / rho, fmt=marker,
                       ms=3, alpha=0.6, capsize=2,
                       label=f"{tag}, prior {DENSITY_PRIOR:.0%}: +- 1 std "
                             f"{np.median(g[:, 7]) / rho:.1%}")
        it = np.array(study["iterations"])
        floor = 1e-16  # an exact step shows at the floor of the log axis
        ax[2].semilogy(it[:, 0], np.maximum(it[:, 1], floor), style, label=f"mass, {tag}")
        ax[2].semilogy(it[:, 0], np.maximum(it[:, 2], floor), style, alpha=0.5,
                       label=f"density, {tag}")
        p = np.array(study["pulley"])
        ax[3].plot(p[:, 0] * 100, p[:, 1] * 100, style, label=f"mass, {tag}")
        ax[3].plot(p[:, 0] * 100, p[:, 2] * 100, style, alpha=0.5, label=f"density, {tag}")
        ax[3].plot(p[:, 0] * 100, p[:, 5] * 100, style, lw=2.5, alpha=0.35,
                   label=f"density with the prior, {tag}")
    for a, values in ((ax[0], MASSES), (ax[1], DENSITY_FACTORS)):
        a.plot([values[0], values[-1]], [values[0], values[-1]], "k-", lw=0.5)
    ax[0].set(xlabel="plant's platform mass (kg)", ylabel="estimated (kg)",
              title="payload (every density factor)")
    ax[1].set(xlabel="plant's density / model's", ylabel="estimated / model's",
              title="cable density (every mass; fit alone, with the prior)")
    ax[2].set(xlabel="Gauss-Newton step", ylabel="relative error",
              title="convergence (mass +20 %, density +10 %)")
    ax[3].set(xlabel="pulley 1 moved along x (cm)", ylabel="estimate's bias (%)",
              title="what the model cannot explain")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    return _save(fig, path)
