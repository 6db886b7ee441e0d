"""The public API and the run folder as a self-contained record: the README's Python snippet, the
Model handle, hashable Problem/SolveOptions, short reprs, every README solve flag reaching
summary.json, a damped chain the symbolic backend cannot derive, a run folder moved away from its
model file, and memory that stays flat over many solves in one process."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import stc_mj
from stc_mj.cli import _parser, main
from stc_mj.options import FLAGS

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
STC_MJ = [sys.executable, "-m", "stc_mj.cli"]


STICK = """<mujoco model="damped stick">
  <option timestep="0.0009765625" integrator="RK4"/>
  <default><joint damping="0.1" armature="0.01"/></default>
  <worldbody>
    <body name="stick">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_z" type="slide" axis="0 0 1"/>
      <joint name="q1" type="hinge" axis="0 -1 0"/>
      <geom type="cylinder" fromto="0 0 0 0.4 0 0" size="0.02" density="2700"
            contype="0" conaffinity="0"/>
      <site name="base"/>
      <site name="tip" pos="0.4 0 0"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="q1" ctrlrange="-1 1"/></actuator>
</mujoco>
"""
SCENARIO = """name = "damped stick"
model = "stick.xml"
duration = 1.0
partitions = 16
objective = "effort"
[initial]
x0 = 0.0
y0 = 0.5
q1 = 30.0
[final]
x0 = 1.0
y0 = 0.5
q1 = 120.0
"""


def _damped_scenario(folder: Path) -> Path:
    """A slide-slide-hinge chain (a thrown stick with a torque motor) whose joints have damping
    0.1 and armature 0.01: passive elements the symbolic backend refuses and MuJoCo's inverse
    dynamics includes."""
    (folder / "stick.xml").write_text(STICK)
    path = folder / "stick.toml"
    path.write_text(SCENARIO)
    return path


@pytest.mark.slow
def test_readme_python_snippet_runs_as_written(tmp_path, monkeypatch):
    """The README's "Python API" block is executed verbatim (in a scratch folder)."""
    block = README.split("## Python API", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md", "exec"), {})
    assert (tmp_path / "runs" / "api-demo" / "model.mjb").is_file()


def test_notebook_line_from_the_issue():
    sol = stc_mj.solve(stc_mj.get_example("MPA1a"))
    v = stc_mj.validate(sol)
    text = repr(v)
    assert text.startswith("Validation(realisable") and len(text) < 200, text
    assert repr(sol).startswith("Solution('MPA1a': converged") and len(repr(sol)) < 250
    assert len(repr(sol.trajectory)) < 120  # no arrays in a repr


def test_model_handle_is_resolved_once_from_any_source(tmp_path):
    lamp = stc_mj.load_model()
    path = stc_mj.lamp_model_path()
    from_text = stc_mj.load_model(path.read_text())
    from_mj = stc_mj.load_model(mujoco.MjModel.from_xml_path(str(path)))
    from_spec = stc_mj.load_model(mujoco.MjSpec.from_file(str(path)))
    # Same compiled model, same binary: equal and hashed alike, whatever the source.
    assert lamp == from_text == from_mj == from_spec
    assert len({lamp, from_text, from_mj, from_spec}) == 1
    assert lamp.kind == "planar_chain" and lamp.controls_are_stiffness
    assert lamp.joint_names == ("base_x", "base_z", "q1", "joint2", "joint3")
    assert lamp.mj.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    # The exact binary recompiles bit-identically (the run folder's copy is the model solved).
    again = stc_mj.Model(lamp.mjb, "", "copy")
    assert np.array_equal(again.written.body_inertia, lamp.written.body_inertia)
    assert hashlib.sha256(lamp.mjb).hexdigest() == lamp.digest
    with pytest.raises(FileNotFoundError, match="model file not found"):
        stc_mj.load_model(tmp_path / "missing.xml")
    with pytest.raises(ValueError, match="does not compile"):
        stc_mj.load_model(
            "<mujoco><worldbody><body><joint type='bogus'/></body></worldbody></mujoco>"
        )


def test_problem_and_options_are_hashable_and_apart():
    a, b = stc_mj.get_example("MPA1a"), stc_mj.get_example("MPA1a")
    assert hash(a.problem) == hash(b.problem) and a.problem == b.problem
    assert hash(a.options) == hash(b.options) and a.options == b.options
    assert len({a, b}) == 1
    finer = a.replace(partitions=32, ipopt={"mu_init": 1e-9})
    assert finer.problem == a.problem  # the mesh is an option, not the physics
    assert finer.options.ipopt_options == {"mu_init": 1e-9}
    with pytest.raises(ValueError, match=r"partitions must be an integer in \[2, 4096\]"):
        stc_mj.SolveOptions(partitions=1)
    with pytest.raises(ValueError, match="unknown hessian 'newton'"):
        stc_mj.SolveOptions(hessian="newton")


def _readme_solve_flags() -> list[str]:
    usage = README.split("stc-mj solve [", 1)[1].split("```", 1)[0]
    usage = usage.split("stc-mj examples", 1)[0]
    return sorted(set(re.findall(r"--[a-z][a-z-]+", usage)))


# A value for every flag of the README's usage block that takes one.
FLAG_VALUES = {
    "--example": "MPA1a",
    "--scenario": None,  # given below
    "--out": None,
    "--transcription": "trapezoidal",
    "--partitions": "6",
    "--backend": "symbolic",
    "--mode": "default",
    "--max-iter": "400",
    "--tol": "1e-7",
    "--hessian": "exact",
    "--guess": "linear",
    "--warm-start": None,
    "--ctrl-guess": "0.001",
    "--ipopt": "mu_init=1e-5",
    "--midpoint-ctrl": "linear",
    "--ctrl-rate-weight": "1e-6",
    "--lower-bound": "off",
}


@pytest.mark.slow
def test_every_readme_solve_flag_parses_and_reaches_summary(tmp_path):
    flags = _readme_solve_flags()
    assert {"--hessian", "--guess", "--no-reference", "--partitions"} <= set(flags)
    parser = _parser()
    for flag in flags:  # each parses on its own
        value = FLAG_VALUES.get(flag, "")
        if flag in ("--scenario", "--warm-start", "--out"):
            value = str(tmp_path / "x")
        argv = ["solve", flag] + ([value] if value else [])
        if flag == "--scenario":
            argv = ["solve", "--scenario", value]
        parser.parse_args(argv)
    # Every SolveOptions field is a flag but rollout_ctrl (a table of rows: a scenario's
    # [rollout], tests/test_impact.py), and one solve with all of them set records each.
    fields = {f.name for f in dataclasses.fields(stc_mj.SolveOptions)}
    assert fields - set(FLAGS) == {"rollout_ctrl"}
    assert set(FLAGS.values()) <= set(flags) | {"--ctrl-guess", "--ipopt"}
    out = tmp_path / "all-flags"
    argv = ["solve", "--example", "MPA1a", "--out", str(out), "--no-validate"]
    for flag in FLAGS.values():
        argv += [flag, FLAG_VALUES[flag]]
    assert main(argv) in (0, 1)
    options = json.loads((out / "summary.json").read_text())["options"]
    assert options == {
        "partitions": 6,
        "transcription": "trapezoidal",
        "backend": "symbolic",
        "hessian": "exact",
        "guess": "linear",
        "ctrl_guess": [0.001, 0.001],
        "rollout_ctrl": [],
        "max_iter": 400,
        "tol": 1e-7,
        "ipopt": {"mu_init": 1e-5},
        "midpoint_ctrl": "linear",
        "ctrl_rate_weight": 1e-6,
        "lower_bound": "off",
    }


@pytest.mark.slow
def test_damped_chain_solves_and_validates_on_mujoco(tmp_path):
    """Joint damping and armature are MuJoCo's passive forces: the symbolic backend refuses them,
    so the unpowered reference (once on that backend) used to refuse a converged solve (exit 2).
    The reference now runs on MuJoCo too: solve and validate both exit 0."""
    scenario = _damped_scenario(tmp_path)
    run = tmp_path / "run"
    code = main(["solve", "--scenario", str(scenario), "--out", str(run)])
    assert code == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "converged" and summary["verdict"] == "realisable"
    record = json.loads((run / "validation.json").read_text())
    assert record["unpowered_reference"]["status"] == "converged"
    assert main(["validate", str(run)]) == 0


def _run(argv: list[str], cwd: Path, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=600, env=env, **kw)


@pytest.mark.slow
def test_run_folder_moved_away_from_its_model_still_works(tmp_path):
    """solve in one folder, move the run elsewhere, delete the model file, then validate, plot,
    render (and view under Xvfb when available) from a third folder: every reader uses the run's
    own model.mjb."""
    first, second, third = (tmp_path / n for n in ("first", "second", "third"))
    for d in (first, second, third):
        d.mkdir()
    _damped_scenario(first)
    done = _run([*STC_MJ, "solve", "--scenario", "stick.toml", "--out", "run"], first)
    assert done.returncode == 0, done.stderr
    shutil.move(str(first / "run"), str(second / "moved"))
    shutil.rmtree(first)  # the model file is gone too
    moved = str(second / "moved")
    done = _run([*STC_MJ, "validate", moved, "--no-reference"], third)
    assert done.returncode == 0, done.stderr
    done = _run([*STC_MJ, "plot", moved], third)
    assert done.returncode == 0, done.stderr
    assert (second / "moved" / "trajectory.png").stat().st_size > 10_000
    done = _run([*STC_MJ, "render", moved, "--png", "strip.png", "--size", "320x240"], third)
    if done.returncode == 7:
        pytest.skip(f"no OpenGL context here: {done.stderr.strip()}")
    assert done.returncode == 0, done.stderr
    assert (third / "strip.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if shutil.which("xvfb-run") is None:
        return
    view = subprocess.run(
        ["xvfb-run", "-a", "-s", "-screen 0 800x600x24", *STC_MJ, "view", moved,
         "--max-seconds", "1"],
        cwd=third, capture_output=True, text=True, timeout=120,
        env=dict(os.environ, MUJOCO_GL="glfw"),
    )  # fmt: skip
    assert view.returncode == 0, view.stderr[-2000:]
    assert "Space" in view.stdout  # the key map it prints on start


MEMORY_SCRIPT = """
import os, stc_mj
def rss():
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
sc = stc_mj.get_example("MPA1b")
mem = []
for i in range(20):
    stc_mj.solve(sc)
    mem.append(rss())
print(mem[4], mem[-1])
"""


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mujoco"])
def test_memory_stays_flat_over_20_solves(backend):
    """Each solve's NLP releases its MuJoCo callbacks: after a warm-up of 5 solves, 15 more
    add less than 5% to the resident memory (the cyclic garbage of 20 solves used to add 70%)."""
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_SCRIPT], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    after_warmup, last = map(int, out.stdout.split())
    assert last <= 1.05 * after_warmup, (after_warmup / 2**20, last / 2**20)


def test_auto_guess_of_a_weighted_sum_does_not_depend_on_term_order():
    """The term with the largest weight decides the thesis's guess, however the sum is
    written (the last term used to decide: 'com_path + 0.1*power' got the linear guess)."""
    from stc_mj.guesses import auto_guess

    base = stc_mj.get_example("MTC1a").problem
    one = dataclasses.replace(base, objective="com_path + 0.1*power")
    other = dataclasses.replace(base, objective="0.1*power + com_path")
    assert auto_guess(one) == auto_guess(other) == "com_path"
    assert auto_guess(dataclasses.replace(base, objective="0.1*com_path + power")) == "linear"
    assert auto_guess(dataclasses.replace(base, objective="power + base_path")) == "linear"


def test_status_and_verdict_are_enums_with_one_meaning_table():
    from stc_mj.outcome import STATUS_EXIT, STATUS_MEANING, VERDICT_MEANING

    assert set(STATUS_EXIT) == set(STATUS_MEANING) == set(stc_mj.Status)
    assert set(VERDICT_MEANING) == set(stc_mj.Verdict)
    assert stc_mj.Status("converged") is stc_mj.Status.CONVERGED
    assert stc_mj.Status.CONVERGED == "converged" and f"{stc_mj.Status.FAILED}" == "failed"
    assert json.dumps({"s": stc_mj.Verdict.REALISABLE}) == '{"s": "realisable"}'
    with pytest.raises(ValueError):
        stc_mj.Status("solved")


def test_thresholds_have_one_registry_for_their_flags():
    from stc_mj.validation.verdict import THRESHOLD_FLAGS

    assert set(THRESHOLD_FLAGS) == {f.name for f in dataclasses.fields(stc_mj.Thresholds)}
    args = _parser().parse_args(["validate", "x", "--max-angle-deviation", "2.5"])
    from stc_mj.cli.args import thresholds

    assert thresholds(args) == stc_mj.Thresholds(max_angle_deviation_deg=2.5)


@pytest.mark.slow
def test_readme_scenario_example_solves_as_written(tmp_path):
    """The README's scenario block, copied literally, converges and is realisable (it named a
    lamp.xml that does not exist and was infeasible)."""
    block = README.split("### Scenario files", 1)[1].split("```toml", 1)[1].split("```", 1)[0]
    path = tmp_path / "readme.toml"
    path.write_text(block)
    out = tmp_path / "run"
    assert main(["solve", "--scenario", str(path), "--out", str(out), "--no-reference"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "converged" and summary["verdict"] == "realisable"
