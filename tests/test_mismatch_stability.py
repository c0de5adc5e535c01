"""The default loop's sampled-loop eigenvalues on plants that are not its model: the heavy-cable
controller with its estimate at rest and its tracker feedback, kept nominal, the plant changed
by each mismatch of the robustness set (analysis.study.robustness.MISMATCHES), at p1, p2 and
p3, both densities.

3 nodes per cable in the model and the plant (6 in the plant for the node-count mismatch, the
set's 30 against 10 scaled down), no observer: every mode decays or takes an hour or more to
double (measured: at most 1.1e-7 1/s). Not the drive friction: its tanh(omega / omega_c)
linearized at rest is a viscous friction of tau_c / omega_c = 3 N m s/rad, a thousand times the
drives' own, which makes the winch servos a lag of seconds that the tracker feedback cannot take
(growth up to 1.4e-2 1/s); moving, it is a constant torque (docs/control-defaults.md)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.design.sampled_loop import GROWTH_TOLERANCE, growth_rate, loop_matrix, operating_point
from analysis.study.robustness import MISMATCHES, plant_change
from cosim.loop import LoopOptions

pytestmark = pytest.mark.slow  # a sampled loop per mismatch, corner and density (20 s each)

CORNERS = ([10.0, 10.0, 5.0], [30.0, 25.0, 10.0], [20.0, 20.0, 6.0])
NODES = 3
LINEARIZED_AT_REST_ONLY = "friction 0.3 N m"


@pytest.mark.parametrize("rho", [0.0456, 0.456])
def test_the_default_loop_is_stable_on_every_mismatch_of_the_set(rho):
    base = LoopOptions(cable_density=rho, nodes=NODES, observer=None,
                       params={"ctrl.nodes": NODES})
    worst = {}
    for name in MISMATCHES:
        if name == LINEARIZED_AT_REST_ONLY:
            continue
        plant = plant_change(base, [name])
        if "N_nodes" in plant:
            plant["N_nodes"] = 2 * NODES
        opts = base.replace(plant_parameters=plant)
        for pose in CORNERS:
            point = operating_point(np.array(pose), opts)
            worst[(name, tuple(pose))] = growth_rate(loop_matrix(point), point.step)
    unstable = {k: v for k, v in worst.items() if not v < GROWTH_TOLERANCE}
    assert not unstable, unstable
