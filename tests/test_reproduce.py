"""The reproduce matrix's figures: each drawn from runs the matrix has (so each is drawn as
soon as they are in), in the report's order. The runs themselves: test_plugin_elements.py."""

from __future__ import annotations

from pathlib import Path

from analysis.study.reproduce import (
    DENSITIES,
    EXTRA_CONTROLLERS,
    SECTIONS,
    _figure_jobs,
    experiment_matrix,
)
from cosim.robot.trajectory import PLANNERS


def test_every_figure_needs_only_runs_of_the_matrix():
    matrix = experiment_matrix()
    jobs = _figure_jobs(DENSITIES, PLANNERS, EXTRA_CONTROLLERS, Path("out"))
    assert all(set(job.needs) <= set(matrix) for job in jobs)
    # per density: planners (Fig. 5), with/without transition planning (Fig. 7), observer
    # (Fig. 8), each extra controller; then Figs. 6/9 of the torque-disturbance run
    assert len(jobs) == len(DENSITIES) * (3 + len(EXTRA_CONTROLLERS)) + 1
    assert jobs[0].needs == [f"{p} nodob rho={DENSITIES[0]:g}" for p in PLANNERS]
    assert jobs[-1].needs == [f"quintic dob torque rho={min(DENSITIES):g}"]
    assert all(job.section in SECTIONS and job.captions for job in jobs)
