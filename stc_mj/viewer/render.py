"""Headless rendering of a run folder: frames, an MP4 and a multiple-exposure strip PNG.

The frames come from `offscreen.Offscreen` (re-exported here with its OpenGL backend choice,
`gl_backend`, `GLUnavailableError` and the size checks), with the scene extras of `scene.py`.

Images are (height, width, 3) uint8 RGB, rows top to bottom. Sizes are (width, height) in pixels.

A video has ceil(duration * fps) + 1 frames at t = k / fps (the last at the end of the motion,
see `playback.frame_times`) and plays in real time. MP4 writing uses imageio-ffmpeg (H.264,
yuv420p), whose wheels ship an ffmpeg binary: `pip install 'stc_mj[media]'`.
"""

from __future__ import annotations

import copy
import io
import os
from collections.abc import Generator, Sequence
from pathlib import Path

import mujoco
import numpy as np

from ..phases import phase_at
from ..runs import atomic_write
from .forces import contact_arrows
from .offscreen import (
    BACKENDS,
    DEFAULT_SIZE,
    SIZE_MAX,
    SIZE_MIN,
    GLUnavailableError,
    Offscreen,
    check_size,
    gl_backend,
    parse_size,
)
from .playback import Run, frame_times, load_run, poses_at
from .scene import (
    CameraView,
    Ghost,
    body_word,
    control_labels,
    draw_overlay,
    legend_text,
    make_overlay,
    run_camera,
    status_text,
    tracking_camera,
)

MIN_LINK_PX = 3.0  # every capsule, cylinder and sphere is drawn at least this many pixels wide

__all__ = [  # with offscreen.py's names, re-exported: render.Offscreen etc. as before the split
    "BACKENDS",
    "DEFAULT_SIZE",
    "N_POSES_MAX",
    "N_POSES_MIN",
    "SIZE_MAX",
    "SIZE_MIN",
    "GLUnavailableError",
    "Offscreen",
    "check_size",
    "gl_backend",
    "mp4_info",
    "parse_size",
    "strip_times",
    "render_frames",
    "strip_image",
    "write_mp4",
    "write_strip_png",
]
N_POSES_MIN, N_POSES_MAX = 2, 64


# ----------------------------------------------------------------------------- frames


def _prepare(run_dir, simulated):
    run = run_dir if isinstance(run_dir, Run) else load_run(run_dir)
    if simulated and run.replay is None:
        raise FileNotFoundError(
            f"{run.run_dir} has no replay.npz for --simulated; run `stc-mj validate {run_dir}`"
        )
    model = copy.copy(run.solution.model.mj)
    return run, model


def _texts(run: Run, model, t: float, ctrl: np.ndarray, *, simulated: bool, held: bool) -> list:
    names, unit = control_labels(model)
    phase = phase_at(run.solution.phases, t)
    left, right = status_text(t, ctrl, names, held=held, unit=unit, phase=phase)
    legend = legend_text(
        simulated=simulated,
        has_replay=run.replay is not None,
        body=body_word(model),
        forces=run.solution.problem.contact is not None,
        verdict=run.verdict,
    )
    return [
        (int(mujoco.mjtGridPos.mjGRID_TOPLEFT), left, right),
        (int(mujoco.mjtGridPos.mjGRID_BOTTOMLEFT), legend, ""),
    ]


def render_frames(
    run_dir: str | Path,
    fps: float = 60,
    size: Sequence[int] = DEFAULT_SIZE,
    simulated: bool = False,
    *,
    camera: CameraView | None = None,
    text: bool = True,
    fixed_camera: bool = False,
) -> Generator[np.ndarray, None, None]:
    """Frames (height, width, 3) uint8 of the run at `playback.frame_times(duration, fps)`.

    The main lamp is the plan (or with simulated=True the MuJoCo replay); the ghost is the
    other path, and both base-point traces are drawn. camera: by default
    `scene.tracking_camera` (it follows the figure at one distance), with fixed_camera
    `scene.run_camera` (the whole motion in view).
    Arguments are checked at once; the GL context lives while the iterator runs.
    """
    size = check_size(size)
    run, model = _prepare(run_dir, simulated)
    times = frame_times(run.duration, fps)
    return _frames(run, model, times, size, simulated, camera, text, fixed_camera)


def _frames(
    run, model, times, size, simulated, camera, text, fixed_camera=False
) -> Generator[np.ndarray, None, None]:
    poses = poses_at(run, times, simulated=simulated)
    overlay = make_overlay(run, model, simulated=simulated)
    arrows = contact_arrows(run, model)
    data, ghost = mujoco.MjData(model), Ghost(model)
    with Offscreen(model, size) as off:
        choose = run_camera if fixed_camera else tracking_camera
        view = camera or choose(run, model, off.aspect, simulated=simulated)
        for k, t in enumerate(poses.t):
            _set_pose(model, data, poses.main[k], poses.ctrl[k], t)
            off.update(data, view)
            draw_overlay(off.scene, overlay, None)
            if poses.ghost is not None:
                ghost.draw(off.scene, poses.ghost[k], overlay.ghost_rgba)
            if arrows is not None:
                arrows.draw(off.scene, data, t)
            texts = ()
            if text:
                texts = _texts(
                    run, model, t, poses.ctrl[k], simulated=simulated, held=poses.held[k]
                )
            off.thicken(MIN_LINK_PX)
            yield off.render(texts)


