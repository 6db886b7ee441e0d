"""nlp/needed.py: a path objective's controls against none at all, and the schedule that
belongs to the problem (issue 15)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stc_mj import get_example, solve
from stc_mj.nlp import build_nlp, lower_bound, needed
from stc_mj.nlp.constraints import CTRL_MIDPOINT
from stc_mj.validation.refine import refine_check, schedule_difference


def _unpowered_objective(name: str, partitions: int | None = None) -> float:
    """The same NLP with every control fixed at 0, solved on its own (4 iterations)."""
    sc = get_example(name) if partitions is None else get_example(name, partitions=partitions)
    nlp = build_nlp(sc.problem, sc.options)
    try:
        from stc_mj.nlp.solve import _runner

        ref = needed.unpowered(nlp, _runner(False))
    finally:
        nlp.release()
    assert ref is not None and ref.status == "converged"
    return ref.objective


def test_springs_a_path_does_not_need_are_returned_exactly_0_and_said():
    """MTC1c: the springs change the centre-of-mass path by less than the tolerance (measured
    +2e-8 relative at 32 partitions), so the answer is the unpowered flight, every spring
    exactly 0 (not barrier noise), its objective that flight's own, and the message says so."""
    sol = solve(get_example("MTC1c"))
    assert sol.status == "converged", sol.message
    assert np.all(sol.trajectory.ctrl == 0.0)
    assert "the controls are not needed" in sol.message
    assert sol.objective_regulariser == 0.0  # no rate at all with every control 0
    # the same motion as the unpowered NLP solved on its own: one optimum, to IPOPT's tolerance
    assert sol.objective == pytest.approx(_unpowered_objective("MTC1c"), rel=1e-8)
    assert sol.max_constraint_violation <= 1e-6


def test_a_control_not_needed_is_fixed_at_0_and_the_others_kept():
    """MTB2a: the springs gain 9e-5 relative over none (kept), spring1 alone nothing (within
    the tolerance 1e-6: exactly 0), spring2 stays; the answer is no worse than the unpowered
    flight and its objective within the tolerance plus the regulariser's share of the one
    solved with spring1 free."""
    sol = solve(get_example("MTB2a"))
    assert sol.status == "converged", sol.message
    assert np.all(sol.trajectory.ctrl[:, 0] == 0.0) and np.ptp(sol.trajectory.ctrl[:, 1]) > 1e-5
    assert "not needed, so exactly 0: spring1" in sol.message
    j0 = _unpowered_objective("MTB2a")
    assert sol.objective < j0 * (1 - 1e-5)  # the springs' gain, 9e-5 measured
    free = solve(get_example("MTB2a").replace(lower_bound="off"))  # the NLP as stated
    # the weight 5e-7 x J and the tolerance 1e-6 bound what the choice may cost
    assert sol.objective <= free.objective * (1 + 1e-6) + 10 * sol.objective_regulariser
    assert sol.ctrl_rate_weight == pytest.approx(needed.RATE_PER_OBJECTIVE * free.objective, 1e-3)


def test_fixing_some_controls_unbounds_only_the_ties_of_fixed_controls():
    """fixed_at_zero with a subset: the linear midpoint ties of the fixed control hold at once
    and are left unbounded, the free control's ties stay equalities, and only the fixed
    control's bounds are closed."""
    sc = get_example("MTB1a")
    nlp = build_nlp(sc.problem, sc.options)
    try:
        fixed = lower_bound.fixed_at_zero(nlp, [0])
        ties = np.array([b == CTRL_MIDPOINT for b in nlp.blocks])
        idx = lower_bound.ctrl_index(nlp).reshape(-1, 2)
        assert np.all(fixed.lbx[idx[:, 0]] == 0) and np.all(fixed.ubx[idx[:, 0]] == 0)
        assert np.all(fixed.ubx[idx[:, 1]] == nlp.ubx[idx[:, 1]])
        labels = np.array(nlp.labels)
        for name, closed in (("spring1", False), ("spring2", True)):
            rows = ties & np.array([name in lab for lab in labels])
            assert rows.sum() == 8  # one per interval (8 partitions)
            assert np.all(np.isfinite(fixed.lbg[rows])) == closed, name
        every = lower_bound.fixed_at_zero(nlp)
        assert np.all(np.isinf(every.lbg[ties]))
    finally:
        nlp.release()


@pytest.mark.slow
def test_mtb1c_and_mtc1c_schedules_are_the_problems_at_64_and_128_partitions():
    """Issue 15's row: the schedule difference between 64 and 128 partitions, RMS over time /
    range <= 2% and max <= 5%, solved cold at each mesh (bench/schedule.py measures the same).
    MTB1c: spring1 not needed (exactly 0 on both meshes), spring2 on its resolution bound from
    0.29 to 1.07 s, its switches smoothed by the rate cost (measured 1.02% / 3.0%; without
    the module 8.4% / 75%). MTC1c: exactly 0 on both (0 / 0; before 112% / 147%). The
    refinement check, warm-started from 64 (NEAR_START), agrees with the cold solve at 128."""
    for name, rms_max, max_max in (("MTB1c", 0.02, 0.05), ("MTC1c", 0.0, 0.0)):
        a = solve(get_example(name, partitions=64))
        b = solve(get_example(name, partitions=128))
        assert a.status == "converged" and b.status == "converged"
        rms, big, _ = schedule_difference(a, b)
        assert rms <= rms_max and big <= max_max, (name, rms, big)
        check = refine_check(a)
        assert check.converged, check.summary
        assert check.objective[1] == pytest.approx(b.objective, rel=1e-6)  # the same optimum
    assert np.all(a.trajectory.ctrl == 0.0)  # MTC1c


def test_old_runs_keep_their_formulation():
    """A run saved before the automatic weight has no ctrl_rate_weight in its options: it was
    solved without a rate cost, and reloads so (0.0), while new options default to None."""
    from stc_mj.options import SolveOptions

    d = SolveOptions().to_dict()
    assert d["ctrl_rate_weight"] is None
    del d["ctrl_rate_weight"]
    assert SolveOptions.from_dict(d).ctrl_rate_weight == 0.0
    with pytest.raises(ValueError, match="ctrl_rate_weight"):
        dataclasses.replace(SolveOptions(), ctrl_rate_weight=-1.0)


def test_a_plan_with_every_control_0_is_its_own_unpowered_reference():
    """MTC1b's answer is the unpowered flight (every spring exactly 0), so its reference is the
    plan itself: no second solve (0 iterations), its own replay's deviations, and the same
    objective as the reference solved separately (lower_bound "off" plans are not 0, and keep
    the solve: checked on MTB3a, whose springs are needed)."""
    from stc_mj import unpowered_reference, validate
    from stc_mj.validation.reference import unpowered_problem

    sol = solve(get_example("MTC1b"))
    assert not np.any(sol.trajectory.ctrl)
    v = validate(sol)
    ref = unpowered_reference(sol, validation=v)
    assert ref is not None and ref.is_the_plan and ref.iterations == 0
    assert ref.max_base_deviation_m == v.max_base_deviation_m and ref.verdict == v.verdict
    assert "the plan itself" in ref.summary
    separate = solve(unpowered_problem(sol.problem, sol.options))
    # the same flight: the separate solve bounds the springs by 1e-9 instead of fixing them
    assert ref.objective == pytest.approx(separate.objective, rel=1e-7)
    powered = solve(get_example("MTB3a"))
    assert np.any(powered.trajectory.ctrl)
    other = unpowered_reference(powered)
    assert other is not None and not other.is_the_plan and other.iterations > 0
