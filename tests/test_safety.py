"""Nothing lost, nothing executed: a scenario file is data, and run folders survive faults,
races and a careless --overwrite. Real processes and real files throughout."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from stc_mj.cli import main

STC_MJ = [sys.executable, "-m", "stc_mj.cli"]


def _scenario(folder: Path, extra: str = "", name: str = "safe") -> Path:
    text = subprocess.run(
        [*STC_MJ, "examples", "--export", "MPA1a"], capture_output=True, text=True, check=True
    ).stdout
    text = text.replace('name = "MPA1a"', f"name = {json.dumps(name)}", 1) + extra
    path = folder / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("option", "message"),
    [
        ('hsllib = "evil.so"', "solver.ipopt.hsllib: not an accepted IPOPT option"),
        ('pardisolib = "evil.so"', "not an accepted IPOPT option"),
        ('linear_solver = "ma57"', "expected one of mumps, got 'ma57'"),
        ('output_file = "VICTIM"', "solver.ipopt.output_file: not an accepted IPOPT option"),
        ('option_file_name = "VICTIM"', "not an accepted IPOPT option"),
        ("mu_inti = 1e-9", "did you mean 'mu_init'"),
        ("mu_init = -1.0", r"expected a number in \(0, inf\), got -1.0"),
        ('print_level = "loud"', "expected a number, got 'loud'"),
    ],
)
def test_scenario_ipopt_options_cannot_load_code_or_write_files(tmp_path, capsys, option, message):
    """[solver.ipopt] is an allow-list of numerical options: hsllib loaded and ran a library,
    output_file truncated an existing file. Now a one-line exit 2, the file untouched."""
    victim = tmp_path / "VICTIM"
    victim.write_text("precious\n")
    (tmp_path / "evil.so").write_bytes(b"not a library")
    scenario = _scenario(tmp_path, f"\n[solver.ipopt]\n{option.replace('VICTIM', str(victim))}\n")
    code = main(["solve", "--scenario", str(scenario), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert victim.read_text() == "precious\n"
    assert not (tmp_path / "run").exists()


def test_command_line_ipopt_options_are_checked_too(tmp_path, capsys):
    code = main(["solve", "--example", "MPA1a", "--out", str(tmp_path / "r"), "--ipopt",
                 "hsllib=evil.so"])  # fmt: skip
    assert code == 2
    assert "ipopt.hsllib: not an accepted IPOPT option" in capsys.readouterr().err
