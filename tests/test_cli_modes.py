"""``cablecam modes``: the plant's modes at a pose on both cable densities, checked against the
taut-string estimate of each cable's sideways swing, and its refusals of bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.cli import main
from cosim.loop.plant import per_cable

DENSITIES = (0.456, 0.0456)  # Table 1 as printed, and what a 3 mm steel rope weighs


@pytest.fixture(scope="module", params=DENSITIES, ids=lambda r: f"rho{r:g}")
def modes_run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("modes")
    code = main(["modes", "--cable-density", str(request.param), "--path-samples", "3",
                 "--out", str(out)])
    assert code == 0
    return request.param, out, json.loads((out / "modes.json").read_text())


@pytest.mark.slow
def test_modes_json_is_complete_and_sorted(modes_run):
    rho, out, report = modes_run
    modes = report["modes"]
    assert report["cable_density_kg_m"] == rho and report["nodes"] == 10
    assert report["pose_m"] == [10.0, 10.0, 5.0]  # the paper's p1
    # every eigenvalue accounted for: 3 platform + 4 winch + 4 x 10 x 3 node coordinates
    dof = 3 + 4 + 4 * 10 * 3
    assert sum(2 if m["kind"] == "oscillatory" else 1 for m in modes) == 2 * dof
    f = [m["frequency_hz"] for m in modes]
    assert f == sorted(f) and f[0] > 0
    for m in modes:
        assert m["frequency_rad_s"] == pytest.approx(2 * np.pi * m["frequency_hz"])
        assert sum(m["shares"].values()) == pytest.approx(1.0, abs=1e-4)
        if m["kind"] == "oscillatory":
            # the plant at rest is stable (undamped modes to the differencing's rounding)
            assert -1e-6 < m["damping_ratio"] < 1
    # the three lowest are the platform swinging, one along each axis
    lowest = [max(m["shares"], key=m["shares"].get) for m in modes[:3]]
    assert sorted(lowest) == ["platform x", "platform y", "platform z"]
    assert all(m["description"].startswith("platform") for m in modes[:3])
    assert len(report["path"]["s_m"]) == 3 and len(report["path"]["frequency_hz"][0]) == 12
    for name in ("modes.png", "modes_path.png"):
        assert (out / name).stat().st_size > 20_000


@pytest.mark.slow
def test_sideways_cable_swing_matches_the_taut_string(modes_run, make_plant):
    """Out of the cable's vertical plane a sagging cable swings as a taut string (Irvine: sag
    does not touch the out-of-plane modes to first order): pi/L0 sqrt(T/rho) with the mean of
    the end tensions, from the equilibrium of the co-simulation FMU (the other build)."""
    rho, _, report = modes_run
    plant = make_plant(report["parameters"])
    eq = {key: np.array(plant.get(per_cable(f"cable[{{i}}].{key}")))
          for key in ("T_pulley", "T_platform", "L0")}
    tension = (eq["T_pulley"] + eq["T_platform"]) / 2
    string = np.pi / eq["L0"] * np.sqrt(tension / rho)
    for i in range(1, 5):
        part = f"cable {i} out-of-plane"
        mode = next(m for m in report["modes"] if m["shares"][part] > 0.5)
        assert mode["frequency_rad_s"] == pytest.approx(string[i - 1], rel=0.05), part
        assert mode["description"].startswith(part)
        assert mode["damping_ratio"] < 0.01  # out of plane the cable hardly stretches


@pytest.mark.slow
def test_massless_cables_have_only_platform_and_winch_modes(tmp_path, capsys):
    assert main(["modes", "--nodes", "0", "--no-path", "--set", "platform.m=30",
                 "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "modes.json").read_text())
    assert report["parameters"]["platform.m"] == 30.0
    assert len(report["modes"]) == 7  # 3 platform + 4 winch degrees of freedom
    assert {m["family"] for m in report["modes"]} == {"platform", "winch"}
    assert not (tmp_path / "modes_path.png").exists()
    printed = capsys.readouterr().out
    assert printed.startswith("modes of the plant at [10, 10, 5] m, 0 nodes per cable")
    assert "7 modes (7 oscillatory, 0 real, 0 rigid)" in printed


@pytest.mark.parametrize("args, words", [
    (["--pose", "100,10,5"], "outside the horizontal hull of the pulleys"),
    (["--pose", "10,10,30"], "must lie below pulley 1"),
    (["--pose", "10,10"], "is not a position x,y,z"),
    (["--nodes", "-1"], "nodes"),
    (["--cable-density", "-0.1"], "cable_density"),
    (["--set", "platform.mass=3"], "platform.mass"),
    (["--path-samples", "1"], "--path-samples 1"),
])
def test_bad_input_is_refused_by_name_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    try:
        code = main(["modes", *args, "--out", str(out)])
    except SystemExit as exc:  # argparse refuses a malformed value itself
        code = exc.code
    assert code == 2
    assert words in capsys.readouterr().err
    assert not out.exists()
