"""The sampled closed loop, linearized exactly as it runs, and its eigenvalues.

Every part is linearized from the real thing rather than re-derived:

- the plant FMU, linearized through Model Exchange (:mod:`analysis.design.linearize`) and sampled
  with a zero-order hold at the communication step h (the torque is held over each step);
- every element of the loop (controller, observer, or any plug-in) as a discrete-time system
  ``s[k+1] = F s[k] + G in[k]``, ``out[k] = H s[k] + D in[k]``: finite differences through its
  own ``do_step`` and its saved internal state (the tension distribution's memory, the Tustin
  filters, the observer's last command), so whatever it computes is what is analysed;
- the loop's own wiring (:func:`cosim.loop.assembly.build_closed_loop`) in the master's
  Gauss-Seidel order: a slave reads what its sources hold when it steps (a feed-through element
  stepped before it: this step's output; one stepped after it: the last step's, kept as a
  state of the composed loop); the plant steps with the torque of this step.

The spectral radius of the composed loop decides stability (< 1). Signals can be frozen (read
as constants): ``outer=False`` freezes the platform measurements ``X``, ``V`` and the
controller's ``X_est`` (the platform loop open; only the winch-level loops act), the sampled
counterpart of :func:`analysis.design.robust.observer_loop_eigenvalues`; ``outer=True`` is the
full loop. A tension distribution that chooses "closest to the previous step" leaves one
eigenvalue at exactly 1 (the internal tension level is remembered, not regulated), so "stable"
means every other eigenvalue inside the unit circle: :func:`loop_verdict`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete

from analysis.design.linearize import LinearPlant
from cosim.control.element import Equilibrium, FrozenState
from cosim.engine.master import Master
from cosim.engine.slave import Slave
from cosim.loop.assembly import Loop, build_closed_loop
from cosim.loop.options import LoopOptions

__all__ = [
    "FROZEN_PLATFORM_LOOP",
    "GROWTH_TOLERANCE",
    "DiscreteModel",
    "LoopVerdict",
    "OperatingPoint",
    "compose",
    "growth_rate",
    "growth_rates",
    "linearize_slave",
    "loop_matrix",
    "loop_verdict",
    "operating_point",
    "zoh",
]

FROZEN_PLATFORM_LOOP = frozenset({"X", "V", "X_est"})
"""The signals ``outer=False`` freezes: the platform loop open."""


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold sampling (scipy): ``x[k+1] = Ad x[k] + Bd u[k]`` for ``dx = A x + B u``."""
    n, m = B.shape
    Ad, Bd, *_ = cont2discrete((A, B, np.zeros((0, n)), np.zeros((0, m))), h, method="zoh")
    return Ad, Bd


def _flatten(state: object) -> tuple[np.ndarray, Callable[[np.ndarray], object]]:
    """A saved slave state (nested tuples/lists of arrays) as one vector, and its inverse; a
    :class:`~cosim.control.element.FrozenState` part is held as it is (no coordinates)."""
    if state is None:
        return np.zeros(0), lambda v: None
    if isinstance(state, FrozenState):
        return np.zeros(0), lambda v: state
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
    raise TypeError(f"cannot linearize a slave state of type {type(state).__name__} (save() "
                    "must return arrays, or tuples and lists of them)")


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


