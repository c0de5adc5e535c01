"""The third-party corpus: the Modelica Association's Reference FMUs in
``../shared/third_party_fmus`` beside the project root (``$CABLECAM_THIRD_PARTY_FMUS`` points
elsewhere), with fmpy's reference results; and OSP's co-simulation cases in
``../shared/osp_cases`` (``$CABLECAM_OSP_CASES``). Tests that need them skip when absent."""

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


def osp_cases_dir() -> Path:
    """The OSP co-simulation cases (``../shared/osp_cases`` beside the project root;
    ``$CABLECAM_OSP_CASES`` points elsewhere); skips the calling test when absent."""
    path = Path(os.environ.get("CABLECAM_OSP_CASES", ROOT.parent / "shared" / "osp_cases"))
    if not (path / "crane" / "OspSystemStructure.xml").is_file():
        pytest.skip(f"the OSP cases are not at {path} (crane/OspSystemStructure.xml and its "
                    "FMUs; set CABLECAM_OSP_CASES to their location)")
    return path
