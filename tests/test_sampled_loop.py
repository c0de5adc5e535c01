"""The sampled loop linearized as it runs (analysis/design/sampled_loop.py) against independent
references: scipy's ZOH and, above all, the nonlinear co-simulation itself."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy.signal import butter, cont2discrete, sosfiltfilt

from analysis.design.sampled_loop import (
    growth_rates,
    loop_matrix,
    loop_verdict,
    operating_point,
    zoh,
)
from cosim.control import LoopElement, Schema, parameter
from cosim.loop import LoopOptions, run_closed_loop

P1 = np.array([10.0, 10.0, 5.0])
# at rest at p1 (a 1 mm reference edge), light cables, 3 nodes (the linearization's too);
# a small torque step at t = 3 s kicks the loop
REST = {"controller": "paper", "observer": "dob",
        "waypoints": np.array([P1, P1 + np.array([0.001, 0.0, 0.0])]),
        "durations": np.array([12.0]), "cable_density": 0.0456, "nodes": 3,
        "torque_disturbance": 0.05}


def test_zoh_matches_scipy():
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
    Ad, Bd = zoh(A, B, 0.01)
    ref = cont2discrete((A, B, np.eye(5), np.zeros((5, 2))), 0.01, method="zoh")
    np.testing.assert_allclose(Ad, ref[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, ref[1], rtol=1e-12, atol=1e-14)


def test_verdict_sets_aside_the_tension_memory_mode():
    M = np.diag([1.0, 0.5, -0.9])
    v = loop_verdict(M, memory_modes=1)
    assert v.memory_modes == 1 and v.spectral_radius == pytest.approx(0.9) and v.stable
    assert not loop_verdict(np.diag([1.0, 1.01]), memory_modes=1).stable


def _run(opts: LoopOptions) -> tuple[np.ndarray, np.ndarray]:
    run = run_closed_loop(opts)
    assert run.error is None, run.error
    r = run.result
    return r["time"], np.stack([r[f"plant.platform.r[{k}]"] for k in (1, 2, 3)], axis=1)


def _envelope_growth(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """Growth rate (1/s) of the 1.5-6 rad/s band of the platform motion over 5-12 s, and its
    frequency (rad/s) from the zero crossings."""
    sos = butter(2, [1.5 / (2 * np.pi), 6.0 / (2 * np.pi)], btype="band", fs=1 / (t[1] - t[0]),
                 output="sos")
    y = sosfiltfilt(sos, x - x.mean(axis=0), axis=0)
    k = int(np.argmax(np.abs(y[t > 5]).max(axis=0)))  # the axis that moves most
    peaks = [np.abs(y[(t >= a) & (t < a + 1.0), k]).max() for a in np.arange(5.0, 11.0, 1.0)]
    rate = np.polyfit(np.arange(len(peaks)), np.log(peaks), 1)[0]
    band = y[(t > 5) & (t < 11.5), k]
    crossings = np.count_nonzero(np.diff(np.sign(band)) != 0)
    return float(rate), float(np.pi * crossings / 6.5)


@pytest.mark.slow
def test_eigenvalues_predict_the_co_simulation():
    """Linearized at rest at p1, the PD loop alone has a slowly growing mode near 3 rad/s and
    the observer at psi = 0.3 s removes it; the nonlinear co-simulation shows both."""
    point = operating_point(P1, LoopOptions(**REST, dob=False))
    rates = growth_rates(point, [0.3])
    assert 0.05 < rates["pd_only"] < 0.25
    assert rates["full"][0] < 1e-3
    z = np.linalg.eigvals(loop_matrix(point, dob=False))
    mode = z[np.argmax(np.abs(z) * (np.abs(z - 1) > 1e-7))]
    predicted_w = abs(np.angle(mode)) / point.options.step
    with ProcessPoolExecutor(2) as pool:
        pd_run, dob_run = pool.map(_run, [LoopOptions(**REST, dob=False),
                                          LoopOptions(**REST, dob=True, psi=0.3)])
    rate_pd, w_pd = _envelope_growth(*pd_run)
    rate_dob, _ = _envelope_growth(*dob_run)
    assert rate_pd == pytest.approx(rates["pd_only"], abs=0.06)
    assert w_pd == pytest.approx(predicted_w, rel=0.15)
    assert rate_dob < 0.03 < rate_pd


class TensionFeedback(LoopElement):
    """Adds k (T_pulley - T_pulley at the start) to the torque commands: an element that reads
    a plant output that is no state (the linearization differences it through the FMU)."""

    role = "actuator"
    inputs = {"tau_in": "tau", "T": "cable.T_pulley"}
    outputs = {"tau": "tau"}

    class Parameters(Schema):
        k: float = parameter(0.0, "gain", "m")

    def step(self, t, h):
        T0 = self.context.equilibrium.array("T_pulley")
        return {"tau": self.input("tau_in") + self.params.k * (self.input("T") - T0)}


def _plant_response(M: np.ndarray, n: int, x0: np.ndarray, steps: int) -> np.ndarray:
    """The plant states of the sampled loop ``M`` over ``steps`` steps from the plant state
    ``x0`` (the loop's other states at rest): a well-conditioned view of the loop, unlike its
    clustered eigenvalues near z = 1."""
    z = np.zeros(M.shape[0])
    z[:n] = x0
    out = []
    for _ in range(steps):
        z = M @ z
        out.append(z[:n].copy())
    return np.array(out)


@pytest.mark.slow
def test_an_element_reading_a_non_state_output_is_composed_exactly():
    """Inserting TensionFeedback with k = 0 leaves the sampled loop's response as it is (its
    pass-through and the tension path composed in the right order); with k > 0 the tension
    path acts (the linearized plant's output rows for the pulley tensions are live)."""
    opts = LoopOptions(controller="paper", observer="dob", cable_density=0.0456, nodes=2,
                       dob=False)
    plain = operating_point(P1, opts)
    point = operating_point(P1, opts.replace(elements=(f"{__name__}:TensionFeedback",)))
    assert "cable[1].T_pulley" in point.plant.output_names
    n = plain.plant.A.shape[0]
    x0 = np.random.default_rng(5).normal(size=n) * 1e-4
    reference = _plant_response(loop_matrix(plain), n, x0, 1000)
    same = _plant_response(loop_matrix(point), n, x0, 1000)
    np.testing.assert_allclose(same, reference, rtol=0, atol=1e-9 * np.abs(reference).max())
    live = _plant_response(loop_matrix(point, k=2e-3), n, x0, 1000)
    assert np.abs(live - reference).max() > 1e-3 * np.abs(reference).max()
