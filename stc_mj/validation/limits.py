"""Where the replay meets a joint limit: the joint, the side, the time, and whether the plan
is there too.

The plan keeps every limited joint within its range (a constraint of the NLP) and has no limit
force in its dynamics. MuJoCo's replay enforces the range with a limit constraint that acts
once the joint is closer to the limit than the joint's margin (`jnt_margin`, 0 by default):
from then on the simulated motion obeys a force the plan never had. A verdict that names it
says what the deviation meets, instead of leaving the reader to find it in the figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import Model, is_hinge, limited_joints

PLAN_AT_LIMIT = 1e-6  # rad or m: the plan this close to a limit is on it (IPOPT's tolerance)


@dataclass(frozen=True)
class LimitMet:
    """The first time the replay meets one side of a limited joint's range."""

    joint: str
    side: str  # "lower" or "upper"
    limit: float  # the range's end, deg (hinge) or m (slide)
    unit: str  # "deg" or "m"
    t: float  # s, the first replay step where the limit acts
    plan_t: float | None  # s, the first time the plan is on that limit; None: it never is

    def text(self) -> str:
        """One line for the verdict's reasons."""
        where = (
            "the plan stays within it, so the limit's force is not in the plan"
            if self.plan_t is None
            else f"the plan is on it from t = {self.plan_t:.4g} s"
        )
        return (
            f"the replay meets joint '{self.joint}''s {self.side} limit {self.limit:.4g} "
            f"{self.unit} at t = {self.t:.4g} s ({where})"
        )

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "joint": self.joint,
            "side": self.side,
            "limit": self.limit,
            "unit": self.unit,
            "t_s": self.t,
            "plan_t_s": self.plan_t,
        }


def limits_met(
    model: Model, t: np.ndarray, simulated_qpos: np.ndarray, planned_qpos: np.ndarray
) -> tuple[LimitMet, ...]:
    """Every limited hinge or slide whose range the replay meets, in order of time.

    t: (n,) s; simulated_qpos, planned_qpos: (n, nq) MuJoCo units at those times. A non-finite
    state (a diverged replay) does not count as meeting a limit."""
    m = model.mj
    out = []
    for j in limited_joints(m):
        k = int(m.jnt_qposadr[j])
        lo, hi = (float(x) for x in m.jnt_range[j])
        margin = float(m.jnt_margin[j])
        unit, scale = ("deg", 180.0 / np.pi) if is_hinge(m, j) else ("m", 1.0)
        q, p = simulated_qpos[:, k], planned_qpos[:, k]
        with np.errstate(invalid="ignore"):
            for side, dist, plan_dist, limit in (
                ("lower", q - lo, p - lo, lo),
                ("upper", hi - q, hi - p, hi),
            ):
                acting = np.isfinite(dist) & (dist < margin)
                if not acting.any():
                    continue
                on = plan_dist < margin + PLAN_AT_LIMIT
                out.append(
                    LimitMet(
                        joint=model.joint_names[j],
                        side=side,
                        limit=limit * scale,
                        unit=unit,
                        t=float(t[np.argmax(acting)]),
                        plan_t=float(t[np.argmax(on)]) if on.any() else None,
                    )
                )
    return tuple(sorted(out, key=lambda x: x.t))
