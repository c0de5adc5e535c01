"""The third-party corpus: the Modelica Association's Reference FMUs in
``../shared/third_party_fmus`` beside the project root (``$CABLECAM_THIRD_PARTY_FMUS`` points
elsewhere), with fmpy's reference results; and OSP's co-simulation cases in
``../shared/osp_cases`` (``$CABLECAM_OSP_CASES``). Tests that need them skip when absent.

FMI 1.0 has separate Co-Simulation and Model Exchange archives (``fmi1/cs``, ``fmi1/me``; no
Model Exchange Resource: ``fmiInstantiateModel`` has no FMU location), no step size in its
default experiment, and its references were recorded with fmpy's defaults: its automatic output
interval, and for Model Exchange the events as extra rows (before and after)."""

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
INTERFACES = ("cs", "me")


def available(version: int, model: str, interface: str) -> bool:
    """Whether the corpus has ``model`` in FMI ``version`` with ``interface``."""
    return (version, model, interface) != (1, "Resource", "me")


def corpus_dir() -> Path:
    """The corpus folder; skips the calling test when it is not there."""
    path = Path(os.environ.get("CABLECAM_THIRD_PARTY_FMUS",
                               ROOT.parent / "shared" / "third_party_fmus"))
    if not (path / "fmi2").is_dir() or not (path / "references").is_dir():
        pytest.skip(f"the third-party FMU corpus is not at {path} (the Reference FMUs and "
                    "their references/ folder; set CABLECAM_THIRD_PARTY_FMUS to its location)")
    return path


def fmu_path(version: int, model: str, interface: str = "cs") -> Path:
    """``fmi<version>/<model>.fmu`` of the corpus (FMI 1.0: ``fmi1/<interface>/<model>.fmu``;
    the FMI 2.0 and 3.0 archives have both interfaces)."""
    folder = corpus_dir() / f"fmi{version}"
    return (folder / interface if version == 1 else folder) / f"{model}.fmu"


def experiment(version: int, model: str, interface: str = "cs") -> tuple[float, float]:
    """(stop time, output interval) of the model's default experiment; FMI 1.0 has no step
    size there: the reference's own interval (fmpy's automatic choice)."""
    de = read_model_description(str(fmu_path(version, model, interface))).defaultExperiment
    if version == 1:
        t = reference(version, model, interface)["time"]
        return float(de.stopTime), round(float(t[1] - t[0]), 12)
    step = float(de.stepSize) if de.stepSize else OUTPUT_INTERVAL[model]
    return float(de.stopTime), step


_BOOLEAN = {"True": 1.0, "False": 0.0}  # as fmpy writes the FMI 1.0 Booleans


def _number(text: str) -> float:
    """A CSV value as a float."""
    return _BOOLEAN[text] if text in _BOOLEAN else float(text)


def reference(version: int, model: str, interface: str) -> dict[str, np.ndarray]:
    """The corpus's reference result (fmpy.simulate_fmu) as columns by name, ``time`` first,
    on its output grid: where fmpy recorded events (the FMI 1.0 Model Exchange references),
    rows off the grid are dropped and a grid time keeps its last row, the value after the
    event, as the FMI 2.0 and 3.0 references have it."""
    with open(corpus_dir() / "references" / f"fmi{version}_{model}_{interface}.csv") as f:
        rows = list(csv.reader(f))
    data = np.array([[_number(x) for x in row] for row in rows[1:]])
    t = data[:, 0]
    k = t / (t[1] - t[0])
    last_of_its_time = np.append(t[1:] != t[:-1], True)
    data = data[(np.abs(k - np.round(k)) < 1e-6) & last_of_its_time]
    return {name: data[:, k] for k, name in enumerate(rows[0])}


def osp_cases_dir() -> Path:
    """The OSP co-simulation cases (``../shared/osp_cases`` beside the project root;
    ``$CABLECAM_OSP_CASES`` points elsewhere); skips the calling test when absent."""
    path = Path(os.environ.get("CABLECAM_OSP_CASES", ROOT.parent / "shared" / "osp_cases"))
    if not (path / "crane" / "OspSystemStructure.xml").is_file():
        pytest.skip(f"the OSP cases are not at {path} (crane/OspSystemStructure.xml and its "
                    "FMUs; set CABLECAM_OSP_CASES to their location)")
    return path
