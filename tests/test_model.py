"""The model contract: structure, names, masses and inertias against the thesis's closed forms."""

from __future__ import annotations

import filecmp
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stc_mj.model import actuator_names, joint_names, lamp_model_path

REPO = Path(__file__).resolve().parents[1]
# Thesis Table 5.1: length (m), radius (m); density 2700 kg/m^3.
LINKS = [(0.4, 0.02), (0.4, 0.005), (0.15, 0.01)]
DENSITY = 2700.0


def test_structure_and_names(model):
    assert (model.nq, model.nv, model.nu) == (5, 5, 2)
    assert joint_names(model) == ("base_x", "base_z", "q1", "joint2", "joint3")
    assert actuator_names(model) == ("spring1", "spring2")
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
    assert bodies == ["world", "link1", "link2", "link3"]
    assert model.opt.gravity[2] == pytest.approx(-9.81, abs=0)
    # Contacts are off (the floor is an NLP constraint) and controls are not clamped.
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL


def test_packaged_model_is_the_repository_model():
    assert filecmp.cmp(lamp_model_path(), REPO / "models" / "luxo.xml", shallow=False)


@pytest.mark.parametrize("i", range(3))
def test_mass_and_inertia_match_closed_forms(model, i):
    length, radius = LINKS[i]
    mass = DENSITY * np.pi * radius**2 * length
    b = i + 1
    # MuJoCo's mesh-free cylinder inertia is analytic: agreement to rounding (1e-12 relative).
    assert model.body_mass[b] == pytest.approx(mass, rel=1e-12)
    assert model.body_ipos[b] == pytest.approx([length / 2, 0, 0], abs=1e-15)
    # Transverse inertia about the joint at the link's end: m (L^2/3 + R^2/4) (thesis).
    transverse_com = np.sort(model.body_inertia[b])[-1]
    about_joint = transverse_com + mass * (length / 2) ** 2
    assert about_joint == pytest.approx(mass * (length**2 / 3 + radius**2 / 4), rel=1e-12)


def test_ctrl_is_stiffness_of_a_spring_with_rest_angle_zero(model):
    d = mujoco.MjData(model)
    d.qpos[:] = [0.3, 0.2, 1.0, 0.4, -0.7]
    d.ctrl[:] = [120.0, 35.0]
    mujoco.mj_forward(model, d)
    # Spring torque k (0 - angle) on the joint it spans, nothing elsewhere (exact arithmetic).
    assert d.qfrc_actuator == pytest.approx([0, 0, 0, -120.0 * 0.4, 35.0 * 0.7], abs=1e-12)
