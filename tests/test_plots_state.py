"""The library's figures leave matplotlib's global state alone: the caller's backend and pyplot.

Drawing happens on `matplotlib.figure.Figure` objects, so a notebook user who calls our plotting
keeps their backend and their figure list. Backend choice and "was pyplot imported" are facts of
a whole process, so the drawing runs in a fresh interpreter (this file run as a script): what
other tests imported cannot hide a regression, and the chosen backend does not leak into them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # a child process draws every figure: about 5 s

BACKEND = "svg"  # not the default, and one a library call would have to switch away from
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# (width, height) in pixels = figsize (in) * dpi, for the lamp's five coordinates (savefig is
# not bbox_inches="tight", so these are exact).
EXPECTED = {
    "validation/replay.png": (880, 990),  # (8, 1.8 * 5) at 110 dpi
    "validation/stiffness.png": (880, 330),  # (8, 3)
    "validation/deviation.png": (880, 495),  # (8, 4.5)
    "plot_run/trajectory.png": (880, 1122),  # (8, 1.7 * (5 + 1)) at 110 dpi
    "plot_run/replay.png": (880, 990),
    "plot_run/stiffness.png": (880, 330),
    "plot_run/deviation.png": (880, 495),
    "run/replay.png": (880, 990),  # write_validation's own copies
    "run/stiffness.png": (880, 330),
    "run/deviation.png": (880, 495),
    "report/figures/MPA1_meshes.png": (720, 900),  # (8, 10) at 90 dpi
    "report/figures/MTB1_meshes.png": (720, 900),
    "report/figures/pose1a_objectives.png": (720, 900),
    "report/figures/time_vs_partitions.png": (540, 360),  # (6, 4) at 90 dpi
}


def draw_everything(out: Path) -> None:
    """Every library entry point that writes figures, on a real solve (MPA1a, 8 partitions)."""
    import stc_mj
    from stc_mj import save_run
    from stc_mj.thesis.report import figures
    from stc_mj.validation import validate, write_validation
    from stc_mj.validation.plots import plot_validation
    from stc_mj.viewer.plots import plot_run

    sol = stc_mj.solve(stc_mj.example_problem("MPA1a"))
    v = validate(sol)
    (out / "validation").mkdir(parents=True)
    for name, png in plot_validation(v).items():
        (out / "validation" / name).write_bytes(png)
    run = out / "run"
    save_run(sol, run, extra=lambda folder: write_validation(v, folder))
    plot_run(run, out / "plot_run")
    # The sweep report's rows, by hand: the one solved run stands in for a second objective
    # (MTB1a) and for a scaling point, so all three kinds of report figure are drawn.
    row = {"objective": "time", "status": "converged", "partitions": 8, "run_dir": str(run)}
    row["solve_s"] = sol.solve_seconds
    rows = [
        row | {"name": "MPA1a", "example": "MPA1a"},
        row | {"name": "MTB1a", "example": "MTB1a"},
        row | {"name": "MPA1c@16", "example": "MPA1c", "partitions": 16},
    ]
    (out / "report").mkdir()
    written = figures(rows, out / "report")
    assert len(written) == 4, written


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """Run this file as a script in a fresh interpreter; its report on matplotlib's state."""
    import stc_mj

    out = tmp_path_factory.mktemp("plots_state")
    root = str(Path(stc_mj.__file__).resolve().parents[1])  # the child imports this stc_mj
    path = [root, os.environ.get("PYTHONPATH", "")]
    env = os.environ | {"PYTHONPATH": os.pathsep.join(p for p in path if p)}
    proc = subprocess.run(
        [sys.executable, __file__, str(out)], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out, json.loads(proc.stdout.strip().splitlines()[-1])


def test_plotting_keeps_the_callers_backend_and_never_touches_pyplot(drawn):
    _, state = drawn
    assert state["backend_before"] == BACKEND
    assert state["backend_after"] == BACKEND
    assert state["pyplot_imported_by_library"] is False
    assert state["fignums"] == []


def test_the_figures_are_real_pngs_of_the_same_sizes(drawn):
    from PIL import Image

    out, _ = drawn
    found = sorted(str(p.relative_to(out)) for p in out.rglob("*.png"))
    assert found == sorted(EXPECTED)
    for rel, size in EXPECTED.items():
        data = (out / rel).read_bytes()
        assert data[:8] == PNG_SIGNATURE, rel
        assert len(data) > 10_000, rel  # drawn axes, lines and text, not a blank canvas
        with Image.open(out / rel) as im:
            assert im.size == size, rel
            pixels = np.asarray(im.convert("L"))
        assert pixels.min() < 100 and pixels.max() > 200, rel  # dark ink on a light face


if __name__ == "__main__":  # the child: pick a backend as a user would, then draw everything
    import matplotlib

    matplotlib.use(BACKEND)
    before = matplotlib.get_backend()
    draw_everything(Path(sys.argv[1]))
    state = {
        "backend_before": before,
        "backend_after": matplotlib.get_backend(),
        "pyplot_imported_by_library": "matplotlib.pyplot" in sys.modules,
    }
    import matplotlib.pyplot as plt  # only now, so the check above sees the library's imports

    state["fignums"] = plt.get_fignums()
    print(json.dumps(state))


@pytest.mark.slow
def test_a_diverged_replay_is_drawn_up_to_its_divergence(tmp_path, monkeypatch):
    """MPA2c in thesis mode: MuJoCo resets the replay as unstable at t = 0.92875 s (measured).
    The time is in validation.json ("divergence"); the figures, drawn from a live validation or
    from the run folder, draw the replay up to it: the replay's line in replay.png ends there,
    not at the reset state, while the plan's goes on to the end."""
    from matplotlib.figure import Figure

    import stc_mj
    from stc_mj.cli import main
    from stc_mj.validation.plots import plot_validation
    from stc_mj.validation.replay import divergence_time
    from stc_mj.viewer.playback import load_run
    from stc_mj.viewer.plots import stored_validation

    out = tmp_path / "r"
    assert main(["solve", "--example", "MPA2c", "--mode", "thesis", "--out", str(out)]) == 0
    info = json.loads((out / "validation.json").read_text())
    assert info["verdict"] == "diverged"
    t_div = divergence_time(info["divergence"])
    assert t_div is not None and 0.5 < t_div < 1.5
    assert divergence_time("") is None
    drawn: list = []
    original = Figure.savefig

    def keep(fig, *a, **k):  # the figures as drawn, before they become PNG bytes
        drawn.append(fig)
        return original(fig, *a, **k)

    monkeypatch.setattr(Figure, "savefig", keep)
    stored = stored_validation(load_run(out))
    assert stored is not None and stored.replay.diverged
    for v in (stc_mj.validate(stc_mj.load_run(out)), stored):
        drawn.clear()
        plot_validation(v)
        plan, replay = drawn[0].axes[0].get_lines()[:2]  # replay.png, first coordinate
        assert replay.get_label() == "MuJoCo replay"
        assert replay.get_xdata()[-1] <= t_div + 1e-9 < plan.get_xdata()[-1]
