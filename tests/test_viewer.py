"""Playback, rendering and the viewer's key handling, on a real solve and real offscreen OpenGL.

The renderer picks its OpenGL backend when a context is created (see stc_mj.viewer.render), so
setting MUJOCO_GL here works even though conftest.py has already imported mujoco. Rendering
tests are skipped, with the reason, only if no context can be created.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import sys  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from conftest import slow_after  # noqa: E402
from PIL import Image  # noqa: E402

from stc_mj import example_problem, load_model, load_run, save_run, solve  # noqa: E402
from stc_mj.problem import Keyframe  # noqa: E402
from stc_mj.transcription import get_transcription  # noqa: E402
from stc_mj.validation import validate, write_validation  # noqa: E402
from stc_mj.viewer import commands, playback, plots, render, scene  # noqa: E402
from stc_mj.viewer.playback import (  # noqa: E402
    FRAME_STEP,
    KEY_DOWN,
    KEY_END,
    KEY_EQUAL,
    KEY_HOME,
    KEY_KP_ADD,
    KEY_KP_SUBTRACT,
    KEY_L,
    KEY_LEFT,
    KEY_MINUS,
    KEY_RIGHT,
    KEY_SPACE,
    KEY_UP,
    PlaybackState,
    advance,
    handle_key,
)

SMALL = (320, 240)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A validated run folder: MPA1a, Hermite-Simpson, 8 partitions, 2 s of motion."""
    d = tmp_path_factory.mktemp("viewer") / "MPA1a"
    sol = solve(example_problem("MPA1a", backend="symbolic"))
    save_run(sol, d)
    write_validation(validate(sol), d, plots=False)
    return d


@pytest.fixture(scope="module")
def plan_only_dir(run_dir, tmp_path_factory):
    """The same run without its validation (no replay.npz)."""
    d = tmp_path_factory.mktemp("viewer") / "plan-only"
    save_run(load_run(run_dir), d)
    return d


@pytest.fixture(scope="module")
def gl():
    try:
        render.Offscreen(load_model().mj, SMALL).close()
    except render.GLUnavailableError as exc:
        pytest.skip(f"no OpenGL backend can create a context here: {exc}")


# ----------------------------------------------------------------------------- time -> pose


@pytest.mark.parametrize("transcription", ["hermite_simpson", "trapezoidal", "thesis_fd"])
def test_pose_at_nodes_is_the_stored_node_value_and_between_it_is_the_interpolant(
    run_dir, transcription
):
    if transcription == "hermite_simpson":
        sol = load_run(run_dir)
    else:
        sol = solve(example_problem("MPA1a", backend="symbolic", transcription=transcription))
    traj, p = sol.trajectory, sol.problem
    nodes = traj.is_node
    q, u = playback.planned_pose(sol, traj.t[nodes])
    assert np.array_equal(q, traj.qpos[nodes]) and np.array_equal(u, traj.ctrl[nodes])
    q_end, u_end = playback.planned_pose(sol, p.duration)  # float in, (nq,), (nu,) out
    assert q_end.shape == (5,) and np.array_equal(q_end, traj.qpos[-1])

    tr = get_transcription(sol.options.transcription)
    layout = tr.layout(p.duration, sol.options.partitions)
    h = layout.h
    times = np.sort(np.random.default_rng(0).uniform(0, p.duration, 50))
    times = np.concatenate([times, np.arange(sol.options.partitions) * h + 0.37 * h])
    q, u = playback.planned_pose(sol, times)
    for k, t in enumerate(times):  # the per-time interpolant: a separate code path
        qi, _, ui = tr.interpolate(layout, traj.points(), float(t))
        np.testing.assert_allclose(q[k], qi, rtol=0, atol=1e-12)
        np.testing.assert_allclose(u[k], ui, rtol=0, atol=1e-12)


