"""The sweep report's figures, like the thesis's, as PNGs in the report's figures/ folder.

x0, y0, q1..q3 over time for the a/b/c meshes of one example (thesis Figs 5.27-5.41), ours solid
and the thesis's published table dashed; the three objectives for one pose and mesh
(Figs 5.57-5.61); solve time against partitions, ours beside the thesis's (Fig. 5.62).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COORDS = ("x0 (m)", "y0 (m)", "q1 (deg)", "q2 (deg)", "q3 (deg)")
# Neither the plan's green nor the replay's magenta (viewer/colours.py), nor the red that marks
# a divergence: these lines are meshes and objectives.
MESH_COLORS = {"a": "#1f77b4", "b": "#ff7f0e", "c": "#8c564b"}
OBJECTIVE_COLORS = ("#1f77b4", "#8c564b", "#17becf")
DPI = 90


def _solved(row: dict) -> bool:
    return row.get("status") not in (None, "error")


def _families(rows):
    fam: dict[str, dict[str, dict]] = {}
    for r in rows:
        if not _solved(r) or r["name"] != r["example"]:
            continue
        fam.setdefault(r["example"][:4], {})[r["example"][4]] = r
    return fam


def _plot_paths(ax_list, t, s, style, label, color):
    for k, ax in enumerate(ax_list):
        ax.plot(t, s[:, k], style, color=color, label=label, lw=1.5)


def _plot_run(axes, run_dir, label, color) -> None:
    """The run folder's nodes in thesis coordinates, solid."""
    from ..runs import load_run as read_run
    from ..units import qpos_to_thesis

    tr = read_run(run_dir).trajectory
    n = tr.is_node
    _plot_paths(axes, tr.t[n], qpos_to_thesis(tr.qpos[n]), "-", label, color)


def _coordinate_axes():
    """A figure of five stacked axes sharing time, one per thesis coordinate."""
    from matplotlib.figure import Figure  # not pyplot: the caller's backend and figures stay

    fig = Figure(figsize=(8, 10))
    return fig, fig.subplots(5, 1, sharex=True)


def _save_coordinates(fig, axes, title: str, legend: dict, out: Path, name: str) -> str:
    """Label the coordinate axes, title the figure and write it as out/name; returns name."""
    for ax, c in zip(axes, COORDS, strict=True):
        ax.set_ylabel(c)
        ax.grid(alpha=0.3)
    axes[0].legend(**legend)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t (s)")
    _save(fig, out / name)
    return name


def _mesh_figure(fam: str, members: dict[str, dict], out: Path) -> str:
    """One example's a/b/c meshes, ours solid and the thesis's tables dashed."""
    from .tables import read_table, table_names

    fig, axes = _coordinate_axes()
    for letter, r in sorted(members.items()):
        _plot_run(axes, r["run_dir"], f"{r['name']} (ours)", MESH_COLORS[letter])
        if r["example"] in table_names():
            tab = read_table(r["example"])
            _plot_paths(
                axes, tab[:, 0], tab[:, 1:6], "--", f"{r['name']} (thesis)", MESH_COLORS[letter]
            )
    title = f"{fam}: ours (solid) and the thesis's tables (dashed)"
    return _save_coordinates(
        fig, axes, title, {"fontsize": 7, "ncol": 2}, out, f"figures/{fam}_meshes.png"
    )


def _objective_figure(pose: str, letter: str, present: list[str], by_name, out: Path) -> str:
    """The objectives' solutions for one pose and mesh (ours)."""
    fig, axes = _coordinate_axes()
    for n, color in zip(present, OBJECTIVE_COLORS, strict=False):
        r = by_name[n]
        _plot_run(axes, r["run_dir"], f"{n} ({r['objective']})", color)
    title = f"pose {pose}, mesh {letter}: the three objectives (ours)"
    return _save_coordinates(
        fig, axes, title, {"fontsize": 7}, out, f"figures/pose{pose}{letter}_objectives.png"
    )


def _objective_figures(rows: list[dict], out: Path) -> list[str]:
    """Per pose, the finest mesh solved for at least two of the three objectives."""
    by_name = {r["name"]: r for r in rows if _solved(r)}
    written = []
    for pose in "123":
        for letter in "cba":
            names = [f"{o}{pose}{letter}" for o in ("MPA", "MTB", "MTC")]
            present = [n for n in names if n in by_name]
            if len(present) >= 2:
                written.append(_objective_figure(pose, letter, present, by_name, out))
                break
    return written


def _scaling_figure(rows: list[dict], out: Path) -> list[str]:
    """MPA1's solve time against partitions, ours and the thesis's (none below two meshes)."""
    scaling = sorted(
        (r["partitions"], r["solve_s"])
        for r in rows
        if r["example"].startswith("MPA1") and _solved(r)
    )
    if len(scaling) < 2:
        return []
    from matplotlib.figure import Figure

    from .examples import thesis_example

    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    n, s = np.array(scaling).T
    ax.loglog(n, s, "o-", label="ours (solve + nothing else)")
    thesis = [
        (thesis_example(f"MPA1{c}").partitions, thesis_example(f"MPA1{c}").thesis_cpu_s)
        for c in "abc"
    ]
    tn, ts = np.array(thesis).T
    ax.loglog(tn, ts, "s--", label="thesis (2004 hardware)")
    ax.set_xlabel("partitions")
    ax.set_ylabel("solve time (s)")
    ax.set_title("MPA1: solve time against partitions")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    _save(fig, out / "figures/time_vs_partitions.png")
    return ["figures/time_vs_partitions.png"]


def _save(fig, path: Path) -> None:
    """Lay the figure out and write it as PNG; an interrupt meanwhile waits for the drawing
    (validation.plots.png_bytes)."""
    from ..validation.plots import png_bytes, tight_layout

    tight_layout(fig)
    path.write_bytes(png_bytes(fig, DPI))


def figures(rows: list[dict], out: Path) -> list[str]:
    """Write the PNGs into out/figures; return their paths relative to out."""
    (out / "figures").mkdir(exist_ok=True)
    written = [_mesh_figure(f, m, out) for f, m in sorted(_families(rows).items())]
    written += _objective_figures(rows, out)
    written += _scaling_figure(rows, out)
    return written
