"""The `solve` and `validate` commands: their arguments, their runs and what they print."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Iterator
from pathlib import Path

from ..folders import output_lock
from ..options import BACKENDS, GUESSES, HESSIANS, LOWER_BOUNDS, MIDPOINT_CTRLS, TRANSCRIPTIONS
from ..outcome import EXIT_NOT_REALISABLE, Status, Verdict
from ..runs import check_writable, save_run, update_run
from ..thesis.examples import MODES, get_example
from .args import add_threshold_args, ipopt_option, number_list, thresholds


def add_solve_parser(sub: argparse._SubParsersAction) -> None:
    """Add `solve` (a thesis example or a scenario, into a run folder) to the subparsers."""
    s = sub.add_parser("solve", help="solve a thesis example or a scenario; write a run folder")
    src = s.add_mutually_exclusive_group()
    src.add_argument("--example", help="thesis example name (default MPA1c)")
    src.add_argument("--scenario", metavar="FILE.toml", help="scenario file (see README)")
    s.add_argument("--out", help="run folder (default runs/NAME)")
    s.add_argument(
        "--transcription",
        choices=list(TRANSCRIPTIONS),
        help="default hermite_simpson (or the scenario's)",
    )
    s.add_argument("--partitions", type=int, help="mesh intervals (default: the example's)")
    s.add_argument("--backend", choices=list(BACKENDS), help="default mujoco")
    s.add_argument("--mode", choices=list(MODES), help="examples only; default 'default'")
    s.add_argument("--max-iter", type=int, help="IPOPT iterations at most (default 1000)")
    s.add_argument("--tol", type=float, help="IPOPT tolerance (default 1e-6)")
    s.add_argument(
        "--hessian",
        choices=list(HESSIANS),
        help="IPOPT's Hessian: auto (= exact; default), exact, limited-memory (L-BFGS)",
    )
    s.add_argument(
        "--guess",
        choices=list(GUESSES),
        help="initial guess (default auto: the thesis's for the objective)",
    )
    s.add_argument(
        "--ctrl-guess",
        type=number_list,
        metavar="U[,U...]",
        help="the controls' starting values, one per actuator or one for all (default 0)",
    )
    s.add_argument(
        "--midpoint-ctrl",
        choices=list(MIDPOINT_CTRLS),
        help="Hermite-Simpson's midpoint controls: auto (default: linear without contact "
        "phases in the default mode, else free), free, or linear (the mean of the ends)",
    )
    s.add_argument(
        "--ctrl-rate-weight",
        type=float,
        metavar="W",
        help="weight of the control-rate cost, reported apart from the objective (default: "
        "5e-7 x the answer's objective for a path objective, solved again from the answer; "
        "else 0)",
    )
    s.add_argument(
        "--lower-bound",
        choices=list(LOWER_BOUNDS),
        help="try (default): first look for a motion with every control at 0 where that is the "
        "exact optimum (power, force, effort), and return it or the controls at 0 that a path "
        "objective does not need; off: solve as stated",
    )
    s.add_argument(
        "--ipopt",
        type=ipopt_option,
        action="append",
        metavar="NAME=VALUE",
        help="an IPOPT option (repeatable), e.g. --ipopt mu_init=1e-9",
    )
    s.add_argument(
        "--warm-start",
        metavar="RUN_DIR",
        help="start from an earlier run (any mesh: coarse-to-fine works)",
    )
    s.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    s.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")
    s.add_argument(
        "--progress",
        action="store_true",
        help="a progress line on stderr at most once a second once a solve runs past 2 s "
        "(default: when stderr is a terminal)",
    )
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.add_argument("--no-validate", action="store_true", help="skip the MuJoCo replay verdict")
    s.add_argument(
        "--no-report", action="store_true", help="do not write report.html into the run folder"
    )
    s.add_argument(
        "--no-reference", action="store_true", help="skip the unpowered-flight reference solve"
    )
    s.add_argument(
        "--refine-check",
        action="store_true",
        help="solve again at twice the partitions (warm-started) and report how much the "
        "schedule and the motion change",
    )
    add_threshold_args(s)


def add_validate_parser(sub: argparse._SubParsersAction) -> None:
    """Add `validate` (replay a run folder or a thesis table) to the subparsers."""
    v = sub.add_parser("validate", help="replay a run folder (or a thesis table) in MuJoCo")
    v.add_argument("run_dir", nargs="?", help="run folder written by solve")
    v.add_argument(
        "--thesis-table",
        metavar="NAME",
        help="validate the thesis's published solution NAME instead",
    )
    v.add_argument("--out", help="run folder for --thesis-table (default runs/thesis-NAME)")
    v.add_argument("--overwrite", action="store_true")
    v.add_argument(
        "--no-reference", action="store_true", help="skip the unpowered-flight reference solve"
    )
    add_threshold_args(v)


def _validate_into(sol, args, *, reference: bool, refine=None):
    """(validation, unpowered reference or None, a function writing them and the refinement
    check, if any, into a folder)."""
    from ..validation import unpowered_reference, validate, write_validation

    th = thresholds(args)
    v = validate(
        sol, thresholds=th, timestep=args.replay_timestep, integrator=args.replay_integrator
    )
    ref = unpowered_reference(sol, th, validation=v) if reference else None
    return v, ref, lambda folder: write_validation(v, folder, reference=ref, refine=refine)


def _print_validation(v, ref=None) -> None:
    from ..validation.replay import replay_steps

    print(
        f"  verdict: {v.verdict} (replay {v.replay.integrator}, dt {replay_steps(v.replay)} s; "
        f"max {'base' if 'x0' in v.max_abs_deviation else 'position'} "
        f"{v.max_base_deviation_m:.3g} m, max angle {v.max_angle_deviation_deg:.3g} "
        f"deg, amplification {v.amplification:.3g}x)".replace("nanx", "n/a")
    )
    for r in v.reasons:
        print(f"    - {r}")
    if ref is not None:
        print(f"    - {ref.summary}")


def _verdict_keys(v, ref=None) -> dict:
    d = v.to_dict()
    keys = ("verdict", "max_base_deviation_m", "max_angle_deviation_deg", "amplification")
    reasons = d["reasons"] + ([ref.summary] if ref is not None else [])
    return {k: d[k] for k in keys} | {"verdict_reasons": reasons, "feedback": d["feedback"]}


def _progress(args, scenario):
    """The command line's heartbeat (nlp.progress.Heartbeat), or None: off with --quiet or
    --verbose (IPOPT prints its own), on with --progress or when stderr is a terminal."""
    from ..nlp.progress import Heartbeat

    if args.quiet or args.verbose or not (args.progress or sys.stderr.isatty()):
        return None
    return Heartbeat(scenario.problem.name)


def _print_solution(sol, out, on_bounds: dict) -> None:
    p, o = sol.problem, sol.options
    print(f"{p.name}: {sol.status} ({sol.ipopt_status}) - {sol.message}")
    print(
        f"  transcription {o.transcription}, {o.partitions} partitions, backend {o.backend}, "
        f"mode {p.mode}"
    )
    print(
        f"  iterations {sol.iterations}, objective {sol.objective:.6g}, {sol.solve_seconds:.2f} s"
    )
    print(
        f"  max constraint violation {sol.violation_text},"
        f" max dynamics residual {sol.max_dynamics_residual:.3g} N or N.m"
    )
    if sol.trajectory.ctrl.size:
        stiffness = sol.model.controls_are_stiffness
        unit = "stiffness, N.m/rad" if stiffness else "ctrl"
        print(
            f"  control range {sol.trajectory.ctrl.min():.4g} .. "
            f"{sol.trajectory.ctrl.max():.4g} ({unit})"
        )
        from ..nlp.resolution import describe_bounds

        for line in describe_bounds(on_bounds):
            print(f"  note: {line}")
    if sol.free_durations:
        print(f"  phases as solved: {free_phases_text(sol)}")
    for row in sol.impact_table():
        parts = ", ".join(f"{s} {math.hypot(*v):.3g}" for s, v in row["impulse_Ns"].items())
        print(f"  landing at {row['t_s']:.4g} s with an impact: floor impulse {parts} N.s")
    print(f"  written to {out}")


def free_phases_text(sol) -> str:
    """'stance 0-0.304 s (free 0.3..0.7, on its bound), stance 0.304-0.404 s, ...'."""
    parts, start = [], 0.0
    for ph, nominal in zip(sol.phases, sol.problem.phases, strict=True):
        end = start + ph.duration
        text = f"{ph.kind} {start:.4g}-{end:.4g} s"
        if nominal.free:
            lo, hi = nominal.min_duration, nominal.max_duration
            at = " at its bound" if min(abs(ph.duration - lo), abs(ph.duration - hi)) < 1e-6 else ""
            text += f" (free {lo:g}..{hi:g}{at})"
        parts.append(text)
        start = end
    return ", ".join(parts)


def _options_overrides(args) -> dict:
    """The SolveOptions fields the command line sets (flag --x-y is field x_y, see
    options.FLAGS)."""
    from ..options import FLAGS

    out = {}
    for field in FLAGS:
        value = getattr(args, field, None)
        if value is not None:
            out[field] = value
    if "ipopt" in out:
        out["ipopt"] = dict(out["ipopt"])
    return out


def _scenario(args):
    """The Scenario from --example or --scenario, with the command line's overrides."""
    overrides = _options_overrides(args)
    if args.scenario:
        from ..scenario import load_scenario

        if args.mode:
            raise ValueError("--mode is for examples; a scenario sets mode in its file")
        scenario = load_scenario(args.scenario)
    else:
        scenario = get_example(args.example or "MPA1c", mode=args.mode or "default")
    guess = overrides.get("ctrl_guess")
    if guess is not None and len(guess) == 1:  # one value for every actuator
        overrides["ctrl_guess"] = guess * len(scenario.problem.ctrl_lower)
    return scenario.replace(**overrides)


