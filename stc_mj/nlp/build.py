"""Transcribe a Problem with its SolveOptions into an NLP: min f(w) s.t. lbg <= g(w) <= ubg,
lbx <= w <= ubx, with its starting point. The Nlp owns the callbacks its expressions call."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..guesses import initial_guess, warm_start
from ..model import Model
from ..objectives import objective_expression
from ..options import SolveOptions
from ..problem import Problem
from ..solution import Solution
from ..transcription import Layout, Points, Transcription, get_transcription
from . import constraints
from .checks import check_memory, check_model, check_problem
from .resolution import resolution_ctrl_bounds


@dataclass(frozen=True, eq=False)
class Nlp:
    """The transcribed problem (CasADi MX), the rows' labels, and what unpacks a solution."""

    w: ca.MX
    f: ca.MX
    g: ca.MX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    x0: np.ndarray
    labels: tuple[str, ...]
    dynamics: np.ndarray  # bool mask of the equation-of-motion rows of g
    points: Points  # q, v, a, ctrl as expressions of w
    layout: Layout
    transcription: Transcription
    problem: Problem
    options: SolveOptions
    callbacks: tuple[object, ...]  # CasADi callbacks g calls: alive as long as this Nlp
    stop: threading.Event  # the cancellation token the callbacks read

    @property
    def model(self) -> Model:
        """The problem's model."""
        return self.problem.model

    def release(self) -> None:
        """Free the callbacks' resources now (solve() calls it once the answer is unpacked);
        the NLP's expressions cannot be evaluated afterwards."""
        for cb in self.callbacks:
            release = getattr(cb, "release", None)
            if release is not None:
                release()


def _bounds(lay: Layout, blocks: tuple[str, ...], nq: int, nu: int, size: int, lo, hi):
    """Bounds on the decision vector: only the controls are bounded."""
    lbx, ubx = np.full(size, -np.inf), np.full(size, np.inf)
    offset = 0
    for b in blocks:
        n = (nu if b == "ctrl" else nq) * lay.npts
        if b == "ctrl":
            lbx[offset : offset + n] = np.tile(lo, lay.npts)
            ubx[offset : offset + n] = np.tile(hi, lay.npts)
        offset += n
    return lbx, ubx


def build_nlp(
    problem: Problem,
    options: SolveOptions,
    *,
    warm: Solution | None = None,
    stop: threading.Event | None = None,
) -> Nlp:
    """Transcribe the problem (checked first) into an NLP with its starting point.

    warm: an earlier solution to start from (resampled onto this mesh), else options.guess.
    stop: the solve's cancellation token (a new one when None).
    """
    model = problem.model
    m = model.mj
    sym = check_model(model, options.backend)
    check_problem(problem, options)
    check_memory(problem, options)
    stop = stop if stop is not None else threading.Event()
    tr = get_transcription(options.transcription)
    lay = tr.layout(problem.duration, options.partitions)
    dec = tr.decision(lay, m.nq, m.nu)
    h = problem.duration / options.partitions
    ctrl_upper = resolution_ctrl_bounds(model, problem.ctrl_upper, problem.max_stiffness_omega_h, h)
    ctx = constraints.Context(problem, options, model, tr, lay, dec.points, ctrl_upper, sym, stop)
    cons = constraints.assemble([b for family in constraints.FAMILIES for b in family(ctx)])
    f = objective_expression(problem, model.kinematics, lay, dec.points)
    lbx, ubx = _bounds(lay, dec.blocks, m.nq, m.nu, dec.w.numel(), problem.ctrl_lower, ctrl_upper)
    if warm is not None:
        start = warm_start(warm, lay.t)
    else:
        start = initial_guess(problem, options, lay.t)
    x0 = np.clip(tr.pack(lay, start), lbx, ubx)
    return Nlp(
        dec.w,
        f,
        cons.g,
        lbx,
        ubx,
        cons.lower,
        cons.upper,
        x0,
        cons.labels,
        cons.dynamics,
        dec.points,
        lay,
        tr,
        problem,
        options,
        cons.owners,
        stop,
    )
