"""Any MJCF model: kinematics, passive elements, closed-form optimal controls, refusals."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest

from stc_mj import Problem, SolveOptions, solve
from stc_mj.dynamics.inverse import derivative_model, residuals
from stc_mj.dynamics.kinematics import kinematics
from stc_mj.model import compile_model, contact_pairs, load_model
from stc_mj.nlp import build_nlp
from stc_mj.scenario import ScenarioError, scenario_problem
from stc_mj.units import coordinates
from stc_mj.validation import validate

# A 3-D chain: rotated bodies, off-origin joint anchors, a ref (qpos0), slides and hinges about
# different axes, passive springs, damping and armature, a position servo, a motor and a
# velocity servo. Nothing planar about it.
CHAIN = """
<mujoco>
  <option timestep="0.002" integrator="RK4"/>
  <worldbody>
    <body name="a" pos="0.1 0.2 1" quat="0.9 0.1 0.3 0.2">
      <joint name="s1" type="slide" axis="1 0.5 0" damping="0.3" armature="0.1"/>
      <geom type="box" size="0.1 0.05 0.02" mass="2"/>
      <body name="b" pos="0.3 0 0" euler="10 20 30">
        <joint name="h1" type="hinge" axis="0 1 0" pos="0.05 0 0.02" ref="0.3"
               stiffness="4" springref="0.1" damping="0.2"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1"/>
        <site name="tip_b" pos="0.4 0 0"/>
        <body name="c" pos="0.4 0 0">
          <joint name="h2" type="hinge" axis="0.3 0 1" armature="0.02"/>
          <geom type="capsule" fromto="0 0 0 0.2 0.1 0" size="0.02" mass="0.5"/>
          <site name="tip_c" pos="0.2 0.1 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="servo" joint="h1" kp="20" kv="1"/>
    <motor name="motor" joint="h2" gear="2" ctrlrange="-4 4"/>
    <velocity name="slider" joint="s1" kv="3"/>
  </actuator>
</mujoco>
"""

# A rotor: one hinge about y, no gravity, inertia I = 0.2 + armature 0.05 kg.m^2, a motor.
ROTOR = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="rotor">
      <joint name="spin" type="hinge" axis="0 1 0" armature="0.05"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.1 0.2 0.1"/>
      <geom type="cylinder" size="0.2 0.02" euler="90 0 0" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="spin"/></actuator>
</mujoco>
"""

# A pendulum: point mass 1.5 kg at 0.8 m from the hinge (negligible rod), motor gear 2.
PENDULUM = """
<mujoco>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="pole" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 -0.8" mass="1.5" diaginertia="1e-6 1e-6 1e-6"/>
      <geom type="sphere" pos="0 0 -0.8" size="0.05" contype="0" conaffinity="0"/>
      <site name="bob" pos="0 0 -0.8"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="hinge" gear="2"/></actuator>
</mujoco>
"""


def _write(tmp_path, name, xml):
    path = tmp_path / f"{name}.xml"
    path.write_text(textwrap.dedent(xml))
    return str(path)


def test_kinematics_match_mujoco_on_a_3d_chain(tmp_path):
    m = load_model(_write(tmp_path, "chain", CHAIN)).mj
    d = mujoco.MjData(m)
    kin = kinematics(m)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(50):
        q, v, u = rng.uniform(-2, 2, m.nq), rng.normal(0, 2, m.nv), rng.uniform(-3, 3, m.nu)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
        mujoco.mj_forward(m, d)
        worst = max(
            worst,
            np.abs(np.array(kin.site_positions(q)) - d.site_xpos.T).max(),
            np.abs(np.array(kin.body_positions(q)) - d.xipos.T).max(),
            np.abs(np.array(kin.centre_of_mass(q)).ravel() - d.subtree_com[0]).max(),
            np.abs(np.array(kin.actuator_force(q, v, u)).ravel() - d.actuator_force).max(),
            abs(float(kin.power(q, v, u)) - d.actuator_force @ d.actuator_velocity),
        )
    # Both sides are the same rigid-body formulas in double precision: round-off only.
    assert worst < 1e-12


