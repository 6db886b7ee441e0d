"""The reproduction report of a sweep: results.csv, report.md and figures like the thesis's.

The figures (the meshes of each example, the objectives of each pose, solve time against
partitions) are drawn by `figures.py`; `figures` is re-exported here.
"""

from __future__ import annotations

import csv
import io
import math
import platform
from pathlib import Path

import numpy as np

from .figures import figures as figures  # re-exported: the report's figures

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
    "unpowered_objective",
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
    "refine_partitions",
    "refine_schedule_rms",
    "refine_schedule_max",
    "refine_position_m",
    "refine_angle_deg",
    "mesh_converged",
]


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


RESULT_COLUMNS = (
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
    lines = _heading(rows, main, mode=mode, wall_s=wall_s, workers=workers, command=command)
    lines += _summary(rows, main)
    lines += _results_table(rows)
    lines += ["", "## Where we differ from the thesis, and why", ""]
    lines += _differences(main, mode)
    lines += _growth(rows)
    lines += _mesh_convergence(rows)
    lines += ["", "## Figures", ""] + [f"![{p}]({p})" for p in figure_paths]
    return "\n".join(lines) + "\n"


def _heading(rows, main, *, mode: str, wall_s: float, workers: str, command: str) -> list[str]:
    """The title, the command, the machine and the sweep's wall time."""
    return [
        f"# Reproduction of the thesis's examples ({mode} mode)",
        "",
        f"Command: `{command}`  ",
        f"Machine: {platform.machine()}, {workers}; Python {platform.python_version()}  ",
        f"Wall time of the sweep: {wall_s:.1f} s for {len(rows)} solves "
        f"({len(main)} examples{', plus mesh-scaling runs' if len(rows) > len(main) else ''}).",
    ]


def _summary(rows: list[dict], main: list[dict]) -> list[str]:
    """Converged and realisable counts, ours and the thesis's tables; the runs that raised."""
    ok = [r for r in main if r.get("status") == "converged"]
    real = [r for r in main if r.get("verdict") == "realisable"]
    thesis_rows = [r for r in main if r.get("thesis_verdict")]
    thesis_real = [r for r in thesis_rows if r["thesis_verdict"] == "realisable"]
    lines = [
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
    return lines


def _results_table(rows: list[dict]) -> list[str]:
    """The results section: one table row per run, the RESULT_COLUMNS formatted by _fmt."""
    lines = [
        "",
        "## Results",
        "",
        "| example | N | status | iter | objective (integral) | node sum | solve s | "
        "verdict | base dev m | angle dev deg | thesis status | thesis objective | "
        "thesis CPU s | thesis iter | thesis table verdict |",
        "|" + "---|" * 15,
    ]
    links = [_run_link(r) for r in rows]
    for r, link in zip(rows, links, strict=True):
        cells = [link] + [_fmt(r.get(k, "")) for k in RESULT_COLUMNS[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    if any("report.html" in link for link in links):
        lines += ["", "Each example links to its run's report.html (verdict, figures, animation)."]
    return lines


def _run_link(row: dict) -> str:
    """The row's name linking to its run's report.html (relative to the sweep folder), or to
    its run folder when it has no page; the bare name for a run without a folder."""
    name = _fmt(row.get("name", ""))
    if not row.get("run_dir"):
        return name
    folder = Path(row["run_dir"])
    target = f"{folder.name}/report.html" if (folder / "report.html").is_file() else folder.name
    return f"[{name}]({target})"


def _mesh_convergence(rows: list[dict]) -> list[str]:
    """The mesh-convergence section (sweep --refine-check): per example, how much the schedule
    and the motion move when the mesh is doubled; none when the check was not run."""
    checked = [r for r in rows if r.get("refine_partitions") not in (None, "")]
    if not checked:
        return []
    from ..validation.refine import CONVERGED_MAX, CONVERGED_RMS

    ok = sum(r.get("mesh_converged") is True for r in checked)
    lines = [
        "",
        "## Mesh convergence (`--refine-check`)",
        "",
        f"Each example solved again at twice its partitions, warm-started; the schedule's change "
        f"over the coarse points relative to its range (mesh-converged: RMS <= "
        f"{100 * CONVERGED_RMS:g}% and max <= {100 * CONVERGED_MAX:g}%), and the motion's "
        f"largest change. {ok}/{len(checked)} mesh-converged.",
        "",
        "| example | N -> 2N | schedule RMS | schedule max | position m | angle deg | converged |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in checked:
        pct = [
            "n/a" if not isinstance(r.get(k), float) else f"{100 * r[k]:.3g}%"
            for k in ("refine_schedule_rms", "refine_schedule_max")
        ]
        lines.append(
            f"| {r['name']} | {r.get('partitions')} -> {r['refine_partitions']} | {pct[0]} | "
            f"{pct[1]} | {_fmt(r.get('refine_position_m'))} | "
            f"{_fmt(r.get('refine_angle_deg'))} | {'yes' if r.get('mesh_converged') else 'no'} |"
        )
    return lines


def _growth(rows: list[dict]) -> list[str]:
    """MPA1's solve-time growth with the mesh, ours beside the thesis's (none if not fitted)."""
    exponent = growth_exponent(rows)
    if not math.isfinite(exponent):
        return []
    from .examples import thesis_example

    a, c = thesis_example("MPA1a"), thesis_example("MPA1c")
    thesis_exp = math.log(c.thesis_cpu_s / a.thesis_cpu_s) / math.log(c.partitions / a.partitions)
    return [
        "",
        f"Solve time of MPA1 grows as N^{exponent:.2f} over the meshes solved here "
        f"(fit of log time on log N); the thesis's grew from {a.thesis_cpu_s} s "
        f"({a.partitions}) to {c.thesis_cpu_s} s ({c.partitions}), N^{thesis_exp:.2f}.",
    ]


def _free_flight_rise_and_curve_peak() -> tuple[float, float]:
    """g T^2 / 8 for the examples' duration, and the default Bezier curve's highest point (m)."""
    from ..objectives import path_targets
    from .examples import get_example

    p = get_example("MTB1a").problem
    g = 9.81
    peak = float(path_targets(p, np.linspace(0, p.duration, 401))[:, 1].max())
    return g * p.duration**2 / 8, peak


def _differences(rows: list[dict], mode: str) -> list[str]:
    """The differences section's bullets: power, paths, the thesis's tables, ours not
    realisable, and the examples the thesis reported infeasible or suboptimal."""
    out = [
        text
        for text in (
            _power_difference(rows, mode),
            _path_difference(rows),
            _path_springs(rows),
            _thesis_table_difference(rows),
            _not_realisable(rows),
        )
        if text
    ]
    return out + _thesis_status_notes(rows)


def _power_difference(rows: list[dict], mode: str) -> str:
    """Power (MPA): our optima against the thesis's, and the stiffness bound of the mode."""
    power = [r for r in rows if r["objective"] == "power" and r.get("status") != "error"]
    if not power:
        return ""
    ours = [r["objective_value"] for r in power]
    theirs = [r["thesis_objective"] for r in power]
    exact = sum(r["objective_value"] == 0 for r in power)
    if mode == "default" and exact:
        return (
            f"- **Power (MPA)**: in {exact}/{len(power)} examples our optimum is exactly 0 W^2 s: "
            "the unpowered flight (every spring 0) meets every constraint, and the solve returns "
            "it as the objective's lower bound (nlp/lower_bound.py), against the thesis's "
            f"{min(theirs):.2g}-{max(theirs):.2g}, local minima reached with springs up to "
            f"{max(r.get('thesis_max_stiffness', 0) for r in power):.3g} N.m/rad. Solved as "
            "stated instead, the interior point stops near that bound and its stiffness is "
            "barrier noise that differs at every mesh, which is what the thesis saw when its "
            "schedules differed widely between discretisations of one example."
        )
    return (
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


def _path_springs(rows: list[dict]) -> str:
    """Paths: how much the springs improve the objective over the unpowered flight (springs at
    0), measured per example: why schedules differ between meshes (the thesis's observation)."""
    gains = [
        (r["name"], (r["unpowered_objective"] - r["objective_value"]) / r["objective_value"])
        for r in rows
        if r["objective"] != "power"
        and r["name"] == r["example"]
        and r.get("status") == "converged"
        and isinstance(r.get("unpowered_objective"), float)
        and isinstance(r.get("objective_value"), float)
        and r["objective_value"] > 0
    ]
    if not gains:
        return ""
    values = np.array([g for _, g in gains])
    best = max(gains, key=lambda g: g[1])
    worse = [n for n, g in gains if g <= 0]
    zero = [r["name"] for r in rows if r["name"] in dict(gains) and r.get("max_stiffness") == 0]
    text = (
        f"- **Why the path examples' schedules depend on the mesh** (the thesis saw its "
        "schedules differ widely between discretisations of one example and could not say "
        "why): the springs barely change a path objective (in flight the centre of mass is "
        "ballistic whatever they do). Against the unpowered flight between the same poses "
        "(every spring 0, solved for the same objective), our springs improve it by a median "
        f"{100 * float(np.median(values)):.2g}% and at most {100 * best[1]:.2g}% ({best[0]})"
    )
    if zero:
        text += (
            f"; in {len(zero)} examples ({', '.join(zero)}) they are not needed at all within "
            "the solve's tolerance, and the default mode returns every spring exactly 0 there "
            "(nlp/needed.py)"
        )
    elif worse:
        text += f"; in {', '.join(worse)} the unpowered flight is as good or better"
    return text + (
        ". An objective that changes this little along the schedule does not decide it: "
        "solved as stated (`--lower-bound off`), the barrier's noise and the mesh do, and "
        "meshes of one example reach the same objective with different schedules. The "
        "default mode returns the springs a path does not need at exactly 0 and rounds the "
        "switches of the others with a small control-rate cost (`stc-mj solve "
        "--refine-check` measures the change for any run; the README's \"A schedule the "
        'problem decides" gives MTB1c and MTC1c at 64 and 128 partitions).'
    )


def _path_difference(rows: list[dict]) -> str:
    """Paths (MTB, MTC): our node sums against the thesis's values, and why they differ."""
    paths = [
        r
        for r in rows
        if r["objective"] != "power"
        and r.get("status") != "error"
        and r.get("objective_node_sum")
        and r.get("thesis_objective")
        and math.isfinite(r["thesis_objective"])
    ]
    if not paths:
        return ""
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
        return text + (
            f"{real}/{len(paths)} of these solutions are realisable, so their large "
            "values are the physics, not the solver."
        )
    return text + (
        f"Only {real}/{len(paths)} of these solutions are realisable: the small "
        "values come from motions the mesh cannot represent (unresolved springs "
        "let the discrete motion leave the parabola between points)."
    )


def _thesis_table_difference(rows: list[dict]) -> str:
    """The thesis's tables replayed: their deviation, springs and dynamics residual."""
    bad = [r for r in rows if r.get("thesis_verdict")]
    if not bad:
        return ""
    dev = [r["thesis_base_dev_m"] for r in bad if math.isfinite(r["thesis_base_dev_m"])]
    wh = [r["thesis_max_omega_h"] for r in bad]
    res = [r["thesis_residual"] for r in bad]
    real = sum(r["thesis_verdict"] == "realisable" for r in bad)
    return (
        f"- **The thesis's tables**: {real}/{len(bad)} realisable. Replayed open-loop they "
        f"leave their own path by {min(dev):.2g}-{max(dev):.3g} m (base point); their "
        f"springs reach omega*h of {min(wh):.2g}-{max(wh):.3g} (the mesh resolves < 1), and "
        f"under their own finite differences the equations of motion miss by "
        f"{min(res):.2g}-{max(res):.3g} N.m, mostly on the unactuated base: their centre of "
        "mass does not fall freely."
    )


def _not_realisable(rows: list[dict]) -> str:
    """Ours not realisable: each run's verdict, deviations, amplification and feedback."""
    notreal = [r for r in rows if r.get("verdict") not in ("realisable", "", None)]
    if not notreal:
        return ""
    return "- **Ours not realisable**: " + "; ".join(_not_realisable_run(r) for r in notreal) + "."


def _not_realisable_run(r: dict) -> str:
    if r.get("feedback") == "tracked":
        feedback = "; realisable with LQR feedback"
    elif r.get("feedback") == "lost":
        feedback = "; not even with feedback"
    else:
        feedback = ""
    return (
        f"{r['name']} ({r['verdict']}, {_fmt(r['max_base_dev_m'], '.2g')} m / "
        f"{_fmt(r['max_angle_dev_deg'], '.2g')} deg, amplification "
        f"{_fmt(r['amplification'], '.2g')}x" + feedback + ")"
    )


def _thesis_status_notes(rows: list[dict]) -> list[str]:
    """The examples the thesis reported infeasible, then those it stopped early."""
    out = [
        f"- **{r['name']}**: the thesis reported it infeasible; ours is "
        f"{r.get('status')} ({r.get('verdict') or 'no verdict'})."
        for r in rows
        if r["thesis_status"] == "infeasible"
    ]
    out += [
        f"- **{r['name']}**: the thesis stopped early (suboptimal); ours is "
        f"{r.get('status')} after {r.get('iterations')} iterations."
        for r in rows
        if r["thesis_status"] == "suboptimal"
    ]
    return out
