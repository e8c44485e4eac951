"""The ``af`` command line itself: building every command's parser imports no science library, the help texts
are plain text with examples and help for every option, and stdout holds nothing but a command's own output."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from af_core import cli

AF = str(Path(sys.executable).parent / "af")
HEAVY = ("torch", "matplotlib", "pybullet", "numpy", "scipy", "cv2", "rclpy", "numba")

PROBE = """
import contextlib, io, json, sys
from af_core import cli
helps = [[name, "--help"] for name in cli.load_commands()] + [["bag", "info", "--help"], ["bag", "repair", "--help"]]
for argv in helps:
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli.main(argv) == 0, argv
print(json.dumps(sorted(m.split(".")[0] for m in sys.modules)))
"""


def test_no_command_parser_imports_a_science_library():
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120, check=True)
    loaded = set(json.loads(done.stdout))
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def _parsers() -> dict[str, argparse.ArgumentParser]:
    """Every command's parser (and the actions of ``af bag``) by its command line."""
    root = cli.build_parser(cli.load_commands())
    found = {"af": root}

    def walk(parser: argparse.ArgumentParser) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    found[sub.prog] = sub
                    walk(sub)

    walk(root)
    return found


def test_every_help_is_plain_text_with_examples_and_helps_every_option():
    parsers = _parsers()
    assert {"af trial", "af eval", "af bag info"} <= set(parsers)
    for prog, parser in parsers.items():
        text = parser.format_help()
        assert "``" not in text and "::" not in text, (prog, text)
        if prog.count(" ") == 1:  # a command: its description ends in examples of itself
            assert "Examples:\n  " in text and f"\n  {prog} " in text, prog
        for action in parser._actions:
            assert action.help, (prog, action.option_strings or action.dest)


def test_trial_and_perceive_take_the_same_positional_arguments():
    parsers = _parsers()
    for prog in ("af trial", "af perceive"):
        positional = [a.metavar for a in parsers[prog]._actions if not a.option_strings]
        assert positional == ["ACTION", "OBJECT"], prog
    assert cli.main(["trial", "--action", "push", "--object", "sphere"]) == 2


def test_help_is_the_only_output_of_every_command(capfd):
    for prog in _parsers():
        argv = [*prog.split()[1:], "--help"]
        assert cli.main(argv) == 0, argv
        out, err = capfd.readouterr()
        assert out.startswith(f"usage: {prog}"), (prog, out[:200])
        assert err == "", (prog, err)


def test_the_study_vocabulary_is_the_simulators():
    from af_core import study
    from af_sim import actions, trial

    assert tuple(actions.ACTIONS) == study.ACTIONS
    assert trial.STUDY_ACTIONS is study.STUDY_ACTIONS


def test_pybullet_banner_is_silenced():
    # A fresh interpreter, so that pybullet's C module greets on this import (through af_sim.bullet).
    code = "from af_sim import bullet; c = bullet.connect(); bullet.pybullet.disconnect(c); print('only this')"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout == "only this\n" and done.stderr == ""


@pytest.mark.parametrize("argv", [["trial", "--help"], ["experiment", "--help"], ["--help"]])
def test_installed_command_help_has_no_banner(argv):
    done = subprocess.run([AF, *argv], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.startswith("usage: af") and done.stderr == ""


COMPLETIONS = [
    ("af tr", {"train", "trial"}),
    ("af eval --sp", {"--split"}),
    ("af trial pu", {"push"}),
    ("af bag re", {"repair"}),
]


@pytest.mark.parametrize("line, expected", COMPLETIONS)
def test_shell_completion_offers_commands_options_and_names(line, expected, tmp_path):
    # argcomplete's protocol: the shell's line in COMP_LINE, the answer in a file (fd 8 for a real shell).
    answer = tmp_path / "completions"
    env = {
        **os.environ,
        "_ARGCOMPLETE": "1",
        "_ARGCOMPLETE_IFS": "\n",
        "_ARGCOMPLETE_STDOUT_FILENAME": str(answer),
        "COMP_LINE": line,
        "COMP_POINT": str(len(line)),
    }
    subprocess.run([AF], env=env, capture_output=True, timeout=60, check=False)
    assert {word.strip() for word in answer.read_text().split("\n") if word.strip()} == expected
