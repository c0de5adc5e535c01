"""The paper's experiment matrix and its report: ``report.md``, our numbers beside the paper's
and each figure where it is discussed, and the same in one file, ``report.html``.

Runs (both cable densities): every planner with the paper's PD modified feed-forward
controller (eq. 10), and quintic with its observer added (the hybrid controller); for the light
cables, quintic with and without the observer under the disturbances the observer exists for (a
1 N m torque disturbance at every motor, and a gust with speed-measurement noise). The planners
are compared with the robust PD feed-forward controller; the observer is judged on quintic.
Beside them, quintic rows of further controllers: by default the heavy-cable controller (the
default of ``cablecam run``), without and with the observer, on the clean plant and with drive
friction (0.3 N m Coulomb and twice the nominal viscous friction). And the robustness of the
default controller (:mod:`analysis.study.robustness`): the named set of plant mismatches on the
paper's path at every density, in the same process pool.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import NamedTuple

import numpy as np

from analysis.study.figures import RUN_FIGURES, compare_planners, compare_tracking, run_figures
from analysis.study.metrics import loop_metrics
from analysis.study.report_document import (
    BulletList,
    Document,
    Figure,
    Heading,
    Paragraph,
    Table,
    from_markdown,
)
from analysis.study.robustness import Case, case_index, robustness_cases, row, run_case
from analysis.study.robustness import report as robustness_report
from analysis.study.statics import equilibrium_report
from analysis.study.timing import median_time
from cosim.control.element import load_element
from cosim.engine.fmu_cache import model_description
from cosim.loop.assembly import LoopRun, run_closed_loop
from cosim.loop.options import LoopOptions
from cosim.robot.trajectory import PLANNERS, paper_triangle, plan
from fmus import plant_fmu

__all__ = ["PAPER", "experiment_matrix", "planner_times", "reproduce", "robustness_matrix"]

PAPER = {"turning_none_m": (0.1138, 0.1111), "turning_quintic_m": (0.0129, 0.0159),
         "mean_without_dob_m": 0.16, "mean_with_dob_m": 0.04,
         "planner_time_s": {"parabolic": 0.33, "cubic": 0.48, "quintic": 0.68}}
DENSITIES = (0.0456, 0.456)
PAPER_LOOP = {"controller": "paper", "observer": "dob"}
EXTRA_CONTROLLERS = ("heavy",)
FRICTION = {"drive_friction": 0.3, "plant_parameters": {"motor[*].C": 2 * 1.88e-4}}
"""The drive friction of the extra controllers' friction rows (the plant only)."""
WHY_OURS_DIFFER = (
    "The observer acts at the drives (eqs. 11-13): it cancels what differs from the feed-"
    "forward at each winch. In the pure model-mismatch scenario the drives already deliver "
    "the commanded tension closely; the remaining error is made on the platform side of the "
    "cables (their swing and inertia), which a drive-level observer cannot see, so it does "
    "not cut the true error there. Against the disturbances it exists for (torque "
    "disturbance, drive mismatch) it does.",
    "With psi of 0.05-0.1 s our observer let interior cable segments chatter slack (its "
    "compensation reaches the cable-stretch modes); at psi = 0.3 s every segment stays taut "
    "on the light cables, as the eigenvalue check of the observer loop on the FMU-linearized "
    "plant predicts. With Table 1's heavy cables that check needs psi >= 0.63 s, and even at "
    "1 s the observer makes the error worse than without it (large-signal effects of 6-7 m of"
    " sag).",
    "What the observer does do at rest (cablecam dob-design, the sampled loop linearized as "
    "it runs): the PD loop alone has a slowly growing mode near 3 rad/s (about 0.1 1/s at "
    "p1-p3, confirmed in the co-simulation), which a 20 s run hardly shows; the observer "
    "removes it for psi near 0.2-0.4 s (light cables) and slows it tenfold with Table 1's "
    "cables.",
    "The paper's controller treats the cables as static. Table 1's cables weigh twice the "
    "platform and their first transverse modes (2-5 rad/s) are all but undamped, so every "
    "edge leaves them swinging, and the swing moves the platform by decimetres. The heavy-"
    "cable controller feeds forward lengths and torques from a model of the swinging cables "
    "(the plant FMU's own equations with the nominal parameters) under stiff collocated winch"
    " servos: millimetres at both densities, where its drive-level observer has only friction"
    " left to remove ({friction}). Where it removes less, the friction's sign change at every"
    " winch reversal kicks the all but undamped cables into a swing faster than Q (psi "
    "0.3 s) follows.",
    "Table 1's 0.456 kg/m cables sag by metres ({sag}): the "
    "rigid feed-forward with a parabolic weight correction is off by up to 20 % in tension, "
    "so the errors are decimetres to metres; a real 3 mm steel rope (0.0456 kg/m) behaves as "
    "the paper describes.",
)
"""The report's section "Why ours differ", one item each; ``{friction}`` is what this run's
friction rows measured (:func:`_friction_ratios`), ``{sag}`` the plant's statics at p1
(:func:`_table1_sag`)."""


