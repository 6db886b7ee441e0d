"""The solver's answer as a frozen record (`Solution`, with its `Trajectory`).

Run folders on disk (solution.npz, summary.json, table.csv, model.mjb, model.xml) are written and
read by `runs.py`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .model import Model
from .options import SolveOptions
from .outcome import Status
from .phases import Phase, boundaries, phase_nodes, with_durations
from .problem import Problem
from .transcription import Layout, Points, get_transcription
from .units import Coordinates, amount

ARRAYS = ("t", "qpos", "qvel", "qacc", "ctrl", "is_node", "dynamics_enforced")
FORMAT_VERSION = 2  # 2: options apart from the problem, model.mjb and model.xml in the folder


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Values at every mesh point, rows in time order; MuJoCo units."""

    t: np.ndarray  # (n,) s
    qpos: np.ndarray  # (n, nq)
    qvel: np.ndarray  # (n, nv)
    qacc: np.ndarray  # (n, nv)
    ctrl: np.ndarray  # (n, nu)
    is_node: np.ndarray  # (n,) bool
    dynamics_enforced: np.ndarray  # (n,) bool
    contact_force: np.ndarray | None = None  # (n, nsite, 3) N, world axes; 0 in flight
    # landings with an impact (nlp/impact.py; None without): the point index of every impact
    # node (qvel and qacc there are the post-impact values), the pre-impact velocity and
    # acceleration there (nimpact, nv), and the floor's impulse on every site (nimpact,
    # nsite, 3) N.s, world axes
    impact_index: np.ndarray | None = None
    qvel_pre_impact: np.ndarray | None = None
    qacc_pre_impact: np.ndarray | None = None
    impulse: np.ndarray | None = None

    def points(self) -> Points:
        """Column-per-point view, as the transcriptions use (with the pre-impact values that the
        interval ending at an impact integrates)."""
        if self.impact_index is None:
            return Points(self.qpos.T, self.qvel.T, self.qacc.T, self.ctrl.T)
        assert self.qvel_pre_impact is not None and self.qacc_pre_impact is not None
        return Points(
            self.qpos.T,
            self.qvel.T,
            self.qacc.T,
            self.ctrl.T,
            pre_at=tuple(int(k) for k in self.impact_index),
            pre_v=self.qvel_pre_impact.T,
            pre_a=self.qacc_pre_impact.T,
        )

    def qvel_before(self) -> np.ndarray:
        """(n, nv) qvel with the pre-impact velocity at every impact node: the velocity each
        point has coming from the past (the flight's end at a landing)."""
        if self.impact_index is None:
            return self.qvel
        out = self.qvel.copy()
        out[self.impact_index] = self.qvel_pre_impact
        return out

    def contact_force_at(self, times: np.ndarray) -> np.ndarray:
        """contact_force (N, world axes) at other times (s), linear between the points,
        (len(times), nsite, 3); requires contact_force."""
        assert self.contact_force is not None
        f = self.contact_force.reshape(self.t.size, -1)
        out = np.column_stack([np.interp(times, self.t, f[:, k]) for k in range(f.shape[1])])
        return out.reshape(len(times), *self.contact_force.shape[1:])

    def node_table(self, coords: Coordinates) -> np.ndarray:
        """(nodes, 1 + nq + nu): t, the coordinates (m, deg; the lamp's: x0, y0, absolute
        angles), controls, at the nodes."""
        n = self.is_node
        return np.column_stack([self.t[n], coords.from_qpos(self.qpos[n]), self.ctrl[n]])

    def __repr__(self) -> str:
        return (
            f"Trajectory({self.t.size} points, {int(self.is_node.sum())} nodes, "
            f"t {self.t[0]:g}..{self.t[-1]:g} s, nq={self.qpos.shape[1]}, "
            f"nu={self.ctrl.shape[1]})"
        )


