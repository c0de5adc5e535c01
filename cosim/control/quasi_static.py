"""The heavy-cable controller's quasi-static parts (:mod:`cosim.control.heavy_cable`): its
``dynamics = "static"`` mode, the first step kept for comparison, and the pose from the winch
angles through the chains' statics (``measure = "winch"``, either mode).

The quasi-static mode takes the lengths, their rates and the drum loads from the heavy chains'
equilibrium at the reference (the d'Alembert force -m A_d, a share of the cables' mass moving
with the platform), with an optional critically damped filter on the lengths, an optional
platform PD on the tracker and an optional slow correction of the reference by the tracker;
the winch servos follow those lengths. The dynamic mode (the default) replaces all of it by the
cable model's inverse dynamics in one compiled step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.control.feedforward import critical_gains
from cosim.robot import CameraRobot
from cosim.robot.cable_statics import CableStatics, RegulatedTensions, StaticsSolution

__all__ = ["ChainPosition", "QuasiStaticStep"]


class ChainPosition:
    """The pose whose heavy chains have the unstretched lengths the winches paid out
    (sag-aware forward kinematics): Newton on the pose and the internal tension, warm-started
    from the last estimate, through ``statics``.

    Parameters
    ----------
    statics : CableStatics
        The controller's statics (its model's chains).
    L0_start : numpy.ndarray
        (4,) unstretched lengths at motor angle 0 (m).
    lever : numpy.ndarray
        (4,) winch radius over gear ratio (m/rad).
    start : numpy.ndarray
        (3,) the first estimate's start (m).
    """

    def __init__(self, statics: CableStatics, L0_start: np.ndarray, lever: np.ndarray,
                 start: np.ndarray) -> None:
        self.statics, self.L0_start, self.lever = statics, L0_start, lever
        self.X = np.array(start, dtype=float)

    def estimate(self, phi: np.ndarray, force: np.ndarray, lam: float) -> np.ndarray:
        """The pose (m) for motor angles ``phi`` with the platform force ``force`` (N),
        Newton started at the last pose and the internal tension ``lam`` (N)."""
        target = self.L0_start - self.lever * phi
        z = np.r_[self.X, lam]
        for _ in range(3):
            base = self.statics.solve(z[:3], force=force, lam=z[3]).L0
            J = np.empty((4, 4))
            for j, d in enumerate((1e-6, 1e-6, 1e-6, 1e-3)):
                dz = np.zeros(4)
                dz[j] = d
                J[:, j] = (self.statics.solve(z[:3] + dz[:3], force=force,
                                              lam=z[3] + dz[3]).L0 - base) / d
            step = np.linalg.solve(J, target - base)
            z = z + step
            if np.abs(step[:3]).max() < 1e-9:
                break
        self.X = z[:3]
        return z[:3].copy()


class QuasiStaticStep:
    """The quasi-static mode's step (``dynamics = "static"``): the regulated tensions at the
    reference (or at the measured pose under the platform PD), the lengths and their rates
    from the chains at the reference, the winch servos on them.

    Parameters
    ----------
    model : CameraRobot
        The controller's model.
    statics : CableStatics
        Its statics, warm at the start (the internal tension's regulation).
    first : StaticsSolution
        The equilibrium at the start (its tensions are held until the first feasible step).
    lam : float
        The internal tension at the start (N).
    params : Any
        The controller's parameters (``bandwidth``, ``correction_bandwidth``,
        ``reference_filter``, ``rates``, ``tension_rate``, ``measure``, ``nodes``).
    mass : float
        The mass of the d'Alembert force (kg).
    Kp_w, Kd_w : numpy.ndarray
        The winch servos' gains (N m/rad, N m s/rad).
    position : ChainPosition or None
        The pose from the winch angles (``measure = "winch"``).
    """

    def __init__(self, model: CameraRobot, statics: CableStatics, first: StaticsSolution,
                 lam: float, params: Any, mass: float, Kp_w: np.ndarray, Kd_w: np.ndarray,
                 position: ChainPosition | None) -> None:
        self.model, self.statics, self.params, self.position = model, statics, params, position
        self.mass, self.Kp_w, self.Kd_w = mass, Kp_w, Kd_w
        self.Kp, self.Kd = (critical_gains(params.bandwidth) if params.bandwidth > 0
                            else (0.0, 0.0))
        start = np.asarray(model.start, dtype=float)
        # the references, with their own warm start at X_d
        self.reference = CableStatics(model, n_nodes=params.nodes)
        self.reference.solve(start, lam=lam)
        self.lam, self._last = lam, first
        self.L0_start = first.L0
        # the filtered length reference and its rate (state of the reference filter)
        self._L0, self._L0_dot = first.L0.copy(), np.zeros(4)
        self._X_ref_prev = start.copy()
        self._correction = np.zeros(3)

    def _filtered(self, L0: np.ndarray, L0_dot: np.ndarray,
                  h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The length reference (and its rate) through the critically damped filter:
        (L0, L0_dot, L0_ddot)."""
        w = self.params.reference_filter
        if w <= 0:
            L0_ddot = (L0_dot - self._L0_dot) / h
        else:  # x'' = w^2 (u - x) - 2 w x', semi-implicit Euler
            L0_ddot = w * w * (L0 - self._L0) - 2.0 * w * self._L0_dot
            L0_dot = self._L0_dot + h * L0_ddot
            L0 = self._L0 + h * L0_dot
        self._L0, self._L0_dot = L0, L0_dot
        return L0, L0_dot, L0_ddot

    def _tensions(self, X: np.ndarray, force_d: np.ndarray, A_d: np.ndarray,
                  feedback: np.ndarray | None, h: float) -> RegulatedTensions | StaticsSolution:
        """The heavy-cable equilibrium at X for the acceleration A_d + feedback (force_d =
        -m A_d), lambda moved toward the interval's most robust point at the limited rate.
        Where no tensions within the limits give that acceleration, the feedback is dropped for
        this step (the cables can only pull), and where none give even the reference's, the
        last tensions are held. The search follows the branch of equilibria it started on,
        from the last feasible interval (a cold scan for another branch costs far more than a
        step on a path too fast for the cables)."""
        force, fallback = force_d, None
        if feedback is not None and feedback.any():  # else the fallback is the same force
            force, fallback = -self.mass * (A_d + feedback), force_d
        sol = self.statics.regulate(X, force, self.lam, self.params.tension_rate * h,
                                    fallback, local=True)
        if sol is None:  # nothing feasible even at the reference: hold the last tensions
            return self._last
        self.lam, self._last = sol.lam, sol
        return sol

    def step(self, inputs: dict[str, np.ndarray], h: float) -> dict[str, np.ndarray]:
        """One step of ``h`` seconds from the element's inputs (``X_d``, ``V_d``, ``A_d``,
        ``X``, ``V``, ``phi``, ``omega``): its outputs (``tau``, ``T_cmd``, ``X_est``,
        ``T_null``, ``T_model``)."""
        r, p = self.model, self.params
        X_d, V_d, A_d = inputs["X_d"], inputs["V_d"], inputs["A_d"]
        phi, omega = inputs["phi"], inputs["omega"]
        force_d = -self.mass * A_d
        pd = self.Kp > 0 or self.Kd > 0
        if self.position is None:  # the tracker
            X = inputs["X"]
            V = inputs["V"] if pd else V_d
            if p.correction_bandwidth > 0:
                self._correction += p.correction_bandwidth * (X_d - X) * h
        else:
            X = self.position.estimate(phi, force_d, self.lam)
            V = V_d
        X_ref = X_d + self._correction if p.correction_bandwidth > 0 else X_d
        feedback = self.Kp * (X_d - X) + self.Kd * (V_d - V) if pd else None
        at = X if self.Kp > 0 else X_ref  # the tensions that hold the platform where it is
        sol = self._tensions(at, force_d, A_d, feedback, h)
        if p.rates == "kinematic":  # the same force and lambda a step back along the path
            back = self.reference.solve(self._X_ref_prev, force=force_d, lam=self.lam).L0
        ref = self.reference.solve(X_ref, force=force_d, lam=self.lam)
        rate = (ref.L0 - (back if p.rates == "kinematic" else self._L0)) / h
        self._X_ref_prev = X_ref
        L0, L0_dot, L0_ddot = self._filtered(ref.L0, rate, h)
        phi_ref = (self.L0_start - L0) / r.lever
        phi_dot_ref, phi_ddot_ref = -L0_dot / r.lever, -L0_ddot / r.lever
        tau = (r.lever * sol.T_pulley + r.motor_A * phi_ddot_ref + r.motor_C * phi_dot_ref
               + self.Kp_w * (phi_ref - phi) + self.Kd_w * (phi_dot_ref - omega))
        return {"tau": tau, "T_cmd": sol.T_pulley, "X_est": X, "T_null": sol.null_direction,
                "T_model": sol.T_pulley}

    def save(self) -> tuple[np.ndarray, ...]:
        """The step's state (for a rollback)."""
        return (np.array([self.lam]), self._L0.copy(), self._L0_dot.copy(),
                self._correction.copy(), self._X_ref_prev.copy())

    def restore(self, state: tuple[np.ndarray, ...]) -> None:
        """Back to a state from :meth:`save`."""
        lam, L0, L0_dot, correction, X_ref_prev = state
        self.lam = float(np.asarray(lam).ravel()[0])
        self._L0, self._L0_dot = np.array(L0), np.array(L0_dot)
        self._correction, self._X_ref_prev = np.array(correction), np.array(X_ref_prev)
