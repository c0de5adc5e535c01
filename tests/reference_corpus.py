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


# ME against fmpy's CVode at rtol 1e-5: the references' own error (the corpus README: within
# 8.6e-3 of a tight solution for BouncingBall's v, 1.2e-3 for VanDerPol, 5.7e-5 for Dahlquist)
ME_TOLERANCE = {"BouncingBall": 1e-2, "VanDerPol": 2e-3, "Dahlquist": 1e-4}


def assert_matches_reference(result, ref: dict[str, np.ndarray], version: int, model: str,
                             interface: str, terminated: tuple[str, float] | None,
                             slave: str = "fmu", label: str = "") -> None:
    """Assert that a run of one Reference FMU of FMI ``version`` (columns ``<slave>.<name>``,
    by name: a numpy structured array or a dict of columns) matches the corpus's reference
    ``ref``: the same rows, exactly in CS, within :data:`ME_TOLERANCE` in ME. Stair ends the
    run itself at 9 s, before the stop time (10 s), reported as ``terminated``; FMI 1.0
    Co-Simulation has no way to say so (no "terminated" status): there it counts on, to 11 at
    10 s, as its reference does."""
    n = len(ref["time"])
    if model == "Stair" and (version, interface) != (1, "cs"):
        assert terminated == (slave, pytest.approx(9.0))
        assert result["time"][-1] == pytest.approx(9.0)
        assert result[f"{slave}.counter"][-1] == 10
        # fmpy's ME runs record no row after the terminating event (FMI 1.0: the one before)
        n = int(np.count_nonzero(ref["time"] < 9.0 - 1e-9))
        assert len(result["time"]) > n
    else:
        assert terminated is None
        assert len(result["time"]) == n
    np.testing.assert_allclose(result["time"][:n], ref["time"][:n], atol=1e-9)
    tol = ME_TOLERANCE.get(model, 0.0) if interface == "me" else 0.0
    for name, column in ref.items():
        if name != "time":
            np.testing.assert_allclose(result[f"{slave}.{name}"][:n], column[:n], rtol=0,
                                       atol=tol,
                                       err_msg=f"fmi{version}{label} {model} {interface}: "
                                               f"{name}")
