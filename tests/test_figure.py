"""The figure builder: the lamp it writes is the packaged lamp; other chains solve and validate."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import slow_after

from stc_mj import load_model, solve
from stc_mj.cli import main
from stc_mj.figure import Figure, build_xml, thesis_lamp
from stc_mj.scenario import ScenarioError, load_scenario, scenario_problem
from stc_mj.testing import assert_paths_close, assert_realisable

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("STC_MJ_CACHE", str(tmp_path / "cache"))


def test_builder_writes_the_packaged_lamp():
    built = mujoco.MjModel.from_xml_string(build_xml(thesis_lamp()))
    lamp = load_model().mj
    for n in ("nq", "nv", "nu", "nbody", "njnt", "nsite"):
        assert getattr(built, n) == getattr(lamp, n), n
    for obj, count in (
        (mujoco.mjtObj.mjOBJ_JOINT, lamp.njnt),
        (mujoco.mjtObj.mjOBJ_BODY, lamp.nbody),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, lamp.nu),
        (mujoco.mjtObj.mjOBJ_SITE, lamp.nsite),
    ):
        for i in range(count):
            assert mujoco.mj_id2name(built, obj, i) == mujoco.mj_id2name(lamp, obj, i)
    # Same analytic cylinder formulas on both sides: equal to rounding.
    for field in (
        "body_mass",
        "body_inertia",
        "body_ipos",
        "body_pos",
        "jnt_axis",
        "jnt_type",
        "actuator_gainprm",
        "actuator_ctrlrange",
        "site_pos",
        "body_parentid",
    ):
        np.testing.assert_allclose(
            getattr(built, field), getattr(lamp, field), rtol=1e-12, atol=0, err_msg=field
        )
    assert built.opt.timestep == lamp.opt.timestep == 2**-10
    assert built.opt.disableflags == lamp.opt.disableflags
    assert built.opt.integrator == lamp.opt.integrator


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            dict(lengths=(0.4, 0.3), radii=(0.02,), densities=(2700.0, 2700.0)),
            "radii has 1 entries",
        ),
        (dict(lengths=(0.4, -0.3), radii=(0.02, 0.01), densities=(2700.0,) * 2), "lengths[1]"),
        (dict(lengths=(), radii=(), densities=()), "at least one link"),
        (
            dict(
                lengths=(0.4, 0.3),
                radii=(0.02, 0.01),
                densities=(2700.0,) * 2,
                springs=(True, False),
            ),
            "springs has 2 entries",
        ),
    ],
)
def test_inconsistent_figures_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Figure(**kwargs)


def test_masses_give_the_same_model_as_densities():
    dens = Figure((0.4, 0.2), (0.02, 0.01), (2700.0, 1000.0))
    mass = Figure.from_masses(
        (0.4, 0.2), (0.02, 0.01), (2700 * math.pi * 0.02**2 * 0.4, 1000 * math.pi * 0.01**2 * 0.2)
    )
    a, b = (mujoco.MjModel.from_xml_string(build_xml(f)) for f in (dens, mass))
    np.testing.assert_allclose(a.body_mass, b.body_mass, rtol=1e-12)


@pytest.mark.parametrize("links", slow_after([2, 4]))
def test_built_figures_jump_and_validate(links):
    if links == 4:
        problem = load_scenario(REPO / "examples" / "four_link_jump.toml")
    else:
        problem = scenario_problem(
            {
                "figure": {
                    "lengths": [0.4, 0.4],
                    "radii": [0.02, 0.005],
                    "densities": [2700.0] * 2,
                },
                "duration": 2.0,
                "partitions": 16,
                "initial": {"x0": 0.0, "y0": 0.0, "q1": 90.0, "q2": 60.0},
                "final": {"x0": 2.0, "y0": 0.0, "q1": 90.0, "q2": 45.0},
            },
            source="two_link",
        )
    m = problem.model.mj
    assert (m.nq, m.nu) == (links + 2, links - 1)
    sol = solve(problem)
    assert sol.status == "converged", sol.message
    v = assert_realisable(sol)
    # Resolved Hermite-Simpson solutions replay to ~1e-5 m / 0.01 deg (measured 4e-6 / 0.007),
    # per coordinate of the plan against its replay.
    assert_paths_close(sol, v, position_m=1e-3, angle_deg=0.1)


def test_joint_limits_hold_at_the_solution():
    problem = scenario_problem(
        {
            "figure": {
                "lengths": [0.4, 0.4],
                "radii": [0.02, 0.005],
                "densities": [2700.0] * 2,
                "limits": [[-40.0, -10.0]],
            },
            "duration": 2.0,
            "partitions": 16,
            "backend": "symbolic",
            "mode": "thesis",
            "initial": {"x0": 0.0, "y0": 0.0, "q1": 90.0, "q2": 60.0},
            "final": {"x0": 2.0, "y0": 0.0, "q1": 90.0, "q2": 75.0},
        },
        source="limited",
    )
    sol = solve(problem)
    assert sol.status == "converged", sol.message
    rel = np.degrees(sol.trajectory.qpos[:, 3])
    assert rel.min() >= -40 - 1e-4 and rel.max() <= -10 + 1e-4  # IPOPT tolerance 1e-6 rad


def test_figure_table_errors_name_the_field():
    base = {
        "duration": 2.0,
        "initial": {"x0": 0.0, "y0": 0.0, "q1": 90.0},
        "final": {"x0": 1.0, "y0": 0.0, "q1": 90.0},
    }
    with pytest.raises(ScenarioError, match="unknown key 'figure.lenghts'; did you mean 'lengths'"):
        scenario_problem(base | {"figure": {"lenghts": [0.4]}}, source="s")
    with pytest.raises(ScenarioError, match="radii has 2 entries; lengths has 1"):
        scenario_problem(
            base | {"figure": {"lengths": [0.4], "radii": [0.1, 0.2], "densities": [1.0]}},
            source="s",
        )
    with pytest.raises(ScenarioError, match="model .an MJCF file. or \\[figure\\]"):
        scenario_problem(base | {"model": "x.xml", "figure": {}}, source="s")


def test_model_command(tmp_path, capsys):
    out = tmp_path / "figure.xml"
    code = main(
        [
            "model",
            "--links",
            "4",
            "--length",
            "0.4,0.3,0.3,0.15",
            "--radius",
            "0.02,0.005,0.005,0.01",
            "--density",
            "2700",
            "--no-spring",
            "3",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert (m.nq, m.nu) == (6, 2)
    assert [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)] == [
        "spring1",
        "spring3",
    ]
    assert (
        main(
            [
                "model",
                "--links",
                "3",
                "--length",
                "0.4,0.3",
                "--radius",
                "0.02",
                "--density",
                "2700",
                "--out",
                str(tmp_path / "x.xml"),
            ]
        )
        == 2
    )
    assert "one per link" in capsys.readouterr().err
    _ = dataclasses


def test_a_figure_with_feet_stands_on_heel_and_toe():
    """feet = true: contacts on, two spheres of foot_radius under the foot's ends whose lowest
    points are the heel and toe sites (to round-off: the site is placed there), nothing else
    touching; with the foot flat at base_z = radius + foot_radius both sites are on the floor
    and MuJoCo finds exactly the two sphere contacts there (distance 0 to round-off)."""
    fig = Figure((0.2, 0.3, 0.15), (0.01, 0.01, 0.03), (1000.0,) * 3, feet=True, foot_radius=0.002)
    m = mujoco.MjModel.from_xml_string(build_xml(fig))
    assert not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    touching = [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
        for g in range(m.ngeom)
        if m.geom_contype[g] or m.geom_conaffinity[g]
    ]
    assert touching == ["floor", "heel", "toe"]
    d = mujoco.MjData(m)
    d.qpos[1] = 0.01 + 0.002
    mujoco.mj_forward(m, d)
    for name in ("heel", "toe"):
        site, geom = d.site(name).xpos, d.geom(name).xpos
        assert site[2] == pytest.approx(0.0, abs=1e-12)
        assert geom[2] - 0.002 == pytest.approx(site[2], abs=1e-12)
        assert site[0] == pytest.approx(0.0 if name == "heel" else 0.2, abs=1e-12)
    pairs = sorted(
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(c.geom[1])) for c in d.contact[: d.ncon]
    )
    assert pairs == ["heel", "toe"]
    assert max(abs(c.dist) for c in d.contact[: d.ncon]) <= 1e-12


def test_a_figure_with_motors_and_its_scenario_keys(tmp_path):
    """actuators = "motors": a torque motor per joint after the first link, ctrl in -1..1 times
    motor_torque N.m; the scenario's [figure] keys feet, foot_radius, actuators, motor_torque
    reach the model, and a wrong value is a one-line error naming the field."""
    fig = Figure((0.2, 0.3), (0.01, 0.01), (1000.0, 1000.0), actuators="motors", motor_torque=2.5)
    m = mujoco.MjModel.from_xml_string(build_xml(fig))
    assert [m.actuator(i).name for i in range(m.nu)] == ["motor1"]
    assert m.actuator_gear[0, 0] == 2.5
    np.testing.assert_array_equal(m.actuator_ctrlrange[0], [-1.0, 1.0])
    text = (Path(__file__).parent.parent / "examples" / "four_link_jump.toml").read_text()
    text = text.replace(
        "densities = [2700.0, 2700.0, 2700.0, 2700.0]  # kg/m^3",
        "densities = [2700.0, 2700.0, 2700.0, 2700.0]\nfeet = true\nfoot_radius = 0.003\n"
        'actuators = "motors"\nmotor_torque = 4.0',
    )
    path = tmp_path / "lamp.toml"
    path.write_text(text)
    mj = load_scenario(path).problem.model.mj
    assert mj.actuator_gear[:, 0].tolist() == [4.0, 4.0, 4.0]
    assert mj.geom("heel").size[0] == 0.003
    path.write_text(text.replace('actuators = "motors"', 'actuators = "pistons"'))
    with pytest.raises(ScenarioError, match="figure.actuators") as err:
        load_scenario(path)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="motor_torque must be"):
        Figure((0.2,), (0.01,), (1000.0,), motor_torque=-1.0)
