"""The Modelica Association's Reference FMUs (FMUs no one here wrote) as slaves of our master:
every model, every interface it offers, FMI 1.0, 2.0 and 3.0, against the corpus's references
(fmpy.simulate_fmu), analytic solutions and fmpy run here; every FMI type through a
connection; the FMU ending the run itself; formatted log messages; FMU states (and FMI 1.0's
refusal of rollback: it has none).
The corpus lives in ``../shared/third_party_fmus`` (tests/reference_corpus.py)."""

from __future__ import annotations

import math
import zipfile

import fmpy
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim import FmuSlave, Master, PySlave, System
from cosim.engine.fmu_slave import FmuError
from tests.reference_corpus import (
    INTERFACES,
    ME_TOLERANCE,
    MODELS,
    assert_matches_reference,
    available,
    experiment,
    fmu_path,
    reference,
)

CASES = [(v, m, i) for v in (1, 2, 3) for m in MODELS for i in INTERFACES
         if available(v, m, i)]


def _run_alone(version: int, model: str, interface: str, **options: object):
    stop, step = experiment(version, model, interface)
    ref = reference(version, model, interface)
    system = System()
    slave = system.add("fmu", FmuSlave(fmu_path(version, model, interface),
                                       interface=interface, **options))
    master = Master(system, step)
    try:
        result = master.run(stop, record=[f"fmu.{n}" for n in ref if n != "time"])
    finally:
        system.close()
    return result, ref, master, slave


@pytest.mark.parametrize(("version", "model", "interface"), CASES,
                         ids=[f"fmi{v}-{m}-{i}" for v, m, i in CASES])
def test_reference_fmu_matches_its_reference(version, model, interface):
    result, ref, master, _ = _run_alone(version, model, interface)
    assert_matches_reference(result, ref, version, model, interface, master.terminated)


# ---------------------------------------------------------------- Model Exchange, events
def _bouncing_ball(t: np.ndarray, e: float, h0: float = 1.0, g: float = 9.81,
                   v_min: float = 0.1) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """h, v of the bouncing ball, solved by hand from impact to impact, and the impacts."""
    h, v = np.zeros_like(t), np.zeros_like(t)
    t_k, h_k, v_k, impacts = 0.0, h0, 0.0, []
    while True:
        fall = (v_k + math.sqrt(v_k ** 2 + 2 * g * h_k)) / g
        span = (t >= t_k) & (t < t_k + fall)
        tau = t[span] - t_k
        h[span], v[span] = h_k + v_k * tau - g / 2 * tau ** 2, v_k - g * tau
        t_k, v_k, h_k = t_k + fall, e * (g * fall - v_k), 0.0
        impacts.append(t_k)
        if v_k < v_min:  # the ball rests from here on (h, v = 0)
            return h, v, impacts


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize(("solver", "options"), [("cvode", {}),
                                                 ("rk4", {"max_step": 1e-3}),
                                                 ("scipy", {})])
def test_bouncing_ball_state_events_against_the_analytic_solution(version, solver, options):
    """Root finding puts every one of the 11 impacts where the analytic solution has it:
    CVode, scipy and the fixed-step RK4 (exact for a parabola) with its own bisection."""
    result, _, _, _ = _run_alone(version, "BouncingBall", "me", solver=solver, **options)
    t = result["time"]
    h, v, impacts = _bouncing_ball(t, e=0.7)
    assert len(impacts) == 11
    away = np.min(np.abs(t[:, None] - np.array(impacts)[None, :]), axis=1) > 1e-3
    np.testing.assert_allclose(result["fmu.h"][away], h[away], atol=1e-6)
    np.testing.assert_allclose(result["fmu.v"][away], v[away], atol=1e-5)


