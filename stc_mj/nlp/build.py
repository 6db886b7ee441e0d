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
from .contact import ContactVariables, contact_variables
from .families import FAMILIES
from .impact import IMPULSE_UNIT_S, ImpactVariables, impact_start, impact_variables
from .resolution import resolved_ctrl_upper
from .timing import PhaseTiming, check_free_phases, interval_steps, phase_timing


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
    contact: ContactVariables | None = None  # the contact forces (None: contact-free)
    regulariser: ca.MX | None = None  # the part of f that is not the user's objective
    timing: PhaseTiming | None = None  # free phase durations (None: a fixed mesh)
    units: tuple[str, ...] = ()  # every row of g's unit (constraints.Block.unit)
    blocks: tuple[str, ...] = ()  # every row of g's block name (constraints.Block.name)
    # the control-rate cost (ctrl_rate_cost) without its weight, not yet in f: the automatic
    # weight (ctrl_rate_weight None) is chosen by the solve (nlp/needed.py, with_rate)
    rate_cost: ca.MX | None = None
    impacts: ImpactVariables | None = None  # landings with an impulse (None: none)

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
    check_free_phases(problem, options.transcription)
    check_memory(problem, options)
    stop = stop if stop is not None else threading.Event()
    tr = get_transcription(options.transcription)
    lay = tr.layout(problem.duration, options.partitions)
    dec = tr.decision(lay, m.nq, m.nu)
    ctrl_upper = resolved_ctrl_upper(problem, options.partitions)
    cv = contact_variables(problem, lay)
    iv = impact_variables(problem, lay, cv)
    timing = phase_timing(problem, tr, lay, _warm_durations(warm, problem))
    ctx = constraints.Context(
        problem, options, model, tr, lay, dec.points, ctrl_upper, sym, stop, cv, timing, iv
    )
    cons = constraints.assemble([b for family in FAMILIES for b in family(ctx)])
    weights = None if timing is None else timing.weights
    f = objective_expression(problem, model.kinematics, lay, dec.points, weights)
    lbx, ubx = _bounds(lay, dec.blocks, m.nq, m.nu, dec.w.numel(), problem.ctrl_lower, ctrl_upper)
    t_warm = lay.t if warm is None or timing is None else _warm_times(warm, lay, tr)
    if warm is not None:
        start = warm_start(warm, t_warm)
    else:
        start = initial_guess(problem, options, lay.t)
    x0 = tr.pack(lay, start)
    w, regulariser, rate_cost = dec.w, None, None
    if cv is not None:  # the forces follow the transcription's variables in w
        w = ca.vertcat(w, ca.vec(cv.force))
        lbx, ubx = np.concatenate([lbx, cv.lbx]), np.concatenate([ubx, cv.ubx])
        x0 = np.concatenate([x0, force_start(cv, warm, t_warm)])
        regulariser = FORCE_REGULARISATION * force_regulariser(cv, lay, weights)
        regulariser += contact_rate_weight(options) * rate_regulariser(
            cv, lay, dec.points, problem.ctrl_lower, ctrl_upper, timing
        )
        f = f + regulariser
        if iv is not None:  # the pre-impact states and impulses follow the forces
            impulses = FORCE_REGULARISATION * impulse_regulariser(iv, lay)
            regulariser += impulses
            f = f + impulses
            assert problem.contact is not None
            if problem.contact.impact_cost > 0:  # the user's own term: part of the objective
                f = f + problem.contact.impact_cost * impact_cost(iv, model)
            w = ca.vertcat(w, iv.w)
            lbx, ubx = np.concatenate([lbx, iv.lbx]), np.concatenate([ubx, iv.ubx])
            x0 = np.concatenate([x0, impact_start(iv, lay, start.q, start.v, start.a)])
    elif options.ctrl_rate_weight is None:  # the weight is the solve's choice (needed.py)
        rate_cost = ctrl_rate_cost(lay, dec.points, problem.ctrl_lower, ctrl_upper)
    elif options.ctrl_rate_weight > 0:
        regulariser = options.ctrl_rate_weight * ctrl_rate_cost(
            lay, dec.points, problem.ctrl_lower, ctrl_upper
        )
        f = f + regulariser
    if timing is not None:  # the free durations come last in w
        w = ca.vertcat(w, timing.durations)
        lbx, ubx = np.concatenate([lbx, timing.lbx]), np.concatenate([ubx, timing.ubx])
        x0 = np.concatenate([x0, timing.x0])
    x0 = np.clip(x0, lbx, ubx)
    return Nlp(
        w,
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
        cv,
        regulariser,
        timing,
        cons.units,
        cons.blocks,
        rate_cost=rate_cost,
        impacts=iv,
    )


def _warm_durations(warm: Solution | None, problem: Problem) -> np.ndarray | None:
    """A warm start's solved phase durations when it has the same free phases, s."""
    if warm is None or not warm.free_durations or warm.problem.phases != problem.phases:
        return None
    return np.array([ph.duration for ph in warm.phases], float)


def _warm_times(warm: Solution, lay: Layout, tr: Transcription) -> np.ndarray:
    """Where this mesh's points sit on a warm start's solved schedule: the same fraction of
    the same phase (its durations are the starting ones), s."""
    durations = _warm_durations(warm, warm.problem)
    if durations is None:
        return lay.t
    steps = interval_steps(warm.problem.phases, durations, lay.duration, lay.partitions)
    return tr.layout(lay.duration, lay.partitions, steps).t


