"""MuJoCo's inverse dynamics against the independent Lagrangian derivation, and the callback."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from stc_mj.dynamics.inverse import MujocoResidual, residuals


def random_points(rng, n):
    return np.vstack(
        [
            rng.uniform(-3, 3, (5, n)),  # q: m and rad, angles over full turns
            rng.normal(0, 4, (5, n)),  # v
            rng.normal(0, 30, (5, n)),  # a
            rng.uniform(0, 500, (2, n)),  # stiffness, N.m/rad
        ]
    )


def test_residual_matches_lagrangian(model, sym):
    z = random_points(np.random.default_rng(0), 200)
    d = mujoco.MjData(model)
    r_mj = residuals(model, d, z)
    r_sym = np.array(sym.residual.map(z.shape[1])(z))
    scale = np.abs(r_sym).max(axis=0)
    # Two exact evaluations of the same equations in double precision: rounding only.
    assert np.max(np.abs(r_mj - r_sym).max(axis=0) / scale) < 1e-10


def test_mass_matrix_matches(model, sym):
    d = mujoco.MjData(model)
    m_full = np.zeros((5, 5))
    for q in np.random.default_rng(1).uniform(-3, 3, (20, 5)):
        d.qpos[:] = q
        mujoco.mj_forward(model, d)
        mujoco.mj_fullM(model, d, m_full)
        assert m_full == pytest.approx(np.array(sym.mass_matrix(q)), rel=1e-12, abs=1e-15)


def test_free_fall_needs_no_force(model):
    """A body accelerating at -g with no rotation needs zero generalised force."""
    z = np.zeros((17, 1))
    z[2] = 1.2
    z[5:10, 0] = [0.3, 1.0, 0, 0, 0]
    z[11, 0] = -9.81  # a_z
    r = residuals(model, mujoco.MjData(model), z)
    assert np.abs(r).max() < 1e-12  # exact up to rounding


def test_callback_values_and_sparse_jacobian(model, sym):
    npts = 6
    z = random_points(np.random.default_rng(2), npts)
    f = MujocoResidual("r", model, npts)
    x = ca.MX.sym("z", 17, npts)
    jac_mj = ca.Function("j", [x], [ca.jacobian(f(x), x)])
    jac_sym = ca.Function("j", [x], [ca.jacobian(sym.residual.map(npts)(x), x)])
    sparsity = jac_mj.sparsity_out(0)
    assert sparsity.nnz() == npts * 5 * 17  # one dense 5x17 block per point, nothing else
    j_mj, j_sym = np.array(jac_mj(z)), np.array(jac_sym(z))
    # Forward differences with eps 1e-6 are accurate to ~1e-6 relative (MuJoCo notes).
    assert np.abs(j_mj - j_sym).max() / np.abs(j_sym).max() < 1e-5
    assert np.array(f(z)) == pytest.approx(np.array(sym.residual.map(npts)(z)), abs=1e-9)
    # All points in one Python-level call.
    f.evaluations = 0
    f(z)
    assert f.evaluations == 1


def test_symbolic_sites_match_mujoco(model, sym):
    d = mujoco.MjData(model)
    for q in np.random.default_rng(4).uniform(-3, 3, (10, 5)):
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        assert np.array(sym.site_positions(q)).T == pytest.approx(d.site_xpos[:, [0, 2]], abs=1e-14)
        mujoco.mj_comPos(model, d)
        assert np.array(sym.centre_of_mass(q)).ravel() == pytest.approx(
            d.subtree_com[1][[0, 2]], abs=1e-14
        )
