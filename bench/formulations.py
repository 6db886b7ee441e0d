"""Measure solve outcome and physical realisability per formulation, transcription and backend.

Run on demand (not in CI):  .venv/bin/python bench/formulations.py [--examples MPA1a,...]
    [--formulations default,...] [--transcriptions ...] [--backends ...] [--out FILE.csv]
Prints one row per configuration: solver status, iterations, objective, max violation, seconds,
then the MuJoCo verdict, max base / angle deviation over the flight and the largest one-interval
error. Formulations: `default` (resolution-bounded stiffness and angular speed, k started at 0),
`thesis` (k in 0..1000 from 10), and `thesis_k0` (thesis bounds, k started at 0 with IPOPT
mu_init = 1e-9, the fragile alternative noted while planning).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

from stc_mj import Scenario, get_example, solve
from stc_mj.validation import validate

FIELDS = [
    "example",
    "formulation",
    "transcription",
    "backend",
    "status",
    "iterations",
    "objective",
    "max_violation",
    "solve_s",
    "verdict",
    "base_dev_m",
    "angle_dev_deg",
    "interval_base_m",
    "interval_angle_deg",
    "amplification",
    "validate_s",
]


def problem(name: str, formulation: str, transcription: str, backend: str) -> Scenario:
    """The example as solved under `formulation` (a Scenario: the problem with its options)."""
    mode = "default" if formulation == "default" else "thesis"
    sc = get_example(name, mode=mode, transcription=transcription, backend=backend)
    if formulation == "thesis_k0":
        sc = sc.replace(ctrl_guess=(0.0, 0.0), ipopt={"mu_init": 1e-9})
    return sc


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--examples", default="MPA1a,MPA1b,MPA1c")
    ap.add_argument("--formulations", default="default,thesis,thesis_k0")
    ap.add_argument("--transcriptions", default="trapezoidal,hermite_simpson,thesis_fd")
    ap.add_argument("--backends", default="symbolic,mujoco")
    ap.add_argument("--out", help="CSV file for the rows")
    args = ap.parse_args()
    rows = []
    w = csv.DictWriter(sys.stdout, FIELDS)
    w.writeheader()
    for name in args.examples.split(","):
        for form in args.formulations.split(","):
            for tr in args.transcriptions.split(","):
                for be in args.backends.split(","):
                    sol = solve(problem(name, form, tr, be))
                    t0 = time.perf_counter()
                    v = validate(sol)
                    row = dict(
                        example=name,
                        formulation=form,
                        transcription=tr,
                        backend=be,
                        status=sol.status.value,
                        iterations=sol.iterations,
                        objective=f"{sol.objective:.4g}",
                        max_violation=f"{sol.max_constraint_violation:.2g}",
                        solve_s=f"{sol.solve_seconds:.2f}",
                        verdict=v.verdict.value,
                        base_dev_m=f"{v.max_base_deviation_m:.3g}",
                        angle_dev_deg=f"{v.max_angle_deviation_deg:.3g}",
                        interval_base_m=f"{v.max_interval_error['base_m']:.3g}",
                        interval_angle_deg=f"{v.max_interval_error['angle_deg']:.3g}",
                        amplification=f"{v.amplification:.3g}",
                        validate_s=f"{time.perf_counter() - t0:.2f}",
                    )
                    rows.append(row)
                    w.writerow(row)
                    sys.stdout.flush()
    if args.out:
        with open(args.out, "w", newline="") as f:
            cw = csv.DictWriter(f, FIELDS)
            cw.writeheader()
            cw.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
