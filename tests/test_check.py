"""`stc-mj check` and scenario [expect] tables: fields refused in one line, expectations kept
out of the scenario's identity, a missed expectation failing its case (exit 1, JUnit failure
naming the number) while the others run and pass, JUnit's structure as CI systems read it,
the output folder's safety, bad input (exit 2), and baselines (zero difference against the
same commit; a different transcription's difference reported and failing a tighter
tolerance)."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from stc_mj import load_run, load_scenario
from stc_mj.check import CheckTask, junit_xml, run_case
from stc_mj.cli import main
from stc_mj.scenario import ScenarioError, example_scenario

REPO = Path(__file__).resolve().parents[1]


def _scenario(
    name: str, expect: str = "", transcription: str = "hermite_simpson", powered: bool = False
) -> str:
    """MPA1a (8 partitions: a ~0.2 s solve) as a scenario file named name, with an [expect];
    powered: its powered local optimum (lower_bound "off"), not the unpowered flight."""
    text = example_scenario("MPA1a", transcription=transcription)
    assert 'name = "MPA1a"' in text
    text = text.replace('name = "MPA1a"', f'name = "{name}"')
    if powered:
        assert "[solver]\n" in text
        text = text.replace("[solver]\n", '[solver]\nlower_bound = "off"\n', 1)
    return text + (f"\n[expect]\n{expect}\n" if expect else "")


@pytest.mark.parametrize(
    "table, words",
    [
        ("max_angel_deviation_deg = 1.0", ["unknown key 'expect.max_angel_deviation_deg'",
                                           "did you mean 'max_angle_deviation_deg'",
                                           "accepted: status, verdict"]),
        ('verdict = "fine"', ["expect.verdict: expected one of realisable, not_realisable, "
                              "diverged (got 'fine')"]),
        ("status = []", ["expect.status: expected one of converged"]),
        ("max_position_deviation_m = -1.0", ["expect.max_position_deviation_m: expected a "
                                             "number > 0 (got -1.0)"]),
        ("max_iterations = 2.5", ["expect.max_iterations: expected an integer in [0, 100000]"]),
        ("realisable_with_feedback = 1", ["expect.realisable_with_feedback: expected true or "
                                          "false (got 1)"]),
        ("min_objective = 2.0\nmax_objective = 1.0", ["expect.min_objective: expected a number "
                                                      "<= expect.max_objective (1)"]),
    ],
)  # fmt: skip
def test_expect_fields_are_refused_in_one_line(tmp_path, table, words):
    path = tmp_path / "bad.toml"
    path.write_text(_scenario("bad", table))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path))
    for w in words:
        assert w in msg


def test_expectations_are_not_part_of_the_scenario(tmp_path):
    (tmp_path / "a.toml").write_text(_scenario("x", 'verdict = ["realisable", "diverged"]'))
    (tmp_path / "b.toml").write_text(_scenario("x"))
    a, b = load_scenario(tmp_path / "a.toml"), load_scenario(tmp_path / "b.toml")
    assert a == b and hash(a) == hash(b)  # the same problem and options
    assert a.expect is not None and a.expect.verdict == ("realisable", "diverged")
    assert b.expect is None
    assert a.replace(partitions=16).expect == a.expect  # a variant keeps its expectations


def _junit(path: Path) -> ET.Element:
    """The JUnit document, its structure checked as CI systems read it."""
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    suites = root.findall("testsuite")
    assert len(suites) == 1
    for element in (root, suites[0]):
        for attr in ("name", "tests", "failures", "errors", "time"):
            assert attr in element.attrib, (element.tag, attr)
        float(element.attrib["time"])
    for case in suites[0].findall("testcase"):
        for attr in ("name", "classname", "time"):
            assert attr in case.attrib
        float(case.attrib["time"])
    return suites[0]


def test_a_missed_expectation_fails_its_case_and_the_others_pass(tmp_path, capsys):
    motions = tmp_path / "motions"
    (motions / "models").mkdir(parents=True)
    (motions / "models" / "lamp.xml").write_text("<mujoco/>")  # not read: a subfolder
    (motions / "notes.txt").write_text("not a scenario")  # not read: not .toml
    (motions / "loose.toml").write_text(_scenario("loose", "max_angle_deviation_deg = 0.5"))
    # MPA1a replays to ~0.006 deg: a bound of 1e-4 deg cannot hold.
    (motions / "tight.toml").write_text(_scenario("tight", "max_angle_deviation_deg = 1e-4"))
    junit, report, out = tmp_path / "junit.xml", tmp_path / "report.json", tmp_path / "runs"
    code = main(
        ["check", str(motions), "--workers", "1", "--junit", str(junit), "--json", str(report)]
        + ["--out", str(out)]
    )
    printed = capsys.readouterr().out
    assert code == 1
    assert "PASS loose" in printed and "FAIL tight" in printed
    assert "check: 2 cases" in printed and "1 passed, 1 failed, 0 errors" in printed

    data = json.loads(report.read_text())
    assert data["summary"] == {"tests": 2, "passed": 1, "failures": 1, "errors": 0}
    tight = next(c for c in data["cases"] if c["name"] == "tight")
    measured = tight["max_angle_deviation_deg"]
    assert measured > 1e-4
    suite = _junit(junit)
    assert suite.attrib["tests"] == "2" and suite.attrib["failures"] == "1"
    cases = {c.attrib["name"]: c for c in suite.findall("testcase")}
    assert set(cases) == {"loose", "tight"}
    assert cases["loose"].find("failure") is None and cases["loose"].find("error") is None
    failure = cases["tight"].find("failure")
    assert failure is not None
    assert f"max_angle_deviation_deg: {measured:.3g} deg at t = " in failure.attrib["message"]
    assert "> 0.0001 deg" in failure.attrib["message"]
    assert cases["tight"].attrib["classname"] == "motions.tight"

    # --out: one folder of kind "check", each case's run folder loadable, the report inside.
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "check" and "check.json" in manifest["files"]
    assert load_run(out / "loose").problem.name == "loose"
    assert sorted(p.name for p in out.iterdir()) == [
        "check.json",
        "loose",
        "manifest.json",
        "tight",
    ]
    assert not list(tmp_path.glob(".runs*"))  # no temporary or lock left beside it
    # A second check into it is refused (exit 5) unless --overwrite, which replaces it.
    assert main(["check", str(motions / "loose.toml"), "--workers", "1", "--out", str(out)]) == 5
    again = ["check", str(motions / "loose.toml"), "--workers", "1", "--out", str(out)]
    assert main([*again, "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["check.json", "loose", "manifest.json"]


def test_a_case_that_cannot_run_is_a_junit_error_not_a_failure(tmp_path):
    # The file vanished after the command checked it (a real exception inside the case).
    row = run_case(CheckTask(str(tmp_path / "gone.toml"), "gone"))
    assert row["status"] == "error" and "scenario file not found" in row["error"]
    path = tmp_path / "junit.xml"
    path.write_bytes(junit_xml([row], row["wall_s"]))
    suite = _junit(path)
    assert suite.attrib["errors"] == "1" and suite.attrib["failures"] == "0"
    error = suite.find("testcase/error")
    assert error is not None and "scenario file not found" in error.attrib["message"]
    assert error.text and "Traceback" in error.text


def test_bad_input_exits_2_before_solving(tmp_path, capsys):
    (tmp_path / "a.toml").write_text(_scenario("same"))
    (tmp_path / "b.toml").write_text(_scenario("same"))
    (tmp_path / "bad.toml").write_text(_scenario("bad", "max_iterations = -3"))
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("x")
    cases = [
        ([str(tmp_path / "missing.toml")], "no such scenario file or folder"),
        ([str(tmp_path / "notes.txt")], "not a scenario file"),
        ([str(tmp_path / "empty")], "no .toml scenario files"),
        ([str(tmp_path / "a.toml"), str(tmp_path / "b.toml")], "name 'same' is also"),
        ([str(tmp_path / "bad.toml")], "expect.max_iterations"),
        ([str(tmp_path / "a.toml"), "--workers", "0"], "--workers must be in [1, 64]"),
        ([str(tmp_path / "a.toml"), "--baseline", str(tmp_path / "nothing")], "no such folder"),
        ([str(tmp_path / "a.toml"), "--baseline-angle", "-1"], "baseline tolerance angle_deg"),
        ([str(tmp_path / "a.toml"), "--dask-scheduler", "ucx://h:1"], "not supported"),
    ]
    for argv, words in cases:
        assert main(["check", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, (argv, err)


def test_a_users_folder_or_file_is_never_replaced(tmp_path, capsys):
    (tmp_path / "a.toml").write_text(_scenario("a"))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("mine")
    (tmp_path / "notes.xml").write_text("<notes/>")
    for argv in (
        ["--out", str(mine)],
        ["--out", str(mine), "--overwrite"],
        ["--junit", str(tmp_path / "notes.xml")],
        ["--json", str(tmp_path / "a.toml")],
    ):
        assert main(["check", str(tmp_path / "a.toml"), *argv]) == 5, argv
        assert "never replaced" in capsys.readouterr().err
    assert (mine / "thesis.tex").read_text() == "mine"
    assert (tmp_path / "notes.xml").read_text() == "<notes/>"


@pytest.mark.slow  # four checks of one ~0.4 s case each
def test_baseline_same_commit_is_zero_and_another_transcription_is_reported(tmp_path, capsys):
    hs, trap = tmp_path / "hs", tmp_path / "trap"
    hs.mkdir()
    trap.mkdir()
    (hs / "jump.toml").write_text(_scenario("jump", "max_solve_time_ratio = 100.0", powered=True))
    (trap / "jump.toml").write_text(_scenario("jump", transcription="trapezoidal", powered=True))
    assert main(["check", str(hs), "--workers", "1", "--out", str(tmp_path / "base")]) == 0
    assert main(["check", str(trap), "--workers", "1", "--out", str(tmp_path / "base_trap")]) == 0
    capsys.readouterr()

    report = tmp_path / "again.json"
    argv = ["check", str(hs), "--workers", "1", "--json", str(report), "--baseline"]
    assert main([*argv, str(tmp_path / "base")]) == 0
    case = json.loads(report.read_text())["cases"][0]
    # The same commit solves deterministically: every difference is exactly zero.
    assert case["baseline"]["max_position_m"] == 0.0
    assert case["baseline"]["max_angle_deg"] == 0.0
    assert case["baseline"]["max_ctrl_of_span"] == 0.0
    names = {c["name"] for c in case["checks"]}
    assert {"baseline_position_m", "baseline_angle_deg", "baseline_objective_rtol"} <= names
    assert "max_solve_time_ratio" in names  # measured against the baseline's solve seconds
    assert "[baseline: 0 m, 0 deg]" in capsys.readouterr().out

    # Against the trapezoidal baseline: tenths of a degree (the two schemes' own errors).
    junit = tmp_path / "trap.xml"
    assert main([*argv, str(tmp_path / "base_trap"), "--junit", str(junit)]) == 1
    case = json.loads(report.read_text())["cases"][0]
    angle = case["baseline"]["max_angle_deg"]
    assert angle > 0.1
    failure = _junit(junit).find("testcase/failure")
    assert failure is not None
    assert "baseline angle: " in failure.attrib["message"]
    assert (
        f"{angle:.3g} deg" in failure.attrib["message"] and "> 0.1 deg" in failure.attrib["message"]
    )
    # ... and passes once the tolerances are larger than the differences.
    loose = ["--baseline-angle", str(2 * angle), "--baseline-position", "0.05"]
    loose += ["--baseline-objective-rtol", "10", "--baseline-ctrl", "1"]
    assert main([*argv, str(tmp_path / "base_trap"), *loose]) == 0


@pytest.mark.slow  # the eight example scenarios: ~50 s, most of it the acrobot's 330 iterations
# and the springs lamp's 116
def test_check_examples_passes_with_a_junit_report(tmp_path):
    junit = tmp_path / "out.xml"
    run = subprocess.run(
        [sys.executable, "-m", "stc_mj.cli", "check", "examples/", "--junit", str(junit)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    suite = _junit(junit)
    names = sorted(c.attrib["name"] for c in suite.findall("testcase"))
    expected = ["acrobot_swingup", "cartpole_swingup", "four_link_jump", "hopper_hop"]
    expected += ["hopper_hop_impact", "luxo_motor_hop", "luxo_springs_hop", "reacher_path"]
    assert names == expected  # one per scenario file
    assert suite.attrib["failures"] == "0" and suite.attrib["errors"] == "0"
