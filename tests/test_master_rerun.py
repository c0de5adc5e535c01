"""A system that runs twice runs twice (issue 21): every ``Master.run`` starts each slave from
its start state, so a second run of the same ``System`` (same or new ``Master``) gives the
first run's result bit for bit, and equals a run of the system built anew.

Before, a second run started from the first one's end: a Python source whose output starts at
1.0 started the second run at 1.3, and an FMU refused it ("fmi2SetupExperiment: Illegal call
sequence") or showed the old values.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

from cosim import FmuError, FmuSlave, Master, PySlave, System
from cosim.engine.master import InitializationError
from cosim.engine.slave import Port, Slave
from tests.fmu_factory import gain_fmu, mass_spring_fmu
from tests.reference_corpus import fmu_path

ALGORITHMS = ("gauss-seidel", "jacobi")


def _same(a: np.ndarray, b: np.ndarray) -> None:
    """Equal bit for bit (NaN included), with the same columns."""
    assert a.dtype == b.dtype
    assert a.tobytes() == b.tobytes(), {n: (a[n][a[n] != b[n]][:3], b[n][a[n] != b[n]][:3])
                                        for n in a.dtype.names if not np.array_equal(a[n], b[n])}


class _Ramp(PySlave):
    """y starts at 1.0 and grows by 0.1 per step; ``steps`` counts its steps (state that
    ``setup`` makes anew)."""

    def __init__(self) -> None:
        super().__init__(outputs={"y": 1.0}, feedthrough=False)

    def setup(self, start_time: float) -> None:
        self.steps = 0

    def step(self, t: float, h: float) -> dict[str, float]:
        self.steps += 1
        return {"y": self.values["y"] + 0.1 * self.steps}


def _accumulator() -> PySlave:
    """s = s + u h (its state is its output), no feed-through."""
    slave = PySlave(inputs={"u": 0.0}, outputs={"s": 0.25}, feedthrough=False)
    slave.step = lambda t, h: {"s": slave.values["s"] + slave.values["u"] * h}
    return slave


def _python_system() -> System:
    system = System()
    system.add("ramp", _Ramp())
    system.add("gain", PySlave.from_function(lambda t, h, u, k: {"y": k * u},
                                             {"u": 0.0}, {"y": 0.0}, {"k": 2.0}))
    system.add("acc", _accumulator())
    system.connect("ramp.y", "gain.u")
    system.connect("gain.y", "acc.u")
    system.set("gain.k", 3.0)
    return system


RECORD_PY = ["ramp.y", "gain.y", "acc.s"]


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("rates", [None, {"ramp": 2, "acc": 3}], ids=["one-rate", "rates"])
def test_python_slaves_run_twice_from_their_start(algorithm, rates):
    system = _python_system()
    master = Master(system, 0.1, algorithm=algorithm, rates=rates)
    first = master.run(1.2, record=RECORD_PY)
    assert first["ramp.y"][0] == 1.0 and first["acc.s"][0] == 0.25
    assert first["acc.s"][-1] != 0.25  # it moved: a second run from the end would differ
    second = master.run(1.2, record=RECORD_PY)
    third = Master(system, 0.1, algorithm=algorithm, rates=rates).run(1.2, record=RECORD_PY)
    fresh = Master(_python_system(), 0.1, algorithm=algorithm, rates=rates).run(
        1.2, record=RECORD_PY)
    _same(first, fresh)
    _same(second, first)
    _same(third, first)


def test_a_value_set_between_runs_is_the_next_runs_and_stays():
    """``System.set`` after a run (a parameter, which a started slave refuses) is the value
    of the next run and of the runs after it: the start values are the system's."""
    system = _python_system()
    master = Master(system, 0.1)
    k3 = master.run(0.5, record=RECORD_PY)
    system.set("gain.k", 5.0)
    k5 = master.run(0.5, record=RECORD_PY)
    k5_again = master.run(0.5, record=RECORD_PY)
    np.testing.assert_allclose(k5["gain.y"][1:], k3["gain.y"][1:] * 5.0 / 3.0, rtol=1e-15)
    _same(k5_again, k5)


def _fmu_system(version: int, tmp_path) -> System:
    """A Python source into the Reference FMU Feedthrough (FMI 1.0, 2.0 or 3.0) into Dahlquist
    (a state), and a pythonfmu mass-spring FMU driven by Feedthrough through a pythonfmu gain
    (with FMI 1.0 Reference FMUs the mass-spring is FMI 2.0's: versions mixed)."""
    system = System()
    system.add("ramp", _Ramp())
    system.add("ft", FmuSlave(fmu_path(version, "Feedthrough"), name="ft"))
    system.add("dq", FmuSlave(fmu_path(version, "Dahlquist"), name="dq"))
    system.add("gain", FmuSlave(gain_fmu(tmp_path), name="gain"))
    system.add("ms", FmuSlave(mass_spring_fmu(tmp_path, max(version, 2)), name="ms"))
    system.connect("ramp.y", "ft.Float64_continuous_input")
    system.connect("ft.Float64_continuous_output", "gain.u")
    system.connect("gain.y", "ms.F")
    system.set("gain.K", 0.5)
    system.set("dq.k", 2.0)
    system.set("ms.k", 4.0)
    return system


