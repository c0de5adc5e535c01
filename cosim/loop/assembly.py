"""A closed loop assembled from its elements around the plant FMU, and running it.

Data flow per communication step (default 1 ms): trajectory -> (X_d, V_d, A_d) -> [sensor
elements] -> controller -> observer -> [actuator elements] -> plant FMU -> (X, V, motor angles
and speeds, tensions) -> back; environment elements (a gust) drive the plant's external force.
Each element input is connected to the latest element upstream that writes its signal (or to
the plant or the trajectory, which write the measured and the reference signals), and the
plant takes the last ``tau`` and ``F_ext`` written. The plant starts in its own heavy-cable
equilibrium at the first waypoint, held by its holding torques: every element gets that
equilibrium in its context, the controller and the observer start from those torques, and the
master passes them to the plant in initialization mode. The defaults of the loop and why they
are what they are: ``docs/control-defaults.md``.
"""

from __future__ import annotations

import html
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.control.element import Equilibrium, LoopElement
from cosim.engine.master import Master, SimulationError
from cosim.engine.result import Result, as_result, summary_html
from cosim.engine.suggest import did_you_mean
from cosim.engine.system import Connection, System
from cosim.loop.options import LoopOptions
from cosim.loop.plant import Plant, per_axis, per_cable
from cosim.loop.summary import TENSIONS, headline, tracking_error
from cosim.loop.trajectory_slave import TrajectorySlave
from cosim.loop.wiring import (
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    TRAJECTORY_OUTPUTS,
    command_source,
    route,
)
from cosim.robot.trajectory import plan

if TYPE_CHECKING:  # loaded only when a run is shown
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "RECORD_ELEMENTS",
    "RECORD_PLANT",
    "RECORD_PLANT_ALL",
    "RECORD_TRAJECTORY",
    "Loop",
    "LoopRun",
    "build_closed_loop",
    "plant_start_values",
    "record_names",
    "run_closed_loop",
    "run_loop",
]

RECORD_PLANT_ALL = (per_axis("platform.r[{k}]") + per_axis("platform.v[{k}]")
                    + per_axis("platform.a[{k}]")
                    + [n for q in ("T_platform", "T_pulley", "T_low", "L0", "L_chord", "sag",
                                   "slack")
                       for n in per_cable(f"cable[{{i}}].{q}")]
                    + [n for q in ("phi", "omega", "tau_applied", "saturated")
                       for n in per_cable(f"motor[{{i}}].{q}")])
"""The plant variables ``record="all"`` records (with every trajectory and element output)."""

# The default record is what analysis.study.metrics, figures and reproduce read, nothing more
# (tests/test_recording.py checks it against what they do read): a 1 kHz run writes each
# column 20,000 times, so a column nobody reads costs CSV time and size for nothing.
_READ = {"platform.r", "platform.v", "platform.a", "cable.T_pulley", "cable.T_low", "cable.L0",
         "cable.slack", "motor.saturated"}
RECORD_PLANT = [n for n in RECORD_PLANT_ALL if re.sub(r"\[\d+\]", "", n) in _READ]
"""The plant variables a run records by default."""

RECORD_TRAJECTORY = ("X_d", "V_d", "A_d")
"""The trajectory outputs a run records by default."""

RECORD_ELEMENTS = (("ctrl", "X_est"), ("ctrl", "m_hat"), ("ctrl", "rho_hat"), ("obs", "d_hat"),
                   ("obs", "tau2"))
"""(slot, output) of the element outputs a run records by default, where the loop has them;
the torque command (``Loop.command``) is recorded too."""


@dataclass
class Loop:
    """A closed loop ready to run.

    Attributes
    ----------
    system : System
        The plant FMU (``plant``), the trajectory (``traj``) and the elements by slot.
    record : list of str
        The variables a run records by default (``slave.variable``): what the metrics and
        figures read.
    equilibrium : Equilibrium
        The plant's static equilibrium at the start.
    elements : dict
        Slot -> the element slave, in loop order.
    signals : dict
        Each connection -> the loop signal it carries.
    command : list of str
        The torque command the control elements send (``obs.tau[i]`` in the paper's loop;
        disturbances added after it are not part of it).
    """

    options: LoopOptions
    system: System
    record: list[str]
    equilibrium: Equilibrium
    elements: dict[str, LoopElement]
    signals: dict[Connection, str] = field(default_factory=dict)
    command: list[str] = field(default_factory=list)
    record_all: list[str] = field(default_factory=list)
    """Every plant variable of :data:`RECORD_PLANT_ALL` and every trajectory and element
    output (``record="all"``)."""

    def close(self) -> None:
        """Terminate every slave (frees the FMU instances)."""
        self.system.close()


