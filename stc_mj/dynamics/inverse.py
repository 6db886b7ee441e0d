"""Equation-of-motion residuals from MuJoCo's inverse dynamics, as one CasADi Function.

For npts points, column p of Z is z_p = [q; v; a; ctrl] (nz = nq + 2 nv + nu rows) and column p of
the result is r_p = qfrc_inverse(q, v, a) - qfrc_actuator(q, v, ctrl) (nv rows, N or N.m): zero
where the motion obeys Newton's laws with the actuators as the only applied forces.

The Jacobian is block-diagonal (one nv x nz block per point). Its q, v, a columns come from
`mjd_inverseFD` with actuation subtracted (forward differences); its ctrl columns from MuJoCo's
actuator model at unit controls, exact for actuators whose force is affine in ctrl (checked at
construction). One Python-level call per evaluation covers every point. The derivative
callbacks CasADi asks MujocoResidual for (Jacobian; with second derivatives, its reverse mode and
that map's Jacobian, which holds the Hessian blocks of lambda^T r) are in callbacks.py.
"""

from __future__ import annotations

import copy
import threading

import casadi as ca
import mujoco
import numpy as np

from . import native
from .callbacks import _Adjoint, _fill, _Jacobian, _LastValue, _points

FD_EPS = 1e-6  # forward-difference step of mjd_inverseFD; ~1e-7..2e-6 relative error (notes)
HESSIAN_STEP = 1e-4  # central-difference step on the Jacobian blocks: error ~1e-5 relative


def derivative_model(m: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of m usable by mjd_inverseFD, which refuses RK4: RK4 becomes Euler. The
    continuous-time inverse dynamics (M a + c - passive forces) do not depend on the integrator,
    so the residual is the same; the replay uses the model's own integrator."""
    md = copy.deepcopy(m)
    if md.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        md.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    md.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    # Joint limits are bounds of the NLP; as MuJoCo constraints they would add a force that
    # switches on at the range's edge, a kink in the residual. Contacts are off already.
    md.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    # invdiscrete makes mj_inverse the inverse of the discrete-time step: the residual would
    # then not be the continuous-time equations of motion the collocation enforces.
    md.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE)
    return md


def check_affine_in_ctrl(m: mujoco.MjModel) -> None:
    """Refuse actuators with activation dynamics (filters, muscles): ctrl must act directly."""
    _check_affine_in_ctrl(m)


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


def residual_jacobian_blocks(
    m: mujoco.MjModel, d: mujoco.MjData, z: np.ndarray, *, with_q: bool = True, with_a: bool = True
) -> np.ndarray:
    """(npts, nz, nv): block p holds d r_p / d z_p TRANSPOSED (row i = derivative by z_i).

    with_q / with_a = False leave the q / a rows zero (mjd_inverseFD skips those perturbations)."""
    nq, nv, nu = m.nq, m.nv, m.nu
    nz = nq + 2 * nv + nu
    blocks = np.empty((z.shape[1], nz, nv))
    dfdq, dfdv, dfda = (np.zeros((nv, nv)) for _ in range(3))
    for p in range(z.shape[1]):
        _set(d, z[:, p], nq, nv, nu)
        mujoco.mjd_inverseFD(
            m, d, FD_EPS, True, dfdq if with_q else None, dfdv, dfda if with_a else None,
            None, None, None, None,
        )  # fmt: skip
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


def second_order_variables(m: mujoco.MjModel, d: mujoco.MjData, seed: int = 0) -> np.ndarray:
    """Indices k among q and v (z[:nq + nv]) on which the Jacobian blocks depend.

    Probed at random states: a free base's translation and its linear velocity drop out of the
    equations of motion (Galilean invariance), so they need no second derivatives. a and ctrl
    never do: the residual is linear in both.
    """
    rng = np.random.default_rng(seed)
    nq, nv, nu = m.nq, m.nv, m.nu
    z = np.vstack(
        [
            rng.uniform(-2, 2, (nq, 2)),
            rng.normal(0, 2, (nv, 2)),
            rng.normal(0, 10, (nv, 2)),
            rng.uniform(0, 10, (nu, 2)),
        ]
    )
    base = residual_jacobian_blocks(m, d, z)
    scale = np.abs(base).max()
    keep = []
    for k in range(nq + nv):
        zk = z.copy()
        zk[k] += 1e-3
        if np.abs(residual_jacobian_blocks(m, d, zk) - base).max() > 1e-7 * scale:
            keep.append(k)
    return np.array(keep, int)


