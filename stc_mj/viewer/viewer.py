"""Interactive playback of a run folder in MuJoCo's passive viewer (needs a display).

The main lamp is the plan (or with simulated=True the MuJoCo replay); the ghost and the two
base-point traces are drawn into the viewer's `user_scn` with `scene.py`. Playback runs in real
time (trajectory seconds = wall seconds x speed) with the keys of `playback.KEYMAP`; the
overlay shows t (s), k1, k2 (N.m/rad), the speed and whether it loops.

mujoco.viewer's own shortcuts still act on the same keys where they overlap (space pauses its
physics, which the passive viewer does not run; 'L' toggles its "additive" rendering flag,
which this loop turns straight back off). The viewer's side panels start hidden: Tab and
Shift+Tab show them. Under no display, run it with
`xvfb-run -a -s "-screen 0 1024x768x24" stc-mj view RUN_DIR`.
"""

from __future__ import annotations

import copy
import os
import queue
import sys
import threading
import time
from pathlib import Path

import mujoco

from ..phases import phase_at
from .forces import contact_arrows
from .playback import (
    KEY_L,
    PlaybackState,
    Run,
    advance,
    handle_key,
    keymap_text,
    load_run,
    poses_at,
)
from .render import GLUnavailableError
from .scene import (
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

FRAME_SECONDS = 1.0 / 60.0  # wall-clock period of the loop


def view(
    run_dir: str | Path,
    simulated: bool = False,
    *,
    max_seconds: float | None = None,
    state: PlaybackState | None = None,
    fixed_camera: bool = False,
) -> PlaybackState:
    """Open the viewer on a run folder and play it until the window closes.

    The camera follows the figure (`scene.tracking_camera`; fixed_camera: one camera framing
    the whole motion); the mouse moves it as usual.
    max_seconds: close it after that many wall-clock seconds (for tests and scripts).
    state: the initial playback state (default: playing from t = 0, looping, speed 1).
    Returns the last playback state.
    """
    if max_seconds is not None and not max_seconds > 0:
        raise ValueError(f"max_seconds must be > 0 s (got {max_seconds})")
    run = load_run(run_dir)
    _check_viewable(run, run_dir, simulated)
    import mujoco.viewer as mj_viewer  # needs glfw and a display: imported only here

    model = copy.copy(run.solution.model.mj)
    frame = _Frame(run, model, simulated)
    state = state or PlaybackState()
    keys: queue.SimpleQueue[int] = queue.SimpleQueue()  # filled on the viewer's thread
    print(
        f"{run.solution.problem.name}: {run.duration:g} s of motion; "
        + frame.legend.replace("\n", "; ")
    )
    print("keys:\n" + keymap_text())
    before = set(threading.enumerate())
    try:
        with mj_viewer.launch_passive(
            model, frame.data, key_callback=keys.put, show_left_ui=False, show_right_ui=False
        ) as handle:
            with handle.lock():
                aspect = _aspect(handle)
                choose = run_camera if fixed_camera else tracking_camera
                choose(run, model, aspect, simulated=simulated).apply(handle.cam)
            state = _play(handle, keys, frame, state, max_seconds)
    finally:
        # Wait for the viewer's render thread to finish closing, an error's way out included:
        # leaving it to die at interpreter exit crashed mujoco 4.0.1 (segmentation fault)
        # under Xvfb (seen after an error inside the viewer: the one-line message, then the
        # crash, exit 139).
        for thread in set(threading.enumerate()) - before:
            thread.join(timeout=5.0)
    return state


def _check_viewable(run: Run, run_dir: str | Path, simulated: bool) -> None:
    """Refuse --simulated without a replay, and a Linux session without a display."""
    if simulated and run.replay is None:
        raise FileNotFoundError(
            f"{run.run_dir} has no replay.npz for --simulated; run `stc-mj validate {run_dir}`"
        )
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):  # without one, mujoco.viewer ends the process from C ("could not initialize GLFW")
        raise GLUnavailableError(
            "the interactive viewer needs a display and DISPLAY is not set; run it under "
            "xvfb-run -a -s '-screen 0 1024x768x24', or use `stc-mj render` for video"
        )


class _Frame:
    """What one frame of the viewer shows: the lamp posed at t, the ghost and traces in
    user_scn, and the overlay texts."""

    def __init__(self, run: Run, model: mujoco.MjModel, simulated: bool) -> None:
        self.run, self.model, self.simulated = run, model, simulated
        self.data, self.ghost = mujoco.MjData(model), Ghost(model)
        self.names, self.unit = control_labels(model)
        self.overlay = make_overlay(run, model, simulated=simulated)
        self.arrows = contact_arrows(run, model)
        self.legend = legend_text(
            simulated=simulated,
            has_replay=run.replay is not None,
            body=body_word(model),
            forces=self.arrows is not None,
            verdict=run.verdict,
        )

    def show(self, scn, state: PlaybackState) -> list:
        """Pose the lamp at state.t, refill scn (under the viewer's lock); the overlay texts."""
        t = state.t
        p = poses_at(self.run, t, simulated=self.simulated)
        data = self.data
        data.qpos[:] = p.main[0]
        data.qvel[:] = 0.0
        data.ctrl[:] = p.ctrl[0]
        data.time = t
        mujoco.mj_forward(self.model, data)
        scn.ngeom = 0
        draw_overlay(scn, self.overlay, None)
        if p.ghost is not None:
            self.ghost.draw(scn, p.ghost[0], self.overlay.ghost_rgba)
        if self.arrows is not None:
            self.arrows.draw(scn, data, t)
        phase = phase_at(self.run.solution.phases, t)
        left, right = status_text(
            t, p.ctrl[0], self.names, held=bool(p.held[0]), unit=self.unit, phase=phase
        )
        labels = [left, "speed", "loop"]
        values = [right, f"{state.speed:g}x", "on" if state.loop else "off"]
        if not state.playing:
            values[-1] += "  (paused)"
        return [
            (None, mujoco.mjtGridPos.mjGRID_TOPLEFT, "\n".join(labels), "\n".join(values)),
            (None, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, self.legend, ""),
        ]


def _play(
    handle,
    keys: queue.SimpleQueue[int],
    frame: _Frame,
    state: PlaybackState,
    max_seconds: float | None,
) -> PlaybackState:
    """The real-time loop: keys, then time, then the frame, until the window closes or
    max_seconds of wall-clock time have passed; returns the last playback state."""
    duration = frame.run.duration
    start = last = time.perf_counter()
    while handle.is_running():
        now = time.perf_counter()
        if max_seconds is not None and now - start >= max_seconds:
            break
        loop_toggled = False
        while not keys.empty():
            key = keys.get()
            loop_toggled |= key == KEY_L
            state = handle_key(state, key, duration)
        state = advance(state, now - last, duration)
        last = now
        with handle.lock():
            scn = handle.user_scn
            assert scn is not None  # launch_passive always makes user_scn
            texts = frame.show(scn, state)
            if loop_toggled:
                scn.flags[mujoco.mjtRndFlag.mjRND_ADDITIVE] = 0
        handle.set_texts(texts)
        handle.sync()
        time.sleep(max(0.0, FRAME_SECONDS - (time.perf_counter() - now)))
    return state


def _aspect(handle) -> float:
    vp = handle.viewport
    if vp is not None and vp.height > 0:
        return vp.width / vp.height
    return 4 / 3
