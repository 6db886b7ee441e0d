"""Plausibility in a test suite: assertions on realisability and on two motions' agreement,
and a pytest plugin (`stc_mj.testing.plugin`, registered by the `pytest11` entry point) whose
session-scoped `stc_mj_solves` fixture shares one solve among the tests that ask for it."""

from .asserts import assert_paths_close, assert_realisable, where_deviations
from .paths import PathDifference, TimedPath, Worst, compare_paths, timed_path

__all__ = [
    "PathDifference",
    "TimedPath",
    "Worst",
    "assert_paths_close",
    "assert_realisable",
    "compare_paths",
    "timed_path",
    "where_deviations",
]
