"""The observer design as something to move: psi, the drive's inertia and friction mismatch and
the pose in, ``|Delta(jw) Q(jw)|`` against 1, the sampled loop's eigenvalues and the psi verdict
out (issue 24; notebook 02 puts ipywidgets sliders on it).

Three layers, each usable alone:

- :class:`ObserverDesign` computes a :class:`DesignView` (plain data) for one setting. The plant
  FMU is linearized once per pose (seconds, cached); a setting then costs the mismatch applied to
  that linear model (:func:`mismatched_plant`), the small-gain curves and the sampled full
  loop's matrix (:func:`analysis.design.sampled_loop.loop_matrix`) and eigenvalues: about half a
  second with a few cable nodes.
- :func:`draw` draws a view into a matplotlib figure.
- :func:`design_widget` builds the ipywidgets UI around them (ipywidgets is imported there only).

The verdicts are those of ``cablecam dob-design`` (:func:`analysis.design.dob_design.dob_design`)
for one psi, one drive mismatch and one pose: the decisive one is the sampled full loop's
growth rate against :data:`~analysis.design.sampled_loop.GROWTH_TOLERANCE`; the small-gain test
(eq. 12, sufficient only) is reported beside it for the parametric drive and for the plant FMU's
own torque-to-speed models at the pose.
"""

from __future__ import annotations

import dataclasses
import html
import inspect
import io
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from analysis.design.dob_design import check_designable, fmu_models
from analysis.design.linearize import LinearPlant
from analysis.design.robust import (
    delta_q_response,
    drive_family,
    nominal_drive,
    psi_sweep,
)
from analysis.design.sampled_loop import (
    GROWTH_TOLERANCE,
    OperatingPoint,
    growth_rate,
    loop_matrix,
    operating_point,
)
from cosim.loop.options import LoopOptions
from cosim.robot import CameraRobot

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "Check",
    "DesignView",
    "DesignWidget",
    "ObserverDesign",
    "design_widget",
    "draw",
    "mismatched_plant",
    "path_poses",
]

_PERFORMANCE = tuple(inspect.signature(psi_sweep).parameters[name].default
                     for name in ("disturbance_frequency", "attenuation"))
"""psi_sweep's performance bound on 1 - Q: (disturbance frequency rad/s, attenuation)."""
_FIGSIZE = (11.0, 4.2)
_RE_TICKS = (-1e4, -1e2, -1.0, -1e-2, 0.0, 1e-2, 1.0, 1e2)


def mismatched_plant(plant: LinearPlant, inertia: float, friction: float) -> LinearPlant:
    """``plant`` with every drive's rotor inertia times ``inertia`` and viscous friction times
    ``friction`` (the controller and observer keep the nominal values).

    The plant FMU's drive equation is ``A omega' = tau - C omega + (cable, Coulomb terms)``, so
    its linearized ``omega`` row is that balance divided by ``A``: the whole row (and its
    ``B`` row) scales with ``1/inertia`` and the friction term is put back at ``friction * C``.
    Exact for the linear model (tests compare it with the FMU linearized with the scaled
    ``motor[i].A``, ``motor[i].C``).

    Parameters
    ----------
    plant : LinearPlant
        The plant FMU linearized (its states include ``motor[i].omega``).
    inertia, friction : float
        The real drives' rotor inertia and viscous friction as multiples of the nominal.

    Returns
    -------
    LinearPlant
        A copy with the four ``omega`` rows of ``A`` and ``B`` changed.
    """
    if not (inertia > 0 and friction > 0):
        raise ValueError(f"inertia and friction factors must be positive, not {inertia!r} and "
                         f"{friction!r}")
    robot = CameraRobot.from_fmu_parameters(
        {k: v for k, v in plant.parameters.items() if k != "N_nodes"})
    A, B = plant.A.copy(), plant.B.copy()
    for i in range(4):
        name = f"motor[{i + 1}].omega"
        if name not in plant.state_names:
            raise ValueError(f"the linearized plant has no state {name}: not the plant FMU")
        r = plant.state_names.index(name)
        A[r] /= inertia
        B[r] /= inertia
        A[r, r] += (1.0 - friction) * robot.motor_C[i] / (inertia * robot.motor_A[i])
    return dataclasses.replace(plant, A=A, B=B)


