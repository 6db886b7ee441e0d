"""An offscreen OpenGL renderer of a MuJoCo model, on the backend MUJOCO_GL chooses.

The OpenGL backend is MUJOCO_GL if set (egl, osmesa or glfw), else egl when there is no DISPLAY,
else glfw. It is chosen when a renderer is created, not when mujoco is imported: `mujoco.Renderer`
fixes its backend at `import mujoco`, which `import stc_mj` already does, so a default set by
this module would come too late for it. `Offscreen` therefore does what `mujoco.Renderer` does
(GL context, MjrContext, offscreen buffer, mjr_render, mjr_readPixels) with a context of the
chosen backend; `render.py` adds the scene extras of `scene.py`.

Images are (height, width, 3) uint8 RGB, rows top to bottom. Pixel coordinates are (column, row)
from the top-left corner. Sizes are (width, height) in pixels.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

import mujoco
import numpy as np

from .scene import CameraView

BACKENDS = ("egl", "osmesa", "glfw")
SIZE_MIN, SIZE_MAX = 16, 4096  # pixels, each of width and height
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

    def thicken(self, min_px: float) -> int:
        """Draw every capsule, cylinder and sphere of the scene at least min_px pixels across
        (its radius raised where the camera sees it thinner; a lamp's 1 cm link 2 is 0.5-1 px
        in a 1280x720 frame that holds a whole 4 m jump). The geoms' positions and lengths are
        kept. Call after the scene is filled, before render; returns how many were raised."""
        cam = mujoco.mjv_averageCamera(self.scene.camera[0], self.scene.camera[1])
        fwd, pos = np.array(cam.forward, float), np.array(cam.pos, float)
        # pixels per metre at unit depth: the frustum spans (top - bottom) at depth `near`
        per_m = self.height * cam.frustum_near / (cam.frustum_top - cam.frustum_bottom)
        round_types = {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
        sphere = int(mujoco.mjtGeom.mjGEOM_SPHERE)
        raised = 0
        for i in range(self.scene.ngeom):
            g = self.scene.geoms[i]
            if g.type not in round_types and g.type != sphere:
                continue
            depth = float((np.array(g.pos, float) - pos) @ fwd)
            if depth <= 0:
                continue
            r = 0.5 * min_px * depth / per_m  # the radius that shows min_px across
            if g.size[0] < r:
                g.size[0] = g.size[1] = r
                if g.type == sphere:
                    g.size[2] = r
                raised += 1
        return raised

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

    def segments(self) -> np.ndarray:
        """(height, width) int: the index into scene.geoms of the geom seen at every pixel
        (-1: none), by MuJoCo's segmentation rendering (mjRND_SEGMENT, mjRND_IDCOLOR)."""
        assert self._ctx is not None, "render on a closed Offscreen"
        flags = self.scene.flags
        seg, idc = mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR
        before = (flags[seg], flags[idc])
        flags[seg], flags[idc] = 1, 1
        try:
            self._ctx.make_current()
            mujoco.mjr_render(self._rect, self.scene, self._con)
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        finally:
            flags[seg], flags[idc] = before
        rgb = np.flipud(self._rgb).astype(np.int64)
        ids = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16) - 1  # segid + 1 per pixel
        by_segid = np.full(self.scene.ngeom + 1, -1, np.int64)
        for i in range(self.scene.ngeom):
            sid = int(self.scene.geoms[i].segid)
            if 0 <= sid <= self.scene.ngeom:
                by_segid[sid] = i
        out = np.full(ids.shape, -1, np.int64)
        ok = (ids >= 0) & (ids <= self.scene.ngeom)
        out[ok] = by_segid[ids[ok]]
        return out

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
