"""The heavy cables' inverse dynamics along a moving reference, through the plant FMU's own
equations: which cable lengths and drive torques make the platform follow a path while the
cables swing.

Quasi-static chains (:mod:`cosim.robot.cable_statics`) give the lengths a path needs when the
cables are at rest in every pose. Long heavy cables are not: their first transverse modes sit at
2-5 rad/s and are all but undamped (the plant's segment damping acts along the segments only),
so every edge of a path leaves them swinging, and a winch that pays out the quasi-static length
lets that swing move the platform (with Table 1's cables tens of cm). Here an instance of the
plant FMU itself, with the controller's nominal parameters, is the controller's model of its
cables: its platform is *prescribed* to move along the reference, its interior nodes move freely
under their own dynamics, and at every sub-step each cable's unstretched length is chosen so
that the cables pull the prescribed platform with exactly the force its motion needs. What comes
out is a dynamic feed-forward: lengths (motor angles) with their rates, the torques that reel
them (load from the FMU's own generalized forces plus the nominal drive inertia and friction),
and the cable load on each drum. The model is causal (it needs only the reference's present
position, velocity and acceleration), so it runs inside a controller step by step.

How the lengths are found, per cable i and sub-step (the FMU's model, ``model.c``: N interior
nodes, N+1 segments of rest length l_s = L0/(N+1), each a Kelvin-Voigt spring
f = EA (len - l_s)/l_s + c (len_dot - l_s_dot), the platform end carrying half a node):

1. the platform-end segments' directions u_i (from the last node to the platform) and the
   platform's force balance sum_i f_i u_i = -(m + sum rho l_s/2)(a + g e_z) - m_dot v give the
   four end-segment tensions up to the null direction n of [u_1..u_4]; the component along n is
   the target's (the quasi-static tensions at the regulated internal tension);
2. each segment law is inverted for l_s (implicit in l_s_dot over the sub-step: a quadratic);
3. the FMU's derivatives at that state move the interior nodes (semi-implicit Euler: the swing
   modes are undamped, and a symplectic step neither damps nor excites them) and give the
   drive's load (d omega/dt at zero torque).

The platform acceleration the FMU returns for the chosen lengths is the check of steps 1-2: it
equals the reference's to round-off (``residual``).

The whole step runs in C (``fmus/dynamics/cable_dynamics.c``, built with ``model.c`` into
``libcabledynamics`` by :func:`fmus.dynamics_library`): the model is the FMU's own ``ModelData``
with its parameters set by value reference from the variable table, started by
``model_initialize`` and evaluated by ``model_outputs`` (the right-hand side and the tensions)
at every sub-step; one call per controller step, not the fmpy and ctypes round trips per
sub-step that the FMU's Model Exchange interface would take.
"""

from __future__ import annotations

import ctypes
import os
import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from cosim.errors import RobotError
from cosim.robot.cable_statics import statics_struct_sizes
from fmus import dynamics_library
from fmus.table import load_table

if TYPE_CHECKING:
    from cosim.robot.cable_statics import CableStatics
    from cosim.robot.camera_robot import CameraRobot

__all__ = ["CableDynamics", "CableDynamicsError", "ControlStep", "DynamicsStep"]

NC = 4
ABI_VERSION = 4
CD_VELOCITY_JUMP = 4
_FIELDS = ("phi", "omega", "phi_ddot", "tau", "load", "T_pulley")
_STEP_DOUBLES = 4 * len(_FIELDS) + 2  # cd_step: the per-cable fields, residual, substeps


_D3, _D4 = ctypes.c_double * 3, ctypes.c_double * NC
_INPUTS = ("X_d", "V_d", "A_d", "X", "V", "phi", "omega")
_FEEDBACK = ("feedback_gain", "feedback_rate", "feedback_velocity")
_OUTPUTS = ("tau", "T_cmd", "X_est", "T_null", "T_model")
# cd_control's state, from lam to null_direction (a rollback saves and restores it)
_STATE = (("lam", 1), ("V_prev", 3), ("A_prev", 3), ("correction", 3), ("integral", 3),
          ("T_platform", NC), ("null_direction", NC))