def test_residual_respects_damping_springs_and_armature(tmp_path):
    """At MuJoCo's own forward-dynamics acceleration the residual vanishes, so passive forces
    (joint springs, damping, armature) are on the same side as in the simulator."""
    m = load_model(_write(tmp_path, "chain", CHAIN)).mj
    d = mujoco.MjData(m)
    md = derivative_model(m)
    rng = np.random.default_rng(4)
    z = []
    for _ in range(20):
        d.qpos[:], d.qvel[:] = rng.uniform(-1, 1, m.nq), rng.normal(0, 1, m.nv)
        d.ctrl[:] = rng.uniform(-2, 2, m.nu)
        mujoco.mj_forward(m, d)
        z.append(np.concatenate([d.qpos, d.qvel, d.qacc, d.ctrl]))
    r = residuals(md, mujoco.MjData(md), np.array(z).T)
    # mj_forward solves M a = f by a factorisation; the residual re-multiplies: ~1e-14 N.
    assert np.abs(r).max() < 1e-9
    # and without the passive forces the residual would not vanish: they are large here
    plain = derivative_model(m)
    plain.dof_damping[:] = 0
    plain.jnt_stiffness[:] = 0
    assert np.abs(residuals(plain, mujoco.MjData(plain), np.array(z).T)).max() > 0.1


@pytest.mark.parametrize(
    "integrator, replay_with, replayed, bound_deg",
    [
        # RK4 at 2^-10 s with the control held at each step's midpoint: ~1e-7 rad.
        ("RK4", "rk4", "RK4", 1e-4),
        # the replay's default is RK4 whatever the model's integrator: as accurate
        ("Euler", "rk4", "RK4", 1e-4),
        # the model's semi-implicit Euler is first order: dt * max|v| / 2 = 1e-3 rad = 0.056 deg
        ("Euler", "model", "EULER", 0.1),
    ],
)
def test_rotor_rest_to_rest_matches_the_closed_form(
    tmp_path, integrator, replay_with, replayed, bound_deg
):
    """Least effort rest to rest through angle th in time T of inertia I: u(t) is linear,
    u = 6 I th / T^2 (1 - 2 t / T), and J = 12 I^2 th^2 / T^3 (the double integrator)."""
    xml = ROTOR.replace('gravity="0 0 0"', f'gravity="0 0 0" integrator="{integrator}"')
    path = _write(tmp_path, "rotor", xml)
    inertia, th, duration = 0.25, 2.0, 1.5
    problem = scenario_problem(
        {
            "model": path,
            "duration": duration,
            "partitions": 10,
            "objective": "effort",
            "initial": {"spin": 0.0, "velocity": {"spin": 0.0}},
            "final": {"spin": math.degrees(th), "velocity": {"spin": 0.0}},
        }
    )
    sol = solve(problem)
    assert sol.status == "converged"
    expected = 12 * inertia**2 * th**2 / duration**3
    # Hermite-Simpson is exact for a cubic q and a linear u: only IPOPT's tolerance remains.
    assert sol.objective == pytest.approx(expected, rel=1e-6)
    t = sol.trajectory.t
    u_exact = 6 * inertia * th / duration**2 * (1 - 2 * t / duration)
    assert np.abs(sol.trajectory.ctrl[:, 0] - u_exact).max() < 1e-5 * np.abs(u_exact).max()
    v = validate(sol, integrator=replay_with)
    assert v.verdict == "realisable"
    assert v.replay.integrator == replayed
    assert v.max_angle_deviation_deg < bound_deg
    if integrator == "Euler" and replay_with == "model":  # and it is first order indeed
        assert v.max_angle_deviation_deg > 0.01


