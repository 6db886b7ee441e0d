"""The contact judge's verdict on a plan with contact phases, and the cause behind each reason.

`contact_verdict` reads a `contact_judge.ContactJudgement` against `ContactLimits`: the
stabilised replay's deviations in the model's coordinates (as the contact-free verdict and
`Validation.max_angle_deviation_deg` measure them: the lamp's base point and absolute link
angles, a generic model's slides and hinges), every planned take-off and landing within one
mesh step, penetration, slip, the plan's own flights (momentum), MuJoCo's floor force against
the plan's, and the judge's own step (`contact_judge.step_check`). Each reason names its
cause: where the replay is furthest off, the launch of a late landing's flight and the drift
MuJoCo's contact allowed before it (`contact_drift`), the drift a slip owes to MuJoCo's contact
alone. Lengths m, angles deg, forces share of the weight m g.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..outcome import Status, Verdict
from ..solution import Solution
from .contact_judge import STEP_CHECK_SHARE, ContactJudgement, coordinate_deviation

# A plan's flight keeps its momentum to its discretisation error: 0.2-0.3% of M v on the
# hopper's hops (60 partitions); a builder lamp whose flight zig-zags between nodes and
# midpoints drifted by 144%. At 5% the motion between the points is not the one planned.
FLIGHT_DRIFT_SHARE = 0.05


@dataclass(frozen=True)
class ContactLimits:
    """The contact judge's limits (m, deg, share of m g); events within one mesh step h."""

    max_position_m: float
    max_angle_deg: float
    max_penetration_m: float
    max_slip_m: float
    max_force_error: float


def contact_verdict(
    sol: Solution, j: ContactJudgement, lim: ContactLimits
) -> tuple[Verdict, list[str]]:
    """The verdict on the stabilised replay and its reasons (each names the cause)."""
    reasons: list[str] = []
    st, rep = j.stabilised, j.report
    if sol.status is not Status.CONVERGED:
        reasons.append(
            f"the plan did not converge ({sol.status.value}; violation {sol.violation_text})"
        )
    if st.diverged:
        why = f"the stabilised contact replay diverged: {st.divergence}"
        return Verdict.DIVERGED, [*reasons, why]
    pos, ang = coordinate_deviation(sol, st.deviation)
    max_pos, max_ang = _largest(pos), _largest(ang)
    if max_pos > lim.max_position_m:
        reasons.append(
            f"the stabilised replay leaves the plan by {max_pos:.3g} m "
            f"(limit {lim.max_position_m:g} m){_where(st.t, pos)}"
        )
    if max_ang > lim.max_angle_deg:
        reasons.append(
            f"the stabilised replay turns {max_ang:.3g} deg off the plan "
            f"(limit {lim.max_angle_deg:g} deg){_where(st.t, ang, sol, st.deviation)}"
        )
    h = sol.h
    for s in rep.sites:
        for kind, plan, got in (
            ("take-off", s.planned_takeoff_s, s.takeoff_s),
            ("landing", s.planned_landing_s, s.landing_s),
        ):
            for t_plan in plan:
                near = [t for t in got if abs(t - t_plan) <= h + 1e-9]
                if not near:
                    seen = min(got, key=lambda t: abs(t - t_plan)) if got else None
                    when = "never happens" if seen is None else f"happens at {seen:.4g} s"
                    cause = _landing_cause(j, t_plan) if kind == "landing" else ""
                    reasons.append(
                        f"{s.site}: the planned {kind} at {t_plan:.4g} s {when} in the replay "
                        f"(limit one mesh step, {h:.3g} s){cause}"
                    )
        if s.max_penetration_m > lim.max_penetration_m:
            reasons.append(
                f"{s.site} sinks {1000 * s.max_penetration_m:.3g} mm into the floor "
                f"(limit {1000 * lim.max_penetration_m:g} mm)"
            )
        if s.max_slip_m > lim.max_slip_m:
            own = ""
            if j.drift is not None and s.site in j.drift.sites:
                i = j.drift.sites.index(s.site)
                own = (
                    f"; MuJoCo's contact alone drifts up to "
                    f"{1000 * j.drift.stance_drift_m[i]:.3g} mm over one of its planned "
                    "stances under the plan's motion"
                )
            reasons.append(
                f"{s.site} slips {1000 * s.max_slip_m:.3g} mm during a stance "
                f"(limit {1000 * lim.max_slip_m:g} mm{own})"
            )
    for f in j.flights:
        worst = max(f["momentum_x_Ns"], f["momentum_z_plus_Mgt_Ns"])
        share = worst / max(f["momentum_scale_Ns"], 1e-12)
        if share > FLIGHT_DRIFT_SHARE:
            reasons.append(
                f"the plan's flight {f['start_s']:.4g}-{f['end_s']:.4g} s does not keep its "
                f"momentum: it drifts by {worst:.3g} N.s, {100 * share:.3g}% of M v (limit "
                f"{100 * FLIGHT_DRIFT_SHARE:g}%; the mesh does not resolve the motion between its "
                "points)"
            )
    if rep.interval_force_rms_of_weight > lim.max_force_error:
        reasons.append(
            f"MuJoCo's floor force differs from the plan's by "
            f"{100 * rep.interval_force_rms_of_weight:.3g}% of the weight (RMS over the mesh "
            f"intervals; limit {100 * lim.max_force_error:g}%)"
        )
    sc = j.step_check
    if sc is not None:
        share = sc["share_of_limits"]
        if share is None or share > STEP_CHECK_SHARE:
            got = (
                "diverges"
                if sc["diverged"]
                else f"differs by {sc['max_position_difference_m']:.3g} m / "
                f"{sc['max_angle_difference_deg']:.3g} deg"
            )
            reasons.append(
                f"MuJoCo's contact replay depends on its own step: at half the step "
                f"({sc['timestep_s']:.3g} s) the stabilised replay {got}, more than "
                f"{STEP_CHECK_SHARE:g} of the limits, so the verdict cannot rest on this replay"
            )
    if reasons:
        return Verdict.NOT_REALISABLE, reasons
    worst = max(st.max_correction.tolist(), default=0.0)
    return Verdict.REALISABLE, [
        f"with contacts on and time-varying LQR feedback MuJoCo follows the plan to "
        f"{max_pos:.3g} m / {max_ang:.3g} deg, correcting by up to "
        f"{100 * worst:.3g}% of the control range; take-offs and landings within one mesh "
        f"step; floor force within {100 * rep.interval_force_rms_of_weight:.3g}% of the weight"
    ]


