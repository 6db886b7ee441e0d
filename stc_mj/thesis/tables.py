"""The thesis's published solutions (packaged copies of its result tables) as Solutions.

Each table gives t, x0, y0 (m), q1..q3 (absolute, deg) and k1, k2 (N.m/rad) at the nodes. The
trajectory is built as the thesis's own scheme reads it (`thesis_fd`): velocities and
accelerations from its central differences, stiffness as given and linear between nodes. A cell
missing in the source (MPA3c, k2 at t = 0.625 s) is filled by linear interpolation of its
neighbours, and the message says so.
"""

from __future__ import annotations

import csv
from importlib import resources

import mujoco
import numpy as np

from ..dynamics.inverse import residuals
from ..outcome import Status
from ..solution import Solution, Trajectory
from ..transcription import get_transcription
from ..transcription.thesis_fd import points_from_positions
from ..units import thesis_to_qpos
from .examples import get_example, thesis_example


def table_names() -> list[str]:
    """Names of the examples whose solution table the thesis published."""
    folder = resources.files("stc_mj") / "data" / "thesis" / "tables"
    return sorted(p.name.removesuffix(".csv") for p in folder.iterdir() if p.name.endswith(".csv"))


def read_table(name: str) -> np.ndarray:
    """(nodes, 8): t, x0, y0, q1, q2, q3, k1, k2 as published (NaN where missing)."""
    if name not in table_names():
        thesis_example(name)  # an unknown name gets the list of examples
        raise ValueError(
            f"the thesis published no table for {name}; tables: {', '.join(table_names())}"
        )
    text = (resources.files("stc_mj") / "data" / "thesis" / "tables" / f"{name}.csv").read_text()
    rows = list(csv.reader(text.splitlines()))[1:]
    return np.array([[float(x) if x.strip().lower() != "nan" else np.nan for x in r] for r in rows])


def table_solution(name: str) -> Solution:
    """The thesis's published solution of example `name` as a Solution (thesis mode,
    thesis_fd); its status is the thesis's, its residual computed here with MuJoCo."""
    ex = thesis_example(name)
    tab = read_table(name)
    notes = []
    k = tab[:, 6:8]
    for j in range(2):
        bad = np.isnan(k[:, j])
        if bad.any():
            k[bad, j] = np.interp(tab[bad, 0], tab[~bad, 0], k[~bad, j])
            notes.append(
                f"k{j + 1} missing in the source at t = "
                f"{', '.join(f'{t:g}' for t in tab[bad, 0])} s, interpolated"
            )
    scenario = get_example(name, mode="thesis", transcription="thesis_fd")
    problem, options = scenario.problem, scenario.options
    if len(tab) != options.partitions + 1:
        raise ValueError(f"table {name} has {len(tab)} rows, expected {options.partitions + 1}")
    tr = get_transcription("thesis_fd")
    lay = tr.layout(problem.duration, options.partitions)
    qpos = thesis_to_qpos(tab[:, 1:6])
    pts = points_from_positions(lay, qpos.T, k.T)
    traj = Trajectory(
        t=tab[:, 0].copy(),
        qpos=qpos,
        qvel=pts.v.T,
        qacc=pts.a.T,
        ctrl=k.copy(),
        is_node=lay.is_node.copy(),
        dynamics_enforced=lay.dynamics.copy(),
    )
    m = problem.model.mj
    z = np.hstack([traj.qpos, traj.qvel, traj.qacc, traj.ctrl])[lay.dynamics].T
    resid = float(np.abs(residuals(m, mujoco.MjData(m), z)).max())
    status = {"optimal": "converged", "suboptimal": "suboptimal"}.get(ex.thesis_status, "failed")
    message = (
        f"published by the thesis as {ex.thesis_status}; equation-of-motion residual of "
        f"the table under its own finite differences: {resid:.3g} N.m"
    )
    return Solution(
        problem=problem,
        options=options,
        status=Status(status),
        ipopt_status=f"thesis: {ex.thesis_status}",
        message="; ".join([message, *notes]),
        iterations=ex.thesis_iterations,
        objective=ex.thesis_objective,
        max_constraint_violation=resid,
        worst_constraint="dynamics (computed here)",
        max_dynamics_residual=resid,
        solve_seconds=ex.thesis_cpu_s,
        trajectory=traj,
    )
