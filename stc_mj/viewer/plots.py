"""Figures of a run folder from its files alone (no solve, no replay is re-run).

`plot_run` writes, into the run folder (or out_dir):
  trajectory.png  the plan's degrees of freedom in thesis units (x0, y0 in m; absolute angles
                  q1..q3 in deg) and its stiffness k1, k2 (N.m/rad) over time: the
                  transcription's interpolant (`playback.planned_pose`) with the stored mesh
                  points marked (filled: nodes; open: collocation midpoints), and, when the
                  folder has replay.npz, the MuJoCo replay dashed and the stiffness as replayed
                  (a diverged replay up to its divergence, marked there); the keyframes'
                  instants; the controls' bounds near the data, and the points where a control
                  sits on a bound ringed red with the verdict's line for it.
  path.png        only for a path objective: the target curve and the point following it,
                  planned and replayed, in the x-z plane.
  replay.png, stiffness.png, deviation.png
                  only with replay.npz: the validation's own figures
                  (`stc_mj.validation.plots.plot_validation`), redrawn from replay.npz and
                  validation.json rather than duplicated here.
Colours mean one thing in every figure (`colours`): the plan green, the replay magenta.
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
from ..validation.plots import ctrl_legend_labels, png_bytes, tight_layout
from ..validation.verdict import Thresholds
from . import colours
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
    ctrl_units: tuple[str, ...] = ()  # Model.ctrl_units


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
        run.solution.model.ctrl_units,
    )


def trajectory_figure(run: Run, stored: StoredValidation | None = None):
    """trajectory.png (see module docstring) as a matplotlib `Figure`; stored: the replay."""
    from matplotlib.figure import Figure  # not pyplot: the caller's backend and figures stay

    sol, traj = run.solution, run.solution.trajectory
    t = np.linspace(0.0, run.duration, 401)
    q, ctrl = planned_pose(sol, t)
    model = sol.model.mj
    coords = sol.model.coordinates
    plan, mesh = coords.from_qpos(q), coords.from_qpos(traj.qpos)
    nq, nu = plan.shape[1], ctrl.shape[1]
    sim = None if run.replay is None else coords.from_qpos(simulated_pose(run.replay, t))
    t_div = None if stored is None or not stored.replay.diverged else _divergence_time(stored)
    shown = np.ones(len(t), bool) if t_div is None else t <= t_div + 1e-12
    nodes = traj.is_node
    names = coords.names
    fig = Figure(figsize=(8, 1.7 * (nq + 1)))
    axes = fig.subplots(nq + 1, 1, sharex=True, squeeze=False)[:, 0]
    for k, ax in enumerate(axes[:nq]):
        ax.plot(t, plan[:, k], lw=2, color=colours.PLAN, label="optimised (interpolant)")
        ax.plot(traj.t[nodes], mesh[nodes, k], "o", ms=3.5, color=colours.PLAN, label="nodes")
        if not nodes.all():
            ax.plot(traj.t[~nodes], mesh[~nodes, k], "o", ms=3.5, mfc="none", color=colours.PLAN,
                    label="midpoints")  # fmt: skip
        if sim is not None:
            ax.plot(t[shown], sim[shown, k], "--", lw=1.5, color=colours.REPLAY,
                    label="MuJoCo replay")  # fmt: skip
            _keep_plan_readable(ax, plan[:, k], sim[shown, k])
        unit = "deg" if coords.is_angle[k] else "m"
        ax.set_ylabel(f"{names[k]} ({unit})")
        ax.grid(alpha=0.3)
    ax = axes[-1]
    lamp = controls_are_stiffness(model)
    labels = [f"k{j + 1}" for j in range(nu)] if lamp else list(actuator_names(model))
    units = [""] * nu if lamp else list(sol.model.ctrl_units)
    legend = ctrl_legend_labels(labels, units, lamp)
    for j in range(nu):
        colour = colours.control_colour(j)
        label = legend[j]
        ax.plot(t, ctrl[:, j], lw=2, color=colour, label=f"{label} optimised")
        ax.plot(traj.t[nodes], traj.ctrl[nodes, j], "o", ms=3.5, color=colour)
        if not nodes.all():
            ax.plot(traj.t[~nodes], traj.ctrl[~nodes, j], "o", ms=3.5, mfc="none", color=colour)
        if stored is not None:
            r = stored.replay
            ax.step(r.t[:-1], r.ctrl[:, j], where="post", lw=1, ls="--", color=colour,
                    label=f"{label} as replayed")  # fmt: skip
    _draw_ctrl_bounds(ax, sol, ctrl)
    _flag_on_bounds(ax, sol, labels)
    if lamp:
        ax.set_ylabel("stiffness (N.m/rad)")
    else:
        from ..validation.plots import ctrl_axis_label

        ax.set_ylabel(ctrl_axis_label(tuple(units)))
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    for a in axes:
        _mark_keyframes(a, sol.problem, label=a is axes[0])
        if t_div is not None:
            _mark_divergence(a, t_div, label=a is axes[0])
    if ax.get_legend_handles_labels()[0]:  # a model without actuators has no control lines
        ax.legend(fontsize=7, loc="best")
    axes[0].legend(fontsize=7, loc="best")
    p, o = sol.problem, sol.options
    verdict = "not validated" if stored is None else f"verdict {stored.verdict}"
    axes[0].set_title(
        f"{p.name}: {sol.status}, {verdict}; {o.transcription}, {o.partitions} partitions, "
        f"{o.backend}"
    )
    tight_layout(fig)
    return fig


def _divergence_time(stored: StoredValidation) -> float | None:
    from ..validation.replay import divergence_time

    return divergence_time(stored.replay.divergence)


def _keep_plan_readable(ax, plan: np.ndarray, sim: np.ndarray) -> None:
    """A replay far off the plan (a tumbling or diverging one) would squash the plan to a flat
    line: the axes then span the plan and one span beyond it each way, and say the replay
    leaves them."""
    lo, hi = float(np.min(plan)), float(np.max(plan))
    span = max(hi - lo, 1e-3 * max(abs(lo), abs(hi), 1.0))
    finite = sim[np.isfinite(sim)]
    if finite.size and (finite.min() < lo - 2 * span or finite.max() > hi + 2 * span):
        ax.set_ylim(lo - span, hi + span)
        ax.annotate("replay leaves the axes", (0.01, 0.04), xycoords="axes fraction",
                    fontsize=7, color=colours.REPLAY)  # fmt: skip


def _mark_divergence(ax, t_div: float, *, label: bool) -> None:
    ax.axvline(t_div, color=colours.DIVERGED, lw=1, ls="--")
    if not label:
        return
    ax.annotate(f"replay diverged at {t_div:.4g} s", (t_div, 0.95),
                xycoords=("data", "axes fraction"), ha="right", va="top", fontsize=7,
                color=colours.DIVERGED)  # fmt: skip


def _mark_keyframes(ax, problem, *, label: bool) -> None:
    """The keyframes' instants, dash-dotted (pose keyframes) or dotted (velocity keyframes);
    on the top axes with their labels. The start and end poses are the plot's own ends."""
    for k in problem.keyframes:
        ax.axvline(k.t, color=colours.KEYFRAME, lw=1, ls="-." if k.order == 0 else ":")
        if label:
            what = k.label or ("pose" if k.order == 0 else "velocity")
            ax.annotate(f" keyframe {what}", (k.t, 0.03), xycoords=("data", "axes fraction"),
                        ha="left", va="bottom", fontsize=6.5, color=colours.KEYFRAME)  # fmt: skip


