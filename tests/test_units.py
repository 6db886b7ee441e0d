"""Thesis coordinates (absolute angles, degrees) <-> MuJoCo qpos, against the geometry."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from stc_mj.units import qpos_to_thesis, thesis_rows, thesis_to_qpos


def test_known_pose():
    q = thesis_to_qpos([0.0, 0.0, 90.0, 60.0, 45.0])
    assert q == pytest.approx([0, 0, np.pi / 2, -np.pi / 6, -np.pi / 12], abs=1e-15)


def test_round_trip():
    rng = np.random.default_rng(3)
    s = rng.uniform(-200, 200, size=(50, 5))
    assert qpos_to_thesis(thesis_to_qpos(s)) == pytest.approx(s, abs=1e-12)


def test_absolute_angles_are_the_links_directions(model):
    """Each link's world direction is (cos q_i, sin q_i) with q_i the thesis's absolute angle."""
    d = mujoco.MjData(model)
    s = np.array([0.5, 0.7, 120.0, 33.0, -80.0])
    d.qpos[:] = thesis_to_qpos(s)
    mujoco.mj_kinematics(model, d)
    tips = d.site_xpos[:, [0, 2]]  # base, tip1, tip2, tip3
    for i, length in enumerate([0.4, 0.4, 0.15]):
        a = np.radians(s[2 + i])
        # Exact geometry up to rounding.
        assert tips[i + 1] - tips[i] == pytest.approx(
            length * np.array([np.cos(a), np.sin(a)]), abs=1e-14
        )
    assert tips[0] == pytest.approx(s[:2], abs=1e-15)


def test_rows_select_absolute_angles():
    q = thesis_to_qpos([1.0, 2.0, 10.0, 20.0, 30.0])
    rows = thesis_rows(5, ("q3", "y0"))
    assert rows @ q == pytest.approx([np.radians(30.0), 2.0], abs=1e-15)
    with pytest.raises(ValueError, match="accepted"):
        thesis_rows(5, ("q4",))
