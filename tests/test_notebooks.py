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
import pytest
from nbclient import NotebookClient
from PIL import Image

from cosim.control.observer import default_psi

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
