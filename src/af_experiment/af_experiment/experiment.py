"""The thesis's experiment through the live graph: profiles, the stages of a run, and resuming a run.

A profile names studies (a study and its object setting), trial counts, seeds and epochs. For each study the
node graph (``af up``'s launcher: sim in lockstep, one camera and two detectors per observer, one on simulator
positions and one on depth images, the transformer and the recorder) records

- training bags from the actor's viewpoint only: self-observation, what the predictor learns from;
- test bags from all twelve viewpoints, of other trials (ids after the training trials', draws of their own);

in chunks of at most ``chunk_trials`` trials per action and object. Then for each perception source and frame
kind ``af train`` fits an ensemble on the training bags and ``af eval`` scores it on the test bags. Both sources
see the same trials: the two detectors of an observer watch the same run.

The depth detectors run in one perception mode per graph (``--perception model|thesis``); with ``both`` every chunk
is recorded twice, once per mode, by graphs of the same seeds and trial ids (so the same trials and, the sensor
noise being seeded per camera and tick, the same depth frames). A run is keyed by its source: ``depth`` for the
model detector, ``depth-thesis`` for the thesis's (:data:`DEPTH_SOURCES`); the thesis mode's graph stages are named
``<study>-<split>-<chunk>-thesis``.

Every stage that finishes writes a marker (``DIR/stages/<name>.json``: its settings and the SHA-256 of every file
it produced) after its output; a rerun skips the stages whose marker matches their settings and whose outputs
still have the recorded hashes, and redoes the others, removing their marker first, so an interrupted run (or an
interrupted redo) resumes where it stopped (an unfinished bag is discarded). A model stage's settings hold the
hashes of its bags: a re-recorded bag makes the models built on it stale.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import shutil
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from af_core import launcher, topics
from af_core.files import write_atomic
from af_core.launcher import GraphDescription
from af_core.launcher import config as launcher_config
from af_core.study import SAMPLE_INTERVALS, STUDY_ACTIONS, STUDY_OBJECTS
from af_perception.names import DEFAULT_SENSOR, PERCEPTIONS, SENSORS

ACTOR = topics.ACTOR_VIEWPOINT
FRAMES = ("af", "ef")
"""The frame kinds an experiment trains by default (``af experiment --frames`` adds the baselines of
``af_predictor.kinds``)."""
SOURCES = ("sim", "depth")
"""The perception sources of ``af experiment --sources``: simulator positions, depth images."""
DEFAULT_PERCEPTION = PERCEPTIONS[0]
"""The depth detectors' mode unless ``--perception`` says otherwise: ``model``; ``--perception both`` runs every
one of ``PERCEPTIONS``."""
DEPTH_SOURCES = {"model": "depth", "thesis": "depth-thesis"}
"""The run key of each perception mode's depth runs (model stages, results.json's ``source``, figures)."""
DEPTH_MODES = {source: mode for mode, source in DEPTH_SOURCES.items()}
"""The perception mode of each depth run key."""
HAND_MODEL_S = 0.009
"""Graph time per tick and depth camera that the gripper model fit adds (measured with the quick profile)."""


TRAIN_STEP_S = 8.0e-5
TRAIN_MEMBER_STEP_S = 2.6e-5
"""Training time per optimiser step of a study's stack: a fixed part and a part per member (seed and model),
from bench/bench_predictor.py's CPU times (docs/predictor.md: 1.13 ms a step for 40 members, 0.34 ms for 10)."""
TRAIN_LOAD_S = 3.0
"""Reading a model's training bags and writing its model file (in process)."""
VIEW_ADAPTIVE_STEP_S = 5.5e-3
"""Training time per autograd step of one view-adaptive model of three seeds: the quick profile's eight baseline
models trained in 283.5 s, about 265 s of it the two view-adaptive models' 48,000 steps, while the machine was
shared (docs/experiment.md, 18 December 2026)."""


class ExperimentError(RuntimeError):
    """A stage failed; the message names it and where its log is."""


class Interrupted(RuntimeError):
    """SIGINT or SIGTERM stopped the run; finished stages are kept."""


