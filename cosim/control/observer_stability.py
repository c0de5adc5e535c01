"""Stability of the disturbance observer's own sampled loop, one drive at a time: the check that
refuses a psi which makes the observer unstable at the communication step."""

from __future__ import annotations

import numpy as np

from cosim.control.filters import q_filter, q_over_gn, tustin
from cosim.robot import CameraRobot

__all__ = ["DRIVE_INERTIA_RANGE", "sampled_observer_radius", "smallest_stable_psi"]

DRIVE_INERTIA_RANGE = (0.8, 1.25)
"""Drive inertia uncertainty (times nominal) the observer must tolerate: the parametric family
of the frequency-domain design (analysis.design.robust.drive_family) and the refusal of a psi."""


def _df2t(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the filter b/a (powers of z^-1, len(b) == len(a), a[0] == 1) in direct
    form II transposed, the realization ``DiscreteFilter`` runs: the controllable canonical
    form (scipy's ``tf2ss``), transposed."""
    n = len(a) - 1
    A = np.vstack([-a[1:][None, :], np.eye(n - 1, n)])
    C = (b[1:] - b[0] * a[1:])[None, :]
    return A.T, C.T, np.eye(n, 1).T, np.array([[b[0]]])


def _zoh(inertia: float, friction: float, step: float) -> tuple[float, float]:
    """omega+ = ad omega + bd u of the drive 1/(inertia s + friction), u held over the step:
    the closed form of the matrix exponential (it agrees to a few ulp with scipy's expm of
    the 2 x 2 augmented matrix, which costs far more per call)."""
    x = -friction * step / inertia
    return float(np.exp(x)), float(-np.expm1(x) / friction)


def sampled_observer_radius(psi: float, step: float, inertia: float, friction: float,
                            nominal_inertia: float, nominal_friction: float) -> float:
    """Spectral radius of one drive's sampled observer loop as this slave runs it.

    Drive ``1/(inertia s + friction)`` sampled with a zero-order hold; the observer's Tustin
    ``Q`` on the last applied torque and ``Q/Gn`` (nominal data) on the speed; the
    compensation ``u = d_hat`` fed back (no other input). Below 1: stable.

    The largest eigenvalue sits in a cluster of seven within 1e-3 of z = 1 (condition number
    1e10 to 1e11 for psi >> step): the computed value depends on the realization and even on
    the state order, by up to 1e-4 at psi = 1 s, step = 0.1 ms (python-control's
    ``feedback(1, Q z^-1 - (Q/Gn) G)`` of the same blocks is that far off). The order kept
    here, drive and delay first, the filters in direct form II transposed, gives it as well as
    the hand-built matrix before it did: within 1e-10 of an exact rational Schur-Cohn test of
    the same coefficients for psi up to 1000 steps, about 1e-8 at 10^4, up to 4e-7 at 2 10^4
    (tests/test_control_units.py). The loop matrix is composed with numpy, block by block as
    python-control's ``append`` and ``feedback(plant, observer, sign=1)`` compose it
    (python-control's import alone took longer than a run's start-up).
    """
    ad, bd = _zoh(inertia, friction, step)
    Af, Bf, Cf, Df = _df2t(*tustin(*q_over_gn(psi, nominal_inertia, nominal_friction), step))
    Aq, Bq, Cq, Dq = _df2t(*tustin(*q_filter(psi), step))
    nf, nq = len(Af), len(Aq)
    # plant: states [omega, u_prev], input u, outputs (omega, u_prev)
    A1 = np.array([[ad, 0.0], [0.0, 0.0]])
    B1 = np.array([[bd], [1.0]])
    # observer: states [Q/Gn, Q], inputs (omega, u_prev), output d_hat = Q u_prev - Q/Gn omega
    A2 = np.block([[Af, np.zeros((nf, nq))], [np.zeros((nq, nf)), Aq]])
    B2 = np.block([[Bf, np.zeros((nf, 1))], [np.zeros((nq, 1)), Bq]])
    C2 = np.array([[-1.0, 1.0]]) @ np.block([[Cf, np.zeros((1, nq))], [np.zeros((1, nf)), Cq]])
    D2 = np.array([[-1.0, 1.0]]) @ np.block([[Df, np.zeros((1, 1))], [np.zeros((1, 1)), Dq]])
    # u = d_hat (positive feedback); the plant has no feed-through, its outputs are its states
    loop = np.block([[A1 + B1 @ D2, B1 @ C2], [B2, A2]])
    return float(np.abs(np.linalg.eigvals(loop)).max())


def smallest_stable_psi(step: float, robot: CameraRobot) -> float:
    """The smallest psi (s) for which every drive's sampled observer loop is stable over
    :data:`DRIVE_INERTIA_RANGE` at ``step`` (bisection on a log scale)."""

    drives = dict.fromkeys((float(robot.motor_A[i]), float(robot.motor_C[i])) for i in range(4))

    def stable(psi: float) -> bool:  # each distinct drive once (the paper's four are equal)
        return all(sampled_observer_radius(psi, step, k * inertia, friction, inertia, friction)
                   < 1.0 for inertia, friction in drives for k in DRIVE_INERTIA_RANGE)

    lo, hi = step * 1e-3, step * 1e3
    if stable(lo):
        return lo
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return hi
