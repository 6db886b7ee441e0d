"""Sweep folders: recognisable from the start (manifest.json of kind "sweep"), one sweep at a
time, `--resume` after a kill (finished examples kept, verified, the rest run), and
`--overwrite` that replaces only sweeps of stc_mj and removes the run folders a subset leaves.

Real sweeps of cheap examples; the kill and the lock with real processes (test_sweep_faults's
slowing script).
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_sweep_faults import _stat, _sweep, _until

from stc_mj.cli import main
from stc_mj.folders import folder_kind, read_manifest, write_sweep_manifest
from stc_mj.thesis.sweep import Task, kept_row, run_task

THREE = ["MPA1a", "MPA2a", "MTC2a"]
TIMING = {"wall_s", "solve_s"}


def _rows(out: Path) -> list[dict]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _runs(out: Path) -> list[str]:
    """The complete run folders in out (installed with their manifest)."""
    if not out.exists():
        return []
    return sorted(p.name for p in out.iterdir() if (p / "manifest.json").is_file())


def _sweep_args(names, out: Path, *extra: str) -> list[str]:
    return ["sweep", "--examples", ",".join(names), "--out", str(out), "--workers", "1", *extra]


def _fingerprint(folder: Path) -> tuple[bytes, int]:
    """solution.npz's bytes and the folder's inode (save_run swaps in a new folder)."""
    return (folder / "solution.npz").read_bytes(), folder.stat().st_ino


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """A complete sweep of THREE (module-wide: copy it before changing it)."""
    out = tmp_path_factory.mktemp("swept") / "sweep"
    assert main(["sweep", "--examples", ",".join(THREE), "--out", str(out)]) == 0
    return out


def _copy(swept: Path, tmp_path: Path) -> Path:
    out = tmp_path / "sweep"
    shutil.copytree(swept, out)
    return out


# --- what a sweep folder is, and what is refused (no solving) ----------------------------


def test_a_folder_that_is_not_a_sweep_is_never_replaced(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    for flag in ("--overwrite", "--resume"):
        assert main(_sweep_args(["MPA1a"], out, flag)) == 5
        err = capsys.readouterr().err
        assert "not a sweep of stc_mj (notes.txt)" in err and "never replaced" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    run = tmp_path / "run"  # a run of stc_mj is not a sweep either
    run.mkdir()
    (run / "manifest.json").write_text(
        json.dumps({"tool": "stc_mj", "kind": "run", "files": {}}) + "\n"
    )
    assert main(_sweep_args(["MPA1a"], run, "--overwrite")) == 5
    assert "holds a run, not a sweep" in capsys.readouterr().err


def test_an_existing_sweep_needs_resume_or_overwrite(tmp_path, capsys):
    out = tmp_path / "sweep"
    out.mkdir()
    settings = {"mode": "default", "transcription": "hermite_simpson", "backend": "mujoco"}
    write_sweep_manifest(out, complete=False, settings=settings, tasks=["MPA1a"])
    assert folder_kind(out) == "sweep"
    assert main(_sweep_args(["MPA1a"], out)) == 5
    err = capsys.readouterr().err
    assert "already holds a sweep" in err and "--resume" in err and "--overwrite" in err
    assert main(_sweep_args(["MPA1a"], out, "--resume", "--mode", "thesis")) == 5
    err = capsys.readouterr().err
    assert "--mode default" in err and "only with the same settings" in err
    with pytest.raises(SystemExit) as exc:
        main(_sweep_args(["MPA1a"], out, "--resume", "--overwrite"))
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json"]


# --- resume and overwrite on a real sweep ------------------------------------------------


@pytest.mark.slow
def test_resume_keeps_finished_examples_with_the_same_rows(swept, tmp_path, capsys):
    manifest = read_manifest(swept)
    assert manifest is not None and manifest["complete"] is True
    assert manifest["tasks"] == THREE and "results.csv" in manifest["files"]
    assert any(name.startswith("figures/") for name in manifest["files"])
    before, prints = _rows(swept), {n: _fingerprint(swept / n) for n in THREE}
    capsys.readouterr()
    assert main(_sweep_args(THREE, swept, "--resume")) == 0
    err = capsys.readouterr().err
    assert err.count("[kept] ") == 3 and "[1/" not in err  # nothing ran
    after = _rows(swept)
    assert [{k: v for k, v in r.items() if k not in TIMING} for r in after] == [
        {k: v for k, v in r.items() if k not in TIMING} for r in before
    ]
    assert {n: _fingerprint(swept / n) for n in THREE} == prints
    assert read_manifest(swept)["complete"] is True  # pyright: ignore[reportOptionalSubscript]
    # the row rebuilt from a folder is the row run_task made, to the last bit
    task = Task("MPA2a", "default", str(tmp_path))
    made = run_task(task)
    assert {k: v for k, v in kept_row(task).items() if k not in TIMING} == {
        k: v for k, v in made.items() if k not in TIMING
    }


@pytest.mark.slow
def test_resume_runs_damaged_or_mismatching_folders_again(swept, tmp_path, capsys):
    out = _copy(swept, tmp_path)
    table = out / "MPA1a" / "table.csv"
    table.write_text(table.read_text() + "0\n")  # changed after writing: checksum differs
    shutil.rmtree(out / "MPA2a")
    shutil.copytree(out / "MTC2a", out / "MPA2a")  # a valid run, of another example
    kept = _fingerprint(out / "MTC2a")
    capsys.readouterr()
    assert main(_sweep_args(THREE, out, "--resume")) == 0
    err = capsys.readouterr().err
    assert "MPA1a: run again" in err and "table.csv is damaged" in err
    assert "MPA2a: run again" in err and "example MTC2a, not MPA2a" in err
    assert err.count("[kept] ") == 1 and "[kept] MTC2a" in err and "[2/2]" in err
    assert _fingerprint(out / "MTC2a") == kept
    rows = _rows(out)
    assert [r["name"] for r in rows] == THREE and all(r["status"] == "converged" for r in rows)
    assert json.loads((out / "MPA2a" / "summary.json").read_text())["example"] == "MPA2a"


@pytest.mark.slow
def test_overwrite_with_a_subset_removes_the_stale_run_folders_only(swept, tmp_path, capsys):
    out = _copy(swept, tmp_path)
    (out / "notes").mkdir()  # not a run folder: never removed
    (out / "notes" / "a.txt").write_text("mine\n")
    assert main(_sweep_args(["MPA2a"], out, "--overwrite")) == 0
    assert "removed the run folders not in this sweep: MPA1a, MTC2a" in capsys.readouterr().err
    assert [r["name"] for r in _rows(out)] == ["MPA2a"]
    assert _runs(out) == ["MPA2a"]
    assert (out / "notes" / "a.txt").read_text() == "mine\n"
    manifest = read_manifest(out)
    assert manifest is not None and manifest["complete"] and manifest["tasks"] == ["MPA2a"]
    figures = {n for n in manifest["files"] if n.startswith("figures/")}
    assert figures == {f"figures/{p.name}" for p in (out / "figures").iterdir()}
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


# --- with real processes: a sweep killed with -9 and resumed; two sweeps at once ----------

FOUR = ["MPA1a", "MPA2a", "MPA3a", "MTC2a"]


@pytest.mark.slow
def test_a_killed_sweep_resumes_without_running_its_finished_examples(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["--examples", ",".join(FOUR), "--out", str(out), "--workers", "2"]
    with _sweep(tmp_path, args, delay=2.0) as s:

        def two_done() -> bool:
            assert s.proc.poll() is None, f"the sweep ended early: {s.stderr()}"
            return len(_runs(out)) >= 2

        _until(two_done, 60, "2 run folders")
        workers = s.workers()
        s.proc.kill()
        s.proc.wait()
        _until(lambda: not any(_stat(p) for p in workers), 5, "the workers to stop")
    finished = _runs(out)
    assert 2 <= len(finished) < 4
    assert folder_kind(out) == "sweep" and not (out / "results.csv").exists()
    assert read_manifest(out)["complete"] is False  # pyright: ignore[reportOptionalSubscript]
    prints = {n: _fingerprint(out / n) for n in finished}
    assert main(_sweep_args(FOUR, out)) == 5  # neither flag: refused
    capsys.readouterr()
    assert main(_sweep_args(FOUR, out, "--resume")) == 0
    err = capsys.readouterr().err
    assert {n for n in FOUR if f"[kept] {n}:" in err} == set(finished)
    assert ": run again (" not in err and f"[{4 - len(finished)}/{4 - len(finished)}]" in err
    assert {n: _fingerprint(out / n) for n in finished} == prints  # not re-run
    rows = _rows(out)
    assert [r["name"] for r in rows] == FOUR and all(r["status"] == "converged" for r in rows)
    assert _runs(out) == sorted(FOUR)
    assert read_manifest(out)["complete"] is True  # pyright: ignore[reportOptionalSubscript]


@pytest.mark.slow
def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "sweep"
    args = ["--examples", "MPA2a", "--out", str(out), "--workers", "1"]
    with _sweep(tmp_path, args, delay=5.0) as s:

        def started() -> bool:
            assert s.proc.poll() is None, f"the sweep ended early: {s.stderr()}"
            return (out / "manifest.json").exists()

        _until(started, 30, "the first sweep to start")
        second = subprocess.run(
            [sys.executable, "-m", "stc_mj.cli", "sweep", *args, "--overwrite"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 5, second.stderr
        assert "being written by another stc-mj process" in second.stderr
        assert s.wait(timeout=60) == 0, s.stderr()
    assert [r["name"] for r in _rows(out)] == ["MPA2a"]
