"""The observer design report: ||Delta Q||inf over a family of practical drive models (parametric,
sampling delay, and the plant FMU linearized at a pose), the psi range, figures, dob.json."""

from __future__ import annotations

import json
from pathlib import Path

import control as ct
import numpy as np

from analysis.design.qfilter import bode_figure, q_facts, q_tf
from analysis.design.robust import (
    ModalModel,
    delta_q_response,
    drive_family,
    nominal_drive,
    observer_loop_eigenvalues,
    psi_sweep,
)
from cosim.loop.options import LoopOptions

__all__ = ["check_designable", "dob_design", "fmu_models"]


def check_designable(options: LoopOptions) -> None:
    """ValueError unless the loop of ``options`` has an observer with a psi to design."""
    if options.param("obs.psi") is None:
        raise ValueError("dob-design designs the observer's psi, and this loop has "
                         + ("no observer" if options.observer is None else
                            f"an observer ({options.observer}) without a parameter psi"))


def _linearized(pose: np.ndarray | None, options: LoopOptions):
    from analysis.design.linearize import linearize_plant

    params = options.plant_values()
    n_nodes = int(params.pop("N_nodes"))
    if pose is not None:
        params.update({f"platform.r_start[{k + 1}]": float(pose[k]) for k in range(3)})
    return linearize_plant(params, max_nodes=max(n_nodes, 1), n_nodes=n_nodes)


def fmu_models(lin, step: float) -> dict[str, ModalModel]:
    """Torque-i -> speed-i models of the linearized plant FMU (all four motors), each with the
    loop's delay of 1.5 communication steps ``step`` (s): the Delta of the small-gain test on
    the FMU (shared by ``dob-design`` and the interactive design)."""
    return {f"FMU motor {i}": ModalModel.from_state_space(lin.siso(i), delay=1.5 * step)
            for i in range(1, 5)}