def _flag_on_bounds(ax, sol, labels: list[str]) -> None:
    """The points where a control sits on a bound, ringed red, and a line per control on a bound
    at more than a few points (the verdict's lines, with the plot's labels k1, k2, ...)."""
    from ..nlp.resolution import FEW_POINTS, controls_on_bounds, describe_bounds, on_bound_points

    names = sol.model.actuator_names
    on = controls_on_bounds(sol)
    lines = describe_bounds(
        {label: on[name] for name, label in zip(names, labels, strict=True) if name in on},
        min_points=FEW_POINTS + 1,
    )
    if not lines:
        return
    tr = sol.trajectory
    at_lo, at_hi = on_bound_points(sol)
    for j, name in enumerate(names):
        d = on.get(name)
        if d is None:
            continue
        at = np.zeros(len(tr.t), bool)
        if d["upper_points"] > FEW_POINTS:
            at |= at_hi[:, j]
        if not d["spring"] and d["lower_points"] > FEW_POINTS:
            at |= at_lo[:, j]
        if at.any():  # a spring switched off (on its lower bound 0) is not ringed
            ax.plot(tr.t[at], tr.ctrl[at, j], "o", ms=7, mfc="none", mec=colours.DIVERGED, mew=1)
    ax.set_title("\n".join(lines), fontsize=7, color=colours.DIVERGED, loc="left")


