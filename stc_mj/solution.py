"""The solver's answer as a frozen record, and run folders on disk (plain .npz + JSON, atomic).

A run folder holds:
  solution.npz  t (n,), qpos (n, nq), qvel (n, nv), qacc (n, nv), ctrl (n, nu) at every mesh point
                (collocation midpoints included, in time order), is_node (n,) and
                dynamics_enforced (n,) booleans. MuJoCo order and units.
  summary.json  the problem, the outcome, and which points the dynamics are enforced at.
  table.csv     the thesis's table format at the nodes: t, x0, y0, q1..q3 (degrees), k1, k2.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .problem import Problem
from .transcription import Points
from .units import qpos_to_thesis, thesis_coords

STATUSES = ("converged", "suboptimal", "infeasible", "failed")
ARRAYS = ("t", "qpos", "qvel", "qacc", "ctrl", "is_node", "dynamics_enforced")
FORMAT_VERSION = 1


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

    def points(self) -> Points:
        """Column-per-point view, as the transcriptions use."""
        return Points(self.qpos.T, self.qvel.T, self.qacc.T, self.ctrl.T)

    def thesis_table(self) -> np.ndarray:
        """(nodes, 1 + nq + nu): t, x0, y0 (m), absolute angles (deg), controls, at the nodes."""
        n = self.is_node
        return np.column_stack([self.t[n], qpos_to_thesis(self.qpos[n]), self.ctrl[n]])


@dataclass(frozen=True, eq=False)
class Solution:
    """Outcome of one solve. status is one of STATUSES; only 'converged' is a success."""

    problem: Problem
    status: str
    ipopt_status: str
    message: str
    iterations: int
    objective: float
    max_constraint_violation: float  # in the worst constraint's own units (N.m, m, rad, ...)
    worst_constraint: str
    max_dynamics_residual: float  # N or N.m, largest |qfrc_inverse - qfrc_actuator|
    solve_seconds: float
    trajectory: Trajectory

    @property
    def success(self) -> bool:
        return self.status == "converged"

    def summary(self) -> dict:
        tr = self.trajectory
        return {
            "format_version": FORMAT_VERSION,
            "example": self.problem.name,
            "transcription": self.problem.transcription,
            "partitions": self.problem.partitions,
            "backend": self.problem.backend,
            "mode": self.problem.mode,
            "status": self.status,
            "ipopt_status": self.ipopt_status,
            "message": self.message,
            "iterations": self.iterations,
            "objective": self.objective,
            "max_constraint_violation": self.max_constraint_violation,
            "worst_constraint": self.worst_constraint,
            "max_dynamics_residual": self.max_dynamics_residual,
            "solve_seconds": self.solve_seconds,
            "points": int(tr.t.size),
            "dynamics_points": _describe_points(tr),
            "problem": self.problem.to_dict(),
        }


def _describe_points(tr: Trajectory) -> str:
    nodes, dyn = tr.is_node, tr.dynamics_enforced
    if np.all(dyn):
        return "all points" + ("" if np.all(nodes) else " (nodes and interval midpoints)")
    idx = np.flatnonzero(dyn)
    if np.all(nodes) and idx.size == tr.t.size - 2 and idx[0] == 1:
        return "interior nodes (not the first and last)"
    return "indices " + ",".join(map(str, idx))


def table_csv(sol: Solution) -> str:
    tab = sol.trajectory.thesis_table()
    nq, nu = sol.trajectory.qpos.shape[1], sol.trajectory.ctrl.shape[1]
    coords = thesis_coords(nq)
    header = ["t_s"] + [f"{c}_m" if c in ("x0", "y0") else f"{c}_deg" for c in coords]
    header += [f"k{j + 1}_Nm_per_rad" for j in range(nu)]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for row in tab:
        w.writerow([f"{x:.10g}" for x in row])
    return out.getvalue()


def write_run(
    sol: Solution,
    run_dir: str | Path,
    *,
    overwrite: bool = False,
    extra: Callable[[Path], object] | None = None,
    summary_extra: dict | None = None,
) -> Path:
    """Write a run folder atomically: into a temporary sibling, then renamed into place.

    extra(folder) may add files (e.g. the validation) before the rename; summary_extra adds keys
    to summary.json. An existing result is refused unless overwrite; with overwrite it is
    replaced only once the new folder is complete.
    """
    run_dir = Path(run_dir)
    check_writable(run_dir, overwrite=overwrite)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{run_dir.name}.incomplete-", dir=run_dir.parent))
    try:
        tr = sol.trajectory
        np.savez(tmp / "solution.npz", **{k: getattr(tr, k) for k in ARRAYS})
        summary = sol.summary() | (summary_extra or {})
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (tmp / "table.csv").write_text(table_csv(sol))
        if extra is not None:
            extra(tmp)
        replace_dir(tmp, run_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return run_dir


def replace_dir(new: Path, target: Path) -> None:
    """Move the complete folder `new` to `target`, replacing any old one last."""
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        target.rename(old)
        new.rename(target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        new.rename(target)


def check_writable(run_dir: Path, *, overwrite: bool) -> None:
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise FileExistsError(f"output path {run_dir} exists and is not a folder")
    if run_dir.is_dir() and any(run_dir.iterdir()) and not overwrite:
        raise FileExistsError(
            f"output folder {run_dir} already holds a result; pass --overwrite to replace it"
        )


def read_run(run_dir: str | Path) -> Solution:
    """Load a run folder written by write_run (no pickle)."""
    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    with np.load(run_dir / "solution.npz", allow_pickle=False) as z:
        missing = [k for k in ARRAYS if k not in z.files]
        if missing:
            raise ValueError(f"{run_dir / 'solution.npz'} lacks arrays {missing}")
        tr = Trajectory(**{k: z[k] for k in ARRAYS})
    return Solution(
        problem=Problem.from_dict(summary["problem"]),
        status=summary["status"],
        ipopt_status=summary["ipopt_status"],
        message=summary["message"],
        iterations=int(summary["iterations"]),
        objective=float(summary["objective"]),
        max_constraint_violation=float(summary["max_constraint_violation"]),
        worst_constraint=summary["worst_constraint"],
        max_dynamics_residual=float(summary["max_dynamics_residual"]),
        solve_seconds=float(summary["solve_seconds"]),
        trajectory=tr,
    )