def test_bouncing_ball_tunable_parameter_agrees_with_fmpy():
    """e = 0.5 (not the corpus's run): ours against fmpy.simulate_fmu run here and the
    analytic solution."""
    path = fmu_path(3, "BouncingBall")
    system = System()
    system.add("ball", FmuSlave(path, interface="me", parameters={"e": 0.5}))
    result = Master(system, 0.01).run(2.0, record=["ball.h", "ball.v"])
    system.close()
    theirs = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=2.0,
                               output_interval=0.01, start_values={"e": 0.5},
                               relative_tolerance=1e-8, output=["h", "v"],
                               record_events=False)
    np.testing.assert_allclose(result["time"], theirs["time"], atol=1e-12)
    h, v, impacts = _bouncing_ball(result["time"], e=0.5)
    away = np.min(np.abs(result["time"][:, None] - np.array(impacts)[None, :]), axis=1) > 1e-3
    np.testing.assert_allclose(result["ball.h"], theirs["h"], atol=1e-4)
    np.testing.assert_allclose(result["ball.v"][away], theirs["v"][away], atol=1e-3)
    np.testing.assert_allclose(result["ball.h"][away], h[away], atol=1e-6)
    np.testing.assert_allclose(result["ball.v"][away], v[away], atol=1e-5)


@pytest.mark.parametrize("version", [1, 2, 3])
def test_dahlquist_and_van_der_pol_against_independent_solutions(version):
    """ME with CVode (the default rtol 1e-8): Dahlquist against exp(-t), VanDerPol against
    scipy's DOP853 on the same equations."""
    dahlquist, _, _, _ = _run_alone(version, "Dahlquist", "me")
    np.testing.assert_allclose(dahlquist["fmu.x"], np.exp(-dahlquist["time"]), atol=1e-7)
    vdp, _, _, _ = _run_alone(version, "VanDerPol", "me")
    sol = solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0, 20), [2.0, 0.0],
                    method="DOP853", rtol=1e-11, atol=1e-12, t_eval=vdp["time"])
    np.testing.assert_allclose(vdp["fmu.x0"], sol.y[0], atol=2e-5)
    np.testing.assert_allclose(vdp["fmu.x1"], sol.y[1], atol=2e-5)


