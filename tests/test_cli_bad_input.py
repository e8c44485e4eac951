"""Bad input to every ``af`` command: exit code 2 and one line on stderr naming the input, never a traceback.

Every registered command has rows in the table below (a command added without rows fails the coverage test).
The commands run in this process through ``af_core.cli.main``: each row fails in its checks, before anything
starts (no node, no simulation, no training), so the whole table takes a few seconds.
"""

from __future__ import annotations

import pytest

from af_core import cli

MISSING, FILE, DIR, BINARY, GARBAGE, NEW = "{missing}", "{file}", "{dir}", "{binary}", "{garbage}", "{new}"
UNWRITABLE = "/proc/af_unwritable/out"
"""A place no one can create anything in, root included."""
TRIAL = ["push", "vertical_cylinder"]
TRAIN = ["train", "--trials", FILE, "--frame", "af", "--out", NEW]
EVAL = ["eval", "--model", FILE, "--trials", FILE, "--out", NEW]

# argv, a text the one-line message must contain (the input it names or what was expected)
CASES: list[tuple[list[str], str]] = [
    (["--no-such-option"], "required: COMMAND"),
    (["env", "--no-such-option"], "af env: error: unrecognized arguments: --no-such-option"),
    (["no-such-command"], "invalid choice"),
    (["bag"], "required: ACTION"),
    (["bag", "info", MISSING], "no such directory"),
    (["bag", "info", FILE], "expected a bag directory or a .mcap file"),
    (["bag", "info", "{fake_mcap}"], "fake.mcap"),
    (["bag", "info", DIR], DIR),
    (["bag", "info", "{garbage_bag}"], "metadata.yaml"),
    (["bag", "repair", MISSING], "no such directory"),
    (["bag", "repair", DIR], DIR),
    (["bag", "export", MISSING, "--out", NEW], "no such directory"),
    (["bag", "export", DIR, "--out", NEW], DIR),
    (["bag", "export", "{garbage_bag}", "--out", NEW], "metadata.yaml"),
    (["bag", "export", DIR], "--out"),
    (["bag", "export", DIR, "--out", NEW, "--format", "xlsx"], "--format"),
    (["bag", "export", DIR, "--out", FILE], "exists"),
    (["topic"], "required: ACTION"),
    (["topic", "echo", "chatter"], "absolute topic name"),
    (["topic", "echo", "/af/x", "--count", "0"], "--count"),
    (["topic", "hz", "/af/x", "--window", "zero"], "--window"),
    (["topic", "hz", "/af/x", "--duration", "-1"], "--duration"),
    (["topic", "list", "--spin-time", "nan"], "finite"),
    (["node"], "required: ACTION"),
    (["node", "list", "--spin-time", "-2"], "--spin-time"),
    (["record", "--duration", "-1"], "--duration"),
    (["record", "--max-bag-size", "nan"], "finite"),
    (["record", "--duration", "ten"], "--duration"),
    (["record", "-o", FILE], "exists"),
    (["record", "-o", UNWRITABLE], "cannot write"),
    (["replay", MISSING], "no such directory"),
    (["replay", FILE], "expected a directory"),
    (["replay", DIR], DIR),
    (["replay", "{garbage_bag}"], "metadata.yaml"),
    (["replay", DIR, "--rate", "-1"], "--rate"),
    (["replay", DIR, "--rate", "inf"], "finite"),
    (["replay", DIR, "--wait", "soon"], "--wait"),
    (["env", "--domain", "-1"], "0..232"),
    (["env", "--domain", "1000"], "0..232"),
    (["env", "--domain", "x"], "--domain"),
    (["graph", MISSING], "no such file"),
    (["graph", DIR], "expected a file"),
    (["graph", BINARY], BINARY),
    (["graph", GARBAGE], "not YAML"),
    (["graph", "{wrong_yaml}"], "ros__parameters"),
    (["graph", "--observers", "45"], "multiples of 30"),
    (["graph", "--observers", "inf"], "viewpoint"),
    (["graph", "--trials", "0"], "--trials"),
    (["graph", "--source", "radar"], "--source"),
    (["graph", "--model", MISSING], "does not exist"),
    (["graph", "--record", DIR], "exists"),
    (["up", BINARY], BINARY),
    (["up", "--observers", "nan"], "viewpoint"),
    (["up", "--model", DIR], "does not exist"),
    (["up", "--log-dir", FILE], "--log-dir"),
    (["up", "--foxglove", "0"], "--foxglove"),
    (["up", "--foxglove", "http"], "--foxglove"),
    (["graph", "--foxglove", "70000"], "1..65535"),
    (["graph", "--foxglove-host", ""], "foxglove_host"),
    (["smoke", "--count", "0"], "--count"),
    (["smoke", "--out", FILE], "--out"),
    (["smoke", "--out", UNWRITABLE], "cannot write"),
    (["trial", "wave", "sphere"], "push, poke"),
    (["trial", *TRIAL, "--angle", "inf"], "finite"),
    (["trial", *TRIAL, "--angle", "left"], "--angle"),
    (["trial", *TRIAL, "--position", "nan,0"], "--position"),
    (["trial", *TRIAL, "--position", "1"], "--position"),
    (["trial", *TRIAL, "--seed", "-1"], "--seed"),
    (["trial", *TRIAL, "--study", "both"], "--study"),
    (["trial", "--action", "push", "--object", "sphere"], "af trial: error: unrecognized arguments: --action"),
    (["perceive", "push", "cube"], "vertical_cylinder, sphere"),
    (["perceive", *TRIAL, "--viewpoints", "45"], "multiples of 30"),
    (["perceive", *TRIAL, "--downsample", "0"], "--downsample"),
    (["perceive", *TRIAL, "--downsample", "64"], "1..32"),
    (["perceive", *TRIAL, "--source", "radar"], "--source"),
    (["perceive", *TRIAL, "--perception", "oracle"], "--perception"),
    (["perceive", *TRIAL, "--sensor", "lidar"], "--sensor"),
    (["perception-errors", "--trials", "0", "--out", NEW], "--trials"),
    (["perception-errors", "--sensor", "lidar", "--out", NEW], "--sensor"),
    (["perception-errors", "--actions", "wave", "--out", NEW], "wave"),
    (["perception-errors", "--viewpoints", "1e999", "--out", NEW], "viewpoint"),
    (["perception-errors", "--out", FILE], "--out"),
    (["perception-errors", "--out", UNWRITABLE], "cannot write"),
    (["train", "--trials", MISSING, "--frame", "af", "--out", NEW], "no such file"),
    (["train", "--trials", DIR, "--frame", "af", "--out", NEW], "expected a file"),
    (["train", "--trials", BINARY, "--frame", "af", "--out", NEW], BINARY),
    (["train", "--trials", GARBAGE, "--frame", "af", "--out", NEW], GARBAGE),
    (["train", "--bags", FILE, "--frame", "af", "--out", NEW], "expected a directory"),
    (["train", "--bags", DIR, "--frame", "af", "--out", NEW], DIR),
    (["train", "--bags", DIR, "--trials", FILE, "--frame", "af", "--out", NEW], "not allowed with"),
    (["train", "--trials", FILE, "--frame", "xyz", "--out", NEW], "--frame"),
    (["train", "--trials", FILE, "--frame", "af,ef", "--out", NEW], "--frame"),
    ([*TRAIN[:-1], FILE], "exists"),
    ([*TRAIN[:-1], DIR], "directory"),
    ([*TRAIN[:-1], UNWRITABLE], "cannot write"),
    ([*TRAIN, "--epochs", "0"], "--epochs"),
    ([*TRAIN, "--lr", "nan"], "finite"),
    ([*TRAIN, "--lr", "0"], "--lr"),
    ([*TRAIN, "--seeds", "a,b"], "integers"),
    ([*TRAIN, "--hidden", ","], "--hidden"),
    ([*TRAIN, "--split", "train", "--split-seed", "3"], "--split-seed"),
    ([*TRAIN, "--split", "test"], "--split"),
    ([*TRAIN, "--source", "depth"], "--bags"),
    ([*TRAIN, "--test-bags", MISSING], "no such directory"),
    ([*TRAIN, "--test-every", "0"], "--test-every"),
    ([*TRAIN, "--test-every", "50"], "without --test-bags"),
    (["eval", "--model", MISSING, "--trials", FILE, "--out", NEW], "no such file"),
    (["eval", "--model", DIR, "--trials", FILE, "--out", NEW], "expected a file"),
    (["eval", "--model", BINARY, "--trials", FILE, "--out", NEW], BINARY),
    (["eval", "--model", GARBAGE, "--trials", FILE, "--out", NEW], GARBAGE),
    ([*EVAL[:-1], FILE], "--out"),
    ([*EVAL[:-1], UNWRITABLE], "cannot write"),
    ([*EVAL, "--split", "train"], "--split"),
    (["report", MISSING], "has no results.json"),
    (["report", FILE], "has no results.json"),
    (["report", "{garbage_results}"], "not the results file"),
    (["experiment", "--profile", "huge"], "--profile"),
    (["experiment", "--train-trials", "0"], "--train-trials"),
    (["experiment", "--epochs", "-5"], "--epochs"),
    (["experiment", "--sources", "radar"], "--sources"),
    (["experiment", "--frames", "af,xyz"], "--frames"),
    (["experiment", "--frames", ","], "--frames"),
    (["experiment", "--observers", "90"], "actor's viewpoint 0"),
    (["experiment", "--actions", "wave"], "wave"),
    (["experiment", "--out", FILE], "--out"),
    (["experiment", "--out", UNWRITABLE], "cannot write"),
]


