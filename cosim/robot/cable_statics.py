"""The plant's own heavy-cable statics, for controllers: ``libcablestatics`` through ctypes.

The equilibrium of the discrete heavy chains that the plant FMU solves at its start
(``fmus/statics/``, compiled alone by :func:`fmus.statics_library`): one source of
truth, no second implementation here. For a platform position ``X``, an external force ``F`` on
the platform and a null-space coordinate ``lam``:

>>> from cosim.robot import CameraRobot
>>> from cosim.robot.cable_statics import CableStatics
>>> statics = CableStatics(CameraRobot.paper(), n_nodes=10)
>>> eq = statics.solve([10.0, 10.0, 5.0])              # the most robust point (lam=None)
>>> eq.L0, eq.T_pulley, eq.tau_hold                     # doctest: +SKIP
>>> lo, best, hi = statics.interval([10.0, 10.0, 5.0])  # the feasible family

Model (as the FMU's): each cable has ``n_nodes`` interior lumped masses (0 = massless straight
elastic cable), its segments stretch by T/EA, each end carries half a node (the platform's half
rides with the platform). The four horizontal tensions balancing the horizontal force leave a
2-D family H = Hp + lam d + mu q; the vertical balance fixes mu, so the equilibria form a 1-D
family in the null-space coordinate ``lam`` (N; d is the horizontal part of the massless null
vector, sign: cable 1 rises with lam). The limits (every segment tension within [T_min, T_max],
the holding torques within [tau_min, tau_max]) cut an interval out of it; ``lam=None`` picks its
most robust point (the largest smallest margin), as the FMU's ``tension_split = 0.5``.

For an accelerating platform pass the d'Alembert force ``force = -m a`` (the cables themselves
are treated as static). Cable index 0..3 is the FMU's cable 1..4.

Every call is warm-started from the previous one (the chains, the vertical coordinate and the
interval), so successive poses along a path cost a few Newton steps; the solvers keep brackets,
so a poor warm start costs iterations, never the answer. One instance is not thread-safe (its
warm start is shared state): use one per thread.
"""

from __future__ import annotations

import ctypes
import math
import os
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from cosim.errors import RobotError
from fmus import statics_library

if TYPE_CHECKING:
    from cosim.robot.camera_robot import CameraRobot

__all__ = ["CableStatics", "InfeasibleStatics", "RegulatedTensions", "StaticsRates",
           "StaticsSolution", "statics_struct_sizes"]

NC = 4
ABI_VERSION = 5

_d = ctypes.c_double
_i = ctypes.c_int
_D4 = _d * NC
_D3 = _d * 3
_D42 = (_d * 2) * NC
_D43 = (_d * 3) * NC

# status codes and limits of statics.h
(CS_OK, CS_BAD_ROBOT, CS_BAD_INPUT, CS_OUTSIDE_HULL, CS_NOT_BELOW, CS_NO_TAUT, CS_INFEASIBLE,
 CS_NOT_CONVERGED) = range(8)


class _Robot(ctypes.Structure):
    _fields_ = [("n_nodes", _i), ("m", _d), ("g", _d), ("EA", _d), ("rho", _d),
                ("T_min", _d), ("T_max", _d), ("pulley", _D43), ("rwn", _D4),
                ("tau_min", _D4), ("tau_max", _D4)]


class _State(ctypes.Structure):
    _fields_ = [("V0", _D4), ("l", _D4), ("mu", _d), ("lam", _d), ("valid", _i)]


class _Warm(ctypes.Structure):
    _fields_ = [("cur", _State), ("lo_state", _State), ("best_state", _State),
                ("hi_state", _State), ("prev_best", _State), ("lo", _d), ("best", _d), ("hi", _d),
                ("has_interval", _i), ("n_nodes", _i), ("evaluations", ctypes.c_long)]


class _Solution(ctypes.Structure):
    _fields_ = [("status", _i), ("feasible", _i), ("limiting", _i), ("limit", _i),
                ("lam", _d), ("mu", _d), ("margin", _d), ("P", _D3), ("F", _D3),
                ("uh", _D42), ("D", _D4), ("Z", _D4), ("H", _D4), ("V0", _D4), ("l", _D4),
                ("L0", _D4), ("T_platform", _D4), ("T_pulley", _D4), ("T_low", _D4),
                ("u_platform", _D43), ("u_pulley", _D43), ("weight", _D4), ("sag", _D4),
                ("tau_hold", _D4), ("null_direction", _D4), ("dT_pulley", _D4), ("dL0", _D4),
                ("dmu", _d), ("residual", _d)]


