"""stc_mj.testing: assert_realisable and assert_paths_close pass and fail with messages that
say where and by how much (checked against the numbers computed here from the Validation and
the stored trajectories), and the pytest plugin's shared solve, run through pytest itself on
the README's example."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import solved

from stc_mj import validate
from stc_mj.testing import assert_paths_close, assert_realisable, compare_paths

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

pytest_plugins = ["pytester"]
REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()


def _hs():  # MPA1a, 8 partitions, its powered local optimum: a plan with controls to compare
    # (free midpoint controls, the formulation these comparisons were measured on: with the
    # default's linear ones the powered local optimum is another, 2.18 deg from the
    # trapezoidal one at t = 0.875 s)
    return solved("MPA1a", "hermite_simpson", "mujoco", lower_bound="off", midpoint_ctrl="free")


def _trap():
    return solved("MPA1a", "trapezoidal", "mujoco", lower_bound="off")


def test_assert_realisable_passes_and_its_failure_says_where():
    sol = _hs()
    v = assert_realisable(sol)  # MPA1a replays to ~4e-6 m / 0.006 deg
    assert v.verdict == "realisable"
    dev = v.replay.deviation
    angles = np.flatnonzero(v.coordinates.is_angle)
    k, j = np.unravel_index(np.argmax(np.abs(dev[:, angles])), (dev.shape[0], angles.size))
    worst = abs(dev[k, angles[j]])
    name, t = v.coordinates.names[angles[j]], v.replay.t[k]
    # A limit a tenth of the measured deviation cannot hold.
    with pytest.raises(AssertionError) as info:
        assert_realisable(sol, max_angle_deviation_deg=worst / 10)
    msg = str(info.value)
    assert "'MPA1a' (converged) is not_realisable" in msg
    assert f"largest angle deviation {worst:.3g} deg in {name} at t = {t:.6g} s" in msg
    assert f"(limit {worst / 10:g} deg)" in msg
    # The same Validation as an argument is judged as it is; other thresholds need the solution.
    assert assert_realisable(v) is v
    with pytest.raises(TypeError, match="pass the Solution"):
        assert_realisable(v, max_angle_deviation_deg=1.0)
    with pytest.raises(TypeError, match="unknown threshold"):
        assert_realisable(sol, max_angle=1.0)


def test_assert_paths_close_plan_against_replay():
    sol = _hs()
    v = validate(sol)
    diff = assert_paths_close(sol, v, position_m=1e-4, angle_deg=0.05)  # 20x / 5x the measured
    # The replay's own deviation is the plan (same interpolant) against the simulation at its
    # steps, all of which are common times: the maxima agree to round-off of the time grid.
    dev = np.abs(v.replay.deviation)
    is_angle = v.coordinates.is_angle
    assert diff.max_angle_deg == pytest.approx(dev[:, is_angle].max(), rel=1e-9)
    assert diff.max_position_m == pytest.approx(dev[:, ~is_angle].max(), rel=1e-9)
    with pytest.raises(AssertionError) as info:
        assert_paths_close(sol, v, position_m=1e-3, angle_deg=diff.max_angle_deg / 2)
    msg = str(info.value)
    w = diff.largest("deg")
    assert w is not None
    assert f"{w.name} at t = {w.t:.6g} s: {w.difference:.3g} deg" in msg
    assert f"> {diff.max_angle_deg / 2:g} deg" in msg
    assert " m (a " not in msg  # positions are within 1 mm: not listed


def test_assert_paths_close_two_transcriptions():
    hs, trap = _hs(), _trap()
    diff = compare_paths(hs, trap)
    # Independent witness: at the nodes both stored trajectories are the solver's values; the
    # comparison also visits Hermite-Simpson's midpoints, so its maximum is at least theirs.
    cs = hs.model.coordinates
    nodes = cs.from_qpos(hs.trajectory.qpos[hs.trajectory.is_node])
    nodes_trap = cs.from_qpos(trap.trajectory.qpos[trap.trajectory.is_node])
    at_nodes = np.abs(nodes - nodes_trap)[:, cs.is_angle].max()
    assert diff.max_angle_deg >= at_nodes > 0.1  # the schemes differ by tenths of a degree
    with pytest.raises(AssertionError) as info:
        assert_paths_close(hs, trap, position_m=1.0, angle_deg=0.1)
    msg = str(info.value)
    assert "hermite_simpson, N=8" in msg and "trapezoidal, N=8" in msg
    failing = re.findall(r"(q\d) at t = ([\d.]+) s: ([\d.e-]+) deg", msg)
    assert failing and all(float(d) > 0.1 for _, _, d in failing)
    # Loose enough for both schemes (the difference is the schemes' own error, under 1 deg here):
    assert_paths_close(hs, trap, position_m=0.01, angle_deg=2.0, ctrl_of_span=0.01)


def test_pytest_plugin_is_registered_by_an_entry_point():
    data = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert data["project"]["entry-points"]["pytest11"] == {"stc_mj": "stc_mj.testing.plugin"}


@pytest.mark.slow  # a pytest session inside this one: ~1.3 s, most of it pytest's own start
def test_readme_pytest_example_shares_one_solve(pytester):
    """The README's pytest example runs as written under the plugin, and its two tests share
    one solve (a third file, run after it, counts the solves)."""
    block = README.split("## Using stc_mj in your test suite", 1)[1]
    code = block.split("```python", 1)[1].split("```", 1)[0]
    pytester.makepyfile(
        test_motions=code,
        test_zz_count="def test_count(stc_mj_solves):\n    assert stc_mj_solves.solves == 1\n",
    )
    # Installed, the package registers the plugin by its pytest11 entry point (as users get
    # it); a checkout that was not reinstalled since the entry point was added needs -p.
    from importlib.metadata import entry_points

    registered = any(e.value == "stc_mj.testing.plugin" for e in entry_points(group="pytest11"))
    args = ("-q",) if registered else ("-p", "stc_mj.testing.plugin", "-q")
    result = pytester.runpytest_inprocess(*args)
    result.assert_outcomes(passed=3)
