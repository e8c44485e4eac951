"""af experiment: the plan of a profile, and a miniature profile through the real graph, interrupted and resumed.

The miniature run's numbers are checked against the bags themselves, read with rosbags (not af_bag): the sample
counts per cell are the windows the graph recorded, and the accuracies are what the written model makes of them.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from af_core import launcher
from af_core.processes import wait_until
from af_core.topics import REPORT_AXIS_DEG, VIEWPOINTS_DEG, canonical_viewpoint
from af_core.trial_events import END
from af_experiment.experiment import (
    IMAGE_TRIALS,
    PROFILES,
    SOURCES,
    Experiment,
    ExperimentError,
    GraphStage,
    Interrupted,
    estimate_seconds,
    graph_description,
    plan,
    run_sources,
    with_overrides,
)
from af_experiment.report import headline, headline_table, shortfalls, window_deviations
from af_experiment.stages import run_stages
from af_predictor.dataset import encode
from af_predictor.modelfile import load_model
from af_predictor.predict import member_outputs
from helpers import AF, MINI, FakeStages, InProcess, recorded_windows


def test_every_profile_plans_unique_trial_ids_training_from_the_actor_and_tests_from_every_observer():
    for profile in PROFILES.values():
        stages = plan(profile)
        for study in profile.studies:
            graphs = [g for g in stages.graphs if g.study == study]
            ids = []
            for g in graphs:
                ids += range(g.first_trial_id, g.first_trial_id + g.per_combination * profile.combinations(study))
                assert g.observers == ((0,) if g.split == "train" else tuple(VIEWPOINTS_DEG)), g
            assert ids == list(range(1, len(ids) + 1)), profile.name  # no trial twice, none skipped
            per_split = Counter()
            for g in graphs:
                per_split[g.split] += g.per_combination
            assert per_split == {"train": profile.train_trials, "test": profile.test_trials}
        assert len(stages.models) == len(profile.studies) * len(SOURCES) * 2
        # The first test bag of every study keeps the camera images of its first trials; no other bag has any.
        with_images = {(g.study.name, g.split, g.chunk) for g in stages.graphs if g.image_trials == IMAGE_TRIALS}
        assert with_images == {(study.name, "test", 0) for study in profile.studies}
        assert all(g.image_trials in (0, IMAGE_TRIALS) for g in stages.graphs)
    thesis = PROFILES["thesis"]
    assert thesis.train_trials + thesis.test_trials == 1000 and len(thesis.seeds) == 10 and thesis.epochs is None


def test_a_graph_stage_description_is_one_the_launcher_accepts(tmp_path):
    profile = with_overrides(PROFILES["quick"], observers=(0, 90))
    stage = GraphStage(profile.studies[0], "test", 2, (0, 90), 4, 301, SOURCES)
    description = graph_description(profile, stage, tmp_path / "logs", tmp_path / "bag")
    graph = launcher.build_graph(description)
    names = [node.name for node in graph.nodes]
    assert names[:2] == ["camera_0", "camera_90"] and "sim_detector_90" in names and "detector_90" in names
    sim = graph.nodes[-1].parameters
    assert sim["first_trial_id"] == 301 and sim["trials_per_combination"] == 4 and sim["lockstep_ack"] == "detections"
    # The nodes read the description's sections from a standard ROS 2 parameter file.
    written = yaml.safe_load(description.write(tmp_path / "graph.yaml").read_text())
    everyone = written["/**"]["ros__parameters"]
    assert everyone["hand_model"] is True and (everyone["study"], everyone["setting"]) == ("multi", "fixed")
    assert graph.nodes[0].parameters["setting"] == "fixed"  # the cameras' pivot (single study: "")
    assert graph.nodes[0].parameters["sensor"] == "kinect"  # the experiment's cameras model a Kinect by default
    assert next(n for n in graph.nodes if n.name == "detector_90").parameters["perception"] == "model"
    recorder = next(n for n in graph.nodes if n.kind == "recorder").parameters
    assert "images" not in recorder and "image_trials" not in recorder
    imaged = GraphStage(profile.studies[0], "test", 0, (0, 90), 4, 1, SOURCES, image_trials=2)
    graph = launcher.build_graph(graph_description(profile, imaged, tmp_path / "logs", tmp_path / "imaged"))
    recorder = next(n for n in graph.nodes if n.kind == "recorder")
    assert (recorder.parameters["images"], recorder.parameters["image_trials"]) == (True, 2)
    # The launcher waits for the recorder's image subscriptions too: the first trial's images are in the bag.
    assert recorder.topics().records("/af/observer_90/color/image_raw", "sensor_msgs/msg/Image")

    thesis = GraphStage(profile.studies[0], "test", 2, (0, 90), 4, 301, ("depth",), "thesis", "ideal")
    graph = launcher.build_graph(graph_description(profile, thesis, tmp_path / "logs", tmp_path / "bag"))
    assert "sim_detector_90" not in [node.name for node in graph.nodes]
    assert next(n for n in graph.nodes if n.name == "detector_90").parameters["perception"] == "thesis"
    assert graph.nodes[0].parameters["sensor"] == "ideal"


def test_perception_both_records_every_chunk_once_per_mode_and_keys_the_runs_apart():
    profile = with_overrides(PROFILES["quick"], chunk_trials=12)
    both = plan(profile, run_sources(SOURCES, "both"))
    assert run_sources(SOURCES, "both") == ("sim", "depth", "depth-thesis")
    assert run_sources(SOURCES, "thesis") == ("sim", "depth-thesis") and run_sources(("sim",), "both") == ("sim",)
    model = [g for g in both.graphs if g.perception == "model"]
    thesis = [g for g in both.graphs if g.perception == "thesis"]
    assert model == plan(profile).graphs  # the model mode's stages are those of a run without the thesis mode
    # The same trials (ids, observers, chunks) in both modes, under names of their own.
    assert [(g.split, g.first_trial_id, g.observers) for g in thesis] == [
        (g.split, g.first_trial_id, g.observers) for g in model
    ]
    assert {g.name for g in thesis}.isdisjoint(g.name for g in model)
    assert all(g.name.endswith("-thesis") and g.sensor == "kinect" for g in thesis)
    runs = {(m.source, m.frame): m for m in both.models}
    assert set(runs) == {(s, f) for s in ("sim", "depth", "depth-thesis") for f in ("af", "ef")}
    assert set(runs["depth-thesis", "af"].train_bags + runs["depth-thesis", "af"].test_bags) == {g.name for g in thesis}
    assert set(runs["depth", "af"].test_bags + runs["sim", "ef"].test_bags) <= {g.name for g in model}
    # Only the depth detectors' work is done twice: the thesis mode's graphs render and detect again (cheaper
    # than the model detector), the training has a third source.
    single, double = estimate_seconds(profile), estimate_seconds(profile, run_sources(SOURCES, "both"))
    assert 1.2 * single < double < 2.0 * single


def test_a_changed_perception_or_sensor_makes_the_graph_stages_stale(tmp_path, monkeypatch, client):
    monkeypatch.setattr("af_experiment.tasks.check_trials", lambda *args: None)
    fakes = FakeStages()
    base = with_overrides(PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7,), observers=(0,))

    def run(sensor: str, perception: str) -> list[str]:
        fakes.calls.clear()
        profile, lines = with_overrides(base, sensor=sensor), []
        experiment = Experiment(
            profile, tmp_path, run_sources(SOURCES, perception), runner=fakes.graph, model_runner=fakes.model,
            study_trainer=fakes.trainer,
        )  # fmt: skip
        run_stages(experiment, client, say=lines.append)
        return lines

    run("kinect", "model")
    marker = json.loads((tmp_path / "stages" / "multi-fixed-test-000.json").read_text())["settings"]
    assert (marker["perception"], marker["sensor"]) == ("model", "kinect")
    lines = run("ideal", "model")
    assert "graph multi-fixed-test-000: redoing it: its settings or its inputs changed" in " ".join(lines)
    assert [c for c in fakes.calls if c.startswith("multi-fixed")] == ["multi-fixed-train-000", "multi-fixed-test-000"]
    lines = run("ideal", "both")  # the model mode's stages are kept, the thesis mode's recorded
    assert [c for c in fakes.calls if c.startswith("multi-fixed")] == [
        "multi-fixed-train-000-thesis",
        "multi-fixed-test-000-thesis",
    ]
    assert any("multi-fixed-test-000: done before, kept" in line for line in lines)
    assert "train multi-fixed-depth-thesis-af.afm" in fakes.calls


def test_af_up_from_a_file_and_the_experiment_s_description_give_the_same_graph(tmp_path):
    # The parameter file a user writes for the same settings: af up (and af graph) start exactly this graph.
    profile = with_overrides(PROFILES["quick"], observers=(0, 180), actions=("push", "bring_left"))
    stage = GraphStage(profile.studies[0], "test", 0, (0, 180), 2, 31, SOURCES)
    logs, bag = tmp_path / "logs", tmp_path / "bag"
    path = tmp_path / "graph.yaml"
    path.write_text(
        f"""launcher:
  ros__parameters:
    observers: [0, 180]
    source: both
    lockstep: true
    on_node_exit: stop
    random_seed: false
    trials: 2
    log_dir: {logs}