class _Interval(ctypes.Structure):
    _fields_ = [("status", _i), ("limiting", _i), ("limit", _i), ("lo", _d), ("best", _d),
                ("hi", _d), ("margin", _d), ("margin_lo", _d), ("margin_hi", _d),
                ("evaluations", _i), ("cold", _i)]


_STRUCTS = (_Robot, _Warm, _Solution, _Interval)


def statics_struct_sizes() -> tuple[int, ...]:
    """Sizes of cs_robot, cs_warm, cs_solution and cs_interval as this module lays them out
    (cs_sizeof's order), for another library built with fmus/statics/ to check against."""
    return tuple(ctypes.sizeof(s) for s in _STRUCTS)


def _double_slices() -> dict[str, tuple[slice, tuple[int, ...]]]:
    """Where each double field of cs_solution lies in the struct's doubles (after the 4 ints)."""
    first = _Solution.lam.offset
    out = {}
    for name, _ctype in _Solution._fields_:
        field = getattr(_Solution, name)
        if field.offset < first:
            continue
        start, n = (field.offset - first) // 8, field.size // 8
        shape = (NC, 3) if n == 3 * NC else ((NC, 2) if n == 2 * NC else ((n,) if n > 1 else ()))
        out[name] = (slice(start, start + n), shape)
    return out


_SLICES = _double_slices()
_N_DOUBLES = (ctypes.sizeof(_Solution) - _Solution.lam.offset) // 8
# StaticsSolution's array fields: (name, first, end, shape) in the doubles of cs_solution
_ARRAY_FIELDS = tuple((name, _SLICES[c][0].start, _SLICES[c][0].stop, _SLICES[c][1])
                      for name, c in (("L0", "L0"), ("T_platform", "T_platform"),
                                      ("T_pulley", "T_pulley"), ("T_low", "T_low"),
                                      ("u_platform", "u_platform"), ("u_pulley", "u_pulley"),
                                      ("weight", "weight"), ("sag", "sag"),
                                      ("tau_hold", "tau_hold"),
                                      ("null_direction", "null_direction"), ("H", "H"),
                                      ("dL0_dlam", "dL0"), ("dT_pulley_dlam", "dT_pulley")))
_LAM, _MARGIN = _SLICES["lam"][0].start, _SLICES["margin"][0].start


@cache
def _library() -> ctypes.CDLL:
    """The built library with argument types declared and its struct layouts checked
    (``$CABLECAM_STATICS_LIBRARY`` names another build, e.g. a sanitized one)."""
    lib = ctypes.CDLL(os.environ.get("CABLECAM_STATICS_LIBRARY") or str(statics_library()))
    P = ctypes.POINTER
    pd = P(_d)
    sigs = {
        "cs_abi_version": (_i, []),
        "cs_sizeof": (ctypes.c_size_t, [_i]),
        "cs_status_name": (ctypes.c_char_p, [_i]),
        "cs_limit_name": (ctypes.c_char_p, [_i]),
        "cs_check_robot": (_i, [P(_Robot), ctypes.c_char_p, ctypes.c_size_t]),
        "cs_check_pose": (_i, [P(_Robot), pd, P(_i)]),
        "cs_warm_reset": (None, [P(_Warm)]),
        "cs_solve": (_i, [P(_Robot), pd, pd, _d, P(_Warm), P(_Solution)]),
        "cs_find_interval": (_i, [P(_Robot), pd, pd, P(_Warm), P(_Interval)]),
        "cs_solve_best": (_i, [P(_Robot), pd, pd, P(_Warm), P(_Interval), P(_Solution)]),
        "cs_regulate": (_i, [P(_Robot), pd, pd, _i, pd, _d, _i, P(_Warm), P(_Interval),
                             P(_Solution), P(_i)]),
        "cs_node_positions": (_i, [P(_Robot), P(_Solution), _i, pd]),
        "cs_rates": (_i, [P(_Robot), pd, pd, pd, pd, pd, pd, _d, _d, P(_Warm), P(_Solution),
                          pd, pd]),
    }
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    if lib.cs_abi_version() != ABI_VERSION:
        raise ImportError(f"libcablestatics ABI {lib.cs_abi_version()} != {ABI_VERSION} of "
                          f"{__name__}: rebuild with fmus.statics_library(rebuild=True)")
    for which, struct in enumerate(_STRUCTS):
        if lib.cs_sizeof(which) != ctypes.sizeof(struct):
            raise ImportError(f"{struct.__name__} has {ctypes.sizeof(struct)} bytes here, "
                              f"{lib.cs_sizeof(which)} in libcablestatics: statics.h and "
                              f"{__name__} disagree")
    return lib


