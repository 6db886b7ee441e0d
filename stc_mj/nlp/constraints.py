"""The NLP's constraint families of the motion, one small builder each, and their assembly
into g(w) (the families of contact are in stance.py, their order in families.py).

Every family returns `Block`s: an expression (rows x columns, CasADi MX), its bounds, and labels
so that the worst violation can be named ("floor z[tip3] at t=0.25s"). Units are the
constraint's own: N and N.m (dynamics), m and rad (poses, keyframes, floor, ranges), rad/s
(angular speed), the actuators' units (control hull).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import mujoco
import numpy as np
from numpy.typing import ArrayLike

from ..dynamics.inverse import MujocoResidual
from ..dynamics.symbolic import SymbolicModel
from ..model import Model, limited_joints
from ..options import SolveOptions
from ..problem import Problem
from ..transcription import Layout, Points, Transcription
from .contact import (
    ContactVariables,
    planar_qfrc_contact,
    qfrc_contact,
)
from .impact import ImpactVariables, pre_impact_points, with_pre_impact_columns
from .timing import PhaseTiming


@dataclass(frozen=True, eq=False)
class Context:
    """What every family builds from: the statement, the options and the transcribed points."""

    problem: Problem
    options: SolveOptions
    model: Model
    transcription: Transcription
    layout: Layout
    points: Points
    ctrl_upper: np.ndarray  # (nu,) after the resolution bounds
    symbolic: SymbolicModel | None  # the symbolic backend's dynamics (None for mujoco)
    stop: threading.Event  # the solve's cancellation token
    contact: ContactVariables | None = None  # the contact forces (None: contact-free)
    timing: PhaseTiming | None = None  # free phase durations (None: a fixed mesh)
    impacts: ImpactVariables | None = None  # landings with an impulse (None: none)

    @property
    def point_labels(self) -> list[str]:
        """'t=0.125s' for every point."""
        return [f"t={t:.6g}s" for t in self.layout.t]

    @property
    def coordinate_units(self) -> list[str]:
        """Every joint's coordinate unit: 'rad' for a hinge, 'm' for a slide."""
        hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
        return ["rad" if int(t) == hinge else "m" for t in self.model.mj.jnt_type]

    @property
    def force_units(self) -> list[str]:
        """Every joint's generalised-force unit: 'N.m' for a hinge, 'N' for a slide."""
        return ["N.m" if u == "rad" else "N" for u in self.coordinate_units]

    @property
    def ctrl_units(self) -> list[str]:
        """Every actuator's control unit: 'N.m/rad' for a spring's stiffness, else ''."""
        unit = "N.m/rad" if self.model.controls_are_stiffness else ""
        return [unit] * self.model.mj.nu

    @property
    def interval_labels(self) -> list[str]:
        """'interval i' for every mesh interval."""
        return [f"interval {i}" for i in range(self.layout.partitions)]


@dataclass(frozen=True, eq=False)
class Block:
    """lower <= expr <= upper, expr (n_rows, n_cols); bounds broadcast per row."""

    name: str
    expr: ca.MX
    lower: ArrayLike
    upper: ArrayLike
    rows: Sequence[str]
    cols: Sequence[str]
    is_dynamics: bool = False
    owner: object = None  # a CasADi callback the block's expression calls: kept alive with it
    unit: str | Sequence[str] = ""  # the rows' unit (one for all, or one per row)


def defects(c: Context) -> list[Block]:
    """The transcription's defects (its integration rule), per interval; an interval that ends
    at an impact integrates to the pre-impact state (impact.py)."""
    names = c.model.joint_names
    steps = None if c.timing is None else c.timing.steps
    found = c.transcription.defects(c.layout, c.points, steps)
    if c.impacts is not None:
        pre = c.transcription.defects(c.layout, pre_impact_points(c.points, c.impacts), steps)
        found = [
            (name, with_pre_impact_columns(expr, pre_expr, c.impacts))
            for (name, expr), (_, pre_expr) in zip(found, pre, strict=True)
        ]
    return [
        Block(
            name,
            expr,
            0.0,
            0.0,
            names,
            c.interval_labels,
            unit=[u if name.startswith("q") else f"{u}/s" for u in c.coordinate_units],
        )
        for name, expr in found
    ]


def phase_durations(c: Context) -> list[Block]:
    """With free phase durations: all phases add up to the motion's duration (s)."""
    if c.timing is None:
        return []
    total = ca.sum1(c.timing.durations) + c.timing.fixed_total
    d = c.problem.duration
    return [Block("phase durations", total, d, d, ["sum"], ["all phases"], unit="s")]


def residual_function(c: Context, npts: int, name: str):
    """The backend's residual qfrc_inverse - qfrc_actuator as a function of (q; v; a; ctrl)
    columns (npts of them), and the callback that owns it (None for the symbolic backend)."""
    if c.options.backend == "mujoco":
        owner = MujocoResidual(
            name,
            c.model.mj,
            npts,
            second_order=c.options.hessian_approximation() == "exact",
            stop=c.stop,
        )
        return owner, owner
    assert c.symbolic is not None
    return c.symbolic.residual.map(npts), None


