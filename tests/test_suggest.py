"""cosim.engine.suggest.did_you_mean: the close-match hint of error messages, against
difflib's own ranking and the messages the engine builds with it."""

from __future__ import annotations

import difflib
import doctest

import pytest

import cosim.engine.suggest
from cosim import PySlave, System
from cosim.engine.suggest import did_you_mean

NAMES = ["platform.r[1]", "platform.r[2]", "platform.r[3]", "platform.m", "cable.rho"]


def test_hint_lists_the_close_matches_best_first():
    hint = did_you_mean("platform.r[4]", NAMES)
    assert hint == "; did you mean " + ", ".join(
        difflib.get_close_matches("platform.r[4]", NAMES, n=3)) + "?"
    assert hint.startswith("; did you mean platform.r[") and hint.count(",") == 2
    assert did_you_mean("cable.rh", NAMES) == "; did you mean cable.rho?"
    assert did_you_mean("platform.r[4]", NAMES, n=1).count(",") == 0


def test_nothing_close_gives_an_empty_hint():
    assert did_you_mean("omega", NAMES) == ""
    assert did_you_mean("x", []) == ""


def test_any_iterable_and_a_template():
    ports = dict.fromkeys(NAMES, 0.0)  # a mapping: its keys
    assert did_you_mean("cable.roh", ports) == "; did you mean cable.rho?"
    assert did_you_mean("cable.roh", iter(NAMES)) == "; did you mean cable.rho?"
    assert did_you_mean("cable.roh", NAMES, template=" (did you mean {}?)") == \
        " (did you mean cable.rho?)"


def test_module_examples():
    assert doctest.testmod(cosim.engine.suggest).failed == 0


def test_engine_messages_keep_their_wording():
    system = System()
    system.add("plant", PySlave({"u": 0.0}, {"y": 0.0}))
    with pytest.raises(KeyError, match=r"^\"no slave 'plnt' in the system \(have plant\); "
                                       r"did you mean plant\?\"$"):
        system.resolve("plnt.y")
    with pytest.raises(KeyError, match=r"^\"slave 'plant' has no variable 'yy'; did you mean "
                                       r"y\?\"$"):
        system.resolve("plant.yy")
    with pytest.raises(KeyError, match=r"^\"slave 'plant' has no variable 'zzz'\"$"):
        system.resolve("plant.zzz")
