"""Headless rendering of a run folder: frames, an MP4 and a multiple-exposure strip PNG.

The OpenGL backend is MUJOCO_GL if set (egl, osmesa or glfw), else egl when there is no DISPLAY,
else glfw. It is chosen when a renderer is created, not when mujoco is imported: `mujoco.Renderer`
fixes its backend at `import mujoco`, which `import stc_mj` already does, so a default set by
this module would come too late for it. `Offscreen` therefore does what `mujoco.Renderer` does
(GL context, MjrContext, offscreen buffer, mjr_render, mjr_readPixels) with a context of the
chosen backend, and adds the scene extras of `scene.py`.

Images are (height, width, 3) uint8 RGB, rows top to bottom. Pixel coordinates are (column, row)
from the top-left corner. Sizes are (width, height) in pixels.

A video has ceil(duration * fps) + 1 frames at t = k / fps (the last at the end of the motion,
see `playback.frame_times`) and plays in real time. MP4 writing uses imageio-ffmpeg (H.264,
yuv420p), whose wheels ship an ffmpeg binary: `pip install 'stc_mj[media]'`.
"""

from __future__ import annotations

import copy
import io
import os
import re
from collections.abc import Generator, Sequence
from pathlib import Path

import mujoco
import numpy as np

from ..runs import atomic_write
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
)

BACKENDS = ("egl", "osmesa", "glfw")
SIZE_MIN, SIZE_MAX = 16, 4096  # pixels, each of width and height
N_POSES_MIN, N_POSES_MAX = 2, 64
DEFAULT_SIZE = (1280, 720)
_GLFW_ALIASES = ("glfw", "glx", "enable", "enabled", "on", "true", "1")
_DISABLED = ("disable", "disabled", "off", "false", "0")


class GLUnavailableError(RuntimeError):
    """No OpenGL context could be created with the chosen backend."""


def gl_backend(env: os._Environ | dict | None = None) -> str:
    """The offscreen backend: MUJOCO_GL if set, else 'egl' without DISPLAY, else 'glfw'."""
    env = os.environ if env is None else env
    value = env.get("MUJOCO_GL", "").strip().lower()
    if not value:
        return "glfw" if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY") else "egl"
    if value in _DISABLED:
        raise GLUnavailableError(f"MUJOCO_GL={value}: OpenGL rendering is turned off")
    if value in _GLFW_ALIASES:
        return "glfw"
    if value in BACKENDS:
        return value
    raise ValueError(f"MUJOCO_GL must be one of {', '.join(BACKENDS)} (got '{value}')")


def _gl_context(backend: str, width: int, height: int):
    hint = {
        "egl": "needs libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1",
        "osmesa": "needs libosmesa6",
        "glfw": "needs a display (DISPLAY, e.g. under xvfb-run)",
    }[backend]
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            import glfw
            from mujoco.glfw import GLContext

            if not glfw.init():
                raise RuntimeError("glfw.init() failed")
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # the backends raise ImportError, RuntimeError, GLError, ...
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise GLUnavailableError(
            f"cannot create an OpenGL context with MUJOCO_GL={backend} ({hint}): {first}"
        ) from exc
    return ctx


def check_size(size: Sequence[int], *, even: bool = False) -> tuple[int, int]:
    """(width, height) in pixels, each an integer in 16..4096 (and even for video)."""
    try:
        w, h = (int(x) for x in size)
        ok = all(float(x) == int(x) for x in size)
    except (TypeError, ValueError):
        ok = False
    if not ok or not (SIZE_MIN <= w <= SIZE_MAX and SIZE_MIN <= h <= SIZE_MAX):
        raise ValueError(
            f"size must be WIDTHxHEIGHT in pixels, each an integer in {SIZE_MIN}..{SIZE_MAX} "
            f"(got {size!r})"
        )
    if even and (w % 2 or h % 2):
        raise ValueError(f"size for an MP4 must have an even width and height (got {w}x{h})")
    return w, h


