"""The disturbance observer of eqs. (11)-(13) as a co-simulation slave, one per motor.

Nominal drive: A_n omega_dot + C_n omega = u - (r_w/n) T_cmd - d, i.e. Gn(s) = 1/(A_n s + C_n)
with the load the controller already fed forward (its commanded pulley-end tension T_cmd)
counted as known. So the disturbance d is only what differs from the feed-forward: the tension
deviation (r_w/n)(T - T_cmd), parameter mismatch (A - A_n) omega_dot + (C - C_n) omega, friction
beyond viscous and external torque disturbances. Estimating the whole cable load instead would
compensate the feed-forward tension a second time.

    d_hat = Q [u - (r_w/n) T_cmd] - (Q/Gn) [omega]        (Q of eq. 13, both filters Tustin)
    tau_2 = P d_hat,   u = tau_1 + tau_2                    (the paper's tau_2 = -d_f, eq. 11,
                                                             with d counted as a loss here)

u is the observer's own previous command saturated to the drive's limits, i.e. the torque the
plant applied (anti-windup; reading the plant's tau_applied instead would close an algebraic
loop, since that output depends directly on the torque input). P = I - h h^T removes the component
along the null-space vector h: the observer stiffens the three platform-motion directions and
leaves the internal tension to the feed-forward's torque control (four position-stiff winches
on three degrees of freedom would fight each other).
"""

from __future__ import annotations

import numpy as np

from cosim.control.filters import DiscreteFilter, q_filter, q_over_gn, tustin
from cosim.control.observer_stability import (
    DRIVE_INERTIA_RANGE,
    sampled_observer_radius,
    smallest_stable_psi,
)
from cosim.engine.slave import PySlave
from cosim.robot import CameraRobot

__all__ = ["DisturbanceObserver"]

def _vec(name: str, n: int) -> list[str]:
    return [f"{name}[{k}]" for k in range(1, n + 1)]


class DisturbanceObserver(PySlave):
    """Observer slave.

    Inputs: ``tau1[i]`` (controller), ``T_cmd[i]``, ``omega[i]`` (measured speeds),
    ``X[k]`` (position for the projection).
    Outputs: ``tau[i]`` (= tau_1 + tau_2, to the plant), ``tau2[i]``, ``d_hat[i]``.

    Parameters
    ----------
    robot : CameraRobot
        Nominal drive data (A_n, C_n, r_w/n).
    psi : float
        Q filter time constant (s); keep it >= about 5 communication steps.
    step : float
        Communication step h (s) the filters are discretized for.
    enabled : bool
        False passes tau_1 through (the observer still estimates d for the records).
    project : bool
        Remove the null-space component of the compensation.
    """

    def __init__(self, robot: CameraRobot, psi: float = 0.05, step: float = 1e-3,
                 enabled: bool = True, project: bool = True) -> None:
        q_filter(psi)  # validates psi
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"step = {step!r} s must be a positive communication step")
        for i in range(4):
            for k in DRIVE_INERTIA_RANGE:
                radius = sampled_observer_radius(psi, step, k * robot.motor_A[i],
                                                 robot.motor_C[i], robot.motor_A[i],
                                                 robot.motor_C[i])
                if radius >= 1.0:
                    raise ValueError(
                        f"psi = {psi:g} s makes the observer unstable at the communication "
                        f"step {step:g} s: on motor {i + 1} with {k:g} x its nominal inertia "
                        f"the sampled observer loop has a pole at |z| = {radius:.4f} >= 1; "
                        f"use psi >= {smallest_stable_psi(step, robot):.3g} s at this step")
        ins = {n: (0.0, u) for names, u in ((_vec("tau1", 4), "N.m"), (_vec("T_cmd", 4), "N"),
                                              (_vec("omega", 4), "rad/s"),
                                              (_vec("X", 3), "m")) for n in names}
        outs = {n: (0.0, "N.m") for n in _vec("tau", 4) + _vec("tau2", 4) + _vec("d_hat", 4)}
        super().__init__(ins, outs, feedthrough=True)
        self.robot, self.psi, self.h = robot, float(psi), float(step)
        self.enabled, self.project = enabled, project
        self._n = {k: _vec(k, 4) for k in ("tau1", "T_cmd", "omega", "tau", "tau2", "d_hat")}
        self._n["X"] = _vec("X", 3)

    def _get(self, key: str) -> np.ndarray:
        return np.array([self.values[n] for n in self._n[key]], dtype=float)

    def setup(self, start_time: float) -> None:
        r = self.robot
        self._q = DiscreteFilter(*tustin(*q_filter(self.psi), self.h), 4)
        self._qgn = [DiscreteFilter(*tustin(*q_over_gn(self.psi, r.motor_A[i], r.motor_C[i]),
                                            self.h), 1) for i in range(4)]
        self._T_prev: np.ndarray | None = None
        self._u = np.zeros(4)

    def step(self, t: float, h: float) -> dict[str, float]:
        r = self.robot
        omega, T_cmd = self._get("omega"), self._get("T_cmd")
        u = np.clip(self._u, r.tau_min, r.tau_max)  # what the drive applied last step
        # u was applied over the last step, with the tension commanded then; the first call
        # starts from rest in equilibrium (no disturbance seen yet)
        load = np.zeros(4) if self._T_prev is None else u - r.lever * self._T_prev
        self._T_prev = T_cmd
        speed = np.array([f(np.array([w]))[0] for f, w in zip(self._qgn, omega, strict=True)])
        d_hat = self._q(load) - speed
        tau2 = d_hat
        if self.project:
            h_vec = r.null_vector(self._get("X"))
            tau2 = tau2 - h_vec * (h_vec @ tau2)
        if not self.enabled:
            tau2 = np.zeros(4)
        self._u = self._get("tau1") + tau2
        out = dict(zip(self._n["tau"], map(float, self._u), strict=True))
        out.update(zip(self._n["tau2"], map(float, tau2), strict=True))
        out.update(zip(self._n["d_hat"], map(float, d_hat), strict=True))
        return out

    def save(self) -> object:
        return ([f.z.copy() for f in (self._q, *self._qgn)],
                None if self._T_prev is None else self._T_prev.copy(), self._u.copy())

    def restore(self, state: object) -> None:
        states, self._T_prev, self._u = state  # type: ignore[misc]
        for f, z in zip((self._q, *self._qgn), states, strict=True):
            f.z = z.copy()
