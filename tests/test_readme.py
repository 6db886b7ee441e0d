"""The README cannot drift from the command line: every `stc-mj SUBCOMMAND ... --flag` it
shows names a subcommand and flags that exist.

Every command of a code block, in its shortest form, is parsed by the real parser too.
(Issue 17 asks for every README command to run in the tests; running them all would cost
minutes of CI, so this checks what drifts most: subcommands, flags, required arguments.)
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


def _code_block_commands() -> list[str]:
    """The `stc-mj ...` lines of the README's code blocks in their shortest form: continuation
    lines joined, comments, shell redirections and every [optional part] removed."""
    lines, inside, out = README.splitlines(), False, []
    joined: list[str] = []
    for line in lines:
        if line.startswith("```"):
            inside = not inside
            continue
        if inside:
            if joined and joined[-1].endswith("\\"):
                joined[-1] = joined[-1][:-1] + " " + line.strip()
            else:
                joined.append(line)
    for line in joined:
        m = re.search(r"(?<![`\w-])stc-mj (.*)", line)  # not `stc-mj x` named in a file tree
        if m is None:
            continue
        rest = m.group(1).split("  #", 1)[0].split(" > ", 1)[0]
        while re.search(r"\[[^\[\]]*\]", rest):
            rest = re.sub(r"\[[^\[\]]*\]", "", rest)
        out.append(rest.strip())
    return out


def test_the_readme_has_code_block_commands():
    """The extraction finds the first command and the builder's two-line one."""
    found = _code_block_commands()
    assert "solve --example MPA1c --out runs/MPA1c --overwrite" in found
    assert any(c.startswith("model --links 4") and c.endswith("--out figure.xml") for c in found)


@pytest.mark.parametrize("rest", _code_block_commands())
def test_every_readme_code_block_command_parses(rest, capsys):
    """Each command of a code block, in its shortest form, is accepted by the real parser: the
    subcommand exists, every required argument is given and every value has its type."""
    import shlex

    try:
        _parser().parse_args(shlex.split(rest))
    except SystemExit:
        pytest.fail(f"README: 'stc-mj {rest}' is refused: {capsys.readouterr().err.strip()}")