def _set_pose(model, data, qpos, ctrl, t) -> None:
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    data.ctrl[:] = ctrl
    data.time = t
    mujoco.mj_forward(model, data)


def _check_output(out: str | Path, suffix: str) -> Path:
    out = Path(out)
    if out.suffix.lower() != suffix:
        raise ValueError(f"output file must end in {suffix} (got {out})")
    if out.is_dir():
        raise ValueError(f"output path {out} is a folder; give a {suffix} file name")
    return out


def _temporary_beside(out: Path) -> Path:
    """A hidden name next to out, to be renamed over it when complete (default permissions)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    return out.with_name(f".{out.stem}.incomplete-{os.getpid()}{out.suffix}")


def write_mp4(
    run_dir: str | Path,
    out: str | Path,
    fps: float = 60,
    size: Sequence[int] = DEFAULT_SIZE,
    simulated: bool = False,
    fixed_camera: bool = False,
) -> Path:
    """Write the run as an H.264 MP4 (see module docstring for the frame count); returns out.
    The camera follows the figure (fixed_camera: the whole motion from one place).

    The file is written under a temporary name beside out and renamed when complete.
    """
    size = check_size(size, even=True)
    out = _check_output(out, ".mp4")
    # render_frames checks the rest before any work
    frames = render_frames(run_dir, fps, size, simulated, fixed_camera=fixed_camera)
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ModuleNotFoundError(
            "writing MP4 needs imageio-ffmpeg: pip install 'stc_mj[media]'"
        ) from None
    tmp = _temporary_beside(out)
    writer = imageio_ffmpeg.write_frames(
        str(tmp), size, fps=float(fps), codec="libx264", macro_block_size=2,  # pyright: ignore[reportArgumentType]  # stub says int; ffmpeg takes a float rate
        ffmpeg_log_level="error", output_params=["-movflags", "+faststart"],
    )  # fmt: skip
    try:
        writer.send(None)  # starts ffmpeg
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
        writer.close()
        os.replace(tmp, out)
    except BaseException:
        frames.close()
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    return out


def strip_image(
    run_dir: str | Path | Run,
    n_poses: int = 8,
    size: Sequence[int] = DEFAULT_SIZE,
    simulated: bool = False,
) -> np.ndarray:
    """One image of n_poses poses evenly spaced in time (first and last included), superimposed.

    Earlier poses are drawn more transparent; the base-point traces of plan and replay are
    drawn over the whole motion.
    """
    if not (isinstance(n_poses, int) and N_POSES_MIN <= n_poses <= N_POSES_MAX):
        raise ValueError(
            f"n_poses must be an integer in {N_POSES_MIN}..{N_POSES_MAX} (got {n_poses})"
        )
    size = check_size(size)
    run, model = _prepare(run_dir, simulated)
    times = strip_times(run, n_poses)
    poses = poses_at(run, times, simulated=simulated)
    overlay = make_overlay(run, model, simulated=simulated)
    data = mujoco.MjData(model)
    count = len(times)
    with Offscreen(model, size, max_geom=4000 + 10 * count) as off:
        view = run_camera(run, model, off.aspect, simulated=simulated)
        _set_pose(model, data, poses.main[-1], poses.ctrl[-1], times[-1])
        off.update(data, view)
        for k in range(count - 1):
            _set_pose(model, data, poses.main[k], poses.ctrl[k], times[k])
            off.add_pose(data, alpha=0.35 + 0.65 * k / (count - 1))
        draw_overlay(off.scene, overlay, None)
        legend = legend_text(
            simulated=simulated,
            has_replay=run.replay is not None,
            ghost=False,
            body=body_word(model),
            verdict=run.verdict,
        )
        keys = keyframe_times(run)
        every = run.duration / (n_poses - 1)
        label = f"{n_poses} poses, t = 0 .. {run.duration:g} s every {every:.3g} s"
        if keys.size:
            label += " + keyframes at t = " + ", ".join(f"{t:g}" for t in keys) + " s"
        grid = int(mujoco.mjtGridPos.mjGRID_BOTTOMLEFT)
        off.thicken(MIN_LINK_PX)
        return off.render([(grid, f"{label}\n{legend}", "")])


def keyframe_times(run: Run) -> np.ndarray:
    """The pose keyframes' times, s, sorted, each once."""
    return np.unique(np.round([k.t for k in run.solution.problem.keyframes if k.order == 0], 9))


def strip_times(run: Run, n_poses: int) -> np.ndarray:
    """The strip's pose times, s: n_poses evenly spaced (first and last included) and every
    pose keyframe's time, sorted."""
    return np.union1d(np.linspace(0.0, run.duration, n_poses), keyframe_times(run))


def write_strip_png(
    run_dir: str | Path,
    out: str | Path,
    n_poses: int = 8,
    size: Sequence[int] = DEFAULT_SIZE,
    simulated: bool = False,
) -> Path:
    """Write `strip_image` as a PNG (atomically); returns out."""
    from PIL import Image  # Pillow: a dependency of matplotlib

    out = _check_output(out, ".png")
    image = strip_image(run_dir, n_poses, size, simulated)
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, buf.getvalue())
    return out


def mp4_info(path: str | Path) -> tuple[int, tuple[int, int], float]:
    """(frame count, (width, height), fps) of a video, decoded with imageio-ffmpeg."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    count = sum(1 for _ in reader)
    return count, tuple(meta["size"]), float(meta["fps"])
