"""The verdict's rule table (validation/rules.py) on real solves: a plan that is not a solution
says so first and is never called realisable; a bound is compared with the solver's
tolerance; every rule has a name and the table decides in order."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import stc_mj
from stc_mj.validation.rules import RULES


def _solved():
    return stc_mj.solve(stc_mj.get_example("MPA1a"))


def test_an_infeasible_plan_says_so_first_and_is_not_realisable():
    sol = _solved()
    assert stc_mj.validate(sol).verdict is stc_mj.Verdict.REALISABLE  # the replay itself is fine
    bad = dataclasses.replace(
        sol,
        status=stc_mj.Status.INFEASIBLE,
        max_constraint_violation=0.123,
        worst_constraint="initial pose[joint3] at t=0",
        worst_constraint_unit="rad",
    )
    v = stc_mj.validate(bad)
    assert v.verdict is stc_mj.Verdict.NOT_REALISABLE
    assert v.reasons[0].startswith("the plan is not a solution: the solve ended infeasible")
    assert "0.123 rad (7.05 deg) (initial pose[joint3] at t=0)" in v.reasons[0]


@pytest.mark.slow
def test_bounds_are_compared_with_the_solver_tolerance():
    """A spring at -3.5e-9 N.m/rad is IPOPT's rounding (tolerance 1e-6), not a negative spring;
    one at -1e-3 is reported, with the warning that a negative spring is unstable."""
    sol = _solved()
    for offset, reported in ((-3.5e-9, False), (-1e-3, True)):
        ctrl = sol.trajectory.ctrl.copy()
        ctrl[3, 0] = offset
        changed = dataclasses.replace(
            sol, trajectory=dataclasses.replace(sol.trajectory, ctrl=ctrl)
        )
        reasons = stc_mj.validate(changed).reasons
        said = [r for r in reasons if "below its lower bound" in r]
        assert bool(said) == reported, reasons
        if reported:
            assert "a negative spring is unstable" in said[0]


def test_rule_table_is_named_and_ordered():
    names = [r.name for r in RULES]
    assert len(set(names)) == len(names)
    assert names.index("plan not converged") < names.index("diverged")
    deciding = [r.name for r in RULES if r.verdict is not None]
    assert deciding[0] == "diverged"  # a diverged replay is called diverged, whatever else
    assert np.all([callable(r.applies) and callable(r.reasons) for r in RULES])


def test_amplification_is_not_given_for_round_off_errors():
    """An exactly unpowered flight replays to ~1e-10 m / 6e-6 deg (MPA1c): global over local
    error is then a ratio of round-off (152x, measured before the floor) and is not given."""
    from stc_mj.validation.rules import AMPLIFICATION_FLOOR, Limits, amplification

    t = Limits(base_m=0.01, angle_deg=1.0, interval_base_m=0.001, interval_angle_deg=0.1)
    tiny = (6.8e-10, 5.9e-6)  # measured on MPA1c, 32 partitions
    assert math.isnan(amplification(tiny, (1e-12, 3.9e-9), t))
    just = (0.0, 1.01 * AMPLIFICATION_FLOOR * t.angle_deg)
    assert amplification(just, (0.0, 1e-6), t) == pytest.approx(just[1] / 1.0 / (1e-6 / 0.1))
    v = stc_mj.validate(stc_mj.solve(stc_mj.get_example("MPA1c")))
    assert math.isnan(v.amplification) and "amplification n/a" in repr(v)
