"""The exception hierarchy (cosim/errors.py): every error the project defines derives from
CablecamError through its layer's base, keeps a builtin base (so ``except ValueError`` still
catches refused input), and none is named like a builtin."""

from __future__ import annotations

import builtins
import importlib
import inspect
import pickle
import pkgutil

import numpy as np
import pytest

import analysis
import cosim
import fmus
from cosim.engine.master import InitializationError, SimulationError
from cosim.errors import AnalysisError, CablecamError, ControlError, EngineError, RobotError

# exceptions that are no errors: a slave ending the run itself, the callback's stop
NOT_ERRORS = {"SlaveTerminated", "Stop"}
LAYER_BASES = {"cosim.engine": EngineError, "cosim.robot": RobotError,
               "cosim.control": ControlError, "analysis": AnalysisError, "fmus": CablecamError}


def _defined_exceptions() -> list[type[BaseException]]:
    found = {}
    for package in (cosim, analysis, fmus):
        for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
            # the bases themselves are checked by their use; __main__ would run the CLI
            if info.name == "cosim.errors" or info.name.endswith("__main__"):
                continue
            module = importlib.import_module(info.name)
            for _, obj in inspect.getmembers(module, inspect.isclass):
                if (issubclass(obj, Exception) and not issubclass(obj, Warning)
                        and obj.__module__ == info.name and obj.__name__ not in NOT_ERRORS):
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return list(found.values())


ERRORS = _defined_exceptions()


def test_the_errors_are_found():
    names = {e.__name__ for e in ERRORS}
    assert {"SlaveError", "SimulationError", "ConnectionSpecError", "InfeasibleStatics",
            "ParameterError", "ConfigError", "BuildError"} <= names


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: e.__name__)
def test_every_error_has_the_common_base_its_layers_and_a_builtin_one(error):
    assert error.__name__ not in dir(builtins), f"{error.__name__} shadows a builtin"
    layer = next((base for prefix, base in LAYER_BASES.items()
                  if error.__module__.startswith(prefix)), CablecamError)
    assert issubclass(error, layer), f"{error.__name__} is no {layer.__name__}"
    builtin = [b for b in error.__mro__[1:]
               if b.__module__ == "builtins" and b not in (Exception, BaseException, object)]
    assert builtin, f"{error.__name__} keeps no builtin base (ValueError, RuntimeError, ...)"


def test_a_simulation_error_survives_a_process_boundary():
    """A failed run's error crosses to the main process with the run (reproduce's workers)."""
    for kind in (SimulationError, InitializationError):
        err = kind("run failed at t = 0.5 s", np.arange(3.0), 0.5, "plant", ["too far"])
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is kind and str(back) == str(err)
        assert (back.time, back.slave, back.messages) == (0.5, "plant", ["too far"])
        np.testing.assert_array_equal(back.result, err.result)
        assert isinstance(back, CablecamError) and isinstance(back, RuntimeError)
