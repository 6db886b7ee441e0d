"""What `stc-mj check` reports: one line per case, a summary, JUnit XML (the schema Jenkins,
GitLab, GitHub Actions' reporters and Azure read: testsuites > testsuite > testcase, with
tests, failures, errors and time), and a JSON report.
"""

from __future__ import annotations

import datetime
import json
import math
import socket
import xml.etree.ElementTree as ET
from typing import Any

from .. import __version__

SUITE = "stc-mj check"
JSON_KIND = "check"


def case_state(row: dict[str, Any]) -> str:
    """The case's state: "passed", "failed" (an expectation missed) or "error" (not run)."""
    if row.get("status") == "error":
        return "error"
    return "passed" if row.get("passed") else "failed"


def missed(row: dict[str, Any]) -> list[str]:
    """The messages of the expectations the case missed."""
    return [c["message"] for c in row.get("checks", []) if not c["passed"]]


def case_line(row: dict[str, Any]) -> str:
    """One line: PASS/FAIL/ERROR, the name, status and verdict, what missed, the time."""
    state = case_state(row)
    tag = {"passed": "PASS", "failed": "FAIL", "error": "ERROR"}[state]
    if state == "error":
        return f"{tag} {row['name']}: {row.get('error', '')} ({row.get('wall_s', 0.0):.1f} s)"
    text = (
        f"{tag} {row['name']}: {row['status']}, {row['verdict']} (max "
        f"{row['max_position_deviation_m']:.3g} m, {row['max_angle_deviation_deg']:.3g} deg; "
        f"{row['iterations']} iterations)"
    )
    if state == "failed":
        text += " - " + "; ".join(missed(row))
    base = row.get("baseline")
    if base and base.get("missing"):
        text += " [no baseline run]"
    elif base and "max_position_m" in base:
        text += f" [baseline: {_num(base['max_position_m'])} m, {_num(base['max_angle_deg'])} deg]"
    return text + f" ({row.get('wall_s', 0.0):.1f} s)"


def _num(x: Any) -> str:
    return "inf" if x is None else f"{x:.3g}"


def counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    """How many cases passed, failed and could not run."""
    states = [case_state(r) for r in rows]
    return {
        "tests": len(rows),
        "passed": states.count("passed"),
        "failures": states.count("failed"),
        "errors": states.count("error"),
    }


def summary_line(rows: list[dict[str, Any]], wall: float) -> str:
    """'check: 4 cases in 12.3 s; 3 passed, 1 failed, 0 errors'."""
    c = counts(rows)
    return (
        f"check: {c['tests']} cases in {wall:.1f} s; {c['passed']} passed, {c['failures']} "
        f"failed, {c['errors']} errors"
    )


def junit_xml(rows: list[dict[str, Any]], wall: float) -> bytes:
    """The JUnit XML document: one testcase per scenario; a missed expectation is a failure
    whose message lists what missed (with the numbers) and whose text adds the verdict's
    reasons; a case that could not run is an error with its traceback."""
    c = counts(rows)
    attrs = {
        "tests": str(c["tests"]),
        "failures": str(c["failures"]),
        "errors": str(c["errors"]),
        "skipped": "0",
        "time": f"{wall:.3f}",
    }
    root = ET.Element("testsuites", {"name": SUITE} | attrs)
    suite = ET.SubElement(
        root,
        "testsuite",
        {"name": SUITE}
        | attrs
        | {
            "timestamp": datetime.datetime.now().replace(microsecond=0).isoformat(),
            "hostname": socket.gethostname(),
        },
    )
    for row in rows:
        case = ET.SubElement(
            suite,
            "testcase",
            {
                "name": str(row["name"]),
                "classname": str(row.get("classname", row["name"])),
                "file": str(row.get("file", "")),
                "time": f"{row.get('wall_s', 0.0):.3f}",
            },
        )
        state = case_state(row)
        if state == "failed":
            lines = missed(row)
            fail = ET.SubElement(
                case, "failure", {"message": "; ".join(lines), "type": "ExpectationMissed"}
            )
            fail.text = "\n".join(lines + [f"verdict reason: {r}" for r in row.get("reasons", [])])
        elif state == "error":
            err = ET.SubElement(
                case, "error", {"message": str(row.get("error", "")), "type": "CaseError"}
            )
            err.text = str(row.get("traceback", row.get("error", "")))
        if state != "error":
            out = ET.SubElement(case, "system-out")
            out.text = "\n".join(ch["message"] for ch in row.get("checks", []))
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def json_report(rows: list[dict[str, Any]], wall: float, settings: dict[str, Any]) -> bytes:
    """The JSON report: the tool, the settings, the counts and every case's row."""
    data = {
        "tool": "stc_mj",
        "kind": JSON_KIND,
        "version": __version__,
        "settings": settings,
        "wall_s": wall,
        "summary": counts(rows),
        "passed": all(case_state(r) == "passed" for r in rows),
        "cases": [{k: v for k, v in r.items() if k != "traceback"} for r in rows],
    }
    return (json.dumps(_finite(data), indent=1, allow_nan=False) + "\n").encode()


def _finite(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
