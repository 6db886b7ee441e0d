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
    w.add_argument(
        "--refine-check",
        action="store_true",
        help="also solve every example at twice its partitions (warm-started) and report how "
        "much the schedule and the motion change (the mesh-convergence check)",
    )
    w.add_argument(
        "--reports",
        action="store_true",
        help="every run folder gets its figures and report.html, linked from report.md "
        "(about 2 s per run)",
    )
    again = w.add_mutually_exclusive_group()
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the sweep in --out (its run folders not in this sweep are removed)",
    )
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in --out: keep its verified finished examples, run the rest",
    )


class _Progress:
    """The sweep's lines on stderr: each run as it starts and as it ends, with the runs still
    going ("running: MTC3c, MTB1c")."""

    def __init__(self, labels: list[str]) -> None:
        self.labels = labels
        self.running: list[str] = []

    def _now(self) -> str:
        return f"; running: {', '.join(self.running)}" if self.running else ""

    def started(self, i: int) -> None:
        self.running.append(self.labels[i])
        print(f"[start] {self.labels[i]}{self._now()}", file=sys.stderr, flush=True)

    def done(self, done: int, total: int, row: dict) -> None:
        if row["name"] in self.running:
            self.running.remove(row["name"])
        print(
            f"[{done}/{total}] {row['name']}: {row.get('status')} "
            f"{row.get('verdict') or row.get('error', '')} ({row['wall_s']:.1f} s)" + self._now(),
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


def _say(text: str) -> None:
    print(f"stc-mj: {text}", file=sys.stderr, flush=True)


def _sweep(args, out: Path) -> int:
    """Run the sweep into out (holding its lock throughout) and write its report; the exit code.

    The sweep's manifest is written first ("complete": false: a killed sweep is still a sweep
    folder) and again at the end, with the checksums of the report's files."""
    from ..folders import output_lock, read_manifest, write_sweep_manifest
    from ..thesis.sweep import check_sweep_folder, clear_report, sweep_settings, tasks_for

    names = _names(args)
    settings = sweep_settings(args.mode, args.transcription, args.backend)

    def check() -> None:
        check_sweep_folder(out, overwrite=args.overwrite, resume=args.resume, settings=settings)

    check()
    tasks = tasks_for(
        names,
        args.mode,
        out,
        scaling=args.all and not args.no_scaling,
        transcription=args.transcription,
        backend=args.backend,
        reports=args.reports,
        refine=args.refine_check,
    )
    info = dict(settings=settings, tasks=[t.label for t in tasks])
    with output_lock(out):
        check()  # as it is now, under the lock
        previous = read_manifest(out)
        out.mkdir(parents=True, exist_ok=True)
        write_sweep_manifest(out, complete=False, **info)
        clear_report(out, previous)
        rows, kept, wall = _run_rows(args, tasks)
        try:
            _write_report(rows, out, args, wall)
        except KeyboardInterrupt:
            print(
                f"stc-mj: interrupted while writing the report; the {len(rows)} runs are done "
                f"and their folders are in {out}, results.csv or report.md may be missing",
                file=sys.stderr,
            )
            return EXIT_INTERRUPTED
        _handle_stale_runs(args, out, tasks)
        write_sweep_manifest(out, complete=True, **info)
    _print_summary(rows, len(kept), wall, out)
    return 0 if all(r.get("status") != "error" for r in rows) else Status.FAILED.exit_code


def _run_rows(args, tasks: list) -> tuple[list[dict], dict[int, dict], float]:
    """The rows of tasks (those kept by --resume, the rest run), the kept ones (index -> row)
    and the seconds taken."""
    import time

    from ..thesis.sweep import resume_rows, run_sweep

    start = time.perf_counter()
    kept = resume_rows(tasks, _say) if args.resume else {}
    for row in kept.values():
        print(
            f"[kept] {row['name']}: {row.get('status')} {row.get('verdict')} "
            "(finished earlier, checksums verified; not run again)",
            file=sys.stderr,
            flush=True,
        )
    todo = [i for i in range(len(tasks)) if i not in kept]
    shown = _Progress([tasks[i].label for i in todo])
    ran = (
        run_sweep(
            [tasks[i] for i in todo],
            workers=args.workers,
            dask_scheduler=args.dask_scheduler,
            progress=shown.done,
            started=shown.started,
        )
        if todo
        else []
    )
    rows = [kept[i] if i in kept else ran[todo.index(i)] for i in range(len(tasks))]
    return rows, kept, time.perf_counter() - start


def _handle_stale_runs(args, out: Path, tasks: list) -> None:
    """With --overwrite remove the run folders in out not in this sweep; else name them."""
    from ..thesis.sweep import remove_stale_runs, stale_runs

    if args.overwrite:
        if removed := remove_stale_runs(out, tasks, _say):
            _say(f"removed the run folders not in this sweep: {', '.join(removed)}")
    elif stale := [p.name for p in stale_runs(out, tasks)]:
        _say(
            f"{out} also holds run folders not in this sweep ({', '.join(stale)}); they "
            "are not in results.csv (--overwrite removes them)"
        )


def _print_summary(rows: list[dict], kept: int, wall: float, out: Path) -> None:
    """Print the sweep's one-line summary on stdout."""
    conv = sum(r.get("status") == "converged" for r in rows)
    real = sum(r.get("verdict") == "realisable" for r in rows)
    again = f" ({kept} kept from before)" if kept else ""
    print(
        f"sweep: {len(rows)} runs{again} in {wall:.1f} s; {conv} converged, {real} realisable; "
        f"report {out / 'report.md'}"
    )
