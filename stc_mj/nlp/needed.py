"""Which controls does the answer need? A path objective's schedule against no controls at all.

A path objective (base_path, com_path, site_path) does not vanish with the controls, but in a
flight the centre of mass is ballistic whatever the springs do: they can change a path's
objective only through the internal motion, and often not measurably. Then the schedule is
not decided by the problem, and the interior point leaves whatever its barrier and the mesh
make of it. Measured before this module (main at 276072e, the 18 path examples at their own
meshes): the unpowered flight optimised for the same path (every spring 0, 4 IPOPT
iterations from the usual start) was within 1e-6 relative of the solve's objective in 10 of
them, better in 3 (the springs' barrier noise cost more than they gained); MTC1c's schedules
at 64 and 128 partitions differed by 112% of their range for the same objective to 3e-9, and
MTB1c's spring1 (barrier noise, 1e-6 .. 1e-3 N.m/rad, growing with the mesh: fixed at 0 the
objective improves) by 75% of its range.

So, where `lower_bound.compares` holds (every control at 0 is admissible and no force):

1. Before the solve, the same NLP with every control fixed at 0 is solved (`unpowered`, 4
   iterations in each of the 18 path examples): the reference, objective J0.
2. The answer is solved as stated. When J0 does as well within the tolerance
   (SolveOptions.tol, relative), the unpowered motion is returned, every control exactly 0.
3. Otherwise the answer is solved again from itself (its multipliers reused) with the
   default control-rate regulariser, integral of |du/dt / span|^2 dt, at the weight
   RATE_PER_OBJECTIVE x |the answer's objective| (`regularised`; SolveOptions.ctrl_rate_weight
   None; an explicit weight, or a warm start's own weight, is used from the start instead).
   Scaled to the answer, it stays negligible where the controls drive the objective near 0
   (a path the motors can follow: scaled to the unpowered objective instead, a pendulum's
   tracking error grew from below 0.12 mm to 0.84 mm). Without it MTB1c's spring2, on its
   resolution bound from 0.29 to 1.07 s and 0 elsewhere, switched at different points of
   each mesh (4.8% RMS, 33% max of its range between 64 and 128 partitions); with weights
   3e-6 .. 3e-5 (2e-7 .. 2e-6 of the objective) 0.5-1.0% RMS and 1.3-3.2% max, costing
   2e-6 .. 8e-6 of the objective.
4. `decide`: J0 is compared again (the rate cost can make the controls cost more than they
   gain); then each control that stays near 0 (`idle`) in turn is fixed at 0 (with those
   already found unneeded), warm-started from the answer, and stays at 0 when that is again
   within the tolerance of the answer. The message says which controls were not needed and
   by how much. An answer worse than the unpowered motion is a poorer local optimum (MTB1c
   at 128 partitions warm-started from 64 from IPOPT's default barrier: 16.834923 against
   16.834853); the unpowered motion is returned then, and the message gives both
   objectives. (Solving again from the unpowered motion with the controls free stayed
   there: it is a local optimum with the springs on their lower bound.)

The reported objective stays the user's; the regulariser is reported apart
(Solution.objective_regulariser, its weight Solution.ctrl_rate_weight).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..outcome import Status
from ..solution import Solution
from . import lower_bound
from .build import Nlp

# The automatic control-rate weight relative to the answer's objective |J| (s): MTB1c's
# spring2 between 64 and 128 partitions measured 0.99% / 2.87% (RMS / max of its range) at
# 3e-6 (1.8e-7 J), 1.05% / 3.21% at 1e-5 (6e-7 J), 0.46% / 1.32% at 3e-5 (1.8e-6 J); 4.8% /
# 33% without. 5e-7 sits in that range, with its springs still worth more than their
# regulariser (from 1e-4 on MTB1c's springs cost more than they gain).
RATE_PER_OBJECTIVE = 5e-7
# IPOPT iterations for the unpowered reference (the 18 path examples: 4 from the usual start;
# up to 38 from a warm start's answer with its controls at 0) and for each control's test
MAX_ITER = 150
MAX_CONTROLS_TESTED = 8  # each control is one more solve; larger models skip the per-control test
# Only a control whose mean |u| over the points is within this share of its span is tested
# (each test is a solve): one that is further from 0 on average does something. The mean,
# not the largest value: an unneeded spring's barrier noise peaks at the end points, growing
# as 1/h^2 (MTB1c's spring1: 3e-4 and 1.2e-3 N.m/rad there at 64 and 128 partitions, 0.5% and
# 1.8% of its span; its mean 0.03%), while a spring in use averages tens of per cent.
IDLE_SHARE = 0.01

Run = lower_bound.Run  # (nlp, x0, max_iter, duals or None) -> its Solution


def unpowered(nlp: Nlp, run: Run) -> Solution | None:
    """The reference: lower_bound.at_zero with MAX_ITER iterations."""
    return lower_bound.at_zero(nlp, run, MAX_ITER)


def no_better(answer: Solution, reference: Solution | None, tol: float) -> bool:
    """Whether there is nothing to regularise: no reference (not a path compared with the
    unpowered motion), or one that already does as well as the answer (the rate cost could
    only raise the answer's total)."""
    if reference is None:
        return True
    if reference.status is not Status.CONVERGED or answer.status is not Status.CONVERGED:
        return False
    return within(reference.objective, total(answer), tol)


def regularised(nlp: Nlp, answer: Solution, run: Run) -> tuple[Solution, Nlp, float]:
    """(answer, nlp, weight) with the control-rate cost at RATE_PER_OBJECTIVE x |answer's
    objective|, solved again from the answer with its multipliers; the answer itself when it
    did not converge or the weight is 0."""
    weight = RATE_PER_OBJECTIVE * abs(answer.objective)
    if answer.status is not Status.CONVERGED or weight <= 0 or nlp.rate_cost is None:
        return answer, nlp, 0.0
    assert answer.nlp is not None
    nlp_r = with_rate(nlp, weight)
    duals = {"lam_x0": answer.nlp["lam_x"], "lam_g0": answer.nlp["lam_g"]}
    again = run(nlp_r, np.clip(answer.nlp["x"], nlp.lbx, nlp.ubx), MAX_ITER, duals)
    if again.status is not Status.CONVERGED:
        return answer, nlp, 0.0
    again = dataclasses.replace(
        again,
        iterations=answer.iterations + again.iterations,
        solve_seconds=answer.solve_seconds + again.solve_seconds,
        ipopt_history=_joined(answer.ipopt_history, again.ipopt_history),
    )
    return again, nlp_r, weight


def _joined(first, second):
    """Two IPOPT records one after the other (the second's starting row dropped: it is the
    first's end); None when either is missing."""
    if first is None or second is None:
        return None
    return {k: np.concatenate([first[k], second[k][1:]]) for k in first if k in second}


def with_rate(nlp: Nlp, weight: float) -> Nlp:
    """nlp with weight x its control-rate cost added to the objective (and to the regulariser
    reported apart); nlp itself for weight 0 or an NLP without the cost."""
    if weight <= 0 or nlp.rate_cost is None:
        return nlp
    extra = weight * nlp.rate_cost
    regulariser = extra if nlp.regulariser is None else nlp.regulariser + extra
    return dataclasses.replace(nlp, f=nlp.f + extra, regulariser=regulariser)


def total(sol: Solution) -> float:
    """What the solve minimised: the objective and the regulariser."""
    return sol.objective + sol.objective_regulariser


def within(candidate: float, answer: float, tol: float) -> bool:
    """Whether candidate is at most tol (relative) above answer: not told apart by the solve."""
    return candidate - answer <= tol * abs(answer)


def relative(candidate: float, answer: float) -> float:
    """(candidate - answer) / |answer| (0 for answer 0)."""
    return (candidate - answer) / abs(answer) if answer else 0.0


def decide(nlp: Nlp, answer: Solution, reference: Solution, run: Run) -> Solution:
    """The answer with the controls it does not need at exactly 0 (see the module's text). Its
    iterations and IPOPT record stay the solve's own (as for lower_bound's look); the seconds
    count every solve, and the message says what was found and the iterations it took."""
    if answer.status is not Status.CONVERGED:
        return answer
    names = nlp.model.actuator_names
    tol, best = nlp.options.tol, total(answer)
    iterations, seconds = reference.iterations, answer.solve_seconds + reference.solve_seconds
    if reference.status is not Status.CONVERGED:
        note = f"the unpowered motion (every control 0) is {reference.status.value}: not compared"
        return _with(answer, answer, note, iterations, seconds)
    gain = relative(reference.objective, best)
    if within(reference.objective, best, tol):
        note = (
            f"every control at 0 does as well (objective {reference.objective:.10g} against "
            f"{best:.10g}, {gain:+.2g} relative, within the tolerance {tol:g}): the controls "
            "are not needed, and that motion, every control exactly 0, is returned"
        )
        return _with(reference, answer, note, iterations, seconds)
    kept, zeroed, notes = answer, [], []
    if len(names) <= MAX_CONTROLS_TESTED:
        for j in idle(nlp, answer):
            fixed = lower_bound.fixed_at_zero(nlp, [*zeroed, j])
            assert kept.nlp is not None  # _unpack fills it
            x0 = np.clip(kept.nlp["x"], fixed.lbx, fixed.ubx)
            duals = {"lam_x0": kept.nlp["lam_x"], "lam_g0": kept.nlp["lam_g"]}
            trial = run(fixed, x0, MAX_ITER, duals)
            iterations, seconds = iterations + trial.iterations, seconds + trial.solve_seconds
            if trial.status is Status.CONVERGED and within(total(trial), best, tol):
                zeroed.append(j)
                notes.append(f"{names[j]} ({relative(total(trial), best):+.2g})")
                kept = trial
    note = f"the controls improve the objective by {gain:.2g} relative over every control at 0"
    if zeroed:
        note += (
            f"; not needed, so exactly 0: {', '.join(notes)} relative with it at 0, within the "
            f"tolerance {tol:g}"
        )
    return _with(kept, answer, note, iterations, seconds)


def idle(nlp: Nlp, answer: Solution) -> list[int]:
    """The controls whose mean |u| is within IDLE_SHARE of their span (the NLP's bounds, the
    resolution's included): the ones worth testing at 0."""
    nu = len(nlp.model.actuator_names)
    idx = lower_bound.ctrl_index(nlp).reshape(-1, nu)
    span = (nlp.ubx[idx] - nlp.lbx[idx]).max(axis=0)
    u = np.abs(np.asarray(answer.trajectory.ctrl, float)).mean(axis=0)
    return [j for j in range(nu) if np.isfinite(span[j]) and u[j] <= IDLE_SHARE * span[j]]


def _with(sol: Solution, answer: Solution, note: str, iterations: int, seconds: float):
    """sol with the note and the comparisons' iterations, the answer's own iterations and
    IPOPT record, the seconds of every solve."""
    return dataclasses.replace(
        sol,
        message=f"{answer.message}; {note} ({iterations} more iterations comparing)",
        iterations=answer.iterations,
        solve_seconds=seconds,
        ipopt_history=answer.ipopt_history,
        ctrl_rate_weight=answer.ctrl_rate_weight,
    )


__all__ = ["RATE_PER_OBJECTIVE", "decide", "regularised", "unpowered", "with_rate"]
