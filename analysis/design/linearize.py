"""Linearization of the plant FMU about its initial static equilibrium (Model Exchange).

The plant is initialized at ``platform.r_start`` (heavy-cable statics), held there by its
holding torques, and its right-hand side ``dx/dt = f(x, u)`` is differentiated by central
differences through ``fmi2SetContinuousStates`` / ``fmi2GetDerivatives``. Inputs ``u`` are the
four motor torques, outputs ``y`` the four motor speeds.

Only the *active* states are kept: the energy integrals (``energy.*``, which never feed back)
and the node slots beyond ``N_nodes`` (constant) are dropped.
"""

from __future__ import annotations

import ctypes
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model

from fmus import plant_fmu

__all__ = ["LinearPlant", "linearize_plant", "signal_name"]

INPUTS = [f"motor[{i}].tau" for i in range(1, 5)]
OUTPUTS = [f"motor[{i}].omega" for i in range(1, 5)]
HOLD = [f"motor[{i}].tau_hold" for i in range(1, 5)]
_NODE = re.compile(r"^cable\[\d+\]\.node\[(\d+)\]\.")


@dataclass
class LinearPlant:
    """Linear model ``dx = A dx + B du``, ``dy = C dx + D du`` about an equilibrium.

    Attributes
    ----------
    A, B, C, D : ndarray
        State-space matrices over the active states (``n x n``, ``n x 4``, ``4 x n``, ``4 x 4``).
    state_names : list of str
        FMU names of the active states, in the order of ``A``.
    input_names : list of str
        ``motor[i].tau`` (N m).
    output_names : list of str
        ``motor[i].omega`` (rad/s).
    x0 : ndarray
        Equilibrium state (active states).
    u0 : ndarray
        Holding torques (N m), the input at the equilibrium.
    dx0 : ndarray
        Derivatives at ``(x0, u0)`` (the equilibrium residual; ideally 0).
    parameters : dict
        FMU parameters that were set (others are the FMU's defaults).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: list[str]
    input_names: list[str]
    output_names: list[str]
    x0: np.ndarray
    u0: np.ndarray
    dx0: np.ndarray
    parameters: dict = field(default_factory=dict)

    def ss(self) -> control.StateSpace:
        """The MIMO model as a named ``control.StateSpace`` (deviations from ``x0``, ``u0``).

        python-control forbids ``.`` in signal names: they appear as :func:`signal_name` gives
        them (``motor[1].tau`` -> ``motor[1]_tau``).
        """
        return control.ss(self.A, self.B, self.C, self.D,
                          inputs=[signal_name(n) for n in self.input_names],
                          outputs=[signal_name(n) for n in self.output_names],
                          states=[signal_name(n) for n in self.state_names])

    def siso(self, i: int, tf: bool = False,
             tol: float | None = None) -> control.StateSpace | control.TransferFunction:
        """Torque of motor ``i`` to speed of motor ``i`` (``i`` = 1..4), in rad/s per N m.

        Parameters
        ----------
        i : int
            Motor index, 1..4.
        tf : bool
            Return a ``control.TransferFunction`` (``control.minreal`` then ``control.ss2tf``)
            instead of the full-order ``StateSpace`` (default, the reliable form). Only for small
            models (``N_nodes`` 0 or 1): with nodes the order is in the hundreds and the
            polynomial coefficients overflow.
        tol : float, optional
            ``minreal`` tolerance (default ``1e-12 * max|eig(A)|``). Larger values are unsafe:
            many cable modes are barely damped, so a weakly controllable mode still has a
            resonance peak; at ``1e-9 * max|eig|`` minreal drops such a pair and the frequency
            response is off by 20 % near 9 rad/s (rho = 0.0456 kg/m, 10 nodes).
        """
        if not 1 <= i <= len(self.input_names):
            raise ValueError(f"motor index {i} outside 1..{len(self.input_names)}")
        j = i - 1
        sys = control.ss(self.A, self.B[:, j:i], self.C[j:i, :], self.D[j:i, j:i],
                         inputs=[signal_name(self.input_names[j])],
                         outputs=[signal_name(self.output_names[j])])
        if not tf:
            return sys
        if tol is None:
            tol = 1e-12 * float(np.abs(self.poles()).max())
        return control.ss2tf(control.minreal(sys, tol=tol, verbose=False))

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (rad/s), sorted by real part, largest first."""
        eig = np.linalg.eigvals(self.A)
        return eig[np.argsort(-eig.real)]


def signal_name(name: str) -> str:
    """An FMU variable name as a python-control signal name (``.`` is reserved there)."""
    return name.replace(".", "_")


def _pointer(a: np.ndarray) -> ctypes._Pointer:
    """``a``'s buffer as the ``fmi2Real*`` fmpy's raw state functions take."""
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _active(name: str, n_nodes: int) -> bool:
    """State ``name`` is part of the dynamics with ``n_nodes`` nodes per cable."""
    if name.startswith("energy."):
        return False
    node = _NODE.match(name)
    return node is None or int(node.group(1)) <= n_nodes


