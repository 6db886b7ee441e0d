"""report.html: one self-contained page per run, opened in a real headless browser (Chromium,
installed by setup.sh): it loads without a console message, shows the verdict and draws the
figure in its animation (issue 18)."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from stc_mj.cli import main
from stc_mj.folders import verify_manifest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """MPA1c solved and validated by the command line, which writes report.html."""
    run = tmp_path_factory.mktemp("report") / "MPA1c"
    assert main(["solve", "--example", "MPA1c", "--out", str(run), "--no-reference"]) == 0
    return run / "report.html"


@pytest.mark.slow
def test_solve_writes_a_self_contained_report_in_the_manifest(report):
    """In the run folder and its manifest (a reader refuses a changed one); nothing is fetched:
    every image is a data URI, no script or style comes from elsewhere."""
    verify_manifest(report.parent)
    text = report.read_text()
    assert re.search(r"""(src|href)=["'](?!data:)""", text) is None
    assert "http://" not in text and "https://" not in text
    assert 'id="verdict">realisable<' in text
    assert text.count("data:image/png;base64,") >= 5  # trajectory, 3 validation, IPOPT, poses


def _browser(*args: str, url: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--enable-logging=stderr", "--v=0", *args,
         url],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is absent (setup.sh installs it)")
def test_the_report_opens_in_a_headless_browser(report, tmp_path):
    """Chromium loads the page, runs its script (body data-ready="1", the clock set) with no
    console message at all, and the verdict is on the page. Its screenshot shows the lamp in
    the animation: pixels of link 1's colour (rgba 0.8 0.3 0.2, #cc4d33) in the canvas; a
    broken script would leave the canvas blank."""
    from PIL import Image

    url = report.as_uri()
    start = time.perf_counter()
    dom = _browser("--disable-gpu", "--dump-dom", url=url)
    load_s = time.perf_counter() - start
    assert dom.returncode == 0, dom.stderr
    assert "CONSOLE" not in dom.stderr, dom.stderr
    assert 'data-ready="1"' in dom.stdout
    assert re.search(r'id="clock">t = \d\.\d{3} s<', dom.stdout)
    assert 'id="verdict">realisable<' in dom.stdout
    shot = tmp_path / "shot.png"
    done = _browser("--disable-gpu", f"--screenshot={shot}", "--window-size=1000,1400", url=url)
    assert done.returncode == 0 and shot.is_file(), done.stderr
    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    link1 = np.abs(rgb - np.array([204, 77, 51])).sum(axis=2) < 40
    # measured about 600 pixels (link 1 is 0.4 m long, drawn 6 px wide at the canvas's scale)
    assert link1.sum() > 200, link1.sum()
    print(f"report.html {report.stat().st_size / 1e3:.0f} kB, loaded in {load_s:.2f} s")


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is absent (setup.sh installs it)")
def test_view_web_serves_the_run_to_a_headless_browser(report, tmp_path):
    """`stc-mj view --web` plays the run in MuJoCo Studio's web viewer: headless Chromium
    (software WebGL) shows the lamp following the plan with the tracking camera. Link 1's red
    covers about 2000 pixels of an 800x600 screenshot and a sixth of its height (measured);
    before the poses stream in, the page shows the model's rest pose from the default camera
    (0-70 such pixels, measured), so this fails unless the run is played."""
    import signal
    import sys
    import urllib.request

    from stc_mj.viewer.web import free_port

    port = free_port()
    log = (tmp_path / "server.log").open("w")
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "stc_mj.cli",
            "view",
            "--web",
            str(report.parent),
            "--port",
            str(port),
            "--max-seconds",
            "150",
        ],
        stdout=subprocess.PIPE,
        stderr=log,
        text=True,
    )  # fmt: skip  (Studio's log to a file: an unread pipe once held the server up)
    try:
        assert server.stdout is not None
        said = []
        while "serving" not in (line := server.stdout.readline()):  # the model is loaded
            assert line, server.communicate()
            said.append(line)
        assert "the plan, with MuJoCo's replay as a magenta ghost" in said[0], said
        end = time.monotonic() + 60  # Studio's HTTP server comes up on its own thread
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                    assert r.status == 200
                    break
            except OSError:
                assert time.monotonic() < end, "the web viewer did not answer within 60 s"
                time.sleep(0.2)
        # Headless Chromium takes its screenshot when the page has loaded, which can be
        # before Studio's client has drawn its first frame: with --timeout a blank page (0
        # pixels, seen 1 time in 3, every time under load here); with a virtual-time budget the
        # lamp (1816 pixels), but under two busy cores 1 time in 4 the rest pose before the
        # first streamed pose (59), and once (CI, both cores busy with contact replays) the
        # rest pose in all five virtual-time attempts (303 pixels with the floor, "0 KiB/s").
        # So the attempts alternate, a virtual-time budget then a real-time wait, each a fresh
        # page with a longer budget than the last; the rest pose never passes (above).
        for attempt in range(6):
            shot = tmp_path / f"web{attempt}.png"
            wait = (
                f"--virtual-time-budget={5000 + 1500 * attempt}"
                if attempt % 2 == 0
                else f"--timeout={8000 + 2000 * attempt}"
            )
            done = _browser(
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--window-size=800,600", wait,
                f"--screenshot={shot}", url=f"http://127.0.0.1:{port}/",
            )  # fmt: skip
            assert done.returncode == 0 and shot.is_file(), done.stderr
            red, rows = _red(shot)
            if red > 500:
                break
    finally:
        server.send_signal(signal.SIGINT)
        try:
            assert server.wait(timeout=30) == 0  # Ctrl-C is how the web viewer is stopped
        finally:
            server.kill()
            log.close()
    assert red > 500, red
    assert rows > 0.1 * 600, rows