def experiment_matrix(densities: tuple[float, ...] = DENSITIES,
                      planners: tuple[str, ...] = PLANNERS,
                      controllers: tuple[str, ...] = EXTRA_CONTROLLERS
                      ) -> dict[str, LoopOptions]:
    """Named runs of the report; each of ``controllers`` (plug-in specs) adds quintic rows at
    every density: without an observer, and with the loop's default observer (else the
    paper's) when the controller writes what it reads, on the clean plant and with
    :data:`FRICTION`."""
    runs = {}
    for rho in densities:
        for p in planners:
            runs[f"{p} nodob rho={rho:g}"] = LoopOptions(planner=p, dob=False, cable_density=rho,
                                                         **PAPER_LOOP)
        runs[f"quintic dob rho={rho:g}"] = LoopOptions(planner="quintic", dob=True,
                                                       cable_density=rho, **PAPER_LOOP)
        for spec in controllers:
            name = load_element(spec).__qualname__
            for tag, plant in (("", {}), (" friction", FRICTION)):
                runs[f"{name} quintic{tag} rho={rho:g}"] = LoopOptions(
                    controller=spec, observer=None, cable_density=rho, **plant)
                for observer in (LoopOptions.model_fields["observer"].default, "dob"):
                    try:  # the default observer, else the paper's
                        runs[f"{name} quintic dob{tag} rho={rho:g}"] = LoopOptions(
                            controller=spec, observer=observer, cable_density=rho, **plant)
                        break
                    except ValueError:  # it does not write what this observer reads
                        continue
    light = min(densities)
    for dob in (True, False):
        tag = "dob" if dob else "nodob"
        runs[f"quintic {tag} torque rho={light:g}"] = LoopOptions(
            dob=dob, cable_density=light, torque_disturbance=1.0, **PAPER_LOOP)
        runs[f"quintic {tag} gust+noise rho={light:g}"] = LoopOptions(
            dob=dob, cable_density=light, gust=60.0, noise=0.02, **PAPER_LOOP)
    return runs


def robustness_matrix(densities: tuple[float, ...] = DENSITIES
                      ) -> dict[str, tuple[float, Case, LoopOptions]]:
    """The robustness section's runs by name: the named set of the default controller on the
    paper's path at each density, as (density, case, options)."""
    index = case_index(("paper",))
    return {f"robustness rho={rho:g} | {name}": (rho, index[name], opts)
            for rho in densities
            for name, opts in robustness_cases(LoopOptions(cable_density=rho)).items()}


def _run(options: dict) -> tuple[dict, LoopRun]:
    """One run of the matrix and its metrics (in a worker: the main process only draws)."""
    run = run_closed_loop(LoopOptions(**options))
    return loop_metrics(run), run


PLANNER_REPEAT = 51
"""Timed calls per planner (after :data:`PLANNER_WARMUP` untimed ones); the median is reported,
as in ``benchmarks/planners.py``."""
PLANNER_WARMUP = 3
"""Untimed calls per planner first (a cold call, with its first allocations, is slower)."""


def planner_times(repeat: int = PLANNER_REPEAT, warmup: int = PLANNER_WARMUP
                  ) -> dict[str, float]:
    """Time to plan the triangle and sample it at 1 kHz (s), per planner: the median wall
    time of ``repeat`` calls after ``warmup`` untimed ones
    (:func:`~analysis.study.timing.median_time`)."""
    waypoints, durations = paper_triangle()
    t = np.arange(0.0, float(np.sum(durations)) + 5e-4, 1e-3)
    return {p: median_time(lambda p=p: plan(waypoints, durations, p).sample(t), repeat,
                           warmup)[0]
            for p in PLANNERS}


