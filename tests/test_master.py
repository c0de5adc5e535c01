"""The co-simulation master against independent references: the exact discrete-time maps of a
coupled pair of third-party mass-spring FMUs (Jacobi and Gauss-Seidel differ in a known way),
fmpy.simulate_fmu on single FMUs, and checks of every bad input."""

from __future__ import annotations

import shutil
import zipfile

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.linalg import expm

from cosim import (
    AlgebraicLoopError,
    ConnectionSpecError,
    FmuError,
    FmuSlave,
    Master,
    PySlave,
    SimulationError,
    SlaveError,
    System,
)
from cosim.engine.ssp import validate_ssd
from cosim.loop.plant import per_cable
from fmus import plant_fmu, plant_source_fmu
from tests.fmu_factory import gain_fmu, mass_spring_fmu

M = {"a": (1.0, 4.0, 0.3), "b": (2.0, 1.0, 0.1)}  # m, k, c of the two masses
KC = 3.0  # coupling spring between them


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("third_party")


def _spring() -> PySlave:
    """Coupling spring (feed-through): forces on a and b from the two positions."""
    return PySlave.from_function(
        lambda t, h, xa, xb, k: {"Fa": k * (xb - xa), "Fb": k * (xa - xb)},
        inputs={"xa": (0.0, "m"), "xb": (0.0, "m")},
        outputs={"Fa": (0.0, "N"), "Fb": (0.0, "N")}, parameters={"k": KC})


def _pair(fmu_dir, version: int = 2) -> System:
    system = System()
    for name, (m, k, c) in M.items():
        system.add(name, FmuSlave(mass_spring_fmu(fmu_dir, version), name=name))
        system.set(f"{name}.m", m)
        system.set(f"{name}.k", k)
        system.set(f"{name}.c", c)
    system.set("a.x0", 1.0)
    system.add("spring", _spring())
    system.connect("a.x", "spring.xa")
    system.connect("b.x", "spring.xb")
    system.connect("spring.Fa", "a.F")
    system.connect("spring.Fb", "b.F")
    return system


def _exact_maps(h: float) -> tuple[np.ndarray, np.ndarray]:
    """Per mass the exact zero-order-hold step [x, v] -> Phi [x, v] + Gamma F."""
    phis, gammas = [], []
    for m, k, c in M.values():
        A = np.array([[0.0, 1.0, 0.0], [-k / m, -c / m, 1 / m], [0.0, 0.0, 0.0]])
        E = expm(A * h)
        phis.append(E[:2, :2])
        gammas.append(E[:2, 2])
    Phi = np.zeros((4, 4))
    Gam = np.zeros((4, 2))
    Phi[:2, :2], Phi[2:, 2:] = phis
    Gam[:2, 0], Gam[2:, 1] = gammas
    return Phi, Gam


def _reference(h: float, n: int, algorithm: str) -> np.ndarray:
    """x_a, x_b of the co-simulation itself, as a linear recursion (independent of the
    master): Gauss-Seidel uses the spring force from this step's positions, Jacobi the force
    the spring computed one step earlier (on the first step the force initialization computed
    from the start positions: values flow in initialization mode)."""
    Phi, Gam = _exact_maps(h)
    K = KC * np.array([[-1.0, 0.0, 1.0, 0.0], [1.0, 0.0, -1.0, 0.0]])
    z = np.array([1.0, 0.0, 0.0, 0.0])
    force = K @ z
    out = [z[[0, 2]]]
    for _ in range(n):
        if algorithm == "gauss-seidel":
            force = K @ z
            z = Phi @ z + Gam @ force
        else:
            z_new = Phi @ z + Gam @ force
            force = K @ z
            z = z_new
        out.append(z[[0, 2]])
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_coupled_mass_springs_match_their_exact_discrete_map(fmu_dir, algorithm, version):
    h, T = 0.05, 10.0
    system = _pair(fmu_dir, version)
    master = Master(system, step=h, algorithm=algorithm)
    if algorithm == "gauss-seidel":
        assert master.order.index("spring") < master.order.index("a")
    res = master.run(T, record=["a.x", "b.x"])
    ref = _reference(h, round(T / h), algorithm)
    np.testing.assert_allclose(res["a.x"], ref[:, 0], atol=1e-10)
    np.testing.assert_allclose(res["b.x"], ref[:, 1], atol=1e-10)
    system.close()