def parse_size(text: str) -> tuple[int, int]:
    """'1280x720' -> (1280, 720); ValueError naming --size and the accepted range otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise ValueError(
            f"--size must be WIDTHxHEIGHT in pixels, each an integer in {SIZE_MIN}..{SIZE_MAX} "
            f"(got '{text}')"
        )
    try:
        return check_size((int(m[1]), int(m[2])))
    except ValueError:
        raise ValueError(
            f"--size must be WIDTHxHEIGHT in pixels, each an integer in {SIZE_MIN}..{SIZE_MAX} "
            f"(got '{text}')"
        ) from None


class Offscreen:
    """An offscreen OpenGL renderer for one model; close it (or use `with`).

    Raises the model's offscreen buffer (vis.global_.offwidth/offheight) to at least size.
    `scene` is refilled by `update` (the model's geoms at an MjData); extras may be appended
    to it before `render`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        size: Sequence[int] = DEFAULT_SIZE,
        *,
        max_geom: int = 4000,
        backend: str | None = None,
    ) -> None:
        self.width, self.height = check_size(size)
        self.model = model
        self._ctx = None
        self._con = None
        g = model.vis.global_
        g.offwidth, g.offheight = max(g.offwidth, self.width), max(g.offheight, self.height)
        self.backend = backend or gl_backend()
        self._ctx = _gl_context(self.backend, self.width, self.height)
        try:
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        except Exception as exc:
            self.close()
            raise GLUnavailableError(
                f"MUJOCO_GL={self.backend}: the OpenGL context is unusable: {exc}"
            ) from exc
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()
        self.camera = mujoco.MjvCamera()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), np.uint8)

    @property
    def aspect(self) -> float:
        """Width / height of the image."""
        return self.width / self.height

    def update(self, data: mujoco.MjData, camera: CameraView | None = None) -> None:
        """Fill the scene with the model's geoms at data (its kinematics must be current)."""
        if camera is not None:
            camera.apply(self.camera)
        mujoco.mjv_updateScene(
            self.model,
            data,
            self.option,
            self.perturb,
            self.camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            self.scene,
        )

    def add_pose(self, data: mujoco.MjData, alpha: float = 1.0) -> None:
        """Append the moving geoms at data (another pose) to the scene, with opacity alpha."""
        first = self.scene.ngeom
        mujoco.mjv_addGeoms(
            self.model,
            data,
            self.option,
            self.perturb,
            mujoco.mjtCatBit.mjCAT_DYNAMIC,
            self.scene,
        )
        for i in range(first, self.scene.ngeom):
            self.scene.geoms[i].rgba[3] *= alpha

    def render(self, texts: Sequence[tuple[int, str, str]] = ()) -> np.ndarray:
        """The scene as an image; texts are (mjtGridPos, left column, right column) overlays."""
        assert self._ctx is not None, "render on a closed Offscreen"
        self._ctx.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._con)
        for grid, left, right in texts:
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL, grid, self._rect, left, right, self._con
            )
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        return np.flipud(self._rgb).copy()

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (column, row) of world points (..., 3) under the scene's current camera.

        Mono rendering uses the average of the scene's two eye cameras (mjr_render does too).
        """
        cam = mujoco.mjv_averageCamera(self.scene.camera[0], self.scene.camera[1])
        fwd, up = np.array(cam.forward, float), np.array(cam.up, float)
        right = np.cross(fwd, up)
        r = np.asarray(points, float) - np.array(cam.pos, float)
        depth = r @ fwd
        x, y = cam.frustum_near * (r @ right) / depth, cam.frustum_near * (r @ up) / depth
        top, bottom = cam.frustum_top, cam.frustum_bottom
        half = cam.frustum_width or 0.5 * self.aspect * (top - bottom)
        left = cam.frustum_center - half
        col = (x - left) / (2 * half) * self.width
        row = (top - y) / (top - bottom) * self.height
        return np.stack([col, row], axis=-1)

    def close(self) -> None:
        """Free the MjrContext, then the GL context (idempotent)."""
        if self._con is not None and self._ctx is not None:
            self._ctx.make_current()
            self._con.free()
        self._con = None
        if self._ctx is not None:
            self._ctx.free()
        self._ctx = None

    def __enter__(self) -> Offscreen:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- frames


def _prepare(run_dir, simulated):
    run = load_run(run_dir)
    if simulated and run.replay is None:
        raise FileNotFoundError(
            f"{run.run_dir} has no replay.npz for --simulated; run `stc-mj validate {run_dir}`"
        )
    model = copy.copy(run.solution.model.mj)
    return run, model


def _texts(run: Run, model, t: float, ctrl: np.ndarray, *, simulated: bool, held: bool) -> list:
    names, unit = control_labels(model)
    left, right = status_text(t, ctrl, names, held=held, unit=unit)
    legend = legend_text(
        simulated=simulated,
        has_replay=run.replay is not None,
        body=body_word(model),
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
) -> Generator[np.ndarray, None, None]:
    """Frames (height, width, 3) uint8 of the run at `playback.frame_times(duration, fps)`.

    The main lamp is the plan (or with simulated=True the MuJoCo replay); the ghost is the
    other path, and both base-point traces are drawn. camera: default `scene.run_camera`.
    Arguments are checked at once; the GL context lives while the iterator runs.
    """
    size = check_size(size)
    run, model = _prepare(run_dir, simulated)
    times = frame_times(run.duration, fps)
    return _frames(run, model, times, size, simulated, camera, text)


def _frames(run, model, times, size, simulated, camera, text) -> Generator[np.ndarray, None, None]:
    poses = poses_at(run, times, simulated=simulated)
    overlay = make_overlay(run, model, simulated=simulated)
    data, ghost = mujoco.MjData(model), Ghost(model)
    with Offscreen(model, size) as off:
        view = camera or run_camera(run, model, off.aspect, simulated=simulated)
        for k, t in enumerate(poses.t):
            _set_pose(model, data, poses.main[k], poses.ctrl[k], t)
            off.update(data, view)
            draw_overlay(off.scene, overlay, None)
            if poses.ghost is not None:
                ghost.draw(off.scene, poses.ghost[k], overlay.ghost_rgba)
            texts = ()
            if text:
                texts = _texts(
                    run, model, t, poses.ctrl[k], simulated=simulated, held=poses.held[k]
                )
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
) -> Path:
    """Write the run as an H.264 MP4 (see module docstring for the frame count); returns out.

    The file is written under a temporary name beside out and renamed when complete.
    """
    size = check_size(size, even=True)
    out = _check_output(out, ".mp4")
    frames = render_frames(run_dir, fps, size, simulated)  # checks the rest before any work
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
    run_dir: str | Path,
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
    times = np.linspace(0.0, run.duration, n_poses)
    poses = poses_at(run, times, simulated=simulated)
    overlay = make_overlay(run, model, simulated=simulated)
    data = mujoco.MjData(model)
    with Offscreen(model, size, max_geom=4000 + 10 * n_poses) as off:
        view = run_camera(run, model, off.aspect, simulated=simulated)
        _set_pose(model, data, poses.main[-1], poses.ctrl[-1], times[-1])
        off.update(data, view)
        for k in range(n_poses - 1):
            _set_pose(model, data, poses.main[k], poses.ctrl[k], times[k])
            off.add_pose(data, alpha=0.35 + 0.65 * k / (n_poses - 1))
        draw_overlay(off.scene, overlay, None)
        legend = legend_text(
            simulated=simulated,
            has_replay=run.replay is not None,
            ghost=False,
            body=body_word(model),
        )
        label = f"{n_poses} poses, t = 0 .. {run.duration:g} s every {times[1]:.3g} s"
        grid = int(mujoco.mjtGridPos.mjGRID_BOTTOMLEFT)
        return off.render([(grid, f"{label}\n{legend}", "")])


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