@dataclass
class LoopRun:
    """The outcome of :func:`run_closed_loop`; in a notebook it shows a summary of the run
    (options, outcome, wall time, headline metrics) and makes a DataFrame
    (:meth:`to_pandas`) and a figure (:meth:`plot`) of what it recorded."""

    options: LoopOptions
    result: np.ndarray
    wall_time_s: float
    error: SimulationError | None = None
    """Why the run failed part-way (``result`` holds what it recorded until then), or None;
    the exception itself, so that callers can ask it (``slave``, ``time``) and only the
    command line turns it into text."""
    holding_torques: np.ndarray | None = None
    command: list[str] = field(default_factory=lambda: [f"obs.tau[{i}]" for i in range(1, 5)])
    real_time_factor: float | None = None
    overruns: int = 0
    """Steps that made a paced run fall behind the wall clock (see :class:`Master`)."""

    @property
    def message(self) -> str | None:
        """The failure's text (as ``metrics.json`` records it), or None."""
        return None if self.error is None else str(self.error)

    @property
    def recorded(self) -> Result:
        """:attr:`result` as a :class:`~cosim.engine.result.Result` (a run's own is one
        already; a bare structured array gets one without units)."""
        return as_result(self.result)

    @property
    def sim_time_s(self) -> float:
        """The simulated time the run covered (s; 0 without rows)."""
        t = self.result["time"]
        return float(t[-1] - t[0]) if len(t) else 0.0

    def metrics(self) -> dict[str, float]:
        """The run's headline numbers (:func:`cosim.loop.summary.headline`): mean, largest
        and final tracking error (m), tension range (N), slack and saturation fractions."""
        return headline(self.result)

    def to_pandas(self, unit_level: bool = False) -> pd.DataFrame:
        """What the run recorded as a DataFrame, time as the index, units in
        ``df.attrs["units"]`` (:meth:`cosim.engine.result.Result.to_pandas`).

        Raises
        ------
        ImportError
            pandas is not installed (``pip install "cablecam[pandas]"``).
        """
        return self.recorded.to_pandas(unit_level=unit_level)

    def plot(self, *names: str) -> Figure:
        """Plot the run: by default the tracking error ``|X - X_d|`` and the tensions at the
        pulleys; else the recorded variables ``names`` (names or glob patterns such as
        ``"plant.cable[*].sag"``, :meth:`cosim.engine.result.Result.plot`). One axis per
        unit; returns the Figure.

        Raises
        ------
        KeyError
            A name matches no recorded variable.
        """
        result = self.recorded
        title = f"{self.options.controller.rpartition(':')[2]} ({self.status})"
        if names:
            return result.plot(*names, title=title)
        return result.plot(*[n for n in TENSIONS if n in (result.dtype.names or ())],
                           series={"|X - X_d|": (tracking_error(result), "m")}, title=title)

    @property
    def status(self) -> str:
        """``completed``, or ``failed at t = ... s``."""
        if self.error is None:
            return "completed"
        return f"failed at t = {self.error.time:.6g} s"

    def _repr_html_(self) -> str:
        rows = [("controller", self.options.controller),
                ("observer", self.options.observer or "none"),
                ("planner", self.options.planner),
                ("step, stop time", f"{self.options.step:g} s, {self.options.stop_time:g} s"),
                ("plant nodes per cable", str(self.options.nodes))]
        changed = _changed_options(self.options)
        if changed:
            rows.append(("other options", ", ".join(f"{k} = {v}" for k, v in changed.items())))
        rows.append(("outcome", "completed" if self.error is None else f"failed: {self.error}"))
        rows.append(("wall time", f"{self.wall_time_s:.3g} s"))
        if self.sim_time_s > 0:
            paced = ("" if self.real_time_factor is None else
                     f" (paced at {self.real_time_factor:g}, {self.overruns} overruns)")
            rows.append(("real-time factor", f"{self.wall_time_s / self.sim_time_s:.3g} wall s "
                         f"per simulated s{paced}"))
        for key, value in self.metrics().items():
            rows.append(_METRIC_ROWS[key](value))
        table = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th>"
                        f"<td style='text-align:left'>{html.escape(v)}</td></tr>"
                        for k, v in rows)
        return (f"<div><strong>Closed-loop run</strong></div><table>{table}</table>"
                + summary_html(self.recorded, "Recorded", failure=False))


