"""What a real installation does not know well, estimated from what it measures: the payload
(platform mass) and the cable's linear density, from the load cells' tensions at the pulleys
and the tracker's position, through the plant's own heavy-cable statics
(:class:`~cosim.robot.cable_statics.CableStatics`).

At rest the four pulley tensions of four sagging chains hanging a point mass at a known
position depend on three unknowns: the platform's mass m, the cables' density rho and the
internal tension lambda (the null-space coordinate, which no model knows). Four equations,
three unknowns: a Gauss-Newton least-squares fit, started at the nominal model. The platform's
weight and the cables' weight load the pulleys differently (a cable's own weight grows with its
length and hangs from its pulley only), which is what separates m from rho: the fit is exact
on a plant that is the model with other m and rho (tested), and it stays within 0.6 % in m and
4 % in rho when a pulley is 5 cm off, which the model cannot explain (its residual says so).

How well the tensions determine each unknown differs by orders of magnitude: Table 1's cables
weigh twice the platform and the fit pins their density, but the 3 mm rope's weight moves the
four tensions by a fraction of a newton for 10 % of density, less than a pulley 5 cm off does.
So the fit can weigh the tensions against what the installation knows beforehand: with
``density_prior`` (the density's standard deviation, relative) and ``tension_noise`` (the load
cells', N) it is the maximum a posteriori estimate, a Gauss-Newton fit of the tensions divided
by their noise and of the density's deviation from the nominal divided by its prior; the
payload and the internal tension have no prior (the operator knows the payload least). The
estimate's standard deviations (:attr:`RestEstimate.mass_std`, :attr:`RestEstimate.rho_std`)
come from the same linearization: what the load cells' noise (and the prior) leave uncertain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.robot.cable_statics import CableStatics
from cosim.robot.camera_robot import CameraRobot

__all__ = ["DENSITY_PRIOR", "DENSITY_RANGE", "LOAD_CELL_NOISE", "MASS_PRIOR", "MASS_RANGE",
           "RESIDUAL_CORRELATION", "RESIDUAL_TOLERANCE", "MotionEstimate", "RestEstimate",
           "identify_at_rest"]

_STEPS = (1e-3, 1e-5, 1e-2)
"""Finite-difference steps of the fit's unknowns (kg, kg/m at a density of ``_RHO_STEP_AT``
kg/m, scaled with the nominal density, N)."""
_RHO_STEP_AT = 0.456

DENSITY_RANGE = (0.5, 2.0)
"""The cable density an estimate may take, as multiples of the nominal one: a rope is known
to a few percent, and a fit far outside (a plant with massless cables fits 1e-12 kg/m) would
give the controller's cable model no mass to work with."""

MASS_RANGE = (0.2, 5.0)
"""The payload an estimate in motion may take, as multiples of the nominal one (beyond it the
platform is another machine, not a camera of another weight)."""

DENSITY_PRIOR = 0.10
"""The cable density's prior standard deviation relative to the nominal one (the heavy-cable
controller's default): a rope's weight per metre is known to a few percent, 10 % is the
robustness set's largest density mismatch."""

LOAD_CELL_NOISE = 0.1
"""N: the load cells' standard deviation (a 0.05 % class cell on a 200 N range), the weight of
the tensions against the prior."""

RESIDUAL_TOLERANCE = 0.01
"""A fit whose largest tension residual exceeds this share of the mean tension does not
explain the load cells (measured: 1e-10 N on a plant that is the model with another payload
and density, 0.24 N of about 300 with a pulley 5 cm off, 31 N with massless plant cables)."""


@dataclass(frozen=True)
class RestEstimate:
    """The least-squares estimate of :func:`identify_at_rest`."""

    mass: float
    """platform mass with its payload (kg)"""
    cable_rho: float
    """cable linear density (kg/m)"""
    lam: float
    """internal tension: the statics' null-space coordinate of the fit (N)"""
    residual: float
    """largest difference of a measured pulley tension from the fitted model's (N)"""
    iterations: int
    """Gauss-Newton steps taken"""
    clamped: bool = False
    """the density fit left :data:`DENSITY_RANGE` and was held at its bound"""
    mass_std: float = float("nan")
    """the mass's standard deviation under the load cells' noise and the prior (kg), widened
    by (residual / noise)^2 where the residual exceeds the noise"""
    rho_std: float = float("nan")
    """the density's standard deviation under the load cells' noise and the prior (kg/m; 0
    when it was held at its bound)"""
    covariance: np.ndarray | None = None
    """(3, 3) covariance of mass, density and internal tension (kg, kg/m, N; the density's row
    and column 0 when it was held at its bound)"""

    def trusted(self, T_pulley: np.ndarray, tolerance: float = RESIDUAL_TOLERANCE) -> bool:
        """Whether the fit explains the measured tensions: within :data:`DENSITY_RANGE` and
        every residual below ``tolerance`` of the mean tension."""
        return not self.clamped and self.residual <= tolerance * float(np.mean(T_pulley))

    def robot(self, nominal: CameraRobot) -> CameraRobot:
        """``nominal`` with the estimated mass and cable density."""
        return nominal.replace(mass=self.mass, cable_rho=self.cable_rho)


