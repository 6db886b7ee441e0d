"""Solve a stc_mj `Nlp` (from `build_nlp`) with scipy's SLSQP, for comparison with IPOPT.

The NLP is taken as built: f, grad f, g and jac g are CasADi Functions of nlp.w (exact with the
symbolic backend); rows with lbg == ubg are equalities, the others inequalities on each finite
side; lbx/ubx become scipy bounds with inf -> None. Used by bench/bench.py only.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import minimize


class _Evaluator:
    """g(x) and jac g(x) (dense) cached on the last x: SLSQP asks eq and ineq rows separately."""

    def __init__(self, nlp: Any):
        self.f = ca.Function("bench_f", [nlp.w], [nlp.f])
        self.grad_f = ca.Function("bench_grad_f", [nlp.w], [ca.gradient(nlp.f, nlp.w)])
        self.g = ca.Function("bench_g", [nlp.w], [nlp.g])
        self.jac_g = ca.Function("bench_jac_g", [nlp.w], [ca.jacobian(nlp.g, nlp.w)])
        self._gx: bytes | None = None
        self._jx: bytes | None = None
        self._gv = np.empty(0)
        self._jv = np.empty((0, 0))
        self.calls = {"f": 0, "grad_f": 0, "g": 0, "jac_g": 0}

    def fun(self, x: np.ndarray) -> float:
        self.calls["f"] += 1
        return float(self.f(x))

    def grad(self, x: np.ndarray) -> np.ndarray:
        self.calls["grad_f"] += 1
        return np.array(self.grad_f(x)).ravel()

    def gval(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key != self._gx:
            self.calls["g"] += 1
            self._gv, self._gx = np.array(self.g(x)).ravel(), key
        return self._gv

    def jval(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key != self._jx:
            self.calls["jac_g"] += 1
            self._jv, self._jx = self.jac_g(x).full(), key
        return self._jv


def max_violation(nlp: Any, x: np.ndarray, g: np.ndarray) -> float:
    """Largest violation of lbg <= g <= ubg and lbx <= x <= ubx (N.m, m, rad, ctrl units)."""
    vg = np.maximum(nlp.lbg - g, g - nlp.ubg).clip(min=0)
    vx = np.maximum(nlp.lbx - x, x - nlp.ubx).clip(min=0)
    return float(max(vg.max(initial=0.0), vx.max(initial=0.0)))


def solve_slsqp(nlp: Any, *, maxiter: int = 500, time_limit_s: float = 300.0) -> dict:
    """Run SLSQP from nlp.x0; returns time (s), iterations, success, objective, violation.

    time_limit_s is checked once per iteration (a callback raising StopIteration), so a run may
    overshoot it by one iteration; a stopped run reports success False and says why.
    """
    setup_start = time.perf_counter()
    ev = _Evaluator(nlp)
    eq = nlp.lbg == nlp.ubg
    lo = ~eq & np.isfinite(nlp.lbg)
    hi = ~eq & np.isfinite(nlp.ubg)
    beq = nlp.lbg[eq]

    constraints = [
        {"type": "eq", "fun": lambda x: ev.gval(x)[eq] - beq, "jac": lambda x: ev.jval(x)[eq]},
    ]
    if lo.any() or hi.any():
        constraints.append(
            {
                "type": "ineq",
                "fun": lambda x: np.concatenate(
                    [ev.gval(x)[lo] - nlp.lbg[lo], nlp.ubg[hi] - ev.gval(x)[hi]]
                ),
                "jac": lambda x: np.vstack([ev.jval(x)[lo], -ev.jval(x)[hi]]),
            }
        )
    bounds = [
        (float(a) if np.isfinite(a) else None, float(b) if np.isfinite(b) else None)
        for a, b in zip(nlp.lbx, nlp.ubx, strict=True)
    ]
    setup_s = time.perf_counter() - setup_start

    timed_out: list[bool] = []
    start = time.perf_counter()

    def guard(*_: Any) -> None:
        if time.perf_counter() - start > time_limit_s:
            timed_out.append(True)
            raise StopIteration

    res = minimize(
        ev.fun,
        np.array(nlp.x0, float),
        jac=ev.grad,
        bounds=bounds,
        constraints=constraints,
        method="SLSQP",
        callback=guard,
        options={"maxiter": maxiter, "ftol": 1e-10},
    )
    seconds = time.perf_counter() - start
    x = np.asarray(res.x, float)
    g = np.array(ev.g(x)).ravel()
    message = str(res.message) + (f" (time guard {time_limit_s:g} s hit)" if timed_out else "")
    return {
        "solve_s": seconds,
        "setup_s": setup_s,
        "iterations": int(getattr(res, "nit", -1)),
        "success": bool(res.success) and not timed_out,
        "message": message,
        "objective": float(ev.fun(x)),
        "max_violation": max_violation(nlp, x, g),
        "n_vars": int(x.size),
        "n_eq": int(eq.sum()),
        "n_ineq": int(lo.sum() + hi.sum()),
        "calls": dict(ev.calls),
    }