def test_pendulum_held_still_needs_the_static_torque(tmp_path):
    """Holding a pendulum at angle th: u = m g l sin(th) / gear, constant (closed form)."""
    path = _write(tmp_path, "pendulum", PENDULUM)
    th = math.radians(50.0)
    problem = scenario_problem(
        {
            "model": path,
            "duration": 1.0,
            "partitions": 8,
            "objective": "effort",
            "initial": {"hinge": 50.0, "velocity": {"hinge": 0.0}},
            "final": {"hinge": 50.0, "velocity": {"hinge": 0.0}},
            # pinned at every node (else swinging down and back up costs less effort)
            "keyframes": [{"t": k / 8, "hinge": 50.0} for k in range(1, 8)],
        }
    )
    sol = solve(problem)
    assert sol.status == "converged"
    # The hinge axis is +y: a positive angle swings the bob (below the hinge) towards -x, where
    # gravity's torque about +y is -m g l sin(th); the motor holds it with +m g l sin(th).
    u = 1.5 * 9.81 * 0.8 * math.sin(th) / 2.0
    assert np.abs(sol.trajectory.ctrl[:, 0] - u).max() < 1e-6 * u
    assert np.abs(sol.trajectory.qpos[:, 0] - th).max() < 1e-8


def test_site_path_objective_follows_sampled_curve(tmp_path):
    """The bob tracks a circle arc given by samples: the solution's bob is on the samples."""
    path = _write(tmp_path, "pendulum", PENDULUM)
    t = np.linspace(0.0, 1.0, 21)
    angle = np.radians(10 + 40 * t)
    samples = [
        [float(ti), -0.8 * math.sin(a), 0.0, 1 - 0.8 * math.cos(a)]
        for ti, a in zip(t, angle, strict=True)
    ]
    problem = scenario_problem(
        {
            "model": path,
            "duration": 1.0,
            "partitions": 20,
            "objective": "site_path",
            "initial": {"hinge": 10.0},
            "final": {"hinge": 50.0},
            "path": {"point": "bob", "samples": samples},
        }
    )
    sol = solve(problem)
    assert sol.status == "converged"
    # The arc is exactly reachable (it is the bob's own circle) and is joined linearly between
    # samples only in the target: deviation is the chord's sagitta, < 0.8 (2 deg)^2 / 8 m.
    nodes = sol.trajectory.is_node
    bob = np.array(
        [
            kinematics(load_model(path).mj).site_positions(q)[:, 0]
            for q in sol.trajectory.qpos[nodes]
        ]
    )
    target = np.array(
        [np.interp(sol.trajectory.t[nodes], t, np.array(samples)[:, k]) for k in (1, 2, 3)]
    ).T
    assert np.abs(bob[:, :].squeeze() - target).max() < 0.8 * math.radians(2) ** 2 / 8 + 1e-6