PATH_OBJECTIVES = ("base_path", "com_path", "site_path")


def path_figure(run: Run):
    """path.png: a path objective's target curve (dashed; its Bezier control points as squares)
    and the point that follows it, as planned and as MuJoCo replayed it, in the world x-z plane
    (m), as a matplotlib `Figure`; None when the objective has no path term."""
    from matplotlib.figure import Figure

    from ..objectives import objective_terms, path_targets, site_path_targets

    sol, p = run.solution, run.solution.problem
    terms = [name for _, name in objective_terms(p.objective) if name in PATH_OBJECTIVES]
    if not terms:
        return None
    name = terms[0]
    kin = sol.model.kinematics
    t = np.linspace(0.0, run.duration, 401)
    if name == "site_path":
        target = site_path_targets(p, kin, t)[:, [0, 2]]
        what = f"{p.path_point}"
    else:
        target = path_targets(p, t)
        what = "base point" if name == "base_path" else "centre of mass"

    def tracked(qpos: np.ndarray) -> np.ndarray:
        if name == "base_path":
            return np.asarray(qpos[:, :2], float)
        f = kin.centre_of_mass if name == "com_path" else kin.point(str(p.path_point))[0]
        pts = np.array([np.asarray(f(q)).ravel() for q in qpos])
        return pts[:, [0, 2]]

    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.subplots()
    ax.plot(
        target[:, 0], target[:, 1], "--", lw=1.5, color=colours.TARGET, label=f"target ({name})"
    )
    if name != "site_path" or not p.path_samples:
        c = np.array([target[0], *((b[0], b[-1]) for b in p.bezier), target[-1]])
        ax.plot(
            c[:, 0],
            c[:, 1],
            "s:",
            ms=4,
            lw=0.8,
            color=colours.TARGET,
            label="Bezier control points",
        )
    ax.plot(
        *tracked(planned_pose(sol, t)[0]).T, lw=2, color=colours.PLAN, label=f"{what}, optimised"
    )
    if run.replay is not None:
        ax.plot(*tracked(simulated_pose(run.replay, t)).T, "--", lw=1.5, color=colours.REPLAY,
                label=f"{what}, MuJoCo replay")  # fmt: skip
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    verdict = f"verdict {run.verdict}" if run.verdict else "not validated"
    ax.set_title(f"{p.name}: the {what} and its target path; {verdict}", fontsize=9)
    tight_layout(fig)
    return fig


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
        colour = colours.control_colour(j)
        for b in (lo[j], hi[j]):
            if np.isfinite(b) and near_lo <= b <= near_hi:
                ax.axhline(b, ls=":", lw=1, color=colour, label=None if labelled else "bounds")
                labelled = True


def run_figures(run: Run | str | Path, stored: StoredValidation | None = None) -> dict:
    """Every figure of a run folder (see module docstring) as matplotlib `Figure`s by file
    name: trajectory.png, path.png for a path objective, the validation's with a replay.
    run: a run folder's path (its stored validation is read) or a loaded `Run`."""
    if not isinstance(run, Run):
        run = load_run(run)
        stored = stored_validation(run)
    figures = {"trajectory.png": trajectory_figure(run, stored)}
    if (path := path_figure(run)) is not None:
        figures["path.png"] = path
    if stored is not None:
        from ..validation.plots import validation_figures

        figures |= validation_figures(stored)
    return figures


def plot_run(run_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the run folder's figures (see module docstring); returns the paths written."""
    run = load_run(run_dir)
    out = Path(out_dir) if out_dir is not None else run.run_dir
    out.mkdir(parents=True, exist_ok=True)
    stored = stored_validation(run)
    figures = run_figures(run, stored)
    written = []
    for name, fig in figures.items():
        atomic_write(out / name, png_bytes(fig))
        written.append(out / name)
    return written