def reproduce(out: Path, densities: tuple[float, ...] = DENSITIES,
              planners: tuple[str, ...] = PLANNERS, workers: int | None = None,
              controllers: tuple[str, ...] = EXTRA_CONTROLLERS, progress: bool = False,
              robustness: bool = True) -> dict:
    """Run the matrix (in parallel processes), write ``report.md``, ``report.html`` (the same
    report in one file, its figures inlined), ``summary.json`` and the figures into ``out``,
    and return the metrics by run name. ``controllers`` (plug-in specs,
    ``package.module:Class``, or built-in names) add rows of their own; ``progress`` shows a
    progress bar of the finished runs on stderr; ``robustness`` adds the robustness section
    (:func:`robustness_matrix`, its rows also in ``robustness.json``)."""
    matrix = experiment_matrix(densities, planners, controllers)
    study = robustness_matrix(densities) if robustness else {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or min(len(matrix), os.cpu_count() or 1)
    jobs = [job for job in _figure_jobs(densities, planners, controllers, out)
            if set(job.needs) <= set(matrix)]  # a controller without an observer row: no figure
    figures: list[list[Path]] = [[] for _ in jobs]
    metrics, runs, robust = {}, {}, {}
    plant_fmu()  # built and its model description parsed here: forked workers inherit both
    model_description(plant_fmu())
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_run, o.as_dict()): name for name, o in matrix.items()}
        # after the matrix: its figures are drawn while these run
        futures.update({pool.submit(run_case, o.as_dict()): name
                        for name, (_, _, o) in study.items()})
        done = as_completed(futures)
        if progress:
            from tqdm import tqdm

            done = tqdm(done, total=len(futures), unit="run", desc="reproduce")
        for future in done:  # each figure drawn once its runs are in, while the rest run
            name = futures[future]
            if name in study:
                robust[name] = future.result()
                continue
            metrics[name], runs[name] = future.result()
            for k, job in enumerate(jobs):
                if not figures[k] and name in job.needs and all(n in runs for n in job.needs):
                    figures[k] = job.draw(*(runs[n] for n in job.needs))
    metrics = {name: metrics[name] for name in matrix}  # the matrix's order
    (out / "summary.json").write_text(json.dumps(metrics, indent=2))
    names = [load_element(spec).__qualname__ for spec in controllers]
    drawn = [(job, path) for job, paths in zip(jobs, figures, strict=True) for path in paths]
    rows = _robustness_rows(study, robust) if study else {}
    if rows:
        (out / "robustness.json").write_text(json.dumps(rows, indent=1))
    _report(metrics, densities, planners, planner_times(), drawn, out, names, rows).write(out)
    return metrics


def _robustness_rows(study: dict[str, tuple[float, Case, LoopOptions]], metrics: dict
                     ) -> dict[str, dict[str, dict]]:
    """The robustness runs' rows by density (as text, the JSON key) and case name."""
    rows: dict[str, dict[str, dict]] = {}
    for name, (rho, case, opts) in study.items():
        rows.setdefault(f"{rho:g}", {})[name.partition(" | ")[2]] = row(case, opts,
                                                                        metrics[name])
    return rows


def _robustness_section(rows: dict[str, dict[str, dict]]) -> str:
    ctrl = LoopOptions()
    lines = ["", "## Robustness of the default controller", "",
             f"The default controller ({ctrl.controller.rpartition(':')[2]} with "
             f"{ctrl.observer.rpartition(':')[2]}) on plants that differ from its nominal "
             "model, on the paper's path: the named set of `cablecam robustness` (each "
             "mismatch alone, all at half size together), the verdict against its limits. "
             "Every row also in `robustness.json`; `cablecam robustness --paths all` runs "
             "the other paths and the error against the mismatch size.", ""]
    for rho, by_case in rows.items():
        lines.append(robustness_report(by_case, float(rho), heading="###"))
    return "\n".join(lines)


