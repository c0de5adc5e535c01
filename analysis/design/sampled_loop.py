"""The sampled closed loop, linearized exactly as it runs, and its eigenvalues.

Three parts, each linearized from the real thing rather than re-derived:

- the plant FMU, linearized through Model Exchange (:mod:`analysis.design.linearize`) and sampled
  with a zero-order hold at the communication step h (the torque is held over each step);
- the controller and observer slaves themselves, as discrete-time systems
  ``s[k+1] = F s[k] + G in[k]``, ``out[k] = H s[k] + D in[k]``: finite differences through
  their ``step`` and their saved internal states (the tension distribution's memory, the
  Tustin filters, the observer's last command), so whatever they compute is what is analysed;
- the master's Gauss-Seidel order: at ``t_k`` the controller and then the observer read the
  plant outputs of ``t_k`` and the plant steps with the observer's torque.

The spectral radius of the composed loop decides stability (< 1). With the platform loop
``outer=False`` the controller's position and velocity inputs are frozen (only its winch
damping acts), which is the sampled counterpart of
:func:`analysis.design.robust.observer_loop_eigenvalues`; with ``outer=True`` it is the full loop
with the PD of eq. (10). The tension distribution's memory (closest to the previous step)
leaves one eigenvalue at exactly 1 (the internal tension level is remembered, not regulated),
so "stable" means every other eigenvalue inside the unit circle: :func:`loop_verdict`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from analysis.design.linearize import LinearPlant
from cosim.engine.slave import PySlave

__all__ = [
    "GROWTH_TOLERANCE",
    "DiscreteModel",
    "LoopVerdict",
    "OperatingPoint",
    "closed_loop_matrix",
    "growth_rate",
    "growth_rates",
    "linearize_slave",
    "loop_matrix",
    "loop_verdict",
    "operating_point",
    "zoh",
]

MEASURED = ([f"platform.r[{k}]" for k in (1, 2, 3)] + [f"platform.v[{k}]" for k in (1, 2, 3)]
            + [f"motor[{i}].phi" for i in range(1, 5)]
            + [f"motor[{i}].omega" for i in range(1, 5)])


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold sampling: ``x[k+1] = Ad x[k] + Bd u[k]`` for ``dx = A x + B u``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def _flatten(state: object) -> tuple[np.ndarray, Callable[[np.ndarray], object]]:
    """A saved slave state (nested tuples/lists of arrays) as one vector, and its inverse."""
    if state is None:
        return np.zeros(0), lambda v: None
    if isinstance(state, np.ndarray):
        shape = state.shape
        return state.ravel().astype(float), lambda v: v.reshape(shape).copy()
    if isinstance(state, tuple | list):
        parts = [_flatten(s) for s in state]
        sizes = np.cumsum([0] + [p[0].size for p in parts])
        kind = type(state)

        def rebuild(v: np.ndarray) -> object:
            return kind(p[1](v[a:b]) for p, a, b in zip(parts, sizes[:-1], sizes[1:],
                                                          strict=True))
        return (np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)), rebuild
    raise TypeError(f"cannot linearize a slave state of type {type(state).__name__}")


@dataclass
class DiscreteModel:
    """``s[k+1] = F s[k] + G in[k]``, ``out[k] = H s[k] + D in[k]`` about an operating point
    (deviations), with the input and output names of the slave."""

    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    D: np.ndarray
    inputs: list[str]
    outputs: list[str]

    def columns(self, names: list[str]) -> np.ndarray:
        """Indices of ``names`` among the inputs."""
        return np.array([self.inputs.index(n) for n in names], dtype=int)


def linearize_slave(slave: PySlave, operating_inputs: dict[str, float], h: float,
                    settle_steps: int = 3, rel_step: float = 1e-6) -> DiscreteModel:
    """Linearize a (set-up) Python slave about constant inputs by central differences through
    its ``step`` and its ``save``/``restore`` state.

    The slave first takes ``settle_steps`` steps at the operating inputs (so one-time starts,
    such as the observer's first step, are behind it); the Jacobians are then taken at the
    state it has reached.
    """
    inputs = [n for n, p in slave.ports.items() if p.causality == "input"]
    outputs = [n for n, p in slave.ports.items() if p.causality == "output"]
    missing = sorted(set(inputs) - set(operating_inputs))
    if missing:
        raise ValueError(f"operating point misses inputs {missing} of the slave")
    u0 = np.array([float(operating_inputs[n]) for n in inputs])
    for _ in range(settle_steps):
        slave.values.update(zip(inputs, u0, strict=True))
        slave.values.update(slave.step(0.0, h) or {})
    s0, rebuild = _flatten(slave.save())

    def evaluate(s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        slave.restore(rebuild(s))
        slave.values.update(zip(inputs, u, strict=True))
        out = slave.step(0.0, h) or {}
        s_next, _ = _flatten(slave.save())
        return s_next, np.array([float(out[n]) for n in outputs])

    ns, nu, ny = s0.size, u0.size, len(outputs)
    F, G = np.zeros((ns, ns)), np.zeros((ns, nu))
    H, D = np.zeros((ny, ns)), np.zeros((ny, nu))
    for j in range(ns):
        d = rel_step * max(abs(s0[j]), 1.0)
        sp, sm = s0.copy(), s0.copy()
        sp[j] += d
        sm[j] -= d
        (ap, yp), (am, ym) = evaluate(sp, u0), evaluate(sm, u0)
        F[:, j], H[:, j] = (ap - am) / (2 * d), (yp - ym) / (2 * d)
    for j in range(nu):
        d = rel_step * max(abs(u0[j]), 1.0)
        up, um = u0.copy(), u0.copy()
        up[j] += d
        um[j] -= d
        (ap, yp), (am, ym) = evaluate(s0, up), evaluate(s0, um)
        G[:, j], D[:, j] = (ap - am) / (2 * d), (yp - ym) / (2 * d)
    slave.restore(rebuild(s0))
    return DiscreteModel(F, G, H, D, inputs, outputs)


def closed_loop_matrix(plant: LinearPlant, ctrl: DiscreteModel, obs: DiscreteModel,
                       h: float, outer: bool = True) -> np.ndarray:
    """The transition matrix of the sampled loop plant -> controller -> observer -> plant.

    Wiring as in :func:`cosim.loop.assembly.build_closed_loop`: the controller reads ``X``, ``V``
    (platform), ``phi``, ``omega``; the observer reads ``tau1`` and ``T_cmd`` from the
    controller, ``omega`` from the plant and ``X`` (``X_est``) from the controller; the plant
    takes the observer's ``tau``. References are constant (deviations zero). ``outer=False``
    freezes the controller's ``X`` and ``V`` inputs (the platform loop open).
    """
    idx = {n: plant.state_names.index(n) for n in MEASURED}
    n = plant.A.shape[0]
    Ad, Bd = zoh(plant.A, plant.B, h)

    def select(names: list[str]) -> np.ndarray:
        S = np.zeros((len(names), n))
        for r, name in enumerate(names):
            S[r, idx[name]] = 1.0
        return S

    meas_ctrl = {**{f"X[{k}]": f"platform.r[{k}]" for k in (1, 2, 3)},
                 **{f"V[{k}]": f"platform.v[{k}]" for k in (1, 2, 3)},
                 **{f"phi[{i}]": f"motor[{i}].phi" for i in range(1, 5)},
                 **{f"omega[{i}]": f"motor[{i}].omega" for i in range(1, 5)}}
    if not outer:
        meas_ctrl = {k: v for k, v in meas_ctrl.items() if not k.startswith(("X[", "V["))}
    cin = list(meas_ctrl)
    Sc = select([meas_ctrl[k] for k in cin])                  # plant state -> controller in
    Gc, Dc = ctrl.G[:, ctrl.columns(cin)], ctrl.D[:, ctrl.columns(cin)]
    # controller outputs as functions of [x; c]: y_c = Hc c + Dc Sc x
    nc, no = ctrl.F.shape[0], obs.F.shape[0]
    Yc_x, Yc_c = Dc @ Sc, ctrl.H

    def ctrl_out(names: list[str]) -> tuple[np.ndarray, np.ndarray]:
        rows = [ctrl.outputs.index(m) for m in names]
        return Yc_x[rows], Yc_c[rows]

    # observer inputs from [x; c]
    obs_src = {**{f"tau1[{i}]": ("ctrl", f"tau[{i}]") for i in range(1, 5)},
               **{f"T_cmd[{i}]": ("ctrl", f"T_cmd[{i}]") for i in range(1, 5)},
               **{f"X[{k}]": ("ctrl", f"X_est[{k}]") for k in (1, 2, 3)},
               **{f"omega[{i}]": ("plant", f"motor[{i}].omega") for i in range(1, 5)}}
    oin = obs.inputs
    Io_x, Io_c = np.zeros((len(oin), n)), np.zeros((len(oin), nc))
    for r, name in enumerate(oin):
        src, var = obs_src[name]
        if src == "plant":
            Io_x[r] = select([var])[0]
        else:
            ax, ac = ctrl_out([var])
            Io_x[r], Io_c[r] = ax[0], ac[0]
    if not outer:  # the frozen platform loop: the observer's projection pose stays put too
        for r, name in enumerate(oin):
            if name.startswith("X["):
                Io_x[r], Io_c[r] = 0.0, 0.0
    rows_tau = [obs.outputs.index(f"tau[{i}]") for i in range(1, 5)]
    Ho, Do = obs.H[rows_tau], obs.D[rows_tau]
    # u = Ho o + Do (Io_x x + Io_c c)
    U_x, U_c, U_o = Do @ Io_x, Do @ Io_c, Ho
    N = n + nc + no
    M = np.zeros((N, N))
    c0, o0 = n, n + nc
    M[:n, :n] = Ad + Bd @ U_x
    M[:n, c0:o0] = Bd @ U_c
    M[:n, o0:] = Bd @ U_o
    M[c0:o0, :n] = Gc @ Sc
    M[c0:o0, c0:o0] = ctrl.F
    M[o0:, :n] = obs.G @ Io_x
    M[o0:, c0:o0] = obs.G @ Io_c
    M[o0:, o0:] = obs.F
    return M


@dataclass(frozen=True)
class LoopVerdict:
    """Eigenvalue verdict of a sampled loop."""

    spectral_radius: float
    """Largest |z| apart from the tension-memory eigenvalue at 1."""
    memory_modes: int
    """Eigenvalues within ``tol`` of z = 1 (the tension distribution's memory)."""
    stable: bool
    """All other eigenvalues strictly inside the unit circle."""


def loop_verdict(M: np.ndarray, memory_modes: int = 0, tol: float = 1e-7) -> LoopVerdict:
    """Spectral radius of ``M`` after setting aside up to ``memory_modes`` eigenvalues at
    z = 1 (within ``tol``); stable when the rest lie strictly inside the unit circle."""
    z = np.linalg.eigvals(M)
    at_one = np.flatnonzero(np.abs(z - 1.0) < tol)[:memory_modes]
    rest = np.delete(z, at_one)
    radius = float(np.abs(rest).max()) if rest.size else 0.0
    return LoopVerdict(radius, int(at_one.size), bool(radius < 1.0))


GROWTH_TOLERANCE = float(np.log(2.0) / 3600.0)
"""1/s: a mode that takes an hour or more to double counts as stable (about 1.9e-4 1/s). Some
of the FMU's barely damped cable modes (44-50 rad/s) sit at growth rates of 5e-5 to 1.4e-4 1/s
whatever psi is (insensitive to the differencing step, so real, not round-off): far below what
the cable damping model decides and a thousand times slower than any shot."""


@dataclass
class OperatingPoint:
    """The linearized parts of one operating point: plant, controller, and what the observer
    slave needs to be built for each psi."""

    plant: LinearPlant
    controller: DiscreteModel
    observer_inputs: dict[str, float]
    options: object
    equilibrium: dict


def operating_point(pose: np.ndarray, options: object | None = None) -> OperatingPoint:
    """Linearize the plant FMU and the controller slave of ``options`` (a
    :class:`cosim.loop.assembly.LoopOptions`, default the paper's loop) at rest at ``pose``."""
    from analysis.design.linearize import linearize_plant
    from cosim.loop.assembly import LoopOptions, control_slaves, plant_parameters
    from cosim.loop.plant import Plant

    opts = LoopOptions() if options is None else options
    pose = np.asarray(pose, dtype=float)
    params = plant_parameters(opts) | {f"platform.r_start[{k + 1}]": float(pose[k])
                                       for k in range(3)}
    with Plant(params) as probe:
        probe.initialize()
        eq = probe.equilibrium()
    n_nodes = int(params.pop("N_nodes"))
    plant = linearize_plant(params, max_nodes=max(n_nodes, 1), n_nodes=n_nodes)
    ctrl, _ = control_slaves(opts, eq, start=pose)
    ctrl.initialize(0.0)
    rest = {**{f"{key}[{k}]": 0.0 for key in ("V_d", "A_d", "V") for k in (1, 2, 3)},
            **{f"{key}[{k}]": float(pose[k - 1]) for key in ("X_d", "X") for k in (1, 2, 3)},
            **{f"{key}[{i}]": 0.0 for key in ("phi", "omega") for i in range(1, 5)}}
    cm = linearize_slave(ctrl, rest, opts.step)
    out = ctrl.step(0.0, opts.step)
    obs_in = {**{f"tau1[{i}]": out[f"tau[{i}]"] for i in range(1, 5)},
              **{f"T_cmd[{i}]": out[f"T_cmd[{i}]"] for i in range(1, 5)},
              **{f"omega[{i}]": 0.0 for i in range(1, 5)},
              **{f"X[{k}]": float(pose[k - 1]) for k in (1, 2, 3)}}
    return OperatingPoint(plant, cm, obs_in, opts, eq)


def loop_matrix(point: OperatingPoint, psi: float | None = None, dob: bool = True,
                outer: bool = True) -> np.ndarray:
    """The sampled loop's transition matrix at ``point`` with the observer slave of ``psi``
    (on, or passing tau_1 through with ``dob=False``), platform loop closed or frozen."""
    from dataclasses import replace

    from cosim.loop.assembly import control_slaves

    opts = replace(point.options, dob=dob, **({} if psi is None else {"psi": float(psi)}))
    _, obs = control_slaves(opts, point.equilibrium)
    obs.initialize(0.0)
    om = linearize_slave(obs, point.observer_inputs, opts.step)
    return closed_loop_matrix(point.plant, point.controller, om, opts.step, outer=outer)


def growth_rate(M: np.ndarray, step: float) -> float:
    """Largest growth rate ln|z| / h (1/s), the tension-memory eigenvalue set aside."""
    return float(np.log(loop_verdict(M, memory_modes=1).spectral_radius) / step)


def growth_rates(point: OperatingPoint, psis: list[float]) -> dict:
    """Largest growth rate (1/s) of the sampled loop at each psi, with the platform loop
    frozen (``observer``: the observer and the winch damping only) and closed (``full``), and
    of the full loop without the observer (``pd_only``)."""
    h = point.options.step
    return {"psi_s": [float(p) for p in psis],
            "observer": [growth_rate(loop_matrix(point, p, outer=False), h) for p in psis],
            "full": [growth_rate(loop_matrix(point, p), h) for p in psis],
            "pd_only": growth_rate(loop_matrix(point, psis[0], dob=False), h)}