def default_out(name: str) -> Path:
    """runs/NAME for a problem without --out; a name that would leave runs/ is refused."""
    bad = not name or name in (".", "..") or any(c in name for c in "/\\\0")
    if bad or Path(name).is_absolute():
        raise ValueError(
            f"name {name!r} cannot name a run folder inside runs/ (no '/', '\\', '..' or empty "
            "name); rename it or pass --out"
        )
    return Path("runs") / name


def solve_command(args) -> int:
    """`stc-mj solve`: solve, validate, write the run folder, print; returns the exit code.
    The output folder is locked for the whole command: a second writer is refused (exit 5)."""
    scenario = _scenario(args)
    out = Path(args.out) if args.out else default_out(scenario.problem.name)
    check_writable(out, overwrite=args.overwrite)
    thresholds(args)  # bad thresholds are refused before the solve
    if args.replay_timestep is not None and args.replay_timestep > 0:
        from ..validation.replay import check_replay_size

        check_replay_size(scenario.problem.duration, args.replay_timestep)
    with output_lock(out), reporting_written(out):
        return _solve_locked(args, scenario, out)


@contextlib.contextmanager
def reporting_written(out: Path) -> Iterator[None]:
    """An interrupt inside the block says whether `out` now holds a new result ("interrupted
    after the result was written to OUT") or not (the default line). What is on disk decides,
    not where the interrupt landed: a signal held through the folder's swap is delivered as it
    ends, and one may land between the swap and the lines after it. Entered with out's lock
    held, so a new folder at `out` is this command's."""
    before = _identity(out)
    try:
        yield
    except KeyboardInterrupt as exc:
        if not isinstance(exc, Interrupted) and _identity(out) != before:
            raise Interrupted(f"interrupted after the result was written to {out}") from None
        raise


