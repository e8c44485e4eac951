"""The held-out RMSE over the training epochs (thesis figure 13): recorded at the right epochs in the right shape,
falling on a learnable case, without changing a single training step; and its figure in the report."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from af_predictor.dataset import build_dataset
from af_predictor.layout import study_layout
from af_predictor.rmse_history import KEY, METRICS, rmse_history
from af_predictor.train import TrainConfig, held_out_epochs, train_study
from helpers import toy_records

torch.set_num_threads(1)
SEEDS = (7, 13)


@pytest.fixture(scope="module")
def toy():
    """The toy data set's training split and its held-out test split, both from the actor's view."""
    data = build_dataset(toy_records(trials_per_action=12), study_layout("single"), "ef", "sim")
    return data.training(), data.test()


def test_the_evaluated_epochs_are_every_nth_and_the_last():
    assert held_out_epochs(300, 100).tolist() == [100, 200, 300]
    assert held_out_epochs(250, 100).tolist() == [100, 200, 250]
    assert held_out_epochs(40, 100).tolist() == [40]


def test_the_history_has_one_row_per_evaluation_and_falls_on_a_learnable_case(toy):
    train, test = toy
    config = TrainConfig(epochs=240, batch_size=16, lr=3e-3, seeds=SEEDS)
    (trained,) = train_study([(train.X, train.Y)], config, held_out=[(test.X, test.Y)], every=20)
    epochs = list(range(20, 241, 20))
    assert trained.held_out_epochs.tolist() == epochs
    assert trained.held_out_mse.shape == (12, len(SEEDS), train.layout.n_outputs)
    history = rmse_history(trained.held_out_epochs, trained.held_out_mse, train.layout, len(test))
    assert history["epochs"] == epochs and history["windows"] == len(test)
    for key in METRICS:
        values = np.asarray(history[key])
        assert values.shape == (12, len(SEEDS)) and np.isfinite(values).all()
        # measured: angle 13.6 -> 2.1 deg, effect 22.0 -> 12.6 cm (mean over the seeds)
        assert values[-1].mean() < 0.7 * values[0].mean(), (key, values.mean(axis=1))
    # The last row is the trained ensemble's error on the held-out windows, in degrees and cm.
    from af_predictor.modelfile import PredictorModel
    from af_predictor.predict import member_outputs

    model = PredictorModel.from_training(trained, train.layout, "ef", "sim", train.sha256(), len(train), "fixed")
    outputs = member_outputs(model, test.X)
    angle = np.sqrt(((outputs[..., train.layout.angle.start] - test.Y[:, train.layout.angle.start]) ** 2).mean(1))
    effect = np.linalg.norm(outputs[..., train.layout.effect] - test.Y[:, train.layout.effect], axis=-1)
    np.testing.assert_allclose(history["angle_rmse_deg"][-1], angle, rtol=1e-4)
    np.testing.assert_allclose(history["effect_rmse_cm"][-1], 100 * np.sqrt((effect**2).mean(1)), rtol=1e-4)


def test_evaluating_held_out_windows_changes_no_training_step(toy):
    train, test = toy
    config = TrainConfig(epochs=30, batch_size=16, seeds=SEEDS)
    (plain,) = train_study([(train.X, train.Y)], config)
    (watched,) = train_study([(train.X, train.Y)], config, held_out=[(test.X, test.Y)], every=7)
    assert plain.held_out_mse is None
    for name, array in plain.ensemble.arrays().items():
        np.testing.assert_array_equal(array, watched.ensemble.arrays()[name], err_msg=name)
    np.testing.assert_array_equal(plain.loss, watched.loss)


def test_a_stack_records_only_the_data_sets_given_held_out_windows(toy):
    train, test = toy
    config = TrainConfig(epochs=10, batch_size=16, seeds=SEEDS)
    first, second = train_study([(train.X, train.Y)] * 2, config, held_out=[None, (test.X, test.Y)], every=5)
    assert first.held_out_mse is None and second.held_out_mse.shape == (2, len(SEEDS), train.layout.n_outputs)
    with pytest.raises(ValueError, match="held-out sets"):
        train_study([(train.X, train.Y)], config, held_out=[None, None])


def test_the_figure_draws_a_line_per_run_and_panel(tmp_path):
    from af_experiment.figures import plot_rmse_epochs, rmse_epochs_figure

    history = {"epochs": [100, 200, 300], "windows": 9}
    history |= {key: [[3.0, 2.0], [2.0, 1.5], [1.0, 1.2]] for key in METRICS}
    runs = [{"study": "multi", "setting": "fixed", "frame": f, "source": "sim", KEY: history} for f in ("af", "ef")]
    fig = rmse_epochs_figure(runs)
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 2]
    assert fig.axes[0].get_lines()[0].get_ydata().tolist() == [2.5, 1.75, 1.1]
    path = plot_rmse_epochs(runs, tmp_path / "rmse_epochs.png")
    assert path.is_file() and path.with_suffix(".svg").is_file()


def test_af_train_refuses_test_bags_that_hold_training_windows_or_a_learned_kind(tmp_path, capsys):
    from af_core import cli
    from helpers import trial_dicts, write_bag

    bag = tmp_path / "bag"
    write_bag(bag, trial_dicts())
    train = ["train", "--bags", str(bag), "--split", "train", "--epochs", "2", "--test-bags", str(bag)]
    assert cli.main([*train, "--frame", "ef", "--out", str(tmp_path / "ef.afm")]) == 2
    assert "holds training windows" in capsys.readouterr().err
    assert cli.main([*train, "--frame", "view-adaptive", "--out", str(tmp_path / "va.afm")]) == 2
    assert "not for view-adaptive" in capsys.readouterr().err