def _name(fn, code: int) -> str:
    return fn(code).decode()


class InfeasibleStatics(RobotError, ValueError):
    """No equilibrium (or none within the limits) at a pose.

    Attributes
    ----------
    pose, force : ndarray
        The platform position (m) and the external force (N) asked for.
    lam : float or None
        The null-space coordinate asked for (None: the most robust point).
    status : str
        ``"outside hull"``, ``"not below"``, ``"no taut equilibrium"``, ``"infeasible"`` or
        ``"bad input"``.
    reason : str
        What failed, e.g. ``"tension below cable.T_min"``.
    cable : int or None
        1-based number of the cable concerned (as in the message and the FMU), if any.
    margin : float
        Smallest margin to the limits at the best lambda (N, negative), NaN if none.
    """

    def __init__(self, message: str, pose: np.ndarray, force: np.ndarray, lam: float | None,
                 status: str, reason: str, cable: int | None = None,
                 margin: float = math.nan) -> None:
        super().__init__(message)
        self.pose, self.force, self.lam = pose, force, lam
        self.status, self.reason, self.cable, self.margin = status, reason, cable, margin


_LIMITS: tuple[str, ...] = ()  # names of CS_LIMIT_*, read from the library

_STATUS = {CS_BAD_INPUT: "bad input", CS_OUTSIDE_HULL: "outside hull", CS_NOT_BELOW: "not below",
           CS_NO_TAUT: "no taut equilibrium", CS_INFEASIBLE: "infeasible",
           CS_NOT_CONVERGED: "not converged", CS_BAD_ROBOT: "bad robot"}


@dataclass(frozen=True, eq=False)
class StaticsSolution:
    """One equilibrium of the heavy chains (named so, not ``Equilibrium``, which is the
    elements' start-equilibrium schema in :mod:`cosim.control`). Arrays per cable (4,)."""

    lam: float
    """null-space coordinate used (N)"""
    L0: np.ndarray
    """unstretched length of each cable between pulley and platform (m)"""
    T_platform: np.ndarray
    """tension magnitude at the platform end, its half node included (N)"""
    T_pulley: np.ndarray
    """tension magnitude at the pulley end, its half node included (N)"""
    T_low: np.ndarray
    """lowest segment tension along each cable (N)"""
    u_platform: np.ndarray
    """(4, 3) unit vector of each cable's force on the platform"""
    u_pulley: np.ndarray
    """(4, 3) unit vector of each cable's force on its pulley, pointing from the pulley into the
    span (the tangent of the top segment with the half node resting on the pulley)"""
    weight: np.ndarray
    """weight of each cable's span (N), rho g L0 (0 for massless cables, n_nodes = 0)"""
    sag: np.ndarray
    """largest distance of a node below the chord (m), as the FMU's cable[i].sag"""
    tau_hold: np.ndarray
    """motor torque that holds each cable at rest (N m): the FMU's drum load, equal to
    (r_w/n) T_pulley to within the cable's strain"""
    null_direction: np.ndarray
    """d T_platform / d lam (the tension change that leaves the platform force unchanged)"""
    margin: float
    """smallest margin to all limits (N; torque margins divided by r_w/n)"""
    feasible: bool
    """margin >= 0"""
    limiting: int
    """0-based cable of the smallest margin"""
    limit: str
    """which limit sets it, e.g. ``"tension below cable.T_min"``"""
    H: np.ndarray
    """horizontal tension of each cable (N)"""
    dL0_dlam: np.ndarray
    """d L0 / d lam along the family (m/N)"""
    dT_pulley_dlam: np.ndarray
    """d T_pulley / d lam along the family"""

    @property
    def force_on_platform(self) -> np.ndarray:
        """(3,) sum of the cable forces on the platform (N): -(force + m g) in equilibrium."""
        return (self.T_platform[:, None] * self.u_platform).sum(axis=0)


