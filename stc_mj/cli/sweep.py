"""The `sweep` command: solve and validate many examples in parallel, then write a report."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from pathlib import Path

from ..options import BACKENDS, TRANSCRIPTIONS
from ..outcome import EXIT_INTERRUPTED, Status
from ..runs import check_writable
from ..thesis.examples import MODES, examples


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    """Add `sweep` (many examples into one folder, with a report) to the subparsers."""
    w = sub.add_parser("sweep", help="solve and validate many examples; write a report")
    pick = w.add_mutually_exclusive_group(required=True)
    pick.add_argument("--examples", help="comma-separated names, e.g. MPA1a,MTB2c")
    pick.add_argument("--all", action="store_true", help="all 27 examples (+ MPA1 at N=64, 128)")
    w.add_argument("--mode", choices=list(MODES), default="default")
    w.add_argument(
        "--out",
        required=True,
        help="sweep folder: one run folder per example (with Dask, shared with the workers)",
    )
    w.add_argument("--transcription", choices=list(TRANSCRIPTIONS), default="hermite_simpson")
    w.add_argument("--backend", choices=list(BACKENDS), default="mujoco")
    w.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    w.add_argument(
        "--dask-scheduler", metavar="ADDRESS", help="run on this Dask cluster (tcp://HOST:PORT)"
    )
    w.add_argument("--no-scaling", action="store_true", help="skip the MPA1 N=64,128 runs")
    w.add_argument("--overwrite", action="store_true")


def _progress(done, total, row) -> None:
    print(
        f"[{done}/{total}] {row['name']}: {row.get('status')} "
        f"{row.get('verdict') or row.get('error', '')} ({row['wall_s']:.1f} s)",
        file=sys.stderr,
        flush=True,
    )


def _write_report(rows, out: Path, args, wall: float) -> None:
    """results.csv, the figures and report.md in the sweep folder."""
    from ..thesis.report import figures, markdown, write_csv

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


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM raises KeyboardInterrupt meanwhile, so a killed sweep stops its workers too."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _names(args) -> list[str]:
    """The examples to run; ValueError for a name given twice."""
    if args.all:
        return list(examples())
    names = [n.strip() for n in args.examples.split(",")]
    for k, n in enumerate(names):
        if n in names[:k]:
            raise ValueError(f"--examples lists {n} twice")
    return names


def sweep_command(args) -> int:
    """`stc-mj sweep`: run the examples, write the report, print a line; the exit code."""
    from ..thesis.dask_sweep import check_scheduler_address
    from ..thesis.sweep import SweepInterrupted

    if not 1 <= args.workers <= 64:
        raise ValueError(f"--workers must be in [1, 64] (got {args.workers})")
    if args.dask_scheduler is not None:
        check_scheduler_address(args.dask_scheduler)  # refuses "", ucx://, ... at once
    out = Path(args.out).expanduser().absolute()  # Dask workers have other working folders
    with _sigterm_interrupts():
        try:
            return _sweep(args, out)
        except SweepInterrupted as exc:
            print(f"stc-mj: {exc}", file=sys.stderr)
            return EXIT_INTERRUPTED


def _sweep(args, out: Path) -> int:
    """Run the sweep into out and write its report; the exit code."""
    import time

    from ..thesis.sweep import run_sweep, tasks_for

    names = _names(args)
    check_writable(out, overwrite=args.overwrite)
    tasks = tasks_for(
        names,
        args.mode,
        out,
        scaling=args.all and not args.no_scaling,
        transcription=args.transcription,
        backend=args.backend,
    )
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    rows = run_sweep(
        tasks, workers=args.workers, dask_scheduler=args.dask_scheduler, progress=_progress
    )
    wall = time.perf_counter() - start
    try:
        _write_report(rows, out, args, wall)
    except KeyboardInterrupt:
        print(
            f"stc-mj: interrupted while writing the report; the {len(rows)} runs are done and "
            f"their folders are in {out}, results.csv or report.md may be missing",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    conv = sum(r.get("status") == "converged" for r in rows)
    real = sum(r.get("verdict") == "realisable" for r in rows)
    print(
        f"sweep: {len(rows)} runs in {wall:.1f} s; {conv} converged, {real} realisable; "
        f"report {out / 'report.md'}"
    )
    return 0 if all(r.get("status") != "error" for r in rows) else Status.FAILED.exit_code
