"""The reproduction report of a sweep: results.csv, report.md and figures like the thesis's.

Figures: x0, y0, q1..q3 over time for the a/b/c meshes of one example (thesis Figs 5.27-5.41),
ours solid and the thesis's published table dashed; the three objectives for one pose and mesh
(Figs 5.57-5.61); solve time against partitions, ours beside the thesis's (Fig. 5.62).
"""

from __future__ import annotations

import csv
import io
import math
import platform
from pathlib import Path

import numpy as np

FIELDS = [
    "name",
    "objective",
    "mode",
    "partitions",
    "status",
    "iterations",
    "objective_value",
    "objective_node_sum",
    "solve_s",
    "verdict",
    "max_base_dev_m",
    "max_angle_dev_deg",
    "interval_base_m",
    "interval_angle_deg",
    "amplification",
    "feedback",
    "max_stiffness",
    "unpowered_exists",
    "thesis_status",
    "thesis_objective",
    "thesis_cpu_s",
    "thesis_iterations",
    "thesis_verdict",
    "thesis_base_dev_m",
    "thesis_angle_dev_deg",
    "transcription",
    "backend",
    "wall_s",
    "error",
    "example",
    "thesis_max_omega_h",
    "thesis_residual",
    "thesis_max_stiffness",
    "run_dir",
]
COORDS = ("x0 (m)", "y0 (m)", "q1 (deg)", "q2 (deg)", "q3 (deg)")


def _fmt(x, spec=".4g") -> str:
    if x is None or x == "":
        return ""
    if isinstance(x, float):
        return "inf" if math.isinf(x) else ("n/a" if math.isnan(x) else format(x, spec))
    return str(x)