def _landing_cause(j: ContactJudgement, t_land: float) -> str:
    """'; the flight before it left with the centre of mass ...': the launch error of the flight
    that ends at t_land and, when MuJoCo's contact drifted before it, by how much."""
    flight = next((f for f in j.launches if abs(f["end_s"] - t_land) < 1e-6), None)
    if flight is None:
        return ""
    dv = np.array(flight["com_velocity_error_mps"])
    dc = np.array(flight["com_position_error_at_landing_m"])
    text = (
        f"; the flight from {flight['start_s']:.4g} s left with the centre of mass "
        f"{100 * np.linalg.norm(dv):.3g} cm/s off the plan's velocity and reached the planned "
        f"landing {1000 * np.linalg.norm(dc):.3g} mm off ({1000 * dc[2]:+.3g} mm in height)"
    )
    if j.drift is not None:
        before = j.drift.t <= flight["start_s"] + 1e-9
        speed = np.linalg.norm(j.drift.velocity[before][..., :2], axis=-1)
        if speed.size and speed.max() > 0:
            k, i = np.unravel_index(int(np.argmax(speed)), speed.shape)
            text += (
                f"; before it MuJoCo's contact let {j.drift.sites[i]} drift at up to "
                f"{1000 * speed[k, i]:.3g} mm/s (J'v / b at t = {j.drift.t[before][k]:.4g} s, "
                f"b = {j.drift.rate[i]:.3g}/s from solref)"
            )
    return text


def _largest(x: np.ndarray) -> float:
    """The largest of x (0 when empty; inf when some entry is not finite: a diverged replay)."""
    if x.size and not np.isfinite(x).all():
        return float("inf")
    return float(x.max(initial=0.0))


def _where(
    t: np.ndarray,
    err: np.ndarray,
    sol: Solution | None = None,
    deviation: np.ndarray | None = None,
) -> str:
    """' (largest on q4 at t = 0.61 s)': when the error err (n,) is largest and, given the
    replay's deviation (n, nv), on which of the model's angle coordinates."""
    if not err.size or not np.isfinite(err).all():
        return ""
    k = int(np.argmax(err))
    if sol is None or deviation is None:
        return f" (largest at t = {t[k]:.4g} s)"
    cs = sol.model.coordinates
    row = np.abs(cs.from_qpos(deviation[k]))
    row[~cs.is_angle] = -np.inf
    return f" (largest on {cs.names[int(np.argmax(row))]} at t = {t[k]:.4g} s)"
