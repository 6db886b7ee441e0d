"""Checks before solving: what the transcription cannot model, and problems the model cannot
carry out. Every refusal is one line naming the field, what is accepted and what was given."""

from __future__ import annotations

import mujoco
import numpy as np

from ..dynamics.kinematics import Kinematics, check_joints
from ..dynamics.planar import planar_chain
from ..dynamics.symbolic import SymbolicModel, symbolic_model
from ..model import Model, actuator_names, joint_names
from ..options import SolveOptions
from ..problem import Problem


def check_model(model: Model, backend: str) -> SymbolicModel | None:
    """Refuse what the transcription does not model; the symbolic backend's model if asked."""
    m = model.mj
    check_joints(m)
    if m.neq:
        raise ValueError(
            f"the model has {m.neq} equality constraint(s); they are not modelled (contact-free, "
            "constraint-free trajectory optimisation): remove them or express them as joints"
        )
    if np.any(m.dof_frictionloss > 0):
        raise ValueError("joint frictionloss (dry friction) is not modelled; set it to 0")
    if backend != "symbolic":
        return None
    try:
        return symbolic_model(planar_chain(m))
    except ValueError as exc:
        raise ValueError(
            f"the symbolic backend derives planar chains only ({exc}); use backend 'mujoco'"
        ) from None


def check_problem(problem: Problem, options: SolveOptions) -> None:
    """Refuse a problem the model cannot carry out, before any solving; one-line messages."""
    m, kin = problem.model.mj, problem.model.kinematics
    if len(problem.initial_qpos) != m.nq or len(problem.ctrl_lower) != m.nu:
        raise ValueError(
            f"the problem needs {len(problem.initial_qpos)} coordinates and "
            f"{len(problem.ctrl_lower)} actuators; the model has nq={m.nq} (joints: "
            f"{', '.join(joint_names(m)) or 'none'}) and nu={m.nu} (actuators: "
            f"{', '.join(actuator_names(m)) or 'none'})"
        )
    _check_ctrl_guess(problem, options)
    _check_ctrlrange(problem, m)
    _check_poses(problem, m, kin)


def _check_ctrl_guess(problem: Problem, options: SolveOptions) -> None:
    if options.ctrl_guess is None:
        return
    if len(options.ctrl_guess) != len(problem.ctrl_lower):
        raise ValueError(
            f"ctrl_guess has {len(options.ctrl_guess)} entries; the model has "
            f"{len(problem.ctrl_lower)} actuators"
        )
    for i, (lo, hi, g) in enumerate(
        zip(problem.ctrl_lower, problem.ctrl_upper, options.ctrl_guess, strict=True)
    ):
        if not lo <= g <= hi:
            raise ValueError(f"ctrl_guess[{i}] = {g} is outside [{lo}, {hi}]")


def _check_ctrlrange(problem: Problem, m: mujoco.MjModel) -> None:
    if not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL):
        names = actuator_names(m)
        for a in np.flatnonzero(m.actuator_ctrllimited):
            lo, hi = m.actuator_ctrlrange[a]
            if problem.ctrl_lower[a] < lo - 1e-12 or problem.ctrl_upper[a] > hi + 1e-12:
                raise ValueError(
                    f"control bounds of actuator '{names[a]}' "
                    f"[{problem.ctrl_lower[a]:g}, {problem.ctrl_upper[a]:g}] exceed its "
                    f"ctrlrange [{lo:g}, {hi:g}], which MuJoCo enforces (clampctrl): a plan "
                    "outside it could not be replayed; accepted: bounds within the ctrlrange"
                )


def _contradiction(label: str, t: float, same: list) -> ValueError:
    return ValueError(
        f"{label} at t = {t:g} s contradicts {', '.join(lab for _, _, lab in same)} at the "
        "same time"
    )


def _check_poses(problem: Problem, m: mujoco.MjModel, kin: Kinematics) -> None:
    """Poses, keyframes and velocities that contradict each other, or put a site below the
    floor."""
    poses = [
        (0.0, np.eye(m.nq), np.array(problem.initial_qpos), "initial pose"),
        (problem.duration, np.eye(m.nq), np.array(problem.final_qpos), "final pose"),
    ]
    poses += [
        (k.t, np.array(k.rows), np.array(k.values), f"keyframe '{k.label}'")
        for k in problem.keyframes
        if k.order == 0
    ]
    velocities = [
        (k.t, np.array(k.rows), np.array(k.values), f"velocity '{k.label}'")
        for k in problem.keyframes
        if k.order == 1
    ]
    for i, (t, rows, values, label) in enumerate(velocities):
        same = [(r, v, lab) for (t2, r, v, lab) in velocities[:i] if abs(t2 - t) < 1e-9]
        if same:
            a = np.vstack([rows] + [r for r, _, _ in same])
            b = np.concatenate([values] + [v for _, v, _ in same])
            x = np.linalg.lstsq(a, b, rcond=None)[0]
            if np.abs(a @ x - b).max() > 1e-9:
                raise _contradiction(label, t, same)
    for i, (t, rows, values, label) in enumerate(poses):
        same = [(r, v, lab) for (t2, r, v, lab) in poses[:i] if abs(t2 - t) < 1e-9]
        a = np.vstack([rows] + [r for r, _, _ in same])
        b = np.concatenate([values] + [v for _, v, _ in same])
        x = np.linalg.lstsq(a, b, rcond=None)[0]
        if same and np.abs(a @ x - b).max() > 1e-9:
            raise _contradiction(label, t, same)
        moving = list(kin.moving_sites)
        if problem.floor and moving and np.linalg.matrix_rank(a) == m.nq:  # whole pose fixed
            z = np.array(kin.site_positions(x))[2, moving]
            if z.size and z.min() < -1e-9:
                site = kin.site_names[moving[int(np.argmin(z))]]
                raise ValueError(
                    f"the {label} at t = {t:g} s puts site '{site}' at "
                    f"z = {z.min():.4g} m, below the floor (z >= 0)"
                )
