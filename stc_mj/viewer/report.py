"""report.html: one self-contained page per run folder (no network, no external file).

What it holds, top to bottom: the verdict and its reasons; the summary numbers (solver outcome,
iterations, objective, largest constraint violation with its unit, deviations, judge's error);
an animation of the plan (the model's colours) and MuJoCo's replay (translucent magenta, as in
the viewer), drawn on a canvas
from the figure's geoms projected on the x-z plane (a camera that follows the plan's centre,
the floor at z = 0; play/pause and a time slider); IPOPT's convergence (objective, primal and dual
infeasibility per iteration, from iterations.csv); every plot of `stc-mj plot` and the strip
of poses (when an OpenGL context can be made); the run's provenance (package versions, command
line, time, model SHA-256). Images are embedded as PNG data URIs and the animation's frames as
JSON in the page; its script draws when the page loads and marks `<body data-ready="1">`.
"""

from __future__ import annotations

import base64
import csv
import html
import json
import math
from pathlib import Path

import mujoco
import numpy as np

from ..runs import META, iterations_csv
from . import colours
from .playback import Run, load_run, poses_at, run_in

ANIMATION_FPS = 30.0  # frames per second of the embedded animation
MAX_FRAMES = 400  # at most this many frames (a long motion is sampled more coarsely)
_LINE_GEOMS = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER))
_DOT_GEOMS = (int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID))


def animation_frames(run: Run) -> dict:
    """The animation's data: times (s) and, per frame, the plan's and the replay's shapes in the
    x-z plane (m): capsules and cylinders as [x1, z1, x2, z2, radius, geom], spheres as
    [x, z, r, geom]; colours: each geom's rgb as in MuJoCo's renders."""
    duration = run.duration
    n = int(min(MAX_FRAMES, max(2, math.ceil(duration * ANIMATION_FPS) + 1)))
    times = np.linspace(0.0, duration, n)
    poses = poses_at(run, times)
    m = run.solution.model.mj
    d = mujoco.MjData(m)
    moving = np.array([m.geom_bodyid[g] > 0 for g in range(m.ngeom)])

    def shapes(qpos: np.ndarray) -> tuple[list, list]:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        lines, dots = [], []
        for g in np.flatnonzero(moving):
            kind, size = int(m.geom_type[g]), m.geom_size[g]
            c, axis = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2]
            if kind in _LINE_GEOMS:
                a, b = c - axis * size[1], c + axis * size[1]
                lines.append([round(float(v), 5) for v in (a[0], a[2], b[0], b[2], size[0])]
                             + [int(g)])  # fmt: skip
            elif kind in _DOT_GEOMS:
                dots.append([round(float(v), 5) for v in (c[0], c[2], size[0])] + [int(g)])
            else:  # boxes, meshes: a dot of the geom's bounding radius at its centre
                r = float(m.geom_rbound[g]) or 0.01
                dots.append([round(float(v), 5) for v in (c[0], c[2], 0.5 * r)] + [int(g)])
        return lines, dots

    plan = [shapes(q) for q in poses.main]
    replay = None
    if poses.ghost is not None:
        replay = [shapes(q) if np.all(np.isfinite(q)) else ([], []) for q in poses.ghost]
    rgb = np.clip(m.geom_rgba[:, :3] * 255, 0, 255).astype(int)
    return {
        "t": [round(float(t), 5) for t in times],
        "colours": ["#" + "".join(f"{int(v):02x}" for v in c) for c in rgb],
        "plan": plan,
        "replay": replay,
        "replay_colour": "rgba({}, {}, {}, 0.55)".format(
            *(round(255 * c) for c in colours.REPLAY_RGBA[:3])
        ),
        "floor": bool(run.solution.problem.floor),
    }


