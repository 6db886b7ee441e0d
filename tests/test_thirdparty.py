"""Models we did not write: the dm_control suite's MJCF files, through the command line.

The scenarios are the committed files under examples/. They need the thirdparty extra
(dm_control, of which only the XML files are read); without it the tests skip, saying so.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

from stc_mj import cli
from stc_mj.model import compile_model
from stc_mj.scenario import load_scenario, resolve_model_path

os.environ.setdefault("MUJOCO_GL", "egl")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
needs_dm_control = pytest.mark.skipif(
    importlib.util.find_spec("dm_control") is None,
    reason="the thirdparty extra (dm_control) is not installed",
)


@pytest.mark.slow
@needs_dm_control
@pytest.mark.parametrize(
    "scenario, sizes, integrator",
    [
        ("cartpole_swingup", (2, 2, 1), "RK4"),
        ("reacher_path", (2, 2, 2), "RK4"),  # the model's Euler; the replay's default RK4
    ],
)
def test_scenario_solves_and_replays_realisably(scenario, sizes, integrator, tmp_path, capsys):
    problem = load_scenario(EXAMPLES / f"{scenario}.toml")
    m = problem.model.written
    assert (m.nq, m.nv, m.nu) == sizes
    out = tmp_path / scenario
    code = cli.main(["solve", "--scenario", str(EXAMPLES / f"{scenario}.toml"), "--out", str(out)])
    assert code == 0, capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    report = json.loads((out / "validation.json").read_text())
    assert summary["status"] == "converged"
    assert report["verdict"] == "realisable"
    assert report["integrator"] == integrator
    # The verdict's own limits, 1 cm and 1 deg over the motion; measured 7e-5 m / 0.1 deg
    # (cart-pole) and 0.06 deg (reacher): well inside, so a regression shows.
    assert max(report["max_abs_deviation"].values()) < 0.5
    # ctrl within the model's ctrlrange everywhere (the replay clamps; the plan must not need it)
    ctrl = np.load(out / "replay.npz")["ctrl"]
    assert np.abs(ctrl).max() <= 1.0 + 1e-6


@pytest.mark.slow
@needs_dm_control
def test_rk4_models_say_what_the_derivatives_use(tmp_path, capsys):
    problem = load_scenario(EXAMPLES / "cartpole_swingup.toml")
    out = tmp_path / "cp"
    cli.main(["solve", "--scenario", str(EXAMPLES / "cartpole_swingup.toml"), "--out", str(out),
              "--no-validate"])  # fmt: skip
    err = capsys.readouterr().err
    assert "derivatives use a copy with the Euler integrator" in err
    assert json.loads((out / "summary.json").read_text())["model_notes"]
    assert Path(problem.model.source).name == "cartpole.xml"


@pytest.mark.slow
@needs_dm_control
def test_third_party_run_renders(tmp_path):
    from stc_mj.viewer import render

    try:
        render.Offscreen(compile_model(resolve_model_path("pkg:dm_control/suite/cartpole.xml",
                                                          None)), (64, 48)).close()  # fmt: skip
    except render.GLUnavailableError as exc:
        pytest.skip(f"no OpenGL backend can create a context here: {exc}")
    out = tmp_path / "cp"
    assert cli.main(["solve", "--scenario", str(EXAMPLES / "cartpole_swingup.toml"),
                     "--out", str(out)]) == 0  # fmt: skip
    image = render.strip_image(out, n_poses=4, size=(320, 180))
    assert image.shape == (180, 320, 3)
    # the model itself is drawn: its pole colour (the suite's "self" material, orange-brown)
    # fills a visible part of the picture, and the camera framed it (not all one colour)
    assert image.std() > 10
    png = tmp_path / "cp.png"
    assert cli.main(["render", str(out), "--png", str(png), "--size", "320x180"]) == 0
    assert png.stat().st_size > 1000


def test_missing_package_is_named(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text('model = "pkg:no_such_package_xyz/model.xml"\n[initial]\n[final]\n')
    with pytest.raises(ValueError, match="package 'no_such_package_xyz' is not installed"):
        load_scenario(scenario)
