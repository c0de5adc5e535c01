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

__all__ = ["MOTION_CASES", "identification_figure", "identification_study", "motion_study"]

MASSES = (20.0, 22.5, 25.0, 27.5, 30.0)
DENSITY_FACTORS = (0.9, 0.95, 1.0, 1.05, 1.1)
PULLEY_OFFSETS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)
MOTION_CASES = ("pulley 5 cm", "rho+10%", "mass-20%")
"""Mismatches of the robustness set whose estimate in motion :func:`motion_study` follows."""
SAMPLE = 0.1
"""s: the motion study's sampling of the estimates."""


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


def motion_study(opts: LoopOptions) -> list[dict]:
    """The estimate in motion (``identify = 'motion'``, the default) against the estimate at
    rest alone (``'rest'``) along the loop of ``opts``, the plant changed by each of
    :data:`MOTION_CASES`: per case the truth, and per mode the payload, the density and the
    tracking error every :data:`SAMPLE` seconds (``error``: the message of a run that failed,
    the rest of the study goes on). Empty when the controller has no such estimate."""
    from analysis.study.metrics import tracking_error
    from analysis.study.robustness import plant_change
    from cosim.loop import run_closed_loop

    if opts.param("ctrl.identify") is None:
        return []
    nominal = opts.context().robot
    cases = []
    for name in MOTION_CASES:
        plant = {**opts.plant_parameters, **plant_change(opts, [name], 1.0)}
        case = {"case": name, "mass": float(plant.get("platform.m", nominal.mass)),
                "cable_rho": float(plant.get("cable.rho", opts.cable_density))}
        for mode in ("motion", "rest"):
            try:
                run = run_closed_loop(opts.replace(plant_parameters=plant,
                                                   params={**opts.params,
                                                           "ctrl.identify": mode}))
            except Exception as exc:  # a failing run is a failed entry; the study goes on
                case[mode] = {"error": f"{type(exc).__name__}: {exc}"}
                continue
            r = run.result
            if run.error is not None or not len(r):
                case[mode] = {"error": str(run.error)}
                continue
            every = max(1, round(SAMPLE / opts.step))
            case[mode] = {key: np.asarray(values)[::every].tolist() for key, values in (
                ("time", r["time"]), ("mass", r["ctrl.m_hat"]),
                ("cable_rho", r["ctrl.rho_hat"]), ("error_m", tracking_error(r)))}
        cases.append(case)
    return cases


def identification_figure(studies: list[dict], path: Path,
                          motion: list[dict] | None = None) -> Path:
    """Estimated against true mass and density, the error per Gauss-Newton step, the bias
    against a pulley's offset (one line style per cable density); with ``motion``
    (:func:`motion_study`) a second row: the payload's and the density's error and the
    tracking error along the path, the estimate in motion against the estimate at rest."""
    fig, axes = _figure(2 if motion else 1, 4, (17, 7.6 if motion else 3.8), title=True)
    fig.subplots_adjust(wspace=0.35, hspace=0.45 if motion else 0.12)
    ax = axes[0]
    fig.suptitle(f"The estimate at rest{' and in motion' if motion else ''}: the plant FMU's "
                 "payload and cable density from its load cells and the tracker (the "
                 "controller's model nominal)")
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
    if motion:
        _motion_row(axes[1], motion)
    return _save(fig, path)


def _motion_row(ax: np.ndarray, motion: list[dict]) -> None:
    """The second row of :func:`identification_figure`: one colour per case, solid the
    estimate in motion, dashed the estimate at rest alone."""
    colors = ("C0", "C1", "C2", "C3")
    for case, color in zip(motion, colors, strict=False):
        for mode, style in (("motion", "-"), ("rest", "--")):
            run = case.get(mode, {})
            if "time" not in run:
                continue
            t = np.array(run["time"])
            label = f"{case['case']}, {'in motion' if mode == 'motion' else 'at rest only'}"
            ax[0].plot(t, (np.array(run["mass"]) / case["mass"] - 1) * 100, style,
                       color=color, label=label)
            ax[1].plot(t, (np.array(run["cable_rho"]) / case["cable_rho"] - 1) * 100, style,
                       color=color, label=label)
            ax[2].plot(t, np.array(run["error_m"]) * 1e3, style, color=color, lw=0.8,
                       label=f"{label}: mean {np.mean(run['error_m']) * 1e3:.1f} mm")
    ax[0].set(xlabel="t (s)", ylabel="estimate / truth - 1 (%)",
              title="payload along the path")
    ax[1].set(xlabel="t (s)", ylabel="estimate / truth - 1 (%)",
              title="cable density along the path")
    ax[2].set(xlabel="t (s)", ylabel="|X - X_d| (mm)", title="tracking error")
    for a in ax[:3]:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=6)
    ax[3].set_visible(False)
