"""The observer's Q filter in the frequency domain: eq. (13) and the Umeno-Hori binomial family,
their peak and bandwidth, Bode of Q and 1 - Q (python-control)."""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import control as ct
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from cosim.control.filters import q_filter

__all__ = ["QFacts", "binomial_q", "q_facts", "q_tf"]


def q_tf(psi: float) -> ct.TransferFunction:
    """Q(s) of eq. (13) as a python-control transfer function (the observer's own filter)."""
    return ct.tf(*q_filter(psi))


def binomial_q(psi: float, order: int = 3, relative_degree: int = 2) -> ct.TransferFunction:
    """Umeno-Hori binomial Q filter: sum_{k<=N-r} C(N,k) (psi s)^k / (psi s + 1)^N.

    ``order=3, relative_degree=2`` is eq. (13).
    """
    if not 1 <= relative_degree <= order:
        raise ValueError(f"relative degree {relative_degree} must lie in 1..{order}")
    num = [comb(order, k) * psi ** k for k in range(order - relative_degree, -1, -1)]
    den = np.poly1d([psi, 1.0]) ** order
    return ct.tf(num, den.coeffs)


@dataclass(frozen=True)
class QFacts:
    """Peak and bandwidth of a Q filter (rad/s)."""

    peak: float
    peak_frequency: float
    bandwidth_3db: float


def q_facts(q: ct.TransferFunction) -> QFacts:
    """Largest ``|Q(j w)|``, where it occurs, and the -3 dB bandwidth."""
    def mag(w: float) -> float:
        return float(abs(q(1j * w)))

    grid = max(abs(p) for p in q.poles()) * np.logspace(-4, 4, 4001)
    mags = np.array([mag(w) for w in grid])
    n = int(np.argmax(mags))
    lo, hi = grid[max(n - 1, 0)], grid[min(n + 1, len(grid) - 1)]
    res = minimize_scalar(lambda w: -mag(w), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10 * hi})
    level = abs(q(0)) / np.sqrt(2)
    k = int(np.argmax((mags < level) & (grid > grid[n])))
    bw = brentq(lambda w: mag(w) - level, grid[k - 1], grid[k])
    return QFacts(float(-res.fun), float(res.x), float(bw))


def bode_figure(psis: list[float], path):
    """Bode magnitude of Q and 1 - Q for several psi."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    w = np.logspace(-1, 4, 800)
    for psi in psis:
        q = q_tf(psi)
        resp = np.array([q(1j * x) for x in w])
        ax.loglog(w, np.abs(resp), label=f"Q, psi = {psi:g} s")
        ax.loglog(w, np.abs(1 - resp), "--", label=f"1 - Q, psi = {psi:g} s")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel("magnitude")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