def dob_design(out: Path, psis: list[float] | None = None, pose: np.ndarray | None = None,
               options: LoopOptions | None = None, with_fmu: bool = True,
               poses: np.ndarray | None = None) -> dict:
    """Write ``dob.json`` and the figures into ``out``; return the report dictionary.

    ``options`` is the loop to design the observer for (default the paper's: Table 1's cables,
    its controller and observer); its cable density, damping, nodes, step, controller (with
    its winch damping) and observer are what is linearized. The family holds the parametric
    drive models and, with ``with_fmu``, the plant FMU linearized at ``pose`` (torque i ->
    speed i, with the cables and platform on the winch).
    The ``*_parametric`` entries give the range of the parametric family alone: the FMU models
    carry the lightly damped cable resonances, for which the small-gain condition (sufficient,
    not necessary) fails at every psi. The ``eigen_*`` entries are the exact check on the same
    linearized plant: the eigenvalues of the drive observers closed around it (with the
    controller's winch damping, the null-space projection and the 1.5-step sampling delay as a
    Pade); ``psi_range_eigen_s`` is the contiguous range of psi, up to the largest stable one,
    where they all lie in the left half-plane.

    The decisive check (``psi_range_s``, ``recommended_psi_s``) is the sampled loop exactly as
    it runs (:mod:`analysis.design.sampled_loop`: plant FMU linearized and ZOH-sampled, the
    controller and observer slaves linearized through their own step, Gauss-Seidel order), with the
    platform's PD loop closed, at every operating point of ``poses`` (default the paper's
    triangle p1, p2, p3; ``pose`` alone gives one): the psi for which its growth rate is below
    :data:`analysis.design.sampled_loop.GROWTH_TOLERANCE` everywhere. The small-gain verdicts stay
    in ``robustly_stable`` / ``psi_range_small_gain_s``. The full-loop small-gain condition
    (Gp the drive with the PD loop closed) needs that loop stable without the observer:
    ``pd_loop_growth_rate_1_s`` > 0 means Delta is unstable and the condition fails at every psi.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    options = LoopOptions() if options is None else options
    check_designable(options)
    rho, step = options.cable_density, options.step
    winch_damping = float(options.param("ctrl.winch_damping", 0.0))
    robot = options.context().robot
    gn = nominal_drive(robot)
    family = drive_family(robot, step=step)
    lin = _linearized(pose, options) if with_fmu else None
    if lin is not None:
        family.update(fmu_models(lin, step))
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
    loops = None
    if with_fmu:
        points = (np.asarray(poses, dtype=float) if poses is not None else
                  np.atleast_2d(pose) if pose is not None else _triangle_poses())
        loops = _sampled_loops(points, options, grid)
    report = {"psi_s": sweep["psi_s"], "hinf_norm_DeltaQ": sweep["worst_norm"],
              "hinf_norm_DeltaQ_sampled": sweep["worst_norm_sampled"],
              "robustly_stable": sweep["robustly_stable"],
              "psi_range_small_gain_s": sweep["psi_range_s"],
              "recommended_psi_small_gain_s": sweep["recommended_psi_s"],
              **(loops or {"psi_range_s": sweep["psi_range_s"],
                           "recommended_psi_s": sweep["recommended_psi_s"],
                           "recommended_psi_reason": "small-gain test over the parametric "
                           "drive models (no FMU models asked for)"}),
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
    if report["recommended_psi_s"]:
        f = q_facts(q_tf(report["recommended_psi_s"]))
        report["q_facts_at_recommended"] = {"peak": f.peak, "peak_rad_s": f.peak_frequency,
                                            "bandwidth_3db_rad_s": f.bandwidth_3db}
    (out / "dob.json").write_text(json.dumps(report, indent=2))
    # the figures at the psi the command recommends (the decisive check's), else the
    # small-gain test's, else the grid's middle
    shown = (report["recommended_psi_s"] or sweep["recommended_psi_s"]
             or float(grid[len(grid) // 2]))
    _figures(out, family, gn, grid, sweep, shown)
    return report


def _triangle_poses() -> np.ndarray:
    from cosim.robot.trajectory import paper_triangle

    waypoints, _ = paper_triangle()
    return np.unique(waypoints, axis=0)


def _sampled_loops(poses: np.ndarray, options: LoopOptions, grid: np.ndarray) -> dict:
    """Growth rates of the sampled loop at each pose; the stable psi range over all poses
    and the recommendation with its reason."""
    from analysis.design.sampled_loop import GROWTH_TOLERANCE, growth_rates, operating_point

    per_pose = []
    for pose in poses:
        rates = growth_rates(operating_point(pose, options), list(grid))
        per_pose.append({"pose_m": [float(v) for v in pose], **rates})
    full = np.max([p["full"] for p in per_pose], axis=0)
    observer = np.max([p["observer"] for p in per_pose], axis=0)
    ok = [bool(v <= GROWTH_TOLERANCE) for v in full]
    rng = _top_interval(grid, ok)
    if rng is not None:
        lo, hi = np.log(rng[0]), np.log(rng[1])
        centre = grid[np.argmin(np.abs(np.log(grid) - (lo + hi) / 2))]
        rec, reason = float(centre), (
            f"the middle (in log psi) of the range where the sampled full loop (PD closed) is "
            f"stable at all {len(poses)} poses")
    else:
        n = int(np.argmin(full))
        rec, reason = float(grid[n]), (
            f"no psi makes the sampled full loop stable at every pose; this one grows slowest "
            f"(worst {full[n]:.3g} 1/s, doubling time {np.log(2) / full[n]:.0f} s, against "
            f"{max(p['pd_only'] for p in per_pose):.3g} 1/s without the observer)")
    pd = max(p["pd_only"] for p in per_pose)
    return {"psi_range_s": rng, "recommended_psi_s": rec, "recommended_psi_reason": reason,
            "psi_range_basis": "eigenvalues of the sampled full loop (plant FMU, controller "
                               "and observer slaves linearized, ZOH, Gauss-Seidel order)",
            "full_loop_growth_rate_1_s": full.tolist(),
            "observer_loop_growth_rate_1_s": observer.tolist(),
            "psi_range_observer_loop_s": _top_interval(
                grid, [bool(v <= GROWTH_TOLERANCE) for v in observer]),
            "pd_loop_growth_rate_1_s": float(pd),
            # Gp with the PD loop closed has the PD loop's poles: unstable -> Delta unstable
            "full_loop_small_gain_holds": False if pd > GROWTH_TOLERANCE else None,
            "full_loop_small_gain_reason": (
                f"the PD loop alone is unstable (growth {pd:.3g} 1/s), so Delta of the drive "
                "with the PD closed is unstable and ||Delta Q||inf < 1 cannot certify any psi"
                if pd > GROWTH_TOLERANCE else "not evaluated: the PD loop alone is stable "
                "here; the eigenvalues above are the exact answer"),
            "growth_tolerance_1_s": GROWTH_TOLERANCE,
            "operating_points": per_pose}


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


def _figures(out: Path, family: dict, gn: ct.LTI, grid: np.ndarray, sweep: dict,
             psi: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = np.logspace(-1, 4, 600)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, gp in family.items():
        ax.loglog(w, np.abs(delta_q_response(gp, gn, psi, w)), lw=0.8, label=name)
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