@pytest.fixture
def inputs(tmp_path) -> dict[str, str]:
    """The placeholders of the table: a missing path, a text file, an empty directory, binary and garbage
    files, a new path, a bag directory whose metadata.yaml is binary, a YAML file of the wrong shape."""
    (tmp_path / "file.txt").write_text("an existing file\n")
    (tmp_path / "dir").mkdir()
    (tmp_path / "binary.bin").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "garbage.txt").write_text("{{{ this is: [not, valid\n")
    bag = tmp_path / "garbage_bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_bytes(b"\xff\xfe\x00garbage")
    fake_mcap = tmp_path / "fake.mcap"
    fake_mcap.write_bytes(b"\x89MCAP0\r\n not really")
    (tmp_path / "wrong.yaml").write_text("sim_node: 3\n")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "results.json").write_text('{"runs": 3}')
    return {
        MISSING: str(tmp_path / "absent"),
        FILE: str(tmp_path / "file.txt"),
        DIR: str(tmp_path / "dir"),
        BINARY: str(tmp_path / "binary.bin"),
        GARBAGE: str(tmp_path / "garbage.txt"),
        NEW: str(tmp_path / "new" / "out"),
        "{garbage_bag}": str(bag),
        "{fake_mcap}": str(fake_mcap),
        "{wrong_yaml}": str(tmp_path / "wrong.yaml"),
        "{garbage_results}": str(tmp_path / "results"),
    }


def test_every_command_has_bad_input_rows():
    covered = {argv[0] for argv, _ in CASES}
    assert set(cli.load_commands()) <= covered, sorted(set(cli.load_commands()) - covered)


def test_bad_input_exits_2_with_one_line(inputs, capsys):
    failures = []
    for template, expected in CASES:
        argv = [inputs.get(arg, arg) for arg in template]
        code = cli.main(argv)
        out, err = capsys.readouterr()
        lines = err.strip().splitlines()
        wanted = inputs.get(expected, expected)
        if code != 2 or len(lines) != 1 or wanted not in lines[0] or "Traceback" in err or out:
            failures.append(f"af {' '.join(argv)}: exit {code}, stdout {out[:100]!r}, stderr {err[-400:]!r}")
    assert not failures, "\n".join(failures)
