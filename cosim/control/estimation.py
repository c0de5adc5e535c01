"""The platform position a robot without a tracker believes: forward kinematics from the winch
angles, with the cables' stretch and (optionally) their sag taken into account."""

from __future__ import annotations

import numpy as np

from cosim.robot import CameraRobot

__all__ = ["WinchEstimator"]


class WinchEstimator:
    """Platform position and velocity from the motor angles and speeds.

    Each cable's unstretched length is L0 = L0_start - (r_w/n) phi. The chord is estimated as
    L0 (1 + T/EA) (elastic stretch at the tension T the controller commanded) minus, when
    ``sag_aware``, the parabolic sag shortening w^2 L^3 cos^2(theta) / (24 T^2) (arc minus chord
    of a shallow catenary whose weight acts across the chord with w cos(theta), theta the
    chord's inclination from the horizontal, taken at the last estimate: a vertical cable does
    not sag). The position is the least-squares
    intersection of the four spheres (Gauss-Newton from the last estimate), the velocity the
    least-squares solution of L_dot = -u . V.
    """

    def __init__(self, robot: CameraRobot, L0_start: np.ndarray, sag_aware: bool = True,
                 iterations: int = 3) -> None:
        self.robot, self.L0_start = robot, np.asarray(L0_start, dtype=float)
        self.sag_aware, self.iterations = sag_aware, iterations
        self.reset()

    def reset(self) -> None:
        """Back to the start pose: the next estimate starts from it (a new run)."""
        self.X = self.robot.start.copy()

    def chords(self, phi: np.ndarray, tensions: np.ndarray | None,
               X: np.ndarray | None = None) -> np.ndarray:
        """Estimated chord lengths (m); ``X`` (default the last estimate) gives the chords'
        inclinations for the sag."""
        r = self.robot
        L0 = self.L0_start - r.lever * phi
        if tensions is None:
            return L0
        T = np.maximum(tensions, 1.0)
        L = L0 * (1 + T / r.EA)
        if self.sag_aware:
            w = r.cable_rho * r.gravity
            _, U = r.inverse_kinematics(self.X if X is None else X)
            cos2 = U[:, 0] ** 2 + U[:, 1] ** 2  # U: unit chords platform -> pulley
            L = L - w ** 2 * L ** 3 * cos2 / (24 * T ** 2)
        return L

    def estimate(self, phi: np.ndarray, omega: np.ndarray,
                 tensions: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(X, V) for motor angles ``phi`` and speeds ``omega``."""
        target = self.chords(phi, tensions)
        X = self.X
        for _ in range(self.iterations):
            L, U = self.robot.inverse_kinematics(X)
            # d|A - X|/dX = -u: solve -U dX = target - L in least squares
            dX = np.linalg.lstsq(-U, target - L, rcond=None)[0]
            X = X + dX
        self.X = X
        _, U = self.robot.inverse_kinematics(X)
        V = np.linalg.lstsq(-U, -self.robot.lever * omega, rcond=None)[0]
        return X.copy(), V
