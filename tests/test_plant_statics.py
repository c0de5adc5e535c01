"""Statics of the plant FMU against independent references.

- at rest with the holding torques the platform stays put (drift <= 1 mm in 5 s);
- heavy cables (N_nodes = 20): end tensions within 1 % of Irvine's elastic catenary solved
  independently (tests/reference/irvine.py) for the same unstretched length and end points;
- massless cables (N_nodes = 0): tensions within 0.1 % of rigid point-mass statics, with the
  tension split found independently by a linear program (scipy.optimize.linprog).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import linprog

from cosim.loop.plant import per_axis
from fmus.table import default_array, defaults
from tests.conftest import run_torques
from tests.reference.irvine import elastic_catenary

P1 = np.array(default_array("platform.r_start[{k}]"))
PULLEYS = np.array(default_array("pulley[{i}].r[{k}]"))
TABLE = defaults()


@pytest.mark.parametrize("n_nodes", [0, 5, 20])
def test_platform_stays_at_rest_with_holding_torques(make_plant, n_nodes):
    plant = make_plant({"N_nodes": n_nodes})
    plant.hold()
    path = run_torques(plant, 5.0, lambda t: 0.0, per_axis("platform.r[{k}]"))
    drift = np.linalg.norm(path - P1, axis=1).max()
    assert np.allclose(path[0], P1)
    assert drift <= 1e-3, f"drift {drift} m"


def _catenary_of(plant, i: int):
    """Irvine's solution for cable i of an initialized plant (lower end = platform)."""
    r = np.array(plant.get(per_axis("platform.r[{k}]")))
    L0 = plant.get([f"cable[{i + 1}].L0"])[0]
    EA = plant.get(["cable.EA"])[0]
    rho, g = TABLE["cable.rho"], TABLE["g"]
    span = float(np.hypot(*(PULLEYS[i, :2] - r[:2])))
    rise = float(PULLEYS[i, 2] - r[2])
    return elastic_catenary(span, rise, L0, EA, rho * g)


@pytest.mark.parametrize("pose", [P1, np.array([30.0, 25.0, 10.0]), np.array([20.0, 20.0, 6.0])])
def test_heavy_cable_end_tensions_match_irvine_catenary(make_plant, pose):
    plant = make_plant({"N_nodes": 20, **dict(zip(per_axis("platform.r_start[{k}]"), pose,
                                                  strict=True))})
    eq = plant.equilibrium()
    sags = []
    for i in range(4):
        cat = _catenary_of(plant, i)
        assert eq["T_platform"][i] == pytest.approx(cat.T_a, rel=0.01)
        assert eq["T_pulley"][i] == pytest.approx(cat.T_b, rel=0.01)
        # the nodes sample the curve, so their largest sag is a little below the curve's
        assert eq["sag"][i] == pytest.approx(cat.sag, rel=0.02, abs=2e-3)
        sags.append(cat.sag)
    assert max(sags) > 2.0, "Table 1's heavy cables must sag by metres somewhere"


def test_heavy_cable_converges_to_catenary_as_nodes_grow(make_plant):
    errors = []
    for n in (5, 10, 20, 40):
        plant = make_plant({"N_nodes": n})
        eq = plant.equilibrium()
        cats = [_catenary_of(plant, i) for i in range(4)]
        errors.append(max(abs(eq["T_pulley"][i] / c.T_b - 1) for i, c in enumerate(cats)))
    assert errors[-1] < errors[0] / 10  # about second order in 1/N
    assert errors[-1] < 1e-3


