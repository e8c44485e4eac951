"""The live view of ``af up``: AF beside EF with two models, and a terminal that the nodes' count lines do not
drown (they go to the log files there). No terminal and no ROS needed: the table and the console are tested as
functions of what arrived."""

from __future__ import annotations

import io
import os

import pytest

from af_core import launcher
from af_core.launcher import Console
from af_core.launcher.live import LiveState


def test_two_models_show_side_by_side_af_first_with_their_own_accuracy():
    state = LiveState([0, 180], predictions=True)
    state.truth.update({1: "push", 2: "bring_left"})
    state.on_prediction(0, 1, "ef", "push", 0.9)  # EF arrives first: still shown right of AF
    state.on_prediction(0, 1, "af", "push", 1.0)
    state.on_prediction(180, 1, "af", "push", 1.0)
    state.on_prediction(180, 1, "ef", "poke", 0.6)
    state.on_prediction(180, 2, "af", "bring_left", 0.8)
    state.on_prediction(180, 2, "ef", "bring_right", 0.7)
    head, first, second = state.table()
    assert head.index("AF recognised") < head.index("EF recognised")
    assert first.split() == ["observer_0", "1", "push", "|", "push", "1.00", "1.00", "(1/1)", "|", "push", "0.90",
                             "1.00", "(1/1)"]  # fmt: skip
    assert second.split() == ["observer_180", "2", "bring_left", "|", "bring_left", "0.80", "1.00", "(2/2)", "|",
                              "bring_right", "0.70", "0.00", "(0/2)"]  # fmt: skip
    # The columns line up: each frame's group starts at the same place in every row.
    assert {row.index("|") for row in state.table()} == {head.index("|")}
    assert state.plain()[-1] == (
        "observer_180 EF: trial 2 recognised bring_right (confidence 0.70), true bring_left, accuracy 0.00 (0/2)"
    )


def test_one_model_and_no_model():
    state = LiveState([0], predictions=True)
    assert state.table()[1].split() == ["observer_0", "-", "-", "|", "-", "-", "-"]
    state.truth[3] = "push"
    state.on_prediction(0, 3, "af", "push", 1.0)
    assert "AF recognised" in state.table()[0] and "EF" not in state.table()[0]
    windows = LiveState([0, -90], predictions=False)
    windows.windows[-90] += 2
    assert windows.table()[2].split() == ["observer_m90", "2"]


def test_two_models_of_one_frame_count_each_trial_once_and_say_so():
    state = LiveState([0], predictions=True)
    state.truth[1] = "push"
    state.on_prediction(0, 1, "af", "push", 1.0)
    state.on_prediction(0, 1, "af", "poke", 1.0)
    assert state.shared == {"af"} and state.counted((0, "af")) == (1, 1)


def test_early_predictions_are_refined_and_the_accuracy_counts_each_trial_once_by_its_most_samples():
    state = LiveState([0], predictions=True)
    state.truth.update({1: "push", 2: "poke"})
    for samples, action in ((1, "poke"), (2, "poke"), (3, "push"), (4, "push"), (5, "push")):
        state.on_prediction(0, 1, "af", action, 0.5 + samples / 10, samples)
        assert state.table()[1].split()[4] == action  # the newest refinement is shown
    assert state.shared == set() and state.counted((0, "af")) == (1, 1)
    state.on_prediction(0, 2, "af", "poke", 0.6, 1)
    state.on_prediction(0, 2, "af", "push", 0.9, 5)
    assert state.counted((0, "af")) == (1, 2) and state.plain()[-1].endswith("accuracy 0.50 (1/2)")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


INFO = "[INFO] [1765999999.1] [af_transformer]: counts: windows_published=28"
WARN = "[WARN] [1765999999.2] [af_predictor]: no prediction for trial 4 on observer_0: non-finite"


def test_on_a_terminal_the_count_lines_stay_in_the_log_files_and_warnings_still_show():
    terminal = _Terminal()
    console = Console(terminal)
    console.show(["observer  windows", "observer_0  1"], [])
    for line in (INFO, WARN, "Traceback (most recent call last):"):
        console.node_line("af_transformer", line)
    text = terminal.getvalue()
    assert "counts:" not in text and "no prediction for trial 4" in text and "Traceback" in text
    assert text.rstrip().endswith("observer_0  1"), "the table is not redrawn at the bottom"
    piped = io.StringIO()
    Console(piped).node_line("af_transformer", INFO)
    assert "counts:" in piped.getvalue(), "a pipe or file gets every line"


def test_model_option_takes_two_files_twice_or_as_a_pair(tmp_path):
    af, ef = tmp_path / "af.afm", tmp_path / "ef.afm"
    af.write_bytes(b"x")
    ef.write_bytes(b"x")
    for value in ([str(af), str(ef)], f"{af},{ef}"):
        graph = launcher.build_graph(launcher.GraphDescription.from_file(None, {"observers": "0", "model": value}))
        predictors = [n for n in graph.nodes if n.kind == "predictor"]
        assert [n.name for n in predictors] == ["af_predictor", "af_predictor_2"]
        assert [n.parameters["model_path"] for n in predictors] == [str(af.resolve()), str(ef.resolve())]
    with pytest.raises(launcher.ConfigError, match="at most 2 model files"):
        launcher.build_graph(launcher.GraphDescription.from_file(None, {"model": [str(af), str(ef), str(af)]}))
    with pytest.raises(launcher.ConfigError, match="does not exist"):
        launcher.build_graph(
            launcher.GraphDescription.from_file(None, {"model": [str(af), str(tmp_path / "none.afm")]})
        )


def test_a_console_that_is_gone_does_not_stop_the_launcher():
    # af up's console is a pipe to af experiment; killed, the pipe breaks, and the launcher must still stop its graph.
    class Gone(io.StringIO):
        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

    console = Console(Gone())
    console.say("[launcher] stopping sim_node (pid 1)")
    console.show(["observer  windows"], ["observer_0: 1 windows"])
    console.node_line("sim_node", "[WARN] late")
    assert not console.tty and console.stream.name == os.devnull
