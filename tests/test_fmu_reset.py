"""An FMU instance reset (fmi2Reset) runs as a fresh instance does: the loop builder reuses
the instance that solved the equilibrium as the loop's plant."""

from __future__ import annotations

import numpy as np

from cosim.engine.fmu_slave import FmuSlave


def _run(slave: FmuSlave, steps: int = 30) -> np.ndarray:
    slave.initialize()
    tau = slave.real_access([f"motor[{i}].tau" for i in range(1, 5)])
    r = slave.real_access([f"platform.r[{k}]" for k in range(1, 4)])
    out = []
    for n in range(steps):
        tau.set(np.full(4, 2.0 + 0.1 * n))
        slave.do_step(n * 1e-3, 1e-3)
        out.append(r.get().copy())
    return np.array(out)


def test_a_reset_instance_runs_as_a_fresh_one(plant_path):
    values = {"N_nodes": 2, "cable.rho": 0.0456}
    with FmuSlave(plant_path, parameters=values) as fresh:
        reference = _run(fresh)
    with FmuSlave(plant_path, parameters=values) as reused:
        first = _run(reused)
        reused.reset()
        again = _run(reused)
    assert np.array_equal(first, reference) and np.array_equal(again, reference)
    assert np.ptp(reference[:, 2]) > 0  # the torques moved the platform