def convergence_figure(history: Path) -> bytes | None:
    """IPOPT's objective, primal and dual infeasibility per iteration (log axes), as PNG; None
    without iterations.csv."""
    if not history.is_file():
        return None
    with history.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    from matplotlib.figure import Figure

    it = [int(r["iteration"]) for r in rows]
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    ax = fig.add_subplot()
    # neither the plan's green nor the replay's magenta: these lines are the solver's
    lines = (
        ("obj", "objective", colours.THRESHOLD),
        ("inf_pr", "primal infeasibility", colours.coordinate_colour(1)),
        ("inf_du", "dual infeasibility", colours.coordinate_colour(0)),
    )
    for key, label, colour in lines:
        y = np.abs([float(r[key]) for r in rows])
        ax.semilogy(it, np.where(y > 0, y, np.nan), marker=".", label=label, color=colour)
    ax.set_xlabel("IPOPT iteration")
    ax.set_ylabel("value (objective's units; constraints' scaled)")
    ax.set_title("IPOPT convergence")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    from ..validation.plots import png_bytes

    return png_bytes(fig)


def _figures(run: Run, strip: bool) -> tuple[dict[str, bytes], str]:
    """Every plot as PNG bytes by title, and a note on what could not be drawn. The folder's own
    PNGs are embedded as they are (solve has drawn the validation's); what is missing is drawn."""
    from ..validation.plots import png_bytes
    from .plots import path_figure, stored_validation, trajectory_figure

    folder = run.run_dir
    figures: dict[str, bytes] = {}
    stored = stored_validation(run)
    if not (folder / "trajectory.png").is_file():
        figures["trajectory.png"] = png_bytes(trajectory_figure(run, stored))
    if not (folder / "path.png").is_file() and (path := path_figure(run)) is not None:
        figures["path.png"] = png_bytes(path)
    if stored is not None and not any(folder.glob("replay*.png")):
        from ..validation.plots import plot_validation

        figures |= plot_validation(stored)
    figures |= {p.name: p.read_bytes() for p in sorted(folder.glob("*.png"))}
    history = iterations_csv(folder)
    conv = None if history is None else convergence_figure(history)
    if conv is not None:
        figures["IPOPT convergence"] = conv
    note = ""
    if strip:
        try:
            import io

            from PIL import Image

            from .render import strip_image

            buf = io.BytesIO()
            Image.fromarray(strip_image(run, size=(960, 540))).save(buf, format="PNG")
            figures["poses"] = buf.getvalue()
        except Exception as exc:  # no OpenGL context here: the page says so
            note = f"the strip of poses is missing: {str(exc).splitlines()[0]}"
    order = ["trajectory.png", "path.png", "replay.png", "deviation.png", "stiffness.png"]
    ranked = sorted(figures, key=lambda k: order.index(k) if k in order else len(order))
    return {k.removesuffix(".png").replace("_", " "): figures[k] for k in ranked}, note


def _row(name: str, value: object) -> str:
    return f"<tr><th>{html.escape(name)}</th><td>{html.escape(str(value))}</td></tr>"


def _number(x: object, unit: str = "") -> str:
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return f"{x:.4g}" + (f" {unit}" if unit else "")
    return "n/a" if x is None else str(x)


def report_html(run_dir: str | Path, *, strip: bool = True) -> str:
    """The page for a run folder (see module docstring), as one string."""
    return page(load_run(run_dir), strip=strip)


