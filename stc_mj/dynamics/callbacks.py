"""The CasADi side of `inverse.MujocoResidual`: its derivative callbacks and their plumbing.

_Jacobian is the residual's Jacobian dR/dZ (block-diagonal, one nv x nz block per point);
_JacobianDerivative is d vec(J) / d vec(Z), what CasADi differentiates for exact Hessians.
Both read their sizes, sparsity patterns, memoised evaluations and cancellation token from the
MujocoResidual that owns them. _fill, _points and _LastValue move numbers between CasADi's
buffers and NumPy without building a DM per call; _stopped_or turns a cancelled solve into NaN.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

if TYPE_CHECKING:
    from .inverse import MujocoResidual


def _hessian_sparsity(npts: int, nz: int, nv: int) -> ca.Sparsity:
    """Pattern of d vec(J) / d vec(Z) for the block-diagonal J: entry (p, k, i, j) in CCS order
    sits in column p*nz + k and row (p*nz + i) * nv*npts + p*nv + j."""
    p, k, i, j = np.meshgrid(
        np.arange(npts), np.arange(nz), np.arange(nz), np.arange(nv), indexing="ij"
    )
    rows = ((p * nz + i) * (nv * npts) + p * nv + j).ravel()
    cols = (p * nz + k).ravel()
    return ca.Sparsity.triplet(nv * npts * nz * npts, nz * npts, rows.tolist(), cols.tolist())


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
    once the solve is being cancelled (see _stopped_or); 0 as eval_buffer returns."""
    out = np.frombuffer(buffer, dtype=np.float64)
    out[:] = _stopped_or(stop, compute, lambda: np.nan)
    return 0


def _points(buffer, nz: int, npts: int) -> np.ndarray:
    """The (nz, npts) input from its nonzero buffer (column-major: one z_p after another)."""
    return np.frombuffer(buffer, dtype=np.float64).reshape(npts, nz).T


class _LastValue:
    """Remember the last result by its input's bytes: CasADi evaluates a callback several times
    at the same point (g and its Jacobian; one call per batch of Hessian directions)."""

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

    def has_jacobian(self) -> bool:
        """CasADi: the Jacobian is differentiable only with second_order."""
        return self._owner.second_order

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        """CasADi: the derivative's pattern is declared only with second_order."""
        return self._owner.second_order

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        """CasADi: pattern of d vec(J) / d input; structurally empty for the nominal output."""
        # Undeclared, CasADi assumes every entry of J depends on every input and spends
        # seconds building a dense Hessian pattern.
        o = self._owner
        if iind == 0:
            assert o.hessian_sparsity is not None  # has_jac_sparsity: second_order only
            return o.hessian_sparsity
        return ca.Sparsity(o.jacobian_sparsity.numel(), o.nv * o.npts)

    def get_jacobian(self, name: str, inames: list, onames: list, opts: dict) -> ca.Function:
        """CasADi: the finite-difference second derivatives (a _JacobianDerivative)."""
        h = _JacobianDerivative(self._owner, opts)
        self._owner._jacobians.append(h)
        return h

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


class _JacobianDerivative(ca.Callback):
    """d vec(J) / d vec(Z): what CasADi differentiates for exact Hessians of the Lagrangian.

    CasADi indexes the rows by the dense column-major position of each entry of J; the
    nonzeros are the per-point 4-index blocks of residual_hessian_blocks.
    """

    def __init__(self, owner: MujocoResidual, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        o = owner
        assert o.hessian_sparsity is not None  # built only with second_order
        self._sparsity = o.hessian_sparsity
        self.evaluations = 0
        self.construct(owner.name() + "_hess", opts)

    def get_n_in(self) -> int:
        """CasADi: three inputs, Z (nz, npts), the nominal R and the nominal J."""
        return 3

    def get_n_out(self) -> int:
        """CasADi: two outputs, d vec(J) / d vec(Z) and d vec(J) / d R (empty)."""
        return 2

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """CasADi: dense Z (nz, npts), dense R (nv, npts), J's block-diagonal pattern."""
        o = self._owner
        return [
            ca.Sparsity.dense(o.nz, o.npts),
            ca.Sparsity.dense(o.nv, o.npts),
            o.jacobian_sparsity,
        ][i]

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        """CasADi: the Hessian-block pattern for output 0; structurally empty for output 1."""
        o = self._owner
        if i == 0:
            return self._sparsity
        return ca.Sparsity(o.jacobian_sparsity.numel(), o.nv * o.npts)

    def has_eval_buffer(self) -> bool:
        """CasADi: evaluate by eval_buffer."""
        return True  # ~94k nonzeros per call at 65 points: building a DM cost 5.5 ms each

    def eval_buffer(self, arg, res) -> int:
        """CasADi: write the Hessian blocks' nonzeros (CCS order) for Z = arg[0] into res[0]."""
        o = self._owner
        self.evaluations += 1
        z = _points(arg[0], o.nz, o.npts)
        # CCS order: for each point p and variable k, the column's rows run over (i, j). The
        # second output (d J / d out) is structurally empty: no buffer to fill.
        return _fill(
            o.stop, res[0], lambda: np.transpose(o.hessian_blocks(z), (0, 3, 1, 2)).ravel()
        )
