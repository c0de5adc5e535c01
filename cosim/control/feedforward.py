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

from typing import Any, Literal

import numpy as np

from cosim.control.compiled_step import LAYOUT, VALUES, CompiledStep
from cosim.control.element import LoopContext, LoopElement
from cosim.control.estimation import WinchEstimator
from cosim.control.filters import DiscreteFilter, q_filter, tustin
from cosim.control.parameters import Schema, parameter
from cosim.robot.cable_statics import CableStatics
from cosim.robot.kernels import doubles, layout
from cosim.robot.pose import FeedForwardKernel

__all__ = ["FeedForwardController", "critical_gains"]


def critical_gains(bandwidth: float) -> tuple[float, float]:
    """Kp, Kd of a critically damped platform loop (the paper's "critical ratio method"):
    s^2 + Kd s + Kp = (s + w)^2, so Kp = w^2 and Kd = 2 w, with w in rad/s."""
    if not (np.isfinite(bandwidth) and bandwidth > 0):
        raise ValueError(f"bandwidth {bandwidth!r} rad/s must be positive")
    return bandwidth ** 2, 2.0 * bandwidth


class FeedForwardController(LoopElement):
    """The PD modified feed-forward controller of eq. (10) (a loop element, role controller).

    Inputs: ``X_d[k]``, ``V_d[k]``, ``A_d[k]`` (reference), ``X[k]``, ``V[k]`` (tracker
    measurement), ``phi[i]``, ``omega[i]`` (winch encoders). Outputs: ``tau[i]`` (tau_1),
    ``T_cmd[i]`` (commanded pulley-end tensions, for the observer), ``X_est[k]`` (the position
    the controller uses), ``T_null[i]`` (the straight-cable null vector there, for an observer's
    projection), ``T_model[i]`` (= ``T_cmd``: its model expects what it commands). The initial
    tension choice is what the load cells (``T_meas[i]``) read at rest at the start, so the
    internal tension does not jump at t = 0.
    """

    role = "controller"
    inputs = {"X_d": "X_d", "V_d": "V_d", "A_d": "A_d", "X": "X", "V": "V",
              "phi": "motor.phi", "omega": "motor.omega", "T_meas": "cable.T_pulley"}
    outputs = {"tau": "tau", "T_cmd": "T_cmd", "X_est": "X_est", "T_null": "T_null",
               "T_model": "T_model"}

    class Parameters(Schema):
        bandwidth: float = parameter(
            6.0, "platform loop bandwidth w of the critically damped gains (Kp = w^2, "
            "Kd = 2 w)", "rad/s", gt=0)
        winch_damping: float = parameter(
            0.02, "collocated winch damping K_w on the rigid-cable winch speed", "N.m.s/rad",
            ge=0)
        cable_weight: bool = parameter(
            True, "feed forward the cables' weight (heavy-cable correction) and inertia")
        measure: Literal["tracker", "winch"] = parameter(
            "tracker", "platform position from the laser 'tracker' or estimated from the "
            "'winch' angles")
        platform_psi: float = parameter(
            0.0, "time constant of a platform-level disturbance observer (0: off)", "s",
            ge=0)

    def __init__(self, context: LoopContext | None = None, **parameters: Any) -> None:
        super().__init__(context, **parameters)
        p, robot = self.params, self.robot
        self.measure, self.cable_weight = p.measure, p.cable_weight
        self.Kp, self.Kd = critical_gains(p.bandwidth)
        self.Kw = float(p.winch_damping)
        self.estimator = None
        if p.measure == "winch":  # the lengths at the start: the nominal heavy chains'
            L0 = (CableStatics(robot).solve(robot.start).L0 if robot.cable_rho > 0
                  else robot.inverse_kinematics(robot.start)[0])
            self.estimator = WinchEstimator(robot, L0)
        self._state = doubles(5)  # the last chord tensions, started (0 or 1)
        self.T_prev = None
        self.platform_psi, self.h = (p.platform_psi or None), self.context.step

    @property
    def T_prev(self) -> list[float] | None:
        """The chord tensions of the last step (N), None before the first without an
        equilibrium to start from."""
        state = self._state[:]
        return state[0:4] if state[4] else None

    @T_prev.setter
    def T_prev(self, value: list[float] | None) -> None:
        self._state[:] = [0.0] * 5 if value is None else [*map(float, value), 1.0]

    def setup(self, start_time: float) -> None:
        r = self.robot
        # at rest at the start, before the first step (the load cells refine the torques in
        # initialization: initial_outputs)
        self.write({"X_est": r.start, "T_null": r.null_vector(r.start)})
        if r.cable_rho > 0:
            rest = CableStatics(r).solve(r.start)
            self.write({"tau": rest.tau_hold, "T_cmd": rest.T_pulley, "T_model": rest.T_pulley})
        # the rest of eq. 10 for one pose: the cable force (with the cables' inertia and
        # weight), its tension distribution closest to the last step's, the drive torques
        self._kernel = FeedForwardKernel(r, self.Kw, self.cable_weight)
        # the state of an earlier run goes: the last tensions, the winch estimate's last pose
        self.T_prev = None
        if self.estimator is not None:
            self.estimator.reset()
        self._dob = None
        if self.platform_psi:
            num, den = q_filter(self.platform_psi)
            # Q(s) m s^2 (position to force, proper: Q has relative degree 2) and Q(s)
            self._q_pos = DiscreteFilter(*tustin(np.polymul(num, [self.robot.mass, 0, 0]), den,
                                                 self.h), 3)
            self._q_force = DiscreteFilter(*tustin(num, den, self.h), 3)
            self._a_prev = None
        # with the tracker's measurement, the whole step is one call on the element's values,
        # each of the kernel's slots bound to the port of its name
        self._compiled_step = None
        if self.estimator is None and not self.platform_psi:
            self._compiled_step = CompiledStep(
                self, "pk_feedforward_element",
                {slot: slot for slot in layout("pk_feedforward_element")},
                (self._kernel.robot_data, doubles(2, [self.Kp, self.Kd], "the gains"), LAYOUT,
                 VALUES, self._state)).call

    def initial_outputs(self, t: float) -> None:
        """At rest at the start: the tensions the load cells read as the first choice (the
        internal tension does not jump), their drum loads as the torques."""
        T = self.input("T_meas")
        if not (np.all(T > 0) and np.all(np.isfinite(T))):
            return None  # the plant's outputs have not arrived yet
        r = self.robot
        self.T_prev = (T - (r.cable_weight_offsets(r.start) if self.cable_weight else 0.0)
                       ).tolist()
        self.write({"tau": r.lever * T, "T_cmd": T, "T_model": T})
        return None

    def step(self, t: float, h: float) -> dict[str, list[float]] | None:
        if not self._state[4]:  # a master without an initialization exchange: the loads now
            self.initial_outputs(t)
        if self._compiled_step is not None:
            self._compiled_step()
            return None
        # plain floats and one compiled kernel: one pose's 3x4 problems are a few dozen
        # operations, where numpy's per-call overhead would cost ten times the arithmetic
        omega = self.input("omega").tolist()
        if self.estimator is None:
            X, V = self.input("X").tolist(), self.input("V").tolist()
        else:
            X, V = (v.tolist() for v in self.estimator.estimate(
                self.input("phi"), np.array(omega),
                None if self.T_prev is None else np.array(self.T_prev)))
        Kp, Kd = self.Kp, self.Kd
        a = [ad + Kp * (xd - x) + Kd * (vd - v) for ad, xd, x, vd, v in zip(
            self.input("A_d").tolist(), self.input("X_d").tolist(), X,
            self.input("V_d").tolist(), V, strict=True)]
        if self.platform_psi:
            a = self._platform_observer(X, a)
        tau, pulley_T, T, null, _ = self._kernel(
            X, V, a, omega, self.T_prev if self.T_prev is not None else [0.0] * 4)
        self.T_prev = T
        return {"tau": tau, "T_cmd": pulley_T, "X_est": X, "T_null": null, "T_model": pulley_T}

    def _platform_observer(self, X: list[float], a: list[float]) -> list[float]:
        """The commanded acceleration less the platform-level disturbance estimate
        d_hat = Q m s^2 X - Q m a (both filters Tustin)."""
        m = self.robot.mass
        if self._a_prev is None:  # at rest: start the filters in their steady state
            self._q_pos = DiscreteFilter(self._q_pos.b, self._q_pos.a, 3, initial=np.array(X))
            self._a_prev = [0.0] * 3
        d_hat = [p - f for p, f in zip(self._q_pos.step(X),
                                       self._q_force.step([m * v for v in self._a_prev]),
                                       strict=True)]
        a = [ak - d / m for ak, d in zip(a, d_hat, strict=True)]
        self._a_prev = a
        return a

    def save(self) -> object:
        return None if self.T_prev is None else np.array(self.T_prev)

    def restore(self, state: object) -> None:
        self.T_prev = None if state is None else np.asarray(state, dtype=float).tolist()
