"""Running an experiment's unfinished stages as tasks on a Dask cluster, and putting their outputs in place.

The client (``af experiment``) decides what is to be done from the stage markers, submits one task per graph stage
and, once a study's bags are finished, one task for the study's model stages (its untrained models are trained
together as one stack, which is faster than one process per model: docs/experiment.md), and writes every output
under the experiment directory itself: a bag is renamed into ``DIR/bags/<stage>`` from a partial directory, each
model file and evaluation file written under a temporary name and renamed, and only then the stage's marker. A
task that fails (its command failed, its worker died) is submitted again, on another worker where there is one,
at most ``retries`` times; after that the run stops with the stage's message, which names its log.
"""

from __future__ import annotations

import json
import secrets
import shutil
import sys
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from af_experiment.experiment import Experiment, ExperimentError, GraphStage, Interrupted, Study
from af_experiment.tasks import (
    PROGRESS_TOPIC,
    TOKEN_FILE,
    GraphJob,
    GraphResult,
    ModelJob,
    ModelResult,
    Storage,
    read_files,
    record_graph,
    train_and_evaluate,
    write_files,
)

RETRIES = 2
"""How often a failed task is submitted again by default (``--retries``)."""


@dataclass
class _Task:
    """A submitted job and what the client knows of its attempts."""

    name: str
    job: GraphJob | ModelJob
    failed_on: list[str] = field(default_factory=list)


def share(out: Path) -> Storage:
    """A fresh token in ``out``'s token file: a worker that reads it back shares the experiment directory."""
    token = secrets.token_hex(16)
    tmp = out / f"{TOKEN_FILE}.tmp"
    tmp.write_text(token + "\n")
    tmp.replace(out / TOKEN_FILE)
    return Storage(str(out.resolve()), token)


def _install_dir(files: dict[str, bytes], target: Path) -> None:
    """``files`` as the directory ``target``, which appears whole or not at all (written aside, then renamed)."""
    partial = target.parent / f".{target.name}.client.partial"
    shutil.rmtree(partial, ignore_errors=True)
    write_files(files, partial)
    partial.replace(target)


