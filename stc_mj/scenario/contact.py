"""The scenario's contact with the floor: the [contact] table and the [[phases]] array.

[contact]
sites = ["heel", "toe"]     # MuJoCo sites that may touch the floor
friction = 0.9              # Coulomb coefficient (default 1)
floor = 0.0                 # the floor's height, m (default 0)
clearance = 0.005           # m above the floor in mid-flight (default 0)
landing = "impact"          # "at_rest" (default: sites land with zero velocity) or "impact"
impact_cost = 1.0           # with impacts: weight of sum |impulse|^2 / (M x 1 m/s)^2 (default 0)

[[phases]]                  # in time order; their durations add up to the duration
kind = "stance"             # "stance" (sites on the floor) or "flight"
sites = ["heel", "toe"]     # a stance's sites (default: all contact sites)
duration = 0.5              # s (a free phase: the starting guess)
free = true                 # optional: the optimiser chooses the duration ...
min_duration = 0.3          # ... in this range, s (at least two phases free)
max_duration = 0.8
"""

from __future__ import annotations

from typing import Any

from ..phases import LANDINGS, PHASE_KINDS, Contact, Phase
from .reader import ScenarioError, _Reader

CONTACT_KEYS = ("sites", "friction", "floor", "clearance", "landing", "impact_cost")
PHASE_KEYS = ("kind", "sites", "duration", "free", "min_duration", "max_duration")


def _names(r: _Reader, value: Any, field: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value) or not value:
        r.fail(field, "a non-empty list of site names", value)
    return tuple(value)


def contact_fields(r: _Reader, data: dict) -> dict[str, Any]:
    """Problem fields `contact` and `phases` from the scenario data ({} when it has neither)."""
    if "contact" not in data and "phases" not in data:
        return {}
    table = data.get("contact")
    if not isinstance(table, dict):
        r.fail("contact", "a table with sites (and friction, floor)", table)
    assert isinstance(table, dict)
    r.keys(table, CONTACT_KEYS, "contact.")
    if "sites" not in table:
        r.fail("contact.sites", "a list of the sites that may touch the floor", None)
    sites = _names(r, table["sites"], "contact.sites")
    contact = Contact(
        sites,
        r.number(table.get("friction", 1.0), "contact.friction", positive=True),
        r.number(table.get("floor", 0.0), "contact.floor"),
        r.number(table.get("clearance", 0.0), "contact.clearance"),
        r.choice(table.get("landing", "at_rest"), "contact.landing", LANDINGS),
        r.number(table.get("impact_cost", 0.0), "contact.impact_cost"),
    )
    raw = data.get("phases")
    if not isinstance(raw, list) or not raw or not all(isinstance(p, dict) for p in raw):
        r.fail("phases", "an array of tables ([[phases]] with kind and duration)", raw)
    assert isinstance(raw, list)
    phases = []
    for i, p in enumerate(raw):
        where = f"phases[{i + 1}]"
        r.keys(p, PHASE_KEYS, f"{where}.")
        kind = r.choice(p.get("kind"), f"{where}.kind", PHASE_KINDS)
        if "duration" not in p:
            r.fail(f"{where}.duration", "a duration in s", None)
        duration = r.number(p["duration"], f"{where}.duration", positive=True)
        if kind == "stance":
            ph_sites = _names(r, p["sites"], f"{where}.sites") if "sites" in p else sites
        elif "sites" in p:
            r.fail(f"{where}.sites", "nothing: a flight touches no site", p["sites"])
        else:
            ph_sites = ()
        free = p.get("free", False)
        if not isinstance(free, bool):
            r.fail(f"{where}.free", "true or false", free)
        bounds = {
            k: r.number(p[k], f"{where}.{k}", positive=True)
            for k in ("min_duration", "max_duration")
            if k in p
        }
        if free and len(bounds) < 2:
            missing = next(k for k in ("min_duration", "max_duration") if k not in bounds)
            r.fail(f"{where}.{missing}", "a duration in s (a free phase's range)", None)
        if bounds and not free:
            r.fail(f"{where}.free", "true (min_duration and max_duration need it)", free)
        try:
            phases.append(Phase(kind, duration, ph_sites, free, **bounds))
        except ValueError as e:
            raise ScenarioError(f"{r.source}: {where}: {e}") from None
    return {"contact": contact, "phases": tuple(phases)}
