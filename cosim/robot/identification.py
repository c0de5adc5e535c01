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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.robot.cable_statics import CableStatics
from cosim.robot.camera_robot import CameraRobot

__all__ = ["RestEstimate", "identify_at_rest"]

_STEPS = (1e-3, 1e-5, 1e-2)
"""Finite-difference steps of the fit's unknowns (kg, kg/m, N)."""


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

    def robot(self, nominal: CameraRobot) -> CameraRobot:
        """``nominal`` with the estimated mass and cable density."""
        return nominal.replace(mass=self.mass, cable_rho=self.cable_rho)


def identify_at_rest(nominal: CameraRobot, X: np.ndarray, T_pulley: np.ndarray,
                     n_nodes: int = 10, tolerance: float = 1e-9,
                     max_iterations: int = 12) -> RestEstimate:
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
    tolerance : float
        Relative change of the unknowns at which the fit stops.
    max_iterations : int
        Gauss-Newton steps at most.

    Returns
    -------
    RestEstimate

    Raises
    ------
    ValueError
        Tensions that are not four finite positive numbers, or a cable density the fit drives
        to zero or below (a heavy-cable model cannot explain these tensions).
    """
    T = np.asarray(T_pulley, dtype=float)
    X = np.asarray(X, dtype=float)
    if T.shape != (4,) or not np.all(np.isfinite(T)) or not np.all(T > 0):
        raise ValueError(f"the pulley tensions must be four finite positive numbers (N), got "
                         f"{T.tolist()}")
    g = nominal.gravity
    if not nominal.cable_rho > 0 or n_nodes < 1:
        raise ValueError("identify_at_rest estimates a heavy cable's density: it needs a "
                         "model with cable density > 0 and at least one node")
    statics = CableStatics(nominal, n_nodes)

    def tensions(z: np.ndarray) -> np.ndarray:
        dm, rho, lam = z
        if rho <= 0:
            raise ValueError(f"the fit drove the cable density to {rho:.4g} kg/m: a heavy-cable "
                             f"model does not explain the pulley tensions {T.tolist()} N at "
                             f"X = {X.tolist()} m")
        model = statics if rho == nominal.cable_rho else CableStatics(
            nominal.replace(cable_rho=float(rho)), n_nodes)
        # the extra mass as an extra weight on the platform (at rest it is nothing else)
        return model.solve(X, force=(0.0, 0.0, -dm * g), lam=float(lam)).T_pulley

    z = np.array([0.0, nominal.cable_rho, statics.interval(X)[1]])
    scale = np.array([nominal.mass, nominal.cable_rho, max(float(T.mean()), 1.0)])
    it = 0
    while it < max_iterations:
        it += 1
        f = tensions(z)
        J = np.empty((4, 3))
        for j, d in enumerate(_STEPS):
            dz = np.zeros(3)
            dz[j] = d * (nominal.cable_rho / 0.456 if j == 1 else 1.0)
            J[:, j] = (tensions(z + dz) - f) / dz[j]
        step = np.linalg.lstsq(J * scale, T - f, rcond=None)[0] * scale
        z = z + step
        if np.all(np.abs(step) <= tolerance * scale):
            break
    residual = float(np.abs(T - tensions(z)).max())
    return RestEstimate(nominal.mass + float(z[0]), float(z[1]), float(z[2]), residual, it)
