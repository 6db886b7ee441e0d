"""Free phase durations: the NLP's duration variables and the mesh steps they make.

A free phase (`Phase.free`) keeps the number of mesh intervals its starting duration gives it
on the uniform mesh, and its intervals share one step length, its duration over that number:
h_p = T_p / n_p. The free durations are NLP variables within their phases' [min_duration,
max_duration]; with the fixed ones they add up to the motion's duration (one linear equality).
The transcription's defects and quadrature weights become expressions of the steps; the
equations of motion, poses at t = 0 and t = T, stance pins and friction cones do not depend on
time and stay as they are. Keyframes inside the motion and paths in time are refused (their
times would move between nodes); the clearance parabola of the contact sites is laid out on
the starting schedule's times.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..phases import Phase, phase_nodes
from ..problem import Problem
from ..transcription import Layout, Transcription


@dataclass(frozen=True, eq=False)
class PhaseTiming:
    """The free durations of one NLP and the expressions they make.

    Attributes:
        durations: (nfree, 1) the free phases' durations, s (NLP variables, scaled by 1).
        steps: (partitions, 1) every interval's length, s, as expressions of durations.
        weights: (npts, 1) the quadrature weights, s. times: (npts, 1) the points' times, s.
        fixed_total: the fixed phases' total duration, s.
        lbx, ubx, x0: bounds and starting values of durations, s.
    """

    durations: ca.MX
    steps: ca.MX
    weights: ca.MX
    times: ca.MX
    fixed_total: float
    lbx: np.ndarray
    ubx: np.ndarray
    x0: np.ndarray


def phase_intervals(phases: tuple[Phase, ...], duration: float, partitions: int) -> np.ndarray:
    """(nphase,) how many mesh intervals every phase has (its starting duration's share)."""
    return np.diff(phase_nodes(phases, duration, partitions))


def interval_steps(
    phases: tuple[Phase, ...], durations, duration: float, partitions: int
) -> np.ndarray:
    """(partitions,) every interval's length for these phase durations, s."""
    n = phase_intervals(phases, duration, partitions)
    return np.repeat(np.asarray(durations, float) / n, n)


def check_free_phases(problem: Problem, transcription: str) -> None:
    """Refuse what free durations cannot carry: keyframes inside the motion, paths in time,
    the thesis's finite differences (one step only)."""
    if not any(ph.free for ph in problem.phases):
        return
    if transcription == "thesis_fd":
        raise ValueError("free phase durations need trapezoidal or hermite_simpson")
    inner = [k for k in problem.keyframes if 1e-12 < k.t < problem.duration - 1e-12]
    if inner:
        raise ValueError(
            f"free phase durations move the mesh: keyframe '{inner[0].label}' at t = "
            f"{inner[0].t:g} s inside the motion cannot be kept; give poses at t = 0 and the end"
        )
    if "path" in problem.objective:
        raise ValueError(
            f"free phase durations move the mesh: objective '{problem.objective}' follows a "
            "path in time; use effort, power or force"
        )


def phase_timing(
    problem: Problem, tr: Transcription, lay: Layout, start: np.ndarray | None = None
) -> PhaseTiming | None:
    """The duration variables of the free phases (None without free phases).

    start: (nphase,) starting durations, s (a warm start's solved ones), else the phases'."""
    phases = problem.phases
    free = tuple(i for i, ph in enumerate(phases) if ph.free)
    if not free:
        return None
    n = phase_intervals(phases, problem.duration, lay.partitions)
    durations = ca.MX.sym("phase_duration", len(free))
    per_phase = []
    for i, ph in enumerate(phases):
        per_phase.append(durations[free.index(i)] if ph.free else ca.MX(ph.duration))
    steps = ca.vertcat(*[per_phase[i] / n[i] for i in range(len(phases)) for _ in range(n[i])])
    t_mat, w_mat = tr.step_matrices(lay.partitions)
    guess = np.array([ph.duration for ph in phases], float) if start is None else start
    return PhaseTiming(
        durations=durations,
        steps=steps,
        weights=ca.mtimes(ca.DM(w_mat), steps),
        times=ca.mtimes(ca.DM(t_mat), steps),
        fixed_total=float(sum(ph.duration for ph in phases if not ph.free)),
        lbx=np.array([phases[i].min_duration for i in free], float),
        ubx=np.array([phases[i].max_duration for i in free], float),
        x0=np.array([guess[i] for i in free], float),
    )
