"""The camera robot: geometry, kinematics, statics and the tension distribution.

One description of the robot (pulleys, platform, cable and motor data) whose defaults are Table 1
as written in the FMU's variable table (``fmus/CablePlatform/variables.toml``), so the plant FMU
and the controller start from the same numbers. Everything is vectorised: a pose ``X`` may have
shape (3,) or (n, 3) and results gain the leading axis.

Conventions: cable i runs from the platform point X to its pulley exit point A_i; u_i is the unit
vector from X to A_i; the structure matrix W = [u_1 .. u_4] (3x4) maps cable tensions to the
force on the platform, W T = f. The paper writes the same balance with its Jacobian J (eq. 7,
J^T tau); the length Jacobian here is dL/dX = -u_i^T.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Literal

import numpy as np

from cosim.errors import RobotError
from cosim.robot.pose import Pose, PoseTensions, distribute, pose_geometry, pulley_array
from fmus.table import defaults, names

__all__ = ["CameraRobot", "InfeasibleWrench", "TensionDistribution"]

Method = Literal["min-norm", "centred", "closest"]
METHODS = ("min-norm", "centred", "closest")


class InfeasibleWrench(RobotError, ValueError):
    """No tension distribution keeps every cable within its limits.

    Attributes
    ----------
    pose : ndarray
        The platform position (m).
    wrench : ndarray
        The force the cables had to exert on the platform (N).
    cable : int
        1-based number of a violated cable.
    index : int or None
        Position in a batch, if the call was batched.
    """

    def __init__(self, message: str, pose: np.ndarray, wrench: np.ndarray, cable: int,
                 index: int | None = None) -> None:
        super().__init__(message)
        self.pose, self.wrench, self.cable, self.index = pose, wrench, cable, index


@dataclass(frozen=True)
class TensionDistribution:
    """Cable tensions T = T0 + lambda h for one or many poses.

    Attributes
    ----------
    tensions : ndarray (..., 4)
        The chosen tensions (N).
    lam : ndarray (...)
        The null-space coordinate lambda of the choice (N).
    interval : ndarray (..., 2)
        The exact feasible interval [lambda_lo, lambda_hi].
    minimum_norm : ndarray (..., 4)
        T0 = W^+ f, the minimum-norm solution of W T = f.
    null_vector : ndarray (..., 4)
        h, unit, W h = 0, h_1 > 0.
    feasible : ndarray of bool (...)
        Whether the interval is not empty (always true unless ``raise_on_infeasible=False``).
    """

    tensions: np.ndarray
    lam: np.ndarray
    interval: np.ndarray
    minimum_norm: np.ndarray
    null_vector: np.ndarray
    feasible: np.ndarray


@dataclass(frozen=True)
class CameraRobot:
    """A four-cable suspended camera robot (point-mass platform, three translations).

    Attributes follow Table 1 of the paper (``CameraRobot.paper()``); motor data are per motor
    and on the motor side (A inertia, C viscous friction, reduction n, winch radius r_w).
    """

    pulleys: np.ndarray
    mass: float
    gravity: float
    cable_E: float
    cable_d: float
    cable_rho: float
    cable_c: float
    T_min: float
    T_max: float
    motor_A: np.ndarray
    motor_C: np.ndarray
    motor_n: np.ndarray
    winch_radius: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    start: np.ndarray = field(default_factory=lambda: np.zeros(3))

    # ------------------------------------------------------------------ construction
    @classmethod
    def paper(cls) -> CameraRobot:
        """Table 1 of the paper, read from the FMU's variable table."""
        return cls.from_fmu_parameters({})

    @classmethod
    def from_fmu_parameters(cls, parameters: dict) -> CameraRobot:
        """The robot the plant FMU simulates with these parameter values (others default)."""
        d = {**defaults(), **parameters}
        unknown = set(parameters) - set(defaults())
        if unknown:
            raise KeyError(f"not FMU parameters: {sorted(unknown)}")
        per = lambda pattern: np.array([d[n] for n in names(pattern)], dtype=float)  # noqa: E731
        return cls(
            pulleys=per("pulley[{i}].r[{k}]").reshape(-1, 3), mass=float(d["platform.m"]),
            gravity=float(d["g"]), cable_E=float(d["cable.E"]), cable_d=float(d["cable.d"]),
            cable_rho=float(d["cable.rho"]), cable_c=float(d["cable.c"]),
            T_min=float(d["cable.T_min"]), T_max=float(d["cable.T_max"]),
            motor_A=per("motor[{i}].A"), motor_C=per("motor[{i}].C"), motor_n=per("motor[{i}].n"),
            winch_radius=per("motor[{i}].r_w"), tau_min=per("motor[{i}].tau_min"),
            tau_max=per("motor[{i}].tau_max"), start=per("platform.r_start[{k}]"))

    def fmu_parameters(self) -> dict[str, float]:
        """The plant FMU's parameter values that describe this robot."""
        p: dict[str, float] = {"platform.m": self.mass, "g": self.gravity,
                               "cable.E": self.cable_E, "cable.d": self.cable_d,
                               "cable.rho": self.cable_rho, "cable.c": self.cable_c,
                               "cable.T_min": self.T_min, "cable.T_max": self.T_max}
        for pattern, values in (("pulley[{i}].r[{k}]", self.pulleys),
                                ("motor[{i}].A", self.motor_A), ("motor[{i}].C", self.motor_C),
                                ("motor[{i}].n", self.motor_n),
                                ("motor[{i}].r_w", self.winch_radius),
                                ("motor[{i}].tau_min", self.tau_min),
                                ("motor[{i}].tau_max", self.tau_max),
                                ("platform.r_start[{k}]", self.start)):
            p.update(zip(names(pattern), map(float, np.ravel(values)), strict=True))
        return p

    def replace(self, **changes: object) -> CameraRobot:
        """A copy with some attributes changed."""
        return replace(self, **changes)

    @property
    def EA(self) -> float:
        """Axial stiffness E pi d^2 / 4 (N)."""
        return self.cable_E * np.pi * self.cable_d ** 2 / 4

    @property
    def lever(self) -> np.ndarray:
        """r_w / n per motor (m/rad): cable length per motor radian."""
        return self.winch_radius / self.motor_n

    @property
    def gravity_vector(self) -> np.ndarray:
        """(0, 0, -g)."""
        return np.array([0.0, 0.0, -self.gravity])

    # ------------------------------------------------------------------ kinematics
    def inverse_kinematics(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chord lengths and unit vectors of the cables.

        Parameters
        ----------
        X : array (..., 3)
            Platform positions (m).

        Returns
        -------
        L : ndarray (..., 4)
            Straight distances platform - pulley (m).
        U : ndarray (..., 4, 3)
            Unit vectors from the platform to each pulley.
        """
        X = np.asarray(X, dtype=float)
        if X.shape == (3,):
            L, U = self._for_pose("kinematics", X, self._inverse_kinematics)
            return L.copy(), U.copy()
        return self._inverse_kinematics(X)

    def _inverse_kinematics(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.pulleys - X[..., None, :]
        L = np.sqrt(np.einsum("...ik,...ik->...i", d, d))
        return L, d / L[..., None]

    def _for_pose(self, what: str, X: np.ndarray, compute: Callable) -> Any:
        """``compute(X)`` for one pose (3,), remembered for the last pose asked: a controller
        and an observer ask for the same pose several times per step."""
        key = X.tobytes()
        cache = self.__dict__.setdefault("_pose_cache", {})  # frozen dataclass: no field
        last = cache.get(what)
        if last is None or last[0] != key:
            last = cache[what] = (key, compute(X))
        return last[1]

    def structure_matrix(self, X: np.ndarray) -> np.ndarray:
        """W (..., 3, 4): columns u_i, so that W T is the cable force on the platform."""
        return np.swapaxes(self.inverse_kinematics(X)[1], -1, -2)

    def length_jacobian(self, X: np.ndarray) -> np.ndarray:
        """dL/dX (..., 4, 3) = -u_i^T (the paper's J up to sign and ordering)."""
        return -self.inverse_kinematics(X)[1]

    def null_vector(self, X: np.ndarray) -> np.ndarray:
        """Unit h (..., 4) with W h = 0 and h_1 > 0 (cofactors of W)."""
        X = np.asarray(X, dtype=float)
        if X.shape == (3,):
            return np.array(self.pose(X).h)
        return _null_vector(self.structure_matrix(X))

    def pose(self, X: np.ndarray | list[float]) -> Pose:
        """The cable geometry of one platform position (3,) on plain floats (chords, unit
        vectors, null vector; see :mod:`cosim.robot.pose`), remembered for the last pose
        asked: a controller and an observer ask for it several times per step."""
        key = tuple(X.tolist() if isinstance(X, np.ndarray) else X)
        cache = self.__dict__.setdefault("_pose_cache", {})  # frozen dataclass: no field
        last = cache.get("pose")
        if last is None or last.X != key:
            last = cache["pose"] = pose_geometry(self._pulleys, key)
        return last

    def cable_kinematics(self, X: np.ndarray, V: np.ndarray,
                         A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Chord lengths and their first two time derivatives along a platform trajectory.

        Returns
        -------
        L, L_dot, L_ddot : ndarray (..., 4)
            ``L_dot = -u.V`` and ``L_ddot = -u.A + (|V|^2 - (u.V)^2) / L``.
        """
        L, U = self.inverse_kinematics(X)
        V = np.asarray(V, dtype=float)
        uv = np.einsum("...ik,...k->...i", U, V)
        ua = np.einsum("...ik,...k->...i", U, np.asarray(A, dtype=float))
        vv = np.einsum("...k,...k->...", V, V)[..., None]
        return L, -uv, -ua + (vv - uv ** 2) / L

    # ------------------------------------------------------------------ statics
    def required_wrench(self, acceleration: np.ndarray | None = None,
                        external: np.ndarray | None = None) -> np.ndarray:
        """Force the cables must exert on the rigid platform: m (a - g) - F_ext."""
        a = np.zeros(3) if acceleration is None else np.asarray(acceleration, dtype=float)
        f = self.mass * (a - self.gravity_vector)
        return f if external is None else f - np.asarray(external, dtype=float)

    def cable_weight_offsets(self, X: np.ndarray) -> np.ndarray:
        """Half of each cable's weight projected on its chord, delta_i = w L_i u_z,i / 2 (N).

        Heavy-cable correction (parabolic, shallow-sag approximation of the catenary): with the
        chord tension T_i, the cable pulls the platform with T_i u_i - (0, 0, w L_i / 2) and
        the pulley with the extra half weight, so to first order the platform-end tension is
        T_i - delta_i and the pulley-end tension T_i + delta_i.
        """
        L, U = self.inverse_kinematics(X)
        return 0.5 * self.cable_rho * self.gravity * L * U[..., 2]

    def distribute_pose(self, X: np.ndarray | list[float] | Pose, wrench: list[float] | None = None,
                        method: Method = "min-norm", previous: list[float] | None = None,
                        limits: tuple[object, object] | None = None,
                        cable_weight: bool = False) -> PoseTensions:
        """:meth:`distribute_tensions` for one pose on plain floats (no arrays: a controller's
        step), never raising on an infeasible wrench (``feasible`` says it); ``X`` may be the
        :meth:`pose` itself; ``limits`` are scalars or 4 values each."""
        if method not in METHODS:
            raise ValueError(f"unknown tension method {method!r}; use one of {METHODS}")
        X = X.X if isinstance(X, Pose) else X.tolist() if isinstance(X, np.ndarray) else X
        f = [0.0, 0.0, self.mass * self.gravity] if wrench is None else _floats(wrench)
        if limits is None:
            lower, upper = [self.T_min] * 4, [self.T_max] * 4
        else:
            lower, upper = (np.broadcast_to(np.asarray(v, dtype=float), (4,)).tolist()
                            for v in limits)
        return distribute(self._pulleys, X, f, lower, upper, method,
                          None if previous is None else _floats(previous),
                          0.5 * self.cable_rho * self.gravity if cable_weight else 0.0)

    def distribute_tensions(self, X: np.ndarray, wrench: np.ndarray | None = None,
                            method: Method = "min-norm", previous: np.ndarray | None = None,
                            limits: tuple[np.ndarray | float, np.ndarray | float] | None = None,
                            cable_weight: bool = False,
                            raise_on_infeasible: bool = True) -> TensionDistribution:
        """Cable tensions T = W^+ f + lambda h within the limits, lambda from the exact interval.

        The four cables leave a 1-D null space (the paper's "zero-dimensional base space" term
        of eq. 10). Each limit T_min <= T_i <= T_max bounds lambda from one side, so the feasible
        set is an interval; for this suspended robot h has mixed signs and T_min alone bounds it
        on both sides.

        Parameters
        ----------
        X : array (..., 3)
            Platform positions.
        wrench : array (..., 3), optional
            Force the cables must exert on the platform (default: static, m g upward).
        method : {"min-norm", "centred", "closest"}
            Choice on the interval: the smallest ||T|| (equals the QP), the middle, or the one
            closest to ``previous`` (continuity from step to step).
        previous : array (..., 4), optional
            Tensions of the previous step, for ``closest``.
        limits : (lower, upper), optional
            Tension limits, scalars or per cable (..., 4) (default [T_min, T_max]).
        cable_weight : bool
            Include the heavy-cable correction: the cables also carry half their weight at the
            platform end (wrench + sum w L_i / 2 upward); the limits then apply to the
            platform-end (lower) and pulley-end (upper) tensions T -/+ delta.
        raise_on_infeasible : bool
            Raise :class:`InfeasibleWrench` for the first infeasible pose; otherwise mark it in
            ``feasible`` (its tensions are then the least-violating choice).
        """
        if method not in METHODS:
            raise ValueError(f"unknown tension method {method!r}; use one of {METHODS}")
        X = np.asarray(X, dtype=float)
        if X.shape == (3,) and (limits is None or all(np.shape(v) in ((), (4,)) for v in limits)):
            one = self.distribute_pose(X, wrench, method, previous, limits, cable_weight)
            if one.feasible or not raise_on_infeasible:  # else the general path reports it
                return TensionDistribution(
                    np.array(one.tensions), np.array(one.lam), np.array(one.interval),
                    np.array(one.minimum_norm), np.array(self.pose(X).h), np.array(one.feasible))
        if X.shape[-1] != 3:
            raise ValueError(f"poses must have 3 coordinates, got shape {X.shape}")
        f = self.required_wrench() if wrench is None else np.asarray(wrench, dtype=float)
        f = np.broadcast_to(f, X.shape).copy()
        W = self.structure_matrix(X)
        lower, upper = (self.T_min, self.T_max) if limits is None else limits
        lower = np.broadcast_to(np.asarray(lower, dtype=float), (*X.shape[:-1], 4))
        upper = np.broadcast_to(np.asarray(upper, dtype=float), (*X.shape[:-1], 4))
        if cable_weight:
            delta = self.cable_weight_offsets(X)
            L = self.inverse_kinematics(X)[0]
            f[..., 2] += 0.5 * self.cable_rho * self.gravity * L.sum(axis=-1)
            lower, upper = lower + delta, upper - delta
        WWt = W @ np.swapaxes(W, -1, -2)
        T0 = np.einsum("...ki,...k->...i", W, np.linalg.solve(WWt, f[..., None])[..., 0])
        h = self.null_vector(X)  # _null_vector(W), remembered for one pose
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lower - T0) / h, (upper - T0) / h
        pos, neg = h > 1e-12, h < -1e-12
        lo_i = np.where(pos, a, np.where(neg, b, -np.inf))
        hi_i = np.where(pos, b, np.where(neg, a, np.inf))
        # a cable orthogonal to the null space must already be within its limits
        flat = ~(pos | neg) & ((T0 < lower) | (T0 > upper))
        lo, hi = lo_i.max(axis=-1), hi_i.min(axis=-1)
        feasible = (lo <= hi + 1e-9 * (1 + np.abs(T0).max(axis=-1))) & ~flat.any(axis=-1)
        if method == "min-norm":
            target = np.zeros_like(lo)
        elif method == "centred":
            target = 0.5 * (lo + hi)
        else:
            if previous is None:
                raise ValueError("method 'closest' needs the previous tensions")
            target = np.einsum("...i,...i->...", np.asarray(previous, dtype=float) - T0, h)
        lam = np.where(feasible, np.clip(target, lo, np.maximum(lo, hi)), 0.5 * (lo + hi))
        lam = np.where(np.isfinite(lam), lam, 0.0)
        if raise_on_infeasible and not np.all(feasible):
            self._raise_infeasible(X, f, feasible, lo_i, hi_i, T0, h, flat, lower, upper)
        T = T0 + lam[..., None] * h
        return TensionDistribution(T, lam, np.stack([lo, hi], axis=-1), T0, h, feasible)

    @cached_property
    def _pulleys(self) -> object:
        return pulley_array(self.pulleys)

    @staticmethod
    def _raise_infeasible(X, f, feasible, lo_i, hi_i, T0, h, flat, lower, upper) -> None:
        idx = np.argwhere(~np.atleast_1d(feasible))[0]
        batched = np.ndim(feasible) > 0
        key = tuple(idx) if batched else ()
        pose, wrench = X[key], f[key]
        where = f" (pose {idx[0]} of the batch)" if batched else ""
        head = (f"no tension distribution at X = {np.round(pose, 4).tolist()} m for the wrench "
                f"f = {np.round(wrench, 3).tolist()} N{where}: ")
        if flat[key].any():
            i = int(np.argmax(flat[key]))
            raise InfeasibleWrench(
                head + f"cable {i + 1} needs {T0[key][i]:.3f} N whatever the null-space term, "
                f"outside [{lower[key][i]:.3f}, {upper[key][i]:.3f}] N",
                pose, wrench, i + 1, int(idx[0]) if batched else None)
        a, b = int(np.argmax(lo_i[key])), int(np.argmin(hi_i[key]))
        # lambda's lower bound comes from T_min of a cable with h > 0 or T_max with h < 0
        lim_a = "T_min" if h[key][a] > 0 else "T_max"
        lim_b = "T_max" if h[key][b] > 0 else "T_min"
        raise InfeasibleWrench(
            head + f"cable {a + 1} would cross {lim_a} unless lambda >= {lo_i[key][a]:.3f} N, "
            f"cable {b + 1} would cross {lim_b} unless lambda <= {hi_i[key][b]:.3f} N",
            pose, wrench, a + 1, int(idx[0]) if batched else None)

    # ------------------------------------------------------------------ drives
    def motor_torques(self, tensions: np.ndarray, L_dot: np.ndarray,
                      L_ddot: np.ndarray) -> np.ndarray:
        """Motor torques that give cable tensions T while the cables move (eq. 6).

        tau = A phi_ddot + C phi_dot + (r_w/n) T with phi_dot = -L_dot n / r_w (positive motor
        angle reels in).
        """
        phi_dot = -np.asarray(L_dot) / self.lever
        phi_ddot = -np.asarray(L_ddot) / self.lever
        return self.motor_A * phi_ddot + self.motor_C * phi_dot + self.lever * tensions


def _floats(vector: object) -> list[float]:
    """A vector (array or sequence) as a new list of plain floats."""
    if isinstance(vector, np.ndarray):
        return vector.astype(float, copy=False).tolist()
    return [float(v) for v in vector]


_MINOR_COLUMNS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
_COFACTOR_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])


def _null_vector(W: np.ndarray) -> np.ndarray:
    """Unit null vector of 3x4 matrices (cofactor expansion), sign chosen so h_1 > 0."""
    # the four minors in one batched det (each still its own LU: the same values)
    minors = np.moveaxis(W[..., _MINOR_COLUMNS], -2, -3)          # (..., 4, 3, 3)
    h = np.linalg.det(minors) * _COFACTOR_SIGNS
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    return np.where(h[..., :1] < 0, -h, h)
