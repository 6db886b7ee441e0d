"""solve(): build the NLP, call IPOPT, unpack the answer into a Solution.

Constraints (all in MuJoCo units, see constraints.py): the transcription's defects; the
equations of motion at the transcription's dynamics points, qfrc_inverse - qfrc_actuator = 0
(N, N.m), from the chosen backend; the initial and final pose and any keyframes (poses or
velocities); the floor; the model's joint ranges; control bounds; optionally the
mesh-resolution bounds. The optimisation is contact-free (`Model.mj` has contacts disabled).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import threading
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..objectives import node_sum_expression
from ..options import Scenario, SolveOptions
from ..outcome import Status
from ..problem import Problem
from ..solution import Solution, Trajectory
from . import lower_bound, needed
from .build import Nlp, build_nlp, contact_rate_weight
from .interrupt import interruptible
from .ipopt import classify, ipopt_options, run_ipopt, warm_duals
from .progress import Progress

# IPOPT's per-iteration record as CasADi collects it (stats["iterations"]): the objective (with
# any regulariser), primal and dual infeasibility, barrier parameter, step length and sizes.
HISTORY_COLUMNS = ("obj", "inf_pr", "inf_du", "mu", "d_norm", "alpha_pr", "alpha_du", "ls_trials")


def ipopt_history(stats: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """HISTORY_COLUMNS -> (iterations + 1,) arrays from CasADi's stats; None when absent."""
    it = stats.get("iterations")
    if not isinstance(it, dict):
        return None
    cols = {k: np.asarray(it[k], float) for k in HISTORY_COLUMNS if k in it}
    sizes = {v.size for v in cols.values()}
    return cols if cols and len(sizes) == 1 else None


def _unpack(nlp: Nlp, res: dict[str, Any], stats: dict[str, Any], seconds: float) -> Solution:
    problem, lay, p = nlp.problem, nlp.layout, nlp.points
    w = np.array(res["x"]).ravel()
    node_sum = node_sum_expression(problem, problem.model.kinematics, lay, p)
    extra = nlp.regulariser if nlp.regulariser is not None else ca.MX(0)
    force = nlp.contact.newton if nlp.contact is not None else ca.MX(0)
    times = nlp.timing.times if nlp.timing is not None else ca.MX(ca.DM(lay.t))
    iv = nlp.impacts
    pre = (iv.v_pre, iv.a_pre, iv.newton_seconds) if iv is not None else (ca.MX(0),) * 3
    outs = [p.q, p.v, p.a, p.ctrl, nlp.g, node_sum, extra, force, times, *pre]
    unpack = ca.Function("unpack", [nlp.w], outs)
    q, v, a, ctrl, g, node_sum, extra, force, times, v_pre, a_pre, impulse = (
        np.array(x) for x in unpack(w)
    )
    impacts: dict[str, Any] = {}
    if iv is not None:
        impacts = {
            "impact_index": np.array(iv.nodes, int),
            "qvel_pre_impact": v_pre.T,
            "qacc_pre_impact": a_pre.T,
            "impulse": impulse.T.reshape(len(iv.nodes), -1, 3),
        }
    t = lay.t.copy() if nlp.timing is None else times.ravel()
    if nlp.timing is not None:
        t[-1] = problem.duration  # the sum constraint holds it to IPOPT's tolerance
    g = g.ravel()
    viol_g = np.maximum(nlp.lbg - g, g - nlp.ubg).clip(min=0)
    viol_x = np.maximum(nlp.lbx - w, w - nlp.ubx).clip(min=0)
    worst = int(np.argmax(viol_g)) if viol_g.size else 0
    violation = float(max(viol_g.max(initial=0), viol_x.max(initial=0)))
    on_g = bool(viol_g.size) and viol_g[worst] >= viol_x.max(initial=0)
    worst_label = nlp.labels[worst] if on_g else "control bounds"
    if on_g:
        worst_unit = nlp.units[worst] if worst < len(nlp.units) else ""
    else:
        worst_unit = "N.m/rad" if problem.model.controls_are_stiffness else ""
    ipopt_status = str(stats.get("return_status", "unknown"))
    status, message = classify(ipopt_status, violation)
    regulariser = float(extra.item())
    objective = float(res["f"]) - regulariser  # the user's objective, the regulariser apart
    if not math.isfinite(objective):
        status, message = Status.FAILED, "objective is not finite at the returned point"
    return Solution(
        problem=problem,
        options=nlp.options,
        status=status,
        ipopt_status=ipopt_status,
        message=message,
        iterations=int(stats.get("iter_count", -1)),
        objective=objective,
        max_constraint_violation=violation,
        worst_constraint=worst_label,
        worst_constraint_unit=worst_unit,
        max_dynamics_residual=float(np.abs(g[nlp.dynamics]).max(initial=0)),
        solve_seconds=seconds,
        objective_node_sum=float(node_sum.item()),
        objective_regulariser=regulariser,
        ipopt_history=ipopt_history(stats),
        nlp={
            "x": w,
            "lam_x": np.array(res["lam_x"]).ravel(),
            "lam_g": np.array(res["lam_g"]).ravel(),
        },
        trajectory=Trajectory(
            t=t,
            qpos=q.T,
            qvel=v.T,
            qacc=a.T,
            ctrl=ctrl.T,
            is_node=lay.is_node.copy(),
            dynamics_enforced=lay.dynamics.copy(),
            contact_force=(None if nlp.contact is None else force.T.reshape(lay.npts, -1, 3)),
            **impacts,
        ),
    )


