"""The trajectory slave (cosim.loop.trajectory_slave) against a direct evaluation.

The slave serves steps on the master's grid from samples it prepared ahead; the reference is
:meth:`Trajectory.sample_at` at the time the step ends, evaluated directly for every step, on
the grid, off it and after a rollback. They must agree bit for bit (the prepared samples use
the same arithmetic), so the comparisons are exact, signed zeros included.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim import Master, PySlave, SlaveError, System
from cosim.loop.trajectory_slave import TrajectorySlave
from cosim.robot.trajectory import plan

# a short path (0.17 s) so that short runs cross corners, the parabolic mid-edge switch and the
# rest after the end
WAYPOINTS = [[1.0, 2.0, 3.0], [1.5, -0.0, 3.2], [0.7, 0.4, 2.9], [1.0, 2.0, 3.0]]
DURATIONS = [0.05, 0.1, 0.02]
H = 1e-3  # not a binary fraction: the grid times are rounded, as in a real run


def direct(trajectory, t: float) -> list[float]:
    return [float(v) for vec in trajectory.sample_at(t) for v in vec]


def assert_same_bits(got, expected) -> None:
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    np.testing.assert_array_equal(got.view(np.int64), expected.view(np.int64))


class _Counting:
    """The trajectory, counting the direct evaluations the slave asks for."""

    def __init__(self, trajectory) -> None:
        self.trajectory, self.calls = trajectory, 0

    def sample(self, t):
        return self.trajectory.sample(t)

    def sample_at(self, t):
        self.calls += 1
        return self.trajectory.sample_at(t)


@pytest.mark.parametrize("method", ["parabolic", "quintic"])
def test_grid_steps_off_grid_steps_and_a_new_step_size_equal_direct_evaluation(method):
    trajectory = plan(WAYPOINTS, DURATIONS, method)
    counting = _Counting(trajectory)
    slave = TrajectorySlave(counting, block=7)  # many blocks, steps at their edges
    start = -0.013  # before the path starts; 250 steps run past its end
    slave.initialize(start, 1.0)
    names = list(slave.values)
    assert_same_bits([slave.values[n] for n in names], direct(trajectory, start))
    assert counting.calls == 1

    def check(t: float, h: float) -> None:
        slave.do_step(t, h)
        assert_same_bits([slave.values[n] for n in names], direct(trajectory, t + h))

    for n in range(250):
        check(start + n * H, H)
    assert counting.calls == 1  # every one of them from the prepared grid
    # off the grid: a time between grid points, a halved step (a rollback's), a time a few
    # ulps off a grid point
    t = start + 40 * H
    for off_t, off_h in ((t + 3e-4, H), (t, H / 2), (t + H / 2, H / 2),
                         (np.nextafter(t, 1.0), H)):
        check(off_t, off_h)
    assert counting.calls == 5
    for n in range(41, 60):  # back on the grid
        check(start + n * H, H)
    assert counting.calls == 5
    # a longer step: the grid follows it
    for n in range(0, 90):
        check(start + n * (2 * H), 2 * H)
    assert counting.calls == 5


class _FailsOnce(PySlave):
    """Discards its step from ``reject_at`` once; the master must roll back and retry."""

    def __init__(self, reject_at: float) -> None:
        super().__init__(outputs={"y": 0.0}, feedthrough=False)
        self.reject_at, self.refused = reject_at, False

    def step(self, t: float, h: float) -> dict[str, float]:
        if abs(t - self.reject_at) < 1e-9 and not self.refused:
            self.refused = True
            raise SlaveError(f"step from t = {t:g} s discarded")
        return {"y": t + h}


@pytest.mark.parametrize("rates", [None, {"traj": 2, "direct": 2}], ids=["rate-1", "rate-2"])
def test_after_a_rollback_the_slave_equals_direct_evaluation(rates):
    """The run rolls back at 0.06 s (the frame retried in halves: steps off the grid); every
    recorded reference equals the direct evaluation of a slave stepped alongside."""
    trajectory = plan(WAYPOINTS, DURATIONS, "parabolic")
    system = System()
    traj = system.add("traj", TrajectorySlave(trajectory, block=16))
    names = list(traj.values)
    reference = PySlave.from_function(
        lambda t, h: dict(zip(names, direct(trajectory, t + h), strict=True)),
        inputs={}, outputs=dict.fromkeys(names, 0.0), feedthrough=False)
    system.add("direct", reference)
    system.add("fails", _FailsOnce(0.06))
    master = Master(system, H, rates=rates, rollback=True)
    result = master.run(0.2, record=[f"{s}.{n}" for s in ("traj", "direct") for n in names])
    assert master.rollbacks == 1
    assert_same_bits([result[f"traj.{n}"][0] for n in names], direct(trajectory, 0.0))
    for n in names:  # (the reference has its start values at 0)
        assert_same_bits(result[f"traj.{n}"][1:], result[f"direct.{n}"][1:])
    assert np.abs(result["traj.V_d[1]"]).max() > 1.0  # the path moved in the recorded rows


def test_bad_block_is_named():
    with pytest.raises(ValueError, match="block must be a positive whole number"):
        TrajectorySlave(plan(WAYPOINTS, DURATIONS), block=0)