RECORD_FMU = ["ramp.y", "ft.Float64_continuous_output", "dq.x", "gain.y", "ms.x", "ms.v"]


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("rates", [None, {"dq": 2, "ms": 3}], ids=["one-rate", "rates"])
def test_fmus_run_twice_from_their_start(version, algorithm, rates, tmp_path):
    """Reset FMUs (the Reference FMUs' fmi2Reset/fmi3Reset, FMI 1.0's new instance in the
    loaded library, pythonfmu's new Python instance) with the system's values applied again:
    the copying FMU shows the source's start value at t = 0 again, and every later value is
    the first run's."""
    system = _fmu_system(version, tmp_path)
    try:
        master = Master(system, 0.05, algorithm=algorithm, rates=rates)
        first = master.run(0.6, record=RECORD_FMU)
        assert first["ft.Float64_continuous_output"][0] == 1.0
        assert first["dq.x"][-1] != first["dq.x"][0] and first["ms.x"][-1] != 0.0
        second = master.run(0.6, record=RECORD_FMU)
        third = master.run(0.6, record=RECORD_FMU)
    finally:
        system.close()
    fresh_system = _fmu_system(version, tmp_path)
    try:
        fresh = Master(fresh_system, 0.05, algorithm=algorithm, rates=rates).run(
            0.6, record=RECORD_FMU)
    finally:
        fresh_system.close()
    _same(first, fresh)
    _same(second, first)
    _same(third, first)


@pytest.mark.parametrize("version", [1, 2, 3])
def test_model_exchange_with_events_runs_twice_the_same(version):
    """BouncingBall through Model Exchange (CVode, state events): the solver and the event
    bookkeeping start again with the reset FMU (FMI 1.0, which has no Model Exchange reset: a
    new instance)."""
    system = System()
    system.add("ball", FmuSlave(fmu_path(version, "BouncingBall", "me"), name="ball",
                                interface="me"))
    try:
        master = Master(system, 0.05)
        first = master.run(2.0, record=["ball.h", "ball.v"])
        assert np.any(np.diff(np.sign(first["ball.v"])) > 0)  # it bounced
        _same(master.run(2.0, record=["ball.h", "ball.v"]), first)
    finally:
        system.close()


def test_rollback_runs_twice_the_same(tmp_path):
    """With rollback (a state saved per frame) and rates the rerun is the same too."""
    system = _fmu_system(2, tmp_path)
    system.slaves.pop("gain").terminate()  # pythonfmu's FMUs cannot save their state
    system.slaves.pop("ms").terminate()
    system.connections[:] = [c for c in system.connections if c.target not in ("gain", "ms")]
    try:
        master = Master(system, 0.05, rates={"dq": 2}, rollback=True)
        record = RECORD_FMU[:3]
        first = master.run(0.6, record=record)
        _same(master.run(0.6, record=record), first)
    finally:
        system.close()


class _Stubborn(FmuSlave):
    """An FMU whose reset is refused, as some exporters' are: the restart instantiates anew."""

    resets = 0

    def reset(self) -> None:
        type(self).resets += 1
        raise FmuError(f"{self.name}: fmi{self.fmi_version}Reset returned error")


@pytest.mark.parametrize("kind", ["fmi1", "fmi2", "fmi3", "pythonfmu"])
def test_an_fmu_that_refuses_reset_gets_a_new_instance(kind, tmp_path):
    """The Reference FMU Feedthrough (FMI 1.0, 2.0, 3.0) and a pythonfmu gain (y = K u, K set
    by the system) whose reset is refused: instantiated anew, with the readers and writers
    made before writing into the new instance."""
    if kind == "pythonfmu":
        path, into, out, scale = gain_fmu(tmp_path), "u", "y", 0.5
    else:
        path, into, out, scale = (fmu_path(int(kind[-1]), "Feedthrough"),
                                  "Float64_continuous_input", "Float64_continuous_output", 1.0)
    system = System()
    system.add("ramp", _Ramp())
    fmu = system.add("fmu", _Stubborn(path, name="fmu"))
    system.connect("ramp.y", f"fmu.{into}")
    if kind == "pythonfmu":
        system.set("fmu.K", scale)
    held = fmu.real_access([into])  # made before the new instance: must follow it
    record = [f"fmu.{out}"]
    try:
        master = Master(system, 0.1)
        first = master.run(0.5, record=record)
        before = _Stubborn.resets
        second = master.run(0.5, record=record)
        assert _Stubborn.resets == before + 1
        held.set([42.0])  # into the new instance, which fmpy's typed calls read
        assert fmu.get([out]) == [42.0 * scale]
    finally:
        system.close()
    assert first[f"fmu.{out}"][0] == 1.0 * scale
    _same(second, first)


