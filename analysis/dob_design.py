"""The observer design report: ||Delta Q||inf over a family of practical drive models (parametric,
sampling delay, and the plant FMU linearized at a pose), the psi range, figures, dob.json."""

from __future__ import annotations

import json
from pathlib import Path

import control as ct
import numpy as np

from analysis.qfilter import bode_figure, q_facts, q_tf
from analysis.robust import (
    ModalModel,
    drive_family,
    nominal_drive,
    observer_loop_eigenvalues,
    psi_sweep,
    siso_response,
)
from cosim.robot import CameraRobot

__all__ = ["dob_design"]


def _linearized(pose: np.ndarray | None, rho: float, damping: float):
    from analysis.linearize import linearize_plant

    params = {"cable.rho": rho, "cable.c": damping}
    if pose is not None:
        params.update({f"platform.r_start[{k + 1}]": float(pose[k]) for k in range(3)})
    return linearize_plant(params)


def _fmu_models(lin, step: float) -> dict[str, ModalModel]:
    """Torque-i -> speed-i models of the linearized plant FMU (all four motors)."""
    return {f"FMU motor {i}": ModalModel.from_state_space(lin.siso(i), delay=1.5 * step)
            for i in range(1, 5)}


def dob_design(out: Path, psis: list[float] | None = None, pose: np.ndarray | None = None,
               rho: float = 0.456, damping: float = 20.0, step: float = 1e-3,
               with_fmu: bool = True, winch_damping: float = 0.02) -> dict:
    """Write ``dob.json`` and the figures into ``out``; return the report dictionary.

    The family holds the parametric drive models and, with ``with_fmu``, the plant FMU
    linearized at ``pose`` (torque i -> speed i, with the cables and platform on the winch).
    The ``*_parametric`` entries give the range of the parametric family alone: the FMU models
    carry the lightly damped cable resonances, for which the small-gain condition (sufficient,
    not necessary) fails at every psi. The ``eigen_*`` entries are the exact check on the same
    linearized plant: the eigenvalues of the drive observers closed around it (with the
    controller's winch damping, the null-space projection and the 1.5-step sampling delay as a
    Pade); ``psi_range_eigen_s`` is the contiguous range of psi, up to the largest stable one,
    where they all lie in the left half-plane.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = CameraRobot.paper().replace(cable_rho=rho)
    gn = nominal_drive(robot)
    family = drive_family(robot, step=step)
    lin = _linearized(pose, rho, damping) if with_fmu else None
    if lin is not None:
        family.update(_fmu_models(lin, step))
    grid = np.array(sorted(psis)) if psis else np.logspace(-3, 0, 31)
    eigen = None
    if lin is not None:
        X = robot.start if pose is None else np.asarray(pose, dtype=float)
        h = robot.null_vector(X)
        scale = float(np.abs(lin.poles()).max())
        eigen = [float(observer_loop_eigenvalues(lin.A, lin.B, lin.C, robot, p, winch_damping,
                                                 h, delay=1.5 * step).real.max())
                 for p in grid]
        eigen_ok = [e <= 1e-8 * scale for e in eigen]
    parametric = psi_sweep(drive_family(robot, step=step), gn, grid, step)
    sweep = psi_sweep(family, gn, grid, step) if with_fmu else parametric
    report = {"psi_s": sweep["psi_s"], "hinf_norm_DeltaQ": sweep["worst_norm"],
              "hinf_norm_DeltaQ_sampled": sweep["worst_norm_sampled"],
              "robustly_stable": sweep["robustly_stable"], "psi_range_s": sweep["psi_range_s"],
              "recommended_psi_s": sweep["recommended_psi_s"],
              "psi_range_parametric_s": parametric["psi_range_s"],
              "recommended_psi_parametric_s": parametric["recommended_psi_s"],
              "hinf_norm_DeltaQ_parametric": parametric["worst_norm"],
              "eigen_max_real_1_s": eigen,
              "eigen_stable": None if eigen is None else eigen_ok,
              "psi_range_eigen_s": None if eigen is None else _top_interval(grid, eigen_ok),
              "winch_damping_Nms": winch_damping,
              "noise_to_torque_gain_Nms": sweep["noise_to_torque_gain_Nms"],
              "family": list(family), "pose_m": None if pose is None else list(map(float, pose)),
              "cable_density_kg_m": rho, "step_s": step,
              "q_facts_at_recommended": None}
    if sweep["recommended_psi_s"]:
        f = q_facts(q_tf(sweep["recommended_psi_s"]))
        report["q_facts_at_recommended"] = {"peak": f.peak, "peak_rad_s": f.peak_frequency,
                                            "bandwidth_3db_rad_s": f.bandwidth_3db}
    (out / "dob.json").write_text(json.dumps(report, indent=2))
    _figures(out, family, gn, grid, sweep)
    return report


def _top_interval(grid: np.ndarray, ok: list[bool]) -> list[float] | None:
    """The contiguous run of stable psi values that reaches the largest stable one."""
    idx = [i for i, v in enumerate(ok) if v]
    if not idx:
        return None
    hi = idx[-1]
    lo = hi
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    return [float(grid[lo]), float(grid[hi])]


def _figures(out: Path, family: dict, gn: ct.LTI, grid: np.ndarray, sweep: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    psi = sweep["recommended_psi_s"] or float(grid[len(grid) // 2])
    w = np.logspace(-1, 4, 600)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    q = q_tf(psi)
    for name, gp in family.items():
        dq = (siso_response(gp, w) / siso_response(gn, w) - 1) * siso_response(q, w)
        ax.loglog(w, np.abs(dq), lw=0.8, label=name)
    ax.axhline(1.0, color="k", lw=1.2)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel(f"|Delta Q| at psi = {psi:.3g} s")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "delta_q.png", dpi=100)
    plt.close(fig)
    bode_figure([grid[0], psi, grid[-1]], out / "bode_q.png")
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].semilogx(grid, sweep["worst_norm"], label="continuous")
    ax[0].semilogx(grid, sweep["worst_norm_sampled"], "--", label="Tustin-sampled")
    ax[0].axhline(1.0, color="k", lw=0.8)
    ax[0].set_xlabel("psi (s)")
    ax[0].set_ylabel("worst ||Delta Q||inf")
    ax[0].set_yscale("log")
    ax[0].legend()
    ax[1].loglog(grid, sweep["noise_to_torque_gain_Nms"])
    ax[1].set_xlabel("psi (s)")
    ax[1].set_ylabel("speed-noise to torque gain (N m s/rad)")
    fig.tight_layout()
    fig.savefig(out / "psi_sweep.png", dpi=100)
    plt.close(fig)
