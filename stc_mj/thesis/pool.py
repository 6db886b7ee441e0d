"""The local sweep pool: one spawned process per worker, one task at a time over a pipe. A
worker that dies (kill -9, the OOM killer) turns its task into an error row and is replaced;
workers stop when the sweep process dies (PR_SET_PDEATHSIG and a parent watch)."""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from pathlib import Path

from .sweep import SweepTask, _error_row

# --- local pool: one spawned process per worker, one task at a time over a pipe -------------


class _Terminated(BaseException):
    """SIGTERM in a pool worker: unwinds the task (save_run removes its temporary folder)."""


_terminating = False  # set by SIGTERM in a pool worker, in case a library swallowed _Terminated


def _on_sigterm(signum, frame) -> None:
    global _terminating
    _terminating = True
    raise _Terminated


def _stop_with_parent(parent_pid: int) -> None:
    """Make this worker end when the sweep process does, even if that is killed with -9."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:  # also where prctl is missing, or the parent died before it
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(3.0)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="stc-mj-parent-watch", daemon=True).start()


def _worker_main(conn: Connection, parent_pid: int) -> None:
    """A pool worker: run (index, task) messages until None, the pipe closes or SIGTERM."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, _on_sigterm)
    _stop_with_parent(parent_pid)
    try:
        while (msg := conn.recv()) is not None:
            i, task = msg
            try:
                row = task.run()
            except Exception as exc:  # noqa: BLE001 - e.g. an unknown example in a hand-made Task
                row = {"name": task.label, "example": getattr(task, "example", ""), "wall_s": 0.0}
                row |= _error_row(exc)
            if _terminating:
                raise _Terminated
            conn.send((i, row))
    except (EOFError, OSError):
        return  # the parent is gone
    except _Terminated:
        _die_by(signal.SIGTERM)
    except KeyboardInterrupt:  # a solve may hold SIGINT itself (nlp/interrupt.py)
        _die_by(signal.SIGINT)


def _die_by(sig: signal.Signals) -> None:
    """End this process by the signal, quietly, so that the parent can say which it was."""
    signal.signal(sig, signal.SIG_DFL)
    os.kill(os.getpid(), sig)


class _Worker:
    """One pool process, its pipe, and the task (index into tasks) it is running, if any."""

    def __init__(self, ctx) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=_worker_main, args=(child, os.getpid()), name="stc-mj-sweep-worker"
        )
        in_main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main else None
        try:
            self.process.start()  # inherits the ignored SIGINT while it imports
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        child.close()
        self.index: int | None = None
        self.started = 0.0

    def assign(self, i: int, task: SweepTask) -> None:
        """Send the task (if the process is gone, that shows as its death, with the task)."""
        self.index, self.started = i, time.perf_counter()
        with contextlib.suppress(OSError):
            self.conn.send((i, task))

    def result(self) -> tuple[int, dict] | None:
        """(index, row) if the task finished, None if the process died; call when ready."""
        try:
            if self.conn.poll():
                return self.conn.recv()
        except (EOFError, OSError):
            pass
        return None


def _died_row(task: SweepTask, exitcode: int | None, wall: float) -> dict:
    """The error row of a task whose worker process died under it."""
    if exitcode is not None and exitcode < 0:
        why = f"worker died (signal {-exitcode}, {signal.Signals(-exitcode).name})"
    else:
        why = f"worker died (exit code {exitcode})"
    if exitcode == -signal.SIGKILL:
        why += "; killed, perhaps for memory"
    _remove_incomplete(task)
    return task.base_row() | dict(status="error", verdict="", error=why, wall_s=wall)


def _remove_incomplete(task: SweepTask) -> None:
    """Remove what save_run left for task when its process was killed (its hidden temporary
    folder and lock file): taking the run folder's lock recovers it (folders.recover)."""
    from ..folders import OutputError, output_lock

    if not task.out_dir:  # a task that writes no run folder left none
        return
    with contextlib.suppress(OutputError, OSError), output_lock(Path(task.out_dir) / task.label):
        pass


def _run_local(
    tasks: Sequence[SweepTask],
    workers: int,
    done: Callable[[int, dict], None],
    started: Callable[[int], None] = lambda i: None,
) -> None:
    """Run tasks on `workers` spawned processes; a dead worker's task becomes an error row.
    started(i) is called as a worker takes task i."""
    ctx = multiprocessing.get_context("spawn")
    queue = deque(range(len(tasks)))
    pool: list[_Worker] = []
    try:
        while queue or any(w.index is not None for w in pool):
            for w in [w for w in pool if w.index is None and not w.process.is_alive()]:
                pool.remove(w)  # died while idle
            while queue and len(pool) < workers:
                pool.append(_Worker(ctx))
            for w in pool:
                if w.index is None and queue:
                    i = queue.popleft()
                    w.assign(i, tasks[i])
                    started(i)
            busy = [w for w in pool if w.index is not None]
            wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=1.0)
            for w in busy:
                if not (w.conn.poll() or not w.process.is_alive()):
                    continue
                if (got := w.result()) is not None:
                    w.index = None
                    done(*got)
                    continue
                w.process.join(timeout=5.0)
                assert w.index is not None
                done(
                    w.index,
                    _died_row(tasks[w.index], w.process.exitcode, time.perf_counter() - w.started),
                )
                pool.remove(w)
    finally:
        try:
            for w in pool:  # rows that arrived with an interrupt are still rows
                if w.index is not None and w.conn.poll() and (got := w.result()) is not None:
                    w.index = None
                    done(*got)
        finally:
            _stop_pool(pool, tasks)


def _stop_pool(pool: list[_Worker], tasks: Sequence[SweepTask]) -> None:
    """Stop the workers: idle ones by message, busy ones (interrupted) by SIGTERM, then -9."""
    for w in pool:
        if w.index is None:
            try:
                w.conn.send(None)
            except OSError:
                pass
        else:
            w.process.terminate()
    deadline = time.monotonic() + 3.0
    for w in pool:
        w.process.join(timeout=max(0.0, deadline - time.monotonic()))
        if w.process.is_alive():
            w.process.kill()
            w.process.join(timeout=5.0)
        if w.index is not None:
            _remove_incomplete(tasks[w.index])
        w.conn.close()
