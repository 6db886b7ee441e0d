"""Issue 15's measures: is the schedule the problem's or the mesh's, and do iterations grow?

    .venv/bin/python bench/schedule.py [--repeats 3] [--out DIR] [--big]

Two formulations side by side, interleaved repeat by repeat in this one process:
- "now": the defaults (resolution bounds stated for the example's own mesh; the objective's
  exact lower bound looked for first where it applies);
- "before": the bounds rescaled to every mesh (resolution_step None) and the NLP as stated
  (lower_bound "off"), i.e. the formulation up to this change.
Measures: the schedule difference between 64 and 128 partitions (RMS over the 64-mesh points
and max, relative to the schedules' range) for MPA1c, MTB1c, MTC1c; the node/midpoint saw-tooth
of MPA1c at 32 partitions (largest jump between neighbouring points / range); MPA1c's objective
at 16..128 partitions; iterations and solve seconds of MPA1c and MTB1c at 16..256 (--big: 256;
without it 16..128) with the fitted growth exponent; MPA1c solve + validation. Medians and
min-max over the repeats for times. Writes schedule.json into --out.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from stc_mj import get_example, solve, validate
from stc_mj.options import Scenario
from stc_mj.validation.refine import schedule_difference

VARIANTS = {
    "now": {},
    "before": {"resolution_step": None, "lower_bound": "off"},
}


def scenario(name: str, n: int, variant: str) -> Scenario:
    """Example name at n partitions in the given formulation."""
    return get_example(name, partitions=n).replace(**VARIANTS[variant])


def sawtooth(sol) -> float:
    """Largest jump between neighbouring points over the schedule's range (0 for a constant)."""
    u = sol.trajectory.ctrl
    span = np.ptp(u, axis=0)
    jump = np.abs(np.diff(u, axis=0)).max(axis=0)
    return float(np.where(span > 0, jump / np.where(span > 0, span, 1), 0.0).max())


def slope(ns, ys) -> float:
    """Least-squares slope of log y against log n."""
    return float(np.polyfit(np.log(ns), np.log(ys), 1)[0])


def spread(xs) -> dict:
    """Median, min and max."""
    return {"median": statistics.median(xs), "min": min(xs), "max": max(xs)}


def main() -> None:
    """Run the measures and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="bench-out")
    ap.add_argument("--big", action="store_true", help="include 256 partitions")
    args = ap.parse_args()
    sizes = (16, 32, 64, 128, 256) if args.big else (16, 32, 64, 128)
    out: dict = {"sizes": sizes, "repeats": args.repeats}
    timing: dict = {}
    for rep in range(args.repeats):
        for name in ("MPA1c", "MTB1c"):
            for n in sizes:
                for variant in VARIANTS:  # interleaved: the two side by side in every repeat
                    start = time.perf_counter()
                    sol = solve(scenario(name, n, variant))
                    wall = time.perf_counter() - start
                    key = f"{variant} {name} N={n}"
                    timing.setdefault(key, []).append(
                        (wall, sol.iterations, sol.status.value, sol.objective)
                    )
        for variant in VARIANTS:
            start = time.perf_counter()
            validate(solve(scenario("MPA1c", 32, variant)))
            timing.setdefault(f"{variant} MPA1c solve+validate", []).append(
                (time.perf_counter() - start, 0, "", 0.0)
            )
        print(f"repeat {rep + 1}/{args.repeats} done", flush=True)
    rows = {}
    for key, runs in timing.items():
        rows[key] = {
            "wall_s": spread([r[0] for r in runs]),
            "iterations": spread([r[1] for r in runs]),
            "status": sorted({r[2] for r in runs}),
            "objective": runs[0][3],
        }
    out["timing"] = rows
    fits = {}
    for variant in VARIANTS:
        for name in ("MPA1c", "MTB1c"):
            t = [rows[f"{variant} {name} N={n}"]["wall_s"]["median"] for n in sizes]
            it = [rows[f"{variant} {name} N={n}"]["iterations"]["median"] for n in sizes]
            fits[f"{variant} {name}"] = {
                "time_exponent": slope(sizes, t),
                "iterations_last_over_32": it[-1] / it[sizes.index(32)],
            }
    out["fits"] = fits
    schedules = {}
    for variant in VARIANTS:
        for name in ("MPA1c", "MTB1c", "MTC1c"):
            a, b = solve(scenario(name, 64, variant)), solve(scenario(name, 128, variant))
            schedules[f"{variant} {name}"] = schedule_difference(a, b)[:2]  # RMS, max
        schedules[f"{variant} sawtooth MPA1c 32"] = sawtooth(solve(scenario("MPA1c", 32, variant)))
    out["schedules"] = schedules
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "schedule.json").write_text(json.dumps(out, indent=1))
    for key, r in rows.items():
        w = r["wall_s"]
        print(
            f"{key:34s} {w['median']:7.3f} s ({w['min']:.3f}-{w['max']:.3f})"
            f"  it {r['iterations']['median']:5.0f}  {','.join(r['status']):10s}"
            f"  objective {r['objective']:.4g}"
        )
    for key, f in fits.items():
        print(
            f"{key:16s} time exponent {f['time_exponent']:.2f}, iterations at "
            f"N={sizes[-1]} / N=32 {f['iterations_last_over_32']:.2f}"
        )
    for key, v in schedules.items():
        print(f"{key:28s} {v}")


if __name__ == "__main__":
    main()
