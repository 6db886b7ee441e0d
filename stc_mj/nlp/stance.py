"""The constraint families of contact: the friction cone, the stance pins and the landings
with an impact (nlp/impact.py), on the forces of nlp/contact.py. Each returns
constraints.Blocks like the motion's families (units: N / (m g) for the cone, m and m/s for
the pins, N and N.s with N.m and N.m.s for the impacts, m g s for the impulse's cone)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .constraints import Block, Context, contact_qfrc_function, residual_function
from .contact import AXES, pin_rows, site_functions


def cone_blocks(
    name: str, symbol: str, f: ca.MX, mu: float, site: str, axes, cols: list[str], unit: str
) -> list[Block]:
    """|f_t| <= mu f_z for every tangential axis of f (3, k) (rows x, y, z; columns cols) as
    two linear rows each: f_t - mu f_z <= 0 <= f_t + mu f_z."""
    out = []
    for a in (ax for ax in axes if ax != 2):
        t = AXES[a]
        out.append(
            Block(
                f"{name} {t}",
                ca.vertcat(f[a, :] - mu * f[2, :], f[a, :] + mu * f[2, :]),
                np.array([-np.inf, 0.0]),
                np.array([0.0, np.inf]),
                [f"{site}: {symbol}{t} - mu {symbol}z", f"{site}: {symbol}{t} + mu {symbol}z"],
                cols,
                unit=unit,
            )
        )
    return out


def friction_cone(c: Context) -> list[Block]:
    """|f_t| <= mu f_z for every tangential axis at every point of contact (forces / weight)."""
    cv = c.contact
    if cv is None:
        return []
    assert c.problem.contact is not None
    mu, labels, out = c.problem.contact.friction, c.point_labels, []
    for j, site in enumerate(c.problem.contact.sites):
        pts = np.flatnonzero(cv.schedule.active[:, j]).tolist()
        f = cv.force[3 * j : 3 * j + 3, pts]
        cols = [labels[k] for k in pts]
        out += cone_blocks("friction cone", "f", f, mu, site, cv.free_axes, cols, "m g")
    return out


def impacts(c: Context) -> list[Block]:
    """At every landing with an impact (impact.py): the flight's equations of motion at the
    pre-impact state (N, N.m), impulse-momentum M (v+ - v-) = sum J^T Lambda (N.s, N.m.s), the
    impulse in the friction cone (m g s) and the landing sites approaching the floor (m/s)."""
    iv, cv, contact = c.impacts, c.contact, c.problem.contact
    if iv is None or cv is None or contact is None:
        return []
    p, n, nv = c.points, len(iv.nodes), c.model.mj.nv
    nodes = list(iv.nodes)
    q, v, u = p.q[:, nodes], p.v[:, nodes], p.ctrl[:, nodes]
    zero = ca.MX.zeros(nv, n)
    z = ca.horzcat(
        ca.vertcat(q, iv.v_pre, iv.a_pre, u),
        ca.vertcat(q, zero, v - iv.v_pre, u),
        ca.vertcat(q, zero, zero, u),
    )
    fn, owner = residual_function(c, 3 * n, "impact_residual")
    r = fn(z)
    jtf = contact_qfrc_function(c, n)
    # the node's own forces act before the impact too (0 at the sites that land)
    flight = r[:, :n] - jtf(q, cv.newton[:, nodes])
    m_dv = r[:, n : 2 * n] - r[:, 2 * n :]
    labels = [c.point_labels[k] for k in nodes]
    names = c.model.joint_names
    units = c.force_units
    out = [
        Block("pre-impact dynamics", flight, 0.0, 0.0, names, labels, True, owner, unit=units),
        Block(
            "impulse",
            m_dv - jtf(q, iv.newton_seconds),
            0.0,
            0.0,
            names,
            labels,
            unit=[f"{x}.s" for x in units],
        ),
    ]
    mu = contact.friction
    for j, site in enumerate(contact.sites):
        at = [i for i in range(n) if j in iv.sites[i]]
        if not at:
            continue
        lam = iv.impulse[3 * j : 3 * j + 3, at]
        cols = [labels[i] for i in at]
        out += cone_blocks("impulse cone", "L", lam, mu, site, cv.free_axes, cols, "m g s")
    _, velocity = site_functions(c.model, cv.site_ids)
    vel = velocity.map(n)(q, iv.v_pre)  # (3, nsite * n)
    for j, site in enumerate(contact.sites):
        at = [i for i in range(n) if j in iv.landing[i]]
        if at:
            vz = ca.horzcat(*[vel[2, i * len(cv.site_ids) + j] for i in at])
            out.append(
                Block(
                    "approach vz",
                    vz,
                    -np.inf,
                    0.0,
                    [site],
                    [labels[i] for i in at],
                    unit="m/s",
                )
            )
    return out


def stance_pins(c: Context) -> list[Block]:
    """Sites in stance on the floor without slipping, and at rest where they land (m, m/s)."""
    cv, contact = c.contact, c.problem.contact
    if cv is None or contact is None:
        return []
    position, velocity = site_functions(c.model, cv.site_ids)
    p, labels, last = c.points, c.point_labels, c.layout.npts - 1
    fixed = {0, last}  # the poses fix q there: a pin would repeat them
    rest = {
        0 if k.t < 1e-12 else last
        for k in c.problem.keyframes
        if k.order == 1
        and (k.t < 1e-12 or k.t > c.problem.duration - 1e-12)
        and np.linalg.matrix_rank(np.array(k.rows)) == c.model.mj.nv
    }  # fully fixed velocities there: a velocity pin would repeat them
    out = []
    starts = cv.schedule.phase_start
    for i, ph in enumerate(c.problem.phases):
        if ph.kind != "stance":
            continue
        lo, hi = int(starts[i]), int(starts[i + 1])
        local = [contact.sites.index(s) for s in ph.sites]
        rows = pin_rows(c.model, [cv.site_ids[j] for j in local], cv.free_axes)
        before = c.problem.phases[i - 1] if i > 0 else None
        for ls, a in rows:
            j, site = local[ls], contact.sites[local[ls]]
            nodes = [k for k in range(lo, hi + 1) if c.layout.is_node[k]]
            # a stance right before that holds this site pins it at the shared node already (an
            # independent set of its rows fixes the site there): the same rows twice would
            # break the constraint qualification
            held = before is not None and before.kind == "stance" and site in before.sites
            if a == 2:
                pts = [k for k in nodes if k not in fixed and not (held and k == lo)]
                target: ca.MX | float = contact.floor
            else:
                pts = [k for k in nodes[1:] if not (k in fixed and lo in fixed)]
                target = position(p.q[:, lo])[a, j]
            if not pts:
                continue
            at = position.map(len(pts))(p.q[:, pts])[a, j :: len(cv.site_ids)]
            out.append(
                Block(
                    f"stance {i + 1} {AXES[a]}",
                    at - target,
                    0.0,
                    0.0,
                    [site],
                    [labels[k] for k in pts],
                    unit="m",
                )
            )
            # The site is at rest where it lands, and (when the scheme has points between the
            # nodes, whose positions the node pins leave free) at every node of the stance:
            # with Hermite-Simpson and positions pinned at the nodes only, the feet moved
            # between nodes at up to 0.5 rad/s (the foot's angle) in the plan, which MuJoCo's
            # contact then corrected with an impulse. Trapezoidal pins imply these velocities
            # (q_{k+1} - q_k = h/2 (v_k + v_{k+1})) and would repeat them.
            still = [k for k in cv.schedule.touchdown[j] if k == lo]
            if not c.layout.is_node.all():
                still = [k for k in nodes if k not in rest or k in still]
            if held:
                still = [k for k in still if k != lo]
            if still:
                at_v = velocity.map(len(still))(p.q[:, still], p.v[:, still])
                out.append(
                    Block(
                        f"stance {i + 1} v{AXES[a]}",
                        at_v[a, j :: len(cv.site_ids)],
                        0.0,
                        0.0,
                        [site],
                        [labels[k] for k in still],
                        unit="m/s",
                    )
                )
    return out
