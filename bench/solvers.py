"""Issue 15's solver row: IPOPT's settings side by side, and whether fatrop takes our NLP.

    .venv/bin/python bench/solvers.py [--repeats 3] [--examples MTC3c,MTB1c] [--out DIR]

For every example (default: the 27 thesis examples in default mode, as the sweep solves them)
and every IPOPT setting below, the solve is timed repeat by repeat, the settings interleaved
in this one process so that the machine's noise falls on all of them alike. Reported per
setting: the sum over the examples of the median solve seconds (min-max of the sums over the
repeats), iterations, how many converged, and the largest objective difference to the default
relative to the objective's size (a faster setting that finds another optimum is not the same
answer). fatrop (CasADi's structure-exploiting interior point, shipped with casadi 3.8) is
tried on one NLP with its automatic structure detection; what it says is printed.
Writes solvers.json into --out.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from stc_mj import examples, get_example, solve

SETTINGS: dict[str, dict[str, Any]] = {
    "default": {},
    "mu adaptive": {"mu_strategy": "adaptive"},
    "no scaling": {"nlp_scaling_method": "none"},
    "mumps pivtol 1e-4": {"mumps_pivtol": 1e-4},
}


def run(names: list[str], repeats: int) -> dict[str, Any]:
    """Every example under every setting, interleaved; medians over the repeats."""
    rows: dict[str, dict[str, dict[str, list]]] = {s: {} for s in SETTINGS}
    for r in range(repeats):
        for name in names:
            for label, ipopt in SETTINGS.items():
                sc = get_example(name).replace(ipopt=tuple(ipopt.items()))
                start = time.perf_counter()
                sol = solve(sc)
                wall = time.perf_counter() - start
                row = rows[label].setdefault(name, {"s": [], "it": [], "ok": [], "f": []})
                row["s"].append(wall)
                row["it"].append(sol.iterations)
                row["ok"].append(sol.success)
                row["f"].append(sol.objective)
        print(f"repeat {r + 1}/{repeats} done", flush=True)
    out: dict[str, Any] = {}
    base = rows["default"]
    for label, per in rows.items():
        sums = [sum(per[n]["s"][r] for n in names) for r in range(repeats)]
        df = max(
            abs(per[n]["f"][0] - base[n]["f"][0]) / max(abs(base[n]["f"][0]), 1e-12) for n in names
        )
        out[label] = {
            "total_s_median": statistics.median(sums),
            "total_s_min": min(sums),
            "total_s_max": max(sums),
            "iterations": sum(per[n]["it"][0] for n in names),
            "converged": sum(all(per[n]["ok"]) for n in names),
            "max_objective_change": df,
            "per_example_s": {n: statistics.median(per[n]["s"]) for n in names},
            "per_example_iterations": {n: per[n]["it"][0] for n in names},
        }
    return out


def try_fatrop(name: str) -> str:
    """fatrop on the example's NLP, automatic structure detection: its answer in one line."""
    import casadi as ca

    from stc_mj.nlp import build_nlp
    from stc_mj.nlp.ipopt import warm_duals

    sc = get_example(name)
    nlp = build_nlp(sc.problem, sc.options)
    x0, _ = warm_duals(nlp, None)
    lbg, ubg = np.asarray(nlp.lbg).ravel(), np.asarray(nlp.ubg).ravel()
    opts = {
        "structure_detection": "auto",
        "equality": [bool(a == b) for a, b in zip(lbg, ubg, strict=True)],
        "print_time": False,
        "fatrop.print_level": 0,
    }
    try:
        s = ca.nlpsol("f", "fatrop", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, opts)
        res = s(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=lbg, ubg=ubg)
    except RuntimeError as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        why = [ln for ln in lines if "Fatrop:" in ln or "Assertion" in ln] or lines[-1:]
        return "refused: " + " / ".join(why)[:300]
    return f"solved: {s.stats().get('return_status')}, objective {float(res['f']):.6g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--examples", default="", help="comma-separated (default: all 27)")
    ap.add_argument("--out", default="bench-results")
    args = ap.parse_args()
    names = [n for n in args.examples.split(",") if n] or list(examples())
    fatrop = try_fatrop(names[0])
    print(f"fatrop on {names[0]}: {fatrop}")
    result = run(names, args.repeats)
    print(f"{'setting':<20} {'total s (min-max)':<22} {'iterations':>10} {'converged':>9} "
          f"{'max obj change':>14}")  # fmt: skip
    for label, r in result.items():
        span = f"{r['total_s_median']:.2f} ({r['total_s_min']:.2f}-{r['total_s_max']:.2f})"
        done = f"{r['converged']}/{len(names)}"
        print(f"{label:<20} {span:<22} {r['iterations']:>10} {done:>9} "
              f"{r['max_objective_change']:>14.2e}")  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "solvers.json").write_text(json.dumps({"fatrop": fatrop, "settings": result}, indent=1))


if __name__ == "__main__":
    main()