class FigureJob(NamedTuple):
    """One of the report's figures: the runs it needs, how it is drawn from them (the files
    it writes), the report's section it belongs to and its caption(s) by file name."""

    needs: list[str]
    draw: Callable[..., list[Path]]
    section: str
    captions: dict[str, str]


SECTIONS = ("planners", "observer", "disturbance", "controllers")
"""The sections of the report that show figures, in its order (:class:`FigureJob`)."""


def _figure_jobs(densities: tuple[float, ...], planners: tuple[str, ...],
                 controllers: tuple[str, ...], out: Path) -> list[FigureJob]:
    """The report's figures, in its order within each section."""
    jobs: list[FigureJob] = []
    corners = np.cumsum(LoopOptions(**PAPER_LOOP).durations)[:-1]
    at = " and ".join(f"p{k + 2} (t = {c:g} s)" for k, c in enumerate(corners))

    def tracking(labels: list[str], path: Path) -> Callable[..., list[Path]]:
        return lambda *runs: [compare_tracking(list(runs), labels, path)]

    def job(needs, draw, section, path: Path, caption: str) -> FigureJob:
        return FigureJob(needs, draw, section, {path.name: caption})

    for rho in densities:
        tag = f"rho={rho:g}"
        path = out / f"fig5_planners_{tag}.png"
        jobs.append(job([f"{p} nodob {tag}" for p in planners], lambda *runs, path=path: [
            compare_planners(list(runs), path)], "planners", path,
            f"Paper Fig. 5, {rho:g} kg/m: the pulley-end tension (top) and unstretched length "
            f"(bottom) of each cable with each planner ({', '.join(planners)}), the paper's "
            "controller without the observer. Look at the corners: without transition "
            "planning the tensions jump; the higher the planner's order, the smoother they "
            "change."))
        if "none" in planners and "quintic" in planners:
            path = out / f"fig7_tracking_{tag}.png"
            jobs.append(job([f"none nodob {tag}", f"quintic nodob {tag}"], tracking(
                ["without transition planning", "quintic"], path), "planners", path,
                f"Paper Fig. 7, {rho:g} kg/m: the horizontal path (left) and the true "
                "tracking error (right) without transition planning and with quintic. Look "
                f"at the overshoot at the corners, {at}."))
        if "quintic" in planners:
            path = out / f"fig8_dob_{tag}.png"
            jobs.append(job([f"quintic nodob {tag}", f"quintic dob {tag}"], tracking(
                ["PD feed-forward", "PD feed-forward + observer"], path), "observer", path,
                f"Paper Fig. 8, {rho:g} kg/m: the paper's controller without and with its "
                "observer on the clean plant (quintic). The paper's observer cuts the error "
                f"{PAPER['mean_without_dob_m'] / PAPER['mean_with_dob_m']:.1f}x; look at "
                "whether ours lowers the curve, and where."))
        for spec in controllers:
            name = load_element(spec).__qualname__
            if "quintic" in planners:
                path = out / f"controllers_{name}_{tag}.png"
                jobs.append(job([f"quintic dob {tag}", f"{name} quintic dob {tag}"], tracking(
                    ["paper: eq. 10 + observer", f"{name} + observer"], path), "controllers",
                    path, f"The paper's controller and {name}, each with its observer, "
                    f"{rho:g} kg/m (quintic): paths (left) and true tracking errors (right); "
                    "both errors on one axis: the gap between them is what the "
                    "controller makes of the swinging cables."))
    light = min(densities)
    folder = out / "fig6_9_quintic_dob_torque"
    about = (f"Paper Figs. 6 and 9: the paper's controller with its observer, quintic, "
             f"{light:g} kg/m, under a torque disturbance at every motor. ")
    jobs.append(FigureJob([f"quintic dob torque rho={light:g}"],
                          lambda run: run_figures(run, folder), "disturbance",
                          {n: about + c for n, c in RUN_FIGURES.items()}))
    return jobs


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.4f}"


def _value(metrics: dict, name: str, key: str):
    """``metrics[name][key]``, or None for a run not in the matrix or failed before it."""
    return metrics.get(name, {}).get(key)


def _num(x: float | None, digits: int = 4) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _pair(xs: list | None) -> str:
    return "–" if xs is None else " / ".join(_fmt(x) for x in xs)


def _ratio(a: float | None, b: float | None) -> str:
    return f"{a / b:.1f}x" if a and b else "–"


