"""Sweeps under faults, with real processes: a pool worker killed with -9, Ctrl-C / SIGTERM /
kill -9 of the sweep itself, and Dask clusters (scheduler and workers started by the `dask`
command line) that are unreachable, not Dask, lose their workers, or run in another folder.

Examples are slowed inside the sweep's processes by a script that wraps
stc_mj.thesis.sweep._solve_and_write with a sleep: spawned pool workers re-run that script as
their __mp_main__, and Dask workers load it with --preload.
"""

from __future__ import annotations

import contextlib
import csv
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from stc_mj.cli import main

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

NAMES = ["MPA1a", "MTB1a", "MPA2a", "MTC1a", "MPA3a", "MTB2a"]

SCRIPT = """\
import sys, time
import stc_mj.thesis.dask_sweep as dask_sweep
import stc_mj.thesis.sweep as sweep

# Dask imports a preload several times: wrap the original only once.
_solve = sweep.__dict__.setdefault("_unslowed", sweep._solve_and_write)


def _slow(task, row):
    time.sleep({delay})
    return _solve(task, row)


sweep._solve_and_write = _slow
dask_sweep.CONNECT_TIMEOUT_S = {connect}
dask_sweep.NO_WORKERS_TIMEOUT_S = {no_workers}

if __name__ == "__main__":
    from stc_mj.cli import main

    sys.exit(main(sys.argv[1:]))
"""


def _script(tmp_path: Path, delay: float, connect: float = 10.0, no_workers: float = 30.0):
    path = tmp_path / "slow_sweep.py"
    path.write_text(SCRIPT.format(delay=delay, connect=connect, no_workers=no_workers))
    return path


class Sweep:
    """`stc-mj sweep ARGS` in its own process (and session), via the slowing script."""

    def __init__(self, tmp_path: Path, args: list[str], delay: float = 1.5, cwd=None, **kw):
        self.err = tmp_path / "stderr.txt"
        script = _script(tmp_path, delay, **kw)
        self.seen: set[int] = set()
        with self.err.open("w") as err:
            self.proc = subprocess.Popen(
                [sys.executable, str(script), "sweep", *args],
                stdout=subprocess.DEVNULL,
                stderr=err,
                cwd=cwd or tmp_path,
                start_new_session=True,
            )

    def workers(self) -> list[int]:
        """The sweep's live pool workers now (remembered, to be killed if they outlive it)."""
        pids = _workers(self.proc.pid)
        self.seen.update(pids)
        return pids

    def stderr(self) -> str:
        return self.err.read_text()

    def wait_for_progress(self, done: int, timeout: float = 60.0) -> None:
        def seen() -> bool:
            assert self.proc.poll() is None, f"the sweep ended early: {self.stderr()}"
            return f"[{done}/" in self.stderr()

        _until(seen, timeout, f"[{done}/...] in stderr")

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def cleanup(self) -> None:
        if self.proc.poll() is None:
            self.workers()
            self.proc.kill()
            self.proc.wait()
        for pid in self.seen:  # orphans, if a test failed; only if still a spawned worker
            with contextlib.suppress(OSError):
                if _stat(pid) and b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    os.kill(pid, signal.SIGKILL)


def _until(cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if got := cond():
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, ppid) of a live process, None if it is gone (or a zombie)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if fields[0] in "ZX" else (fields[0], int(fields[1]))


