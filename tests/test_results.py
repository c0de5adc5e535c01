"""A run's result in a notebook: the master's :class:`~cosim.engine.result.Result` and a
closed-loop :class:`~cosim.loop.LoopRun` as DataFrames (time as the index, units kept), as
figures (one axis per unit, one legend entry per variable) and as HTML summaries; the result
is still the structured array every caller indexes. Units are checked against the FMUs' own
``modelDescription.xml``, read here with :mod:`xml.etree`; the FMU system is made of the
Modelica Association's Reference FMUs (tests/reference_corpus.py)."""

from __future__ import annotations

import pickle
import subprocess
import sys
import zipfile
from html.parser import HTMLParser
from pathlib import Path
from xml.etree import ElementTree

import matplotlib.pyplot as plt
import numpy as np
import pytest

from analysis.study.metrics import loop_metrics
from cosim import FmuSlave, Master, PySlave, SimulationError, System
from cosim.engine.result import Result, as_result
from cosim.engine.slave import SlaveTerminated
from cosim.loop import LoopOptions, LoopRun, run_closed_loop
from fmus import plant_fmu
from tests.reference_corpus import fmu_path

FMU_RECORD = ["ball.h", "ball.v", "ball2.h", "ball2.v", "ft.Float64_continuous_output",
              "ft.Int32_output", "ft.Boolean_output", "py.y"]
SHORT_LOOP = {"controller": "paper", "observer": "dob", "nodes": 2, "cable_density": 0.0456,
              "waypoints": [[10.0, 10.0, 5.0], [10.3, 10.0, 5.1]], "durations": [0.3]}


def xml_units(fmu: Path) -> dict[str, str]:
    """Variable -> unit as ``modelDescription.xml`` declares it (FMI 2.0: on the ScalarVariable's
    type element or its SimpleType; FMI 3.0: on the variable or its type definition); "" for
    none."""
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    types: dict[str, str] = {}
    definitions = root.find("TypeDefinitions")
    for t in definitions if definitions is not None else ():
        inner = t if root.get("fmiVersion", "").startswith("3") else next(iter(t), t)
        types[t.get("name")] = inner.get("unit", "")
    units = {}
    for v in root.find("ModelVariables"):
        typed = v if root.get("fmiVersion", "").startswith("3") else next(iter(v), v)
        units[v.get("name")] = typed.get("unit") or types.get(typed.get("declaredType"), "")
    return units


class _Checked(HTMLParser):
    """Whether every element opened is closed in order; the text."""

    VOID = {"br", "hr", "img", "meta", "input", "wbr"}

    def __init__(self) -> None:
        super().__init__()
        self.open: list[str] = []
        self.bad: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag not in self.VOID:
            self.open.append(tag)

    def handle_endtag(self, tag):
        if not self.open or self.open.pop() != tag:
            self.bad.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def valid_html_text(markup: str) -> str:
    """The text of ``markup``, after checking it is well-formed HTML."""
    checker = _Checked()
    checker.feed(markup)
    checker.close()
    assert not checker.open and not checker.bad, (checker.open, checker.bad)
    return " ".join(checker.text)


def legends(fig) -> list[tuple[str, list[str]]]:
    """(y label, legend entries) of every axis of ``fig``."""
    return [(ax.get_ylabel(), [t.get_text() for t in ax.get_legend().get_texts()])
            for ax in fig.axes]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# ---------------------------------------------------------------- an FMU system
class _Gain(PySlave):
    """y = 2 u, with units on its ports; ends the run itself at ``end`` when given."""

    def __init__(self, end: float | None = None) -> None:
        super().__init__(inputs={"u": (0.0, "m")}, outputs={"y": (0.0, "m/s")})
        self.end = end

    def step(self, t, h):
        return {"y": 2.0 * self.values["u"]}

    def do_step(self, t, h):
        super().do_step(t, h)
        if self.end is not None and t + h >= self.end - 1e-12:
            raise SlaveTerminated("done", t + h)


def _fmu_system(py: PySlave) -> System:
    system = System()
    system.add("ball", FmuSlave(fmu_path(3, "BouncingBall")))
    system.add("ball2", FmuSlave(fmu_path(2, "BouncingBall")))
    system.add("ft", FmuSlave(fmu_path(2, "Feedthrough")))
    system.add("py", py)
    system.connect("ball.h", "ft.Float64_continuous_input")
    system.connect("ball.h", "py.u")
    return system


@pytest.fixture(scope="module")
def fmu_result() -> Result:
    system = _fmu_system(_Gain())
    try:
        return Master(system, 0.01).run(1.0, record=FMU_RECORD)
    finally:
        system.close()


def test_units_are_the_model_descriptions_and_the_ports(fmu_result):
    units = fmu_result.units
    declared = {"ball": xml_units(fmu_path(3, "BouncingBall")),
                "ball2": xml_units(fmu_path(2, "BouncingBall")),
                "ft": xml_units(fmu_path(2, "Feedthrough"))}
    for name in FMU_RECORD[:-1]:
        slave, _, variable = name.partition(".")
        assert units[name] == declared[slave][variable], name
    assert units["ball.h"] == "m" and units["ball2.v"] == "m/s"  # through the declared types
    assert units["py.y"] == "m/s" and units["time"] == "s"
    assert fmu_result.info.step == 0.01 and list(fmu_result.info.slaves) == [
        "ball", "ball2", "ft", "py"]
    assert "BouncingBall.fmu (FMI 3.0" in fmu_result.info.slaves["ball"]