def test_joint_coordinates_and_partial_keyframes(tmp_path):
    path = _write(tmp_path, "chain", CHAIN)
    m = load_model(path).mj
    cs = coordinates(m)
    assert cs.kind == "joints" and cs.names == ("s1", "h1", "h2")
    assert list(cs.is_angle) == [False, True, True] and cs.position == (0,)
    problem = scenario_problem(
        {
            "model": path,
            "duration": 1.0,
            "partitions": 4,
            "objective": "effort",
            "initial": {"s1": 0.0, "h1": 30.0, "h2": 0.0},
            "final": {"qpos": [0.1, 0.2, 0.3]},
            "keyframes": [{"t": 0.5, "h2": 90.0, "velocity": {"s1": 0.25}}],
            "controls": {"lower": {"motor": -4.0}, "upper": {"motor": 4.0}},
        }
    )
    assert problem.initial_qpos == pytest.approx((0.0, math.radians(30), 0.0))
    assert problem.ctrl_lower == (-math.inf, -4.0, -math.inf)  # servo, slider: not limited
    pose = [k for k in problem.keyframes if k.order == 0]
    speed = [k for k in problem.keyframes if k.order == 1]
    assert pose[0].rows == ((0.0, 0.0, 1.0),) and pose[0].values == pytest.approx((math.pi / 2,))
    assert speed[0].rows == ((1.0, 0.0, 0.0),) and speed[0].values == (0.25,)
    assert not problem.floor  # a model that is not a planar chain has no floor by default
    sol = solve(problem)
    assert sol.status == "converged"
    nlp = build_nlp(problem.problem, problem.options)
    assert any(label.startswith("velocity") for label in nlp.labels)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"initial": {"s1": 0.0, "h1": 0.0, "hx": 0.0}}, "unknown key 'initial.hx'"),
        ({"initial": {"s1": 0.0, "h1": 0.0}}, "missing h2"),
        ({"objective": "com_path"}, "needs a planar chain"),
        ({"backend": "symbolic"}, "symbolic backend derives planar chains only"),
        ({"guess": "ballistic"}, "guess 'ballistic' moves a planar chain's base"),
        (
            {
                "objective": "site_path",
                "path": {"point": "nowhere", "samples": [[0, 0, 0, 0], [1, 0, 0, 0]]},
            },
            "no site or body named 'nowhere'",
        ),
        ({"controls": {"lower": {"servoo": 1.0}}}, "did you mean 'servo'"),
        # the motor is limited to +-4 here, and MuJoCo clamps ctrl in the replay
        ({"controls": {"upper": {"motor": 5.0}}}, r"'motor' \[-4, 5\] exceed its ctrlrange"),
    ],
)
def test_generic_model_refusals_name_the_field(tmp_path, change, message):
    data = {
        "model": _write(tmp_path, "chain", CHAIN),
        "duration": 1.0,
        "partitions": 4,
        "objective": "effort",
        "initial": {"s1": 0.0, "h1": 0.0, "h2": 0.0},
        "final": {"s1": 0.1, "h1": 0.0, "h2": 0.0},
    } | change
    with pytest.raises(ValueError, match=message):
        solve(scenario_problem(data))


def test_unsupported_models_are_refused(tmp_path):
    free = (
        "<mujoco><worldbody><body><freejoint name='root'/><geom size='0.1'/></body>"
        "</worldbody></mujoco>"
    )
    with pytest.raises(ScenarioError, match="joint 'root' is a free joint"):
        scenario_problem({"model": _write(tmp_path, "free", free), "initial": {}, "final": {}})
    eq = CHAIN.replace(
        "</actuator>", "</actuator><equality><joint joint1='h1' joint2='h2'/></equality>"
    )
    problem = Problem(
        duration=1.0, initial_qpos=(0, 0, 0), final_qpos=(0, 0, 0), ctrl_lower=(-1,) * 3,
        ctrl_upper=(1,) * 3, model=_write(tmp_path, "eq", eq), objective="effort", floor=False,
    )  # fmt: skip
    with pytest.raises(ValueError, match="equality constraint"):
        solve(problem, SolveOptions(partitions=4))


def test_contacts_are_listed_and_disabled(tmp_path):
    xml = PENDULUM.replace('contype="0" conaffinity="0"', "").replace(
        "<worldbody>", '<worldbody><geom name="floor" type="plane" size="2 2 0.1"/>'
    )
    path = _write(tmp_path, "touch", xml)
    assert (
        contact_pairs(compile_model(path)) == [("floor", "geom1")]
        or len(contact_pairs(compile_model(path))) == 1
    )
    m = load_model(path).mj
    assert m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert contact_pairs(m) == []


def test_force_and_power_objectives_are_mujocos_quadrature(tmp_path):
    """The force objective equals the transcription's quadrature of MuJoCo's own
    actuator_force^2 at the solution's points (the kinematics' actuator model is MuJoCo's)."""
    path = _write(tmp_path, "chain", CHAIN)
    problem = scenario_problem(
        {
            "model": path,
            "duration": 1.0,
            "partitions": 6,
            "objective": "force + 0.5*power",
            "initial": {"s1": 0.0, "h1": 0.0, "h2": 0.0, "velocity": {"qvel": [0, 0, 0]}},
            "final": {"s1": 0.1, "h1": 20.0, "h2": -30.0, "velocity": {"qvel": [0, 0, 0]}},
        }
    )
    sol = solve(problem)
    assert sol.status == "converged"
    m = load_model(path).mj
    d = mujoco.MjData(m)
    tr = sol.trajectory
    integrand = []
    for q, v, u in zip(tr.qpos, tr.qvel, tr.ctrl, strict=True):
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
        mujoco.mj_forward(m, d)
        f = d.actuator_force
        integrand.append(f @ f + 0.5 * (f @ d.actuator_velocity) ** 2)
    h = sol.h
    w = np.where(tr.is_node, h / 3, 2 * h / 3)  # Simpson's weights on nodes and midpoints
    w[[0, -1]] = h / 6
    # Same formulas in double precision on both sides: round-off only.
    assert sol.objective == pytest.approx(float(w @ np.array(integrand)), rel=1e-9)