def page(run: Run, *, strip: bool = True) -> str:
    """The page of a run whose files (summary.json; validation.json, replay.npz and the PNGs
    when validated) are in run.run_dir: a complete run folder, or the one being written."""
    folder = run.run_dir
    summary = json.loads((folder / "summary.json").read_text())
    vpath = folder / "validation.json"
    validation = json.loads(vpath.read_text()) if vpath.is_file() else {}
    verdict = run.verdict or "not validated"  # validation.json's, read once by run_in
    reasons = validation.get("reasons") or []
    name = summary.get("example") or folder.name
    figures, note = _figures(run, strip)
    judge = validation.get("judge_error") or {}
    rows = [
        _row("solver outcome", f"{summary.get('status')} ({summary.get('ipopt_status')})"),
        _row("message", summary.get("message", "")),
        _row("iterations", summary.get("iterations")),
        _row("objective", _number(summary.get("objective"))),
        _row(
            "largest constraint violation",
            f"{_number(summary.get('max_constraint_violation'))} "
            f"{summary.get('worst_constraint_unit', '')} in {summary.get('worst_constraint', '')}",
        ),
        _row("solve time", _number(summary.get("solve_seconds"), "s")),
        _row(
            "transcription, partitions",
            f"{summary.get('transcription')}, {summary.get('partitions')}",
        ),  # fmt: skip
        _row("largest position deviation", _number(validation.get("max_base_deviation_m"), "m")),
        _row("largest angle deviation", _number(validation.get("max_angle_deviation_deg"), "deg")),
        _row("amplification", _number(validation.get("amplification"))),
        _row(
            "judge's own error",
            f"{_number(judge.get('base_m'), 'm')} / {_number(judge.get('angle_deg'), 'deg')}"
            if judge
            else "n/a",
        ),
        _row("replay", validation.get("replay_kind", "n/a")),
    ]
    mpath = folder / META
    meta = json.loads(mpath.read_text()) if mpath.is_file() else summary.get("provenance") or {}
    meta_rows = [_row(k, " ".join(v) if isinstance(v, list) else v) for k, v in meta.items()]
    if "model_sha256" not in meta:
        meta_rows.append(_row("model_sha256", summary.get("model_sha256", "n/a")))
    images = "\n".join(
        f"<figure><img alt='{html.escape(title)}' src='data:image/png;base64,"
        f"{base64.b64encode(png).decode()}'><figcaption>{html.escape(title)}</figcaption>"
        "</figure>"
        for title, png in figures.items()
    )
    data = json.dumps(animation_frames(run), separators=(",", ":"))
    colour = {"realisable": "#1b7f3b", "not_realisable": "#b8860b", "diverged": "#b22222"}
    return _PAGE.format(
        title=html.escape(f"{name}: {verdict}"),
        name=html.escape(str(name)),
        verdict=html.escape(verdict.replace("_", " ")),
        colour=colour.get(verdict, "#555"),
        reasons="\n".join(f"<li>{html.escape(r)}</li>" for r in reasons) or "<li>none</li>",
        rows="\n".join(rows),
        note=f"<p class='note'>{html.escape(note)}</p>" if note else "",
        images=images,
        meta="\n".join(meta_rows),
        data=data.replace("</", "<\\/"),
    )


def write_report_into(folder: Path, sol, *, strip: bool = True) -> Path:
    """Write folder/report.html for the solution whose files are being written into folder (a
    run folder's hidden temporary, before its manifest: see runs.save_run's extra)."""
    from ..runs import atomic_write

    target = folder / REPORT
    atomic_write(target, page(run_in(folder, sol), strip=strip).encode())
    return target


REPORT = "report.html"


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em auto; max-width: 1000px; color: #222; }}
.verdict {{ display: inline-block; padding: 0.2em 0.6em; color: white; background: {colour};
  border-radius: 4px; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1em; }}
