"""Figures of a run folder from its files alone (no solve, no replay is re-run).

`plot_run` writes, into the run folder (or out_dir):
  trajectory.png  the plan's degrees of freedom in thesis units (x0, y0 in m; absolute angles
                  q1..q3 in deg) and its stiffness k1, k2 (N.m/rad) over time: the
                  transcription's interpolant (`playback.planned_pose`) with the stored mesh
                  points marked (filled: nodes; open: collocation midpoints), and, when the
                  folder has replay.npz, the MuJoCo replay dashed and the stiffness as replayed.
  replay.png, stiffness.png, deviation.png
                  only with replay.npz: the validation's own figures
                  (`stc_mj.validation.plots.plot_validation`), redrawn from replay.npz and
                  validation.json rather than duplicated here.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model import actuator_names, controls_are_stiffness
from ..runs import atomic_write
from ..validation.verdict import Thresholds
from .playback import Run, load_run, planned_pose, simulated_pose

if TYPE_CHECKING:
    from ..units import Coordinates


@dataclass(frozen=True, eq=False)
class StoredReplay:
    """replay.npz's arrays that the validation figures use; thesis units (m, deg)."""

    t: np.ndarray  # (n,) s
    planned: np.ndarray  # (n, nq)
    simulated: np.ndarray  # (n, nq)
    ctrl: np.ndarray  # (n - 1, nu) control held over each physics step
    divergence: str = ""  # validation.json's: why and when the replay diverged ("" if not)

    @property
    def diverged(self) -> bool:
        """The replay diverged (validation.json says so)."""
        return bool(self.divergence)

    @property
    def deviation(self) -> np.ndarray:
        """(n, nq) simulated - planned, in the same units."""
        return self.simulated - self.planned


@dataclass(frozen=True)
class StoredResolution:
    """The part of a `Resolution` that the validation figures read: the actuators' names."""

    actuator_names: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class StoredValidation:
    """The part of a `Validation` that `plot_validation` reads, rebuilt from a run folder."""

    verdict: str
    thresholds: Thresholds
    replay: StoredReplay
    resolution: StoredResolution
    coordinates: Coordinates | None = None  # of replay.npz's columns
    stiffness_controls: bool = True  # model.controls_are_stiffness


def stored_validation(run: Run) -> StoredValidation | None:
    """From replay.npz and validation.json (verdict 'unknown' without it); None: no replay."""
    path = run.run_dir / "replay.npz"
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in ("t", "planned", "simulated", "ctrl") if k not in z.files]
        if missing:
            raise ValueError(f"{path} lacks arrays {missing}")
        arrays = z["t"], z["planned"], z["simulated"], z["ctrl"]
    report = run.run_dir / "validation.json"
    info = json.loads(report.read_text()) if report.is_file() else {}
    replay = StoredReplay(*arrays, divergence=str(info.get("divergence") or ""))
    model = copy.copy(run.solution.model.mj)
    names = tuple(info.get("max_omega_h") or ())
    if len(names) != replay.ctrl.shape[1]:
        names = actuator_names(model)
    thresholds = Thresholds(**info["thresholds"]) if "thresholds" in info else Thresholds()
    return StoredValidation(
        run.verdict or "unknown",  # validation.json's, read once by load_run
        thresholds,
        replay,
        StoredResolution(names),
        run.solution.model.coordinates,
        controls_are_stiffness(model),
    )


