"""The scenario's poses: [initial] and [final], their velocity tables, and [[keyframes]]."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..problem import Keyframe
from ..units import Coordinates
from .reader import ScenarioError, _Reader


def _pose(
    r: _Reader, table: Any, field: str, cs: Coordinates, *, full: bool, vector: str = "qpos"
) -> tuple[np.ndarray, list]:
    """Rows and SI values of a pose table (coordinates, see units.Coordinates, or qpos); with
    vector="qvel" the same for a velocity table (m/s, deg/s, or qvel in MuJoCo units)."""
    if not isinstance(table, dict):
        r.fail(field, "a table of coordinates", table)
    coords, nq = cs.names, len(cs.names)
    extra = ("t", "velocity") if not full else ("velocity",)
    allowed = coords + (vector,) + (extra if vector == "qpos" else ())
    r.keys(table, allowed, f"{field}.")
    given = {k: v for k, v in table.items() if k not in ("t", "velocity")}
    if vector in given:
        if len(given) > 1:
            raise ScenarioError(f"{r.source}: {field}: give either {vector} or coordinates")
        q = given[vector]
        if not isinstance(q, list) or len(q) != nq:
            r.fail(f"{field}.{vector}", f"a list of {nq} numbers (MuJoCo units)", q)
        values = [r.number(v, f"{field}.{vector}[{i}]") for i, v in enumerate(q)]
        return np.eye(nq), values
    names = tuple(c for c in coords if c in given)
    if full and len(names) != nq:
        missing = [c for c in coords if c not in given]
        raise ScenarioError(
            f"{r.source}: {field}: missing {', '.join(missing)} (a full pose "
            f"needs {', '.join(coords)}, or {vector})"
        )
    if not names:
        raise ScenarioError(f"{r.source}: {field}: constrains no coordinate")
    values = [r.number(given[c], f"{field}.{c}") for c in names]
    return cs.rows(names), list(cs.values_si(names, tuple(values)))


def _velocity(r: _Reader, table: dict, field: str, cs: Coordinates, t: float) -> list[Keyframe]:
    """The optional velocity subtable of a pose or keyframe as a velocity keyframe."""
    if "velocity" not in table:
        return []
    rows, values = _pose(r, table["velocity"], f"{field}.velocity", cs, full=False, vector="qvel")
    label = f"{field}: " + ",".join(table["velocity"])
    return [Keyframe(t, tuple(map(tuple, rows)), tuple(values), label, order=1)]


def _keyframes(r: _Reader, raw: Any, cs: Coordinates, duration: float) -> list[Keyframe]:
    """The [[keyframes]] array: a position keyframe and/or a velocity keyframe for each."""
    if not isinstance(raw, list):
        r.fail("keyframes", "an array of tables [[keyframes]]", raw)
    keyframes = []
    for i, k in enumerate(raw):
        field = f"keyframes[{i}]"
        if not isinstance(k, dict) or "t" not in k:
            r.fail(field, "a table with t (s) and coordinates", k)
        t = r.number(k["t"], f"{field}.t")
        if not 0 <= t <= duration:
            r.fail(f"{field}.t", f"a time in [0, {duration}] s", t)
        label = ",".join(c for c in k if c not in ("t", "velocity"))
        if label:
            rows, values = _pose(r, k, field, cs, full=False)
            keyframes.append(Keyframe(t, tuple(map(tuple, rows)), tuple(values), label))
        elif "velocity" not in k:
            raise ScenarioError(f"{r.source}: {field}: constrains no coordinate")
        keyframes += _velocity(r, k, field, cs, t)
    return keyframes


def poses_and_keyframes(
    r: _Reader, data: dict, cs: Coordinates, duration: float
) -> tuple[list[tuple], list[Keyframe]]:
    """The initial and final qpos, and every keyframe: the end poses' velocities first, then
    [[keyframes]] in file order."""
    for key in ("initial", "final"):
        if key not in data:  # named in the model's own coordinates, with their units
            names = ", ".join(
                f"{n} ({'deg' if a else 'm'})" for n, a in zip(cs.names, cs.is_angle, strict=True)
            )
            raise ScenarioError(f"{r.source}: missing [{key}] pose ({names}; or qpos = [...])")
    poses = []
    keyframes = []
    for key, t in (("initial", 0.0), ("final", duration)):
        rows, values = _pose(r, data[key], key, cs, full=True)
        poses.append(tuple(np.linalg.solve(rows, values)))
        keyframes += _velocity(r, data[key], key, cs, t)
    keyframes += _keyframes(r, data.get("keyframes", []), cs, duration)
    return poses, keyframes
