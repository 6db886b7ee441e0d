"""Outcomes as enums, each with one table of meanings and (for the CLI) one of exit codes.

The members are `str` subclasses equal to their values ("converged" == Status.CONVERGED), so
JSON files and comparisons with plain strings keep working.
"""

from __future__ import annotations

from enum import Enum


class _Named(str, Enum):
    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


class Status(_Named):
    """How a solve ended (see MEANING)."""

    CONVERGED = "converged"
    SUBOPTIMAL = "suboptimal"
    INFEASIBLE = "infeasible"
    FAILED = "failed"

    @property
    def meaning(self) -> str:
        """One sentence: what the status says about the returned point."""
        return STATUS_MEANING[self]

    @property
    def exit_code(self) -> int:
        """`stc-mj solve`'s exit code for this status."""
        return STATUS_EXIT[self]


STATUS_MEANING = {
    Status.CONVERGED: "IPOPT converged to the requested tolerance at a feasible point",
    Status.SUBOPTIMAL: "IPOPT stopped early at a feasible point, or reached only its "
    "acceptable level",
    Status.INFEASIBLE: "IPOPT found a point of locally minimal infeasibility",
    Status.FAILED: "IPOPT failed, or stopped at an infeasible point",
}
STATUS_EXIT = {Status.CONVERGED: 0, Status.SUBOPTIMAL: 1, Status.INFEASIBLE: 3, Status.FAILED: 4}


class Verdict(_Named):
    """MuJoCo's judgement of a plan (see MEANING)."""

    REALISABLE = "realisable"
    NOT_REALISABLE = "not_realisable"
    DIVERGED = "diverged"

    @property
    def meaning(self) -> str:
        """One sentence: what the verdict says."""
        return VERDICT_MEANING[self]


VERDICT_MEANING = {
    Verdict.REALISABLE: "the open-loop MuJoCo replay stays within the thresholds over the whole "
    "motion, and every single interval does too",
    Verdict.NOT_REALISABLE: "the replay leaves the thresholds; the reasons say why",
    Verdict.DIVERGED: "the simulation produced NaN/inf or MuJoCo reset it as unstable",
}


class ReplayIntegrator(_Named):
    """The replay's integrator: MuJoCo's RK4 (default), or the model's own."""

    RK4 = "rk4"
    MODEL = "model"


# Exit codes of the CLI that no status or verdict decides.
EXIT_INPUT, EXIT_OUTPUT, EXIT_NOT_REALISABLE, EXIT_NO_GRAPHICS, EXIT_INTERRUPTED = 2, 5, 6, 7, 130
