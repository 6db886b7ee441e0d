"""Progress of a running solve: IPOPT's iterates reported to a Python function as they come.

CasADi calls an `iteration_callback` after every IPOPT iteration with the current iterate; the
watcher here turns it into a `Progress` record (iteration count, objective, largest constraint
violation, seconds since the start) for a function the caller gives (`solve(progress=...)`).
`Heartbeat` is the command line's: one line on a stream at most once a second, and only once
the solve has run for two seconds (short solves stay silent).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Progress:
    """One IPOPT iterate: iteration (1 = after the first), objective f (the NLP's, the
    regulariser included), violation (largest bound or constraint violation in its row's
    unit), seconds since the solve began."""

    iteration: int
    objective: float
    violation: float
    seconds: float


class IterationWatch(ca.Callback):
    """CasADi's iteration_callback: hands every iterate to report; never stops the solve
    (interrupts go through nlp.interrupt, which holds the signals around IPOPT)."""

    def __init__(self, lbg: np.ndarray, ubg: np.ndarray, nx: int, report: Callable) -> None:
        ca.Callback.__init__(self)
        self.lbg, self.ubg, self.nx, self.report = lbg, ubg, nx, report
        self.count = 0
        self.start = time.perf_counter()
        self.construct("iteration_watch", {})

    def get_n_in(self) -> int:
        """One input per nlpsol output."""
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        """One output, 0: go on."""
        return 1

    def get_name_in(self, i: int) -> str:
        """nlpsol's output names."""
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        """The return flag."""
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        """Dense x, lam_x (nx), g, lam_g (ng), a scalar f, an empty lam_p."""
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(len(self.lbg))
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        """Report the iterate; return 0 (go on)."""
        self.count += 1
        g = np.asarray(arg[2], float).ravel()
        viol = np.maximum(self.lbg - g, g - self.ubg).clip(min=0)
        self.report(
            Progress(
                self.count,
                float(arg[1]),
                float(viol.max(initial=0.0)),
                time.perf_counter() - self.start,
            )
        )
        return [ca.DM(0)]


@dataclass
class Heartbeat:
    """A progress function that prints 'stc-mj: solving NAME: iteration 57, objective 0.41,
    violation 3e-04, 4.0 s' at most every `every` seconds once `after` seconds have passed."""

    name: str
    stream: TextIO | None = None
    after: float = 2.0
    every: float = 1.0
    _last: float = float("-inf")

    def __call__(self, p: Progress) -> None:
        """Print p if due."""
        if p.seconds < self.after or p.seconds - self._last < self.every:
            return
        self._last = p.seconds
        out = self.stream if self.stream is not None else sys.stderr
        print(
            f"stc-mj: solving {self.name}: iteration {p.iteration}, objective "
            f"{p.objective:.6g}, violation {p.violation:.2g}, {p.seconds:.1f} s",
            file=out,
            flush=True,
        )
