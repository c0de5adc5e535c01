"""The platform modes of the plant FMU itself, against :mod:`analysis.design.platform_modes`.

Two sides independent of the analytic stiffness, both on massless cables (``N_nodes = 0``) at the
FMU's initial equilibrium with the holding torques applied:

- :func:`linearized_frequencies`: the eigenvalues of the Model Exchange linearization
  (:func:`analysis.design.linearize.linearize_plant`); drives locked is the platform block with
  the motor states removed (phi fixed exactly).
- :func:`free_vibration`: a Co-Simulation run after a short force (and torque) pulse shaped to
  start one mode; its frequency is fitted to the response projected on that mode's shape.
  Drives locked is emulated by a huge rotor inertia: at constant torque the motors then
  accelerate by K_phi,r dr / A, and the locked system is the limit A -> infinity (the error in
  omega^2 is of order (r_w/n)^2 EA / (L0 A), 1e-12 of it at A = 1e9 kg m^2).

Both are run undamped (``motor[i].C`` and ``cable.c`` set to 0, Coulomb friction is 0 by
default): the analytic modes are those of the conservative system, and with the dampers in, a
damped eigenvalue's ``|lambda|`` or imaginary part is not the undamped frequency exactly (the
damping is non-proportional); the undamped response is also stationary, which keeps the
sinusoid fit clean. :func:`damped_frequencies` gives the FMU's Table 1 damping for the record.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from analysis.design.linearize import LinearPlant, linearize_plant
from analysis.design.platform_modes import Drives, platform_modes
from cosim.loop.plant import Plant, per_axis, per_cable
from fmus import plant_fmu

__all__ = ["FreeVibration", "cosim_frequencies", "damped_frequencies", "fit_frequency",
           "free_vibration", "linearized_frequencies", "undamped", "with_pose"]

MAX_NODES = 10  # the build linearize_plant uses by default (N_nodes = 0 runs on any)
LOCKED_INERTIA = 1.0e9  # kg m^2: a rotor that does not turn within the run (see module doc)


def with_pose(pose: np.ndarray | list[float], parameters: dict | None = None) -> dict:
    """FMU parameters with the start position ``platform.r_start`` at ``pose``."""
    return {**(parameters or {}),
            **dict(zip(per_axis("platform.r_start[{k}]"), map(float, pose), strict=True))}


def undamped(parameters: dict | None = None) -> dict:
    """FMU parameters with the motor friction and the cable damping set to zero."""
    return {**(parameters or {}), "cable.c": 0.0,
            **dict.fromkeys(per_cable("motor[{i}].C"), 0.0),
            **dict.fromkeys(per_cable("motor[{i}].tau_coulomb"), 0.0)}


@cache
def _linearize(items: tuple) -> LinearPlant:
    return linearize_plant(dict(items), max_nodes=MAX_NODES, n_nodes=0)


def _eigenvalues(parameters: dict, drives: Drives) -> np.ndarray:
    lin = _linearize(tuple(sorted(parameters.items())))
    keep = (np.arange(len(lin.state_names)) if drives == "free" else
            [n for n, name in enumerate(lin.state_names) if name.startswith("platform.")])
    return np.linalg.eigvals(lin.A[np.ix_(keep, keep)])


def linearized_frequencies(pose: np.ndarray | list[float], parameters: dict | None = None,
                           drives: Drives = "locked") -> np.ndarray:
    """Natural frequencies (rad/s, ascending) of the FMU's linearization at ``pose``, undamped.

    The eigenvalues come in pairs +-i omega (real parts at the level of the difference
    error); omega is ``|lambda|`` of the upper half-plane ones.
    """
    lam = _eigenvalues(undamped(with_pose(pose, parameters)), drives)
    return np.sort(np.abs(lam[lam.imag > 0]))


def damped_frequencies(pose: np.ndarray | list[float], parameters: dict | None = None,
                       drives: Drives = "locked") -> np.ndarray:
    """``|lambda|`` (rad/s, ascending) of the oscillatory eigenvalues with the FMU's own damping."""
    lam = _eigenvalues(with_pose(pose, parameters), drives)
    return np.sort(np.abs(lam[lam.imag > 0]))