def _speed_model(plant: LinearPlant) -> LinearPlant:
    """The torque -> motor speed part of a linearized plant (its outputs reduced to the four
    ``motor[i].omega``)."""
    rows = [plant.output_names.index(f"motor[{i}].omega") for i in range(1, 5)]
    return dataclasses.replace(plant, C=plant.C[rows], D=plant.D[rows],
                               output_names=[plant.output_names[r] for r in rows])


def path_poses(options: LoopOptions | None = None, per_edge: int = 2) -> dict[str, np.ndarray]:
    """Poses along the loop's path (default the paper's triangle): its waypoints ``p1, p2, ...``
    (a closing waypoint equal to an earlier one is not repeated) and ``per_edge - 1`` evenly
    spaced points on every edge between them, labelled ``"p1-p2 1/2"``.

    Parameters
    ----------
    options : LoopOptions, optional
        The loop whose waypoints make the path.
    per_edge : int
        Intervals per edge (1: the waypoints only).

    Returns
    -------
    dict of str to ndarray
        Label to position (m), in the path's order.
    """
    options = LoopOptions() if options is None else options
    if per_edge < 1:
        raise ValueError(f"per_edge must be at least 1, not {per_edge}")
    points = np.asarray(options.waypoints, dtype=float)
    names: list[str] = []
    for k, p in enumerate(points):
        same = [j for j in range(k) if np.allclose(points[j], p)]
        names.append(names[same[0]] if same else f"p{len(set(names)) + 1}")
    poses: dict[str, np.ndarray] = {}
    for k in range(len(points) - 1):
        poses.setdefault(names[k], points[k])
        for j in range(1, per_edge):
            poses[f"{names[k]}-{names[k + 1]} {j}/{per_edge}"] = (
                points[k] + j / per_edge * (points[k + 1] - points[k]))
    poses.setdefault(names[-1], points[-1])
    return poses


@dataclass(frozen=True)
class Check:
    """One condition of the design at a setting."""

    name: str
    holds: bool
    text: str


@dataclass(frozen=True)
class DesignView:
    """What the design says at one setting (psi, drive mismatch, pose).

    Attributes
    ----------
    psi, inertia, friction : float
        The setting: psi (s), the drive's inertia and friction as multiples of the nominal.
    pose : ndarray
        Platform position (m) the loop is linearized at.
    frequencies : ndarray
        rad/s, the grid of ``delta_q``.
    delta_q : dict of str to ndarray
        ``|Delta(jw) Q(jw)|`` per drive model: the parametric drive at this mismatch
        (``"drive"``, with the sampling delay) and the plant FMU's torque-to-speed models at
        the pose with this mismatch (``"FMU motor i"``).
    hinf_norm : dict of str to float
        ``||Delta Q||inf`` per drive model (``psi_sweep``'s value, not the grid maximum).
    eigenvalues : ndarray or None
        The sampled full loop's eigenvalues mapped to the s-plane, ``log(z) / h`` (1/s; the
        eigenvalues at z = 0 of values held for one step have no image and are left out);
        None when the observer refuses psi.
    growth_rate : float or None
        Their largest real part (1/s) with the tension-memory eigenvalue at z = 1 set aside.
    checks : list of Check
        Each condition, in the order ``dob-design`` reports them.
    stable : bool
        The decisive verdict: the sampled full loop is stable (and the observer accepts psi).
    verdict : str
        One line: ``"stable: "`` and the sampled full loop's growth rate, or ``"unstable: "``
        and the first condition that fails (the observer's refusal, the sampled full loop).
    """

    psi: float
    inertia: float
    friction: float
    pose: np.ndarray
    frequencies: np.ndarray
    delta_q: dict[str, np.ndarray]
    hinf_norm: dict[str, float]
    eigenvalues: np.ndarray | None
    growth_rate: float | None
    checks: list[Check]
    stable: bool
    verdict: str

    def as_dict(self) -> dict:
        """JSON-friendly summary (no curves, no eigenvalues)."""
        return {"psi_s": self.psi, "inertia_factor": self.inertia,
                "friction_factor": self.friction, "pose_m": [float(v) for v in self.pose],
                "hinf_norm_DeltaQ": self.hinf_norm, "growth_rate_1_s": self.growth_rate,
                "stable": self.stable,
                "verdict": self.verdict,
                "checks": [dataclasses.asdict(c) for c in self.checks]}


