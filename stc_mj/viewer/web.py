"""`stc-mj view --web RUN`: a run played in MuJoCo Studio's web viewer (shipped with mujoco).

Studio's web viewer serves the model over HTTP and renders it in the browser; its simulation
side is driven here: instead of stepping physics, every sync sets the pose the run has at the
wall-clock time (looping over the motion, 60 poses a second), the plan by default, MuJoCo's
replay with `simulated`. Poses come from `playback.poses_at`, the function the desktop viewer
and the renders use, so the browser shows the motion that was validated. As in the desktop
viewer, the other motion (the replay beside the plan, or the plan beside the replay) is a ghost:
a second copy of the model attached to the first (`ghost_model`), translucent, in the replay's
magenta or the plan's green, colliding with nothing; its joints follow the first copy's in
qpos. The viewer accepts connections from this machine only unless `public`.
"""

from __future__ import annotations

import copy
import socket
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco.studio import launch_web, messages, plugin, viewer_protocol

from .colours import PLAN_RGBA, REPLAY_RGBA
from .playback import held_finite, load_run, poses_at
from .scene import CameraView, Style, run_camera, tracking_camera

POSE_RATE = 60.0  # poses per second of wall time


class RunCamera(plugin.ViewerPlugin):
    """A Studio viewer plugin that puts the browser's camera at `view` (scene.tracking_camera or
    run_camera) whenever the model is loaded."""

    def __init__(self, view: CameraView):
        self.view = view

    @messages.handler
    def on_model(self, event: messages.PostModelEvent) -> None:
        """Set the camera (after the viewer has loaded the model)."""
        self.view.apply(self.viewer.camera)


GHOST_PREFIX = "ghost/"


def ghost_model(xml: str, rgba: tuple[float, ...]) -> mujoco.MjModel | None:
    """The model of xml with a second copy of its moving bodies attached (names prefixed
    GHOST_PREFIX; geoms coloured rgba at the ghost's translucency, colliding with nothing; the
    world's own geoms, lights and keyframes not copied). qpos of the result is the model's qpos
    followed by the ghost's. None when the model has no MJCF text or MuJoCo cannot attach it."""
    if not xml:
        return None
    try:
        parent, child = mujoco.MjSpec.from_string(xml), mujoco.MjSpec.from_string(xml)
        for item in [*child.worldbody.geoms, *child.worldbody.lights, *child.keys]:
            child.delete(item)
        for g in child.geoms:
            g.rgba = [*rgba[:3], Style().ghost_alpha]
            g.contype, g.conaffinity = 0, 0
        parent.attach(child, prefix=GHOST_PREFIX, frame=parent.worldbody.add_frame())
        return parent.compile()
    except Exception:  # noqa: BLE001 - no ghost is better than no viewer
        return None


def free_port() -> int:
    """A TCP port free on this machine now (the system's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def serve(
    run_dir: str | Path,
    *,
    port: int = 0,
    simulated: bool = False,
    max_seconds: float | None = None,
    public: bool = False,
    fixed_camera: bool = False,
) -> None:
    """Serve the run at http://localhost:PORT/ until the browser side closes, Ctrl-C, or
    max_seconds of wall time (s). port 0: a free one. Prints the address. The browser's camera
    starts as the desktop viewer's: following the figure, or (fixed_camera) framing the whole
    motion."""
    if not 0 <= port <= 65535:
        raise ValueError(f"--port must be in 0..65535 (got {port})")
    if max_seconds is not None and not max_seconds > 0:
        raise ValueError(f"--max-seconds must be > 0 (got {max_seconds:g})")
    run = load_run(run_dir)
    n = max(2, int(np.ceil(run.duration * POSE_RATE)) + 1)
    times = np.linspace(0.0, run.duration, n)
    poses = poses_at(run, times, simulated=simulated)
    qpos = poses.main
    model = copy.copy(run.solution.model.written)
    shown = model
    if poses.ghost is not None:
        rgba = PLAN_RGBA if simulated else REPLAY_RGBA
        combined = ghost_model(run.solution.model.xml, rgba)
        if combined is not None and combined.nq == 2 * model.nq:
            shown, qpos = combined, np.hstack([qpos, held_finite(poses.ghost, qpos[0])[0]])
    data = mujoco.MjData(shown)
    aspect = 4.0 / 3.0  # the browser's window is not known here
    if fixed_camera:
        view = run_camera(run, model, aspect, simulated=simulated)
    else:
        view = tracking_camera(run, model, aspect, simulated=simulated)
    port = port or free_port()
    config = viewer_protocol.ViewerConfig(
        title=f"stc_mj: {run.solution.problem.name}",
        gfx="web",
        http_port=port,
        private=not public,
    )
    what = "MuJoCo's replay" if simulated else "the plan"
    if shown is not model:
        what += ", with " + ("the plan as a green" if simulated else "MuJoCo's replay as a magenta")
        what += " ghost"
    print(f"{run.run_dir}: {what}, in MuJoCo Studio's web viewer", flush=True)
    try:
        _play(config, view, shown, data, qpos, times, max_seconds)
    except KeyboardInterrupt:  # Ctrl-C is how a server is stopped: not an error
        print("stopped", flush=True)


def _play(config, view, model, data, qpos, times, max_seconds) -> None:
    """Set the pose of the wall-clock time (looping) at every sync until the viewer closes."""
    n, duration = len(times), float(times[-1])
    start = time.monotonic()
    with launch_web.launch(config, plugins=[RunCamera(view)]) as handle:
        handle.set_model(model, data=data)
        handle.sync()  # the model is with the viewer before the address is given
        print(f"serving at http://localhost:{config.http_port}/ (Ctrl-C stops)", flush=True)
        while handle.is_running():
            elapsed = time.monotonic() - start
            if max_seconds is not None and elapsed > max_seconds:
                break
            k = int(round((elapsed % duration) / duration * (n - 1)))
            data.qpos[:] = qpos[k]
            data.time = times[k]
            mujoco.mj_kinematics(model, data)
            handle.sync()
            time.sleep(1.0 / POSE_RATE)
