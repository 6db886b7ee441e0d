"""Sweeps killed at random moments (SIGINT, SIGTERM, SIGKILL), with real processes: every run
folder of the sweep is, after each kill, a complete verified run (the earlier one or a newer
one), what the process said is on disk, and once the next sweep has run no temporary is left.
(50 single solves killed the same way: tests/test_safety.py.)"""

from __future__ import annotations

import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stc_mj import load_run
from stc_mj.folders import folder_kind

STC_MJ = [sys.executable, "-m", "stc_mj.cli"]
EXAMPLES = "MPA1a,MPA2a"


def _sweep(cwd: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*STC_MJ, "sweep", "--examples", EXAMPLES, "--out", "S", "--workers", "2", *extra],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _runs(sweep: Path) -> dict[str, bytes]:
    """Every run folder of the sweep, verified (load_run checks the manifest), by name."""
    out = {}
    for p in sorted(sweep.iterdir()):
        if p.is_dir() and not p.name.startswith(".") and p.name != "figures":
            load_run(p)  # raises for anything incomplete or changed
            out[p.name] = (p / "solution.npz").read_bytes()
    return out


@pytest.mark.slow
def test_five_sweeps_killed_at_random_moments(tmp_path):
    rng = random.Random(5)
    first = _sweep(tmp_path)
    assert first.wait(timeout=600) == 0, first.stderr.read()  # type: ignore[union-attr]
    before = _runs(tmp_path / "S")
    assert set(before) == {"MPA1a", "MPA2a"}
    signals = [signal.SIGINT, signal.SIGTERM, signal.SIGKILL, signal.SIGINT, signal.SIGKILL]
    for trial, sig in enumerate(signals):
        started = time.time() - 1.0  # file times may be rounded down
        p = _sweep(tmp_path, "--overwrite")
        time.sleep(rng.uniform(0.5, 5.0))
        p.send_signal(sig)
        code = p.wait(timeout=120)
        err = p.stderr.read()  # type: ignore[union-attr]
        time.sleep(1.0)  # workers die with their parent (PR_SET_PDEATHSIG)
        assert folder_kind(tmp_path / "S") == "sweep", (trial, sig, err)
        now = _runs(tmp_path / "S")  # complete runs only: old or new, never half-written
        assert set(now) <= {"MPA1a", "MPA2a"}, (trial, now)
        if code == 130:  # it said which folders it wrote: those are new, the others are not
            assert "Traceback" not in err, err
            if "interrupted while writing the report" in err:  # every run done, all new
                assert f"the {len(now)} runs are done" in err, err
                written = set(now)
            else:
                assert "run folders written" in err, err
                said = re.search(r"run folders written in \S+ \(([^)]*)\)", err)
                written = set(said.group(1).split(", ")) if said else set()
            for name in now:
                fresh = (tmp_path / "S" / name / "summary.json").stat().st_mtime >= started
                assert fresh == (name in written), (trial, sig, name, err)
        else:
            assert code in (0, -signal.SIGKILL, -signal.SIGTERM, -signal.SIGINT), (code, err)
    final = _sweep(tmp_path, "--overwrite")
    assert final.wait(timeout=600) == 0, final.stderr.read()  # type: ignore[union-attr]
    after = _runs(tmp_path / "S")
    assert set(after) == {"MPA1a", "MPA2a"}
    leftovers = [p.name for p in (tmp_path / "S").rglob(".*")] + [
        p.name for p in tmp_path.iterdir() if p.name.startswith(".")
    ]
    assert leftovers == [], leftovers  # no temporary, no lock, after the next start
