"""Metrics of a closed-loop run: tracking errors (true, and as the controller sees them),
turning points, tensions, torques, smoothness.

The controller's position ``ctrl.X_est`` recorded at t is the one it worked with in its step
from t - h to t (h the communication step): the measurement of t - h. Set beside X_d(t) it
would show an error of ``h |V|`` that nobody makes (3.75 mm at the path's speed); it is compared
with the reference and the platform at t - h.
"""

from __future__ import annotations

import numpy as np

from cosim.loop.assembly import LoopRun
from cosim.loop.summary import headline
from cosim.loop.summary import tracking_error as true_tracking_error
from fmus.table import load_table

__all__ = ["estimation_error", "loop_metrics", "tracking_error"]


def _stack(result: np.ndarray, pattern: str, n: int) -> np.ndarray:
    return np.stack([result[pattern.format(j)] for j in range(1, n + 1)], axis=1)


def _step_earlier(X: np.ndarray) -> np.ndarray:
    """``X`` one row (one communication step: the loop records every step) earlier; the
    first row, which has none before it, stays itself."""
    return np.concatenate([X[:1], X[:-1]])


def tracking_error(result: np.ndarray, believed: bool = False) -> np.ndarray:
    """``|X - X_d|`` per sample (m).

    Parameters
    ----------
    result
        A closed-loop run's recorded result (one row per communication step).
    believed
        The error as the controller sees it: its position ``ctrl.X_est`` at t (measured at
        t - h) against the reference at t - h, instead of the plant's position against the
        reference at t.
    """
    if not believed:
        return true_tracking_error(result)
    Xd = _stack(result, "traj.X_d[{}]", 3)
    return np.linalg.norm(_stack(result, "ctrl.X_est[{}]", 3) - _step_earlier(Xd), axis=1)


def estimation_error(result: np.ndarray) -> np.ndarray:
    """``|X_est(t) - X(t - h)|`` per sample (m): how far the controller's position is from the
    platform's at the instant it stands for (zero with the tracker's measurement)."""
    return np.linalg.norm(_stack(result, "ctrl.X_est[{}]", 3)
                          - _step_earlier(_stack(result, "plant.platform.r[{}]", 3)), axis=1)


def plant_and_model(run: LoopRun) -> dict[str, dict]:
    """The plant's parameters beside the controller's nominal model's, by FMU name, where the
    two differ or the controller estimates them (``estimated``: the controller's payload and
    cable density at the end of the run, when it reports them)."""
    opts = run.options
    model = opts.context().robot.fmu_parameters()
    model["N_nodes"] = opts.param("ctrl.nodes", opts.nodes)
    given = opts.plant_values()
    table = load_table().by_name()
    plant = {n: given.get(n, table[n].start) for n in model}
    names = [n for n in model if plant[n] != model[n] or n in ("platform.m", "cable.rho")]
    out = {"plant": {n: plant[n] for n in names}, "model": {n: model[n] for n in names}}
    r = run.result
    estimated = {name: float(r[column][-1]) for name, column in (
        ("platform.m", "ctrl.m_hat"), ("cable.rho", "ctrl.rho_hat"))
        if len(r) and column in r.dtype.names}
    if estimated:
        out["estimated"] = estimated
    return out


def loop_metrics(run: LoopRun) -> dict:
    """The metrics of ``run`` (the keys of ``metrics.json``).

    ``turning_point_errors_m``: for each interior waypoint, the largest ``|X - X_d|`` within 1 s
    either side of the time the platform should be there (the overshoot of the paper's Fig. 7).
    ``mean_error_estimate_m``: the mean error as the controller sees it
    (:func:`tracking_error` with ``believed``); ``max_estimation_error_m``: the largest
    :func:`estimation_error`; both None for a controller without ``X_est``.
    """
    r, opts = run.result, run.options
    what = {
        "planner": opts.planner, "controller": opts.controller, "observer": opts.observer,
        "dob": bool(opts.param("obs.enabled", False)), "psi_s": opts.param("obs.psi"),
        "cable_density_kg_m": opts.cable_density, "measure": opts.param("ctrl.measure"),
        "nodes": opts.nodes, "step_s": opts.step, "gust_N": opts.gust, "noise_rad_s": opts.noise,
        "torque_disturbance_Nm": opts.torque_disturbance,
    }
    outcome = {
        "wall_time_s": float(run.wall_time_s),
        "completed": run.error is None,
        "status": "completed" if run.error is None else "failed",
    }
    if len(r) == 0:  # failed before its first sample (in initialization): nothing measured
        return {**what, **outcome, "failed_at_s": None, "error": run.message}
    t = r["time"]
    e = tracking_error(r)
    corners = np.cumsum(opts.durations)[:-1]
    turning = [float(e[(t >= c - 1.0) & (t <= c + 1.0)].max()) if t[-1] >= c else None
               for c in corners]
    head = headline(r)  # the numbers a notebook's summary of the run shows too
    T_pulley = _stack(r, "plant.cable[{}].T_pulley", 4)
    tau_cmd = np.stack([r[name] for name in run.command], axis=1)
    acc = _stack(r, "plant.platform.a[{}]", 3)
    dt = np.diff(t)
    jerk = np.linalg.norm(np.diff(acc, axis=0), axis=1) / dt if len(t) > 1 else np.zeros(1)
    estimated = "ctrl.X_est[1]" in r.dtype.names
    return {
        **what,
        "plant_and_model": plant_and_model(run),
        "turning_point_times_s": corners.tolist(),
        "turning_point_errors_m": turning,
        "final_error_m": head["final_error_m"],
        "mean_error_m": head["mean_error_m"],
        "max_error_m": head["max_error_m"],
        "mean_error_estimate_m": float(tracking_error(r, believed=True).mean())
        if estimated else None,
        "max_estimation_error_m": float(estimation_error(r).max()) if estimated else None,
        "tension_min_N": head["tension_min_N"],
        "tension_max_N": head["tension_max_N"],
        "torque_max_abs_Nm": float(np.abs(tau_cmd).max()),
        "max_tension_step_N": float(np.abs(np.diff(T_pulley, axis=0)).max()) if len(t) > 1
        else 0.0,
        "max_jerk_mps3": float(jerk.max()),
        "slack_fraction": head["slack_fraction"],
        "saturation_fraction": head["saturation_fraction"],
        "sim_time_s": float(t[-1] - t[0]),
        **outcome,
        "failed_at_s": None if run.error is None else float(t[-1]),
        "error": run.message,
    }
