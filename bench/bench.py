"""Benchmark harness (issue 7): solve times, ratios measured side by side, mesh scaling, targets.

Run on demand (not in CI; tests/test_bench.py runs only --quick as a smoke test):
    .venv/bin/python bench/bench.py [--quick] [--repeats R] [--out DIR] [--sweep] [--drake]
        [--scaling-backends mujoco,symbolic] [--sections 1,2,3,4,5,6,7,8]
Sections: 1 MuJoCo vs symbolic backend, and the MuJoCo backend's C kernel vs its Python loops;
2 IPOPT vs scipy SLSQP on the same NLP; 3 mesh scaling with fitted growth exponents;
4 coarse-to-fine warm start vs cold start; 5 breakdown of one solve (residual / Jacobian
evaluations, IPOPT's own time, validation); 6 Drake (optional); 7 the 27-example sweep (--sweep);
8 the hopper hop with contacts on (solve, and the contact judge's time).
Every configuration runs R times in this one process, the configurations compared in a ratio
interleaved repeat by repeat; medians and min-max spreads.
All times are wall-clock seconds (time.perf_counter). Writes bench.csv (one row per measured
run), bench.json (raw rows, summary, targets) and bench_scaling.png into --out.
"""

from __future__ import annotations

import os

# Before numpy is imported anywhere in this process: one BLAS thread (scipy SLSQP ran 8x slower
# with oversubscribed BLAS on this 2-core machine; see /work/shared/MUJOCO-CASADI-NOTES.md).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

import stc_mj.dynamics.inverse as residual_module  # noqa: E402
import stc_mj.dynamics.native as native_module  # noqa: E402
from stc_mj import get_example, load_model, solve  # noqa: E402
from stc_mj.nlp import build_nlp  # noqa: E402
from stc_mj.options import Scenario  # noqa: E402
from stc_mj.solution import Solution  # noqa: E402
from stc_mj.validation import validate  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slsqp import solve_slsqp  # noqa: E402

TRANSCRIPTIONS = ("trapezoidal", "hermite_simpson", "thesis_fd")
FULL_SIZES = (8, 16, 32, 64, 128, 256)
QUICK_SIZES = (8, 16, 32)
FIT_RANGE = (16, 256)  # partitions over which the growth exponent is fitted
# Thesis Table 5.34: MPA1 CPU seconds by partitions (Mathematica + HQP, 2004 hardware).
THESIS_MPA1_S = {8: 6.87, 16: 94.6, 32: 1108.47}
SLSQP_MAXITER = 500
SLSQP_TIME_LIMIT_S = 300.0
DEFAULT_OUT = Path(__file__).resolve().parent / "results"
Row = dict[str, Any]


# ----------------------------------------------------------------------------- statistics
def spread(values: list[float]) -> dict[str, float]:
    """median, min, max, quartiles and count of finite values (nan when none)."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        nan = float("nan")
        return {"median": nan, "min": nan, "max": nan, "q1": nan, "q3": nan, "n": 0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {
        "median": float(med),
        "min": float(v.min()),
        "max": float(v.max()),
        "q1": float(q1),
        "q3": float(q3),
        "n": int(v.size),
    }


def fmt(s: dict[str, float], digits: int = 3) -> str:
    """'median (min-max)' with `digits` significant digits."""
    if not s["n"]:
        return "n/a"
    if s["n"] == 1 or s["min"] == s["max"]:
        return f"{s['median']:.{digits}g}"
    return f"{s['median']:.{digits}g} ({s['min']:.{digits}g}-{s['max']:.{digits}g})"


def loglog_slope(n: list[float], t: list[float]) -> float:
    """Least-squares slope of log t against log n (nan with fewer than two points)."""
    if len(n) < 2:
        return float("nan")
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def table(title: str, header: list[str], rows: list[list[str]]) -> str:
    """A plain-text table with a title line."""
    cells = [header] + rows
    widths = [max(len(str(r[i])) for r in cells) for i in range(len(header))]
    line = "  ".join("-" * w for w in widths)
    out = [f"\n== {title}", "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    out.append(line)
    out += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)


# ----------------------------------------------------------------------------- measuring
@contextlib.contextmanager
def python_kernel() -> Iterator[None]:
    """MujocoResidual built inside uses stc_mj.dynamics.inverse's Python loops (STC_MJ_NATIVE=0)."""
    before = os.environ.get("STC_MJ_NATIVE")
    os.environ["STC_MJ_NATIVE"] = "0"
    try:
        yield
    finally:
        if before is None:
            del os.environ["STC_MJ_NATIVE"]
        else:
            os.environ["STC_MJ_NATIVE"] = before


def mujoco_kernel() -> str:
    """What a MuJoCo-backend solve evaluates with: "native, 2 threads" or "python: <reason>"."""
    return residual_module.MujocoResidual("probe", load_model().mj, 1).implementation


def timed_solve(scenario: Scenario, warm: Solution | None = None) -> tuple[Solution, float]:
    """(solution, wall s of the whole solve() call: NLP build + IPOPT + unpacking)."""
    start = time.perf_counter()
    sol = solve(scenario, warm=warm)
    return sol, time.perf_counter() - start


def solve_row(section: str, config: str, rep: int, sol: Solution, wall: float, **extra) -> Row:
    """One raw CSV row for a solve."""
    p, o = sol.problem, sol.options
    row = {
        "section": section,
        "config": config,
        "repeat": rep,
        "example": p.name,
        "transcription": o.transcription,
        "backend": o.backend,
        "mode": p.mode,
        "partitions": o.partitions,
        "solver": "ipopt",
        "status": sol.status.value,
        "iterations": sol.iterations,
        "objective": sol.objective,
        "max_violation": sol.max_constraint_violation,
        "solve_s": sol.solve_seconds,
        "wall_s": wall,
    }
    row.update(extra)
    return row


