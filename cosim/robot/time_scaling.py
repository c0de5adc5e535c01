"""Time scaling: the shortest edge durations of a path for a planner such that every cable
tension stays in [T_min, T_max] and every motor torque in [tau_min, tau_max].

The model is the controller's: rigid point-mass platform, winch inertia and viscous friction
(eq. 6), optionally the heavy-cable correction (half of each cable's weight at either end).
Each edge is rest-to-rest, so edges scale independently; the profile's shape is fixed and only
its duration T changes (speeds scale as 1/T, accelerations as 1/T^2). Feasibility is the width of
the feasible null-space interval at its narrowest on the edge: sampled on each smooth piece of
the profile (with the left limit before an acceleration jump) and refined around every sampled
minimum, so neither a peak between samples nor the instant before a jump is missed. The
shortest T is found by bisection.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from cosim.robot import CameraRobot
from cosim.robot.trajectory import edge_profile

__all__ = ["EdgeLimit", "shortest_durations"]

_LIMITS = ("T_min", "T_max", "tau_min", "tau_max")
_ZOOM_POINTS = 17


@dataclass(frozen=True)
class EdgeLimit:
    """The shortest feasible duration of one edge and what binds there.

    Attributes
    ----------
    duration : float
        Shortest feasible duration (s); ``inf`` if no duration is feasible.
    limit : str
        The binding limit: ``T_min``, ``T_max``, ``tau_min`` or ``tau_max`` (or the reason no
        duration works).
    cable : int
        1-based cable (and motor) whose limit binds (0 if none).
    time : float
        Local time on the edge where it binds (s).
    against : str
        The limit on the other side of the collapsing null-space interval.
    """

    duration: float
    limit: str
    cable: int
    time: float
    against: str = ""


def _edge_margins(robot: CameraRobot, start: np.ndarray, end: np.ndarray, method: str,
                  T: float, t: np.ndarray, cable_weight: bool):
    """At local times t: the feasible lambda interval and the bounds of each kind.

    A time just below a break of the profile (``np.nextafter(break, 0)``) gives the left limit
    there: the earlier piece's acceleration, which a right-continuous sample at the break misses.
    """
    L = float(np.linalg.norm(end - start))
    e = (end - start) / L
    s, ds, dds, _ = edge_profile(method, L, T).evaluate(t)
    X = start + s[:, None] * e
    V = ds[:, None] * e
    A = dds[:, None] * e
    chord, L_dot, L_ddot = robot.cable_kinematics(X, V, A)
    lever = robot.lever
    # drive load besides the tension: A phi_ddot + C phi_dot with phi_dot = -L_dot / lever
    drive = -(robot.motor_A * L_ddot + robot.motor_C * L_dot) / lever
    f = robot.required_wrench(A)
    delta = np.zeros_like(chord)
    if cable_weight:
        delta = robot.cable_weight_offsets(X)
        f[:, 2] += 0.5 * robot.cable_rho * robot.gravity * chord.sum(axis=1)
    # chord-tension bounds of each kind: tension limits at the platform (lower) and pulley
    # (upper) end, torque limits on the pulley-end tension
    bounds = np.stack([np.broadcast_to(robot.T_min + delta, delta.shape),
                       robot.T_max - delta,
                       (robot.tau_min - drive) / lever - delta,
                       (robot.tau_max - drive) / lever - delta], axis=-1)  # (n, 4 cables, 4)
    d = robot.distribute_tensions(X, f, limits=(bounds[..., [0, 2]].max(-1),
                                                bounds[..., [1, 3]].min(-1)),
                                  raise_on_infeasible=False)
    return d, bounds


def _width(d) -> np.ndarray:
    """Width hi - lo of the feasible lambda interval (negative where it is empty)."""
    return d.interval[..., 1] - d.interval[..., 0]


def _worst_time(robot: CameraRobot, start: np.ndarray, end: np.ndarray, method: str, T: float,
                samples: int, cable_weight: bool, stop_if_empty: bool = False
                ) -> tuple[float, float]:
    """The local time where the feasible interval is narrowest, and its width there.

    Each smooth piece of the profile is sampled (``samples`` per edge, both ends of the piece
    included, the end as a left limit) and every sampled local minimum of the width is refined
    between its two neighbours by repeated finer sampling down to 1e-9 T, so a peak between two
    samples or just before an acceleration jump is not missed. With ``stop_if_empty``, the first
    sampled empty interval is returned as it is (enough to know the duration is infeasible).
    """
    L = float(np.linalg.norm(end - start))
    breaks = [*edge_profile(method, L, T).breaks, T]

    def width(t: np.ndarray) -> np.ndarray:
        return _width(_edge_margins(robot, start, end, method, T, t, cable_weight)[0])

    grids = []
    for p0, p1 in itertools.pairwise(breaks):
        n = max(3, int(np.ceil(samples * (p1 - p0) / T)))
        t = np.linspace(p0, p1, n)
        if p1 < T:
            t[-1] = np.nextafter(p1, p0)  # left limit at the break
        w = width(t)
        if stop_if_empty and w.min() < 0:
            return float(w.min()), float(t[np.argmin(w)])
        grids.append((t, w))
    # brackets [t_(k-1), t_(k+1)] around every sampled local minimum of every piece
    best_w, best_t = np.inf, 0.0
    lo, hi = [], []
    for t, w in grids:
        padded = np.r_[np.inf, w, np.inf]
        k = np.flatnonzero((w <= padded[:-2]) & (w <= padded[2:]))
        lo.append(t[np.maximum(k - 1, 0)])
        hi.append(t[np.minimum(k + 1, len(t) - 1)])
        if w.min() < best_w:
            best_w, best_t = float(w.min()), float(t[np.argmin(w)])
    lo, hi = np.concatenate(lo), np.concatenate(hi)
    # zoom: 17 points per bracket, keep the neighbours of the smallest (a factor 8 a round)
    u = np.linspace(0.0, 1.0, _ZOOM_POINTS)
    while np.max(hi - lo) > 1e-9 * T:
        t = lo[:, None] + (hi - lo)[:, None] * u
        w = width(t.ravel()).reshape(t.shape)
        k = np.argmin(w, axis=1)
        rows = np.arange(len(k))
        if w[rows, k].min() < best_w:
            j = int(np.argmin(w[rows, k]))
            best_w, best_t = float(w[j, k[j]]), float(t[j, k[j]])
        lo = t[rows, np.maximum(k - 1, 0)]
        hi = t[rows, np.minimum(k + 1, _ZOOM_POINTS - 1)]
    return best_w, best_t


def _binding(d, bounds: np.ndarray, n: int) -> tuple[str, int, str]:
    """The two limits whose lambda bounds cross at sample n: (limit, cable, the other)."""
    T0, h = d.minimum_norm[n], d.null_vector[n]
    below, above = [], []  # lambda >= value, lambda <= value
    for i in range(4):
        if abs(h[i]) < 1e-12:
            continue
        for k, name in enumerate(_LIMITS):
            value = (bounds[n, i, k] - T0[i]) / h[i]
            lower_kind = k in (0, 2)
            (below if lower_kind == (h[i] > 0) else above).append((value, name, i + 1))
    lo, hi = max(below), min(above)
    return lo[1], lo[2], f"{hi[1]} of cable {hi[2]}"


def shortest_durations(robot: CameraRobot, waypoints: np.ndarray, method: str = "quintic",
                       cable_weight: bool = True, samples: int = 401, t_max: float = 200.0,
                       rtol: float = 1e-4) -> list[EdgeLimit]:
    """Shortest feasible duration of every edge of a rest-to-rest path.

    Parameters
    ----------
    robot : CameraRobot
        The robot (its limits and drive data are used).
    waypoints : array (m + 1, 3)
        Corners of the path.
    method : str
        Planner (``none`` has velocity jumps: impulsive forces, so no duration is feasible).
    cable_weight : bool
        Include the heavy-cable correction.
    samples : int
        Samples per edge before the local refinement of the narrowest points.
    t_max : float
        Longest duration tried (s); slower than that counts as infeasible.
    rtol : float
        Relative accuracy of the durations.

    Returns
    -------
    list of EdgeLimit
    """
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[1] != 3 or len(waypoints) < 2:
        raise ValueError(f"waypoints must have shape (m+1, 3) with m >= 1, got {waypoints.shape}")
    out = []
    for a, b in itertools.pairwise(waypoints):
        if method == "none":
            out.append(EdgeLimit(np.inf, "velocity jumps need impulsive cable forces", 0, 0.0))
            continue

        def worst(T: float, a=a, b=b, stop_if_empty: bool = False) -> tuple[float, float]:
            return _worst_time(robot, a, b, method, T, samples, cable_weight, stop_if_empty)

        def binding(T: float, a=a, b=b) -> tuple[str, int, float, str]:
            t = worst(T)[1]
            d, bounds = _edge_margins(robot, a, b, method, T, np.array([t]), cable_weight)
            limit, cable, against = _binding(d, bounds, 0)
            return limit, cable, t, against

        if worst(t_max, stop_if_empty=True)[0] < 0:
            limit, cable, t, against = binding(t_max)
            out.append(EdgeLimit(np.inf, f"infeasible even in {t_max:g} s ({limit})", cable,
                                 t, against))
            continue
        lo, hi = 1e-3, t_max
        if worst(lo, stop_if_empty=True)[0] >= 0:
            out.append(EdgeLimit(lo, "none binds above 1 ms", 0, 0.0))
            continue
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if worst(mid, stop_if_empty=True)[0] >= 0 else (mid, hi)
        limit, cable, t, against = binding(lo)
        out.append(EdgeLimit(hi, limit, cable, t, against))
    return out
