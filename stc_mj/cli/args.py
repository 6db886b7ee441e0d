"""Argument helpers shared by the commands: number lists, IPOPT options, verdict thresholds."""

from __future__ import annotations

import argparse

from ..outcome import ReplayIntegrator


def number_list(text: str) -> tuple[float, ...]:
    """argparse type: comma-separated numbers as a tuple of floats."""
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got '{text}'"
        ) from None


def ipopt_option(text: str) -> tuple[str, object]:
    """argparse type: NAME=VALUE as (name, int, float or string value)."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    for kind in (int, float):
        try:
            return name.strip(), kind(value)
        except ValueError:
            pass
    return name.strip(), value.strip()


def add_threshold_args(p: argparse.ArgumentParser) -> None:
    """Add the "verdict thresholds" group (from validation.THRESHOLD_FLAGS, defaults from
    Thresholds) and the replay settings to p."""
    import dataclasses

    from ..validation.verdict import THRESHOLD_FLAGS, Thresholds

    g = p.add_argument_group("verdict thresholds")
    defaults = {f.name: f.default for f in dataclasses.fields(Thresholds)}
    for field, (flag, metavar, text) in THRESHOLD_FLAGS.items():
        g.add_argument(
            flag,
            dest=field,
            type=float,
            default=defaults[field],
            metavar=metavar,
            help=f"{text} (default {defaults[field]:g})",
        )
    g.add_argument(
        "--replay-timestep",
        type=float,
        metavar="S",
        help="physics step of the replay; must divide the mesh step",
    )
    g.add_argument(
        "--replay-integrator",
        choices=[i.value for i in ReplayIntegrator],
        default="rk4",
        help="the replay's integrator: MuJoCo's RK4 (default) or the model's own",
    )


def thresholds(args):
    """The validation Thresholds of the parsed threshold flags (refuses bad values)."""
    from ..validation.verdict import THRESHOLD_FLAGS, Thresholds

    return Thresholds(**{field: getattr(args, field) for field in THRESHOLD_FLAGS})
