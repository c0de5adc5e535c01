"""Controller, observer and estimator pieces against independent references: Tustin's
frequency map, scipy's bilinear and lfilter, an exact rational Schur-Cohn test, the analytic
step response of Q, robot statics, inverse kinematics and the plant FMU's heavy-cable
equilibrium."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from scipy.signal import bilinear, lfilter, lfilter_zi

from cosim import Plant
from cosim.control.compiled_step import LAYOUT, VALUES, CompiledStep
from cosim.control.estimation import WinchEstimator
from cosim.control.feedforward import FeedForwardController, critical_gains
from cosim.control.filters import DiscreteFilter, q_filter, q_over_gn, tustin
from cosim.control.observer import DisturbanceObserver, HeavyCableObserver
from cosim.control.observer_stability import sampled_observer_radius, smallest_stable_psi
from cosim.control.signals import Signal
from cosim.robot import CameraRobot
from cosim.robot.kernels import layout
from cosim.robot.pose import FeedForwardKernel
from tests.reference.observer import ObserverReference

ROBOT = CameraRobot.paper()


EPS = np.finfo(float).eps


def _kappa(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Condition number of evaluating the polynomial ``p`` at ``x``: a relative change eps of
    its coefficients moves p(x) by up to eps * kappa relatively."""
    return np.polyval(np.abs(p), np.abs(x)) / np.abs(np.polyval(p, x))


@pytest.mark.parametrize("psi", [5e-4, 0.01, 0.05, 1.0])
def test_tustin_is_the_bilinear_frequency_map(psi):
    """Tustin maps s = (2/h)(z - 1)/(z + 1): on the unit circle H_d(e^{j w h}) equals
    H_c(j (2/h) tan(w h / 2)) exactly. Checked at 1000 frequencies up to 0.99 Nyquist, to
    1e-12 where evaluating the four polynomials is well conditioned (eps kappa < 1e-13) and
    within the rounding bound 4 eps kappa everywhere (near z = 1 Q's triple pole makes a(z)
    cancel: the coefficients themselves only fix H_d to eps kappa there)."""
    h = 1e-3
    w = np.geomspace(1e-3, 0.99 * np.pi / h, 1000)
    z = np.exp(1j * w * h)
    s = 1j * (2 / h) * np.tan(w * h / 2)
    num_q, den_q = q_filter(psi)
    for num, den in ((num_q, den_q), q_over_gn(psi, 7.52e-4, 1.88e-4),
                     (np.polymul(num_q, [ROBOT.mass, 0, 0]), den_q)):  # feed-forward's
        b, a = tustin(num, den, h)
        assert a[0] == 1.0 and len(b) == len(a) == len(den)
        hd = np.polyval(b, z) / np.polyval(a, z)  # b, a in powers of z^-1, same length
        hc = np.polyval(num, s) / np.polyval(den, s)
        err = np.abs(hd / hc - 1)
        kappa = _kappa(b, z) + _kappa(a, z) + _kappa(num, s) + _kappa(den, s)
        good = EPS * kappa < 1e-13
        assert good.sum() > 100
        assert err[good].max() < 1e-12
        assert np.all(err <= 4 * EPS * kappa)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_tustin_agrees_with_scipy_bilinear(h):
    """scipy.signal.bilinear, the library's own substitution (polynomials in z, scaled by
    sqrt(2 fs)), as a second method: the same coefficients to rounding (measured 6.5e-16 of
    the largest) over psi from 0.1 ms to 2 s and the observer's and controller's filters."""
    worst = 0.0
    for psi in np.geomspace(1e-4, 2.0, 25):
        num_q, den_q = q_filter(psi)
        for num, den in ((num_q, den_q), q_over_gn(psi, 7.52e-4, 1.88e-4),
                         (np.polymul(num_q, [ROBOT.mass, 0, 0]), den_q)):
            b, a = tustin(num, den, h)
            b_ref, a_ref = bilinear(num, den, fs=1 / h)
            for x, ref in ((b, b_ref), (a, a_ref)):
                assert x.shape == ref.shape
                worst = max(worst, np.abs(x - ref).max() / np.abs(ref).max())
    assert worst < 1e-15


