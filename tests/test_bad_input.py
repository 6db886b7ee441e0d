"""The bad-input catalogue: each case exits with its documented code, says one line on stderr,
shows no traceback, and leaves every earlier run folder byte-for-byte as it was."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stc_mj.cli import main
from stc_mj.scenario import example_scenario

STC = [sys.executable, "-m", "stc_mj.cli"]
GOOD = example_scenario("MPA1a")


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("earlier") / "run"
    assert main(["solve", "--example", "MPA1a", "--out", str(run), "--backend", "symbolic"]) == 0
    return run


def fingerprint(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def run_cli(args, capsys) -> tuple[int, str]:
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    return code, err


def scenario(tmp_path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


BAD_SCENARIOS = {
    "nan": (replace(GOOD, "q1 = 90.0", "q1 = nan"), "initial.q1: expected a finite number"),
    "inf": (replace(GOOD, "upper = 1000.0", "upper = inf"), "stiffness.upper"),
    "duration": (
        replace(GOOD, "duration = 2.0", "duration = 0.0"),
        "duration: expected a number > 0",
    ),
    "partitions_small": (replace(GOOD, "partitions = 8", "partitions = 1"), "[2, 4096]"),
    "partitions_huge": (replace(GOOD, "partitions = 8", "partitions = 10000000"), "[2, 4096]"),
    "bounds": (replace(GOOD, "lower = 0.0", "lower = 2000.0"), "lower 2000.0 must be < upper"),
    "below_floor": (replace(GOOD, "y0 = 0.0", "y0 = -0.5"), "below the floor"),
    "keyframe_time": (
        GOOD + "\n[[keyframes]]\nt = 3.0\ny0 = 1.0\n",
        "keyframes[0].t: expected a time in [0, 2.0] s",
    ),
    "keyframes_contradict": (
        GOOD + "\n[[keyframes]]\nt = 1.0\ny0 = 1.0\n[[keyframes]]\nt = 1.0\ny0 = 2.0\n",
        "contradicts",
    ),
    "keyframe_vs_pose": (
        GOOD + "\n[[keyframes]]\nt = 0.0\nq1 = 10.0\n",
        "contradicts initial pose",
    ),
    "objective": (
        replace(GOOD, 'objective = "power"', 'objective = "speed"'),
        "one of power, base_path, com_path",
    ),
    "transcription": (
        replace(GOOD, 'transcription = "hermite_simpson"', 'transcription = "rk4"'),
        "one of trapezoidal",
    ),
    "backend": (replace(GOOD, 'backend = "mujoco"', 'backend = "jax"'), "one of mujoco, symbolic"),
    "unknown_key": (replace(GOOD, "duration = 2.0", "durration = 2.0"), "did you mean 'duration'"),
    "missing_pose": (GOOD.split("[final]")[0], "missing [final] pose"),
    "partial_pose": (replace(GOOD, "q3 = 45.0\n", ""), "initial: missing q3"),
    "not_toml": ("duration = = 2", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENARIOS))
def test_bad_scenario(tmp_path, capsys, earlier, case):
    text, message = BAD_SCENARIOS[case]
    before = fingerprint(earlier)
    code, err = run_cli(
        ["solve", "--scenario", scenario(tmp_path, text), "--out", tmp_path / "out"], capsys
    )
    assert code == 2, err
    assert err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()
    assert fingerprint(earlier) == before


def test_malformed_xml(tmp_path, capsys):
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><body>")
    text = 'model = "bad.xml"\n' + GOOD
    code, err = run_cli(["solve", "--scenario", scenario(tmp_path, text)], capsys)
    assert code == 2 and "does not compile" in err and err.count("\n") == 1, err


ONE_LINK = """<mujoco><worldbody><body name="b">
  <joint name="x" type="slide" axis="1 0 0"/><joint name="z" type="slide" axis="0 0 1"/>
  <joint name="a" type="hinge" axis="0 -1 0"/>
  <geom type="capsule" fromto="0 0 0 1 0 0" size="0.05"/><site name="s"/>
