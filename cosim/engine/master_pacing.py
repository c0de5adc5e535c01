"""The master and the wall clock: real-time pacing (with its overruns) and the progress bar.

Pacing: communication point ``t`` is due at wall time ``t * real_time_factor`` after the first
step starts; the master sleeps until each point is due. A point reached later than one paced
step after it was due is an overrun; the schedule restarts from it (the run does not rush to
catch up), so one slow step counts once and ``behind_s`` sums the time lost."""

from __future__ import annotations

import sys
import time

__all__ = ["PROGRESS_CHUNK", "Pacer", "progress_bar"]

#: base steps per update of the progress bar (an update per step would cost more than a step)
PROGRESS_CHUNK = 1000


class Pacer:
    """Sleeps until each communication point is due; counts the overruns.

    Parameters
    ----------
    step : float
        Base communication step (s).
    real_time_factor : float
        Wall seconds per simulated second.
    """

    def __init__(self, step: float, real_time_factor: float) -> None:
        self.paced_step = step * real_time_factor
        #: steps that made the run fall behind the wall clock, and the time lost (s)
        self.overruns, self.behind_s = 0, 0.0
        self._anchor = (0, time.perf_counter())  # (communication point, its wall time)

    def pace(self, index: int) -> None:
        """Sleep until communication point ``index`` is due; count an overrun when it is more
        than one paced step late, and restart the schedule from it then."""
        anchor, wall = self._anchor
        paced_step = self.paced_step
        late = time.perf_counter() - (wall + (index - anchor) * paced_step)
        if late < 0:
            time.sleep(-late)
        elif late > paced_step:
            self.overruns += 1
            self.behind_s += late
            self._anchor = (index, time.perf_counter())


def progress_bar(progress: bool | None, n_steps: int) -> object | None:
    """A tqdm bar of ``n_steps`` steps, or None: ``progress`` True or False, or None for on
    in long runs on a terminal. The master moves it by :data:`PROGRESS_CHUNK` steps."""
    show = progress if progress is not None else (sys.stderr.isatty() and n_steps > 20_000)
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=n_steps, unit="step", mininterval=0.5)