th, td {{ text-align: left; padding: 0.15em 0.8em 0.15em 0; vertical-align: top; }}
th {{ font-weight: normal; color: #555; }}
figure {{ margin: 1em 0; }} img {{ max-width: 100%; }}
canvas {{ border: 1px solid #ccc; background: #fafafa; }}
.note {{ color: #b22222; }}
</style></head>
<body data-ready="0">
<h1>{name} <span class="verdict" id="verdict">{verdict}</span></h1>
<h2>Why</h2>
<ul id="reasons">{reasons}</ul>
<h2>Numbers</h2>
<table>{rows}</table>
<h2>Motion</h2>
<p>Plan in the model's colours, MuJoCo's replay translucent magenta; the view follows the plan;
floor z = 0.</p>
<canvas id="motion" width="720" height="405"></canvas><br>
<button id="play">pause</button>
<input id="time" type="range" min="0" value="0" style="width: 560px">
<span id="clock"></span>
<h2>Figures</h2>
{note}
{images}
<h2>Provenance</h2>
<table>{meta}</table>
<script id="frames" type="application/json">{data}</script>
<script>
"use strict";
(function () {{
  const data = JSON.parse(document.getElementById("frames").textContent);
  const canvas = document.getElementById("motion");
  const ctx = canvas.getContext("2d");
  const slider = document.getElementById("time");
  const clock = document.getElementById("clock");
  const button = document.getElementById("play");
  const n = data.t.length;
  slider.max = String(n - 1);
  function extent(frame) {{
    const xs = [], zs = [];
    for (const s of frame[0]) {{ xs.push(s[0], s[2]); zs.push(s[1], s[3]); }}
    for (const s of frame[1]) {{ xs.push(s[0]); zs.push(s[1]); }}
    return [xs, zs];
  }}
  let size = 0.05;
  for (const f of data.plan) {{
    const [xs, zs] = extent(f);
    if (xs.length) {{
      size = Math.max(size, Math.max(...xs) - Math.min(...xs), Math.max(...zs) - Math.min(...zs));
    }}
  }}
  const scale = 0.45 * canvas.height / size;  // the figure about half the canvas height
  function centre(frame) {{
    const [xs, zs] = extent(frame);
    if (!xs.length) return [0, 0];
    return [(Math.max(...xs) + Math.min(...xs)) / 2, (Math.max(...zs) + Math.min(...zs)) / 2];
  }}
  function draw(k) {{
    const [cx, cz] = centre(data.plan[k]);
    const X = x => canvas.width / 2 + (x - cx) * scale;
    const Z = z => canvas.height / 2 - (z - cz) * scale;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (data.floor) {{
      ctx.fillStyle = "#e4e4e4";
      ctx.fillRect(0, Z(0), canvas.width, canvas.height);
      ctx.strokeStyle = "#bbb";
      const step = Math.pow(10, Math.floor(Math.log10(size)));
      for (let x = Math.floor((cx - canvas.width / scale) / step) * step;
           x < cx + canvas.width / scale; x += step) {{
        ctx.beginPath(); ctx.moveTo(X(x), Z(0)); ctx.lineTo(X(x), Z(0) + 6); ctx.stroke();
      }}
    }}
    function shapes(frame, tint) {{
      ctx.lineCap = "round";
      for (const s of frame[0]) {{
        ctx.strokeStyle = tint || data.colours[s[5]];
        ctx.lineWidth = Math.max(3, 2 * s[4] * scale);
        ctx.beginPath(); ctx.moveTo(X(s[0]), Z(s[1])); ctx.lineTo(X(s[2]), Z(s[3])); ctx.stroke();
      }}
      for (const s of frame[1]) {{
        ctx.fillStyle = tint || data.colours[s[3]];
        ctx.beginPath(); ctx.arc(X(s[0]), Z(s[1]), Math.max(2, s[2] * scale), 0, 2 * Math.PI);
        ctx.fill();
      }}
    }}
    if (data.replay) shapes(data.replay[k], data.replay_colour);
    shapes(data.plan[k], null);
    clock.textContent = "t = " + data.t[k].toFixed(3) + " s";
    slider.value = String(k);
  }}
  let playing = true, start = null, offset = 0;
  function tick(now) {{
    if (!playing) return;
    if (start === null) start = now;
    const t = (offset + (now - start) / 1000) % (data.t[n - 1] || 1);
    let k = 0;
    while (k < n - 1 && data.t[k + 1] <= t) k++;
    draw(k);
    requestAnimationFrame(tick);
  }}
  button.addEventListener("click", () => {{
    playing = !playing;
    button.textContent = playing ? "pause" : "play";
    if (playing) {{
      start = null; offset = data.t[Number(slider.value)]; requestAnimationFrame(tick);
    }}
  }});
  slider.addEventListener("input", () => {{
    playing = false; button.textContent = "play"; draw(Number(slider.value));
  }});
  draw(0);
  document.body.dataset.ready = "1";
  requestAnimationFrame(tick);
}})();
</script>
</body></html>
"""