@dataclass(frozen=True, eq=False)
class Solution:
    """Outcome of one solve, like SciPy's OptimizeResult: only CONVERGED is a success.

    max_constraint_violation is in the worst constraint's own units (N.m, m, rad, ...);
    max_dynamics_residual in N or N.m (largest |qfrc_inverse - qfrc_actuator|);
    objective_node_sum: the objective's integrand summed over the nodes (thesis-comparable);
    nlp: IPOPT's x, lam_x, lam_g (warm starts on the same mesh).
    """

    problem: Problem
    options: SolveOptions
    status: Status
    ipopt_status: str
    message: str
    iterations: int
    objective: float
    max_constraint_violation: float
    worst_constraint: str
    max_dynamics_residual: float
    solve_seconds: float
    trajectory: Trajectory
    objective_node_sum: float = float("nan")
    objective_regulariser: float = 0.0  # added to the objective for the solve, reported apart
    ctrl_rate_weight: float = 0.0  # the control-rate weight the solve used, s^-1 (nlp/needed.py)
    nlp: dict[str, np.ndarray] | None = None
    # IPOPT's own record per iteration (0 = the start): HISTORY_COLUMNS -> (iterations + 1,)
    ipopt_history: dict[str, np.ndarray] | None = None
    worst_constraint_unit: str = ""  # the worst constraint's unit ('' where it has none)
    started_utc: str = ""  # when the solve began, ISO 8601 UTC ('' for a table's solution)

    @property
    def violation_text(self) -> str:
        """'1.72e-07 N (dynamics[rootz] at t=0.475s)': the largest violation in its unit, an
        angle also in degrees (poses are given in degrees)."""
        text = amount(self.max_constraint_violation, self.worst_constraint_unit)
        return f"{text} ({self.worst_constraint})"

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", Status(self.status))

    @property
    def model(self) -> Model:
        """The model the problem was solved for."""
        return self.problem.model

    @property
    def free_durations(self) -> bool:
        """Some phase's duration was the optimiser's to choose (the mesh steps differ)."""
        return any(ph.free for ph in self.problem.phases)

    @property
    def layout(self) -> Layout:
        """The mesh the solution lives on: uniform, or with free phase durations the solved
        interval lengths (from the trajectory's node times)."""
        tr = get_transcription(self.options.transcription)
        p = self.problem
        if not self.free_durations:
            return tr.layout(p.duration, self.options.partitions)
        nodes = self.trajectory.t[self.trajectory.is_node]
        steps = np.diff(nodes)
        steps *= p.duration / steps.sum()  # the node times' rounding, ~1e-16 relative
        return tr.layout(p.duration, self.options.partitions, steps)

    @property
    def phases(self) -> tuple[Phase, ...]:
        """The contact phases with their durations as solved (the problem's own when none is
        free), s."""
        p = self.problem
        if not self.free_durations:
            return p.phases
        nodes = self.trajectory.t[self.trajectory.is_node]
        idx = phase_nodes(p.phases, p.duration, self.options.partitions)
        return with_durations(p.phases, np.diff(nodes[idx]))

    @property
    def h(self) -> float:
        """The mesh step, s; with free phase durations the smallest (the strictest for the
        judge's one-step limits and its physics step)."""
        if self.free_durations:
            return float(self.layout.step_lengths.min())
        return self.problem.duration / self.options.partitions

    @property
    def success(self) -> bool:
        """True when the status is CONVERGED."""
        return self.status is Status.CONVERGED

    def __repr__(self) -> str:
        return (
            f"Solution({self.problem.name!r}: {self.status.value}, {self.iterations} iterations, "
            f"objective {self.objective:.6g}, max violation {self.max_constraint_violation:.3g} "
            f"({self.worst_constraint}), {self.options.transcription} N={self.options.partitions}"
            f", {self.solve_seconds:.2f} s)"
        )

    def summary(self) -> dict[str, Any]:
        """The JSON record of summary.json (without the run folder's checksums)."""
        tr, p = self.trajectory, self.problem
        return {
            "format_version": FORMAT_VERSION,
            "example": self.problem.name,
            "transcription": self.options.transcription,
            "partitions": self.options.partitions,
            "backend": self.options.backend,
            "mode": self.problem.mode,
            "status": self.status.value,
            "ipopt_status": self.ipopt_status,
            "message": self.message,
            "iterations": self.iterations,
            "objective": self.objective,
            "objective_node_sum": self.objective_node_sum,
            "objective_regulariser": self.objective_regulariser,
            "ctrl_rate_weight": self.ctrl_rate_weight,
            "max_constraint_violation": self.max_constraint_violation,
            "worst_constraint": self.worst_constraint,
            "worst_constraint_unit": self.worst_constraint_unit,
            "max_dynamics_residual": self.max_dynamics_residual,
            "solve_seconds": self.solve_seconds,
            "started_utc": self.started_utc,
            "points": int(tr.t.size),
            "dynamics_points": _describe_points(tr),
            "contact_sites": [] if p.contact is None else list(p.contact.sites),
            "phases": phase_table(self.phases),
            "impacts": self.impact_table(),
            "problem": self.problem.to_dict(),
            "options": self.options.to_dict(),
        }

    def impact_table(self) -> list[dict[str, Any]]:
        """Every landing with an impact as summary.json lists it: t (s), and per contact site
        the floor's impulse (N.s, world axes x, y, z; 0 where the site is off the floor)."""
        tr, p = self.trajectory, self.problem
        if tr.impact_index is None or tr.impulse is None or p.contact is None:
            return []
        return [
            {
                "t_s": float(tr.t[k]),
                "impulse_Ns": {
                    s: [float(x) for x in imp[j]] for j, s in enumerate(p.contact.sites)
                },
            }
            for k, imp in zip(tr.impact_index, tr.impulse, strict=True)
        ]


def phase_table(phases: tuple[Phase, ...]) -> list[dict[str, Any]]:
    """The contact phases as summary.json lists them: kind, sites, start and end (s), and for
    a free phase the range it could take."""
    b = boundaries(phases)
    out: list[dict[str, Any]] = []
    for i, ph in enumerate(phases):
        row: dict[str, Any] = {
            "kind": ph.kind,
            "sites": list(ph.sites),
            "start_s": float(b[i]),
            "end_s": float(b[i + 1]),
        }
        if ph.free:
            row |= {
                "free": True,
                "min_duration_s": ph.min_duration,
                "max_duration_s": ph.max_duration,
            }
        out.append(row)
    return out


def _describe_points(tr: Trajectory) -> str:
    nodes, dyn = tr.is_node, tr.dynamics_enforced
    if np.all(dyn):
        return "all points" + ("" if np.all(nodes) else " (nodes and interval midpoints)")
    idx = np.flatnonzero(dyn)
    if np.all(nodes) and idx.size == tr.t.size - 2 and idx[0] == 1:
        return "interior nodes (not the first and last)"
    return "indices " + ",".join(map(str, idx))