def _identity(folder: Path) -> tuple[int, int] | None:
    """The (device, inode) of folder, None if there is none: a swapped-in folder is a new inode
    (it was made while the old one still existed)."""
    try:
        st = folder.stat()
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino


def _solve_locked(args, scenario, out: Path) -> int:
    from ..nlp.solve import solve

    problem = scenario.problem
    warm = None
    if args.warm_start:
        from ..runs import load_run

        warm = load_run(args.warm_start)
        if not warm.success:
            print(f"stc-mj: note: warm start from a run that is {warm.status}", file=sys.stderr)
    notes = list(problem.model.notes)
    for note in notes:
        print(f"stc-mj: note: {note}", file=sys.stderr)
    if args.refine_check:
        from ..validation.refine import check_refinable

        check_refinable(scenario.options.partitions)  # before the solve, not after it
    sol = solve(scenario, verbose=args.verbose, warm=warm, progress=_progress(args, scenario))
    refine = None
    if args.refine_check and sol.success:
        from ..validation.refine import refine_check

        refine = refine_check(sol)
    v = ref = extra = None
    if not args.no_validate:
        v, ref, extra = _validate_into(sol, args, reference=not args.no_reference, refine=refine)
    from ..nlp.resolution import controls_on_bounds

    summary = (_verdict_keys(v, ref) if v else {}) | {"model_notes": notes}
    on_bounds = summary["controls_on_bounds"] = controls_on_bounds(sol)
    if refine is not None:
        summary["refine_check"] = refine.to_dict()
    save_run(
        sol,
        out,
        overwrite=args.overwrite,
        extra=_with_report(extra, sol, args),
        summary_extra=summary,
        lock=False,
    )
    _print_solution(sol, out, on_bounds)
    if refine is not None:
        print(f"  {refine.summary}")
    if v is not None:
        _print_validation(v, ref)
    return Status(sol.status).exit_code


