"""Trajectory planners for the camera platform: straight edges between 3-D waypoints.

The platform moves along a polyline of waypoints with one duration per edge and stops at every
corner (rest-to-rest on each edge, as in the paper's triangle). Along edge ``i`` the position is
``waypoints[i] + s(t) * direction[i]``, where the arc coordinate ``s`` follows a 1-D *profile*:

========== ======================================================================================
none       constant speed ``L/T`` (the paper's "without transition trajectory planning"): the
           velocity jumps at the start, at every corner and at the end
parabolic  constant acceleration for the first half, constant deceleration for the second
           (bang-bang): the acceleration jumps at the start, mid-edge and the end
cubic      rest-to-rest cubic: continuous velocity, the acceleration jumps at both ends
quintic    rest-to-rest quintic of eqs. (1)-(3): continuous acceleration
septic     rest-to-rest 7th-order polynomial: continuous jerk as well
========== ======================================================================================

Times are right-continuous: at a corner time exactly the platform is at the start of the next
edge; before 0 it rests at the first waypoint, from the end on at the last one.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.polynomial import polynomial as npoly
from numpy.typing import ArrayLike

__all__ = [
    "PLANNERS",
    "Profile",
    "Trajectory",
    "TrajectorySample",
    "cubic_coefficients",
    "edge_profile",
    "paper_triangle",
    "plan",
    "quintic_coefficients",
    "septic_coefficients",
]

PLANNERS: tuple[str, ...] = ("none", "parabolic", "cubic", "quintic", "septic")

Coefficients = tuple[float, ...]
Vector4 = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


# --------------------------------------------------------------------------------------------
# Boundary-value polynomials
# --------------------------------------------------------------------------------------------


def _prepare(values: Sequence[ArrayLike], T: ArrayLike) -> tuple[list, bool]:
    """Check ``T`` and return the values as floats (all scalar) or broadcast arrays."""
    T_arr = np.asarray(T, dtype=float)
    if not (np.all(np.isfinite(T_arr)) and np.all(T_arr > 0)):
        raise ValueError(f"T must be positive and finite: got {T!r}")
    if all(np.ndim(v) == 0 for v in (*values, T)):
        return [float(v) for v in (*values, T)], True
    return list(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (*values, T)))), False


def _finish(coefficients: list, scalar: bool) -> tuple:
    if scalar:
        return tuple(float(c) for c in coefficients)
    # Broadcast so that a0 (= s0) has the same shape as the higher coefficients.
    return tuple(np.broadcast_arrays(*coefficients))


def cubic_coefficients(
    s0: ArrayLike, sf: ArrayLike, v0: ArrayLike, vf: ArrayLike, T: ArrayLike
) -> tuple:
    """Coefficients of the cubic ``S(t) = sum a_k t^k`` on ``[0, T]`` with given end values.

    Parameters
    ----------
    s0, sf : float or array_like
        Position at ``t = 0`` and ``t = T``.
    v0, vf : float or array_like
        Velocity at ``t = 0`` and ``t = T``.
    T : float or array_like
        Duration, > 0.

    Returns
    -------
    tuple
        ``(a0, a1, a2, a3)``: floats for scalar input, broadcast arrays otherwise.

    Raises
    ------
    ValueError
        If ``T`` is not positive and finite.
    """
    (s0, sf, v0, vf, T), scalar = _prepare((s0, sf, v0, vf), T)
    h = sf - s0
    a2 = (3 * h - (2 * v0 + vf) * T) / T**2
    a3 = (-2 * h + (v0 + vf) * T) / T**3
    return _finish([s0, v0, a2, a3], scalar)


def quintic_coefficients(
    s0: ArrayLike,
    sf: ArrayLike,
    v0: ArrayLike,
    vf: ArrayLike,
    a0: ArrayLike,
    af: ArrayLike,
    T: ArrayLike,
) -> tuple:
    """Coefficients of the quintic transition trajectory, eq. (1), solving eq. (2) with t0 = 0.

    ``S(t) = a0 + a1 t + ... + a5 t^5`` on ``[0, T]`` with ``S(0) = s0``, ``S(T) = sf``,
    ``S'(0) = v0``, ``S'(T) = vf``, ``S''(0) = a0``, ``S''(T) = af``. In the paper's symbols
    ``s0, sf, v0, vf, a0, af, T`` are ``S_0, S_f, dS_0, dS_f, ddS_0, ddS_f, t_f``.

    The paper's printed eq. (3) has slips in ``a4`` and ``a5`` (signs, and ``t_f^3`` where
    ``t_f^4`` and ``t_f^5`` belong); this is the true solution of eq. (2)::

        a3 = (20 (sf - s0) - (8 vf + 12 v0) T - (3 a0 - af) T^2) / (2 T^3)
        a4 = (30 (s0 - sf) + (14 vf + 16 v0) T + (3 a0 - 2 af) T^2) / (2 T^4)
        a5 = (12 (sf - s0) - (6 vf + 6 v0) T - (a0 - af) T^2) / (2 T^5)

    Parameters
    ----------
    s0, sf, v0, vf, a0, af : float or array_like
        Boundary position, velocity and acceleration at ``t = 0`` and ``t = T``.
    T : float or array_like
        Duration ``t_f``, > 0.

    Returns
    -------
    tuple
        ``(a0, a1, a2, a3, a4, a5)``: floats for scalar input, broadcast arrays otherwise.

    Raises
    ------
    ValueError
        If ``T`` is not positive and finite.
    """
    (s0, sf, v0, vf, acc0, accf, T), scalar = _prepare((s0, sf, v0, vf, a0, af), T)
    h = sf - s0
    c3 = (20 * h - (8 * vf + 12 * v0) * T - (3 * acc0 - accf) * T**2) / (2 * T**3)
    c4 = (-30 * h + (14 * vf + 16 * v0) * T + (3 * acc0 - 2 * accf) * T**2) / (2 * T**4)
    c5 = (12 * h - (6 * vf + 6 * v0) * T - (acc0 - accf) * T**2) / (2 * T**5)
    return _finish([s0, v0, acc0 / 2, c3, c4, c5], scalar)


def septic_coefficients(
    s0: ArrayLike,
    sf: ArrayLike,
    v0: ArrayLike,
    vf: ArrayLike,
    a0: ArrayLike,
    af: ArrayLike,
    j0: ArrayLike,
    jf: ArrayLike,
    T: ArrayLike,
) -> tuple:
    """Coefficients of the 7th-order polynomial with position, velocity, acceleration and jerk
    given at both ends of ``[0, T]``.

    The closed form below is the solution of the 8x8 boundary-value system (derived with
    sympy; the tests check it by substitution). With ``h = sf - s0``::

        a4 = ( 210 h - (120 v0 +  90 vf) T - (30 a0 - 15 af) T^2 - (4 j0 +   jf) T^3) / (6 T^4)
        a5 = (-504 h + (270 v0 + 234 vf) T + (60 a0 - 42 af) T^2 + (6 j0 + 3 jf) T^3) / (6 T^5)
        a6 = ( 420 h - (216 v0 + 204 vf) T - (45 a0 - 39 af) T^2 - (4 j0 + 3 jf) T^3) / (6 T^6)
        a7 = (-120 h + ( 60 v0 +  60 vf) T + (12 a0 - 12 af) T^2 + (  j0 +   jf) T^3) / (6 T^7)

    Parameters
    ----------
    s0, sf, v0, vf, a0, af, j0, jf : float or array_like
        Boundary position, velocity, acceleration and jerk at ``t = 0`` and ``t = T``.
    T : float or array_like
        Duration, > 0.

    Returns
    -------
    tuple
        ``(a0, ..., a7)``: floats for scalar input, broadcast arrays otherwise.

    Raises
    ------
    ValueError
        If ``T`` is not positive and finite.
    """
    (s0, sf, v0, vf, acc0, accf, j0, jf, T), scalar = _prepare(
        (s0, sf, v0, vf, a0, af, j0, jf), T
    )
    h = sf - s0
    T2, T3 = T**2, T**3
    c4 = (210 * h - (120 * v0 + 90 * vf) * T - (30 * acc0 - 15 * accf) * T2
          - (4 * j0 + jf) * T3) / (6 * T**4)
    c5 = (-504 * h + (270 * v0 + 234 * vf) * T + (60 * acc0 - 42 * accf) * T2
          + (6 * j0 + 3 * jf) * T3) / (6 * T**5)
    c6 = (420 * h - (216 * v0 + 204 * vf) * T - (45 * acc0 - 39 * accf) * T2
          - (4 * j0 + 3 * jf) * T3) / (6 * T**6)
    c7 = (-120 * h + (60 * v0 + 60 * vf) * T + (12 * acc0 - 12 * accf) * T2
          + (j0 + jf) * T3) / (6 * T**7)
    return _finish([s0, v0, acc0 / 2, j0 / 6, c4, c5, c6, c7], scalar)


# --------------------------------------------------------------------------------------------
# 1-D profiles s(t) along one edge
# --------------------------------------------------------------------------------------------


def _horner(c: Coefficients, x):
    """``sum c[k] x^k``; works on plain floats (fast scalar path) and on numpy arrays alike."""
    y = c[-1]
    for a in c[-2::-1]:
        y = y * x + a
    return y


def _horner_into(c: Coefficients, x: np.ndarray, out: np.ndarray) -> None:
    """:func:`_horner` on an array, in place in ``out`` (no temporaries; the same operations
    in the same order, so the same bits)."""
    if len(c) == 1:
        out[...] = c[0]
        return
    np.multiply(x, c[-1], out=out)
    out += c[-2]
    for a in c[-3::-1]:
        out *= x
        out += a


def _sort_order(t: np.ndarray) -> np.ndarray | None:
    """``None`` if the 1-D times ``t`` are already non-decreasing, else a stable sort order
    (NaN, never in order, goes last: numpy's searchsorted takes it for the largest)."""
    if len(t) < 2 or (t[1:] >= t[:-1]).all():
        return None
    return np.argsort(t, kind="stable")


def _unsort(a: np.ndarray, order: np.ndarray | None, axis: int) -> np.ndarray:
    """Undo :func:`_sort_order` along ``axis`` of values computed on ``t[order]``."""
    if order is None:
        return a
    out = np.empty_like(a)
    index = [slice(None)] * a.ndim
    index[axis] = order
    out[tuple(index)] = a
    return out


def _derivative(c: Coefficients) -> Coefficients:
    return tuple(k * c[k] for k in range(1, len(c))) or (0.0,)


@dataclass(frozen=True)
class Profile:
    """Arc coordinate ``s(t)`` along one edge: a piecewise polynomial on ``[0, duration]``.

    Attributes
    ----------
    method : str
        One of :data:`PLANNERS`.
    length, duration : float
        Edge length ``L`` (m) and duration ``T`` (s); ``s`` goes from 0 to ``L``.
    breaks : tuple of float
        Local start time of each polynomial piece (``breaks[0] == 0``).
    pieces : tuple
        Per piece, the coefficient tuples of ``s, s', s'', s'''`` in powers of the time since
        the piece's start.
    """

    method: str
    length: float
    duration: float
    breaks: tuple[float, ...]
    pieces: tuple[tuple[Coefficients, Coefficients, Coefficients, Coefficients], ...]

    @classmethod
    def from_polynomials(
        cls, method: str, length: float, duration: float, breaks: Sequence[float],
        polynomials: Sequence[Coefficients],
    ) -> Profile:
        """Build a profile from the coefficients of ``s`` on each piece (derivatives added)."""
        pieces = []
        for c in polynomials:
            c = tuple(float(a) for a in c)
            d1 = _derivative(c)
            d2 = _derivative(d1)
            pieces.append((c, d1, d2, _derivative(d2)))
        return cls(method, float(length), float(duration), tuple(float(b) for b in breaks),
                   tuple(pieces))

    def _evaluate_sorted(self, u: np.ndarray, out: np.ndarray) -> None:
        """Write ``s, s', s'', s'''`` at the sorted local times ``u`` (1-D, no clamping) into
        the rows of ``out`` (4, len(u)); before 0 the first piece is extended."""
        # Sorted times make each piece one contiguous run: slices instead of masks.
        cuts = [0, *np.searchsorted(u, self.breaks[1:], side="left").tolist(), len(u)]
        for k, (start, polys) in enumerate(zip(self.breaks, self.pieces, strict=True)):
            lo, hi = cuts[k], cuts[k + 1]
            if lo == hi:
                continue
            local = u[lo:hi] - start if k else u[lo:hi]  # the first piece starts at 0
            for row, c in zip(out, polys, strict=True):
                _horner_into(c, local, row[lo:hi])

    def _evaluate(self, t: np.ndarray) -> Vector4:
        """``s, s', s'', s'''`` on 1-D local times (no clamping; the right piece by break
        times)."""
        order = _sort_order(t)
        out = np.empty((4, len(t)))
        self._evaluate_sorted(t if order is None else t[order], out)
        return tuple(_unsort(out, order, axis=1))

    def evaluate(self, t: ArrayLike) -> Vector4:
        """Arc coordinate and its first three time derivatives at local times ``t``.

        Parameters
        ----------
        t : array_like
            Local times (s). Before 0 the platform rests at ``s = 0``, after ``duration`` at
            ``s = length``; at a break time the later piece is taken.

        Returns
        -------
        tuple of ndarray
            ``(s, ds, dds, ddds)``, each of the shape of ``t``.
        """
        t = np.asarray(t, dtype=float)
        flat = t.reshape(-1)  # 1-D inside, so that 0-d input works with masks and out=
        s, ds, dds, ddds = self._evaluate(flat)
        before, after = flat < 0, flat > self.duration
        s[before], s[after] = 0.0, self.length
        for d in (ds, dds, ddds):
            d[before | after] = 0.0
        return s.reshape(t.shape), ds.reshape(t.shape), dds.reshape(t.shape), ddds.reshape(t.shape)

    def evaluate_scalar(self, t: float) -> tuple[float, float, float, float]:
        """``(s, s', s'', s''')`` at one local time in ``[0, duration]``, on plain floats."""
        k = bisect_right(self.breaks, t) - 1 if len(self.breaks) > 1 else 0
        u = t - self.breaks[max(k, 0)]
        c, d1, d2, d3 = self.pieces[max(k, 0)]
        return _horner(c, u), _horner(d1, u), _horner(d2, u), _horner(d3, u)

    @property
    def peak_speed(self) -> float:
        """Largest ``|s'|`` on ``[0, duration]`` (piece ends and the interior zeros of s'')."""
        ends = [*self.breaks[1:], self.duration]
        peak = 0.0
        for start, end, (_, d1, d2, _) in zip(self.breaks, ends, self.pieces, strict=True):
            candidates = [0.0, end - start]
            if len(d2) > 1 and any(d2[1:]):
                roots = npoly.polyroots(d2)
                candidates += [r.real for r in roots
                               if abs(r.imag) < 1e-12 and 0 < r.real < end - start]
            peak = max(peak, *(abs(_horner(d1, u)) for u in candidates))
        return peak


def edge_profile(method: str, length: float, duration: float) -> Profile:
    """The rest-to-rest (or, for ``none``, constant-speed) profile of ``method`` on one edge.

    Parameters
    ----------
    method : str
        One of :data:`PLANNERS`.
    length : float
        Edge length ``L`` > 0 (m).
    duration : float
        Edge duration ``T`` > 0 (s).

    Returns
    -------
    Profile

    Raises
    ------
    ValueError
        For an unknown method or a non-positive length or duration.
    """
    _check_method(method)
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"edge length must be positive and finite: got {length!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"edge duration must be positive and finite: got {duration!r}")
    L, T = float(length), float(duration)
    if method == "none":
        return Profile.from_polynomials(method, L, T, [0.0], [(0.0, L / T)])
    if method == "parabolic":
        # Bang-bang: 4L/T^2 up to the peak speed 2L/T at T/2, then the same down. The
        # acceleration reverses at mid-edge: the tension mutation of the paper's Fig. 5a.
        acc = 4 * L / T**2
        return Profile.from_polynomials(
            method, L, T, [0.0, T / 2], [(0.0, 0.0, acc / 2), (L / 2, 2 * L / T, -acc / 2)]
        )
    if method == "cubic":
        poly = cubic_coefficients(0.0, L, 0.0, 0.0, T)
    elif method == "quintic":
        poly = quintic_coefficients(0.0, L, 0.0, 0.0, 0.0, 0.0, T)
    else:
        poly = septic_coefficients(0.0, L, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, T)
    return Profile.from_polynomials(method, L, T, [0.0], [poly])


def _check_method(method: str) -> None:
    if method not in PLANNERS:
        raise ValueError(f"unknown method {method!r}; valid methods are: {', '.join(PLANNERS)}")


# --------------------------------------------------------------------------------------------
# Trajectories through waypoints
# --------------------------------------------------------------------------------------------


class TrajectorySample(NamedTuple):
    """Samples of a trajectory: ``t`` of shape (n,), the others of shape (n, 3)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class Trajectory:
    """A planned path: straight edges between waypoints, at rest at every waypoint.

    Made by :func:`plan`. Edge ``i`` goes from ``waypoints[i]`` to ``waypoints[i + 1]`` during
    ``[t_start[i], t_start[i] + durations[i])``.

    Attributes
    ----------
    waypoints : ndarray, shape (m + 1, 3)
    durations : ndarray, shape (m,)
    method : str
    profiles : tuple of Profile
        The 1-D profile of each edge.
    t_start : ndarray, shape (m,)
        Start time of each edge (s).
    duration : float
        Total duration (s).
    edge_lengths, average_speeds, peak_speeds : ndarray, shape (m,)
        Length (m), length / duration and largest speed (m/s) of each edge.
    directions : ndarray, shape (m, 3)
        Unit vector along each edge.
    """

    def __init__(self, waypoints: np.ndarray, durations: np.ndarray, method: str) -> None:
        self.method = method
        self.waypoints = _readonly(np.array(waypoints, dtype=float))
        self.durations = _readonly(np.array(durations, dtype=float))
        delta = np.diff(self.waypoints, axis=0)
        self.edge_lengths = _readonly(np.linalg.norm(delta, axis=1))
        self.directions = _readonly(delta / self.edge_lengths[:, None])
        ends = np.cumsum(self.durations)
        # Edge i+1 starts where edge i ends, with the same float, so no gap or overlap.
        self.t_start = _readonly(np.concatenate(([0.0], ends[:-1])))
        self._edge_bounds = _readonly(np.concatenate(([0.0], ends)))  # starts, then the end
        self.duration = float(ends[-1])
        self.profiles = tuple(edge_profile(method, L, T)
                              for L, T in zip(self.edge_lengths, self.durations, strict=True))
        self.average_speeds = _readonly(self.edge_lengths / self.durations)
        # Plain-float copies for sample_at: bisect and Horner on floats avoid numpy overhead.
        self._t_start_list = [float(t) for t in self.t_start]
        self._start_points = [tuple(map(float, p)) for p in self.waypoints[:-1]]
        self._direction_tuples = [tuple(map(float, d)) for d in self.directions]
        self._rest_first = np.vstack([self.waypoints[0], np.zeros((3, 3))])
        self._rest_last = np.vstack([self.waypoints[-1], np.zeros((3, 3))])

    @cached_property
    def peak_speeds(self) -> np.ndarray:
        """Largest speed of each edge (m/s), shape (m,); found when first asked for (its
        polynomial roots are most of a plan's cost, and sampling does not need them)."""
        return _readonly(np.array([p.peak_speed for p in self.profiles]))

    def __repr__(self) -> str:
        return (f"Trajectory(method={self.method!r}, edges={len(self.durations)}, "
                f"duration={self.duration:g} s)")

    def sample(self, t: ArrayLike) -> TrajectorySample:
        """Position, velocity, acceleration and jerk at the times ``t``, vectorised.

        Parameters
        ----------
        t : array_like, shape (n,)
            Times (s). Before 0 the platform rests at the first waypoint, from the end on at the
            last one; at a corner time exactly it is at the start of the next edge.

        Returns
        -------
        TrajectorySample
            ``t`` (n,) and ``position, velocity, acceleration, jerk`` (n, 3).

        Raises
        ------
        ValueError
            If ``t`` is not 1-D or holds NaN.
        """
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            t = t.reshape(1)
        if t.ndim != 1:
            raise ValueError(f"t must be a 1-D array of times: got shape {t.shape}")
        if np.isnan(t).any():
            raise ValueError("t holds NaN")
        order = _sort_order(t)
        ts = t if order is None else t[order]
        # Sorted, every edge (and the rest before and after) is one contiguous run of samples.
        cuts = np.searchsorted(ts, self._edge_bounds, side="left").tolist()
        arc = np.empty((4, len(ts)))  # s, s', s'', s''' along each sample's edge
        tracks = np.empty((4, len(ts), 3))  # position, velocity, acceleration, jerk
        for rest, point in ((slice(0, cuts[0]), self.waypoints[0]),
                            (slice(cuts[-1], None), self.waypoints[-1])):
            tracks[:, rest] = 0.0
            tracks[0, rest] = point
        for i, profile in enumerate(self.profiles):
            lo, hi = cuts[i], cuts[i + 1]
            if lo == hi:
                continue
            profile._evaluate_sorted(ts[lo:hi] - self.t_start[i], arc[:, lo:hi])
            # one component at a time: numpy is slow on a last axis of length 3
            for j, (start, unit) in enumerate(zip(self._start_points[i],
                                                  self._direction_tuples[i], strict=True)):
                for k in range(4):
                    np.multiply(arc[k, lo:hi], unit, out=tracks[k, lo:hi, j])
                tracks[0, lo:hi, j] += start
        tracks = _unsort(tracks, order, axis=1)
        return TrajectorySample(t.copy(), tracks[0], tracks[1], tracks[2], tracks[3])

    def sample_at(self, t: float) -> Vector4:
        """Position, velocity, acceleration and jerk, each shape (3,), at one time ``t`` (s).

        Cheap enough for a 1 kHz control loop: bisect on the edge start times and Horner's rule
        on plain floats. Same conventions as :meth:`sample`.
        """
        if t != t:  # NaN
            raise ValueError("t is NaN")
        if t >= self.duration:
            rest = self._rest_last.copy()
            return rest[0], rest[1], rest[2], rest[3]
        i = bisect_right(self._t_start_list, t) - 1
        if i < 0:
            rest = self._rest_first.copy()
            return rest[0], rest[1], rest[2], rest[3]
        s, ds, dds, ddds = self.profiles[i].evaluate_scalar(t - self._t_start_list[i])
        x, y, z = self._start_points[i]
        dx, dy, dz = self._direction_tuples[i]
        out = np.array(((x + s * dx, y + s * dy, z + s * dz),
                        (ds * dx, ds * dy, ds * dz),
                        (dds * dx, dds * dy, dds * dz),
                        (ddds * dx, ddds * dy, ddds * dz)))
        return out[0], out[1], out[2], out[3]


def plan(waypoints: ArrayLike, durations: ArrayLike, method: str = "quintic") -> Trajectory:
    """Plan a rest-to-rest motion along straight edges between waypoints.

    Parameters
    ----------
    waypoints : array_like, shape (m + 1, 3)
        Corner points (m), m >= 1 edges; consecutive points must differ.
    durations : array_like, shape (m,)
        Duration of each edge (s), > 0.
    method : str, default "quintic"
        One of :data:`PLANNERS`.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        For a bad shape, non-finite or non-positive values, coinciding consecutive waypoints or
        an unknown method. Edges and waypoints are numbered from 0, as in the arrays.
    """
    _check_method(method)
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
        raise ValueError(
            f"waypoints must have shape (m+1, 3) with at least 2 points: got shape {w.shape}"
        )
    d = np.asarray(durations, dtype=float)
    m = w.shape[0] - 1
    if d.ndim != 1:
        raise ValueError(f"durations must be a 1-D array: got shape {d.shape}")
    if d.shape[0] != m:
        raise ValueError(
            f"durations must have one entry per edge: got {d.shape[0]} for {m} edges"
        )
    for k, p in enumerate(w):
        if not np.all(np.isfinite(p)):
            raise ValueError(f"waypoint {k} is not finite: {p.tolist()}")
    for i, T in enumerate(d):
        if not math.isfinite(T):
            raise ValueError(f"duration of edge {i} is {T} s; it must be finite")
        if T <= 0:
            raise ValueError(f"duration of edge {i} is {T} s; it must be positive")
    for i in range(m):
        if np.array_equal(w[i], w[i + 1]):
            raise ValueError(f"waypoints {i} and {i + 1} coincide (edge {i} has zero length)")
    return Trajectory(w, d, method)


def paper_triangle() -> tuple[np.ndarray, np.ndarray]:
    """The paper's spatial triangle p1 -> p2 -> p3 -> p1 (Fig. 4) with 10 / 5 / 5 s per edge.

    Returns
    -------
    waypoints : ndarray, shape (4, 3)
        ``[[10, 10, 5], [30, 25, 10], [20, 20, 6], [10, 10, 5]]`` m.
    durations : ndarray, shape (3,)
        ``[10, 5, 5]`` s.
    """
    waypoints = np.array([[10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0],
                          [10.0, 10.0, 5.0]])
    return waypoints, np.array([10.0, 5.0, 5.0])
