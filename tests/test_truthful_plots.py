"""The figures say what the run holds: controls on a bound flagged (and in the verdict), the
target path and the point that follows it, keyframes, units, one colour per meaning.

Drawn on real solves (MTC1a with free midpoint controls: a com_path jump whose spring1 sits on
its resolution bound at 4 of its 17 points, measured) and read back from the matplotlib Figures
the library returns.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import stc_mj
from stc_mj.nlp.resolution import (
    FEW_POINTS,
    ON_BOUND_SHARE,
    describe_bounds,
    resolved_ctrl_upper,
)
from stc_mj.viewer import colours
from stc_mj.viewer.playback import planned_pose, run_in


@pytest.fixture(scope="module")
def mtc1a(tmp_path_factory):
    """MTC1a solved and validated, in a run folder; (solution, validation, Run)."""
    from stc_mj.validation import write_validation

    # free midpoint controls: spring1 on its bound at 4 points (with the default's linear
    # midpoints at 2, which is not more than a few); without the default control-rate
    # regulariser, which smooths the schedule off its bound (nlp/needed.py)
    sol = stc_mj.solve(
        stc_mj.get_example("MTC1a").replace(midpoint_ctrl="free", ctrl_rate_weight=0.0)
    )
    v = stc_mj.validate(sol)
    folder = tmp_path_factory.mktemp("mtc1a") / "run"
    stc_mj.save_run(sol, folder, extra=lambda d: write_validation(v, d, plots=False))
    return sol, v, run_in(folder, sol)


def _on_upper(sol, j: int) -> np.ndarray:
    """The points where control j is within ON_BOUND_SHARE of its span below its upper bound."""
    hi = float(resolved_ctrl_upper(sol.problem, sol.options.partitions)[j])
    lo = float(sol.problem.ctrl_lower[j])
    return sol.trajectory.ctrl[:, j] >= hi - ON_BOUND_SHARE * (hi - lo)


def test_a_control_on_its_bound_is_a_reason_of_the_verdict_and_ringed_in_the_plot(mtc1a):
    """spring1 of MTC1a sits on its resolution bound at 4 of 17 points (more than FEW_POINTS):
    the verdict's reasons say so with the count, and trajectory.png rings exactly those points
    and titles the control axes with the same line."""
    sol, v, run = mtc1a
    on = _on_upper(sol, 0)
    assert on.sum() > FEW_POINTS  # the case this test is about
    line = [r for r in v.reasons if "spring1 on its resolution bound" in r]
    assert line and f"({on.sum()} of {len(on)})" in line[0], v.reasons
    fig = stc_mj.run_figures(run.run_dir)["trajectory.png"]
    ax = fig.axes[-1]
    assert "k1 on its resolution bound" in ax.get_title(loc="left")
    rings = [ln for ln in ax.lines if ln.get_markeredgecolor() == colours.DIVERGED]
    assert len(rings) == 1
    np.testing.assert_allclose(rings[0].get_xdata(), sol.trajectory.t[on], atol=0)
    assert ax.get_ylabel() == "stiffness (N.m/rad)"


def test_a_bound_met_at_a_few_points_is_not_news_and_a_springs_zero_never_is():
    """describe_bounds' min_points: FEW_POINTS points are a touch, one more is flagged; a
    spring's lower bound 0 (switched off) is never a line, a motor's lower bound is."""

    def entry(points: int, *, spring: bool, where: str) -> dict:
        up, low = (points, 0) if where == "upper" else (0, points)
        shares = dict(upper_share=up / 40, lower_share=low / 40, upper_points=up, points=40)
        return shares | dict(lower_points=low, lower=-1.0, upper=1.0, upper_is_resolution=False,
                             spring=spring)  # fmt: skip

    few, more = FEW_POINTS, FEW_POINTS + 1
    assert describe_bounds({"a": entry(few, spring=False, where="upper")}, more) == []
    assert describe_bounds({"a": entry(more, spring=False, where="upper")}, more) == [
        f"a on its upper bound 1 at {100 * more / 40:.2g}% of the points ({more} of 40)"
    ]
    assert describe_bounds({"k": entry(30, spring=True, where="lower")}, more) == []
    assert describe_bounds({"m": entry(more, spring=False, where="lower")}, more) == [
        f"m on its lower bound -1 at {100 * more / 40:.2g}% of the points ({more} of 40)"
    ]


def test_the_path_figure_draws_the_target_and_the_centre_of_mass_mujoco_computes(mtc1a):
    """path.png of a com_path run: the target line is the Bezier curve of the objective
    (objectives.path_targets) and the planned line is the centre of mass in x-z, checked
    against MuJoCo's own (subtree_com of the world body after mj_kinematics + mj_comPos) to
    1e-9 m (both are exact kinematics; round-off only)."""
    from stc_mj.objectives import path_targets

    sol, v, run = mtc1a
    fig = stc_mj.run_figures(run.run_dir)["path.png"]
    ax = fig.axes[0]
    by_label = {ln.get_label(): ln for ln in ax.lines}
    t = np.linspace(0.0, sol.problem.duration, 401)
    target = by_label["target (com_path)"]
    np.testing.assert_allclose(target.get_xydata(), path_targets(sol.problem, t), atol=1e-12)
    m = sol.model.mj
    d = mujoco.MjData(m)
    com = []
    for q in planned_pose(sol, t)[0]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com.append(d.subtree_com[0, [0, 2]].copy())
    planned = by_label["centre of mass, optimised"]
    np.testing.assert_allclose(planned.get_xydata(), np.array(com), atol=1e-9)
    assert planned.get_color() == colours.PLAN
    assert by_label["centre of mass, MuJoCo replay"].get_color() == colours.REPLAY
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "z (m)")


def test_a_power_objective_has_no_path_figure():
    """MPA1a has no path term: no path.png (an empty target would mislead)."""
    from stc_mj.viewer.plots import path_figure

    sol = stc_mj.solve(stc_mj.get_example("MPA1a"))
    assert path_figure(run_in_memory(sol)) is None


def run_in_memory(sol):
    from pathlib import Path

    from stc_mj.viewer.playback import Run

    return Run(Path("."), sol, None)


def test_one_colour_per_meaning_in_every_figure(mtc1a):
    """The plan's lines are the viewer's plan green, the replay's its magenta, in trajectory.png
    and replay.png alike; no control or coordinate line borrows either colour."""
    sol, v, run = mtc1a
    figs = stc_mj.run_figures(run.run_dir)
    assert colours.PLAN == colours.hex_colour(colours.PLAN_RGBA)
    for name in ("trajectory.png", "replay.png"):
        for ax in figs[name].axes[: len(sol.model.coordinates.names)]:
            by_label = {ln.get_label(): ln.get_color() for ln in ax.lines}
            plan = by_label.get("optimised (interpolant)", by_label.get("optimised"))
            assert plan == colours.PLAN, (name, by_label)
            assert by_label["MuJoCo replay"] == colours.REPLAY, (name, by_label)
    others = set(colours.CONTROLS) | set(colours.COORDINATES)
    assert not others & {colours.PLAN, colours.REPLAY}
    ctrl_lines = [ln.get_color() for ln in figs["stiffness.png"].axes[0].lines]
    assert ctrl_lines == [colours.control_colour(j) for j in range(len(ctrl_lines))]


def test_keyframes_are_drawn_at_their_instants_on_every_axes(tmp_path):
    """A scenario with a keyframe at t = 1 s (the README's example): each axes of
    trajectory.png has a dash-dotted keyframe line at x = 1 s."""
    from stc_mj.scenario import load_scenario

    path = tmp_path / "kf.toml"
    path.write_text(
        'name = "kf"\nduration = 2.0\npartitions = 16\nobjective = "power"\n'
        "[initial]\nx0 = 0.0\ny0 = 0.0\nq1 = 90.0\nq2 = 60.0\nq3 = 45.0\n"
        "[final]\nx0 = 4.0\ny0 = 0.0\nq1 = 90.0\nq2 = 45.0\nq3 = 0.0\n"
        "[[keyframes]]\nt = 1.0\nx0 = 2.0\n"
    )
    sol = stc_mj.solve(load_scenario(path))
    from stc_mj.viewer.plots import trajectory_figure

    fig = trajectory_figure(run_in_memory(sol))
    for ax in fig.axes:
        keys = [ln for ln in ax.lines if ln.get_color() == colours.KEYFRAME]
        assert len(keys) == 1 and np.allclose(keys[0].get_xdata(), 1.0), ax.get_ylabel()
        assert keys[0].get_linestyle() == "-."


def test_a_replay_far_off_the_plan_leaves_the_axes_instead_of_flattening_the_plan():
    """A replay thousands of degrees off (a diverging one) would squash the plan to a line:
    the axes keep the plan's range and one span beyond it, and say the replay leaves them; a
    replay near the plan leaves the limits to matplotlib."""
    from matplotlib.figure import Figure

    from stc_mj.viewer.plots import _keep_plan_readable

    plan = np.linspace(100.0, 120.0, 50)
    ax = Figure().subplots()
    ax.plot(plan)
    ax.plot(plan - 4000 * np.linspace(0, 1, 50) ** 8)
    _keep_plan_readable(ax, plan, plan - 4000 * np.linspace(0, 1, 50) ** 8)
    assert ax.get_ylim() == (80.0, 140.0)
    assert any("replay leaves the axes" in t.get_text() for t in ax.texts)
    ax2 = Figure().subplots()
    ax2.plot(plan)
    _keep_plan_readable(ax2, plan, plan + 1.0)
    assert not ax2.texts


@pytest.mark.parametrize(
    "actuator, unit",
    [
        ('<motor joint="j" gear="1"/>', "N.m"),
        ('<motor joint="j" gear="200"/>', "1 = 200 N.m"),
        ('<motor joint="s" gear="1"/>', "N"),
        ('<position joint="j" kp="10"/>', "actuator input"),
    ],
)
def test_what_one_unit_of_ctrl_is(actuator, unit):
    """Model.ctrl_units labels the control axes: a motor's ctrl times gain x gear is the joint's
    torque (N.m on a hinge) or force (N on a slide); a servo's ctrl is a target, no force."""
    xml = f"""<mujoco><worldbody><body><joint name="s" type="slide" axis="1 0 0"/>
      <geom size="0.1" mass="1"/><body><joint name="j" axis="0 1 0"/><geom size="0.1" mass="1"/>
      </body></body></worldbody><actuator>{actuator}</actuator></mujoco>"""
    assert stc_mj.load_model(xml).ctrl_units == (unit,)


def test_the_lamps_controls_are_stiffness():
    assert set(stc_mj.load_model(None).ctrl_units) == {"N.m/rad"}
