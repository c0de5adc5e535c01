"""The PD modified feed-forward controller of eq. (10) as a co-simulation slave.

tau_1 = J^+ (M_eq A_d + N_eq V_d + G_eq + Kp (X_d - X) + Kd (V_d - V)) + null-space term, built
the way the robot is: the PD acts on the platform as a commanded acceleration
a = A_d + Kp e + Kd e_dot; the tension distribution (pseudo-inverse plus the null-space term
that keeps every tension in [T_min, T_max], closest to the previous step for continuity) turns
m (a - g) into cable tensions; the nominal winch model (eq. 6: inertia A, friction C, lever
r_w/n) turns tensions and the cable-length acceleration of a into motor torques. Together these
are the paper's M_eq, N_eq and G_eq terms (eq. 8) without forming them.

Beyond the paper: a collocated winch damping K_w (phi_dot_ref - omega), with phi_dot_ref the
winch speed a rigid cable would need for the platform's velocity. It damps the cable-stretch
mode between winch inertia and platform mass, which a PD on the platform alone leaves undamped
(Table 1's cable damping gives it almost none). The controller's own model is nominal and
rigid (point mass, straight massless cables, nominal drives): the mismatch with the plant is real.
"""

from __future__ import annotations

import numpy as np

from cosim.control.estimation import WinchEstimator
from cosim.control.filters import DiscreteFilter, q_filter, tustin
from cosim.engine.slave import PySlave
from cosim.robot import CameraRobot

__all__ = ["FeedForwardController", "critical_gains"]


def critical_gains(bandwidth: float) -> tuple[float, float]:
    """Kp, Kd of a critically damped platform loop (the paper's "critical ratio method"):
    s^2 + Kd s + Kp = (s + w)^2, so Kp = w^2 and Kd = 2 w, with w in rad/s."""
    if not (np.isfinite(bandwidth) and bandwidth > 0):
        raise ValueError(f"bandwidth {bandwidth!r} rad/s must be positive")
    return bandwidth ** 2, 2.0 * bandwidth


def _vec(name: str, n: int) -> list[str]:
    return [f"{name}[{k}]" for k in range(1, n + 1)]


