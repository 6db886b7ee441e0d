"""The IPOPT call: its options, Ctrl-C and cancellation (see interrupt.py), and the mapping of
IPOPT's return status onto `Status` with the measured constraint violation."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..outcome import Status
from ..solution import Solution
from .build import Nlp
from .interrupt import interruptible
from .progress import IterationWatch, Progress

# IPOPT return statuses that mean "stopped before convergence, the point may still be usable".
STOPPED_EARLY = frozenset(
    {
        "Solved_To_Acceptable_Level",
        "Maximum_Iterations_Exceeded",
        "Maximum_CpuTime_Exceeded",
        "Maximum_WallTime_Exceeded",
        "Search_Direction_Becomes_Too_Small",
        "Feasible_Point_Found",
        "User_Requested_Stop",
        "Restoration_Failed",
    }
)
INFEASIBLE = frozenset({"Infeasible_Problem_Detected"})
FEASIBILITY_TOL = 1e-6  # largest violation (N.m, m, rad) of a point we call feasible


def classify(ipopt_status: str, violation: float) -> tuple[Status, str]:
    """(status, message) from IPOPT's return status and the measured max violation."""
    if ipopt_status == "Solve_Succeeded":
        if violation <= FEASIBILITY_TOL:
            return Status.CONVERGED, "IPOPT converged to the requested tolerance"
        return Status.SUBOPTIMAL, f"IPOPT reported success but the max violation is {violation:.3g}"
    if ipopt_status in INFEASIBLE:
        return Status.INFEASIBLE, "IPOPT converged to a point of locally minimal infeasibility"
    if ipopt_status in STOPPED_EARLY:
        if violation <= FEASIBILITY_TOL:
            return Status.SUBOPTIMAL, f"stopped early ({ipopt_status}) at a feasible point"
        return Status.FAILED, f"stopped early ({ipopt_status}) at an infeasible point"
    return Status.FAILED, f"IPOPT failed: {ipopt_status}"


def warm_duals(nlp: Nlp, warm: Solution | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(x0, multipliers): an earlier solution on the same mesh and transcription restarts from
    its own x (and, when it converged, its multipliers); otherwise nlp.x0 and none."""
    x0, duals = nlp.x0, {}
    if (
        warm is not None
        and warm.nlp is not None
        and warm.nlp["lam_g"].size == nlp.lbg.size
        and warm.nlp["x"].size == x0.size
        and warm.options.transcription == nlp.options.transcription
    ):
        x0 = np.clip(warm.nlp["x"], nlp.lbx, nlp.ubx)
        if warm.success:  # multipliers of an unconverged point would mislead the barrier
            duals = {"lam_x0": warm.nlp["lam_x"], "lam_g0": warm.nlp["lam_g"]}
    return x0, duals


# A converged answer resampled onto another mesh (no multipliers to reuse) is close to the
# new optimum: a barrier started at IPOPT's default mu 0.1 and bound push 1e-2 walks away from
# it. Measured on MTB1c, 64 -> 128 partitions: default start, 39 iterations to a poorer local
# optimum (16.834923, worse than no springs, 16.834853; the schedule 61% of its range off);
# with these, 26 iterations to the cold solve's own optimum (16.834682).
NEAR_START = {"ipopt.mu_init": 1e-6, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}


def ipopt_options(
    nlp: Nlp, *, verbose: bool, warm_started: bool, near_start: bool = False
) -> dict[str, Any]:
    """CasADi nlpsol options: tolerance, Hessian, printing, warm-start settings (warm_started:
    with multipliers; near_start: a converged answer from another mesh, NEAR_START), then the
    options' own IPOPT settings (which win)."""
    o = nlp.options
    opts: dict[str, Any] = {
        "ipopt.max_iter": o.max_iter,
        "ipopt.tol": o.tol,
        "ipopt.constr_viol_tol": min(o.tol, 1e-6),
        "ipopt.print_level": 5 if verbose else 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.hessian_approximation": o.hessian_approximation(),
    }
    if warm_started:  # a converged point with its multipliers: start near the central path's end
        opts.update(
            {
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": 1e-7,
                "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9,
                "ipopt.warm_start_slack_bound_push": 1e-9,
            }
        )
    elif near_start:
        opts.update(NEAR_START)
    if o.midpoint_ctrl_for(nlp.problem) == "linear":
        # MUMPS's permuting scaling (a maximum-weight matching) is what the midpoint tie rows
        # make slow: MPA1c at 1024 partitions, 3 iterations, 13.3 s with it, 3.9 s without
        # (free midpoints 3.0 s); at 4096 18.9 s against 19.1 s free
        opts["ipopt.mumps_permuting_scaling"] = 0
    opts.update({f"ipopt.{k}": v for k, v in o.ipopt})
    return opts


def run_ipopt(
    nlp: Nlp,
    x0: np.ndarray,
    duals: dict[str, np.ndarray],
    opts: dict[str, Any],
    progress: Callable[[Progress], None] | None = None,
) -> tuple[dict[str, Any], dict[str, Any], float]:
    """(result, stats, seconds of the IPOPT call itself). Raises KeyboardInterrupt when
    interrupted (SIGINT or the cancellation token), so that no partial result is mistaken for
    an answer. solve() holds SIGINT for its whole length (see interrupt.py); called alone, this
    holds it from IPOPT's set-up on. progress: called with every iterate (progress.py)."""
    watch = None
    if progress is not None:
        watch = IterationWatch(nlp.lbg, nlp.ubg, nlp.w.numel(), progress)
        opts = opts | {"iteration_callback": watch}
    with interruptible(nlp.stop) as interrupts:
        solver = ca.nlpsol("stc", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, opts)
        interrupts.check()
        start = time.perf_counter()
        with interrupts.ipopt():
            res = solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg, **duals)
        seconds = time.perf_counter() - start
        interrupts.check()
    del watch  # kept alive until the solve is over (CasADi holds no Python reference)
    return res, solver.stats(), seconds