sim_node:
  ros__parameters:
    study: multi
    actions: [push, bring_left]
    objects: [vertical_cylinder, sphere, horizontal_cylinder]
    seed: 1
    first_trial_id: 31
    realtime_factor: 0.0
    start_delay: 2.0
    camera_timeout: 10.0
/**:
  ros__parameters:
    study: multi
    setting: fixed
    hand_model: true
    perception: model
    sensor: kinect
"""
    )
    from_file = launcher.build_graph(launcher.GraphDescription.from_file(path, {"record": str(bag)}))
    described = launcher.build_graph(graph_description(profile, stage, logs, bag))
    assert from_file.description == described.description
    assert from_file.nodes == described.nodes and from_file.processes == described.processes
    assert launcher.describe(from_file).splitlines()[1:] == launcher.describe(described).splitlines()[1:]


def test_bad_overrides_name_the_problem():
    with pytest.raises(ValueError, match="viewpoint 0"):
        with_overrides(PROFILES["quick"], observers=(90, 180))
    with pytest.raises(ValueError, match="poke"):
        with_overrides(PROFILES["quick"], actions=("poke",))  # the multi-object study has no poke
    with pytest.raises(ValueError, match="at least 1"):
        with_overrides(PROFILES["quick"], test_trials=0)


@pytest.fixture(scope="module")
def client():
    """A Dask cluster in this process (one worker thread): the fakes' calls and monkeypatches are seen by it."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as connected:
            yield connected


def test_a_graph_that_did_not_come_up_is_started_once_more(tmp_path, monkeypatch, client):
    # The launcher's exit code for a graph whose subscriptions never all came up (a node hung at start-up): the
    # experiment discards the partial bag and starts that graph again, once; a second failure fails the task.
    profile = with_overrides(PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7,), observers=(0,))
    fakes = FakeStages()

    class Flaky(InProcess):
        def __init__(self, codes: list[int]) -> None:
            super().__init__()
            self.codes, self.calls = codes, []

        def __call__(self, description, log: Path, domain: int, on_line=None) -> int:
            bag = Path(description.settings["record"])
            assert not bag.exists(), "the partial bag of the failed start was kept"
            bag.mkdir(parents=True)  # what a recorder leaves behind
            (bag / "metadata.yaml").write_text("fake\n")
            self.calls.append(bag)
            return self.codes.pop(0) if self.codes else 0

    def experiment(name: str, runner: Flaky) -> Experiment:
        return Experiment(
            profile, tmp_path / name, runner=runner, model_runner=fakes.model, study_trainer=fakes.trainer
        )

    monkeypatch.setattr("af_experiment.tasks.check_trials", lambda *args: None)
    lines: list[str] = []
    flaky = Flaky([launcher.EXIT_STARTUP])
    run_stages(experiment("ok", flaky), client, say=lines.append)
    graphs = len(plan(profile).graphs)
    assert len(flaky.calls) == graphs + 1 and flaky.calls[0] == flaky.calls[1]
    assert any("did not come up" in line and "started it again" in line for line in lines), lines
    with pytest.raises(ExperimentError, match="did not come up"):
        run_stages(experiment("bad", Flaky([launcher.EXIT_STARTUP] * 2)), client, retries=0, say=lines.append)
    with pytest.raises(ExperimentError, match="exit code 1"):
        run_stages(experiment("other", Flaky([1])), client, retries=0, say=lines.append)


def test_early_models_are_trained_with_their_early_ensembles(tmp_path, monkeypatch, client):
    # The model task builds its own Experiment on the worker: it must keep --early (it once did not, and
    # 'af experiment --early' wrote models without early ensembles and a report without early recognition).
    profile = with_overrides(PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7,), observers=(0,))

    class Recording(FakeStages):
        def __init__(self) -> None:
            super().__init__()
            self.trained: list[list[str]] = []

        def trainer(self, argvs: list[list[str]], log: Path) -> int:
            self.trained += argvs
            return super().trainer(argvs, log)

    monkeypatch.setattr("af_experiment.tasks.check_trials", lambda *args: None)
    for early in (True, False):
        fakes = Recording()
        experiment = Experiment(
            profile, tmp_path / f"exp-{early}", runner=fakes.graph, model_runner=fakes.model,
            study_trainer=fakes.trainer, early=early,
        )  # fmt: skip
        run_stages(experiment, client, say=lambda line: None)
        assert len(fakes.trained) == 4 and all(("--early" in argv) == early for argv in fakes.trained), fakes.trained


@pytest.fixture
def fake_experiment(tmp_path, monkeypatch, client):
    """An experiment of two graph stages (train, test) and four model stages run by :class:`FakeStages`, on the
    in-process Dask cluster."""
    monkeypatch.setattr("af_experiment.tasks.check_trials", lambda *args: None)
    profile = with_overrides(PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7,), observers=(0,))
    fakes = FakeStages()

    def run(retries: int = 2) -> list[str]:
        fakes.calls.clear()
        lines: list[str] = []
        experiment = Experiment(
            profile, tmp_path / "exp", runner=fakes.graph, model_runner=fakes.model, study_trainer=fakes.trainer
        )
        run_stages(experiment, client, retries, say=lines.append)
        return lines

    return SimpleNamespace(run=run, fakes=fakes, out=tmp_path / "exp")


def test_a_finished_stage_records_the_hashes_of_its_outputs_and_is_kept(fake_experiment):
    fake_experiment.run()
    assert len(fake_experiment.fakes.calls) == 2 + 4 * 2
    marker = json.loads((fake_experiment.out / "stages" / "multi-fixed-train-000.json").read_text())
    bag = "bags/multi-fixed-train-000"
    assert set(marker["outputs"]) == {f"{bag}/metadata.yaml", f"{bag}/multi-fixed-train-000_0.mcap"}
    # The image setting is in a marker only where it is on: the markers of earlier runs still match without it.
    assert "image_trials" not in marker["settings"]
    test = json.loads((fake_experiment.out / "stages" / "multi-fixed-test-000.json").read_text())
    assert test["settings"]["image_trials"] == IMAGE_TRIALS
    model = json.loads((fake_experiment.out / "stages" / "multi-fixed-sim-af.json").read_text())
    assert set(model["settings"]["bags"]) == {"multi-fixed-train-000", "multi-fixed-test-000"}
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls == [] and sum("done before, kept" in line for line in lines) == 6


def test_a_kept_model_whose_evaluation_is_redone_is_evaluated_from_its_file(fake_experiment):
    # Interrupted after training, before its evaluation finished: the model's training marker stands and only the
    # evaluation runs again, on the worker, which must have the model file (it once had not: 'no such file').
    fake_experiment.run()
    (fake_experiment.out / "stages" / "multi-fixed-sim-af.json").unlink()
    fakes = fake_experiment.fakes  # the task gets this very object (InProcess); a closure's list would be a copy
    fakes.seen, model = [], fakes.model

    def checked(argv: list[str], log: Path) -> int:
        if argv[0] == "eval":
            fakes.seen.append(Path(argv[argv.index("--model") + 1]).is_file())
        return model(argv, log)

    fakes.model = checked
    lines = fake_experiment.run()
    assert fakes.calls == ["eval multi-fixed-sim-af"] and fakes.seen == [True], (fakes.seen, lines)


def test_an_interrupted_redo_is_not_taken_as_done(fake_experiment):
    # A finished bag was removed; its redo is interrupted after the recorder wrote metadata.yaml: the old
    # marker must not make that half bag look finished on the next run.
    fake_experiment.run()
    bag = fake_experiment.out / "bags" / "multi-fixed-train-000"
    shutil.rmtree(bag)
    fake_experiment.fakes.interrupt_next = True
    with pytest.raises(Interrupted):
        fake_experiment.run()
    assert not (fake_experiment.out / "stages" / "multi-fixed-train-000.json").exists()
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls[0] == "multi-fixed-train-000", lines
    assert (bag / "multi-fixed-train-000_0.mcap").exists()


def test_a_changed_output_is_not_trusted_and_a_re_recorded_bag_makes_its_models_stale(fake_experiment):
    fake_experiment.run()
    model = fake_experiment.out / "models" / "multi-fixed-depth-ef.afm"
    model.write_bytes(model.read_bytes()[:-1] + b"X")  # same size, one byte changed
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls == ["train multi-fixed-depth-ef.afm", "eval multi-fixed-depth-ef"]
    assert any("model multi-fixed-depth-ef: redoing it: its outputs differ" in line for line in lines), lines
    # The test bag is altered: recorded again, then every model is evaluated again (their training is kept).
    mcap = fake_experiment.out / "bags" / "multi-fixed-test-000" / "multi-fixed-test-000_0.mcap"
    mcap.write_bytes(b"bit rot")
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls[0] == "multi-fixed-test-000"
    assert sum(call.startswith("train") for call in fake_experiment.fakes.calls) == 0
    assert sum(call.startswith("eval") for call in fake_experiment.fakes.calls) == 4
    assert any("redoing it: its settings or its inputs changed" in line for line in lines), lines
    # The training bag is altered: every model is trained again, the four together.
    mcap = fake_experiment.out / "bags" / "multi-fixed-train-000" / "multi-fixed-train-000_0.mcap"
    mcap.write_bytes(b"bit rot")
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls[0] == "multi-fixed-train-000"
    assert sum(call.startswith("train") for call in fake_experiment.fakes.calls) == 4
    assert any("train 4 model(s) of multi-fixed together" in line for line in lines), lines


def test_a_graph_whose_recording_failed_fails_the_run_and_is_recorded_again(fake_experiment):
    # The recorder failed: af up exits 1 though the bag has its metadata.yaml and data; the stage is not taken as
    # done, it is run again twice, then the run stops (af experiment exits 1) before any model of its study, and
    # the next run discards that partial bag and records it again.
    fake_experiment.fakes.failures["multi-fixed-train-000"] = 3
    with pytest.raises(
        ExperimentError, match="multi-fixed-train-000 failed 3 times.*the launcher failed with exit code 1"
    ):
        fake_experiment.run()
    calls = fake_experiment.fakes.calls
    assert calls.count("multi-fixed-train-000") == 3 and not any(" " in call for call in calls), calls
    assert not (fake_experiment.out / "stages" / "multi-fixed-train-000.json").exists()
    assert not (fake_experiment.out / "bags" / "multi-fixed-train-000").exists(), "a failed bag is never in place"
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls[0] == "multi-fixed-train-000"
    assert any("discarding the unfinished bag" in line for line in lines), lines
    assert not list((fake_experiment.out / "bags").glob(".*")), "partial bags are gone"


def test_stages_are_submitted_longest_first_and_no_more_than_the_cluster_has_threads(tmp_path, monkeypatch, client):
    # Dask queues every submitted task on a worker at once: submitted all together, a long graph could wait behind
    # others on one worker while another worker idles. So no more are in flight than the cluster's threads (here
    # one), the longest graph (the test chunk, two cameras) first, and a study's models as soon as its bags are in.
    from af_experiment.stages import StageRun

    monkeypatch.setattr("af_experiment.tasks.check_trials", lambda *args: None)
    profile = with_overrides(
        PROFILES["quick"], train_trials=2, chunk_trials=1, test_trials=1, seeds=(7,), observers=(0, 180)
    )
    fakes, in_flight = FakeStages(), []
    submit = StageRun._submit

    def counted(self, task):
        in_flight.append(len(self.tasks))
        return submit(self, task)

    monkeypatch.setattr(StageRun, "_submit", counted)
    experiment = Experiment(
        profile, tmp_path / "exp", runner=fakes.graph, model_runner=fakes.model, study_trainer=fakes.trainer
    )
    run_stages(experiment, client, say=lambda line: None)
    graphs = ["multi-fixed-test-000", "multi-fixed-train-000", "multi-fixed-train-001"]
    assert fakes.calls[:3] == graphs and len(fakes.calls) == 3 + 4 * 2, fakes.calls
    assert in_flight == [0] * 4, in_flight  # three graphs and the models, one at a time on one thread


def test_a_stage_that_fails_once_is_run_again_and_the_run_completes(fake_experiment):
    fake_experiment.fakes.failures["multi-fixed-train-000"] = 1
    lines = fake_experiment.run()
    assert fake_experiment.fakes.calls.count("multi-fixed-train-000") == 2
    assert any("multi-fixed-train-000: failed on" in line and "running it again (1 of 2)" in line for line in lines)
    assert (fake_experiment.out / "stages" / "multi-fixed-sim-af.json").is_file()


def _graph_driver(tmp_path: Path) -> tuple[str, Path]:
    """A program that runs a small recording graph as af experiment's tasks run theirs (the launcher in its own
    process, run_graph_in_process), until it is stopped; and the graph's bag."""
    bag = tmp_path / "bag"
    driver = f"""
import os, sys
from pathlib import Path
from af_core.launcher import GraphDescription
from af_experiment.experiment import Interrupted, run_graph_in_process
description = GraphDescription(
    {{"observers": [0], "record": {str(bag)!r}, "log_dir": {str(tmp_path / "graph")!r}, "on_node_exit": "stop"}},
    {{"/**": {{"study": "single"}}, "sim_node": {{"actions": ["push"], "objects": ["vertical_cylinder"]}}}},
)
try:
    code = run_graph_in_process(description, Path({str(tmp_path / "launcher.log")!r}), int(os.environ["ROS_DOMAIN_ID"]))
except Interrupted as stop:
    print("interrupted:", stop, flush=True)
    sys.exit(130)
print("exit code", code, flush=True)
"""
    return driver, bag


def _sim_started(tmp_path: Path) -> bool:
    """Whether the driver's graph came up and its launcher started the sim (its last node)."""
    log = tmp_path / "launcher.log"
    return log.is_file() and "starting the sim" in log.read_text()


def test_a_sigkilled_experiment_takes_its_graph_with_it(processes, tmp_path):
    # af experiment's tasks run each graph from their own process: SIGKILL that process and the nodes stop
    # themselves cleanly (their lifeline): the recorder's bag is complete.
    import psutil

    driver, bag = _graph_driver(tmp_path)
    experiment = processes.start("experiment", [sys.executable, "-c", driver])
    assert wait_until(lambda: _sim_started(tmp_path), timeout=180), experiment.log_tail()
    time.sleep(2.0)
    nodes = psutil.Process(experiment.pid).children()
    assert len(nodes) == 4, nodes  # the detector, the transformer, the recorder and the sim
    experiment.popen.send_signal(signal.SIGKILL)
    experiment.popen.wait(timeout=10)
    try:
        psutil.wait_procs(nodes, timeout=40)  # no longer our grandchildren: their exit codes are init's
    finally:
        for node in nodes:
            if node.is_running():
                node.kill()
    assert (bag / "metadata.yaml").is_file(), "the recorder stopped itself cleanly: its bag is complete"


def test_sigterm_of_the_experiment_stops_its_graph_and_ends_the_run_interrupted(processes, tmp_path):
    # In the main thread the launcher takes SIGTERM: it stops the graph (the bag complete), then the run ends with
    # Interrupted, which af experiment turns into exit code 130, finished stages kept.
    driver, bag = _graph_driver(tmp_path)
    experiment = processes.start("experiment", [sys.executable, "-c", driver])
    assert wait_until(lambda: _sim_started(tmp_path), timeout=180), experiment.log_tail()
    time.sleep(2.0)
    experiment.popen.send_signal(signal.SIGTERM)
    assert experiment.popen.wait(timeout=90) == 130, experiment.log_tail()
    assert "interrupted: SIGTERM while a graph ran" in experiment.log_tail()
    assert (bag / "metadata.yaml").is_file(), "the graph was stopped cleanly: its bag is complete"
    assert "[launcher] SIGTERM: stopping the graph" in (tmp_path / "launcher.log").read_text()


def test_a_torn_marker_is_no_marker(fake_experiment):
    fake_experiment.run()
    (fake_experiment.out / "stages" / "multi-fixed-sim-af.json").write_bytes(b'{"settings": {"stu')
    fake_experiment.run()
    # The model's own training marker still vouches for the model file: only the evaluation is redone.
    assert fake_experiment.fakes.calls == ["eval multi-fixed-sim-af"]
    (fake_experiment.out / "stages" / "multi-fixed-sim-af.train.json").write_bytes(b"\x00")
    (fake_experiment.out / "stages" / "multi-fixed-sim-af.json").write_bytes(b"")
    fake_experiment.run()
    assert fake_experiment.fakes.calls == ["train multi-fixed-sim-af.afm", "eval multi-fixed-sim-af"]


def test_a_model_stage_needs_its_bags_finished(tmp_path):
    profile = with_overrides(PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7,), observers=(0,))
    experiment = Experiment(profile, tmp_path)
    with pytest.raises(ExperimentError, match="has no finished graph stage"):
        experiment.model_settings(experiment.plan.models[0])


def _run(accuracy_at: dict[int, float], frame: str = "af", source: str = "sim") -> dict:
    mean = [accuracy_at.get(canonical_viewpoint(v)) for v in REPORT_AXIS_DEG]
    return {
        "study": "multi",
        "setting": "fixed",
        "frame": frame,
        "source": source,
        "objects": ["sphere"],
        "actions": ["push"],
        "accuracy": {"sphere": {"push": {"mean": mean, "std": [0.0] * 13}}},
    }


def test_headline_counts_the_180_degree_observer_once_and_shortfalls_name_the_perception():
    run = _run({0: 1.0, 90: 0.5, 180: 0.9}, source="depth")
    top = headline(run)
    assert top["min"] == 0.5 and math.isclose(top["mean"], 0.8) and top["worst"] == (0.5, "sphere", "push", 90)
    assert top["windows"] is None
    sim = _run({0: 1.0, 90: 1.0, 180: 1.0})
    for each, made in ((run, {0: 3, 90: 1, 180: 2}), (sim, {0: 3, 90: 3, 180: 3})):
        each["n_samples"] = {"sphere": {"push": [made.get(canonical_viewpoint(v), 0) for v in REPORT_AXIS_DEG]}}
    assert headline(run)["windows"] == 6  # -180 is 180's observer: counted once
    table = headline_table([sim, run])
    # Runs written before the trials were counted: windows, no trials, no coverage.
    assert table[-2].endswith("| 9 | - | - |") and table[-1].endswith("| 6 | - | - |"), table
    cell = {k: [None] * 13 for k in ("mean", "std", "unseen")}
    cell["samples"] = [0] * 13
    i = REPORT_AXIS_DEG.index(90)
    cell["mean"][i], cell["unseen"][i], cell["samples"][i] = 4.2, 0.25, 40
    lines = shortfalls(run, {"sphere": {"gripper": {"push": cell}}})
    assert len(lines) == 2 and "at 90 deg: 0.50" in lines[0] and "gripper error 4.2 cm, unseen 25%" in lines[0]
    assert shortfalls(_run({0: 1.0, 90: 0.5}, frame="ef"), None) == []


def test_the_thesis_modes_runs_are_reported_as_depth_data_of_their_own_perception(tmp_path):
    from af_experiment.figures import perception_modes_figure
    from af_experiment.report import perception_key, perception_line, thesis_table

    cell = {k: [None] * 13 for k in ("mean", "std", "unseen")}
    cell["samples"] = [0] * 13
    i = REPORT_AXIS_DEG.index(60)
    cell["mean"][i], cell["unseen"][i], cell["samples"][i] = 9.5, 0.4, 20
    thesis = _run({0: 1.0, 60: 0.9}, source="depth-thesis") | {"perception": "thesis", "sensor": "kinect"}
    (line,) = shortfalls(thesis, {"sphere": {"gripper": {"push": cell}}})
    assert "at 60 deg: 0.90" in line and "(target 0.95)" in line and "gripper error 9.5 cm, unseen 40%" in line
    assert "drops at -30 and 60 deg" in thesis_table([thesis])[-1]
    assert headline_table([thesis])[-1].startswith("| multi-fixed | AF | depth-thesis | thesis | kinect |")
    assert perception_key("multi-fixed", "depth") == "multi-fixed"
    assert perception_key("multi-fixed", "depth-thesis") == "multi-fixed/depth-thesis"
    assert perception_line(("sim", "depth", "depth-thesis")) == "model (depth runs) and thesis (depth-thesis runs)"
    model = _run({0: 1.0, 60: 1.0}, source="depth") | {"perception": "model", "sensor": "kinect"}
    runs = [model, thesis, _run({0: 1.0, 60: 0.2}, frame="ef", source="depth-thesis")]
    figure = perception_modes_figure(runs)
    assert len(figure.axes) == 2  # AF and EF, one object
    lines = {line.get_label(): line for line in figure.axes[0].get_lines()}
    assert set(lines) == {"depth (model, kinect)", "depth-thesis (thesis, kinect)"}
    assert dict(zip(*lines["depth-thesis (thesis, kinect)"].get_data(), strict=True))[60] == 0.9


def test_shortfalls_say_how_far_the_depth_windows_lie_from_the_simulators():
    def point(x, y, z=0.0):
        return SimpleNamespace(x=x, y=y, z=z)

    def window(trial_id, source, hand, entry, heading_deg):
        a = math.radians(heading_deg)
        return SimpleNamespace(
            trial_id=trial_id, viewpoint_deg=90, frame_kind="af", source=source, object_type="sphere",
            hand=[point(*p) for p in hand], entry_index=entry, x_axis=point(math.cos(a), math.sin(a)),
        )  # fmt: skip

    sim = [(-0.2, 0.0), (-0.15, 0.0)]
    windows = [
        window(1, "sim", sim, 5, 30.0),
        window(1, "depth", [(-0.17, 0.0), (-0.15, 0.01)], 4, 41.0),  # entered a sample early, 3 cm off
        window(2, "sim", sim, 6, -10.0),
        window(2, "depth", [(-0.2, 0.005), (-0.15, 0.0)], 6, -12.0),
        window(3, "depth", sim, 6, 0.0),  # no simulator window: not compared
        SimpleNamespace(**{**vars(window(2, "depth", sim, 6, 0.0)), "frame_kind": "ef"}),
    ]
    events = [SimpleNamespace(event=END, trial_id=t, action="push") for t in (1, 2, 3)]
    found = window_deviations(windows, events)
    assert set(found) == {("sphere", "push", 90)}
    cell = found[("sphere", "push", 90)]
    assert np.allclose(cell["error_cm"], [3.0, 0.5]) and cell["shifted"] == 1 and math.isclose(cell["turn_deg"], 11.0)
    (line,) = shortfalls(_run({0: 1.0, 90: 0.5}, source="depth"), None, found)
    assert "2 depth windows lie 1.8 cm (median; largest 3.0)" in line and "1 entering" in line and "11 deg" in line


@pytest.mark.timeout(1800)  # four runs of the miniature (3-4 minutes in all on a quiet 2-core machine)
def test_miniature_profile_through_the_graph_interrupted_and_resumed(tmp_path):
    out = tmp_path / "exp"
    argv = [AF, "experiment", "--out", str(out), *MINI]
    first = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        marker = out / "stages" / "multi-fixed-train-000.json"
        deadline = time.monotonic() + 300
        while not marker.exists() and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.2)
        assert marker.exists(), first.communicate(timeout=60)[0][-3000:]
        time.sleep(3.0)  # the second graph is starting or running
        first.send_signal(signal.SIGINT)
        text = first.communicate(timeout=120)[0]
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 130, text[-3000:]
    assert "finished stages are kept" in text
    finished = out / "bags" / "multi-fixed-train-000"
    before = {p.name: p.read_bytes() for p in finished.iterdir()}

    second = subprocess.run(argv, capture_output=True, text=True, timeout=900)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    assert "graph multi-fixed-train-000: done before, kept" in second.stdout
    assert {p.name: p.read_bytes() for p in finished.iterdir()} == before, "a finished bag was rewritten"
    assert "| multi-fixed | AF | sim |" in second.stdout and "report:" in second.stdout
    log = (out / "logs" / "multi-fixed-test-000" / "launcher.log").read_text()  # the defaults reached the nodes
    log = log.split("[launcher] domain ")[-1]  # the rerun's graph (the log keeps the interrupted run's before it)
    assert log.count("kinect sensor, listening") == 2 and log.count("(model detector)") == 2

    results = json.loads((out / "results.json").read_text())
    assert results["profile"] == "quick" and results["viewpoints_deg"] == list(range(-180, 181, 30))
    assert {(r["source"], r["frame"]) for r in results["runs"]} == {(s, f) for s in SOURCES for f in ("af", "ef")}
    test_windows = recorded_windows([out / "bags" / "multi-fixed-test-000"])
    for run in results["runs"]:
        assert (run["study"], run["setting"], run["seeds"]) == ("multi", "fixed", [7])
        expected = ("model", "kinect") if run["source"] == "depth" else ("simulator", "none")
        assert (run["perception"], run["sensor"]) == expected
        assert run["effect_targets"] == ("perception" if run["source"] == "depth" else "simulator")
        for metric in ("accuracy", "angle_rmse_deg", "effect_rmse_cm", "accuracy_all_trials", "coverage"):
            for obj in run["objects"]:
                for action in run["actions"]:
                    cell = run[metric][obj][action]
                    assert len(cell["mean"]) == len(cell["std"]) == 13 and cell["mean"][0] == cell["mean"][-1]
        # The counts are the recorded windows; the accuracy is what the written model makes of them.
        model = load_model(out / run["model"])
        for action in ("push", "bring_left"):
            for viewpoint in (0, 180):
                mine = [
                    w
                    for w, end in test_windows
                    if (w.source, w.frame_kind, end.action, w.viewpoint_deg)
                    == (run["source"], run["frame"], action, viewpoint)
                ]
                i = REPORT_AXIS_DEG.index(viewpoint)
                assert run["n_samples"]["sphere"][action][i] == len(mine)
                # Every test trial of the cell counts, its window made or not.
                ran = {end.trial_id for _, end in test_windows if (end.action, end.object_type) == (action, "sphere")}
                assert run["n_trials"]["sphere"][action][i] == len(ran) >= len(mine)
                assert math.isclose(run["coverage"]["sphere"][action]["mean"][i], len(mine) / len(ran))
                if not mine:
                    continue
                X = np.stack(
                    [encode(model.layout, np.array([[p.x, p.y, p.z] for p in w.hand]), "sphere") for w in mine]
                )
                outputs = member_outputs(model, X)[0][:, model.layout.action]
                accuracy = float(np.mean(np.array(model.layout.actions)[outputs.argmax(axis=1)] == action))
                assert math.isclose(run["accuracy"]["sphere"][action]["mean"][i], accuracy), (run["source"], action)
                every = run["accuracy_all_trials"]["sphere"][action]["mean"][i]
                assert math.isclose(every, accuracy * len(mine) / len(ran)), (run["source"], action)
    errors = results["perception_error_cm"]["multi-fixed"]["sphere"]
    assert set(errors) == {"gripper", "object"} and len(errors["object"]["push"]["mean"]) == 13
    assert errors["object"]["push"]["samples"][REPORT_AXIS_DEG.index(180)] == 21  # every tick of the test trial
    report = (out / "report.md").read_text()
    assert "## Against the thesis" in report and "figures/multi-fixed-frames.png" in report
    assert "| study | frame | source | perception | sensor | all trials: min over viewpoints |" in report
    assert "Effect targets: sim data: the simulator's" in report
    assert "depth data: the first and last perceived object positions" in report
    assert (out / "report.html").read_text().startswith("<!DOCTYPE html>")
    assert sorted(p.name for p in finished.iterdir()) == ["metadata.yaml", "multi-fixed-train-000_0.mcap"]
    assert (out / "figures" / "multi-fixed-trajectories.png").stat().st_size > 10_000
    # The test bag keeps every observer's camera images of its first trials (here both); training bags none.
    from rosbags.highlevel import AnyReader

    for bag, expected_images in (("multi-fixed-test-000", True), ("multi-fixed-train-000", False)):
        with AnyReader([out / "bags" / bag]) as bag_reader:
            images = {c.topic: c.msgcount for c in bag_reader.connections if c.msgtype == "sensor_msgs/msg/Image"}
        if expected_images:
            kinds = ("color", "depth")
            assert set(images) == {f"/af/observer_{k}/{kind}/image_raw" for k in (0, 180) for kind in kinds}
            assert set(images.values()) == {2 * 21}, images  # two trials of 21 ticks
        else:
            assert images == {}, bag
    assert "`bags/multi-fixed-test-000` also holds every observer's colour and depth images" in report
    # thesis figure 13: the held-out RMSE after the one evaluation of 40 epochs, per seed; figures 28-31
    for run in results["runs"]:
        history = run["rmse_epochs"]
        assert history["epochs"] == [40] and np.shape(history["angle_rmse_deg"]) == (1, 1), history
    assert "figures/rmse_epochs.png" in report
    for action in ("push", "bring_left"):
        assert f"figures/sequences_{action}.png" in report
    _interrupted_during_the_model_stage(out, tmp_path / "long")


def _interrupted_during_the_model_stage(finished: Path, out: Path) -> None:
    """SIGTERM, then SIGINT, of ``af experiment`` while it trains (in a worker process): exit 130, the graph
    stages kept byte for byte, no model file or marker written, and none of its processes left. ``out`` starts
    as a copy of the ``finished`` miniature without its models, trained for far more epochs."""
    import psutil

    shutil.copytree(finished, out, ignore=shutil.ignore_patterns("models", "eval", "profile.json", "*-af*", "*-ef*"))
    graphs = {p.name: p.read_bytes() for p in (out / "stages").iterdir()}
    assert set(graphs) == {f"multi-fixed-{chunk}.json" for chunk in ("train-000", "train-001", "test-000")}
    assert not (out / "models").exists()
    longer = list(MINI)
    longer[longer.index("--epochs") + 1] = "200000"
    argv = [AF, "experiment", "--out", str(out), *longer]
    for stop in (signal.SIGTERM, signal.SIGINT):
        log = out.parent / f"{stop.name}.log"
        with log.open("w") as console:
            experiment = subprocess.Popen(argv, stdout=console, stderr=subprocess.STDOUT, text=True)
        try:
            training = lambda log=log: "train 4 model(s) of multi-fixed" in log.read_text()  # noqa: E731
            assert wait_until(training, timeout=180), log.read_text()
            time.sleep(5.0)  # the worker is importing torch or training
            tree = psutil.Process(experiment.pid).children(recursive=True)
            assert tree, "the local cluster's processes"
            experiment.send_signal(stop)
            assert experiment.wait(timeout=60) == 130, log.read_text()[-3000:]
        finally:
            if experiment.poll() is None:
                experiment.kill()
                experiment.wait()
        text = log.read_text()
        assert "graph multi-fixed-train-000: done before, kept" in text
        assert "finished stages are kept" in text and "Traceback" not in text, text[-3000:]
        gone, alive = psutil.wait_procs(tree, timeout=30)
        for process in alive:
            process.kill()
        assert not alive, f"left running after {stop.name}: {alive}"
        assert {p.name: p.read_bytes() for p in (out / "stages").iterdir()} == graphs, "only the graph markers"
        assert not (out / "models").exists() or not any((out / "models").iterdir()), "no model file of a cut run"


def test_perception_both_through_the_graph_records_and_reports_both_modes(tmp_path):
    # --perception both --sensor ideal: each chunk recorded by a graph of each mode (their detectors and cameras
    # say so in the logs), the same trials in both, and runs of both modes in results.json and the report.
    out = tmp_path / "both"
    tiny = ["--train-trials", "1", "--test-trials", "1", "--seeds", "7", "--epochs", "40", "--observers", "0,180"]
    tiny += ["--actions", "push,bring_left", "--objects", "sphere", "--perception", "both", "--sensor", "ideal"]
    result = subprocess.run([AF, "experiment", "--out", str(out), *tiny], capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    for stage, mode in (("multi-fixed-test-000", "model"), ("multi-fixed-test-000-thesis", "thesis")):
        log = (out / "logs" / stage / "launcher.log").read_text()
        assert log.count(f"({mode} detector)") == 2 and "detector)" not in log.replace(f"({mode} detector)", "")
        assert log.count("ideal sensor, listening") == 2 and "kinect sensor" not in log  # the two cameras
    windows = {
        mode: recorded_windows([out / "bags" / f"multi-fixed-test-000{suffix}"])
        for mode, suffix in (("model", ""), ("thesis", "-thesis"))
    }

    def points(mode: str, source: str) -> dict:
        return {
            (w.trial_id, w.viewpoint_deg, w.frame_kind): [(p.x, p.y, p.z) for p in w.hand]
            for w, _ in windows[mode]
            if w.source == source
        }

    assert points("model", "sim") == points("thesis", "sim") and len(points("model", "sim")) == 2 * 2 * 2
    assert points("model", "depth") != points("thesis", "depth")  # the two detectors saw the same frames apart

    results = json.loads((out / "results.json").read_text())
    expected = {"sim": ("simulator", "none"), "depth": ("model", "ideal"), "depth-thesis": ("thesis", "ideal")}
    assert {(r["source"], r["frame"]) for r in results["runs"]} == {(s, f) for s in expected for f in ("af", "ef")}
    for run in results["runs"]:
        assert (run["perception"], run["sensor"]) == expected[run["source"]]
        suffix = "-thesis" if run["source"] == "depth-thesis" else ""
        assert run["test_bags"] == [f"bags/multi-fixed-test-000{suffix}"]
    assert set(results["perception_error_cm"]) == {"multi-fixed", "multi-fixed/depth-thesis"}
    report = (out / "report.md").read_text()
    for row in ("| multi-fixed | AF | depth | model | ideal |", "| multi-fixed | AF | depth-thesis | thesis | ideal |"):
        assert row in report and row in result.stdout
    assert "figures/multi-fixed-perception-modes.png" in report and "depth-thesis: min" in report
    assert "thesis detector, ideal sensor" in report


def test_bad_input_is_a_usage_error(tmp_path):
    for extra, message in [
        (["--observers", "90,180"], "viewpoint 0"),
        (["--observers", "45"], "45"),
        (["--sources", "lidar"], "--sources"),
        (["--perception", "kinect"], "--perception"),
        (["--sensor", "lidar"], "--sensor"),
        (["--objects", "cube"], "cube"),
    ]:
        result = subprocess.run(
            [AF, "experiment", "--out", str(tmp_path / "x"), *extra], capture_output=True, text=True
        )
        assert result.returncode == 2 and message in result.stderr, (extra, result.stderr)
        assert "Traceback" not in result.stderr


def test_a_studys_models_are_trained_together_and_resumed_per_model_file(fake_experiment):
    # A study's four models are trained in one call; a rerun trains nothing; a lost model file is trained
    # again, alone, and only it is evaluated again; a failing training stops the run naming its exit code.
    class Batches(InProcess):
        def __init__(self, record) -> None:
            super().__init__()
            self.record, self.batches = record, []

        def __call__(self, argvs: list[list[str]], log: Path) -> int:
            self.batches.append([Path(argv[argv.index("--out") + 1]).name for argv in argvs])
            return self.record(argvs, log)

    trainer = Batches(fake_experiment.fakes.trainer)
    batches = trainer.batches
    fake_experiment.fakes.trainer = trainer
    fake_experiment.run()
    models = sorted(path.name for path in (fake_experiment.out / "models").iterdir())
    assert len(batches) == 1 and sorted(batches[0]) == models
    batches.clear()
    fake_experiment.run()
    assert batches == [] and fake_experiment.fakes.calls == []
    (fake_experiment.out / "models" / models[2]).unlink()
    fake_experiment.run()
    assert batches == [[models[2]]]
    assert fake_experiment.fakes.calls == [f"train {models[2]}", f"eval {models[2].removesuffix('.afm')}"]

    fake_experiment.fakes.trainer = lambda argvs, log: 2
    (fake_experiment.out / "models" / models[0]).unlink()
    with pytest.raises(ExperimentError, match="exit code 2"):
        fake_experiment.run()