def test_inspect_names_what_is_refused(tmp_path, capsys):
    from stc_mj import cli

    assert cli.main(["inspect", _write(tmp_path, "chain", CHAIN)]) == 0
    out = capsys.readouterr().out
    assert "nq=3, nv=3, nu=3" in out and "joint h1: hinge; damping 0.2, stiffness 4" in out
    assert "pose coordinates: s1, h1, h2 (m, deg)" in out
    # Joint ranges in the units poses take: degrees for a hinge, metres for a slide (MJCF writes
    # hinge ranges in degrees unless <compiler angle="radian"/>; MuJoCo keeps radians).
    limited = (
        "<mujoco><worldbody><body><joint name='s' type='slide' axis='1 0 0' range='-0.5 0.25'/>"
        "<geom size='0.1'/><body><joint name='h' axis='0 1 0' range='-90 45'/>"
        "<geom size='0.1'/></body></body></worldbody></mujoco>"
    )
    assert cli.main(["inspect", _write(tmp_path, "limited", limited)]) == 0
    out = capsys.readouterr().out
    assert "joint s: slide, range -0.5..0.25 m" in out
    assert "joint h: hinge, range -90..45 deg" in out
    free = "<mujoco><worldbody><body><freejoint name='root'/><geom size='0.1'/></body>"
    assert cli.main(["inspect", _write(tmp_path, "free", free + "</worldbody></mujoco>")]) == 2
    assert "joint 'root' is a free joint" in capsys.readouterr().out