def residual_hessian_blocks(
    m: mujoco.MjModel, d: mujoco.MjData, z: np.ndarray, vary: np.ndarray, mixed_from_q: bool = True
) -> np.ndarray:
    """(npts, nz, nv, nz): D[p, i, j, k] = d^2 r_j / dz_i dz_k at point p.

    Central differences of MuJoCo's Jacobian blocks over the variables `vary` (from
    second_order_variables), step HESSIAN_STEP: ~1e-5 relative error against exact second
    derivatives (forward differences gave 4e-4 and doubled IPOPT's iterations on the com_path
    examples). The a and ctrl rows follow by symmetry, since d^2 r / da^2, d^2 r / dctrl^2 and
    their cross terms vanish (r is linear in a and ctrl).

    mixed_from_q: a velocity probe differences only the v and ctrl rows; its q rows,
    d^2 r / dq dv, are the q probes' v rows (symmetry of second derivatives), its a rows zero
    (M depends on q only). This skips mjd_inverseFD's position perturbations, the costly ones:
    MPA1c's Hessian blocks took 30% less (bench, section 5).
    """
    nz = z.shape[0]
    npts = z.shape[1]
    nq, nv = m.nq, m.nv
    out = np.zeros((npts, nz, m.nv, nz))
    for k in vary:
        step = HESSIAN_STEP * np.maximum(1.0, np.abs(z[k]))
        zp, zm = z.copy(), z.copy()
        zp[k] += step
        zm[k] -= step
        only_v = mixed_from_q and nq <= k < nq + nv
        kw = {"with_q": not only_v, "with_a": not only_v}
        diff = residual_jacobian_blocks(m, d, zp, **kw) - residual_jacobian_blocks(m, d, zm, **kw)
        out[:, :, :, k] = diff / (2 * step)[:, None, None]
    if mixed_from_q:
        vq = [i for i in vary if i < nq]
        for k in (k for k in vary if k >= nq):
            out[:, vq, :, k] = out[:, k, :, vq]  # both (len(vq), npts, nv)
    linear = np.setdiff1d(np.arange(nz), vary)
    # d/dz_l of column i for l in the linear set equals d/dz_i of column l (symmetry).
    for i in vary:
        out[:, i][:, :, linear] = np.transpose(out[:, linear][:, :, :, i], (0, 2, 1))
    return out


def _set(d: mujoco.MjData, zp: np.ndarray, nq: int, nv: int, nu: int) -> None:
    d.qpos[:] = zp[:nq]
    d.qvel[:] = zp[nq : nq + nv]
    d.qacc[:] = zp[nq + nv : nq + 2 * nv]
    d.ctrl[:] = zp[nq + 2 * nv : nq + 2 * nv + nu]


