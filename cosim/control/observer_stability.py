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


def _df2t(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """State space (A, B, C, D) of the direct form II transposed filter b/a (powers of z^-1,
    a[0] = 1), with the state ``DiscreteFilter`` keeps."""
    n = len(a) - 1
    A = np.zeros((n, n))
    A[:, 0] = -a[1:]
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    B = b[1:] - a[1:] * b[0]
    C = np.zeros(n)
    C[0] = 1.0
    return A, B, C, float(b[0])


def sampled_observer_radius(psi: float, step: float, inertia: float, friction: float,
                            nominal_inertia: float, nominal_friction: float) -> float:
    """Spectral radius of one drive's sampled observer loop as this slave runs it.

    Drive ``1/(inertia s + friction)`` sampled with a zero-order hold; the observer's Tustin
    ``Q`` on the last applied torque and ``Q/Gn`` (nominal data) on the speed; the
    compensation ``u = d_hat`` fed back (no other input). Below 1: stable.
    """
    aq, bq, cq, dq = _df2t(*tustin(*q_filter(psi), step))
    af, bf, cf, df = _df2t(*tustin(*q_over_gn(psi, nominal_inertia, nominal_friction), step))
    ad = np.exp(-friction * step / inertia)
    bd = (1.0 - ad) / friction if friction > 0 else step / inertia
    nq, nf = len(bq), len(bf)
    # state [omega, u_prev, z_q, z_f]; u = cq z_q + dq u_prev - cf z_f - df omega
    n = 2 + nq + nf
    u = np.zeros(n)
    u[0], u[1] = -df, dq
    u[2:2 + nq], u[2 + nq:] = cq, -cf
    M = np.zeros((n, n))
    M[0, 0] = ad
    M[0] += bd * u
    M[1] = u
    M[2:2 + nq, 1] = bq
    M[2:2 + nq, 2:2 + nq] = aq
    M[2 + nq:, 0] = bf
    M[2 + nq:, 2 + nq:] = af
    return float(np.abs(np.linalg.eigvals(M)).max())


def smallest_stable_psi(step: float, robot: CameraRobot) -> float:
    """The smallest psi (s) for which every drive's sampled observer loop is stable over
    :data:`DRIVE_INERTIA_RANGE` at ``step`` (bisection on a log scale)."""

    def stable(psi: float) -> bool:
        return all(sampled_observer_radius(psi, step, k * robot.motor_A[i], robot.motor_C[i],
                                           robot.motor_A[i], robot.motor_C[i]) < 1.0
                   for i in range(4) for k in DRIVE_INERTIA_RANGE)

    lo, hi = step * 1e-3, step * 1e3
    if stable(lo):
        return lo
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return hi
