"""One platform pose's cable geometry and tension distribution, on plain floats.

For one pose these are 3x4 problems of a few dozen multiplications, where numpy's per-call
overhead costs ten times the arithmetic; a controller asks for them at every step. The batched,
vectorised versions live in :mod:`cosim.robot.camera_robot` (which calls these for one pose).
Here the minimum-norm solution is Cramer's rule on the symmetric 3x3 W W^T and the null vector
the cofactors of W; numpy's solve and det factorize instead, so the two agree to a few ulp, not
to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

__all__ = ["Pose", "PoseTensions", "distribute", "minimum_norm", "pose_geometry"]

Vector3 = tuple[float, float, float]


class Pose(NamedTuple):
    """The straight-cable geometry of one platform position (a named tuple: cheap to build
    at every step).

    Attributes
    ----------
    X : (x, y, z)
        The platform position (m).
    L : 4 floats
        Chord lengths platform - pulley (m).
    U : 4 (x, y, z)
        Unit vectors from the platform to each pulley (the columns of W).
    h : 4 floats
        The unit null vector of W, h_1 > 0.
    """

    X: Vector3
    L: tuple[float, float, float, float]
    U: tuple[Vector3, Vector3, Vector3, Vector3]
    h: tuple[float, float, float, float]


class PoseTensions(NamedTuple):
    """The tension distribution of one pose (see ``CameraRobot.distribute_tensions``)."""

    tensions: list[float]
    lam: float
    interval: tuple[float, float]
    minimum_norm: list[float]
    feasible: bool


def _det3(a: Vector3, b: Vector3, c: Vector3) -> float:
    return (a[0] * (b[1] * c[2] - b[2] * c[1]) - b[0] * (a[1] * c[2] - a[2] * c[1])
            + c[0] * (a[1] * b[2] - a[2] * b[1]))


def pose_geometry(pulleys: Sequence[Vector3], X: Sequence[float]) -> Pose:
    """Chords, unit vectors and the null vector at the platform position ``X`` (m) for the
    pulley exit points ``pulleys`` (4 rows x, y, z)."""
    x, y, z = X
    U = []
    L = []
    for ax, ay, az in pulleys:
        dx, dy, dz = ax - x, ay - y, az - z
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        L.append(n)
        U.append((dx / n, dy / n, dz / n))
    u0, u1, u2, u3 = U
    h = (_det3(u1, u2, u3), -_det3(u0, u2, u3), _det3(u0, u1, u3), -_det3(u0, u1, u2))
    norm = math.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2] + h[3] * h[3])
    if h[0] < 0:
        norm = -norm
    return Pose((x, y, z), tuple(L), tuple(U), tuple(v / norm for v in h))  # type: ignore[arg-type]


def minimum_norm(pose: Pose, f: Sequence[float]) -> list[float]:
    """T0 = W^T (W W^T)^-1 f, the smallest tensions (N) with W T = f (f in N)."""
    fx, fy, fz = f
    U = pose.U
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = U
    m00 = x0 * x0 + x1 * x1 + x2 * x2 + x3 * x3
    m01 = x0 * y0 + x1 * y1 + x2 * y2 + x3 * y3
    m02 = x0 * z0 + x1 * z1 + x2 * z2 + x3 * z3
    m11 = y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3
    m12 = y0 * z0 + y1 * z1 + y2 * z2 + y3 * z3
    m22 = z0 * z0 + z1 * z1 + z2 * z2 + z3 * z3
    c00, c01, c02 = m11 * m22 - m12 * m12, m02 * m12 - m01 * m22, m01 * m12 - m02 * m11
    c11, c12, c22 = m00 * m22 - m02 * m02, m01 * m02 - m00 * m12, m00 * m11 - m01 * m01
    det = m00 * c00 + m01 * c01 + m02 * c02
    yx = (c00 * fx + c01 * fy + c02 * fz) / det
    yy = (c01 * fx + c11 * fy + c12 * fz) / det
    yz = (c02 * fx + c12 * fy + c22 * fz) / det
    return [c[0] * yx + c[1] * yy + c[2] * yz for c in U]


def distribute(pose: Pose, f: Sequence[float], lower: Sequence[float], upper: Sequence[float],
               method: str, previous: Sequence[float] | None = None) -> PoseTensions:
    """T = T0 + lambda h with lambda on the exact interval where lower <= T <= upper.

    ``method`` is "min-norm", "centred" or "closest" (to ``previous``). An infeasible pose gets
    the least-violating choice, the middle of the (empty) interval, with ``feasible`` False.
    """
    if method == "closest" and previous is None:
        raise ValueError("method 'closest' needs the previous tensions")
    T0 = minimum_norm(pose, f)
    h = pose.h
    lo, hi, flat = -math.inf, math.inf, False
    for t0, hv, low, up in zip(T0, h, lower, upper, strict=True):
        if hv > 1e-12:
            a, b = (low - t0) / hv, (up - t0) / hv
        elif hv < -1e-12:
            a, b = (up - t0) / hv, (low - t0) / hv
        else:  # a cable orthogonal to the null space must already be within its limits
            flat = flat or not low <= t0 <= up
            continue
        if a > lo:
            lo = a
        if b < hi:
            hi = b
    t0, t1, t2, t3 = T0
    feasible = not flat and lo <= hi + 1e-9 * (1 + max(abs(t0), abs(t1), abs(t2), abs(t3)))
    if not feasible:
        lam = 0.5 * (lo + hi)
    else:
        if method == "min-norm":
            target = 0.0
        elif method == "centred":
            target = 0.5 * (lo + hi)
        else:
            p0, p1, p2, p3 = previous
            target = ((p0 - t0) * h[0] + (p1 - t1) * h[1]) + (p2 - t2) * h[2] + (p3 - t3) * h[3]
        # clip to [lo, max(lo, hi)] (lo when the interval is empty within the tolerance)
        lam = lo if lo > target else target
        cap = hi if hi > lo else lo
        if cap < lam:
            lam = cap
    if not math.isfinite(lam):
        lam = 0.0
    return PoseTensions([t0 + lam * hv for t0, hv in zip(T0, h, strict=True)], lam, (lo, hi),
                        T0, feasible)