def _paper_table(metrics: dict, densities, times: dict) -> Table:
    """The paper's numbers beside ours: one row per quantity, one column per density."""
    def per_rho(f: Callable[[str], str]) -> tuple[str, ...]:
        return tuple(f(f"rho={rho:g}") for rho in densities)

    def turning(planner: str) -> Callable[[str], list | None]:
        return lambda tag: _value(metrics, f"{planner} nodob {tag}", "turning_point_errors_m")

    def mean(run: str) -> Callable[[str], float | None]:
        return lambda tag: _value(metrics, f"quintic {run} {tag}", "mean_error_m")

    none_p, quin_p = PAPER["turning_none_m"], PAPER["turning_quintic_m"]
    without, with_ = PAPER["mean_without_dob_m"], PAPER["mean_with_dob_m"]
    paper_planners = PAPER["planner_time_s"]
    rows = [
        ("turning-point errors p2 / p3 without transition planning (m)", _pair(none_p),
         *per_rho(lambda tag: _pair(turning("none")(tag)))),
        ("turning-point errors p2 / p3 with quintic planning (m)", _pair(quin_p),
         *per_rho(lambda tag: _pair(turning("quintic")(tag)))),
        ("quintic planning cuts them, p2 / p3",
         " / ".join(_ratio(a, b) for a, b in zip(none_p, quin_p, strict=True)),
         *per_rho(lambda tag: " / ".join(
             _ratio(a, b) for a, b in zip(turning("none")(tag) or [None] * 2,
                                          turning("quintic")(tag) or [None] * 2, strict=True)))),
        ("mean error, quintic, PD feed-forward (m)", f"{without:g}",
         *per_rho(lambda tag: _num(mean("nodob")(tag)))),
        ("mean error, quintic, PD feed-forward + observer (m)", f"{with_:g}",
         *per_rho(lambda tag: _num(mean("dob")(tag)))),
        ("the observer cuts it", _ratio(without, with_),
         *per_rho(lambda tag: _ratio(mean("nodob")(tag), mean("dob")(tag)))),
        ("planning time, " + " / ".join(paper_planners) + " (any density)",
         " / ".join(f"{s:g} s" for s in paper_planners.values()),
         " / ".join(f"{1e3 * times[p]:.2f}" for p in paper_planners) + " ms",
         *("as left",) * (len(densities) - 1)),
    ]
    return Table(("quantity", "paper", *(f"ours, {rho:g} kg/m" for rho in densities)),
                 tuple(rows), "The paper's numbers beside ours (– : not in this run's "
                 "matrix). The turning-point error is the largest |X - X_d| within 1 s of the "
                 "time the platform should pass the corner; the paper's planning times are "
                 "seconds and it does not say what they cover, ours are milliseconds of "
                 "planning and sampling at 1 kHz.")


def _table1_sag(nodes: int) -> str:
    """The two largest sags at p1 with Table 1's cables, as the plant FMU's statics give them
    (``nodes`` per cable, the runs' own)."""
    sag = equilibrium_report(n_nodes=nodes).cables["sag"]
    k = np.argsort(sag)[-2:]
    return (f"{sag[k[0]]:.1f} and {sag[k[1]]:.1f} m at p1 on cables {k[0] + 1} and {k[1] + 1}, "
            "the plant's statics")


def _friction_ratios(metrics: dict, densities, controllers: list[str]) -> str:
    """What the first further controller's observer does in this run: the mean error without
    over with it, with drive friction and on the clean plant, per density."""
    def ratio(name: str, fr: str, rho: float) -> float | None:
        a, b = (_value(metrics, f"{name} quintic{o}{fr} rho={rho:g}", "mean_error_m")
                for o in ("", " dob"))
        return a / b if a and b else None

    for name in controllers:
        parts = [f"{rho:g} kg/m: {f:.1f}x with drive friction, {c:.2f} on the clean plant"
                 for rho in densities
                 for f, c in [(ratio(name, " friction", rho), ratio(name, "", rho))]
                 if f is not None and c is not None]
        if parts:
            return (f"in this run the mean error without its observer over with it, {name}, "
                    + "; ".join(parts))
    return "this run has no friction rows of it"


