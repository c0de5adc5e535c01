"""One cable's modes against Irvine's linear theory (analysis.design.cable_modes).

- the theory: the symmetric roots' limits (taut string, inextensible cable, the crossovers at
  lambda^2 = 4 k^2 pi^2) and brackets; the inclined form is the horizontal one in the chord's
  frame;
- the plant, one cable of the FMU clamped at rest: a taut chain is the discrete string exactly;
  at 41 nodes the first three modes of each family are within 1 % of Irvine's wherever his
  assumptions hold (taut through the crossover to lambda^2 = 170, both densities), within 4 % at
  20 nodes; the error falls as (N + 1)^-2;
- where theory and plant part: Table 1's deep sag at p1 (in-plane modes mixed, 4-12 % below
  Irvine's), the first antisymmetric mode 5.3 (d/L)^2 below 2 pi w0, and the inclined crossover
  (the modes Irvine has equal mix and split).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from analysis.design.cable_modes import (
    CASES,
    FAMILIES,
    ChainModes,
    clamped_cable_modes,
    convergence_order,
    errors,
    irvine_modes,
    symmetric_roots,
)

# where Irvine's assumptions hold (flat sag, tension nearly uniform along the cable)
HOLDS = ["taut, 0.456", "taut, 0.0456", "crossover, 0.456", "crossover, 0.0456",
         "deep, 0.0456", "Table 1 p1, 0.0456"]
ONE_PERCENT_NODES = 41  # found: 38-41 over HOLDS (worst the 3rd antisymmetric, beta = 6 pi)


@cache
def _modes(case: str, n_nodes: int) -> ChainModes:
    c = CASES[case]
    return clamped_cable_modes(c.parameters, c.cable, n_nodes)


def test_symmetric_roots_limits_and_crossovers():
    k = np.arange(1, 4)
    np.testing.assert_allclose(symmetric_roots(0.0), (2 * k - 1) * np.pi, rtol=1e-15)
    np.testing.assert_allclose(symmetric_roots(1e-9), (2 * k - 1) * np.pi, rtol=1e-9)
    # inextensible: tan x = x
    np.testing.assert_allclose(symmetric_roots(1e12), 2 * np.array([4.493409457909064,
                                                                    7.725251836937707,
                                                                    10.904121659428899]),
                               rtol=1e-9)
    # the k-th symmetric mode passes the k-th antisymmetric (2 k pi) at lambda^2 = 4 k^2 pi^2
    for j in k:
        beta = symmetric_roots(4 * j**2 * np.pi**2)
        assert beta[j - 1] == pytest.approx(2 * j * np.pi, rel=1e-12)
    lambda2 = np.geomspace(1e-3, 1e4, 40)
    betas = np.array([symmetric_roots(x) for x in lambda2])
    assert np.all(np.diff(betas, axis=0) > 0)  # stiffer in lambda^2, within each bracket
    assert np.all((betas > (2 * k - 1) * np.pi) & (betas < (2 * k + 1) * np.pi))
    x, lam = betas / 2, lambda2[:, None]  # the equation times lambda^2 cos x, to its scale
    residual = lam * np.sin(x) - (lam * x - 4 * x**3) * np.cos(x)
    assert np.abs(residual / (lam * x + 4 * x**3)).max() < 1e-13
    with pytest.raises(ValueError, match="lambda"):
        symmetric_roots(-1.0)


def test_inclined_form_is_the_horizontal_one_in_the_chords_frame():
    L, H, m, EA, g = 25.0, 300.0, 0.456, 2e5, 9.81
    flat = irvine_modes(L, 0.0, H, m, EA, g)
    w0 = np.sqrt(H / m) / L
    np.testing.assert_allclose(flat.out_of_plane, np.pi * np.arange(1, 4) * w0, rtol=1e-15)
    np.testing.assert_allclose(flat.antisymmetric, 2 * flat.out_of_plane, rtol=1e-15)
    d = m * g * L**2 / (8 * H)
    assert flat.lambda2 == pytest.approx((m * g * L / H) ** 2 * L * EA
                                         / (H * L * (1 + 8 * (d / L) ** 2)), rel=1e-14)
    theta = 0.4
    tilted = irvine_modes(L, theta, H, m, EA, g)
    rotated = irvine_modes(L, 0.0, H / np.cos(theta), m, EA, g * np.cos(theta))
    for fam in FAMILIES:
        np.testing.assert_allclose(getattr(tilted, fam), getattr(rotated, fam), rtol=1e-14)
    assert tilted.lambda2 == pytest.approx(rotated.lambda2, rel=1e-14)


@pytest.mark.parametrize("case", ["taut, 0.456", "taut, 0.0456"])
def test_taut_chain_is_the_discrete_string(case):
    """N equal masses on a string fixed at both ends: w_j = 2 (N+1) w0 sin(j pi / (2 (N+1))),
    j = k out of plane, 2k antisymmetric, 2k - 1 symmetric (there times Irvine's sag shift)."""
    n = 10
    modes = _modes(case, n)
    assert [modes.family.count(f) for f in FAMILIES] == [n, n, n]  # transverse and stretch
    th = modes.theory()
    k = np.arange(1, 4)

    def string(j: np.ndarray) -> np.ndarray:
        return 2 * (n + 1) * th.w0 * np.sin(j * np.pi / (2 * (n + 1)))

    np.testing.assert_allclose(modes.of("out_of_plane"), string(k), rtol=3e-4)
    np.testing.assert_allclose(modes.of("antisymmetric"), string(2 * k), rtol=3e-4)
    np.testing.assert_allclose(modes.of("symmetric"),
                               string(2 * k - 1) * th.symmetric / ((2 * k - 1) * np.pi * th.w0),
                               rtol=3e-4)
    assert modes.purity.min() > 0.99


@pytest.mark.parametrize(("n_nodes", "tol"), [
    (20, 0.04), pytest.param(ONE_PERCENT_NODES, 0.01, marks=pytest.mark.slow)])
@pytest.mark.parametrize("case", HOLDS)
def test_irvine_within_tolerance(case, n_nodes, tol):
    modes = _modes(case, n_nodes)
    assert modes.family.count("out_of_plane") == n_nodes
    for fam, err in errors(modes).items():
        assert err.size == 3, fam
        assert np.abs(err).max() < tol, (fam, err)


@pytest.mark.parametrize("case", ["crossover, 0.456", "crossover, 0.0456",
                                  "crossover inclined, 0.456"])
def test_crossover_cases_sit_at_the_crossover(case):
    assert _modes(case, ONE_PERCENT_NODES).theory().lambda2 == pytest.approx(4 * np.pi**2,
                                                                              rel=0.01)


@pytest.mark.parametrize("case", ["taut, 0.456", "taut, 0.0456"])
def test_error_falls_as_inverse_square_of_segments(case):
    """Against the theory where it is exact (taut): the lumped string's O(l_s^2)."""
    counts = (9, 19, 39)
    errs = [errors(_modes(case, n)) for n in counts]
    for fam in FAMILIES:
        for k in range(3):
            p = convergence_order(counts, [e[fam][k] for e in errs])
            assert 1.9 < p < 2.1, (fam, k, p)


@pytest.mark.parametrize("case", ["crossover, 0.0456", "deep, 0.0456", "deep, 0.456"])
def test_chain_converges_at_second_order(case):
    """Without the theory (which has its own error there): three-point order of the chain's
    frequencies with 10, 20, 40 segments, for modes that are cleanly one family."""
    modes = [_modes(case, n) for n in (9, 19, 39)]
    for fam in FAMILIES:
        w = [m.of(fam) for m in modes]
        p = np.log2((w[0] - w[1]) / (w[1] - w[2]))
        clean = modes[-1].purity[[f == fam for f in modes[-1].family]][:3] > 0.95
        assert np.all((p[clean] > 1.8) & (p[clean] < 2.2)), (fam, p)


def test_theory_parts_at_table1_deep_sag():
    """p1, the longest cable, 0.456 kg/m: sag 1:6.5 and a tension 65 % higher at the pulley
    than at the platform. The in-plane modes are no longer symmetric or antisymmetric and lie
    4-12 % below Irvine's; out of plane (which feels only the tension) within 3 %."""
    modes = _modes("Table 1 p1, 0.456", ONE_PERCENT_NODES)
    th = modes.theory()
    assert th.sag_ratio > 1 / 8 and th.lambda2 > 1000
    err = errors(modes)
    assert np.all(err["symmetric"] < -0.03) and np.all(err["antisymmetric"] < -0.04)
    assert err["antisymmetric"][0] < -0.1
    assert np.abs(err["out_of_plane"]).max() < 0.03
    in_plane = [f != "out_of_plane" for f in modes.family]
    assert modes.purity[in_plane][:6].max() < 0.7


def test_inclined_crossover_is_avoided():
    """At 9 deg the first symmetric and antisymmetric modes, equal in Irvine's theory, mix and
    split (Triantafyllou 1984): the tension changes by 5 % along the cable."""
    modes = _modes("crossover inclined, 0.456", ONE_PERCENT_NODES)
    th = modes.theory()
    assert th.symmetric[0] == pytest.approx(th.antisymmetric[0], rel=1e-3)
    sym, anti = modes.of("symmetric")[0], modes.of("antisymmetric")[0]
    assert (sym - anti) / th.antisymmetric[0] > 0.01
    first = [i for i, f in enumerate(modes.family) if f != "out_of_plane"][:2]
    assert modes.purity[first].max() < 0.6


@pytest.mark.parametrize("case", ["deep, 0.0456", "deep, 0.456", "Table 1 p1, 0.456"])
def test_first_antisymmetric_falls_with_the_square_of_the_sag(case):
    """Flat-sag theory has the first in-plane antisymmetric mode at 2 pi w0 whatever the sag;
    the chain's continuum limit (Richardson, 20 and 40 segments) lies 5.3 (d/L)^2 below it,
    from sag 1:38 to Table 1's 1:6.5 (-0.4 % to -12 %): the term the theory drops."""
    a, b = _modes(case, 19), _modes(case, 39)
    th = b.theory()
    limit = (4 * b.of("antisymmetric")[0] - a.of("antisymmetric")[0]) / 3
    assert (limit / th.antisymmetric[0] - 1) / th.sag_ratio**2 == pytest.approx(-5.3, abs=0.3)
