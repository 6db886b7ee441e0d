"""Command line: `stc-mj solve | examples`.

Exit codes: 0 converged; 1 suboptimal; 3 infeasible; 4 failed; 2 bad command line or input;
5 output folder refused; 130 interrupted. Errors are one line on stderr (traceback with --debug).
"""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .examples import MODES, example_problem, examples
from .problem import BACKENDS
from .solution import check_writable, write_run
from .transcription import TRANSCRIPTIONS

EXIT = {"converged": 0, "suboptimal": 1, "infeasible": 3, "failed": 4}
EXIT_INPUT, EXIT_OUTPUT, EXIT_INTERRUPTED = 2, 5, 130


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="stc-mj", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"stc-mj {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("solve", help="solve a thesis example and write a run folder")
    s.add_argument("--example", default="MPA1c", help="thesis example name (default MPA1c)")
    s.add_argument("--out", help="run folder (default runs/EXAMPLE)")
    s.add_argument("--transcription", default="hermite_simpson", choices=list(TRANSCRIPTIONS))
    s.add_argument("--partitions", type=int, help="mesh intervals (default: the example's)")
    s.add_argument("--backend", default="mujoco", choices=list(BACKENDS))
    s.add_argument("--mode", default="default", choices=list(MODES))
    s.add_argument("--max-iter", type=int, default=1000)
    s.add_argument("--tol", type=float, default=1e-6)
    s.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    s.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")

    sub.add_parser("examples", help="list the thesis's examples")
    return ap


def _print_solution(sol, out) -> None:
    p = sol.problem
    print(f"{p.name}: {sol.status} ({sol.ipopt_status}) - {sol.message}")
    print(
        f"  transcription {p.transcription}, {p.partitions} partitions, backend {p.backend}, "
        f"mode {p.mode}"
    )
    print(
        f"  iterations {sol.iterations}, objective {sol.objective:.6g}, {sol.solve_seconds:.2f} s"
    )
    print(
        f"  max constraint violation {sol.max_constraint_violation:.3g} ({sol.worst_constraint}),"
        f" max dynamics residual {sol.max_dynamics_residual:.3g} N.m"
    )
    print(
        f"  stiffness range {sol.trajectory.ctrl.min():.4g} .. {sol.trajectory.ctrl.max():.4g} "
        "N.m/rad"
    )
    print(f"  written to {out}")


def _solve(args) -> int:
    from .collocation import solve

    problem = example_problem(
        args.example,
        mode=args.mode,
        transcription=args.transcription,
        backend=args.backend,
        partitions=args.partitions,
        max_iter=args.max_iter,
        tol=args.tol,
    )
    out = args.out or f"runs/{args.example}"
    try:
        check_writable(out, overwrite=args.overwrite)
    except FileExistsError as exc:
        print(f"stc-mj: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    sol = solve(problem, verbose=args.verbose)
    write_run(sol, out, overwrite=args.overwrite)
    _print_solution(sol, out)
    return EXIT[sol.status]


def _examples(args) -> int:
    print(
        f"{'name':7} {'objective':10} {'q1,q2,q3 initial (deg)':24} {'N':>3} "
        f"{'thesis status':14} {'objective':>10} {'CPU s':>8} {'iter':>5}"
    )
    for ex in examples().values():
        angles = ",".join(f"{a:g}" for a in ex.initial_angles_deg)
        print(
            f"{ex.name:7} {ex.objective:10} {angles:24} {ex.partitions:>3} "
            f"{ex.thesis_status:14} {ex.thesis_objective:>10.5g} {ex.thesis_cpu_s:>8.2f} "
            f"{ex.thesis_iterations:>5}"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"solve": _solve, "examples": _examples}
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        print("stc-mj: interrupted; no result was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, FileNotFoundError, OSError) as exc:
        if args.debug:
            raise
        print(f"stc-mj: {exc}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