def test_simulated_pose_is_linear_in_the_replay(run_dir):
    run = playback.load_run(run_dir)
    r = run.replay
    assert r is not None and r.t[-1] == pytest.approx(run.duration)
    assert np.array_equal(playback.simulated_pose(r, r.t[:7]), r.qpos[:7])
    mid = (r.t[10] + r.t[11]) / 2
    np.testing.assert_allclose(playback.simulated_pose(r, mid), (r.qpos[10] + r.qpos[11]) / 2)
    with pytest.raises(ValueError, match="outside"):
        playback.simulated_pose(r, run.duration + 0.1)


def test_poses_put_the_plan_or_the_replay_in_front(run_dir, plan_only_dir):
    run = playback.load_run(run_dir)
    t = np.array([0.0, 0.5, 2.0])
    plan, _ = playback.planned_pose(run.solution, t)
    sim = playback.simulated_pose(run.replay, t)
    a = playback.poses_at(run, t)
    b = playback.poses_at(run, t, simulated=True)
    assert np.array_equal(a.main, plan) and np.array_equal(a.ghost, sim)
    assert np.array_equal(b.main, sim) and np.array_equal(b.ghost, plan)
    bare = playback.load_run(plan_only_dir)
    assert bare.replay is None and playback.poses_at(bare, t).ghost is None
    with pytest.raises(FileNotFoundError, match="replay.npz"):
        playback.poses_at(bare, t, simulated=True)


def test_a_diverged_replay_holds_its_last_finite_pose_as_the_main_lamp(run_dir):
    run = playback.load_run(run_dir)
    q = run.replay.qpos.copy()
    q[1000:] = np.nan  # diverged from t = 1000 steps on
    bad = dataclasses.replace(run, replay=playback.ReplayPath(run.replay.t, q))
    t = np.array([0.5, run.replay.t[999], 1.5, 2.0])
    p = playback.poses_at(bad, t, simulated=True)
    assert p.held.tolist() == [False, False, True, True]
    assert np.array_equal(p.main[2], q[999]) and np.array_equal(p.main[3], q[999])
    ghost = playback.poses_at(bad, t).ghost
    assert np.isnan(ghost[2:]).all()  # as the ghost it is not drawn there
    assert "diverged" in scene.status_text(1.5, p.ctrl[2], held=True)[1]


def test_frame_times_count_and_ends():
    t = playback.frame_times(2.0, 60)
    assert t.size == 121 == playback.frame_count(2.0, 60) and t[0] == 0 and t[-1] == 2.0
    t = playback.frame_times(2.0, 7.5)  # 15 frames after 0; the last clipped to the end
    assert t.size == 16 and t[-1] == 2.0 and np.all(np.diff(t) > 0)
    for bad in (0, -1, float("nan"), 1e4):
        with pytest.raises(ValueError, match=r"fps must be a number in \(0, 240\]"):
            playback.frame_times(2.0, bad)


# ----------------------------------------------------------------------------- keys and state


def test_space_toggles_play_and_restarts_a_finished_one_shot():
    s = PlaybackState(t=0.5)
    assert handle_key(s, KEY_SPACE, 2.0).playing is False
    assert handle_key(handle_key(s, KEY_SPACE, 2.0), KEY_SPACE, 2.0) == s
    done = PlaybackState(t=2.0, playing=False, loop=False)
    assert handle_key(done, KEY_SPACE, 2.0) == PlaybackState(t=0.0, playing=True, loop=False)


def test_arrows_step_one_frame_only_while_paused_and_stay_in_range():
    paused = PlaybackState(t=1.0, playing=False)
    assert handle_key(paused, KEY_RIGHT, 2.0).t == pytest.approx(1.0 + FRAME_STEP)
    assert handle_key(paused, KEY_LEFT, 2.0).t == pytest.approx(1.0 - FRAME_STEP)
    assert FRAME_STEP == pytest.approx(1 / 60)
    playing = PlaybackState(t=1.0)
    assert handle_key(playing, KEY_RIGHT, 2.0) == playing
    assert handle_key(PlaybackState(t=0.0, playing=False), KEY_LEFT, 2.0).t == 0.0
    assert handle_key(PlaybackState(t=2.0, playing=False), KEY_RIGHT, 2.0).t == 2.0