class FeedForwardController(PySlave):
    """Controller slave.

    Inputs: ``X_d[k]``, ``V_d[k]``, ``A_d[k]`` (reference), ``X[k]``, ``V[k]`` (tracker
    measurement), ``phi[i]``, ``omega[i]`` (winch encoders). Outputs: ``tau[i]`` (tau_1),
    ``T_cmd[i]`` (commanded pulley-end tensions, for the observer), ``X_est[k]`` (the position
    the controller uses).

    Parameters
    ----------
    robot : CameraRobot
        The nominal model.
    bandwidth : float
        Platform loop bandwidth w (rad/s) for critically damped gains.
    winch_damping : float
        K_w (N m s/rad).
    cable_weight : bool
        Feed forward the cables' weight (heavy-cable correction).
    measure : {"tracker", "winch"}
        Platform position from the tracker or estimated from the winch angles.
    L0_start : array (4,), optional
        Unstretched lengths at phi = 0 (the plant's initial equilibrium), for ``winch``.
    """

    def __init__(self, robot: CameraRobot, bandwidth: float = 6.0, winch_damping: float = 0.02,
                 cable_weight: bool = True, measure: str = "tracker",
                 L0_start: np.ndarray | None = None, platform_psi: float | None = None,
                 step: float = 1e-3) -> None:
        if measure not in ("tracker", "winch"):
            raise ValueError(f"measure must be 'tracker' or 'winch', got {measure!r}")
        m_in = {n: (0.0, u) for names, u in ((_vec("X_d", 3), "m"), (_vec("V_d", 3), "m/s"),
                                               (_vec("A_d", 3), "m/s2"), (_vec("X", 3), "m"),
                                               (_vec("V", 3), "m/s"), (_vec("phi", 4), "rad"),
                                               (_vec("omega", 4), "rad/s")) for n in names}
        outs = {n: (0.0, u) for names, u in ((_vec("tau", 4), "N.m"), (_vec("T_cmd", 4), "N"),
                                               (_vec("X_est", 3), "m")) for n in names}
        super().__init__(m_in, outs, feedthrough=True)
        self.robot, self.measure, self.cable_weight = robot, measure, cable_weight
        self.Kp, self.Kd = critical_gains(bandwidth)
        self.Kw = float(winch_damping)
        self.estimator = (WinchEstimator(robot, np.asarray(L0_start, dtype=float))
                          if measure == "winch" else None)
        if measure == "winch" and L0_start is None:
            raise ValueError("measure='winch' needs L0_start (the plant's initial lengths)")
        self._names = {k: _vec(k, 3) for k in ("X_d", "V_d", "A_d", "X", "V", "X_est")}
        self._names.update({k: _vec(k, 4) for k in ("phi", "omega", "tau", "T_cmd")})
        self.T_prev: np.ndarray | None = None
        self.platform_psi, self.h = platform_psi, step

    def _get(self, key: str) -> np.ndarray:
        return np.array([self.values[n] for n in self._names[key]], dtype=float)

    def _put(self, key: str, values: np.ndarray) -> dict[str, float]:
        return dict(zip(self._names[key], map(float, values), strict=True))

    def setup(self, start_time: float) -> None:
        self._dob = None
        if self.platform_psi:
            num, den = q_filter(self.platform_psi)
            # Q(s) m s^2 (position to force, proper: Q has relative degree 2) and Q(s)
            self._q_pos = DiscreteFilter(*tustin(np.polymul(num, [self.robot.mass, 0, 0]), den,
                                                 self.h), 3)
            self._q_force = DiscreteFilter(*tustin(num, den, self.h), 3)
            self._a_prev = None

    def step(self, t: float, h: float) -> dict[str, float]:
        r = self.robot
        omega = self._get("omega")
        if self.estimator is None:
            X, V = self._get("X"), self._get("V")
        else:
            X, V = self.estimator.estimate(self._get("phi"), omega,
                                           self.T_prev if self.T_prev is not None else None)
        e, e_dot = self._get("X_d") - X, self._get("V_d") - V
        a = self._get("A_d") + self.Kp * e + self.Kd * e_dot
        if self.platform_psi:
            if self._a_prev is None:  # at rest: start the filters in their steady state
                self._q_pos = DiscreteFilter(self._q_pos.b, self._q_pos.a, 3, initial=X)
                self._a_prev = np.zeros(3)
            d_hat = self._q_pos(X) - self._q_force(self.robot.mass * self._a_prev)
            a = a - d_hat / self.robot.mass
            self._a_prev = a
        wrench = r.required_wrench(a)
        if self.cable_weight:
            # the cables' inertia (the paper's P(X) M_c term of eq. 5): a cable fixed at its
            # pulley and dragged by the platform moves with a linear velocity profile, so a
            # third of its mass accelerates with the platform
            L, _ = r.inverse_kinematics(X)
            wrench = wrench + r.cable_rho * L.sum() / 3.0 * a
        dist = r.distribute_tensions(X, wrench, method="closest",
                                     previous=self.T_prev if self.T_prev is not None
                                     else np.zeros(4),
                                     cable_weight=self.cable_weight, raise_on_infeasible=False)
        T = np.clip(dist.tensions, r.T_min, r.T_max)
        pulley_T = T + (r.cable_weight_offsets(X) if self.cable_weight else 0.0)
        _, L_dot, L_ddot = r.cable_kinematics(X, V, a)
        phi_dot_ref = -L_dot / r.lever
        tau = (r.motor_torques(pulley_T, L_dot, L_ddot)
               + self.Kw * (phi_dot_ref - omega))
        self.T_prev = T
        return {**self._put("tau", tau), **self._put("T_cmd", pulley_T),
                **self._put("X_est", X)}

    def save(self) -> object:
        return None if self.T_prev is None else self.T_prev.copy()

    def restore(self, state: object) -> None:
        self.T_prev = None if state is None else np.array(state)