def _small_gain(name: str, what: str, sweeps: list[dict]) -> Check:
    """The small-gain test (eq. 12) of ``psi_sweep`` at one psi over some drive models: the
    worst norm, continuous and with the Tustin-sampled Q, below 1 (infinite: Delta unstable)."""
    norm = max(sw["worst_norm"][0] for sw in sweeps)
    sampled = max(sw["worst_norm_sampled"][0] for sw in sweeps)
    text = (f"small-gain test (eq. 12), {what}: ||Delta Q||inf = {norm:.3g} (Tustin-sampled "
            f"{sampled:.3g})")
    if not np.isfinite(norm):
        return Check(name, False, f"{text}: fails (Delta is unstable)")
    holds = max(norm, sampled) < 1.0
    return Check(name, holds, f"{text} {'< 1: holds' if holds else '>= 1: fails'}")


def _rejection(sweep: dict) -> Check:
    """``psi_sweep``'s performance bound (the high end of its psi range): 1 - Q attenuates a
    disturbance at its frequency to its attenuation."""
    frequency, attenuation = _PERFORMANCE
    value = sweep["one_minus_q_at_disturbance"][0]
    holds = value <= attenuation
    return Check("disturbance rejection", holds,
                 f"disturbance rejection: |1 - Q| at {frequency:g} rad/s = {value:.3g} "
                 f"{'<=' if holds else '>'} {attenuation:g}")


def _growth_text(g: float) -> str:
    if g <= GROWTH_TOLERANCE:
        return f"stable (largest growth rate {g:.3g} 1/s)"
    return f"grows at {g:.3g} 1/s (doubling time {np.log(2) / g:.3g} s)"


class ObserverDesign:
    """The observer design of a loop (default ``LoopOptions()``: the heavy-cable controller and
    its observer on Table 1's cables, 10 nodes; give few nodes, as notebook 02 does, for a
    redraw well under a second), evaluated setting by setting with the plant linearized once
    per pose.

    Parameters
    ----------
    options : LoopOptions, optional
        The loop: its cable density, damping, nodes (few nodes keep a setting fast), step,
        controller and observer. It must have an observer with a psi.
    frequencies : ndarray, optional
        Grid of the drawn ``|Delta Q|`` curves (rad/s; default 0.1 to 10^4, 400 points).
    """

    def __init__(self, options: LoopOptions | None = None,
                 frequencies: np.ndarray | None = None) -> None:
        self.options = LoopOptions() if options is None else options
        check_designable(self.options)
        self.frequencies = (np.logspace(-1, 4, 400) if frequencies is None
                            else np.asarray(frequencies, dtype=float))
        self.robot = self.options.context().robot
        self._points: dict[tuple[float, ...], OperatingPoint] = {}

    def point(self, pose: np.ndarray) -> OperatingPoint:
        """The loop linearized at rest at ``pose`` (computed once per pose)."""
        key = tuple(float(v) for v in np.asarray(pose, dtype=float))
        if len(key) != 3 or not np.all(np.isfinite(key)):
            raise ValueError(f"pose {list(key)} must be three finite coordinates (m)")
        if key not in self._points:
            self._points[key] = operating_point(np.array(key), self.options)
        return self._points[key]

    def evaluate(self, psi: float, inertia: float = 1.0, friction: float = 1.0,
                 pose: np.ndarray | None = None) -> DesignView:
        """The design at psi (s), the drive's inertia and friction times the nominal, and the
        pose (m; default the path's start).

        Returns
        -------
        DesignView
            The curves, the sampled loop's eigenvalues and the verdict.
        """
        if not (np.isfinite(psi) and psi > 0):
            raise ValueError(f"psi must be a positive number of seconds, not {psi!r}")
        pose = np.asarray(self.options.waypoints[0] if pose is None else pose, dtype=float)
        point = self.point(pose)
        plant = mismatched_plant(point.plant, inertia, friction)
        step = self.options.step
        gn = nominal_drive(self.robot)
        (name, gp), = drive_family(self.robot, step=step, inertia=(inertia,),
                                   friction=(friction,)).items()
        fmu = fmu_models(_speed_model(plant), step)
        models = {"drive": gp, **fmu}
        w = self.frequencies
        delta_q = {k: np.abs(delta_q_response(m, gn, psi, w)) for k, m in models.items()}
        # psi_sweep's numbers at this psi, model by model (its verdict over a family is the
        # conjunction of theirs: the worst norm is below 1 when every one is)
        sweeps = {k: psi_sweep({k: m}, gn, np.array([psi]), step) for k, m in models.items()}
        norms = {k: sw["worst_norm"][0] for k, sw in sweeps.items()}
        checks = self._observer_check(psi)
        eig = growth = None
        if checks[0].holds:
            z = np.linalg.eigvals(loop_matrix(dataclasses.replace(point, plant=plant),
                                              psi=psi, dob=True))
            # growth_rate of the loop from its eigenvalues (a diagonal matrix has them exactly),
            # so the one eigenvalue problem, the costliest step, is solved once
            growth = growth_rate(np.diag(z), step)
            eig = np.log(z[z != 0].astype(complex)) / step  # z = 0: held values, s = -inf
            checks.append(Check("sampled full loop", growth <= GROWTH_TOLERANCE,
                                "sampled full loop (PD closed): " + _growth_text(growth)))
        checks += [_small_gain("small gain, drive", f"drive {name}", [sweeps["drive"]]),
                   _small_gain("small gain, FMU", "the plant FMU's drives at this pose",
                               [sw for k, sw in sweeps.items() if k != "drive"]),
                   _rejection(sweeps["drive"])]
        stable = growth is not None and growth <= GROWTH_TOLERANCE
        verdict = (f"stable: {checks[1].text}" if stable else
                   next(f"unstable: {c.text}" for c in checks if not c.holds))
        return DesignView(float(psi), float(inertia), float(friction), pose, w, delta_q,
                          norms, eig, growth, checks, stable, verdict)

    def _observer_check(self, psi: float) -> list[Check]:
        """The observer's own check of psi at the step (it refuses an unstable one)."""
        try:
            self.options.replace(psi=psi)
        except ValueError as exc:
            return [Check("observer accepts psi", False, f"the observer refuses it: {exc}")]
        return [Check("observer accepts psi", True,
                      f"the observer accepts psi = {psi:.3g} s at the step")]


