"""The scenario's objective and its [path] table (Bezier points, a tracked point, samples)."""

from __future__ import annotations

from typing import Any, cast

from ..problem import OBJECTIVES, objective_terms
from .reader import _Reader


def read_objective(r: _Reader, value: Any) -> str:
    """A name, a sum string like 'com_path + 0.1*power', or a table {name = weight}."""
    if isinstance(value, dict):
        r.keys(value, OBJECTIVES, "objective.")
        value = " + ".join(
            f"{r.number(w, f'objective.{k}', positive=True):g}*{k}" for k, w in value.items()
        )
    if not isinstance(value, str):
        r.fail("objective", "one of " + ", ".join(OBJECTIVES) + " or a table of weights", value)
    try:
        objective_terms(value)
    except ValueError:
        r.fail("objective", "one of " + ", ".join(OBJECTIVES) + " or a weighted sum", value)
    return value


def _pair(r: _Reader, value: Any, key: str) -> list:
    if not isinstance(value, list) or len(value) not in (2, 3):
        r.fail(f"path.{key}", "[x, z] or (site_path) [x, y, z] in metres", value)
    return value


def path_fields(r: _Reader, path: dict) -> dict[str, Any]:
    """Problem fields bezier (P1, P2), path_point and path_samples of the [path] table (its
    timing is read with the objective)."""
    bezier = tuple(
        tuple(r.number(x, f"path.{key}[{j}]") for j, x in enumerate(_pair(r, path[key], key)))
        if key in path
        else default
        for key, default in (("p1", (1.0, 1.0)), ("p2", (3.0, 1.5)))
    )
    point = path.get("point")
    if point is not None and not isinstance(point, str):
        r.fail("path.point", "a site or body name", point)
    samples = path.get("samples", [])
    if not isinstance(samples, list) or any(
        not isinstance(row, list) or len(row) != 4 for row in samples
    ):
        r.fail("path.samples", "a list of [t, x, y, z] rows (s, m)", samples)
    samples = tuple(
        tuple(r.number(x, f"path.samples[{i}]") for x in row) for i, row in enumerate(samples)
    )
    return {
        "bezier": cast("tuple[tuple[float, ...], tuple[float, ...]]", bezier),  # p1, p2
        "path_point": point,
        "path_samples": cast("tuple[tuple[float, float, float, float], ...]", samples),
    }