def identify_at_rest(nominal: CameraRobot, X: np.ndarray, T_pulley: np.ndarray,
                     n_nodes: int = 10, density_range: tuple[float, float] = DENSITY_RANGE,
                     tolerance: float = 1e-9, max_iterations: int = 12,
                     density_prior: float = 0.0, tension_noise: float = LOAD_CELL_NOISE
                     ) -> RestEstimate:
    """Platform mass and cable density from the pulley tensions of the robot at rest at ``X``.

    Parameters
    ----------
    nominal : CameraRobot
        The model to start from (its pulleys, cable and drives are taken as they are).
    X : numpy.ndarray
        (3,) measured platform position (m).
    T_pulley : numpy.ndarray
        (4,) measured tensions at the pulleys (load cells, N).
    n_nodes : int
        Interior nodes per cable of the statics (as the controller's model).
    density_range : tuple of float
        The cable density's bounds as multiples of the nominal one: a fit beyond them is held
        at the bound and the mass and internal tension fitted again (``clamped``).
    tolerance : float
        Relative change of the unknowns at which the fit stops.
    max_iterations : int
        Gauss-Newton steps at most (per fit).
    density_prior : float
        The density's prior standard deviation relative to the nominal one (0: none, the
        least-squares fit of the tensions alone).
    tension_noise : float
        The load cells' standard deviation (N): the tensions' weight against the prior, and
        the scale of the estimate's standard deviations.

    Returns
    -------
    RestEstimate

    Raises
    ------
    ValueError
        Tensions that are not four finite positive numbers, a model without cable mass, or a
        prior or noise that is negative (or a noise of 0).
    """
    T = np.asarray(T_pulley, dtype=float)
    X = np.asarray(X, dtype=float)
    if T.shape != (4,) or not np.all(np.isfinite(T)) or not np.all(T > 0):
        raise ValueError(f"the pulley tensions must be four finite positive numbers (N), got "
                         f"{T.tolist()}")
    if not nominal.cable_rho > 0 or n_nodes < 1:
        raise ValueError("identify_at_rest estimates a heavy cable's density: it needs a "
                         "model with cable density > 0 and at least one node")
    if not (density_prior >= 0 and tension_noise > 0):
        raise ValueError(f"density_prior must be >= 0 and tension_noise > 0, got "
                         f"{density_prior!r} and {tension_noise!r} N")
    g, rho0 = nominal.gravity, nominal.cable_rho
    lo, hi = (f * rho0 for f in density_range)
    statics = CableStatics(nominal, n_nodes)

    def tensions(z: np.ndarray) -> np.ndarray:
        dm, rho, lam = z
        model = statics if rho == rho0 else CableStatics(
            nominal.replace(cable_rho=float(rho)), n_nodes)
        # the extra mass as an extra weight on the platform (at rest it is nothing else)
        return model.solve(X, force=(0.0, 0.0, -dm * g), lam=float(lam)).T_pulley

    scale = np.array([nominal.mass, rho0, max(float(T.mean()), 1.0)])
    steps = np.array(_STEPS) * np.array([1.0, rho0 / _RHO_STEP_AT, 1.0])

    def system(z: np.ndarray, free: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """The fit's weighted linearization at z: rows of the tensions (divided by their
        noise) and of the density's prior, columns of the free unknowns."""
        f = tensions(z)
        J = np.empty((4, len(free)))
        for col, j in enumerate(free):
            dz = np.zeros(3)
            dz[j] = steps[j]
            J[:, col] = (tensions(z + dz) - f) / steps[j]
        A, b = J / tension_noise, (T - f) / tension_noise
        if density_prior > 0 and 1 in free:
            row = np.zeros((1, len(free)))
            row[0, free.index(1)] = 1.0 / (density_prior * rho0)
            A, b = np.vstack([A, row]), np.r_[b, (rho0 - z[1]) / (density_prior * rho0)]
        return A, b

    def fit(z: np.ndarray, free: list[int]) -> tuple[np.ndarray, int]:
        for iterations in range(1, max_iterations + 1):
            A, b = system(z, free)
            step = np.zeros(3)
            step[free] = np.linalg.lstsq(A * scale[free], b, rcond=None)[0] * scale[free]
            z = z + step
            if free == [0, 1, 2] and not lo * 0.5 < z[1] < hi * 2.0:
                return z, iterations  # far outside: no use iterating there
            if np.all(np.abs(step) <= tolerance * scale):
                break
        return z, iterations

    z, iterations = fit(np.array([0.0, rho0, statics.interval(X)[1]]), [0, 1, 2])
    clamped = not lo <= z[1] <= hi
    if clamped:  # the density held at its bound, the rest fitted again
        z[1] = min(max(z[1], lo), hi)
        z, more = fit(np.array([0.0, z[1], statics.interval(X)[1]]), [0, 2])
        iterations += more
    residual = float(np.abs(T - tensions(z)).max())
    free = [0, 2] if clamped else [0, 1, 2]
    A = system(z, free)[0] * scale[free]
    # the posterior covariance of the linearized fit, widened where the tensions' residual
    # exceeds their noise (what the model cannot explain is then the noise that counts)
    widen = max(1.0, (residual / tension_noise) ** 2)
    covariance = np.zeros((3, 3))
    covariance[np.ix_(free, free)] = (widen * np.linalg.pinv(A.T @ A)
                                      * np.outer(scale[free], scale[free]))
    std = np.sqrt(np.diag(covariance))
    return RestEstimate(nominal.mass + float(z[0]), float(z[1]), float(z[2]), residual,
                        iterations, clamped, float(std[0]), float(std[1]), covariance)


RESIDUAL_CORRELATION = 5.0
"""s: how long the moving load cells' residual stays correlated (the swing's periods are 1-6 s
with Table 1's cables): :class:`MotionEstimate` counts that much of it as one sample (shorter,
drive friction's length errors move the payload within seconds: docs/control-defaults.md)."""

MASS_PRIOR = 0.2
"""The payload's prior standard deviation relative to the nominal mass, the floor that
:class:`MotionEstimate`'s forgetting falls back to (the operator knows the payload least)."""


class MotionEstimate:
    """The payload and the cable density estimated recursively while the platform moves: the
    estimate at rest (:func:`identify_at_rest`) refined along the path, with forgetting.

    Moving, the load cells read the controller's model's pulley tensions ``T_model`` (its
    swinging cables included) plus what its payload and density get wrong. Linearized about
    the model's parameters through the chain statics at the reference pose and acceleration,
    ``T_meas - T_model = S (theta - theta_model) + n dlambda``: S the statics' sensitivity of
    the pulley tensions to the platform mass (its weight and its d'Alembert force) and to the
    density (the cables' weight and the share of their mass moving with the platform), n the
    null direction (the plant's internal tension is its own: projected out). Recursive least
    squares in information form: ``I <- a I + (1 - a) I_0 + w S^T P S``, ``b <- a b + (1 - a) I_0
    theta_0 + w S^T P y`` with ``a = exp(-dt / memory)``, the prior ``I_0`` of
    :data:`MASS_PRIOR` and ``density_prior`` about the nominal robot (what forgetting falls back
    to), ``w = dt / (tension_noise^2 tau)`` (the residual is correlated over the swing:
    :data:`RESIDUAL_CORRELATION` ``tau`` of it counts as one sample). It starts from the
    estimate at rest and its covariance.

    Poses differ in how a pulley the model has wrong shows in the tensions, so a fit over the
    path averages what one pose cannot tell apart.

    Parameters
    ----------
    model : CameraRobot
        The controller's model now (its mass and density the linearization's point).
    nominal : CameraRobot
        The nominal robot (the prior's mean).
    n_nodes : int
        Interior nodes of the statics.
    start : RestEstimate or None
        The estimate at rest (its values and covariance the start; None: the prior).
    memory, tension_noise, density_prior : float
        The forgetting's time constant (s), the load cells' standard deviation (N) and the
        density's prior (relative).
    moving_mass : float
        The share of the cables' mass (per unit of density: kg per kg/m) that moves with the
        platform in the d'Alembert force, ``cable_inertia * sum(L0)``.
    """

    def __init__(self, model: CameraRobot, nominal: CameraRobot, n_nodes: int,
                 start: RestEstimate | None, *, memory: float, tension_noise: float,
                 density_prior: float, moving_mass: float) -> None:
        if not (memory > 0 and tension_noise > 0 and density_prior > 0):
            raise ValueError(f"memory {memory!r} s, tension_noise {tension_noise!r} N and "
                             f"density_prior {density_prior!r} must be > 0")
        self.memory, self.noise, self.moving_mass = memory, tension_noise, moving_mass
        m0, rho0 = nominal.mass, nominal.cable_rho
        self._prior_mean = np.array([m0, rho0])
        self._prior = np.diag([(MASS_PRIOR * m0) ** -2, (density_prior * rho0) ** -2])
        self._prior_mean_information = self._prior @ self._prior_mean
        self.theta = np.array([model.mass, model.cable_rho])
        if start is not None and start.covariance is not None:
            self.information = np.linalg.inv(start.covariance[:2, :2])
        else:
            self.information = self._prior.copy()
        self._moment = self.information @ self.theta
        self._steps = np.array([1e-3 * m0, 1e-3 * rho0])
        self._statics = [CableStatics(model, n_nodes) for _ in range(3)]
        self._at = (np.nan, np.nan)
        self.retune(model.mass, model.cable_rho)

    def retune(self, mass: float, cable_rho: float) -> None:
        """The controller's model now has this mass and density (the linearization's point)."""
        if (mass, cable_rho) == self._at:
            return
        base, dm, drho = self._statics
        base.retune(mass, cable_rho)
        dm.retune(mass + self._steps[0], cable_rho)
        drho.retune(mass, cable_rho + self._steps[1])
        self._at = (mass, cable_rho)

    def update(self, X: np.ndarray, A: np.ndarray, lam: float, T_meas: np.ndarray,
               T_model: np.ndarray, dt: float) -> bool:
        """One step of ``dt`` seconds with the reference at ``X`` accelerating at ``A``, the
        model's internal tension ``lam``, the load cells ``T_meas`` and the model's ``T_model``
        (both N); False (nothing changed) where the statics have no equilibrium there."""
        mass, rho = self._at
        M = mass + self.moving_mass * rho
        base, dm, drho = self._statics
        try:
            b = base.solve(X, force=-M * A, lam=lam)
            T_m = dm.solve(X, force=-(M + self._steps[0]) * A, lam=lam).T_pulley
            T_r = drho.solve(X, force=-(M + self.moving_mass * self._steps[1]) * A,
                             lam=lam).T_pulley
        except ValueError:  # InfeasibleStatics: no use linearizing there
            return False
        S = np.c_[(T_m - b.T_pulley) / self._steps[0], (T_r - b.T_pulley) / self._steps[1]]
        n = np.asarray(b.dT_pulley_dlam, dtype=float)
        # P = I - n n^T / n^T n takes out the null direction; P S and P y without forming P
        PS = S - np.outer(n, n @ S) / float(n @ n)
        y = np.asarray(T_meas, dtype=float) - T_model + S @ np.array([mass, rho])
        Py = y - n * (float(n @ y) / float(n @ n))
        a = np.exp(-dt / self.memory)
        w = dt / (self.noise ** 2 * RESIDUAL_CORRELATION)
        self.information = (a * self.information + (1 - a) * self._prior + w * (PS.T @ PS))
        self._moment = (a * self._moment + (1 - a) * self._prior_mean_information
                        + w * (PS.T @ Py))
        self.theta = np.linalg.solve(self.information, self._moment)
        return True

    def save(self) -> np.ndarray:
        """The estimate's state (for a rollback)."""
        return np.concatenate([self.theta, self.information.ravel(), self._moment,
                               np.array(self._at)])

    def restore(self, state: np.ndarray) -> None:
        """Back to a state from :meth:`save`."""
        x = np.asarray(state, dtype=float)
        self.theta, self.information = x[:2].copy(), x[2:6].reshape(2, 2).copy()
        self._moment = x[6:8].copy()
        self.retune(float(x[8]), float(x[9]))