def _red(shot) -> tuple[int, int]:
    """(pixels of link 1's red, the rows they span) in a screenshot."""
    from PIL import Image

    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    red = (r > 150) & (r - g > 60) & (r - b > 60)
    rows = np.flatnonzero(red.any(axis=1))
    return int(red.sum()), int(rows.max() - rows.min()) if rows.size else 0


@pytest.mark.parametrize("source", [None, "examples/models/hopper.xml"])
def test_the_web_viewers_ghost_is_a_second_copy_that_follows_its_own_qpos(source):
    """ghost_model attaches a copy of the moving bodies: qpos is the model's then the ghost's,
    the ghost's geoms sit where the model's own would at the ghost's qpos (MuJoCo's kinematics
    on the original model, to 1e-12 m), are translucent in the given colour and collide with
    nothing; the world's geoms (the floor) are not copied."""
    import mujoco

    import stc_mj
    from stc_mj.viewer.colours import REPLAY_RGBA
    from stc_mj.viewer.web import GHOST_PREFIX, ghost_model

    model = stc_mj.load_model(None if source is None else Path(__file__).parents[1] / source)
    m = model.written
    g = ghost_model(model.xml, REPLAY_RGBA)
    assert g is not None and g.nq == 2 * m.nq and g.nv == 2 * m.nv
    world = [i for i in range(m.ngeom) if m.geom_bodyid[i] == 0]
    moving = [i for i in range(m.ngeom) if m.geom_bodyid[i] != 0]
    assert g.ngeom == m.ngeom + len(moving)
    rng = np.random.default_rng(3)
    q_main = m.qpos0 + 0.3 * rng.standard_normal(m.nq)
    q_ghost = m.qpos0 + 0.3 * rng.standard_normal(m.nq)
    d, ref = mujoco.MjData(g), mujoco.MjData(m)
    d.qpos[:] = np.concatenate([q_main, q_ghost])
    ref.qpos[:] = q_ghost
    mujoco.mj_kinematics(g, d)
    mujoco.mj_kinematics(m, ref)
    for k, i in enumerate(moving):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i)
        j = m.ngeom + k if not name else g.geom(GHOST_PREFIX + name).id
        np.testing.assert_allclose(d.geom_xpos[j], ref.geom_xpos[i], atol=1e-12)
        assert g.geom_contype[j] == 0 and g.geom_conaffinity[j] == 0
        np.testing.assert_allclose(g.geom_rgba[j], [*REPLAY_RGBA[:3], 0.35], atol=1e-6)
    assert len(world) == sum(g.geom_bodyid[i] == 0 for i in range(g.ngeom))
    assert ghost_model("", REPLAY_RGBA) is None  # a model MuJoCo could not write as MJCF