def _workers(parent: int) -> list[int]:
    """The live multiprocessing-spawned children of parent."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{d}/cmdline").read_bytes()
        except OSError:
            continue
        st = _stat(int(d))
        if st is not None and st[1] == parent and b"spawn_main" in cmdline:
            out.append(int(d))
    return out


def _folders(out: Path) -> set[str]:
    return {p.name for p in out.iterdir() if p.is_dir()} if out.exists() else set()


@contextlib.contextmanager
def _sweep(tmp_path, args, **kw):
    s = Sweep(tmp_path, args, **kw)
    try:
        yield s
    finally:
        s.cleanup()


def test_duplicate_examples_are_refused(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["sweep", "--examples", "MPA1a,MTB1a,MPA1a", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "stc-mj: --examples lists MPA1a twice"
    assert not out.exists()


@pytest.mark.parametrize(
    "address, says",
    [
        ("", "empty"),
        ("  ", "empty"),
        ("ucx://127.0.0.1:8786", "protocol ucx:// is not supported"),
        ("tls://127.0.0.1:8786", "protocol tls:// is not supported"),
        ("127.0.0.1", "expected tcp://HOST:PORT"),
    ],
)
def test_bad_dask_addresses_are_refused_in_one_line(tmp_path, capsys, address, says):
    out = tmp_path / "x"
    args = ["sweep", "--examples", "MPA1a", "--out", str(out), "--dask-scheduler", address]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # nothing ran locally


@pytest.mark.slow
def test_a_killed_pool_worker_is_an_error_row_and_the_rest_run(tmp_path):
    out = tmp_path / "sweep"
    args = ["--examples", ",".join(NAMES), "--out", str(out), "--workers", "2"]
    with _sweep(tmp_path, args) as s:
        s.wait_for_progress(1)
        # Both workers run equal tasks (1.5 s of sleep each) in step: wait half a task so the
        # victim is in the middle of one, not between writing its folder and reporting it.
        time.sleep(0.75)
        victim = s.workers()[0]
        os.kill(victim, signal.SIGKILL)  # as the OOM killer would
        assert s.wait(timeout=60) == 4, s.stderr()  # an error row: Status.FAILED
        assert "Traceback" not in s.stderr()
        rows = list(csv.DictReader((out / "results.csv").open()))
        assert [r["name"] for r in rows] == NAMES
        errors = [r for r in rows if r["status"] == "error"]
        assert len(errors) == 1, [r["error"] for r in errors]
        assert "worker died (signal 9" in errors[0]["error"]
        assert sum(r["status"] == "converged" for r in rows) == len(NAMES) - 1
        assert (out / "report.md").exists()
        assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no half-written run
        assert _folders(out) == {r["name"] for r in rows if r["status"] != "error"} | {"figures"}
        assert not s.workers()


def _interrupt(s: Sweep, how: str) -> None:
    if how == "ctrl-c":  # the terminal signals the whole foreground process group
        os.killpg(s.proc.pid, signal.SIGINT)
    else:
        s.proc.send_signal(signal.SIGINT if how == "sigint" else signal.SIGTERM)


@pytest.mark.slow
@pytest.mark.parametrize("how", ["sigint", "ctrl-c", "sigterm"])
def test_an_interrupted_sweep_stops_and_says_what_it_wrote(tmp_path, how):
    out = tmp_path / "sweep"
    args = ["--examples", ",".join(NAMES), "--out", str(out), "--workers", "2"]
    with _sweep(tmp_path, args) as s:
        s.wait_for_progress(1)
        workers = s.workers()
        _interrupt(s, how)
        assert s.wait(timeout=20) == 130, s.stderr()
        err = s.stderr()
        assert "no result was written" not in err and "Traceback" not in err
        m = re.search(
            r"sweep interrupted; (\d+) of 6 run folders written in (\S+) \(([^)]*)\)", err
        )
        assert m, err
        written = set(m[3].split(", "))
        assert int(m[1]) == len(written) and Path(m[2]) == out
        assert "not run: " in err and "no results.csv or report.md written" in err
        _until(lambda: not any(_stat(p) for p in workers), 5, "the workers to stop")
        time.sleep(2.0)  # nothing queued runs on
        assert _folders(out) == written
        assert not [p for p in out.iterdir() if p.name.startswith(".")]
        assert not (out / "results.csv").exists()


@pytest.mark.slow
def test_workers_stop_when_the_sweep_is_killed(tmp_path):
    out = tmp_path / "sweep"
    args = ["--examples", ",".join(NAMES), "--out", str(out), "--workers", "2"]
    with _sweep(tmp_path, args) as s:
        s.wait_for_progress(1)
        workers = s.workers()
        assert len(workers) == 2
        s.proc.kill()
        s.proc.wait()
        _until(lambda: not any(_stat(p) for p in workers), 5, "orphaned workers to stop")
        before = _folders(out)
        time.sleep(2.5)
        assert _folders(out) == before
        assert len(before) < len(NAMES)


# --- Dask: a real scheduler and workers, as separate processes --------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask(*args: str, cwd: Path, log: Path) -> subprocess.Popen:
    with log.open("w") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "dask", *args],
            cwd=cwd,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=10)


@contextlib.contextmanager
def _cluster(tmp_path: Path, preload: Path | None = None):
    """A scheduler on 127.0.0.1 and one single-threaded worker (working in its own folder)."""
    from dask.distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    wdir = tmp_path / "worker_cwd"
    wdir.mkdir()
    procs = [
        _dask(
            *("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"),
            cwd=tmp_path,
            log=tmp_path / "scheduler.log",
        )
    ]
    try:
        _until(lambda: _connects(port), 30, "the scheduler")
        extra = ["--preload", str(preload)] if preload else []
        procs.append(
            _dask(
                *("worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard"),
                *("--local-directory", str(wdir / "dask"), *extra),
                cwd=wdir,
                log=tmp_path / "worker.log",
            )
        )
        with Client(address, timeout=20) as c:
            c.wait_for_workers(1, timeout=40)
        yield address, procs, wdir
    finally:
        _stop(procs)


def _connects(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.slow
def test_dask_with_a_relative_out_writes_where_the_client_runs(tmp_path):
    client = tmp_path / "client"
    client.mkdir()
    with _cluster(tmp_path) as (address, _, wdir):
        args = ["--examples", "MPA1a,MTB1a", "--out", "rel", "--dask-scheduler", address]
        with _sweep(tmp_path, args, delay=0.0, cwd=client) as s:
            assert s.wait(timeout=90) == 0, s.stderr()
    assert (client / "rel" / "MTB1a" / "summary.json").exists()
    assert (client / "rel" / "results.csv").exists()
    assert not (wdir / "rel").exists()


@pytest.mark.slow
def test_a_port_that_is_not_dask_fails_in_one_line(tmp_path):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []  # accepts and never answers, like a wrong service

    def accept():
        with contextlib.suppress(OSError):
            while True:
                held.append(server.accept()[0])

    threading.Thread(target=accept, daemon=True).start()
    address = f"127.0.0.1:{server.getsockname()[1]}"
    try:
        out = tmp_path / "sweep"
        args = ["--examples", "MPA1a", "--out", str(out), "--dask-scheduler", address]
        with _sweep(tmp_path, args, delay=0.0, connect=2.0) as s:
            assert s.wait(timeout=40) == 2, s.stderr()
            err = s.stderr().strip().splitlines()
        assert len(err) == 1 and f"no Dask scheduler answered at tcp://{address}" in err[0]
    finally:
        server.close()
        for c in held:
            c.close()


@pytest.mark.slow
def test_dask_without_workers_ends_with_an_error(tmp_path):
    preload = _script(tmp_path, delay=2.0).rename(tmp_path / "slow_preload.py")
    out = tmp_path / "sweep"
    with _cluster(tmp_path, preload=preload) as (address, procs, _):
        args = ["--examples", "MPA1a,MTB1a,MPA2a", "--out", str(out), "--dask-scheduler", address]
        with _sweep(tmp_path, args, delay=0.0, no_workers=3.0) as s:
            s.wait_for_progress(1)
            os.killpg(procs[1].pid, signal.SIGKILL)  # the only worker
            assert s.wait(timeout=40) == 2, s.stderr()
            err = s.stderr().strip().splitlines()[-1]
    assert err.startswith(f"stc-mj: no Dask workers at {address} for 3 s; 1 of 3 run folders")
    assert "not run: " in err
