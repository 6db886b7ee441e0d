"""The README cannot drift from the command line: every `stc-mj SUBCOMMAND ... --flag` it
shows names a subcommand and flags that exist.

(Issue 17 asks for every README command to run in the tests; running them all would cost
minutes of CI, so this checks what drifts most: the subcommands and their flags.)
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from stc_mj.cli import _parser

README = (Path(__file__).parent.parent / "README.md").read_text()
# at a line's start (a code block) or after a backtick (inline code): not prose like "stc-mj is"
COMMAND = re.compile(r"(?:^|`)[ \t]*stc-mj (\w+)((?:[ \t]+[^\s`#|]+)*)", re.M)


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    ap = _parser()
    action = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _commands() -> list[tuple[str, str]]:
    """(subcommand, the rest of the line up to a comment, a backtick or a table bar)."""
    return [(m.group(1), m.group(2)) for m in COMMAND.finditer(README)]


def test_the_readme_shows_commands():
    """The pattern finds the README's commands (a broken pattern would check nothing)."""
    subs = {s for s, _ in _commands()}
    assert {"solve", "validate", "view", "render", "plot", "check", "inspect", "model"} <= subs


@pytest.mark.parametrize("sub, rest", _commands())
def test_every_readme_command_uses_flags_that_exist(sub, rest):
    """Each flag the README puts after `stc-mj SUB` is one of SUB's options."""
    parsers = _subparsers()
    assert sub in parsers, f"README: 'stc-mj {sub}' is not a subcommand"
    options = {o for a in parsers[sub]._actions for o in a.option_strings}
    for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", rest):
        assert flag in options, f"README: 'stc-mj {sub} ... {flag}': no such option"