def write_csv(rows: list[dict], path: Path) -> None:
    """Write rows as results.csv at path: the FIELDS columns, floats to 4 significant digits."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k, "")) for k in FIELDS})
    path.write_text(buf.getvalue())


def _families(rows):
    fam: dict[str, dict[str, dict]] = {}
    for r in rows:
        if r.get("status") in (None, "error") or r["name"] != r["example"]:
            continue
        fam.setdefault(r["example"][:4], {})[r["example"][4]] = r
    return fam


def _plot_paths(ax_list, t, s, style, label, color):
    for k, ax in enumerate(ax_list):
        ax.plot(t, s[:, k], style, color=color, label=label, lw=1.5)


def figures(rows: list[dict], out: Path) -> list[str]:
    """Write the PNGs into out/figures; return their paths relative to out."""
    from matplotlib.figure import Figure  # not pyplot: the caller's backend and figures stay

    from ..runs import load_run as read_run
    from ..units import qpos_to_thesis
    from .tables import read_table, table_names

    (out / "figures").mkdir(exist_ok=True)
    written = []
    colors = {"a": "tab:blue", "b": "tab:orange", "c": "tab:green"}
    for fam, members in sorted(_families(rows).items()):
        fig = Figure(figsize=(8, 10))
        axes = fig.subplots(5, 1, sharex=True)
        for letter, r in sorted(members.items()):
            tr = read_run(r["run_dir"]).trajectory
            n = tr.is_node
            _plot_paths(
                axes,
                tr.t[n],
                qpos_to_thesis(tr.qpos[n]),
                "-",
                f"{r['name']} (ours)",
                colors[letter],
            )
            if r["example"] in table_names():
                tab = read_table(r["example"])
                _plot_paths(
                    axes, tab[:, 0], tab[:, 1:6], "--", f"{r['name']} (thesis)", colors[letter]
                )
        for ax, c in zip(axes, COORDS, strict=True):
            ax.set_ylabel(c)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7, ncol=2)
        axes[0].set_title(f"{fam}: ours (solid) and the thesis's tables (dashed)")
        axes[-1].set_xlabel("t (s)")
        fig.tight_layout()
        name = f"figures/{fam}_meshes.png"
        fig.savefig(out / name, dpi=90)
        written.append(name)

    by_name = {r["name"]: r for r in rows if r.get("status") not in (None, "error")}
    for pose in "123":
        for letter in "cba":
            names = [f"{o}{pose}{letter}" for o in ("MPA", "MTB", "MTC")]
            present = [n for n in names if n in by_name]
            if len(present) >= 2:
                fig = Figure(figsize=(8, 10))
                axes = fig.subplots(5, 1, sharex=True)
                for n, color in zip(present, ("tab:blue", "tab:red", "tab:purple"), strict=False):
                    tr = read_run(by_name[n]["run_dir"]).trajectory
                    m = tr.is_node
                    _plot_paths(
                        axes,
                        tr.t[m],
                        qpos_to_thesis(tr.qpos[m]),
                        "-",
                        f"{n} ({by_name[n]['objective']})",
                        color,
                    )
                for ax, c in zip(axes, COORDS, strict=True):
                    ax.set_ylabel(c)
                    ax.grid(alpha=0.3)
                axes[0].legend(fontsize=7)
                axes[0].set_title(f"pose {pose}, mesh {letter}: the three objectives (ours)")
                axes[-1].set_xlabel("t (s)")
                fig.tight_layout()
                name = f"figures/pose{pose}{letter}_objectives.png"
                fig.savefig(out / name, dpi=90)
                written.append(name)
                break

    scaling = sorted(
        (r["partitions"], r["solve_s"])
        for r in rows
        if r["example"].startswith("MPA1") and r.get("status") not in (None, "error")
    )
    if len(scaling) >= 2:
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
        fig.tight_layout()
        fig.savefig(out / "figures/time_vs_partitions.png", dpi=90)
        written.append("figures/time_vs_partitions.png")
    return written


def growth_exponent(rows: list[dict]) -> float:
    """Slope of log(solve_s) against log(partitions) over the solved MPA1 rows (nan if < 2)."""
    pts = [
        (r["partitions"], r["solve_s"])
        for r in rows
        if r["example"].startswith("MPA1") and r.get("status") not in (None, "error")
    ]
    pts = [(n, s) for n, s in pts if isinstance(s, float) and s > 0]
    if len(pts) < 2:
        return math.nan
    n, s = np.log(np.array(pts)).T
    return float(np.polyfit(n, s, 1)[0])


def markdown(
    rows: list[dict],
    *,
    mode: str,
    wall_s: float,
    workers: str,
    command: str,
    figure_paths: list[str],
) -> str:
    """report.md's text: a summary of the sweep's rows, its results table and its figures."""
    main = [r for r in rows if r["name"] == r["example"]]
    ok = [r for r in main if r.get("status") == "converged"]
    real = [r for r in main if r.get("verdict") == "realisable"]
    thesis_rows = [r for r in main if r.get("thesis_verdict")]
    thesis_real = [r for r in thesis_rows if r["thesis_verdict"] == "realisable"]
    lines = [
        f"# Reproduction of the thesis's examples ({mode} mode)",
        "",
        f"Command: `{command}`  ",
        f"Machine: {platform.machine()}, {workers}; Python {platform.python_version()}  ",
        f"Wall time of the sweep: {wall_s:.1f} s for {len(rows)} solves "
        f"({len(main)} examples{', plus mesh-scaling runs' if len(rows) > len(main) else ''}).",
        "",
        "## Summary",
        "",
        f"- Ours: {len(ok)}/{len(main)} converged, {len(real)}/{len(main)} judged realisable "
        "by MuJoCo's open-loop replay (1 cm / 1 deg over the flight and per interval).",
        f"- The thesis's published tables: {len(thesis_real)}/{len(thesis_rows)} realisable "
        "under the same replay (velocities from the thesis's own finite differences).",
    ]
    errs = [r for r in rows if r.get("status") == "error"]
    if errs:
        lines.append(
            f"- {len(errs)} runs raised errors: "
            + "; ".join(f"{r['name']}: {r['error']}" for r in errs)
        )
    lines += [
        "",
        "## Results",
        "",
        "| example | N | status | iter | objective (integral) | node sum | solve s | "
        "verdict | base dev m | angle dev deg | thesis status | thesis objective | "
        "thesis CPU s | thesis iter | thesis table verdict |",
        "|" + "---|" * 15,
    ]
    for r in rows:
        lines.append(
            "| "
            + " | ".join(
                _fmt(r.get(k, ""))
                for k in (
                    "name",
                    "partitions",
                    "status",
                    "iterations",
                    "objective_value",
                    "objective_node_sum",
                    "solve_s",
                    "verdict",
                    "max_base_dev_m",
                    "max_angle_dev_deg",
                    "thesis_status",
                    "thesis_objective",
                    "thesis_cpu_s",
                    "thesis_iterations",
                    "thesis_verdict",
                )
            )
            + " |"
        )
    lines += ["", "## Where we differ from the thesis, and why", ""]
    lines += _differences(main, mode)
    exponent = growth_exponent(rows)
    if math.isfinite(exponent):
        from .examples import thesis_example

        a, c = thesis_example("MPA1a"), thesis_example("MPA1c")
        thesis_exp = math.log(c.thesis_cpu_s / a.thesis_cpu_s) / math.log(
            c.partitions / a.partitions
        )
        lines += [
            "",
            f"Solve time of MPA1 grows as N^{exponent:.2f} over the meshes solved here "
            f"(fit of log time on log N); the thesis's grew from {a.thesis_cpu_s} s "
            f"({a.partitions}) to {c.thesis_cpu_s} s ({c.partitions}), N^{thesis_exp:.2f}.",
        ]
    lines += ["", "## Figures", ""] + [f"![{p}]({p})" for p in figure_paths]
    return "\n".join(lines) + "\n"


def _free_flight_rise_and_curve_peak() -> tuple[float, float]:
    """g T^2 / 8 for the examples' duration, and the default Bezier curve's highest point (m)."""
    from ..objectives import path_targets
    from .examples import get_example

    p = get_example("MTB1a").problem
    g = 9.81
    peak = float(path_targets(p, np.linspace(0, p.duration, 401))[:, 1].max())
    return g * p.duration**2 / 8, peak


def _differences(rows: list[dict], mode: str) -> list[str]:
    out = []
    power = [r for r in rows if r["objective"] == "power" and r.get("status") != "error"]
    if power:
        ours = [r["objective_value"] for r in power]
        theirs = [r["thesis_objective"] for r in power]
        out.append(
            f"- **Power (MPA)**: our optima are {min(ours):.2g}-{max(ours):.2g} W^2 s against the "
            f"thesis's {min(theirs):.2g}-{max(theirs):.2g}. An unpowered flight (power 0) "
            f"exists between the poses in {sum(bool(r.get('unpowered_exists')) for r in power)}"
            f"/{len(power)} examples, so 0 bounds the objective from below and the thesis's "
            "values are local minima. "
            + (
                "Our default mode bounds the stiffness by what the mesh resolves (ours stay "
                f"below {max(r['max_stiffness'] for r in power):.3g} N.m/rad), so the optimiser "
                "finds the near-unpowered flight; the thesis's tables reach "
                f"{max(r.get('thesis_max_stiffness', 0) for r in power):.3g} N.m/rad."
                if mode == "default"
                else f"In thesis mode the optimiser locks joints with springs up to "
                f"{max(r['max_stiffness'] for r in power):.3g} N.m/rad, as the thesis's tables do."
            )
        )
    paths = [
        r
        for r in rows
        if r["objective"] != "power"
        and r.get("status") != "error"
        and r.get("objective_node_sum")
        and r.get("thesis_objective")
        and math.isfinite(r["thesis_objective"])
    ]
    if paths:
        ratio = np.array([r["objective_node_sum"] / r["thesis_objective"] for r in paths])
        rise, peak = _free_flight_rise_and_curve_peak()
        real = sum(r.get("verdict") == "realisable" for r in paths)
        text = (
            f"- **Paths (MTB, MTC)**: our objective is a time integral (m^2 s); summed over the "
            f"nodes like the thesis's values it is {ratio.min():.2g}-{ratio.max():.3g} times the "
            f"thesis's. In free flight the centre of mass follows a parabola rising {rise:.2f} m "
            f"above its end points, while the Bezier curve peaks at {peak:.2f} m, and only the "
            "figure's configuration can move the base relative to it: a motion that obeys "
            "Newton's laws cannot follow the curve closely. "
        )
        if real >= len(paths) / 2:
            text += (
                f"{real}/{len(paths)} of these solutions are realisable, so their large "
                "values are the physics, not the solver."
            )
        else:
            text += (
                f"Only {real}/{len(paths)} of these solutions are realisable: the small "
                "values come from motions the mesh cannot represent (unresolved springs "
                "let the discrete motion leave the parabola between points)."
            )
        out.append(text)
    bad = [r for r in rows if r.get("thesis_verdict")]
    if bad:
        dev = [r["thesis_base_dev_m"] for r in bad if math.isfinite(r["thesis_base_dev_m"])]
        wh = [r["thesis_max_omega_h"] for r in bad]
        res = [r["thesis_residual"] for r in bad]
        real = sum(r["thesis_verdict"] == "realisable" for r in bad)
        out.append(
            f"- **The thesis's tables**: {real}/{len(bad)} realisable. Replayed open-loop they "
            f"leave their own path by {min(dev):.2g}-{max(dev):.3g} m (base point); their "
            f"springs reach omega*h of {min(wh):.2g}-{max(wh):.3g} (the mesh resolves < 1), and "
            f"under their own finite differences the equations of motion miss by "
            f"{min(res):.2g}-{max(res):.3g} N.m, mostly on the unactuated base: their centre of "
            "mass does not fall freely."
        )
    notreal = [r for r in rows if r.get("verdict") not in ("realisable", "", None)]
    if notreal:
        out.append(
            "- **Ours not realisable**: "
            + "; ".join(
                f"{r['name']} ({r['verdict']}, {_fmt(r['max_base_dev_m'], '.2g')} m / "
                f"{_fmt(r['max_angle_dev_deg'], '.2g')} deg, amplification "
                f"{_fmt(r['amplification'], '.2g')}x"
                + (
                    "; realisable with LQR feedback"
                    if r.get("feedback") == "tracked"
                    else "; not even with feedback"
                    if r.get("feedback") == "lost"
                    else ""
                )
                + ")"
                for r in notreal
            )
            + "."
        )
    infeasible = [r for r in rows if r["thesis_status"] == "infeasible"]
    for r in infeasible:
        out.append(
            f"- **{r['name']}**: the thesis reported it infeasible; ours is "
            f"{r.get('status')} ({r.get('verdict') or 'no verdict'})."
        )
    sub = [r for r in rows if r["thesis_status"] == "suboptimal"]
    for r in sub:
        out.append(
            f"- **{r['name']}**: the thesis stopped early (suboptimal); ours is "
            f"{r.get('status')} after {r.get('iterations')} iterations."
        )
    return out