def test_jacobi_and_gauss_seidel_differ_and_converge_to_the_ode(fmu_dir):
    """Both converge to the continuous coupled system (first order in h); their gap is real."""
    A = np.zeros((4, 4))
    (ma, ka, ca), (mb, kb, cb) = M.values()
    A[0, 1] = A[2, 3] = 1.0
    A[1] = [-(ka + KC) / ma, -ca / ma, KC / ma, 0.0]
    A[3] = [KC / mb, 0.0, -(kb + KC) / mb, -cb / mb]
    exact = expm(A * 5.0) @ np.array([1.0, 0.0, 0.0, 0.0])
    gaps = []
    for h in (0.02, 0.01):
        ends = {}
        for algorithm in ("gauss-seidel", "jacobi"):
            system = _pair(fmu_dir)
            res = Master(system, step=h, algorithm=algorithm).run(5.0, record=["a.x"])
            ends[algorithm] = res["a.x"][-1]
            system.close()
        gaps.append(abs(ends["jacobi"] - ends["gauss-seidel"]))
        assert abs(ends["gauss-seidel"] - exact[0]) < 0.2
    assert gaps[0] > 1e-3 and 1.5 < gaps[0] / gaps[1] < 3.0  # about first order in h


def test_single_fmu_matches_fmpy_simulate_fmu(plant_path):
    tau = [3.9358427, 2.0100592, 2.03639473, 2.27935931]  # about the holding torques at p1
    start = {"N_nodes": 5, **dict(zip(per_cable("motor[{i}].tau"), [t + 0.05 for t in tau],
                                      strict=True))}
    system = System()
    system.add("plant", FmuSlave(plant_path, parameters=start))
    ours = Master(system, 1e-3).run(1.0, record=["plant.platform.r[1]", "plant.platform.r[3]"])
    system.close()
    ref = simulate_fmu(str(plant_path), start_values=start, step_size=1e-3, stop_time=1.0,
                       output=["platform.r[1]", "platform.r[3]"], output_interval=1e-3)
    # fmpy steps by (n+1)h - nh: step sizes differ from h in the last bit, so not bit-equal
    np.testing.assert_allclose(ours["plant.platform.r[3]"], ref["platform.r[3]"], rtol=1e-12)
    np.testing.assert_allclose(ours["plant.platform.r[1]"], ref["platform.r[1]"], rtol=1e-12)
    assert abs(ours["plant.platform.r[3]"][-1] - 5.0) > 1e-3


def test_model_exchange_fmu_with_cvode_and_scipy(plant_path):
    """The plant's Model Exchange interface, integrated by the master's solvers, against its
    own Co-Simulation (RK4) run (the variant with 5 node slots keeps CVode's dense LU small)."""
    path = plant_fmu(max_nodes=5)
    start = {"N_nodes": 5, **dict(zip(per_cable("motor[{i}].tau"), [4.0, 2.0, 2.0, 2.3],
                                      strict=True))}
    runs = {}
    for label, kwargs in (("cs", {}), ("cvode", {"interface": "me", "solver": "cvode"}),
                          ("scipy", {"interface": "me", "solver": "scipy", "rtol": 1e-9})):
        system = System()
        system.add("plant", FmuSlave(path, parameters=start, **kwargs))
        runs[label] = Master(system, 1e-2).run(1.0, record=["plant.platform.r[3]"])
        system.close()
    for label in ("cvode", "scipy"):
        np.testing.assert_allclose(runs[label]["plant.platform.r[3]"],
                                   runs["cs"]["plant.platform.r[3]"], atol=1e-6)


