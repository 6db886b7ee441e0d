"""Command line: `stc-mj solve | validate | sweep | check | examples | view | render | plot`.

Exit codes: solve: 0 converged; 1 suboptimal; 3 infeasible; 4 failed (the verdict is printed and
saved, not folded into the code). validate: 0 realisable; 6 not realisable or diverged. Both:
2 bad command line or input; 5 output folder refused; 7 no graphics (view/render: no OpenGL
context or display, or the media extra missing); 130 interrupted. check: 0 every expectation
holds; 1 one missed.
Errors are one line on stderr (traceback with --debug).
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from .. import __version__
from ..outcome import EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OUTPUT, STATUS_EXIT

# The commands (and MuJoCo, CasADi, numpy behind them) are imported inside main(), so that a
# Ctrl-C during those first few hundred milliseconds is an ordinary interrupt (exit 130, one
# line), not a traceback from the import machinery.
EXIT = {s.value: code for s, code in STATUS_EXIT.items()}  # by status name, as printed


def _parser() -> argparse.ArgumentParser:
    from ..viewer.commands import add_commands as add_viewer_commands
    from .check import add_check_parser
    from .model import add_model_parsers
    from .solve import add_solve_parser, add_validate_parser
    from .sweep import add_sweep_parser

    ap = argparse.ArgumentParser(prog="stc-mj", description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--version", action="version", version=f"stc-mj {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = ap.add_subparsers(dest="command", required=True)
    add_solve_parser(sub)
    add_validate_parser(sub)
    add_sweep_parser(sub)
    add_check_parser(sub)
    add_viewer_commands(sub)
    add_model_parsers(sub)
    return ap


def _terminate_as_interrupt():
    """SIGTERM ends the command like Ctrl-C: temporaries are removed, nothing half-written."""
    import signal

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        return None


def _handlers() -> dict:
    from ..viewer.commands import HANDLERS as VIEWER_HANDLERS
    from .check import check_command
    from .model import examples_command, inspect_command, model_command
    from .solve import solve_command, validate_command
    from .sweep import sweep_command

    return {
        "solve": solve_command,
        "validate": validate_command,
        "sweep": sweep_command,
        "check": check_command,
        "examples": examples_command,
        "model": model_command,
        "inspect": inspect_command,
    } | VIEWER_HANDLERS


def _load_commands() -> tuple[argparse.ArgumentParser, dict]:
    """The parser and the command handlers: the heavy imports (MuJoCo, CasADi). A SIGINT, or a
    SIGTERM that main() turns into an interrupt, while they load is held until they are done (an
    interrupt inside a C extension's initialisation surfaces as an ImportError: measured, a
    SIGTERM during `import mujoco._specs`), then raised as KeyboardInterrupt."""
    from ..folders import signals_held

    with signals_held():
        return _parser(), _handlers()


def main(argv: list[str] | None = None) -> int:
    """Run the `stc-mj` command line on argv (default sys.argv[1:]); returns the exit code."""
    previous = _terminate_as_interrupt()
    debug = "--debug" in (sys.argv[1:] if argv is None else argv)
    try:
        parser, handlers = _load_commands()
        args = parser.parse_args(argv)
        return handlers[args.command](args)
    except KeyboardInterrupt as exc:
        kind = getattr(sys.modules.get(f"{__name__}.solve"), "Interrupted", None)
        said = str(exc) if kind is not None and isinstance(exc, kind) else ""
        print(f"stc-mj: {said or 'interrupted; no result was written'}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (FileExistsError, PermissionError) as exc:
        if debug:
            raise
        print(f"stc-mj: {exc}", file=sys.stderr)
        return EXIT_OUTPUT
    except (ValueError, FileNotFoundError, OSError) as exc:
        if debug:
            raise
        print(f"stc-mj: {exc}", file=sys.stderr)
        return EXIT_INPUT
    finally:
        with contextlib.suppress(OSError, ValueError):  # what was said is out before SIGTERM's
            sys.stdout.flush()  # default action is back (it would drop a buffered line)
        if previous is not None:
            import signal

            signal.signal(signal.SIGTERM, previous)
