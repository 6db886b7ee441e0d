"""The 27 examples, objectives against independent evaluation, Bezier timing, warm starts,
sweeps on a local pool and on a Dask cluster, and the report."""

from __future__ import annotations

import csv
import dataclasses

import mujoco
import numpy as np
import pytest
from conftest import slow_after, solved
from scipy.integrate import quad

from stc_mj import example_problem, examples, solve
from stc_mj.cli import main
from stc_mj.objectives import path_targets
from stc_mj.thesis.sweep import Task, run_sweep, run_task, tasks_for

EIGHT = [n for n, e in examples().items() if e.partitions == 8]


def test_all_27_examples_build_in_both_modes():
    assert len(examples()) == 27
    for name in examples():
        for mode in ("default", "thesis"):
            p = example_problem(name, mode=mode)
            assert p.partitions == {"a": 8, "b": 16, "c": 32}[name[-1]]
            assert p.objective == {"MPA": "power", "MTB": "base_path", "MTC": "com_path"}[name[:3]]


@pytest.mark.parametrize("name", slow_after(EIGHT, keep=2))
def test_eight_partition_examples_solve_and_validate(tmp_path, name):
    row = run_task(Task(name, "default", str(tmp_path)))
    assert row["status"] == "converged", row
    assert row["verdict"] == "realisable", row
    assert row["thesis_verdict"] in ("not_realisable", "diverged")


def _bezier_de_casteljau(p, u):
    pts = [np.asarray(x, float) for x in p]
    while len(pts) > 1:
        pts = [(1 - u) * a + u * b for a, b in zip(pts[:-1], pts[1:], strict=True)]
    return pts[0]


@pytest.mark.slow
def test_bezier_timing_is_uniform_in_arc_length():
    p = example_problem("MTB1a")
    control = [p.initial_qpos[:2], *p.bezier, p.final_qpos[:2]]

    def speed(u):  # |dB/du| by central differences of de Casteljau's evaluation
        e = 1e-6
        return np.linalg.norm(
            _bezier_de_casteljau(control, u + e) - _bezier_de_casteljau(control, u - e)
        ) / (2 * e)

    total = quad(speed, 0, 1, epsabs=1e-12)[0]
    t = np.linspace(0, p.duration, 21)
    targets = path_targets(p, t)
    # Invert arc length independently (bisection on the quadrature) and compare points.
    for ti, c in zip(t, targets, strict=True):
        goal, lo, hi = ti / p.duration * total, 0.0, 1.0
        for _ in range(50):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if quad(speed, 0, mid, epsabs=1e-12)[0] < goal else (lo, mid)
        # Our table has 4001 samples: chord-length error ~(du)^2, well below 1e-6 m.
        assert np.linalg.norm(c - _bezier_de_casteljau(control, lo)) < 1e-6
    assert np.allclose(targets[[0, -1]], [p.initial_qpos[:2], p.final_qpos[:2]], atol=1e-12)
    param = path_targets(dataclasses.replace(p.problem, path_timing="parameter"), t)
    assert np.allclose(param[10], _bezier_de_casteljau(control, 0.5), atol=1e-12)


def _simpson_weights(n_points: int, h: float) -> np.ndarray:
    w = np.where(np.arange(n_points) % 2 == 0, h / 3, 2 * h / 3)
    w[[0, -1]] = h / 6
    return w


@pytest.mark.parametrize("name", slow_after(["MTC2b", "MPA2b", "MTB2b"]))
def test_objective_matches_independent_evaluation(model, name):
    sol = solved(name, "hermite_simpson", "symbolic")
    p, tr = sol.problem, sol.trajectory
    d = mujoco.MjData(model)
    values = []
    targets = path_targets(p, tr.t)
    for i in range(tr.t.size):
        d.qpos[:], d.qvel[:], d.ctrl[:] = tr.qpos[i], tr.qvel[i], tr.ctrl[i]
        mujoco.mj_forward(model, d)
        if p.objective == "power":  # MuJoCo's actuator force times actuator velocity
            values.append(np.dot(d.actuator_force, d.actuator_velocity) ** 2)
        elif p.objective == "base_path":
            values.append(np.sum((d.site_xpos[0, [0, 2]] - targets[i]) ** 2))
        else:
            values.append(np.sum((d.subtree_com[1, [0, 2]] - targets[i]) ** 2))
    values = np.array(values)
    expected = np.dot(_simpson_weights(tr.t.size, sol.h), values)
    assert sol.objective == pytest.approx(expected, rel=1e-9, abs=1e-15)  # same formula
    assert sol.objective_node_sum == pytest.approx(values[tr.is_node].sum(), rel=1e-9, abs=1e-15)