def _logged_pair(log: dict[str, list]) -> System:
    """fast.y -> slow.u; each slave logs (t, h, u) per step (not initialization's calls, at
    h = 0); fast outputs y = t + h (the time its step ends: a clock), slow y = u."""
    def logged(key, out):
        def step(t, h, u):
            if h > 0:
                log[key].append((t, h, u))
            return {"y": out(t, h, u)}
        return step

    system = System()
    system.add("fast", PySlave.from_function(logged("fast", lambda t, h, u: t + h),
                                             {"u": 0.0}, {"y": 0.0}))
    system.add("slow", PySlave.from_function(logged("slow", lambda t, h, u: u),
                                             {"u": 0.0}, {"y": 0.0}))
    system.connect("fast.y", "slow.u")
    return system


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_multi_rate_steps_slow_slaves_less_often(algorithm):
    """Rate 10 at a 0.01 s base step: the slow slave steps at t = 0, 0.1, ... by 0.1 s, the fast
    one at every 0.01 s by 0.01 s. When the slow one steps, its input is the fast one's output
    after its step from the same t (Gauss-Seidel: fast is feed-through, so it steps first) or
    before it (Jacobi); its output is held between its steps."""
    log: dict[str, list] = {"fast": [], "slow": []}
    master = Master(_logged_pair(log), 0.01, algorithm=algorithm, rates={"slow": 10})
    res = master.run(1.0, record=["slow.y"])
    fast, slow = np.array(log["fast"]), np.array(log["slow"])
    assert fast.shape == (100, 3) and slow.shape == (10, 3)
    np.testing.assert_allclose(fast[:, 0], 0.01 * np.arange(100), rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast[:, 1], 0.01, rtol=0, atol=1e-15)
    np.testing.assert_allclose(slow[:, 0], 0.1 * np.arange(10), rtol=0, atol=1e-12)
    np.testing.assert_allclose(slow[:, 1], 0.1, rtol=0, atol=1e-15)
    # the fast slave's output at the slow one's steps: t + 0.01 after its own step, t before
    expected = slow[:, 0] + 0.01 if algorithm == "gauss-seidel" else slow[:, 0]
    np.testing.assert_allclose(slow[:, 2], expected, rtol=0, atol=1e-12)
    y = res["slow.y"]
    np.testing.assert_allclose(res["time"], 0.01 * np.arange(101), rtol=0, atol=1e-12)
    for k in range(10):  # after the step from 0.1 k the output is held until the next one
        np.testing.assert_array_equal(y[10 * k + 1:10 * k + 11], slow[k, 2])


