"""Robust stability of the disturbance observer: ||Delta(s) Q(s)||inf < 1 (eq. 12) with
Delta = (Gp - Gn)/Gn, for families of practical drive models Gp, and the psi range.

Traps handled (see docs/library-notes.md): ``control.linfnorm`` is the L-inf norm and does not see
instability, so the poles of Delta and Q are checked separately; ``minreal`` is applied to
Delta Q first (uncancelled integrators give inf); the norm is cross-checked on a dense grid.
The verdict is strict: robustly stable only if both are stable and the norm is below 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from analysis.design.qfilter import q_tf
from cosim.control.element import LoopContext
from cosim.control.feedforward import FeedForwardController
from cosim.control.filters import q_filter, q_over_gn, tustin
from cosim.control.observer_stability import DRIVE_INERTIA_RANGE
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


# the loop's defaults, declared once in the schema
_STEP = LoopContext.model_fields["step"].default
_WINCH_DAMPING = FeedForwardController.Parameters.model_fields["winch_damping"].default

def nominal_drive(robot: CameraRobot | None = None, motor: int = 0) -> ct.TransferFunction:
    """Gn(s) = 1 / (A s + C): torque to speed of the nominal motor (eq. 6 without the cable)."""
    robot = robot or CameraRobot.paper()
    return ct.tf([1.0], [robot.motor_A[motor], robot.motor_C[motor]])


def delta(gp: ct.LTI, gn: ct.LTI) -> ct.LTI:
    """Multiplicative uncertainty Delta = (Gp - Gn) / Gn = Gp/Gn - 1, reduced."""
    return ct.minreal(ct.tf(gp) / ct.tf(gn) - 1, verbose=False)


def siso_response(sys: ct.LTI, w: np.ndarray) -> np.ndarray:
    """Frequency response of a SISO system on the grid w (rad/s), vectorised."""
    if isinstance(sys, ModalModel):
        return sys.response(w)
    return np.asarray(sys(1j * np.asarray(w), squeeze=True)).reshape(-1)


def delta_response(gp: ct.LTI, gn: ct.LTI, w: np.ndarray) -> np.ndarray:
    """Delta(j w) = Gp(j w) / Gn(j w) - 1 on the grid ``w`` (rad/s): the multiplicative
    uncertainty of the small-gain condition ||Delta Q||inf <= 1 (paper eq. 14)."""
    return siso_response(gp, w) / siso_response(gn, w) - 1


def delta_q_response(gp: ct.LTI, gn: ct.LTI, psi: float, w: np.ndarray) -> np.ndarray:
    """Delta(j w) Q(j w) on the grid ``w`` (rad/s), Q the observer's filter of eq. 13 at
    ``psi`` (s)."""
    return delta_response(gp, gn, w) * siso_response(q_tf(psi), w)


@dataclass(frozen=True)
class ModalModel:
    """A large SISO model (the plant FMU linearized: hundreds of lightly damped cable modes)
    kept as poles and residues, G(s) = sum r_k / (s - p_k) + d, times an exact delay.

    Transfer-function polynomials of that order are numerically useless and a dense-grid
    evaluation of (j w I - A)^-1 is too slow, so the response goes through the eigenvectors;
    the grid for norms includes every modal frequency so no resonance peak is stepped over.
    """

    poles: np.ndarray
    residues: np.ndarray
    d: float = 0.0
    delay: float = 0.0

    @classmethod
    def from_state_space(cls, sys: ct.StateSpace, delay: float = 0.0) -> ModalModel:
        lam, V = np.linalg.eig(np.asarray(sys.A))
        left = np.linalg.solve(V, np.asarray(sys.B)).ravel()
        right = (np.asarray(sys.C) @ V).ravel()
        return cls(lam, right * left, float(np.asarray(sys.D).ravel()[0]), delay)

    def response(self, w: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        g = (self.residues[None, :] / (s[:, None] - self.poles[None, :])).sum(axis=1) + self.d
        return g * np.exp(-s * self.delay)

    def modal_frequencies(self) -> np.ndarray:
        return np.unique(np.abs(self.poles.imag[self.poles.imag > 0]))

    def stable(self, tol: float = 1e-8) -> bool:
        """Stable, counting numerically-zero real parts of undamped cable modes as stable."""
        return bool(np.all(self.poles.real <= tol * np.abs(self.poles).max()))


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


def _modal_robust(gp: ModalModel, gn: ct.LTI, psi: float) -> RobustResult:
    w = np.unique(np.concatenate([np.logspace(-3, 5, 20001), gp.modal_frequencies()]))
    dq = delta_q_response(gp, gn, psi, w)
    n = int(np.argmax(np.abs(dq)))
    norm = float(np.abs(dq[n]))
    stable = gp.stable()
    return RobustResult(psi, norm, norm, float(w[n]), stable, True, bool(stable and norm < 1))


def robust_stability(gp: ct.LTI | ModalModel, gn: ct.LTI, psi: float) -> RobustResult:
    """||Delta Q||inf < 1 with Delta and Q stable (strict verdict). For a :class:`ModalModel`
    the norm is the maximum on a grid that contains every modal frequency."""
    if isinstance(gp, ModalModel):
        return _modal_robust(gp, gn, psi)
    d = delta(gp, gn)
    q = q_tf(psi)
    dq = ct.minreal(d * q, verbose=False)
    norm, freq, grid = hinf_norm(dq)
    ds, qs = _stable(d), _stable(q)
    return RobustResult(psi, norm, grid, freq, ds, qs, bool(ds and qs and norm < 1.0))


def drive_family(robot: CameraRobot | None = None, motor: int = 0, step: float = _STEP,
                 inertia: tuple[float, ...] = (DRIVE_INERTIA_RANGE[0], 1.0,
                                               DRIVE_INERTIA_RANGE[1]),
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
    if isinstance(gp, ModalModel):
        w = np.unique(np.concatenate([w, gp.modal_frequencies()[gp.modal_frequencies()
                                                               < np.pi / step]]))
    z = np.exp(1j * w * step)
    qd = np.polyval(b[::-1], 1 / z) / np.polyval(a[::-1], 1 / z)  # b, a in powers of z^-1
    return float(np.abs(delta_response(gp, gn, w) * qd).max())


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


def observer_loop_eigenvalues(A: np.ndarray, B: np.ndarray, C: np.ndarray, robot: CameraRobot,
                              psi: float, winch_damping: float = _WINCH_DAMPING,
                              null_vector: np.ndarray | None = None,
                              delay: float = 0.0) -> np.ndarray:
    """Eigenvalues of the real loop: the linearized plant (torques -> motor speeds; A, B, C)
    with the four drive observers closed around it (continuous Q and Q/Gn per motor, the
    controller's winch damping -winch_damping * omega, the null-space projection when
    ``null_vector`` is given; the outer platform loop frozen).

    u = P (Q u - (Q/Gn) omega) - K_w omega: the exact counterpart of the small-gain test on the
    same plant, so the two can be compared (the small-gain test is only sufficient). ``delay``
    (s) puts a 3rd-order Pade delay between the torque command and the plant (the sampled
    loop's 1.5 communication steps).
    """
    if delay > 0:
        pade = ct.ss(ct.tf(*ct.pade(delay, 3)))
        nd = pade.nstates
        Ad, Bd = np.kron(np.eye(4), np.asarray(pade.A)), np.kron(np.eye(4), np.asarray(pade.B))
        Cd, Dd = np.kron(np.eye(4), np.asarray(pade.C)), float(np.asarray(pade.D).ravel()[0])
        # augmented plant: x' = [x; w], w the delay states driven by the command
        n0 = A.shape[0]
        A = np.block([[A, B @ Cd], [np.zeros((4 * nd, n0)), Ad]])
        B = np.vstack([B * Dd, Bd])
        C = np.hstack([C, np.zeros((C.shape[0], 4 * nd))])
    q = ct.ss(q_tf(psi))
    blocks = []
    for i in range(4):
        qg = ct.ss(ct.tf(*q_over_gn(psi, robot.motor_A[i], robot.motor_C[i])))
        blocks.append((q, qg))
    n, nq, ng = A.shape[0], q.nstates, blocks[0][1].nstates
    P = np.eye(4) if null_vector is None else np.eye(4) - np.outer(null_vector, null_vector)
    N = n + 4 * (nq + ng)
    M = np.zeros((N, N))
    # u = P (Cq zq - Cg zg) - Kw C x   (both filters strictly proper: no algebraic loop)
    Ku = np.zeros((4, N))
    Ku[:, :n] = -winch_damping * C
    for i, (qi, gi) in enumerate(blocks):
        a, b = n + i * nq, n + 4 * nq + i * ng
        Ku[:, a:a + nq] += np.outer(P[:, i], np.asarray(qi.C).ravel())
        Ku[:, b:b + ng] -= np.outer(P[:, i], np.asarray(gi.C).ravel())
    M[:n, :n] = A
    M[:n] += B @ Ku
    for i, (qi, gi) in enumerate(blocks):
        a, b = n + i * nq, n + 4 * nq + i * ng
        M[a:a + nq, a:a + nq] += np.asarray(qi.A)
        M[a:a + nq] += np.outer(np.asarray(qi.B).ravel(), Ku[i])
        M[b:b + ng, b:b + ng] += np.asarray(gi.A)
        M[b:b + ng, :n] += np.outer(np.asarray(gi.B).ravel(), C[i])
    return np.linalg.eigvals(M)
