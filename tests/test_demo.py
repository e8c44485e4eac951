"""The README's main job on a miniature profile: the real graph, recorded, trained and evaluated."""

import json
import math
import subprocess
import sys
from pathlib import Path

from af_core.topics import REPORT_AXIS_DEG

AF = str(Path(sys.prefix) / "bin" / "af")


def test_miniature_demo_runs_the_graph_and_reports(tmp_path):
    out = tmp_path / "demo"
    argv = [
        AF,
        "demo",
        "--out",
        str(out),
        "--trials-per-combination",
        "3",
        "--observers",
        "0,180",
        "--epochs",
        "50",
        "--seeds",
        "7",
    ]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "| AF | sim |" in result.stdout and "| EF | sim |" in result.stdout
    # The bag holds what the graph did: 45 trials (five actions, three objects, three each), two observers.
    info = subprocess.run([AF, "bag", "info", str(out / "bag")], capture_output=True, text=True, check=True).stdout
    assert "/af/trial_events" in info and "/af/observer_180/window" in info
    for frame in ("af", "ef"):
        results = json.loads((out / f"eval_{frame}" / "results.json").read_text())
        assert results["frame"] == frame and results["seeds"] == [7]
        assert len(results["objects"]) == 3 and len(results["actions"]) == 5
        cell = results["accuracy"]["sphere"]["push"]["mean"]
        assert len(cell) == len(REPORT_AXIS_DEG)
        seen = [cell[REPORT_AXIS_DEG.index(v)] for v in (0, 180)]
        assert all(v is not None and 0.0 <= v <= 1.0 and not math.isnan(v) for v in seen)
    report = (out / "report.md").read_text()
    assert "AF against EF" in report and "| AF |" in report


def test_demo_refuses_bad_input(tmp_path):
    cases = [
        (["--trials-per-combination", "2"], "at least 3"),
        (["--observers", "90,180"], "viewpoint 0"),
        (["--observers", "45"], "viewpoint"),
    ]
    for extra, message in cases:
        result = subprocess.run([AF, "demo", "--out", str(tmp_path / "x"), *extra], capture_output=True, text=True)
        assert result.returncode == 2 and message in result.stderr, (extra, result.stderr)
        assert "Traceback" not in result.stderr