def _controllers_table(metrics: dict, densities, controllers: list[str]) -> Table:
    """The paper's controller and each further one, without and with the observer, side by
    side: one column per controller and observer, rows per density."""
    columns = [("paper's PD feed-forward", "quintic nodob{fr} {tag}", False),
               ("paper's PD feed-forward + observer", "quintic dob{fr} {tag}", False)]
    for name in controllers:
        columns += [(name, name + " quintic{fr} {tag}", True),
                    (f"{name} + observer", name + " quintic dob{fr} {tag}", True)]
    quantities = [("mean error (m)", "mean_error_m", "", _num),
                  ("max error (m)", "max_error_m", "", _num),
                  ("turning-point errors p2 / p3 (m)", "turning_point_errors_m", "", _pair),
                  ("mean error, drive friction (m)", "mean_error_m", " friction", _num),
                  ("min tension (N)", "tension_min_N", "", lambda x: _num(x, 1)),
                  ("slack (% of the time)", "slack_fraction", "",
                   lambda x: _num(None if x is None else 100 * x, 1))]
    rows = []
    for rho in densities:
        tag = f"rho={rho:g}"
        for label, key, fr, show in quantities:
            # the paper's controller has no friction rows
            rows.append((f"{rho:g} kg/m: {label}", *(
                show(_value(metrics, run.format(fr=fr, tag=tag), key) if fr == "" or extra
                     else None) for _, run, extra in columns)))
    return Table(("quantity", *(c[0] for c in columns)), tuple(rows),
                 "The controllers side by side on the quintic path (– : not run): the "
                 "paper's eq. (10) and " + (", ".join(controllers) or "no further controller")
                 + ", each without and with its observer; the friction rows add "
                 f"{FRICTION['drive_friction']:g} N m Coulomb friction at every drive and the "
                 "viscous `" + ", ".join(f"{k} = {v:g}" for k, v in
                                         FRICTION["plant_parameters"].items())
                 + "` (twice the nominal; the plant only).")


def _observer_lines(metrics: dict, densities) -> BulletList:
    """What the paper's observer does on the clean plant, per density (beside its Fig. 8)."""
    items = []
    for rho in densities:
        runs = [metrics.get(f"quintic {o} rho={rho:g}") for o in ("nodob", "dob")]
        if None in runs or "mean_error_m" not in runs[0] or "mean_error_m" not in runs[1]:
            continue
        a, b = (r["mean_error_m"] for r in runs)
        items.append(f"{rho:g} kg/m: mean error without the observer {a:.4f} m, with it "
                     f"{b:.4f} m (paper {PAPER['mean_without_dob_m']:g} vs "
                     f"{PAPER['mean_with_dob_m']:g} m): ratio {a / b:.2f}; with the observer "
                     f"some segment is slack {100 * runs[1]['slack_fraction']:.1f} % of the "
                     "time.")
    return BulletList(tuple(items) or ("No quintic runs in this matrix.",))


def _disturbance_table(metrics: dict, light: float) -> Table:
    rows = []
    for dist in ("torque", "gust+noise"):
        runs = [metrics.get(f"quintic {o} {dist} rho={light:g}") for o in ("nodob", "dob")]
        m = runs[0] or runs[1] or {}
        what = {"torque": f"a {m.get('torque_disturbance_Nm', 0):g} N m torque step at every "
                          "motor",
                "gust+noise": f"a {m.get('gust_N', 0):g} N gust along x and "
                              f"{m.get('noise_rad_s', 0):g} rad/s motor-speed noise"}[dist]
        a, b = (None if r is None else r.get("mean_error_m") for r in runs)
        rows.append((what, _num(a), _num(b), _ratio(a, b)))
    return Table(("disturbance", "mean error without the observer (m)",
                  "with the observer (m)", "the observer cuts it"), tuple(rows),
                 f"The paper's controller under the disturbances its observer exists for "
                 f"(quintic, {light:g} kg/m).")


