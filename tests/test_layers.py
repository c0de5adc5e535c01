"""The layers of the package import one way: the import-linter contracts in pyproject.toml
(the exceptions' bases below everything, engine free of the robot domain, cosim free of
analysis, loop -> control -> robot, the CLI on top of design and studies) hold for the code as
it is."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept():
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"][
        "contracts"]
    assert contracts  # an empty configuration would pass vacuously
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    done = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    # lint-imports' verdict is its exit status: 0 when no contract is broken
    assert done.returncode == 0, done.stdout + done.stderr
