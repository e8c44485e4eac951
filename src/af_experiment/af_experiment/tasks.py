"""What a Dask worker runs for ``af experiment``: one graph stage, or the model stages of one study.

The functions here are the tasks themselves: module-level, so that a worker process started with the spawn
method (``dask worker``, ``LocalCluster``) can import them, and given everything they need in one picklable job.
A worker never writes a finished output under the experiment directory: a graph task records into a partial
directory (``DIR/bags/.<stage>.<token>.partial/<stage>`` where the worker shares ``DIR``, a temporary directory of
its own where it does not, returning the bag's files as bytes), a model task into a temporary directory whose files it
returns. The client moves them into place and writes the stage's marker (:mod:`af_experiment.stages`).
"""

from __future__ import annotations

import contextlib
import re
import shutil
import tempfile
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from af_core import launcher, ros_env, topics
from af_experiment.experiment import (
    ACTOR,
    FRAMES,
    Experiment,
    ExperimentError,
    GraphRunner,
    GraphStage,
    ModelStage,
    Profile,
    Runner,
    StudyTrainer,
    check_trials,
    graph_description,
)

TOKEN_FILE = ".af-experiment-token"
"""A file in the experiment directory holding a random token: a worker that reads the same token shares it."""
PROGRESS_TOPIC = "af-experiment-progress"
"""The Dask event topic on which graph tasks report the trials they recorded so far."""
LIVE_WINDOWS = re.compile(r"^\[live\] (\S+): (\d+) windows$")


@dataclass(frozen=True)
class Storage:
    """The client's experiment directory and its token."""

    out: str
    token: str

    def shared(self) -> bool:
        """Whether this process sees the client's experiment directory (the same token in its token file)."""
        try:
            return (Path(self.out) / TOKEN_FILE).read_text().strip() == self.token
        except OSError:
            return False


def worker_address() -> str:
    """This task's Dask worker, or ``local`` outside one."""
    with contextlib.suppress(ImportError, ValueError):
        from distributed import get_worker

        return get_worker().address
    return "local"


def _report(message: dict) -> None:
    """Send ``message`` to the client's progress handler (nothing outside a worker)."""
    with contextlib.suppress(ImportError, ValueError):
        from distributed import get_worker

        get_worker().log_event(PROGRESS_TOPIC, message)


class StageFailed(ExperimentError):
    """A task's stage failed on ``worker``; the message names its log (and, where the worker does not share the
    experiment directory, quotes the log's last lines)."""

    def __init__(self, message: str, worker: str) -> None:
        super().__init__(message)
        self.worker = worker

    def __reduce__(self):
        return (StageFailed, (str(self), self.worker))


