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
    """Add the "verdict thresholds" group (deviation limits and replay settings) to p."""
    g = p.add_argument_group("verdict thresholds")
    g.add_argument(
        "--max-base-deviation",
        type=float,
        default=0.01,
        metavar="M",
        help="largest base-point deviation over the flight, m (default 0.01)",
    )
    g.add_argument(
        "--max-angle-deviation",
        type=float,
        default=1.0,
        metavar="DEG",
        help="largest absolute-angle deviation over the flight, deg (default 1)",
    )
    g.add_argument("--max-interval-base-error", type=float, default=0.01, metavar="M")
    g.add_argument("--max-interval-angle-error", type=float, default=1.0, metavar="DEG")
    g.add_argument(
        "--max-omega-h",
        type=float,
        default=1.0,
        help="spring natural frequency x step above which it is unresolved",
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
    from ..validation import Thresholds

    return Thresholds(
        args.max_base_deviation,
        args.max_angle_deviation,
        args.max_interval_base_error,
        args.max_interval_angle_error,
        args.max_omega_h,
    )