def _install_file(data: bytes, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.parent / f".{target.name}.partial"
    tmp.write_bytes(data)
    tmp.replace(target)


def _worker_of(error: BaseException) -> str | None:
    """The worker a failed task ran on: our own failures name it; Dask's KilledWorker holds the last one."""
    worker = getattr(error, "worker", None) or getattr(error, "last_worker", None)
    return getattr(worker, "address", worker)


class StageRun:
    """One invocation's stages on ``client``; ``say`` gets a line per event (finished, kept, redone, retried)."""

    def __init__(
        self,
        experiment: Experiment,
        client,
        retries: int = RETRIES,
        say: Callable[[str], None] | None = None,
    ) -> None:
        from tqdm import tqdm

        self.experiment, self.client, self.retries = experiment, client, retries
        graphs = experiment.plan.graphs
        self.trials = {s.name: s.per_combination * experiment.profile.combinations(s.study) for s in graphs}
        # Into a pipe or a log a redraw is a line of its own: one a minute there.
        self.bar = tqdm(
            total=sum(self.trials.values()),
            unit="trial",
            desc="trials recorded",
            file=sys.stderr,
            mininterval=0.1 if sys.stderr.isatty() else 60.0,
        )
        self.say = say or self.bar.write
        self.recorded: dict[str, int] = {}
        self.lock = threading.Lock()
        self.tasks: dict[Any, _Task] = {}
        self.waiting: list[_Task] = []
        """Tasks not submitted yet, the next first: no more are in flight than the cluster has threads, so that a
        task goes to the first worker that is free (Dask queues every submitted task on a worker at once)."""
        self.done_graphs: set[str] = set()
        self.waiting_studies = list(experiment.profile.studies)

    # -- progress -----------------------------------------------------------------------------------------------
    def _recorded(self, name: str, trials: int) -> None:
        with self.lock:
            gained = trials - self.recorded.get(name, 0)
            if gained > 0:
                self.recorded[name] = trials
                self.bar.update(gained)

    def _on_event(self, event) -> None:
        message = event[1] if isinstance(event, tuple) else event
        if isinstance(message, dict) and message.get("stage") in self.trials:
            self._recorded(message["stage"], int(message["trials"]))

    # -- submitting ---------------------------------------------------------------------------------------------
    def _submit_waiting(self, queue) -> None:
        """Submit waiting tasks, the next first, while fewer are in flight than the cluster has worker threads; add
        their futures to the ``as_completed`` ``queue``."""
        workers = self.client.scheduler_info()["workers"].values()
        threads = max(1, sum(int(w.get("nthreads", 1)) for w in workers))
        while self.waiting and len(self.tasks) < threads:
            queue.add(self._submit(self.waiting.pop(0)))

    def _submit(self, task: _Task):
        """Submit ``task``'s next attempt (after a failure, on the workers it has not failed on); its future."""
        others = [w for w in self.client.scheduler_info()["workers"] if w not in task.failed_on]
        function = record_graph if isinstance(task.job, GraphJob) else train_and_evaluate
        # After a failure: the workers it has not failed on, if the cluster has any (loosely: a busy one may wait).
        where = {"workers": others, "allow_other_workers": True} if task.failed_on and others else {}
        key = f"{task.name}-attempt-{len(task.failed_on) + 1}-{secrets.token_hex(4)}"
        future = self.client.submit(function, task.job, key=key, pure=False, **where)
        self.tasks[future] = task
        return future

    def _graph_tasks(self) -> list[_Task]:
        """Every graph stage without a trusted marker, its old marker and outputs removed; kept ones reported."""
        x, tasks = self.experiment, []
        for index, stage in enumerate(x.plan.graphs, start=1):
            head = f"[{index}/{len(x.plan.graphs)}] graph {stage.name}"
            settings = self._graph_settings(stage)
            bag = x.bag(stage.name)
            why = x.verdict(stage.name, settings, [bag])
            if why is None:
                self.say(f"{head}: done before, kept ({bag})")
                self.done_graphs.add(stage.name)
                self._recorded(stage.name, self.trials[stage.name])
                continue
            if x.marker(stage.name).exists():
                self.say(f"{head}: redoing it: {why}")
            x.start(stage.name)
            if bag.exists():
                self.say(f"{head}: discarding the unfinished bag {bag}")
                shutil.rmtree(bag)
            for partial in bag.parent.glob(f".{stage.name}.*partial"):  # a failed or killed worker's, or ours
                self.say(f"{head}: discarding the unfinished bag {partial}")
                shutil.rmtree(partial, ignore_errors=True)
            self.say(f"{head}: {self.trials[stage.name]} trials, observers {list(stage.observers)}")
            tasks.append(_Task(stage.name, GraphJob(x.profile, stage, self.storage, x.runner)))
        return tasks

    def _graph_size(self, stage: GraphStage) -> int:
        """How long a graph stage runs, roughly: its trials times its cameras (one a trial without depth)."""
        cameras = len(stage.observers) if "depth" in stage.sources else 1
        return self.trials[stage.name] * cameras

    def _graph_settings(self, stage: GraphStage) -> dict[str, Any]:
        settings = {**asdict(stage), "profile": self.experiment.profile.name}
        if not stage.image_trials:
            del settings["image_trials"]  # absent when off, so that the bags of earlier runs are still kept
        return json.loads(json.dumps(settings))

    def _model_task(self, study: Study) -> _Task | None:
        """The model work of ``study`` (its bags finished): the models without a trusted training marker, trained
        together, and every model not evaluated yet; None when all are kept."""
        x = self.experiment
        stages = [stage for stage in x.plan.models if stage.study == study]
        why = {stage.name: x.verdict(stage.name, x.model_settings(stage), x.model_outputs(stage)) for stage in stages}
        untrained = tuple(
            stage
            for stage in stages
            if why[stage.name] is not None
            and x.verdict(f"{stage.name}.train", x.model_settings(stage, test=False), [x.model(stage)])
        )
        evaluate = tuple(stage for stage in stages if why[stage.name] is not None)
        for stage in stages:
            if why[stage.name] is None:
                self.say(f"model {stage.name}: done before, kept ({x.model(stage)})")
            elif x.marker(stage.name).exists():
                self.say(f"model {stage.name}: redoing it: {why[stage.name]}")
        if not evaluate:
            return None
        for stage in untrained:
            x.start(f"{stage.name}.train", [x.model(stage)])
        for stage in evaluate:
            x.start(stage.name, [x.evaluation(stage)])
        if untrained:
            names = ", ".join(stage.name for stage in untrained)
            self.say(f"train {len(untrained)} model(s) of {study.name} together: {names}")
        self.say(f"evaluate {len(evaluate)} model(s) of {study.name}: {', '.join(stage.name for stage in evaluate)}")
        bags = None
        if not self.shared:
            needed = {name for stage in stages for name in (*stage.train_bags, *stage.test_bags)}
            bags = {name: read_files(x.bag(name)) for name in sorted(needed)}
        kept = [stage for stage in evaluate if stage not in untrained]  # trained before: the worker needs the file
        job = ModelJob(
            x.profile, x.sources, study.name, untrained, evaluate, self.storage, x.model_runner, x.study_trainer,
            bags=bags, early=x.early, models={x.model(s).name: x.model(s).read_bytes() for s in kept},
        )  # fmt: skip
        return _Task(f"models-{study.name}", job)

    def _ready_studies(self) -> list[_Task]:
        """Model tasks of the studies whose every bag is now finished."""
        tasks = []
        for study in list(self.waiting_studies):
            names = {s.name for s in self.experiment.plan.graphs if s.study == study}
            if names <= self.done_graphs:
                self.waiting_studies.remove(study)
                task = self._model_task(study)
                if task is not None:
                    tasks.append(task)
        return tasks

    # -- results ------------------------------------------------------------------------------------------------
    def _graph_done(self, task: _Task, result: GraphResult) -> None:
        x = self.experiment
        stage = task.job.stage
        bag = x.bag(stage.name)
        if result.partial is not None:
            (x.out / result.partial).replace(bag)
        else:
            _install_dir(result.files or {}, bag)
            write_files(result.logs, x.out / "logs" / stage.name)
        x.finish(stage.name, self._graph_settings(stage), [bag], result.seconds)
        for partial in bag.parent.glob(f".{stage.name}.*partial"):  # a failed attempt's, its graph long stopped
            shutil.rmtree(partial, ignore_errors=True)
        self.done_graphs.add(stage.name)
        self._recorded(stage.name, self.trials[stage.name])
        for note in result.notes:
            self.say(f"graph {stage.name}: {note}")
        self.say(f"graph {stage.name}: done on {result.worker} in {result.seconds:.1f} s ({bag})")

    def _models_done(self, task: _Task, result: ModelResult) -> None:
        x, job = self.experiment, task.job
        for name, data in result.files.items():
            _install_file(data, x.out / name)
        share = result.train_seconds / max(1, len(job.train))
        for stage in job.train:
            x.finish(f"{stage.name}.train", x.model_settings(stage, test=False), [x.model(stage)], share)
        for stage in job.evaluate:
            seconds = result.eval_seconds[stage.name]
            x.finish(stage.name, x.model_settings(stage), x.model_outputs(stage), seconds)
            self.say(f"model {stage.name}: done on {result.worker} (evaluated in {seconds:.1f} s)")
        if job.train:
            self.say(f"models of {job.study}: {len(job.train)} trained together in {result.train_seconds:.1f} s")

    def _failed(self, task: _Task, error: BaseException) -> None:
        """Queue ``task`` to run again, next, on another worker, or stop the run when it has failed ``retries + 1``
        times."""
        if isinstance(error, Interrupted | KeyboardInterrupt):
            raise error
        worker = _worker_of(error) or "an unknown worker"
        task.failed_on.append(worker)
        from distributed import KilledWorker

        killed = isinstance(error, KilledWorker)  # Dask's own words are a paragraph with a link
        what = "its worker died while running it" if killed else (str(error).splitlines() or [type(error).__name__])[0]
        if len(task.failed_on) > self.retries:
            if isinstance(error, ExperimentError):
                detail = str(error)
            else:
                detail = what if killed else f"{type(error).__name__}: {error}"
            if not isinstance(error, ExperimentError) and isinstance(task.job, GraphJob):
                detail += f"; log: {self.experiment.out / 'logs' / task.name / 'launcher.log'}"
            raise ExperimentError(f"{task.name} failed {len(task.failed_on)} times; the last time: {detail}")
        self.say(
            f"{task.name}: failed on {worker} ({what}); running it again ({len(task.failed_on)} of {self.retries})"
        )
        self.waiting.insert(0, task)

    def run(self) -> None:
        """Run every unfinished stage; raises :class:`ExperimentError` for a stage that failed too often."""
        from distributed import as_completed

        self.experiment.out.mkdir(parents=True, exist_ok=True)
        self.storage = share(self.experiment.out)
        self.shared = all(self.client.run(self.storage.shared).values())
        self.client.subscribe_topic(PROGRESS_TOPIC, self._on_event)
        try:
            # The longest graphs first (trials times cameras), so that no long one is left for the end alone.
            graphs = sorted(self._graph_tasks(), key=lambda task: -self._graph_size(task.job.stage))
            self.waiting = [*self._ready_studies(), *graphs]
            queue = as_completed()
            self._submit_waiting(queue)
            for future in queue:
                task = self.tasks.pop(future)
                if future.status != "finished":
                    self._failed(task, future.exception())
                else:
                    result = future.result()
                    if isinstance(result, GraphResult):
                        self._graph_done(task, result)
                        self.waiting[:0] = self._ready_studies()  # a study's models before further graphs
                    else:
                        self._models_done(task, result)
                self._submit_waiting(queue)
        finally:
            self.client.unsubscribe_topic(PROGRESS_TOPIC)
            for future in list(self.tasks):
                future.cancel()
            self.bar.close()


def run_stages(
    experiment: Experiment, client, retries: int = RETRIES, say: Callable[[str], None] | None = None
) -> None:
    """Run ``experiment``'s unfinished stages on the Dask ``client``'s cluster (:class:`StageRun`); ``say`` gets
    a line per event (default: above the progress bar)."""
    StageRun(experiment, client, retries, say).run()
