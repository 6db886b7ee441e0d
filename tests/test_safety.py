"""Nothing lost, nothing executed: a scenario file is data, and run folders survive faults,
races and a careless --overwrite. Real processes and real files throughout."""

from __future__ import annotations

import functools
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from stc_mj.cli import main

STC_MJ = [sys.executable, "-m", "stc_mj.cli"]


@functools.cache
def _exported_mpa1a() -> str:
    """`stc-mj examples --export MPA1a`, run once per session (a process costs ~0.8 s)."""
    return subprocess.run(
        [*STC_MJ, "examples", "--export", "MPA1a"], capture_output=True, text=True, check=True
    ).stdout


def _scenario(folder: Path, extra: str = "", name: str = "safe") -> Path:
    text = _exported_mpa1a()
    text = text.replace('name = "MPA1a"', f"name = {json.dumps(name)}", 1) + extra
    path = folder / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("option", "message"),
    [
        ('hsllib = "evil.so"', "solver.ipopt.hsllib: not an accepted IPOPT option"),
        ('pardisolib = "evil.so"', "not an accepted IPOPT option"),
        ('linear_solver = "ma57"', "expected one of mumps, got 'ma57'"),
        ('output_file = "VICTIM"', "solver.ipopt.output_file: not an accepted IPOPT option"),
        ('option_file_name = "VICTIM"', "not an accepted IPOPT option"),
        ("mu_inti = 1e-9", "did you mean 'mu_init'"),
        ("mu_init = -1.0", r"expected a number in \(0, inf\), got -1.0"),
        ('print_level = "loud"', "expected a number, got 'loud'"),
    ],
)
def test_scenario_ipopt_options_cannot_load_code_or_write_files(tmp_path, capsys, option, message):
    """[solver.ipopt] is an allow-list of numerical options: hsllib loaded and ran a library,
    output_file truncated an existing file. Now a one-line exit 2, the file untouched."""
    victim = tmp_path / "VICTIM"
    victim.write_text("precious\n")
    (tmp_path / "evil.so").write_bytes(b"not a library")
    scenario = _scenario(tmp_path, f"\n[solver.ipopt]\n{option.replace('VICTIM', str(victim))}\n")
    code = main(["solve", "--scenario", str(scenario), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert victim.read_text() == "precious\n"
    assert not (tmp_path / "run").exists()


def test_command_line_ipopt_options_are_checked_too(tmp_path, capsys):
    code = main(["solve", "--example", "MPA1a", "--out", str(tmp_path / "r"), "--ipopt",
                 "hsllib=evil.so"])  # fmt: skip
    assert code == 2
    assert "ipopt.hsllib: not an accepted IPOPT option" in capsys.readouterr().err


# -- what --overwrite may replace ------------------------------------------------------------
def test_overwrite_never_replaces_a_folder_that_is_not_a_run(tmp_path, capsys):
    """--overwrite deleted any folder: a folder with notes.txt and src/code.py was replaced by a
    run. Now only a run of stc_mj is replaced; anything else is refused (exit 5) by name."""
    out = tmp_path / "work"
    (out / "src").mkdir(parents=True)
    (out / "notes.txt").write_text("mine\n")
    (out / "src" / "code.py").write_text("print('mine')\n")
    for extra in ([], ["--overwrite"]):
        code = main(["solve", "--example", "MPA1a", "--out", str(out), "--no-validate", *extra])
        err = capsys.readouterr().err
        assert code == 5, err
        assert "holds files that are not a run of stc_mj (notes.txt, src/)" in err
        assert "already holds a result" not in err
    assert (out / "notes.txt").read_text() == "mine\n"
    assert (out / "src" / "code.py").read_text() == "print('mine')\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]  # no temporaries, no lock


def test_a_run_is_replaced_only_with_overwrite_and_only_when_complete(tmp_path):
    out = tmp_path / "run"
    assert main(["solve", "--example", "MPA1a", "--out", str(out), "--no-validate"]) == 0
    before = (out / "solution.npz").read_bytes()
    assert main(["solve", "--example", "MPA1a", "--out", str(out), "--no-validate"]) == 5
    assert (out / "solution.npz").read_bytes() == before
    args = ["solve", "--example", "MPA1b", "--out", str(out), "--no-validate", "--overwrite"]
    assert main(args) == 0
    assert json.loads((out / "summary.json").read_text())["example"] == "MPA1b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_scenario_name_cannot_leave_the_runs_folder(tmp_path, capsys, monkeypatch):
    """A scenario named '../../victim' without --out wrote outside runs/ (and with
    --overwrite deleted an unrelated folder)."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("keep\n")
    scenario = _scenario(work, name="../../victim")
    monkeypatch.chdir(work)
    code = main(["solve", "--scenario", str(scenario), "--overwrite"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot name a run folder inside runs/" in err, err
    assert (victim / "keep.txt").read_text() == "keep\n" and len(list(victim.iterdir())) == 1
    assert not (work / "runs").exists()


def test_long_legal_names_and_symlinks(tmp_path, capsys):
    """A 250-byte folder name is legal (temporaries and the lock use short names); a dangling
    symbolic link as --out is refused before solving; a refused run leaves no parent folders."""
    long = tmp_path / ("x" * 250)
    assert main(["solve", "--example", "MPA1a", "--out", str(long), "--no-validate"]) == 0
    assert (long / "manifest.json").is_file()
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nowhere")
    assert main(["solve", "--example", "MPA1a", "--out", str(link), "--no-validate"]) == 5
    assert "is a symbolic link" in capsys.readouterr().err
    deep = tmp_path / "p" / "q" / "r"
    scenario = _scenario(tmp_path, extra="\n[solver.ipopt]\nmu_init = 1e-3\n")
    bad = scenario.read_text().replace("duration = 2.0", "duration = 2.0\npartitions = 8")
    scenario.write_text(bad.replace("q1 = 90.0", "q1 = 90.0\nq9 = 1.0", 1))
    assert main(["solve", "--scenario", str(scenario), "--out", str(deep)]) == 2
    assert not (tmp_path / "p").exists()


# -- concurrent writers ----------------------------------------------------------------------
def _spawn(argv: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [*STC_MJ, *argv], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


@pytest.mark.slow
def test_two_writers_of_one_folder_one_is_refused(tmp_path):
    """Two solves into one new --out both exited 0 and one silently replaced the other. Now the
    folder is locked for the whole solve: the second writer exits 5 and says why."""
    args = ["solve", "--example", "MPA1c", "--partitions", "64", "--out", "shared"]
    first = _spawn(args, tmp_path)
    second = _spawn(args, tmp_path)
    codes = sorted(p.wait(timeout=300) for p in (first, second))
    errs = first.stderr.read() + second.stderr.read()  # type: ignore[union-attr]
    assert codes == [0, 5], errs
    assert "is being written by another stc-mj process" in errs
    from stc_mj.folders import verify_manifest

    verify_manifest(tmp_path / "shared")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shared"]


@pytest.mark.slow
def test_validate_during_overwrite_never_mixes_two_solutions(tmp_path):
    """A validate during an --overwrite gave the new folder the old solution's validation
    files. Now validate waits for no one: it is refused while the folder is being written, and
    whatever is on disk afterwards is one consistent set (the manifest holds)."""
    from stc_mj import load_run

    assert main(["solve", "--example", "MPA1a", "--out", str(tmp_path / "r")]) == 0
    writer = _spawn(
        ["solve", "--example", "MPA1c", "--partitions", "64", "--out", "r", "--overwrite"],
        tmp_path,
    )
    import time

    time.sleep(2.0)  # the writer holds the lock by now (imports take about 1 s)
    reader = _spawn(["validate", "r", "--no-reference"], tmp_path)
    assert reader.wait(timeout=300) == 5, reader.stderr.read()  # type: ignore[union-attr]
    assert writer.wait(timeout=300) == 0
    sol = load_run(tmp_path / "r")
    record = json.loads((tmp_path / "r" / "validation.json").read_text())
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert sol.options.partitions == 64 and summary["example"] == "MPA1c"
    assert record["max_base_deviation_m"] == pytest.approx(summary["max_base_deviation_m"])


# -- tampering and crafted folders -----------------------------------------------------------
@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("safety") / "good"
    assert main(["solve", "--example", "MPA1a", "--out", str(out)]) == 0
    return out


def _copy(run: Path, tmp_path: Path) -> Path:
    import shutil

    dst = tmp_path / "copy"
    shutil.copytree(run, dst)
    return dst


def _rewrite_manifest(folder: Path) -> None:
    """What an attacker who knows the format does: recompute every checksum."""
    from stc_mj.folders import write_manifest

    write_manifest(folder)


@pytest.mark.parametrize(
    ("tamper", "message"),
    [
        ("drop_sha", "summary.json is damaged or not a run file (its checksum differs"),
        ("edit_xml", "model.xml is damaged or not a run file (its checksum differs"),
        ("no_manifest", "manifest.json missing"),
        ("edit_npz", "solution.npz is damaged or not a run file (its checksum differs"),
    ],
)
def test_tampered_run_folders_are_refused(good_run, tmp_path, capsys, tamper, message):
    """Deleting solution_sha256 from summary.json turned the check off; summary.json and
    model.xml were not covered. Every file is in the manifest now."""
    run = _copy(good_run, tmp_path)
    if tamper == "drop_sha":
        s = json.loads((run / "summary.json").read_text())
        del s["solution_sha256"]
        (run / "summary.json").write_text(json.dumps(s))
    elif tamper == "edit_xml":
        (run / "model.xml").write_text((run / "model.xml").read_text() + "<!-- -->")
    elif tamper == "no_manifest":
        (run / "manifest.json").unlink()
    else:
        data = bytearray((run / "solution.npz").read_bytes())
        data[-200] ^= 1
        (run / "solution.npz").write_bytes(bytes(data))
    assert main(["validate", str(run), "--no-reference"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def _npz_with(run: Path, **arrays) -> None:
    import io
    import zipfile

    import numpy as np

    with np.load(run / "solution.npz") as z:
        data = {k: z[k] for k in z.files}
    data.update(arrays)
    buf = io.BytesIO()
    np.savez(buf, **data)
    (run / "solution.npz").write_bytes(buf.getvalue())
    del zipfile


def test_crafted_arrays_with_a_matching_manifest_are_refused(good_run, tmp_path, capsys):
    import numpy as np

    cases = {
        "string t": lambda r: _npz_with(r, t=np.array(["a"] * 17)),
        "structured t": lambda r: _npz_with(r, t=np.zeros(17, dtype=[("a", "f8"), ("b", "f8")])),
        "huge header": _huge_header,
        "compressed bomb": _bomb,
        "deep json": lambda r: (r / "summary.json").write_text("[" * 200_000 + "]" * 200_000),
        "wrong types": _wrong_types,
    }
    for name, craft in cases.items():
        run = _copy(good_run, tmp_path / name.replace(" ", "_"))
        craft(run)
        _rewrite_manifest(run)
        code = main(["validate", str(run), "--no-reference"])
        err = capsys.readouterr().err
        assert code == 2, (name, err)
        assert "damaged or not a run file" in err and "Traceback" not in err, (name, err)
        assert len(err.strip().splitlines()) == 1, (name, err)


def _huge_header(run: Path) -> None:
    """An .npy header claiming 1e12 float64 elements in a member of a few bytes."""
    import io
    import zipfile

    import numpy as np

    buf = io.BytesIO()
    with zipfile.ZipFile(run / "solution.npz") as src, zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "qacc.npy":
                head = io.BytesIO()
                np.lib.format.write_array_header_1_0(
                    head, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
                )
                data = head.getvalue() + b"\0" * 64
            dst.writestr(info.filename, data)
    (run / "solution.npz").write_bytes(buf.getvalue())


def _bomb(run: Path) -> None:
    """A deflated member that expands a thousandfold (1.4 MB expanded to 1.56 GB before)."""
    import io
    import zipfile

    import numpy as np

    with np.load(run / "solution.npz") as z:
        data = {k: z[k] for k in z.files}
    data["nlp_x"] = np.zeros(2_000_000)
    buf = io.BytesIO()
    np.savez_compressed(buf, **data)
    (run / "solution.npz").write_bytes(buf.getvalue())
    del zipfile


def _wrong_types(run: Path) -> None:
    s = json.loads((run / "summary.json").read_text())
    s["iterations"] = "many"
    s["problem"]["duration"] = "two"
    (run / "summary.json").write_text(json.dumps(s))


def test_deep_toml_and_tiny_replay_steps_are_refused_before_solving(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    assert main(["solve", "--scenario", str(deep), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "nested too deeply" in err and len(err.strip().splitlines()) == 1, err
    args = ["solve", "--example", "MPA1a", "--out", str(tmp_path / "t"), "--replay-timestep",
            "1e-9"]  # fmt: skip
    assert main(args) == 2
    assert "physics steps" in capsys.readouterr().err
    assert not (tmp_path / "t").exists()


# -- signals and kills -----------------------------------------------------------------------
@pytest.mark.slow
def test_sigterm_and_kill_leave_nothing_behind_after_the_next_start(tmp_path):
    """SIGTERM cleaned nothing up and kill -9 left .RUN.incomplete-* folders that validate
    accepted. Now SIGTERM ends like Ctrl-C (exit 130, temporaries removed); a kill -9's
    leftovers are refused by validate and removed by the next writer of that folder."""
    import signal
    import time

    from stc_mj.folders import is_incomplete

    args = ["solve", "--example", "MPA1c", "--partitions", "64", "--out", "r"]
    p = _spawn(args, tmp_path)
    time.sleep(2.5)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=60) == 130
    assert "no result was written" in p.stderr.read()  # type: ignore[union-attr]
    assert list(tmp_path.iterdir()) == []
    p = _spawn([*args[:-2], "--out", "r", "--no-validate"], tmp_path)
    _wait_for_temporary(tmp_path, timeout=60)
    p.kill()
    p.wait(timeout=60)
    left = [q for q in tmp_path.iterdir() if is_incomplete(q)]
    if left and left[0].is_dir():
        assert main(["validate", str(left[0]), "--no-reference"]) == 2
    assert main(["solve", "--example", "MPA1a", "--out", str(tmp_path / "r"), "--no-validate"]) == 0
    assert sorted(q.name for q in tmp_path.iterdir()) == ["r"]


def _wait_for_temporary(folder: Path, timeout: float) -> None:
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if any(".tmp-" in q.name for q in folder.iterdir()):
            return
        time.sleep(0.002)


@pytest.mark.slow
def test_fault_injection_50_solves_killed_at_random_moments(tmp_path):
    """50 overwriting solves, each hit by SIGINT, SIGTERM or SIGKILL at a random moment (from
    start-up to the write): every time the folder holds either the earlier result, byte for
    byte, or the complete new one; what the process said is what is on disk; and once the next
    writer has taken the folder's lock, no temporary is left."""
    import random
    import signal
    import time

    from stc_mj import load_run
    from stc_mj.folders import output_lock

    rng = random.Random(16)
    run = tmp_path / "r"
    assert main(["solve", "--example", "MPA1a", "--out", str(run), "--no-validate"]) == 0
    examples = ("MPA1a", "MPA2a")
    outcomes = {"old": 0, "new": 0}
    for trial in range(50):
        before = (run / "solution.npz").read_bytes()
        old_example = json.loads((run / "summary.json").read_text())["example"]
        new_example = examples[(examples.index(old_example) + 1) % 2]
        sig = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
        p = _spawn(
            [
                "solve",
                "--example",
                new_example,
                "--out",
                "r",
                "--overwrite",
                "--no-validate",
                "--no-report",
            ],
            tmp_path,
        )
        time.sleep(rng.uniform(0.0, 2.0))
        p.send_signal(sig)
        code = p.wait(timeout=120)
        err = p.stderr.read()  # type: ignore[union-attr]
        said_out = "written to" in p.stdout.read()  # type: ignore[union-attr]
        now = load_run(run)  # always a complete, verified run
        if (run / "solution.npz").read_bytes() == before:
            state = "old"
            assert now.problem.name == old_example
        else:
            state = "new"
            assert now.problem.name == new_example, (trial, sig, code, err)
        outcomes[state] += 1
        if said_out:  # it printed where the result went: it is there
            assert state == "new", (trial, sig, code, err)
        elif code == 130:  # it said what happened, and that is what is on disk
            said_written = "after the result was written" in err
            assert said_written == (state == "new"), (trial, sig, err)
            assert said_written or "no result was written" in err, err
        elif code == 0:
            assert state == "new", (trial, sig, err)
        elif code in (-signal.SIGTERM, -signal.SIGINT):  # hit while Python was still importing,
            assert state == "old", (trial, sig, code, err)  # before stc-mj's handlers
        else:
            assert code == -signal.SIGKILL, (trial, sig, code, err)
        with output_lock(run):  # what the next start does: recover leftovers
            pass
        assert sorted(q.name for q in tmp_path.iterdir()) == ["r"], (trial, sig)
    assert outcomes["old"] > 0 and outcomes["new"] > 0, outcomes  # both moments were hit


@pytest.mark.parametrize(
    ("moment", "name"),
    [("before the swap", "SIGINT"), ("during the swap", "SIGINT"),
     ("during the swap", "SIGTERM"), ("after the swap", "SIGINT")],
)  # fmt: skip
def test_an_interrupt_at_the_folder_swap_says_what_is_on_disk(tmp_path, monkeypatch, capsys,
                                                              moment, name):  # fmt: skip
    """The fault-injection test once caught a SIGTERM held through the swap of the new run
    folder into place: delivered as the swap ended, it made the command say "no result was
    written" above a folder holding the new result. Here the signal is sent to this process at
    three fixed moments of the write (just before the swap, while the swap holds signals,
    just after it): the exit is 130 each time, and the message matches the folder."""
    import signal

    from stc_mj import folders, load_run, runs

    run = tmp_path / "r"
    assert (
        main(["solve", "--example", "MPA1a", "--out", str(run), "--no-validate", "--no-report"])
        == 0
    )
    before = (run / "solution.npz").read_bytes()
    sig = getattr(signal, name)

    def hit() -> None:
        os.kill(os.getpid(), sig)

    def wrap(module, attr: str, first: bool) -> None:
        real = getattr(module, attr)

        def wrapped(*a, **k):
            if first:
                hit()
            out = real(*a, **k)
            if not first:
                hit()
            return out

        monkeypatch.setattr(module, attr, wrapped)

    if moment == "before the swap":
        wrap(runs, "write_manifest", first=False)
    elif moment == "during the swap":  # signals are held here: delivered as the swap ends
        wrap(folders, "_exchange", first=True)
    else:
        wrap(runs, "install", first=False)
    capsys.readouterr()
    argv = [
        "solve",
        "--example",
        "MPA2a",
        "--out",
        str(run),
        "--overwrite",
        "--no-validate",
        "--no-report",
    ]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert load_run(run).problem.name == ("MPA1a" if moment == "before the swap" else "MPA2a")
    if moment == "before the swap":
        assert "no result was written" in err, err
        assert (run / "solution.npz").read_bytes() == before
    else:
        assert f"interrupted after the result was written to {run}" in err, err
    assert sorted(q.name for q in tmp_path.iterdir()) == ["r"]


def test_an_interrupt_after_validate_swapped_its_files_in_says_so(tmp_path, monkeypatch, capsys):
    """validate adds its files to a run folder by one swap; a Ctrl-C just after it said "no
    result was written" above the validated folder. Now the folder decides the line."""
    import signal

    from stc_mj import load_run, runs

    run = tmp_path / "r"
    assert (
        main(["solve", "--example", "MPA1a", "--out", str(run), "--no-validate", "--no-report"])
        == 0
    )
    real = runs.install

    def install_then_hit(*a, **k):
        real(*a, **k)
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(runs, "install", install_then_hit)
    capsys.readouterr()
    assert main(["validate", str(run), "--no-reference"]) == 130
    assert f"interrupted after the result was written to {run}" in capsys.readouterr().err
    assert (run / "validation.json").exists() and load_run(run).problem.name == "MPA1a"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_ctrl_c_during_start_up_is_an_ordinary_interrupt(tmp_path, name):
    """The command line imports MuJoCo and CasADi inside main(): a Ctrl-C or a SIGTERM while
    they load (the first ~0.4 s) exits 130 with one line, never a traceback, and writes nothing.

    The signal is sent a delay after numpy's library is mapped into the child (the first heavy
    import, made by main()): a fixed delay after the start could land in Python's own start-up,
    before any stc-mj code runs (CI once took more than 50 ms to get there). Three more land
    just after MuJoCo's library is mapped, in its extension modules' initialisation: a SIGTERM
    there was raised inside `import mujoco._specs` and surfaced as an ImportError (seen in CI)."""
    import signal
    import time

    sig = signal.Signals[name]
    moments = [("numpy", d) for d in (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)]
    moments += [("libmujoco", d) for d in (0.0, 0.005, 0.015)]
    for library, delay in moments:
        out = tmp_path / f"r-{library}-{delay}"
        p = _spawn(["solve", "--example", "MPA1c", "--out", out.name], tmp_path)
        _wait_until_mapped(p, library, timeout=60.0)
        time.sleep(delay)
        p.send_signal(sig)
        code = p.wait(timeout=120)
        err = p.stderr.read()  # type: ignore[union-attr]
        assert code == 130, (library, delay, code, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, (delay, err)
        assert not out.exists()


def _wait_until_mapped(p: subprocess.Popen, library: str, timeout: float) -> None:
    """Return once a file whose path contains `library` is mapped into process p (Linux)."""
    import time

    end = time.monotonic() + timeout
    maps = Path(f"/proc/{p.pid}/maps")
    while time.monotonic() < end:
        assert p.poll() is None, "the child ended before loading " + library
        if library in maps.read_text():
            return
        time.sleep(0.002)
    raise AssertionError(f"{library} not loaded within {timeout} s")


def _mount_tmpfs(where: Path, options: str) -> bool:
    where.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True
    )
    return done.returncode == 0


@pytest.mark.parametrize(
    ("options", "words"),
    [("size=96k", "No space left on device"), ("ro,size=1m", "is read-only")],
)
def test_disk_full_and_read_only_are_output_errors(tmp_path, capsys, options, words):
    """A full disk and a read-only file system gave exit 2 (input error) instead of the
    documented 5 (a read-only one is now refused before solving); nothing is left behind.
    Real file systems: a 96 kB tmpfs, a read-only one
    (root only; skipped where mounting is not allowed)."""
    where = tmp_path / "fs"
    if not _mount_tmpfs(where, options):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        code = main(["solve", "--example", "MPA1a", "--out", str(where / "run")])
        err = capsys.readouterr().err
        assert code == 5, err
        assert words in err and len(err.strip().splitlines()) == 1, err
        assert list(where.iterdir()) == []  # no temporary, no lock, no half-written run
    finally:
        subprocess.run(["umount", str(where)], check=False)


def test_an_interrupt_while_a_figure_is_drawn_comes_after_the_drawing():
    """A sweep stopped by SIGINT while drawing its report exited 2 with "Invalid affine
    transformation matrix" (CI): matplotlib can turn an interrupt that lands inside its
    drawing into a ValueError. Figures are drawn with SIGINT and SIGTERM held: an artist that
    sends SIGINT to this process halfway through the drawing sees the rest of the figure
    drawn, and then the interrupt is raised as KeyboardInterrupt."""
    import os
    import signal

    from matplotlib.artist import Artist
    from matplotlib.figure import Figure

    from stc_mj.validation.plots import png_bytes

    drawn: list[str] = []

    class Mark(Artist):
        def __init__(self, name: str, kill: bool) -> None:
            super().__init__()
            self.name, self.kill = name, kill

        def draw(self, renderer) -> None:
            if self.kill:
                os.kill(os.getpid(), signal.SIGINT)
            drawn.append(self.name)

    fig = Figure()
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    fig.add_artist(Mark("first", kill=True)).set_zorder(0)
    fig.add_artist(Mark("last", kill=False)).set_zorder(10)
    with pytest.raises(KeyboardInterrupt):
        png_bytes(fig)
    assert drawn == ["first", "last"]  # the whole figure, then the interrupt
    assert png_bytes(Figure())[:8] == b"\x89PNG\r\n\x1a\n"  # nothing held over afterwards
