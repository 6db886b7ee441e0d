"""Model features are honoured or refused by name, before solving, and `inspect` agrees with
`solve` (one function, nlp.checks.check_model, decides both) (issue 17, items 2-4 and 7's
frictionloss)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import stc_mj
from stc_mj.cli import main
from stc_mj.dynamics.inverse import derivative_model, residuals

ARM = """<mujoco>
  <option timestep="0.002" integrator="RK4">{flags}</option>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 -1 0" damping="0.05"{friction}/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.5"/>
      <site name="s1" pos="0.1 0 0"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 -1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.3"/>
        <site name="s2" pos="0.2 0 0"/>
      </body>
    </body>
  </worldbody>
  {tendon}
  <actuator>
    <motor name="m1" joint="shoulder" ctrlrange="-5 5"{force}/>
    <{second} name="m2" joint="elbow" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
"""


def _arm(tmp_path, flags="", friction="", tendon="", force="", second="motor"):
    path = tmp_path / "arm.xml"
    path.write_text(ARM.format(flags=flags, friction=friction, tendon=tendon, force=force,
                               second=second))  # fmt: skip
    return path


def test_invdiscrete_is_cleared_for_the_residual(tmp_path):
    """With <flag invdiscrete="enable"/> mj_inverse inverts the discrete step (the residual was
    3.9e-10 where the continuous-time one is 0.54 N). The residual model clears the flag: at
    MuJoCo's own continuous-time forward acceleration the residual vanishes (to round-off)."""
    model = stc_mj.load_model(_arm(tmp_path, flags='<flag invdiscrete="enable"/>'))
    assert model.written.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE)
    assert any("invdiscrete" in n for n in model.notes)
    md = derivative_model(model.mj)
    assert not md.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE)
    d = mujoco.MjData(md)
    rng = np.random.default_rng(3)
    z = []
    for _ in range(4):
        d.qpos[:], d.qvel[:], d.ctrl[:] = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        mujoco.mj_forward(md, d)
        z.append(np.concatenate([d.qpos, d.qvel, d.qacc, d.ctrl]))
    r = residuals(md, mujoco.MjData(md), np.array(z).T)
    assert np.abs(r).max() < 1e-9  # continuous-time inverse of continuous-time forward


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("tendon", "tendon 't' has a length range [0.1, 0.5] m that MuJoCo enforces"),
        ("force", "actuator 'm1' is forcelimited (forcerange [-1, 1])"),
        ("filter", "actuator 'm2' has activation dynamics"),
        ("friction", "joint 'shoulder' has frictionloss 0.2 (dry friction)"),
    ],
)
def test_unmodelled_features_are_refused_by_name_and_inspect_agrees(
    tmp_path, capsys, kind, message
):
    kw = {
        "tendon": {"tendon": '<tendon><spatial name="t" limited="true" range="0.1 0.5">'
                             '<site site="s1"/><site site="s2"/></spatial></tendon>'},
        "force": {"force": ' forcelimited="true" forcerange="-1 1"'},
        "filter": {"second": 'general dyntype="filter" dynprm="0.1" gainprm="1"'},
        "friction": {"friction": ' frictionloss="0.2"'},
    }[kind]  # fmt: skip
    path = _arm(tmp_path, **kw)
    assert main(["inspect", str(path)]) == 2
    out = capsys.readouterr().out
    assert "cannot be used" in out and message in out, out
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        f'model = "{path.name}"\nduration = 1.0\npartitions = 8\nobjective = "effort"\n'
        "[initial]\nshoulder = 0.0\nelbow = 0.0\n[final]\nshoulder = 30.0\nelbow = 20.0\n"
    )
    assert main(["solve", "--scenario", str(scenario), "--out", str(tmp_path / "r")]) == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "note:" not in ln]
    assert len(errors) == 1 and message in errors[0], errors  # one line, before solving


def test_a_pose_outside_a_joint_range_is_refused_before_solving(tmp_path, capsys):
    """It ran 73 iterations and then said infeasible; now one line before anything is built."""
    xml = ARM.format(flags="", friction="", tendon="", force="", second="motor").replace(
        'name="elbow" type="hinge" axis="0 -1 0"',
        'name="elbow" type="hinge" axis="0 -1 0" limited="true" range="-90 90"',
    )
    (tmp_path / "arm.xml").write_text(xml.replace("<mujoco>", '<mujoco><compiler angle="degree"/>'))
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        'model = "arm.xml"\nduration = 1.0\npartitions = 8\nobjective = "effort"\n'
        "[initial]\nshoulder = 0.0\nelbow = 0.0\n[final]\nshoulder = 30.0\nelbow = 120.0\n"
    )
    assert main(["solve", "--scenario", str(scenario), "--out", str(tmp_path / "r")]) == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "note:" not in ln]
    assert errors == [
        "stc-mj: the final pose at t = 1 s puts joint 'elbow' at 120 deg, outside its range "
        "[-90, 90] deg"
    ], errors


POLE = """<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <body name="pole" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0" range="-30 30" damping="0.01"/>
      <inertial pos="0 0 0.25" mass="1" diaginertia="1e-4 1e-4 1e-4"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="hinge" ctrlrange="-5 5"/></actuator>
</mujoco>
"""


def test_a_replay_that_meets_a_joint_limit_names_it_and_the_time(tmp_path):
    """A pole balanced upright (unstable: errors grow as exp(6.3 t)) moved from 2 deg to -2 deg
    in 3 s: the open-loop replay falls onto a stop at +-30 deg that the plan never comes near.
    The verdict named only the deviation; now a reason names the joint, the side, the limit in
    degrees and the first time the limit acts, and validation.json keeps it."""
    path = tmp_path / "pole.xml"
    path.write_text(POLE)
    problem = stc_mj.scenario.scenario_problem(
        {
            "model": str(path),
            "duration": 3.0,
            "partitions": 60,
            "objective": "effort",
            "initial": {"hinge": 2.0, "velocity": {"hinge": 0.0}},
            "final": {"hinge": -2.0, "velocity": {"hinge": 0.0}},
        }
    )
    sol = stc_mj.solve(problem)
    assert sol.status == "converged"
    v = stc_mj.validate(sol)
    assert v.verdict == "not_realisable"
    assert np.abs(sol.trajectory.qpos[:, 0]).max() < np.radians(2.5)  # the plan stays near 0
    # The first replay step at or beyond +-30 deg, read off the replay independently.
    q = np.degrees(v.replay.simulated_qpos[:, 0])
    beyond = np.abs(q) >= 30.0
    assert beyond.any(), "the replay did not fall onto the stop"
    first = int(np.argmax(beyond))
    side = "upper" if q[first] > 0 else "lower"
    assert len(v.limits_met) == 1
    hit = v.limits_met[0]
    assert (hit.joint, hit.side, hit.unit, hit.plan_t) == ("hinge", side, "deg", None)
    assert hit.limit == pytest.approx(30.0 if side == "upper" else -30.0, abs=1e-9)
    assert hit.t == v.replay.t[first]  # the same step (jnt_margin is 0 here)
    text = f"the replay meets joint 'hinge''s {side} limit {hit.limit:.4g} deg at t = "
    assert any(r.startswith(text) for r in v.reasons), v.reasons
    assert v.to_dict()["joint_limits_met"][0]["t_s"] == hit.t