def draw(view: DesignView, fig: Figure | None = None) -> Figure:
    """Draw ``view``: ``|Delta Q|`` against 1 (left) and the sampled full loop's eigenvalues in
    the s-plane (right), the verdict as the title.

    Parameters
    ----------
    view : DesignView
        What :meth:`ObserverDesign.evaluate` returned.
    fig : matplotlib.figure.Figure, optional
        Drawn into (cleared first); a new one by default.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, NullLocator

    fig = Figure(figsize=_FIGSIZE) if fig is None else fig
    fig.clear()
    left, right = fig.subplots(1, 2)
    for name, mag in view.delta_q.items():
        style = {"lw": 2.0, "color": "C0"} if name == "drive" else {"lw": 0.8, "alpha": 0.8}
        left.loglog(view.frequencies, mag, label=f"{name}: {view.hinf_norm[name]:.3g}",
                    **style)
    left.axhline(1.0, color="k", lw=1.0)
    left.set_xlabel("frequency (rad/s)")
    left.set_ylabel("|Delta(jw) Q(jw)|")
    left.set_title(f"psi = {view.psi:.3g} s, inertia x{view.inertia:g}, friction "
                   f"x{view.friction:g}", fontsize=9)
    left.legend(title="||Delta Q||inf", fontsize=7, title_fontsize=7)
    if view.eigenvalues is not None:
        s = view.eigenvalues
        unstable = s.real > GROWTH_TOLERANCE
        right.plot(s.real[~unstable], s.imag[~unstable], "x", ms=5, color="C0", label="stable")
        right.plot(s.real[unstable], s.imag[unstable], "x", ms=7, color="C3", label="unstable")
        right.axvline(0.0, color="k", lw=0.8)
        right.set_xscale("symlog", linthresh=1e-2)
        right.set_yscale("symlog", linthresh=1.0)
        # every other decade: symlog's own ticks crowd the left half
        right.set_xticks([x for x in _RE_TICKS if np.abs(s.real).max() * 10 >= abs(x)])
        right.set_title(f"sampled full loop at pose {np.round(view.pose, 2).tolist()} m: "
                        f"largest growth rate {view.growth_rate:.3g} 1/s", fontsize=9)
        right.legend(fontsize=7)
    else:
        right.text(0.5, 0.5, "no loop: the observer refuses this psi", ha="center",
                   transform=right.transAxes)
    # plain tick labels and no minor ticks: mathtext labels and the log axes' minor ticks
    # were two thirds of a redraw
    plain = FuncFormatter(lambda x, _pos: f"{x:g}")
    for ax in (left, right):
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(plain)
            axis.set_minor_locator(NullLocator())
        ax.grid(True, lw=0.3, alpha=0.5)
    right.set_xlabel("Re s = ln|z| / h (1/s)")
    right.set_ylabel("Im s (rad/s)")
    fig.suptitle(view.verdict, fontsize=9, color="C2" if view.stable else "C3")
    fig.subplots_adjust(left=0.085, right=0.98, bottom=0.12, top=0.86, wspace=0.25)
    return fig


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return buf.getvalue()


@dataclass
class DesignWidget:
    """The interactive design: its sliders (``controls`` by name: ``psi``, ``inertia``,
    ``friction``, ``pose``), the whole UI (``ui``; the panel itself displays as it in a
    notebook), the last view and figure drawn, and the widgets showing them (``image``, the
    figure as PNG; ``verdict``, HTML). Setting a slider's ``value`` redraws them."""

    design: ObserverDesign
    controls: dict
    ui: object
    figure: Figure
    view: DesignView | None = None
    image: object = None
    verdict: object = None
    redraw: Callable[..., None] | None = None

    def _repr_mimebundle_(self, **kwargs: object) -> dict:
        return self.ui._repr_mimebundle_(**kwargs)


