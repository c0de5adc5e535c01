"""The trajectory generator as a co-simulation slave: X_d, V_d, A_d of a planned path."""

from __future__ import annotations

import numpy as np

from cosim.engine.slave import PySlave
from cosim.robot.trajectory import Trajectory

__all__ = ["TrajectorySlave"]

_LAST_STEP = 2.0**52  # beyond it n h no longer holds every whole n


class TrajectorySlave(PySlave):
    """Outputs ``X_d[k]``, ``V_d[k]``, ``A_d[k]``, ``J_d[k]`` of ``trajectory`` at the slave's time
    (no inputs, so no feed-through: the master steps it after its consumers, which therefore
    read the reference of the current communication point).

    A fixed-step run asks for the reference on a grid: step ``n`` goes from
    ``t_n = start + n h`` to ``t_n + h``. The slave samples that grid ahead, ``block`` steps at
    a time in one vectorised :meth:`~cosim.robot.trajectory.Trajectory.sample` (the same
    arithmetic as :meth:`~cosim.robot.trajectory.Trajectory.sample_at`, so the same bits), and
    a step on the grid is a look-up. The grid's step is the longest step seen. A step off the
    grid (a rollback's halved step, the shorter last step of a multi-rate slave, a time the
    grid does not hold exactly) is evaluated directly. The prepared samples are a cache, not
    state: a rollback needs nothing of them.

    Parameters
    ----------
    trajectory : Trajectory
        The planned path.
    block : int, default 2048
        Grid steps sampled at a time (96 bytes each: the step's outputs).
    """

    def __init__(self, trajectory: Trajectory, block: int = 2048) -> None:
        if not (isinstance(block, int | np.integer) and block >= 1):
            raise ValueError(f"block must be a positive whole number of steps: got {block!r}")
        outs = {}
        for key, unit in (("X_d", "m"), ("V_d", "m/s"), ("A_d", "m/s2"), ("J_d", "m/s3")):
            outs.update({f"{key}[{k}]": (0.0, unit) for k in (1, 2, 3)})
        super().__init__(outputs=outs, feedthrough=False)
        self.trajectory = trajectory
        self.block = int(block)
        # X_d[1..3], V_d, A_d, J_d, the order sample_at returns, are the whole value array:
        # a step writes its row there in one copy
        self._values = self.value_array
        assert [self.index_of(n) for n in outs] == list(range(len(self._values)))
        self._forget_grid(0.0)

    def _forget_grid(self, start_time: float) -> None:
        self._start = start_time
        self._h = 0.0  # grid step: the longest step seen (a halved or partial step is shorter)
        self._drop_block()

    def _drop_block(self) -> None:
        self._loaded = -1  # grid block held in _times / _rows
        self._times: list[float] = []  # t_n of the block's steps
        self._rows = np.empty((0, 12))  # the outputs at t_n + h, one row per step
        self._next = 0  # where in the block the step after the last one is

    def _at(self, t: float) -> None:
        """Evaluate the outputs at ``t`` directly."""
        self._values[:] = np.concatenate(self.trajectory.sample_at(t))

    def _load(self, index: int) -> None:
        """Sample grid block ``index``: steps ``index * block`` to ``(index + 1) * block - 1``.
        """
        n = np.arange(index * self.block, (index + 1) * self.block)
        times = self._start + n * self._h  # the master's t = start + n h
        s = self.trajectory.sample(times + self._h)  # the same t + h a direct step evaluates
        self._times = times.tolist()
        self._rows = np.hstack([s.position, s.velocity, s.acceleration, s.jerk])
        self._loaded = index

    def setup(self, start_time: float) -> None:
        self._forget_grid(start_time)
        self._at(start_time)

    def step(self, t: float, h: float) -> None:
        k = self._next
        if h == self._h and k < len(self._times) and self._times[k] == t:  # the usual case
            self._next = k + 1
            self._values[:] = self._rows[k]
            return
        self._seek(t, h)

    def _seek(self, t: float, h: float) -> None:
        """Any step but the one after the last on the loaded block: find it on the grid (a
        longer step than any before starts a new grid), else evaluate it directly."""
        if h > self._h:
            self._h = h
            self._drop_block()
        if h == self._h and h:
            n = (t - self._start) / h
            if 0.0 <= n < _LAST_STEP:  # False for NaN: the direct path names it
                index, k = divmod(round(n), self.block)
                if index != self._loaded:
                    self._load(index)
                if self._times[k] == t:  # on the grid exactly: the row is the direct value
                    self._next = k + 1
                    self._values[:] = self._rows[k]
                    return
        self._at(t + h)