def test_warm_start_from_itself_takes_very_few_iterations():
    # the NLP as stated (lower_bound "off"): by default the answer may hold a control at
    # exactly 0, on its bound, where an interior point cannot restart in a step (nlp/needed.py)
    first = solved("MTB2b", "hermite_simpson", "mujoco", lower_bound="off")
    again = solve(first.problem, first.options, warm=first)
    assert again.status == "converged"
    assert again.iterations <= 3
    assert np.abs(again.trajectory.qpos - first.trajectory.qpos).max() < 1e-6


def test_coarse_to_fine_warm_start_converges():
    coarse = solved("MPA3a", "hermite_simpson", "mujoco")
    fine = solve(example_problem("MPA3c"), warm=coarse)
    assert fine.status == "converged"


def test_failing_example_does_not_stop_the_sweep(tmp_path):
    tasks = [
        Task("MPA1a", "default", str(tmp_path)),
        Task("MPA2a", "default", str(tmp_path), transcription="no_such_scheme"),
    ]
    rows = run_sweep(tasks, workers=1)
    assert rows[0]["status"] == "converged"
    assert rows[1]["status"] == "error" and "no_such_scheme" in rows[1]["error"]


@pytest.mark.slow
def test_dask_gives_the_same_results_as_the_local_pool(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    names = ["MPA1a", "MTB3a"]
    begun: dict[str, list[int]] = {"local": [], "dask": []}
    local = run_sweep(
        tasks_for(names, "default", tmp_path / "local"), workers=2, started=begun["local"].append
    )
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        remote = run_sweep(
            tasks_for(names, "default", tmp_path / "dask"),
            workers=1,
            dask_scheduler=cluster.scheduler_address,
            started=begun["dask"].append,
        )
    # every task is said to start once, before its row (on Dask, seen by polling the scheduler)
    assert sorted(begun["local"]) == sorted(begun["dask"]) == [0, 1]
    for a, b in zip(local, remote, strict=True):
        for key in ("status", "iterations", "objective_value", "verdict", "max_base_dev_m"):
            assert a[key] == b[key], key  # deterministic solves: bit-identical numbers
    with (
        np.load(tmp_path / "local" / "MTB3a" / "solution.npz") as x,
        np.load(tmp_path / "dask" / "MTB3a" / "solution.npz") as y,
    ):
        assert np.array_equal(x["qpos"], y["qpos"])


@pytest.mark.slow
def test_sweep_cli_writes_report(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--examples", "MPA1a,MTC3a", "--out", str(out), "--workers", "1"]) == 0
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["name"] for r in rows] == ["MPA1a", "MTC3a"]
    assert all(r["verdict"] == "realisable" for r in rows)
    # the unpowered flight solved for the same objective: never better than power's optimum 0
    # for MPA1a (power), a few 1e-4 worse than ours for MTC3a (the springs' small gain)
    gain = float(rows[1]["unpowered_objective"]) / float(rows[1]["objective_value"]) - 1
    assert float(rows[0]["unpowered_objective"]) >= 0.0 and -1e-5 < gain < 1e-2, rows
    report = (out / "report.md").read_text()
    assert "## Where we differ from the thesis, and why" in report
    assert "| [MTC3a](MTC3a) | 8 | converged |" in report
    assert (out / "figures" / "MPA1_meshes.png").exists()
    assert "[2/2]" in capsys.readouterr().err  # progress
    assert main(["sweep", "--examples", "MPA1a", "--out", str(out)]) == 5  # refuses to overwrite
    assert main(["sweep", "--examples", "MPA9z", "--out", str(tmp_path / "x")]) == 2


@pytest.mark.slow
def test_a_sweep_with_reports_links_every_runs_page_and_shows_what_is_running(tmp_path, capsys):
    """--reports: each run folder gets report.html (with its verdict, covered by the folder's
    manifest) and the validation's figures, and report.md links each example to its page;
    stderr says which runs start and which are still running (two pool workers)."""
    import stc_mj
    from stc_mj.folders import read_manifest

    out = tmp_path / "sweep"
    args = ["sweep", "--examples", "MPA1a,MTB1a,MTC1a", "--out", str(out), "--reports"]
    assert main(args) == 0
    err = capsys.readouterr().err
    report = (out / "report.md").read_text()
    for name in ("MPA1a", "MTB1a", "MTC1a"):
        page = (out / name / "report.html").read_text()
        assert 'id="verdict">realisable<' in page
        assert (out / name / "deviation.png").is_file()
        assert "report.html" in (read_manifest(out / name) or {})["files"]
        stc_mj.load_run(out / name)  # the manifest verifies with the page in it
        assert f"| [{name}]({name}/report.html) |" in report
        assert f"[start] {name}" in err
    assert "; running: MPA1a, MTB1a" in err  # two workers: the second starts beside the first
    # without --reports the folders keep only the data (the speed of a plain sweep)
    assert main(["sweep", "--examples", "MPA1a", "--out", str(tmp_path / "plain")]) == 0
    assert not (tmp_path / "plain" / "MPA1a" / "report.html").exists()
    assert "| [MPA1a](MPA1a) |" in (tmp_path / "plain" / "report.md").read_text()


@pytest.mark.slow
def test_a_sweep_with_the_refine_check_reports_mesh_convergence(tmp_path, capsys):
    """sweep --refine-check: every example's row and report.md say how much the schedule and the
    motion move at twice the partitions, the same numbers as refine_check on the same solve
    (deterministic solves: to 1e-12), in validation.json too; --resume keeps them."""
    from stc_mj.validation.refine import refine_check

    out = tmp_path / "sweep"
    args = ["sweep", "--examples", "MPA1a,MTB1a", "--out", str(out), "--refine-check"]
    assert main([*args, "--workers", "1"]) == 0
    rows = {r["name"]: r for r in csv.DictReader((out / "results.csv").open())}
    for name in ("MPA1a", "MTB1a"):
        direct = refine_check(solve(example_problem(name)))
        r = rows[name]
        assert int(r["refine_partitions"]) == direct.partitions[1] == 16
        # results.csv keeps 4 significant digits
        assert float(r["refine_schedule_rms"]) == pytest.approx(direct.schedule_rms, rel=1e-3)
        assert float(r["refine_schedule_max"]) == pytest.approx(direct.schedule_max, rel=1e-3)
        assert (r["mesh_converged"] == "True") == direct.converged
    assert rows["MPA1a"]["mesh_converged"] == "True"  # the exact unpowered flight: 0 and 0
    report = (out / "report.md").read_text()
    assert "## Mesh convergence (`--refine-check`)" in report
    assert "| MPA1a | 8 -> 16 | 0% | 0% |" in report
    assert main([*args, "--resume"]) == 0
    kept = {r["name"]: r for r in csv.DictReader((out / "results.csv").open())}
    for name in rows:
        for key in ("refine_schedule_rms", "refine_schedule_max", "mesh_converged"):
            assert kept[name][key] == rows[name][key], (name, key)
    assert "[kept] MTB1a" in capsys.readouterr().err


def test_report_measures_how_little_the_springs_change_a_path():
    """The sweep report's answer to the thesis's unexplained observation: per path example, the
    springs' gain over the unpowered flight (relative), median and largest, and the examples
    where the unpowered flight is as good (their springs are solver noise)."""
    from stc_mj.thesis.report import _path_springs

    def row(name, ours, unpowered):
        return dict(name=name, example=name, objective="base_path", status="converged",
                    objective_value=ours, unpowered_objective=unpowered)  # fmt: skip

    rows = [row("MTB1a", 16.8360, 16.8359), row("MTB2a", 16.0, 16.0016), row("MTB3a", 10.0, 10.03)]
    text = _path_springs(rows)
    assert "a median 0.01% and at most 0.3% (MTB3a)" in text, text
    assert "in MTB1a the unpowered flight is as good or better" in text
    assert _path_springs([dict(rows[0], unpowered_objective="")]) == ""  # no reference: silent


def test_report_says_when_the_power_optima_are_exact():
    """The sweep report's power bullet counts the examples solved exactly at the lower bound
    (objective 0) and names the thesis's local minima; with any powered optimum it keeps the
    earlier wording."""
    from stc_mj.thesis.report import _power_difference

    row = {
        "objective": "power",
        "status": "converged",
        "thesis_objective": 0.09,
        "thesis_max_stiffness": 690.0,
        "max_stiffness": 0.0,
        "unpowered_exists": True,
    }
    rows = [row | {"objective_value": 0.0}, row | {"objective_value": 0.0}]
    text = _power_difference(rows, "default")
    assert "in 2/2 examples our optimum is exactly 0 W^2 s" in text and "690 N.m/rad" in text
    powered = _power_difference([row | {"objective_value": 1e-6}], "default")
    assert powered.startswith("- **Power (MPA)**: our optima are 1e-06-1e-06 W^2 s")