def test_it_is_still_the_structured_array(fmu_result):
    r = fmu_result
    assert isinstance(r, np.ndarray) and r.dtype.names == ("time", *FMU_RECORD)
    assert len(r) == 101 and np.allclose(r["time"], np.arange(101) * 0.01)
    assert type(r["ball.h"]) is np.ndarray  # a field is plain numbers
    assert isinstance(r["ball.h"].max(), float) and r["ft.Int32_output"].dtype == np.int64
    np.testing.assert_array_equal(r["py.y"][1:], 2.0 * r["ball.h"][:-1])  # one step late
    part = r[10:20]
    assert isinstance(part, Result) and part.info == r.info and len(part) == 10
    masked = r[r["ball.h"] < 0.5]
    assert masked.info == r.info and np.all(masked["ball.h"] < 0.5)
    assert r[["time", "py.y"]].units == {"time": "s", "py.y": "m/s"}
    assert type(r[["ball.h", "py.y"]]) is np.ndarray  # without time: no run's rows
    back = pickle.loads(pickle.dumps(r, protocol=5))
    assert back.info == r.info and np.array_equal(back, r)


def test_to_pandas_is_the_array_column_by_column(fmu_result):
    df = fmu_result.to_pandas()
    assert df.index.name == "time"
    np.testing.assert_array_equal(df.index.to_numpy(), fmu_result["time"])
    assert list(df.columns) == FMU_RECORD
    for name in FMU_RECORD:
        np.testing.assert_array_equal(df[name].to_numpy(), fmu_result[name])
        assert df[name].dtype == fmu_result[name].dtype
    assert df.attrs["units"] == fmu_result.units
    wide = fmu_result.to_pandas(unit_level=True)
    assert wide.columns.names == ["variable", "unit"]
    assert list(wide.columns) == [(n, fmu_result.units[n]) for n in FMU_RECORD]
    np.testing.assert_array_equal(wide["ball.v", "m/s"].to_numpy(), fmu_result["ball.v"])


def test_plot_draws_one_axis_per_unit(fmu_result):
    fig = fmu_result.plot()
    assert legends(fig) == [("m", ["ball.h", "ball2.h"]), ("m/s", ["ball.v", "ball2.v", "py.y"]),
                            ("(no unit)", FMU_RECORD[4:7])]
    line = fig.axes[1].get_lines()[2]
    np.testing.assert_array_equal(line.get_xdata(), fmu_result["time"])
    np.testing.assert_array_equal(line.get_ydata(), fmu_result["py.y"])
    assert legends(fmu_result.plot("ball*.h", "py.?")) == [("m", ["ball.h", "ball2.h"]),
                                                             ("m/s", ["py.y"])]


def test_plot_names_an_unknown_variable(fmu_result):
    with pytest.raises(KeyError, match=r"'ball\.hh'.*ball\.h"):
        fmu_result.plot("ball.hh")
    with pytest.raises(KeyError, match="x axis"):
        fmu_result.plot("time")
    with pytest.raises(ValueError, match="records no variable"):
        fmu_result[["time"]].plot()  # a run without record=[...]


def test_repr_html_names_slaves_steps_and_units(fmu_result):
    text = valid_html_text(fmu_result._repr_html_())
    assert "101 rows, t = 0 to 1 s: 100 communication steps of 0.01 s" in text
    # a slice that skips rows spans as many steps as before, not rows - 1
    assert "51 rows, t = 0 to 1 s: 100 communication steps" in fmu_result[::2]._repr_html_()
    assert fmu_result.reshape(-1, 1)._repr_html_() is None  # not rows of a run
    for slave in ("ball", "ball2", "ft", "py", "Feedthrough.fmu"):
        assert slave in text
    assert "h [m]" in text and "y [m/s]" in text


def test_a_failed_run_carries_the_same_object():
    class Failing(_Gain):
        def step(self, t, h):
            if t >= 0.5 - 1e-12:
                raise RuntimeError("the gain broke")
            return super().step(t, h)

    system = _fmu_system(Failing())
    try:
        with pytest.raises(SimulationError) as caught:
            Master(system, 0.01).run(1.0, record=FMU_RECORD)
    finally:
        system.close()
    result = caught.value.result
    assert isinstance(result, Result) and len(result) == 51
    assert result.info.failure == str(caught.value) and result.units["ball.h"] == "m"
    assert "the gain broke" in valid_html_text(result._repr_html_())
    again = pickle.loads(pickle.dumps(caught.value))
    assert again.result.info == result.info


def test_a_slave_ending_the_run_is_in_the_summary():
    system = _fmu_system(_Gain(end=0.3))
    try:
        result = Master(system, 0.01).run(1.0, record=["py.y"])
    finally:
        system.close()
    assert result.info.terminated == ("py", pytest.approx(0.3))
    assert "ended by slave py at t = 0.3 s" in valid_html_text(result._repr_html_())


