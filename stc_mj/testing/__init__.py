"""Plausibility in a test suite: assertions on realisability and on two motions' agreement,
and a pytest plugin (`stc_mj.testing.plugin`, registered by the `pytest11` entry point) whose
session-scoped `stc_mj_solves` fixture shares one solve among the tests that ask for it.

    from stc_mj.testing import assert_paths_close, assert_realisable
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Resolved on first use (PEP 562): pytest loads the plugin in every session of an environment
# where stc_mj is installed, and that must not import MuJoCo and CasADi.
_EXPORTS = {
    "PathDifference": ".paths",
    "SolveCache": ".plugin",
    "TimedPath": ".paths",
    "Worst": ".paths",
    "assert_paths_close": ".asserts",
    "assert_realisable": ".asserts",
    "compare_paths": ".paths",
    "timed_path": ".paths",
    "where_deviations": ".asserts",
}

if TYPE_CHECKING:
    from .asserts import assert_paths_close, assert_realisable, where_deviations
    from .paths import PathDifference, TimedPath, Worst, compare_paths, timed_path
    from .plugin import SolveCache


def __getattr__(name: str) -> Any:
    """Resolve a public name on first use."""
    if name not in _EXPORTS:
        raise AttributeError(f"module 'stc_mj.testing' has no attribute '{name}'")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "PathDifference",
    "SolveCache",
    "TimedPath",
    "Worst",
    "assert_paths_close",
    "assert_realisable",
    "compare_paths",
    "timed_path",
    "where_deviations",
]