def test_tustin_edge_cases():
    h = 1e-3
    # a zero of num at s = 2/h makes b[0] = 0: b keeps its length
    b, a = tustin([1.0, -2 / h], [1.0, 1.0], h)
    assert b[0] == 0.0 and len(b) == 2
    # H_c(0) = -2/h, H_c(inf) = 1 map to z = 1 and z = -1
    assert np.polyval(b, 1.0) / np.polyval(a, 1.0) == pytest.approx(-2 / h, rel=1e-12)
    assert np.polyval(b, -1.0) / np.polyval(a, -1.0) == pytest.approx(1.0, rel=1e-12)
    # tiny coefficients (|b| < 1e-14) are not dropped: the result scales with num
    num, den = q_filter(0.05)
    b1, a1 = tustin(num, den, h)
    b2, a2 = tustin(num * 2.0 ** -80, den, h)
    np.testing.assert_array_equal(b2, b1 * 2.0 ** -80)
    np.testing.assert_array_equal(a2, a1)
    with pytest.raises(ValueError, match="improper"):
        tustin([1.0, 0.0, 0.0], [1.0, 1.0], h)


@pytest.mark.parametrize("psi", [5e-4, 0.05, 1.0])
def test_discrete_filter_matches_lfilter(psi):
    """DiscreteFilter on three channels against scipy.signal.lfilter, from rest and from the
    steady state of a constant input (lfilter_zi scaled by it). Both are direct form II
    transposed but round in another order; the rounding bound is eps (sum|b| + sum|a|)
    max|signal| times the l1 norm of 1/a(z) (1.3e5 at psi = 50 h: poles near z = 1)."""
    h = 1e-3
    rng = np.random.default_rng(1)
    for b, a in (tustin(*q_filter(psi), h), tustin(*q_over_gn(psi, 7.52e-4, 1.88e-4), h)):
        gain = np.abs(lfilter([1.0], a, np.r_[1.0, np.zeros(round(200 * psi / h) + 200)])).sum()
        x0 = np.array([1.0, -2.0, 5.0])
        x = rng.normal(size=(2000, 3))
        for initial, xs in ((0.0, x), (x0, x0 + 0.1 * x)):
            f = DiscreteFilter(b, a, 3, initial=initial)
            y = np.array([f(row).copy() for row in xs])
            zi = np.outer(lfilter_zi(b, a), np.broadcast_to(initial, 3))
            ref, _ = lfilter(b, a, xs, axis=0, zi=zi)
            bound = (EPS * gain * (np.abs(b).sum() + np.abs(a).sum())
                     * max(np.abs(ref).max(), np.abs(xs).max()))
            assert np.abs(y - ref).max() <= bound


