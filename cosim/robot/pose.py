"""One platform pose's cable geometry, tension distribution and the paper controller's step,
compiled (``fmus/kernels/kernels.c``, loaded by :mod:`cosim.robot.kernels`).

For one pose these are 3x4 problems of a few dozen multiplications, which a controller asks for
at every communication step: in Python the interpreter's cost per operation is a hundred times
the arithmetic, in numpy the per-call overhead. The batched, vectorised versions live in
:mod:`cosim.robot.camera_robot`, which calls these for one pose. Here the minimum-norm solution
is Cramer's rule on the symmetric 3x3 W W^T and the null vector the cofactors of W; numpy's
solve and det factorize instead, so the two agree to a few ulp, not to the bit.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

from cosim.robot.kernels import doubles, library

if TYPE_CHECKING:
    from cosim.robot.camera_robot import CameraRobot

__all__ = ["FeedForwardKernel", "Pose", "PoseTensions", "distribute", "pose_geometry",
           "pulley_array"]

METHOD_CODES = {"min-norm": 0, "centred": 1, "closest": 2}
"""Tension-distribution methods by their code in ``kernels.h`` (``enum pk_method``)."""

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


def pulley_array(pulleys: Sequence[Sequence[float]]) -> ctypes.Array:
    """The four pulley exit points (4 rows x, y, z, m) as the kernels read them."""
    flat = [float(v) for row in pulleys for v in row]
    if len(flat) != 12:
        raise ValueError(f"four pulleys of 3 coordinates expected, got {len(flat)} numbers")
    return doubles(12, flat)


def pose_geometry(pulleys: ctypes.Array, X: Sequence[float]) -> Pose:
    """Chords, unit vectors and the null vector at the platform position ``X`` (m) for the
    pulleys of :func:`pulley_array`."""
    out = doubles(20)
    library().pk_geometry(pulleys, doubles(3, X, "a platform position"), out)
    v = out[:]
    return Pose(tuple(X), tuple(v[0:4]), (tuple(v[4:7]), tuple(v[7:10]), tuple(v[10:13]),
                                          tuple(v[13:16])), tuple(v[16:20]))


def distribute(pulleys: ctypes.Array, X: Sequence[float], f: Sequence[float],
               lower: Sequence[float], upper: Sequence[float], method: str,
               previous: Sequence[float] | None = None, half_weight: float = 0.0
               ) -> PoseTensions:
    """T = T0 + lambda h with lambda on the exact interval where lower <= T <= upper.

    ``method`` is "min-norm", "centred" or "closest" (to ``previous``). ``half_weight``
    w = rho g / 2 > 0 adds the heavy-cable correction (see ``pk_distribute`` in kernels.h). An
    infeasible pose gets the least-violating choice, the middle of the (empty) interval, with
    ``feasible`` False.
    """
    code = METHOD_CODES.get(method)
    if code is None:
        raise ValueError(f"unknown tension method {method!r}; use one of {tuple(METHOD_CODES)}")
    if method == "closest" and previous is None:
        raise ValueError("method 'closest' needs the previous tensions")
    out = doubles(11)
    feasible = library().pk_distribute(
        pulleys, doubles(3, X, "a platform position"), doubles(3, f, "the wrench"),
        doubles(4, lower, "the lower limits"), doubles(4, upper, "the upper limits"),
        ctypes.c_double(half_weight), code,
        None if previous is None else doubles(4, previous, "the previous tensions"), out)
    v = out[:]
    return PoseTensions(v[0:4], v[8], (v[9], v[10]), v[4:8], bool(feasible))


class FeedForwardKernel:
    """The paper controller's step after its PD law (``pk_feedforward`` in kernels.h), with its
    own buffers: one per controller. ``robot_data`` is the robot's array the kernels read
    (``PK_FF_ROBOT``), also that of the whole step on an element's values
    (``pk_feedforward_element``, bound in :mod:`cosim.control.feedforward`).

    Parameters
    ----------
    robot : CameraRobot
        The controller's nominal model.
    winch_damping : float
        K_w (N m s/rad).
    cable_weight : bool
        Feed forward the cables' weight and inertia.
    """

    def __init__(self, robot: CameraRobot, winch_damping: float, cable_weight: bool) -> None:
        data = [*(float(v) for v in robot.pulleys.ravel()), robot.mass, robot.gravity,
                robot.cable_rho, robot.T_min, robot.T_max, *robot.motor_A.tolist(),
                *robot.motor_C.tolist(), *robot.lever.tolist(), float(winch_damping),
                1.0 if cable_weight else 0.0]
        self.robot_data = doubles(31, data, "the feed-forward's robot data")
        self._in, self._out = doubles(17), doubles(16)
        self._fn = library().pk_feedforward

    def __call__(self, X: list[float], V: list[float], a: list[float], omega: list[float],
                 T_prev: list[float]) -> tuple[list[float], list[float], list[float],
                                               list[float], bool]:
        """(tau, pulley-end T, chord T, null vector h, feasible) for the platform position and
        velocity, the commanded acceleration, the winch speeds and the last chord tensions."""
        self._in[:] = X + V + a + omega + T_prev
        feasible = self._fn(self.robot_data, self._in, self._out)
        v = self._out[:]
        return v[0:4], v[4:8], v[8:12], v[12:16], bool(feasible)