def test_multi_rate_last_slow_step_ends_at_the_stop_time():
    """0.25 s is no whole number of the slow slave's 0.1 s steps: its last step is 0.05 s (it
    used to step to 0.3 s, past the stop time an FMU was set up with)."""
    log: dict[str, list] = {"fast": [], "slow": []}
    res = Master(_logged_pair(log), 0.01, rates={"slow": 10}).run(0.25, record=["slow.y"])
    slow = np.array(log["slow"])
    np.testing.assert_allclose(slow[:, 0], [0.0, 0.1, 0.2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(slow[:, 1], [0.1, 0.1, 0.05], rtol=0, atol=1e-15)
    assert slow[-1, 0] + slow[-1, 1] == pytest.approx(0.25, abs=1e-12)
    assert len(log["fast"]) == 25 and res["time"][-1] == pytest.approx(0.25)


def test_algebraic_loop_is_reported_with_its_variables(fmu_dir):
    system = System()
    system.add("g1", FmuSlave(gain_fmu(fmu_dir), name="g1"))
    system.add("g2", FmuSlave(gain_fmu(fmu_dir), name="g2"))
    system.connect("g1.y", "g2.u")
    system.connect("g2.y", "g1.u")
    with pytest.raises(AlgebraicLoopError, match=r"g1.y -> g2.u -> g2.y -> g1.u -> g1.y"):
        Master(system, 0.01)
    Master(system, 0.01, algorithm="jacobi")  # Jacobi has no ordering problem
    system.close()


def test_connection_checks(plant_path):
    system = System()
    system.add("plant", FmuSlave(plant_path))
    system.add("ctrl", PySlave(inputs={"x": (0.0, "m"), "flag": 0.0},
                               outputs={"tau": (0.0, "N.m"), "force": (0.0, "N")}))
    with pytest.raises(KeyError, match=r"did you mean platform.r\[3\], platform.r\[2\]"):
        system.connect("plant.platform.r[l]", "ctrl.x")
    with pytest.raises(KeyError, match=r"no slave 'plnt'.*did you mean plant"):
        system.connect("plnt.platform.r[1]", "ctrl.x")
    with pytest.raises(ConnectionSpecError, match=r"motor\[1\].tau is an input, not an output"):
        system.connect("plant.motor[1].tau", "ctrl.x")
    with pytest.raises(ConnectionSpecError, match="not an input"):
        system.connect("ctrl.tau", "plant.platform.m")
    with pytest.raises(ConnectionSpecError, match=r"is Boolean but ctrl\.flag is Real"):
        system.connect("plant.cable[1].slack", "ctrl.flag")
    with pytest.raises(ConnectionSpecError, match="unit clash: ctrl.force is in N, "
                       r"plant.motor\[1\].tau in N.m"):
        system.connect("ctrl.force", "plant.motor[1].tau")
    system.connect("ctrl.tau", "plant.motor[1].tau")
    with pytest.raises(ConnectionSpecError, match="already driven"):
        system.connect("ctrl.tau", "plant.motor[1].tau")
    with pytest.raises(ConnectionSpecError, match="only parameters and inputs can be set"):
        system.set("plant.platform.r[1]", 3.0)
    system.close()


def test_failure_keeps_what_was_recorded_and_writes_csv(tmp_path):
    def step(t, h, u):
        if t >= 0.5 - 1e-12:
            raise RuntimeError("sensor lost")
        return {"y": t + h}

    system = System()
    system.add("s", PySlave.from_function(step, {"u": 0.0}, {"y": 0.0}))
    with pytest.raises(SimulationError, match=r"t = 0.5 s in slave 's'.*sensor lost") as err:
        Master(system, 0.1).run(1.0, record=["s.y"], csv_path=tmp_path / "run.csv")
    res = err.value.result
    np.testing.assert_allclose(res["time"], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert lines[0] == '"time","s.y"' and len(lines) == 7


def test_fmu_error_carries_its_log_message(plant_path):
    system = System()
    plant = system.add("plant", FmuSlave(plant_path, parameters={"N_nodes": 10,
                                                                 "h_internal": 0.02}))
    system.add("push", PySlave(outputs={"tau": (5.0, "N.m")}, feedthrough=False))
    system.slaves["push"].step = lambda t, h: None  # type: ignore[method-assign]
    system.connect("push.tau", "plant.motor[1].tau")
    with pytest.raises(SimulationError, match=r"slave 'plant'.*fmi2DoStep returned error.*"
                       r"diverged") as err:
        Master(system, 0.02).run(20.0, record=["plant.platform.r[3]"])
    assert len(err.value.result) > 1 and np.isfinite(err.value.result["plant.platform.r[3]"]).all()
    plant.close()


def test_rollback_halves_a_failing_step():
    """A slave refuses steps longer than 0.05 s after t = 0.3: with rollback the master retries
    that step as halves and finishes."""
    def step(t, h, u):
        if t >= 0.3 and h > 0.05 + 1e-12:
            raise SlaveError("step too long")
        return {"y": t + h}

    def build():
        system = System()
        system.add("s", PySlave.from_function(step, {"u": 0.0}, {"y": 0.0}))
        return system

    with pytest.raises(SimulationError):
        Master(build(), 0.1).run(1.0, record=["s.y"])
    master = Master(build(), 0.1, rollback=True)
    res = master.run(1.0, record=["s.y"])
    assert master.rollbacks == 7
    np.testing.assert_allclose(res["s.y"], res["time"])


def test_a_failure_names_its_slave_and_each_run_counts_its_own_rollbacks():
    """The slave a failure happened in comes up with the exception, also after rollback gave
    up, and what the master says after a run (``rollbacks``) is that run's (``last_run``)."""
    def source(t, h, u):
        return {"y": t + h}

    def refuses(t, h, u):
        if t >= 0.3 - 1e-12:
            raise SlaveError("step refused")
        return {"y": u}

    system = System()
    system.add("a", PySlave.from_function(source, {"u": 0.0}, {"y": 0.0}))
    system.add("b", PySlave.from_function(refuses, {"u": 0.0}, {"y": 0.0}))
    system.connect("a.y", "b.u")
    master = Master(system, 0.1, rollback=True, max_halvings=2)
    for _ in range(2):  # the second run starts afresh
        with pytest.raises(SimulationError, match=r"in slave 'b': .*step refused") as err:
            master.run(1.0, record=["b.y"])
        assert err.value.slave == "b" and err.value.time == pytest.approx(0.3)
        assert master.rollbacks == 2 and master.last_run.t == pytest.approx(0.3)
        assert len(err.value.result) == 4  # 0 to 0.3 s


def test_callback_stops_the_run_and_csv_round_trips(tmp_path, plant_path):
    system = System()
    system.add("plant", FmuSlave(plant_path, parameters={"N_nodes": 0}))
    res = Master(system, 1e-3).run(1.0, record=["plant.platform.r[3]", "plant.cable[2].slack"],
                                   callback=lambda t: t < 0.25 - 1e-9,
                                   csv_path=tmp_path / "r.csv")
    assert res["time"][-1] == pytest.approx(0.25)
    assert res.dtype["plant.cable[2].slack"] == np.bool_
    back = np.genfromtxt(tmp_path / "r.csv", delimiter=",", names=True)
    np.testing.assert_allclose(back["time"], res["time"])
    system.close()


def test_bad_files_are_named(tmp_path, plant_path):
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    with pytest.raises(FmuError, match=r"junk\.fmu is not a readable FMU"):
        FmuSlave(junk)
    with pytest.raises(FileNotFoundError, match=r"missing\.fmu does not exist"):
        FmuSlave(tmp_path / "missing.fmu")
    src = tmp_path / "source_only.fmu"
    shutil.copy(plant_source_fmu(), src)
    with pytest.raises(FmuError, match=r"has no binary for this platform.*fmpy compile"):
        FmuSlave(src)
    other = tmp_path / "windows_only.fmu"
    with zipfile.ZipFile(plant_path) as zin, zipfile.ZipFile(other, "w") as zout:
        for item in zin.infolist():
            if item.filename.startswith("binaries/linux64/"):
                zout.writestr(item.filename.replace("linux64", "win64")
                              .replace(".so", ".dll"), zin.read(item))
            elif not item.filename.startswith("sources/"):
                zout.writestr(item, zin.read(item))
    with pytest.raises(FmuError, match=r"has no binary for this platform.*win64"):
        FmuSlave(other)


def test_bad_master_arguments():
    system = System()
    system.add("s", PySlave(outputs={"y": 0.0}))
    with pytest.raises(ValueError, match="communication step -1"):
        Master(system, -1)
    with pytest.raises(ValueError, match="unknown algorithm 'newton'"):
        Master(system, 0.1, algorithm="newton")
    with pytest.raises(KeyError, match="unknown slave 'x'"):
        Master(system, 0.1, rates={"x": 2})
    with pytest.raises(ValueError, match="whole number of steps"):
        Master(system, 0.3).run(1.0)
    with pytest.raises(ValueError, match=r"contain no '\.'"):
        system.add("a.b", PySlave())


def test_system_round_trips_through_ssp_and_runs_the_same(fmu_dir, tmp_path):
    def build() -> System:
        system = System()
        for name, (m, k, c) in M.items():
            system.add(name, FmuSlave(mass_spring_fmu(fmu_dir), name=name))
            for var, value in (("m", m), ("k", k), ("c", c)):
                system.set(f"{name}.{var}", value)
        system.set("a.x0", 1.0)
        for name, K in (("ga", 2.0), ("gb", -1.5)):
            system.add(name, FmuSlave(gain_fmu(fmu_dir), name=name))
            system.set(f"{name}.K", K)
        system.connect("a.x", "gb.u")
        system.connect("gb.y", "b.F")
        system.connect("b.x", "ga.u")
        system.connect("ga.y", "a.F")
        return system

    original = build()
    fmus_before = {f: f.read_bytes() for f in fmu_dir.glob("*.fmu")}
    path = original.to_ssp(tmp_path / "pair.ssp", stop_time=5.0, step=0.01)
    assert path == tmp_path / "pair.ssp" and path.is_file()
    assert {f: f.read_bytes() for f in fmu_dir.glob("*.fmu")} == fmus_before  # untouched
    assert validate_ssd(path) == []
    loaded = System.from_ssp(path)
    assert [str(c) for c in loaded.connections] == [str(c) for c in original.connections]
    runs = [Master(s, 0.01).run(5.0, record=["a.x", "b.x"]) for s in (original, loaded)]
    np.testing.assert_array_equal(runs[0]["a.x"], runs[1]["a.x"])
    assert np.abs(runs[0]["b.x"]).max() > 0.1
    original.close()
    loaded.close()