class Bench:
    """Holds options, raw rows, summary and printed text of one bench run."""

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.quick: bool = args.quick
        self.repeats: int = args.repeats
        self.rows: list[Row] = []
        self.summary: dict[str, Any] = {}
        self.text: list[str] = []

    def say(self, text: str) -> None:
        print(text, flush=True)
        self.text.append(text)

    def progress(self, text: str) -> None:
        print(f"  .. {text}", file=sys.stderr, flush=True)

    # ------------------------------------------------------------------ 1 backends
    def backends(self) -> None:
        """MuJoCo vs symbolic backend, default mode, Hermite-Simpson, MPA1c (quick: MPA1a); the
        MuJoCo backend also with its Python loops instead of the C kernel (mujoco_python)."""
        name = "MPA1a" if self.quick else "MPA1c"
        kernel = mujoco_kernel()
        with python_kernel():
            python = mujoco_kernel()
        per: dict[str, list[Row]] = {"mujoco": [], "symbolic": [], "mujoco_python": []}
        for rep in range(self.repeats):
            order = list(per) if rep % 2 == 0 else list(reversed(per))
            for config in order:
                be = "symbolic" if config == "symbolic" else "mujoco"
                with python_kernel() if config == "mujoco_python" else contextlib.nullcontext():
                    sol, wall = timed_solve(get_example(name, backend=be))
                t0 = time.perf_counter()
                v = validate(sol)
                vs = time.perf_counter() - t0
                how = {"mujoco": kernel, "mujoco_python": python}.get(config, "")
                row = solve_row(
                    "1_backends", config, rep, sol, wall, validate_s=vs, verdict=v.verdict.value
                )
                row["kernel"] = how
                per[config].append(row)
                self.rows.append(row)
            self.progress(f"backends repeat {rep + 1}/{self.repeats}")
        summ: dict[str, Any] = {"example": name, "kernel": kernel, "python_kernel": python}
        labels = {"mujoco": f"mujoco ({kernel})", "mujoco_python": f"mujoco ({python})"}
        out_rows = []
        for be, rows in per.items():
            s = {
                k: spread([r[k] for r in rows])
                for k in ("solve_s", "wall_s", "validate_s", "iterations")
            }
            s["solve_per_iter_s"] = spread([r["solve_s"] / max(r["iterations"], 1) for r in rows])
            s["end_to_end_s"] = spread([r["wall_s"] + r["validate_s"] for r in rows])
            s["status"] = sorted({r["status"] for r in rows})
            s["objective"] = rows[0]["objective"]
            summ[be] = s
            out_rows.append(
                [
                    labels.get(be, be),
                    fmt(s["solve_s"]),
                    fmt(s["wall_s"]),
                    fmt(s["validate_s"]),
                    fmt(s["end_to_end_s"]),
                    fmt(s["iterations"]),
                    fmt(s["solve_per_iter_s"]),
                    ",".join(s["status"]),
                    f"{s['objective']:.3g}",
                ]
            )
        pair = list(zip(per["mujoco"], per["symbolic"], strict=True))
        ratios = {
            "solve_s": spread([a["solve_s"] / b["solve_s"] for a, b in pair]),
            "wall_s": spread([a["wall_s"] / b["wall_s"] for a, b in pair]),
            "iterations": spread([a["iterations"] / max(b["iterations"], 1) for a, b in pair]),
            "solve_per_iter_s": spread(
                [
                    (a["solve_s"] / max(a["iterations"], 1))
                    / (b["solve_s"] / max(b["iterations"], 1))
                    for a, b in pair
                ]
            ),
        }
        summ["ratio_mujoco_over_symbolic"] = ratios
        out_rows.append(
            [
                "ratio mj/sym",
                fmt(ratios["solve_s"]),
                fmt(ratios["wall_s"]),
                "",
                "",
                fmt(ratios["iterations"]),
                fmt(ratios["solve_per_iter_s"]),
                "",
                "",
            ]
        )
        pair = list(zip(per["mujoco"], per["mujoco_python"], strict=True))
        kernels = {
            k: spread([a[k] / b[k] for a, b in pair]) for k in ("solve_s", "wall_s", "iterations")
        }
        summ["ratio_native_over_python"] = kernels
        out_rows.append(
            [
                "ratio native/python",
                fmt(kernels["solve_s"]),
                fmt(kernels["wall_s"]),
                "",
                "",
                fmt(kernels["iterations"]),
                "",
                "",
                "",
            ]
        )
        self.summary["1_backends"] = summ
        self.say(
            table(
                f"1. backends: {name}, default mode, hermite_simpson, {self.repeats} repeats "
                "(median (min-max); ratios paired per repeat)",
                [
                    "backend",
                    "ipopt_s",
                    "solve()_wall_s",
                    "validate_s",
                    "wall+validate_s",
                    "iterations",
                    "s/iter",
                    "status",
                    "objective",
                ],
                out_rows,
            )
        )

    # ------------------------------------------------------------------ 2 SLSQP
    def slsqp(self) -> None:
        """IPOPT (via stc_mj.solve) vs scipy SLSQP on the same symbolic-backend NLP."""
        cases = [("MPA1a", 8)] if self.quick else [("MPA1a", 8), ("MPA1c", 16)]
        summ: dict[str, Any] = {
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "maxiter": SLSQP_MAXITER,
            "time_limit_s": SLSQP_TIME_LIMIT_S,
        }
        out_rows = []
        for name, n in cases:
            scenario = get_example(name, backend="symbolic", partitions=n)
            nlp = build_nlp(scenario.problem, scenario.options)
            ip_rows, sq_rows = [], []
            for rep in range(self.repeats):
                sol, wall = timed_solve(scenario)
                ip = solve_row("2_slsqp", f"ipopt N={n}", rep, sol, wall)
                sq_res = solve_slsqp(nlp, maxiter=SLSQP_MAXITER, time_limit_s=SLSQP_TIME_LIMIT_S)
                sq = {
                    **{k: ip[k] for k in ("example", "transcription", "backend", "mode")},
                    "section": "2_slsqp",
                    "config": f"slsqp N={n}",
                    "repeat": rep,
                    "partitions": n,
                    "solver": "slsqp",
                    "status": "success" if sq_res["success"] else "failed",
                    "message": sq_res["message"],
                    "iterations": sq_res["iterations"],
                    "objective": sq_res["objective"],
                    "max_violation": sq_res["max_violation"],
                    "solve_s": sq_res["solve_s"],
                    "wall_s": sq_res["solve_s"] + sq_res["setup_s"],
                }
                ip_rows.append(ip)
                sq_rows.append(sq)
                self.rows += [ip, sq]
                self.progress(f"slsqp N={n} repeat {rep + 1}/{self.repeats}")
            ratio = spread(
                [s["solve_s"] / i["solve_s"] for i, s in zip(ip_rows, sq_rows, strict=True)]
            )
            key = f"N={n}"
            summ[key] = {
                "example": name,
                "n_vars": int(nlp.w.numel()),
                "n_constraints": int(nlp.g.numel()),
                "ipopt": {
                    "solve_s": spread([r["solve_s"] for r in ip_rows]),
                    "iterations": spread([r["iterations"] for r in ip_rows]),
                    "status": sorted({r["status"] for r in ip_rows}),
                    "objective": ip_rows[-1]["objective"],
                    "max_violation": ip_rows[-1]["max_violation"],
                },
                "slsqp": {
                    "solve_s": spread([r["solve_s"] for r in sq_rows]),
                    "iterations": spread([r["iterations"] for r in sq_rows]),
                    "success": sorted({r["status"] == "success" for r in sq_rows}),
                    "message": sq_rows[-1]["message"],
                    "objective": sq_rows[-1]["objective"],
                    "max_violation": sq_rows[-1]["max_violation"],
                },
                "speed_ratio_slsqp_over_ipopt": ratio,
            }
            for solver, rows in (("ipopt", ip_rows), ("slsqp", sq_rows)):
                last = rows[-1]
                out_rows.append(
                    [
                        f"N={n} ({name})",
                        solver,
                        fmt(spread([r["solve_s"] for r in rows])),
                        fmt(spread([r["iterations"] for r in rows])),
                        ",".join(sorted({r["status"] for r in rows})),
                        f"{last['objective']:.3g}",
                        f"{last['max_violation']:.2g}",
                        fmt(ratio) if solver == "slsqp" else "",
                    ]
                )
        self.summary["2_slsqp"] = summ
        self.say(
            table(
                "2. IPOPT (CasADi, exact Hessian) vs scipy SLSQP, same NLP (symbolic backend, "
                f"hermite_simpson, default mode), start nlp.x0; OMP_NUM_THREADS="
                f"{os.environ.get('OMP_NUM_THREADS')} for the whole process; SLSQP maxiter "
                f"{SLSQP_MAXITER}, guard {SLSQP_TIME_LIMIT_S:g} s",
                [
                    "mesh",
                    "solver",
                    "solve_s",
                    "iterations",
                    "status",
                    "objective",
                    "max_viol",
                    "slsqp/ipopt time",
                ],
                out_rows,
            )
        )

    # ------------------------------------------------------------------ 3 scaling
    def scaling(self) -> None:
        """Time vs partitions per transcription and backend; growth exponent over 16..256."""
        sizes = QUICK_SIZES if self.quick else FULL_SIZES
        backends = [b.strip() for b in self.args.scaling_backends.split(",") if b.strip()]
        data: dict[tuple[str, str, int], list[Row]] = {}
        for rep in range(self.repeats):
            for be in backends:
                for tr in TRANSCRIPTIONS:
                    for n in sizes:
                        sol, wall = timed_solve(
                            get_example("MPA1c", transcription=tr, backend=be, partitions=n)
                        )
                        row = solve_row("3_scaling", f"{be} {tr} N={n}", rep, sol, wall)
                        data.setdefault((be, tr, n), []).append(row)
                        self.rows.append(row)
                    self.progress(f"scaling {be} {tr} repeat {rep + 1}/{self.repeats}")
        summ: dict[str, Any] = {"sizes": list(sizes), "fit_range": list(FIT_RANGE)}
        out_rows, fit_rows = [], []
        for be in backends:
            for tr in TRANSCRIPTIONS:
                per_n: dict[str, Any] = {}
                fit_n, fit_t, fit_w, fit_i, excluded = [], [], [], [], []
                for n in sizes:
                    rows = data[(be, tr, n)]
                    ok = all(r["status"] == "converged" for r in rows)
                    s = {
                        "solve_s": spread([r["solve_s"] for r in rows]),
                        "wall_s": spread([r["wall_s"] for r in rows]),
                        "iterations": spread([r["iterations"] for r in rows]),
                        "status": sorted({r["status"] for r in rows}),
                        "converged": ok,
                    }
                    per_n[str(n)] = s
                    if FIT_RANGE[0] <= n <= FIT_RANGE[1]:
                        if ok:
                            fit_n.append(n)
                            fit_t.append(s["solve_s"]["median"])
                            fit_w.append(s["wall_s"]["median"])
                            fit_i.append(s["iterations"]["median"])
                        else:
                            excluded.append(n)
                    out_rows.append(
                        [
                            be,
                            tr,
                            n,
                            fmt(s["solve_s"]),
                            fmt(s["wall_s"]),
                            fmt(s["iterations"]),
                            ",".join(s["status"]),
                        ]
                    )
                fit = {
                    "exponent_solve_s": loglog_slope(fit_n, fit_t),
                    "exponent_wall_s": loglog_slope(fit_n, fit_w),
                    "exponent_iterations": loglog_slope(fit_n, fit_i),
                    "exponent_s_per_iter": loglog_slope(
                        fit_n, [t / max(i, 1) for t, i in zip(fit_t, fit_i, strict=True)]
                    ),
                    "fitted_n": fit_n,
                    "excluded_not_converged": excluded,
                }
                summ[f"{be}/{tr}"] = {"per_n": per_n, "fit": fit}
                fit_rows.append(
                    [
                        be,
                        tr,
                        f"{fit['exponent_solve_s']:.2f}",
                        f"{fit['exponent_wall_s']:.2f}",
                        f"{fit['exponent_iterations']:.2f}",
                        f"{fit['exponent_s_per_iter']:.2f}",
                        ",".join(map(str, fit_n)) or "-",
                        ",".join(map(str, excluded)) or "none",
                    ]
                )
        self.summary["3_scaling"] = summ
        self.say(
            table(
                f"3. mesh scaling: MPA1 default mode, {self.repeats} repeats (median (min-max))",
                [
                    "backend",
                    "transcription",
                    "N",
                    "ipopt_s",
                    "solve()_wall_s",
                    "iterations",
                    "status",
                ],
                out_rows,
            )
        )
        self.say(
            table(
                f"3b. growth exponents: least-squares slope of log(median) vs log N over N = "
                f"{FIT_RANGE[0]}..{FIT_RANGE[1]}, non-converged N excluded",
                [
                    "backend",
                    "transcription",
                    "ipopt_s",
                    "wall_s",
                    "iterations",
                    "s/iter",
                    "fitted N",
                    "excluded (not converged)",
                ],
                fit_rows,
            )
        )
        self.plot(data, backends, sizes)

    def plot(self, data: dict, backends: list[str], sizes: tuple[int, ...]) -> None:
        """Log-log time vs N per transcription with the thesis's Table 5.34 MPA1 times."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 5))
        styles = {"mujoco": "-", "symbolic": "--"}
        markers = {"trapezoidal": "s", "hermite_simpson": "o", "thesis_fd": "^"}
        for be in backends:
            for tr in TRANSCRIPTIONS:
                med, lo, hi = [], [], []
                for n in sizes:
                    s = spread([r["solve_s"] for r in data[(be, tr, n)]])
                    med.append(s["median"])
                    lo.append(s["median"] - s["min"])
                    hi.append(s["max"] - s["median"])
                ax.errorbar(
                    sizes,
                    med,
                    yerr=[lo, hi],
                    ls=styles.get(be, ":"),
                    marker=markers[tr],
                    capsize=3,
                    label=f"{tr} ({be})",
                )
        tn = sorted(THESIS_MPA1_S)
        ax.plot(
            tn,
            [THESIS_MPA1_S[n] for n in tn],
            "k*-",
            ms=10,
            label="thesis Table 5.34 MPA1 (HQP, 2004)",
        )
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("partitions N")
        ax.set_ylabel("solve time, s (IPOPT call; median, bars min-max)")
        ax.set_title("MPA1, default mode: solve time vs mesh")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = Path(self.args.out) / "bench_scaling.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        self.summary.setdefault("files", {})["plot"] = str(path)

    # ------------------------------------------------------------------ 4 warm start
    def warm(self) -> None:
        """Coarse-to-fine: N=8 then warm-started N=32 (quick: 16) vs cold N=32, same tol;
        --warm-meshes COARSE,FINE for other meshes (64,256: where it pays)."""
        n_coarse, fine = (8, 16 if self.quick else 32)
        if self.args.warm_meshes:
            n_coarse, fine = (int(x) for x in self.args.warm_meshes.split(","))
        coarse_p = get_example("MPA1c", partitions=n_coarse)
        fine_p = get_example("MPA1c", partitions=fine)
        cold, coarse, warm = [], [], []
        for rep in range(self.repeats):
            runs = ("cold", "warm") if rep % 2 == 0 else ("warm", "cold")
            for kind in runs:
                if kind == "cold":
                    sol, wall = timed_solve(fine_p)
                    cold.append(solve_row("4_warm", f"cold N={fine}", rep, sol, wall))
                else:
                    s8, w8 = timed_solve(coarse_p)
                    coarse.append(solve_row("4_warm", f"coarse N={n_coarse}", rep, s8, w8))
                    sol, wall = timed_solve(fine_p, warm=s8)
                    warm.append(solve_row("4_warm", f"warm N={fine}", rep, sol, wall))
            self.progress(f"warm start repeat {rep + 1}/{self.repeats}")
        self.rows += cold + coarse + warm
        tot = [
            {k: a[k] + b[k] for k in ("solve_s", "wall_s", "iterations")}
            for a, b in zip(coarse, warm, strict=True)
        ]
        summ: dict[str, Any] = {"fine_partitions": fine, "tol": fine_p.options.tol}
        out_rows = []
        for label, rows in (
            (f"cold N={fine}", cold),
            (f"coarse N={n_coarse}", coarse),
            (f"warm N={fine}", warm),
            ("coarse+warm total", tot),
        ):
            s = {k: spread([r[k] for r in rows]) for k in ("solve_s", "wall_s", "iterations")}
            status = sorted({r["status"] for r in rows}) if "status" in rows[0] else []
            s["status"] = status
            if "objective" in rows[0]:
                s["objective"] = rows[-1]["objective"]
            summ[label] = s
            out_rows.append(
                [
                    label,
                    fmt(s["solve_s"]),
                    fmt(s["wall_s"]),
                    fmt(s["iterations"]),
                    ",".join(status),
                    f"{s['objective']:.3g}" if "objective" in s else "",
                ]
            )
        ratio = {
            k: spread([t[k] / c[k] for t, c in zip(tot, cold, strict=True)])
            for k in ("solve_s", "wall_s")
        }
        summ["ratio_total_over_cold"] = ratio
        out_rows.append(
            ["ratio total/cold", fmt(ratio["solve_s"]), fmt(ratio["wall_s"]), "", "", ""]
        )
        self.summary["4_warm"] = summ
        self.say(
            table(
                f"4. coarse-to-fine warm start vs cold: MPA1 hermite_simpson, MuJoCo backend, "
                f"default mode, tol {fine_p.options.tol:g}, {self.repeats} repeats",
                ["run", "ipopt_s", "solve()_wall_s", "iterations", "status", "objective"],
                out_rows,
            )
        )

    # ------------------------------------------------------------------ 5 breakdown
    def breakdown(self) -> None:
        """Where one MPA1c MuJoCo-backend solve spends its time (quick: MPA1a)."""
        name = "MPA1a" if self.quick else "MPA1c"
        scenario = get_example(name)
        kernel = mujoco_kernel()
        reps: list[Row] = []
        for rep in range(self.repeats):
            with profiled_solve() as (prof, solvers):
                sol, wall = timed_solve(scenario)
            t0 = time.perf_counter()
            validate(sol)
            vs = time.perf_counter() - t0
            stats = solvers[-1].stats() if solvers else {}
            nlp_wall = sum(float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_") and v)
            row = solve_row("5_breakdown", name, rep, sol, wall, validate_s=vs)
            for fn, rec in prof.items():
                row[f"{fn}_calls"] = rec["calls"]
                row[f"{fn}_s"] = rec["seconds"]
                row[f"{fn}_points"] = rec["points"]
                row[f"{fn}_nested"] = rec["nested_calls"]
                row[f"{fn}_outside_calls"] = rec["outside_calls"]
                row[f"{fn}_outside_s"] = rec["outside_s"]
            for k, v in stats.items():
                if k.startswith(("n_call_", "t_wall_")) and isinstance(v, (int, float)):
                    row[k] = v
            row["ipopt_own_s"] = sol.solve_seconds - nlp_wall
            row["build_and_unpack_s"] = wall - sol.solve_seconds
            reps.append(row)
            self.rows.append(row)
            self.progress(f"breakdown repeat {rep + 1}/{self.repeats}")
        keys = sorted(
            {
                k
                for r in reps
                for k in r
                if k.endswith(("_calls", "_s", "_points", "_nested"))
                or k.startswith(("n_call_", "t_wall_"))
                or k == "iterations"
            }
        )
        summ = {k: spread([r.get(k, float("nan")) for r in reps]) for k in keys}
        summ["example"] = name
        self.summary["5_breakdown"] = summ
        med = {k: summ[k]["median"] for k in keys}
        solve_s = med["solve_s"]

        def share(x: float) -> str:
            return f"{100 * x / solve_s:.0f}%" if solve_s > 0 else ""

        out_rows = [["IPOPT call (sol.solve_seconds)", "", fmt(summ["solve_s"]), "100%"]]
        for fn in sorted(k[: -len("_nested")] for k in keys if k.endswith("_nested")):
            calls, secs = med.get(f"{fn}_calls", 0), med.get(f"{fn}_s", 0.0)
            pts = med.get(f"{fn}_points", 0)
            nested = med.get(f"{fn}_nested", 0)
            if not (calls or nested or med.get(f"{fn}_outside_calls", 0)):
                continue  # the implementation not in use (C kernel or Python loops)
            per = f", {1e6 * secs / pts:.1f} us/point" if pts else ""
            extra = f" (+{nested:.0f} nested, time in caller)" if nested else ""
            where = f"C kernel, {kernel}" if fn.startswith("native_") else "Python"
            out_rows.append(
                [
                    f"  MuJoCo {fn} ({where})",
                    f"{calls:.0f} calls{per}{extra}",
                    fmt(summ[f"{fn}_s"]),
                    share(secs),
                ]
            )
            if med.get(f"{fn}_outside_calls", 0):
                out_rows.append(
                    [
                        f"  (outside IPOPT: {fn})",
                        f"{med[f'{fn}_outside_calls']:.0f} calls",
                        fmt(summ[f"{fn}_outside_s"]),
                        "build/unpack",
                    ]
                )
        for k in sorted(x for x in keys if x.startswith("t_wall_nlp_")):
            fn = k[len("t_wall_") :]
            calls = med.get(f"n_call_{fn}", float("nan"))
            if not calls and not med[k]:
                continue
            out_rows.append(
                [
                    f"  CasADi {fn} (incl. callbacks above)",
                    f"{calls:.0f} calls",
                    fmt(summ[k]),
                    share(med[k]),
                ]
            )
        hess = med.get("n_call_nlp_hess_l", float("nan"))
        out_rows.append(
            [
                "  IPOPT own (call - sum t_wall_nlp_*)",
                "linear algebra, line search, ...",
                fmt(summ["ipopt_own_s"]),
                share(med["ipopt_own_s"]),
            ]
        )
        out_rows.append(
            ["NLP build + solver construction + unpack", "", fmt(summ["build_and_unpack_s"]), ""]
        )
        out_rows.append(["validate(sol)", "", fmt(summ["validate_s"]), ""])
        out_rows.append(["iterations", fmt(summ["iterations"]), "", ""])
        out_rows.append(
            [
                "Hessian evaluations (n_call_nlp_hess_l)",
                "none (limited-memory)" if not hess or math.isnan(hess) else f"{hess:.0f}",
                "",
                "",
            ]
        )
        self.say(
            table(
                f"5. breakdown of one solve: {name}, MuJoCo backend, default mode, "
                f"hermite_simpson, {self.repeats} repeats (median (min-max) s)",
                ["part", "count", "seconds", "of IPOPT call"],
                out_rows,
            )
        )

    # ------------------------------------------------------------------ 6 drake
    def drake(self) -> None:
        """Optional: the same lamp problem in Drake's DirectCollocation (see drake_lamp.py)."""
        if not self.args.drake:
            self.summary["6_drake"] = {"status": "skipped", "reason": "--drake not given"}
            self.say("\n== 6. drake: skipped (pass --drake)")
            return
        try:
            import drake_lamp
        except ImportError as exc:
            self.summary["6_drake"] = {"status": "skipped", "reason": str(exc)}
            self.say(f"\n== 6. drake: not installed/skipped ({exc})")
            return
        reason = drake_lamp.unavailable()
        if reason:
            self.summary["6_drake"] = {"status": "skipped", "reason": reason}
            self.say(f"\n== 6. drake: not installed/skipped ({reason})")
            return
        sizes = (8,) if self.quick else (8, 16, 32)
        out_rows, summ = [], {"version": drake_lamp.version()}
        for n in sizes:
            dk, ours = [], []
            for rep in range(self.repeats):
                try:
                    res = drake_lamp.solve_lamp(get_example("MPA1c", partitions=n))
                except Exception as exc:  # noqa: BLE001 - an optional comparison: report, go on
                    reason = f"drake_lamp failed: {type(exc).__name__}: {exc}"
                    self.summary["6_drake"] = {"status": "skipped", "reason": reason}
                    self.say(f"\n== 6. drake: not installed/skipped ({reason})")
                    return
                sol, wall = timed_solve(get_example("MPA1c", partitions=n))
                dk.append(
                    {
                        **res,
                        "section": "6_drake",
                        "config": f"drake N={n}",
                        "repeat": rep,
                        "partitions": n,
                        "solver": "drake-ipopt",
                    }
                )
                ours.append(solve_row("6_drake", f"ours N={n}", rep, sol, wall))
                self.progress(f"drake N={n} repeat {rep + 1}/{self.repeats}")
            self.rows += dk + ours
            ratio = spread([d["solve_s"] / o["solve_s"] for d, o in zip(dk, ours, strict=True)])
            summ[f"N={n}"] = {
                "drake": {k: spread([r[k] for r in dk]) for k in ("solve_s", "iterations")},
                "ours": {k: spread([r[k] for r in ours]) for k in ("solve_s", "iterations")},
                "drake_status": sorted({r["status"] for r in dk}),
                "drake_objective": dk[-1]["objective"],
                "ratio_drake_over_ours": ratio,
            }
            for label, rows in (("drake DirectCollocation", dk), ("ours hermite_simpson", ours)):
                its = spread([r["iterations"] for r in rows if r["iterations"] >= 0])
                out_rows.append(
                    [
                        n,
                        label,
                        fmt(spread([r["solve_s"] for r in rows])),
                        fmt(spread([r["wall_s"] for r in rows])),
                        fmt(its),
                        ",".join(sorted({r["status"] for r in rows})),
                        f"{rows[-1]['objective']:.3g}",
                        f"{rows[-1]['max_violation']:.2g}",
                        fmt(ratio) if label.startswith("drake") else "",
                    ]
                )
        self.summary["6_drake"] = summ
        self.say(
            table(
                f"6. Drake {summ['version']} DirectCollocation + IPOPT (plant parsed from MJCF, "
                "springs as u = -k theta constraints; Drake reports no iteration count) vs ours "
                f"(MPA1, MuJoCo backend, hermite_simpson, default mode), {self.repeats} repeats",
                [
                    "N",
                    "solver",
                    "solve_s",
                    "wall_s",
                    "iterations",
                    "status",
                    "objective",
                    "max_viol",
                    "drake/ours solve_s",
                ],
                out_rows,
            )
        )

    # ------------------------------------------------------------------ 7 sweep
    def sweep(self) -> None:
        """Time `stc-mj sweep --examples <the 27> --mode default --workers 2` --repeats times,
        each a subprocess: the sweep's own time ("N runs in X s", the issue's measure) and the
        wall time with interpreter start and report writing; medians and spreads."""
        if not self.args.sweep:
            self.summary["7_sweep"] = {"status": "skipped", "reason": "--sweep not given"}
            self.say("\n== 7. sweep: skipped (pass --sweep)")
            return
        import re

        from stc_mj.thesis.examples import examples

        exe = Path(sys.executable).parent / "stc-mj"
        base = (
            [str(exe)]
            if exe.exists()
            else [sys.executable, "-c", "import sys; from stc_mj.cli import main; sys.exit(main())"]
        )
        names = ",".join(examples())  # the 27, by name
        own, walls, lines, codes = [], [], [], []
        for rep in range(self.repeats):
            with tempfile.TemporaryDirectory(prefix="stc_bench_sweep_") as tmp:
                cmd = [*base, "sweep", "--examples", names, "--mode", "default", "--out",
                       str(Path(tmp) / "sweep"), "--workers", "2"]  # fmt: skip
                start = time.perf_counter()
                proc = subprocess.run(cmd, capture_output=True, text=True)
                walls.append(time.perf_counter() - start)
            said_all = proc.stderr + proc.stdout
            last = (said_all.strip().splitlines() or [""])[-1]
            said = re.search(r"(\d+) runs in ([0-9.]+) s", said_all)
            own.append(float(said.group(2)) if said else math.nan)
            lines.append(last)
            codes.append(proc.returncode)
            self.rows.append(
                {
                    "section": "7_sweep",
                    "config": "sweep --examples <27> default",
                    "repeat": rep,
                    "wall_s": walls[-1],
                    "status": f"exit {proc.returncode}; sweep {own[-1]:.1f} s",
                }
            )
            self.progress(f"sweep repeat {rep + 1}/{self.repeats}: {own[-1]:.1f} s")
        self.summary["7_sweep"] = {
            "sweep_s": float(np.median(own)),
            "sweep_s_range": [float(np.min(own)), float(np.max(own))],
            "wall_s": float(np.median(walls)),
            "wall_s_range": [float(np.min(walls)), float(np.max(walls))],
            "exit": max(codes),
            "line": lines[-1],
            "command": "stc-mj sweep --examples <the 27> --mode default --workers 2",
        }
        self.say(
            table(
                f"7. sweep of the 27 examples ({self.repeats} runs, subprocesses; median, min-max)",
                ["measure", "median_s", "min_s", "max_s"],
                [
                    [
                        "the sweep's own time",
                        f"{np.median(own):.1f}",
                        f"{np.min(own):.1f}",
                        f"{np.max(own):.1f}",
                    ],
                    [
                        "wall, with interpreter start and report",
                        f"{np.median(walls):.1f}",
                        f"{np.min(walls):.1f}",
                        f"{np.max(walls):.1f}",
                    ],
                ],  # fmt: skip
            )
            + f"\n  last summary line: {lines[-1]} (exit codes {codes})"
        )

    # ------------------------------------------------------------------ 8 contact
    def contact(self) -> None:
        """The example hop (examples/hopper_hop.toml: fixed phases, 60 partitions) solved and
        judged with MuJoCo's contacts on, --repeats times in this process: the solve, the
        validation and, inside it, the stabilised replay's linearisation and simulation and the
        contact settings the judge chose (its damping from the plan's predicted drift).
        quick: one repeat."""
        import stc_mj

        root = Path(__file__).resolve().parent.parent
        scenario = stc_mj.load_scenario(root / "examples" / "hopper_hop.toml")
        solves, validates, linearise, simulate, iters = [], [], [], [], []
        last = None
        for rep in range(1 if self.quick else self.repeats):
            sol, wall = timed_solve(scenario)
            start = time.perf_counter()
            v = stc_mj.validate(sol)
            validates.append(time.perf_counter() - start)
            solves.append(wall)
            iters.append(sol.iterations)
            assert v.contact is not None
            linearise.append(v.contact.stabilised.seconds[0])
            simulate.append(v.contact.stabilised.seconds[1])
            last = v
            self.rows.append(
                solve_row("8_contact", "hopper_hop", rep, sol, wall, validate_s=validates[-1])
            )
            self.progress(f"hop {rep + 1}: solve {wall:.1f} s, validate {validates[-1]:.1f} s")
        assert last is not None and last.contact is not None
        settings = last.contact.settings
        self.summary["8_contact"] = {
            "solve_s": spread(solves),
            "validate_s": spread(validates),
            "linearise_s": spread(linearise),
            "simulate_s": spread(simulate),
            "iterations": int(np.median(iters)),
            "verdict": last.verdict.value,
            "timeconst_s": settings["timeconst_s"],
            "timestep_s": settings["timestep_s"],
        }
        self.say(
            table(
                f"8. the hopper hop with contacts on ({len(solves)} runs; median, min-max)",
                ["measure", "median_s", "min_s", "max_s"],
                [
                    [name, f"{np.median(v):.3g}", f"{np.min(v):.3g}", f"{np.max(v):.3g}"]
                    for name, v in (
                        ("solve", solves),
                        ("validate (all its replays)", validates),
                        ("  stabilised: linearise", linearise),
                        ("  stabilised: simulate", simulate),
                    )
                ],
            )
            + f"\n  {int(np.median(iters))} iterations; verdict {last.verdict.value}; solref "
            f"timeconst {1000 * settings['timeconst_s']:.3g} ms, physics step "
            f"{1000 * settings['timestep_s']:.3g} ms"
        )

    # ------------------------------------------------------------------ targets
    def targets(self) -> None:
        """Evaluate the issue's targets with the measured numbers (reported, never asserted)."""
        out: list[list[str]] = []
        recs: list[dict] = []

        def add(target: str, measured: float, limit: float, better: str, note: str = ""):
            if math.isnan(measured):
                met = "n/a"
            else:
                met = (
                    "yes" if (measured <= limit if better == "<=" else measured >= limit) else "no"
                )
            recs.append(
                {
                    "target": target,
                    "measured": measured,
                    "limit": limit,
                    "better": better,
                    "met": met,
                    "note": note,
                }
            )
            out.append(
                [
                    target,
                    f"{measured:.3g}" if not math.isnan(measured) else "n/a",
                    f"{better} {limit:g}",
                    met,
                    note,
                ]
            )

        b = self.summary.get("1_backends")
        if b:
            e2e = b["mujoco"]["end_to_end_s"]["median"]
            note = "solve() wall + validate" + (
                f"; quick mode measured {b['example']}" if b["example"] != "MPA1c" else ""
            )
            add("MPA1c default/MuJoCo incl. validation (s)", e2e, 1.0, "<=", note)
            add("  stretch", e2e, 0.3, "<=", note)
            add(
                "MuJoCo/symbolic solve-time ratio",
                b["ratio_mujoco_over_symbolic"]["solve_s"]["median"],
                2.0,
                "<=",
                "paired per repeat, IPOPT call",
            )
        sw = self.summary.get("7_sweep", {})
        if "sweep_s" in sw:
            add(
                "27-example sweep (s)",
                sw["sweep_s"],
                20.0,
                "<=",
                f"the sweep's own time, median of {self.repeats}; wall {sw['wall_s']:.1f} s",
            )
        else:
            add("27-example sweep (s)", float("nan"), 20.0, "<=", "not run (--sweep)")
        hop = self.summary.get("8_contact")
        if hop:
            add(
                "hopper hop, fixed phases, solve (s)",
                hop["solve_s"]["median"],
                10.0,
                "<=",
                f"{hop['iterations']} iterations (target <= 150); validation "
                f"{hop['validate_s']['median']:.1f} s, {hop['verdict']}",
            )
        sc = self.summary.get("3_scaling")
        if sc:
            for key, val in sc.items():
                if isinstance(val, dict) and "fit" in val:
                    f = val["fit"]
                    add(
                        f"growth exponent {key} (ipopt_s)",
                        f["exponent_solve_s"],
                        1.3,
                        "<=",
                        f"N={','.join(map(str, f['fitted_n']))}",
                    )
        s2 = self.summary.get("2_slsqp", {})
        if "N=16" in s2:
            add(
                "SLSQP/IPOPT time at N=16",
                s2["N=16"]["speed_ratio_slsqp_over_ipopt"]["median"],
                20.0,
                ">=",
                "same symbolic NLP",
            )
        else:
            add("SLSQP/IPOPT time at N=16", float("nan"), 20.0, ">=", "N=16 not run (quick)")
        self.summary["targets"] = recs
        self.say(
            table(
                "targets (reported, not asserted)",
                ["target", "measured", "target", "met", "note"],
                out,
            )
        )

    # ------------------------------------------------------------------ output
    def write(self, quiet: bool = False) -> None:
        """bench.csv (raw rows) and bench.json (meta, raw rows, summary, targets)."""
        out = Path(self.args.out)
        fields: list[str] = []
        for r in self.rows:
            fields += [k for k in r if k not in fields]
        csv_path, json_path = out / "bench.csv", out / "bench.json"
        with open(csv_path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fields)
            w.writeheader()
            w.writerows(self.rows)
        self.summary.setdefault("files", {}).update(csv=str(csv_path), json=str(json_path))
        doc = {"meta": self.summary.get("meta", {}), "summary": self.summary, "raw": self.rows}
        json_path.write_text(json.dumps(doc, indent=1, default=_json_default))
        (out / "bench_summary.txt").write_text("\n".join(self.text) + "\n")
        if quiet:
            return
        self.say(
            f"\nwrote {csv_path}, {json_path}, {out / 'bench_summary.txt'}"
            + (f", {self.summary['files']['plot']}" if "plot" in self.summary["files"] else "")
        )


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


