"""The observer's Q filter (eq. 13) and discrete filters for it.

Q(s) = (3 psi s + 1) / (psi^3 s^3 + 3 psi^2 s^2 + 3 psi s + 1) is the Umeno-Hori binomial
low-pass of order 3 and relative degree 2 (the paper's eq. 13, psi its time constant). The
observer needs Q and Q/Gn with Gn(s) = 1/(A s + C) the nominal drive; both are discretized
with Tustin (never invert a discretized Gn: its sampling zeros).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.signal import BadCoefficients, bilinear

__all__ = ["DiscreteFilter", "q_filter", "q_over_gn", "tustin"]


def q_filter(psi: float) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of Q(s) (eq. 13), highest power first."""
    if not (np.isfinite(psi) and psi > 0):
        raise ValueError(f"psi = {psi!r} s must be a positive time constant")
    return np.array([3 * psi, 1.0]), np.array([psi ** 3, 3 * psi ** 2, 3 * psi, 1.0])


def q_over_gn(psi: float, inertia: float, friction: float) -> tuple[np.ndarray, np.ndarray]:
    """Q(s) / Gn(s) = Q(s) (A s + C): proper because Q has relative degree 2."""
    num, den = q_filter(psi)
    return np.polymul(num, [inertia, friction]), den


def tustin(num: np.ndarray, den: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Tustin (bilinear) discretization s = (2/h)(z - 1)/(z + 1) of a proper rational function;
    returns (b, a) in powers of z^-1 with a[0] = 1 and len(b) == len(a).

    ``scipy.signal.bilinear`` substitutes s in the polynomials directly. (``cont2discrete`` and
    ``control.c2d`` go through a state space and back with ``ss2tf``, whose eigenvalue route
    loses up to 8 digits on Q's triple pole near z = 1 when psi >> h.)
    """
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if len(num) > len(den):
        raise ValueError("improper transfer function")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BadCoefficients)
        b, a = bilinear(num, den, fs=1.0 / h)
        if len(b) < len(a) and np.any(b):
            # normalize() dropped leading |b_k| <= 1e-14 (absolute): redo with num scaled by a
            # power of 2 (exact) that brings max |b| near 1, and scale back
            e = -int(np.frexp(np.abs(b).max())[1])
            b = np.ldexp(bilinear(np.ldexp(num, e), den, fs=1.0 / h)[0], -e)
    # a leading b_k that is 0 (num has a zero at s = 2/h) is dropped too: keep n + 1 of them
    return np.pad(b, (len(a) - len(b), 0)), a


class DiscreteFilter:
    """A discrete filter y = (b(q)/a(q)) x on several channels at once (direct form II
    transposed), started at rest or at the steady state of a constant input."""

    def __init__(self, b: np.ndarray, a: np.ndarray, channels: int,
                 initial: np.ndarray | float = 0.0) -> None:
        self.b, self.a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
        n = len(self.a) - 1
        self.z = np.zeros((channels, n))
        x0 = np.broadcast_to(np.asarray(initial, dtype=float), (channels,))
        if n and np.any(x0):
            # steady state for a constant input x0: y0 = x0 * sum(b) / sum(a)
            y0 = x0 * self.b.sum() / self.a.sum()
            for k in range(n - 1, -1, -1):
                nxt = self.z[:, k + 1] if k + 1 < n else 0.0
                self.z[:, k] = self.b[k + 1] * x0 - self.a[k + 1] * y0 + nxt

    def __call__(self, x: np.ndarray) -> np.ndarray:
        y = self.b[0] * x + (self.z[:, 0] if self.z.shape[1] else 0.0)
        n = self.z.shape[1]
        for k in range(n):
            nxt = self.z[:, k + 1] if k + 1 < n else 0.0
            self.z[:, k] = self.b[k + 1] * x - self.a[k + 1] * y + nxt
        return y