def linearize_slave(slave: Slave, operating_inputs: dict[str, float], h: float,
                    settle_steps: int = 3, rel_step: float = 1e-6) -> DiscreteModel:
    """Linearize an initialized Python slave about constant inputs by central differences
    through its ``do_step`` and its ``save``/``restore`` state.

    The slave first takes ``settle_steps`` steps at the operating inputs (so one-time starts,
    such as the observer's first step, are behind it); the Jacobians are then taken at the
    state it has reached, which is restored at the end.
    """
    inputs = [n for n, p in slave.ports.items() if p.causality == "input"]
    outputs = [n for n, p in slave.ports.items() if p.causality == "output"]
    missing = sorted(set(inputs) - set(operating_inputs))
    if missing:
        raise ValueError(f"operating point misses inputs {missing} of the slave")
    u0 = np.array([float(operating_inputs[n]) for n in inputs])
    for _ in range(settle_steps):
        slave.set(dict(zip(inputs, u0, strict=True)))
        slave.do_step(0.0, h)
    s0, rebuild = _flatten(slave.save())

    def evaluate(s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        slave.restore(rebuild(s))
        slave.set(dict(zip(inputs, u, strict=True)))
        slave.do_step(0.0, h)
        s_next, _ = _flatten(slave.save())
        return s_next, np.array(slave.get(outputs), dtype=float)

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
    slave.set(dict(zip(inputs, u0, strict=True)))
    return DiscreteModel(F, G, H, D, inputs, outputs)


def compose(loop: Loop, plant: LinearPlant, models: dict[str, DiscreteModel],
            frozen: Iterable[str] = ()) -> np.ndarray:
    """The transition matrix of ``loop`` sampled at its step, from the linearized plant and
    each element's discrete model, in the master's Gauss-Seidel order.

    The composed state is ``[plant states; each element's state; each element's held
    outputs]``. Connections carrying a signal of ``frozen`` are read as constants; the
    trajectory's outputs are constant (the loop is at rest).
    """
    h = loop.options.step
    order = Master(loop.system, h).order
    frozen = set(frozen)
    n = plant.A.shape[0]
    Ad, Bd = zoh(plant.A, plant.B, h)
    slots = [s for s in order if s in models]
    sizes = {s: (models[s].F.shape[0], len(models[s].outputs)) for s in slots}
    offset, state_at, held_at = n, {}, {}
    for s in slots:
        state_at[s] = slice(offset, offset + sizes[s][0])
        offset += sizes[s][0]
    for s in slots:
        held_at[s] = slice(offset, offset + sizes[s][1])
        offset += sizes[s][1]
    N = offset

    def unit_rows(cols: slice) -> np.ndarray:
        R = np.zeros((cols.stop - cols.start, N))
        R[:, cols] = np.eye(cols.stop - cols.start)
        return R

    plant_row = {name: i for i, name in enumerate(plant.output_names)}

    def plant_output(name: str, x_rows: np.ndarray) -> np.ndarray:
        if name not in plant_row:
            raise ValueError(f"the loop reads the plant output {name!r}, which the linearized "
                             "plant does not give: linearize it with that output")
        if np.any(plant.D[plant_row[name]]):
            raise ValueError(f"the plant output {name!r} depends directly on the torques; the "
                             "sampled-loop linearization takes outputs of the state only")
        return plant.C[plant_row[name]] @ x_rows

    X = unit_rows(slice(0, n))
    current: dict[tuple[str, str], np.ndarray] = {}
    for c in loop.system.connections:
        if c.source == "plant":  # read before the plant steps: its state now
            current[("plant", c.source_var)] = plant_output(c.source_var, X)
    for s in slots:  # held outputs: what a slave stepping before its source reads
        held = unit_rows(held_at[s])
        for k, name in enumerate(models[s].outputs):
            current[(s, name)] = held[k]

    def source_rows(target: str, names: list[str]) -> np.ndarray:
        rows = np.zeros((len(names), N))
        for c in loop.system.connections_into(target):
            row = current.get((c.source, c.source_var))
            if row is None or loop.signals.get(c) in frozen:
                continue  # a constant: the trajectory, a frozen signal
            if c.target_var in names:
                rows[names.index(c.target_var)] = row
            elif np.any(row):
                raise ValueError(f"{c} drives {target}.{c.target_var}, which the "
                                 "linearization does not take (the plant's inputs there are "
                                 "the motor torques)")
        return rows

    next_rows = np.zeros((N, N))
    for s in order:
        if s in models:
            m = models[s]
            U = source_rows(s, m.inputs)
            S = unit_rows(state_at[s])
            Y = m.H @ S + m.D @ U
            next_rows[state_at[s]] = m.F @ S + m.G @ U
            next_rows[held_at[s]] = Y
            for k, name in enumerate(m.outputs):
                current[(s, name)] = Y[k]
        elif s == "plant":
            x_next = Ad @ X + Bd @ source_rows("plant", plant.input_names)
            next_rows[:n] = x_next
            for c in loop.system.connections:  # read after the plant stepped: its new state
                if c.source == "plant":
                    current[("plant", c.source_var)] = plant_output(c.source_var, x_next)
    return next_rows


@dataclass(frozen=True)
class LoopVerdict:
    """Eigenvalue verdict of a sampled loop."""

    spectral_radius: float
    """Largest ``|z|`` apart from the tension-memory eigenvalue at 1."""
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
    """One operating point: the loop's options at rest at a pose, the plant FMU linearized
    there and its equilibrium (the elements are linearized per :func:`loop_matrix` call, so
    their parameters can vary)."""

    plant: LinearPlant
    options: LoopOptions
    equilibrium: Equilibrium

    @property
    def step(self) -> float:
        """The communication step (s)."""
        return self.options.step


def at_rest(options: LoopOptions, pose: np.ndarray) -> LoopOptions:
    """``options`` with the path starting at rest at ``pose`` (a 1 mm edge: the trajectory's
    start, which the linearization uses, is the pose at rest)."""
    pose = [float(v) for v in np.asarray(pose, dtype=float)]
    return options.replace(waypoints=[pose, [pose[0] + 1e-3, *pose[1:]]], durations=[1.0])


def operating_point(pose: np.ndarray, options: LoopOptions | None = None) -> OperatingPoint:
    """Linearize the plant FMU of ``options`` (default the paper's loop) at rest at ``pose``,
    with every plant output the loop's elements read."""
    from analysis.design.linearize import linearize_plant
    from cosim.loop.assembly import _equilibrium

    opts = at_rest(LoopOptions() if options is None else options, pose)
    eq = _equilibrium(opts)
    loop = build_closed_loop(opts, eq)
    read = list(dict.fromkeys(c.source_var for c in loop.system.connections
                              if c.source == "plant"))
    loop.close()
    params = opts.plant_values()
    n_nodes = int(params.pop("N_nodes"))
    plant = linearize_plant(params, max_nodes=max(n_nodes, 1), n_nodes=n_nodes, outputs=read)
    return OperatingPoint(plant, opts, eq)


def _rest_values(loop: Loop) -> dict[tuple[str, str], float]:
    """The values of the plant's and the trajectory's outputs at rest."""
    values = {}
    for name in ("plant", "traj"):
        slave = loop.system.slaves[name]
        slave.initialize(0.0, 1.0)
        outs = [n for n, p in slave.ports.items() if p.causality == "output"
                and p.type == "Real"]
        values.update({(name, n): float(v) for n, v in zip(outs, slave.get(outs),
                                                          strict=True)})
    return values


def loop_matrix(point: OperatingPoint, outer: bool = True, frozen: Iterable[str] = (),
                **changes: object) -> np.ndarray:
    """The sampled loop's transition matrix at ``point``, its elements built with ``changes``
    to the options or element parameters (``psi=0.3``, ``dob=False``), the platform loop
    closed (``outer``) or frozen, further ``frozen`` signals read as constants."""
    opts = point.options.replace(**changes) if changes else point.options
    loop = build_closed_loop(opts, point.equilibrium)
    try:
        values = _rest_values(loop)
        order = Master(loop.system, opts.step).order
        models = {}
        for slot in order:
            if slot not in loop.elements:
                continue
            el = loop.elements[slot]
            el.initialize(0.0, 1.0)
            inputs = {c.target_var: values.get((c.source, c.source_var), 0.0)
                      for c in loop.system.connections_into(slot)}
            inputs.update({n: float(p.start) for n, p in el.ports.items()
                           if p.causality == "input" and n not in inputs})
            models[slot] = linearize_slave(el, inputs, opts.step)
            el.do_step(0.0, opts.step)  # its outputs at the operating point, for those after it
            outs = models[slot].outputs
            values.update({(slot, n): float(v) for n, v in zip(outs, el.get(outs),
                                                              strict=True)})
        frozen = set(frozen) | (set() if outer else set(FROZEN_PLATFORM_LOOP))
        return compose(loop, point.plant, models, frozen)
    finally:
        loop.close()


def growth_rate(M: np.ndarray, step: float) -> float:
    """Largest growth rate ``ln|z| / h`` (1/s), the tension-memory eigenvalue set aside."""
    return float(np.log(loop_verdict(M, memory_modes=1).spectral_radius) / step)


def growth_rates(point: OperatingPoint, psis: list[float]) -> dict:
    """Largest growth rate (1/s) of the sampled loop at each psi of the observer, with the
    platform loop frozen (``observer``: the observer and the winch damping only) and closed
    (``full``), and of the full loop with the observer's compensation off (``pd_only``)."""
    h = point.step
    return {"psi_s": [float(p) for p in psis],
            "observer": [growth_rate(loop_matrix(point, psi=p, dob=True, outer=False), h)
                         for p in psis],
            "full": [growth_rate(loop_matrix(point, psi=p, dob=True), h) for p in psis],
            "pd_only": growth_rate(loop_matrix(point, psi=psis[0], dob=False), h)}
