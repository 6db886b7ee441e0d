"""Command-line subcommands `view`, `render` and `plot`, for stc_mj.cli to register.

    from .viewer.commands import add_commands, HANDLERS
    add_commands(sub)              # sub = parser.add_subparsers(dest="command", ...)
    handlers |= HANDLERS           # {"view": view_command, "render": ..., "plot": ...}

Handlers return an exit code: 0 done, EXIT_NO_GRAPHICS (7) when no OpenGL context or display
could be had or the MP4 writer (the `media` extra) is missing. Bad input raises ValueError or
FileNotFoundError with a one-line message naming the option, for cli.main to print (exit 2).
Heavy imports (mujoco.viewer, imageio-ffmpeg, matplotlib) happen inside the handlers.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_NO_GRAPHICS = 7


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `view`, `render` and `plot` to an argparse subparsers object."""
    v = sub.add_parser("view", help="play a run folder in MuJoCo's interactive viewer")
    v.add_argument("run_dir", help="run folder written by solve (replay.npz adds the ghost)")
    v.add_argument("--simulated", action="store_true", help="show the MuJoCo replay as the lamp")
    v.add_argument(
        "--max-seconds", type=float, metavar="S", help="close the viewer after S wall seconds"
    )
    v.add_argument(
        "--fixed-camera",
        action="store_true",
        help="one camera framing the whole motion (default: follow the figure)",
    )
    v.add_argument(
        "--web",
        action="store_true",
        help="serve it in MuJoCo Studio's web viewer (a browser, local or remote) instead",
    )
    v.add_argument("--port", type=int, default=0, help="--web: the HTTP port (default: a free one)")
    v.add_argument(
        "--public", action="store_true", help="--web: accept connections from other machines"
    )

    r = sub.add_parser("render", help="render a run folder headless to an MP4 and/or a PNG strip")
    r.add_argument("run_dir", help="run folder written by solve")
    r.add_argument("--mp4", metavar="OUT.mp4", help="write the motion as H.264 video")
    r.add_argument("--png", metavar="OUT.png", help="write several poses superimposed")
    r.add_argument("--fps", type=float, default=60.0, help="video frames per second (default 60)")
    r.add_argument("--size", default="1280x720", help="WIDTHxHEIGHT pixels (default 1280x720)")
    r.add_argument("--poses", type=int, default=8, help="poses in the PNG strip (default 8)")
    r.add_argument("--simulated", action="store_true", help="show the MuJoCo replay as the lamp")
    r.add_argument(
        "--fixed-camera",
        action="store_true",
        help="video: one camera framing the whole motion (default: follow the figure)",
    )

    h = sub.add_parser("report", help="write a run folder's report.html (one self-contained page)")
    h.add_argument("run_dir", help="run folder written by solve")
    h.add_argument(
        "--out", metavar="FILE.html", help="write it here (default: into the run folder)"
    )
    h.add_argument("--no-strip", action="store_true", help="leave out the strip of poses (OpenGL)")

    p = sub.add_parser("plot", help="draw a run folder's trajectory and validation figures")
    p.add_argument("run_dir", help="run folder written by solve")
    p.add_argument("--out", metavar="DIR", help="folder for the PNGs (default: the run folder)")


def _no_graphics(exc: BaseException) -> int:
    print(f"stc-mj: {exc}", file=sys.stderr)
    return EXIT_NO_GRAPHICS


def view_command(args: argparse.Namespace) -> int:
    """`stc-mj view`: play the run folder in the interactive viewer; returns the exit code."""
    from .render import GLUnavailableError
    from .viewer import view

    if args.web:
        from .web import serve

        serve(
            args.run_dir,
            port=args.port,
            simulated=args.simulated,
            max_seconds=args.max_seconds,
            public=args.public,
            fixed_camera=args.fixed_camera,
        )
        return 0
    try:
        view(
            args.run_dir,
            simulated=args.simulated,
            max_seconds=args.max_seconds,
            fixed_camera=args.fixed_camera,
        )
    except GLUnavailableError as exc:
        return _no_graphics(exc)
    return 0


def render_command(args: argparse.Namespace) -> int:
    """`stc-mj render`: write the run as --mp4 and/or a --png strip; returns the exit code."""
    from .playback import check_fps, frame_count, load_run
    from .render import GLUnavailableError, parse_size, write_mp4, write_strip_png

    if not args.mp4 and not args.png:
        raise ValueError("render needs --mp4 OUT.mp4 and/or --png OUT.png")
    size = parse_size(args.size)
    try:
        check_fps(args.fps)
    except ValueError:
        raise ValueError(f"--fps must be a number in (0, 240] (got {args.fps:g})") from None
    run = load_run(args.run_dir)
    try:
        if args.png:
            out = write_strip_png(run.run_dir, args.png, args.poses, size, args.simulated)
            print(f"wrote {out} ({size[0]}x{size[1]}, {args.poses} poses)")
        if args.mp4:
            out = write_mp4(
                run.run_dir, args.mp4, args.fps, size, args.simulated, args.fixed_camera
            )
            n = frame_count(run.duration, args.fps)
            print(f"wrote {out} ({size[0]}x{size[1]}, {n} frames at {args.fps:g} fps)")
    except (GLUnavailableError, ModuleNotFoundError) as exc:
        return _no_graphics(exc)
    return 0


def plot_command(args: argparse.Namespace) -> int:
    """`stc-mj plot`: write the run folder's figures (into --out if given); returns 0. Into the
    run folder they are added as one set with its manifest, under the folder's lock (as
    `report` and `validate` do), so the folder stays verifiable and a concurrent writer is
    refused rather than mixed with."""
    from ..runs import update_run
    from .plots import plot_run

    if args.out:
        written = plot_run(args.run_dir, Path(args.out))
    else:
        run_dir = Path(args.run_dir)
        names: list[str] = []  # update_run takes the lock and refuses a damaged folder first
        update_run(run_dir, lambda tmp: names.extend(p.name for p in plot_run(run_dir, tmp)))
        written = [run_dir / n for n in names]
    for path in written:
        print(f"wrote {path}")
    return 0


def report_command(args: argparse.Namespace) -> int:
    """`stc-mj report`: write report.html into the run folder (as one set with its manifest) or
    to --out; returns 0."""
    from ..folders import output_lock
    from ..runs import atomic_write, load_run, update_run
    from .report import REPORT, report_html, write_report_into

    strip = not args.no_strip
    if args.out:
        out = Path(args.out)
        if out.suffix != ".html":
            raise ValueError(f"--out {out}: the report is an .html file")
        atomic_write(out, report_html(args.run_dir, strip=strip).encode())
    else:
        run_dir = Path(args.run_dir)
        load_run(run_dir)  # a damaged or changed folder is refused before the lock
        with output_lock(run_dir):
            sol = load_run(run_dir)  # as it is now, under the lock (as validate does)
            update_run(run_dir, lambda tmp: write_report_into(tmp, sol, strip=strip), lock=False)
        out = run_dir / REPORT
    print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB)")
    return 0


HANDLERS = {
    "view": view_command,
    "render": render_command,
    "plot": plot_command,
    "report": report_command,
}
