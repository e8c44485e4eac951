"""The offline pipeline on real simulated trials: ``af train`` and ``af eval`` on af_sim trials, AF vs EF.

Small on purpose (20 trials per action, 300 epochs, two seeds): the thesis-size run is in docs/predictor.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from af_core import cli
from af_core.topics import REPORT_AXIS_DEG

torch.set_num_threads(1)
TRIALS_PER_ACTION = 20
SEPARABLE = ("push", "poke")
"""The simple actions, checked on their own as well: their windows differ by contact height, while the grasp
actions differ only by how their single spline bends towards the goal after P2."""


@pytest.fixture(scope="module")
def trials_file(tmp_path_factory):
    from af_sim.trial import STUDY_ACTIONS, TrialRunner, make_trial_spec

    path = tmp_path_factory.mktemp("trials") / "single.jsonl"
    with TrialRunner() as runner, path.open("w") as out:
        for a, action in enumerate(STUDY_ACTIONS["single"]):
            for i in range(TRIALS_PER_ACTION):
                spec = make_trial_spec(action, "vertical_cylinder", study="single", seed=100 * a + i)
                out.write(json.dumps(runner.run(spec).to_json()) + "\n")
    return path


@pytest.fixture(scope="module")
def results(trials_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    found = {}
    for frame in ("af", "ef"):
        model = out / f"{frame}.afmodel"
        train = ["train", "--trials", str(trials_file), "--frame", frame, "--out", str(model)]
        assert cli.main([*train, "--epochs", "300", "--batch-size", "16", "--seeds", "7,13"]) == 0
        assert cli.main(["eval", "--model", str(model), "--trials", str(trials_file), "--out", str(out / frame)]) == 0
        found[frame] = json.loads((out / frame / "results.json").read_text())
        assert (out / frame / "results.png").stat().st_size > 10_000
        # accuracy, angle and effect RMSE, accuracy over all trials and coverage; 4 actions; 13 viewpoints
        assert (out / frame / "results.csv").read_text().count("\n") == 1 + 5 * 4 * 13
    return found


def accuracy(results, action: str) -> list[float]:
    return results["accuracy"]["vertical_cylinder"][action]["mean"]


def test_af_recognises_separable_actions_from_every_viewpoint(results):
    for action in SEPARABLE:
        assert min(accuracy(results["af"], action)) >= 0.98, (action, accuracy(results["af"], action))
        errors = results["af"]["angle_rmse_deg"]["vertical_cylinder"][action]["mean"]
        assert max(errors) - min(errors) < 1e-3, "AF windows are the same from every viewpoint"


def test_af_accuracy_does_not_depend_on_the_viewpoint(results):
    for action in results["af"]["actions"]:
        values = accuracy(results["af"], action)
        assert max(values) - min(values) < 0.02, (action, values)


def test_ef_accuracy_falls_away_from_the_actors_viewpoint(results):
    at = REPORT_AXIS_DEG.index
    for action in SEPARABLE:
        values = accuracy(results["ef"], action)
        assert values[at(0)] >= 0.98, (action, values)
    mean_at = lambda deg: sum(accuracy(results["ef"], a)[at(deg)] for a in SEPARABLE) / 2  # noqa: E731
    assert mean_at(180) < mean_at(0) - 0.3, [mean_at(d) for d in REPORT_AXIS_DEG]


def test_af_recognises_every_action_from_every_viewpoint(results):
    for action in results["af"]["actions"]:
        assert min(accuracy(results["af"], action)) >= 0.98, (action, accuracy(results["af"], action))


def test_bad_command_input_exits_with_code_2(trials_file, tmp_path, capsys):
    foreign = tmp_path / "foreign.afmodel"
    foreign.write_text("{}")
    model, out = str(tmp_path / "m.afmodel"), str(tmp_path / "results")
    cases = [
        (["train", "--trials", str(tmp_path / "absent.jsonl"), "--frame", "af", "--out", model], "no such file"),
        (["train", "--trials", str(trials_file), "--frame", "af", "--source", "depth", "--out", model], "--bags"),
        (["train", "--trials", str(trials_file), "--frame", "af", "--epochs", "0", "--out", model], "integer >= 1"),
        (["eval", "--model", str(foreign), "--trials", str(trials_file), "--out", out], "not an af_predictor model"),
    ]
    for argv, message in cases:
        assert cli.main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv
    assert not (tmp_path / "m.afmodel").exists() and not (tmp_path / "results").exists()
    broken = tmp_path / "broken.jsonl"
    broken.write_text('{"hand": []}\n')
    assert cli.main(["train", "--trials", str(broken), "--frame", "af", "--out", str(tmp_path / "m")]) == 2
    assert "broken.jsonl:1: trial lacks ['object_initial'" in capsys.readouterr().err


def test_models_trained_together_are_the_models_trained_alone(trials_file, tmp_path):
    from af_predictor.commands.train_model import run_together
    from af_predictor.modelfile import load_model
    from af_predictor.predict import member_outputs

    options = ["--trials", str(trials_file), "--epochs", "30", "--batch-size", "16", "--seeds", "7,13"]
    argvs = [[*options, "--frame", f, "--out", str(tmp_path / f"{f}-together.afmodel")] for f in ("af", "ef")]
    assert run_together(argvs) == 0
    for frame in ("af", "ef"):
        alone = tmp_path / f"{frame}-alone.afmodel"
        assert cli.main(["train", *options, "--frame", frame, "--out", str(alone)]) == 0
        together, single = load_model(tmp_path / f"{frame}-together.afmodel"), load_model(alone)
        assert together.data_sha256 == single.data_sha256 and together.frame == frame
        X = np.random.default_rng(0).uniform(-0.2, 0.2, size=(50, together.layout.n_inputs))
        np.testing.assert_allclose(member_outputs(together, X), member_outputs(single, X), atol=1e-6)
