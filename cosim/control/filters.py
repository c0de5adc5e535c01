"""The observer's Q filter (eq. 13) and discrete filters for it.

Q(s) = (3 psi s + 1) / (psi^3 s^3 + 3 psi^2 s^2 + 3 psi s + 1) is the Umeno-Hori binomial
low-pass of order 3 and relative degree 2 (the paper's eq. 13, psi its time constant). The
observer needs Q and Q/Gn with Gn(s) = 1/(A s + C) the nominal drive; both are discretized
with Tustin (never invert a discretized Gn: its sampling zeros).
"""

from __future__ import annotations

import numpy as np

from cosim.robot.kernels import doubles, library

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

    Expanded here, not through ``scipy.signal.bilinear`` (the same substitution; the tests
    check the two agree to 1e-15 of each vector's largest coefficient): scipy rounds the
    coefficients differently by up to 3 ulp, and the closed loop amplifies that into its
    metrics (1e-9 to 1e-5 relative; 160 % in the winch-measured loop, which a one-ulp change of
    one coefficient moves as much), so switching would move every recorded result.
    ``scipy.signal.cont2discrete`` and ``control.c2d`` go through a state space and ``ss2tf``
    and lose up to 8 digits on Q's triple pole near z = 1 when psi >> h.
    """
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    n = len(den) - 1
    if len(num) > len(den):
        raise ValueError("improper transfer function")
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    c = 2.0 / h
    b, a = np.zeros(n + 1), np.zeros(n + 1)
    # sum_k p_k s^(n-k) with s = c (1 - q)/(1 + q), q = z^-1, times (1 + q)^n
    for k in range(n + 1):
        power = n - k
        term = np.polymul(np.polynomial.polynomial.polypow([1.0, -1.0], power) * c ** power,
                          np.polynomial.polynomial.polypow([1.0, 1.0], n - power))
        term = np.pad(term, (0, n + 1 - len(term)))
        b += num[k] * term
        a += den[k] * term
    return b / a[0], a / a[0]


class DiscreteFilter:
    """A discrete filter y = (b(q)/a(q)) x on several channels at once (direct form II
    transposed), started at rest or at the steady state of a constant input.

    ``b`` and ``a`` are one filter's coefficients (n + 1,) shared by every channel, or one row
    per channel (channels, n + 1): the observer's four Q/Gn filters, one per drive, run as one.

    A step is compiled (``pk_filter`` in ``fmus/kernels/kernels.c``): for a few channels of a
    third-order filter, Python's or numpy's per-operation cost is ten to a hundred times the
    arithmetic. Each channel rounds as the textbook recursion does, one multiply or add at a
    time in the order written, as a numpy version of it would.
    """

    def __init__(self, b: np.ndarray, a: np.ndarray, channels: int,
                 initial: np.ndarray | float = 0.0) -> None:
        self.b, self.a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
        if self.b.shape != self.a.shape or self.b.ndim not in (1, 2) or (
                self.b.ndim == 2 and self.b.shape[0] != channels):
            raise ValueError(f"filter coefficients b {self.b.shape} and a {self.a.shape}: give "
                             f"two (n + 1,) vectors or two ({channels}, n + 1) arrays")
        n = self.b.shape[-1] - 1
        b_rows = np.broadcast_to(self.b, (channels, n + 1))
        a_rows = np.broadcast_to(self.a, (channels, n + 1))
        self.order, self.channels = n, channels
        # per channel (b_0 .. b_n, a_1 .. a_n), as pk_filter reads them; a_0 = 1 is implied
        self.coefficients = doubles(channels * (2 * n + 1),
                                    np.hstack([b_rows, a_rows[:, 1:]]).ravel().tolist())
        self.state = doubles(channels * n)
        self._x, self._y = doubles(channels), doubles(channels)
        z = np.zeros((channels, n))
        x0 = np.broadcast_to(np.asarray(initial, dtype=float), (channels,))
        if n and np.any(x0):
            # steady state for a constant input x0: y0 = x0 * sum(b) / sum(a)
            y0 = x0 * self.b.sum(axis=-1) / self.a.sum(axis=-1)
            for k in range(n - 1, -1, -1):
                nxt = z[:, k + 1] if k + 1 < n else 0.0
                z[:, k] = b_rows[:, k + 1] * x0 - a_rows[:, k + 1] * y0 + nxt
        self.z = z
        self._step = library().pk_filter

    @property
    def z(self) -> np.ndarray:
        """The state (channels, n), a copy: assign to change it."""
        return np.array(self.state[:], dtype=float).reshape(self.channels, self.order)

    @z.setter
    def z(self, value: np.ndarray) -> None:
        z = np.asarray(value, dtype=float)
        if z.shape != (self.channels, self.order):
            raise ValueError(f"filter state of shape {z.shape}: expected "
                             f"{(self.channels, self.order)}")
        self.state[:] = z.ravel().tolist()

    def step(self, x: list[float]) -> list[float]:
        """One step on every channel: the outputs for the inputs ``x`` (plain floats)."""
        self._x[:] = x
        self._step(self.channels, self.order, self.coefficients, self.state, self._x, self._y)
        return self._y[:]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """:meth:`step` on a vector (channels,)."""
        x = np.broadcast_to(np.asarray(x, dtype=float), (self.channels,))
        return np.array(self.step(x.tolist()))
