"""The command line: exit codes, files written, one-line errors."""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys

import pytest

from stc_mj.cli import main


def test_solve_writes_a_run_folder(tmp_path, capsys):
    out = tmp_path / "MPA1a"
    code = main(["solve", "--example", "MPA1a", "--out", str(out), "--backend", "symbolic"])
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "deviation.png",
        "iterations.csv",
        "manifest.json",
        "meta.json",
        "model.mjb",
        "model.xml",
        "replay.npz",
        "replay.png",
        "report.html",
        "solution.npz",
        "stiffness.png",
        "summary.json",
        "table.csv",
        "validation.json",
    ]  # solve validates and writes its report by default
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "realisable"
    for key in (
        "example",
        "transcription",
        "partitions",
        "status",
        "ipopt_status",
        "iterations",
        "objective",
        "max_constraint_violation",
        "solve_seconds",
    ):
        assert key in summary
    assert summary["status"] == "converged" and summary["partitions"] == 8
    assert "converged" in capsys.readouterr().out


def test_existing_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    for extra in ([], ["--overwrite"]):  # not a run of stc_mj: never replaced
        assert main(["solve", "--example", "MPA1a", "--out", str(out), *extra]) == 5
        assert "holds files that are not a run of stc_mj (summary.json)" in capsys.readouterr().err
        assert (out / "summary.json").read_text() == "{}"
    run = tmp_path / "run"
    assert main(["solve", "--example", "MPA1a", "--out", str(run), "--no-validate"]) == 0
    assert main(["solve", "--example", "MPA1a", "--out", str(run), "--no-validate"]) == 5
    assert "already holds a run; pass --overwrite" in capsys.readouterr().err


def test_unknown_example_is_one_line_error(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "stc_mj.cli",
            "solve",
            "--example",
            "MPA9z",
            "--out",
            str(tmp_path / "x"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "MPA1a" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("arg", [["--partitions", "1"], ["--tol", "0"], ["--max-iter", "0"]])
def test_bad_numbers_are_refused(tmp_path, capsys, arg):
    assert main(["solve", "--example", "MPA1a", "--out", str(tmp_path / "x"), *arg]) == 2
    assert not (tmp_path / "x").exists()


def test_examples_lists_all_27(capsys):
    assert main(["examples"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 28 and lines[1].startswith("MPA1a")


def test_a_run_folder_says_how_it_came_about(tmp_path):
    """iterations.csv: one row per IPOPT iteration plus the start, the last row's primal
    infeasibility within IPOPT's tolerance (1e-6 here, scaled rows; the unscaled worst row is
    the Solution's max violation); meta.json (and summary.json's provenance): the versions
    imported here, the command line, the host's CPU count, the solve's start no later than the
    folder's writing, and the checksums the manifest also holds."""
    import csv
    import json

    import casadi
    import mujoco

    import stc_mj

    out = tmp_path / "r"
    argv = ["solve", "--example", "MTB1a", "--out", str(out), "--no-validate"]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "iterations.csv").open()))
    assert len(rows) == summary["iterations"] + 1
    assert [int(r["iteration"]) for r in rows] == list(range(len(rows)))
    assert float(rows[-1]["inf_pr"]) <= 1e-6 and float(rows[0]["inf_pr"]) > 1.0
    assert float(rows[-1]["obj"]) == pytest.approx(summary["objective"], rel=1e-6)
    prov = summary["provenance"]
    assert prov["stc_mj"] == stc_mj.__version__ and prov["mujoco"] == mujoco.__version__
    assert prov["casadi"] == casadi.CasadiMeta.version()
    assert prov["written_utc"].endswith("+00:00")
    meta = json.loads((out / "meta.json").read_text())
    assert {k: meta[k] for k in prov} == prov
    assert meta["host_cpu_count"] == os.cpu_count() and meta["command_line"] == prov["command_line"]
    started = datetime.datetime.fromisoformat(meta["started_utc"])
    written = datetime.datetime.fromisoformat(meta["written_utc"])
    assert started <= written and (written - started).total_seconds() < 600
    assert meta["model_sha256"] == summary["model_sha256"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert meta["solution_sha256"] == manifest["files"]["solution.npz"]
    assert stc_mj.load_run(out).started_utc == meta["started_utc"]  # kept by the folder
    stc_mj.load_run(out)  # the manifest covers the new files


@pytest.mark.slow
def test_a_control_on_its_bound_is_said(tmp_path, capsys):
    """MTB1c at 64 partitions: spring2 presses against its resolution bound at over a quarter
    of the points (measured 28%, its switches rounded by the default rate cost; 33% without).
    The summary line and summary.json say so; spring1, not needed and exactly 0, is listed
    with its lower share only."""
    import json

    out = tmp_path / "r"
    argv = ["solve", "--example", "MTB1c", "--partitions", "64", "--out", str(out)]
    assert main([*argv, "--no-validate"]) == 0
    said = capsys.readouterr().out
    assert "note: spring2 on its resolution bound 0.004328 at 28% of the points" in said
    on = json.loads((out / "summary.json").read_text())["controls_on_bounds"]
    assert 0.2 < on["spring2"]["upper_share"] < 0.5 and on["spring2"]["upper_is_resolution"]
    assert on["spring1"]["upper_share"] == 0.0 and on["spring1"]["lower_share"] == 1.0


@pytest.mark.slow
def test_a_long_solve_prints_a_heartbeat_at_most_once_a_second(tmp_path):
    """Issue 18: `solve --progress` (a real process) prints a progress line on stderr once the
    solve has run 2 s, then at most once a second, with increasing iteration counts; stdout
    keeps only the result; --quiet silences it (and without a terminal it is off unless asked:
    the other CLI tests see no such line). MTC1c at 64 partitions with free midpoint controls
    takes about 90 iterations and 5-8 s here (with the default's linear ones about 1.7 s, too
    short for a heartbeat)."""
    import re

    def run(*extra):
        out = tmp_path / f"run{len(list(tmp_path.iterdir()))}"
        args = ["solve", "--example", "MTC1c", "--partitions", "64", "--no-validate",
                "--midpoint-ctrl", "free"]  # fmt: skip
        return subprocess.run(
            [sys.executable, "-m", "stc_mj.cli", *args, "--out", str(out), *extra],
            capture_output=True,
            text=True,
            timeout=600,
        )

    r = run("--progress")
    assert r.returncode == 0, r.stderr
    pattern = r"stc-mj: solving MTC1c: iteration (\d+), objective \S+, violation \S+, ([\d.]+) s"
    beats = [re.fullmatch(pattern, line) for line in r.stderr.splitlines()]
    assert beats and all(beats), r.stderr
    iterations = [int(b.group(1)) for b in beats if b]
    seconds = [float(b.group(2)) for b in beats if b]
    assert seconds[0] >= 2.0 - 0.05  # printed to 0.1 s
    assert all(b - a >= 1.0 - 0.1 for a, b in zip(seconds, seconds[1:], strict=False))
    assert iterations == sorted(set(iterations))
    assert "solving" not in r.stdout and "converged" in r.stdout
    # --quiet (and --verbose: IPOPT prints its own) turn it off, whatever the terminal
    from argparse import Namespace

    from stc_mj import get_example
    from stc_mj.cli.solve import _progress

    sc = get_example("MTC1c")
    for flags in ({"quiet": True}, {"verbose": True}):
        args = Namespace(**({"quiet": False, "verbose": False, "progress": True} | flags))
        assert _progress(args, sc) is None
