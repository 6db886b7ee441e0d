"""Figures of a validation: optimised vs simulated paths, stiffness, deviation (PNG bytes)."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..viewer.plots import StoredValidation
    from .verdict import Validation


def png_bytes(fig, dpi: int = 110) -> bytes:
    """A matplotlib Figure as PNG bytes (110 dpi: the figures' one resolution), drawn with
    SIGINT and SIGTERM held (`folders.signals_held`): an interrupt that lands inside
    matplotlib's drawing can come out as a ValueError ("Invalid affine transformation matrix",
    a sweep stopped by SIGINT while drawing its report, exit 2 instead of 130); held, it is
    raised as the interrupt it is once the figure is drawn."""
    from ..folders import signals_held

    buf = io.BytesIO()
    with signals_held():
        fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def tight_layout(fig) -> None:
    """fig.tight_layout() with SIGINT and SIGTERM held: it draws the text to measure it (see
    png_bytes)."""
    from ..folders import signals_held

    with signals_held():
        fig.tight_layout()


def plot_validation(v: Validation | StoredValidation) -> dict[str, bytes]:
    """replay.png, stiffness.png and deviation.png (contact_force.png for contact phases) of
    a validation, as PNG bytes by file name."""
    return {name: png_bytes(fig) for name, fig in validation_figures(v).items()}


def validation_figures(v: Validation | StoredValidation) -> dict:
    """The validation's figures (matplotlib `Figure`s, not drawn on any pyplot backend) by the
    file name `plot_validation` gives them."""
    from matplotlib.figure import Figure  # not pyplot: the caller's backend and figures stay

    from ..viewer import colours
    from .replay import divergence_time

    r = v.replay
    n = r.planned.shape[1]
    cs = v.coordinates
    if cs is None:  # the lamp's thesis coordinates
        names = ["x0", "y0"] + [f"q{i}" for i in range(1, n - 1)]
        is_angle, position = np.arange(n) >= 2, [0, 1]
    else:
        names, is_angle, position = list(cs.names), np.asarray(cs.is_angle), list(cs.position)
    where = "base point" if names[:2] == ["x0", "y0"] else "position"
    out = {}
    # A diverged replay is drawn up to the divergence and marked there: after MuJoCo's reset
    # its states are the reset's, not the motion's.
    t_div = divergence_time(r.divergence) if r.diverged else None
    shown = np.ones(len(r.t), bool) if t_div is None else r.t <= t_div + 1e-12

    def mark(ax) -> None:
        if t_div is not None:
            ax.axvline(t_div, color=colours.DIVERGED, lw=1, ls="--")
            ax.annotate(
                f"replay diverged at {t_div:.4g} s",
                (t_div, 0.95),
                xycoords=("data", "axes fraction"),
                ha="right",
                va="top",
                fontsize=7,
                color=colours.DIVERGED,
            )

    fig = Figure(figsize=(8, 1.8 * max(n, 2)))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    axes = axes[:, 0]  # one coordinate (a single pendulum) gives one Axes, not an array
    for k, ax in enumerate(axes):
        ax.plot(r.t, r.planned[:, k], label="optimised", lw=2, color=colours.PLAN)
        ax.plot(r.t[shown], r.simulated[shown, k], "--", label="MuJoCo replay", lw=1.5,
                color=colours.REPLAY)  # fmt: skip
        ax.set_ylabel(f"{names[k]} ({'deg' if is_angle[k] else 'm'})")
        ax.grid(alpha=0.3)
        mark(ax)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"optimised vs simulated - verdict: {v.verdict}")
    axes[-1].set_xlabel("t (s)")
    tight_layout(fig)
    out["replay.png"] = fig

    fig = Figure(figsize=(8, 3))
    ax = fig.subplots()
    tm = r.t[:-1] + np.diff(r.t) / 2
    lamp = v.stiffness_controls
    units = tuple(v.ctrl_units) or ("actuator input",) * r.ctrl.shape[1]
    actuators = v.resolution.actuator_names
    for j, label in enumerate(ctrl_legend_labels(actuators, units[: len(actuators)], lamp)):
        ax.plot(tm, r.ctrl[:, j], label=label, color=colours.control_colour(j))
    ax.set_xlabel("t (s)")
    if lamp:
        ax.set_ylabel("stiffness (N.m/rad)")
    else:
        ax.set_ylabel(ctrl_axis_label(units))
    ax.set_title(
        ("stiffness" if lamp else "control") + f" schedule as replayed - verdict: {v.verdict}"
    )
    if v.resolution.actuator_names:
        ax.legend()
    ax.grid(alpha=0.3)
    tight_layout(fig)
    out["stiffness.png"] = fig

    fig = Figure(figsize=(8, 4.5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    dev = r.deviation[shown]
    t = r.t[shown]
    base = np.linalg.norm(dev[:, position], axis=1) if position else np.zeros(len(t))
    # Norms are >= 0: a log axis, with exact zeros (the start) drawn at the axis' floor.
    th_m, th_deg = v.thresholds.max_base_deviation_m, v.thresholds.max_angle_deviation_deg
    a1.plot(t, np.maximum(base, th_m * 1e-9), label=where, color=colours.coordinate_colour(0))
    a1.axhline(th_m, color=colours.THRESHOLD, ls=":", label=f"threshold {th_m:g} m")
    a1.set_ylabel(f"{where.split()[0]} deviation (m)")
    for k in np.flatnonzero(is_angle):
        a2.plot(t, np.maximum(np.abs(dev[:, k]), th_deg * 1e-9), label=names[k],
                color=colours.coordinate_colour(int(k)))  # fmt: skip
    a2.axhline(th_deg, color=colours.THRESHOLD, ls=":", label=f"threshold {th_deg:g} deg")
    a2.set_ylabel("|angle deviation| (deg)")
    a2.set_xlabel("t (s)")
    a1.set_title(f"deviation from the plan - verdict: {v.verdict}")
    for a, th in ((a1, th_m), (a2, th_deg)):
        a.set_yscale("log")
        a.set_ylim(bottom=th * 1e-9)
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
        mark(a)
    tight_layout(fig)
    out["deviation.png"] = fig
    contact = getattr(v, "contact", None)
    if contact is not None:
        out["contact_force.png"] = contact_force_figure(contact, str(v.verdict))
    return out


def ctrl_axis_label(units: tuple[str, ...]) -> str:
    """The control axis' label: its unit when all controls share one."""
    if not units:
        return "ctrl (the model has no actuators)"
    return f"ctrl ({units[0]})" if len(set(units)) == 1 else "ctrl (see legend)"