_METRIC_ROWS = {  # headline key -> (label, text)
    "mean_error_m": lambda v: ("mean tracking error", f"{v * 1e3:.4g} mm"),
    "max_error_m": lambda v: ("largest tracking error", f"{v * 1e3:.4g} mm"),
    "final_error_m": lambda v: ("final tracking error", f"{v * 1e3:.4g} mm"),
    "tension_min_N": lambda v: ("lowest tension", f"{v:.5g} N"),
    "tension_max_N": lambda v: ("highest tension (pulley)", f"{v:.5g} N"),
    "slack_fraction": lambda v: ("rows with a slack cable", f"{v:.3%}"),
    "saturation_fraction": lambda v: ("rows with a saturated motor", f"{v:.3%}"),
}


@cache
def _defaults() -> dict[str, Any]:
    return LoopOptions().as_dict()


def _changed_options(opts: LoopOptions) -> dict[str, Any]:
    """The options of ``opts`` that differ from the defaults (but those the summary shows
    anyway), and the element parameters that differ from what the same options give them
    without any set (their elements' own defaults, and those derived from the options)."""
    shown = {"controller", "observer", "planner", "step", "nodes", "durations", "params"}
    mine = opts.as_dict()
    base = _defaults()
    out = {k: v for k, v in mine.items() if k not in shown and v != base.get(k)}
    unset = LoopOptions(**{k: v for k, v in mine.items() if k != "params"}).as_dict()["params"]
    out.update({k: v for k, v in mine["params"].items() if v != unset.get(k)})
    return out


def _equilibrium(opts: LoopOptions) -> Equilibrium:
    with Plant(opts.plant_values()) as probe:
        return _equilibrium_of(probe)


def _equilibrium_of(plant: Plant) -> Equilibrium:
    """The plant's own heavy-cable equilibrium: ``plant`` initialized for it, then reset."""
    plant.initialize()
    eq = plant.equilibrium()
    plant.reset()
    return Equilibrium(**{k: tuple(map(float, eq[k])) for k in Equilibrium.model_fields})


def plant_start_values(opts: LoopOptions, equilibrium: Equilibrium) -> dict[str, object]:
    """The plant FMU's start values in an exported loop (SSP): its parameters, and the holding
    torques as the torque inputs' start values, so that the plant starts at rest also in a
    master that exchanges no values in initialization mode. (Our master does: the elements
    pass the holding torques they start with to the plant there.)"""
    return {**opts.plant_values(),
            **dict(zip(PLANT_INPUTS["tau"], equilibrium.tau_hold, strict=True))}