# ----------------------------------------------------------------------------- profiling hooks
@contextlib.contextmanager
def profiled_solve() -> Iterator[tuple[dict[str, dict[str, float]], list]]:
    """Time stc_mj.dynamics.inverse's evaluation functions; keep the solvers ca.nlpsol builds.

    MujocoResidual looks these functions up in its module at call time, so replacing the module
    attributes is enough; public functions named like a Hessian are wrapped too, and the C
    kernel's methods (stc_mj.dynamics.native.Kernel, recorded as native_<method>). Per function:
    calls / seconds / points for outermost calls made inside the IPOPT call, nested_calls for
    calls made from another wrapped function (their time is in the caller's), outside_calls /
    outside_s for calls elsewhere in solve() (NLP build, unpacking).
    """
    names = ["residuals", "residual_jacobian_blocks"]
    names += [
        n
        for n in dir(residual_module)
        if "hess" in n.lower()
        and not n.startswith("_")
        and callable(getattr(residual_module, n))
        and not isinstance(getattr(residual_module, n), type)
    ]
    originals = {n: getattr(residual_module, n) for n in names if hasattr(residual_module, n)}
    methods = ("residuals", "jacobian_blocks", "hessian_blocks")
    kernel_methods = {m: getattr(native_module.Kernel, m) for m in methods}
    keys = ("calls", "seconds", "points", "nested_calls", "outside_calls", "outside_s")
    record: dict[str, dict[str, float]] = {
        n: dict.fromkeys(keys, 0) for n in [*originals, *(f"native_{m}" for m in methods)]
    }
    state = {"depth": 0, "in_ipopt": False}

    def wrap(name: str, fn: Callable) -> Callable:
        def timed(*args: Any, **kwargs: Any) -> Any:
            outer = state["depth"] == 0
            state["depth"] += 1
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                state["depth"] -= 1
                rec = record[name]
                if not state["in_ipopt"]:
                    if outer:
                        rec["outside_calls"] += 1
                        rec["outside_s"] += elapsed
                elif not outer:
                    rec["nested_calls"] += 1
                else:
                    rec["calls"] += 1
                    rec["seconds"] += elapsed
                    # z (nz, npts): the first 2-D array (after m, d; or after the kernel)
                    z = next((a for a in args if isinstance(a, np.ndarray) and a.ndim == 2), None)
                    if z is not None:
                        rec["points"] += int(z.shape[1])

        return timed

    class SolverProxy:
        """Delegates to a CasADi solver; marks the time spent inside its call."""

        def __init__(self, solver: Any):
            self.solver = solver

        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            state["in_ipopt"] = True
            try:
                return self.solver(*args, **kwargs)
            finally:
                state["in_ipopt"] = False

        def __getattr__(self, attr: str) -> Any:
            return getattr(self.solver, attr)

    original_nlpsol = ca.nlpsol
    built: list = []

    def capture(*args: Any, **kwargs: Any) -> Any:
        proxy = SolverProxy(original_nlpsol(*args, **kwargs))
        built.append(proxy)
        return proxy

    for n, fn in originals.items():
        setattr(residual_module, n, wrap(n, fn))
    for n, fn in kernel_methods.items():
        setattr(native_module.Kernel, n, wrap(f"native_{n}", fn))
    ca.nlpsol = capture
    try:
        yield record, built
    finally:
        ca.nlpsol = original_nlpsol
        for n, fn in originals.items():
            setattr(residual_module, n, fn)
        for n, fn in kernel_methods.items():
            setattr(native_module.Kernel, n, fn)