SWING = """
<mujoco>
  <option gravity="0 0 -9.81" integrator="RK4" timestep="0.002"/>
  <worldbody>
    <body name="pole" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.05"/>
      <inertial pos="0 0 -0.8" mass="1.5" diaginertia="1e-6 1e-6 1e-6"/>
    </body>
  </worldbody>
  <actuator><motor name="torque" joint="hinge" gear="2"/></actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def swing_up(tmp_path_factory):
    """A pendulum swung from hanging to upright in 3 s: the end is unstable."""
    path = _write(tmp_path_factory.mktemp("swing"), "swing", SWING)
    problem = scenario_problem(
        {
            "model": path,
            "duration": 3.0,
            "partitions": 40,
            "objective": "effort",
            "initial": {"hinge": 0.0, "velocity": {"hinge": 0.0}},
            "final": {"hinge": 180.0, "velocity": {"hinge": 0.0}},
        }
    )
    sol = solve(problem)
    assert sol.status == "converged"
    return sol


def test_feedback_follows_what_open_loop_amplifies(swing_up):
    from stc_mj.validation import Thresholds

    # Limits of 0.005 deg: the open-loop replay (measured 0.018 deg, amplification 43) fails
    # them while every interval alone is within them (measured 4e-4 deg).
    strict = Thresholds(max_angle_deviation_deg=0.005, max_interval_angle_error_deg=0.005)
    v = validate(swing_up, thresholds=strict)
    assert v.verdict == "not_realisable" and v.max_angle_deviation_deg > 0.01
    fb = v.feedback
    assert fb is not None and fb.tracked
    # measured 8.4e-4 deg with corrections of 0.1% of the control's span
    assert fb.max_angle_deg < 0.2 * v.max_angle_deviation_deg
    assert max(fb.max_correction) < 0.01 and fb.saturated_fraction == 0
    assert "realisable with feedback" in v.reasons[-1]
    assert v.to_dict()["feedback"]["tracked"] is True
    # a realisable verdict needs no feedback replay
    assert validate(swing_up).feedback is None


def test_feedback_without_authority_says_so(swing_up):
    """Bounds that leave the controller no room: every correction is clipped, and the replay
    drifts as the open-loop one does."""
    import dataclasses

    from stc_mj.validation import Thresholds
    from stc_mj.validation.feedback import track
    from stc_mj.validation.replay import schedule

    u = swing_up.trajectory.ctrl[:, 0]
    pinned = dataclasses.replace(
        swing_up.problem, ctrl_lower=(float(u.min()),), ctrl_upper=(float(u.min()) + 1e-9,),
    )  # fmt: skip
    sol = dataclasses.replace(swing_up, problem=pinned)
    fb = track(sol, schedule(sol, pinned.model.mj), Thresholds())
    assert fb.saturated_fraction > 0.9 and not fb.tracked
    assert "not even with feedback" in fb.summary()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run (Debian's xvfb) is absent")
def test_viewer_plays_a_generic_model_under_xvfb(swing_up, tmp_path):
    """The interactive viewer (model as ghost, actuator names in the overlay) on a virtual
    screen: it opens, plays and closes by itself."""
    from stc_mj import save_run

    run = tmp_path / "swing"
    save_run(swing_up, run)
    env = dict(os.environ, MUJOCO_GL="glfw")
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 800x600x24", sys.executable, "-m", "stc_mj.cli",
           "view", str(run), "--max-seconds", "1"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Space" in done.stdout  # the key map it prints on start


def test_planar_chain_with_motors_keeps_thesis_coordinates_and_its_ctrlrange(tmp_path):
    """The lamp's geometry driven by motors: thesis coordinates and the floor, as for the lamp,
    but the controls are the motors' own range, not the springs' stiffness defaults."""
    from stc_mj.model import lamp_model_path

    xml = lamp_model_path().read_text()
    start, end = xml.index("<actuator>"), xml.index("</actuator>")
    motors = (
        '<actuator><motor name="m2" joint="joint2" ctrlrange="-3 3"/>'
        '<motor name="m3" joint="joint3" ctrlrange="-2 2"/>'
    )
    path = tmp_path / "motor_lamp.xml"
    path.write_text(xml[:start] + motors + xml[end:])
    pose = {"x0": 0.0, "y0": 0.3, "q1": 30.0, "q2": 60.0, "q3": 90.0}
    problem = scenario_problem(
        {"model": str(path), "initial": pose, "final": pose | {"x0": 0.5}, "objective": "effort"}
    )
    assert problem.ctrl_lower == (-3.0, -2.0) and problem.ctrl_upper == (3.0, 2.0)
    assert problem.ctrl_guess == (0.0, 0.0) and problem.floor


@pytest.mark.slow
def test_a_one_joint_model_writes_all_its_figures(swing_up, tmp_path):
    """nq = 1: every figure of a validated run folder is written (matplotlib returns a bare
    Axes for one subplot)."""
    from stc_mj import save_run
    from stc_mj.validation import validate, write_validation
    from stc_mj.viewer.plots import plot_run

    v = validate(swing_up)
    run = tmp_path / "one"
    save_run(swing_up, run, extra=lambda folder: write_validation(v, folder))
    names = {p.name for p in plot_run(run)}
    assert {"trajectory.png", "replay.png", "stiffness.png", "deviation.png"} <= names


TENDON = """
<mujoco>
  <worldbody>
    <body name="a" pos="0 0 1">
      <joint name="h1" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="1" contype="0" conaffinity="0"/>
      <body name="b" pos="0.5 0 0">
        <joint name="h2" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="0.5" contype="0"
              conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="coupled"><joint joint="h1" coef="1"/><joint joint="h2" coef="0.5"/></fixed>
  </tendon>
  <actuator>
    <motor name="t" tendon="coupled" ctrlrange="-20 20"/>
    <motor name="m2" joint="h2" ctrlrange="-10 10"/>
  </actuator>
