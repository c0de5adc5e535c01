"""Time scaling: the shortest edge durations of a path for a planner such that every cable
tension stays in [T_min, T_max] and every motor torque in [tau_min, tau_max].

The model is the controller's: rigid point-mass platform, winch inertia and viscous friction
(eq. 6), optionally the heavy-cable correction (half of each cable's weight at either end).
Each edge is rest-to-rest, so edges scale independently; the profile's shape is fixed and only
its duration T changes (speeds scale as 1/T, accelerations as 1/T^2). Feasibility is checked on
a dense sample of each edge and the shortest T found by bisection.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from cosim.robot import CameraRobot
from cosim.robot.trajectory import edge_profile

__all__ = ["EdgeLimit", "shortest_durations"]

_LIMITS = ("T_min", "T_max", "tau_min", "tau_max")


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
                  T: float, samples: int, cable_weight: bool):
    """Per sample: the feasible lambda interval and which (limit, cable) sets each end."""
    L = float(np.linalg.norm(end - start))
    e = (end - start) / L
    t = np.linspace(0.0, T, samples)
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
    return t, d, bounds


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
        Samples per edge for the feasibility check.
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

        def feasible(T: float, a=a, b=b) -> bool:
            return bool(_edge_margins(robot, a, b, method, T, samples, cable_weight)[1]
                        .feasible.all())

        if not feasible(t_max):
            t, d, bounds = _edge_margins(robot, a, b, method, t_max, samples, cable_weight)
            n = int(np.argmin(d.feasible))
            limit, cable, against = _binding(d, bounds, n)
            out.append(EdgeLimit(np.inf, f"infeasible even in {t_max:g} s ({limit})", cable,
                                 float(t[n]), against))
            continue
        lo, hi = 1e-3, t_max
        if feasible(lo):
            out.append(EdgeLimit(lo, "none binds above 1 ms", 0, 0.0))
            continue
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
        t, d, bounds = _edge_margins(robot, a, b, method, lo, samples, cable_weight)
        n = int(np.argmin(d.feasible)) if not d.feasible.all() else 0
        limit, cable, against = _binding(d, bounds, n)
        out.append(EdgeLimit(hi, limit, cable, float(t[n]), against))
    return out
