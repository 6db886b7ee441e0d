"""Property-based: random but sensible problems either converge (and then obey the physics and
the constraints) or return an honest non-converged status; nothing else escapes. Determinism."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import slow_after
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from stc_mj import Problem, Scenario, SolveOptions, load_model, save_run, solve
from stc_mj.dynamics.inverse import residuals
from stc_mj.dynamics.kinematics import kinematics
from stc_mj.nlp import check_problem
from stc_mj.units import thesis_to_qpos

MODEL = load_model().mj
KIN = kinematics(MODEL)
EXAMPLES = 30  # each solve is capped at 200 iterations: ~0.1-2 s


def pose(draw, x_range):
    return thesis_to_qpos(
        [
            draw(st.floats(*x_range)),
            draw(st.floats(0.0, 1.0)),
            draw(st.floats(20.0, 160.0)),
            draw(st.floats(-60.0, 240.0)),
            draw(st.floats(-90.0, 270.0)),
        ]
    )


@st.composite
def problems(draw) -> Problem:
    upper = draw(st.floats(0.5, 1000.0))
    return Scenario(
        Problem(
            duration=draw(st.floats(0.4, 3.0)),
            initial_qpos=tuple(pose(draw, (-1.0, 1.0))),
            final_qpos=tuple(pose(draw, (0.0, 4.0))),
            ctrl_lower=(0.0, 0.0),
            ctrl_upper=(upper, upper),
            max_stiffness_omega_h=draw(st.sampled_from([None, 0.25, 0.5])),
            max_angle_step=draw(st.sampled_from([None, 0.25])),
        ),
        SolveOptions(
            partitions=draw(st.integers(4, 24)),
            ctrl_guess=(draw(st.floats(0.0, upper)),) * 2,
            transcription=draw(st.sampled_from(["trapezoidal", "hermite_simpson", "thesis_fd"])),
            backend=draw(st.sampled_from(["symbolic", "mujoco"])),
            max_iter=200,
        ),
    )


@pytest.mark.slow
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(problems())
def test_random_problems_converge_or_say_why(problem):
    try:
        check_problem(problem.problem, problem.options)
    except ValueError as exc:
        assume("below the floor" not in str(exc))  # a pose under the floor is refused input
        raise
    sol = solve(problem)
    event(f"status {sol.status}")
    assert sol.status in ("converged", "suboptimal", "infeasible", "failed")
    assert np.isfinite(sol.max_constraint_violation)
    if not sol.success:
        assert sol.message  # the reason, in words
        return
    tr = sol.trajectory
    # Converged means IPOPT's 1e-6 constraint tolerance in each constraint's units.
    z = np.hstack([tr.qpos, tr.qvel, tr.qacc, tr.ctrl])[tr.dynamics_enforced].T
    assert np.abs(residuals(MODEL, mujoco.MjData(MODEL), z)).max() < 2e-6
    assert tr.qpos[0] == pytest.approx(problem.initial_qpos, abs=1e-6)
    assert tr.qpos[-1] == pytest.approx(problem.final_qpos, abs=1e-6)
    assert tr.ctrl.min() >= -1e-6 and tr.ctrl.max() <= problem.ctrl_upper[0] + 1e-6
    d = mujoco.MjData(MODEL)
    for q in tr.qpos[1:-1]:
        d.qpos[:] = q
        mujoco.mj_kinematics(MODEL, d)
        assert d.site_xpos[:, 2].min() > -1e-6


@pytest.mark.parametrize("backend", slow_after(["mujoco", "symbolic"]))
def test_same_problem_gives_bit_identical_arrays(tmp_path, backend):
    from stc_mj import example_problem

    p = example_problem("MPA2b").replace(backend=backend)
    for name in ("a", "b"):
        save_run(solve(p), tmp_path / name)
    with (
        np.load(tmp_path / "a" / "solution.npz") as a,
        np.load(tmp_path / "b" / "solution.npz") as b,
    ):
        for k in a.files:
            assert np.array_equal(a[k], b[k]), k