</mujoco>
"""


def test_tendon_actuators_come_from_mujoco_and_replay(tmp_path):
    """A tendon motor: no joint actuator model for power/force objectives (refused, named),
    but the residual is MuJoCo's own, so effort solves and replays (RK4, the default)."""
    data = {
        "model": _write(tmp_path, "tendon", TENDON),
        "duration": 1.0,
        "partitions": 40,
        "objective": "effort",
        "initial": {"h1": 0.0, "h2": 0.0, "velocity": {"qvel": [0, 0]}},
        "final": {"h1": 60.0, "h2": -30.0, "velocity": {"qvel": [0, 0]}},
    }
    sol = solve(scenario_problem(data))
    assert sol.status == "converged"
    v = validate(sol)
    # measured 0.28 deg over the motion, 0.03 deg per interval (the model's own Euler at the
    # same step: 1.1 deg and 0.22 deg, not realisable)
    assert v.verdict == "realisable" and v.replay.integrator == "RK4"
    with pytest.raises(ValueError, match="objective power needs modelled actuator forces.*'t'"):
        solve(scenario_problem(data | {"objective": "power"}))


def test_free_flight_invariants_are_reported_only_where_they_hold(swing_up):
    """Momentum is an invariant of a free flight in the x-z plane only: a pendulum hinged to the
    world is pushed by it (its in-plane "drift" is the world's impulse, not an error), a free
    joint moves out of the plane, a fluid pushes from outside. validation.json then reports no
    drift and says why; the lamp's flight keeps them."""
    from stc_mj import get_example
    from stc_mj.validation.checks import invariants_apply

    d = validate(swing_up).to_dict()
    assert d["invariant_drift"] is None and d["replay_invariant_drift"] is None
    assert "not a planar floating base" in d["invariants_not_applicable"]
    assert invariants_apply(get_example("MPA1c").problem.model.mj) == ""
    free = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    assert "ball or free" in invariants_apply(free)
    planar = """<mujoco><option viscosity="{mu}"/><worldbody><body>
      <joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>
      <joint type="hinge" axis="0 1 0"/><geom size="0.1"/>
      <body pos="0.2 0 0"><joint type="hinge" axis="0 1 0"/><geom size="0.05"/></body>
      </body></worldbody></mujoco>"""
    assert invariants_apply(mujoco.MjModel.from_xml_string(planar.format(mu=0))) == ""
    fluid = mujoco.MjModel.from_xml_string(planar.format(mu=0.01))
    assert "fluid" in invariants_apply(fluid)


def test_inspect_shows_ref_springref_fluid_and_site_gears(tmp_path, capsys):
    """Issue 17, item 7: inspect names a joint's ref (qpos0, the zero of the pose coordinates)
    and springref in the units poses take, the medium's fluid forces (which the residual
    includes), and a site actuator's whole gear (its first entry alone read 0)."""
    from stc_mj.cli import main

    path = _write(
        tmp_path,
        "features",
        """<mujoco><option density="1.2" viscosity="0.001"/>
        <worldbody><body><joint name="h" type="hinge" axis="0 1 0" ref="30" stiffness="2"
        springref="10"/><geom size="0.1" fluidshape="ellipsoid"/><site name="s"/></body>
        </worldbody><actuator><motor name="m" joint="h" gear="3"/>
        <general name="st" site="s" gear="0 0 0 0 1 0"/></actuator></mujoco>""",
    )
    main(["inspect", str(path)])
    out = capsys.readouterr().out
    assert "joint h: hinge; stiffness 2, ref (qpos0) 30 deg, springref 10 deg" in out
    assert "actuator m: joint, gear 3," in out
    assert "actuator st: site, gear (0 0 0 0 1 0)," in out
    assert "fluid: density 1.2 kg/m^3, viscosity 0.001 Pa.s; ellipsoid model on 1 geoms" in out