def read_files(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` by its path relative to ``root``."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def write_files(files: dict[str, bytes], root: Path) -> None:
    """Write ``files`` (relative path to bytes) under ``root``, refusing a path that leaves it."""
    for name, data in files.items():
        path = root / name
        if ".." in Path(name).parts or Path(name).is_absolute():
            raise ExperimentError(f"a task returned the file {name!r}, which lies outside {root}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def _tail(log: Path, lines: int = 15) -> str:
    try:
        return "\n".join(log.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


# -- graph stages ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GraphJob:
    profile: Profile
    stage: GraphStage
    storage: Storage
    runner: GraphRunner


@dataclass
class GraphResult:
    name: str
    worker: str
    seconds: float
    partial: str | None = None
    """The bag's partial directory relative to the experiment directory (a worker that shares it)."""
    files: dict[str, bytes] | None = None
    """The bag's files (a worker that does not share the experiment directory)."""
    logs: dict[str, bytes] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def partial_bag(out: Path, name: str) -> Path:
    """A fresh place for stage ``name``'s bag, in a hidden partial directory so that no reader takes it for a
    bag. The bag directory itself is named after the stage wherever it is recorded: the recorder names its files
    after it (``<stage>_0.mcap``), so a bag's files do not depend on where it was recorded."""
    return out / "bags" / f".{name}.{uuid.uuid4().hex[:12]}.partial" / name


@contextlib.contextmanager
def _graph_place(job: GraphJob) -> Iterator[tuple[Path, Path, bool]]:
    """(bag, log directory, shared) for the job: under the experiment directory where this worker shares it,
    otherwise in a temporary directory removed afterwards."""
    name = job.stage.name
    if job.storage.shared():
        out = Path(job.storage.out)
        yield partial_bag(out, name), out / "logs" / name, True
        return
    with tempfile.TemporaryDirectory(prefix=f"af-{name}-") as tmp:
        yield Path(tmp) / name, Path(tmp) / "logs", False


def record_graph(job: GraphJob) -> GraphResult:
    """Run one graph stage (the launcher on the stage's graph description, recording one bag) in this worker's
    process, in a ROS domain reserved on this host; start it once more when it did not come up. Raises
    :class:`StageFailed` naming the log when the graph was refused or failed, or its bag lacks a trial."""
    stage, worker, began = job.stage, worker_address(), time.monotonic()
    trials = stage.per_combination * job.profile.combinations(stage.study)
    per_trial = len(stage.sources) * len(FRAMES)  # windows of the actor per trial: one per source and frame
    actor = topics.observer_name(ACTOR)

    def on_line(line: str) -> None:
        found = LIVE_WINDOWS.match(line.strip())
        if found and found[1] == actor:
            _report({"stage": stage.name, "trials": min(trials, int(found[2]) // per_trial)})

    with _graph_place(job) as (bag, logs, shared):
        log = logs / "launcher.log"
        where = log if shared else f"{log} on {worker} (removed; its last lines follow)"
        try:
            description = graph_description(job.profile, stage, logs, bag)
        except launcher.ConfigError as error:
            raise StageFailed(f"graph {stage.name}: {error}", worker) from None
        bag.parent.mkdir(parents=True, exist_ok=True)
        notes: list[str] = []
        for attempt in (1, 2):
            # A domain of its own per graph, reserved on this host: graphs sharing a host never see each other, and
            # the last graph's participants may linger in discovery for a while.
            with ros_env.reserve_domain() as domain:
                code = job.runner(description, log, domain, on_line)
            if code != launcher.EXIT_STARTUP or attempt == 2:
                break
            notes.append(f"the graph did not come up (a node hung at start-up, see {where}): started it again")
            shutil.rmtree(bag, ignore_errors=True)
        if code != 0:
            why = " (the graph did not come up, twice)" if code == launcher.EXIT_STARTUP else ""
            message = f"graph {stage.name}: the launcher failed with exit code {code}{why}; log: {where}"
            raise StageFailed(message if shared else f"{message}\n{_tail(log)}", worker)
        try:
            check_trials(job.profile, stage, bag, logs)
        except ExperimentError as error:
            raise StageFailed(str(error), worker) from None
        _report({"stage": stage.name, "trials": trials})
        seconds = time.monotonic() - began
        if shared:
            return GraphResult(
                stage.name, worker, seconds, partial=bag.relative_to(job.storage.out).as_posix(), notes=notes
            )
        return GraphResult(stage.name, worker, seconds, files=read_files(bag), logs=read_files(logs), notes=notes)


# -- model stages ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelJob:
    """The model stages of one study: train ``train`` together as one stack, then evaluate ``evaluate``."""

    profile: Profile
    sources: tuple[str, ...]
    study: str
    train: tuple[ModelStage, ...]
    evaluate: tuple[ModelStage, ...]
    storage: Storage
    model_runner: Runner
    study_trainer: StudyTrainer
    bags: dict[str, dict[str, bytes]] | None = None
    """The study's bags, for a worker that does not share the experiment directory."""
    early: bool = False
    """Train the early-recognition ensembles too (``af experiment --early``)."""
    models: dict[str, bytes] = field(default_factory=dict)
    """The model files of the stages to evaluate that were trained before (not in ``train``), by file name."""


@dataclass
class ModelResult:
    study: str
    worker: str
    files: dict[str, bytes]
    """Model files and evaluations, by their path relative to the experiment directory."""
    train_seconds: float
    eval_seconds: dict[str, float]


def _bags_for(job: ModelJob, root: Path) -> None:
    """``root/bags``: the experiment's bags (a link where this worker shares the directory) or the job's copies."""
    if job.storage.shared():
        (root / "bags").symlink_to(Path(job.storage.out) / "bags", target_is_directory=True)
    elif job.bags is not None:
        for name, files in job.bags.items():
            write_files(files, root / "bags" / name)
    else:
        raise StageFailed(
            f"models of {job.study}: this worker does not share {job.storage.out} and was given no bags",
            worker_address(),
        )


def train_and_evaluate(job: ModelJob) -> ModelResult:
    """Train the job's untrained models of one study together (one stack, as ``af train`` for each), evaluate the
    ones to evaluate, and return their files. Logs are returned among the files (``logs/``)."""
    worker = worker_address()
    with tempfile.TemporaryDirectory(prefix=f"af-models-{job.study}-") as tmp:
        root = Path(tmp)
        _bags_for(job, root)
        local = Experiment(job.profile, root, job.sources, early=job.early)
        (root / "models").mkdir()
        write_files(job.models, root / "models")  # kept models whose evaluation is redone
        began = time.monotonic()
        if job.train:
            log = root / "logs" / f"{job.study}-train.log"
            code = job.study_trainer([local.train_argv(stage) for stage in job.train], log)
            if code != 0:
                names = ", ".join(stage.name for stage in job.train)
                raise StageFailed(
                    f"training {names}: 'af train ...' failed with exit code {code}; log: {log} on {worker}\n"
                    f"{_tail(log)}",
                    worker,
                )
        train_seconds = time.monotonic() - began
        eval_seconds = {}
        for stage in job.evaluate:
            began = time.monotonic()
            log = root / "logs" / f"{stage.name}.log"
            argv = local.eval_argv(stage)
            code = job.model_runner(argv, log)
            if code != 0:
                raise StageFailed(
                    f"model {stage.name}: 'af {' '.join(argv)}' failed with exit code {code}; log: {log} on {worker}\n"
                    f"{_tail(log)}",
                    worker,
                )
            eval_seconds[stage.name] = time.monotonic() - began
        files = {
            f"{top}/{name}": data
            for top in ("models", "eval", "logs")
            if (root / top).is_dir()
            for name, data in read_files(root / top).items()
        }
        return ModelResult(job.study, worker, files, train_seconds, eval_seconds)
