"""Command line: `stc-mj solve | validate | sweep | examples | view | render | plot`.

Exit codes: solve: 0 converged; 1 suboptimal; 3 infeasible; 4 failed (the verdict is printed and
saved, not folded into the code). validate: 0 realisable; 6 not realisable or diverged. Both:
2 bad command line or input; 5 output folder refused; 7 no graphics (view/render: no OpenGL
context or display, or the media extra missing); 130 interrupted.
Errors are one line on stderr (traceback with --debug).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .options import BACKENDS, GUESSES, HESSIANS, TRANSCRIPTIONS
from .outcome import (
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NOT_REALISABLE,
    EXIT_OUTPUT,
    STATUS_EXIT,
    ReplayIntegrator,
    Status,
    Verdict,
)
from .runs import check_writable, save_run
from .thesis.examples import MODES, examples, get_example
from .viewer.commands import HANDLERS as VIEWER_HANDLERS
from .viewer.commands import add_commands as add_viewer_commands

EXIT = {s.value: code for s, code in STATUS_EXIT.items()}  # by status name, as printed


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="stc-mj", description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--version", action="version", version=f"stc-mj {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)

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
        type=_number_list,
        metavar="U[,U...]",
        help="the controls' starting values, one per actuator or one for all (default 0)",
    )
    s.add_argument(
        "--ipopt",
        type=_ipopt_option,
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
    s.add_argument("--no-validate", action="store_true", help="skip the MuJoCo replay verdict")
    s.add_argument(
        "--no-reference", action="store_true", help="skip the unpowered-flight reference solve"
    )
    _threshold_args(s)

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
    _threshold_args(v)

    w = sub.add_parser("sweep", help="solve and validate many examples; write a report")
    pick = w.add_mutually_exclusive_group(required=True)
    pick.add_argument("--examples", help="comma-separated names, e.g. MPA1a,MTB2c")
    pick.add_argument("--all", action="store_true", help="all 27 examples (+ MPA1 at N=64, 128)")
    w.add_argument("--mode", choices=list(MODES), default="default")
    w.add_argument("--out", required=True, help="sweep folder: one run folder per example")
    w.add_argument("--transcription", choices=list(TRANSCRIPTIONS), default="hermite_simpson")
    w.add_argument("--backend", choices=list(BACKENDS), default="mujoco")
    w.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    w.add_argument("--dask-scheduler", metavar="ADDRESS", help="run on this Dask cluster")
    w.add_argument("--no-scaling", action="store_true", help="skip the MPA1 N=64,128 runs")
    w.add_argument("--overwrite", action="store_true")

    add_viewer_commands(sub)

    f = sub.add_parser("model", help="write the MJCF of a chain of cylinders (a figure)")
    f.add_argument("--links", type=int, required=True, help="number of links, >= 1")
    f.add_argument("--length", required=True, help="m, comma-separated, one per link")
    f.add_argument("--radius", required=True, help="m, one per link (or one for all)")
    f.add_argument("--density", help="kg/m^3, one per link (or one for all)")
    f.add_argument("--mass", help="kg, one per link (instead of --density)")
    f.add_argument("--no-spring", default="", help="comma-separated joint numbers without spring")
    f.add_argument("--out", required=True, help="MJCF file to write")

    i = sub.add_parser(
        "inspect", help="what stc_mj reads from an MJCF model: joints, actuators, sites, notes"
    )
    i.add_argument("model", help="MJCF file, or pkg:PACKAGE/path/in/it.xml")

    e = sub.add_parser("examples", help="list the thesis's examples, or export one as a scenario")
    e.add_argument("--export", metavar="NAME", help="print example NAME as a scenario file")
    e.add_argument("--mode", choices=list(MODES), default="default")
    return ap


def _number_list(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got '{text}'"
        ) from None


def _ipopt_option(text: str) -> tuple[str, object]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    for kind in (int, float):
        try:
            return name.strip(), kind(value)
        except ValueError:
            pass
    return name.strip(), value.strip()


def _threshold_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("verdict thresholds")
    g.add_argument(
        "--max-base-deviation",
        type=float,
        default=0.01,
        metavar="M",
        help="largest base-point deviation over the flight, m (default 0.01)",
    )
    g.add_argument(
        "--max-angle-deviation",
        type=float,
        default=1.0,
        metavar="DEG",
        help="largest absolute-angle deviation over the flight, deg (default 1)",
    )
    g.add_argument("--max-interval-base-error", type=float, default=0.01, metavar="M")
    g.add_argument("--max-interval-angle-error", type=float, default=1.0, metavar="DEG")
    g.add_argument(
        "--max-omega-h",
        type=float,
        default=1.0,
        help="spring natural frequency x step above which it is unresolved",
    )
    g.add_argument(
        "--replay-timestep",
        type=float,
        metavar="S",
        help="physics step of the replay; must divide the mesh step",
    )
    g.add_argument(
        "--replay-integrator",
        choices=[i.value for i in ReplayIntegrator],
        default="rk4",
        help="the replay's integrator: MuJoCo's RK4 (default) or the model's own",
    )


def _thresholds(args):
    from .validation import Thresholds

    return Thresholds(
        args.max_base_deviation,
        args.max_angle_deviation,
        args.max_interval_base_error,
        args.max_interval_angle_error,
        args.max_omega_h,
    )


def _validate_into(sol, args, *, reference: bool):
    """(validation, unpowered reference or None, a function writing both into a folder)."""
    from .validation import unpowered_reference, validate, write_validation

    th = _thresholds(args)
    v = validate(
        sol, thresholds=th, timestep=args.replay_timestep, integrator=args.replay_integrator
    )
    ref = unpowered_reference(sol, th) if reference else None
    return v, ref, lambda folder: write_validation(v, folder, reference=ref)


def _print_validation(v, ref=None) -> None:
    print(
        f"  verdict: {v.verdict} (replay {v.replay.integrator}, dt {v.replay.timestep:.4g} s; "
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


def _inspect(args) -> int:
    """Print the model as stc_mj sees it, and whether it can be used (exit 2 if not)."""
    import mujoco
    import numpy as np

    from .model import load_model
    from .nlp.checks import check_model
    from .scenario import resolve_model_path

    path = resolve_model_path(args.model, Path("."))
    model = load_model(path)
    raw, m = model.written, model.mj
    integrator = mujoco.mjtIntegrator(raw.opt.integrator).name.removeprefix("mjINT_")
    print(f"{path}: nq={m.nq}, nv={m.nv}, nu={m.nu}, timestep {raw.opt.timestep:g} s, {integrator}")
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
        kind = mujoco.mjtJoint(int(m.jnt_type[j])).name.removeprefix("mjJNT_").lower()
        dof = int(m.jnt_dofadr[j])
        rng = f", range {m.jnt_range[j][0]:g}..{m.jnt_range[j][1]:g}" if m.jnt_limited[j] else ""
        passive = [
            f"{label} {x:g}"
            for label, x in (
                ("damping", m.dof_damping[dof]),
                ("stiffness", m.jnt_stiffness[j]),
                ("armature", m.dof_armature[dof]),
            )
            if x
        ]
        print(f"  joint {name}: {kind}{rng}" + (f"; {', '.join(passive)}" if passive else ""))
    for a in range(m.nu):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
        lo, hi = m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else (-np.inf, np.inf)
        print(f"  actuator {name}: gear {m.actuator_gear[a][0]:g}, ctrl in [{lo:g}, {hi:g}]")
    kin = None
    try:
        check_model(model, "mujoco")
        kin = model.kinematics
    except ValueError as exc:
        print(f"  cannot be used: {exc}")
    if kin is not None:
        print(f"  sites: {', '.join(kin.site_names) or 'none'}")
        print(f"  pose coordinates: {', '.join(model.coordinates.names)} (m, deg)")
        if kin.unmodelled_actuators:
            print(f"  objectives power/force unavailable: {kin.unmodelled_actuators}")
    for note in model.notes:
        print(f"  note: {note}")
    return 0 if kin is not None else EXIT_INPUT


def _print_solution(sol, out) -> None:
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
        f"  max constraint violation {sol.max_constraint_violation:.3g} ({sol.worst_constraint}),"
        f" max dynamics residual {sol.max_dynamics_residual:.3g} N.m"
    )
    if sol.trajectory.ctrl.size:
        stiffness = sol.model.controls_are_stiffness
        unit = "stiffness, N.m/rad" if stiffness else "ctrl"
        print(
            f"  control range {sol.trajectory.ctrl.min():.4g} .. "
            f"{sol.trajectory.ctrl.max():.4g} ({unit})"
        )
    print(f"  written to {out}")


def _options_overrides(args) -> dict:
    """The SolveOptions fields the command line sets (flag --x-y is field x_y, see
    options.FLAGS)."""
    from .options import FLAGS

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
        from .scenario import load_scenario

        if args.mode:
            raise ValueError("--mode is for examples; a scenario sets mode in its file")
        scenario = load_scenario(args.scenario)
    else:
        scenario = get_example(args.example or "MPA1c", mode=args.mode or "default")
    guess = overrides.get("ctrl_guess")
    if guess is not None and len(guess) == 1:  # one value for every actuator
        overrides["ctrl_guess"] = guess * len(scenario.problem.ctrl_lower)
    return scenario.replace(**overrides)


def _solve(args) -> int:
    from .nlp.solve import solve

    scenario = _scenario(args)
    problem = scenario.problem
    out = args.out or f"runs/{problem.name}"
    check_writable(Path(out), overwrite=args.overwrite)
    _thresholds(args)  # bad thresholds are refused before the solve
    warm = None
    if args.warm_start:
        from .runs import load_run

        warm = load_run(args.warm_start)
        if not warm.success:
            print(f"stc-mj: note: warm start from a run that is {warm.status}", file=sys.stderr)
    notes = list(problem.model.notes)
    for note in notes:
        print(f"stc-mj: note: {note}", file=sys.stderr)
    sol = solve(scenario, verbose=args.verbose, warm=warm)
    v = ref = extra = None
    if not args.no_validate:
        v, ref, extra = _validate_into(sol, args, reference=not args.no_reference)
    save_run(
        sol,
        out,
        overwrite=args.overwrite,
        extra=extra,
        summary_extra=(_verdict_keys(v, ref) if v else {}) | {"model_notes": notes},
    )
    _print_solution(sol, out)
    if v is not None:
        _print_validation(v, ref)
    return Status(sol.status).exit_code


def _validate(args) -> int:
    from .runs import load_run
    from .thesis.tables import table_solution

    if args.thesis_table:
        sol = table_solution(args.thesis_table)
        out = Path(args.out or f"runs/thesis-{args.thesis_table}")
        check_writable(out, overwrite=args.overwrite)
        v, ref, extra = _validate_into(sol, args, reference=not args.no_reference)
        save_run(
            sol, out, overwrite=args.overwrite, extra=extra, summary_extra=_verdict_keys(v, ref)
        )
    elif args.run_dir:
        out = Path(args.run_dir)
        sol = load_run(out)
        v, ref, extra = _validate_into(sol, args, reference=not args.no_reference)
        extra(out)
    else:
        raise ValueError("give a run folder or --thesis-table NAME")
    print(f"{sol.problem.name}: solution {sol.status}; {sol.message}")
    _print_validation(v, ref)
    print(f"  written to {out}")
    return 0 if v.verdict is Verdict.REALISABLE else EXIT_NOT_REALISABLE


def _sweep(args) -> int:
    import time

    from .thesis.report import figures, markdown, write_csv
    from .thesis.sweep import run_sweep, tasks_for

    out = Path(args.out)
    if not 1 <= args.workers <= 64:
        raise ValueError(f"--workers must be in [1, 64] (got {args.workers})")
    check_writable(out, overwrite=args.overwrite)
    names = list(examples()) if args.all else [n.strip() for n in args.examples.split(",")]
    tasks = tasks_for(
        names,
        args.mode,
        out,
        scaling=args.all and not args.no_scaling,
        transcription=args.transcription,
        backend=args.backend,
    )
    out.mkdir(parents=True, exist_ok=True)

    def progress(done, total, row):
        print(
            f"[{done}/{total}] {row['name']}: {row.get('status')} "
            f"{row.get('verdict') or row.get('error', '')} ({row['wall_s']:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    start = time.perf_counter()
    rows = run_sweep(
        tasks, workers=args.workers, dask_scheduler=args.dask_scheduler, progress=progress
    )
    wall = time.perf_counter() - start
    write_csv(rows, out / "results.csv")
    figs = figures(rows, out)
    where = f"Dask at {args.dask_scheduler}" if args.dask_scheduler else f"{args.workers} processes"
    command = (
        "stc-mj " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("stc-mj") else "stc-mj sweep"
    )
    (out / "report.md").write_text(
        markdown(
            rows, mode=args.mode, wall_s=wall, workers=where, command=command, figure_paths=figs
        )
    )
    conv = sum(r.get("status") == "converged" for r in rows)
    real = sum(r.get("verdict") == "realisable" for r in rows)
    print(
        f"sweep: {len(rows)} runs in {wall:.1f} s; {conv} converged, {real} realisable; "
        f"report {out / 'report.md'}"
    )
    return 0 if all(r.get("status") != "error" for r in rows) else Status.FAILED.exit_code


def _floats(text: str, name: str, n: int) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--{name} must be comma-separated numbers (got '{text}')") from None
    if len(values) == 1:
        values = values * n
    if len(values) != n:
        raise ValueError(
            f"--{name} has {len(values)} values; --links is {n} (one per link, or one for all)"
        )
    return values


def _model(args) -> int:
    from .figure import Figure, write_model

    n = args.links
    if not 1 <= n <= 64:
        raise ValueError(f"--links must be an integer in [1, 64] (got {n})")
    if (args.density is None) == (args.mass is None):
        raise ValueError("give --density (kg/m^3) or --mass (kg), one of the two")
    lengths = _floats(args.length, "length", n)
    radii = _floats(args.radius, "radius", n)
    try:
        off = {int(x) for x in args.no_spring.split(",") if x.strip()}
    except ValueError:
        raise ValueError(
            f"--no-spring must list joint numbers 2..{n} (got '{args.no_spring}')"
        ) from None
    if any(not 2 <= j <= n for j in off):
        raise ValueError(f"--no-spring joints must be in 2..{n} (got {sorted(off)})")
    springs = tuple(j not in off for j in range(2, n + 1)) if n > 1 else None
    if args.mass is not None:
        fig = Figure.from_masses(lengths, radii, _floats(args.mass, "mass", n), springs=springs)
    else:
        fig = Figure(lengths, radii, _floats(args.density, "density", n), springs=springs)
    out = write_model(fig, args.out)
    print(f"wrote {out}: {n} links, {sum(springs or ())} springs")
    return 0


def _examples(args) -> int:
    if args.export:
        from .scenario import example_scenario

        sys.stdout.write(example_scenario(args.export, mode=args.mode))
        return 0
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
    """Run the `stc-mj` command line on argv (default sys.argv[1:]); returns the exit code."""
    args = _parser().parse_args(argv)
    handlers = {
        "solve": _solve,
        "validate": _validate,
        "sweep": _sweep,
        "examples": _examples,
        "model": _model,
        "inspect": _inspect,
    } | VIEWER_HANDLERS
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        print("stc-mj: interrupted; no result was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (FileExistsError, PermissionError) as exc:
        if args.debug:
            raise
        print(f"stc-mj: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    except (ValueError, FileNotFoundError, OSError) as exc:
        if args.debug:
            raise
        print(f"stc-mj: {exc}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
