"""The scenario's control bounds and guess ([stiffness] or [controls]) and its mesh-resolution
bounds ([resolution]), over the mode's and the model's defaults."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model import Model
from ..thesis.examples import mode_settings
from .reader import ScenarioError, _Reader


def _model_controls(m) -> dict:
    """Control bounds from the model's ctrlrange (unbounded where not limited)."""
    lower, upper = [], []
    for a in range(m.nu):
        limited = bool(m.actuator_ctrllimited[a])
        lower.append(float(m.actuator_ctrlrange[a, 0]) if limited else -math.inf)
        upper.append(float(m.actuator_ctrlrange[a, 1]) if limited else math.inf)
    return {"ctrl_lower": tuple(lower), "ctrl_upper": tuple(upper), "ctrl_guess": (0.0,) * m.nu}


def _defaults(model: Model, mode: str) -> dict[str, Any]:
    """The mode's settings, with the model's ctrlrange unless it is the lamp (stiffness)."""
    nu = model.mj.nu
    lamp = model.is_planar_chain  # the lamp's units, springs and floor
    fields: dict[str, Any] = mode_settings(mode)
    springs = model.controls_are_stiffness  # the lamp's: the modes' stiffness bounds apply
    if lamp and springs:
        fields["ctrl_lower"], fields["ctrl_upper"], fields["ctrl_guess"] = (
            (fields[k][0],) * nu for k in ("ctrl_lower", "ctrl_upper", "ctrl_guess")
        )
    else:
        fields.update(_model_controls(model.mj))
    if not lamp:
        fields["max_angle_step"] = None
    return fields


def control_fields(r: _Reader, data: dict, model: Model, mode: str) -> dict[str, Any]:
    """Problem fields ctrl_lower, ctrl_upper, the resolution bounds (and ctrl_guess, a solve
    option) from the mode, the model and the [stiffness] or [controls] and [resolution] tables."""
    fields = _defaults(model, mode)
    lamp_springs = model.is_planar_chain and model.controls_are_stiffness
    if "stiffness" in data and "controls" in data:
        raise ScenarioError(f"{r.source}: give [stiffness] or [controls], not both")
    table_name = "stiffness" if "stiffness" in data else "controls"
    stiff = data.get(table_name, {})
    names = model.actuator_names
    for key, name in (("lower", "ctrl_lower"), ("upper", "ctrl_upper"), ("guess", "ctrl_guess")):
        if key in stiff:
            fields[name] = r.per_actuator(stiff[key], f"{table_name}.{key}", names, fields[name])
    if "guess" not in stiff and not lamp_springs:  # 0 where allowed, else nearest bound
        fields["ctrl_guess"] = tuple(
            float(np.clip(0.0, lo, hi))
            for lo, hi in zip(fields["ctrl_lower"], fields["ctrl_upper"], strict=True)
        )
    for key, name in (("omega_h", "max_stiffness_omega_h"), ("angle_step", "max_angle_step")):
        if key in data.get("resolution", {}):
            v = data["resolution"][key]
            fields[name] = None if v is False else r.number(v, f"resolution.{key}", positive=True)
    return fields
