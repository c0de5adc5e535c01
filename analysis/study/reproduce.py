"""The paper's experiment matrix and a report of our numbers beside the paper's.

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
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from analysis.study.figures import compare_planners, compare_tracking, run_figures
from analysis.study.metrics import loop_metrics
from analysis.study.robustness import Case, case_index, robustness_cases, row, run_case
from analysis.study.robustness import report as robustness_report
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


def planner_times() -> dict[str, float]:
    """Time to plan the triangle and sample it at 1 kHz (s), per planner."""
    waypoints, durations = paper_triangle()
    t = np.arange(0.0, float(np.sum(durations)) + 5e-4, 1e-3)
    out = {}
    for p in PLANNERS:
        start = time.perf_counter()
        plan(waypoints, durations, p).sample(t)
        out[p] = time.perf_counter() - start
    return out


def reproduce(out: Path, densities: tuple[float, ...] = DENSITIES,
              planners: tuple[str, ...] = PLANNERS, workers: int | None = None,
              controllers: tuple[str, ...] = EXTRA_CONTROLLERS, progress: bool = False,
              robustness: bool = True) -> dict:
    """Run the matrix (in parallel processes), write ``report.md``, ``summary.json`` and the
    figures into ``out``, and return the metrics by run name. ``controllers`` (plug-in specs,
    ``package.module:Class``, or built-in names) add rows of their own; ``progress`` shows a
    progress bar of the finished runs on stderr; ``robustness`` adds the robustness section
    (:func:`robustness_matrix`, its rows also in ``robustness.json``)."""
    matrix = experiment_matrix(densities, planners, controllers)
    study = robustness_matrix(densities) if robustness else {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or min(len(matrix), os.cpu_count() or 1)
    jobs = [(needs, draw) for needs, draw in _figure_jobs(densities, planners, controllers, out)
            if set(needs) <= set(matrix)]  # a controller without an observer row: no figure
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
            for k, (needs, draw) in enumerate(jobs):
                if not figures[k] and name in needs and all(n in runs for n in needs):
                    figures[k] = draw(*(runs[n] for n in needs))
    metrics = {name: metrics[name] for name in matrix}  # the matrix's order
    (out / "summary.json").write_text(json.dumps(metrics, indent=2))
    names = [load_element(spec).__qualname__ for spec in controllers]
    report = _report(metrics, densities, planners, planner_times(),
                     [p for paths in figures for p in paths], out, names)
    if study:
        rows = _robustness_rows(study, robust)
        (out / "robustness.json").write_text(json.dumps(rows, indent=1))
        report += _robustness_section(rows)
    (out / "report.md").write_text(report)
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


def _figure_jobs(densities: tuple[float, ...], planners: tuple[str, ...],
                 controllers: tuple[str, ...], out: Path
                 ) -> list[tuple[list[str], Callable[..., list[Path]]]]:
    """The report's figures, in its order: (the runs each needs, drawing it from them)."""
    jobs: list[tuple[list[str], Callable[..., list[Path]]]] = []

    def tracking(labels: list[str], path: Path) -> Callable[..., list[Path]]:
        return lambda *runs: [compare_tracking(list(runs), labels, path)]

    for rho in densities:
        tag = f"rho={rho:g}"
        jobs.append(([f"{p} nodob {tag}" for p in planners], lambda *runs, tag=tag: [
            compare_planners(list(runs), out / f"fig5_planners_{tag}.png")]))
        if "none" in planners and "quintic" in planners:
            jobs.append(([f"none nodob {tag}", f"quintic nodob {tag}"], tracking(
                ["without transition planning", "quintic"], out / f"fig7_tracking_{tag}.png")))
        if "quintic" in planners:
            jobs.append(([f"quintic nodob {tag}", f"quintic dob {tag}"], tracking(
                ["PD feed-forward", "PD feed-forward + observer"], out / f"fig8_dob_{tag}.png")))
        for spec in controllers:
            name = load_element(spec).__qualname__
            if "quintic" in planners:
                jobs.append(([f"quintic dob {tag}", f"{name} quintic dob {tag}"], tracking(
                    ["paper: eq. 10 + observer", f"{name} + observer"],
                    out / f"controllers_{name}_{tag}.png")))
    light = min(densities)
    jobs.append(([f"quintic dob torque rho={light:g}"],
                 lambda run: run_figures(run, out / "fig6_9_quintic_dob_torque")))
    return jobs


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.4f}"