def contact_qfrc_function(c: Context, npts: int):
    """sum_c J_c(q)^T f_c as a function of (q, f) columns (npts of them) from the backend's own
    kinematics (the symbolic backend's planar geometry is the independent witness)."""
    assert c.contact is not None
    if c.symbolic is not None:
        return planar_qfrc_contact(c.symbolic, c.contact.site_ids).map(npts)
    return qfrc_contact(c.model, c.contact.site_ids).map(npts)


def dynamics(c: Context) -> list[Block]:
    """qfrc_inverse - qfrc_actuator = 0 at the transcription's dynamics points (N, N.m)."""
    p = c.points
    idx = np.flatnonzero(c.layout.dynamics)
    z = ca.vertcat(p.q, p.v, p.a, p.ctrl)[:, idx.tolist()]
    fn, owner = residual_function(c, idx.size, "mujoco_residual")
    r = fn(z)
    if c.contact is not None:  # - sum_c J_c^T f_c: the floor's push
        jtf = contact_qfrc_function(c, idx.size)
        r = r - jtf(p.q[:, idx.tolist()], c.contact.newton[:, idx.tolist()])
    labels = c.point_labels
    cols = [labels[i] for i in idx]
    names = c.model.joint_names
    return [Block("dynamics", r, 0.0, 0.0, names, cols, True, owner, unit=c.force_units)]


def poses(c: Context) -> list[Block]:
    """The initial and final pose, exactly (m, rad)."""
    p, n, names = c.points, c.layout.npts, c.model.joint_names
    return [
        Block(
            "initial pose",
            p.q[:, 0] - ca.DM(c.problem.initial_qpos),
            0.0,
            0.0,
            names,
            ["t=0"],
            unit=c.coordinate_units,
        ),
        Block(
            "final pose",
            p.q[:, n - 1] - ca.DM(c.problem.final_qpos),
            0.0,
            0.0,
            names,
            [c.point_labels[-1]],
            unit=c.coordinate_units,
        ),
    ]


def keyframes(c: Context) -> list[Block]:
    """rows @ qpos(t) = values (poses) or rows @ qvel(t) = values (velocities), by the
    transcription's interpolant between points."""
    out = []
    for k in c.problem.keyframes:
        xk = c.transcription.interpolate(c.layout, c.points, k.t)[k.order]
        out.append(
            Block(
                f"{'keyframe' if k.order == 0 else 'velocity'} {k.label}",
                ca.DM(np.array(k.rows)) @ xk - ca.DM(k.values),
                0.0,
                0.0,
                [str(i) for i in range(len(k.values))],
                [f"t={k.t:.6g}s"],
                unit=_keyframe_units(c, k),
            )
        )
    return out


def _keyframe_units(c: Context, k) -> list[str]:
    """A keyframe row's unit: its coordinate's (per s for a velocity) when it picks one
    coordinate, else '' (a combination)."""
    out = []
    for row in np.array(k.rows, float):
        nz = np.flatnonzero(row)
        u = c.coordinate_units[int(nz[0])] if nz.size == 1 else ""
        out.append(f"{u}/s" if u and k.order == 1 else u)
    return out


def floor(c: Context) -> list[Block]:
    """Every moving site at z >= 0 m (the contact's floor height) at every point but the two
    pose instants; with floor off, the contact sites still (out of their stances)."""
    kin, m = c.model.kinematics, c.model.mj
    moving = list(kin.moving_sites)
    if not c.problem.floor:
        moving = list(c.contact.site_ids) if c.contact is not None else []
    if not moving:
        return []
    inner = list(range(1, c.layout.npts - 1))
    sites = kin.site_positions.map(len(inner))(c.points.q[:, inner])  # (3, nsite * len(inner))
    z_sites = ca.reshape(sites[2, :], m.nsite, len(inner))[moving, :]
    names = [kin.site_names[s] for s in moving]
    labels = c.point_labels  # once: a property that builds the whole list
    height = c.problem.contact.floor if c.problem.contact is not None else 0.0
    lower = np.full((len(inner), len(moving)), height)
    if c.contact is not None:  # a site in stance is pinned to the floor instead
        swing = swing_height(c)[inner]  # (len(inner), nsite): the clearance asked in flight
        for j, s in enumerate(c.contact.site_ids):
            lower[:, moving.index(s)] = np.maximum(lower[:, moving.index(s)], height + swing[:, j])
            lower[c.contact.schedule.stance[inner, j], moving.index(s)] = -np.inf
    cols = [labels[i] for i in inner]
    return [Block("floor z", z_sites, lower, np.inf, names, cols, unit="m")]


