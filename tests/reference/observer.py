"""The disturbance observer's step (eqs. 11-13, ``cosim/control/observer.py``) in plain Python
floats: the test oracle of the compiled step ``pk_observer_element``, written from the
equations rather than from the C.

    load = sat(u_prev) - lever T_known,prev          (0 at the first step: at rest)
    d_hat = Q [load] - (Q/Gn) [omega]                (each a direct form II transposed filter)
    tau2 = (I - h h^T) d_hat (project) or d_hat; 0 when not enabled; u = tau1 + tau2

with the known tension T_cmd (or T_meas), or (T_cmd + T_meas) - T_model, and h a given null
direction normalized, or, where none is given or it is zero, the straight-cable null vector at X.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np


class _Filter:
    """y = (b(q)/a(q)) x, direct form II transposed, a_0 = 1, started at rest."""

    def __init__(self, b: Sequence[float], a: Sequence[float]) -> None:
        self.b, self.a = [float(v) for v in b], [float(v) for v in a]
        self.z = [0.0] * (len(self.b) - 1)

    def __call__(self, x: float) -> float:
        b, a, z = self.b, self.a, self.z
        y = b[0] * x + (z[0] if z else 0.0)
        for k in range(len(z)):
            z[k] = b[k + 1] * x - a[k + 1] * y + (z[k + 1] if k + 1 < len(z) else 0.0)
        return y


class ObserverReference:
    """One observer on four drives, stepped with its inputs as plain vectors.

    Parameters
    ----------
    q : (b, a)
        Q's discrete coefficients, shared by the drives.
    q_over_gn : sequence of (b, a)
        Q/Gn's, one per drive.
    tau_min, tau_max, lever : sequence of 4 floats
        The drives' torque limits and r_w / n.
    straight_null : callable
        X (3,) -> the unit straight-cable null vector there.
    """

    def __init__(self, q: tuple[Sequence[float], Sequence[float]],
                 q_over_gn: Sequence[tuple[Sequence[float], Sequence[float]]],
                 tau_min: Sequence[float], tau_max: Sequence[float], lever: Sequence[float],
                 straight_null: Callable[[np.ndarray], np.ndarray]) -> None:
        self._q = [_Filter(*q) for _ in range(4)]
        self._g = [_Filter(b, a) for b, a in q_over_gn]
        self.tau_min, self.tau_max = list(tau_min), list(tau_max)
        self.lever, self.straight_null = list(lever), straight_null
        self.u, self.T_prev = [0.0] * 4, None

    def step(self, omega: Sequence[float], known: Sequence[float], tau1: Sequence[float],
             X: Sequence[float], null: Sequence[float] | None = None, project: bool = True,
             enabled: bool = True) -> tuple[list[float], list[float], list[float]]:
        """(tau, tau2, d_hat) of one step."""
        if self.T_prev is None:
            load = [0.0] * 4
        else:
            load = [min(max(u, lo), hi) - r * T for u, lo, hi, r, T in zip(
                self.u, self.tau_min, self.tau_max, self.lever, self.T_prev, strict=True)]
        self.T_prev = [float(v) for v in known]
        d_hat = [q(x) - g(w) for q, g, x, w in zip(self._q, self._g, load, omega, strict=True)]
        tau2 = list(d_hat)
        if project:
            norm = 0.0 if null is None else math.sqrt(sum(v * v for v in null))
            h = ([v / norm for v in null] if norm > 0
                 else self.straight_null(np.asarray(X, dtype=float)).tolist())
            along = sum(a * b for a, b in zip(h, d_hat, strict=True))
            tau2 = [d - hi * along for d, hi in zip(d_hat, h, strict=True)]
        if not enabled:
            tau2 = [0.0] * 4
        self.u = [a + b for a, b in zip(tau1, tau2, strict=True)]
        return list(self.u), tau2, d_hat
