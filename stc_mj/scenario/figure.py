"""The scenario's [figure] table: a chain of cylinders built as MJCF in memory."""

from __future__ import annotations

import math
from typing import Any

from .reader import ScenarioError, _Reader


def figure_xml(r: _Reader, table: dict) -> str:
    """The [figure] table's MJCF (built in memory; the run folder keeps the compiled model)."""
    from ..figure import Figure, build_xml

    def numbers(key, positive=True):
        v = table[key]
        if not isinstance(v, list) or not v:
            r.fail(f"figure.{key}", "a non-empty list of numbers, one per link", v)
        return tuple(r.number(x, f"figure.{key}[{i}]", positive=positive) for i, x in enumerate(v))

    for key in ("lengths", "radii"):
        if key not in table:
            raise ScenarioError(f"{r.source}: [figure] needs {key} (m, one per link)")
    if ("densities" in table) == ("masses" in table):
        raise ScenarioError(f"{r.source}: [figure] needs densities (kg/m^3) or masses (kg)")
    lengths, radii = numbers("lengths"), numbers("radii")
    n = len(lengths)
    kw: dict[str, Any] = {}
    if "springs" in table:
        sp = table["springs"]
        if not isinstance(sp, list) or any(not isinstance(x, bool) for x in sp):
            r.fail("figure.springs", f"a list of {n - 1} true/false, one per joint", sp)
        kw["springs"] = tuple(sp)
    if "rest_angles" in table:
        kw["rest_angles"] = tuple(math.radians(x) for x in numbers("rest_angles", False))
    if "stiffness_lower" in table or "stiffness_upper" in table:
        lo = table.get("stiffness_lower", 0.0)
        hi = table.get("stiffness_upper", 1000.0)
        lo = r.number(lo, "figure.stiffness_lower")
        hi = r.number(hi, "figure.stiffness_upper", positive=True)
        kw["stiffness_bounds"] = ((lo, hi),) * (n - 1)
    if "limits" in table:
        lim = table["limits"]
        if not isinstance(lim, list):
            r.fail("figure.limits", f"a list of {n - 1} [low, high] pairs in degrees or false", lim)
        kw["limits"] = tuple(
            None
            if x is False
            else tuple(math.radians(r.number(y, f"figure.limits[{i}]", positive=False)) for y in x)
            for i, x in enumerate(lim)
        )
    if "feet" in table:
        if not isinstance(table["feet"], bool):
            r.fail("figure.feet", "true or false", table["feet"])
        kw["feet"] = table["feet"]
    if "foot_radius" in table:
        kw["foot_radius"] = r.number(table["foot_radius"], "figure.foot_radius", positive=True)
    if "actuators" in table:
        kw["actuators"] = r.choice(table["actuators"], "figure.actuators", ("springs", "motors"))
    if "motor_torque" in table:
        kw["motor_torque"] = r.number(table["motor_torque"], "figure.motor_torque", positive=True)
    try:
        if "masses" in table:
            fig = Figure.from_masses(lengths, radii, numbers("masses"), **kw)
        else:
            fig = Figure(lengths, radii, numbers("densities"), **kw)
        xml = build_xml(fig)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{r.source}: [figure]: {exc}") from None
    return xml
