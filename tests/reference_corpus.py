"""The third-party corpus: the Modelica Association's Reference FMUs in
``../shared/third_party_fmus`` beside the project root (``$CABLECAM_THIRD_PARTY_FMUS`` points
elsewhere), with fmpy's reference results. Tests that need it skip when it is absent."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol")
# no DefaultExperiment/@stepSize: the sampling interval of the corpus's references (its README)
OUTPUT_INTERVAL = {"Feedthrough": 0.1, "Resource": 1.0}


def corpus_dir() -> Path:
    """The corpus folder; skips the calling test when it is not there."""
    path = Path(os.environ.get("CABLECAM_THIRD_PARTY_FMUS",
                               ROOT.parent / "shared" / "third_party_fmus"))
    if not (path / "fmi2").is_dir() or not (path / "references").is_dir():
        pytest.skip(f"the third-party FMU corpus is not at {path} (the Reference FMUs and "
                    "their references/ folder; set CABLECAM_THIRD_PARTY_FMUS to its location)")
    return path


def fmu_path(version: int, model: str) -> Path:
    """``fmi<version>/<model>.fmu`` of the corpus."""
    return corpus_dir() / f"fmi{version}" / f"{model}.fmu"


def experiment(version: int, model: str) -> tuple[float, float]:
    """(stop time, output interval) of the model's default experiment."""
    de = read_model_description(str(fmu_path(version, model))).defaultExperiment
    step = float(de.stepSize) if de.stepSize else OUTPUT_INTERVAL[model]
    return float(de.stopTime), step


def reference(version: int, model: str, interface: str) -> dict[str, np.ndarray]:
    """The corpus's reference result (fmpy.simulate_fmu) as columns by name, ``time`` first."""
    with open(corpus_dir() / "references" / f"fmi{version}_{model}_{interface}.csv") as f:
        rows = list(csv.reader(f))
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    return {name: data[:, k] for k, name in enumerate(rows[0])}


# ME against fmpy's CVode at rtol 1e-5: the references' own error (the corpus README: within
# 8.6e-3 of a tight solution for BouncingBall's v, 1.2e-3 for VanDerPol, 5.7e-5 for Dahlquist)
ME_TOLERANCE = {"BouncingBall": 1e-2, "VanDerPol": 2e-3, "Dahlquist": 1e-4}


def assert_matches_reference(result, ref: dict[str, np.ndarray], model: str, interface: str,
                             terminated: tuple[str, float] | None, slave: str = "fmu",
                             label: str = "") -> None:
    """Assert that a run of one Reference FMU (columns ``<slave>.<name>``, by name: a numpy
    structured array or a dict of columns) matches the corpus's reference ``ref``: the same
    rows (Stair ends itself at 9 s, reported as ``terminated``), exactly in CS, within
    :data:`ME_TOLERANCE` in ME."""
    n = len(ref["time"])
    if model == "Stair":  # the FMU ends the run at 9 s, before the stop time (10 s)
        assert terminated == (slave, pytest.approx(9.0))
        assert result["time"][-1] == pytest.approx(9.0)
        assert result[f"{slave}.counter"][-1] == 10
        assert len(result["time"]) >= n  # fmpy's ME run records no row at the terminating event
    else:
        assert len(result["time"]) == n
    np.testing.assert_allclose(result["time"][:n], ref["time"], atol=1e-9)
    tol = ME_TOLERANCE.get(model, 0.0) if interface == "me" else 0.0
    for name, column in ref.items():
        if name != "time":
            np.testing.assert_allclose(result[f"{slave}.{name}"][:n], column, rtol=0, atol=tol,
                                       err_msg=f"{label} {model} {interface}: {name}")
