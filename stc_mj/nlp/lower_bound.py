"""The objective's lower bound, reached exactly: a motion with no actuator force at all.

power (integral of P^2), force (integral of sum F_j^2) and effort (integral of sum ctrl_j^2) are
non-negative, and 0 when every control is 0 and a control of 0 gives no actuator force (a
spring of stiffness 0, a motor at 0). When such a motion meets every constraint (for the
lamp: the unpowered flight between the two poses, which exists in all nine MPA examples) it is
the global optimum, objective 0. Left to the interior point, the solve stops near it instead,
with barrier noise for stiffness (measured on MPA1c: objective 4.3e-7, 1.9e-6, 6.5e-6, 1.3e-5
at 16, 32, 64, 128 partitions, a saw-tooth schedule decided by the mesh).

So, where this applies (`applies`), the solve first looks for that motion: the same NLP with
every control fixed at 0, a feasibility problem. If IPOPT converges there, that is the answer,
and its message says so; otherwise the usual solve runs from the same start, and the time spent
is counted in its solve time. Off with SolveOptions.lower_bound = "off" (the thesis mode: its
formulation as published).

The look is kept cheap where it cannot succeed: with the controls fixed, a problem with more
equality rows than free variables (a swing-up from rest: the start fixes the whole unpowered
motion, which then has to hit the final pose too) is skipped (`plausible`); measured on the
cart-pole swing-up, the look took 318 iterations and 5.6 s to give up, 14x the solve itself.
Otherwise it gets at most ATTEMPT_MAX_ITER iterations (the MPA examples need 4).

A path objective does not vanish with the controls; for it the same motion is the reference
the answer is compared with after the solve (`compares`, nlp/needed.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from ..objectives import objective_terms
from ..problem import Problem
from ..solution import Solution
from .build import Nlp

ZERO_AT_ZERO_CTRL = ("power", "force", "effort")  # integrands that vanish with the controls
ATTEMPT_MAX_ITER = 50  # IPOPT iterations for the look (the MPA examples: 4 at every mesh)

# How the solve runs IPOPT on an NLP: (nlp, x0, max_iter, duals or None) -> its Solution
Run = Callable[[Nlp, np.ndarray, int, "dict[str, np.ndarray] | None"], Solution]

LOWER_BOUND_NOTE = (
    "the objective's lower bound 0 is reached: a motion with every control at 0 (no actuator "
    "force) meets every constraint, so it is the exact optimum"
)


def admissible(problem: Problem, lower_bound: str) -> bool:
    """Whether a motion with every control at 0 is a candidate at all: lower_bound "try", 0
    within every control's bounds, actuators with no bias (force proportional to the control,
    so 0 is no force), no contact phases."""
    if lower_bound != "try" or problem.contact is not None:
        return False
    bounds = zip(problem.ctrl_lower, problem.ctrl_upper, strict=True)
    if not all(lo <= 0.0 <= hi for lo, hi in bounds):
        return False
    m = problem.model.mj
    no_bias = (m.actuator_biastype == 0) | np.all(m.actuator_biasprm == 0, axis=1)
    return m.nu > 0 and bool(np.all(no_bias))


def applies(problem: Problem, lower_bound: str) -> bool:
    """Whether a motion with all controls at 0 would have objective 0 and be admissible:
    objective terms among power/force/effort and `admissible`. Looked for before the solve."""
    if any(name not in ZERO_AT_ZERO_CTRL for _, name in objective_terms(problem.objective)):
        return False
    return admissible(problem, lower_bound)


def compares(problem: Problem, lower_bound: str) -> bool:
    """Whether the solve's answer is compared with every control at 0 after the solve: an
    admissible motion whose objective does not vanish with the controls (a path)."""
    return admissible(problem, lower_bound) and not applies(problem, lower_bound)


def ctrl_index(nlp: Nlp) -> np.ndarray:
    """Positions of the controls in the decision vector w (they are plain entries of w)."""
    jac = ca.jacobian(ca.vec(nlp.points.ctrl), nlp.w)
    cols = np.array(jac.sparsity().get_col(), dtype=int)
    if cols.size != nlp.points.ctrl.numel():  # not one plain entry per control
        raise AssertionError("the controls are not entries of w")
    return cols


def fixed_at_zero(nlp: Nlp, controls: Sequence[int] | None = None) -> Nlp:
    """The same NLP with the given controls (indices of the actuators; None: every one) fixed
    at 0 at every point (lbx = ubx = x0 = 0 there). Rows that only tie fixed controls to each
    other (midpoint_ctrl "linear") hold at once then and are left unbounded: kept as
    equalities they would outnumber the free variables, and IPOPT would relax the fixed
    controls' bounds (it did: controls of +-1e-9 in 12 iterations instead of 0 in 4)."""
    from .constraints import CTRL_MIDPOINT

    nu = nlp.points.ctrl.shape[0]
    which = list(range(nu)) if controls is None else list(controls)
    i = ctrl_index(nlp).reshape(-1, nu)[:, which].ravel()
    lbx, ubx, x0 = nlp.lbx.copy(), nlp.ubx.copy(), nlp.x0.copy()
    lbx[i] = ubx[i] = x0[i] = 0.0
    ties = np.array([block == CTRL_MIDPOINT for block in nlp.blocks], bool)
    if ties.any() and len(which) < nu:  # only the rows whose every variable is fixed
        pattern = ca.jacobian_sparsity(nlp.g, nlp.w)
        rows, cols = np.array(pattern.row(), int), np.array(pattern.get_col(), int)
        free = np.zeros(nlp.lbg.size, int)
        np.add.at(free, rows, (lbx[cols] < ubx[cols]).astype(int))
        ties &= free == 0
    lbg, ubg = nlp.lbg.copy(), nlp.ubg.copy()
    lbg[ties], ubg[ties] = -np.inf, np.inf
    return dataclasses.replace(nlp, lbx=lbx, ubx=ubx, x0=x0, lbg=lbg, ubg=ubg)


def plausible(fixed: Nlp) -> bool:
    """Whether the NLP with fixed controls can have a solution by counting: no more equality
    rows than free variables (else a generic problem has none, and IPOPT would search long)."""
    equalities = int(np.count_nonzero(fixed.lbg == fixed.ubg))
    free = int(np.count_nonzero(fixed.lbx < fixed.ubx))
    return equalities <= free


def at_zero(nlp: Nlp, run: Run, max_iter: int) -> Solution | None:
    """The NLP with every control fixed at 0, solved by run from its start for at most
    max_iter iterations; None where it cannot have a solution by counting (`plausible`)."""
    fixed = fixed_at_zero(nlp)
    if not plausible(fixed):
        return None
    return run(fixed, fixed.x0, max_iter, None)