def fit_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Frequency (rad/s) of the sinusoid ``a cos(w t) + b sin(w t) + c`` that fits ``y`` best.

    The start is the peak of the Hann-windowed, 16x zero-padded spectrum; the fit is a bounded
    1-D search over w, the amplitudes being linear least squares at each w (variable
    projection), within one bin of the peak.
    """
    y = y - y.mean()
    n = 16 * len(t)
    dt = t[1] - t[0]
    spectrum = np.abs(np.fft.rfft(y * np.hanning(len(t)), n))
    spectrum[0] = 0.0
    w_peak = 2 * np.pi * np.fft.rfftfreq(n, dt)[spectrum.argmax()]
    bin_width = 2 * np.pi / (t[-1] - t[0])

    def residual(w: float) -> float:
        X = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
        return float(np.linalg.lstsq(X, y, rcond=None)[1].sum())

    lo, hi = max(w_peak - bin_width, 0.5 * w_peak), w_peak + bin_width
    return float(minimize_scalar(residual, bounds=(lo, hi), method="bounded",
                                 options={"xatol": 1e-10 * w_peak}).x)


@dataclass(frozen=True)
class FreeVibration:
    """A free-vibration Co-Simulation of one mode and the frequency fitted to it.

    Attributes
    ----------
    mode : int
        0-based index of the analytic mode the pulse was shaped to excite.
    t : ndarray (n,)
        Times after the pulse (s).
    q : ndarray (n, 3 or 7)
        Platform displacement from the equilibrium (m), then (drives free) the motor angles.
    modal : ndarray (n, 3 or 7)
        ``q`` projected on the analytic mode shapes (``shapes.T M q``).
    omega : float
        Frequency fitted to the excited mode's modal coordinate (rad/s).
    """

    mode: int
    t: np.ndarray
    q: np.ndarray
    modal: np.ndarray
    omega: float


def free_vibration(pose: np.ndarray | list[float], mode: int, parameters: dict | None = None,
                   drives: Drives = "free", duration: float = 60.0, h: float = 0.01,
                   h_internal: float = 2e-3, amplitude: float = 5e-3) -> FreeVibration:
    """Co-simulate the undamped plant at ``pose`` after a pulse and fit the mode's frequency.

    The pulse is the impulse ``M shapes[:, mode] * amplitude * omega`` over the first step
    (platform force and, drives free, motor torques on top of the holding torques): on the
    linear system it starts that mode alone, with modal amplitude ``amplitude``. The analytic
    shape only selects the mode; its frequency comes from the response.

    Parameters
    ----------
    pose : array (3,)
        Start position (m); the FMU starts there in equilibrium, held by its holding torques.
    mode : int
        0-based index of the analytic mode (ascending frequency).
    parameters : dict, optional
        Further FMU parameters (Table 1 otherwise).
    drives : {"locked", "free"}
        ``"locked"``: rotor inertias of :data:`LOCKED_INERTIA`, only the platform recorded.
    duration, h : float
        Recorded time after the pulse and communication step (s): 60 s are 4 periods of the
        slowest pendulum mode of free drives.
    h_internal : float
        The FMU's RK4 step (s); 2 ms keeps its phase error near 1e-6 at the fastest mode.
    amplitude : float
        Modal amplitude (m kg^0.5): about 1 mm of platform motion, 0.2 rad on a motor.

    Returns
    -------
    FreeVibration
    """
    params = {**undamped(with_pose(pose, parameters)), "N_nodes": 0, "h_internal": h_internal}
    if drives == "locked":
        params.update(dict.fromkeys(per_cable("motor[{i}].A"), LOCKED_INERTIA))
    modes = platform_modes(pose, params, drives)
    pulse = modes.M @ modes.shapes[:, mode] * amplitude * modes.omega[mode] / h
    steps = round(duration / h)
    with Plant(params, fmu=plant_fmu(max_nodes=MAX_NODES), name="free-vibration") as plant:
        plant.initialize()
        hold = plant.hold()
        phi = plant.real_access(per_cable("motor[{i}].phi"))
        r0 = plant.r.get().copy()
        plant.F_ext.set(pulse[:3])
        if drives == "free":
            plant.tau.set(hold + pulse[3:])
        plant.advance(h)
        plant.F_ext.set(np.zeros(3))
        plant.tau.set(hold)
        rows = np.empty((steps + 1, 7))
        for n in range(steps + 1):
            if n:
                plant.advance(h)
            rows[n, :3], rows[n, 3:] = plant.r.get() - r0, phi.get()
    q = rows[:, :3] if drives == "locked" else rows
    t = h * np.arange(steps + 1)
    modal = q @ (modes.M @ modes.shapes)
    return FreeVibration(mode, t, q, modal, fit_frequency(t, modal[:, mode]))


def cosim_frequencies(pose: np.ndarray | list[float], parameters: dict | None = None,
                      drives: Drives = "locked") -> np.ndarray:
    """Frequencies (rad/s) fitted to one free-vibration run per mode, in the analytic order."""
    n = 3 if drives == "locked" else 7
    return np.array([free_vibration(pose, j, parameters, drives).omega for j in range(n)])


def comparison(poses: dict[str, np.ndarray], parameters: dict | None = None) -> list[dict]:
    """Analytic, linearized and co-simulated frequencies (rad/s) per pose and drive state.

    Returns one dict per (pose, drives) with the keys ``pose``, ``name``, ``drives``,
    ``analytic`` (exact EA/L0), ``chord`` (the EA/L form), ``linearized``, ``cosim`` and
    ``damped`` (``|lambda|`` with the FMU's damping), lists in the analytic modes' order.
    """
    rows = []
    for name, pose in poses.items():
        for drives in ("locked", "free"):
            rows.append({
                "name": name, "pose": np.asarray(pose, dtype=float).tolist(), "drives": drives,
                **{key: values.tolist() for key, values in (
                    ("analytic", platform_modes(pose, parameters, drives).omega),
                    ("chord", platform_modes(pose, parameters, drives, elastic="chord").omega),
                    ("linearized", linearized_frequencies(pose, parameters, drives)),
                    ("cosim", cosim_frequencies(pose, parameters, drives)),
                    ("damped", damped_frequencies(pose, parameters, drives)))}})
    return rows


def comparison_figure(rows: list[dict], path: Path) -> Path:
    """Frequencies (top) and their relative differences to the analytic ones (bottom), drives
    locked (left) and free (right); writes ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(row["name"] for row in rows))
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex="col")
    styles = {"linearized": ("x", "FMU linearization (ME)"),
              "cosim": ("+", "free-vibration co-simulation"),
              "chord": ("1", "EA/L instead of EA/L0"),
              "damped": ("3", "|lambda| with Table 1 damping")}
    for col, drives in enumerate(("locked", "free")):
        top, bottom = axes[0, col], axes[1, col]
        for p, name in enumerate(names):
            row = next(r for r in rows if r["name"] == name and r["drives"] == drives)
            a = np.array(row["analytic"])
            x = p + np.linspace(-0.3, 0.3, a.size)
            top.plot(x, a / (2 * np.pi), "o", mfc="none", color="k",
                     label="analytic (EA/L0)" if p == 0 else None)
            for key, (marker, label) in styles.items():
                err = np.abs(np.array(row[key]) / a - 1)
                if key in ("linearized", "cosim"):
                    top.plot(x, np.array(row[key]) / (2 * np.pi), marker, ms=9,
                             color=f"C{list(styles).index(key)}",
                             label=label if p == 0 else None)
                bottom.semilogy(x, np.maximum(err, 1e-12), marker, ms=9,
                                color=f"C{list(styles).index(key)}",
                                label=label if p == 0 else None)
        bottom.axhline(5e-3, color="r", lw=0.8, ls="--", label="0.5 %" if col == 0 else None)
        if drives == "free":  # slow pendulum modes and fast winch modes
            top.set_yscale("log")
        top.set_title(f"drives {drives}: {'3' if drives == 'locked' else '7'} modes per pose")
        top.set_ylabel("natural frequency (Hz)")
        bottom.set_ylabel("|f / f_analytic - 1|")
        bottom.set_xticks(range(len(names)), names)
        top.grid(alpha=0.3, which="both")
        bottom.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle("Platform modes on massless cables (N_nodes = 0), undamped")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(out: Path) -> None:
    """Write ``platform_modes.json`` and ``platform_modes.png`` for the paper's triangle
    p1-p3 (p1 is Table 1's start pose) and a high pose."""
    from cosim.robot import CameraRobot
    from cosim.robot.trajectory import paper_triangle

    robot = CameraRobot.paper()
    corners = paper_triangle()[0][:3]
    poses = {f"p{n + 1}": p for n, p in enumerate(corners)}
    if not any(np.array_equal(robot.start, p) for p in corners):
        poses["start"] = robot.start
    # a high pose off the diagonals (the statics refuse the exact centre, see the report)
    poses["high"] = np.array([25.0, 12.0, 16.0])
    out.mkdir(parents=True, exist_ok=True)
    rows = comparison(poses)
    (out / "platform_modes.json").write_text(json.dumps(rows, indent=1))
    comparison_figure(rows, out / "platform_modes.png")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "."))
