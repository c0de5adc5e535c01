"""Stability of the disturbance observer's own sampled loop, one drive at a time: the check that
refuses a psi which makes the observer unstable at the communication step."""

from __future__ import annotations

import control
import numpy as np
from scipy.signal import tf2ss

from cosim.control.filters import q_filter, q_over_gn, tustin
from cosim.robot import CameraRobot

__all__ = ["DRIVE_INERTIA_RANGE", "sampled_observer_radius", "smallest_stable_psi"]

DRIVE_INERTIA_RANGE = (0.8, 1.25)
"""Drive inertia uncertainty (times nominal) the observer must tolerate: the parametric family
of the frequency-domain design (analysis.design.robust.drive_family) and the refusal of a psi."""


def _df2t(b: np.ndarray, a: np.ndarray, step: float) -> control.StateSpace:
    """The filter b/a (powers of z^-1, len(b) == len(a)) in direct form II transposed, the
    realization ``DiscreteFilter`` runs: scipy's tf2ss (controllable canonical), transposed."""
    A, B, C, D = tf2ss(b, a)
    return control.ss(A.T, C.T, B.T, D.T, dt=step)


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
    (tests/test_control_units.py).
    """
    drive = control.c2d(control.ss([[-friction / inertia]], [[1.0 / inertia]], [[1.0]],
                                   [[0.0]]), step, "zoh")
    delay = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], dt=step)  # the last applied u
    q = _df2t(*tustin(*q_filter(psi), step), step)
    q_gn = _df2t(*tustin(*q_over_gn(psi, nominal_inertia, nominal_friction), step), step)
    # states [omega, u_prev, Q/Gn, Q]: u -> (omega, u_prev), d_hat = Q u_prev - (Q/Gn) omega
    plant = control.append(drive, delay) * np.array([[1.0], [1.0]])
    observer = np.array([[-1.0, 1.0]]) * control.append(q_gn, q)
    loop = control.feedback(plant, observer, sign=1)  # u = d_hat
    return float(np.abs(np.linalg.eigvals(loop.A)).max())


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