def _rigid_statics(pose: np.ndarray, split: float) -> np.ndarray:
    """Massless-cable tensions at ``pose``: W T = (0, 0, m g), T = T0 + lambda h, with lambda at
    the given tension split of the feasible interval (0.5 = the max-min margin point)."""
    m, g = TABLE["platform.m"], TABLE["g"]
    e = PULLEYS - pose
    W = (e / np.linalg.norm(e, axis=1, keepdims=True)).T
    T0 = np.linalg.pinv(W) @ np.array([0.0, 0.0, m * g])
    h = null_space(W)[:, 0]
    h = h if h[0] > 0 else -h
    rwn = TABLE["motor[1].r_w"] / TABLE["motor[1].n"]
    lo = max(TABLE["cable.T_min"], TABLE["motor[1].tau_min"] / rwn)
    hi = min(TABLE["cable.T_max"], TABLE["motor[1].tau_max"] / rwn)
    # margins (N): T_i - lo >= t and hi - T_i >= t; variables (lambda, t)
    A = np.vstack([np.column_stack([-h, np.ones(4)]), np.column_stack([h, np.ones(4)])])
    b = np.concatenate([T0 - lo, hi - T0])
    best = linprog([0, -1], A_ub=A, b_ub=b, bounds=[(None, None), (None, None)]).x[0]
    ends = [linprog([s, 0], A_ub=A, b_ub=b, bounds=[(None, None), (0, 0)]).x[0] for s in (1, -1)]
    lam = (ends[0] + 2 * split * (best - ends[0]) if split <= 0.5
           else best + (2 * split - 1) * (ends[1] - best))
    return T0 + lam * h


@pytest.mark.parametrize("split", [0.0, 0.25, 0.5, 1.0])
@pytest.mark.parametrize("pose", [P1, np.array([30.0, 25.0, 10.0])])
def test_massless_cables_match_rigid_statics(make_plant, pose, split):
    plant = make_plant({"N_nodes": 0, "tension_split": split,
                        **dict(zip(per_axis("platform.r_start[{k}]"), pose, strict=True))})
    eq = plant.equilibrium()
    ref = _rigid_statics(pose, split)
    np.testing.assert_allclose(eq["T_platform"], ref, rtol=1e-3)
    np.testing.assert_allclose(eq["T_pulley"], ref, rtol=1e-3)
    rwn = TABLE["motor[1].r_w"] / TABLE["motor[1].n"]
    np.testing.assert_allclose(eq["tau_hold"], rwn * ref, rtol=1e-3)
    # the elastic cable is stretched by T/EA: L_chord = L0 (1 + T/EA)
    EA = plant.get(["cable.EA"])[0]
    np.testing.assert_allclose(eq["L_chord"], eq["L0"] * (1 + ref / EA), rtol=1e-9)


def test_holding_torque_is_the_drum_load_of_the_pulley_tension(make_plant):
    """The reeling terms (gravity and kinetic energy of the reeled mass, strain energy of the
    reeled material) make the drum feel the pulley-end tension: tau = (r_w/n) T (1 + eps/2) for
    a massless cable, and for the heavy chain the same within the strain eps = T/EA."""
    rwn = TABLE["motor[1].r_w"] / TABLE["motor[1].n"]
    light = make_plant({"N_nodes": 0})
    eq = light.equilibrium()
    EA = light.get(["cable.EA"])[0]
    T = eq["T_pulley"]
    np.testing.assert_allclose(eq["tau_hold"], rwn * T * (1 + T / (2 * EA)), rtol=1e-9)
    eq = make_plant({"N_nodes": 10}).equilibrium()
    ratio = eq["tau_hold"] / (rwn * eq["T_pulley"]) - 1
    assert np.all(np.abs(ratio) <= eq["T_pulley"] / EA)


def test_table1_density_sags_by_metres_and_light_cable_does_not(make_plant):
    heavy = make_plant({"N_nodes": 10}).equilibrium()
    light = make_plant({"N_nodes": 10, "cable.rho": 0.0456}).equilibrium()
    assert heavy["sag"].max() > 4.0 and light["sag"].max() < 2.0
    # gravity and cable weight set the tension level: the smallest platform-end tension
    assert heavy["T_platform"].min() > light["T_platform"].min()
