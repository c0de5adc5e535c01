"""The notebooks: committed clean, and each one executes on a fresh ``python3`` kernel (quick
mode, outputs into a temporary folder) without a cell error and shows what it is there for.

Each notebook writes the numbers it stands for into ``<OUT>/<name>.json``; the checks below
test those numbers against independent facts (the Q filter's closed-form peak, a bit-for-bit
round trip, the GIF's frames as Pillow counts them, the paper's directions).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient
from PIL import Image

from cosim.control.observer import default_psi
from cosim.control.observer_stability import smallest_stable_psi
from cosim.loop import LoopOptions
from cosim.robot import CameraRobot

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
NAMES = ["01_paper_reproduction", "02_dob_design", "03_third_party_fmus", "04_robot_view"]
CELL_TIMEOUT_S = 300


def test_the_four_notebooks_are_there():
    assert sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_committed_clean_with_a_parameters_cell(name):
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    nbformat.validate(nb)
    assert nb.nbformat == 4
    assert nb.metadata["kernelspec"]["name"] == "python3"
    code = [c for c in nb.cells if c.cell_type == "code"]
    for cell in code:
        assert cell.outputs == [] and cell.execution_count is None, (
            f"{name}: outputs not stripped (cell {cell.get('id')})")
    first = code[0]
    assert "parameters" in first.metadata.get("tags", [])
    assert 'os.environ.get("CABLECAM_NOTEBOOK_QUICK") == "1"' in first.source
    assert "CABLECAM_NOTEBOOK_OUT" in first.source
    # each notebook says what its quick mode leaves out
    assert any("Quick mode" in c.source for c in nb.cells if c.cell_type == "markdown")


def _execute(name: str, out: Path, monkeypatch) -> dict:
    """Run the notebook in quick mode on a fresh kernel; return its facts JSON."""
    monkeypatch.setenv("CABLECAM_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("CABLECAM_NOTEBOOK_OUT", str(out))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    client = NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(out)}})
    client.execute()  # raises CellExecutionError naming the cell on the first error
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors, errors
    return json.loads((out / f"{name}.json").read_text())


@pytest.mark.slow
def test_01_paper_reproduction(tmp_path, monkeypatch):
    facts = _execute("01_paper_reproduction", tmp_path, monkeypatch)
    assert facts["quick"] is True
    runs = facts["runs"]
    assert all(r["completed"] for r in runs.values()), runs
    none = runs["none nodob rho=0.0456"]["turning_point_errors_m"]
    quintic = runs["quintic nodob rho=0.0456"]["turning_point_errors_m"]
    # the paper's direction: transition planning cuts both turning-point errors (paper 8.8x/7x)
    assert all(a > 3 * b for a, b in zip(none, quintic, strict=True)), (none, quintic)
    # and the observer cuts the mean error under a torque disturbance at the drives
    assert facts["torque_mean_error_ratio_nodob_over_dob"] > 2.0
    assert set(facts["planner_time_s"]) >= {"parabolic", "cubic", "quintic"}
    for figure in ("fig5_planners_rho=0.0456.png", "fig7_tracking_rho=0.0456.png",
                   "fig8_dob_rho=0.0456.png", "fig6_9_quintic_dob_torque/tracking.png"):
        assert (tmp_path / "01_figures" / figure).stat().st_size > 1000


@pytest.mark.slow
def test_02_dob_design(tmp_path, monkeypatch):
    facts = _execute("02_dob_design", tmp_path, monkeypatch)
    peak = 3 * math.sqrt(3) / 4  # max |Q(jw)| of eq. (13), whatever psi: 1.299
    assert facts["q_peak"] == pytest.approx(peak, rel=1e-6)
    for row in facts["q_facts"]:
        assert row["peak"] == pytest.approx(peak, rel=1e-6)
        assert row["peak_w_times_psi"] == pytest.approx(1 / math.sqrt(3), rel=1e-5)
    light = facts["designs"]["0.0456"]
    assert light["n_states"] == 14 + 24 * facts["n_nodes"]
    lo, hi = light["psi_range_parametric_s"]
    assert 0 < lo < hi
    # the scenarios' psi is the observer's declared default (derived from the cable density by
    # default_psi), and the eigenvalue check finds the grid points on both sides of it stable
    psi = light["scenario_psi_s"]
    assert psi == default_psi(0.0456)
    grid, stable = light["psi_grid_s"], light["eigen_stable"]
    below = max(i for i, p in enumerate(grid) if p <= psi)
    above = min(i for i, p in enumerate(grid) if p >= psi)
    assert stable[below] and stable[above], (grid, stable, psi)
    # the linearization reproduces the FMU's own small-signal step response (measured ~1 %)
    assert facts["step_mismatch"]["0.0456"] < 0.02
    assert (tmp_path / "02_step_response.png").is_file()
    _check_interactive_design(facts["interactive"], tmp_path)


def _check_interactive_design(facts: dict, out: Path) -> None:
    """Section 4: the sliders moved from code, against the closed form of the drive's |Delta Q|
    and the psi bounds analysis gives."""
    views = facts["views"]
    assert list(views) == ["loop psi", "psi = 0.05", "inertia = 1.25", "friction = 1.5"]
    # the loop's psi is the observer's default, which dob-design recommends: stable there, and
    # the slow PD mode grows again at 0.05 s (docs/control-defaults.md: > 0.1 1/s at 0.1 s)
    first, fast = views["loop psi"], views["psi = 0.05"]
    assert first["psi_s"] == default_psi(0.0456) and first["stable"], first["verdict"]
    assert first["verdict"].startswith("stable: sampled full loop")
    assert not fast["stable"] and fast["growth_rate_1_s"] > 0.05, fast["verdict"]
    assert fast["verdict"].startswith("unstable: sampled full loop (PD closed): grows at")
    # each move changed only its own slider's value
    last = views["friction = 1.5"]
    assert (last["psi_s"], last["inertia_factor"], last["friction_factor"]) == (0.05, 1.25, 1.5)
    # ||Delta Q||inf of the drive 1/(kA A s + kC C) e^{-1.5 h s} around 1/(A s + C), eq. (13)'s
    # Q written out, on a dense grid (the Pade delay of the design is exact where it peaks)
    robot, h = CameraRobot.paper(), LoopOptions().step
    A, C = robot.motor_A[0], robot.motor_C[0]
    w = np.concatenate([[0.0], np.logspace(-4, 3, 100_001)])
    for view in views.values():
        psi, ka, kc, s = view["psi_s"], view["inertia_factor"], view["friction_factor"], 1j * w
        delta = (A * s + C) / (ka * A * s + kc * C) * np.exp(-1.5 * h * s) - 1
        peak = np.abs(delta * (3 * psi * s + 1) / (psi * s + 1) ** 3).max()
        assert view["hinf_norm_DeltaQ"]["drive"] == pytest.approx(peak, rel=1e-5, abs=1e-9)
    # the small-gain verdict for the drive follows that norm; the FMU's drives fail it (their
    # cable resonances)
    for view in views.values():
        checks = {c["name"]: c["holds"] for c in view["checks"]}
        norms = view["hinf_norm_DeltaQ"]
        assert checks["small gain, drive"] == (norms["drive"] < 1)
        assert not checks["small gain, FMU"]
        assert max(v for k, v in norms.items() if k.startswith("FMU")) > 1
    # the observer refuses psi just below the smallest stable psi analysis finds at this step
    below, above = facts["around_floor"]["0.9"], facts["around_floor"]["1.1"]
    assert facts["observer_psi_floor_s"] == pytest.approx(smallest_stable_psi(h, robot))
    assert below["verdict"].startswith("unstable: the observer refuses it: psi =")
    assert below["growth_rate_1_s"] is None
    assert above["checks"][0]["holds"] and above["growth_rate_1_s"] is not None
    assert (out / "02_interactive.png").stat().st_size > 10_000


@pytest.mark.slow
def test_03_third_party_fmus(tmp_path, monkeypatch):
    facts = _execute("03_third_party_fmus", tmp_path, monkeypatch)
    assert facts["validate_fmu"] == []
    assert facts["ssd_schema_errors"] == []
    assert Path(facts["ssp"]).is_file()
    assert facts["round_trip_max_abs_difference"] == 0.0
    assert facts["round_trip_identical"] is True
    assert facts["peak_gust_N"] == pytest.approx(60.0, rel=1e-3)  # F0 set through System.set
    assert facts["max_displacement_m"] > 0.05  # the gust really reached the plant
    # the same SSP through `cablecam cosim run`: its result.csv is the Python run again
    assert facts["cli_status"] == "ok" and facts["cli_identical"] is True
    assert Path(facts["cli_figure"]).stat().st_size > 5000


@pytest.mark.slow
def test_04_robot_view(tmp_path, monkeypatch):
    facts = _execute("04_robot_view", tmp_path, monkeypatch)
    gif = Path(facts["gif"])
    assert gif == tmp_path / "robot.gif"
    with Image.open(gif) as im:
        assert im.n_frames == facts["frames_requested"] > 1
    heavy, light = facts["sag_m"]["0.456"], facts["sag_m"]["0.0456"]
    assert all(h > 2 * li for h, li in zip(heavy, light, strict=True))
    assert facts["run_completed"] and facts["final_error_m"] < 0.1
