"""Ready-made closed loops: the paper's triangle and variants.

Data flow per communication step (default 1 ms):
trajectory -> (X_d, V_d, A_d) -> controller -> tau_1, T_cmd -> observer -> u = tau_1 + tau_2
-> [torque disturbance] -> plant FMU -> (X, V, phi, omega [+ noise], tau_applied) -> controller,
observer; a gust drives the plant's external force.

Choices documented here (DESIGN.md asks for them):
- cable damping 20 N s/m per segment, not Table 1's 0.2: the printed value leaves the
  cable-stretch modes (9-12 Hz) almost undamped and a real rope has about 2 % modal damping;
- the controller's model is nominal and rigid (Table 1, point mass, straight cables) with the
  heavy-cable weight correction in its feed-forward;
- the plant starts in its own heavy-cable equilibrium at the first waypoint; the controller's
  tension choice starts from the plant's holding tensions (so no internal-tension jump at t = 0);
- platform loop bandwidth 6 rad/s (critically damped; light-cable triangle, quintic, no
  observer: mean error 24 / 12 / 4 mm at 3 / 6 / 10 rad/s, but from 7 rad/s on the loop without
  transition planning saturates and loses its cables, so 6 is the default);
- winch damping 0.02 N m s/rad (a PD on the platform alone, with winch inertia and elastic
  cables between, diverges: 10.8 m mean error with saturation without it);
- observer psi from the eigenvalue check of the observer loop on the FMU-linearized plant at p1
  (`cablecam dob-design`): 0.3 s for light cables (stable from 0.2 s; in the runs 0.02 s
  diverged, 0.05-0.1 s let interior segments chatter slack, 0.3 s keeps every segment taut and
  rejects a 1 N m torque disturbance 5.3x on the paper's triangle, 3.9x on the second triangle
  of tests/test_closed_loop.py) and 1.0 s for Table 1's 0.456 kg/m (stable from
  0.63 s only), chosen when ``psi`` is None.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from cosim.control.disturbances import Gust, SpeedNoise, TorqueDisturbance
from cosim.control.feedforward import FeedForwardController
from cosim.control.observer import DisturbanceObserver
from cosim.engine.fmu_slave import FmuSlave
from cosim.engine.master import Master, SimulationError
from cosim.engine.system import System
from cosim.loop.plant import Plant, per_axis, per_cable
from cosim.loop.trajectory_slave import TrajectorySlave
from cosim.robot import CameraRobot
from cosim.robot.trajectory import paper_triangle, plan
from fmus import plant_fmu

__all__ = [
    "LoopOptions",
    "LoopRun",
    "build_closed_loop",
    "control_slaves",
    "observer_psi",
    "plant_parameters",
    "run_closed_loop",
]

_PAPER_WAYPOINTS, _PAPER_DURATIONS = paper_triangle()


@dataclass
class LoopOptions:
    """Everything that defines one closed-loop run (defaults: the paper's scenario)."""

    planner: str = "quintic"
    dob: bool = True
    psi: float | None = None
    nodes: int = 10
    step: float = 1e-3
    waypoints: np.ndarray = field(default_factory=lambda: _PAPER_WAYPOINTS.copy())
    durations: np.ndarray = field(default_factory=lambda: _PAPER_DURATIONS.copy())
    cable_density: float = 0.456
    measure: str = "tracker"
    gust: float = 0.0
    noise: float = 0.0
    torque_disturbance: float = 0.0
    cable_damping: float = 20.0
    bandwidth: float = 6.0
    winch_damping: float | None = None
    cable_weight_feedforward: bool = True
    platform_psi: float = 0.0
    plant_parameters: dict = field(default_factory=dict)
    seed: int = 0

    def as_dict(self) -> dict:
        """JSON-friendly form."""
        d = asdict(self)
        d["waypoints"] = np.asarray(self.waypoints).tolist()
        d["durations"] = np.asarray(self.durations).tolist()
        return d


@dataclass
class LoopRun:
    """The outcome of :func:`run_closed_loop`."""

    options: LoopOptions
    result: np.ndarray
    wall_time_s: float
    error: str | None = None
    holding_torques: np.ndarray | None = None


RECORD_PLANT = (per_axis("platform.r[{k}]") + per_axis("platform.v[{k}]")
                + per_axis("platform.a[{k}]")
                + [n for q in ("T_platform", "T_pulley", "T_low", "L0", "L_chord", "sag", "slack")
                   for n in per_cable(f"cable[{{i}}].{q}")]
                + [n for q in ("phi", "omega", "tau_applied", "saturated")
                   for n in per_cable(f"motor[{{i}}].{q}")])


def observer_psi(opts: LoopOptions) -> float:
    """The observer's psi: the option, or the eigenvalue-checked default for the density."""
    if opts.psi is not None:
        return float(opts.psi)
    return 0.3 if opts.cable_density < 0.2 else 1.0


def plant_parameters(opts: LoopOptions) -> dict:
    """The plant FMU's start values for ``opts`` (nodes, cable density and damping, start)."""
    params = {"N_nodes": int(opts.nodes), "cable.rho": float(opts.cable_density),
              "cable.c": float(opts.cable_damping),
              **dict(zip(per_axis("platform.r_start[{k}]"),
                         map(float, np.asarray(opts.waypoints)[0]), strict=True))}
    params.update(opts.plant_parameters)
    return params


def control_slaves(opts: LoopOptions, equilibrium: dict,
                   start: np.ndarray | None = None) -> tuple[FeedForwardController,
                                                             DisturbanceObserver]:
    """The controller and observer slaves of ``opts`` for a plant starting in ``equilibrium``
    (the plant's ``Plant.equilibrium()`` at ``start``, default the first waypoint): nominal
    model, gains, the initial tension choice from the plant's holding torques."""
    start = np.asarray(opts.waypoints[0] if start is None else start, dtype=float)
    nominal = CameraRobot.paper().replace(cable_rho=float(opts.cable_density), start=start)
    ctrl = FeedForwardController(
        nominal, bandwidth=opts.bandwidth,
        winch_damping=0.02 if opts.winch_damping is None else opts.winch_damping,
        cable_weight=opts.cable_weight_feedforward, measure=opts.measure,
        L0_start=equilibrium["L0"], platform_psi=opts.platform_psi or None, step=opts.step)
    ctrl.T_prev = equilibrium["tau_hold"] / nominal.lever - (
        nominal.cable_weight_offsets(start) if opts.cable_weight_feedforward else 0.0)
    obs = DisturbanceObserver(nominal, psi=observer_psi(opts), step=opts.step, enabled=opts.dob)
    return ctrl, obs


def build_closed_loop(opts: LoopOptions) -> tuple[System, list[str], dict]:
    """The closed loop of ``opts`` as a :class:`System`, the names to record, and facts about
    the initial equilibrium."""
    params = plant_parameters(opts)
    with Plant(params) as probe:  # the plant's own heavy-cable equilibrium at the start
        probe.initialize()
        eq = probe.equilibrium()
    trajectory = plan(opts.waypoints, opts.durations, opts.planner)
    system = System()
    plant = system.add("plant", FmuSlave(plant_fmu(), name="plant", parameters={
        **params, **dict(zip(per_cable("motor[{i}].tau"), map(float, eq["tau_hold"]),
                             strict=True))}))
    system.add("traj", TrajectorySlave(trajectory))
    ctrl, obs = control_slaves(opts, eq)
    system.add("ctrl", ctrl)
    system.add("obs", obs)
    for key in ("X_d", "V_d", "A_d"):
        for k in (1, 2, 3):
            system.connect(f"traj.{key}[{k}]", f"ctrl.{key}[{k}]")
    for k in (1, 2, 3):
        system.connect(f"plant.platform.r[{k}]", f"ctrl.X[{k}]")
        system.connect(f"plant.platform.v[{k}]", f"ctrl.V[{k}]")
        system.connect(f"ctrl.X_est[{k}]", f"obs.X[{k}]")
    speed_source = "plant.motor[{i}].omega"
    if opts.noise > 0:
        system.add("noise", SpeedNoise(opts.noise, seed=opts.seed))
        for i in range(1, 5):
            system.connect(f"plant.motor[{i}].omega", f"noise.omega_in[{i}]")
        speed_source = "noise.omega[{i}]"
    torque_target = "plant.motor[{i}].tau"
    if opts.torque_disturbance:
        system.add("dist", TorqueDisturbance(opts.torque_disturbance,
                                             start=float(np.sum(opts.durations)) / 4))
        for i in range(1, 5):
            system.connect(f"dist.tau[{i}]", f"plant.motor[{i}].tau")
        torque_target = "dist.tau_in[{i}]"
    for i in range(1, 5):
        system.connect(f"plant.motor[{i}].phi", f"ctrl.phi[{i}]")
        system.connect(speed_source.format(i=i), f"ctrl.omega[{i}]")
        system.connect(speed_source.format(i=i), f"obs.omega[{i}]")
        system.connect(f"ctrl.tau[{i}]", f"obs.tau1[{i}]")
        system.connect(f"ctrl.T_cmd[{i}]", f"obs.T_cmd[{i}]")
        system.connect(f"obs.tau[{i}]", torque_target.format(i=i))
    if opts.gust:
        system.add("gust", Gust(opts.gust, start=float(np.sum(opts.durations[:1])) - 2.0))
        for k in (1, 2, 3):
            system.connect(f"gust.F[{k}]", f"plant.platform.F_ext[{k}]")
    record = ([f"plant.{n}" for n in RECORD_PLANT]
              + [f"traj.{key}[{k}]" for key in ("X_d", "V_d", "A_d", "J_d") for k in (1, 2, 3)]
              + [f"ctrl.X_est[{k}]" for k in (1, 2, 3)]
              + [f"ctrl.T_cmd[{i}]" for i in range(1, 5)]
              + [f"obs.{q}[{i}]" for q in ("tau", "tau2", "d_hat") for i in range(1, 5)])
    del plant
    return system, record, {"equilibrium": eq}


def run_closed_loop(opts: LoopOptions, csv_path: str | None = None,
                    extra_record: Sequence[str] = ()) -> LoopRun:
    """Build and run the loop of ``opts``; a failing run returns what it recorded with the
    error text instead of raising. ``extra_record`` adds variables (``slave.variable``) to
    the default record."""
    system, record, facts = build_closed_loop(opts)
    record = record + [n for n in extra_record if n not in record]
    start = time.perf_counter()
    try:
        stop = float(np.sum(opts.durations))
        result = Master(system, opts.step).run(stop, record=record, csv_path=csv_path,
                                               progress=False)
        error = None
    except SimulationError as exc:
        result, error = exc.result, str(exc)
    finally:
        system.close()
    return LoopRun(opts, result, time.perf_counter() - start, error,
                   facts["equilibrium"]["tau_hold"])
