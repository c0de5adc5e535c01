"""The ring-down study of the cables' swing (analysis/study/swing_decay.py) on the plant FMU."""

from __future__ import annotations

import pytest

from analysis.study.swing_decay import DAMPING_CASES, swing_decay
from cosim.loop.options import LoopOptions

SHORT = {"duration": 90.0, "settle": 20.0}


@pytest.mark.slow
def test_transverse_damping_shortens_the_swing():
    rates = {name: swing_decay(LoopOptions(plant_parameters=change), **SHORT).rate
             for name, change in DAMPING_CASES.items()}
    # without it only the segments' axial damping and the drives' friction reach the swing
    assert 0 < rates["none"] < rates["drag"] < rates["both"]
    assert rates["structural"] > 2 * rates["none"]
    assert rates["both"] >= 0.95 * rates["structural"]


def test_too_short_a_ring_down_is_refused():
    with pytest.raises(ValueError, match="duration = 20 s leaves fewer than three"):
        swing_decay(duration=20.0)
