"""Sweeps: solve and validate many examples, each in its own run folder, on a local process
pool or a Dask cluster. One failing example never stops the others: its row says why.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from .examples import thesis_example
from .resume import (
    check_sweep_folder,
    clear_report,
    kept_row,
    recorded_settings,
    remove_stale_runs,
    resume_rows,
    stale_runs,
    sweep_settings,
)

SCALING_PARTITIONS = (64, 128)  # extra MPA1 meshes for the time-vs-partitions figure


class SweepTask(Protocol):
    """What the pool and Dask need of a task (a thesis example's Task, a check case): see Task."""

    @property
    def label(self) -> str:
        """The task's name, and its run folder's."""
        ...

    @property
    def out_dir(self) -> str:
        """The folder of its run folder; "" when it writes none."""
        ...

    def run(self) -> dict:
        """The task's row; never raises for the task's own failure."""
        ...

    def base_row(self) -> dict:
        """The row's fields known before running."""
        ...


@dataclass(frozen=True)
class Task:
    """One example to solve: the run folder is out_dir / label.

    The pool and Dask run any task with the same four members: `label`, `out_dir` (the folder
    of its run folder out_dir / label; "" when it writes none), `run()` (its row; never raises)
    and `base_row()` (the row's fields known before running, for a task whose worker died).
    """

    example: str
    mode: str
    out_dir: str
    transcription: str = "hermite_simpson"
    backend: str = "mujoco"
    partitions: int | None = None
    reports: bool = False  # the run folder gets its figures and report.html (about 2 s more)
    refine: bool = False  # also solve at twice the partitions and compare (validation/refine.py)

    @property
    def label(self) -> str:
        """The run folder's name: the example, with -N<partitions> when the mesh is overridden."""
        return self.example if self.partitions is None else f"{self.example}-N{self.partitions}"

    def run(self) -> dict:
        """Solve, validate and write the run folder: the results row (run_task)."""
        return run_task(self)

    def base_row(self) -> dict:
        """The row's fields known before solving (the task and the thesis's results)."""
        return _task_row(self)

    def scenario(self):
        """The thesis example's Scenario with this task's mode, mesh, transcription, backend."""
        from .examples import get_example

        return get_example(
            self.example,
            mode=self.mode,
            transcription=self.transcription,
            backend=self.backend,
            partitions=self.partitions,
        )


def tasks_for(
    names: Iterable[str],
    mode: str,
    out_dir: str | Path,
    *,
    scaling: bool = False,
    transcription: str = "hermite_simpson",
    backend: str = "mujoco",
    reports: bool = False,
    refine: bool = False,
) -> list[Task]:
    """One task per example name (unknown or repeated names raise at once); scaling adds MPA1c
    meshes; reports: every run folder gets its figures and report.html; refine: every example
    is also solved at twice its partitions (the mesh-convergence check).
    """
    names = list(names)
    for k, n in enumerate(names):
        thesis_example(n)  # unknown names fail here, before anything runs
        if n in names[:k]:
            raise ValueError(f"example {n} is listed twice (each has one run folder)")
    out = [
        Task(n, mode, str(out_dir), transcription, backend, None, reports, refine) for n in names
    ]
    if scaling:  # the scaling meshes are there for time against partitions: not refined
        out += [
            Task("MPA1c", mode, str(out_dir), transcription, backend, n, reports)
            for n in SCALING_PARTITIONS
        ]
    return out


def run_task(task: Task) -> dict:
    """Solve, validate and write one run folder; never raises (an error becomes the row)."""
    row = _task_row(task)
    start = time.perf_counter()
    try:
        row.update(_solve_and_write(task, row))
        if task.partitions is None:
            row.update(_thesis_table_row(task.example))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - one example's failure is its row, not the sweep's
        row.update(_error_row(exc))
    row["wall_s"] = time.perf_counter() - start
    return row


def _task_row(task: Task) -> dict:
    """The row's fields known before solving: the task and the thesis's reported results."""
    ex = thesis_example(task.example)
    return {
        "name": task.label,
        "example": task.example,
        "objective": ex.objective,
        "mode": task.mode,
        "transcription": task.transcription,
        "backend": task.backend,
        "thesis_status": ex.thesis_status,
        "thesis_objective": ex.thesis_objective,
        "thesis_cpu_s": ex.thesis_cpu_s,
        "thesis_iterations": ex.thesis_iterations,
    }


def solution_fields(sol) -> dict:
    """The results row's fields that come from the Solution (the same for a run made now and
    one kept by --resume)."""
    return dict(
        status=sol.status.value,
        ipopt_status=sol.ipopt_status,
        iterations=sol.iterations,
        objective_value=sol.objective,
        objective_node_sum=sol.objective_node_sum,
        max_violation=sol.max_constraint_violation,
        solve_s=sol.solve_seconds,
    )


def _solve_and_write(task: Task, row: dict) -> dict:
    """Solve and validate the task, write its run folder; the row's result fields.

    row["partitions"] is set as soon as the scenario is built, so an error row still has it.
    """
    from ..nlp.solve import solve
    from ..runs import save_run
    from ..validation import unpowered_reference, validate, write_validation

    scenario = task.scenario()
    row["partitions"] = scenario.options.partitions
    sol = solve(scenario)
    v = validate(sol)
    ref = unpowered_reference(sol, validation=v) if task.partitions is None else None
    refine = None
    if task.refine and sol.success:
        from ..validation.refine import refine_check

        refine = refine_check(sol)
    folder = Path(task.out_dir) / task.label

    def extra(d: Path) -> None:
        write_validation(v, d, plots=task.reports, reference=ref, refine=refine)
        if task.reports:  # the page reads the files just written; no strip (no GL needed)
            from ..viewer.report import write_report_into

            write_report_into(d, sol, strip=False)

    save_run(sol, folder, overwrite=True, extra=extra, summary_extra={"verdict": v.verdict.value})
    return (
        solution_fields(sol)
        | dict(
            verdict=v.verdict.value,
            max_base_dev_m=v.max_base_deviation_m,
            max_angle_dev_deg=v.max_angle_deviation_deg,
            interval_base_m=v.max_interval_error["base_m"],
            interval_angle_deg=v.max_interval_error["angle_deg"],
            amplification=v.amplification,
            feedback="" if v.feedback is None else ("tracked" if v.feedback.tracked else "lost"),
            max_stiffness=float(sol.trajectory.ctrl.max()),
            unpowered_exists=ref.exists if ref is not None else "",
            unpowered_objective=ref.objective if ref is not None and ref.exists else "",
            run_dir=str(folder),
            error="",
        )
        | refine_fields(None if refine is None else refine.to_dict())
    )


def refine_fields(refine: dict | None) -> dict:
    """The results row's mesh-convergence fields from validation.json's refine_check record
    (blank when the check was not run)."""
    if not refine:
        return {}
    return dict(
        refine_partitions=refine["partitions"][1],
        refine_schedule_rms=refine["schedule_rms"],
        refine_schedule_max=refine["schedule_max"],
        refine_position_m=refine["max_position_m"],
        refine_angle_deg=refine["max_angle_deg"],
        mesh_converged=bool(refine["converged"]),
    )


def _thesis_table_row(example: str) -> dict:
    """The thesis's published table of the example, validated the same way ({} if none)."""
    from ..validation import validate
    from .tables import table_names, table_solution

    if example not in table_names():
        return {}
    ts = table_solution(example)
    tv = validate(ts)
    return dict(
        thesis_verdict=tv.verdict.value,
        thesis_base_dev_m=tv.max_base_deviation_m,
        thesis_angle_dev_deg=tv.max_angle_deviation_deg,
        thesis_max_omega_h=float(tv.resolution.omega_h.max()),
        thesis_residual=ts.max_dynamics_residual,
        thesis_max_stiffness=float(ts.trajectory.ctrl.max()),
    )


def _error_row(exc: Exception) -> dict:
    """The row's fields for a task that raised exc (call inside its except block)."""
    return dict(
        status="error",
        verdict="",
        error=f"{type(exc).__name__}: {exc}",
        traceback=traceback.format_exc(limit=3),
    )


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM via the CLI) during a sweep, after the queued examples were cancelled
    and the local workers stopped; rows maps each finished task's index to its row.
    """

    def __init__(
        self, tasks: Sequence[SweepTask], rows: dict[int, dict], since: float, note: str
    ) -> None:
        self.tasks, self.rows = tasks, rows
        super().__init__(_stopped_message("sweep interrupted", tasks, rows, since, note))


class NoWorkersError(ConnectionError):
    """The Dask cluster had no workers for too long; the queued examples were cancelled."""

    def __init__(
        self, message: str, tasks: Sequence[SweepTask], rows: dict[int, dict], since: float
    ) -> None:
        self.tasks, self.rows = tasks, rows
        super().__init__(_stopped_message(message, tasks, rows, since, ""))


def _stopped_message(
    what: str, tasks: Sequence[SweepTask], rows: dict[int, dict], since: float, note: str
) -> str:
    """One line: which run folders this sweep wrote before it stopped (those of its rows, and
    any written since `since` whose row was lost in the stop), and what did not run.
    """

    def written_now(t: SweepTask) -> bool:
        summary = Path(t.out_dir, t.label, "summary.json")
        return summary.exists() and summary.stat().st_mtime >= since

    def wrote(i: int) -> bool:
        return bool(rows[i].get("run_dir")) if i in rows else written_now(tasks[i])

    written = [t.label for i, t in enumerate(tasks) if wrote(i)]
    failed = [t.label for i, t in enumerate(tasks) if i in rows and not wrote(i)]
    unrun = [t.label for i, t in enumerate(tasks) if i not in rows and not wrote(i)]
    where = f" in {Path(tasks[0].out_dir)}" if tasks else ""
    parts = [f"{what}; {len(written)} of {len(tasks)} run folders written{where}"]
    parts[0] += f" ({', '.join(written)})" if written else ""
    parts += [f"failed: {', '.join(failed)}"] if failed else []
    parts += [f"not run: {', '.join(unrun)}"] if unrun else []
    parts += [note] if note else []
    return "; ".join(parts + ["no results.csv or report.md written"])


def run_sweep(
    tasks: Sequence[SweepTask],
    *,
    workers: int = 2,
    dask_scheduler: str | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    connect_timeout: float | None = None,
    no_workers_timeout: float | None = None,
    started: Callable[[int], None] | None = None,
) -> list[dict]:
    """Run tasks in parallel; rows come back in the order of tasks.

    progress(done, total, row) is called as each task finishes, started(index) as one starts
    (locally when a worker takes it; on Dask when the scheduler has given it to a worker, seen
    within about a second).

    Locally, a worker process that dies (e.g. killed by the OOM killer) makes its task an error
    row and is replaced; workers stop when this process dies. On Dask, the scheduler must answer
    within connect_timeout seconds (default CONNECT_TIMEOUT_S; else ConnectionError), and a
    cluster with no workers for no_workers_timeout seconds (default NO_WORKERS_TIMEOUT_S) ends
    the sweep (NoWorkersError). Ctrl-C cancels the queued tasks,
    stops the local workers and raises SweepInterrupted, which says which folders were written.
    """
    from .dask_sweep import (
        CONNECT_TIMEOUT_S,
        NO_WORKERS_TIMEOUT_S,
        _NoWorkers,
        _run_dask,
        check_scheduler_address,
    )
    from .pool import _run_local

    rows: dict[int, dict] = {}
    since = time.time() - 1.0  # file times may be rounded down

    def done(i: int, row: dict) -> None:
        rows[i] = row
        if progress:
            progress(len(rows), len(tasks), row)

    def begin(i: int) -> None:
        if started:
            started(i)

    note = ""
    try:
        if dask_scheduler is not None:
            note = "examples already running on Dask workers may still write their folders"
            _run_dask(
                tasks,
                check_scheduler_address(dask_scheduler, inproc=True),
                done,
                CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout,
                NO_WORKERS_TIMEOUT_S if no_workers_timeout is None else no_workers_timeout,
                begin,
            )
        elif workers <= 1:
            for i, t in enumerate(tasks):
                begin(i)
                done(i, t.run())
        else:
            _run_local(tasks, workers, done, begin)
    except SweepInterrupted:
        raise
    except KeyboardInterrupt:
        raise SweepInterrupted(tasks, rows, since, note) from None
    except _NoWorkers as exc:
        raise NoWorkersError(str(exc), tasks, rows, since) from None
    return [rows[i] for i in range(len(tasks))]


__all__ = [
    "SCALING_PARTITIONS",
    "NoWorkersError",
    "SweepInterrupted",
    "SweepTask",
    "solution_fields",
    "Task",
    "check_sweep_folder",
    "clear_report",
    "kept_row",
    "recorded_settings",
    "remove_stale_runs",
    "resume_rows",
    "run_sweep",
    "run_task",
    "stale_runs",
    "sweep_settings",
    "tasks_for",
]