# Two sites on one rigid foot can push against each other along it without moving anything:
# the split of the stance force between them is not decided by the motion. A small quadratic
# cost on the forces (relative to the weight, integrated over time) picks the least-norm split;
# at 1e-6 it is far below the objectives' own size; it is reported apart, in
# Solution.objective_regulariser with the rate cost below.
FORCE_REGULARISATION = 1e-6


def impact_cost(iv: ImpactVariables, model: Model) -> ca.MX:
    """Sum over impacts and sites of |Lambda_c|^2 / (M x 1 m/s)^2, dimensionless: each impulse
    against the momentum of the whole body (mass M, kg) at 1 m/s (Contact.impact_cost weighs
    it)."""
    mass = float(model.mj.body_mass.sum())
    return ca.sumsqr(iv.newton_seconds) / mass**2


def impulse_regulariser(iv: ImpactVariables, lay) -> ca.MX:
    """Sum over impacts of |Lambda_c / (m g)|^2 / h, s: an impulse counted as the force that
    would deliver it over one mean mesh step h, as force_regulariser counts a force (two sites
    on one foot share an impulse as they share a force: the split is the least-norm one)."""
    h = lay.duration / lay.partitions
    return ca.sumsqr(iv.impulse) * IMPULSE_UNIT_S**2 / h


def force_regulariser(cv: ContactVariables, lay, weights: ca.MX | None = None) -> ca.MX:
    """Integral of sum_c |f_c / (m g)|^2 dt by the transcription's quadrature, s (weights:
    the quadrature weights as expressions, with free phase durations)."""
    return ca.sum1(cv.force**2) @ (ca.DM(lay.weights) if weights is None else weights)


# With contact the forces are free variables the motion does not pin down point by point: the
# trapezoidal rule lets accelerations, controls and forces alternate at no cost to the motion
# (v_{k+1} - v_k fixes only a_k + a_{k+1}; on the hopper's hop the controls zig-zagged by 75% of
# their span, the forces by 4 x the weight), and Hermite-Simpson put force spikes of 10 x the
# weight at single points before take-off. A cost on the rates, integral of |du/dt / span|^2 +
# |df/dt / (m g)|^2 dt (the fall to 0 at take-off included), smooths both. Its weight, measured
# on the hop (Hermite-Simpson, 60 partitions) by MuJoCo's stabilised replay with contacts on:
# 1e-5 -> 1.8 cm / 1.6 deg from the plan, 1e-4 -> 8 cm / 17 deg, 1e-3 -> 41 cm (the smoother
# plans lean on larger accelerations elsewhere).
RATE_REGULARISATION = 1e-5


def contact_rate_weight(options: SolveOptions) -> float:
    """The weight of a contact problem's rate regulariser (control and force rates, s^-1):
    the user's ctrl_rate_weight when given, else RATE_REGULARISATION."""
    given = options.ctrl_rate_weight
    return RATE_REGULARISATION if given is None else float(given)


def _gaps(lay, timing: PhaseTiming | None):
    """(1, npts - 1) the time between neighbouring points, s (expressions with free
    durations)."""
    if timing is None:
        return ca.DM(np.diff(lay.t)).T
    return (timing.times[1:] - timing.times[:-1]).T


def ctrl_rate_cost(lay, p, lower, upper, timing: PhaseTiming | None = None) -> ca.MX:
    """Sum over neighbouring points of |du / span|^2 / dt: the integral of the squared control
    rate relative to each control's span (1 where unbounded), s^-1."""
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    du = (p.ctrl[:, 1:] - p.ctrl[:, :-1]) / ca.DM(span)
    return ca.sum2(ca.sum1(du**2) / _gaps(lay, timing))


def rate_regulariser(
    cv: ContactVariables, lay, p, lower, upper, timing: PhaseTiming | None = None
) -> ca.MX:
    """ctrl_rate_cost and, where a site is in contact at both neighbouring points,
    |df / (m g)|^2 / dt: the integral of the squared rates, s^-1."""
    cost = ctrl_rate_cost(lay, p, lower, upper, timing)
    on = cv.schedule.stance  # the fall to 0 at take-off counts too
    both = on[1:] | on[:-1]  # (npts - 1, nsite)
    df = cv.force[:, 1:] - cv.force[:, :-1]
    mask = np.repeat(both.T, 3, axis=0).astype(float)  # (3 nsite, npts - 1)
    return cost + ca.sum2(ca.sum1((df * ca.DM(mask)) ** 2) / _gaps(lay, timing))


def force_start(cv: ContactVariables, warm: Solution | None, t: np.ndarray) -> np.ndarray:
    """Starting forces / weight, vec order: an earlier solution's, resampled linearly; else the
    weight shared equally by the sites in contact (0 in flight)."""
    active = cv.schedule.active
    nsite = active.shape[1]
    f = np.zeros((t.size, nsite, 3))
    previous = None if warm is None else warm.trajectory
    if previous is not None and previous.contact_force is not None:
        if previous.contact_force.shape[1] == nsite:
            f = previous.contact_force_at(t) / cv.weight
            return f.reshape(t.size, 3 * nsite).ravel()
    share = active.sum(axis=1, keepdims=True)
    f[:, :, 2] = np.where(active, 1.0 / np.maximum(share, 1), 0.0)
    return f.reshape(t.size, 3 * nsite).ravel()