# ----------------------------------------------------------------------------- main
SECTIONS: dict[str, Callable[[Bench], None]] = {
    "1": Bench.backends,
    "2": Bench.slsqp,
    "3": Bench.scaling,
    "4": Bench.warm,
    "5": Bench.breakdown,
    "6": Bench.drake,
    "7": Bench.sweep,
    "8": Bench.contact,
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="1 repeat and the smallest sizes (the smoke test)"
    )
    ap.add_argument("--repeats", type=int, help="runs per configuration (default 5; quick 1)")
    ap.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        help=f"folder for bench.csv, bench.json, bench_scaling.png (default {DEFAULT_OUT})",
    )
    ap.add_argument(
        "--scaling-backends",
        default="mujoco",
        help="comma-separated backends for section 3 (mujoco,symbolic)",
    )
    ap.add_argument("--sections", default="1,2,3,4,5,6,7,8", help="which sections to run")
    ap.add_argument(
        "--warm-meshes",
        metavar="COARSE,FINE",
        help="section 4's partitions (default 8,32; e.g. 64,256)",
    )
    ap.add_argument("--sweep", action="store_true", help="section 7: time the full sweep")
    ap.add_argument(
        "--drake",
        action="store_true",
        help="section 6: the lamp in Drake's DirectCollocation, if pydrake imports",
    )
    args = ap.parse_args(argv)
    if args.repeats is None:
        args.repeats = 1 if args.quick else 5
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    for be in args.scaling_backends.split(","):
        if be.strip() not in ("mujoco", "symbolic"):
            ap.error(f"--scaling-backends: unknown backend '{be}'; accepted: mujoco, symbolic")
    for s in args.sections.split(","):
        if s.strip() not in SECTIONS:
            ap.error(f"--sections: unknown section '{s}'; accepted: {', '.join(SECTIONS)}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    bench = Bench(args)
    import scipy

    meta = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "quick": args.quick,
        "repeats": args.repeats,
        "omp_num_threads": os.environ["OMP_NUM_THREADS"],
        "python": platform.python_version(),
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus",
        "casadi": ca.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    bench.summary["meta"] = meta
    bench.say(
        f"stc_mj bench: {'quick, ' if args.quick else ''}{args.repeats} repeat(s) per "
        f"configuration; OMP_NUM_THREADS=1 (also OPENBLAS/MKL) set for the whole process before "
        f"numpy was imported; casadi {ca.__version__}, numpy {np.__version__}, scipy "
        f"{scipy.__version__}, {meta['machine']}. Times: wall s (perf_counter); ipopt_s = the "
        f"IPOPT call only (Solution.solve_seconds), solve()_wall_s = the whole solve() "
        f"including NLP build."
    )
    start = time.perf_counter()
    for be in ("mujoco", "symbolic"):  # warm-up (imports, caches): not recorded
        solve(get_example("MPA1a", backend=be))
    bench.say(f"warm-up solves (not recorded): {time.perf_counter() - start:.2f} s")
    chosen = [s.strip() for s in args.sections.split(",")]
    for key in SECTIONS:
        if key in chosen:
            try:
                SECTIONS[key](bench)
            except Exception as exc:  # noqa: BLE001 - keep the other sections' measurements
                bench.summary[f"error_section_{key}"] = f"{type(exc).__name__}: {exc}"
                bench.say(f"\n== section {key} failed: {type(exc).__name__}: {exc}")
            bench.write(quiet=True)  # partial results survive an interrupted run
    bench.targets()
    meta["total_s"] = time.perf_counter() - start
    bench.say(f"\nbench total: {meta['total_s']:.1f} s")
    bench.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
