"""The disturbance observer of eqs. (11)-(13) as a loop element (role observer), one
per motor.

Nominal drive: A_n omega_dot + C_n omega = u - (r_w/n) T_cmd - d, i.e. Gn(s) = 1/(A_n s + C_n)
with the load the controller already fed forward (its commanded pulley-end tension T_cmd)
counted as known. So the disturbance d is only what differs from the feed-forward: the tension
deviation (r_w/n)(T - T_cmd), parameter mismatch (A - A_n) omega_dot + (C - C_n) omega, friction
beyond viscous and external torque disturbances. Estimating the whole cable load instead would
compensate the feed-forward tension a second time. The observer::

    d_hat = Q [u - (r_w/n) T_cmd] - (Q/Gn) [omega]        (Q of eq. 13, both filters Tustin)
    tau_2 = P d_hat,   u = tau_1 + tau_2                    (the paper's tau_2 = -d_f, eq. 11,
                                                             with d counted as a loss here)

With ``load = "measured"`` the pulleys' load cells (``cable.T_pulley``) replace T_cmd: the
observer then sees only what acts on the drive itself, at the price of the difference between the
pulley-end tension and the cables' real load on a drum while they move (the mean segment tension
and the reeled mass' terms), which it then "compensates" too.

u is the observer's own previous command saturated to the drive's limits, i.e. the torque the
plant applied (anti-windup; reading the plant's tau_applied instead would close an algebraic
loop, since that output depends directly on the torque input). P = I - h h^T removes the component
along the null-space vector h: the observer stiffens the three platform-motion directions and
leaves the internal tension to the feed-forward's torque control (four position-stiff winches
on three degrees of freedom would fight each other).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from cosim.control.compiled_step import LAYOUT, VALUES, Binding, CompiledStep
from cosim.control.element import LoopContext, LoopElement
from cosim.control.filters import DiscreteFilter, q_filter, q_over_gn, tustin
from cosim.control.observer_stability import (
    DRIVE_INERTIA_RANGE,
    sampled_observer_radius,
    smallest_stable_psi,
)
from cosim.control.parameters import Schema, parameter
from cosim.control.signals import Signal
from cosim.robot.kernels import doubles

__all__ = ["DisturbanceObserver", "HeavyCableObserver", "default_psi"]

LIGHT_CABLES_BELOW = 0.2
"""kg/m: the cable density below which the observer's derived psi is the light-cable one."""


def default_psi(cable_rho: float) -> float:
    """The observer's psi (s) when none is given, from the eigenvalue check of the observer loop
    on the linearized plant FMU (``cablecam dob-design``): 0.3 s for light cables (stable from
    0.2 s), 1.0 s for Table 1's 0.456 kg/m cables (stable from 0.63 s only)."""
    return 0.3 if cable_rho < LIGHT_CABLES_BELOW else 1.0