def build_closed_loop(opts: LoopOptions, equilibrium: Equilibrium | None = None) -> Loop:
    """The closed loop of ``opts``: plant FMU, trajectory and elements, wired by signal
    (``equilibrium``: the plant's at the start when already known, else solved by the FMU).

    Raises
    ------
    FmuError
        The plant cannot start there (no feasible equilibrium, ...).
    """
    plant = Plant(opts.plant_values(), name="plant")
    try:  # one instance: initialized for the equilibrium, reset, then the loop's plant
        eq = _equilibrium_of(plant) if equilibrium is None else equilibrium
        context = opts.context(eq)
    except Exception:
        plant.close()
        raise
    system = System()
    system.add("plant", plant)
    system.add("traj", TrajectorySlave(plan(np.asarray(opts.waypoints), opts.durations,
                                            opts.planner)))
    elements = {s.slot: system.add(s.slot, s.build(context)) for s in opts.element_setups}
    chain = [(slot, type(el)) for slot, el in elements.items()]

    def ports(end: str, stem: str | None, sig: str, table: dict) -> list[str]:
        if end in ("plant", "traj"):
            return (TRAJECTORY_OUTPUTS if end == "traj" else table)[sig]
        return elements[end].port_names(stem)

    signals: dict[Connection, str] = {}
    for r in route(chain):
        for a, b in zip(ports(r.source, r.source_stem, r.signal, PLANT_OUTPUTS),
                        ports(r.target, r.target_stem, r.signal, PLANT_INPUTS), strict=True):
            signals[system.connect(f"{r.source}.{a}", f"{r.target}.{b}")] = r.signal
    source = command_source(chain)
    command = ([] if source is None else
               [f"{source[0]}.{n}" for n in elements[source[0]].port_names(source[1])])
    record_all = ([f"plant.{n}" for n in RECORD_PLANT_ALL]
                  + [f"traj.{n}" for names in TRAJECTORY_OUTPUTS.values() for n in names]
                  + [f"{slot}.{n}" for slot, el in elements.items()
                     for n, p in el.ports.items() if p.causality == "output"])
    wanted = ([f"plant.{n}" for n in RECORD_PLANT]
              + [f"traj.{n}" for key in RECORD_TRAJECTORY for n in TRAJECTORY_OUTPUTS[key]]
              + [f"{slot}.{n}" for slot, stem in RECORD_ELEMENTS if slot in elements
                 for n, p in elements[slot].ports.items()
                 if p.causality == "output" and n.partition("[")[0] == stem]
              + command)
    record = list(dict.fromkeys(wanted))
    return Loop(opts, system, record, eq, elements, signals, command, record_all)


def record_names(loop: Loop, record: str | Sequence[str] = "default") -> list[str]:
    """The variables a run of ``loop`` records: ``"default"`` (what the metrics and figures
    read, :attr:`Loop.record`), ``"all"`` (:attr:`Loop.record_all`), or ``slave.variable``
    names (a list, or one text separated by commas) recorded besides the default.

    Raises
    ------
    ValueError
        A name that is no variable of the loop (with the closest names), or one of a type
        that cannot be recorded.
    """
    if isinstance(record, str):
        if record.strip() in ("default", "all"):
            return list(loop.record if record.strip() == "default" else loop.record_all)
        record = [n.strip() for n in record.split(",") if n.strip()]
    known = {f"{s}.{n}": p for s, slave in loop.system.slaves.items()
             for n, p in slave.ports.items()}
    for name in record:
        if name not in known:
            raise ValueError(f"cannot record {name!r}: the loop has no such variable (write "
                             "slave.variable, e.g. plant.cable[1].sag or ctrl.tau[1])"
                             f"{did_you_mean(name, known)}")
        if known[name].type not in ("Real", "Integer", "Boolean"):
            raise ValueError(f"cannot record {name!r}: it is a {known[name].type}; only Real, "
                             "Integer and Boolean variables can be recorded")
    return list(dict.fromkeys([*loop.record, *record]))


def run_loop(loop: Loop, csv_path: str | None = None, extra_record: Sequence[str] = (),
             progress: bool = False, record: str | Sequence[str] = "default",
             real_time_factor: float | None = None) -> LoopRun:
    """Run ``loop`` to the end of its path and close it; a failing run returns what it
    recorded with the exception as :attr:`LoopRun.error` instead of raising. ``record`` says
    what is recorded (see :func:`record_names`), ``extra_record`` adds variables
    (``slave.variable``) to it; ``real_time_factor`` paces the run to the wall clock
    (:class:`Master`)."""
    opts = loop.options
    try:
        names = record_names(loop, record)
        names += [n for n in record_names(loop, list(extra_record)) if n not in names]
        master = Master(loop.system, opts.step, real_time_factor=real_time_factor)
    except Exception:
        loop.close()
        raise
    start = time.perf_counter()
    try:
        result = master.run(opts.stop_time, record=names, csv_path=csv_path, progress=progress)
        error = None
    except SimulationError as exc:
        result, error = exc.result, exc
    finally:
        loop.close()
    return LoopRun(opts, result, time.perf_counter() - start, error,
                   loop.equilibrium.array("tau_hold"), loop.command, master.real_time_factor,
                   master.overruns)


def run_closed_loop(opts: LoopOptions, csv_path: str | None = None,
                    extra_record: Sequence[str] = (),
                    record: str | Sequence[str] = "default") -> LoopRun:
    """Build and run the loop of ``opts`` (see :func:`run_loop`)."""
    return run_loop(build_closed_loop(opts), csv_path, extra_record, record=record)