class MujocoResidual(ca.Callback):
    """CasADi Function Z (nz, npts) -> R (nv, npts) evaluated by MuJoCo (see module docstring).

    second_order=True also provides finite-difference second derivatives (central differences
    of the Jacobian blocks), so IPOPT can use exact-Hessian steps with MuJoCo's dynamics.
    stop: the solve's cancellation token; once set, every evaluation returns NaN (IPOPT stops).
    The NLP that builds this callback owns it (nlp.build.Nlp.callbacks): CasADi keeps no Python
    reference, and the callback must live as long as the solver that calls it.
    """

    def __init__(
        self,
        name: str,
        m: mujoco.MjModel,
        npts: int,
        opts: dict | None = None,
        second_order: bool = False,
        stop: threading.Event | None = None,
    ):
        ca.Callback.__init__(self)
        self.stop = stop if stop is not None else threading.Event()  # the solve's cancel token
        _check_affine_in_ctrl(m)
        self.m = derivative_model(m)
        self.d = mujoco.MjData(self.m)
        self.npts = npts
        self.nv = m.nv
        self.nz = m.nq + 2 * m.nv + m.nu
        self.jacobian_sparsity = ca.diagcat(*([ca.Sparsity.dense(self.nv, self.nz)] * npts))
        self._jacobians: list[ca.Callback] = []  # CasADi holds no Python reference: keep them
        self.evaluations = 0
        self.second_order = second_order
        self.vary = second_order_variables(self.m, self.d) if second_order else np.zeros(0, int)
        # The C kernel (stc_mj/native.py) when it builds, else the Python loops of this module;
        # implementation says which: "native, 2 threads" or "python: <reason>".
        self.native, self.implementation = native.kernel(self.m)
        self.values: _LastValue
        self.jacobian_blocks: _LastValue
        self.hessian_blocks: _LastValue
        if self.native is not None:
            self.values = _LastValue(lambda z: self._kernel().residuals(z))
            self.jacobian_blocks = _LastValue(lambda z: self._kernel().jacobian_blocks(z, FD_EPS))
            self.hessian_blocks = _LastValue(
                lambda z: self._kernel().hessian_blocks(z, self.vary, FD_EPS, HESSIAN_STEP)
            )
        else:
            self.values = _LastValue(lambda z: residuals(self.m, self.d, z))
            self.jacobian_blocks = _LastValue(lambda z: residual_jacobian_blocks(self.m, self.d, z))
            self.hessian_blocks = _LastValue(
                lambda z: residual_hessian_blocks(self.m, self.d, z, self.vary)
            )
        self.construct(name, opts or {})

    def _kernel(self) -> native.Kernel:
        assert self.native is not None  # the memo closures that call this exist only with it
        return self.native

    def release(self) -> None:
        """Drop what makes reference cycles (the memo closures, the derivative callbacks, the
        kernel's threads and buffers), so the callback is freed as soon as its NLP is, not at
        the garbage collector's leisure (it counts Python objects, not CasADi's memory).
        Evaluating it afterwards raises."""
        for jac in self._jacobians:
            jac._owner = None  # type: ignore[assignment]
        self._jacobians.clear()
        self.values = self.jacobian_blocks = self.hessian_blocks = None  # type: ignore[assignment]
        if self.native is not None:
            self.native.close()
            self.native = None

    def get_n_in(self) -> int:
        """CasADi: one input, Z (nz, npts)."""
        return 1

    def get_n_out(self) -> int:
        """CasADi: one output, R (nv, npts)."""
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """CasADi: Z is dense (nz, npts)."""
        return ca.Sparsity.dense(self.nz, self.npts)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """CasADi: R is dense (nv, npts)."""
        return ca.Sparsity.dense(self.nv, self.npts)

    def has_eval_buffer(self) -> bool:
        """CasADi: evaluate by eval_buffer."""
        return True

    def eval_buffer(self, arg, res) -> int:
        """CasADi: write R (N or N.m, column-major) for Z = arg[0] into res[0]."""
        self.evaluations += 1
        z = _points(arg[0], self.nz, self.npts)
        return _fill(self.stop, res[0], lambda: self.values(z).T.ravel())  # (nv, npts) column-major

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        """CasADi: the Jacobian's pattern is declared."""
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        """CasADi: block-diagonal, one dense nv x nz block per point."""
        # Without this CasADi assumes every output depends on every input, and IPOPT factorises
        # a dense block of the KKT matrix (30x slower at 32 partitions).
        return self.jacobian_sparsity

    def has_jacobian(self) -> bool:
        """CasADi: the Jacobian is provided."""
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        """CasADi: the Jacobian from MuJoCo's finite differences (a _Jacobian)."""
        jac = _Jacobian(self, opts)
        self._jacobians.append(jac)
        return jac

    def has_reverse(self, nadj: int) -> bool:
        """CasADi: reverse mode is provided with second_order (for the Hessian's sake)."""
        return self.second_order

    def get_reverse(
        self, nadj: int, name: str, inames: list, onames: list, opts: dict
    ) -> ca.Function:
        """CasADi: J^T times nadj adjoint seeds (an _Adjoint), whose own Jacobian holds the
        block-diagonal Hessian of lambda^T r: memory linear in the number of points."""
        adj = _Adjoint(self, nadj, name, opts)
        self._jacobians.append(adj)
        return adj