def _all_runs_table(metrics: dict) -> Table:
    head = ("run", "turning errors (m)", "mean (m)", "max (m)", "final (m)", "T min (N)",
            "T max (N)", "max |tau| (N m)", "max dT/step (N)", "slack %", "done")
    rows = []
    for name, m in metrics.items():
        if "mean_error_m" not in m:  # failed before its first sample
            rows.append((name, *("–",) * (len(head) - 2), "no"))
            continue
        rows.append((name, _pair(m["turning_point_errors_m"]), _num(m["mean_error_m"]),
                     _num(m["max_error_m"]), _num(m["final_error_m"]),
                     _num(m["tension_min_N"], 1), _num(m["tension_max_N"], 1),
                     _num(m["torque_max_abs_Nm"], 2), _num(m["max_tension_step_N"], 2),
                     _num(100 * m["slack_fraction"], 1), "yes" if m["completed"] else "no"))
    return Table(head, tuple(rows), "Every run of the matrix (also in `summary.json`).")


def _report(metrics: dict, densities, planners, times: dict,
            figures: list[tuple[FigureJob, Path]], out: Path, controllers: list[str] = (),
            robustness: dict | None = None) -> Document:
    """The report as a document: ``figures`` (each drawn file with its job) shown in their
    sections, ``robustness`` (rows of :func:`_robustness_rows`) its last section."""
    d = LoopOptions(**PAPER_LOOP)
    psis = " / ".join(f"{LoopOptions(cable_density=rho, **PAPER_LOOP).param('obs.psi'):g} s "
                      f"({rho:g} kg/m)" for rho in densities)

    def shown(section: str) -> list[Figure]:
        return [Figure(path.relative_to(out), job.captions[path.name])
                for job, path in figures if job.section == section]

    doc = Document()
    doc.add(Heading("cablecam: the paper's experiments, reproduced", 1),
            Paragraph("The paper's rows run its controller, eq. (10), and its observer; further "
                      "controllers (" + (", ".join(controllers) or "none") + ") add their own "
                      "rows (quintic, without and with the observer, clean plant and drive "
                      "friction)."),
            Paragraph(f"Triangle p1 -> p2 -> p3 -> p1 "
                      f"({'/'.join(f'{t:g}' for t in d.durations)} s), "
                      f"{1e3 * d.step:g} ms communication step, plant FMU with {d.nodes} nodes "
                      f"per cable, cable damping {d.cable_damping:g} N s/m, "
                      f"{d.param('ctrl.measure')} measurement, paper's observer psi {psis} "
                      "from the eigenvalue check of `cablecam dob-design`, platform loop "
                      f"{d.param('ctrl.bandwidth'):g} rad/s; the heavy-cable controller's "
                      f"observer psi {LoopOptions().param('obs.psi'):g} s (the same check). "
                      "Errors are |X - X_d| of the true platform position."),
            Heading("Beside the paper"),
            _paper_table(metrics, densities, times),
            Paragraph("Planner computation (plan the triangle and sample it at 1 kHz), the "
                      f"median of {PLANNER_REPEAT} calls after {PLANNER_WARMUP} untimed ones: "
                      + ", ".join(f"{p} {1e3 * s:.2f} ms" for p, s in times.items())
                      + " (`benchmarks/planners.py` splits it into planning and sampling)."),
            Heading("Transition planning"),
            Paragraph("The planners shape how the platform enters and leaves each corner. "
                      "Each runs with the paper's controller and without the observer, so "
                      "that only the planner differs."),
            *shown("planners"),
            Heading("The disturbance observer"),
            Paragraph("The observer estimates, at each drive, what differs from the "
                      "feed-forward and cancels it: on the clean plant (a model mismatch "
                      "only) and under the disturbances it exists for."),
            _observer_lines(metrics, densities),
            *shown("observer"))
    doc.add(_disturbance_table(metrics, min(densities)),
            *shown("disturbance"),
            Heading("The controllers side by side"),
            Paragraph("The paper's controller treats the cables as static; the heavy-cable "
                      "controller (the default of `cablecam run`) feeds forward the lengths "
                      "and torques of a model of the swinging cables (why: the section "
                      "\"Why ours differ\")."),
            _controllers_table(metrics, densities, controllers),
            *shown("controllers"),
            Heading("Why ours differ"),
            BulletList(tuple(item.format(
                friction=_friction_ratios(metrics, densities, controllers),
                sag=_table1_sag(d.nodes)) for item in WHY_OURS_DIFFER)),
            Heading("Every run"),
            _all_runs_table(metrics))
    if robustness:
        doc.add(*from_markdown(_robustness_section(robustness)))
    return doc
