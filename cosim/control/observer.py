"""The disturbance observer of eqs. (11)-(13) as a loop element (role observer), one
per motor.

Nominal drive: A_n omega_dot + C_n omega = u - (r_w/n) T_cmd - d, i.e. Gn(s) = 1/(A_n s + C_n)
with the load the controller already fed forward (its commanded pulley-end tension T_cmd)
counted as known. So the disturbance d is only what differs from the feed-forward: the tension
deviation (r_w/n)(T - T_cmd), parameter mismatch (A - A_n) omega_dot + (C - C_n) omega, friction
beyond viscous and external torque disturbances. Estimating the whole cable load instead would
compensate the feed-forward tension a second time.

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

import math
from functools import partial
from typing import Any, Literal

import numpy as np

from cosim.control.element import LoopContext, LoopElement
from cosim.control.filters import DiscreteFilter, q_filter, q_over_gn, tustin
from cosim.control.observer_stability import (
    DRIVE_INERTIA_RANGE,
    sampled_observer_radius,
    smallest_stable_psi,
)
from cosim.control.parameters import Schema, parameter
from cosim.control.signals import Signal
from cosim.robot.kernels import address, doubles, ints, library

__all__ = ["DisturbanceObserver", "HeavyCableObserver", "default_psi"]

_PROJECT, _ENABLED = 1, 2  # the switches' places in the compiled step's layout (PK_OBS_*)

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
        self._layout = None  # the compiled step's ports and switches, from setup on
        self.enabled, self.project = self.params.enabled, self.params.project

    @property
    def enabled(self) -> bool:
        """Whether the compensation tau_2 is added (may change between steps)."""
        return self._enabled

    @enabled.setter
    def enabled(self, on: bool) -> None:
        self._enabled = bool(on)
        if self._layout is not None:
            self._layout[_ENABLED] = int(self._enabled)

    @property
    def project(self) -> bool:
        """Whether the null-space component is removed from tau_2 (may change between
        steps)."""
        return self._project

    @project.setter
    def project(self, on: bool) -> None:
        self._project = bool(on)
        if self._layout is not None:
            self._layout[_PROJECT] = int(self._project)

    def setup(self, start_time: float) -> None:
        r = self.robot
        self._q = DiscreteFilter(*tustin(*q_filter(self.psi), self.h), 4)
        qgn = [tustin(*q_over_gn(self.psi, r.motor_A[i], r.motor_C[i]), self.h)
               for i in range(4)]  # one per drive: its own nominal inertia and friction
        self._qgn = DiscreteFilter(np.array([b for b, _ in qgn]), np.array([a for _, a in qgn]),
                                   4)
        if self._q.order != self._qgn.order:
            raise ValueError("Q and Q/Gn must have the same order (both from eq. 13)")
        # the rest of the step compiled (pk_observer in fmus/kernels/kernels.c): a few dozen
        # operations on four channels, where Python's cost per operation would be 100 times
        self._drive = doubles(12, [*r.tau_min.tolist(), *r.tau_max.tolist(),
                                   *r.lever.tolist()], "the drive data")
        self._state = doubles(9)  # the last command u, the known tension then, started
        self._kernel_in, self._kernel_out = doubles(16), doubles(12)
        self._kernel = library().pk_observer
        # where the known_tension and null_vector hooks are this module's own, the whole step
        # is one call on the element's value array (pk_observer_element): no copies, no dict
        layout = self._kernel_layout()
        self._layout = None if layout is None else ints(layout)
        self._compiled_step = None if layout is None else partial(
            library().pk_observer_element,
            doubles(24, [*self._drive[:], *r.pulleys.ravel().tolist()], "the drive data"),
            self._layout, self._q.coefficients, self._q.state, self._qgn.coefficients,
            self._qgn.state, address(self._reals), self._state)

    def initial_outputs(self, t: float) -> None:
        """At rest, before the first step: the controller's torques as they are (no
        disturbance seen yet)."""
        self.write({"tau": self.input("tau1")})
        return None

    def _kernel_layout(self) -> list[int] | None:
        """The ports pk_observer_element reads and writes (``PK_OBS_*`` of kernels.h), or None
        when a subclass computes known_tension or null_vector its own way (they then run in
        Python at every step)."""
        cls = type(self)
        if (_defined_by(cls, "known_tension") is not _defined_by(cls, "_kernel_known")
                or _defined_by(cls, "null_vector") is not _defined_by(cls, "_kernel_null")):
            return None
        known, measured, model = (*self._kernel_known(), None, None)[:3]
        null = self._kernel_null()
        reads = {"omega", "tau1", "X", known, measured, model, null} - {None}
        if not (reads <= set(self.inputs) and {"tau", "tau2", "d_hat"} <= set(self.outputs)):
            return None  # a subclass with other ports
        at = {stem: self.input_slice(stem).start for stem in self.inputs}
        out = [self._n_inputs + self.output_slice(stem).start for stem in ("tau", "tau2",
                                                                        "d_hat")]
        if out != [out[0], out[0] + 4, out[0] + 8]:
            return None  # the kernel writes tau, tau2 and d_hat in a row
        return [self._q.order, int(self.project), int(self.enabled), at["omega"], at["tau1"],
                at[known], -1 if measured is None else at[measured],
                -1 if model is None else at[model], -1 if null is None else at[null], at["X"],
                out[0]]

    def _kernel_known(self) -> tuple[str, ...]:
        """known_tension compiled: the input stems of the known tension K, or of
        (K + measured) - model."""
        return ("T_cmd" if self.params.load == "commanded" else "T_meas",)

    def _kernel_null(self) -> str | None:
        """null_vector compiled: the input stem of a null direction to normalize (a zero one:
        the straight-cable null vector at X), or None for the straight-cable one."""
        return None

    def step(self, t: float, h: float) -> dict[str, list[float]] | None:
        if self._compiled_step is not None:
            self._compiled_step()
            return None
        # the load is the last command as the drive applied it (saturated) less the tension
        # known then; the first call starts from rest in equilibrium (no disturbance seen yet)
        known = self.known_tension()
        self._kernel_in[:] = (self.input("omega").tolist()
                              + (known if isinstance(known, list) else _floats(known))
                              + self.input("tau1").tolist()
                              + (self.null_vector().tolist() if self.project else [0.0] * 4))
        q, g = self._q, self._qgn
        self._kernel(self._drive, q.order, q.coefficients, q.state, g.coefficients, g.state,
                     self._kernel_in, self._state, int(self.project), int(self.enabled),
                     self._kernel_out)
        out = self._kernel_out[:]
        return {"tau": out[0:4], "tau2": out[4:8], "d_hat": out[8:12]}

    def known_tension(self) -> list[float] | np.ndarray:
        """The pulley tensions whose load on the drums counts as known (N): the controller's
        commanded ones, or the load cells' (``load``); a vector (4,)."""
        return self.input("T_cmd" if self.params.load == "commanded" else "T_meas")

    def null_vector(self) -> np.ndarray:
        """The unit null direction projected out of the compensation: the straight-cable null
        vector at the controller's position."""
        return self.robot.null_vector(self.input("X"))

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


def _defined_by(cls: type, name: str) -> type:
    """The class of ``cls``'s method resolution order that defines ``name``."""
    return next(c for c in cls.__mro__ if name in vars(c))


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

    def known_tension(self) -> list[float] | np.ndarray:
        if self.params.load == "commanded":
            return self.input("T_cmd")
        return [(c + m) - model for c, m, model in zip(
            self.input("T_cmd").tolist(), self.input("T_meas").tolist(),
            self.input("T_model").tolist(), strict=True)]

    def _kernel_known(self) -> tuple[str, ...]:
        if self.params.load == "commanded":
            return ("T_cmd",)
        return ("T_cmd", "T_meas", "T_model")

    def _kernel_null(self) -> str | None:
        return "null"

    def null_vector(self) -> np.ndarray:
        n = self.input("null")
        a, b, c, d = n.tolist()  # summed in order, as the compiled step (not numpy's SIMD dot)
        norm = math.sqrt(a * a + b * b + c * c + d * d)
        return n / norm if norm > 0 else super().null_vector()