# ---------------------------------------------------------------- every type, feed-through
def _types(version: int) -> dict[str, object]:
    """Feedthrough's input names -> a function of the step k giving its value."""
    if version < 3:  # FMI 1.0 and 2.0 have the same types
        return {"Float64_continuous_input": lambda k: 0.5 * k,
                "Float64_discrete_input": lambda k: -1.25 * k,
                "Int32_input": lambda k: 1000 * k - 7, "Boolean_input": lambda k: k % 2 == 1,
                "String_input": lambda k: f"step {k}", "Enumeration_input": lambda k: 1 + k % 2}
    ints = {f"{kind}_input": (lambda k, s=s: s * (k + 1)) for kind, s in
            [("Int8", -3), ("UInt8", 7), ("Int16", -300), ("UInt16", 700),
             ("Int32", -70000), ("UInt32", 3_000_000_000 // 8), ("Int64", -(2 ** 48) - 1),
             ("UInt64", 2 ** 49 + 1)]}  # exact in the recorder's float64
    return {"Float32_continuous_input": lambda k: 0.25 * k,
            "Float32_discrete_input": lambda k: -0.5 * k,
            "Float64_continuous_input": lambda k: 0.1 * k,
            "Float64_discrete_input": lambda k: -1.1 * k, **ints,
            "Boolean_input": lambda k: k % 2 == 1, "String_input": lambda k: f"step {k}",
            "Binary_input": lambda k: bytes(range(k % 5 + 1)),
            "Enumeration_input": lambda k: 1 + k % 2}


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("interface", ["cs", "me"])
def test_feedthrough_every_type_through_connections(version, interface):
    """Each input type driven by a Python slave: the FMU's output equals its input at the
    same instant (source first), for Float32 (exact in float32), (U)Int8..64, Boolean,
    String, Binary and Enumeration; String, Binary and the 64-bit extremes read by name."""
    values = _types(version)
    start = {n: f(0) for n, f in values.items()}
    source = PySlave(outputs=start, feedthrough=False)
    h, k_of = 0.1, (lambda t: round(t / 0.1))
    source.step = lambda t, dt: {n: f(k_of(t + dt)) for n, f in values.items()}
    system = System()
    system.add("src", source)
    ft = system.add("ft", FmuSlave(fmu_path(version, "Feedthrough", interface),
                                   interface=interface))
    for n in values:
        system.connect(f"src.{n}", f"ft.{n}")
    numeric = [n for n in values if not n.startswith(("String", "Binary"))]
    record = [f"ft.{n.replace('_input', '_output')}" for n in numeric]
    result = Master(system, h, order=["src", "ft"]).run(1.0, record=record)
    for n in numeric:
        expected = [values[n](k) for k in range(1, len(result))]
        got = result[f"ft.{n.replace('_input', '_output')}"][1:]
        assert [type(e)(g) for e, g in zip(expected, got, strict=True)] == expected, n
    last = round(1.0 / h)
    got = ft.get([n.replace("_input", "_output") for n in values])
    assert got == [values[n](last) for n in values]
    if version == 3 and interface == "cs":  # beyond float64's integers: set and get by name
        extremes = {"Int64_input": -(2 ** 63), "UInt64_input": 2 ** 64 - 1,
                    "UInt32_input": 2 ** 32 - 1, "Int8_input": -128}
        ft.set(extremes)
        assert ft.get([n.replace("_input", "_output") for n in extremes]) == list(
            extremes.values())
    system.close()


# ---------------------------------------------------------------- messages, states
def _without_resources(version: int, tmp_path) -> object:
    """Resource.fmu (Co-Simulation) without its resources/y.txt: its initialization fails and
    says where it looked, through a printf-style format string."""
    out = tmp_path / f"Resource{version}.fmu"
    with zipfile.ZipFile(fmu_path(version, "Resource")) as zin, \
            zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("resources/"):
                zout.writestr(item, zin.read(item))
    return out


@pytest.mark.parametrize("version", [1, 2, 3])
def test_fmu_messages_are_formatted(version, tmp_path):
    slave = FmuSlave(_without_resources(version, tmp_path), name="res")
    with pytest.raises(FmuError) as err:
        slave.initialize(0.0, 1.0)
        slave.get(["y"])  # FMI 1.0: fmiInitializeSlave hides the failure, the first read not
    text = str(err.value)
    assert "Failed to open resource file /" in text and "y.txt" in text and "%s" not in text
    last = slave.recent_messages(1)
    assert len(last) == 1 and last[0].startswith("[error]") and "y.txt" in last[0]
    assert slave.recent_messages(0) == []
    slave.close()
    # fmpy's own runs (its default callbacks share the C formatter) still work beside ours
    assert fmpy.simulate_fmu(str(fmu_path(version, "Dahlquist")), stop_time=0.2)[-1][1] > 0


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("interface", ["cs", "me"])
def test_fmu_state_roll_back_and_serialize(version, interface):
    """Get the state before a bounce, run past it, restore (directly and from bytes) and run
    again: the same values, for both FMI versions' state functions."""
    with FmuSlave(fmu_path(version, "BouncingBall"), interface=interface) as ball:
        ball.initialize(0.0, 3.0)
        for k in range(40):
            ball.do_step(k * 0.01, 0.01)
        saved = ball.get_state()
        data = ball.serialize_state(saved)
        assert isinstance(data, bytes) and data

        def run_on() -> list[float]:
            for k in range(40, 60):  # over the first impact at 0.4515 s
                ball.do_step(k * 0.01, 0.01)
            return ball.get(["h", "v"])

        first = run_on()
        # CS: bit for bit; ME: CVode restarts from the restored state (no history)
        same = (lambda a: a == first) if interface == "cs" else (
            lambda a: a == pytest.approx(first, rel=1e-6, abs=1e-9))
        ball.set_state(saved)
        assert same(run_on())
        restored = ball.deserialize_state(data, 0.4)
        ball.set_state(restored)
        assert same(run_on())
        ball.free_state(restored)
        ball.free_state(saved)
        assert first[1] > 0  # it bounced


# ---------------------------------------------------------------- FMI 1.0: no state, reset
@pytest.mark.parametrize("interface", ["cs", "me"])
def test_fmi1_rollback_is_refused_with_the_reason(interface):
    """FMI 1.0 has no FMU state: a run with rollback is refused before it starts, naming the
    slave and why, and so is a state asked of the slave directly."""
    system = System()
    ball = system.add("ball", FmuSlave(fmu_path(1, "BouncingBall", interface),
                                       interface=interface))
    assert not ball.can_get_state
    with pytest.raises(ValueError, match=r"'ball' \(FMI 1\.0 has no FMU state"):
        Master(system, 0.01, rollback=True)
    ball.initialize(0.0, 1.0)
    with pytest.raises(FmuError, match=r"ball: the FMU cannot get and set its state: FMI 1\.0"):
        ball.get_state()
    system.close()


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_fmi1_reset_runs_as_a_fresh_instance(interface):
    """FMI 1.0 has no reset (fmiResetSlave only for Co-Simulation, and refused after
    fmiTerminateSlave): reset() instantiates again, and the second run matches the
    reference as the first did; the new instance's messages reach the slave."""
    _, step = experiment(1, "BouncingBall", interface)
    ref = reference(1, "BouncingBall", interface)
    system = System()
    ball = system.add("fmu", FmuSlave(fmu_path(1, "BouncingBall", interface),
                                      interface=interface, logging=True))
    runs = []
    for _ in range(2):
        runs.append(Master(system, step).run(1.0, record=["fmu.h"]))
        ball.reset()
    tol = 0.0 if interface == "cs" else ME_TOLERANCE["BouncingBall"]
    for run in runs:
        np.testing.assert_allclose(run["fmu.h"], ref["h"][:len(run)], rtol=0, atol=tol)
    np.testing.assert_array_equal(runs[0]["fmu.h"], runs[1]["fmu.h"])
    if interface == "cs":  # the Reference FMUs refuse a step from elsewhere, and say so
        ball.initialize(0.0, 1.0)
        with pytest.raises(FmuError, match=r"Expected currentCommunicationPoint = 0 but was 0\.5"):
            ball.do_step(0.5, step)
    system.close()


def test_fmi1_instances_of_one_name_keep_their_own_messages(tmp_path):
    """The FMI 1.0 logger has no component environment (and the Reference FMUs pass no
    instance handle): messages are told apart by instance name, made unique per process."""
    path = _without_resources(1, tmp_path)
    first, second = FmuSlave(path, name="res"), FmuSlave(path, name="res")
    for slave in (first, second):
        slave.initialize(0.0, 1.0)
        with pytest.raises(FmuError, match="Failed to open resource file"):
            slave.get(["y"])
    assert len(first.log) == len(second.log) >= 1
    first.close()
    second.close()


def test_an_ssp_of_fmi1_and_fmi2_fmus(tmp_path):
    """FMUs of FMI 1.0 and 2.0 in one SSP, written and read back: FMI 2.0 Dahlquist's x
    through FMI 1.0 Feedthrough is the corpus's Dahlquist reference, exactly."""
    stop, step = experiment(2, "Dahlquist")
    system = System()
    system.add("decay", FmuSlave(fmu_path(2, "Dahlquist")))
    system.add("copy", FmuSlave(fmu_path(1, "Feedthrough")))
    system.connect("decay.x", "copy.Float64_continuous_input")
    ssp = system.to_ssp(tmp_path / "mixed.ssp", stop_time=stop, step=step)
    system.close()
    loaded = System.from_ssp(ssp)
    try:
        assert [s.fmi_version for s in loaded.slaves.values()] == [2, 1]
        # the source first, as in the feed-through test above: then y(t) = x(t)
        result = Master(loaded, step, order=["decay", "copy"]).run(
            stop, record=["copy.Float64_continuous_output"])
    finally:
        loaded.close()
    np.testing.assert_array_equal(result["copy.Float64_continuous_output"],
                                  reference(2, "Dahlquist", "cs")["x"])