class DisturbanceObserver(LoopElement):
    """Observer element.

    Inputs: ``tau1[i]`` (the controller's tau_1), ``T_cmd[i]``, ``omega[i]`` (measured
    speeds), ``X[k]`` (the controller's position, for the projection).
    Outputs: ``tau[i]`` (= tau_1 + tau_2, to the plant), ``tau2[i]``, ``d_hat[i]``.
    Nominal drive data (A_n, C_n, r_w/n) and the communication step the filters are
    discretized for come from the context. A psi that makes the observer's own sampled loop
    unstable at that step is refused before any run.

    The step is compiled (``pk_observer_element`` in ``fmus/kernels/kernels.h``), its ports
    bound by name (:meth:`kernel_ports`); its Python version is the tests' oracle
    (``tests/reference/observer.py``). A subclass that counts another load as known or projects
    out another direction binds those slots to other ports of its own in :meth:`kernel_ports`
    (values it computes itself: an output its ``step`` writes before calling this one's).
    """

    role = "observer"
    inputs = {"tau1": "tau", "T_cmd": "T_cmd", "omega": "motor.omega", "X": "X_est",
              "T_meas": "cable.T_pulley"}
    outputs = {"tau": "tau",
               "tau2": Signal("tau2", 4, "N.m", "the observer's compensation tau_2"),
               "d_hat": Signal("d_hat", 4, "N.m", "estimated drive disturbance")}

    class Parameters(Schema):
        psi: float | None = parameter(
            None, "Q filter time constant (eq. 13); none: 0.3 s for cables lighter than "
            f"{LIGHT_CABLES_BELOW:g} kg/m, else 1.0 s (the eigenvalue check of dob-design)",
            "s", gt=0)
        enabled: bool = parameter(
            True, "add the compensation tau_2 (off: pass tau_1 through, still estimating d "
            "for the records)", aliases=("dob",))
        project: bool = parameter(
            True, "remove the null-space component of the compensation")
        load: Literal["commanded", "measured"] = parameter(
            "commanded", "the cable load counted as known: the controller's 'commanded' "
            "pulley tension (the paper's) or the pulleys' load cells ('measured': the observer "
            "then sees only the drive's own disturbances, not the cables' dynamics)")

    @classmethod
    def resolve(cls, params: Schema, context: LoopContext) -> Schema:
        if params.psi is None:
            return params.model_copy(update={"psi": default_psi(context.cable_rho)})
        return params

    @classmethod
    def check(cls, params: Schema, context: LoopContext) -> None:
        robot, step, psi = context.robot, context.step, float(params.psi)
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

    def __init__(self, context: LoopContext | None = None, **parameters: Any) -> None:
        super().__init__(context, **parameters)
        self.psi, self.h = float(self.params.psi), float(self.context.step)
        self._compiled: CompiledStep | None = None  # from setup on
        self.enabled, self.project = self.params.enabled, self.params.project

    @property
    def enabled(self) -> bool:
        """Whether the compensation tau_2 is added (may change between steps)."""
        return self._enabled

    @enabled.setter
    def enabled(self, on: bool) -> None:
        self._enabled = bool(on)
        if self._compiled is not None:
            self._compiled.switch("enabled", self._enabled)

    @property
    def project(self) -> bool:
        """Whether the null-space component is removed from tau_2 (may change between
        steps)."""
        return self._project

    @project.setter
    def project(self, on: bool) -> None:
        self._project = bool(on)
        if self._compiled is not None:
            self._compiled.switch("project", self._project)

    def setup(self, start_time: float) -> None:
        r = self.robot
        self._q = DiscreteFilter(*tustin(*q_filter(self.psi), self.h), 4)
        qgn = [tustin(*q_over_gn(self.psi, r.motor_A[i], r.motor_C[i]), self.h)
               for i in range(4)]  # one per drive: its own nominal inertia and friction
        self._qgn = DiscreteFilter(np.array([b for b, _ in qgn]), np.array([a for _, a in qgn]),
                                   4)
        if self._q.order != self._qgn.order:
            raise ValueError("Q and Q/Gn must have the same order (both from eq. 13)")
        # the rest of the step compiled: a few dozen operations on four channels, where
        # Python's cost per operation would be a hundred times the arithmetic
        config = doubles(24, [*r.tau_min.tolist(), *r.tau_max.tolist(), *r.lever.tolist(),
                              *r.pulleys.ravel().tolist()], "the drive data and pulleys")
        self._state = doubles(9)  # the last command u, the known tension then, started
        q, g = self._q, self._qgn
        self._compiled = CompiledStep(
            self, "pk_observer_element",
            {"order": q.order, "project": self.project, "enabled": self.enabled,
             **self.kernel_ports()},
            (config, LAYOUT, q.coefficients, q.state, g.coefficients, g.state, VALUES,
             self._state))
        self._kernel_step = self._compiled.call

    def initial_outputs(self, t: float) -> None:
        """At rest, before the first step: the controller's torques as they are (no
        disturbance seen yet)."""
        self.write({"tau": self.input("tau1")})
        return None

    def kernel_ports(self) -> dict[str, Binding]:
        """The ports the compiled step reads and writes, by its slots' names (the
        ``PK_OBSERVER_SLOTS`` of kernels.h but the switches): ``known`` the tension counted as
        known (the controller's commanded or the load cells', ``load``), or, with ``measured``
        and ``model`` bound, (known + measured) - model; ``null`` a direction to project out
        (None or a zero one: the straight-cable null vector at ``X``); ``out`` tau, tau2 and
        d_hat in a row."""
        return {"omega": "omega", "tau1": "tau1",
                "known": "T_cmd" if self.params.load == "commanded" else "T_meas",
                "measured": None, "model": None, "null": None, "X": "X",
                "out": ("tau", "tau2", "d_hat")}

    def step(self, t: float, h: float) -> None:
        self._kernel_step()  # made in setup, before any step

    def save(self) -> object:
        state = self._state[:]
        return ([f.z for f in (self._q, self._qgn)],
                np.array(state[4:8]) if state[8] else None, np.array(state[0:4]))

    def restore(self, state: object) -> None:
        states, T_prev, u = state  # type: ignore[misc]
        started = T_prev is not None
        self._state[:] = (_floats(u) + (_floats(T_prev) if started else [0.0] * 4)
                          + [1.0 if started else 0.0])
        for f, z in zip((self._q, self._qgn), states, strict=True):
            f.z = z


def _floats(vector: object) -> list[float]:
    """A vector (array or sequence) as a list of plain floats."""
    return np.asarray(vector, dtype=float).tolist()


HEAVY_PSI = 0.3
"""s: the heavy-cable observer's psi when none is given (see :class:`HeavyCableObserver`)."""


class HeavyCableObserver(DisturbanceObserver):
    """The observer for the heavy-cable controller (the loop's default).

    Its known load is the controller's drum load corrected by what the load cells see beyond
    the controller's model, T_cmd + (T_pulley,measured - T_model) (``load = "measured"``): on a
    plant that behaves as the model, exactly the commanded load (the observer stays out of the
    way); where the cables pull otherwise, the measured difference, so the observer's loop does
    not close around the cables' dynamics and it estimates only what acts on the drive itself
    (friction, parameter mismatch, torque disturbances). ``load = "commanded"`` is the paper's
    T_cmd alone. It projects out the heavy cables' null direction that the controller reports
    (``T_null``) instead of the straight-cable one.

    psi defaults to 0.3 s at both cable densities, inside the range where the sampled full
    loop with the heavy-cable controller is stable at p1, p2 and p3 (``cablecam dob-design``).
    """

    inputs = {**DisturbanceObserver.inputs, "null": "T_null", "T_model": "T_model"}

    class Parameters(DisturbanceObserver.Parameters):
        psi: float | None = parameter(
            None, f"Q filter time constant (eq. 13); none: {HEAVY_PSI:g} s", "s", gt=0)
        load: Literal["commanded", "measured"] = parameter(
            "measured", "the load counted as known: the controller's drum load corrected by "
            "the load cells beyond its model ('measured') or the 'commanded' load alone")

    @classmethod
    def resolve(cls, params: Schema, context: LoopContext) -> Schema:
        if params.psi is None:
            return params.model_copy(update={"psi": HEAVY_PSI})
        return params

    def kernel_ports(self) -> dict[str, Binding]:
        ports = {**super().kernel_ports(), "null": "null"}
        if self.params.load == "measured":
            ports.update(known="T_cmd", measured="T_meas", model="T_model")
        return ports