def test_home_end_speed_and_loop_keys():
    s = PlaybackState(t=1.2)
    assert handle_key(s, KEY_HOME, 2.0).t == 0.0 and handle_key(s, KEY_END, 2.0).t == 2.0
    for key in (KEY_EQUAL, KEY_KP_ADD, KEY_UP):
        assert handle_key(s, key, 2.0).speed == 2.0
    for key in (KEY_MINUS, KEY_KP_SUBTRACT, KEY_DOWN):
        assert handle_key(s, key, 2.0).speed == 0.5
    fast = slow = s
    for _ in range(10):
        fast, slow = handle_key(fast, KEY_UP, 2.0), handle_key(slow, KEY_DOWN, 2.0)
    assert fast.speed == 16.0 and slow.speed == 1 / 16
    assert handle_key(s, KEY_L, 2.0).loop is False and handle_key(s, ord("Q"), 2.0) == s
    text = playback.keymap_text()
    for name in ("Space", "Right / Left", "Home / End", "Up / Down", "L"):
        assert name in text


def test_advance_plays_in_real_time_and_loops_or_stops():
    s = PlaybackState(t=0.5, speed=2.0)
    assert advance(s, 0.25, 2.0).t == pytest.approx(1.0)
    assert advance(s, 1.0, 2.0).t == pytest.approx(0.5)  # 0.5 + 2 wraps round 2 s
    stop = advance(PlaybackState(t=1.9, loop=False), 0.5, 2.0)
    assert stop == PlaybackState(t=2.0, playing=False, loop=False)
    paused = PlaybackState(t=0.3, playing=False)
    assert advance(paused, 1.0, 2.0) == paused
    with pytest.raises(ValueError, match="wall_dt"):
        advance(s, -0.1, 2.0)


# ----------------------------------------------------------------------------- scene