def linearize_plant(parameters: dict | None = None, max_nodes: int = 10, n_nodes: int = 10,
                    rel_step: float = 1e-6, fmu: Path | None = None) -> LinearPlant:
    """Linearize the plant FMU about its initial static equilibrium at ``platform.r_start``.

    Parameters
    ----------
    parameters : dict, optional
        FMU start values by name (``N_nodes`` here is overridden by ``n_nodes``).
    max_nodes : int
        Node slots of the FMU build (``fmus.plant_fmu(max_nodes)``); ignored if ``fmu`` is given.
    n_nodes : int
        Active nodes per cable (the ``N_nodes`` parameter), at most ``max_nodes``.
    rel_step : float
        Central-difference step, relative to ``max(|x|, nominal)`` per state (and
        ``max(|u|, 1)`` per input).
    fmu : Path, optional
        A CablePlatform FMU to use instead of the ``max_nodes`` build.

    Returns
    -------
    LinearPlant
        ``A = df/dx``, ``B = df/du`` over the active states, ``C`` selecting the motor speeds,
        ``D = 0``.

    Raises
    ------
    ValueError
        ``n_nodes`` beyond ``max_nodes``, or an unknown parameter name.
    RuntimeError
        The FMU fails (the fmpy exception is chained).
    """
    if fmu is None and not 0 <= n_nodes <= max_nodes:
        raise ValueError(f"n_nodes = {n_nodes} outside 0..max_nodes = {max_nodes}")
    path = Path(fmu) if fmu is not None else plant_fmu(max_nodes=max_nodes)
    params = {**(parameters or {}), "N_nodes": int(n_nodes)}
    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    unknown = sorted(set(params) - set(variables))
    if unknown:
        raise ValueError(f"unknown FMU variables: {unknown}")
    vr = {name: variables[name].valueReference for name in [*INPUTS, *OUTPUTS, *HOLD]}
    # the FMI state vector is in ModelStructure/Derivatives order
    states = [d.variable.derivative for d in md.derivatives]
    all_names = [s.name for s in states]
    slots = max((int(m.group(1)) for m in map(_NODE.match, all_names) if m), default=0)
    if not 0 <= n_nodes <= slots:
        raise ValueError(f"n_nodes = {n_nodes} outside 0..{slots} (node slots of {path.name})")
    keep = np.array([_active(n, n_nodes) for n in all_names])
    nx = len(states)

    unzipped = extract(str(path))
    model: FMU2Model | None = None
    instantiated = False
    try:
        model = FMU2Model(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier=md.modelExchange.modelIdentifier,
                          instanceName="linearize")
        model.instantiate()
        instantiated = True
        model.setupExperiment(startTime=0.0)
        for name, value in params.items():
            v = variables[name]
            if v.type == "Integer":
                model.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                model.setBoolean([v.valueReference], [bool(value)])
            else:
                model.setReal([v.valueReference], [float(value)])
        model.enterInitializationMode()
        model.exitInitializationMode()
        model.enterContinuousTimeMode()

        u0 = np.array(model.getReal([vr[n] for n in HOLD]))
        u_vr = [vr[n] for n in INPUTS]
        model.setReal(u_vr, u0.tolist())  # holding torques: (x0, u0) is an equilibrium
        x, dx, nominal = np.zeros(nx), np.zeros(nx), np.zeros(nx)
        px, pdx = _pointer(x), _pointer(dx)
        model.getContinuousStates(px, nx)
        model.getNominalsOfContinuousStates(_pointer(nominal), nx)
        x0 = x.copy()

        def f(xs: np.ndarray, u: np.ndarray) -> np.ndarray:
            x[:] = xs
            model.setContinuousStates(px, nx)
            model.setReal(u_vr, u.tolist())
            model.getDerivatives(pdx, nx)
            return dx.copy()

        dx0 = f(x0, u0)
        idx = np.flatnonzero(keep)
        A = np.empty((idx.size, idx.size))
        for col, n in enumerate(idx):
            h = rel_step * (max(abs(x0[n]), abs(nominal[n])) or 1.0)
            xp, xm = x0.copy(), x0.copy()
            xp[n] += h
            xm[n] -= h
            A[:, col] = (f(xp, u0) - f(xm, u0))[idx] / (2 * h)
        B = np.empty((idx.size, len(INPUTS)))
        for col in range(len(INPUTS)):
            h = rel_step * max(abs(u0[col]), 1.0)
            up, um = u0.copy(), u0.copy()
            up[col] += h
            um[col] -= h
            B[:, col] = (f(x0, up) - f(x0, um))[idx] / (2 * h)
    except Exception as exc:
        raise RuntimeError(f"linearizing {path.name} failed: {exc}") from exc
    finally:
        if instantiated:
            try:
                model.terminate()
            except Exception:  # an FMU in error may refuse terminate; free it anyway
                pass
            model.freeInstance()  # also unloads the library
        elif model is not None:
            model.freeLibrary()
        shutil.rmtree(unzipped, ignore_errors=True)

    state_names = [all_names[n] for n in idx]
    C = np.zeros((len(OUTPUTS), idx.size))
    for row, name in enumerate(OUTPUTS):
        C[row, state_names.index(name)] = 1.0
    return LinearPlant(A=A, B=B, C=C, D=np.zeros((len(OUTPUTS), len(INPUTS))),
                       state_names=state_names, input_names=list(INPUTS),
                       output_names=list(OUTPUTS), x0=x0[idx], u0=u0, dx0=dx0[idx],
                       parameters=params)