def swing_height(c: Context) -> np.ndarray:
    """(npts, nsite) how high above the floor a contact site must be off its stances, m:
    contact.clearance at the middle of each stretch off the floor, a parabola 4 s (1 - s) of
    the stretch's time fraction s (0 at take-off and touchdown)."""
    cv, contact = c.contact, c.problem.contact
    assert cv is not None and contact is not None
    t, on = c.layout.t, cv.schedule.stance
    out = np.zeros(on.shape)
    if contact.clearance <= 0:
        return out
    for j in range(on.shape[1]):
        k = 0
        while k < t.size:
            if on[k, j]:
                k += 1
                continue
            e = k
            while e < t.size and not on[e, j]:
                e += 1
            a = t[k - 1] if k > 0 else t[0]  # the stance nodes around the stretch
            b = t[e] if e < t.size else t[-1]
            s = (t[k:e] - a) / max(b - a, 1e-12)
            out[k:e, j] = contact.clearance * 4 * s * (1 - s)
            k = e
    return out


def joint_ranges(c: Context) -> list[Block]:
    """The model's joint ranges hold at every point (MuJoCo enforces them in the replay)."""
    m = c.model.mj
    limited = limited_joints(m)
    if not limited:
        return []
    adr = [int(m.jnt_qposadr[j]) for j in limited]
    names = c.model.joint_names
    return [
        Block(
            "joint range",
            c.points.q[adr, :],
            m.jnt_range[limited, 0],
            m.jnt_range[limited, 1],
            [names[a] for a in adr],
            c.point_labels,
            unit=[c.coordinate_units[j] for j in limited],
        )
    ]


def control_hull(c: Context) -> list[Block]:
    """The controls between points (the transcription's interpolant) within their bounds."""
    if not c.problem.bound_ctrl_interpolant:
        return []
    lo, hi = np.array(c.problem.ctrl_lower, float), c.ctrl_upper
    finite = [j for j in range(len(lo)) if np.isfinite(lo[j]) or np.isfinite(hi[j])]
    if not finite:
        return []
    names = [c.model.actuator_names[j] for j in finite]
    return [
        Block(
            "ctrl interpolant",
            e[finite, :],
            lo[finite],
            hi[finite],
            names,
            c.interval_labels,
            unit=[c.ctrl_units[j] for j in finite],
        )
        for e in c.transcription.ctrl_hull(c.layout, c.points)
    ]


CTRL_MIDPOINT = "ctrl midpoint"  # the rows that tie a midpoint control to its interval's ends


def control_midpoints(c: Context) -> list[Block]:
    """With midpoint_ctrl "linear": each interval's midpoint control is the mean of its end
    controls (Hermite-Simpson; nothing for the other schemes)."""
    if c.options.midpoint_ctrl_for(c.problem) != "linear":
        return []
    names = list(c.model.actuator_names)
    return [
        Block(CTRL_MIDPOINT, e, 0.0, 0.0, names, c.interval_labels, unit=c.ctrl_units)
        for e in c.transcription.ctrl_midpoint_ties(c.layout, c.points)
    ]


def angular_speed(c: Context) -> list[Block]:
    """Resolution bound on motion: every absolute angle (a generic model's hinges) changes by
    at most max_angle_step rad per mesh step."""
    coords = c.model.coordinates
    if c.problem.max_angle_step is None or not coords.is_angle.any():
        return []
    w_max = c.problem.max_angle_step / c.problem.resolution_h(c.options.partitions)
    names = [n for n, is_a in zip(coords.names, coords.is_angle, strict=True) if is_a]
    rows = ca.DM(coords.angle_rows())
    v = rows @ c.points.v
    return [Block("angular speed", v, -w_max, w_max, names, c.point_labels, unit="rad/s")]


@dataclass(frozen=True, eq=False)
class Constraints:
    """lower <= g <= upper, with a label per row and the rows of the equations of motion."""

    g: ca.MX
    lower: np.ndarray
    upper: np.ndarray
    labels: tuple[str, ...]
    dynamics: np.ndarray  # bool mask of the equation-of-motion rows
    owners: tuple[object, ...]  # callbacks g calls (they must outlive every solver of g)
    units: tuple[str, ...] = ()  # every row's unit ('' where it has none)
    blocks: tuple[str, ...] = ()  # every row's block name (Block.name)


def assemble(blocks: list[Block]) -> Constraints:
    """Stack the blocks column by column (CasADi's vec order) into one vector g."""
    g, lo, hi, labels, dyn, units, names = [], [], [], [], [], [], []
    for b in blocks:
        n_r, n_c = b.expr.shape
        names.extend([b.name] * (n_r * n_c))
        row_units = [b.unit] * n_r if isinstance(b.unit, str) else list(b.unit)
        units.extend(row_units[r] for _ in range(n_c) for r in range(n_r))
        g.append(ca.vec(b.expr))
        lo.append(np.broadcast_to(b.lower, (n_c, n_r)).ravel())
        hi.append(np.broadcast_to(b.upper, (n_c, n_r)).ravel())
        labels.extend(
            f"{b.name}[{b.rows[r]}] at {b.cols[k]}" for k in range(n_c) for r in range(n_r)
        )
        dyn.extend([b.is_dynamics] * (n_r * n_c))
    return Constraints(
        ca.vertcat(*g),
        np.concatenate(lo),
        np.concatenate(hi),
        tuple(labels),
        np.array(dyn, bool),
        tuple(b.owner for b in blocks if b.owner is not None),
        tuple(units),
        tuple(names),
    )
