"""The CasADi side of `inverse.MujocoResidual`: its derivative callbacks and their plumbing.

_Jacobian is the residual's Jacobian dR/dZ (block-diagonal, one nv x nz block per point).
With second derivatives, the residual also gives CasADi its reverse mode directly: _Adjoint
maps adjoint seeds Lambda (nv, npts) to J^T Lambda, and _AdjointJacobian is that map's
Jacobian, whose block by Z is the Hessian of lambda^T r: block-diagonal, one nz x nz block per
point. That is what CasADi differentiates for the exact Hessian of the Lagrangian (forward or
reverse over the reverse sweep), so no pattern is larger than a few times nz^2 npts.

(The earlier route let CasADi differentiate J itself: d vec(J) / d vec(Z), a sparsity with
nv*npts * nz*npts rows. Its nonzeros were few, but CasADi's triplet, transpose and reshape of
that pattern allocate per row: memory grew as npts^2, 3 GB at 512 partitions, bad_alloc at
4096. The Hessian values are the same to the bit where CasADi's seeds are unit vectors per
point (Hermite-Simpson, trapezoidal: the same products, summed in the same order); thesis_fd's
points mix decision variables, and there the order of two sums differs: ~1e-16 relative.)

All read their sizes, memoised evaluations and cancellation token from the MujocoResidual
that owns them. _fill, _points and _LastValue move numbers between CasADi's buffers and NumPy
without building a DM per call; _stopped_or turns a cancelled solve into NaN.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from .inverse import MujocoResidual


def block_diagonal(nblocks: int, rows: int, cols: int) -> ca.Sparsity:
    """nblocks dense rows x cols blocks on the diagonal, built in O(nnz) (no per-block calls)."""
    nnz = nblocks * rows * cols
    colind = np.arange(nblocks * cols + 1, dtype=np.int64) * rows
    row = (np.arange(nblocks)[:, None, None] * rows + np.arange(rows)[None, None, :]).repeat(
        cols, axis=1
    )
    assert row.size == nnz
    return ca.Sparsity(nblocks * rows, nblocks * cols, colind.tolist(), row.ravel().tolist())


def _stopped_or(stop: threading.Event, compute, nan_output):
    """compute(), or nan_output() once the solve's cancellation token `stop` is set.

    A KeyboardInterrupt escaping a callback makes CasADi print a Python traceback; returning
    NaN instead ends IPOPT at once (invalid number), and the solve then reports the interrupt.
    """
    if stop.is_set():
        return nan_output()
    try:
        return compute()
    except KeyboardInterrupt:
        stop.set()
        return nan_output()


def _fill(stop: threading.Event, buffer, compute) -> int:
    """Write compute() (a flat array in CasADi's nonzero order) into an output buffer, or NaN
    once the solve is being cancelled (see _stopped_or); 0 as eval_buffer returns. A buffer
    of None (an output CasADi does not need) is left alone."""
    if buffer is None:
        return 0
    out = np.frombuffer(buffer, dtype=np.float64)
    out[:] = _stopped_or(stop, compute, lambda: np.nan)
    return 0


def _points(buffer, nz: int, npts: int) -> np.ndarray:
    """The (nz, npts) input from its nonzero buffer (column-major: one z_p after another)."""
    return np.frombuffer(buffer, dtype=np.float64).reshape(npts, nz).T


def _seeds(buffer, nv: int, npts: int, nadj: int) -> np.ndarray:
    """The adjoint seeds (nv, npts * nadj) as (nadj, npts, nv); None (all zero) as zeros."""
    if buffer is None:
        return np.zeros((nadj, npts, nv))
    return np.frombuffer(buffer, dtype=np.float64).reshape(nadj, npts, nv)


def _weighted(blocks: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """sum_j blocks[p, ..., j, ...] lam[d, p, j] over the residual index j, for each seed d.

    blocks (npts, A, nv, B) -> (nadj, npts, A, B). Summed from 0 in ascending j, one
    product at a time, as CasADi's own sparse product J^T lambda does: the same bits.
    """
    nadj, npts, nv = lam.shape
    out = np.zeros((nadj, npts, blocks.shape[1], blocks.shape[3]))
    for j in range(nv):
        out += blocks[None, :, :, j, :] * lam[:, :, j, None, None]
    return out


class _LastValue:
    """Remember the last result by its input's bytes: CasADi evaluates a callback several times
    at the same point (g and its Jacobian; the adjoint and its Jacobian)."""

    def __init__(self, compute):
        self._compute = compute
        self._key: bytes | None = None
        self._value: Any = None
        self.computed = 0

    def __call__(self, z: np.ndarray) -> np.ndarray:
        key = z.tobytes()
        if key != self._key:
            self._value = self._compute(z)
            self._key = key
            self.computed += 1
        return self._value


class _Jacobian(ca.Callback):
    def __init__(self, owner: MujocoResidual, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        self.construct(owner.name() + "_jac", opts)

    def get_n_in(self) -> int:
        """CasADi: two inputs, Z (nz, npts) and the unused nominal output R (nv, npts)."""
        return 2

    def get_n_out(self) -> int:
        """CasADi: one output, the block-diagonal Jacobian dR/dZ."""
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """CasADi: dense (nz, npts) for Z, dense (nv, npts) for the nominal output."""
        o = self._owner
        return ca.Sparsity.dense(o.nz, o.npts) if i == 0 else ca.Sparsity.dense(o.nv, o.npts)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """CasADi: the block-diagonal pattern, one dense nv x nz block per point."""
        return self._owner.jacobian_sparsity

    def has_eval_buffer(self) -> bool:
        """CasADi: evaluate by eval_buffer."""
        return True  # write into CasADi's buffers: no DM built per call

    def eval_buffer(self, arg, res) -> int:
        """CasADi: write the Jacobian's nonzeros (CCS order) for Z = arg[0] into res[0]."""
        o = self._owner
        z = _points(arg[0], o.nz, o.npts)
        # Column-major storage of the block-diagonal matrix visits, for each point and each
        # z_i, the nv residual rows: MuJoCo's transposed block layout, flattened row-major.
        return _fill(o.stop, res[0], lambda: o.jacobian_blocks(z).ravel())


class _Adjoint(ca.Callback):
    """CasADi's reverse mode of the residual for nadj seeds: (Z, R, Lambda) -> J^T Lambda.

    Lambda is (nv, npts * nadj), one (nv, npts) seed after another; the result (nz, npts *
    nadj) likewise. Its Jacobian (_AdjointJacobian) carries the Hessian blocks.
    """

    def __init__(self, owner: MujocoResidual, nadj: int, name: str, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        self.nadj = nadj
        o = owner
        # d out / d Z: for each seed, one dense nz x nz block per point (the Hessian of
        # lambda_d^T r, dense as the pattern of d vec(J) / d Z was); d out / d Lambda: J^T.
        hess = block_diagonal(o.npts, o.nz, o.nz)
        self.hessian_sparsity = ca.vertcat(*([hess] * nadj)) if nadj > 1 else hess
        self.transpose_sparsity = block_diagonal(o.npts * nadj, o.nz, o.nv)
        self.construct(name, opts)

    def get_n_in(self) -> int:
        """CasADi: three inputs, Z (nz, npts), the nominal R and the seeds Lambda."""
        return 3

    def get_n_out(self) -> int:
        """CasADi: one output, J^T Lambda (nz, npts * nadj)."""
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """CasADi: dense Z (nz, npts), dense R (nv, npts), dense Lambda (nv, npts * nadj)."""
        o = self._owner
        return ca.Sparsity.dense(*[(o.nz, o.npts), (o.nv, o.npts), (o.nv, o.npts * self.nadj)][i])

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """CasADi: dense (nz, npts * nadj)."""
        o = self._owner
        return ca.Sparsity.dense(o.nz, o.npts * self.nadj)

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        """CasADi: the patterns are declared (undeclared, CasADi would assume dense ones)."""
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        """CasADi: Hessian blocks by Z, nothing by R, J^T's blocks by Lambda."""
        o = self._owner
        if iind == 0:
            return self.hessian_sparsity
        if iind == 1:
            return ca.Sparsity(o.nz * o.npts * self.nadj, o.nv * o.npts)
        return self.transpose_sparsity

    def has_jacobian(self) -> bool:
        """CasADi: the Jacobian is provided (second derivatives of the residual)."""
        return True

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        """CasADi: the Hessian blocks and J^T (an _AdjointJacobian)."""
        jac = _AdjointJacobian(self, name, opts)
        self._owner._jacobians.append(jac)
        return jac

    def has_eval_buffer(self) -> bool:
        """CasADi: evaluate by eval_buffer."""
        return True

    def eval_buffer(self, arg, res) -> int:
        """CasADi: write J^T Lambda (column-major) for Z = arg[0], Lambda = arg[2]."""
        o = self._owner
        z = _points(arg[0], o.nz, o.npts)
        lam = _seeds(arg[2], o.nv, o.npts, self.nadj)
        blocks = lambda: o.jacobian_blocks(z)[:, :, :, None]  # noqa: E731 (npts, nz, nv, 1)
        return _fill(o.stop, res[0], lambda: _weighted(blocks(), lam).ravel())


class _AdjointJacobian(ca.Callback):
    """The Jacobian of _Adjoint: d(J^T Lambda)/dZ (the Hessian blocks of lambda^T r, from the
    residual's finite-difference second derivatives), nothing by R, and J^T by Lambda."""

    def __init__(self, adjoint: _Adjoint, name: str, opts: dict):
        ca.Callback.__init__(self)
        self._adjoint = adjoint
        self._owner = adjoint._owner
        self.evaluations = 0
        self.construct(name, opts)

    def get_n_in(self) -> int:
        """CasADi: four inputs, Z, R, Lambda and the nominal output J^T Lambda."""
        return 4

    def get_n_out(self) -> int:
        """CasADi: three outputs, the Jacobians by Z, by R (empty) and by Lambda."""
        return 3

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """CasADi: the adjoint's inputs, then its output."""
        a = self._adjoint
        return a.sparsity_in(i) if i < 3 else a.sparsity_out(0)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """CasADi: the adjoint's declared Jacobian patterns."""
        return self._adjoint.get_jac_sparsity(0, i, False)

    def has_eval_buffer(self) -> bool:
        """CasADi: evaluate by eval_buffer."""
        return True

    def eval_buffer(self, arg, res) -> int:
        """CasADi: write the Hessian blocks (res[0]) and J^T's blocks (res[2]), CCS order."""
        o, nadj = self._owner, self._adjoint.nadj
        self.evaluations += 1
        z = _points(arg[0], o.nz, o.npts)
        if res[0] is not None:
            lam = _seeds(arg[2], o.nv, o.npts, nadj)
            # Column (p, k) holds, for each seed d, rows i: sum_j D[p, i, j, k] lambda_d[p, j].
            _fill(
                o.stop,
                res[0],
                lambda: np.transpose(_weighted(o.hessian_blocks(z), lam), (1, 3, 0, 2)).ravel(),
            )
        # Column (d, p, j) holds rows i: d r_j / d z_i at point p, the same for every seed.
        return _fill(
            o.stop,
            res[2],
            lambda: np.broadcast_to(
                np.transpose(o.jacobian_blocks(z), (0, 2, 1)), (nadj, o.npts, o.nv, o.nz)
            ).ravel(),
        )