def design_widget(design: ObserverDesign | None = None, psi: float | None = None,
                  poses: dict[str, np.ndarray] | None = None) -> DesignWidget:
    """ipywidgets sliders for psi (log scale), the drive inertia and friction mismatch and the
    pose, around :meth:`ObserverDesign.evaluate` and :func:`draw`.

    Parameters
    ----------
    design : ObserverDesign, optional
        The design to explore (default :class:`ObserverDesign`'s).
    psi : float, optional
        Initial psi (s); default the loop's own.
    poses : dict of str to ndarray, optional
        The poses the pose slider offers (default :func:`path_poses` of the loop).

    Returns
    -------
    DesignWidget
        Drawn once at the initial setting; a change of any slider redraws it.
    """
    import ipywidgets as widgets  # optional: only the UI needs it
    from matplotlib.figure import Figure

    design = ObserverDesign() if design is None else design
    poses = path_poses(design.options) if poses is None else poses
    psi = float(design.options.param("obs.psi") if psi is None else psi)
    if not psi > 0:
        raise ValueError(f"psi must be a positive number of seconds, not {psi!r}")
    style = {"description_width": "130px"}
    layout = widgets.Layout(width="480px")
    common = {"continuous_update": False, "style": style, "layout": layout}
    controls = {
        # 1 ms to 3 s, wider when the initial psi lies outside (the slider would clamp it)
        "psi": widgets.FloatLogSlider(value=psi, base=10, min=min(-3.0, np.log10(psi) - 0.5),
                                      max=max(0.5, np.log10(psi) + 0.5), step=0.05,
                                      description="psi (s)", readout_format=".3g", **common),
        "inertia": widgets.FloatSlider(value=1.0, min=0.5, max=2.0, step=0.05,
                                       description="drive inertia (x)", **common),
        "friction": widgets.FloatSlider(value=1.0, min=0.5, max=2.0, step=0.05,
                                        description="drive friction (x)", **common),
        "pose": widgets.SelectionSlider(options=list(poses), description="pose on the path",
                                        **common),
    }
    image = widgets.Image(format="png")
    verdict = widgets.HTML()
    panel = DesignWidget(design, controls, widgets.VBox([*controls.values(), verdict, image]),
                         Figure(figsize=_FIGSIZE), image=image, verdict=verdict)

    def redraw(_change: object = None) -> None:
        view = design.evaluate(controls["psi"].value, controls["inertia"].value,
                               controls["friction"].value, poses[controls["pose"].value])
        panel.view = view
        draw(view, panel.figure)
        image.value = _png(panel.figure)
        colour = "green" if view.stable else "firebrick"
        verdict.value = (f"<b style='color:{colour}'>{html.escape(view.verdict)}</b><ul>"
                         + "".join(f"<li>{'&#10003;' if c.holds else '&#10007;'} "
                                   f"{html.escape(c.text)}</li>" for c in view.checks)
                         + "</ul>")

    panel.redraw = redraw
    for control in controls.values():
        control.observe(redraw, names="value")
    redraw()
    return panel

