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
import hashlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .problem import Problem
from .transcription import Points
from .units import Coordinates, coordinates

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

    def node_table(self, coords: Coordinates) -> np.ndarray:
        """(nodes, 1 + nq + nu): t, the coordinates (m, deg; the lamp's: x0, y0, absolute
        angles), controls, at the nodes."""
        n = self.is_node
        return np.column_stack([self.t[n], coords.from_qpos(self.qpos[n]), self.ctrl[n]])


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
    objective_node_sum: float = float("nan")  # integrands summed over nodes (thesis-comparable)
    nlp: dict | None = None  # IPOPT's x, lam_x, lam_g: warm starts on the same mesh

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
            "objective_node_sum": self.objective_node_sum,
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
    from .model import actuator_names, load_model

    m = load_model(sol.problem.model_path)
    coords = coordinates(m)
    tab = sol.trajectory.node_table(coords)
    header = ["t_s"] + [
        f"{c}_deg" if a else f"{c}_m" for c, a in zip(coords.names, coords.is_angle, strict=True)
    ]
    if coords.kind == "thesis":  # the lamp's controls are its springs' stiffnesses
        header += [f"k{j + 1}_Nm_per_rad" for j in range(m.nu)]
    else:
        header += [f"ctrl_{name}" for name in actuator_names(m)]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(header)
    for row in tab:
        w.writerow([f"{x:.10g}" for x in row])
    return out.getvalue()


def default_mode(directory: bool = False) -> int:
    """The permissions a plain open() or mkdir() would give under the current umask
    (tempfile's mkstemp/mkdtemp use owner-only 0600/0700, which would hide results)."""
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if directory else 0o666) & ~umask


def atomic_write(path: Path, data: bytes) -> None:
    """Write bytes to path via a temporary file in the same folder, renamed when complete."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, default_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
    tmp = Path(tempfile.mkdtemp(prefix=f".{run_dir.name}.incomplete-", dir=run_dir.parent))
    try:
        os.chmod(tmp, default_mode(directory=True))  # mkdtemp's 0700 would hide the result
        tr = sol.trajectory
        arrays = {k: getattr(tr, k) for k in ARRAYS}
        arrays.update({f"nlp_{k}": v for k, v in (sol.nlp or {}).items()})
        np.savez(tmp / "solution.npz", **arrays)
        digest = hashlib.sha256((tmp / "solution.npz").read_bytes()).hexdigest()
        summary = sol.summary() | (summary_extra or {}) | {"solution_sha256": digest}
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
    """Refuse a folder that holds a result (unless overwrite) or that cannot be written."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise FileExistsError(f"output path {run_dir} exists and is not a folder")
    if run_dir.is_dir() and any(run_dir.iterdir()) and not overwrite:
        raise FileExistsError(
            f"output folder {run_dir} already holds a result; pass --overwrite to replace it"
        )
    for ancestor in run_dir.parents:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise PermissionError(
                    f"output folder {run_dir} cannot be written: {ancestor} is a file, not a folder"
                )
            break
    try:
        run_dir.parent.mkdir(parents=True, exist_ok=True)
        probe = Path(tempfile.mkdtemp(prefix=f".{run_dir.name}.probe-", dir=run_dir.parent))
        probe.rmdir()
    except OSError as exc:
        raise PermissionError(
            f"output folder {run_dir} cannot be written: {exc.strerror or exc}"
        ) from None


def _damaged(path: Path, why: str) -> ValueError:
    return ValueError(f"{path} is damaged or not a run file ({why})")


def read_run(run_dir: str | Path) -> Solution:
    """Load a run folder written by write_run (no pickle); refuse a damaged or changed one."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder not found: {run_dir}")
    spath, npath = run_dir / "summary.json", run_dir / "solution.npz"
    for f in (spath, npath):
        if not f.is_file():
            raise FileNotFoundError(f"{run_dir} is not a complete run folder: {f.name} missing")
    try:
        summary = json.loads(spath.read_text())
        problem = Problem.from_dict(summary["problem"])
        fields = {
            k: summary[k]
            for k in (
                "status",
                "ipopt_status",
                "message",
                "iterations",
                "objective",
                "max_constraint_violation",
                "worst_constraint",
                "max_dynamics_residual",
                "solve_seconds",
            )
        }
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise _damaged(spath, f"not JSON: {exc}") from None
    except KeyError as exc:
        raise _damaged(spath, f"no field {exc}") from None
    except (TypeError, ValueError) as exc:
        raise _damaged(spath, str(exc)) from None
    data = npath.read_bytes()
    digest = summary.get("solution_sha256")
    if digest is not None and hashlib.sha256(data).hexdigest() != digest:
        raise _damaged(npath, "its checksum differs from summary.json's: changed after writing")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            missing = [k for k in ARRAYS if k not in z.files]
            if missing:
                raise _damaged(npath, f"arrays {missing} missing")
            tr = Trajectory(**{k: z[k] for k in ARRAYS})
            nlp = {k[4:]: z[k] for k in z.files if k.startswith("nlp_")} or None
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise _damaged(npath, f"unreadable: {exc}") from None
    n, nq, nu = tr.t.size, len(problem.initial_qpos), len(problem.ctrl_lower)
    shapes = {
        "qpos": (n, nq),
        "qvel": (n, nq),
        "qacc": (n, nq),
        "ctrl": (n, nu),
        "is_node": (n,),
        "dynamics_enforced": (n,),
    }
    for k, shape in shapes.items():
        if getattr(tr, k).shape != shape:
            raise _damaged(npath, f"{k} has shape {getattr(tr, k).shape}, expected {shape}")
    for k in ("t", "qpos", "qvel", "qacc", "ctrl"):
        if not np.isfinite(getattr(tr, k)).all():
            raise _damaged(npath, f"{k} holds NaN or inf")
    return Solution(
        problem=problem,
        status=fields["status"],
        ipopt_status=fields["ipopt_status"],
        message=fields["message"],
        iterations=int(fields["iterations"]),
        objective=float(fields["objective"]),
        max_constraint_violation=float(fields["max_constraint_violation"]),
        worst_constraint=fields["worst_constraint"],
        max_dynamics_residual=float(fields["max_dynamics_residual"]),
        solve_seconds=float(fields["solve_seconds"]),
        trajectory=tr,
        objective_node_sum=float(summary.get("objective_node_sum", float("nan"))),
        nlp=nlp,
    )
