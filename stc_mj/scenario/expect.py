"""A scenario's `[expect]` table: what `stc-mj check` holds the solve and its replay to.

    [expect]
    status = "converged"                # or a list of accepted statuses; default "converged"
    verdict = "realisable"              # or a list; default "realisable"
    max_position_deviation_m = 0.001    # whole-motion replay: position (m), angle (deg)
    max_angle_deviation_deg = 0.1
    max_interval_position_error_m = 1e-4   # one interval replayed alone (m, deg)
    max_interval_angle_error_deg = 0.01
    min_objective = 0.0                 # bounds on the objective, in its own units
    max_objective = 1e-6
    max_iterations = 60                 # IPOPT iterations at most
    max_solve_time_ratio = 3.0          # solve seconds / the baseline's (with --baseline only)
    realisable_with_feedback = true     # realisable open loop or with LQR feedback (false: not)

Every key is optional; a scenario without the table is held to the defaults (converged and
realisable). Deviations are those of the verdict: the position is the norm of the position
coordinates (the lamp's base point), the angle the largest absolute-angle deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..outcome import Status, Verdict
from .reader import _Reader

EXPECT_KEYS = (
    "status",
    "verdict",
    "max_position_deviation_m",
    "max_angle_deviation_deg",
    "max_interval_position_error_m",
    "max_interval_angle_error_deg",
    "min_objective",
    "max_objective",
    "max_iterations",
    "max_solve_time_ratio",
    "realisable_with_feedback",
)
# Upper bounds that must be positive numbers: the deviations and the time ratio.
_POSITIVE = (
    "max_position_deviation_m",
    "max_angle_deviation_deg",
    "max_interval_position_error_m",
    "max_interval_angle_error_deg",
    "max_solve_time_ratio",
)
MAX_ITERATIONS_LIMIT = 100000  # SolveOptions.max_iter's own upper limit


@dataclass(frozen=True, kw_only=True)
class Expectations:
    """What a check requires of one scenario's solve and validation; None: not checked.

    status, verdict: the accepted values (Status, Verdict names). Deviations in m and deg;
    objective bounds in the objective's units; max_solve_time_ratio compares with a baseline's
    solve seconds; realisable_with_feedback: True requires a plan realisable open loop or with
    feedback, False one that is neither.
    """

    status: tuple[str, ...] = (Status.CONVERGED.value,)
    verdict: tuple[str, ...] = (Verdict.REALISABLE.value,)
    max_position_deviation_m: float | None = None
    max_angle_deviation_deg: float | None = None
    max_interval_position_error_m: float | None = None
    max_interval_angle_error_deg: float | None = None
    min_objective: float | None = None
    max_objective: float | None = None
    max_iterations: int | None = None
    max_solve_time_ratio: float | None = None
    realisable_with_feedback: bool | None = None

    def __post_init__(self) -> None:
        lo, hi = self.min_objective, self.max_objective
        if lo is not None and hi is not None and not lo <= hi:
            raise ValueError(f"min_objective {lo:g} is above max_objective {hi:g}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the keys that are checked (status and verdict as lists)."""
        out: dict[str, Any] = {"status": list(self.status), "verdict": list(self.verdict)}
        for key in EXPECT_KEYS[2:]:
            if (value := getattr(self, key)) is not None:
                out[key] = value
        return out


def _names(r: _Reader, value: Any, field: str, accepted: tuple[str, ...]) -> tuple[str, ...]:
    """One accepted name or a non-empty list of them."""
    values = value if isinstance(value, list) else [value]
    if not values:
        r.fail(field, "one of " + ", ".join(accepted) + " or a list of them", value)
    for v in values:
        r.choice(v, field, accepted)
    return tuple(dict.fromkeys(values))


def read_expect(r: _Reader, table: Any) -> Expectations | None:
    """The Expectations of a scenario's [expect] table (None when the scenario has none)."""
    if table is None:
        return None
    if not isinstance(table, dict):
        r.fail("expect", "a table", table)
    r.keys(table, EXPECT_KEYS, "expect.")
    kw: dict[str, Any] = {}
    if "status" in table:
        kw["status"] = _names(r, table["status"], "expect.status", tuple(s.value for s in Status))
    if "verdict" in table:
        verdicts = tuple(v.value for v in Verdict)
        kw["verdict"] = _names(r, table["verdict"], "expect.verdict", verdicts)
    for key in _POSITIVE:
        if key in table:
            kw[key] = r.number(table[key], f"expect.{key}", positive=True)
    for key in ("min_objective", "max_objective"):
        if key in table:
            kw[key] = r.number(table[key], f"expect.{key}")
    if "max_iterations" in table:
        n = table["max_iterations"]
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_ITERATIONS_LIMIT:
            r.fail("expect.max_iterations", f"an integer in [0, {MAX_ITERATIONS_LIMIT}]", n)
        kw["max_iterations"] = n
    if "realisable_with_feedback" in table:
        flag = table["realisable_with_feedback"]
        if not isinstance(flag, bool):
            r.fail("expect.realisable_with_feedback", "true or false", flag)
        kw["realisable_with_feedback"] = flag
    lo, hi = kw.get("min_objective", -math.inf), kw.get("max_objective", math.inf)
    if lo > hi:
        r.fail("expect.min_objective", f"a number <= expect.max_objective ({hi:g})", lo)
    return Expectations(**kw)