def test_discrete_filter_of_other_orders_matches_lfilter():
    """Orders 0 to 2 (the compiled recursion is general; the observer runs order 3): equal to
    scipy's lfilter to rounding."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(200, 2))
    for b, a in (([0.5], [1.0]), ([0.2, 0.1], [1.0, -0.7]), ([0.1, 0.2, 0.1], [1.0, -1.1, 0.3])):
        f = DiscreteFilter(b, a, 2)
        y = np.array([f(row) for row in x])
        np.testing.assert_allclose(y, lfilter(b, a, x, axis=0), rtol=0, atol=1e-14)


def test_discrete_filter_per_channel_coefficients_run_each_channel_alone():
    """One coefficient row per channel (the observer's four Q/Gn filters as one) gives each
    channel what a one-channel filter with its own coefficients gives: the same arithmetic,
    so equal to the last bit; coefficients of a wrong shape are refused."""
    h, psi = 1e-3, 0.3
    rows = [tustin(*q_over_gn(psi, A, C), h) for A, C in ((7.5e-4, 1.9e-4), (2e-3, 0.0),
                                                            (1e-4, 5e-4))]
    b, a = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    together = DiscreteFilter(b, a, 3)
    alone = [DiscreteFilter(bi, ai, 1) for bi, ai in rows]
    x = np.random.default_rng(3).normal(size=(300, 3))
    for row in x:
        y = together(row)
        assert y.tolist() == [f(np.array([v]))[0] for f, v in zip(alone, row, strict=True)]
    with pytest.raises(ValueError, match="coefficients"):
        DiscreteFilter(b, a, 4)


def test_q_filter_step_response_and_dc_gain():
    """Q = (3 psi s + 1)/(psi s + 1)^3: with x = t/psi its unit step response is
    1 - exp(-x) (1 + x - x^2) (partial fractions 1/s - 1/(s+1) - 1/(s+1)^2 + 2/(s+1)^3)."""
    psi, h = 0.05, 1e-3
    f = DiscreteFilter(*tustin(*q_filter(psi), h), 1)
    # Tustin averages the input over each step: its samples sit half a step late
    t = (np.arange(0, 500) + 0.5) * h
    y = np.array([f(np.array([1.0]))[0] for _ in t])
    tau = t / psi
    exact = 1 - np.exp(-tau) * (1 + tau - tau ** 2)
    assert np.abs(y - exact).max() < 5e-4
    assert y.max() > 1.0  # this Q overshoots (its |Q| peaks above 1)
    for _ in range(1500):  # 2 s = 40 psi: the DC gain is 1
        last = f(np.array([1.0]))[0]
    assert abs(last - 1) < 1e-8
    with pytest.raises(ValueError, match="positive time constant"):
        q_filter(0.0)


def test_filter_starts_in_steady_state():
    f = DiscreteFilter(*tustin(*q_filter(0.05), 1e-3), 3, initial=np.array([1.0, -2.0, 5.0]))
    for _ in range(5):
        np.testing.assert_allclose(f(np.array([1.0, -2.0, 5.0])), [1.0, -2.0, 5.0], rtol=1e-9)


def _observer(psi: float = 0.05, project: bool = True, enabled: bool = True
              ) -> DisturbanceObserver:
    obs = DisturbanceObserver(psi=psi, project=project, enabled=enabled)  # Table 1, 1 ms
    obs.initialize(0.0)
    return obs


def test_observer_estimates_a_load_deviation_and_projects_out_the_null_space():
    """A drive at rest (omega = 0) whose cable pulls 1 N m more than the feed-forward assumed:
    u - lever T_cmd = -(extra load); the estimate converges to it within a few psi. (Open
    loop: the compensation is not applied, or with no drive dynamics it would integrate.)"""
    obs = _observer(project=False, enabled=False)
    T_cmd = np.array([300.0, 100.0, 120.0, 140.0])
    extra = np.array([1.0, -0.5, 0.25, 0.0])  # N m the feed-forward misses
    tau1 = ROBOT.lever * T_cmd - extra  # the torque that balances the true load at rest
    values = {**{f"T_cmd[{i}]": T_cmd[i - 1] for i in range(1, 5)},
              **{f"tau1[{i}]": tau1[i - 1] for i in range(1, 5)},
              **{f"omega[{i}]": 0.0 for i in range(1, 5)},
              **{f"X[{k}]": ROBOT.start[k - 1] for k in range(1, 4)}}
    obs.set(values)
    d = []
    for n in range(2000):  # 40 psi
        obs.do_step(n * 1e-3, 1e-3)
        obs.set({f"tau1[{i}]": tau1[i - 1] for i in range(1, 5)})
        d.append([obs.values[f"d_hat[{i}]"] for i in range(1, 5)])
    d = np.array(d)
    np.testing.assert_allclose(d[-1], -extra, atol=1e-6)
    projected = _observer(project=True, enabled=False)
    projected.set(values)
    for n in range(400):
        projected.do_step(n * 1e-3, 1e-3)
    h = ROBOT.null_vector(ROBOT.start)
    d_hat = np.array([projected.values[f"d_hat[{i}]"] for i in range(1, 5)])
    projected.enabled = True
    projected.do_step(0.4, 1e-3)
    tau2 = np.array([projected.values[f"tau2[{i}]"] for i in range(1, 5)])
    assert abs(h @ tau2) < 1e-9 and abs(h @ d_hat) > 0.1


class _OtherNull(DisturbanceObserver):
    """An observer that projects out another direction than the null vector: its own output,
    written before the compiled step, bound to the kernel's null slot."""

    outputs = {**DisturbanceObserver.outputs,
               "direction": Signal("direction", 4, "", "the direction projected out")}

    def kernel_ports(self):
        return {**super().kernel_ports(), "null": "direction"}

    def step(self, t, h):
        self.write({"direction": np.full(4, 0.5)})
        return super().step(t, h)


def _drive_observers(observers: list[DisturbanceObserver], steps: int = 300,
                     before_step=None) -> list[np.ndarray]:
    """Step each observer on the same moving inputs (a zero null direction now and then: the
    fallback to the straight-cable one); their outputs (tau, tau2, d_hat) after every step.
    ``before_step(n, values)``, when given, is called with each step's inputs first."""
    rng = np.random.default_rng(3)
    outputs: list[list[np.ndarray]] = [[] for _ in observers]
    for n in range(steps):
        values = {stem: rng.uniform(lo, hi, size) for stem, (lo, hi, size) in {
            "tau1": (5, 60, 4), "T_cmd": (100, 600, 4), "omega": (-30, 30, 4),
            "T_meas": (100, 600, 4), "null": (-1, 1, 4), "T_model": (100, 600, 4)}.items()}
        values["X"] = ROBOT.start + rng.uniform(-2, 2, 3)
        if n % 50 == 7:
            values["null"] = np.zeros(4)
        if before_step is not None:
            before_step(n, values)
        for obs, out in zip(observers, outputs, strict=True):
            obs.input_values[:] = np.concatenate([values[stem] for stem in obs.inputs])
            obs.do_step(n * 1e-3, 1e-3)
            out.append(obs.output_values[:12].copy())
    return [np.array(out) for out in outputs]


def _reference(obs: DisturbanceObserver) -> ObserverReference:
    """The plain-Python oracle with the observer's own filter coefficients and drive data."""
    r = obs.robot
    return ObserverReference((obs._q.b, obs._q.a), list(zip(obs._qgn.b, obs._qgn.a, strict=True)),
                             r.tau_min, r.tau_max, r.lever, r.null_vector)


@pytest.mark.parametrize("cls", [HeavyCableObserver, DisturbanceObserver])
@pytest.mark.parametrize("load", ["measured", "commanded"])
def test_compiled_observer_step_equals_its_reference(cls, load):
    """The compiled step (its ports bound by name) against the plain-Python observer of
    tests/reference, with the switches changed between steps; the saved and restored state
    continues the same way.

    Not bit for bit: the two round differently (the projection's dot product is a chain of
    fused multiply-adds in C, a plain sum here; the straight-cable null vector is the kernel's
    cofactors against numpy's; Python's sum starts from 0), each a few ulps of the terms of
    one step, which the stable filters carry on without growth. Measured on this random drive:
    at most 2e-16 of the largest output (issue 22 saw 2.4e-13 relative on another CPU between
    two such paths, numpy's dot product rounding as its SIMD kernel does). 1e-12 of the largest
    output of each kind (tau, tau2, d_hat) leaves margin for any machine, while a wrong slot,
    sign or switch is off by O(1)."""
    compiled = cls(psi=0.05, load=load)
    compiled.initialize(0.0)
    ref = _reference(compiled)
    known = {"commanded": lambda v: v["T_cmd"], "measured": (
        (lambda v: (v["T_cmd"] + v["T_meas"]) - v["T_model"]) if cls is HeavyCableObserver
        else (lambda v: v["T_meas"]))}[load]
    expected = []

    def reference_step(n, values):
        if n == 100:  # the switches, by name, between steps
            compiled.project = False
        if n == 150:
            compiled.enabled = False
        if n == 200:
            compiled.project = compiled.enabled = True
        out = ref.step(values["omega"], known(values), values["tau1"], values["X"],
                       values["null"] if cls is HeavyCableObserver else None,
                       compiled.project, compiled.enabled)
        expected.append(np.concatenate(out))

    got = _drive_observers([compiled], before_step=reference_step)[0]
    expected = np.array(expected)
    assert np.all(np.isfinite(got)) and np.any(got[:, 4:8] != 0)
    assert np.all(got[150:200, 4:8] == 0)  # not enabled
    np.testing.assert_array_equal(got[100:150, 4:8], got[100:150, 8:12])  # no projection
    for k in range(3):  # tau, tau2, d_hat
        part, want = got[:, 4 * k:4 * k + 4], expected[:, 4 * k:4 * k + 4]
        np.testing.assert_allclose(part, want, rtol=0, atol=1e-12 * np.abs(want).max())
    saved = compiled.save()
    again = _drive_observers([compiled])[0]
    compiled.restore(saved)
    np.testing.assert_array_equal(_drive_observers([compiled])[0], again)


def test_observer_ports_are_bound_by_name_and_checked():
    """The compiled step's layout comes from the library's slot names: a binding of the wrong
    size, an unbound slot or a stem the element lacks is refused when the step is made."""
    slots = layout("pk_observer_element")
    assert list(slots)[:3] == ["order", "project", "enabled"] and slots["out"] == 12
    obs = HeavyCableObserver(psi=0.05)
    obs.initialize(0.0)
    assert obs._compiled.offset("null") == obs.index_of("null[1]")
    assert obs._compiled.offset("out") == obs.index_of("tau[1]")
    assert np.shares_memory(obs.value_array, obs.output_values)  # the array the kernel writes
    with pytest.raises(KeyError, match="no Real 'nothing'"):
        obs.index_of("nothing")
    good = {"order": 3, "project": 1, "enabled": 1, **obs.kernel_ports()}
    for bad, message in (({**good, "known": "X"}, "needs 4 values"),
                         ({**good, "null": "nothing"}, "no port"),
                         ({k: v for k, v in good.items() if k != "X"}, "unbound"),
                         ({**good, "extra": "X"}, "no slot"),
                         ({**good, "out": ("tau", "d_hat", "tau2")}, "in a row")):
        with pytest.raises(ValueError, match=message):
            CompiledStep(obs, "pk_observer_element", bad, (LAYOUT, VALUES))


def test_an_overridden_null_vector_is_the_one_projected_out():
    """A subclass's own direction, bound to the compiled step's null slot (kernel_ports), is
    the one projected out: tau2 is orthogonal to it, not to the straight-cable null vector;
    switching the projection off passes d_hat through."""
    obs = _OtherNull(psi=0.05)
    obs.initialize(0.0)
    out = _drive_observers([obs], 50)[0]
    tau2, d_hat = out[:, 4:8], out[:, 8:12]
    assert np.max(np.abs(tau2 @ np.full(4, 0.5))) < 1e-9 < np.max(np.abs(d_hat @ np.full(4, 0.5)))
    plain = DisturbanceObserver(psi=0.05)
    plain.initialize(0.0)
    plain.project = False
    out = _drive_observers([plain], 20)[0]
    np.testing.assert_array_equal(out[:, 4:8], out[:, 8:12])


def _zoh_drive(inertia: float, friction: float, h: float) -> tuple[float, float]:
    """omega+ = ad omega + bd u for 1/(J s + C) with u held over the step (analytic)."""
    return float(np.exp(-friction * h / inertia)), float(-np.expm1(-friction * h / inertia)
                                                         / friction)


def _observer_loop_polynomial(psi: float, h: float, inertia: float, friction: float,
                              nominal_inertia: float, nominal_friction: float) -> list[Fraction]:
    """The observer loop's characteristic polynomial (z powers, highest first), exact in
    rational arithmetic from the double coefficients the observer runs: with Q = bq/aq,
    Q/Gn = bf/af, G = bd/(z - ad) and u = Q z^-1 u - (Q/Gn) G u,
    P = aq af z (z - ad) - bq af (z - ad) + bf aq bd z (8 roots: 3 + 3 filter states, the
    drive and the one-step delay)."""
    def mul(p, q):
        out = [Fraction(0)] * (len(p) + len(q) - 1)
        for i, x in enumerate(p):
            for j, y in enumerate(q):
                out[i + j] += x * y
        return out

    def add(*ps):
        n = max(map(len, ps))
        return [sum(c) for c in zip(*([Fraction(0)] * (n - len(p)) + p for p in ps),
                                    strict=True)]

    bq, aq = ([Fraction(x) for x in v] for v in tustin(*q_filter(psi), h))
    bf, af = ([Fraction(x) for x in v]
              for v in tustin(*q_over_gn(psi, nominal_inertia, nominal_friction), h))
    ad, bd = map(Fraction, _zoh_drive(inertia, friction, h))
    z, z_ad = [Fraction(1), Fraction(0)], [Fraction(1), -ad]
    return add(mul(mul(mul(aq, af), z), z_ad), [-x for x in mul(mul(bq, af), z_ad)],
               mul(mul(bf, aq), [bd, Fraction(0)]))


def _roots_inside(p: list[Fraction], r: Fraction) -> bool:
    """Every root of p (highest power first) has |z| < r: the Schur-Cohn test of p(r z),
    exact. c_0 / c_n is the reflection coefficient; the reduced polynomial is
    (c_n p(w) - c_0 p*(w)) / w."""
    n = len(p) - 1
    c = [x * r ** (n - i) for i, x in enumerate(p)][::-1]  # c[i]: coefficient of w^i
    while len(c) > 1:
        if abs(c[0]) >= abs(c[-1]):
            return False
        c = [c[-1] * x - c[0] * y for x, y in zip(c, c[::-1], strict=True)][1:]
    return True


@pytest.mark.parametrize(("h", "psi", "k", "tol"), [
    (1e-3, 5e-4, 0.8, 1e-9), (1e-3, 5e-4, 1.25, 1e-9), (1e-3, 1e-3, 0.3, 1e-9),
    (1e-3, 0.05, 0.8, 1e-9), (1e-3, 1.0, 1.25, 1e-9), (1e-2, 0.3, 0.3, 1e-9),
    (1e-4, 1.0, 0.8, 1e-7)])
def test_sampled_observer_radius_is_exact(h, psi, k, tol):
    """The radius against an exact reference: the loop's characteristic polynomial in
    rational arithmetic and the Schur-Cohn test, all roots inside r + tol and not all
    inside r - tol. The top eigenvalue has condition number up to 1e11: another state order
    of the same matrix is off by 1e-5 at psi = 1 s, h = 0.1 ms, where this one is within
    1e-8 (measured 1.3e-8; the hand-built matrix before it 0.9e-8)."""
    A, C = ROBOT.motor_A[0], ROBOT.motor_C[0]
    r = sampled_observer_radius(psi, h, k * A, C, A, C)
    p = _observer_loop_polynomial(psi, h, k * A, C, A, C)
    assert _roots_inside(p, Fraction(r + tol))
    assert not _roots_inside(p, Fraction(r - tol))


@pytest.mark.parametrize(("psi", "k", "steps", "rtol"), [
    (5e-4, 0.8, 3000, 5e-4), (5e-4, 0.5, 3000, 5e-4), (1e-3, 0.3, 3000, 5e-4),
    (0.3, 1.25, 30000, 1e-8), (0.05, 0.8, 10000, 1e-8)])
def test_sampled_observer_radius_predicts_the_loop_in_time(psi, k, steps, rtol):
    """The observer loop run in time with DiscreteFilter (the observer's filters) and the
    analytic ZOH drive, from a speed of 1 rad/s: it grows (radius > 1) or decays at the rate
    the radius gives (envelope ratio over the second half; the state is rescaled to stay
    finite). Measured 5e-5 to 1.3e-4 where complex modes dominate, 1e-10 otherwise."""
    h, A, C = 1e-3, ROBOT.motor_A[0], ROBOT.motor_C[0]
    ad, bd = _zoh_drive(k * A, C, h)
    q = DiscreteFilter(*tustin(*q_filter(psi), h), 1)
    f = DiscreteFilter(*tustin(*q_over_gn(psi, A, C), h), 1)
    omega, u = np.array([1.0]), np.array([0.0])
    log_size = np.empty(steps)
    scale = 0.0  # log of the rescaling so far
    for n in range(steps):
        u = q(u) - f(omega)  # d_hat from the last applied torque and the speed, applied
        omega = ad * omega + bd * u
        size = abs(omega[0]) + abs(u[0])
        log_size[n] = scale + np.log(size)
        if size > 1e100:
            omega, u, scale = omega / size, u / size, scale + np.log(size)
            q.z /= size
            f.z /= size
    m = steps // 10  # windows of m steps at 40-50 % and 90-100 %
    lo, hi = log_size[4 * m:5 * m].max(), log_size[-m:].max()
    rate = np.exp((hi - lo) / (5 * m))
    radius = sampled_observer_radius(psi, h, k * A, C, A, C)
    assert rate == pytest.approx(radius, rel=rtol)
    assert (rate > 1) == (radius > 1)


def test_observer_refuses_a_psi_that_makes_it_unstable():
    psi_min = smallest_stable_psi(1e-3, ROBOT)
    assert 3e-4 < psi_min < 1e-3  # about half a step at 1 ms
    with pytest.raises(ValueError, match=r"makes the observer unstable .* use psi >= "):
        DisturbanceObserver(psi=0.9 * psi_min)  # the default context: 1 ms
    DisturbanceObserver(psi=1.1 * psi_min)
    # the threshold scales with the step
    assert smallest_stable_psi(1e-2, ROBOT) == pytest.approx(10 * psi_min, rel=0.05)


def test_controller_at_rest_commands_the_static_tensions():
    ctrl = FeedForwardController(cable_weight=False)  # Table 1 at p1, no plant equilibrium
    ctrl.initialize(0.0)
    X = ROBOT.start
    ctrl.set({**{f"X_d[{k}]": X[k - 1] for k in range(1, 4)},
              **{f"X[{k}]": X[k - 1] for k in range(1, 4)}})
    ctrl.do_step(0.0, 1e-3)
    tau = np.array([ctrl.values[f"tau[{i}]"] for i in range(1, 5)])
    T = ROBOT.distribute_tensions(X, method="closest", previous=np.zeros(4)).tensions
    np.testing.assert_allclose(tau, ROBOT.lever * T, rtol=1e-12)
    Kp, Kd = critical_gains(3.0)
    assert (Kp, Kd) == (9.0, 6.0)


def test_controller_step_is_its_pd_law_and_the_feedforward_kernel():
    """The controller's one-call step on its value array: the PD acceleration
    A_d + Kp (X_d - X) + Kd (V_d - V) in plain floats, then the feed-forward kernel from the
    last chord tensions, whose result it keeps (the first from the load cells: a loop without
    an initialization exchange); a restored state continues the same way."""
    ctrl = FeedForwardController(bandwidth=5.0)  # Table 1's heavy cables
    ctrl.initialize(0.0)
    kernel = FeedForwardKernel(ctrl.robot, ctrl.Kw, cable_weight=True)
    rng = np.random.default_rng(11)
    T_prev, saved, inputs, outputs = [0.0] * 4, None, [], []
    for n in range(40):
        values = {"X_d": ctrl.robot.start + rng.uniform(-2, 2, 3), "V_d": rng.uniform(-1, 1, 3),
                  "A_d": rng.uniform(-2, 2, 3), "phi": rng.uniform(-9, 9, 4),
                  "omega": rng.uniform(-20, 20, 4), "T_meas": rng.uniform(100, 600, 4)}
        values["X"] = values["X_d"] + rng.uniform(-0.1, 0.1, 3)
        values["V"] = values["V_d"] + rng.uniform(-0.1, 0.1, 3)
        inputs.append(np.concatenate([values[stem] for stem in ctrl.inputs]))
        ctrl.input_values[:] = inputs[-1]
        if n == 20:
            saved = ctrl.save()
        ctrl.do_step(n * 1e-3, 1e-3)
        outputs.append(ctrl.output_values.copy())
        X, V = values["X"].tolist(), values["V"].tolist()
        if n == 0:
            T_prev = (values["T_meas"] - ctrl.robot.cable_weight_offsets(ctrl.robot.start)
                      ).tolist()
        a = [ad + ctrl.Kp * (xd - x) + ctrl.Kd * (vd - v) for ad, xd, x, vd, v in zip(
            values["A_d"].tolist(), values["X_d"].tolist(), X, values["V_d"].tolist(), V,
            strict=True)]
        tau, pulley_T, T_prev, null, _ = kernel(X, V, a, values["omega"].tolist(), T_prev)
        out = {stem: ctrl.output_values[ctrl.output_slice(stem)].tolist()
               for stem in ctrl.outputs}
        assert out == {"tau": tau, "T_cmd": pulley_T, "X_est": X, "T_null": null,
                       "T_model": pulley_T}
    assert ctrl.T_prev == T_prev
    ctrl.restore(saved)
    for n in range(20, 40):
        ctrl.input_values[:] = inputs[n]
        ctrl.do_step(n * 1e-3, 1e-3)
        np.testing.assert_array_equal(ctrl.output_values, outputs[n])


def test_feedforward_kernel_equals_the_numpy_composition():
    """The compiled step of the paper's controller against the same law composed from the
    robot's batched numpy functions (LU solve and determinants in the distribution): heavy
    cables, moving platform, a previous tension choice to stay close to."""
    robot = ROBOT.replace(cable_rho=0.456)
    rng = np.random.default_rng(5)
    kernel = FeedForwardKernel(robot, 0.02, cable_weight=True)
    for _ in range(20):
        X = robot.start + rng.uniform(-3, 3, 3)
        V, a, omega = rng.uniform(-2, 2, 3), rng.uniform(-3, 3, 3), rng.uniform(-50, 50, 4)
        prev = rng.uniform(100, 600, 4)
        tau, pulley_T, T, h, feasible = kernel(X.tolist(), V.tolist(), a.tolist(),
                                               omega.tolist(), prev.tolist())
        L, _ = robot.inverse_kinematics(X[None])
        f = robot.required_wrench(a) + robot.cable_rho * L.sum() / 3.0 * a
        d = robot.distribute_tensions(X[None], f[None], "closest", prev[None],
                                      cable_weight=True, raise_on_infeasible=False)
        T_ref = np.clip(d.tensions[0], robot.T_min, robot.T_max)
        pulley_ref = T_ref + robot.cable_weight_offsets(X[None])[0]
        _, L_dot, L_ddot = robot.cable_kinematics(X[None], V[None], a[None])
        tau_ref = (robot.motor_torques(pulley_ref, L_dot[0], L_ddot[0])
                   + 0.02 * (-L_dot[0] / robot.lever - omega))
        assert feasible == d.feasible[0]
        np.testing.assert_allclose(T, T_ref, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(pulley_T, pulley_ref, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(h, d.null_vector[0], rtol=0, atol=1e-15)


def test_winch_estimate_inverts_kinematics_and_sag_awareness_helps():
    X = np.array([18.0, 12.0, 7.0])
    L, _ = ROBOT.inverse_kinematics(X)
    est = WinchEstimator(ROBOT.replace(cable_rho=0.0), L0_start=L, sag_aware=False,
                         iterations=8)
    Xe, _ = est.estimate(np.zeros(4), np.zeros(4), None)
    np.testing.assert_allclose(Xe, X, atol=1e-9)
    # the plant's heavy chains at p1 (20 nodes): straight-cable FK is off by far more
    errors = {}
    for rho in (0.0456, 0.456):
        with Plant({"N_nodes": 20, "cable.rho": rho}) as plant:
            plant.initialize()
            eq = plant.equilibrium()
        for sag in (False, True):
            e = WinchEstimator(ROBOT.replace(cable_rho=rho), eq["L0"], sag_aware=sag,
                               iterations=20)
            Xe, _ = e.estimate(np.zeros(4), np.zeros(4), eq["T_pulley"])
            errors[rho, sag] = float(np.linalg.norm(Xe - ROBOT.start))
    # measured: a 3 mm rope 85 mm straight, 10.7 mm sag-aware; Table 1's cables 2.4 m and
    # 1.2 m (the parabolic sag is crude at 6-7 m of sag)
    assert errors[0.0456, True] < 0.02 and errors[0.0456, False] > 5 * errors[0.0456, True]
    assert errors[0.456, False] > 1.0 and errors[0.456, True] < errors[0.456, False]


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 60.0, 80.0])
def test_sag_shortening_follows_the_catenary_at_every_inclination(angle_deg):
    """The chord a shallow elastic catenary spans (Irvine, tests/reference) against the
    estimate L0 (1 + T/EA) - w^2 L^3 cos^2(theta) / (24 T^2): within 5 % of the sag's own
    shortening at every inclination theta of the chord (without cos^2 a steep cable would be
    given the sag of a horizontal one)."""
    from tests.reference.irvine import elastic_catenary

    robot = ROBOT.replace(cable_rho=0.0456)
    X = robot.start
    theta = np.radians(angle_deg)
    chord = 20.0
    pulley = X + chord * np.array([np.cos(theta), 0.0, np.sin(theta)])
    pulleys = np.array(robot.pulleys, dtype=float)
    pulleys[0] = pulley
    robot = robot.replace(pulleys=pulleys)
    w = robot.cable_rho * robot.gravity
    T = 400.0  # N along the chord: sag of a few centimetres
    # the unstretched length whose catenary spans the chord at about tension T
    from scipy.optimize import brentq

    def mean_tension(L0: float) -> float:
        c = elastic_catenary(chord * np.cos(theta), chord * np.sin(theta), L0, robot.EA, w)
        return 0.5 * (c.T_a + c.T_b) - T

    L0 = brentq(mean_tension, chord * (1 - 5e-3), chord * (1 + 1e-3))
    c = elastic_catenary(chord * np.cos(theta), chord * np.sin(theta), L0, robot.EA, w)
    T_mean = 0.5 * (c.T_a + c.T_b)
    est = WinchEstimator(robot, L0_start=np.full(4, L0))
    tensions = np.full(4, T_mean)
    estimated = est.chords(np.zeros(4), tensions, X)[0]
    stretched = L0 * (1 + T_mean / robot.EA)
    true_shortening = stretched - chord
    assert true_shortening > 0
    assert estimated == pytest.approx(chord, abs=0.05 * true_shortening)