def _controller_lines(metrics: dict, name: str, rho: float) -> list[str]:
    """The report's lines on one extra controller at one density (empty without its rows)."""
    tag = f"rho={rho:g}"
    row = lambda what: metrics.get(f"{name} quintic{what} {tag}")  # noqa: E731
    if row("") is None:
        return []
    lines = [f"- {name}, quintic: mean error {row('')['mean_error_m']:.4f} m without the "
             "observer, turning points "
             + ", ".join(_fmt(x) for x in row("")["turning_point_errors_m"]) + " m"]
    if row(" dob") is not None:
        a, b = row("")["mean_error_m"], row(" dob")["mean_error_m"]
        lines[-1] += (f"; with it {b:.4f} m (paper {PAPER['mean_with_dob_m']} m), turning points "
                      + ", ".join(_fmt(x) for x in row(" dob")["turning_point_errors_m"])
                      + f" m: ratio {a / b:.3f}.")
    if row(" friction") is not None and row(" dob friction") is not None:
        a, b = row(" friction")["mean_error_m"], row(" dob friction")["mean_error_m"]
        lines.append(f"- {name} with drive friction (0.3 N m Coulomb, 2x viscous): "
                     f"{a:.4f} m without the observer, {b:.4f} m with it: ratio {a / b:.1f}.")
    return lines