class RegulatedTensions(NamedTuple):
    """What one step of a regulated internal tension gives (:meth:`CableStatics.regulate`;
    arrays per cable (4,), the same values as the full :class:`StaticsSolution` there)."""

    lam: float
    """the new null-space coordinate (N)"""
    T_platform: np.ndarray
    """tension magnitude at the platform end (N)"""
    T_pulley: np.ndarray
    """tension magnitude at the pulley end (N)"""
    null_direction: np.ndarray
    """d T_platform / d lam"""


_TENSION_FIELDS = tuple(_SLICES[name][0] for name in ("T_platform", "T_pulley",
                                                      "null_direction"))


@dataclass(frozen=True, eq=False)
class StaticsRates:
    """Unstretched lengths and their rates along a moving reference (finite differences)."""

    solution: StaticsSolution
    """the equilibrium at the pose itself"""
    L0_dot: np.ndarray
    """d L0 / dt (m/s)"""
    L0_ddot: np.ndarray
    """d2 L0 / dt2 (m/s2)"""


def _vec3(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (3,):
        raise ValueError(f"{what} must have 3 components, got shape {a.shape}")
    return a


class CableStatics:
    """The plant's own heavy-cable chain statics (fmus/statics/) for a robot.

    Parameters
    ----------
    robot : CameraRobot
        Pulleys, mass, gravity, cable_E, cable_d, cable_rho, T_min, T_max, motor_n,
        winch_radius, tau_min, tau_max are used.
    n_nodes : int
        Interior lumped masses per cable, as the FMU's ``N_nodes`` (0 = massless straight
        elastic cables, which ignore cable_rho like the FMU).
    """

    def __init__(self, robot: CameraRobot, n_nodes: int = 10) -> None:
        if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)):
            raise TypeError(f"n_nodes must be an integer, got {n_nodes!r}")
        self._lib = _library()
        self.robot = robot
        self.n_nodes = int(n_nodes)
        r = _Robot()
        r.n_nodes = max(min(self.n_nodes, 2**31 - 1), -(2**31))
        r.m, r.g, r.EA = float(robot.mass), float(robot.gravity), float(robot.EA)
        r.rho, r.T_min, r.T_max = float(robot.cable_rho), float(robot.T_min), float(robot.T_max)
        pulleys = np.asarray(robot.pulleys, dtype=float)
        if pulleys.shape != (NC, 3):
            raise ValueError(f"the statics need 4 pulleys (4, 3), got shape {pulleys.shape}")
        per_motor = {name: np.broadcast_to(np.asarray(value, dtype=float), (NC,))
                     for name, value in (("rwn", robot.lever), ("tau_min", robot.tau_min),
                                         ("tau_max", robot.tau_max))}
        for i in range(NC):
            r.pulley[i][:] = pulleys[i].tolist()
            r.rwn[i] = per_motor["rwn"][i]
            r.tau_min[i] = per_motor["tau_min"][i]
            r.tau_max[i] = per_motor["tau_max"][i]
        msg = ctypes.create_string_buffer(512)
        global _LIMITS
        if not _LIMITS:
            _LIMITS = tuple(_name(self._lib.cs_limit_name, k) for k in range(5))
        if self._lib.cs_check_robot(ctypes.byref(r), msg, len(msg)) != CS_OK:
            raise ValueError(f"CableStatics: {msg.value.decode()}")
        self._robot = r
        self._warm = _Warm()
        self._sol = _Solution()
        self._iv = _Interval()
        self._P, self._F = _D3(), _D3()
        self._V, self._A, self._Fdot, self._Fddot = _D3(), _D3(), _D3(), _D3()
        self._rate1, self._rate2 = _D4(), _D4()
        # regulate(): the forces tried, lambda in and out, the force used
        self._forces, self._lam, self._used = (_d * 6)(), _d(), _i()
        self._forces_v = np.frombuffer(self._forces, dtype=float)
        self._lam_ref, self._used_ref = ctypes.byref(self._lam), ctypes.byref(self._used)
        # numpy views of the buffers the library writes (copied out once per call)
        self._Pv = np.frombuffer(self._P, dtype=float)
        self._Fv = np.frombuffer(self._F, dtype=float)
        self._doubles = np.frombuffer(self._sol, dtype=float, count=_N_DOUBLES,
                                      offset=_Solution.lam.offset)
        by = ctypes.byref
        self._r, self._w, self._s, self._i = by(r), by(self._warm), by(self._sol), by(self._iv)

    def __repr__(self) -> str:
        return (f"CableStatics(n_nodes={self.n_nodes}, rho={self.robot.cable_rho} kg/m, "
                f"m={self.robot.mass} kg)")

    def retune(self, mass: float, cable_rho: float) -> None:
        """A new platform mass (kg) and cable density (kg/m) in place (an estimate taken; the
        warm start and the struct addresses stay, so a compiled caller sees the change)."""
        if not (mass > 0 and cable_rho >= 0 and np.isfinite(mass) and np.isfinite(cable_rho)):
            raise ValueError(f"CableStatics.retune: mass {mass!r} kg must be > 0 and cable_rho "
                             f"{cable_rho!r} kg/m >= 0")
        self._robot.m, self._robot.rho = float(mass), float(cable_rho)
        self.robot = self.robot.replace(mass=float(mass), cable_rho=float(cable_rho))

    def struct_addresses(self) -> tuple[int, int, int, int]:
        """Addresses of this instance's robot, warm start, interval and solution structs
        (``statics.h``), for a compiled caller that runs :meth:`regulate`'s path itself
        (``cd_control_step``); they live as long as this instance."""
        return tuple(ctypes.addressof(s) for s in (self._robot, self._warm, self._iv,
                                                   self._sol))

    # ------------------------------------------------------------------ warm start
    def reset(self) -> None:
        """Forget the warm start: the next call solves from scratch."""
        self._lib.cs_warm_reset(ctypes.byref(self._warm))

    @property
    def evaluations(self) -> int:
        """Vertical-balance solves (each one Newton solve per chain) since the start."""
        return int(self._warm.evaluations)

    # ------------------------------------------------------------------ calls
    def _load(self, X, force) -> tuple[np.ndarray, np.ndarray]:
        try:
            self._Pv[:] = X
            self._Fv[:] = force
        except (ValueError, TypeError):
            _vec3(X, "X")  # names the bad argument
            _vec3(force, "force")
            raise
        if np.shape(X) != (3,) or np.shape(force) != (3,):
            _vec3(X, "X")
            _vec3(force, "force")
        return self._Pv, self._Fv

    def solve(self, X, force=(0.0, 0.0, 0.0), lam: float | None = None) -> StaticsSolution:
        """The equilibrium at platform position ``X`` (3,) with external force ``force`` (N) on
        the platform, at null-space coordinate ``lam`` (None: the most robust point).

        A ``lam`` outside the feasible interval still solves when the chains are taut there;
        ``feasible`` tells whether the limits hold (``margin``, ``limiting`` and ``limit`` say
        by how much and which). With ``lam=None`` and an empty interval it is the least
        violating point (the largest smallest margin, negative). Raises
        :class:`InfeasibleStatics` naming the pose and the reason when no equilibrium with taut
        cables exists, or the pose is outside the workspace (hull of the pulleys, below them).
        """
        self._load(X, force)
        if lam is None:
            status = self._lib.cs_solve_best(self._r, self._P, self._F, self._w, self._i,
                                             self._s)
            if status == CS_INFEASIBLE:  # the least violating point, feasible = False
                status = CS_OK
        else:
            lam = float(lam)
            status = self._lib.cs_solve(self._r, self._P, self._F, lam, self._w, self._s)
        if status != CS_OK:
            self._raise(status, lam, self._iv if lam is None else None)
        return self._solution()

    def interval(self, X, force=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
        """``(lam_lo, lam_best, lam_hi)``: the feasible interval of the null-space coordinate
        and its most robust point. At the ends the smallest margin is zero (1e-9 of the force
        scale ``m g + |F|`` + the cables' weight, positive, so the ends solve as feasible).

        The ends are followed along the branch of equilibria through the best point. For heavy
        cables that branch can end at a fold before a limit is reached (a chain hanging deeper
        than its segment length has several equilibria for one horizontal tension); the end is
        then the fold, with a positive margin (``last_interval["margin_lo"]``, ``["margin_hi"]``).
        Warm-started, the best point is the local maximum the path is on; a cold start (or an
        infeasible warm result) searches a scan over [-4, 4] force scales.

        Raises :class:`InfeasibleStatics` when the interval is empty.
        """
        self._load(X, force)
        iv = self._iv
        status = self._lib.cs_find_interval(self._r, self._P, self._F, self._w, self._i)
        if status != CS_OK:
            self._raise(status, None, iv)
        return float(iv.lo), float(iv.best), float(iv.hi)

    def regulate(self, X, force, lam: float, step: float,
                 fallback=None, local: bool = False) -> RegulatedTensions | None:
        """One step of a regulated internal tension (one library call): the feasible interval
        at ``X`` for ``force``, ``lam`` moved toward its most robust point by at most ``step``
        (N) and clamped into it, and the tensions of the equilibrium there with the new
        ``lam`` (:meth:`solve` at it gives the same to round-off; the interval's ends are
        searched only when the step comes near them, see ``cs_regulate``).
        When the interval is empty the same for ``fallback`` (another force, e.g. without a
        feedback share); when that fails too (or the pose has no statics), None: the warm start
        keeps the last feasible interval. ``local``: an infeasible warm search is final (the
        branch of the warm start is followed; no cold scan for another, milliseconds per call;
        see ``cs_find_interval_local``)."""
        forces = self._forces_v
        try:
            self._Pv[:] = X
            forces[0:3] = force
            if fallback is not None:
                forces[3:6] = fallback
        except (ValueError, TypeError):
            _vec3(X, "X")  # names the bad argument
            _vec3(force, "force")
            _vec3(fallback, "fallback")
            raise
        if np.shape(X) != (3,) or np.shape(force) != (3,):  # a scalar would broadcast
            _vec3(X, "X")
            _vec3(force, "force")
        self._lam.value = lam
        status = self._lib.cs_regulate(self._r, self._P, self._forces,
                                       1 if fallback is None else 2, self._lam_ref, step,
                                       local, self._w, self._i, self._s, self._used_ref)
        if status != CS_OK:
            return None
        d = self._doubles.copy()  # one copy; the fields are views of it
        platform, pulley, null = _TENSION_FIELDS
        return RegulatedTensions(self._lam.value, d[platform], d[pulley], d[null])

    @property
    def last_interval(self) -> dict:
        """Details of the last interval search: ends, best point, margins there, the number of
        vertical-balance solves it took and whether it had to search from scratch."""
        iv = self._iv
        return {"lo": iv.lo, "best": iv.best, "hi": iv.hi, "margin": iv.margin,
                "margin_lo": iv.margin_lo, "margin_hi": iv.margin_hi,
                "evaluations": iv.evaluations, "cold": bool(iv.cold)}

    def rates(self, X, V, A=None, force=(0.0, 0.0, 0.0), lam: float | None = None,
              dt: float = 1e-3, force_rate=None, force_accel=None) -> StaticsRates:
        """Unstretched lengths L0 and their rates dL0/dt, d2L0/dt2 along a moving reference.

        Central differences of warm-started solves on the reference's local path
        X(t) = X + V t + A t^2/2 with force(t) = force + force_rate t + force_accel t^2/2, at
        t = -dt, 0, dt (error O(dt^2); ``lam`` is held along the path, None: the most robust
        point at each pose). For the d'Alembert force ``force = -m a`` pass
        ``force_rate = -m jerk`` and ``force_accel = -m snap``: the lengths depend on the force
        (sag and stretch), so leaving them out misses d(L0)/dF F'' (some 10 % of d2L0/dt2 on
        the paper's quintic triangle). The warm start is left at t = 0.

        Equivalent recipe from the reference's own samples: solve at t - dt, t, t + dt
        (``solve(X(t), -m a(t), lam)``) and difference the three ``L0``.
        """
        self._load(X, force)
        for buf, value, what in ((self._V, V, "V"), (self._A, A, "A"),
                                 (self._Fdot, force_rate, "force_rate"),
                                 (self._Fddot, force_accel, "force_accel")):
            v = np.zeros(3) if value is None else _vec3(value, what)
            buf[0], buf[1], buf[2] = v
        dt = float(dt)
        if not dt > 0.0 or not math.isfinite(dt):
            raise ValueError(f"dt = {dt} must be positive and finite")
        status = self._lib.cs_rates(self._r, self._P, self._V, self._A, self._F, self._Fdot,
                                    self._Fddot, math.nan if lam is None else float(lam), dt,
                                    self._w, self._s, self._rate1, self._rate2)
        if status == CS_INFEASIBLE and lam is None:  # as solve(): the least violating points
            status = CS_OK
        if status != CS_OK:
            self._raise(status, lam, None)
        return StaticsRates(self._solution(), np.array(self._rate1), np.array(self._rate2))

    def node_positions(self) -> np.ndarray:
        """(4, n_nodes, 3) node positions of the last solution, node 0 next to the pulley (the
        FMU's ``cable[i].node[j].r``)."""
        out = np.zeros((NC, self.n_nodes, 3))
        buf = (_d * max(3 * self.n_nodes, 1))()
        for i in range(NC):
            if self._lib.cs_node_positions(self._r, self._s, i, buf) != CS_OK:
                raise ValueError("no solution to take node positions from")
            out[i] = np.frombuffer(buf, dtype=float)[:3 * self.n_nodes].reshape(-1, 3)
        return out

    # ------------------------------------------------------------------ helpers
    def _solution(self) -> StaticsSolution:
        s, d = self._sol, self._doubles.copy()  # one copy; the array fields are views of it
        out = object.__new__(StaticsSolution)  # frozen: fill its __dict__ (no __setattr__)
        fields = {name: d[a:b] if len(shape) == 1 else d[a:b].reshape(shape)
                  for name, a, b, shape in _ARRAY_FIELDS}
        fields.update(lam=float(d[_LAM]), margin=float(d[_MARGIN]), feasible=bool(s.feasible),
                      limiting=s.limiting, limit=_LIMITS[s.limit])
        out.__dict__.update(fields)
        return out

    def _raise(self, status: int, lam: float | None, iv: _Interval | None) -> None:
        X, F = self._Pv.copy(), self._Fv.copy()
        where = (f"X = {np.round(X, 6).tolist()} m with force {np.round(F, 6).tolist()} N"
                 + ("" if lam is None else f" at lambda = {lam:.6g} N"))
        status_name = _name(self._lib.cs_status_name, status)
        cable, margin, reason = None, math.nan, status_name
        if status in (CS_OUTSIDE_HULL, CS_NOT_BELOW, CS_BAD_INPUT):
            c = _i(-1)
            self._lib.cs_check_pose(self._r, self._P, ctypes.byref(c))
            if c.value >= 0:
                cable = c.value + 1
                A = np.asarray(self.robot.pulleys, dtype=float)[c.value]
                reason = f"{status_name}: pulley {cable} at {A.tolist()}"
            msg = f"no cable statics at {where}: {reason}"
        elif status == CS_INFEASIBLE and iv is not None:
            cable, margin = iv.limiting + 1, iv.margin
            reason = _name(self._lib.cs_limit_name, iv.limit)
            msg = (f"no equilibrium within the limits at {where}: whatever lambda, cable "
                   f"{cable} has {reason} by {-margin:.4g} N at best (lambda = {iv.best:.6g} N)")
        elif status == CS_NO_TAUT:
            msg = (f"no equilibrium with taut cables at {where}" + (
                "" if lam is not None else " for any lambda") + " (the cables cannot "
                "balance this force: too much upward or sideways force, or a cable would push)")
        else:
            msg = f"no cable statics at {where}: {reason}"
        raise InfeasibleStatics(msg, X, F, lam, _STATUS.get(status, str(status)), reason,
                                cable, margin)
