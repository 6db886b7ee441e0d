"""Smoke test of the benchmark harness: bench/bench.py --quick runs, prints, writes its files.

Only the quick mode (1 repeat, smallest meshes; no sweep, no Drake) runs here, as a subprocess
so that its OMP_NUM_THREADS setting precedes numpy's import. Nothing about speed is asserted.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench.py"


def test_bench_quick_prints_summary_and_writes_results(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,  # a hang guard only, not a performance limit
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    for heading in (
        "== 1. backends",
        "== 2. IPOPT",
        "== 3. mesh scaling",
        "== 3b. growth",
        "== 4. coarse-to-fine",
        "== 5. breakdown",
        "== 8. the hopper hop",
        "== targets",
    ):
        assert heading in out, f"missing section {heading!r} in:\n{out}"
    assert "OMP_NUM_THREADS=1" in out
    assert "ratio mj/sym" in out

    with open(tmp_path / "bench.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    sections = {r["section"] for r in rows}
    assert {"1_backends", "2_slsqp", "3_scaling", "4_warm", "5_breakdown", "8_contact"} <= sections
    assert all(float(r["solve_s"]) > 0 for r in rows if r.get("solve_s"))
    assert any(r["solver"] == "slsqp" for r in rows)

    doc = json.loads((tmp_path / "bench.json").read_text())
    assert doc["summary"]["targets"], "the targets table is missing from the JSON"
    hop = doc["summary"]["8_contact"]  # the contact judge's settings, as chosen for the hop
    assert hop["verdict"] == "realisable" and 0 < hop["timeconst_s"] <= 0.025 / 5
    assert len(doc["raw"]) == len(rows)
    assert (tmp_path / "bench_scaling.png").stat().st_size > 0