def _png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def trajectory_figure(run: Run, stored: StoredValidation | None = None) -> bytes:
    """trajectory.png (see module docstring) as PNG bytes; stored: its replayed stiffness."""
    from matplotlib.figure import Figure  # not pyplot: the caller's backend and figures stay

    sol, traj = run.solution, run.solution.trajectory
    t = np.linspace(0.0, run.duration, 401)
    q, ctrl = planned_pose(sol, t)
    model = sol.model.mj
    coords = sol.model.coordinates
    plan, mesh = coords.from_qpos(q), coords.from_qpos(traj.qpos)
    nq, nu = plan.shape[1], ctrl.shape[1]
    sim = None if run.replay is None else coords.from_qpos(simulated_pose(run.replay, t))
    nodes = traj.is_node
    names = coords.names
    fig = Figure(figsize=(8, 1.7 * (nq + 1)))
    axes = fig.subplots(nq + 1, 1, sharex=True, squeeze=False)[:, 0]
    for k, ax in enumerate(axes[:nq]):
        ax.plot(t, plan[:, k], lw=2, label="optimised (interpolant)")
        ax.plot(traj.t[nodes], mesh[nodes, k], "o", ms=3.5, color="C0", label="nodes")
        if not nodes.all():
            ax.plot(traj.t[~nodes], mesh[~nodes, k], "o", ms=3.5, mfc="none", color="C0",
                    label="midpoints")  # fmt: skip
        if sim is not None:
            ax.plot(t, sim[:, k], "--", lw=1.5, color="C1", label="MuJoCo replay")
        unit = "deg" if coords.is_angle[k] else "m"
        ax.set_ylabel(f"{names[k]} ({unit})")
        ax.grid(alpha=0.3)
    ax = axes[-1]
    lamp = controls_are_stiffness(model)
    labels = [f"k{j + 1}" for j in range(nu)] if lamp else list(actuator_names(model))
    for j in range(nu):
        (line,) = ax.plot(t, ctrl[:, j], lw=2, label=f"{labels[j]} optimised")
        ax.plot(traj.t[nodes], traj.ctrl[nodes, j], "o", ms=3.5, color=line.get_color())
        if not nodes.all():
            ax.plot(traj.t[~nodes], traj.ctrl[~nodes, j], "o", ms=3.5, mfc="none",
                    color=line.get_color())  # fmt: skip
        if stored is not None:
            r = stored.replay
            ax.step(r.t[:-1], r.ctrl[:, j], where="post", lw=1, ls="--", color=line.get_color(),
                    label=f"{labels[j]} as replayed")  # fmt: skip
    _draw_ctrl_bounds(ax, sol, ctrl)
    ax.set_ylabel("stiffness (N.m/rad)" if lamp else "ctrl")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # a model without actuators has no control lines
        ax.legend(fontsize=7, loc="best")
    axes[0].legend(fontsize=7, loc="best")
    p, o = sol.problem, sol.options
    verdict = "not validated" if stored is None else f"verdict {stored.verdict}"
    axes[0].set_title(
        f"{p.name}: {sol.status}, {verdict}; {o.transcription}, {o.partitions} partitions, "
        f"{o.backend}"
    )
    fig.tight_layout()
    png = _png(fig)
    return png


def _draw_ctrl_bounds(ax, sol, ctrl: np.ndarray) -> None:
    """The controls' bounds as the solve had them (the resolution bound included), dotted in
    each control's colour, where they lie near the data (within its span of it): a control on
    a bound shows as a line on a line; bounds far from the data would flatten the plot."""
    from ..nlp.resolution import resolved_ctrl_upper

    if ctrl.size == 0:  # no actuators: nothing to bound
        return
    lo = np.asarray(sol.problem.ctrl_lower, float)
    hi = np.asarray(resolved_ctrl_upper(sol.problem, sol.options.partitions), float)
    span = max(float(np.ptp(ctrl)), 1e-12)
    near_lo, near_hi = float(ctrl.min()) - span, float(ctrl.max()) + span
    labelled = False
    for j in range(ctrl.shape[1]):
        colour = f"C{j}"
        for b in (lo[j], hi[j]):
            if np.isfinite(b) and near_lo <= b <= near_hi:
                ax.axhline(b, ls=":", lw=1, color=colour, label=None if labelled else "bounds")
                labelled = True


def plot_run(run_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the run folder's figures (see module docstring); returns the paths written."""
    run = load_run(run_dir)
    out = Path(out_dir) if out_dir is not None else run.run_dir
    out.mkdir(parents=True, exist_ok=True)
    stored = stored_validation(run)
    figures = {"trajectory.png": trajectory_figure(run, stored)}
    if stored is not None:
        from ..validation.plots import plot_validation

        figures |= plot_validation(stored)
    written = []
    for name, png in figures.items():
        atomic_write(out / name, png)
        written.append(out / name)
    return written