def _with_report(extra, sol, args):
    """The files solve adds to the run folder being written: the validation's (extra), then
    report.html unless --no-report (it reads them: viewer/report.py)."""
    if args.no_report:
        return extra

    def write(folder: Path) -> None:
        from ..viewer.report import write_report_into

        if extra is not None:
            extra(folder)
        try:
            write_report_into(folder, sol)
        except Exception as exc:  # a page that cannot be drawn never costs the result
            if args.debug:
                raise
            first = (str(exc).splitlines() or [type(exc).__name__])[0]
            print(f"stc-mj: note: report.html not written: {first}", file=sys.stderr)

    return write


class Interrupted(KeyboardInterrupt):
    """An interrupt whose message says what is on disk (the default: nothing was written)."""


def validate_command(args) -> int:
    """`stc-mj validate`: replay a run folder or a thesis table; returns the exit code."""
    from ..runs import load_run
    from ..thesis.tables import table_solution

    if args.thesis_table:
        sol = table_solution(args.thesis_table)
        out = Path(args.out or f"runs/thesis-{args.thesis_table}")
        check_writable(out, overwrite=args.overwrite)
        with output_lock(out), reporting_written(out):
            v, ref, extra = _validate_into(sol, args, reference=not args.no_reference)
            save_run(
                sol,
                out,
                overwrite=args.overwrite,
                extra=extra,
                summary_extra=_verdict_keys(v, ref),
                lock=False,
            )
            _print_validated(sol, v, ref, out)
    elif args.run_dir:
        out = Path(args.run_dir)
        load_run(out)  # a damaged, changed or incomplete folder is refused before the lock
        with output_lock(out), reporting_written(out):
            sol = load_run(out)
            v, ref, extra = _validate_into(sol, args, reference=not args.no_reference)
            update_run(out, extra, lock=False)  # validation files as one set, swapped in
            _print_validated(sol, v, ref, out)
    else:
        raise ValueError("give a run folder or --thesis-table NAME")
    return 0 if v.verdict is Verdict.REALISABLE else EXIT_NOT_REALISABLE


def _print_validated(sol, v, ref, out: Path) -> None:
    print(f"{sol.problem.name}: solution {sol.status}; {sol.message}")
    _print_validation(v, ref)
    print(f"  written to {out}")