def test_without_pandas_to_pandas_says_how_to_install_it(fmu_result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r'pip install "cablecam\[pandas\]"'):
        fmu_result.to_pandas()


def test_importing_cosim_does_not_import_pandas():
    code = "import sys, cosim, cosim.loop; print('pandas' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == "False"


def test_as_result_refuses_an_array_without_time():
    with pytest.raises(ValueError, match="'time' as its first field"):
        as_result(np.zeros(3, dtype=[("x", float)]))
    with pytest.raises(ValueError, match="without fields"):
        as_result(np.zeros(3))


# ---------------------------------------------------------------- a closed-loop run
@pytest.fixture(scope="module")
def loop_run() -> LoopRun:
    return run_closed_loop(LoopOptions(**SHORT_LOOP))


def test_loop_run_to_pandas_keeps_the_plant_fmus_units(loop_run):
    r = loop_run.result
    df = loop_run.to_pandas()
    assert df.index.name == "time" and list(df.columns) == list(r.dtype.names[1:])
    for name in df.columns:
        np.testing.assert_array_equal(df[name].to_numpy(), r[name])
    declared = xml_units(plant_fmu())
    plant = [n for n in df.columns if n.startswith("plant.")]
    assert plant and all(df.attrs["units"][n] == declared[n[6:]] for n in plant)
    assert df.attrs["units"]["plant.cable[2].T_pulley"] == "N"
    assert df.attrs["units"]["traj.X_d[1]"] == "m"


def test_loop_run_plots_the_tracking_error_and_the_tensions(loop_run):
    r = loop_run.result
    fig = loop_run.plot()
    cables = [f"plant.cable[{i}].T_pulley" for i in range(1, 5)]
    assert legends(fig) == [("m", ["|X - X_d|"]), ("N", cables)]
    X = np.stack([r[f"plant.platform.r[{k}]"] for k in (1, 2, 3)], axis=1)
    X_d = np.stack([r[f"traj.X_d[{k}]"] for k in (1, 2, 3)], axis=1)
    np.testing.assert_allclose(fig.axes[0].get_lines()[0].get_ydata(),
                               np.sqrt(((X - X_d) ** 2).sum(axis=1)), rtol=1e-12)
    chosen = legends(loop_run.plot("plant.platform.r[*]", "plant.cable[*].slack"))
    assert chosen == [("m", [f"plant.platform.r[{k}]" for k in (1, 2, 3)]),
                      ("(no unit)", [f"plant.cable[{i}].slack" for i in range(1, 5)])]


def test_loop_run_metrics_from_the_recorded_columns(loop_run):
    # metrics.json takes these numbers from the same function; here they are computed again
    # from the raw columns by hand
    r = np.asarray(loop_run.result)
    mine = loop_run.metrics()
    assert set(mine) <= set(loop_metrics(loop_run))  # named as metrics.json names them
    cols = lambda pattern, n: np.stack([r[pattern.format(i)] for i in range(1, n + 1)], 1)  # noqa: E731
    e = np.sqrt(((cols("plant.platform.r[{}]", 3) - cols("traj.X_d[{}]", 3)) ** 2).sum(1))
    slack = cols("plant.cable[{}].slack", 4) != 0
    saturated = cols("plant.motor[{}].saturated", 4) != 0
    assert mine == pytest.approx({
        "mean_error_m": e.mean(), "max_error_m": e.max(), "final_error_m": e[-1],
        "tension_min_N": cols("plant.cable[{}].T_low", 4).min(),
        "tension_max_N": cols("plant.cable[{}].T_pulley", 4).max(),
        "slack_fraction": slack.any(1).mean(), "saturation_fraction": saturated.any(1).mean()},
        rel=1e-12, abs=1e-15)


def test_loop_run_repr_html(loop_run):
    text = valid_html_text(loop_run._repr_html_())
    for expected in ("FeedForwardController", "completed",
                     "300 communication steps of 0.001 s", "plant", "traj", "ctrl", "obs",
                     "mean tracking error", "real-time factor", "cable_density = 0.0456"):
        assert expected in text, expected
    # the paper's elements' own defaults are no "other options" (the default loop's are others)
    other = text.partition("other options")[2].partition("outcome")[0]
    assert "cable_density = 0.0456" in other and "ctrl." not in other and "obs." not in other
    failed = LoopRun(loop_run.options, loop_run.result[:10], 0.1,
                     SimulationError("the plant broke", loop_run.result[:10], 0.009, "plant"))
    text = valid_html_text(failed._repr_html_())
    assert "failed: the plant broke" in text and "9 communication steps" in text
    assert text.count("the plant broke") == 1


def test_a_loop_run_of_a_bare_array_still_shows(loop_run):
    bare = np.asarray(loop_run.result)
    run = LoopRun(loop_run.options, bare, 0.1)
    assert type(run.result) is np.ndarray  # kept as given
    assert run.to_pandas().attrs["units"]["traj.X_d[1]"] == ""
    assert "Closed-loop run" in valid_html_text(run._repr_html_())