def test_overlay_adds_traces_and_ghost_and_respects_a_full_scene(run_dir):
    run = playback.load_run(run_dir)
    model = load_model().mj
    ov = scene.make_overlay(run, model)
    n, m = ov.style.trace_points, len(ov.simulated_base)
    assert ov.planned_base.shape == (n, 3) and ov.simulated_base.shape == (m, 3)
    assert len(run.replay.t) // 2 <= m <= ov.style.max_replay_points  # all 2049 steps here
    np.testing.assert_allclose(ov.planned_base[[0, -1], 0], [0.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(
        ov.simulated_base[-1], scene.chain_paths(model, run.replay.qpos[-1:])[0, 0]
    )
    scn = mujoco.MjvScene(model, maxgeom=4000)
    pts = scene.chain_points(model, mujoco.MjData(model), run.solution.trajectory.qpos[0],
                             scene.site_ids(model))  # fmt: skip
    scene.draw_overlay(scn, ov, pts)
    assert scn.ngeom == (n - 1) + (m - 1) + 3
    ghost = scn.geoms[scn.ngeom - 3]
    assert ghost.type == mujoco.mjtGeom.mjGEOM_CAPSULE and ghost.rgba[3] < 1
    tiny = mujoco.MjvScene(model, maxgeom=5)
    scene.draw_overlay(tiny, ov, pts)
    assert tiny.ngeom == 5


# ----------------------------------------------------------------------------- rendering


def test_render_of_a_known_pose_puts_the_lamp_where_the_pose_says(gl, run_dir):
    model = load_model().mj
    sol = load_run(run_dir)
    qpos = sol.trajectory.qpos[0]  # standing on the floor at x = 0
    data, ids = mujoco.MjData(model), scene.site_ids(model)
    pts = scene.chain_points(model, data, qpos, ids)
    with render.Offscreen(model, SMALL) as off:
        view = scene.fit_camera(pts, off.aspect, model.vis.global_.fovy)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        off.update(data, view)
        lamp = off.render()
        link1 = off.project((pts[0] + pts[1]) / 2)
        corners = off.project(pts)
        data.qpos[0] += 100.0  # the lamp out of sight: the background alone
        mujoco.mj_forward(model, data)
        off.update(data, view)
        empty = off.render()
    assert lamp.shape == (240, 320, 3) and lamp.dtype == np.uint8 and lamp.std() > 5
    assert np.all((corners >= 0) & (corners < SMALL)), "the fitted camera frames the lamp"
    col, row = np.round(link1).astype(int)
    r, g, b = lamp[row, col].astype(int)
    assert np.abs(lamp[row, col].astype(int) - empty[row, col]).sum() > 60
    assert r > g + 40 and r > b + 40, f"link 1 is red (rgba 0.8 0.3 0.2), got {(r, g, b)}"
    far = (slice(0, 20), slice(300, 320))  # top-right corner, far from the lamp
    assert np.array_equal(lamp[far], empty[far])


@pytest.mark.slow
def test_frames_show_the_whole_jump_with_ghost_and_traces(gl, run_dir):
    run = playback.load_run(run_dir)
    model = load_model().mj
    with render.Offscreen(model, SMALL) as off:
        view = scene.run_camera(run, model, off.aspect)
        off.update(mujoco.MjData(model), view)
        path = off.project(scene.make_overlay(run, model).planned_base)
    assert np.all((path >= 0) & (path < SMALL)), "the default camera frames the base path"
    assert view.azimuth == 90 and -10 <= view.elevation <= 0

    frames = list(render.render_frames(run_dir, fps=2, size=SMALL))
    assert len(frames) == 5 and all(f.shape == (240, 320, 3) for f in frames)
    f = frames[1].astype(int)
    green = (f[..., 1] > f[..., 0] + 60) & (f[..., 1] > f[..., 2] + 60)
    magenta = (f[..., 0] > f[..., 1] + 60) & (f[..., 2] > f[..., 1] + 60)
    assert green.sum() > 100, "the plan's trace is drawn"
    assert magenta.sum() > 10, "the replay's trace and ghost are drawn"
    sim = next(iter(render.render_frames(run_dir, fps=2, size=SMALL, simulated=True)))
    assert sim.shape == frames[0].shape


@pytest.mark.slow
def test_mp4_reads_back_with_the_stated_frame_count_and_size(gl, run_dir, tmp_path):
    pytest.importorskip("imageio_ffmpeg", reason="the media extra (imageio-ffmpeg) is missing")
    out = render.write_mp4(run_dir, tmp_path / "jump.mp4", fps=10, size=SMALL)
    count, size, fps = render.mp4_info(out)
    assert (count, size, fps) == (playback.frame_count(2.0, 10), SMALL, 10.0) == (21, SMALL, 10)
    assert not list(tmp_path.glob(".*incomplete*"))


def test_strip_png_has_the_asked_size(gl, run_dir, tmp_path):
    out = render.write_strip_png(run_dir, tmp_path / "strip.png", n_poses=5, size=(400, 300))
    with Image.open(out) as im:
        assert im.size == (400, 300) and im.mode == "RGB"
        assert np.asarray(im).std() > 5


def test_render_command_writes_a_strip(gl, run_dir, tmp_path, capsys):
    ap = argparse.ArgumentParser()
    commands.add_commands(ap.add_subparsers(dest="command"))
    out = tmp_path / "s.png"
    args = ap.parse_args(["render", str(run_dir), "--png", str(out), "--size", "160x120"])
    assert commands.HANDLERS[args.command](args) == 0
    assert out.is_file() and "160x120" in capsys.readouterr().out


# ----------------------------------------------------------------------------- bad input


def test_bad_input_is_refused_with_the_field_and_range(run_dir, plan_only_dir, tmp_path):
    for bad in ("12x", "x720", "1280*720", "8x8", "1280x99999", ""):
        with pytest.raises(ValueError, match=r"--size must be WIDTHxHEIGHT .* 16\.\.4096"):
            render.parse_size(bad)
    assert render.parse_size("640x360") == (640, 360)
    with pytest.raises(ValueError, match="even"):
        render.write_mp4(run_dir, tmp_path / "a.mp4", size=(321, 240))
    with pytest.raises(ValueError, match=r"fps must be a number in \(0, 240\]"):
        render.write_mp4(run_dir, tmp_path / "a.mp4", fps=0, size=SMALL)
    with pytest.raises(FileNotFoundError, match="run folder not found"):
        render.write_mp4(tmp_path / "nowhere", tmp_path / "a.mp4", size=SMALL)
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        playback.load_run(tmp_path)
    with pytest.raises(ValueError, match=r"n_poses must be an integer in 2\.\.64"):
        render.write_strip_png(run_dir, tmp_path / "s.png", n_poses=1)
    with pytest.raises(FileNotFoundError, match="replay.npz"):
        render.render_frames(plan_only_dir, simulated=True)
    with pytest.raises(ValueError, match=r"must end in \.png"):
        render.write_strip_png(run_dir, tmp_path / "s.jpg", size=SMALL)
    ap = argparse.ArgumentParser()
    commands.add_commands(ap.add_subparsers(dest="command"))
    for argv, match in [
        (["render", str(run_dir)], "--mp4 OUT.mp4 and/or --png"),
        (["render", str(run_dir), "--png", "x.png", "--size", "12x"], "--size"),
        (["render", str(run_dir), "--mp4", "x.mp4", "--fps", "-5"], r"--fps must be .*240"),
    ]:
        with pytest.raises(ValueError, match=match):
            commands.render_command(ap.parse_args(argv))
    assert not list(tmp_path.glob("*.mp4")) and not list(tmp_path.glob("*.png"))


def test_gl_backend_default_and_choice():
    assert render.gl_backend({}) == "egl"
    assert render.gl_backend({"DISPLAY": ":0"}) == "glfw"
    assert render.gl_backend({"MUJOCO_GL": "OSMesa"}) == "osmesa"
    with pytest.raises(ValueError, match="MUJOCO_GL must be one of egl, osmesa, glfw"):
        render.gl_backend({"MUJOCO_GL": "vulkan"})
    with pytest.raises(render.GLUnavailableError):
        render.gl_backend({"MUJOCO_GL": "disable"})


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the DISPLAY check is Linux's")
def test_view_without_a_display_says_so_instead_of_exiting(run_dir, monkeypatch):
    from stc_mj.viewer import view

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(render.GLUnavailableError, match="xvfb-run"):
        view(run_dir, max_seconds=1)


# ----------------------------------------------------------------------------- plots


@pytest.mark.slow
def test_plot_run_writes_trajectory_and_the_validation_figures(run_dir, plan_only_dir, tmp_path):
    written = plots.plot_run(run_dir, tmp_path / "a")
    names = sorted(p.name for p in written)
    assert names == ["deviation.png", "replay.png", "stiffness.png", "trajectory.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)
    bare = plots.plot_run(plan_only_dir, tmp_path / "b")
    assert [p.name for p in bare] == ["trajectory.png"]


def test_plot_into_the_run_folder_keeps_it_verifiable(tmp_path):
    """`stc-mj plot RUN` adds its figures as one set with the folder's manifest: the folder
    still verifies and its manifest lists trajectory.png (before, the PNGs were written beside
    the manifest and replay.png's checksum could go stale). Another writer holding the folder's
    lock makes plot refuse (exit 5), the folder unchanged."""
    import json

    from stc_mj.cli import main
    from stc_mj.folders import output_lock, verify_manifest

    d = tmp_path / "run"
    sol = solve(example_problem("MPA1a", backend="symbolic"))
    save_run(sol, d, extra=lambda f: write_validation(validate(sol), f, plots=False))
    assert main(["plot", str(d)]) == 0
    verify_manifest(d)
    files = json.loads((d / "manifest.json").read_text())["files"]
    assert {"trajectory.png", "replay.png", "stiffness.png", "deviation.png"} <= set(files)
    before = (d / "manifest.json").read_bytes()
    with output_lock(d):
        assert main(["plot", str(d)]) == 5
    assert (d / "manifest.json").read_bytes() == before


def _figure_height_shares(run, model, camera, fps=8.0):
    """The share of the frame height the main figure's own geoms cover in every frame, from
    MuJoCo's segmentation rendering (the lamp's geoms, not the ghost, traces or floor)."""
    moving = set(scene.moving_bodies(model))
    geom = int(mujoco.mjtObj.mjOBJ_GEOM)
    poses = playback.poses_at(run, playback.frame_times(run.duration, fps))
    data = mujoco.MjData(model)
    shares = []
    with render.Offscreen(model, (320, 180)) as off:
        view = camera(run, model, off.aspect)
        for k, t in enumerate(poses.t):
            render._set_pose(model, data, poses.main[k], poses.ctrl[k], t)
            off.update(data, view)
            seg = off.segments()
            own = np.array(
                [
                    off.scene.geoms[i].objtype == geom
                    and int(model.geom_bodyid[off.scene.geoms[i].objid]) in moving
                    for i in range(off.scene.ngeom)
                ]
                + [False]
            )
            rows = np.flatnonzero(own[seg].any(axis=1))  # seg -1 indexes the final False
            shares.append((rows.max() - rows.min() + 1) / 180 if rows.size else 0.0)
    return np.array(shares)


@pytest.mark.parametrize("duration", slow_after([2.0, 3.0]))
def test_the_camera_keeps_the_figure_a_quarter_of_the_frame_high(gl, duration, tmp_path):
    """Issue 18: in every frame of the default render the figure spans at least 25% of the
    frame height (measured from MuJoCo's segmentation pixels, so only the lamp's own geoms
    count). The default jump (4 m in 2 s) and a 3 s one: the tracking camera keeps it at about
    45%, the fixed camera that frames the whole jump leaves it far smaller in some frame."""
    p = example_problem("MPA1a", backend="symbolic")
    sc = dataclasses.replace(p, problem=dataclasses.replace(p.problem, duration=duration))
    d = tmp_path / "run"
    save_run(solve(sc), d)
    run = playback.load_run(d)
    model = run.solution.model.mj
    tracked = _figure_height_shares(run, model, scene.tracking_camera)
    assert tracked.min() >= 0.25, tracked
    fixed = _figure_height_shares(run, model, scene.run_camera)
    assert fixed.min() < 0.25, fixed  # what the tracking camera fixes


def test_the_tracking_camera_frames_the_replay_ghost_too(gl, tmp_path):
    """Issue 18: the thesis's published MPA1a answer tumbles away from its plan (1.4 m, 189 deg):
    the tracking camera now also frames the replay's ghost about the figure, at most
    GHOST_FRAME (1.6) times the figure's own box (measured distance 1.93 -> 3.05 m), so a ghost
    that leaves stays partly in view while the figure keeps at least a quarter of the frame
    height in every frame (measured 27-37%; with 2 it fell to 22%)."""
    import dataclasses

    from stc_mj.cli import main

    out = tmp_path / "thesis"
    assert main(["validate", "--thesis-table", "MPA1a", "--out", str(out)]) == 6
    run = playback.load_run(out)
    model = run.solution.model.mj
    framed = scene.tracking_camera(run, model, 16 / 9)
    bare = scene.tracking_camera(dataclasses.replace(run, replay=None), model, 16 / 9)
    assert bare.distance * 1.4 < framed.distance <= scene.GHOST_FRAME * bare.distance * 1.001
    shares = _figure_height_shares(run, model, scene.tracking_camera)
    assert shares.min() >= 0.25, shares


def test_thin_links_are_drawn_at_a_visible_width(gl, tmp_path):
    """Issue 18: with the fixed camera that frames a whole 4 m jump in 1280x720, link 2 (radius
    5 mm) is about 1 px across (measured 1.0 px projected); Offscreen.thicken draws it at least
    MIN_LINK_PX = 3 px. Measured from MuJoCo's segmentation pixels: link 2's pixels over its
    projected length (a capsule's width in px) before and after, at the motion's middle."""
    p = example_problem("MPA1a", backend="symbolic")
    d = tmp_path / "run"
    save_run(solve(p), d)
    run = playback.load_run(d)
    model = run.solution.model.mj
    link2 = model.geom("link2").id
    data = mujoco.MjData(model)
    poses = playback.poses_at(run, [run.duration / 2])
    widths = []
    with render.Offscreen(model, (1280, 720)) as off:
        view = scene.run_camera(run, model, off.aspect)
        for thicken in (False, True):
            render._set_pose(model, data, poses.main[0], poses.ctrl[0], run.duration / 2)
            off.update(data, view)
            if thicken:
                assert off.thicken(render.MIN_LINK_PX) >= 1
            i = next(k for k in range(off.scene.ngeom) if off.scene.geoms[k].objid == link2
                     and off.scene.geoms[k].objtype == int(mujoco.mjtObj.mjOBJ_GEOM))  # fmt: skip
            axis = data.geom_xmat[link2].reshape(3, 3)[:, 2] * model.geom_size[link2, 1]
            ends = off.project(np.array([data.geom_xpos[link2] - axis,
                                         data.geom_xpos[link2] + axis]))  # fmt: skip
            length = float(np.linalg.norm(ends[1] - ends[0]))
            widths.append(float((off.segments() == i).sum()) / length)
    # before: about 1 px (rasterisation of a sub-pixel-wide capsule, 0.5-1.5); after >= 2.5 px
    # (3 px drawn, antialiasing off in segmentation: the count rounds at the edges)
    assert widths[0] < 1.6 and widths[1] >= 2.5, widths


def test_the_verdict_is_in_the_overlay_and_the_trajectory_title(run_dir, plan_only_dir):
    """Issue 18: the viewer's and renderer's legend ends with MuJoCo's verdict when the run was
    validated (validation.json), and says nothing of one otherwise."""
    import json

    run, bare = playback.load_run(run_dir), playback.load_run(plan_only_dir)
    expected = json.loads((run_dir / "validation.json").read_text())["verdict"]
    assert run.verdict == expected and bare.verdict == ""
    text = scene.legend_text(simulated=False, has_replay=True, verdict=run.verdict)
    assert text.splitlines()[-1] == f"verdict: {expected}"
    assert "verdict" not in scene.legend_text(simulated=False, has_replay=False)
    texts = render._texts(run, load_model().mj, 0.5, np.zeros(2), simulated=False, held=False)
    assert f"verdict: {expected}" in texts[1][1]


def test_the_strip_shows_the_keyframe_poses_too(run_dir, tmp_path):
    """Issue 18: the strip's poses are the evenly spaced ones and every pose keyframe's (a
    keyframe between two of them is drawn at its own time)."""
    run = playback.load_run(run_dir)
    assert np.array_equal(render.strip_times(run, 5), np.linspace(0.0, 2.0, 5))
    key = Keyframe(0.7, ((1.0, 0.0, 0.0, 0.0, 0.0),), (1.4,), "x0=1.4m")
    problem = dataclasses.replace(run.solution.problem, keyframes=(key,))
    keyed = dataclasses.replace(run, solution=dataclasses.replace(run.solution, problem=problem))
    np.testing.assert_array_equal(render.strip_times(keyed, 5), [0.0, 0.5, 0.7, 1.0, 1.5, 2.0])