def ctrl_legend_labels(names, units, stiffness: bool) -> list[str]:
    """The controls' legend labels: the names, with each unit in brackets when the controls'
    units differ (ctrl_axis_label then has none to give); stiffness schedules share N.m/rad."""
    mixed = not stiffness and len(set(units)) > 1
    return [f"{n} ({u})" if mixed else str(n) for n, u in zip(names, units, strict=True)]


def _impacts_off_scale(ax, impacts, t: np.ndarray, forces: list[np.ndarray], site: str) -> None:
    """With landing impacts, scale the axis to the forces outside the impacts' windows (an
    impulse drawn as a force is a spike of Lambda / dt, thousands of newtons, that would flatten
    the rest) and write each impact's impulses, plan and MuJoCo's (N.s, x and z), at it."""
    if not impacts:
        return
    outside = np.ones(len(t), bool)
    for imp in impacts:
        lo, hi = imp["window_s"]
        outside &= (t < lo) | (t > hi)
    values = np.concatenate([f[: len(t)][outside[: len(f)]][:, [0, 2]].ravel() for f in forces])
    values = values[np.isfinite(values)]
    if values.size:
        top, bottom = float(values.max()), float(values.min())
        pad = 0.15 * max(top - bottom, 1.0)
        ax.set_ylim(min(bottom, 0.0) - pad, top + 2 * pad)
    for imp in impacts:
        plan, got = imp["planned_Ns"][site], imp["replayed_Ns"][site]
        ax.axvline(imp["t_s"], color="0.5", lw=0.6, ls=":")
        ax.annotate(
            f"impact, off scale (x, z):\nplan ({plan[0]:.2f}, {plan[2]:.2f}) N.s\n"
            f"MuJoCo ({got[0]:.2f}, {got[2]:.2f}) N.s",
            (imp["t_s"], 0.6), xycoords=("data", "axes fraction"), fontsize=7, ha="right",
            va="center", xytext=(-4, 0), textcoords="offset points",
        )  # fmt: skip


def contact_force_figure(j, verdict: str):
    """Per contact site, the floor's force on it (N, world x and z) as planned and as MuJoCo's
    contact gave it in the stabilised replay (the mean over each physics step, its impulse /
    dt, when recorded); the plan's stances shaded."""
    from matplotlib.figure import Figure

    from ..viewer import colours

    ref, st = j.reference, j.stabilised
    sites = ref.sites
    if st.site_impulse is not None:  # MuJoCo's mean force over each physics step, as applied
        t_got, got, style = st.t[:-1], st.site_impulse / ref.timestep, "steps-post"
    else:
        t_got, got, style = st.t, st.site_force, "default"
    fig = Figure(figsize=(8, 2.4 * len(sites)))
    axes = fig.subplots(len(sites), 1, sharex=True, squeeze=False)[:, 0]
    for i, (ax, site) in enumerate(zip(axes, sites, strict=True)):
        planned_on = ref.contact_force[:, i, 2] > 0
        ax.fill_between(
            ref.t, 0, 1, where=planned_on, color="0.9", transform=ax.get_xaxis_transform()
        )
        ax.plot(ref.t, ref.contact_force[:, i, 2], lw=2, color=colours.PLAN, label="planned f_z")
        ax.plot(t_got, got[:, i, 2], lw=0.8, color=colours.REPLAY, label="MuJoCo f_z",
                drawstyle=style)  # fmt: skip
        ax.plot(ref.t, ref.contact_force[:, i, 0], "--", lw=1.5, color=colours.PLAN,
                label="planned f_x")  # fmt: skip
        ax.plot(t_got, got[:, i, 0], "--", lw=0.8, color=colours.REPLAY, label="MuJoCo f_x",
                drawstyle=style)  # fmt: skip
        _impacts_off_scale(ax, j.impacts, ref.t, [ref.contact_force[:, i], got[:, i]], site)
        ax.set_ylabel(f"{site} (N)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    axes[0].set_title(
        f"floor force per site, plan vs stabilised replay (contacts on) - verdict: {verdict}"
    )
    axes[-1].set_xlabel("t (s)")
    tight_layout(fig)
    return fig
