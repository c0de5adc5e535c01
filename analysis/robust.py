"""Robust stability of the disturbance observer: ||Delta(s) Q(s)||inf < 1 (eq. 12) with
Delta = (Gp - Gn)/Gn, for families of practical drive models Gp, and the psi range.

Traps handled (DESIGN.md section 5): ``control.linfnorm`` is the L-inf norm and does not see
instability, so the poles of Delta and Q are checked separately; ``minreal`` is applied to
Delta Q first (uncancelled integrators give inf); the norm is cross-checked on a dense grid.
The verdict is strict: robustly stable only if both are stable and the norm is below 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from analysis.qfilter import q_tf
from cosim.control.filters import q_filter, tustin
from cosim.robot import CameraRobot

__all__ = [
    "RobustResult",
    "delta",
    "drive_family",
    "hinf_norm",
    "nominal_drive",
    "psi_sweep",
    "robust_stability",
    "siso_response",
]


def nominal_drive(robot: CameraRobot | None = None, motor: int = 0) -> ct.TransferFunction:
    """Gn(s) = 1 / (A s + C): torque to speed of the nominal motor (eq. 6 without the cable)."""
    robot = robot or CameraRobot.paper()
    return ct.tf([1.0], [robot.motor_A[motor], robot.motor_C[motor]])


def delta(gp: ct.LTI, gn: ct.LTI) -> ct.LTI:
    """Multiplicative uncertainty Delta = (Gp - Gn) / Gn = Gp/Gn - 1, reduced."""
    return ct.minreal(ct.tf(gp) / ct.tf(gn) - 1, verbose=False)


def siso_response(sys: ct.LTI, w: np.ndarray) -> np.ndarray:
    """Frequency response of a SISO system on the grid w (rad/s), vectorised."""
    return np.asarray(sys(1j * np.asarray(w), squeeze=True)).reshape(-1)


def _stable(sys: ct.LTI, tol: float = 1e-9) -> bool:
    poles = sys.poles()
    return bool(np.all(poles.real < -tol * max(1.0, np.abs(poles).max(initial=1.0))))


def hinf_norm(sys: ct.LTI, grid: np.ndarray | None = None) -> tuple[float, float, float]:
    """(linfnorm, the frequency where it is reached, the dense-grid maximum)."""
    norm, freq = ct.linfnorm(ct.minreal(sys, verbose=False))
    if grid is None:
        scale = max(np.abs(sys.poles()).max(initial=1.0), np.abs(sys.zeros()).max(initial=1.0))
        grid = np.logspace(-4, 2, 20001) * scale
    mags = np.abs(siso_response(sys, grid))
    return float(norm), float(freq), float(mags.max())


@dataclass(frozen=True)
class RobustResult:
    """Verdict of eq. (12) for one Gp and one psi."""

    psi: float
    hinf_norm: float
    hinf_grid: float
    frequency: float
    delta_stable: bool
    q_stable: bool
    robustly_stable: bool


def robust_stability(gp: ct.LTI, gn: ct.LTI, psi: float) -> RobustResult:
    """||Delta Q||inf < 1 with Delta and Q stable (strict verdict)."""
    d = delta(gp, gn)
    q = q_tf(psi)
    dq = ct.minreal(d * q, verbose=False)
    norm, freq, grid = hinf_norm(dq)
    ds, qs = _stable(d), _stable(q)
    return RobustResult(psi, norm, grid, freq, ds, qs, bool(ds and qs and norm < 1.0))


def drive_family(robot: CameraRobot | None = None, motor: int = 0, step: float = 1e-3,
                 inertia: tuple[float, ...] = (0.8, 1.0, 1.25),
                 friction: tuple[float, ...] = (0.7, 1.0, 1.5),
                 reflected_inertia: float = 0.0, delay_steps: float = 1.5,
                 lag: float = 0.0) -> dict[str, ct.LTI]:
    """Practical drive models Gp around Gn: inertia and friction scaled, the inertia the cable
    and platform reflect onto the winch (kg m^2, added to A), the sampling delay of the
    observer loop (``delay_steps`` communication steps, as a 3rd-order Pade) and an actuator
    lag (s)."""
    robot = robot or CameraRobot.paper()
    A, C = robot.motor_A[motor], robot.motor_C[motor]
    dnum, dden = ct.pade(delay_steps * step, 3) if delay_steps > 0 else ([1.0], [1.0])
    delay = ct.tf(dnum, dden)
    act = ct.tf([1.0], [lag, 1.0]) if lag > 0 else ct.tf([1.0], [1.0])
    family = {}
    for ki in inertia:
        for kc in friction:
            gp = ct.tf([1.0], [ki * A + reflected_inertia, kc * C]) * delay * act
            family[f"A x{ki:g}, C x{kc:g}"] = gp
    return family


def discrete_norm(gp: ct.LTI, gn: ct.LTI, psi: float, step: float) -> float:
    """max over w < pi/h of |Delta(j w) Qd(e^{j w h})| with Qd the Tustin filter the observer
    runs (the sampled loop's version of eq. 12)."""
    b, a = tustin(*q_filter(psi), step)
    w = np.logspace(-2, np.log10(np.pi / step * 0.999), 4000)
    z = np.exp(1j * w * step)
    qd = np.polyval(b[::-1], 1 / z) / np.polyval(a[::-1], 1 / z)  # b, a in powers of z^-1
    return float(np.abs(siso_response(delta(gp, gn), w) * qd).max())


def psi_sweep(family: dict[str, ct.LTI], gn: ct.LTI, psis: np.ndarray, step: float,
              disturbance_frequency: float = 1.0, attenuation: float = 0.1) -> dict:
    """Worst ||Delta Q||inf over the family for each psi (continuous and Tustin-sampled), the
    range where it is below 1, and a recommendation.

    The low end of the range comes from robustness; the high end from performance: 1 - Q
    must attenuate disturbances at ``disturbance_frequency`` (rad/s) to ``attenuation``.
    The recommended psi is the smallest in the range with a 30 % robustness margin (worst
    norm <= 0.7) and at least 5 communication steps.
    """
    worst, worst_d = [], []
    for psi in psis:
        results = [robust_stability(gp, gn, psi) for gp in family.values()]
        worst.append(max(r.hinf_norm if r.delta_stable else np.inf for r in results))
        worst_d.append(max(discrete_norm(gp, gn, psi, step) for gp in family.values()))
    worst, worst_d = np.array(worst), np.array(worst_d)
    one_minus_q = np.array([abs(1 - q_tf(p)(1j * disturbance_frequency)) for p in psis])
    ok = (worst < 1) & (worst_d < 1) & (psis >= 2 * step) & (one_minus_q <= attenuation)
    margin = ok & (np.maximum(worst, worst_d) <= 0.7) & (psis >= 5 * step)
    rng = [float(psis[ok].min()), float(psis[ok].max())] if ok.any() else None
    rec = float(psis[margin].min()) if margin.any() else None
    noise = [float(hinf_norm(ct.minreal(q_tf(p) / gn, verbose=False))[0]) for p in psis]
    return {"psi_s": psis.tolist(), "worst_norm": worst.tolist(),
            "worst_norm_sampled": worst_d.tolist(),
            "one_minus_q_at_disturbance": one_minus_q.tolist(),
            "noise_to_torque_gain_Nms": noise, "robustly_stable": ok.tolist(),
            "psi_range_s": rng, "recommended_psi_s": rec}
