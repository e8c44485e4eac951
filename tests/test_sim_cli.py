"""``af trial`` through the real installed command: one JSON trial (stdout holds nothing else: no pybullet
banner), and clear one-line errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

AF = str(Path(sys.executable).parent / "af")


def af_trial(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([AF, "trial", *args], capture_output=True, text=True, timeout=120)


def test_json_trial_has_the_documented_fields():
    done = af_trial("push", "vertical_cylinder", "--angle", "-90", "--json")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("{") and done.stdout.count("\n") == 1, done.stdout[:200]
    result = json.loads(done.stdout)
    for key in (
        "action",
        "object",
        "angle_deg",
        "object_initial",
        "object_final",
        "effect",
        "object_tilt_deg",
        "grasped",
        "stamps",
        "hand",
        "study",
        "setting",
        "seed",
        "sample_period",
        "joint_names",
        "joints",
    ):
        assert key in result, key  # fmt: skip
    assert result["angle_deg"] == -90.0 and result["grasped"] is False
    assert len(result["hand"]) == len(result["stamps"]) == 21 and len(result["hand"][0]) == 3
    assert result["effect"][0] > 0.03
    assert len(result["joints"][0]) == len(result["joint_names"])


@pytest.mark.parametrize(
    "args, expected",
    [
        (["wave", "sphere"], "push, poke, move_away, bring_to_mouth"),
        (["push", "cube", "--study", "multi"], "vertical_cylinder, sphere, horizontal_cylinder"),
        (["push", "vertical_cylinder", "--angle", "-40"], "-105 to -75"),
        (["push", "vertical_cylinder", "--position", "0.9,0.3"], "within 0.1 m of (0.47, 0)"),
        (["poke", "sphere", "--study", "multi"], "push, move_away, bring_to_mouth, bring_left"),
        (["push", "sphere", "--study", "both"], "'single', 'multi'"),
    ],
)
def test_bad_input_exits_2_naming_the_accepted_values(args, expected):
    done = af_trial(*args)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert expected in done.stderr
    assert "Traceback" not in done.stderr and done.stdout == "" and done.stderr.count("\n") == 1


def test_help_names_the_options():
    done = af_trial("--help")
    assert done.returncode == 0 and "--angle" in done.stdout and "-90 puts P1 between robot and object" in done.stdout
    assert done.stdout.startswith("usage: af trial [-h]")
