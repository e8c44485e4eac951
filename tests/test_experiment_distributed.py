"""af experiment on Dask distributed: results do not depend on where the stages ran, a killed worker's stage runs
again, the local cluster listens on loopback only, and bad cluster options are usage errors.

The miniature profile of tests/test_experiment.py runs through the real graph with one local worker (the
reference), two local workers, two local workers one of which is SIGKILLed in the middle of a graph, and a
cluster of a ``dask scheduler`` and two ``dask worker`` processes; every run must record the same trials and
windows and write the same results.json (apart from its timing).
"""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from af_core.processes import wait_until
from af_core.sockets import bound_sockets, non_loopback_sockets
from helpers import AF, MINI, recorded_windows

DASK = str(Path(sys.prefix) / "bin" / "dask")
DASK_HTTP_PORT = 8787
"""Where Dask's scheduler serves its dashboard and health routes unless told otherwise."""


def _experiment(out: Path, *extra: str) -> list[str]:
    return [AF, "experiment", "--out", str(out), *MINI, *extra]


def _finish(process: subprocess.Popen, timeout: float = 900) -> str:
    try:
        text = process.communicate(timeout=timeout)[0]
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, text[-4000:]
    return text


def _same_results(out: Path, reference: Path) -> None:
    """The same results.json apart from its timing, and the same windows (to 1e-9) in every bag."""
    mine, theirs = (json.loads((d / "results.json").read_text()) for d in (out, reference))
    for results in (mine, theirs):
        results.pop("minutes")
    assert mine == theirs
    for bag in sorted((reference / "bags").iterdir()):
        a, b = recorded_windows([bag]), recorded_windows([out / "bags" / bag.name])
        assert len(a) == len(b) > 0, bag.name
        key = lambda pair: (pair[0].trial_id, pair[0].viewpoint_deg, pair[0].source, pair[0].frame_kind)  # noqa: E731
        for (w, end), (v, other) in zip(sorted(a, key=key), sorted(b, key=key), strict=True):
            assert key((w, end)) == key((v, other)) and end.action == other.action
            for p, q in zip(w.hand, v.hand, strict=True):
                assert all(math.isclose(s, t, abs_tol=1e-9) for s, t in ((p.x, q.x), (p.y, q.y), (p.z, q.z)))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The miniature run with one local worker."""
    out = tmp_path_factory.mktemp("one") / "exp"
    text = _finish(subprocess.Popen(_experiment(out, "--workers", "1"), stdout=subprocess.PIPE, text=True))
    assert "running on 1 local worker processes on 127.0.0.1 (--workers)" in text, text[-3000:]
    return out


RUN_TIMEOUT_S = 1800
"""A miniature run takes 3-8 minutes on the shared 2-core machine; the first test also waits for the reference."""


@pytest.mark.timeout(RUN_TIMEOUT_S)
def test_two_workers_give_the_one_worker_results_and_listen_on_loopback_only(reference, tmp_path):
    out = tmp_path / "exp"
    run = subprocess.Popen(_experiment(out, "--workers", "2"), stdout=subprocess.PIPE, text=True)
    outside, listening, ports = [], set(), set()
    try:
        while run.poll() is None:
            try:
                found = bound_sockets(run.pid)
                outside += non_loopback_sockets(run.pid)
            except psutil.NoSuchProcess:
                break
            listening |= {(s.kind, s.address) for s in found}
            ports |= {s.port for s in found if s.kind == "tcp"}
            time.sleep(0.5)
    finally:
        text = _finish(run)
    assert outside == [], outside
    assert ("tcp", "127.0.0.1") in listening, listening  # the scheduler, nannies and workers were seen
    assert DASK_HTTP_PORT not in ports, "no dashboard port without --dashboard (the health routes on a random one)"
    assert "graph multi-fixed-train-001: done on tcp://127.0.0.1:" in text, text[-3000:]
    _same_results(out, reference)


def _graph_worker(experiment: int) -> psutil.Process | None:
    """A worker process of ``experiment``'s local cluster that runs a graph now: the parent of its recorder node
    (the launcher runs in the worker's task thread)."""
    for child in psutil.Process(experiment).children(recursive=True):
        try:
            if any(part.endswith("/af_bag/recorder_node") for part in child.cmdline()):
                return child.parent()
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    return None


@pytest.mark.timeout(RUN_TIMEOUT_S)
@pytest.mark.parametrize("stop", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_worker_killed_in_the_middle_of_a_graph_has_its_stage_run_again(reference, tmp_path, stop):
    out = tmp_path / "exp"
    run = subprocess.Popen(_experiment(out, "--workers", "2"), stdout=subprocess.PIPE, text=True)
    try:
        # In the middle of a graph: its worker runs the launcher, whose recorder has begun its partial bag.
        assert wait_until(lambda: any((out / "bags").glob(".*.partial/*/*.mcap")), timeout=300)
        worker = _graph_worker(run.pid)
        assert worker is not None and "multiprocessing" in " ".join(worker.cmdline())
        nodes = worker.children()
        worker.send_signal(stop)
        # The graph's nodes stop themselves through their lifeline to the worker (SIGTERM: the worker closes).
        _, alive = psutil.wait_procs(nodes, timeout=60)
        for node in alive:
            node.kill()
        assert not alive, f"nodes outlived their {stop.name}ed worker: {alive}"
    finally:
        text = _finish(run)
    assert "failed on tcp://127.0.0.1:" in text and "running it again (1 of 2)" in text, text[-3000:]
    assert "its worker died while running it" in text and "https://" not in text, text[-3000:]
    assert not list((out / "bags").glob(".*")), "no partial bag is left"
    _same_results(out, reference)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.slow
@pytest.mark.timeout(RUN_TIMEOUT_S)
def test_a_dask_scheduler_and_two_dask_workers_give_the_same_results(reference, processes, tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    processes.start("scheduler", [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
    for k in (1, 2):
        worker = [DASK, "worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-dashboard"]
        processes.start(f"worker{k}", [*worker, "--name", f"w{k}"])
    from distributed import Client

    def listening() -> bool:
        with socket.socket() as probe:
            return probe.connect_ex(("127.0.0.1", port)) == 0

    assert wait_until(listening, timeout=120), "the dask scheduler did not start"
    with Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=120)
    out = tmp_path / "exp"
    text = _finish(subprocess.Popen(_experiment(out, "--scheduler", address), stdout=subprocess.PIPE, text=True))
    assert f"running on the cluster at {address}: 2 workers, 2 threads" in text, text[-3000:]
    _same_results(out, reference)


def test_an_unreachable_scheduler_exits_2_within_15_s(tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    began = time.monotonic()
    result = subprocess.run(_experiment(tmp_path / "x", "--scheduler", address), capture_output=True, text=True)
    assert time.monotonic() - began < 15.0
    assert result.returncode == 2 and f"--scheduler {address}: no Dask scheduler answered" in result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--workers", "0"], "--workers: expected an integer >= 1, got '0'"),
        (["--scheduler", "127.0.0.1:8786"], "expected a Dask scheduler address tcp://HOST:PORT"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"], "--workers and --dashboard are for the local"),
        (["--retries", "-1"], "--retries"),
    ],
)
def test_bad_cluster_options_exit_2(tmp_path, extra, message):
    result = subprocess.run(_experiment(tmp_path / "x", *extra), capture_output=True, text=True)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_the_default_workers_are_one_per_core_and_no_more_than_the_graph_stages(monkeypatch):
    from af_experiment import cluster
    from af_experiment.experiment import PROFILES, plan

    monkeypatch.setattr(cluster, "cores", lambda: 16)
    assert cluster.default_workers(plan(PROFILES["quick"])) == (2, "16 cores, 2 graph stages: one graph per core")
    assert cluster.default_workers(plan(PROFILES["multi"]))[0] == 6  # 2 studies x (2 training + 1 test chunks)
    monkeypatch.setattr(cluster, "cores", lambda: 2)
    assert cluster.default_workers(plan(PROFILES["thesis"])) == (2, "2 cores, 60 graph stages: one graph per core")


def test_a_worker_shares_the_experiment_directory_only_when_it_reads_the_same_token(tmp_path):
    from af_experiment.stages import share
    from af_experiment.tasks import Storage

    storage = share(tmp_path)
    assert storage.shared()
    assert not Storage(storage.out, "another run's token").shared()
    assert not Storage(str(tmp_path / "elsewhere"), storage.token).shared()  # another machine: no such file
    assert share(tmp_path).token != storage.token and not storage.shared()  # every run writes a fresh one


def test_a_worker_that_does_not_share_the_directory_returns_the_bag_as_bytes(tmp_path, monkeypatch):
    from af_experiment.experiment import PROFILES, plan, with_overrides
    from af_experiment.stages import share
    from af_experiment.tasks import GraphJob, Storage, record_graph
    from helpers import FakeStages

    monkeypatch.setattr("af_experiment.tasks.check_trials", lambda *args: None)
    profile = with_overrides(PROFILES["quick"], train_trials=1, test_trials=1, seeds=(7,), observers=(0,))
    out = tmp_path / "exp"
    out.mkdir()
    elsewhere = Storage(share(out).out, "the token of a directory this worker cannot see")
    result = record_graph(GraphJob(profile, plan(profile).graphs[0], elsewhere, FakeStages().graph))
    name = plan(profile).graphs[0].name
    assert result.partial is None and set(result.files) == {"metadata.yaml", f"{name}_0.mcap"}
    assert list(out.iterdir()) == [out / ".af-experiment-token"], "the worker wrote nothing under DIR"
