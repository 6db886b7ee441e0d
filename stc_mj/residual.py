"""Equation-of-motion residuals from MuJoCo's inverse dynamics, as one CasADi Function.

For npts points, column p of Z is z_p = [q; v; a; ctrl] (nz = nq + 2 nv + nu rows) and column p of
the result is r_p = qfrc_inverse(q, v, a) - qfrc_actuator(q, v, ctrl) (nv rows, N or N.m): zero
where the motion obeys Newton's laws with the actuators as the only applied forces.

The Jacobian is block-diagonal (one nv x nz block per point). Its q, v, a columns come from
`mjd_inverseFD` with actuation subtracted (forward differences); its ctrl columns from MuJoCo's
actuator model at unit controls, exact for actuators whose force is affine in ctrl (checked at
construction). One Python-level call per evaluation covers every point.
"""

from __future__ import annotations

import copy

import casadi as ca
import mujoco
import numpy as np

FD_EPS = 1e-6  # forward-difference step of mjd_inverseFD; ~1e-7..2e-6 relative error (notes)


def derivative_model(m: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of m usable by mjd_inverseFD (which refuses RK4); inverse dynamics are unchanged."""
    md = copy.deepcopy(m)
    if md.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        md.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    md.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    return md


def _check_affine_in_ctrl(m: mujoco.MjModel) -> None:
    for a in range(m.nu):
        if m.actuator_dyntype[a] != 0:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
            raise ValueError(f"actuator '{name}' has activation dynamics; ctrl must act directly")


def residuals(m: mujoco.MjModel, d: mujoco.MjData, z: np.ndarray) -> np.ndarray:
    """r (nv, npts) for z (nz, npts); see the module docstring."""
    nq, nv, nu = m.nq, m.nv, m.nu
    out = np.empty((nv, z.shape[1]))
    for p in range(z.shape[1]):
        _set(d, z[:, p], nq, nv, nu)
        mujoco.mj_inverse(m, d)
        out[:, p] = d.qfrc_inverse
        mujoco.mj_fwdActuation(m, d)
        out[:, p] -= d.qfrc_actuator
    return out


def residual_jacobian_blocks(m: mujoco.MjModel, d: mujoco.MjData, z: np.ndarray) -> np.ndarray:
    """(npts, nz, nv): block p holds d r_p / d z_p TRANSPOSED (row i = derivative by z_i)."""
    nq, nv, nu = m.nq, m.nv, m.nu
    nz = nq + 2 * nv + nu
    blocks = np.empty((z.shape[1], nz, nv))
    dfdq, dfdv, dfda = (np.zeros((nv, nv)) for _ in range(3))
    for p in range(z.shape[1]):
        _set(d, z[:, p], nq, nv, nu)
        mujoco.mjd_inverseFD(m, d, FD_EPS, True, dfdq, dfdv, dfda, None, None, None, None)
        blocks[p, :nq] = dfdq
        blocks[p, nq : nq + nv] = dfdv
        blocks[p, nq + nv : nq + 2 * nv] = dfda
        # Actuator force is affine in ctrl: d qfrc_actuator / d ctrl_j = f(e_j) - f(0).
        mujoco.mj_inverse(m, d)  # refresh the actuator lengths and moments at this state
        d.ctrl[:] = 0.0
        mujoco.mj_fwdActuation(m, d)
        f0 = d.qfrc_actuator.copy()
        for j in range(nu):
            d.ctrl[:] = 0.0
            d.ctrl[j] = 1.0
            mujoco.mj_fwdActuation(m, d)
            blocks[p, nq + 2 * nv + j] = -(d.qfrc_actuator - f0)
    return blocks


def _set(d: mujoco.MjData, zp: np.ndarray, nq: int, nv: int, nu: int) -> None:
    d.qpos[:] = zp[:nq]
    d.qvel[:] = zp[nq : nq + nv]
    d.qacc[:] = zp[nq + nv : nq + 2 * nv]
    d.ctrl[:] = zp[nq + 2 * nv : nq + 2 * nv + nu]


class _Jacobian(ca.Callback):
    def __init__(self, owner: MujocoResidual, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        self.construct(owner.name() + "_jac", opts)

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        o = self._owner
        return ca.Sparsity.dense(o.nz, o.npts) if i == 0 else ca.Sparsity.dense(o.nv, o.npts)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._owner.jacobian_sparsity

    def eval(self, args: list) -> list:
        o = self._owner
        blocks = residual_jacobian_blocks(o.m, o.d, np.array(args[0]))
        # Column-major storage of the block-diagonal matrix visits, for each point and each z_i,
        # the nv residual rows: exactly MuJoCo's transposed block layout, flattened row-major.
        return [ca.DM(o.jacobian_sparsity, blocks.ravel())]


class MujocoResidual(ca.Callback):
    """CasADi Function Z (nz, npts) -> R (nv, npts) evaluated by MuJoCo (see module docstring)."""

    def __init__(self, name: str, m: mujoco.MjModel, npts: int, opts: dict | None = None):
        ca.Callback.__init__(self)
        _check_affine_in_ctrl(m)
        self.m = derivative_model(m)
        self.d = mujoco.MjData(self.m)
        self.npts = npts
        self.nv = m.nv
        self.nz = m.nq + 2 * m.nv + m.nu
        self.jacobian_sparsity = ca.diagcat(*([ca.Sparsity.dense(self.nv, self.nz)] * npts))
        self._jacobians: list[_Jacobian] = []  # CasADi holds no Python reference: keep them
        self.evaluations = 0
        self.construct(name, opts or {})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.nz, self.npts)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.nv, self.npts)

    def eval(self, args: list) -> list:
        self.evaluations += 1
        return [ca.DM(residuals(self.m, self.d, np.array(args[0])))]

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        # Without this CasADi assumes every output depends on every input, and IPOPT factorises
        # a dense block of the KKT matrix (30x slower at 32 partitions).
        return self.jacobian_sparsity

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        jac = _Jacobian(self, opts)
        self._jacobians.append(jac)
        return jac