class _Control(ctypes.Structure):
    """cd_control of cable_dynamics.h."""

    _fields_ = [*((name, ctypes.c_void_p) for name in ("robot", "warm", "interval",
                                                         "solution", "inputs", "outputs")),
                *((f"at_{name}", ctypes.c_int) for name in _INPUTS + _OUTPUTS),
                ("substeps", ctypes.c_int),
                *((name, ctypes.c_double) for name in ("mass", "tension_rate", "velocity_jump",
                                                       "correction_bandwidth")),
                ("Kp_w", _D4), ("Kd_w", _D4),
                *((name, ctypes.c_double) for name in _FEEDBACK),
                ("target_offset", _D4),
                *((name, ctypes.c_double if n == 1 else (_D3 if n == 3 else _D4))
                  for name, n in _STATE),
                ("jump", _D3)]


_N_STATE = sum(n for _, n in _STATE)


class CableDynamicsError(RobotError, RuntimeError):
    """The cable model failed (bad parameters, an impossible start or a diverging step); the
    message says why."""


@cache
def _library() -> ctypes.CDLL:
    """The built kernel with its argument types declared and its ABI checked
    (``$CABLECAM_DYNAMICS_LIBRARY`` names another build, e.g. a sanitized one)."""
    lib = ctypes.CDLL(os.environ.get("CABLECAM_DYNAMICS_LIBRARY") or str(dynamics_library()))
    p, d, i = ctypes.c_void_p, ctypes.c_double, ctypes.c_int
    size = ctypes.c_size_t
    sigs = {"cd_abi_version": (i, []), "cd_step_size": (size, []), "cd_new": (p, []),
            "cd_free": (None, [p]), "cd_message": (ctypes.c_char_p, [p]),
            "cd_set_real": (i, [p, ctypes.c_uint, d]),
            "cd_set_integer": (i, [p, ctypes.c_uint, i]), "cd_start": (i, [p, d, p]),
            "cd_retune": (i, [p, ctypes.c_uint, d]),
            "cd_end_tensions": (i, [p, p]), "cd_motors": (i, [p, p, p]),
            "cd_advance": (i, [p, p, d, i, p]), "cd_state_size": (size, [p]),
            "cd_save": (i, [p, p, size]), "cd_restore": (i, [p, p, size]),
            "cd_control_size": (size, []), "cd_statics_sizeof": (size, [i]),
            "cd_control_step": (i, [p, p, d])}
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    # the controller step hands the kernel libcablestatics' structs: the layouts must agree
    statics = tuple(lib.cd_statics_sizeof(k) for k in range(4))
    if (lib.cd_abi_version() != ABI_VERSION or lib.cd_step_size() != 8 * _STEP_DOUBLES
            or lib.cd_control_size() != ctypes.sizeof(_Control)
            or statics != statics_struct_sizes()):
        raise ImportError(f"libcabledynamics ABI {lib.cd_abi_version()} != {ABI_VERSION} of "
                          f"{__name__} (or its structs' sizes differ): rebuild with "
                          "fmus.dynamics_library(rebuild=True)")
    return lib


@dataclass(frozen=True, eq=False)
class DynamicsStep:
    """The feed-forward over one controller step (arrays per cable, (4,))."""

    phi: np.ndarray
    """motor angles at the end of the step (rad)"""
    omega: np.ndarray
    """motor speeds at the end of the step (rad/s)"""
    phi_ddot: np.ndarray
    """mean motor acceleration over the step (rad/s^2)"""
    tau: np.ndarray
    """drive torques that give that motion on the nominal drive (N m)"""
    load: np.ndarray
    """the cables' mean load on each drum, as a pulley tension: tau = A phi_ddot + C omega +
    (r_w/n) load (N)"""
    T_pulley: np.ndarray
    """the model's pulley-end tensions, mean over the step (N)"""
    residual: float
    """largest platform-acceleration mismatch of the FMU for the chosen lengths (m/s^2)"""


