"""Sweeps on a Dask cluster: the address checked, the scheduler asked who it is within a
timeout, results gathered to the client's folder, a cluster without workers ended in bounded
time."""

from __future__ import annotations

import asyncio
import concurrent.futures as cf
import contextlib
import os
import threading
import time
from dataclasses import replace
from pathlib import Path

from .sweep import SweepTask

CONNECT_TIMEOUT_S = 10.0  # a Dask scheduler must answer within this
NO_WORKERS_TIMEOUT_S = 30.0  # a Dask sweep ends after this long without any worker


def check_scheduler_address(address: str, *, inproc: bool = False) -> str:
    """The Dask scheduler address as tcp://HOST:PORT; ValueError for an empty one, another
    protocol (ucx://, tls://: not supported here) or a missing or bad port. inproc allows the
    inproc:// address of a cluster in this process (distributed's LocalCluster(processes=False)).
    """
    addr = address.strip()
    if not addr:
        raise ValueError("the Dask scheduler address is empty: give tcp://HOST:PORT or HOST:PORT")
    scheme, sep, rest = addr.partition("://")
    if not sep:
        scheme, rest = "tcp", addr
    if scheme == "inproc" and inproc:
        return addr
    if scheme != "tcp":
        raise ValueError(
            f"Dask scheduler {addr}: protocol {scheme}:// is not supported "
            "(give tcp://HOST:PORT or HOST:PORT)"
        )
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"Dask scheduler {addr}: expected tcp://HOST:PORT or HOST:PORT")
    return f"tcp://{rest}"


# --- Dask ---------------------------------------------------------------------------------


class _NoWorkers(Exception):
    """The Dask cluster had no workers for too long (run_sweep adds the rows done)."""


async def _identity(address: str, timeout: float) -> dict:
    from distributed.comm.core import connect

    comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def _check_scheduler(address: str, timeout: float) -> None:
    """ConnectionError unless a Dask scheduler answers at address within timeout seconds
    (distributed's Client alone waits for minutes on a port that is open but not Dask's).
    """
    with cf.ThreadPoolExecutor(1) as ex:  # its own event loop, whatever the caller runs
        try:
            info = ex.submit(asyncio.run, _identity(address, timeout)).result(timeout + 5)
        except Exception as exc:  # noqa: BLE001 - any failure to talk is "not reachable"
            why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise ConnectionError(
                f"no Dask scheduler answered at {address} within {timeout:g} s ({why})"
            ) from None
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        raise ConnectionError(f"{address} answered but is not a Dask scheduler")


def _run_dask(
    tasks, address, done, connect_timeout: float, no_workers_timeout: float, started=None
) -> None:
    """Run tasks on the Dask scheduler at address, polling for results and for live workers
    (and, once a second, for the tasks the scheduler has given to workers: started(i))."""
    from dask.distributed import Client

    if not address.startswith("inproc://"):
        _check_scheduler(address, connect_timeout)
    # Workers run in their own working directory: give them absolute run folders.
    tasks = [replace(t, out_dir=os.path.abspath(t.out_dir)) if t.out_dir else t for t in tasks]
    with Client(address, timeout=connect_timeout, set_as_default=False) as client:
        futures = {client.submit(_run_task, t, pure=False): i for i, t in enumerate(tasks)}
        pending = set(futures)
        index = {f.key: i for f, i in futures.items()}
        begun: set[int] = set()

        def announce(i: int) -> None:
            if started is not None and i not in begun:
                begun.add(i)
                started(i)

        seen = next_check = time.monotonic()
        try:
            while pending:
                for f in [f for f in pending if f.done()]:
                    pending.discard(f)
                    announce(futures[f])  # a run that ended between two polls
                    done(futures[f], _dask_row(f, tasks[futures[f]]))
                now = time.monotonic()
                if pending and now >= next_check:
                    next_check = now + 1.0
                    if _n_workers(client):
                        seen = now
                    elif now - seen > no_workers_timeout:
                        raise _NoWorkers(
                            f"no Dask workers at {address} for {no_workers_timeout:g} s"
                        )
                    if started is not None:
                        for i in sorted(_processing(client, index) - begun):
                            announce(i)
                time.sleep(0.1)
        except BaseException:
            _cancel(client, list(pending))
            raise


def _run_task(task) -> dict:
    """What a Dask worker runs: the task's own run() (a thesis example, a check case)."""
    return task.run()


def _cancel(client, futures: list) -> None:
    """Cancel the futures on the cluster, waiting at most a few seconds for the scheduler."""

    def cancel() -> None:
        with contextlib.suppress(Exception):
            client.cancel(futures, force=True)

    t = threading.Thread(target=cancel, name="stc-mj-dask-cancel", daemon=True)
    t.start()
    t.join(5.0)


def _n_workers(client) -> int:
    """How many workers the scheduler has now (0 if it does not answer)."""
    try:
        return len(client.nthreads(callback_timeout=5))
    except Exception:  # noqa: BLE001 - a scheduler that does not answer has no workers for us
        return 0


def _processing(client, index: dict) -> set[int]:
    """Indices of the tasks the scheduler has handed to workers (an empty set if it does not
    answer: the progress display is not worth failing the sweep for)."""
    try:  # with a timeout, as _n_workers: Client.processing() itself has none
        processing = client.sync(client.scheduler.processing, workers=None, callback_timeout=5)
    except Exception:  # noqa: BLE001
        return set()
    return {index[k] for keys in processing.values() for k in keys if k in index}


def _dask_row(future, task: SweepTask) -> dict:
    """The task's row from a finished Dask future: its result, or an error row saying why."""
    if future.status == "finished":
        row = future.result()
        if row.get("run_dir") and not Path(row["run_dir"], "summary.json").exists():
            row |= dict(
                status="error",
                error=f"run folder {row['run_dir']} is not visible here: --out must be a "
                "folder this machine and the Dask workers share, at the same path",
            )
        return row
    try:
        future.result(timeout=5)
        why = f"Dask task {future.status}"
    except Exception as exc:  # noqa: BLE001 - the task's failure, or why Dask cancelled it
        why = f"{type(exc).__name__}: {exc}" if str(exc) else f"Dask task {future.status}"
    return task.base_row() | dict(status="error", verdict="", error=why, wall_s=0.0)