def solve(
    problem: Problem | Scenario,
    options: SolveOptions | None = None,
    *,
    warm: Solution | None = None,
    verbose: bool = False,
    cancel: threading.Event | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> Solution:
    """Solve a problem; never raises on a solver failure (the status says so).

    Args:
        problem: a Problem, or a Scenario (a problem with its options: a thesis example from
            `get_example`, a scenario file from `load_scenario`).
        options: how to solve it; default the scenario's options, or SolveOptions().
        warm: an earlier solution to start from (resampled onto this mesh; with the same
            transcription and mesh its IPOPT multipliers are reused too), else options.guess.
        verbose: print IPOPT's iterations.
        cancel: a cancellation token; set it (from another thread, say) to stop the solve.
        progress: called after every IPOPT iteration with a `Progress` (iteration, objective,
            violation, seconds); `nlp.progress.Heartbeat` prints a line at most once a second.

    Raises:
        ValueError: a problem the model cannot carry out (one line naming the field).
        KeyboardInterrupt: interrupted (SIGINT or `cancel`), so that no partial result is
            mistaken for an answer.
    """
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    if isinstance(problem, Scenario):
        options = options if options is not None else problem.options
        problem = problem.problem
    options = options if options is not None else SolveOptions()
    stop = cancel if cancel is not None else threading.Event()
    # SIGINT is held for the whole solve, the NLP's build included: an interrupt at any moment
    # ends in KeyboardInterrupt, never in a CasADi error nor in a result (see interrupt.py).
    with interruptible(stop) as interrupts:
        nlp = build_nlp(problem, options, warm=warm, stop=stop)
        try:
            interrupts.check()
            spent, tried, run = 0.0, 0, _runner(verbose)
            at_zero = None
            if lower_bound.applies(problem, options.lower_bound):  # the look (lower_bound.py)
                at_zero = lower_bound.at_zero(nlp, run, lower_bound.ATTEMPT_MAX_ITER)
            if at_zero is not None:
                if at_zero.status is Status.CONVERGED:  # the objective's lower bound 0 reached
                    note = f"{at_zero.message}; {lower_bound.LOWER_BOUND_NOTE}"
                    return dataclasses.replace(at_zero, message=note, started_utc=started)
                spent, tried = at_zero.solve_seconds, at_zero.iterations
            reference, weight = None, options.ctrl_rate_weight
            if lower_bound.compares(problem, options.lower_bound):  # a path: see needed.py
                reference = needed.unpowered(nlp, run)
                interrupts.check()
            auto = weight is None and nlp.contact is None
            if nlp.contact is not None:  # contact problems carry their own (build.py)
                weight = contact_rate_weight(options)
            elif auto and warm is not None and warm.ctrl_rate_weight > 0:
                weight, auto = warm.ctrl_rate_weight, False  # the warm start's own, at once
                nlp = needed.with_rate(nlp, weight)
            x0, duals = warm_duals(nlp, warm)
            near = warm is not None and warm.success and not duals and nlp.contact is None
            opts = ipopt_options(nlp, verbose=verbose, warm_started=bool(duals), near_start=near)
            res, stats, seconds = run_ipopt(nlp, x0, duals, opts, progress)
            solution = _unpack(nlp, res, stats, seconds + spent)
            weight = 0.0 if weight is None else weight
            if auto and not needed.no_better(solution, reference, options.tol):  # needed.py
                solution, nlp, weight = needed.regularised(nlp, solution, run)
            solution = dataclasses.replace(solution, ctrl_rate_weight=weight)
            if reference is not None:
                solution = needed.decide(nlp, solution, reference, run)
            if tried:  # the search for the bound's motion is part of this solve's work
                solution = dataclasses.replace(
                    solution,
                    message=f"{solution.message} (after {tried} iterations looking for a "
                    "motion with every control at 0: none found)",
                )
        finally:
            nlp.release()  # memory stays flat over many solves in one process (tested)
    return dataclasses.replace(solution, started_utc=started)


def _runner(verbose: bool) -> lower_bound.Run:
    """Solve an NLP from x0 for at most max_iter iterations; with duals (lam_x0, lam_g0)
    warm-started near the end of the central path, else cold."""

    def run(nlp: Nlp, x0: np.ndarray, max_iter: int, duals: dict | None = None) -> Solution:
        opts = ipopt_options(nlp, verbose=verbose, warm_started=bool(duals))
        opts["ipopt.max_iter"] = min(opts["ipopt.max_iter"], max_iter)
        res, stats, seconds = run_ipopt(nlp, x0, duals or {}, opts)
        return _unpack(nlp, res, stats, seconds)

    return run