class CableDynamics:
    """The nominal robot's cables driven by a prescribed platform path (see the module
    docstring).

    Parameters
    ----------
    robot : CameraRobot
        The nominal robot (its parameters go to the model by their FMU names).
    n_nodes : int
        Interior nodes per cable of the model (>= 1: without nodes a cable has no dynamics).
    substeps : int, optional
        Sub-steps per controller step; None: as many as the stiffest segment needs, each at
        most ``1 / omega_max`` with omega_max = 2 sqrt(EA / rho) / l_s the highest axial
        frequency of a chain of l_s segments (the semi-implicit Euler step is stable below
        2 / omega_max; the 3 mm rope's 2 m segments need two per millisecond).
    """

    def __init__(self, robot: CameraRobot, n_nodes: int = 10,
                 substeps: int | None = None) -> None:
        if n_nodes < 1:
            raise ValueError(f"n_nodes = {n_nodes}: the cable dynamics need at least one node")
        if not robot.cable_rho > 0:
            raise ValueError(f"cable density {robot.cable_rho} kg/m: the cable dynamics need "
                             "heavy cables (for massless ones the statics are exact)")
        if substeps is not None and substeps < 1:
            raise ValueError(f"substeps = {substeps} must be at least 1")
        self.robot, self.n, self.substeps = robot, int(n_nodes), substeps
        self.segments = self.n + 1
        self.lever = robot.lever
        lib = self._lib = _library()
        handle = lib.cd_new()
        if not handle:
            raise MemoryError("no memory for the cable model")
        self._k = handle
        self._finalizer = weakref.finalize(self, lib.cd_free, handle)
        variables = load_table().by_name()
        self._retunable = tuple(variables[name].vr for name in ("platform.m", "cable.rho"))
        for name, value in {**robot.fmu_parameters(), "N_nodes": self.n}.items():
            v = variables[name]
            if v.type == "Integer":
                status = lib.cd_set_integer(handle, v.vr, int(value))
            else:
                status = lib.cd_set_real(handle, v.vr, float(value))
            if status:
                raise ValueError(f"cable model: {self._message()}")
        # the step's buffers, allocated once: in = X, V, A, target; out = cd_step
        self._in = np.zeros(13)
        self._out = np.zeros(_STEP_DOUBLES)
        self._in_ptr, self._out_ptr = self._in.ctypes.data, self._out.ctypes.data
        self._advance = lib.cd_advance
        self._steps = substeps or 0
        self.L0_start = np.zeros(NC)

    def _message(self) -> str:
        return self._lib.cd_message(self._k).decode()

    def retune(self, mass: float, cable_rho: float) -> None:
        """A new platform mass (kg) and cable density (kg/m) for the running model (an
        estimate taken; the state stays as it is). ValueError when the model refuses one."""
        for vr, value in zip(self._retunable, (mass, cable_rho), strict=True):
            if self._lib.cd_retune(self._k, vr, float(value)):
                raise ValueError(f"cable model: {self._message()}")
        self.robot = self.robot.replace(mass=float(mass), cable_rho=float(cable_rho))

    def _check(self, status: int) -> None:
        if status:
            raise CableDynamicsError(f"cable model: {self._message()}")

    def start(self, time: float = 0.0) -> np.ndarray:
        """Initialize the model at the robot's start (the FMU's own equilibrium, at its
        ``tension_split``); returns the unstretched lengths at motor angle 0 (m)."""
        self._check(self._lib.cd_start(self._k, float(time), self.L0_start.ctypes.data))
        return self.L0_start.copy()

    def _motors(self) -> tuple[np.ndarray, np.ndarray]:
        phi, omega = np.zeros(NC), np.zeros(NC)
        self._lib.cd_motors(self._k, phi.ctypes.data, omega.ctypes.data)
        return phi, omega

    @property
    def phi(self) -> np.ndarray:
        """The model's motor angles now (rad)."""
        return self._motors()[0]

    @property
    def omega(self) -> np.ndarray:
        """The model's motor speeds now (rad/s)."""
        return self._motors()[1]

    def end_tensions(self) -> np.ndarray:
        """The platform-end segments' tensions of the model now (N): what :meth:`advance`'s
        ``target`` is measured in."""
        out = np.zeros(NC)
        self._check(self._lib.cd_end_tensions(self._k, out.ctypes.data))
        return out

    @property
    def lengths(self) -> np.ndarray:
        """The model's unstretched lengths now (m)."""
        return self.L0_start - self.lever * self.phi

    def advance(self, X: np.ndarray, V: np.ndarray, A: np.ndarray, target: np.ndarray,
                h: float) -> DynamicsStep:
        """Move the model over one controller step of length ``h`` with its platform on the
        reference (position ``X``, velocity ``V`` and acceleration ``A`` at the step's start,
        extrapolated at constant acceleration), the end-segment tensions' null-direction
        component taken from ``target`` (4,) (N). On failure (:class:`CableDynamicsError`)
        the model stays where it was."""
        buf = self._in
        buf[0:3], buf[3:6], buf[6:9], buf[9:13] = X, V, A, target
        if self._advance(self._k, self._in_ptr, h, self._steps, self._out_ptr):
            raise CableDynamicsError(f"cable model: {self._message()}")
        d = self._out.copy()  # one copy; the fields are views of it
        step = object.__new__(DynamicsStep)  # frozen: fill its __dict__ (no __setattr__)
        step.__dict__.update(phi=d[0:4], omega=d[4:8], phi_ddot=d[8:12], tau=d[12:16],
                             load=d[16:20], T_pulley=d[20:24], residual=float(d[24]))
        return step

    def save(self) -> np.ndarray:
        """The model's state (for a rollback)."""
        state = np.empty(self._lib.cd_state_size(self._k))
        self._check(self._lib.cd_save(self._k, state.ctypes.data, state.size))
        return state

    def restore(self, state: np.ndarray) -> None:
        """Back to a state from :meth:`save`."""
        x = np.ascontiguousarray(state, dtype=float)
        if x.ndim != 1 or x.size != self._lib.cd_state_size(self._k):
            raise ValueError(f"a cable-model state has {self._lib.cd_state_size(self._k)} "
                             f"values, got shape {x.shape}")
        self._check(self._lib.cd_restore(self._k, x.ctypes.data, x.size))

    def close(self) -> None:
        """Free the model (idempotent)."""
        self._finalizer()


