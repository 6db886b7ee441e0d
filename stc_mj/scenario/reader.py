"""The scenario field reader: ScenarioError, checked numbers, choices and per-actuator values,
and where a scenario's model file is."""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any


class ScenarioError(ValueError):
    """A scenario field is wrong; the message is one line naming it."""


class _Reader:
    def __init__(self, source: str):
        self.source = source

    def fail(self, field: str, accepted: str, got: Any) -> None:
        raise ScenarioError(f"{self.source}: {field}: expected {accepted} (got {got!r})")

    def keys(self, table: dict, allowed: tuple[str, ...], where: str) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise ScenarioError(
                    f"{self.source}: unknown key '{where}{key}'{hint} "
                    f"(accepted: {', '.join(allowed)})"
                )

    def number(self, value: Any, field: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(field, "a number", value)
        if not math.isfinite(value):
            self.fail(field, "a finite number", value)
        if positive and value <= 0:
            self.fail(field, "a number > 0", value)
        return float(value)

    def choice(self, value: Any, field: str, accepted: tuple[str, ...]) -> str:
        if value not in accepted:
            self.fail(field, "one of " + ", ".join(accepted), value)
        return value

    def per_spring(self, value: Any, field: str, nu: int) -> tuple[float, ...]:
        if isinstance(value, list):
            if len(value) != nu:
                self.fail(field, f"a number or a list of {nu} numbers", value)
            return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(value))
        return (self.number(value, field),) * nu

    def per_actuator(self, value: Any, field: str, names: tuple[str, ...], default) -> tuple:
        """A number, a list (one per actuator) or a table by actuator name (others: default)."""
        if isinstance(value, dict):
            self.keys(value, names, f"{field}.")
            return tuple(
                self.number(value[n], f"{field}.{n}") if n in value else d
                for n, d in zip(names, default, strict=True)
            )
        return self.per_spring(value, field, len(names))


def resolve_model_path(text: str, base_dir: Path | None) -> Path:
    """A scenario's model: a path relative to the scenario, or "pkg:PACKAGE/path/in/it.xml"
    inside an installed Python package (found without importing it)."""
    if not text.startswith("pkg:"):
        return (base_dir or Path(".")) / text
    import importlib.util

    package, _, inner = text.removeprefix("pkg:").partition("/")
    spec = importlib.util.find_spec(package) if package.isidentifier() else None
    if spec is None or not spec.submodule_search_locations:
        raise ScenarioError(
            f"model '{text}': the Python package '{package}' is not installed (for the "
            "dm_control suite: pip install 'stc_mj[thirdparty]')"
        )
    return Path(list(spec.submodule_search_locations)[0]) / inner