</body></worldbody></mujoco>"""
ONE_LINK_POSES = "[initial]\nx0 = 0.0\ny0 = 0.5\nq1 = 0.0\n[final]\nx0 = 1.0\ny0 = 0.5\nq1 = 90.0\n"


def test_scenario_naming_what_the_model_lacks(tmp_path, capsys):
    """The lamp's scenario on a one-link model without springs: the coordinate q2 and the
    per-spring stiffness list do not exist there; the message lists what does."""
    (tmp_path / "one.xml").write_text(ONE_LINK)
    text = 'model = "one.xml"\n' + GOOD
    code, err = run_cli(["solve", "--scenario", scenario(tmp_path, text)], capsys)
    assert code == 2 and "unknown key 'initial.q2'" in err and "accepted: x0, y0, q1" in err, err
    text = 'model = "one.xml"\nduration = 1.0\n' + ONE_LINK_POSES + "[stiffness]\nguess = [1.0]\n"
    code, err = run_cli(["solve", "--scenario", scenario(tmp_path, text)], capsys)
    assert code == 2 and "stiffness.guess: expected a number or a list of 0 numbers" in err, err


def test_problem_for_another_model_lists_joints_and_actuators(tmp_path):

    from stc_mj import example_problem, solve

    (tmp_path / "one.xml").write_text(ONE_LINK)
    p = example_problem("MPA1a").replace(model=str(tmp_path / "one.xml"))
    with pytest.raises(ValueError, match=r"nq=3 \(joints: x, z, a\) and nu=0 \(actuators: none"):
        solve(p)


def test_springless_chain_is_not_bad_input(tmp_path, capsys):
    """A model without actuators gives an unpowered problem: solved and judged like any other."""
    (tmp_path / "one.xml").write_text(ONE_LINK)
    text = 'model = "one.xml"\nduration = 1.0\npartitions = 8\n' + ONE_LINK_POSES
    code = main(
        ["solve", "--scenario", str(scenario(tmp_path, text)), "--out", str(tmp_path / "run")]
    )
    out = capsys.readouterr().out
    assert code == 0 and "verdict: realisable" in out, out


def test_unknown_example(tmp_path, capsys):
    code, err = run_cli(["solve", "--example", "MPA9z", "--out", tmp_path / "x"], capsys)
    assert code == 2 and "accepted: MPA1a" in err


def test_output_folder_not_writable(tmp_path, capsys):
    (tmp_path / "file").write_text("not a folder")
    code, err = run_cli(["solve", "--example", "MPA1a", "--out", tmp_path / "file" / "run"], capsys)
    assert code == 5 and "cannot be written" in err and err.count("\n") == 1, err


def test_existing_result_refused(capsys, earlier):
    before = fingerprint(earlier)
    code, err = run_cli(["solve", "--example", "MPA1a", "--out", earlier], capsys)
    assert code == 5 and "--overwrite" in err
    assert fingerprint(earlier) == before


@pytest.mark.parametrize("damage", ["truncate_npz", "tamper_npz", "truncate_json", "drop_key"])
def test_damaged_run_folder_refused(tmp_path, capsys, earlier, damage):
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(earlier, run)
    npz, js = run / "solution.npz", run / "summary.json"
    if damage == "truncate_npz":
        npz.write_bytes(npz.read_bytes()[:200])
    elif damage == "tamper_npz":
        data = bytearray(npz.read_bytes())
        data[-300] ^= 0xFF
        npz.write_bytes(bytes(data))
    elif damage == "truncate_json":
        js.write_text(js.read_text()[:100])
    else:
        js.write_text(js.read_text().replace('"status"', '"statos"', 1))
    before = fingerprint(run)
    code, err = run_cli(["validate", run], capsys)
    assert code == 2 and "damaged" in err and err.count("\n") == 1, err
    assert fingerprint(run) == before


def test_no_traceback_without_debug(tmp_path):
    r = subprocess.run(
        [*STC, "solve", "--scenario", str(tmp_path / "missing.toml")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    r = subprocess.run(
        [*STC, "--debug", "solve", "--scenario", str(tmp_path / "missing.toml")],
        capture_output=True,
        text=True,
    )
    assert "Traceback" in r.stderr


@pytest.mark.slow
def test_interrupt_mid_solve_writes_nothing(tmp_path, earlier):
    before = fingerprint(earlier)
    out = tmp_path / "interrupted"
    # A long solve (thesis mode, stiff minima: ~4 s); SIGINT after 1.5 s.
    p = subprocess.Popen(
        [*STC, "solve", "--example", "MPA1c", "--mode", "thesis", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(1.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted; no result was written" in err and "Traceback" not in err
    assert not out.exists()
    assert [x for x in os.listdir(tmp_path) if x.startswith(".")] == []  # no temporary folder
    assert fingerprint(earlier) == before


def test_no_degrees_of_freedom_and_a_path_point_that_cannot_move_are_refused():
    """Issue 17, item 7: a model without joints gave a raw numpy error, and site_path on a
    site of the world body was accepted silently (it can never follow the path)."""
    from stc_mj.problem import Problem

    still = '<mujoco><worldbody><body><geom size="0.1"/></body></worldbody></mujoco>'
    with pytest.raises(ValueError, match="no degrees of freedom") as err:
        Problem(
            model=still, duration=1.0, initial_qpos=(), final_qpos=(), ctrl_lower=(), ctrl_upper=()
        )
    assert "\n" not in str(err.value)
    slider = """<mujoco><worldbody><site name="anchor" pos="0 0 1"/>
      <body name="cart"><joint name="x" type="slide" axis="1 0 0"/><geom size="0.1"/>
      <site name="tip"/></body></worldbody>
      <actuator><motor joint="x" ctrlrange="-1 1"/></actuator></mujoco>"""
    samples = ((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.0, 0.0))
    common = dict(
        model=slider, duration=1.0, initial_qpos=(0.0,), final_qpos=(1.0,), ctrl_lower=(-1.0,),
        ctrl_upper=(1.0,), objective="site_path", path_samples=samples,
    )  # fmt: skip
    Problem(**common, path_point="tip")  # a site on the moving cart: accepted
    with pytest.raises(ValueError, match="path_point 'anchor' is on a body no joint moves"):
        Problem(**common, path_point="anchor")
    with pytest.raises(ValueError, match="no site or body named 'nose'"):
        Problem(**common, path_point="nose")


def test_missing_final_pose_is_described_in_the_models_own_coordinates(tmp_path):
    """Issue 17, item 7: a missing [final] was described in the lamp's names (x0, y0, q1..)
    for any model; now in the model's coordinates and units."""
    hopper = Path(__file__).resolve().parent.parent / "examples" / "models" / "hopper.xml"
    path = tmp_path / "s.toml"
    path.write_text(f'model = "{hopper}"\nduration = 1.0\n[initial]\nqpos = [0, 0, 0, 0, 0, 0]\n')
    from stc_mj import load_scenario

    words = r"missing \[final\] pose \(rootx \(m\), rootz \(m\), rooty \(deg\), thigh_joint"
    with pytest.raises(ValueError, match=words):
        load_scenario(path)