def study_names(study: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The actions and objects of ``study`` (af_sim's)."""
    return STUDY_ACTIONS[study], STUDY_OBJECTS[study]


@dataclass(frozen=True)
class Study:
    """One study as the experiment runs it: ``study`` single|multi and ``setting`` fixed|variable (the
    single-object study fixes push and poke and varies the grasp actions: its setting is "mixed")."""

    study: str
    setting: str

    @property
    def name(self) -> str:
        return f"{self.study}-{self.setting}"

    @property
    def node_setting(self) -> str:
        """The setting as the sim, camera and detector nodes take it ("" for mixed: each action its own)."""
        return "" if self.setting == "mixed" else self.setting


@dataclass(frozen=True)
class Profile:
    """What an experiment runs. Trial counts are per action and object; ``epochs`` None: the thesis's."""

    name: str
    title: str
    studies: tuple[Study, ...]
    train_trials: int
    test_trials: int
    seeds: tuple[int, ...]
    epochs: int | None
    chunk_trials: int
    observers: tuple[int, ...] = tuple(topics.VIEWPOINTS_DEG)
    actions: tuple[str, ...] = ()
    """Empty: all of each study's."""
    objects: tuple[str, ...] = ()
    hand_model: bool = True
    """The depth detectors' gripper model fit about the wrist (af_perception.gripper); off: the green points'
    median, 6-8 cm from the hand's centre point (docs/perception.md)."""
    seed: int = 1
    """The trial with id t draws from seed + t - 1."""
    sensor: str = DEFAULT_SENSOR
    """The cameras' depth sensor profile (``SENSORS``): a Kinect-like sensor by default, ``ideal`` the exact depth."""

    @property
    def summary(self) -> str:
        """What the profile runs, from its fields (so that command-line changes show)."""
        studies = " and ".join(
            f"{s.name} ({len(self.study_objects(s))} objects x {len(self.study_actions(s))} actions)"
            for s in self.studies
        )
        epochs = "the thesis's epochs" if self.epochs is None else f"{self.epochs} epochs"
        return (
            f"{self.title}: {studies}; {self.train_trials} training and {self.test_trials} test trials per action "
            f"and object; {len(self.seeds)} seeds, {epochs}"
        )

    def study_actions(self, study: Study) -> tuple[str, ...]:
        return self.actions or study_names(study.study)[0]

    def study_objects(self, study: Study) -> tuple[str, ...]:
        return self.objects or study_names(study.study)[1]

    def combinations(self, study: Study) -> int:
        return len(self.study_actions(study)) * len(self.study_objects(study))


def profile_from_settings(settings: dict[str, Any]) -> tuple[Profile, tuple[str, ...], tuple[str, ...]]:
    """The profile, sources and frame kinds an experiment directory records (``profile.json``, ``results.json``'s
    ``settings``); raises ``ValueError`` naming what does not fit."""
    fields = {name: settings[name] for name in Profile.__dataclass_fields__ if name in settings}
    try:
        fields["studies"] = tuple(Study(**study) for study in fields["studies"])
        for name in ("seeds", "observers", "actions", "objects"):
            if name in fields:
                fields[name] = tuple(fields[name])
        return Profile(**fields), tuple(settings.get("sources", SOURCES)), tuple(settings.get("frames", FRAMES))
    except (KeyError, TypeError) as error:
        raise ValueError(f"the recorded settings do not describe a profile: {error}") from None


THESIS_SEEDS = (7, 13, 26, 32, 48, 56, 5, 357, 9, 845)
SINGLE = Study("single", "mixed")
MULTI_FIXED, MULTI_VARIABLE = Study("multi", "fixed"), Study("multi", "variable")

PROFILES: dict[str, Profile] = {
    p.name: p
    for p in (
        Profile(
            "quick",
            "the main job, small",
            (MULTI_FIXED,),
            train_trials=24,
            test_trials=3,
            seeds=THESIS_SEEDS[:3],
            epochs=4000,
            chunk_trials=24,
        ),
        Profile(
            "single",
            "chapter V",
            (SINGLE,),
            train_trials=80,
            test_trials=20,
            seeds=THESIS_SEEDS[:5],
            epochs=None,
            chunk_trials=40,
        ),
        Profile(
            "multi",
            "chapter VI",
            (MULTI_FIXED, MULTI_VARIABLE),
            train_trials=80,
            test_trials=20,
            seeds=THESIS_SEEDS[:5],
            epochs=None,
            chunk_trials=40,
        ),
        Profile(
            "thesis",
            "chapters V and VI at the thesis's sizes",
            (SINGLE, MULTI_FIXED, MULTI_VARIABLE),
            train_trials=800,
            test_trials=200,
            seeds=THESIS_SEEDS,
            epochs=None,
            chunk_trials=50,
        ),
    )
}


# -- the plan -------------------------------------------------------------------------------------------------
IMAGE_TRIALS = 2
"""The first test bag of each study and perception mode keeps the camera images of its first trials (every
observer's colour and depth images, about 35 MB a trial with twelve observers), so that the bag shows what the
detectors saw (Foxglove)."""


@dataclass(frozen=True)
class GraphStage:
    """One graph run that records one bag: a chunk of a study's training or test trials."""

    study: Study
    split: str
    chunk: int
    observers: tuple[int, ...]
    per_combination: int
    first_trial_id: int
    sources: tuple[str, ...]
    """What the graph's detectors detect from: ``sim`` and/or ``depth`` (in the mode ``perception``)."""
    perception: str = DEFAULT_PERCEPTION
    sensor: str = DEFAULT_SENSOR
    image_trials: int = 0
    """The recorder also keeps the camera images of this many first trials (0: none): a bag to look at."""

    @property
    def name(self) -> str:
        mode = "" if self.perception == DEFAULT_PERCEPTION else f"-{self.perception}"
        return f"{self.study.name}-{self.split}-{self.chunk:03d}{mode}"


def run_sources(sources: Sequence[str], perception: str) -> tuple[str, ...]:
    """The run keys of ``--sources`` with ``--perception`` (model|thesis|both): ``depth`` becomes the depth source
    of each mode (:data:`DEPTH_SOURCES`)."""
    modes = PERCEPTIONS if perception == "both" else (perception,)
    keys = []
    for source in sources:
        keys += [DEPTH_SOURCES[mode] for mode in modes] if source == "depth" else [source]
    return tuple(keys)


def window_source(source: str) -> str:
    """The windows' ``source`` field (sim|depth) of a run key (``depth-thesis``: the depth windows of the thesis
    mode's bags)."""
    return "depth" if source in DEPTH_MODES else source


def perception_of(source: str, sensor: str) -> tuple[str, str]:
    """(perception, sensor) of a run key's windows as results.json records them: the depth detector's mode and
    the cameras' sensor profile, or ``simulator`` positions with no sensor (``none``)."""
    return (DEPTH_MODES[source], sensor) if source in DEPTH_MODES else ("simulator", "none")


def graph_perceptions(sources: Sequence[str]) -> tuple[str, ...]:
    """The perception mode of each set of graph stages of run keys ``sources``: one set per depth mode, or one
    set without depth."""
    return tuple(mode for mode in PERCEPTIONS if DEPTH_SOURCES[mode] in sources) or (DEFAULT_PERCEPTION,)


@dataclass(frozen=True)
class ModelStage:
    """``af train`` on a study's training bags and ``af eval`` on its test bags, for one run key (``source``:
    sim, depth or depth-thesis) and frame."""

    study: Study
    source: str
    frame: str
    train_bags: tuple[str, ...]
    test_bags: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.study.name}-{self.source}-{self.frame}"


@dataclass
class Plan:
    graphs: list[GraphStage] = field(default_factory=list)
    models: list[ModelStage] = field(default_factory=list)


def _chunks(total: int, size: int) -> list[int]:
    return [min(size, total - start) for start in range(0, total, size)]


def plan(profile: Profile, sources: Sequence[str] = SOURCES, frames: Sequence[str] = FRAMES) -> Plan:
    """Every stage of ``profile`` for the run keys ``sources`` (:func:`run_sources`): the graph runs in order (the
    thesis mode's after the model's), then the models."""
    result = Plan()
    modes = graph_perceptions(sources)
    for study in profile.studies:
        bags: dict[tuple[str, str], list[str]] = {}
        for mode in modes:
            # Every mode's graphs run the same trials, and each also detects from the simulator: its bag holds the
            # simulator's windows its depth windows are compared with (the report's shortfalls).
            detects = ("sim",) * ("sim" in sources) + ("depth",) * (DEPTH_SOURCES[mode] in sources)
            next_id = 1
            for split, total, observers in (
                ("train", profile.train_trials, (ACTOR,)),
                ("test", profile.test_trials, profile.observers),
            ):
                for chunk, size in enumerate(_chunks(total, profile.chunk_trials)):
                    images = IMAGE_TRIALS if (split, chunk) == ("test", 0) and "depth" in detects else 0
                    stage = GraphStage(study, split, chunk, observers, size, next_id, detects, mode, profile.sensor,
                                       image_trials=images)  # fmt: skip
                    result.graphs.append(stage)
                    bags.setdefault((mode, split), []).append(stage.name)
                    next_id += size * profile.combinations(study)
        for source in sources:
            mode = DEPTH_MODES.get(source, modes[0])  # the simulator's runs: the first mode's bags
            for frame in frames:
                train, test = tuple(bags[mode, "train"]), tuple(bags[mode, "test"])
                result.models.append(ModelStage(study, source, frame, train, test))
    return result


def estimate_seconds(profile: Profile, sources: Sequence[str] = SOURCES, frames: Sequence[str] = FRAMES) -> float:
    """Rough wall time on the 2-core development machine, from measured rates (docs/experiment.md)."""
    from af_predictor import kinds as frame_kinds

    graph_s = 0.0
    for stage in plan(profile, sources).graphs:
        depth = "depth" in stage.sources
        ticks = stage.per_combination * profile.combinations(stage.study) * (SAMPLE_INTERVALS + 1)
        cameras = len(stage.observers) if depth else 0
        # Measured with the quick profile: 0.031 s per tick with one camera, 0.26 s with twelve. The thesis mode's
        # graphs (--perception thesis|both) render again; their detector has no gripper fit and costs a sixth of
        # the model detector's blobs and fit (bench/bench_perception.py): less than the blobs the camera rate counts.
        fit = profile.hand_model and stage.perception == "model"
        per_tick = 0.010 + 0.0115 * cameras + (HAND_MODEL_S * cameras if fit else 0.0)
        graph_s += 8.0 + 1.0 * len(stage.observers) * (len(stage.sources) + depth) + ticks * per_tick
    train_s = 0.0
    for study in profile.studies:
        epochs = profile.epochs or (4000 if study.study == "single" else 5000)
        samples = profile.train_trials * profile.combinations(study)
        # A study's models train as stacks (the plain kinds, the augmented MLP kinds), every step advancing all
        # their members; each view-adaptive model alone. The augmented kinds train epochs / copies epochs over
        # their turned copies: as many steps as the others.
        steps = epochs * math.ceil(samples / 64)
        stacks = [
            [f for f in frames if not frame_kinds.kind(f).augment],
            [f for f in frames if frame_kinds.kind(f).augment and not frame_kinds.kind(f).learned],
        ]
        for stack in filter(None, stacks):
            train_s += steps * (TRAIN_STEP_S + TRAIN_MEMBER_STEP_S * len(stack) * len(sources) * len(profile.seeds))
        learned = sum(frame_kinds.kind(f).learned for f in frames) * len(sources)
        train_s += len(sources) * len(frames) * TRAIN_LOAD_S + steps * VIEW_ADAPTIVE_STEP_S * learned
    return graph_s + train_s + 30.0


# -- running stages -------------------------------------------------------------------------------------------
def graph_description(profile: Profile, stage: GraphStage, log_dir: Path, record: Path) -> GraphDescription:
    """The graph of one graph run (docs/launch.md), recording into ``record``: reproducible, as fast as the cameras
    allow; raises ConfigError naming a setting or parameter the launcher refuses."""
    depth = "depth" in stage.sources
    source = "both" if depth and "sim" in stage.sources else ("depth" if depth else "sim")
    everyone: dict[str, Any] = {"study": stage.study.study, "setting": stage.study.node_setting}
    if depth:
        everyone.update(hand_model=profile.hand_model, perception=stage.perception, sensor=stage.sensor)
    settings = {
        "observers": list(stage.observers),
        "source": source,
        "lockstep": depth,
        "on_node_exit": "stop",
        "random_seed": False,
        "trials": stage.per_combination,
        "log_dir": str(log_dir),
        "record": str(record),
    }
    sim = {
        "study": stage.study.study,
        "actions": list(profile.study_actions(stage.study)),
        "objects": list(profile.study_objects(stage.study)),
        "seed": profile.seed,
        "first_trial_id": stage.first_trial_id,
        "realtime_factor": 0.0,
        "start_delay": 2.0,
        "camera_timeout": 10.0,
    }
    sections = {"sim_node": sim, "/**": everyone}
    if stage.image_trials:
        sections[launcher_config.fixed_names()["recorder"]] = {"images": True, "image_trials": stage.image_trials}
    return GraphDescription(settings, sections)


GraphRunner = Callable[[GraphDescription, Path, int, Callable[[str], None] | None], int]
"""Runs one graph: ``runner(description, log, domain, on_line)``, returns the launcher's exit code."""
Runner = Callable[[list[str], Path], int]
"""Runs an ``af`` command: ``runner(argv, log)``, returns its exit code."""


class _Lines(io.TextIOBase):
    """The launcher's console written to a log file, each line also given to ``on_line``."""

    def __init__(self, sink: io.TextIOBase, on_line: Callable[[str], None] | None) -> None:
        super().__init__()
        self.sink, self.on_line = sink, on_line

    def write(self, text: str) -> int:
        self.sink.write(text)
        if self.on_line is not None:
            for line in text.splitlines():
                self.on_line(line)
        return len(text)

    def flush(self) -> None:
        self.sink.flush()


def run_graph_in_process(
    description: GraphDescription, log: Path, domain: int, on_line: Callable[[str], None] | None = None
) -> int:
    """Run the graph of ``description`` from this process in ROS domain ``domain``: the launcher here, its nodes
    as child processes; the launcher's lines (``af up``'s) written to ``log``, each also given to ``on_line``.
    Returns the launcher's exit code (2: a model file or record directory it refused). In the main thread SIGINT
    and SIGTERM stop the graph and end the run with :class:`Interrupted` once it has stopped; a Dask worker's
    task thread gets no signals: the nodes hold a lifeline to this process and stop themselves when it ends."""
    log.parent.mkdir(parents=True, exist_ok=True)
    stop = launcher.Stop()
    with log.open("a") as sink:
        console = launcher.Console(_Lines(sink, on_line))
        try:
            graph = launcher.build_graph(description)
        except launcher.ConfigError as error:
            console.say(f"[launcher] error: {error}")
            return 2
        code = launcher.run_graph(graph, console, stop, domain)
    if stop.reason:
        raise Interrupted(f"{stop.reason} while a graph ran (logs in {log.parent})")
    return code


@contextlib.contextmanager
def _logged_to(log: Path) -> Iterator[None]:
    """This process's stdout and stderr appended to ``log`` while the block runs (a worker's stages run side by
    side with others: their lines go to their logs, the console shows the run's progress)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as sink, contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        yield


def run_in_process(argv: list[str], log: Path) -> int:
    """Run an ``af`` command in this process, its output written to ``log``: the model stages,
    which would otherwise start an interpreter and import torch twice each (3.5 s a command here).
    SIGINT ends the run with :class:`Interrupted`."""
    from af_core import cli

    with _logged_to(log):
        code = cli.main(argv)
    if code == 130:  # the command's own report of a KeyboardInterrupt
        raise Interrupted(f"SIGINT during 'af {argv[0]}'")
    return code


StudyTrainer = Callable[[list[list[str]], Path], int]


def train_in_process(argvs: list[list[str]], log: Path) -> int:
    """``af train`` for each argument list, the models trained together as one stack in this process
    (``af_predictor.commands.train_model.run_together``), output written to ``log``; returns the
    exit code ``af train`` would give (2 for bad input). SIGINT ends the run with :class:`Interrupted`."""
    from af_core.cli import UsageError
    from af_predictor.commands.train_model import run_together

    with _logged_to(log):
        try:
            return run_together([argv[1:] for argv in argvs])
        except UsageError as error:
            print(f"af train: error: {error}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            raise Interrupted("SIGINT during 'af train'") from None


def output_hashes(paths: Sequence[Path], root: Path) -> dict[str, str]:
    """SHA-256 of every file of ``paths`` (a file, or every file under a directory), by its path relative to
    ``root``; a missing path contributes nothing."""
    hashes = {}
    for path in paths:
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        for file in files:
            if file.is_file():
                digest = hashlib.sha256()
                with file.open("rb") as handle:
                    for block in iter(lambda: handle.read(1 << 20), b""):
                        digest.update(block)
                hashes[file.relative_to(root).as_posix()] = digest.hexdigest()
    return hashes


class Experiment:
    """One experiment directory: its stages' outputs and markers, and the commands that make them (the runners
    run them; :func:`af_experiment.stages.run_stages` runs the stages without a matching marker on a cluster)."""

    def __init__(
        self,
        profile: Profile,
        out: Path,
        sources: Sequence[str] = SOURCES,
        frames: Sequence[str] = FRAMES,
        runner: GraphRunner = run_graph_in_process,
        early: bool = False,
        model_runner: Runner = run_in_process,
        study_trainer: StudyTrainer | None = None,
    ):
        self.profile, self.out, self.sources, self.frames = profile, Path(out), tuple(sources), tuple(frames)
        self.early = early  # the models' early-recognition ensembles (af train --early)
        self.runner, self.model_runner = runner, model_runner
        self.study_trainer = study_trainer or train_in_process
        self.plan = plan(profile, self.sources, self.frames)

    def bag(self, name: str) -> Path:
        return self.out / "bags" / name

    def model(self, stage: ModelStage) -> Path:
        return self.out / "models" / f"{stage.name}.afm"

    def evaluation(self, stage: ModelStage) -> Path:
        return self.out / "eval" / stage.name

    def marker(self, name: str) -> Path:
        return self.out / "stages" / f"{name}.json"

    def read_marker(self, name: str) -> dict[str, Any] | None:
        """The marker of stage ``name``, or None when there is none or it is not one (a torn or foreign file)."""
        try:
            marker = json.loads(self.marker(name).read_text())
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        return marker if isinstance(marker, dict) else None

    def verdict(self, name: str, settings: dict[str, Any], outputs: Sequence[Path]) -> str | None:
        """None when the stage finished with these settings and its outputs are byte for byte what it
        produced; otherwise why it must be done (again)."""
        marker = self.read_marker(name)
        if marker is None:
            return "not finished"
        if marker.get("settings") != settings:
            return "its settings or its inputs changed since it finished"
        recorded = marker.get("outputs")
        if not recorded or not all(path.exists() for path in outputs) or recorded != output_hashes(outputs, self.out):
            return "its outputs differ from the SHA-256 its marker recorded"
        return None

    def start(self, name: str, outputs: Sequence[Path] = ()) -> None:
        """Remove the stage's marker, and the ``outputs`` a previous try left, before the stage is redone: an
        interrupted redo must not look finished, and a command must not meet its old output."""
        self.marker(name).unlink(missing_ok=True)
        for path in outputs:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)

    def finish(self, name: str, settings: dict[str, Any], outputs: Sequence[Path], seconds: float) -> None:
        """Write the stage's marker: its settings and the SHA-256 of every file it produced."""
        marker = self.marker(name)
        marker.parent.mkdir(parents=True, exist_ok=True)
        record = {"settings": settings, "outputs": output_hashes(outputs, self.out), "seconds": round(seconds, 1)}
        write_atomic(marker, json.dumps(record, indent=1, sort_keys=True))

    def bag_digest(self, name: str) -> str:
        """SHA-256 over the file hashes the graph stage ``name`` recorded for its bag: what a model depends on."""
        marker = self.read_marker(name)
        if marker is None or not marker.get("outputs"):
            raise ExperimentError(f"bag {self.bag(name)} has no finished graph stage: run its graph first")
        return hashlib.sha256(json.dumps(marker["outputs"], sort_keys=True).encode()).hexdigest()

    def stage_seconds(self) -> float:
        """Wall time of every finished stage, over all the invocations that ran them."""
        names = [s.name for s in [*self.plan.graphs, *self.plan.models]] + [f"{s.name}.train" for s in self.plan.models]
        markers = [self.read_marker(name) for name in names]
        return sum(float(m.get("seconds", 0.0)) for m in markers if m is not None)

    def check_profile(self) -> None:
        """Refuse a directory written by another profile: resuming it would mix two experiments."""
        recorded = self.out / "profile.json"
        settings = {**asdict(self.profile), "sources": list(self.sources)}
        if self.frames != FRAMES:  # recorded only where it differs, so that earlier runs still resume
            settings["frames"] = list(self.frames)
        settings = json.loads(json.dumps(settings))
        if recorded.is_file() and json.loads(recorded.read_text()) != settings:
            raise ExperimentError(
                f"{self.out} holds an experiment with other settings ({recorded}): choose another --out to run this one"
            )
        self.out.mkdir(parents=True, exist_ok=True)
        write_atomic(recorded, json.dumps(settings, indent=1, sort_keys=True))

    def model_settings(self, stage: ModelStage, test: bool = True) -> dict[str, Any]:
        """What a model stage's result depends on: the stage, seeds and epochs, and the digests of its bags
        (training bags only with ``test=False``): a re-recorded bag makes the models built on it stale."""
        bags = (*stage.train_bags, *stage.test_bags) if test else stage.train_bags
        early = {"early": True} if self.early else {}  # absent when off, so that earlier runs still resume
        return early | {
            **json.loads(json.dumps(asdict(stage))),
            "seeds": list(self.profile.seeds),
            "epochs": self.profile.epochs,
            "bags": {name: self.bag_digest(name) for name in bags},
        }

    def model_outputs(self, stage: ModelStage) -> list[Path]:
        return [self.model(stage), self.evaluation(stage) / "results.json"]

    def train_argv(self, stage: ModelStage) -> list[str]:
        """``af train`` of a model stage: the actor's view of its training bags, the profile's seeds and epochs; the
        MLP kinds record the RMSE on the actor's view of the test bags over the epochs (thesis figure 13)."""
        from af_predictor.kinds import kind

        train = ["train", "--bags", *map(str, map(self.bag, stage.train_bags)), "--split", "train"]
        train += ["--frame", stage.frame, "--source", window_source(stage.source), "--out", str(self.model(stage))]
        if not kind(stage.frame).learned:
            train += ["--test-bags", *map(str, map(self.bag, stage.test_bags))]
        train += ["--seeds", ",".join(map(str, self.profile.seeds))]
        if self.profile.epochs is not None:
            train += ["--epochs", str(self.profile.epochs)]
        if self.early:
            train.append("--early")
        return train

    def eval_argv(self, stage: ModelStage) -> list[str]:
        """``af eval`` of a model stage: its model on its test bags."""
        evaluate = ["eval", "--model", str(self.model(stage)), "--split", "test"]
        return evaluate + ["--bags", *map(str, map(self.bag, stage.test_bags)), "--out", str(self.evaluation(stage))]


