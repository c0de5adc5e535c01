"""How the master moves and records values, against closed-form references: Python slaves'
array-backed values (the mapping view, bad values, rollback in place), a third-party slave that
implements only the abstract protocol (the reader/writer fallback, Integers by ``get``), an
FMU's outputs read once per change yet fresh after a callback changed its input (the
Modelica Reference FMU Feedthrough, which no one here wrote), a Python slave's outputs into
that FMU's inputs, and a progress bar that ends at the step count."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pytest

from cosim import FmuSlave, Master, PySlave, System
from cosim.engine.slave import Port, Slave, SlaveError
from tests.reference_corpus import fmu_path


def test_pyslave_values_is_a_live_view_of_its_arrays():
    s = PySlave(inputs={"u": 1.5, "n": 3}, outputs={"y": (0.0, "m")}, parameters={"tag": "a"})
    assert dict(s.values) == {"u": 1.5, "n": 3, "y": 0.0, "tag": "a"}
    s.values["u"] = 2.0
    s.values.update({"y": -4.0, "n": 7})
    assert s.get(["u", "y", "n"]) == [2.0, -4.0, 7]
    assert s.real_reader(["y", "u"])().tolist() == [-4.0, 2.0]
    s.real_writer(["u"])([9.0])
    assert s.values["u"] == 9.0
    with pytest.raises(SlaveError, match=r"u is a Real; 'x' is not a number"):
        s.set({"u": "x"})
    state = s.get_state()
    s.set({"u": 1.0})
    s.values = {"y": 5.0}  # assigning the mapping writes it, the others stay
    assert s.get(["u", "y"]) == [1.0, 5.0]
    reader = s.real_reader(["u"])
    s.set_state(state)
    assert s.get(["u", "y", "n"]) == [9.0, -4.0, 7] and reader().tolist() == [9.0]


class _Integrator(Slave):
    """A third-party slave with nothing but the abstract protocol: y' = u (explicit Euler over
    the step) and a step counter (an Integer)."""

    def __init__(self) -> None:
        self._values: dict[str, object] = {"u": 0.0, "y": 0.0, "steps": 0}
        self._ports = {"u": Port("u", causality="input"), "y": Port("y", causality="output"),
                       "steps": Port("steps", "Integer", "output")}

    @property
    def ports(self) -> Mapping[str, Port]:
        return self._ports

    def set(self, values: Mapping[str, object]) -> None:
        self._values.update(values)

    def get(self, names: Sequence[str]) -> list:
        return [self._values[n] for n in names]

    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        pass

    def do_step(self, t: float, h: float) -> None:
        self._values["y"] += h * self._values["u"]
        self._values["steps"] += 1


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_slave_with_only_the_abstract_protocol_runs(algorithm):
    """u = t from a Python slave (no feed-through: stepped after its consumer, so Euler sees
    u(t_k)); y is passed on to a Python sink. Exactly y_n = h^2 n (n - 1) / 2."""
    h, n = 0.1, 30
    system = System()
    source = system.add("clock", PySlave(outputs={"u": 0.0}, feedthrough=False))
    source.step = lambda t, dt: {"u": t + dt}
    system.add("int", _Integrator())
    sink = system.add("sink", PySlave(inputs={"y": 0.0}, outputs={"z": 0.0}))
    sink.step = lambda t, dt: {"z": 2.0 * sink.values["y"]}
    system.connect("clock.u", "int.u")
    system.connect("int.y", "sink.y")
    result = Master(system, h, algorithm=algorithm).run(
        n * h, record=["int.y", "int.steps", "sink.y", "clock.u"])
    k = np.arange(n + 1)
    np.testing.assert_allclose(result["int.y"], h * h * k * (k - 1) / 2, rtol=1e-12, atol=1e-15)
    assert result["int.steps"].tolist() == k.tolist()
    np.testing.assert_allclose(result["clock.u"], h * k, rtol=1e-12)
    # Gauss-Seidel feeds the sink this step's y, Jacobi the one of the step's start
    lag = 0 if algorithm == "gauss-seidel" else 1
    np.testing.assert_allclose(result["sink.y"][1 + lag:], result["int.y"][1:n + 1 - lag])


def test_fmu_outputs_read_again_after_a_callback_sets_an_input():
    """Feedthrough's output follows its input at once. It is recorded (read after its step)
    and consumed by a sink stepped before it: a callback that sets its input must reach the
    sink at the next step, not the value read for the record."""
    system = System()
    ft = system.add("ft", FmuSlave(fmu_path(2, "Feedthrough")))
    sink = system.add("sink", PySlave(inputs={"x": 0.0, "n": 0, "b": False},
                                      outputs={"y": 0.0, "m": 0, "c": False}))
    sink.step = lambda t, dt: {"y": sink.values["x"], "m": sink.values["n"],
                               "c": sink.values["b"]}
    for out, into in (("Float64_continuous", "x"), ("Int32", "n"), ("Boolean", "b")):
        system.connect(f"ft.{out}_output", f"sink.{into}")

    def callback(t: float) -> None:
        k = round(t * 10)
        ft.set({"Float64_continuous_input": k + 0.5, "Int32_input": -k, "Boolean_input": k > 4})

    try:
        result = Master(system, 0.1, order=["sink", "ft"]).run(
            1.0, record=["ft.Float64_continuous_output", "sink.y", "sink.m", "sink.c"],
            callback=callback)
    finally:
        system.close()
    assert result["sink.m"][1:].tolist() == [0, *(-np.arange(1, 10))]  # Integers, Booleans
    assert result["sink.c"][1:].tolist() == [k > 4 for k in range(10)]  # as Python values
    assert type(sink.values["n"]) is int and type(sink.values["b"]) is bool
    # the sink's step from t_k reads the input the callback set at t_k (none at the start)
    np.testing.assert_array_equal(result["sink.y"][1:], [0.0, *(np.arange(1, 10) + 0.5)])
    np.testing.assert_array_equal(result["ft.Float64_continuous_output"][1:],
                                  result["sink.y"][1:])  # read after its step, before the set


@pytest.mark.parametrize("crossed", [False, True])
def test_python_outputs_into_fmu_inputs(crossed):
    """A Python slave's outputs into Feedthrough's two Float64 inputs, from a contiguous
    slice of its array (``crossed`` False) or a gather (True): each output of the FMU equals
    the input it was given at the same communication point."""
    system = System()
    src = system.add("src", PySlave(outputs={"a": 0.0, "b": 0.0}))
    src.step = lambda t, dt: {"a": np.sin(t + dt), "b": (t + dt) ** 2}
    system.add("ft", FmuSlave(fmu_path(2, "Feedthrough")))
    first, second = ("b", "a") if crossed else ("a", "b")
    system.connect(f"src.{first}", "ft.Float64_continuous_input")
    system.connect(f"src.{second}", "ft.Float64_discrete_input")
    try:
        result = Master(system, 0.1, order=["src", "ft"]).run(
            1.0, record=["src.a", "src.b", "ft.Float64_continuous_output",
                         "ft.Float64_discrete_output"])
    finally:
        system.close()
    t = result["time"][1:]
    np.testing.assert_array_equal(result[f"src.{first}"], result["ft.Float64_continuous_output"])
    np.testing.assert_array_equal(result[f"src.{second}"], result["ft.Float64_discrete_output"])
    np.testing.assert_allclose(result["src.a"][1:], np.sin(t), rtol=1e-12)


def test_progress_bar_ends_at_the_step_count(capsys):
    system = System()
    system.add("s", PySlave(outputs={"y": 0.0}, feedthrough=False)).step = (
        lambda t, h: {"y": t + h})
    Master(system, 1e-3).run(2.5, progress=True)
    assert "2500/2500" in capsys.readouterr().err


class _Counter(PySlave):
    """Outputs the number of steps it has done, as a Real and as an Integer."""

    def __init__(self) -> None:
        super().__init__(outputs={"x": 0.0, "n": 0}, feedthrough=False)

    def step(self, t: float, h: float) -> Mapping[str, object]:
        return {"x": self.values["x"] + 1.0, "n": self.values["n"] + 1}


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_a_feedthrough_fmu_passes_its_new_inputs_on_only_under_gauss_seidel(algorithm):
    """counter -> Feedthrough (whose outputs are its inputs, at once) -> sink, Reals and
    Integers. Jacobi (every connection one step late, from the outputs of the step's start,
    as libcosim): the sink holds the count of two steps before. Gauss-Seidel (the FMU steps
    before the sink, the counter after the FMU: its outputs are its state): one step before."""
    system = System()
    system.add("count", _Counter())
    system.add("ft", FmuSlave(fmu_path(2, "Feedthrough"), name="ft"))
    system.add("sink", PySlave(inputs={"x": 0.0, "n": 0}, outputs={}, feedthrough=False))
    system.slaves["sink"].step = lambda t, h: None
    system.connect("count.x", "ft.Float64_continuous_input")
    system.connect("count.n", "ft.Int32_input")
    system.connect("ft.Float64_continuous_output", "sink.x")
    system.connect("ft.Int32_output", "sink.n")
    try:
        result = Master(system, 0.1, algorithm=algorithm).run(
            1.0, record=["count.n", "sink.x", "sink.n"])
    finally:
        system.close()
    lag = 2 if algorithm == "jacobi" else 1
    # row k (t = k h): the sink's inputs as set for step k - 1, from the count of k - 1 - lag
    expected = np.maximum(np.arange(11) - lag, 0)
    assert result["count.n"].tolist() == list(range(11))
    assert result["sink.n"].tolist() == expected.tolist()
    assert result["sink.x"].tolist() == expected.astype(float).tolist()