class ControlStep:
    """The heavy-cable controller's whole dynamic step in one library call
    (``cd_control_step``): the reference's velocity-jump check, the regulated internal tension
    (the statics' :meth:`~cosim.robot.cable_statics.CableStatics.regulate` path, on the branch
    it follows; where nothing is feasible the last tensions are held), the model's
    :meth:`CableDynamics.advance` along the reference (corrected by the tracker at
    ``correction_bandwidth``) with the end tensions' null component from those statics plus
    ``target_offset``, and the winch servos toward the model's motor angles and speeds:
    ``tau = model torque + Kp_w (phi_model - phi) + Kd_w (omega_model - omega)``. It reads the
    element's ``inputs`` and writes its ``outputs`` (tau, T_cmd = the model's drum load, X_est
    = X, T_null, T_model = the model's pulley tensions) in place.

    Parameters
    ----------
    model : CableDynamics
        The started cable model.
    statics : CableStatics
        The controller's statics, warm at the start pose (their structs go to the kernel).
    inputs, outputs : numpy.ndarray
        The element's live input and output arrays (float64, contiguous, never reallocated:
        the kernel keeps their addresses).
    inputs_at, outputs_at : Mapping[str, int]
        Where each signal starts in them (X_d, V_d, A_d, X, V, phi, omega; tau, T_cmd, X_est,
        T_null, T_model).
    settings : float
        ``mass`` (kg, of the d'Alembert force -m A_d), ``tension_rate`` (N/s), ``Kp_w``,
        ``Kd_w`` (per winch or one for all), ``velocity_jump`` (m/s),
        ``correction_bandwidth`` (rad/s) and ``target_offset`` (4,) (N).
    lam, T_platform, null_direction
        The start's internal tension and its tensions (held until the first feasible step).
    feedback : (float, float, float)
        The tracker feedback's Kp, Ki (1/s) and Kv (s) (:mod:`cosim.control.tracker_feedback`;
        zeros: none): the servos' angle references move by -J dx / lever with
        dx = Kp e + Ki int(e) + Kv e_v (e = X_d - X, e_v = V_d - V, J = dL/dX at X_d), their
        speed references by -J (Kp e_v + Ki e) / lever.
    """

    def __init__(self, model: CableDynamics, statics: CableStatics, inputs: np.ndarray,
                 outputs: np.ndarray, inputs_at: Mapping[str, int],
                 outputs_at: Mapping[str, int], *, mass: float, tension_rate: float,
                 Kp_w: float | np.ndarray, Kd_w: float | np.ndarray, velocity_jump: float,
                 correction_bandwidth: float,
                 target_offset: np.ndarray, lam: float, T_platform: np.ndarray,
                 null_direction: np.ndarray,
                 feedback: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        for name, values in (("inputs", inputs), ("outputs", outputs)):
            if (values.dtype != np.float64 or values.ndim != 1
                    or not values.flags.c_contiguous):
                raise ValueError(f"{name} must be a contiguous float64 vector")
        for names, at, values, what in ((_INPUTS, inputs_at, inputs, "input"),
                                        (_OUTPUTS, outputs_at, outputs, "output")):
            for name in names:
                size = 3 if name in ("X_d", "V_d", "A_d", "X", "V", "X_est") else NC
                if not 0 <= at[name] <= values.size - size:
                    raise ValueError(f"{what} {name} at {at[name]} lies outside the "
                                     f"{values.size} values")
        self.model, self.statics = model, statics
        self._inputs, self._outputs = inputs, outputs  # kept alive: the kernel has them
        c = self._c = _Control()
        c.robot, c.warm, c.interval, c.solution = statics.struct_addresses()
        c.inputs, c.outputs = inputs.ctypes.data, outputs.ctypes.data
        for name in _INPUTS:
            setattr(c, f"at_{name}", int(inputs_at[name]))
        for name in _OUTPUTS:
            setattr(c, f"at_{name}", int(outputs_at[name]))
        c.substeps = model.substeps or 0
        c.mass, c.tension_rate = float(mass), float(tension_rate)
        c.velocity_jump, c.correction_bandwidth = velocity_jump, correction_bandwidth
        for name, value in zip(_FEEDBACK, feedback, strict=True):
            setattr(c, name, float(value))
        for name, value in (("Kp_w", Kp_w), ("Kd_w", Kd_w), ("target_offset", target_offset)):
            getattr(c, name)[:] = np.broadcast_to(np.asarray(value, dtype=float), (NC,)).tolist()
        c.lam = lam
        c.T_platform[:] = np.asarray(T_platform, dtype=float).tolist()
        c.null_direction[:] = np.asarray(null_direction, dtype=float).tolist()
        # the state's doubles, contiguous in the struct from lam on
        self._state = np.frombuffer(c, dtype=float, count=_N_STATE,
                                    offset=_Control.lam.offset)
        self._step, self._args = model._lib.cd_control_step, (model._k, ctypes.byref(c))

    @property
    def lam(self) -> float:
        """The internal tension now (N)."""
        return self._c.lam

    @property
    def mass(self) -> float:
        """The mass of the d'Alembert force -m A_d (kg; settable: an estimate taken)."""
        return self._c.mass

    @mass.setter
    def mass(self, value: float) -> None:
        self._c.mass = float(value)

    @property
    def jump(self) -> np.ndarray:
        """The velocity jump of the last refused step (m/s)."""
        return np.array(self._c.jump)

    def step(self, h: float) -> bool:
        """One controller step of length ``h`` (s); False (nothing changed, :attr:`jump`
        says by how much) when the reference's velocity jumps. A failing cable model raises
        :class:`CableDynamicsError` (its state and this one stay as they were)."""
        status = self._step(*self._args, h)
        if status == CD_VELOCITY_JUMP:
            return False
        if status:
            raise CableDynamicsError(f"cable model: {self.model._message()}")
        return True

    def save(self) -> np.ndarray:
        """This step's state and the model's (for a rollback). The statics' warm start is no
        state (a start for Newton's method, not saved: the sampled-loop linearization perturbs
        every saved value), so a repeated step lands within the solver's tolerance of the
        first (measured: outputs within 1e-7 relative after 20 steps)."""
        return np.concatenate([self._state, self.model.save()])

    def restore(self, state: np.ndarray) -> None:
        """Back to a state from :meth:`save`."""
        x = np.asarray(state, dtype=float).ravel()
        if x.size <= _N_STATE:
            raise ValueError(f"a controller-step state has more than {_N_STATE} values, got "
                             f"{x.size}")
        self.model.restore(x[_N_STATE:])
        self._state[:] = x[:_N_STATE]
