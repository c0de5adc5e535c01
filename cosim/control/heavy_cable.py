"""A controller that knows its cables are heavy (a loop element, role controller, beside the
paper's eq. 10): a dynamic feed-forward from a model of the swinging cables, stiff collocated
winch servos, and the plant's own heavy-cable statics for the internal tension.

Default (``dynamics = "dynamic"``): the controller carries a model of its cables, the plant
FMU's own model code with the nominal parameters, compiled into a kernel that moves it one
controller step per call (:class:`cosim.robot.cable_dynamics.CableDynamics`):
its platform moves along the reference, its cables swing behind it under their own dynamics,
and each step it says which unstretched lengths make the cables pull that platform with the
force its motion needs, and which drive torques reel them (the cables' generalized forces on
the drums plus the nominal drive's inertia and friction). Those motor angles and speeds are
each winch's servo reference (``servo_bandwidth``, critically damped on the drive's inertia
with a quarter of the platform reflected, plus ``winch_damping``), those torques its
feed-forward, and the drum load is ``T_cmd``. The heavy chains' statics
(:class:`cosim.robot.cable_statics.CableStatics`, the plant's C code) regulate the internal
tension: lambda follows the most robust point of the feasible interval at a limited rate (the
path of :meth:`~cosim.robot.cable_statics.CableStatics.regulate`, on the branch of equilibria
it started on), and the cable model's end tensions take their null-direction component from it,
so the internal tension never drifts to a limit. Where no tensions within the limits give the
reference's acceleration (a short edge run too fast), the last ones are held until the branch
is feasible again. The whole step (velocity-jump check, statics, cable model, servos) is one C
call that reads the element's inputs and writes its outputs in place
(:class:`~cosim.robot.cable_dynamics.ControlStep`, ``cd_control_step``): a step in Python
around the two kernels cost several times the call (``benchmarks/closed_loop.py`` measures it).

Why: Table 1's cables weigh twice the platform and their first transverse modes sit at 1-5
rad/s, barely damped (0.5 % at each cable's fundamental); quasi-static lengths leave them
swinging after every edge, and the swing moves the platform by tens of centimetres. A stiff
feedback on the platform cannot fix it: the platform loop, non-collocated across the swinging
cables, destabilizes those modes (sampled-loop eigenvalues). Lengths that already contain the
swing do, and winch servos on them are collocated, hence stable at any stiffness; a gentle
tracker feedback through the same servos then corrects what the model gets wrong (below).
Measured numbers are in ``docs/control-defaults.md``.

**What it knows and what it measures.** Its model is the nominal robot (Table 1 with the
loop's cable density); it never sees the plant's parameters or its solved equilibrium. At the
start, at rest, it reads the tracker and the load cells (``T_meas``, the pulley tensions) and
(``identify = 'rest'``) estimates the payload (platform mass) and the cable density from them
through the heavy-cable statics (:func:`cosim.robot.identification.identify_at_rest`: four
tensions, three unknowns with the internal tension, the density weighed against its prior,
``density_prior``, for the light rope whose weight the tensions barely show); its statics and
cable model are then those of the estimated robot, started at the measured pose. A fit the
model cannot explain (the density beyond 0.5-2x nominal, residuals above 1 % of the tension)
keeps the nominal model. While the reference moves (``identify = 'motion'``, the default) the
estimate goes on (:class:`cosim.robot.identification.MotionEstimate`: recursive least squares
of the load cells against the cable model's tensions, with forgetting over
``identify_memory``), and the model takes it at no more than :data:`RETUNE_RATE`: the kernel's
d'Alembert mass, the statics and the cable model itself. What the estimates buy is measured in
``docs/control-defaults.md``. The outputs ``m_hat`` and ``rho_hat`` say what the model works
with.

**The tracker feedback** (``position_gain``, ``position_integral``, ``velocity_gain``; on by
default wherever it can act, with the gains of
:func:`~cosim.control.tracker_feedback.default_gains` by cable density; computed in the
kernel's step, :class:`~cosim.robot.cable_dynamics.ControlStep`) corrects the winch angle
references by the length Jacobian times a PID of the tracker's error, for what no estimate at
rest reveals (a mast surveyed off, the cable's discretization). It is a platform loop across
the swinging cables, stable because the cables' swing is damped (``docs/control-defaults.md``
has the sampled-loop eigenvalues on the robustness set, and the two cases where they grow).

The reference must be planned with its acceleration: a velocity jump (``planner = "none"``)
would ask the cables for an infinite force, and the run stops there with an error that says so.

The tracker is not needed: ``measure = "winch"`` only reports the position whose heavy chains
have the lengths the winches paid out (sag-aware forward kinematics through the same statics,
:class:`~cosim.control.quasi_static.ChainPosition`).
``bandwidth`` (a platform PD on the tracker) and ``correction_bandwidth`` (a slow correction of
the reference pose) are off by default.

``dynamics = "static"`` is the first step kept for comparison: the lengths, their rates and the
drum loads from the quasi-static chains at the reference (d'Alembert force -m a, a share
``cable_inertia`` of the cables' mass moving with the platform), with an optional critically
damped filter on them (``reference_filter``), in
:class:`~cosim.control.quasi_static.QuasiStaticStep`.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from cosim.control.element import FrozenState, LoopContext, LoopElement
from cosim.control.feedforward import FeedForwardController
from cosim.control.parameters import Schema, parameter
from cosim.control.quasi_static import ChainPosition, QuasiStaticStep
from cosim.control.tracker_feedback import FEEDBACK_GAINS, default_gains
from cosim.robot.cable_dynamics import CableDynamics, ControlStep
from cosim.robot.cable_statics import CableStatics
from cosim.robot.identification import (
    DENSITY_PRIOR,
    DENSITY_RANGE,
    LOAD_CELL_NOISE,
    MASS_RANGE,
    MotionEstimate,
    RestEstimate,
    identify_at_rest,
)

__all__ = ["HeavyCableController"]

IDENTIFY_PERIOD = 0.1
"""s: how often the estimate in motion takes the load cells (its sensitivities cost three
statics solves)."""

MOVING = 0.05
"""m/s: the reference's speed above which the platform counts as moving (the estimate in
motion learns; at rest the estimate at rest stands)."""

RETUNE_RATE = 0.01
"""1/s: the largest relative rate at which the controller's model takes the estimate in motion
(a gentle change of its payload and density, never a step)."""

VELOCITY_JUMP = 0.05
"""m/s: a change of the reference's velocity over one step beyond what its acceleration
explains (trapezoidal rule) that counts as a jump; an acceleration step of a cubic or
parabolic path stays far below it (h dA / 2: 1.5 mm/s for 3 m/s^2 at 1 ms)."""


def _default_gain_text(name: str) -> str:
    """A default gain's description: its value for Table 1's cables and for the light rope."""
    heavy, light = (FEEDBACK_GAINS[k][name] for k in ("heavy", "light"))
    return (f"{heavy:g} with Table 1's cables, {light:g} with the light rope, where the tracker "
            "and the dynamic feed-forward let it act, else 0")


class HeavyCableController(LoopElement):
    """Heavy-cable control (see the module docstring).

    Inputs: ``X_d[k]``, ``V_d[k]``, ``A_d[k]``, ``X[k]``, ``V[k]``, ``phi[i]``, ``omega[i]``.
    Outputs: ``tau[i]``, ``T_cmd[i]`` (the drum loads fed forward, for the observer),
    ``X_est[k]`` (the position it works with), ``T_null[i]`` (the heavy-cable null direction of
    the tensions, for the observer's projection), ``T_model[i]`` (the pulley-end tensions its
    model expects, for an observer that reads the load cells).
    """

    role = "controller"
    # the paper's controller's signals (either observer works with either controller), the
    # load cells, and the payload and cable density the model works with
    inputs = {**FeedForwardController.inputs, "T_meas": "cable.T_pulley"}
    outputs = {**FeedForwardController.outputs, "m_hat": "model.mass",
               "rho_hat": "model.cable_rho"}

    class Parameters(Schema):
        bandwidth: float = parameter(
            0.0, "platform PD loop bandwidth on the measured position (0: none)", "rad/s", ge=0)
        servo_bandwidth: float = parameter(
            20.0, "bandwidth of each winch's angle servo toward the sag-aware reference "
            "(critically damped on the drive's inertia with a quarter of the platform "
            "reflected; 0: none)", "rad/s", ge=0)
        winch_damping: float = parameter(
            0.02, "extra winch damping toward the sag-aware winch speed", "N.m.s/rad", ge=0)
        reference_filter: float = parameter(
            0.0, "bandwidth of the critically damped filter on the length references (0: none)",
            "rad/s", ge=0)
        correction_bandwidth: float = parameter(
            0.0, "bandwidth of the tracker's slow correction of the reference pose (0: none)",
            "rad/s", ge=0)
        measure: Literal["tracker", "winch"] = parameter(
            "tracker", "platform position from the laser 'tracker', or from the 'winch' angles "
            "through the heavy-cable statics (no tracker: no outer loops)")
        nodes: int = parameter(10, "lumped masses per cable in the controller's statics",
                               ge=0, le=50)
        cable_inertia: float = parameter(
            1.0 / 3.0, "share of each cable's mass that accelerates with the platform (a cable "
            "fixed at its pulley and dragged by the platform moves with a linear velocity "
            "profile: 1/3)", ge=0, le=1)
        rates: Literal["kinematic", "full"] = parameter(
            "kinematic", "length rates from the reference's motion at fixed force ('kinematic':"
            " a jerk step of the path does not kick the winches) or from every change "
            "('full')")
        tension_rate: float = parameter(
            500.0, "largest rate of the internal tension (null-space coordinate)", "N/s", gt=0)
        dynamics: Literal["dynamic", "static"] = parameter(
            "dynamic", "length references, their rates and the drum loads from the cables' "
            "inverse dynamics ('dynamic': a model of the cables, the plant FMU's own equations, "
            "swinging behind the reference) or from the quasi-static chains ('static')")
        position_gain: float | None = parameter(
            None, "tracker feedback through the winch servos: the share of the measured "
            "position error the length references correct at once (0: none; none: "
            f"{_default_gain_text('position_gain')})", ge=0)
        position_integral: float | None = parameter(
            None, "tracker feedback: the rate at which the position error's integral corrects "
            f"the length references (0: none; none: {_default_gain_text('position_integral')})",
            "rad/s", ge=0)
        velocity_gain: float | None = parameter(
            None, "tracker feedback: the velocity error's correction of the length references "
            f"(0: none; none: {_default_gain_text('velocity_gain')})", "s", ge=0)
        identify: Literal["motion", "rest", "off"] = parameter(
            "motion", "estimate the payload (platform mass) and the cable density from the "
            "load cells and the tracker through the heavy-cable statics: at the start, at rest, "
            "and then recursively while the platform moves, the model taking the estimate "
            "('motion'; 'rest' with dynamics = 'static'), at the start only ('rest'), or "
            "keep the nominal ones ('off')")
        identify_memory: float = parameter(
            30.0, "the estimate in motion: its forgetting's time constant", "s", gt=0)
        density_prior: float = parameter(
            DENSITY_PRIOR, "the estimate at rest: the cable density's prior standard deviation "
            "relative to the nominal one (0: none, the load cells alone decide)", ge=0)
        load_cell_noise: float = parameter(
            LOAD_CELL_NOISE, "the estimate at rest: the load cells' standard deviation, the "
            "tensions' weight against the density's prior", "N", gt=0)
        substeps: int = parameter(
            0, "sub-steps of the cable model per step ('dynamic'; 0: as many as its stiffest "
            "segment needs)", ge=0, le=1000)

    @classmethod
    def resolve(cls, params: Schema, context: LoopContext) -> Schema:
        """The tracker feedback's gains left at none: on where it can act (the tracker and the
        dynamic feed-forward), off elsewhere."""
        can = params.measure == "tracker" and params.dynamics == "dynamic"
        return params.model_copy(update={
            name: (value if can else 0.0)
            for name, value in default_gains(context.cable_rho).items()
            if getattr(params, name) is None})

    @classmethod
    def check(cls, params: Schema, context: LoopContext) -> None:
        if params.dynamics == "dynamic" and params.bandwidth > 0:
            raise ValueError(
                f"bandwidth = {params.bandwidth:g} rad/s: the platform PD acts only with "
                "dynamics = 'static'; with the dynamic feed-forward the tracker corrects the "
                "reference through correction_bandwidth")
        if (params.position_gain or params.position_integral or params.velocity_gain) and (
                params.measure != "tracker" or params.dynamics != "dynamic"):
            raise ValueError("the tracker feedback (position_gain, position_integral, "
                             "velocity_gain) needs measure = 'tracker' and dynamics = 'dynamic'")
        if params.dynamics == "dynamic" and not context.cable_rho > 0:
            raise ValueError("dynamics = 'dynamic' needs heavy cables (cable density > 0); "
                             "for massless cables use dynamics = 'static'")

    def __init__(self, context: LoopContext | None = None, **parameters: Any) -> None:
        super().__init__(context, **parameters)
        self.model = self.robot  # the nominal model until the start's estimate
        self.estimate: RestEstimate | None = None
        self._start_time = 0.0
        self._plain = False
        # the measurements the model was started from (None: the nominal start)
        self._started_from: tuple[np.ndarray, np.ndarray] | None = None
        self.h = self.context.step
        self.dynamics: CableDynamics | None = None
        self._kernel: ControlStep | None = None
        self.motion: MotionEstimate | None = None
        self._every = self._count = 0
        self.quasi_static: QuasiStaticStep | None = None
        self.position: ChainPosition | None = None

    def setup(self, start_time: float) -> None:
        self.terminate()  # a model of an earlier run
        self._start_time = start_time
        # the outputs at rest until the measurements at the start arrive: the nominal model's
        self._start(np.asarray(self.context.r_start, dtype=float), None)

    def initial_outputs(self, t: float) -> None:
        """At the start, at rest: the models started from the measurements (tracker, load
        cells) once they have arrived, the outputs at rest written."""
        measured = self._measured_start()
        if measured is not None and not (self._started_from is not None and all(
                np.array_equal(a, b) for a, b in zip(measured, self._started_from, strict=True))):
            self._start(*measured)
        return None

    def _measured_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The start pose (the tracker's, or the surveyed start without it) and the load
        cells' tensions; None before the plant's outputs have reached the inputs."""
        X = (self.input("X") if self.params.measure == "tracker"
             else np.asarray(self.context.r_start, dtype=float))
        T = self.input("T_meas")
        if not (np.all(T > 0) and np.all(np.isfinite(T)) and np.any(X != 0)):
            return None
        return X.copy(), T.copy()

    def _start(self, start: np.ndarray, T_meas: np.ndarray | None) -> None:
        """The controller's model (the nominal robot, its payload and cable density estimated
        from the load cells at rest when ``identify = 'rest'``), its statics and cable model
        started at ``start``, the outputs at rest written."""
        p = self.params
        self.estimate = None
        model = self.robot
        if p.identify != "off" and T_meas is not None and model.cable_rho > 0:
            self.estimate = identify_at_rest(model, start, T_meas, max(p.nodes, 1),
                                             density_prior=p.density_prior,
                                             tension_noise=p.load_cell_noise)
            # a model that cannot explain the load cells keeps its nominal payload and cable
            if self.estimate.trusted(T_meas):
                model = self.estimate.robot(model)
        self.model = model = model.replace(start=start)
        self.statics = CableStatics(model, n_nodes=p.nodes)
        reflected = model.motor_A + model.lever ** 2 * model.mass / 4
        self.Kp_w = reflected * p.servo_bandwidth ** 2
        self.Kd_w = 2.0 * reflected * p.servo_bandwidth + p.winch_damping
        _, lam, _ = self.statics.interval(start)
        if self.estimate is not None:  # the measured internal tension
            lam = self.estimate.lam
        first = self.statics.solve(start, lam=lam)
        self.L0_start = first.L0
        self._moving_mass = p.cable_inertia * first.L0.sum()  # kg per kg/m of density
        self._mass = model.mass + self._moving_mass * model.cable_rho
        # the step is the kernel's call alone (no winch estimate; the tracker feedback is in it)
        self._plain = p.dynamics == "dynamic" and p.measure == "tracker"
        self.position = (ChainPosition(self.statics, first.L0, model.lever, start)
                         if p.measure == "winch" else None)
        self.quasi_static = (QuasiStaticStep(model, self.statics, first, lam, p, self._mass,
                                             self.Kp_w, self.Kd_w, self.position)
                             if p.dynamics == "static" else None)
        if p.dynamics == "dynamic":
            self.terminate()
            self.dynamics = CableDynamics(model, max(p.nodes, 1), p.substeps or None)
            self.dynamics.start(self._start_time)
            ins, outs = self.input_values, self.output_values
            self._kernel = ControlStep(
                self.dynamics, self.statics, ins, outs,
                {stem: self.input_slice(stem).start for stem in self.inputs},
                {stem: self.output_slice(stem).start for stem in self.outputs},
                mass=self._mass, tension_rate=p.tension_rate, Kp_w=self.Kp_w,
                Kd_w=self.Kd_w, velocity_jump=VELOCITY_JUMP,
                # the winch estimate has no correction (it is no measurement of X_d's error)
                correction_bandwidth=(p.correction_bandwidth if p.measure == "tracker"
                                      else 0.0),
                # the model's internal tension is measured against its own start
                target_offset=self.dynamics.end_tensions() - first.T_platform,
                lam=lam, T_platform=first.T_platform,
                null_direction=first.null_direction,
                feedback=(p.position_gain, p.position_integral, p.velocity_gain))
        self.motion = None
        if p.identify == "motion" and p.dynamics == "dynamic" and T_meas is not None:
            trusted = self.estimate is not None and self.estimate.trusted(T_meas)
            self.motion = MotionEstimate(
                model, self.robot, max(p.nodes, 1), self.estimate if trusted else None,
                memory=p.identify_memory, tension_noise=p.load_cell_noise,
                # density_prior 0 (the tensions alone): a floor of 100 % keeps the estimate
                # from winding up where the motion does not excite the density
                density_prior=p.density_prior or 1.0, moving_mass=self._moving_mass)
        self._every = max(1, round(IDENTIFY_PERIOD / self.h))
        self._count = 0
        # at rest before the first step: the model's holding torques (any other torque at
        # t = 0 would start the all but undamped cables swinging)
        self.write({"X_est": start, "T_cmd": first.T_pulley, "tau": first.tau_hold,
                    "T_null": first.null_direction, "T_model": first.T_pulley,
                    "m_hat": model.mass, "rho_hat": model.cable_rho})
        self._started_from = None if T_meas is None else (start, T_meas)

    def _identify(self, dt: float) -> None:
        """The estimate in motion takes the load cells (the reference moving), and the model
        moves toward it at no more than :data:`RETUNE_RATE`: the kernel's d'Alembert mass, the
        statics (the internal tension's regulation) and the cable model."""
        V_d = self.input("V_d")
        if float(V_d @ V_d) < MOVING * MOVING:
            return
        motion, kernel = self.motion, self._kernel
        T_model = self.output_values[self.output_slice("T_model")]
        if not motion.update(self.input("X_d"), self.input("A_d"), kernel.lam,
                             self.input("T_meas"), T_model, dt):
            return
        nominal = self.robot
        step = RETUNE_RATE * dt
        now = np.array([self.model.mass, self.model.cable_rho])
        lo, hi = (np.array([m * nominal.mass, r * nominal.cable_rho])
                  for m, r in zip(MASS_RANGE, DENSITY_RANGE, strict=True))
        target = np.clip(motion.theta, lo, hi)
        new = np.clip(target, now * (1 - step), now * (1 + step))
        if np.array_equal(new, now):
            return
        self._retune(float(new[0]), float(new[1]))

    def _retune(self, mass: float, rho: float) -> None:
        """The model with this payload and density from now on."""
        self.model = self.model.replace(mass=mass, cable_rho=rho)
        self.statics.retune(mass, rho)
        self.dynamics.retune(mass, rho)
        self.motion.retune(mass, rho)
        self._mass = mass + self._moving_mass * rho
        self._kernel.mass = self._mass
        self.write({"m_hat": mass, "rho_hat": rho})

    def step(self, t: float, h: float) -> dict[str, np.ndarray] | None:
        if self.motion is not None:
            self._count += 1
            if self._count >= self._every:
                self._count = 0
                self._identify(self._every * h)
        if self._plain and self._started_from is not None:  # the hot path: one call
            if not self._kernel.step(h):
                self._refuse_jump()
            return None
        if self._started_from is None:  # a loop without an initialization exchange
            measured = self._measured_start()
            if measured is not None:
                self._start(*measured)
        if self._kernel is not None:
            return self._dynamic_step(h)
        return self.quasi_static.step(
            {name: self.input(name) for name in ("X_d", "V_d", "A_d", "X", "V", "phi",
                                                 "omega")}, h)

    def _dynamic_step(self, h: float) -> None:
        """The whole dynamic step in one kernel call (:class:`ControlStep`): the regulated
        tensions at the reference, the cable model moved along it over this step, its motor
        angles and speeds the servo's references, its torques the feed-forward and its drum
        load the commanded tension; the outputs written in place."""
        kernel = self._kernel
        X = None
        if self.position is not None:  # the estimate is warm-started at lambda now
            X = self.position.estimate(self.input("phi"), -self._mass * self.input("A_d"),
                                       kernel.lam)
        if not kernel.step(h):
            self._refuse_jump()
        if X is not None:
            self.output_values[self.output_slice("X_est")] = X
        return None

    def _refuse_jump(self) -> None:
        """A velocity jump asks the cables for an infinite force: the run stops, saying so."""
        raise ValueError(
            f"the reference's velocity jumps by {float(np.linalg.norm(self._kernel.jump)):.3g} "
            "m/s at this step: the dynamic feed-forward needs a path planned with its "
            "acceleration (a transition planner, e.g. quintic), or use dynamics = 'static' or "
            "the paper's controller")

    def terminate(self) -> None:
        if self.dynamics is not None:
            self._kernel = None
            self.dynamics.close()
            self.dynamics = None

    def save(self) -> object:
        # the estimate in motion adapts slowly: a linearization holds it (and the model's
        # payload and density) as they are
        motion = None if self.motion is None else FrozenState((
            self.motion.save(), (self.model.mass, self.model.cable_rho, self._count)))
        return (None if self.quasi_static is None else self.quasi_static.save(),
                None if self.position is None else self.position.X.copy(),
                None if self._kernel is None else self._kernel.save(), motion)

    def restore(self, state: object) -> None:
        quasi_static, X, kernel, motion = state  # type: ignore[misc]
        if self._kernel is not None:
            self._kernel.restore(kernel)
        if self.quasi_static is not None:
            self.quasi_static.restore(quasi_static)
        if self.position is not None:
            self.position.X = np.array(X)
        if motion is not None and self.motion is not None:
            estimate, (mass, rho, count) = motion.value
            self._retune(float(mass), float(rho))
            self.motion.restore(estimate)
            self._count = int(count)