def check_trials(profile: Profile, stage: GraphStage, bag: Path, logs: Path) -> None:
    """Refuse a bag that lacks a trial of its chunk (a graph that ended early), naming the stage's logs."""
    from af_bag.info import bag_info

    count = stage.per_combination * profile.combinations(stage.study)
    expected = set(range(stage.first_trial_id, stage.first_trial_id + count))
    complete = {t.trial_id for t in bag_info(bag).trials if t.started and t.ended}
    if not expected <= complete:
        missing = sorted(expected - complete)
        raise ExperimentError(
            f"graph {stage.name}: its bag lacks {len(missing)} of its {count} trials (first missing: {missing[0]}); "
            f"logs: {logs}"
        )


def with_overrides(profile: Profile, **overrides: Any) -> Profile:
    """``profile`` with the given fields replaced (``None`` values are ignored); raises ``ValueError`` naming a
    bad value."""
    changed = replace(profile, **{k: v for k, v in overrides.items() if v is not None})
    if changed.train_trials < 1 or changed.test_trials < 1 or changed.chunk_trials < 1:
        raise ValueError("trial counts must be at least 1 per action and object")
    if changed.epochs is not None and changed.epochs < 1:
        raise ValueError(f"epochs must be at least 1, got {changed.epochs}")
    if changed.sensor not in SENSORS:
        raise ValueError(f"unknown sensor {changed.sensor!r}: expected one of {', '.join(SENSORS)}")
    if changed.seed < 0 or not changed.seeds:
        raise ValueError(f"the trial seed must be >= 0 (got {changed.seed}) and there must be at least one seed")
    if ACTOR not in changed.observers:
        raise ValueError("the observers must include the actor's viewpoint 0 (its view of the test trials)")
    for study in changed.studies:
        actions, objects = study_names(study.study)
        for kind, chosen, accepted in (("action", changed.actions, actions), ("object", changed.objects, objects)):
            bad = [name for name in chosen if name not in accepted]
            if bad:
                raise ValueError(f"unknown {kind} {bad[0]!r} in the {study.study}-object study: expected {accepted}")
    return changed
