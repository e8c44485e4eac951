"""The predictor library: layout, data set, the ensemble's equivalence to lone training, model files, metrics."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

from af_core.topics import REPORT_AXIS_DEG
from af_predictor.dataset import TEST, TRAIN, assign_splits, build_dataset, encode, records_from_messages
from af_predictor.evaluate import evaluate, member_metrics, sample_scores
from af_predictor.layout import Layout, study_layout
from af_predictor.model import Ensemble, MinMaxScaler
from af_predictor.modelfile import ModelFileError, load_model, read_model_file, save_model
from af_predictor.predict import member_outputs, predict_window
from af_predictor.train import TrainConfig, train_ensemble, train_reference, train_study
from helpers import toy_model, toy_records

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def trained():
    return toy_model()


def test_thesis_layouts_have_the_thesis_sizes_and_round_trip_through_json():
    single, multi = study_layout("single"), study_layout("multi")
    assert (single.n_inputs, single.n_outputs) == (15, 11)
    assert (multi.n_inputs, multi.n_outputs) == (18, 12)
    assert multi.output_names[multi.angle][0] == "angle_deg"
    assert Layout.from_json(multi.to_json()) == multi
    bad = json.loads(multi.to_json()) | {"output_names": ["x"] * 12}
    with pytest.raises(ValueError, match="output_names"):
        Layout.from_dict(bad)


def test_encode_places_the_object_one_hot_and_rejects_bad_windows():
    layout = study_layout("multi")
    x = encode(layout, np.ones((5, 3)), "horizontal_cylinder")
    assert x[:15].tolist() == [1.0] * 15 and x[15:].tolist() == [0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match=r"shape \(4, 3\)"):
        encode(layout, np.ones((4, 3)), "sphere")
    with pytest.raises(ValueError, match="non-finite"):
        encode(layout, np.full((5, 3), np.nan), "sphere")
    with pytest.raises(ValueError, match="unknown object type 'cube'"):
        encode(layout, np.ones((5, 3)), "cube")


def test_splits_follow_the_thesis_per_action_and_object():
    trials = {i: ("push" if i < 100 else "poke", "sphere") for i in range(200)}
    multi = assign_splits(trials, "multi")
    assert [i for i in range(200) if multi[i] == TEST] == [*range(20), *range(100, 120)]
    single = assign_splits(trials, "single", seed=3)
    assert sum(single[i] == TEST for i in range(100)) == sum(single[i] == TEST for i in range(100, 200)) == 20
    assert single != assign_splits(trials, "single", seed=4)
    assert single == assign_splits(trials, "single", seed=3)


def test_training_data_is_the_actors_view_of_the_training_split():
    data = build_dataset(toy_records(viewpoints=(0, 30, 180)), study_layout("single"), "ef", "sim")
    train, test = data.training(), data.test()
    assert set(train.viewpoint_deg) == {0} and set(train.split) == {TRAIN}
    assert set(test.viewpoint_deg) == {0, 30, 180} and set(test.split) == {TEST}
    assert not set(train.trial_id) & set(test.trial_id)
    assert len(train) + len(test) // 3 == 80


def test_records_from_messages_rotate_the_world_effect_into_the_window_frame():
    ring = lambda x, y, z: {"x": x, "y": y, "z": z}  # noqa: E731
    window = {
        "trial_id": 4, "viewpoint_deg": 90, "frame_kind": "af", "source": "sim",
        "hand": [ring(0.1 * i, 0.0, 0.05) for i in range(5)],
        # AF axes in the observer frame: x along the observer's -y (the world +x seen from 90 degrees).
        "x_axis": ring(0.0, -1.0, 0.0), "y_axis": ring(1.0, 0.0, 0.0), "z_axis": ring(0.0, 0.0, 1.0),
    }  # fmt: skip
    end = {
        "event": 1, "trial_id": 4, "action": "push", "object_type": "vertical_cylinder", "action_angle_deg": -90.0,
        "effect": ring(0.1, 0.0, 0.0), "object_initial_pose": {"position": ring(0.47, 0.0, 1.08)},
    }  # fmt: skip
    start = dict(end, event=0, effect=ring(0.0, 0.0, 0.0))
    orphan = dict(window, trial_id=5)
    records, dropped = records_from_messages([window, orphan], [start, end])
    assert dropped == {"no END event": 1}
    (record,) = records
    np.testing.assert_allclose(record.effect, [0.1, 0.0, 0.0], atol=1e-12)
    assert record.hand.shape == (5, 3) and record.angle_deg == -90.0
    np.testing.assert_allclose(record.object_position, [0.47, 0.0, 1.08])


def test_scaler_maps_training_range_to_unit_interval_and_back():
    data = np.array([[0.0, 5.0, 2.0], [10.0, 5.0, 4.0]])
    scaler = MinMaxScaler.fit(data)
    np.testing.assert_allclose(scaler.transform(data), [[0, 0, 0], [1, 0, 1]])
    np.testing.assert_allclose(scaler.inverse(scaler.transform(data)), data, atol=1e-6)


def test_ensemble_member_initialisation_is_the_nn_linear_default_of_its_seed():
    ensemble = Ensemble(15, 11, seeds=(7, 845))
    torch.manual_seed(845)
    lone = torch.nn.Sequential(
        torch.nn.Linear(15, 16), torch.nn.ReLU(), torch.nn.Linear(16, 16), torch.nn.ReLU(),
        torch.nn.Linear(16, 16), torch.nn.ReLU(), torch.nn.Linear(16, 11),
    )  # fmt: skip
    for name, value in lone.state_dict().items():
        assert torch.equal(ensemble.member_state(1)[name], value), name


def _regression_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 15))
    return X, np.concatenate([np.tanh(X[:, :3]), np.eye(4)[rng.integers(0, 4, n)], X[:, 3:7]], axis=1)


def _assert_members_equal_lone_training(trained, X, Y, config) -> None:
    xs, ys = trained.x_scaler.transform(X), trained.y_scaler.transform(Y)
    for index, seed in enumerate(config.seeds):
        lone = train_reference(xs, ys, seed, config).state_dict()
        member = trained.ensemble.member_state(index)
        for name, value in lone.items():
            torch.testing.assert_close(member[name], value, rtol=1e-5, atol=1e-6, msg=f"seed {seed} {name}")


@pytest.mark.parametrize("batch_size", [64, 7])
def test_every_ensemble_member_equals_its_seed_trained_alone(batch_size):
    X, Y = _regression_data(150, 1)
    config = TrainConfig(epochs=4, batch_size=batch_size, seeds=(7, 13, 357))
    trained = train_ensemble(X, Y, config)
    _assert_members_equal_lone_training(trained, X, Y, config)
    # The members really differ (a broken ensemble that trains one network ten times would also "match" seed 7).
    first, second = (trained.ensemble.member_state(i)["0.weight"] for i in (0, 1))
    assert not torch.allclose(first, second)


@pytest.mark.parametrize("batch_size", [64, 7])
def test_a_study_trained_as_one_stack_equals_each_seed_alone_on_its_own_data(batch_size):
    # Sizes chosen so that the groups differ in batches per epoch (3, 2, 1 at batch 64) and in the size of the
    # last batch: a member without a batch at a step must not be stepped, a short batch must not be padded into
    # the loss, and each group must read only its own rows.
    datasets = [_regression_data(150, 1), _regression_data(100, 2), _regression_data(47, 3)]
    config = TrainConfig(epochs=4, batch_size=batch_size, seeds=(7, 13, 357))
    study = train_study(datasets, config)
    assert len(study) == 3
    for (X, Y), trained in zip(datasets, study, strict=True):
        _assert_members_equal_lone_training(trained, X, Y, config)
        alone = train_ensemble(X, Y, config)
        np.testing.assert_allclose(trained.loss, alone.loss, rtol=1e-5, atol=1e-7)
    first, second = (trained.ensemble.member_state(0)["0.weight"] for trained in study[:2])
    assert not torch.allclose(first, second)


def test_a_study_refuses_data_sets_of_different_layouts():
    X, Y = _regression_data(20, 1)
    with pytest.raises(ValueError, match="same input and output sizes"):
        train_study([(X, Y), (X[:, :12], Y)], TrainConfig(epochs=1))


def test_training_reduces_the_loss_and_learns_the_toy_actions(trained):
    model, data = trained
    assert model.extra["final_loss"] and max(model.extra["final_loss"]) < 0.05
    test0 = data.test().subset(data.test().viewpoint_deg == 0)
    scores = sample_scores(model.layout, member_outputs(model, test0.X), test0.Y)
    assert scores["correct"].mean() > 0.95


def test_model_file_round_trip(trained, tmp_path):
    model, data = trained
    path = save_model(model, tmp_path / "m.afmodel")
    loaded = load_model(path, expect_frame="ef", expect_source="sim", expect_study="single",
                        expect_objects=["vertical_cylinder"], expect_actions=["push"])  # fmt: skip
    np.testing.assert_array_equal(member_outputs(loaded, data.X), member_outputs(model, data.X))
    assert loaded.layout == model.layout and loaded.config == model.config and loaded.setting == "fixed"
    np.testing.assert_array_equal(loaded.x_scaler.lo, model.x_scaler.lo)
    header, _ = read_model_file(path)
    assert header["metadata"]["seeds"] == [7, 13, 26] and header["metadata"]["data_sha256"] == model.data_sha256


def test_loading_never_unpickles(trained, tmp_path, monkeypatch):
    model, _ = trained
    path = save_model(model, tmp_path / "m.afmodel")

    def forbidden(*args, **kwargs):
        raise AssertionError("model loading must not unpickle")

    for module, name in ((pickle, "loads"), (pickle, "load"), (pickle, "Unpickler"), (torch, "load")):
        monkeypatch.setattr(module, name, forbidden)
    load_model(path)
    # A pickle that would run code (here: create a file) disguised as a model file runs nothing and is refused.
    opened = tmp_path / "opened-by-the-payload"

    class Payload:
        def __reduce__(self):
            return (open, (str(opened), "w"))

    evil = tmp_path / "evil.afmodel"
    evil.write_bytes(pickle.dumps(Payload()))
    with pytest.raises(ModelFileError, match="not an af_predictor model file"):
        load_model(evil)
    assert not opened.exists()


def test_a_model_file_is_safetensors_with_the_metadata_in_its_header(trained, tmp_path):
    from safetensors import safe_open

    model, _ = trained
    path = save_model(model, tmp_path / "m.afmodel")
    with safe_open(str(path), framework="np") as stored:
        meta = stored.metadata()
        assert set(stored.keys()) == {"w0", "w1", "w2", "w3", "b0", "b1", "b2", "b3", "x_lo", "x_hi", "y_lo", "y_hi"}
        np.testing.assert_array_equal(stored.get_tensor("x_lo"), model.x_scaler.lo)
    assert (meta["format"], meta["version"], meta["frame"], meta["source"]) == ("af_predictor model", "2", "ef", "sim")
    assert json.loads(meta["layout"]) == model.layout.to_dict() and json.loads(meta["seeds"]) == [7, 13, 26]
    assert json.loads(meta["train_config"]) == model.config.to_dict() and meta["data_sha256"] == model.data_sha256
    assert json.loads(meta["extra"])["n_train"] == model.extra["n_train"]


def test_a_model_file_of_the_first_format_says_what_to_do(tmp_path):
    old = tmp_path / "old.afmodel"
    old.write_bytes(b"AFMODEL\0" + (2).to_bytes(8, "little") + b"{}")
    with pytest.raises(ModelFileError, match="old format .*: train it again with 'af train'"):
        load_model(old)


def test_truncated_corrupt_and_missing_files_give_clear_errors(trained, tmp_path):
    model, _ = trained
    raw = save_model(model, tmp_path / "m.afmodel").read_bytes()
    cases = {
        "short": (raw[: len(raw) - 10], "corrupt tensor table"),
        "header": (raw[:40], "truncated"),
        "flipped": (raw[:-1] + bytes([raw[-1] ^ 1]), "checksum"),
    }
    for name, (content, message) in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(ModelFileError, match=message):
            load_model(tmp_path / name)
    with pytest.raises(ModelFileError, match="cannot read model file"):
        load_model(tmp_path / "absent.afmodel")


def test_mismatched_expectations_name_the_mismatch(trained, tmp_path):
    model, _ = trained
    path = save_model(model, tmp_path / "m.afmodel")
    with pytest.raises(ModelFileError, match="frame kind 'ef', but 'af' is expected"):
        load_model(path, expect_frame="af")
    with pytest.raises(ModelFileError, match="source 'sim', but 'depth'"):
        load_model(path, expect_source="depth")
    with pytest.raises(ModelFileError, match=r"does not know the objects \['sphere'\]"):
        load_model(path, expect_objects=["sphere", "vertical_cylinder"])
    assert isinstance(ModelFileError("x"), ValueError)


def _perfect_outputs(layout: Layout, Y: np.ndarray, members: int) -> np.ndarray:
    return np.repeat(Y[None], members, axis=0).astype(np.float64)


def test_metrics_of_perfect_predictions_are_accuracy_one_and_zero_error():
    layout = study_layout("single")
    Y = np.stack([[0.1, 0, 0, *np.eye(4)[i % 4], -90.0 + i, 0.47, 0, 1.08] for i in range(8)])
    metrics = member_metrics(sample_scores(layout, _perfect_outputs(layout, Y, 3), Y))
    np.testing.assert_allclose(metrics["accuracy"], 1.0)
    np.testing.assert_allclose(metrics["angle_rmse_deg"], 0.0)
    np.testing.assert_allclose(metrics["effect_rmse_cm"], 0.0)


def test_a_wrongly_recognised_sample_counts_against_accuracy_but_not_the_errors():
    layout = study_layout("single")
    Y = np.stack([[0.0, 0, 0, 1, 0, 0, 0, -90.0, 0, 0, 0]] * 4)
    out = _perfect_outputs(layout, Y, 2)
    out[:, :, layout.angle.start] += [3.0, 3.0, -3.0, 50.0]  # RMSE 3 over the first three
    out[:, :, 0] += [0.04, 0.0, 0.0, 1.0]  # 4 cm error on one of three: RMSE sqrt(16/3) cm
    out[:, 3, layout.action] = [0.0, 1.0, 0.0, 0.0]  # the last sample is recognised as poke
    out[1, 2, layout.action] = [0.0, 0.0, 0.9, 0.0]  # member 1 also misses sample 2 (its error is -3 deg, 0 cm)
    metrics = member_metrics(sample_scores(layout, out, Y))
    np.testing.assert_allclose(metrics["accuracy"], [0.75, 0.5])
    np.testing.assert_allclose(metrics["angle_rmse_deg"], [3.0, 3.0])
    np.testing.assert_allclose(metrics["effect_rmse_cm"], [np.sqrt(16 / 3), np.sqrt(16 / 2)])


def test_results_are_on_the_thirteen_point_axis_with_the_same_value_at_plus_and_minus_180(trained):
    model, data = trained
    results = evaluate(model, data.test())
    assert results["viewpoints_deg"] == list(REPORT_AXIS_DEG) and len(REPORT_AXIS_DEG) == 13
    assert {"study", "setting", "source", "frame", "seeds", "objects", "actions"} <= set(results)
    for metric in ("accuracy", "angle_rmse_deg", "effect_rmse_cm"):
        cell = results[metric]["vertical_cylinder"]["push"]
        assert len(cell["mean"]) == len(cell["std"]) == 13
        assert cell["mean"][0] == cell["mean"][-1]
    accuracy = results["accuracy"]["vertical_cylinder"]
    # Toy data only has viewpoints 0 and 90: no samples (None) elsewhere.
    assert accuracy["push"]["mean"][REPORT_AXIS_DEG.index(30)] is None
    assert results["n_samples"]["vertical_cylinder"]["push"][REPORT_AXIS_DEG.index(90)] == 4
    assert min(accuracy[a]["mean"][REPORT_AXIS_DEG.index(0)] for a in accuracy) > 0.9
    json.dumps(results, allow_nan=False)


def test_ensemble_prediction_reports_votes_spread_and_range(trained):
    model, data = trained
    sample = data.training().subset(data.training().action == "poke")
    hand = sample.X[0, :15].reshape(5, 3)
    prediction = predict_window(model, hand, "vertical_cylinder")
    assert prediction.action == "poke" and prediction.confidence == 1.0
    assert prediction.action_scores.shape == (4,) and prediction.effect.shape == (3,)
    assert abs(prediction.angle_deg - sample.Y[0, model.layout.angle.start]) < 10
    assert prediction.angle_std_deg > 0 and not prediction.out_of_range
    assert predict_window(model, hand + [0.0, 0.0, 1.0], "vertical_cylinder").out_of_range