class _Bare(Slave):
    """A slave of the bare protocol: nothing says it can start again."""

    def __init__(self) -> None:
        self.x = 0.0

    @property
    def ports(self) -> Mapping[str, Port]:
        return {"x": Port("x", "Real", "output")}

    def set(self, values: Mapping[str, object]) -> None:
        raise NotImplementedError

    def get(self, names: list[str]) -> list:
        return [self.x for _ in names]

    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        pass

    def do_step(self, t: float, h: float) -> None:
        self.x += h


def test_a_slave_that_cannot_restart_refuses_the_second_run():
    system = System()
    system.add("bare", _Bare())
    master = Master(system, 0.1)
    master.run(0.3, record=["bare.x"])
    with pytest.raises(InitializationError, match=r"'bare' \(_Bare\) ran before and cannot "
                       r"restart.*build the system anew with new slave objects"):
        master.run(0.3, record=["bare.x"])


def test_a_closed_fmu_refuses_the_second_run_naming_what_to_do():
    system = System()
    system.add("dq", FmuSlave(fmu_path(2, "Dahlquist"), name="dq"))
    master = Master(system, 0.1)
    master.run(0.3, record=["dq.x"])
    system.close()
    with pytest.raises(InitializationError, match=r"closed.*make a new FmuSlave of "
                       r"Dahlquist\.fmu"):
        master.run(0.3, record=["dq.x"])


def _loop_runs(options: Mapping[str, object], runs: int) -> list[np.ndarray]:
    from cosim.loop.assembly import LoopOptions, build_closed_loop

    loop = build_closed_loop(LoopOptions(**options))
    try:
        master = Master(loop.system, loop.options.step)
        return [master.run(0.15, record=loop.record_all) for _ in range(runs)]
    finally:
        loop.close()


@pytest.mark.parametrize("options", [
    {},  # the heavy-cable controller (dynamic cable model, warm-started statics) and observer
    {"dynamics": "static", "bandwidth": 2.0},  # the quasi-static references' warm start too
    {"measure": "winch", "gust": 20.0},  # the winch estimate, warm-started from the last
    {"controller": "paper", "observer": "dob", "noise": 0.01, "torque_disturbance": 0.5,
     "cable_density": 0.0456},
    {"controller": "paper", "observer": "dob", "measure": "winch", "platform_psi": 0.3,
     "cable_density": 0.0456},
], ids=["heavy", "heavy-static", "heavy-winch+gust", "paper+noise+torque", "paper-winch+psi"])
def test_the_closed_loop_runs_twice_the_same(options):
    """The loop's elements make their state in ``setup`` (filters, kernels, the noise's
    generator, the statics' warm start): the plant FMU and every element start again."""
    first, second = _loop_runs(options, 2)
    _same(second, first)


def test_an_exported_loop_runs_twice_the_same(tmp_path):
    """The loop as SSP (the plant FMU and pythonfmu FMUs of the trajectory, the paper's
    controller and observer): pythonfmu's reset makes each slave anew from its parameters."""
    from cosim.loop.assembly import LoopOptions
    from cosim.loop.ssp_export import closed_loop_ssp

    ssp = closed_loop_ssp(LoopOptions(
        controller="paper", observer="dob", cable_density=0.0456, nodes=2,
        waypoints=[[10.0, 10.0, 5.0], [11.5, 10.0, 5.5]], durations=[2.0]), tmp_path)
    system = System.from_ssp(ssp)
    record = [f"plant.platform.r[{k}]" for k in (1, 2, 3)] + [f"obs.tau[{i}]"
                                                             for i in range(1, 5)]
    try:
        master = Master(system, 1e-3)
        first = master.run(0.2, record=record)
        _same(master.run(0.2, record=record), first)
    finally:
        system.close()


def test_a_run_that_failed_in_initialization_runs_again_once_fixed(plant_path):
    """The plant FMU refuses a minimum tension that leaves no equilibrium (fmi2Error in
    initialization); set right, the same system runs, as a new one runs."""
    from cosim import Plant

    def system(t_min: float) -> System:
        out = System()
        out.add("plant", Plant(fmu=plant_path))
        out.set("plant.cable.T_min", t_min)
        return out

    with Plant(fmu=plant_path) as probe:
        good = float(probe.port("cable.T_min").start)
    record = ["plant.platform.r[3]", "plant.cable[1].T_platform"]
    broken = system(800.0)
    try:
        with pytest.raises(InitializationError, match="no static equilibrium"):
            Master(broken, 1e-3).run(0.02, record=record)
        broken.set("plant.cable.T_min", good)
        again = Master(broken, 1e-3).run(0.02, record=record)
    finally:
        broken.close()
    fresh_system = system(good)
    try:
        fresh = Master(fresh_system, 1e-3).run(0.02, record=record)
    finally:
        fresh_system.close()
    assert again["plant.platform.r[3]"][-1] != again["plant.platform.r[3]"][0]
    _same(again, fresh)
