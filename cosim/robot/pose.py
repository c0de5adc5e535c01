"""One platform pose's cable geometry, tension distribution and the paper controller's step:
``libcablepose`` (``fmus/kernels/pose.c``) through ctypes.

For one pose these are 3x4 problems of a few dozen multiplications, which a controller asks for
at every communication step: in Python the interpreter's cost per operation is a hundred times
the arithmetic, in numpy the per-call overhead. The batched, vectorised versions live in
:mod:`cosim.robot.camera_robot`, which calls these for one pose. Here the minimum-norm solution
is Cramer's rule on the symmetric 3x3 W W^T and the null vector the cofactors of W; numpy's
solve and det factorize instead, so the two agree to a few ulp, not to the bit.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence
from functools import cache
from typing import TYPE_CHECKING, NamedTuple

from fmus import pose_library

if TYPE_CHECKING:
    from cosim.robot.camera_robot import CameraRobot

__all__ = ["ABI_VERSION", "FeedForwardKernel", "Pose", "PoseTensions", "distribute",
           "pose_geometry", "pulley_array"]

ABI_VERSION = 1
"""The array layouts of ``fmus/kernels/pose.h`` this module reads (``PK_ABI_VERSION``)."""

METHOD_CODES = {"min-norm": 0, "centred": 1, "closest": 2}
"""Tension-distribution methods by their code in ``pose.h`` (``enum pk_method``)."""

_Doubles = {n: ctypes.c_double * n for n in (3, 4, 11, 12, 16, 17, 20, 31)}
Vector3 = tuple[float, float, float]


@cache
def _library() -> ctypes.CDLL:
    """The built library, its ABI checked (``$CABLECAM_POSE_LIBRARY`` names another build)."""
    lib = ctypes.CDLL(os.environ.get("CABLECAM_POSE_LIBRARY") or str(pose_library()))
    if lib.pk_abi_version() != ABI_VERSION:
        raise ImportError(f"libcablepose ABI {lib.pk_abi_version()} != {ABI_VERSION} of "
                          f"{__name__}: rebuild with fmus.pose_library(rebuild=True)")
    # arrays are passed as they are (no argtypes: ctypes' conversion would cost more than the
    # call); the wrappers below only ever pass arrays of the sizes pose.h declares
    for name in ("pk_geometry", "pk_distribute", "pk_feedforward"):
        getattr(lib, name).restype = ctypes.c_int if name != "pk_geometry" else None
    return lib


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


def _doubles(n: int, values: Sequence[float], what: str) -> ctypes.Array:
    """``values`` as a C array of n doubles (a wrong count is an error, never zero-filled)."""
    if len(values) != n:
        raise ValueError(f"{what} needs {n} values, got {len(values)}")
    return _Doubles[n](*values)


def pulley_array(pulleys: Sequence[Sequence[float]]) -> ctypes.Array:
    """The four pulley exit points (4 rows x, y, z, m) as the kernels read them."""
    flat = [float(v) for row in pulleys for v in row]
    if len(flat) != 12:
        raise ValueError(f"four pulleys of 3 coordinates expected, got {len(flat)} numbers")
    return _Doubles[12](*flat)


def pose_geometry(pulleys: ctypes.Array, X: Sequence[float]) -> Pose:
    """Chords, unit vectors and the null vector at the platform position ``X`` (m) for the
    pulleys of :func:`pulley_array`."""
    out = _Doubles[20]()
    _library().pk_geometry(pulleys, _doubles(3, X, "a platform position"), out)
    v = out[:]
    return Pose(tuple(X), tuple(v[0:4]), (tuple(v[4:7]), tuple(v[7:10]), tuple(v[10:13]),
                                          tuple(v[13:16])), tuple(v[16:20]))


def distribute(pulleys: ctypes.Array, X: Sequence[float], f: Sequence[float],
               lower: Sequence[float], upper: Sequence[float], method: str,
               previous: Sequence[float] | None = None, half_weight: float = 0.0
               ) -> PoseTensions:
    """T = T0 + lambda h with lambda on the exact interval where lower <= T <= upper.

    ``method`` is "min-norm", "centred" or "closest" (to ``previous``). ``half_weight``
    w = rho g / 2 > 0 adds the heavy-cable correction (see ``pk_distribute`` in pose.h). An
    infeasible pose gets the least-violating choice, the middle of the (empty) interval, with
    ``feasible`` False.
    """
    code = METHOD_CODES.get(method)
    if code is None:
        raise ValueError(f"unknown tension method {method!r}; use one of {tuple(METHOD_CODES)}")
    if method == "closest" and previous is None:
        raise ValueError("method 'closest' needs the previous tensions")
    out = _Doubles[11]()
    feasible = _library().pk_distribute(
        pulleys, _doubles(3, X, "a platform position"), _doubles(3, f, "the wrench"),
        _doubles(4, lower, "the lower limits"), _doubles(4, upper, "the upper limits"),
        ctypes.c_double(half_weight), code,
        None if previous is None else _doubles(4, previous, "the previous tensions"), out)
    v = out[:]
    return PoseTensions(v[0:4], v[8], (v[9], v[10]), v[4:8], bool(feasible))


class FeedForwardKernel:
    """The paper controller's step after its PD law (``pk_feedforward`` in pose.h), with its
    own buffers: one per controller.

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
        self._robot = _Doubles[31](*data)
        self._in, self._out = _Doubles[17](), _Doubles[16]()
        self._fn = _library().pk_feedforward

    def __call__(self, X: list[float], V: list[float], a: list[float], omega: list[float],
                 T_prev: list[float]) -> tuple[list[float], list[float], list[float],
                                               list[float], bool]:
        """(tau, pulley-end T, chord T, null vector h, feasible) for the platform position and
        velocity, the commanded acceleration, the winch speeds and the last chord tensions."""
        self._in[:] = X + V + a + omega + T_prev
        feasible = self._fn(self._robot, self._in, self._out)
        v = self._out[:]
        return v[0:4], v[4:8], v[8:12], v[12:16], bool(feasible)