def _report(metrics: dict, densities, planners, times: dict, figures: list[Path],
            out: Path, controllers: list[str] = ()) -> str:
    d = LoopOptions(**PAPER_LOOP)
    psis = " / ".join(f"{LoopOptions(cable_density=rho, **PAPER_LOOP).param('obs.psi'):g} s "
                      f"({rho:g} kg/m)" for rho in densities)
    lines = ["# cablecam: the paper's experiments, reproduced", "",
             "The paper's rows run its controller, eq. (10), and its observer; further "
             "controllers (" + (", ".join(controllers) or "none") + ") add their own rows "
             "(quintic, without and with the observer, clean plant and drive friction).", "",
             f"Triangle p1 -> p2 -> p3 -> p1 ({'/'.join(f'{t:g}' for t in d.durations)} s), "
             f"{1e3 * d.step:g} ms communication step, plant FMU with {d.nodes} nodes per cable, "
             f"cable damping {d.cable_damping:g} N s/m, {d.param('ctrl.measure')} measurement, "
             f"paper's observer psi {psis} from the eigenvalue check of `cablecam dob-design`, "
             f"platform loop {d.param('ctrl.bandwidth'):g} rad/s; the heavy-cable "
             f"controller's observer psi {LoopOptions().param('obs.psi'):g} s (the same check). "
             "Errors are |X - X_d| of the true platform position.", ""]
    head = ("| run | turning errors (m) | mean (m) | max (m) | final (m) | T min (N) | "
            "T max (N) | max |tau| (N m) | max dT/step (N) | slack % | done |")
    lines += [head, "|" + "---|" * 11]
    for name, m in metrics.items():
        tp = ", ".join(_fmt(x) for x in m["turning_point_errors_m"])
        lines.append(f"| {name} | {tp} | {m['mean_error_m']:.4f} | {m['max_error_m']:.4f} | "
                     f"{m['final_error_m']:.4f} | {m['tension_min_N']:.1f} | "
                     f"{m['tension_max_N']:.1f} | {m['torque_max_abs_Nm']:.2f} | "
                     f"{m['max_tension_step_N']:.2f} | {100 * m['slack_fraction']:.1f} | "
                     f"{'yes' if m['completed'] else 'no'} |")
    lines += ["", "## Beside the paper", ""]
    for rho in densities:
        tag = f"rho={rho:g}"
        lines.append(f"### Cable density {rho:g} kg/m")
        if {"none", "quintic"} <= set(planners):
            none = metrics[f"none nodob {tag}"]["turning_point_errors_m"]
            quin = metrics[f"quintic nodob {tag}"]["turning_point_errors_m"]
            ratio = [a / b for a, b in zip(none, quin, strict=True) if a and b]
            lines.append(f"- Turning-point errors without transition planning "
                         f"{', '.join(_fmt(x) for x in none)} m (paper "
                         f"{PAPER['turning_none_m'][0]}/{PAPER['turning_none_m'][1]}), with "
                         f"quintic {', '.join(_fmt(x) for x in quin)} m (paper "
                         f"{PAPER['turning_quintic_m'][0]}/{PAPER['turning_quintic_m'][1]}): "
                         f"{', '.join(f'{r:.1f}x' for r in ratio)} smaller (paper 8.8x/7.0x).")
        if "quintic" in planners:
            a = metrics[f"quintic nodob {tag}"]["mean_error_m"]
            b = metrics[f"quintic dob {tag}"]["mean_error_m"]
            slack = 100 * metrics[f"quintic dob {tag}"]["slack_fraction"]
            lines.append(f"- Mean error without the observer {a:.4f} m, with it {b:.4f} m "
                         f"(paper 0.16 vs 0.04 m): ratio {a / b:.2f}; with the observer some "
                         f"segment is slack {slack:.1f} % of the time.")
        for name in controllers:
            lines += _controller_lines(metrics, name, rho)
        lines.append("")
    light = min(densities)
    for dist in ("torque", "gust+noise"):
        a = metrics[f"quintic nodob {dist} rho={light:g}"]["mean_error_m"]
        b = metrics[f"quintic dob {dist} rho={light:g}"]["mean_error_m"]
        lines.append(f"- With the {dist} disturbance ({light:g} kg/m): mean error {a:.4f} m "
                     f"without the observer, {b:.4f} m with it: ratio {a / b:.1f}.")
    lines += ["", "Planner computation (plan the triangle and sample it at 1 kHz): "
              + ", ".join(f"{p} {1e3 * s:.2f} ms" for p, s in times.items())
              + " (paper: parabolic 0.33 s, cubic 0.48 s, quintic 0.68 s).", "",
              "## Why ours differ", "",
              "- The observer acts at the drives (eqs. 11-13): it cancels what differs from the "
              "feed-forward at each winch. In the pure model-mismatch scenario the drives already "
              "deliver the commanded tension closely; the remaining error is made on the "
              "platform side of the cables (their swing and inertia), which a drive-level "
              "observer cannot see, so it does not cut the true error there. Against the "
              "disturbances it exists for (torque disturbance, drive mismatch) it does.",
              "- With psi of 0.05-0.1 s our observer let interior cable segments chatter slack "
              "(its compensation reaches the cable-stretch modes); at psi = 0.3 s every segment "
              "stays taut on the light cables, as the eigenvalue check of the observer loop on "
              "the FMU-linearized plant predicts. With Table 1's heavy cables that check needs "
              "psi >= 0.63 s, and even at 1 s the observer makes the error worse than without "
              "it (large-signal effects of 6-7 m of sag).",
              "- What the observer does do at rest (cablecam dob-design, the sampled loop "
              "linearized as it runs): the PD loop alone has a slowly growing mode near 3 rad/s "
              "(about 0.1 1/s at p1-p3, confirmed in the co-simulation), which a 20 s run hardly "
              "shows; the observer removes it for psi near 0.2-0.4 s (light cables) and slows it "
              "tenfold with Table 1's cables.",
              "- The paper's controller treats the cables as static. Table 1's cables weigh "
              "twice the platform and their first transverse modes (2-5 rad/s) are all but "
              "undamped, so every edge leaves them swinging, and the swing moves the platform "
              "by decimetres. The heavy-cable controller feeds forward lengths and torques "
              "from a model of the swinging cables (the plant FMU's own equations with the "
              "nominal parameters) under stiff collocated winch servos: millimetres at both "
              "densities, where its drive-level observer has only friction left to remove. It "
              "removes it 3.4x with the light cables; with Table 1's about 1.8x: the friction's "
              "sign change at every winch reversal kicks the all but undamped cables into a "
              "swing faster than Q (psi 0.3 s) follows; on the clean plant it changes nothing "
              "(ratio 1.00 with Table 1's cables, 1.07 with the light ones).",
              "- Table 1's 0.456 kg/m cables sag by metres (5.7/7.3 m at p1 on the long cables): "
              "the rigid feed-forward with a parabolic weight correction is off by up to 20 % in "
              "tension, so the errors are decimetres to metres; a real 3 mm steel rope "
              "(0.0456 kg/m) behaves as the paper describes.",
              "", "Figures: " + ", ".join(f"`{p.relative_to(out)}`" for p in figures)]
    return "\n".join(lines) + "\n"

